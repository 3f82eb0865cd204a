"""The simulated eye and the moving textured plane (paper §3.1, docs/design.md §1-2), plain NumPy.

Geometry
--------
World frame: X right, Y up, Z along the primary gaze. The plane is
fronto-parallel at ``Z = plane_distance``; its centre sits at angular position
``theta = (theta_H, theta_V)``, i.e. at ``d * (tan theta_H, tan theta_V, 1)``.
Camera frame: x right, y up, z along the line of sight. The camera-to-world
rotation is ``R = R_tilt(phi) @ R_pan(psi)`` (tilt is the outer gimbal). A pixel
at column ``c``, row ``r`` (row 0 at the top, pixel centres at ``c + 0.5``) has
the ray ``((c + 0.5 - cx) / f, -(r + 0.5 - cy) / f, 1)`` in the camera frame.
Positive pan turns the gaze right, positive tilt turns it up.

Timeline (Fig. 4, eq. 9)
------------------------
``World`` is at frame ``k``: the eye holds ``v(k)`` (between frames ``k`` and
``k+1``) and the object ``v_obj(k)``. ``advance(command)`` moves both over
``dt``, resets an eye axis that reached its limit angle, makes ``command`` the
eye velocity ``v(k+1)`` and applies the schedule for frame ``k+1``.

The body (``cfg.body``, docs/design.md §2)
------------------------------------------
What the lens and the motors really do, which the model is never told: the
focal length and a radial distortion ``r_d = r (1 + k1 r^2)`` of the lens, and
the motors' map from command to eye velocity (a gain per motor, the axes
swapped). The defaults are the ideal body above; ``body.change_at`` is the
iteration from which a changed body holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import BodyConfig, Config

IDEAL_BODY = BodyConfig()


def rotation(pan_deg: float, tilt_deg: float) -> np.ndarray:
    """Camera-to-world rotation ``R_tilt(phi) @ R_pan(psi)`` (docs/design.md §1)."""
    p, t = math.radians(pan_deg), math.radians(tilt_deg)
    r_pan = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0.0, math.cos(p)]])
    r_tilt = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(t), math.sin(t)], [0.0, -math.sin(t), math.cos(t)]])
    return r_tilt @ r_pan


def gaze_angles(pan_deg: float, tilt_deg: float) -> tuple[float, float]:
    """Angular position ``(theta_H, theta_V)`` of the point of the plane the eye looks at."""
    p, t = math.radians(pan_deg), math.radians(tilt_deg)
    return math.degrees(math.atan(math.tan(p) / math.cos(t))), tilt_deg


@dataclass
class View:
    """Everything the renderer needs for one frame."""

    R: np.ndarray          # (3, 3) camera-to-world rotation
    centre: tuple          # plane centre (X0, Y0) in m
    size: tuple            # plane (width, height) in m
    distance: float        # plane distance in m
    focal: float           # focal length, px
    principal: tuple       # principal point (cx, cy), px
    roll: float            # image rotation, deg (perturbation)
    background: float
    k1: float = 0.0        # the lens's radial distortion (the body)


def undistort(r_d, k1: float, steps: int = 8):
    """The pinhole radius ``r`` that a lens of distortion ``r_d = r (1 + k1 r^2)`` images at
    ``r_d`` (focal units), by Newton's method from ``r = r_d``; NaN beyond the image of the
    lens's field (``k1 < 0``: ``r_d`` past the maximum of ``r (1 + k1 r^2)``)."""
    r_d = np.asarray(r_d, dtype=np.float64)
    r = r_d.copy()
    for _ in range(steps):
        r = r - (r + k1 * r * r * r - r_d) / (1.0 + 3.0 * k1 * r * r)
    top = 2.0 / (3.0 * math.sqrt(-3.0 * k1)) if k1 < 0 else math.inf
    return np.where(r_d <= top, r, np.nan)


def motor_velocity(body: BodyConfig, command: np.ndarray) -> np.ndarray:
    """The eye velocity (deg/s) a body's motors make of a (pan, tilt) command."""
    v = command[::-1] if body.swap_axes else command
    return v * np.array([body.pan_gain, body.tilt_gain])


def motor_command(body: BodyConfig, velocity: np.ndarray) -> np.ndarray:
    """The command that makes a body's motors turn the eye at ``velocity`` (:func:`motor_velocity` inverted)."""
    v = velocity / np.array([body.pan_gain, body.tilt_gain])
    return v[::-1] if body.swap_axes else v


def render(texture: np.ndarray, view: View, row0: int, col0: int, rows: int, cols: int) -> np.ndarray:
    """Exact projective rendering of the pixels ``[row0:row0+rows, col0:col0+cols]``: each
    pixel's ray rotated by ``R``, intersected with the plane, the texture sampled
    bilinearly; a ray that misses the plane sees the background. ``(rows, cols)`` float32."""
    th, tw = texture.shape
    cx, cy = view.principal
    jj, ii = np.meshgrid(np.arange(col0, col0 + cols) + 0.5 - cx, -(np.arange(row0, row0 + rows) + 0.5 - cy))
    c, s = math.cos(math.radians(view.roll)), math.sin(math.radians(view.roll))
    x, y = (c * jj - s * ii) / view.focal, (s * jj + c * ii) / view.focal
    if view.k1:                          # the lens: the ray that its distortion images here
        r_d = np.hypot(x, y)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(r_d > 0, undistort(r_d, view.k1) / r_d, 1.0)
        x, y = x * scale, y * scale
    rays = np.stack([x, y, np.ones_like(jj)], -1)
    d = rays @ view.R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = view.distance / d[..., 2]
        u = (t * d[..., 0] - view.centre[0]) / view.size[0] + 0.5
        v = 0.5 - (t * d[..., 1] - view.centre[1]) / view.size[1]
    hit = (d[..., 2] > 1e-12) & (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
    tu = np.clip(np.where(hit, u, 0) * tw - 0.5, 0, tw - 1)
    tv = np.clip(np.where(hit, v, 0) * th - 0.5, 0, th - 1)
    iu = np.minimum(tu.astype(int), tw - 2)
    iv = np.minimum(tv.astype(int), th - 2)
    fu, fv = tu - iu, tv - iv
    tex = texture.astype(np.float64)
    a = tex[iv, iu] * (1 - fu) + tex[iv, iu + 1] * fu
    b = tex[iv + 1, iu] * (1 - fu) + tex[iv + 1, iu + 1] * fu
    return np.where(hit, a * (1 - fv) + b * fv, view.background).astype(np.float32)


class World:
    """A pan-tilt eye watching a textured plane that moves on the training schedule.

    Parameters
    ----------
    cfg : Config
        ``cfg.world``, ``cfg.eye`` and ``cfg.camera`` are used.
    textures : list of (h, w) float32 arrays
        The set a new texture is drawn from (uniformly, with replacement).
    rng : numpy.random.Generator
        The only source of randomness (velocities and texture draws).
    """

    def __init__(self, cfg: Config, textures: list[np.ndarray], rng: np.random.Generator):
        if not textures:
            raise ValueError("World needs at least one texture")
        self.cfg = cfg
        self.textures = textures
        self.rng = rng
        w = cfg.world
        self.dt = w.dt                                    # seconds per iteration
        self.limits = np.array([cfg.eye.max_pan_velocity, cfg.eye.max_tilt_velocity])  # deg/s
        self.resets = np.array([cfg.eye.pan_reset, cfg.eye.tilt_reset])               # deg
        self.speeds = np.array([w.max_pan_speed, w.max_tilt_speed])                   # deg/s
        self.k = 0
        self.eye = np.zeros(2)            # (pan, tilt) angle, deg
        self.eye_velocity = np.zeros(2)   # v(k), deg/s
        self.obj = np.zeros(2)            # (theta_H, theta_V), deg
        self.obj_velocity = np.zeros(2)   # v_obj(k), deg/s
        self.texture_index = 0
        self.jumped = False               # did the last advance re-centre the eye or place a new object?
        self.recentred = False            # did it re-centre the eye (what the robot itself knows)?
        self._schedule()

    # -------------------------------------------------------------- schedule
    def _schedule(self) -> bool:
        """Texture, velocity and reversal events of frame ``k`` (paper §3.1); True if a new
        object was placed."""
        w = self.cfg.world
        placed = self.k % w.texture_interval == 0
        if placed:
            self.texture_index = int(self.rng.integers(len(self.textures)))
            self.obj[:] = gaze_angles(*self.eye)
        if self.k % w.velocity_interval == 0:
            self.obj_velocity = self.rng.uniform(-self.speeds, self.speeds)
        elif self.k % w.reversal_interval == 0:
            self.obj_velocity = -self.obj_velocity
        return placed

    def advance(self, command) -> None:
        """Integrate over ``dt`` and make ``command`` (deg/s) the eye velocity ``v(k+1)``."""
        self.move()
        self.steer(command)

    def move(self) -> None:
        """The first half of :meth:`advance`: frame ``k`` to ``k+1`` under the eye velocity
        ``v(k)`` already set (positions, resets, the schedule of frame ``k+1``). Frame ``k+1``
        does not depend on the command chosen at frame ``k`` (it sets ``v(k+1)``): the engine
        renders it while the agent codes frame ``k``."""
        self.eye += self.eye_velocity * self.dt
        reset = np.abs(self.eye) >= self.resets
        self.eye[reset] = 0.0
        self.obj += self.obj_velocity * self.dt
        self.k += 1
        placed = self._schedule()
        # the frame pair (k-1, k) then spans a jump of the image (a diagnostic; not in the state)
        self.recentred = bool(reset.any())
        self.jumped = self.recentred or placed

    def steer(self, command) -> None:
        """The second half of :meth:`advance`: ``command`` (deg/s, clipped to the eye's limits)
        through the motors becomes ``v(k+1)``."""
        self.eye_velocity = self.motors(np.clip(np.asarray(command, dtype=float), -self.limits, self.limits))

    @property
    def body(self) -> BodyConfig:
        """The body at frame ``k``: ``cfg.body`` from iteration ``body.change_at``, before it the ideal one."""
        b = self.cfg.body
        return b if self.k >= b.change_at else IDEAL_BODY

    def motors(self, command: np.ndarray) -> np.ndarray:
        """The eye velocity (deg/s) the body's motors make of a (pan, tilt) command."""
        return motor_velocity(self.body, command)

    @property
    def measuring(self) -> bool:
        """True on the last iteration before an object velocity change (paper §3.2)."""
        return (self.k + 1) % self.cfg.world.reversal_interval == 0

    @property
    def error(self) -> np.ndarray:
        """Velocity error ``v_eye(k) - v_obj(k)`` per axis, deg/s."""
        return self.eye_velocity - self.obj_velocity

    def stabilising_velocity(self) -> np.ndarray:
        """The eye velocity (deg/s, pan and tilt) that, held from frame ``k`` to ``k+1``, keeps
        on the line of sight the point of the plane that is on it at frame ``k``.

        It is ``v_obj`` only while the eye looks at the plane's centre. The object's angular
        velocity turns its centre; the point under the gaze, ``u`` away on the plane, moves
        with it, and its angle from the eye changes at ``cos^2(psi) / cos^2(theta) * v_obj``
        (for the pan axis at zero tilt), more than ``v_obj`` where the gaze is nearer the
        primary direction than the centre is: after an eye reset the gaze is 25 deg from
        where the object went. Exact over ``dt`` (the secant, not the derivative); NaN where
        the line of sight misses the plane (no point to hold)."""
        w = self.cfg.world
        d = w.plane_distance
        psi, phi = np.radians(self.eye)
        gaze = d * np.array([math.tan(psi) / math.cos(phi), math.tan(phi)])   # where the ray meets the plane
        on_plane = gaze - d * np.tan(np.radians(self.obj))
        tex = self.textures[self.texture_index]
        if np.any(np.abs(on_plane) > 0.5 * np.array([w.plane_width, w.plane_width * tex.shape[0] / tex.shape[1]])):
            return np.full(2, np.nan)
        later = d * np.tan(np.radians(self.obj + self.obj_velocity * self.dt)) + on_plane
        phi1 = math.atan(later[1] / d)
        psi1 = math.atan(later[0] / d * math.cos(phi1))
        return (np.degrees([psi1, phi1]) - self.eye) / self.dt

    @property
    def slip(self) -> np.ndarray:
        """The foveal slip ``v_eye(k) - v_stab(k)`` per axis (deg/s, :meth:`stabilising_velocity`):
        how fast the seen point leaves the line of sight, the error pursuit can see."""
        return self.eye_velocity - self.stabilising_velocity()

    # ------------------------------------------------------------- rendering
    def view(self) -> View:
        cam, w = self.cfg.camera, self.cfg.world
        tex = self.textures[self.texture_index]
        height = w.plane_width * tex.shape[0] / tex.shape[1]
        d = w.plane_distance
        centre = (d * math.tan(math.radians(self.obj[0])), d * math.tan(math.radians(self.obj[1])))
        body = self.body
        return View(rotation(*self.eye), centre, (w.plane_width, height), d, cam.focal_px * body.focal_scale,
                    (cam.width / 2, cam.height / 2), w.rotation, w.background, body.lens_k1)

    def _window_origin(self, side: int) -> tuple[int, int]:
        """Row and column of the central ``side x side`` window's top-left pixel."""
        cam = self.cfg.camera
        return (cam.height - side) // 2, (cam.width - side) // 2

    def window(self, side: int) -> np.ndarray:
        """The central ``side x side`` pixels of the current frame (all training needs)."""
        r0, c0 = self._window_origin(side)
        return self.render(self.textures[self.texture_index], self.view(), r0, c0, side, side)

    def render(self, texture: np.ndarray, view: View, row0: int, col0: int, rows: int, cols: int) -> np.ndarray:
        """The renderer (:func:`render`; the engine's world runs a compiled one)."""
        return render(texture, view, row0, col0, rows, cols)

    def frame(self) -> np.ndarray:
        """The full ``(height, width)`` camera image."""
        cam = self.cfg.camera
        return self.render(self.textures[self.texture_index], self.view(), 0, 0, cam.height, cam.width)

    # ----------------------------------------------------------------- state
    def state_dict(self) -> dict:
        return {"k": self.k, "eye": self.eye.copy(), "eye_velocity": self.eye_velocity.copy(),
                "obj": self.obj.copy(), "obj_velocity": self.obj_velocity.copy(),
                "texture_index": self.texture_index, "rng": self.rng.bit_generator.state,
                "recentred": self.recentred}

    def load_state_dict(self, s: dict) -> None:
        self.k = int(s["k"])
        self.eye = np.array(s["eye"], float)
        self.eye_velocity = np.array(s["eye_velocity"], float)
        self.obj = np.array(s["obj"], float)
        self.obj_velocity = np.array(s["obj_velocity"], float)
        self.texture_index = int(s["texture_index"])
        self.recentred = bool(s.get("recentred", False))     # absent before the efference copy existed
        self.rng.bit_generator.state = s["rng"]
