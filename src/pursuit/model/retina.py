"""Foveal windows, Gaussian pyramid and patches (paper §2.2.1, eq. 1), plain NumPy.

Fine scale: the central 72x72 pixels, 81 non-overlapping 8x8 patches (the
paper's; pursuit's default overlaps them at stride 4: 289). Coarse
scale: the central 96x96 pixels reduced by 4 with two ``cv2.pyrDown`` steps to
24x24, 81 overlapping 8x8 patches at stride 2. Each patch is made zero-mean and
unit-norm; a flat patch (no contrast) becomes the zero vector. With a contrast
floor ``sigma > 0`` (``ScaleConfig.contrast_floor``) a patch is divided by
``sqrt(|p|^2 + sigma^2)`` instead: a divisive normalisation that leaves textured
patches near unit norm and keeps the amplified sensor noise of plain areas small.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ..config import ScaleConfig

FLAT = 1e-6  # patch norm below which a patch is treated as flat


def central(image: np.ndarray, side: int) -> np.ndarray:
    """The central ``side x side`` window of an image (same centre convention as the camera)."""
    h, w = image.shape
    r0, c0 = (h - side) // 2, (w - side) // 2
    return image[r0:r0 + side, c0:c0 + side]


def reduce(window: np.ndarray, levels: int) -> np.ndarray:
    """Gaussian pyramid: ``levels`` times ``cv2.pyrDown`` (each halves the side)."""
    img = np.ascontiguousarray(window, dtype=np.float32)
    for _ in range(levels):
        img = cv2.pyrDown(img)
    return img


def extract_patches(image: np.ndarray, patch: int, stride: int) -> np.ndarray:
    """All ``patch x patch`` patches on a grid of the given stride, row-major: ``(n, patch**2)``."""
    view = sliding_window_view(image, (patch, patch))[::stride, ::stride]
    return view.reshape(-1, patch * patch)


def normalise(patches: np.ndarray, sigma: float = 0.0) -> np.ndarray:
    """Zero mean and unit L2 norm per row (``/ sqrt(norm^2 + sigma^2)`` with a contrast
    floor); flat rows become zero (no NaN)."""
    p = patches.astype(np.float64)
    p = p - p.mean(axis=1, keepdims=True)
    ss = np.einsum("ij,ij->i", p, p)
    norm = np.sqrt(ss)
    scale = np.where(norm > FLAT, 1.0 / np.sqrt(np.maximum(ss, FLAT * FLAT) + sigma * sigma), 0.0)
    return p * scale[:, None]


def scale_patches(window: np.ndarray, scale: ScaleConfig, out: np.ndarray | None = None) -> np.ndarray:
    """Normalised patches ``p_k`` of one scale from a central window at least ``scale.window``
    wide: ``(n_patches, patch**2)`` float64 (written into ``out`` if given)."""
    img = reduce(central(window, scale.window), scale.pyramid_levels)
    p = normalise(extract_patches(img, scale.patch, scale.stride), scale.contrast_floor)
    if out is None:
        return p
    out[...] = p
    return out


def spatiotemporal(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Eq. (1): stack patch ``k-1`` over patch ``k``; ``(n, 2 * patch**2)``."""
    return np.concatenate([previous, current], axis=1)
