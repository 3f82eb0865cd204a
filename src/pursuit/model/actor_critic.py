"""Natural actor-critic with one softmax policy per eye axis (paper §2.3, eqs. 5-8), plain NumPy.

Bhatnagar et al. 2009, Algorithm 3, as the lab's reference code applies it.
With features ``x`` before the action, ``x'`` after it and reward ``r``::

    J     <- (1 - xi_J) J + xi_J r                 # average reward
    delta  = r - J + gamma v.x' - v.x              # TD error, critic V = v.x (eq. 6)
    v     <- v + alpha_v delta x                   # critic
    psi    = ((onehot(a) - pi) / T) outer x        # compatible features, per axis
    w     <- w + alpha_n (delta psi - psi (psi.w)) # natural gradient, per axis
    W     <- W (1 - alpha_p lambda) + alpha_p w    # actor, per axis

The policy of each axis is ``pi = softmax(W x / T)`` (eqs. 7-8); at test time
the greedy action ``argmax W x`` is taken, with ``W`` averaged over the recent
past (below). The compiled engine (:mod:`pursuit.engine.actor_critic`) runs the
same steps without forming ``psi``; its tests compare the two.

Averaged actor weights for the greedy policy (a documented addition)
--------------------------------------------------------------------
With constant learning rates the actor's weights never settle: they keep
moving around the policy the critic favours, and a model frozen at one
iteration is one draw from that motion (seed 0's snapshots at 800k-1M
tested between 2.20 and 3.54 deg/s pan). So each policy keeps a running
average ``W_mean`` of its weights (Polyak-Ruppert averaging; rate
``policy_average_rate`` but at least ``10 / updates``: an average over about
the last tenth of the run, and over at most 1/rate = 100,000 iterations by
default), and the greedy policy of test mode and of the Controller uses it.
Training is unchanged: the exploring policy, and every update, use ``W`` as
Algorithm 3 writes it. Measured on seeds 0-3 at 1M, 1,000 held-out test sequences each
(test seeds 0-4): 2.28 / 1.99 deg/s (mean over the seeds, pan / tilt) against
2.58 / 2.20 with ``W``. The rate was chosen on the training photographs (the
same protocol shown them): 1e-5 2.61 / 1.85, 2e-5 2.95 / 1.98, 5e-5 2.87 / 1.99,
1e-4 3.08 / 2.01, ``W`` 3.11 / 2.11.
"""

from __future__ import annotations

import numpy as np

from ..config import ActorCriticConfig


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max())
    return e / e.sum()


def inverse_cdf(pi: np.ndarray, u: float) -> int:
    """The first index whose cumulative probability exceeds ``u * sum(pi)``."""
    return min(int(np.searchsorted(np.cumsum(pi), u * pi.sum(), side="right")), len(pi) - 1)


def average_rate(rate: float, updates: int) -> float:
    """The rate of the running average of the actor weights after ``updates`` updates:
    ``rate``, but at least ``10 / updates`` (a memory of at most a tenth of the run so
    far) and at most 1; 1 (the current weights) when ``rate`` is 0."""
    if rate == 0.0:
        return 1.0
    return min(1.0, max(rate, 10.0 / updates))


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

    def sample(self, pi: np.ndarray, rng: np.random.Generator) -> int:
        """An action index drawn from ``pi`` (inverse CDF, one uniform draw)."""
        return inverse_cdf(pi, rng.random())

    def greedy(self, x: np.ndarray) -> int:
        """``argmax_a z_a`` (eq. 7) with the averaged weights: the test-time action."""
        return int(np.argmax(self.W_mean @ x))

    def update(self, x: np.ndarray, a: int, pi: np.ndarray, delta: float, cfg: ActorCriticConfig,
               mean_rate: float = 1.0) -> None:
        policy_update(self.W, self.w, self.W_mean, x, a, pi, delta, cfg, mean_rate)


class NaturalActorCritic:
    """Shared linear critic, one :class:`SoftmaxPolicy` per axis (pan, tilt)."""

    Policy = SoftmaxPolicy

    def __init__(self, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.v = rng.uniform(-cfg.critic_init, cfg.critic_init, n_features)   # critic weights
        self.J = 0.0                                                           # average reward
        self.updates = 0                                                       # transitions learned from
        self.policies = [self.Policy(cfg.pan_actions, n_features, cfg, rng),
                         self.Policy(cfg.tilt_actions, n_features, cfg, rng)]

    def value(self, x: np.ndarray) -> float:
        """Eq. (6)."""
        return float(self.v @ x)

    def critic(self, x: np.ndarray, x_next: np.ndarray, r: float) -> float:
        """Average reward, TD error (eq. 5 with the critic of eq. 6) and critic step; the TD error."""
        c = self.cfg
        self.J = (1.0 - c.xi_J) * self.J + c.xi_J * r
        delta = r - self.J + c.gamma * float(self.v @ x_next) - float(self.v @ x)
        self.v += c.alpha_v * delta * x
        return delta

    def update(self, x: np.ndarray, actions, probs, r: float, x_next: np.ndarray) -> float:
        """One step of Algorithm 3 on the transition ``(x, a, r, x')``; returns the TD error."""
        c = self.cfg
        delta = self.critic(x, x_next, float(r))
        self.updates += 1
        mean_rate = average_rate(c.policy_average_rate, self.updates)
        for policy, a, pi in zip(self.policies, actions, probs):
            policy.update(x, a, pi, delta, c, mean_rate)
        return delta

    def state_dict(self) -> dict:
        s = {"v": self.v.copy(), "J": self.J, "updates": self.updates}
        for name, p in zip(("pan", "tilt"), self.policies):
            s[f"W_{name}"] = p.W.copy()
            s[f"w_{name}"] = p.w.copy()
            s[f"W_mean_{name}"] = p.W_mean.copy()
        return s

    def load_state_dict(self, s: dict) -> None:
        self.v = np.array(s["v"], float)
        self.J = float(s["J"])
        # models saved before the averaged weights existed: their greedy policy used W, and
        # the average starts afresh when such a run resumes
        self.updates = int(s.get("updates", 0))
        for name, p in zip(("pan", "tilt"), self.policies):
            p.W = np.array(s[f"W_{name}"], float)
            p.w = np.array(s[f"w_{name}"], float)
            p.W_mean = np.array(s.get(f"W_mean_{name}", p.W), float)
