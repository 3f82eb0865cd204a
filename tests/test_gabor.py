import numpy as np
import pytest

from pursuit.diagnostics.gabor import fit_bases, fit_basis, gabor, wrap


def test_wrap_folds_orientations():
    np.testing.assert_allclose(wrap([0, 90, -90, 100, -100, 180, 270]), [0, 90, 90, -80, 80, 0, 90])


@pytest.mark.parametrize("seed", range(8))
def test_fit_recovers_the_orientation_of_a_gabor(seed):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi)
    p = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(1.5, 3.0), theta, rng.uniform(0.1, 0.3),
         1.0, rng.uniform(0, 2 * np.pi), 0.7, rng.uniform(0, 2 * np.pi)]
    b = gabor(np.array(p), 8) + 0.02 * rng.standard_normal(128)
    o, f, explained = fit_basis(b)
    assert abs(wrap(o - np.degrees(theta))) < 3.0
    assert explained > 0.9


def test_orientation_convention():
    """Vertical stripes (intensity varying along the columns) are 0 deg, horizontal ones 90."""
    cols = np.tile(np.cos(2 * np.pi * 0.25 * np.arange(8)), (8, 1))      # varies along x
    vertical = np.concatenate([cols.ravel(), np.roll(cols, 1, axis=1).ravel()])
    horizontal = np.concatenate([cols.T.ravel(), np.roll(cols.T, 1, axis=0).ravel()])
    diagonal = np.add.outer(np.arange(8), -np.arange(8))   # rows - cols: constant from top left to bottom right
    wave = np.cos(2 * np.pi * 0.15 * diagonal)
    d = np.concatenate([wave.ravel(), wave.ravel()])
    assert abs(fit_basis(vertical)[0]) < 3
    assert abs(wrap(fit_basis(horizontal)[0] - 90)) < 3
    # stripes along the falling diagonal (y = -x, y up) have their wave vector at +45 deg
    assert abs(wrap(fit_basis(d)[0] - 45)) < 3


def test_fit_bases_takes_rows_and_survives_noise():
    rng = np.random.default_rng(0)
    D = rng.standard_normal((5, 128))
    D[2] = 0.0
    fit = fit_bases(D)
    assert fit.orientation.shape == (5,) and np.all(np.isfinite(fit.orientation))
    assert np.all((fit.explained >= 0) & (fit.explained <= 1)) and fit.explained[2] == 0

