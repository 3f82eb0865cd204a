"""Natural actor-critic with one softmax policy per eye axis (paper §2.3, design.md §4).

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
past (below).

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

import numba
import numpy as np

from .config import ActorCriticConfig


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max())
    return e / e.sum()


@numba.njit(cache=True, nogil=True)
def _softmax_kernel(W, x, T):
    """Eq. (8): ``softmax(W x / T)``, a new array."""
    A, n = W.shape
    z = np.empty(A)
    for b in range(A):
        s = 0.0
        for j in range(n):
            s += W[b, j] * x[j]
        z[b] = s / T
    zmax = z.max()
    total = 0.0
    for b in range(A):
        z[b] = np.exp(z[b] - zmax)
        total += z[b]
    for b in range(A):
        z[b] /= total
    return z


@numba.njit(cache=True, nogil=True)
def _inverse_cdf(pi, u):
    """The first index whose cumulative probability exceeds ``u * sum(pi)``."""
    target = u * pi.sum()
    acc = 0.0
    for b in range(pi.shape[0]):
        acc += pi[b]
        if acc > target:
            return b
    return pi.shape[0] - 1


def sample(pi: np.ndarray, rng: np.random.Generator) -> int:
    """Draw an action index from the probabilities ``pi`` (inverse CDF, one uniform draw)."""
    return int(_inverse_cdf(pi, rng.random()))


def sample_reference(pi: np.ndarray, u: float) -> int:
    """Plain NumPy :func:`sample` for a given uniform ``u`` (for tests)."""
    return min(int(np.searchsorted(np.cumsum(pi), u * pi.sum(), side="right")), len(pi) - 1)


@numba.njit(cache=True, nogil=True)
def _critic_update(v, x, x_next, r, J, xi_J, gamma, alpha_v):
    """Average reward, TD error and critic step of Algorithm 3; returns ``(J, delta)``."""
    J = (1.0 - xi_J) * J + xi_J * r
    vx, vxn = 0.0, 0.0
    for j in range(x.shape[0]):
        vx += v[j] * x[j]
        vxn += v[j] * x_next[j]
    delta = r - J + gamma * vxn - vx
    for j in range(x.shape[0]):
        v[j] += alpha_v * delta * x[j]
    return J, delta


@numba.njit(cache=True, nogil=True)
def _policy_update(W, w, W_mean, x, a, pi, delta, T, alpha_n, alpha_p, decay, mean_rate):
    """The natural-gradient and actor steps of one axis, in place, without forming ``psi``;
    then ``W_mean`` moves towards ``W`` at ``mean_rate``.

    ``psi = g outer x`` with ``g = (onehot(a) - pi) / T``, so ``psi.w = g.(w x)`` and
    ``w += alpha_n psi (delta - psi.w)``.
    """
    A, n = W.shape
    dot = 0.0
    for b in range(A):
        g = ((1.0 if b == a else 0.0) - pi[b]) / T
        s = 0.0
        for j in range(n):
            s += w[b, j] * x[j]
        dot += g * s
    keep = 1.0 - alpha_p * decay
    for b in range(A):
        c = alpha_n * ((1.0 if b == a else 0.0) - pi[b]) / T * (delta - dot)
        for j in range(n):
            w[b, j] += c * x[j]
            W[b, j] = W[b, j] * keep + alpha_p * w[b, j]
            W_mean[b, j] += mean_rate * (W[b, j] - W_mean[b, j])


def policy_update_reference(W, w, W_mean, x, a, pi, delta, cfg: ActorCriticConfig, mean_rate: float) -> None:
    """The same step written as in Algorithm 3, with the compatible features ``psi`` formed."""
    psi = np.outer(-pi / cfg.temperature, x)
    psi[a] += x / cfg.temperature
    w += cfg.alpha_n * (delta * psi - psi * float(np.vdot(psi, w)))
    W *= 1.0 - cfg.alpha_p * cfg.weight_decay
    W += cfg.alpha_p * w
    W_mean += mean_rate * (W - W_mean)


def average_rate(rate: float, updates: int) -> float:
    """The rate of the running average of the actor weights after ``updates`` updates:
    ``rate``, but at least ``10 / updates`` (a memory of at most a tenth of the run so
    far) and at most 1; 1 (the current weights) when ``rate`` is 0."""
    if rate == 0.0:
        return 1.0
    return min(1.0, max(rate, 10.0 / updates))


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
        """Eq. (8)."""
        return _softmax_kernel(self.W, x, self.T)

    def greedy(self, x: np.ndarray) -> int:
        """``argmax_a z_a`` (eq. 7) with the averaged weights: the test-time action."""
        return int(np.argmax(self.W_mean @ x))

    def update(self, x: np.ndarray, a: int, pi: np.ndarray, delta: float, cfg: ActorCriticConfig,
               mean_rate: float = 1.0) -> None:
        _policy_update(self.W, self.w, self.W_mean, x, a, pi, delta, self.T, cfg.alpha_n, cfg.alpha_p,
                       cfg.weight_decay, mean_rate)


class NaturalActorCritic:
    """Shared linear critic, one :class:`SoftmaxPolicy` per axis (pan, tilt)."""

    def __init__(self, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.v = rng.uniform(-cfg.critic_init, cfg.critic_init, n_features)   # critic weights
        self.J = 0.0                                                           # average reward
        self.updates = 0                                                       # transitions learned from
        self.policies = [SoftmaxPolicy(cfg.pan_actions, n_features, cfg, rng),
                         SoftmaxPolicy(cfg.tilt_actions, n_features, cfg, rng)]

    def value(self, x: np.ndarray) -> float:
        """Eq. (6)."""
        return float(self.v @ x)

    def update(self, x: np.ndarray, actions, probs, r: float, x_next: np.ndarray) -> float:
        """One step of Algorithm 3 on the transition ``(x, a, r, x')``; returns the TD error."""
        c = self.cfg
        self.J, delta = _critic_update(self.v, x, x_next, float(r), self.J, c.xi_J, c.gamma, c.alpha_v)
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
