import numpy as np
import pytest

from pursuit.engine import sparse as sp
from pursuit.model import sparse as model

from agreement import assert_agree, ulps


def _batch(rng, n=81, dim=128):
    X = rng.standard_normal((n, dim))
    return X / np.linalg.norm(X, axis=1, keepdims=True)


@pytest.fixture
def dictionary():
    rng = np.random.default_rng(1)
    D = model.random_dictionary(288, 128, rng)
    return D, D @ D.T


def test_random_dictionary_unit_norm():
    D = model.random_dictionary(50, 16, np.random.default_rng(0))
    assert D.shape == (50, 16)
    np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0, atol=1e-12)


@pytest.mark.rounding
@pytest.mark.parametrize("n", [81, 80, 1])
def test_fast_matching_pursuit_equals_reference(dictionary, n):
    """The Gram kernel and the plain residual loop pick the same atoms and coefficients
    (for an odd and an even number of patches: the kernel takes them two at a time)."""
    D, G = dictionary
    X = _batch(np.random.default_rng(2), n)
    fast = sp.matching_pursuit(X, D, G, 10)
    ref = model.matching_pursuit(X, D, 10)
    np.testing.assert_array_equal(fast.index, ref.index)
    np.testing.assert_allclose(fast.value, ref.value, atol=1e-12)
    np.testing.assert_allclose(fast.coef, ref.coef, atol=1e-12)
    np.testing.assert_allclose(fast.residual, ref.residual, atol=1e-12)
    # what MP leaves in corr is the residual correlation D (x - x_hat)
    np.testing.assert_allclose(fast.corr, fast.residual @ D.T, atol=1e-12)


@pytest.mark.rounding
def test_float32_kernels_agree_with_the_float64_reference(dictionary):
    """Matching pursuit and the basis step in float32: the same atoms, values to float32 precision."""
    D, G = dictionary
    X = _batch(np.random.default_rng(12))
    D32, G32, X32 = D.astype(np.float32), G.astype(np.float32), X.astype(np.float32)
    fast = sp.matching_pursuit(X32, D32, G32, 10)
    ref = model.matching_pursuit(X, D, 10)
    np.testing.assert_array_equal(fast.index, ref.index)
    np.testing.assert_allclose(fast.value, ref.value, atol=2e-6)
    np.testing.assert_allclose(fast.residual, ref.residual, atol=2e-6)
    f, e = sp.summarise(X32, fast, sp.Workspace(81, 288, 128, 10, np.float32))
    np.testing.assert_allclose(f, model.pooled_features(ref), rtol=1e-5, atol=1e-9)
    assert e == pytest.approx(model.reconstruction_error(X, ref), rel=1e-5)
    D_ref = model.gradient_step(D, ref, eta=0.5)
    G_ref = D_ref @ D_ref.T
    sp.learn_step(D32, G32, fast, 0.5 / X.shape[0], sp.Workspace(81, 288, 128, 10, np.float32))
    np.testing.assert_allclose(D32, D_ref, atol=1e-6)
    np.testing.assert_allclose(G32, G_ref, atol=1e-6)


@pytest.mark.rounding
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_one_call_step_equals_the_separate_calls(dtype):
    """SparseCoder.step (one kernel) and encode + summarise + learn: the same atoms picked,
    the same features, error and bases to rounding, over 20 learning steps.

    Not bit for bit: the kernel's products (``X D^T``, ``E E^T``) go through numba's
    ``np.dot`` to SciPy's OpenBLAS, the separate calls' through ``np.matmul`` to NumPy's
    own OpenBLAS (another version, and ``E E^T`` as a symmetric product), whose kernels
    may sum the 128 terms in other orders: a few ulps per product (measured with
    OpenBLAS's Haswell kernels: at most 3 ulps of each array's largest element after 20
    steps; SkylakeX's happen to agree to the bit). 64 ulps leave room and still catch any
    real difference (a wrong rate or atom is off by orders of magnitude more)."""
    from pursuit.config import ScaleConfig

    tol = ulps(64, dtype)
    cfg = ScaleConfig()
    a = sp.CompiledSparseCoder(cfg, np.random.default_rng(13), gram_refresh=7, dtype=dtype)
    b = sp.CompiledSparseCoder(cfg, np.random.default_rng(13), gram_refresh=7, dtype=dtype)
    rng = np.random.default_rng(14)
    for step in range(20):
        X = _batch(rng).astype(dtype)
        f, e = a.step(X, learn=True)
        code = b.encode(X)
        # discrete: a flip needs two |correlations| within a few ulps of each other
        np.testing.assert_array_equal(a.work.index, code.index, err_msg=f"atoms at step {step}")
        f2, e2 = b.summarise(X, code)
        b.learn(code)
        assert_agree(f, f2, tol, f"features at step {step}")
        assert e == pytest.approx(e2, rel=tol, abs=0), f"error at step {step}"
    assert_agree(a.D, b.D, tol, "bases")
    assert_agree(a.G, b.G, tol, "Gram matrix")
    assert a.steps == b.steps == 20
    D = a.D.copy()
    a.step(X, learn=False)                 # a test-mode step changes nothing
    np.testing.assert_array_equal(a.D, D)


@pytest.mark.rounding
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("energy_pooling", [False, True])
def test_features_from_the_picked_atoms_equal_the_dense_ones(dtype, energy_pooling):
    """The compiled summary pools the features from (index, value) alone: the dense
    coefficients' features (eq. 4 or by energy), with atoms picked twice, values that
    cancel and zeros, and it leaves its work vector zero."""
    rng = np.random.default_rng(21)
    n, N, k, dim = 40, 30, 6, 16
    index = rng.integers(0, 8, (n, k))                       # few atoms: many repeats
    value = rng.standard_normal((n, k)).astype(dtype)
    value[0, 1], index[0, 1] = -value[0, 0], index[0, 0]     # a sum that is exactly zero
    value[1, 2] = 0.0
    coef = np.zeros((n, N), dtype)
    for i in range(n):
        for s in range(k):
            coef[i, index[i, s]] += value[i, s]
    X = rng.standard_normal((n, dim)).astype(dtype)
    R = rng.standard_normal((n, dim)).astype(dtype)
    f, scratch = np.full(N, np.nan), np.zeros(N, dtype)
    energy, err = sp._summary_kernel(X, index, value, R, f, energy_pooling, scratch)
    code = model.Code(coef.astype(float), index, value, R)      # squares summed in float64, as the kernel
    expected = model.pooled_features(code, X.astype(float) if energy_pooling else None)
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=0)
    assert energy == pytest.approx(float(np.sum(X.astype(float) ** 2)), rel=1e-12)
    assert err == pytest.approx(float(np.sum(R.astype(float) ** 2)), rel=1e-12)
    assert f[8:].max() == 0.0 and not scratch.any()


def test_non_finite_input_is_not_learned():
    from pursuit.config import ScaleConfig

    coder = sp.CompiledSparseCoder(ScaleConfig(), np.random.default_rng(15), dtype=np.float32)
    coder.D[0, 0] = np.nan
    D = coder.D.copy()
    f, e = coder.step(_batch(np.random.default_rng(16)).astype(np.float32), learn=True)
    assert not (np.isfinite(e) and np.all(np.isfinite(f)))
    assert coder.steps == 0
    np.testing.assert_array_equal(coder.D, D)


@pytest.mark.rounding
def test_brute_force_first_pick(dictionary):
    """Step one is the atom of largest |<x, Phi>|, found by brute force."""
    D, G = dictionary
    X = _batch(np.random.default_rng(3), n=5)
    code = sp.matching_pursuit(X, D, G, 1)
    for i, x in enumerate(X):
        k = max(range(D.shape[0]), key=lambda j: abs(float(D[j] @ x)))
        assert code.index[i, 0] == k
        assert code.value[i, 0] == pytest.approx(float(D[k] @ x))


def test_residual_never_grows_and_at_most_n_atoms(dictionary):
    D, G = dictionary
    X = _batch(np.random.default_rng(4), n=20)
    previous = np.linalg.norm(X, axis=1)
    for n_coef in range(1, 11):
        code = sp.matching_pursuit(X, D, G, n_coef)
        norms = np.linalg.norm(code.residual, axis=1)
        assert np.all(norms <= previous + 1e-12)
        assert np.all((code.coef != 0).sum(axis=1) <= n_coef)
        # x = x_hat + residual exactly
        np.testing.assert_allclose(code.coef @ D + code.residual, X, atol=1e-12)
        previous = norms


def test_exact_recovery_of_one_atom(dictionary):
    D, G = dictionary
    X = 0.7 * D[[5, 100, 287]]
    code = sp.matching_pursuit(X, D, G, 10)
    np.testing.assert_array_equal(code.index[:, 0], [5, 100, 287])
    np.testing.assert_allclose(code.value[:, 0], 0.7)
    np.testing.assert_allclose(code.residual, 0.0, atol=1e-12)


def test_flat_patches_give_zero_code_and_no_nan(dictionary):
    D, G = dictionary
    X = np.zeros((4, 128))
    code = sp.matching_pursuit(X, D, G, 10)
    assert np.all(np.isfinite(code.coef)) and np.all(code.coef == 0)
    assert model.reconstruction_error(X, code) == 1.0  # nothing to encode counts as nothing encoded
    assert np.all(model.pooled_features(code) == 0)


@pytest.mark.rounding
@pytest.mark.parametrize("dtype, view", [(np.float64, np.int64), (np.float32, np.int32)])
def test_argmax_key_matches_numpy_including_ties(dtype, view):
    rng = np.random.default_rng(5)
    keys = sp.argmax_keys(dtype, 288)
    for _ in range(200):
        c = rng.standard_normal(288).astype(dtype)
        assert sp._argmax_abs(c.view(view), *keys) == np.argmax(np.abs(c))
    c = np.zeros(288, dtype)
    c[[7, 50]] = [-2.0, 2.0]  # a tie: the first index wins, as in np.argmax
    assert sp._argmax_abs(c.view(view), *keys) == 7
    c[287] = -2.5
    assert sp._argmax_abs(c.view(view), *keys) == 287


def test_pooled_features_and_error(dictionary):
    """Eq. (4) and the normalised error of eq. (3)."""
    D, G = dictionary
    X = _batch(np.random.default_rng(6), n=9)
    code = sp.matching_pursuit(X, D, G, 10)
    np.testing.assert_allclose(model.pooled_features(code), (code.coef ** 2).mean(axis=0))
    e = model.reconstruction_error(X, code)
    assert e == pytest.approx(np.sum(code.residual ** 2) / np.sum(X ** 2))
    assert 0 < e < 1


@pytest.mark.rounding
def test_energy_pooling(dictionary):
    """Pooling by energy is eq. (4) for unit-norm patch pairs, and invariant to the window's contrast."""
    D, G = dictionary
    X = _batch(np.random.default_rng(17), n=9) * np.sqrt(2.0)          # unit-norm halves: |x|^2 = 2
    code = sp.matching_pursuit(X, D, G, 10)
    np.testing.assert_allclose(model.pooled_features(code, X), model.pooled_features(code))
    low = sp.matching_pursuit(0.1 * X, D, G, 10)
    np.testing.assert_allclose(model.pooled_features(low, 0.1 * X), model.pooled_features(code, X), rtol=1e-9)
    f, e = sp.summarise(0.1 * X, low, sp.Workspace(9, 288, 128, 10), "energy")
    np.testing.assert_allclose(f, model.pooled_features(low, 0.1 * X), rtol=1e-12)
    zero = sp.matching_pursuit(np.zeros((3, 128)), D, G, 10)
    assert np.all(model.pooled_features(zero, np.zeros((3, 128))) == 0)


@pytest.mark.rounding
def test_learning_step_equals_reference(dictionary):
    """Sparse update of D and incremental update of G equal the plain dense step."""
    D, G = dictionary
    X = _batch(np.random.default_rng(7))
    code = sp.matching_pursuit(X, D, G, 10)
    D_ref = model.gradient_step(D, code, eta=0.5)
    G_ref = D_ref @ D_ref.T
    D2, G2 = D.copy(), G.copy()
    sp.learn_step(D2, G2, code, 0.5 / X.shape[0], sp.Workspace(81, 288, 128, 10))
    np.testing.assert_allclose(D2, D_ref, atol=1e-12)
    np.testing.assert_allclose(G2, G_ref, atol=1e-12)


@pytest.mark.rounding
@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-12), (np.float32, 1e-6)])
def test_recomputed_gram_step_equals_reference(dictionary, dtype, tol):
    """The basis step with ``G`` recomputed (``coding.gram_update = "recompute"``) is the
    plain dense step, and leaves ``G = D D^T``."""
    D, G = dictionary
    X = _batch(np.random.default_rng(7), n=289)
    code = sp.matching_pursuit(X, D, G, 10)
    D_ref = model.gradient_step(D, code, eta=0.5)
    D2, G2 = D.astype(dtype), G.astype(dtype)
    code = sp.matching_pursuit(X.astype(dtype), D2, G2, 10)
    sp.learn_step(D2, G2, code, 0.5 / X.shape[0], sp.Workspace(289, 288, 128, 10, dtype, low_rank=False),
                  recompute=True)
    np.testing.assert_allclose(D2, D_ref, atol=tol)
    np.testing.assert_allclose(G2, D_ref @ D_ref.T, atol=tol)


@pytest.mark.rounding
@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-12), (np.float32, 1e-6)])
def test_gram_kernel_equals_the_product(dtype, tol):
    """The symmetric product through SciPy's BLAS by address is ``D D^T``, both triangles, exactly symmetric."""
    D = model.random_dictionary(288, 128, np.random.default_rng(3)).astype(dtype)
    G = np.full((288, 288), np.nan, dtype)
    sp._gram_kernel(D, G, sp.SYRK[np.dtype(dtype)])
    np.testing.assert_allclose(G, D.astype(np.float64) @ D.T.astype(np.float64), atol=tol)
    np.testing.assert_array_equal(G, G.T)


@pytest.mark.rounding
def test_the_two_gram_updates_are_one_model():
    """A coder that recomputes ``G`` and one that updates it by low rank: the same atoms, features,
    errors and bases to float64 rounding over 30 steps of 289 patches (the default's fine scale)."""
    from pursuit.config import ScaleConfig

    cfg = ScaleConfig(stride=4)
    assert sp.recomputes(cfg) and not sp.recomputes(ScaleConfig())
    a = sp.CompiledSparseCoder(cfg, np.random.default_rng(13), gram_update="recompute")
    b = sp.CompiledSparseCoder(cfg, np.random.default_rng(13), gram_update="low-rank")
    assert a.recompute and not b.recompute
    rng = np.random.default_rng(14)
    for step in range(30):
        X = _batch(rng, n=cfg.n_patches)
        f, e = (np.copy(v) for v in a.step(X, learn=True))
        f2, e2 = b.step(X, learn=True)
        np.testing.assert_array_equal(a.work.index, b.work.index, err_msg=f"atoms at step {step}")
        np.testing.assert_allclose(f, f2, rtol=1e-10, err_msg=f"features at step {step}")
        assert e == pytest.approx(e2, rel=1e-10)
    np.testing.assert_allclose(a.D, b.D, atol=1e-12)
    np.testing.assert_allclose(a.G, b.G, atol=1e-12)
    np.testing.assert_allclose(a.G, a.D @ a.D.T, atol=1e-12)


def test_gram_update_choice():
    """'auto' recomputes where the patches outnumber half the bases; the paper's scales update by low rank."""
    from pursuit.config import Config

    paper = Config.from_toml("paper")
    assert not any(sp.recomputes(getattr(paper.coding, s)) for s in paper.coding.active)
    default = Config()
    assert [sp.recomputes(getattr(default.coding, s)) for s in default.coding.active] == [False, False, True]
    assert not sp.recomputes(default.coding.fine, "low-rank") and sp.recomputes(default.coding.coarse, "recompute")


@pytest.mark.rounding
def test_incremental_gram_stays_exact_over_many_steps():
    from pursuit.config import ScaleConfig

    cfg = ScaleConfig(n_bases=64, eta=0.5)
    rng = np.random.default_rng(8)
    coder = sp.CompiledSparseCoder(cfg, np.random.default_rng(9), gram_refresh=10**9)
    for _ in range(300):
        X = _batch(rng, n=cfg.n_patches, dim=cfg.dim)
        coder.learn(coder.encode(X))
    np.testing.assert_allclose(coder.G, coder.D @ coder.D.T, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(coder.D, axis=1), 1.0, atol=1e-10)


def test_coder_learns_structure():
    """Bases adapt: the error on a fixed low-dimensional source falls with learning."""
    from pursuit.config import ScaleConfig

    cfg = ScaleConfig(n_bases=32, eta=0.5)
    rng = np.random.default_rng(10)
    source = model.random_dictionary(8, cfg.dim, rng)
    coder = sp.CompiledSparseCoder(cfg, np.random.default_rng(11))

    def batch():
        X = rng.standard_normal((cfg.n_patches, 8)) ** 3 @ source
        return X / np.linalg.norm(X, axis=1, keepdims=True)

    def error():
        X = batch()
        return model.reconstruction_error(X, coder.encode(X))

    before = np.mean([error() for _ in range(5)])
    for _ in range(300):
        coder.learn(coder.encode(batch()))
    after = np.mean([error() for _ in range(5)])
    assert after < 0.2 * before


def test_mirrored_step_keeps_each_basis_and_its_reversal_in_the_dictionary(dictionary):
    """After one step basis N/2 + i is basis i with its frames swapped; a batch and its
    reversal in time are then encoded equally well, by the model and by the engine's coder."""
    from pursuit.config import ScaleConfig

    D, _ = dictionary
    X = _batch(np.random.default_rng(12))
    D1 = model.mirrored_step(D, model.matching_pursuit(X, D, 10), 0.5)
    h = D.shape[0] // 2
    np.testing.assert_array_equal(D1[h:], model.reversed_in_time(D1[:h]))
    np.testing.assert_allclose(np.linalg.norm(D1, axis=1), 1.0, atol=1e-12)
    for Y in (_batch(np.random.default_rng(s)) for s in (13, 14)):
        R = model.reversed_in_time(Y)
        assert model.reconstruction_error(R, model.matching_pursuit(R, D1, 10)) == \
            pytest.approx(model.reconstruction_error(Y, model.matching_pursuit(Y, D1, 10)), rel=1e-12)
    cfg = ScaleConfig(n_bases=64, eta=0.5)
    coder = sp.CompiledSparseCoder(cfg, np.random.default_rng(9), rule=model.mirrored_step)
    rng = np.random.default_rng(15)
    for _ in range(20):
        coder.step(_batch(rng, n=cfg.n_patches, dim=cfg.dim), learn=True)
    np.testing.assert_allclose(coder.D[32:], model.reversed_in_time(coder.D[:32]), atol=1e-6)
    np.testing.assert_allclose(coder.G, coder.D @ coder.D.T, atol=1e-5)


@pytest.mark.rounding
def test_pursuit_on_the_exact_gram_matrix_is_matching_pursuit(dictionary):
    """The model's pursuit on the correlations (``coding.gram_every``) with ``G = D D^T``: the
    textbook loop's atoms, values and residual, to float64 rounding."""
    D, G = dictionary
    X = _batch(np.random.default_rng(21))
    ref, gram = model.matching_pursuit(X, D, 10), model.gram_pursuit(X, D, G, 10)
    np.testing.assert_array_equal(gram.index, ref.index)
    np.testing.assert_allclose(gram.value, ref.value, atol=1e-12)
    np.testing.assert_allclose(gram.residual, ref.residual, atol=1e-12)
    np.testing.assert_allclose(gram.coef, ref.coef, atol=1e-12)


@pytest.mark.rounding
@pytest.mark.parametrize("every, update", [(2, "auto"), (3, "low-rank")])
def test_a_lagging_gram_matrix_is_one_model_in_both_engines(every, update):
    """``gram_every = n``: the compiled coder and the model's coder both read a Gram matrix
    recomputed after every n-th basis step only: the same atoms, features, errors and bases to
    float64 rounding over 12 steps (a low-rank update asked for is overruled: it cannot update a
    lagging matrix). The lag is real: between the updates ``G`` is not ``D D^T``, and a coder
    with the exact matrix picks other atoms."""
    from pursuit.config import ScaleConfig

    cfg = ScaleConfig(n_bases=64, stride=4)
    a = sp.CompiledSparseCoder(cfg, np.random.default_rng(13), gram_update=update, gram_every=every)
    b = model.SparseCoder(cfg, np.random.default_rng(13), gram_every=every)
    exact = sp.CompiledSparseCoder(cfg, np.random.default_rng(13))
    assert a.recompute
    rng = np.random.default_rng(14)
    differs = False
    for step in range(12):
        X = _batch(rng, n=cfg.n_patches, dim=cfg.dim)
        f, e = (np.copy(v) for v in a.step(X, learn=True))
        exact.step(X, learn=True)
        code = b.encode(X)
        f2, e2 = b.summarise(X, code)
        np.testing.assert_array_equal(a.work.index, code.index, err_msg=f"atoms at step {step}")
        np.testing.assert_allclose(f, f2, rtol=1e-9, err_msg=f"features at step {step}")
        assert e == pytest.approx(e2, rel=1e-9)
        b.learn(code)
        differs |= not np.array_equal(a.work.index, exact.work.index)
        stale = (step + 1) % every != 0
        assert stale == (not np.allclose(a.G, a.D @ a.D.T, atol=1e-9)), f"G at step {step}"
        np.testing.assert_allclose(a.G, b.G, atol=1e-10)
    np.testing.assert_allclose(a.D, b.D, atol=1e-10)
    assert differs
    state = b.state_dict()                        # the lagging matrix is kept, not recomputed
    c = model.SparseCoder(cfg, np.random.default_rng(0), gram_every=every)
    c.load_state_dict(state)
    np.testing.assert_array_equal(c.G, b.G)
