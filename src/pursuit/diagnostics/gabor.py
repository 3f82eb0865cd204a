"""Gabor fits of the learned bases: the orientation each one represents (paper §3.2.3, Fig. 11).

A basis is a spatio-temporal patch: an 8x8 patch of frame ``k-1`` over one of
frame ``k`` (eq. 1). Both halves are fitted at once with one Gabor envelope,
orientation and frequency and their own amplitude and phase (a moving grating
shifts its phase between the frames, not its orientation)::

    g(x, y) = A exp(-(x'^2 + y'^2) / (2 s^2)) cos(2 pi f x' + phi),
    x' = (x - x0) cos(theta) + (y - y0) sin(theta)

with ``x`` to the right and ``y`` up (image rows run down). ``theta`` is the
direction of the grating's wave vector, so ``theta = 0`` is a basis of vertical
stripes, the one that sees horizontal motion; the paper's "vertical orientation
(angle = 0 deg)". Orientations are reported in ``(-90, 90]`` degrees.

The fit starts from the peak of the patches' power spectrum and refines it by
least squares (``scipy.optimize.least_squares``); where the refinement fails or
explains less than the spectral guess, the guess is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares


@dataclass
class GaborFit:
    """Fitted orientations (deg, ``(-90, 90]``), frequencies (cycles/px) and the
    fraction of each basis's energy the fit explains, one entry per basis."""

    orientation: np.ndarray
    frequency: np.ndarray
    explained: np.ndarray


def wrap(angle):
    """An orientation (deg) folded into ``(-90, 90]``."""
    a = np.mod(np.asarray(angle, float) + 90.0, 180.0) - 90.0
    return np.where(a == -90.0, 90.0, a)


def _grid(side: int) -> tuple[np.ndarray, np.ndarray]:
    c = (side - 1) / 2.0
    rows, cols = np.mgrid[0:side, 0:side]
    return (cols - c).astype(float), (c - rows).astype(float)   # x right, y up


def gabor(params: np.ndarray, side: int) -> np.ndarray:
    """The two ``side x side`` halves of a spatio-temporal Gabor, stacked as one vector."""
    x0, y0, s, theta, f, a1, p1, a2, p2 = params
    x, y = _grid(side)
    xr = (x - x0) * np.cos(theta) + (y - y0) * np.sin(theta)
    yr = -(x - x0) * np.sin(theta) + (y - y0) * np.cos(theta)
    env = np.exp(-(xr ** 2 + yr ** 2) / (2.0 * s ** 2))
    wave = 2.0 * np.pi * f * xr
    return np.concatenate([(a1 * env * np.cos(wave + p1)).ravel(), (a2 * env * np.cos(wave + p2)).ravel()])


def _spectral_guess(halves: np.ndarray, pad: int = 32) -> tuple[float, float]:
    """Orientation (rad) and frequency (cycles/px) of the power spectrum's peak, both halves summed."""
    power = sum(np.abs(np.fft.fft2(h - h.mean(), (pad, pad))) ** 2 for h in halves)
    power[0, 0] = 0.0
    iy, ix = np.unravel_index(int(np.argmax(power)), power.shape)
    fy = np.fft.fftfreq(pad)[iy]           # along rows (down)
    fx = np.fft.fftfreq(pad)[ix]
    return float(np.arctan2(-fy, fx)), float(np.hypot(fx, fy))   # y up


def fit_basis(basis: np.ndarray, side: int = 8) -> tuple[float, float, float]:
    """``(orientation_deg, frequency, explained)`` of one basis (a ``2 side^2`` vector)."""
    b = np.asarray(basis, float)
    halves = b.reshape(2, side, side)
    energy = float(b @ b)
    if energy <= 0.0:
        return 0.0, 0.0, 0.0
    theta0, f0 = _spectral_guess(halves)
    amp = float(np.abs(halves).max())
    start = np.array([0.0, 0.0, side / 3.0, theta0, max(f0, 0.05), amp, 0.0, amp, 0.0])
    # the phases are the only parameters a grid search needs: the rest follows the spectrum
    best, best_cost = start, np.inf
    for p1 in (0.0, np.pi / 2, np.pi, 3 * np.pi / 2):
        for p2 in (0.0, np.pi / 2, np.pi, 3 * np.pi / 2):
            trial = start.copy()
            trial[6], trial[8] = p1, p2
            cost = float(np.sum((gabor(trial, side) - b) ** 2))
            if cost < best_cost:
                best, best_cost = trial, cost
    lo = [-side, -side, 0.5, -np.inf, 0.0, -np.inf, -np.inf, -np.inf, -np.inf]
    hi = [side, side, 2.0 * side, np.inf, 0.5, np.inf, np.inf, np.inf, np.inf]
    try:
        res = least_squares(lambda p: gabor(p, side) - b, best, bounds=(lo, hi), max_nfev=400)
        params, cost = res.x, 2.0 * res.cost
    except (ValueError, np.linalg.LinAlgError):
        params, cost = best, best_cost
    if not np.isfinite(cost) or cost > best_cost:
        params, cost = best, best_cost
    theta, f = params[3], params[4]
    return float(wrap(np.degrees(theta))), float(f), float(max(0.0, 1.0 - cost / energy))


def fit_bases(D: np.ndarray, side: int = 8) -> GaborFit:
    """Fit every basis of a dictionary ``(n_bases, 2 side^2)`` (rows are bases, as in ``SparseCoder.D``)."""
    fits = np.array([fit_basis(row, side) for row in np.asarray(D, float)])
    return GaborFit(fits[:, 0], fits[:, 1], fits[:, 2])

