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
    (n, patch**2): :func:`scale_patches` equals :func:`model.retina.scale_patches`."""
    g = (img.shape[0] - patch) // stride + 1
    m = patch * patch
    for pr in range(g):
        for pc in range(g):
            o = out[pr * g + pc]
            r0, c0 = pr * stride, pc * stride
            s = 0.0
            for a in range(patch):
                for b in range(patch):
                    v = np.float64(img[r0 + a, c0 + b])
                    o[a * patch + b] = v
                    s += v
            mean = s / m
            ss = 0.0
            for q in range(m):
                o[q] -= mean
                ss += o[q] * o[q]
            norm = np.sqrt(ss)
            f = 1.0 / np.sqrt(ss + sigma * sigma) if norm > FLAT else 0.0
            for q in range(m):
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


