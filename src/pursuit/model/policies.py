"""The policies of one eye axis (paper §2.3, eqs. 7-8), plain NumPy, and their registry.

A policy maps the normalised features ``x`` to a velocity change of its axis and learns
from the actor-critic's TD error ``delta``. :class:`Policy` is the contract; three ship:

====================  =======================================================================
``softmax``           :class:`SoftmaxPolicy`, the paper's: a softmax over a discrete set of
                      velocity changes (eqs. 7-8), natural gradient (Algorithm 3)
``gaussian``          :class:`GaussianPolicy`, continuous, ``N(W x, sigma^2)`` (the paper's
                      future work, §3.2), CACLA or the natural gradient
``softmax_gaussian``  :class:`SoftmaxGaussianPolicy`, the softmax's increment plus a learned
                      Gaussian residual (a mixture of Gaussians)
====================  =======================================================================

``actor_critic.policy`` names one: a key of :data:`POLICIES`, or ``"module:Class"`` /
``"path/to/file.py:Class"``, a class of your own that satisfies :class:`Policy`
(docs/extending.md). The compiled engine has twins of the three
(:mod:`pursuit.engine.actor_critic`); a class of yours runs as you wrote it.

Each policy keeps a running average ``W_mean`` of its weights for the greedy action
(:mod:`pursuit.model.actor_critic` says why).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from ..config import ActorCriticConfig


class Policy(Protocol):
    """One axis's policy, as the actor-critic and the agent use it.

    ``actions`` is the axis's discrete set of velocity changes (``pan_actions`` or
    ``tilt_actions``, deg/s); a continuous policy may read only their range. An action
    is whatever the policy likes (an index, a float, a tuple); ``increment`` turns it
    into deg/s, and ``action_of`` turns a checkpoint's stored value back into one. Every
    random draw goes through the generator passed in, so runs repeat bit for bit.
    """

    def __init__(self, actions, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator) -> None: ...

    def distribution(self, x: np.ndarray) -> np.ndarray:
        """What :meth:`sample` and :meth:`update` need of the policy at ``x`` (an array)."""

    def sample(self, dist: np.ndarray, rng: np.random.Generator) -> Any:
        """An exploring action drawn from ``dist``."""

    def greedy(self, x: np.ndarray) -> Any:
        """The test-time action at ``x`` (the averaged weights)."""

    def increment(self, a: Any) -> float:
        """The velocity change of action ``a``, deg/s (eq. 9)."""

    def action_of(self, value: Any) -> Any:
        """An action as a checkpoint stores it, back as this policy's type."""

    def update(self, x: np.ndarray, a: Any, dist: np.ndarray, delta: float, cfg: ActorCriticConfig,
               mean_rate: float = 1.0) -> None:
        """The actor's step on the transition that took ``a`` at ``x`` (``dist``: the policy
        then), with TD error ``delta``; then the running average at ``mean_rate``."""

    def use_current_weights(self) -> None:
        """The greedy action reads the current weights, not their average (the paper's protocol)."""

    def state_dict(self) -> dict:
        """Every learned array and number, for checkpoints (arrays are copied)."""

    def load_state_dict(self, s: dict) -> None:
        """The state of :meth:`state_dict`."""


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max())
    return e / e.sum()


def inverse_cdf(pi: np.ndarray, u: float) -> int:
    """The first index whose cumulative probability exceeds ``u * sum(pi)``."""
    return min(int(np.searchsorted(np.cumsum(pi), u * pi.sum(), side="right")), len(pi) - 1)


def policy_update(W, w, W_mean, x, a, pi, delta, cfg: ActorCriticConfig, mean_rate: float) -> None:
    """The natural-gradient and actor steps of one axis (Algorithm 3), in place, with the
    compatible features ``psi`` formed; then ``W_mean`` moves towards ``W``."""
    psi = np.outer(-pi / cfg.temperature, x)
    psi[a] += x / cfg.temperature
    w += cfg.alpha_n * (delta * psi - psi * float(np.vdot(psi, w)))
    W *= 1.0 - cfg.alpha_p * cfg.weight_decay
    W += cfg.alpha_p * w
    W_mean += mean_rate * (W - W_mean)


class SoftmaxPolicy:
    """One axis: actor weights ``W`` (``(A, n_features)``), natural-gradient estimate ``w``
    and the running average ``W_mean`` of ``W`` that the greedy policy uses."""

    def __init__(self, actions, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator):
        self.actions = np.asarray(actions, float)       # deg/s velocity changes
        self.T = cfg.temperature
        self.W = rng.uniform(-cfg.actor_init, cfg.actor_init, (len(self.actions), n_features))
        self.w = np.zeros_like(self.W)
        self.W_mean = self.W.copy()

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """Eq. (8): ``softmax(W x / T)``."""
        return softmax(self.W @ x / self.T)

    def distribution(self, x: np.ndarray) -> np.ndarray:
        """What :meth:`sample` and :meth:`update` need of the policy at ``x``: eq. (8)'s ``pi``."""
        return self.probabilities(x)

    def increment(self, a: int) -> float:
        """The velocity change of action ``a``, deg/s (eq. 9)."""
        return float(self.actions[a])

    @staticmethod
    def action_of(value) -> int:
        """An action as a checkpoint stores it, back as this policy's type."""
        return int(value)

    def sample(self, pi: np.ndarray, rng: np.random.Generator) -> int:
        """An action index drawn from ``pi`` (inverse CDF, one uniform draw)."""
        return inverse_cdf(pi, rng.random())

    def greedy(self, x: np.ndarray) -> int:
        """``argmax_a z_a`` (eq. 7) with the averaged weights: the test-time action."""
        return int(np.argmax(self.W_mean @ x))

    def update(self, x: np.ndarray, a: int, pi: np.ndarray, delta: float, cfg: ActorCriticConfig,
               mean_rate: float = 1.0) -> None:
        policy_update(self.W, self.w, self.W_mean, x, a, pi, delta, cfg, mean_rate)

    def use_current_weights(self) -> None:
        """The greedy policy reads ``W``, not its running average (the paper's protocol)."""
        self.W_mean = self.W.copy()

    def state_dict(self) -> dict:
        return {"W": self.W.copy(), "w": self.w.copy(), "W_mean": self.W_mean.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.W = np.array(s["W"], float)
        self.w = np.array(s["w"], float)
        # models saved before the averaged weights existed: their greedy policy used W
        self.W_mean = np.array(s.get("W_mean", self.W), float)


_SQRT2 = math.sqrt(2.0)


def gaussian_update(W, w, W_mean, x, a, mu, sigma, log_sigma, delta, cfg: ActorCriticConfig,
                    mean_rate: float) -> float:
    """The natural-gradient and actor steps of one Gaussian axis, in place (``W``: ``(1, n)``,
    ``w``: ``(n + 1,)``, the last entry for ``log sigma``); returns the new ``log sigma``.

    ``mu``, ``sigma``: the policy when ``a`` was drawn. With ``eps = (a - mu) / sigma``
    the compatible features are ``grad log pi = [eps / sigma x, eps^2 - 1]``; ``w`` fits
    ``delta`` on them scaled to unit variance, ``psi = [eps x, (eps^2 - 1) / sqrt 2]``
    (so that ``alpha_n`` means for this policy what it means for the softmax, whose
    ``psi`` has about unit norm too), and the actor steps along the natural gradient in
    the parameters' own units, ``[sigma w_mu, w_sigma / sqrt 2]``. ``|psi|^2`` is 2 on
    average but grows as ``eps^4`` in the tails, where a plain LMS step would overshoot
    the fit: the step is divided by ``max(1, |psi|^2 / 2)`` (normalised LMS there).
    """
    eps = (a - mu) / sigma
    g = (eps * eps - 1.0) / _SQRT2
    n = x.shape[0]
    psi_norm2 = eps * eps * float(x @ x) + g * g             # 2 on average
    step = cfg.alpha_n * (delta - (eps * float(w[:n] @ x) + g * w[n])) / max(1.0, psi_norm2 / 2.0)
    w[:n] += step * eps * x
    w[n] += step * g
    W *= 1.0 - cfg.alpha_p * cfg.gaussian_decay
    W[0] += cfg.alpha_p * sigma * w[:n]
    W_mean += mean_rate * (W - W_mean)
    log_sigma += cfg.alpha_p * w[n] / _SQRT2
    return min(max(log_sigma, math.log(cfg.sigma_min)), math.log(cfg.sigma_max))


def cacla_mixture_update(policy, x, a, mu, sigma, delta, cfg: ActorCriticConfig, mean_rate: float) -> float:
    """CACLA with the mixture mean ``mu = sum_b a_b pi_b``, ``pi = softmax(W x / T)``: if
    ``delta > 0`` a step on ``W`` that moves ``mu`` towards ``a``, along the gradient
    ``d mu / d W_b = j_b x``, ``j_b = pi_b (a_b - mu) / T``; sigma as :func:`cacla_update`;
    returns the new ``log sigma``.

    ``mixture_step = "gradient"``: ``W_b += cacla_rate (a - mu) j_b / L x`` (``L``: the
    increments' range). The mean then moves by ``cacla_rate (a - mu) |x|^2 |j|^2 / L``, and
    ``|j|^2`` grows as the softmax puts its mass on the farthest increments, which raising
    their scores is the easiest way to move ``mu``: the step grows as the policy polarises
    (docs/continuous.md: the rows of ``+-L`` grow to twice the others' norm, and the error
    with them). ``"normalised"``: ``W_b += cacla_rate (a - mu) j_b /
    max(|j|^2, 1) x``, the step of the linear mean in ``mu``'s units (``mu`` moves by
    ``cacla_rate (a - mu) |x|^2`` while ``|j|^2 >= 1`` (deg/s)^2), however the softmax
    spreads its mass."""
    W = policy.W
    if delta > 0.0:
        pi = softmax(W @ x / policy.T)
        now = float(policy.actions @ pi)
        j = pi * (policy.actions - now) / policy.T
        scale = max(float(j @ j), 1.0) if cfg.mixture_step == "normalised" else policy.limit
        W *= 1.0 - cfg.cacla_rate * cfg.gaussian_decay
        W += np.outer(cfg.cacla_rate * (a - now) / scale * j, x)
    return cacla_sigma(policy.W_mean, W, a, mu, sigma, policy.log_sigma, delta, cfg, mean_rate)


def cacla_sigma(W_mean, W, a, mu, sigma, log_sigma, delta, cfg: ActorCriticConfig, mean_rate: float) -> float:
    """CACLA's variance step (:func:`cacla_update`) and the running average of ``W``."""
    if delta > 0.0:
        var = sigma * sigma + cfg.sigma_rate * ((a - mu) ** 2 - sigma * sigma)
        log_sigma = 0.5 * math.log(max(var, cfg.sigma_min ** 2))
    W_mean += mean_rate * (W - W_mean)
    return min(max(log_sigma, math.log(cfg.sigma_min)), math.log(cfg.sigma_max))


def cacla_update(W, W_mean, x, a, mu, sigma, log_sigma, delta, cfg: ActorCriticConfig, mean_rate: float) -> float:
    """CACLA's actor step of one Gaussian axis (van Hasselt & Wiering 2007), in place; returns
    the new ``log sigma``. ``a``: the increment done (clipped), ``mu``, ``sigma``: the policy
    when it was drawn.

    Only an action that did better than expected (``delta > 0``) teaches: the mean moves
    towards it, ``W += cacla_rate (a - mu) x``, and the variance towards its squared
    deviation, ``sigma^2 += sigma_rate ((a - mu)^2 - sigma^2)``: the exploration narrows
    as the deviations that pay off do.
    """
    if delta > 0.0:
        W *= 1.0 - cfg.cacla_rate * cfg.gaussian_decay
        W[0] += cfg.cacla_rate * (a - mu) * x
    return cacla_sigma(W_mean, W, a, mu, sigma, log_sigma, delta, cfg, mean_rate)


class GaussianPolicy:
    """One axis, continuous (``actor_critic.policy = "gaussian"``; the paper's §3.2): the
    velocity change ``a ~ N(mu, sigma^2)`` with the mean ``mu = W x`` and one learned
    ``sigma`` per axis (``log_sigma``, kept in ``[sigma_min, sigma_max]``); greedy: ``a =
    W_mean x``, the mean with the averaged weights. Increments are clipped to the range of
    the discrete set (``+-max |pan_actions|``, ``tilt_actions``) before eq. (9). The actor
    learns by CACLA (default) or by the natural gradient (``actor_critic.gaussian_rule``;
    ``w`` is the latter's estimate, unused by CACLA)."""

    def __init__(self, actions, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator):
        self.actions = np.asarray(actions, float)
        self.limit = float(np.max(np.abs(actions)))    # deg/s
        self.mixture = cfg.gaussian_mean == "mixture"
        self.T = cfg.temperature
        rows = len(self.actions) if self.mixture else 1
        self.W = rng.uniform(-cfg.actor_init, cfg.actor_init, (rows, n_features))
        self.w = np.zeros(n_features + 1)
        self.W_mean = self.W.copy()
        self.log_sigma = math.log(cfg.sigma_init)

    def mean(self, x: np.ndarray, W: np.ndarray | None = None) -> float:
        """``W x`` ("linear"), or ``sum_b a_b softmax(W x / T)_b`` ("mixture": the softmax's
        classifier, its output the expected increment, continuous)."""
        W = self.W if W is None else W
        if self.mixture:
            return float(self.actions @ softmax(W @ x / self.T))
        return float(W[0] @ x)

    def distribution(self, x: np.ndarray) -> np.ndarray:
        """``(mu, sigma)`` at ``x``."""
        return np.array([self.mean(x), math.exp(self.log_sigma)])

    def sample(self, dist: np.ndarray, rng: np.random.Generator) -> float:
        """``mu + sigma z``, one standard normal draw."""
        return float(dist[0] + dist[1] * rng.standard_normal())

    def greedy(self, x: np.ndarray) -> float:
        """The mean with the averaged weights: the test-time action."""
        return self.mean(x, self.W_mean)

    def increment(self, a: float) -> float:
        return min(max(float(a), -self.limit), self.limit)

    @staticmethod
    def action_of(value) -> float:
        return float(value)

    def update(self, x: np.ndarray, a: float, dist: np.ndarray, delta: float, cfg: ActorCriticConfig,
               mean_rate: float = 1.0) -> None:
        """The actor step: :func:`cacla_mixture_update` for the mixture mean; for the linear
        one that of ``actor_critic.gaussian_rule``, :func:`cacla_update` or
        :func:`gaussian_update` (the natural gradient)."""
        mu, sigma = float(dist[0]), float(dist[1])
        if self.mixture:
            self.log_sigma = cacla_mixture_update(self, x, self.increment(a), mu, sigma, delta, cfg, mean_rate)
        elif cfg.gaussian_rule == "cacla":
            self.log_sigma = cacla_update(self.W, self.W_mean, x, self.increment(a), mu, sigma, self.log_sigma,
                                          delta, cfg, mean_rate)
        else:
            self.log_sigma = gaussian_update(self.W, self.w, self.W_mean, x, a, mu, sigma, self.log_sigma, delta,
                                             cfg, mean_rate)

    use_current_weights = SoftmaxPolicy.use_current_weights

    def state_dict(self) -> dict:
        return {"W": self.W.copy(), "w": self.w.copy(), "W_mean": self.W_mean.copy(),
                "log_sigma": self.log_sigma}

    def load_state_dict(self, s: dict) -> None:
        self.W = np.array(s["W"], float)
        self.w = np.array(s["w"], float)
        self.W_mean = np.array(s["W_mean"], float)
        self.log_sigma = float(s["log_sigma"])


class SoftmaxGaussianPolicy:
    """One axis, continuous: a mixture of Gaussians (``actor_critic.policy = "softmax_gaussian"``).
    The paper's softmax picks a component ``b`` (an increment of ``pan_actions`` /
    ``tilt_actions``) and learns exactly as :class:`SoftmaxPolicy` does (Algorithm 3); a
    Gaussian around it adds a residual ``r ~ N(U_b x, (c h_b)^2)``, kept between the
    neighbouring increments, so that the velocity change ``a_b + r`` is continuous. ``h_b``:
    half the mean gap from ``a_b`` to its neighbours; ``c``: one learned scale per axis,
    starting at ``sigma_init / 8`` (the Gaussian policy's default 8 deg/s gives ``c = 1``).

    The residual means learn by CACLA (van Hasselt & Wiering 2007; :func:`cacla_update`):
    after a transition that did better than expected (``delta > 0``) every component's
    residual mean moves towards the increment done ``a_b + r``, as far as its span reaches,
    ``U_e += cacla_rate (clip(a_b + r - a_e) - clip(U_e x)) x``, and ``c^2 += sigma_rate
    ((r - U_b x)^2 / h_b^2 - c^2)`` for the chosen ``b``. (Were only the chosen row to learn,
    a component seldom chosen would never learn its residual, and the softmax would settle
    on a neighbour whose residual is pinned at its bound: the unit test's best change of
    -6 deg/s was learned as -4.) The softmax sees the residual as part of the world.
    Greedy: the most probable component (averaged weights) and its mean residual,
    ``a_b* + U_mean_b* x``.

    Why beside :class:`GaussianPolicy`: a linear mean cannot read the slip from the pooled
    features as nine linear scores can (docs/continuous.md), and a mean formed as the
    softmax's expected increment polarises onto the extreme increments; here the classifier
    that the paper's policy learns is kept as it is and only the last bit of precision is
    continuous."""

    Choice = SoftmaxPolicy

    def __init__(self, actions, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator):
        self.choice = self.Choice(actions, n_features, cfg, rng)
        self.actions = self.choice.actions
        self.limit = float(np.max(np.abs(self.actions)))
        gaps = np.diff(self.actions)
        self.below = -np.r_[0.0, gaps]                    # the residual's bounds: to the neighbours
        self.above = np.r_[gaps, 0.0]
        neighbours = (self.above > 0).astype(float) + (self.below < 0)
        self.half_gap = 0.5 * (self.above - self.below) / neighbours
        self.U = np.zeros((len(self.actions), n_features))
        self.U_mean = self.U.copy()
        self.log_c = math.log(cfg.sigma_init / 8.0)

    def _within(self, b: int, r: float) -> float:
        """``r`` kept between component ``b``'s neighbouring increments."""
        return min(max(float(r), self.below[b]), self.above[b])

    def distribution(self, x: np.ndarray) -> np.ndarray:
        """``[pi (A), U x (A), c]``: the components' probabilities, their residual means and
        the residuals' scale."""
        return np.concatenate([self.choice.distribution(x), self.U @ x, [math.exp(self.log_c)]])

    def sample(self, dist: np.ndarray, rng: np.random.Generator) -> tuple[int, float]:
        """A component from ``pi`` (one uniform draw), then its residual (one normal draw)."""
        A = len(self.actions)
        b = self.choice.sample(dist[:A], rng)
        return b, self._within(b, dist[A + b] + dist[2 * A] * self.half_gap[b] * rng.standard_normal())

    def greedy(self, x: np.ndarray) -> tuple[int, float]:
        b = self.choice.greedy(x)
        return b, self._within(b, self.U_mean[b] @ x)

    def increment(self, a) -> float:
        b, r = a
        return min(max(float(self.actions[b]) + float(r), -self.limit), self.limit)

    @staticmethod
    def action_of(value) -> tuple[int, float]:
        return int(value[0]), float(value[1])

    def update(self, x: np.ndarray, a, dist: np.ndarray, delta: float, cfg: ActorCriticConfig,
               mean_rate: float = 1.0) -> None:
        A = len(self.actions)
        b, r = a
        self.choice.update(x, b, dist[:A], delta, cfg, mean_rate)
        if delta > 0.0:
            # every component's residual towards the good increment, as far as its span reaches
            done = self.actions[b] + r
            means = np.clip(dist[A:2 * A], self.below, self.above)
            err = np.clip(done - self.actions, self.below, self.above) - means
            self.U += cfg.cacla_rate * np.outer(err, x)
            self.log_c = self._scale_step(b, err[b], float(dist[2 * A]), cfg)
        self.U_mean += mean_rate * (self.U - self.U_mean)

    def _scale_step(self, b: int, err: float, c: float, cfg: ActorCriticConfig) -> float:
        """The new ``log c``: ``c^2`` towards the chosen component's squared deviation over
        ``h_b^2`` (``err``: the good increment's residual less its mean), ``c`` kept in [0.25, 2]."""
        var = c * c + cfg.sigma_rate * ((err / self.half_gap[b]) ** 2 - c * c)
        return min(max(0.5 * math.log(max(var, 1e-12)), math.log(0.25)), math.log(2.0))

    def use_current_weights(self) -> None:
        self.choice.use_current_weights()
        self.U_mean = self.U.copy()

    def state_dict(self) -> dict:
        return {**self.choice.state_dict(), "U": self.U.copy(), "U_mean": self.U_mean.copy(), "log_c": self.log_c}

    def load_state_dict(self, s: dict) -> None:
        self.choice.load_state_dict(s)
        self.U = np.array(s["U"], float)
        self.U_mean = np.array(s["U_mean"], float)
        self.log_c = float(s["log_c"])


# The policies that ``actor_critic.policy`` may name; "module:Class" names one of yours.
POLICIES: dict[str, type[Policy]] = {"softmax": SoftmaxPolicy, "gaussian": GaussianPolicy,
                                     "softmax_gaussian": SoftmaxGaussianPolicy}
