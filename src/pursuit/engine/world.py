"""The compiled renderer and the world that uses it (the model: :mod:`pursuit.model.world`).

:func:`render` computes :func:`model.world.render` (the same rays, the same bilinear
samples, in another order: equal to ~1e-6 after the float32 rounding; a test compares
them); :class:`CompiledWorld` is the model's world with it, and :meth:`window_job`
hands the renderer's arguments to whoever renders the next frame (training: beside
the coding, :class:`pursuit.engine.agent.CompiledAgent`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..model.world import View, World


def _params(view: View) -> np.ndarray:
    c, s = math.cos(math.radians(view.roll)), math.sin(math.radians(view.roll))
    return np.array([*view.R.ravel(), *view.centre, *view.size, view.distance, view.focal,
                     *view.principal, c, s, view.background, view.k1], dtype=np.float64)


@numba.njit(cache=True, fastmath=True, nogil=True)
def _undistort(r_d, k1):
    """:func:`model.world.undistort` of one radius (NaN beyond the lens's field)."""
    r = r_d
    for _ in range(8):
        r = r - (r + k1 * r * r * r - r_d) / (1.0 + 3.0 * k1 * r * r)
    if k1 < 0 and r_d > 2.0 / (3.0 * math.sqrt(-3.0 * k1)):
        return math.nan
    return r


@numba.njit(cache=True, fastmath=True, nogil=True, inline="always")
def _bilinear(tex, tu, tv):
    """The texture sampled bilinearly at ``(tu, tv)`` (texture pixels, centres at integers,
    within ``[0, w-1] x [0, h-1]``)."""
    th, tw = tex.shape
    iu = min(int(tu), tw - 2)
    iv = min(int(tv), th - 2)
    fu = tu - iu
    fv = tv - iv
    a = tex[iv, iu] * (1.0 - fu) + tex[iv, iu + 1] * fu
    b = tex[iv + 1, iu] * (1.0 - fu) + tex[iv + 1, iu + 1] * fu
    return a * (1.0 - fv) + b * fv


@numba.njit(cache=True, fastmath=True, nogil=True)
def render_kernel(tex, p, row0, col0, out):
    """:func:`model.world.render` of the pixels from ``(row0, col0)`` into ``out``, with the
    view packed by :func:`_params`; each row's rays are linear in the column."""
    th, tw = tex.shape
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    x0, y0, pw, ph, dist, f, cx, cy, rc, rs, bg = p[9], p[10], p[11], p[12], p[13], p[14], p[15], p[16], p[17], p[18], p[19]
    k1 = p[20]
    rows, cols = out.shape
    su, sv = tw / pw, th / ph            # texture pixels per metre
    if k1 != 0.0:                        # a distorting lens: each pixel's ray on its own
        _render_distorted(tex, p, row0, col0, out)
        return
    ex, ey = rc / f, rs / f              # the ray is linear along a row: d(j) = d0 + j * dd
    ddx = r00 * ex + r01 * ey
    ddy = r10 * ex + r11 * ey
    ddz = r20 * ex + r21 * ey
    tus = np.empty(cols)
    tvs = np.empty(cols)
    for i in range(rows):
        yi = -((row0 + i) + 0.5 - cy)
        xj = col0 + 0.5 - cx
        x = (rc * xj - rs * yi) / f
        y = (rs * xj + rc * yi) / f
        dx0 = r00 * x + r01 * y + r02
        dy0 = r10 * x + r11 * y + r12
        dz0 = r20 * x + r21 * y + r22
        for j in range(cols):            # texture coordinates, pixel centres at integers (vectorised)
            dz = dz0 + j * ddz
            t = dist / max(dz, 1e-12)
            tu = ((t * (dx0 + j * ddx) - x0) + 0.5 * pw) * su - 0.5
            tv = (0.5 * ph - (t * (dy0 + j * ddy) - y0)) * sv - 0.5
            hit = dz > 1e-12 and tu >= -0.5 and tu < tw - 0.5 and tv >= -0.5 and tv < th - 0.5
            tus[j] = min(max(tu, 0.0), tw - 1.0) if hit else -1.0
            tvs[j] = min(max(tv, 0.0), th - 1.0)
        for j in range(cols):            # bilinear samples
            tu = tus[j]
            if tu < 0.0:
                out[i, j] = bg
                continue
            out[i, j] = _bilinear(tex, tu, tvs[j])


@numba.njit(cache=True, fastmath=True, nogil=True)
def _render_distorted(tex, p, row0, col0, out):
    """:func:`render_kernel` through a lens of radial distortion ``p[20]``."""
    th, tw = tex.shape
    x0, y0, pw, ph, dist, f, cx, cy, rc, rs, bg = p[9], p[10], p[11], p[12], p[13], p[14], p[15], p[16], p[17], p[18], p[19]
    k1 = p[20]
    su, sv = tw / pw, th / ph
    rows, cols = out.shape
    for i in range(rows):
        yi = -((row0 + i) + 0.5 - cy)
        for j in range(cols):
            xj = col0 + j + 0.5 - cx
            x = (rc * xj - rs * yi) / f
            y = (rs * xj + rc * yi) / f
            r_d = math.sqrt(x * x + y * y)
            if r_d > 0.0:
                scale = _undistort(r_d, k1) / r_d
                x *= scale
                y *= scale
            dx = p[0] * x + p[1] * y + p[2]
            dy = p[3] * x + p[4] * y + p[5]
            dz = p[6] * x + p[7] * y + p[8]
            if not dz > 1e-12:           # also a NaN: beyond the lens's field
                out[i, j] = bg
                continue
            t = dist / dz
            tu = ((t * dx - x0) + 0.5 * pw) * su - 0.5
            tv = (0.5 * ph - (t * dy - y0)) * sv - 0.5
            if not (tu >= -0.5 and tu < tw - 0.5 and tv >= -0.5 and tv < th - 0.5):
                out[i, j] = bg
                continue
            out[i, j] = _bilinear(tex, min(max(tu, 0.0), tw - 1.0), min(max(tv, 0.0), th - 1.0))


def render(texture: np.ndarray, view: View, row0: int, col0: int, rows: int, cols: int) -> np.ndarray:
    """Exact projective rendering of the pixels ``[row0:row0+rows, col0:col0+cols]``.

    Returns a ``(rows, cols)`` float32 array; texture sampled bilinearly.
    """
    out = np.empty((rows, cols), np.float32)
    render_kernel(texture, _params(view), row0, col0, out)
    return out


class CompiledWorld(World):
    """:class:`model.world.World` with the compiled renderer."""

    def render(self, texture: np.ndarray, view: View, row0: int, col0: int, rows: int, cols: int) -> np.ndarray:
        return render(texture, view, row0, col0, rows, cols)

    def window_job(self, side: int, out: np.ndarray) -> tuple:
        """The arguments of the compiled renderer that write :meth:`window` into ``out``
        (``(side, side)`` float32): the same pixels, rendered wherever the caller runs them
        (training: beside the coding, :meth:`Agent.step`)."""
        r0, c0 = self._window_origin(side)
        return self.textures[self.texture_index], _params(self.view()), r0, c0, out

