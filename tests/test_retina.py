import numpy as np
import pytest

from pursuit.engine import retina as compiled
from pursuit.model import retina
from pursuit.config import Config


@pytest.mark.parametrize("scale, setup, n", [("coarse", "paper", 81), ("fine", "paper", 81),
                                             ("fine", "default", 289)])    # the default's 17 x 17 at stride 4
def test_patch_shapes_and_normalisation(texture, scale, setup, n):
    sc = getattr((Config.from_toml("paper") if setup == "paper" else Config()).coding, scale)
    window = texture[:96, :96]
    p = retina.scale_patches(window, sc)
    assert p.shape == (n, 64)
    np.testing.assert_allclose(p.mean(axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1, atol=1e-12)


def test_fine_patches_tile_the_72px_window():
    img = np.arange(96 * 96, dtype=np.float32).reshape(96, 96)
    raw = retina.extract_patches(retina.central(img, 72), 8, 8)
    assert raw.shape == (81, 64)
    np.testing.assert_array_equal(raw[0].reshape(8, 8), img[12:20, 12:20])
    np.testing.assert_array_equal(raw[80].reshape(8, 8), img[76:84, 76:84])


def test_coarse_window_is_reduced_by_four():
    img = np.random.default_rng(0).random((96, 96)).astype(np.float32)
    small = retina.reduce(img, 2)
    assert small.shape == (24, 24)
    raw = retina.extract_patches(small, 8, 2)
    assert raw.shape == (81, 64)  # 9 x 9 positions at stride 2


def test_flat_patches_become_zero_without_nan():
    p = retina.normalise(np.ones((3, 64)) * 0.5)
    assert np.all(np.isfinite(p)) and np.all(p == 0)
    p = retina.normalise(np.zeros((2, 64)))
    assert np.all(p == 0)


def test_spatiotemporal_stacks_previous_over_current():
    a, b = np.ones((81, 64)), np.zeros((81, 64))
    x = retina.spatiotemporal(a, b)
    assert x.shape == (81, 128)
    assert np.all(x[:, :64] == 1) and np.all(x[:, 64:] == 0)


def test_contrast_floor_is_a_divisive_normalisation():
    rng = np.random.default_rng(3)
    raw = rng.standard_normal((4, 64)) * np.array([[1.0], [0.1], [0.001], [0.0]])
    p = retina.normalise(raw, sigma=0.1)
    centred = raw - raw.mean(axis=1, keepdims=True)
    n = np.linalg.norm(centred, axis=1)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1)[:3], n[:3] / np.sqrt(n[:3] ** 2 + 0.01))
    assert np.linalg.norm(p[0]) > 0.99 and np.linalg.norm(p[2]) < 0.1 and np.all(p[3] == 0)
    np.testing.assert_allclose(p[1] / np.linalg.norm(p[1]), centred[1] / n[1])   # direction kept


@pytest.mark.rounding
@pytest.mark.parametrize("sigma", [0.0, 0.1])
@pytest.mark.parametrize("scale", ["coarse", "fine"])
def test_fused_patch_kernel_equals_reference(texture, scale, sigma):
    sc = getattr(Config().override([f"coding.{scale}.contrast_floor={sigma}"]).coding, scale)
    window = texture[50:146, 20:116].copy()
    window[:20, :40] = 0.3   # some flat patches too
    np.testing.assert_allclose(compiled.scale_patches(window, sc), retina.scale_patches(window, sc),
                               atol=1e-12)


@pytest.mark.rounding
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_patch_kernel_sums_each_patch_in_order_four_patches_at_a_time(texture, dtype):
    """The compiled kernel takes four patches side by side and keeps each one's order of
    operations in the dtype it stores: the same bits as one patch at a time in NumPy
    scalars. Strict IEEE on both sides, so exact on any CPU; 5 x 5 = 25 patches take the
    groups of four and the remainder, and a flat patch the zero branch."""
    img = texture[:24, :24].copy()
    img[:6, :6] = 0.5
    patch, stride, sigma = 4, 5, 0.05
    g = (24 - patch) // stride + 1
    out = np.empty((g * g, patch * patch), dtype)
    compiled._patches_kernel(img, patch, stride, sigma, out)
    expected = np.empty_like(out)
    for i in range(g * g):
        r0, c0 = (i // g) * stride, (i % g) * stride
        o = expected[i]
        s = 0.0
        for q in range(patch * patch):
            o[q] = img[r0 + q // patch, c0 + q % patch]
            s += float(img[r0 + q // patch, c0 + q % patch])
        mean = s / (patch * patch)
        ss = 0.0
        for q in range(patch * patch):
            o[q] = float(o[q]) - mean             # in float64, stored in the dtype
            ss += float(o[q] * o[q])              # the square in the dtype
        f = 1.0 / np.sqrt(ss + sigma * sigma) if np.sqrt(ss) > retina.FLAT else 0.0
        for q in range(patch * patch):
            o[q] = float(o[q]) * f
    assert np.all(out[0] == 0)
    np.testing.assert_array_equal(out, expected)


@pytest.mark.rounding
def test_agent_builds_eq1_patches_from_successive_frames(texture):
    """The agent's spatio-temporal patches are [p(k-1) | p(k)] (eq. 1)."""
    from pursuit.engine.agent import CompiledAgent

    cfg = Config()
    agent = CompiledAgent(cfg, 0)
    n = agent.window                                   # the largest scale's window (192 px: the coarser one)
    w0, w1 = texture[:n, :n].copy(), texture[3:3 + n, 2:2 + n].copy()
    agent.step(w0, learn=False)
    agent.step(w1, learn=False)
    for name, sc in agent.scales.items():
        expected = retina.spatiotemporal(retina.scale_patches(w0, sc),
                                         retina.scale_patches(w1, sc))
        np.testing.assert_allclose(agent.X[name], expected, atol=1e-6)   # float32 coders
