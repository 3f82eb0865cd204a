"""The compiled sparse coder: the model's eqs. 2-4 on the Gram matrix, one kernel per scale.

:class:`CompiledSparseCoder` is :class:`pursuit.model.sparse.SparseCoder` run fast;
each kernel names the model function it computes, and the tests compare them:

* :func:`matching_pursuit` (kernel :func:`_mp_gram_kernel`) equals
  :func:`model.sparse.matching_pursuit`: on the correlations, with ``G = D D^T``
  (``c = D x``; then ``k = argmax |c|``, ``alpha_k += c_k``, ``c -= G[k] c_k``);
* :func:`summarise` (:func:`_summary_kernel`) equals :func:`model.sparse.pooled_features`
  and :func:`model.sparse.reconstruction_error`, from the picked atoms alone;
* :func:`learn_step` (:func:`_learn_kernel`) equals :func:`model.sparse.gradient_step`:
  only the picked atoms move, and ``G`` follows by an exact low-rank update;
  :class:`CompiledSparseCoder` recomputes it every ``gram_refresh`` steps to bound
  rounding drift. The low-rank update costs ``n^2`` in the ``n`` patches (``E E^T``);
  for a scale with many patches (``coding.gram_update``, :func:`recomputes`)
  :func:`_move_kernel` moves the atoms and :func:`_gram_kernel` recomputes ``G = D D^T``,
  one symmetric product whatever ``n``.

The kernels run in float32 or float64 (``coding.precision``).
:meth:`CompiledSparseCoder.step` does a scale's whole iteration (correlations,
pursuit, features, error, basis step) in one compiled call (the engine's agent runs
two scales at once in two threads: :func:`pursuit.engine.agent._code_pair_kernel`).
A basis rule other than the gradient step (``coding.basis_rule``) has no kernel: the
encoding stays compiled, the rule runs as the model writes it, and ``G`` is
recomputed after it.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numba.extending import get_cython_function_address, intrinsic
import scipy.linalg.cython_blas  # noqa: F401  numba's np.dot calls this BLAS: load it now, so that
                                 # threadpool_limits (training) sees and limits it too

from ..config import ScaleConfig
from ..model.sparse import Code, SparseCoder, gradient_step, normalised_error, random_dictionary
from . import say_once


def argmax_keys(dtype, N: int) -> tuple[int, int, int]:
    """``(mask, shift, top)`` of the argmax keys of :func:`_argmax_abs` for ``N`` values of ``dtype``.

    float64: the key is ``|c_j|``'s bits with the lowest ``b`` mantissa bits
    (``b`` = the bits of an index) replaced by ``top - j``: values that agree to
    ``2**(b - 52)`` (about 1e-13 for 288 bases) count as tied. float32: the 31
    bits of ``|c_j|`` go above a 32-bit ``top - j``, so the key is exact.
    """
    if np.dtype(dtype) == np.float32:
        return 0x7FFFFFFF, 32, 0xFFFFFFFF
    top = (1 << max(1, int(N).bit_length())) - 1
    return 0x7FFFFFFFFFFFFFFF ^ top, 0, top


@numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")
def _argmax_abs(bits, mask, shift, top):
    """Index of ``max |c|`` where ``bits`` is the vector ``c`` viewed as integers of its width.

    Non-negative IEEE floats order like their bit patterns read as integers, so
    one vectorised integer max-reduction over the keys
    ``((bits_j & mask) << shift) | (top - j)`` (:func:`argmax_keys`) finds the
    value and its first index at once: on a tie the lower index wins, as in
    ``np.argmax``.
    """
    best = np.int64(-1)
    for j in range(bits.shape[0]):
        best = max(best, ((np.int64(bits[j]) & mask) << shift) | (top - j))
    return top - (best & top)


@intrinsic
def _float_bits(typingctx, x):
    """The IEEE bit pattern of a float32 (float64) scalar as an int32 (int64)."""
    if x == types.float32:
        rt = types.int32
    elif x == types.float64:
        rt = types.int64
    else:
        return None

    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], context.get_value_type(sig.return_type))

    return rt(x), codegen


@numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")
def _mp_gram_kernel(corr, bits, keys, gram, n_coef, coef, index, value, dense):
    """Matching pursuit of every row on its correlations ``corr`` (modified in place): with
    ``corr = X D^T`` on entry, :func:`model.sparse.matching_pursuit` (eq. 2).

    The pass that subtracts the picked atom's Gram row also finds the next
    argmax (the keys of :func:`_argmax_abs`, ``keys = [mask, shift, top]``), so
    each step reads ``c`` once. Each step waits for the previous one's argmax,
    so the patches go two at a time through one loop, which keeps the core busy
    while one of them waits (measured 60 -> 50 us for 81 patches); each patch's
    arithmetic is the same as alone. The dense coefficients ``coef`` are written
    only if ``dense`` (the training step needs ``index`` and ``value`` alone).
    """
    mask, shift, top = keys[0], keys[1], keys[2]
    n, N = corr.shape
    for i in range(0, n - 1, 2):
        c, d = corr[i], corr[i + 1]
        k = _argmax_abs(bits[i], mask, shift, top)
        l = _argmax_abs(bits[i + 1], mask, shift, top)
        for s in range(n_coef):
            ck, dl = c[k], d[l]
            index[i, s], value[i, s] = k, ck
            index[i + 1, s], value[i + 1, s] = l, dl
            g, h = gram[k], gram[l]
            best, best2 = np.int64(-1), np.int64(-1)
            for j in range(N):
                v = c[j] - g[j] * ck
                c[j] = v
                best = max(best, ((np.int64(_float_bits(v)) & mask) << shift) | (top - j))
                u = d[j] - h[j] * dl
                d[j] = u
                best2 = max(best2, ((np.int64(_float_bits(u)) & mask) << shift) | (top - j))
            k, l = top - (best & top), top - (best2 & top)
    if n % 2:
        i = n - 1
        c = corr[i]
        k = _argmax_abs(bits[i], mask, shift, top)
        for s in range(n_coef):
            ck = c[k]
            index[i, s], value[i, s] = k, ck
            g = gram[k]
            best = np.int64(-1)
            for j in range(N):
                v = c[j] - g[j] * ck
                c[j] = v
                best = max(best, ((np.int64(_float_bits(v)) & mask) << shift) | (top - j))
            k = top - (best & top)
    if dense:                            # an atom picked twice: its values add, in pick order
        for i in range(n):
            ci = coef[i]
            for j in range(N):
                ci[j] = 0.0
            for s in range(n_coef):
                ci[index[i, s]] += value[i, s]


@numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")
def _residual_kernel(X, D, index, value, out):
    """``out = X - coef D`` from the picked atoms: the residual of :func:`model.sparse.matching_pursuit`."""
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


@numba.njit(cache=True, fastmath=True, nogil=True, error_model="numpy")
def _summary_kernel(X, index, value, residual, f, energy_pooling, c):
    """Pooled features (eq. 4, or by energy: :func:`model.sparse.pooled_features`) into ``f`` (float64) and
    the energies ``(sum ||x||^2, sum ||r||^2)``, from the picked atoms and their values (no
    dense coefficients to write and read): each patch's coefficients are summed in ``c``
    (zeros, left so) in the order matching pursuit picked them, and each atom's square is
    added once."""
    n, n_coef = index.shape
    N = f.shape[0]
    f[:] = 0.0
    energy, err = 0.0, 0.0
    for i in range(n):
        for s in range(n_coef):
            c[index[i, s]] += value[i, s]
        for s in range(n_coef):
            k = index[i, s]
            ck = c[k]
            if ck != 0.0:                         # each atom once: its sum is then zeroed
                f[k] += np.float64(ck) * np.float64(ck)
                c[k] = 0.0
        x, r = X[i], residual[i]
        for d in range(x.shape[0]):
            energy += np.float64(x[d]) * np.float64(x[d])
            err += np.float64(r[d]) * np.float64(r[d])
    norm = n if not energy_pooling else (0.5 * energy if energy > 1e-12 else np.inf)
    for j in range(N):
        f[j] /= norm
    return energy, err


@numba.njit(cache=True, nogil=True)
def _picked(index, slot, atoms):
    """The set ``S`` of the atoms matching pursuit picked: each once, in the order of its first
    pick, into ``atoms``, with its place in ``slot`` (-1 elsewhere on entry); returns ``m = |S|``."""
    m = 0
    for i in range(index.shape[0]):
        for s in range(index.shape[1]):
            k = index[i, s]
            if slot[k] < 0:
                slot[k] = m
                atoms[m] = k
                m += 1
    return m


# fast-math without reassociation or FMA contraction: LLVM may then transform the loops differently
# where the kernel is inlined (the one-call step, the two-thread pair) and where it is called alone,
# and the paths must agree bit for bit; measured as fast as full fast-math here
@numba.njit(cache=True, fastmath={"nsz", "arcp", "ninf", "nnan"}, nogil=True, error_model="numpy")
def _learn_kernel(D, G, corr, residual, M, index, value, rate, U, T, inv, slot, atoms):
    """Sparse gradient step on the bases and the exact low-rank update of their Gram matrix:
    :func:`model.sparse.gradient_step` (eq. 3), and ``G = D D^T`` kept.

    Only the atoms picked by matching pursuit (the set ``S``, ``m`` of them) move:
    ``Delta = rate * coef^T E``. Then
    ``G_raw = (D + Delta)(D + Delta)^T = G + U + U^T`` with
    ``U = Delta D^T + Delta Delta^T / 2 = rate coef^T Y``, where
    ``Y = R + rate M coef / 2`` uses the residual correlations ``R = E D^T``
    that matching pursuit leaves in ``corr`` (``Y`` is built in place there) and
    ``M = E E^T``; ``U`` is zero outside the rows of ``S``. Renormalising the moved
    bases divides ``G_raw`` by ``s s^T``, ``s = sqrt(diag G_raw)`` (1 outside ``S``).

    Work arrays (N bases, n patches): ``U`` (N, N), zero on entry and left so;
    ``T`` (N, n); ``inv`` (N,); ``slot`` (N,) int filled with -1 (left so);
    ``atoms`` (N,) int.
    """
    n, dim = residual.shape
    N = D.shape[0]
    n_coef = index.shape[1]
    m = _picked(index, slot, atoms)
    for r in range(m):
        T[atoms[r], :] = 0.0
    for i in range(n):                   # Delta and T = rate coef^T M, on the rows of S
        e, mm = residual[i], M[i]
        for s in range(n_coef):
            k = index[i, s]
            w = rate * value[i, s]
            Dk, Tk = D[k], T[k]
            for d in range(dim):
                Dk[d] += w * e[d]
            for j in range(n):
                Tk[j] += w * mm[j]
    for i in range(n):                   # Y = R + T^T / 2 (T^T = rate M coef, M symmetric), in
        y = corr[i]                      # place, row by row: the writes stay in one row, the
        for r in range(m):               # reads of T's column i are few and cached
            a = atoms[r]
            y[a] += 0.5 * T[a, i]
    for i in range(n):                   # U = rate coef^T Y
        y = corr[i]
        for s in range(n_coef):
            w = rate * value[i, s]
            Uk = U[index[i, s]]
            for j in range(N):
                Uk[j] += w * y[j]
    for a in range(N):
        inv[a] = 1.0
    for r in range(m):
        a = atoms[r]
        inv[a] = 1.0 / np.sqrt(G[a, a] + 2.0 * U[a, a])
    B = 16                               # U <- U + U^T, by tiles of the upper triangle
    for a0 in range(0, N, B):
        for b0 in range(a0, N, B):
            for a in range(a0, min(a0 + B, N)):
                ua = U[a]
                for b in range(max(b0, a), min(b0 + B, N)):
                    v = ua[b] + U[b, a]
                    ua[b] = v
                    U[b, a] = v
    for a in range(N):                   # G = (G + U) / (s s^T), whole rows; U zeroed
        row, ua, fa = G[a], U[a], inv[a]
        for b in range(N):
            row[b] = (row[b] + ua[b]) * (fa * inv[b])
            ua[b] = 0.0
    for r in range(m):
        a = atoms[r]
        Da = D[a]
        f = inv[a]
        for d in range(dim):
            Da[d] *= f
        slot[a] = -1


@numba.njit(cache=True, fastmath={"nsz", "arcp", "ninf", "nnan"}, nogil=True, error_model="numpy")
def _move_kernel(D, residual, index, value, rate, slot, atoms):
    """The sparse gradient step of :func:`model.sparse.gradient_step` (eq. 3) alone: the picked
    atoms move by ``rate * coef^T E`` (the additions in :func:`_learn_kernel`'s order) and are
    renormalised by their norms summed in float64; the caller recomputes ``G``. Work arrays as
    :func:`_learn_kernel`'s ``slot`` (filled with -1, left so) and ``atoms``."""
    n, dim = residual.shape
    n_coef = index.shape[1]
    m = _picked(index, slot, atoms)
    for i in range(n):
        e = residual[i]
        for s in range(n_coef):
            k = index[i, s]
            w = rate * value[i, s]
            Dk = D[k]
            for d in range(dim):
                Dk[d] += w * e[d]
    for r in range(m):
        a = atoms[r]
        Da = D[a]
        ss = 0.0
        for d in range(dim):
            ss += np.float64(Da[d]) * np.float64(Da[d])
        f = 1.0 / np.sqrt(ss)
        for d in range(dim):
            Da[d] *= f
        slot[a] = -1


# SciPy's BLAS ?syrk (C = alpha A^T A + beta C, one triangle) by address: the kernels take it as an
# argument, so that their cached machine code holds no address of this process
SYRK = {np.dtype(np.float32): get_cython_function_address("scipy.linalg.cython_blas", "ssyrk"),
        np.dtype(np.float64): get_cython_function_address("scipy.linalg.cython_blas", "dsyrk")}


@intrinsic
def _call_blas10(typingctx, address, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9):
    """Call the BLAS routine at ``address`` with ten pointer arguments (Fortran's by-reference ABI)."""
    args = (a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
    if not all(isinstance(t, types.Integer) for t in (address, *args)):
        return None

    def codegen(context, builder, sig, llargs):
        from llvmlite import ir

        ptr = ir.IntType(8).as_pointer()
        fn = builder.inttoptr(llargs[0], ir.FunctionType(ir.VoidType(), [ptr] * 10).as_pointer())
        builder.call(fn, [builder.inttoptr(a, ptr) for a in llargs[1:]])
        return context.get_dummy_value()

    return types.void(address, *args), codegen


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gram_kernel(D, G, syrk):
    """``G = D D^T`` by one symmetric rank-k product (``syrk``: :data:`SYRK` of the dtype; half a
    general product's arithmetic), its lower triangle mirrored into the upper one by tiles."""
    N, dim = D.shape
    # row-major D is the column-major (dim, N) matrix A: A^T A = D D^T, its upper triangle in
    # column-major order the lower one of row-major G
    sizes = np.array([N, dim], np.int32)
    scalars = np.array([1.0, 0.0], D.dtype)
    flags = np.array([ord("U"), ord("T")], np.uint8)
    _call_blas10(syrk, flags.ctypes.data, flags[1:].ctypes.data, sizes.ctypes.data, sizes[1:].ctypes.data,
                 scalars.ctypes.data, D.ctypes.data, sizes[1:].ctypes.data, scalars[1:].ctypes.data,
                 G.ctypes.data, sizes.ctypes.data)
    B = 16
    for a0 in range(0, N, B):
        for b0 in range(a0, N, B):
            for a in range(a0, min(a0 + B, N)):
                ga = G[a]
                for b in range(max(b0, a + 1), min(b0 + B, N)):
                    ga[b] = G[b, a]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _all_finite(features, energy, err):
    """Strict IEEE (no fastmath, which may assume away NaN)."""
    if not (np.isfinite(energy) and np.isfinite(err)):
        return False
    for j in range(features.shape[0]):
        if not np.isfinite(features[j]):
            return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _encode_kernel(X, D, G, n_coef, corr, bits, keys, coef, index, value, residual, features,
                   energy_pooling, atom_coef):
    """Matching pursuit on the correlations ``corr = X D^T`` already computed, the residual,
    the pooled features and the energies, in one call (no GIL between the parts), without
    the dense coefficients (``atom_coef``: :func:`_summary_kernel`'s zeroed work vector).
    Returns ``(energy, error energy, all finite)``."""
    _mp_gram_kernel(corr, bits, keys, G, n_coef, coef, index, value, False)
    _residual_kernel(X, D, index, value, residual)
    energy, err = _summary_kernel(X, index, value, residual, features, energy_pooling, atom_coef)
    return energy, err, _all_finite(features, energy, err)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def code_kernel(X, D, G, n_coef, energy_pooling, learn, syrk, gram, rate, corr, bits, keys, coef, index, value,
                residual, features, atom_coef, M, U, T, inv, slot, atoms):
    """One scale's whole iteration in one call, so that two scales in two threads never wait
    for the GIL: correlations, :func:`_encode_kernel`, then, if ``learn`` and everything is
    finite, the basis step (with ``G`` recomputed by the BLAS routine at ``syrk`` if that is not 0
    and ``gram`` (``coding.gram_every``: else ``G`` is left to lag), else the low-rank update).
    Returns ``(energy, error energy, learned)``."""
    np.dot(X, D.T, corr)
    energy, err, finite = _encode_kernel(X, D, G, n_coef, corr, bits, keys, coef, index, value,
                                         residual, features, energy_pooling, atom_coef)
    if not (learn and finite):
        return energy, err, False
    if syrk:
        _move_kernel(D, residual, index, value, rate, slot, atoms)
        if gram:
            _gram_kernel(D, G, syrk)
        return energy, err, True
    np.dot(residual, residual.T, M)
    _learn_kernel(D, G, corr, residual, M, index, value, rate, U, T, inv, slot, atoms)
    return energy, err, True


def recomputes(scale: ScaleConfig, gram_update: str = "auto") -> bool:
    """Whether a scale's basis step recomputes ``G = D D^T`` (``coding.gram_update``): 'auto'
    where the scale has more patches than half its bases, where the low-rank update's
    ``E E^T`` (``n^2`` entries) and its sums over the patches cost more than the product."""
    if gram_update == "auto":
        return 2 * scale.n_patches > scale.n_bases
    return gram_update == "recompute"


class Workspace:
    """Preallocated buffers of one coder's kernels (no allocation per step), in ``dtype``.
    ``low_rank=False``: none of the low-rank update's (its ``M``, ``U``, ``T`` are then 1 x 1)."""

    def __init__(self, n: int, N: int, dim: int, n_coef: int, dtype=np.float64, low_rank: bool = True):
        self.dtype = dtype = np.dtype(dtype)
        self.corr = np.empty((n, N), dtype)
        self.bits = self.corr.view(np.int64 if dtype == np.float64 else np.int32)
        self.keys = np.array(argmax_keys(dtype, N), np.int64)
        self.coef = np.empty((n, N), dtype)
        self.index = np.empty((n, n_coef), np.int64)
        self.value = np.empty((n, n_coef), dtype)
        self.residual = np.empty((n, dim), dtype)
        self.features = np.empty(N)
        self.atom_coef = np.zeros(N, dtype)      # one patch's coefficients by atom (left zero)
        m, M = (n, N) if low_rank else (1, 1)        # the low-rank update's sizes
        self.M = np.empty((m, m), dtype)
        self.learn = (np.zeros((M, M), dtype), np.empty((M, m), dtype), np.empty(N, dtype),
                      np.full(N, -1, np.int64), np.empty(N, np.int64))


def matching_pursuit(X: np.ndarray, D: np.ndarray, G: np.ndarray, n_coef: int,
                     work: Workspace | None = None) -> Code:
    """Greedy matching pursuit of every row of ``X`` (``(n, dim)``) over the rows of ``D``.

    ``G`` must be ``D @ D.T``; all arrays C-contiguous, of one float dtype. With a
    ``work`` space the returned arrays are its buffers, valid until its next use.
    Unvalidated: the hot path.
    """
    if work is None:
        work = Workspace(X.shape[0], D.shape[0], D.shape[1], n_coef, D.dtype)
    np.matmul(X, D.T, out=work.corr)
    _mp_gram_kernel(work.corr, work.bits, work.keys, G, n_coef, work.coef, work.index, work.value, True)
    _residual_kernel(X, D, work.index, work.value, work.residual)
    return Code(work.coef, work.index, work.value, work.residual, work.corr)


def learn_step(D: np.ndarray, G: np.ndarray, code: Code, rate: float, work: Workspace,
               recompute: bool = False, gram: bool = True) -> None:
    """In place: ``D += rate coef^T E``, renormalised, and ``G`` kept equal to ``D D^T`` (by the
    low-rank update, or recomputed; with ``recompute`` and not ``gram``, left to lag).
    ``code.corr`` is used up (the kernel's work space)."""
    if recompute:
        _move_kernel(D, code.residual, code.index, code.value, D.dtype.type(rate), *work.learn[3:])
        if gram:
            np.matmul(D, D.T, out=G)
        return
    np.matmul(code.residual, code.residual.T, out=work.M)
    _learn_kernel(D, G, code.corr, code.residual, work.M, code.index, code.value,
                  D.dtype.type(rate), *work.learn)


def summarise(X: np.ndarray, code: Code, work: Workspace, pooling: str = "mean") -> tuple[np.ndarray, float]:
    """:func:`pooled_features` (into ``work.features``, float64) and :func:`reconstruction_error`
    in one compiled pass."""
    energy, err = _summary_kernel(X, code.index, code.value, code.residual, work.features,
                                  pooling == "energy", work.atom_coef)
    return work.features, normalised_error(energy, err)


class CompiledSparseCoder(SparseCoder):
    """:class:`model.sparse.SparseCoder` on the compiled kernels.

    The Gram matrix ``G = D D^T`` is updated exactly and incrementally after each
    learning step (:func:`_learn_kernel`) and recomputed from scratch every
    ``gram_refresh`` steps, which bounds the drift of rounding errors; or, where
    :func:`recomputes`, recomputed after every step.

    Parameters
    ----------
    cfg : ScaleConfig
    rng : numpy.random.Generator
        Draws the initial bases (the same draws as the model's coder).
    gram_refresh : int
        Learning steps between exact recomputations of ``G``.
    dtype : float32 or float64
        Arithmetic of the kernels. ``G`` is recomputed in float64 from the stored
        bases and rounded.
    rule : BasisRule
        The basis step: the model's gradient step runs in :func:`_learn_kernel`; any
        other runs as written (plain NumPy, float64), with ``G`` recomputed after it.
    gram_update : str
        ``coding.gram_update``: 'auto', 'low-rank' or 'recompute' (:func:`recomputes`).
    gram_every : int
        ``coding.gram_every``: ``n > 1`` recomputes ``G`` after every ``n``-th basis step only
        (it lags the bases between, as the model's coder's), whatever ``gram_update`` says.
    """

    def __init__(self, cfg: ScaleConfig, rng: np.random.Generator, gram_refresh: int = 1000,
                 dtype=np.float64, rule=gradient_step, gram_update: str = "auto", gram_every: int = 1):
        self.cfg = cfg
        self.rule = rule
        self.compiled_rule = rule is gradient_step      # else: the model's rule, in plain NumPy
        self.gram_refresh = gram_refresh
        self.gram_every = gram_every
        self.dtype = np.dtype(dtype)
        self.D = random_dictionary(cfg.n_bases, cfg.dim, rng).astype(self.dtype)  # (N, dim), rows Phi_n
        self.G = self._gram()                                                     # (N, N) Gram matrix
        self.steps = 0                                                            # learning steps taken
        self.recompute = recomputes(cfg, gram_update) or gram_every > 1   # a lagging G cannot be updated
        self.work = Workspace(cfg.n_patches, cfg.n_bases, cfg.dim, cfg.n_coefficients, self.dtype,
                              low_rank=not self.recompute)

    def _gram(self) -> np.ndarray:
        D = self.D.astype(np.float64, copy=False)
        return (D @ D.T).astype(self.dtype, copy=False)

    def encode(self, X: np.ndarray) -> Code:
        """Eq. (2) for the ``(n, dim)`` patches ``X``; the code lives until the next call."""
        return matching_pursuit(np.ascontiguousarray(X, self.dtype), self.D, self.G,
                                self.cfg.n_coefficients, self.work)

    def summarise(self, X: np.ndarray, code: Code) -> tuple[np.ndarray, float]:
        """Pooled features ``f`` (eq. 4, float64) and the normalised error ``e`` (eq. 3) of a code."""
        return summarise(np.ascontiguousarray(X, self.dtype), code, self.work, self.cfg.pooling)

    def step(self, X: np.ndarray, learn: bool) -> tuple[np.ndarray, float]:
        """:meth:`encode`, :meth:`summarise` and (if ``learn``) :meth:`learn` in one go:
        ``(f, e)``; ``f`` is a buffer reused by the next call. One kernel call
        (:func:`code_kernel`), the same arithmetic as the three methods; the bases learn
        only from finite features and error (the caller checks and stops)."""
        energy, err, learned = code_kernel(*self._kernel_args(X, learn and self.compiled_rule))
        return self._finish(energy, err, learned, learn)

    def _kernel_args(self, X: np.ndarray, learn: bool) -> tuple:
        w = self.work
        return (np.ascontiguousarray(X, self.dtype), self.D, self.G, self.cfg.n_coefficients,
                self.cfg.pooling == "energy", learn, SYRK[self.dtype] if self.recompute else 0, self._gram_due(),
                self.dtype.type(self.cfg.eta / self.cfg.n_patches), w.corr, w.bits, w.keys, w.coef,
                w.index, w.value, w.residual, w.features, w.atom_coef, w.M, *w.learn)

    def _finish(self, energy: float, err: float, learned: bool, learn: bool) -> tuple[np.ndarray, float]:
        """After a kernel call: count the step; a rule without a kernel learns here."""
        e = normalised_error(energy, err)
        if learned:
            self._stepped()
        elif learn and not self.compiled_rule and np.isfinite(e) and np.all(np.isfinite(self.work.features)):
            self._learn_by_rule(self._workspace_code())
        return self.work.features, e

    def _workspace_code(self) -> Code:
        """The code the kernel left in the workspace, with its dense coefficients (an atom
        picked twice: its values add)."""
        w = self.work
        coef = np.zeros((w.index.shape[0], self.cfg.n_bases))
        np.add.at(coef, (np.repeat(np.arange(w.index.shape[0]), w.index.shape[1]), w.index.ravel()),
                  w.value.ravel())
        return Code(coef, w.index, w.value, w.residual)

    def _learn_by_rule(self, code: Code) -> None:
        """The model's rule as written (plain NumPy, float64), then ``G`` recomputed (where due)."""
        say_once(f"coding.basis_rule {getattr(self.rule, '__name__', self.rule)!r} has no compiled kernel: "
                  f"the basis step runs as plain NumPy (pursuit.model), the encoding stays compiled")
        plain = Code(np.asarray(code.coef, np.float64), code.index.copy(), np.asarray(code.value, np.float64),
                     np.asarray(code.residual, np.float64))
        self.D = np.ascontiguousarray(self.rule(self.D.astype(np.float64), plain, self.cfg.eta), self.dtype)
        if self._gram_due():
            self.G = self._gram()
        self.steps += 1

    def learn(self, code: Code) -> None:
        """One basis step on the code of :meth:`encode` (the kernel of the gradient rule, or the
        model's rule in plain NumPy)."""
        if not self.compiled_rule:
            self._learn_by_rule(code)
            return
        learn_step(self.D, self.G, code, self.cfg.eta / code.coef.shape[0], self.work, self.recompute,
                   self._gram_due())
        self._stepped()

    def _gram_due(self) -> bool:
        """Is ``G`` brought up to date after the next basis step (``coding.gram_every``)?"""
        return (self.steps + 1) % self.gram_every == 0

    def _stepped(self) -> None:
        self.steps += 1
        if self.steps % self.gram_refresh == 0:
            self.refresh()

    def refresh(self) -> None:
        """Renormalise the bases exactly and recompute the Gram matrix (a lagging one only where
        it is due, as the model's coder's)."""
        D = self.D.astype(np.float64)
        self.D = (D / np.linalg.norm(D, axis=1, keepdims=True)).astype(self.dtype)
        if self.steps % self.gram_every == 0:
            self.G = self._gram()

    def state_dict(self) -> dict:
        return {"D": self.D.copy(), "G": self.G.copy(), "steps": self.steps}

    def load_state_dict(self, s: dict) -> None:
        stored = np.asarray(s["D"])
        self.D = np.array(stored, self.dtype)
        # a model stored in another precision: the Gram matrix of the rounded bases
        self.G = np.array(s["G"], self.dtype) if stored.dtype == self.dtype else self._gram()
        self.steps = int(s["steps"])
