"""The compiled patch extraction (the model: :mod:`pursuit.model.retina`).

:func:`scale_patches` equals :func:`model.retina.scale_patches` (one fused pass over
the window: extraction, zero mean, unit norm; a test compares them to 1e-12).
"""

from __future__ import annotations

import numba
import numpy as np

from ..config import ScaleConfig
from ..model.retina import FLAT, central, reduce


@numba.njit(cache=True, nogil=True)
def _patches_kernel(img, patch, stride, sigma, out):
    """Fused :func:`model.retina.extract_patches` + :func:`model.retina.normalise` into ``out``
    (n, patch**2): :func:`scale_patches` equals :func:`model.retina.scale_patches`.

    Each patch's sums run in the order of its pixels, four patches side by side: four
    independent chains of additions that the CPU overlaps, the same bits as one patch at a
    time (no fast-math)."""
    g = (img.shape[0] - patch) // stride + 1
    m = patch * patch
    n = g * g
    for pr in range(g):
        for pc in range(g):
            o = out[pr * g + pc]
            r0, c0 = pr * stride, pc * stride
            for a in range(patch):
                for b in range(patch):
                    o[a * patch + b] = np.float64(img[r0 + a, c0 + b])
    i = 0
    while i + 4 <= n:
        s0, s1, s2, s3 = 0.0, 0.0, 0.0, 0.0
        for q in range(m):
            s0 += out[i, q]
            s1 += out[i + 1, q]
            s2 += out[i + 2, q]
            s3 += out[i + 3, q]
        m0, m1, m2, m3 = s0 / m, s1 / m, s2 / m, s3 / m
        s0, s1, s2, s3 = 0.0, 0.0, 0.0, 0.0
        for q in range(m):                      # squares of the values as stored (float32 or 64)
            out[i, q] -= m0
            out[i + 1, q] -= m1
            out[i + 2, q] -= m2
            out[i + 3, q] -= m3
            s0 += out[i, q] * out[i, q]
            s1 += out[i + 1, q] * out[i + 1, q]
            s2 += out[i + 2, q] * out[i + 2, q]
            s3 += out[i + 3, q] * out[i + 3, q]
        _scale(out[i], s0, sigma)
        _scale(out[i + 1], s1, sigma)
        _scale(out[i + 2], s2, sigma)
        _scale(out[i + 3], s3, sigma)
        i += 4
    for r in range(i, n):
        s = 0.0
        for q in range(m):
            s += out[r, q]
        mean = s / m
        ss = 0.0
        for q in range(m):
            out[r, q] -= mean
            ss += out[r, q] * out[r, q]
        _scale(out[r], ss, sigma)


@numba.njit(cache=True, nogil=True, inline="always")
def _scale(o, ss, sigma):
    """A zero-mean patch ``o`` of squared norm ``ss`` divided by ``sqrt(ss + sigma^2)``; a flat one zeroed."""
    f = 1.0 / np.sqrt(ss + sigma * sigma) if np.sqrt(ss) > FLAT else 0.0
    for q in range(o.shape[0]):
        o[q] *= f


def scale_patches(window: np.ndarray, scale: ScaleConfig, out: np.ndarray | None = None) -> np.ndarray:
    """Normalised patches ``p_k`` of one scale from a central window at least ``scale.window`` wide.

    Returns ``(n_patches, patch**2)`` float64 (written into ``out`` if given).
    """
    img = reduce(central(window, scale.window), scale.pyramid_levels)
    if out is None:
        out = np.empty((scale.n_patches, scale.patch ** 2))
    _patches_kernel(img, scale.patch, scale.stride, float(scale.contrast_floor), out)
    return out


