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

and two of the basis step:

* :func:`learn_reference`: the dense step ``D += eta coef^T E / n``,
  renormalisation and a recomputed ``G`` (for tests).
* :func:`learn_step`: only the picked atoms move, and ``G`` follows by an exact
  low-rank update (:func:`_learn_kernel`); :class:`SparseCoder` recomputes it
  from scratch every ``gram_refresh`` steps to bound rounding drift.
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


def index_bits(N: int) -> int:
    """Bits that hold an atom index in the argmax keys of :func:`_argmax_abs`."""
    return max(1, int(N).bit_length())


@numba.njit(cache=True, fastmath=True, nogil=True)
def _argmax_abs(bits, low):
    """Index of ``max |c|`` where ``bits`` is a float64 vector ``c`` viewed as int64.

    Non-negative IEEE doubles order like their bit patterns read as integers.
    The key of element ``j`` is ``|c_j|``'s bits with the ``low`` lowest mantissa
    bits replaced by ``2**low - 1 - j``, so one vectorised integer max-reduction
    finds the value and its first index at once. Two values that agree to
    ``2**(low - 52)`` (about 1e-13 for 288 bases) count as tied, and the lower
    index wins, as in ``np.argmax``.
    """
    top = (np.int64(1) << low) - 1
    hi = np.int64(0x7FFFFFFFFFFFFFFF) ^ top
    best = np.int64(-1)
    for j in range(bits.shape[0]):
        best = max(best, (bits[j] & hi) | (top - j))
    return top - (best & top)


@numba.njit(cache=True, fastmath=True, nogil=True)
def _mp_gram_kernel(corr, bits, low, gram, n_coef, coef, index, value):
    """Matching pursuit of every row on its correlations ``corr`` (modified in place)."""
    n, N = corr.shape
    for i in range(n):
        c, cb, ci = corr[i], bits[i], coef[i]
        for j in range(N):
            ci[j] = 0.0
        for s in range(n_coef):
            k = _argmax_abs(cb, low)
            ck = c[k]
            ci[k] += ck
            index[i, s] = k
            value[i, s] = ck
            g = gram[k]
            for j in range(N):
                c[j] -= g[j] * ck


@numba.njit(cache=True, fastmath=True, nogil=True)
def _residual_kernel(X, D, index, value, out):
    n, dim = X.shape
    n_coef = index.shape[1]
    for i in range(n):
        o, x = out[i], X[i]
        for d in range(dim):
            o[d] = x[d]
        for s in range(n_coef):
            v, Dk = value[i, s], D[index[i, s]]
            for d in range(dim):
                o[d] -= v * Dk[d]


@numba.njit(cache=True, fastmath=True, nogil=True)
def _learn_kernel(D, G, corr, residual, M, index, value, rate, U, T, TT, inv, slot, atoms):
    """Sparse gradient step on the bases and the exact low-rank update of their Gram matrix.

    Only the atoms picked by matching pursuit (the set ``S``, ``m`` of them) move:
    ``Delta = rate * coef^T E``. Then
    ``G_raw = (D + Delta)(D + Delta)^T = G + U + U^T`` with
    ``U = Delta D^T + Delta Delta^T / 2``, where
    ``Delta D^T = rate * coef^T R`` uses the residual correlations ``R = E D^T``
    that matching pursuit leaves in ``corr``, and
    ``Delta Delta^T = rate^2 coef^T M coef`` uses ``M = E E^T``; ``U`` is zero
    outside the rows of ``S``. Renormalising the moved bases divides ``G_raw``
    by ``s s^T``, ``s = sqrt(diag G_raw)`` (1 outside ``S``).

    Work arrays (N bases, n patches): ``U`` (N, N); ``T`` (N, n); ``TT`` (n, N);
    ``inv`` (N,); ``slot`` (N,) int filled with -1 (left so); ``atoms`` (N,) int.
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
    U[:, :] = 0.0
    T[:, :] = 0.0
    for i in range(n):                   # Delta, Delta D^T and T = rate coef^T M, on the rows of S
        e, c, mm = residual[i], corr[i], M[i]
        for s in range(n_coef):
            k = index[i, s]
            w = rate * value[i, s]
            Dk, Uk, Tk = D[k], U[k], T[k]
            for d in range(dim):
                Dk[d] += w * e[d]
            for j in range(N):
                Uk[j] += w * c[j]
            for j in range(n):
                Tk[j] += w * mm[j]
    for a in range(N):                   # TT = T^T, (n, N)
        for i in range(n):
            TT[i, a] = T[a, i]
    for i in range(n):                   # + Delta Delta^T / 2 = rate coef^T TT / 2
        t = TT[i]
        for s in range(n_coef):
            w = 0.5 * rate * value[i, s]
            Uk = U[index[i, s]]
            for j in range(N):
                Uk[j] += w * t[j]
    for a in range(N):
        inv[a] = 1.0
    for r in range(m):
        a = atoms[r]
        inv[a] = 1.0 / np.sqrt(G[a, a] + 2.0 * U[a, a])
    B = 16                               # G = (G + U + U^T) / (s s^T): upper triangle by tiles,
    for a0 in range(0, N, B):            # mirrored into the lower one
        for b0 in range(a0, N, B):
            for a in range(a0, min(a0 + B, N)):
                row, ua, fa = G[a], U[a], inv[a]
                for b in range(max(b0, a), min(b0 + B, N)):
                    v = (row[b] + ua[b] + U[b, a]) * (fa * inv[b])
                    row[b] = v
                    G[b, a] = v
    for r in range(m):
        a = atoms[r]
        Da = D[a]
        f = inv[a]
        for d in range(dim):
            Da[d] *= f
        slot[a] = -1


class Workspace:
    """Preallocated buffers of one coder's kernels (no allocation per step)."""

    def __init__(self, n: int, N: int, dim: int, n_coef: int):
        dtype = np.float64
        self.corr = np.empty((n, N), dtype)
        self.bits = self.corr.view(np.int64)
        self.low = index_bits(N)
        self.coef = np.empty((n, N), dtype)
        self.index = np.empty((n, n_coef), np.int64)
        self.value = np.empty((n, n_coef), dtype)
        self.residual = np.empty((n, dim), dtype)
        self.M = np.empty((n, n), dtype)
        self.learn = (np.empty((N, N), dtype), np.empty((N, n), dtype), np.empty((n, N), dtype),
                      np.empty(N, dtype), np.full(N, -1, np.int64), np.empty(N, np.int64))


def matching_pursuit(X: np.ndarray, D: np.ndarray, G: np.ndarray, n_coef: int,
                     work: Workspace | None = None) -> Code:
    """Greedy matching pursuit of every row of ``X`` (``(n, dim)``) over the rows of ``D``.

    ``G`` must be ``D @ D.T``; all arrays float64, C-contiguous. With a
    ``work`` space the returned arrays are its buffers, valid until its next use.
    Unvalidated: the hot path.
    """
    if work is None:
        work = Workspace(X.shape[0], D.shape[0], D.shape[1], n_coef)
    np.matmul(X, D.T, out=work.corr)
    _mp_gram_kernel(work.corr, work.bits, work.low, G, n_coef, work.coef, work.index, work.value)
    _residual_kernel(X, D, work.index, work.value, work.residual)
    return Code(work.coef, work.index, work.value, work.residual, work.corr)


def learn_step(D: np.ndarray, G: np.ndarray, code: Code, rate: float, work: Workspace) -> None:
    """In place: ``D += rate coef^T E``, renormalised, and ``G`` kept equal to ``D D^T``."""
    np.matmul(code.residual, code.residual.T, out=work.M)
    _learn_kernel(D, G, code.corr, code.residual, work.M, code.index, code.value,
                  float(rate), *work.learn)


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
    reference : bool
        Use the plain NumPy implementations (:func:`matching_pursuit_reference`,
        :func:`learn_reference`) instead of the compiled kernels.
    """

    def __init__(self, cfg: ScaleConfig, rng: np.random.Generator, gram_refresh: int = 1000,
                 reference: bool = False):
        self.cfg = cfg
        self.gram_refresh = gram_refresh
        self.reference = reference
        self.D = random_dictionary(cfg.n_bases, cfg.dim, rng)  # (N, dim), rows Phi_n
        self.G = self.D @ self.D.T                              # (N, N) Gram matrix
        self.steps = 0                                          # learning steps taken
        self.work = Workspace(cfg.n_patches, cfg.n_bases, cfg.dim, cfg.n_coefficients)

    def encode(self, X: np.ndarray) -> Code:
        """Matching pursuit of the ``(n, dim)`` patches ``X``; the code lives until the next call."""
        if self.reference:
            return matching_pursuit_reference(X, self.D, self.cfg.n_coefficients)
        return matching_pursuit(np.ascontiguousarray(X, np.float64), self.D, self.G,
                                self.cfg.n_coefficients, self.work)

    def learn(self, code: Code) -> None:
        """One gradient step on eq. (3): ``D += eta coef^T E / n``, then renormalise every basis."""
        if self.reference:
            self.D, self.G = learn_reference(self.D, code, self.cfg.eta)
            return
        learn_step(self.D, self.G, code, self.cfg.eta / code.coef.shape[0], self.work)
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
        self.D = np.array(s["D"], np.float64)
        self.G = np.array(s["G"], np.float64)
        self.steps = int(s["steps"])


def learn_reference(D: np.ndarray, code: Code, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Plain NumPy learning step: ``D + eta coef^T E / n``, renormalised, and its Gram matrix."""
    n = code.coef.shape[0]
    D = D + (eta / n) * (code.coef.T @ code.residual)
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    return D, D @ D.T
