"""The compiled actor-critic (the model: :mod:`pursuit.model.actor_critic`).

:func:`_softmax_kernel` equals :meth:`model.policies.SoftmaxPolicy.probabilities`
(eq. 8), :func:`_inverse_cdf` :func:`model.policies.inverse_cdf`,
:func:`_critic_update` :meth:`model.actor_critic.NaturalActorCritic.critic`,
:func:`_policy_update` :func:`model.policies.policy_update` (without forming
``psi``), :func:`_gaussian_update` :func:`model.policies.gaussian_update` and
:func:`_cacla_update` :func:`model.policies.cacla_update`, :func:`_scores` (``U x``) and
:func:`_residual_update` the residual of :class:`model.policies.SoftmaxGaussianPolicy`;
the tests compare each pair.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..model.actor_critic import NaturalActorCritic
from ..model.policies import GaussianPolicy, Policy, SoftmaxGaussianPolicy, SoftmaxPolicy
from . import say_once


@numba.njit(cache=True, nogil=True)
def _rows_dot(W, x, z):
    """``z = W x``, each row's sum taken in the order of ``j`` as a plain loop over one row
    would (the same bits), four rows at a time: four independent chains of additions
    instead of one, which the CPU overlaps. No fast-math: the order of the sums is kept."""
    A, n = W.shape
    b = 0
    while b + 4 <= A:
        s0, s1, s2, s3 = 0.0, 0.0, 0.0, 0.0
        for j in range(n):
            xj = x[j]
            s0 += W[b, j] * xj
            s1 += W[b + 1, j] * xj
            s2 += W[b + 2, j] * xj
            s3 += W[b + 3, j] * xj
        z[b], z[b + 1], z[b + 2], z[b + 3] = s0, s1, s2, s3
        b += 4
    for c in range(b, A):
        s = 0.0
        for j in range(n):
            s += W[c, j] * x[j]
        z[c] = s


@numba.njit(cache=True, nogil=True)
def _scores(W, x):
    """``W x``, a new array: the softmax's scores (eq. 7) and the residual's means ``U x``
    (the model: ``W @ x``, ``U @ x``)."""
    z = np.empty(W.shape[0])
    _rows_dot(W, x, z)
    return z


@numba.njit(cache=True, nogil=True)
def _softmax_kernel(W, x, T):
    """Eq. (8): ``softmax(W x / T)``, a new array. Equals
    :meth:`model.policies.SoftmaxPolicy.probabilities`."""
    A = W.shape[0]
    z = _scores(W, x)
    for b in range(A):
        z[b] = z[b] / T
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
    """The first index whose cumulative probability exceeds ``u * sum(pi)``. Equals
    :func:`model.policies.inverse_cdf`."""
    target = u * pi.sum()
    acc = 0.0
    for b in range(pi.shape[0]):
        acc += pi[b]
        if acc > target:
            return b
    return pi.shape[0] - 1


@numba.njit(cache=True, nogil=True)
def _critic_update(v, x, x_next, r, J, xi_J, gamma, alpha_v):
    """Average reward, TD error and critic step of Algorithm 3; returns ``(J, delta)``. Equals
    :meth:`model.actor_critic.NaturalActorCritic.critic`."""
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
    then ``W_mean`` moves towards ``W`` at ``mean_rate``. Equals
    :func:`model.policies.policy_update`.

    ``psi = g outer x`` with ``g = (onehot(a) - pi) / T``, so ``psi.w = g.(w x)`` and
    ``w += alpha_n psi (delta - psi.w)``.
    """
    A, n = W.shape
    wx = np.empty(A)
    _rows_dot(w, x, wx)
    dot = 0.0
    for b in range(A):
        g = ((1.0 if b == a else 0.0) - pi[b]) / T
        dot += g * wx[b]
    keep = 1.0 - alpha_p * decay
    for b in range(A):
        c = alpha_n * ((1.0 if b == a else 0.0) - pi[b]) / T * (delta - dot)
        for j in range(n):
            w[b, j] += c * x[j]
            W[b, j] = W[b, j] * keep + alpha_p * w[b, j]
            W_mean[b, j] += mean_rate * (W[b, j] - W_mean[b, j])


@numba.njit(cache=True, nogil=True)
def _gaussian_update(W, w, W_mean, x, a, mu, sigma, log_sigma, delta, alpha_n, alpha_p, decay, mean_rate,
                     lo, hi):
    """The natural-gradient and actor steps of one Gaussian axis, in place; returns the new
    ``log sigma``, kept in ``[lo, hi]``. Equals :func:`model.policies.gaussian_update`."""
    n = x.shape[0]
    eps = (a - mu) / sigma
    g = (eps * eps - 1.0) / math.sqrt(2.0)
    wx, xx = 0.0, 0.0
    for j in range(n):
        wx += w[j] * x[j]
        xx += x[j] * x[j]
    c = alpha_n * (delta - (eps * wx + g * w[n])) / max(1.0, (eps * eps * xx + g * g) / 2.0)
    keep = 1.0 - alpha_p * decay
    for j in range(n):
        w[j] += c * eps * x[j]
        W[0, j] = W[0, j] * keep + alpha_p * sigma * w[j]
        W_mean[0, j] += mean_rate * (W[0, j] - W_mean[0, j])
    w[n] += c * g
    return min(max(log_sigma + alpha_p * w[n] / math.sqrt(2.0), lo), hi)


@numba.njit(cache=True, nogil=True)
def _cacla_update(W, W_mean, x, a, mu, sigma, log_sigma, delta, rate, sigma_rate, decay, mean_rate, lo, hi):
    """CACLA's actor step of one Gaussian axis, in place; returns the new ``log sigma``. Equals
    :func:`model.policies.cacla_update`."""
    if delta > 0.0:
        keep = 1.0 - rate * decay
        c = rate * (a - mu)
        for j in range(x.shape[0]):
            W[0, j] = W[0, j] * keep + c * x[j]
        var = sigma * sigma + sigma_rate * ((a - mu) ** 2 - sigma * sigma)
        log_sigma = 0.5 * math.log(max(var, math.exp(2.0 * lo)))
    for j in range(x.shape[0]):
        W_mean[0, j] += mean_rate * (W[0, j] - W_mean[0, j])
    return min(max(log_sigma, lo), hi)


class CompiledGaussianPolicy(GaussianPolicy):
    """:class:`model.policies.GaussianPolicy` on kernels."""

    def update(self, x, a, dist, delta, cfg, mean_rate: float = 1.0) -> None:
        if self.mixture:                      # a softmax and an outer product: NumPy's speed
            return super().update(x, a, dist, delta, cfg, mean_rate)
        lo, hi = math.log(cfg.sigma_min), math.log(cfg.sigma_max)
        if cfg.gaussian_rule == "cacla":
            self.log_sigma = _cacla_update(self.W, self.W_mean, x, self.increment(a), float(dist[0]), float(dist[1]),
                                           self.log_sigma, delta, cfg.cacla_rate, cfg.sigma_rate, cfg.gaussian_decay,
                                           mean_rate, lo, hi)
            return
        self.log_sigma = _gaussian_update(self.W, self.w, self.W_mean, x, float(a), float(dist[0]), float(dist[1]),
                                          self.log_sigma, delta, cfg.alpha_n, cfg.alpha_p, cfg.gaussian_decay,
                                          mean_rate, lo, hi)


class CompiledPolicy(SoftmaxPolicy):
    """:class:`model.policies.SoftmaxPolicy` on the kernels."""

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        return _softmax_kernel(self.W, x, self.T)

    def sample(self, pi: np.ndarray, rng: np.random.Generator) -> int:
        return int(_inverse_cdf(pi, rng.random()))

    def update(self, x, a, pi, delta, cfg, mean_rate: float = 1.0) -> None:
        _policy_update(self.W, self.w, self.W_mean, x, a, pi, delta, self.T, cfg.alpha_n, cfg.alpha_p,
                       cfg.weight_decay, mean_rate)


@numba.njit(cache=True, nogil=True)
def _residual_update(U, U_mean, x, actions, below, above, means, b, r, delta, rate, mean_rate):
    """The residual means' CACLA step (every component towards the good increment ``a_b + r``,
    as far as its span reaches) and their running average, in place; returns the chosen
    component's error. Equals the residual part of
    :meth:`model.policies.SoftmaxGaussianPolicy.update`."""
    A, n = U.shape
    err_b = 0.0
    if delta > 0.0:
        done = actions[b] + r
        for e in range(A):
            err = min(max(done - actions[e], below[e]), above[e]) - min(max(means[e], below[e]), above[e])
            if e == b:
                err_b = err
            for j in range(n):
                U[e, j] += rate * (err * x[j])
    for e in range(A):
        for j in range(n):
            U_mean[e, j] += mean_rate * (U[e, j] - U_mean[e, j])
    return err_b


class CompiledSoftmaxGaussianPolicy(SoftmaxGaussianPolicy):
    """:class:`model.policies.SoftmaxGaussianPolicy` on the kernels (the softmax's, and the
    residual's :func:`_scores`, :func:`_residual_update`: no GIL held, so that runs
    stepped side by side in threads, ``pursuit train --seeds``, overlap)."""

    Choice = CompiledPolicy

    def distribution(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate((self.choice.distribution(x), _scores(self.U, x), [math.exp(self.log_c)]))

    def update(self, x, a, dist, delta, cfg, mean_rate: float = 1.0) -> None:
        A = len(self.actions)
        b, r = a
        self.choice.update(x, b, dist[:A], delta, cfg, mean_rate)
        err = _residual_update(self.U, self.U_mean, x, self.actions, self.below, self.above, dist[A:2 * A], b,
                               float(r), delta, cfg.cacla_rate, mean_rate)
        if delta > 0.0:
            self.log_c = self._scale_step(b, err, float(dist[2 * A]), cfg)


class CompiledActorCritic(NaturalActorCritic):
    """:class:`model.actor_critic.NaturalActorCritic` on the kernels."""

    POLICIES = {"softmax": CompiledPolicy, "gaussian": CompiledGaussianPolicy,
                "softmax_gaussian": CompiledSoftmaxGaussianPolicy}

    @classmethod
    def policy_class(cls, spec: str) -> type[Policy]:
        """The compiled twin of a built-in policy; a policy of yours as you wrote it (the run says so once)."""
        Policy = super().policy_class(spec)
        if spec not in cls.POLICIES:
            say_once(f"the compiled engine has no kernels for actor_critic.policy = {spec!r}: "
                     "it runs as written, in plain NumPy")
        return Policy

    def critic(self, x: np.ndarray, x_next: np.ndarray, r: float) -> float:
        c = self.cfg
        self.J, delta = _critic_update(self.v, x, x_next, r, self.J, c.xi_J, c.gamma, c.alpha_v)
        return delta
