"""Sparse coding of the spatio-temporal patches (paper §2.2.2-2.2.3, eqs. 2-4), plain NumPy.

The dictionary holds ``N`` unit-norm bases ``Phi_n`` as the rows of ``D``
(shape ``(N, dim)``). Each patch ``x_i`` is approximated by
``x_hat_i = sum_n alpha_n^(i) Phi_n`` (eq. 2) with at most ``n_coefficients``
non-zero coefficients found by greedy matching pursuit [Mallat & Zhang 1993]:
an atom may be picked twice, its coefficients add. The error of the batch is
``e = sum ||x - x_hat||^2 / sum ||x||^2`` (eq. 3, normalised by the patches'
energy); the bases take one gradient step on it and are renormalised (the
basis rule, replaceable: :data:`BASIS_RULES`). The features the actor-critic
sees are the mean squared coefficients of each basis (eq. 4).

This is the model as the paper writes it. The compiled engine
(:mod:`pursuit.engine.sparse`) computes the same functions on the Gram matrix
``G = D D^T``, in one kernel per scale; its tests compare the two.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config import ScaleConfig


@dataclass
class Code:
    """The sparse code of a batch of ``n`` patches over ``N`` bases.

    Attributes
    ----------
    coef : (n, N) array
        Coefficients ``alpha_n^(i)`` (dense, at most ``n_coefficients`` non-zero per row).
    index, value : (n, n_coefficients) arrays
        The atom picked at each step and the coefficient added then.
    residual : (n, dim) array
        ``x_i - x_hat_i``.
    corr : (n, N) array or None
        Residual correlations ``D (x_i - x_hat_i)`` (the compiled engine leaves them).
    """

    coef: np.ndarray
    index: np.ndarray
    value: np.ndarray
    residual: np.ndarray
    corr: np.ndarray | None = None


def random_dictionary(n_bases: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-norm bases drawn uniform in [-0.5, 0.5] and normalised (docs/design.md §3)."""
    D = rng.random((n_bases, dim)) - 0.5
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def matching_pursuit(X: np.ndarray, D: np.ndarray, n_coef: int) -> Code:
    """Eq. (2): greedy matching pursuit of every row of ``X`` (``(n, dim)``) over the rows
    of ``D``, on the residual, one patch at a time (the textbook loop)."""
    n, N = X.shape[0], D.shape[0]
    coef = np.zeros((n, N))
    index = np.zeros((n, n_coef), np.int64)
    value = np.zeros((n, n_coef))
    residual = np.array(X, dtype=float)
    for i in range(n):
        r = residual[i]
        for s in range(n_coef):
            c = D @ r
            k = int(np.argmax(np.abs(c)))
            coef[i, k] += c[k]
            index[i, s], value[i, s] = k, c[k]
            r -= c[k] * D[k]
    return Code(coef, index, value, residual)


def gram_pursuit(X: np.ndarray, D: np.ndarray, G: np.ndarray, n_coef: int) -> Code:
    """Eq. (2) on the correlations: ``c = D x``, then at each step ``k = argmax |c|``,
    ``alpha_k += c_k``, ``c -= c_k G[k]``. With ``G = D D^T`` this is :func:`matching_pursuit`
    (to rounding); with a ``G`` that lags the bases (``coding.gram_every``) its approximation,
    whose residual is still ``x`` less the code's reconstruction."""
    n, N = X.shape[0], D.shape[0]
    coef = np.zeros((n, N))
    index = np.zeros((n, n_coef), np.int64)
    value = np.zeros((n, n_coef))
    X = np.asarray(X, float)
    C = X @ D.T
    for i in range(n):
        c = C[i]
        for s in range(n_coef):
            k = int(np.argmax(np.abs(c)))
            ck = c[k]
            coef[i, k] += ck
            index[i, s], value[i, s] = k, ck
            c -= ck * G[k]
    return Code(coef, index, value, X - coef @ D)


def normalised_error(energy: float, err: float) -> float:
    """``err / energy``, and 1 for a batch with no energy (see :func:`reconstruction_error`)."""
    return err / energy if energy > 1e-12 else 1.0


def reconstruction_error(X: np.ndarray, code: Code) -> float:
    """Eq. (3), normalised: ``sum ||x - x_hat||^2 / sum ||x||^2`` (docs/design.md §3).

    A batch with no energy (the window sees only a flat background) has nothing
    encoded: its error is defined as 1, the error of the empty code, so that
    looking away from the object is never rewarded.
    """
    return normalised_error(float(np.einsum("ij,ij->", X, X)),
                            float(np.einsum("ij,ij->", code.residual, code.residual)))


def pooled_features(code: Code, X: np.ndarray | None = None) -> np.ndarray:
    """Eq. (4): mean over patches of the squared coefficients, ``(N,)``.

    Given the patches ``X``, pooled by energy instead: the sum divided by half the
    patches' energy ``sum ||x_i||^2 / 2`` (``ScaleConfig.pooling = "energy"``). For
    unit-norm patch pairs that is the number of patches, eq. (4) itself; with a
    contrast floor it weights each patch by its contrast and makes the features
    invariant to the window's overall contrast. No energy: zero features.
    """
    total = np.einsum("ij,ij->j", code.coef, code.coef)
    if X is None:
        return total / code.coef.shape[0]
    energy = float(np.einsum("ij,ij->", X, X))
    return total / (0.5 * energy) if energy > 1e-12 else np.zeros_like(total)


def gradient_step(D: np.ndarray, code: Code, eta: float) -> np.ndarray:
    """The basis rule of the paper: one gradient step on eq. (3),
    ``D + eta coef^T E / n``, then every basis renormalised."""
    n = code.coef.shape[0]
    D = D + (eta / n) * (code.coef.T @ code.residual)
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def reversed_in_time(B: np.ndarray) -> np.ndarray:
    """Bases (or patches) ``[p(k-1) | p(k)]`` with their two frames swapped, ``[p(k) | p(k-1)]``."""
    half = B.shape[1] // 2
    return np.concatenate([B[:, half:], B[:, :half]], axis=1)


def mirrored_step(D: np.ndarray, code: Code, eta: float) -> np.ndarray:
    """The gradient step of :func:`gradient_step` on a dictionary closed under time reversal:
    basis ``N/2 + i`` is basis ``i`` with its frames swapped (an odd ``N``'s last basis is free).

    A pair slipping by ``+s`` reversed is a pair slipping by ``-s``; with the mirrored bases
    matching pursuit encodes the two equally well, so the expected reconstruction error, the
    reward, is even in the slip: it cannot favour one sign of slip over the other (it can
    still favour a slip of either sign over none: docs/continuous.md). The step is
    the gradient's projection on such dictionaries: each basis and its mirror image take the
    mean of their two steps, then are renormalised. The first step makes a random
    dictionary mirrored."""
    n = code.coef.shape[0]
    D = D + (eta / n) * (code.coef.T @ code.residual)
    h = D.shape[0] // 2
    shared = D[:h] + reversed_in_time(D[h:2 * h])
    shared /= np.linalg.norm(shared, axis=1, keepdims=True)
    D[2 * h:] /= np.linalg.norm(D[2 * h:], axis=1, keepdims=True)     # an odd N's free basis
    D[:h], D[h:2 * h] = shared, reversed_in_time(shared)
    return D


# A basis rule: (D (N, dim), code, eta) -> the new D (unit-norm rows), plain NumPy. Named by
# ``coding.basis_rule``: a key of this table, or "module:function" for a rule of one's own.
BasisRule = Callable[[np.ndarray, Code, float], np.ndarray]
BASIS_RULES: dict[str, BasisRule] = {"gradient": gradient_step, "mirrored": mirrored_step}


class SparseCoder:
    """One scale's dictionary, encoded and learned online (plain NumPy, float64).

    Parameters
    ----------
    cfg : ScaleConfig
    rng : numpy.random.Generator
        Draws the initial bases.
    rule : BasisRule
        The basis step (:func:`gradient_step` unless ``coding.basis_rule`` names another).
    gram_every : int
        ``coding.gram_every``: 1 encodes by the textbook loop; ``n > 1`` by
        :func:`gram_pursuit` on a Gram matrix recomputed after every ``n``-th basis step.
    """

    def __init__(self, cfg: ScaleConfig, rng: np.random.Generator, rule: BasisRule = gradient_step,
                 gram_every: int = 1):
        self.cfg = cfg
        self.rule = rule
        self.gram_every = gram_every
        self.D = random_dictionary(cfg.n_bases, cfg.dim, rng)     # (N, dim), rows Phi_n
        self.G = self.D @ self.D.T if gram_every > 1 else None   # the lagging Gram matrix, if any
        self.steps = 0                                            # learning steps taken

    def encode(self, X: np.ndarray) -> Code:
        """Eq. (2) for the ``(n, dim)`` patches ``X``."""
        if self.G is not None:
            return gram_pursuit(X, self.D, self.G, self.cfg.n_coefficients)
        return matching_pursuit(X, self.D, self.cfg.n_coefficients)

    def summarise(self, X: np.ndarray, code: Code) -> tuple[np.ndarray, float]:
        """Pooled features ``f`` (eq. 4) and the normalised error ``e`` (eq. 3) of a code."""
        return (pooled_features(code, X if self.cfg.pooling == "energy" else None),
                reconstruction_error(X, code))

    def learn(self, code: Code) -> None:
        """The basis rule: by default a gradient step on eq. (3), bases renormalised."""
        self.D = self.rule(self.D, code, self.cfg.eta)
        self.steps += 1
        if self.G is not None and self.steps % self.gram_every == 0:
            self.G = self.D @ self.D.T

    def step(self, X: np.ndarray, learn: bool) -> tuple[np.ndarray, float]:
        """Encode, summarise and (if ``learn``) learn: ``(f, e)``. The bases learn only from
        finite features and error (the agent checks and stops)."""
        code = self.encode(X)
        f, e = self.summarise(X, code)
        if learn and np.isfinite(e) and np.all(np.isfinite(f)):
            self.learn(code)
        return f, e

    def state_dict(self) -> dict:
        # G = D D^T is stored for the compiled engine, which keeps it up to date instead; a lagging one as it is
        return {"D": self.D.copy(), "G": self.D @ self.D.T if self.G is None else self.G.copy(), "steps": self.steps}

    def load_state_dict(self, s: dict) -> None:
        self.D = np.array(s["D"], np.float64)
        self.steps = int(s["steps"])
        if self.G is not None:
            self.G = np.array(s["G"], np.float64)
