"""Property-based tests (hypothesis) of matching pursuit and patch extraction."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pursuit.engine import retina, sparse
from pursuit.model import retina as model_retina
from pursuit.model import sparse as model_sparse
from pursuit.config import Config

D = model_sparse.random_dictionary(48, 16, np.random.default_rng(0))
G = D @ D.T
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=60, deadline=None)
@given(X=arrays(np.float64, st.tuples(st.integers(1, 6), st.just(16)), elements=finite),
       n_coef=st.integers(1, 10))
def test_matching_pursuit_on_any_finite_input(X, n_coef):
    code = sparse.matching_pursuit(X, D, G, n_coef)
    assert np.all(np.isfinite(code.coef)) and np.all(np.isfinite(code.residual))
    assert np.all((code.coef != 0).sum(axis=1) <= n_coef)
    scale = max(1.0, float(np.abs(X).max()))
    assert np.all(np.linalg.norm(code.residual, axis=1) <= np.linalg.norm(X, axis=1) * (1 + 1e-9) + 1e-9 * scale)
    np.testing.assert_allclose(code.coef @ D + code.residual, X, atol=1e-8 * scale)
    e = model_sparse.reconstruction_error(X, code)
    assert 0.0 <= e <= 1.0 + 1e-9


@settings(max_examples=40, deadline=None)
@given(X=arrays(np.float64, (3, 16), elements=st.floats(-1e-300, 1e-300, allow_nan=False, width=64)))
def test_matching_pursuit_on_tiny_input(X):
    code = sparse.matching_pursuit(X, D, G, 10)
    assert np.all(np.isfinite(code.coef)) and np.all(np.isfinite(code.residual))


@settings(max_examples=40, deadline=None)
@given(img=arrays(np.float32, (96, 96), elements=st.floats(0, 1, width=32)),
       scale=st.sampled_from(["coarse", "fine"]))
def test_patches_of_any_window(img, scale):
    sc = getattr(Config().coding, scale)
    p = retina.scale_patches(img, sc)
    assert p.shape == (sc.n_patches, 64) and np.all(np.isfinite(p))
    norms = np.linalg.norm(p, axis=1)
    assert np.all((np.abs(norms - 1) < 1e-9) | (norms == 0))   # unit norm, or zero if flat
    np.testing.assert_allclose(p, model_retina.scale_patches(img, sc), atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(value=st.floats(0, 1, width=32))
def test_flat_windows_give_zero_patches(value):
    img = np.full((96, 96), value, np.float32)
    for scale in ("coarse", "fine"):
        assert np.all(retina.scale_patches(img, getattr(Config().coding, scale)) == 0)
