"""Sparse coding: the dictionary, matching pursuit and online learning (paper §2.2.2-2.2.3).

The dictionary holds ``N`` unit-norm bases ``Phi_n`` as the rows of ``D``
(shape ``(N, dim)``). Each spatio-temporal patch ``x_i`` is approximated by
``x_hat_i = sum_n alpha_n^(i) Phi_n`` (eq. 2) with at most ``n_coefficients``
non-zero coefficients found by greedy matching pursuit [Mallat & Zhang 1993];
an atom may be picked twice, its coefficients add. The bases then take one
gradient step on the squared reconstruction error (eq. 3) and are renormalised.

Two implementations of matching pursuit sit side by side:

* :func:`matching_pursuit_reference`: the textbook loop on the residual,
  plain NumPy, one patch at a time (for tests).
* :func:`matching_pursuit`: all patches at once on the correlations, using
  the Gram matrix ``G = D D^T`` (``c = D x``; then ``k = argmax |c|``,
  ``alpha_k += c_k``, ``c -= G[k] c_k``), compiled with numba.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .config import ScaleConfig


@dataclass
class Code:
    """The sparse code of a batch of ``n`` patches over ``N`` bases.

    Attributes
    ----------
    coef : (n, N) array
        Coefficients ``alpha_n^(i)`` (dense, at most ``n_coefficients`` non-zero per row).
    index, value : (n, n_coefficients) arrays
        The atoms picked at each step and the coefficient added then.
    residual : (n, dim) array
        ``x_i - x_hat_i``.
    corr : (n, N) array or None
        Residual correlations ``D (x_i - x_hat_i)`` as matching pursuit leaves them.
    """

    coef: np.ndarray
    index: np.ndarray
    value: np.ndarray
    residual: np.ndarray
    corr: np.ndarray | None = None


_ABS = 0x7FFFFFFFFFFFFFFF  # clears the sign bit of a float64 seen as int64


@numba.njit(cache=True, fastmath=True)
def _argmax_abs(c):
    """First index of ``max |c|`` (as ``np.argmax(np.abs(c))``) for finite ``c``.

    Non-negative IEEE doubles order like their bit patterns as integers, and an
    integer max-reduction vectorises where a float one does not.
    """
    bits = c.view(np.int64)
    n = bits.shape[0]
    best = 0
    for j in range(n):
        best = max(best, bits[j] & _ABS)
    for j0 in range(0, n, 32):           # find the block first (vectorised), then the index
        j1 = min(j0 + 32, n)
        hit = False
        for j in range(j0, j1):
            hit |= (bits[j] & _ABS) == best
        if hit:
            for j in range(j0, j1):
                if bits[j] & _ABS == best:
                    return j
    return 0


@numba.njit(cache=True, fastmath=True)
def _mp_gram_kernel(corr, gram, n_coef, coef, index, value):
    n, N = corr.shape
    for i in range(n):
        c = corr[i]
        for s in range(n_coef):
            k = _argmax_abs(c)
            ck = c[k]
            coef[i, k] += ck
            index[i, s] = k
            value[i, s] = ck
            g = gram[k]
            for j in range(N):
                c[j] -= g[j] * ck


@numba.njit(cache=True)
def _residual_kernel(X, D, index, value, out):
    n, dim = X.shape
    n_coef = index.shape[1]
    for i in range(n):
        for d in range(dim):
            out[i, d] = X[i, d]
        for s in range(n_coef):
            k = index[i, s]
            v = value[i, s]
            for d in range(dim):
                out[i, d] -= v * D[k, d]


@numba.njit(cache=True, fastmath=True)
def _learn_kernel(D, G, corr, residual, M, index, value, rate, Us, Ts, slot, atoms):
    """Sparse gradient step on the bases and the exact low-rank update of their Gram matrix.

    Only the ``m`` atoms picked by matching pursuit (the set ``S``) move:
    ``Delta = rate * coef^T E``. Then
    ``G_raw = (D + Delta)(D + Delta)^T = G + U + U^T + V`` with
    ``U^T = Delta D^T = rate * coef^T R`` (``R = E D^T``, the residual correlations
    that matching pursuit leaves in ``corr``) and
    ``V = Delta Delta^T = rate^2 coef^T M coef`` (``M = E E^T``), both non-zero
    only on the rows (and columns) of ``S``. Renormalising the moved bases
    divides ``G_raw`` by ``s s^T``, ``s = sqrt(diag G_raw)`` (1 outside ``S``).

    Work arrays: ``Us`` (N, N), ``Ts`` (N, n), ``slot`` (N,) int filled with -1,
    ``atoms`` (N,) int. ``slot`` is left filled with -1.
    """
    n, dim = residual.shape
    N = D.shape[0]
    n_coef = index.shape[1]
    m = 0
    for i in range(n):
        for s in range(n_coef):
            k = index[i, s]
            if slot[k] < 0:
                slot[k] = m
                atoms[m] = k
                m += 1
    for r in range(m):
        Us[r, :] = 0.0
        Ts[r, :] = 0.0
    for i in range(n):                   # Delta, U^T and T = rate coef^T M, rows of S
        for s in range(n_coef):
            k = index[i, s]
            w = rate * value[i, s]
            Dk, Uk, Tk = D[k], Us[slot[k]], Ts[slot[k]]
            e, c, mm = residual[i], corr[i], M[i]
            for d in range(dim):
                Dk[d] += w * e[d]
            for j in range(N):
                Uk[j] += w * c[j]
            for j in range(n):
                Tk[j] += w * mm[j]
    TT = np.ascontiguousarray(Ts[:m].T)  # (n, m)
    Vs = np.zeros((m, m))                # V restricted to S x S
    for i in range(n):
        for s in range(n_coef):
            w = rate * value[i, s]
            Vk, t = Vs[slot[index[i, s]]], TT[i]
            for r in range(m):
                Vk[r] += w * t[r]
    for ra in range(m):                  # U^T + V / 2, so that G_raw = G + X + X^T
        Ua, Va = Us[ra], Vs[ra]
        for rb in range(m):
            Ua[atoms[rb]] += 0.5 * Va[rb]
    inv = np.ones(N)
    for r in range(m):
        a = atoms[r]
        inv[a] = 1.0 / np.sqrt(G[a, a] + 2.0 * Us[r, a])
    UT = np.ascontiguousarray(Us[:m].T)  # (N, m)
    for a in range(N):
        row = G[a]
        ra = slot[a]
        if ra >= 0:
            Ua = Us[ra]
            for b in range(N):
                row[b] += Ua[b]
        u = UT[a]
        for rb in range(m):
            b = atoms[rb]
            row[b] = (row[b] + u[rb]) * inv[b]
        if ra >= 0:
            f = inv[a]
            for b in range(N):
                row[b] *= f
    for r in range(m):
        a = atoms[r]
        Da = D[a]
        for d in range(dim):
            Da[d] *= inv[a]
        slot[a] = -1


def matching_pursuit(X: np.ndarray, D: np.ndarray, G: np.ndarray, n_coef: int) -> Code:
    """Greedy matching pursuit of every row of ``X`` (``(n, dim)``) over the rows of ``D``.

    ``G`` must be ``D @ D.T``. Returns a :class:`Code`. Unvalidated: the hot path.
    """
    n, N = X.shape[0], D.shape[0]
    corr = X @ D.T
    coef = np.zeros((n, N))
    index = np.zeros((n, n_coef), np.int64)
    value = np.zeros((n, n_coef))
    _mp_gram_kernel(corr, G, n_coef, coef, index, value)
    residual = np.empty_like(X)
    _residual_kernel(X, D, index, value, residual)
    return Code(coef, index, value, residual, corr)


def matching_pursuit_reference(X: np.ndarray, D: np.ndarray, n_coef: int) -> Code:
    """Plain matching pursuit on the residual, one patch at a time (no Gram matrix)."""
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


def random_dictionary(n_bases: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-norm bases drawn uniform in [-0.5, 0.5] and normalised (design.md §3)."""
    D = rng.random((n_bases, dim)) - 0.5
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def reconstruction_error(X: np.ndarray, code: Code) -> float:
    """Normalised squared error ``sum ||x - x_hat||^2 / sum ||x||^2`` (eq. 3, design.md §3).

    A batch with no energy (the window sees only a flat background) has nothing
    encoded: its error is defined as 1, the error of the empty code, so that
    looking away from the object is never rewarded.
    """
    energy = float(np.einsum("ij,ij->", X, X))
    if energy <= 1e-12:
        return 1.0
    return float(np.einsum("ij,ij->", code.residual, code.residual)) / energy


def pooled_features(code: Code) -> np.ndarray:
    """Eq. (4): mean over patches of the squared coefficients, ``(N,)``."""
    return np.einsum("ij,ij->j", code.coef, code.coef) / code.coef.shape[0]


class SparseCoder:
    """One scale's dictionary, encoded and learned online.

    The Gram matrix ``G = D D^T`` is updated exactly and incrementally after each
    learning step (:func:`_learn_kernel`) and recomputed from scratch every
    ``gram_refresh`` steps, which bounds the drift of rounding errors.

    Parameters
    ----------
    cfg : ScaleConfig
    rng : numpy.random.Generator
        Draws the initial bases.
    gram_refresh : int
        Learning steps between exact recomputations of ``G``.
    """

    def __init__(self, cfg: ScaleConfig, rng: np.random.Generator, gram_refresh: int = 1000):
        self.cfg = cfg
        self.gram_refresh = gram_refresh
        self.D = random_dictionary(cfg.n_bases, cfg.dim, rng)  # (N, dim), rows Phi_n
        self.G = self.D @ self.D.T                              # (N, N) Gram matrix
        self.steps = 0                                          # learning steps taken
        self._work = None                                       # buffers of _learn_kernel

    def encode(self, X: np.ndarray) -> Code:
        """Matching pursuit of the ``(n, dim)`` patches ``X``."""
        return matching_pursuit(X, self.D, self.G, self.cfg.n_coefficients)

    def learn(self, code: Code) -> None:
        """One gradient step on eq. (3): ``D += eta coef^T E / n``, then renormalise every basis."""
        n = code.coef.shape[0]
        E = code.residual
        if self._work is None or self._work[1].shape[1] != n:
            N = self.cfg.n_bases
            self._work = (np.empty((N, N)), np.empty((N, n)), np.full(N, -1, np.int64), np.empty(N, np.int64))
        _learn_kernel(self.D, self.G, code.corr, E, E @ E.T, code.index, code.value,
                      self.cfg.eta / n, *self._work)
        self.steps += 1
        if self.steps % self.gram_refresh == 0:
            self.refresh()

    def refresh(self) -> None:
        """Renormalise the bases exactly and recompute the Gram matrix."""
        self.D /= np.linalg.norm(self.D, axis=1, keepdims=True)
        self.G = self.D @ self.D.T

    def state_dict(self) -> dict:
        return {"D": self.D.copy(), "G": self.G.copy(), "steps": self.steps}

    def load_state_dict(self, s: dict) -> None:
        self.D = np.array(s["D"], float)
        self.G = np.array(s["G"], float)
        self.steps = int(s["steps"])


def learn_reference(D: np.ndarray, code: Code, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Plain NumPy learning step: ``D + eta coef^T E / n``, renormalised, and its Gram matrix."""
    n = code.coef.shape[0]
    D = D + (eta / n) * (code.coef.T @ code.residual)
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    return D, D @ D.T
