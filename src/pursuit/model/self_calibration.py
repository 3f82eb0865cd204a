"""Self-calibration while it works: the body map, learned from the model's own commands.

Not the paper's; this project's addition (docs/body.md, "Self-calibration while it works").
The paper's model recalibrates to a changed body only by training on, over hundreds of
thousands of iterations. Here a trained, frozen model learns how its body maps its commands
in a few thousand frames, with no label from the world.

* **The body sense.** A second slip read-out ``s = (D / scale) w`` (:class:`SlipSense`),
  fitted like the slip sense but on commands jittered widely (8 deg/s), so that it reads
  slips far beyond the sense's few deg/s in the units of the commands.
* **What it predicts.** The pair ``(k-1, k)`` slips by ``B c(k-2) - u``: ``c`` the command
  sent, ``B`` the body's map from commands to eye velocity, ``u`` the velocity that would
  hold the image still (eq. 9's timing). While ``u`` holds, the read-out's change follows
  the sent command's change, ``ds(k) = M dc`` with ``dc = c(k-2) - c(k-3)``. In the body the
  model trained in, ``M = M0`` (fitted when it calibrates, :func:`fit_map`): how the
  read-out answers the eye's motion. In a changed body the eye moves by ``B dc``, so
  ``M = M0 B``.
* **The fit.** :class:`BodyMap` fits ``M`` at every frame by least squares with forgetting
  (a memory of ``memory`` frames), each change weighted down by its prediction error beyond
  ``huber`` deg/s (Huber's weights): a reversal of the object or a new scene changes ``s``
  by far more than the command did, and the model is not told of them. Pairs it knows span a
  jump (the efference copy of an eye reset, its jump detector) are left out.
* **What it can tell.** How strongly the read-out answers a slip depends on the photograph
  as well as on the body, by a factor common to both axes. So the fit's ``M0^-1 M`` is
  divided by that factor (:func:`one_motor`), read from the lens fit below: a sign, a swap
  and the ratio of the axes' gains are learned, and a gain common to both is left to the
  lens.
* **The lens.** The learned features cannot tell a zoom: a magnified photograph is a less
  detailed one, and they answer it less strongly though its pixels slip further. The image's
  shift between the two frames of a pair, in pixels (phase correlation,
  :func:`image_shift`), answers the pixels alone. Read through ``P0`` (its change per
  command change in the calibrated body), it is fitted the same way, ``dp = L dc``, and ``L``
  is ``z B`` for a zoom ``z``. A change common to both axes is read as the lens: ``z`` is
  ``L``'s singular value nearest 1 (:func:`nearest_one`). The model then sees its frames
  through the inverse zoom (:func:`unzoomed`), the view it trained on, and commands as before.
* **Noticing a change.** The fit follows its own prediction error. While the recent error
  (over ``recent`` changes) is ``surprise`` times its usual level, a change of the body is
  suspected, and the fit forgets over ``alert_memory`` frames instead of ``memory``: the old
  body is dropped within a few hundred frames.
* **The map in use.** ``B`` stays the identity while the fit's map is within ``deadband``
  (Frobenius norm) of it, and for the first ``warmup`` changes: the fit's noise alone must
  not move it. Beyond it the map follows the fit, until the fit is back within half the
  deadband of the identity. The zoom in use is 1 likewise while ``|log z|`` is within
  ``zoom_deadband``.
* **In training** (``training.adapt``) the map's shape is read from the pixels alone,
  ``B = L / z`` (``shape="pixels"``): the read-out was fitted on the greedy policy's command
  changes, and the exploration's changes bias it per axis; the pixels' shift does not depend
  on them.
* **Use.** The command sent is ``B^-1 v``, ``v`` the model's own command (the policy's
  changes and the sense's): the eye then moves as the model meant it to. The map's singular
  values are held within ``bounds``, so that no estimate can blow a command up.

The model's own command changes excite the fit enough: no jitter is needed while it works.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .retina import central
from .slip_sense import SlipSense


SHIFT_WINDOW = 128   # the side (pixels) of the central window whose shift the lens is read from


@dataclass
class BodySense:
    """The read-out the body map is fitted on; ``ideal``: the map ``M0`` (2x2) of its changes on
    the sent commands' changes in the body the model was calibrated in; ``pixels``: ``P0``
    (2x2), the same for the image's shift (:func:`image_shift`, pixels per frame)."""

    readout: SlipSense
    ideal: np.ndarray
    pixels: np.ndarray

    def __post_init__(self):
        for name in ("ideal", "pixels"):
            m = np.asarray(getattr(self, name), float)
            if m.shape != (2, 2) or not np.all(np.isfinite(m)):
                raise ValueError(f"a body sense needs a finite 2x2 {name} map, got shape {m.shape}")
            if abs(np.linalg.det(m)) < 1e-6:
                raise ValueError(f"a body sense needs an invertible {name} map: its reading does not follow "
                                 "the commands")
            setattr(self, name, m)

    @property
    def n_features(self) -> int:
        return self.readout.n_features

    def state_dict(self) -> dict:
        return {"readout": self.readout.state_dict(), "ideal": self.ideal.copy(), "pixels": self.pixels.copy()}

    @classmethod
    def from_state(cls, s: dict) -> "BodySense":
        if "pixels" not in s:
            raise ValueError("it predates the lens's map (pixels): pursuit calibrate MODEL --body-only")
        return cls(SlipSense.from_state(s["readout"]), s["ideal"], s["pixels"])


def huber_weight(size, huber: float):
    """Huber's weight of a prediction error of ``size`` (its norm, deg/s; or an array of them):
    1 within ``huber``, then ``huber / size``."""
    return 1.0 / np.maximum(1.0, np.asarray(size, float) / huber)


def fit_map(ds: np.ndarray, dc: np.ndarray, huber: float = 3.0, passes: int = 5) -> np.ndarray:
    """``M`` (2x2) with ``ds ~ M dc``: the read-out's changes ``ds`` (n, 2) on the sent
    commands' changes ``dc`` (n, 2), by least squares with Huber's weights (iteratively
    reweighted, ``passes`` times): what :class:`BodyMap` fits online, over all the changes."""
    ds, dc = np.asarray(ds, float), np.asarray(dc, float)
    if ds.shape != dc.shape or ds.ndim != 2 or ds.shape[1] != 2 or len(ds) < 3:
        raise ValueError(f"fit_map needs (n, 2) changes with n >= 3, got {ds.shape} and {dc.shape}")
    w = np.ones(len(ds))
    for _ in range(passes + 1):
        sxx, sxy = (dc * w[:, None]).T @ dc, (ds * w[:, None]).T @ dc
        M = sxy @ np.linalg.pinv(sxx)
        w = huber_weight(np.linalg.norm(ds - dc @ M.T, axis=1), huber)
    return M


def bounded(B: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """``B`` with its singular values clipped to ``bounds``."""
    U, sv, Vt = np.linalg.svd(B)
    return U @ np.diag(np.clip(sv, *bounds)) @ Vt


def nearest_one(B: np.ndarray) -> float:
    """``B``'s singular value nearest 1 (in ratio): its gain common to both axes, where the
    other axis's gain is taken to be one motor's change."""
    sv = np.linalg.svd(B, compute_uv=False)
    return float(sv[np.argmin(np.abs(np.log(sv)))])


def one_motor(B: np.ndarray, lens: np.ndarray | None = None) -> np.ndarray:
    """``B`` divided by the scene's gain: the map's one part the read-out can tell from the
    scene. How strongly the read-out answers a slip depends on the photograph (its detail and
    contrast), a factor common to both axes that its frames do not tell from a gain common to
    both motors or from a zoom. What they do tell is the map's shape: a sign, a swap, the
    ratio of the axes' gains. The lens fit ``lens`` (``L = z B``, in pixels, which no
    photograph scales) gives the scale: the gain is the factor that best maps ``B`` onto
    ``L / z``, ``z`` its singular value nearest 1. Without it (or where the two disagree in
    sign), the gain is ``B``'s singular value nearest 1 (:func:`nearest_one`), which reads the
    shape as a change of one motor."""
    if lens is not None:
        shape = lens / nearest_one(lens)
        gain = float(np.sum(B * shape) / np.sum(shape * shape))
        if gain > 0:
            return B / gain
    return B / nearest_one(B)


def follows(was: bool, off: float, deadband: float) -> bool:
    """Does an estimate ``off`` its identity follow the fit? It starts to beyond ``deadband``
    and stops within half of it (a hysteresis, so that the fit's noise does not toggle it)."""
    if was:
        return off >= deadband / 2
    return off > deadband


def map_text(M) -> str:
    """A 2x2 map as ``[[a, b], [c, d]]`` to two decimals."""
    (a, b), (c, d) = np.asarray(M, float)
    return f"[[{a:.2f}, {b:.2f}], [{c:.2f}, {d:.2f}]]"


def image_shift(previous: np.ndarray, current: np.ndarray, window: np.ndarray) -> np.ndarray:
    """The shift ``(columns, rows)`` in pixels of ``current`` against ``previous`` (two float32
    images of one shape), by phase correlation under the Hanning ``window``: the slip of the
    pixels, whatever the photograph's contrast (its spectrum is whitened)."""
    (dx, dy), _ = cv2.phaseCorrelate(previous, current, window)
    return np.array([dx, dy])


def unzoomed(frame: np.ndarray, side: int, zoom: float) -> np.ndarray:
    """The central ``side x side`` window of ``frame`` as a lens of focal length ``1 / zoom``
    times its own would see it: the central ``side * zoom`` pixels, resampled to ``side``.
    Where that reaches beyond the frame, the frame's mean grey fills it."""
    if zoom == 1.0:
        return central(frame, side)
    n = max(2, int(round(side * zoom)))
    h, w = frame.shape
    if n > min(h, w):
        big = np.full((max(h, n), max(w, n)), float(frame.mean()), np.float32)
        r0, c0 = (big.shape[0] - h) // 2, (big.shape[1] - w) // 2
        big[r0:r0 + h, c0:c0 + w] = frame
        frame = big
    window = np.ascontiguousarray(central(frame, n), np.float32)
    return cv2.resize(window, (side, side), interpolation=cv2.INTER_AREA if n > side else cv2.INTER_LINEAR)


class ForgettingFit:
    """``M`` (2x2) with ``ds ~ M dc``, fitted online: least squares with a memory of ``memory``
    changes, Huber's weights beyond ``huber``, and a ridge toward its last fit (``prior``).
    It follows its own prediction error: while the recent mean (over ``recent`` changes)
    exceeds ``surprise`` times its usual level (over ``memory``, kept while no change is
    suspected), a change is suspected (``alert``) and it forgets over ``alert_memory``."""

    def __init__(self, start: np.ndarray, memory: float = 600.0, huber: float = 3.0, prior: float = 1.0,
                 surprise: float = 4.0, recent: float = 25.0, alert_memory: float = 100.0):
        if not (memory >= alert_memory >= 1 and recent >= 1 and huber > 0 and prior > 0 and surprise > 1):
            raise ValueError("a body map needs memory >= alert_memory >= 1, recent >= 1, huber > 0, prior > 0 "
                             "and surprise > 1")
        self.start = np.array(start, float)
        self.memory, self.huber, self.prior = memory, huber, prior
        self.surprise, self.recent, self.alert_memory = surprise, recent, alert_memory
        self.forget()

    def forget(self) -> None:
        """Back to ``start``, with nothing seen."""
        self.sxy, self.sxx = np.zeros((2, 2)), np.zeros((2, 2))
        self.M = self.start.copy()
        self.seen = 0                         # changes fitted since it forgot
        self.error_recent = self.error_usual = None   # mean squared prediction error, recent and usual
        self.alert = False                    # is a change suspected?

    def observe(self, ds: np.ndarray, dc: np.ndarray) -> None:
        """One change ``ds`` after a change ``dc`` of the command sent."""
        r = ds - self.M @ dc                  # the prediction error of the fit so far
        self._surprised(float(np.sum(r ** 2)))
        lam = 1.0 - 1.0 / (self.alert_memory if self.alert else self.memory)
        w = float(huber_weight(np.linalg.norm(r), self.huber))
        self.seen += 1
        self.sxy = lam * self.sxy + w * np.outer(ds, dc)
        self.sxx = lam * self.sxx + w * np.outer(dc, dc)
        # the prior: the last fit, as if seen over `prior` (deg/s)^2 of command change; it holds
        # the fit where the commands do not change
        self.M = (self.sxy + self.prior * self.M) @ np.linalg.inv(self.sxx + self.prior * np.eye(2))

    _STATE = ("sxy", "sxx", "M", "seen", "error_recent", "error_usual", "alert")

    def state_dict(self) -> dict:
        return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k in self._STATE for v in [getattr(self, k)]}

    def load_state_dict(self, s: dict) -> None:
        for k in self._STATE:
            v = s[k]
            setattr(self, k, np.array(v, float) if k in ("sxy", "sxx", "M") else v)
        self.seen, self.alert = int(self.seen), bool(self.alert)

    def _surprised(self, r2: float) -> None:
        r2 = min(r2, 100.0 * self.huber ** 2)          # a new scene is one bad change, not a body
        if self.error_recent is None:
            self.error_recent = self.error_usual = r2
            return
        self.error_recent += (r2 - self.error_recent) / self.recent
        self.alert = self.error_recent > self.surprise * self.error_usual
        if not self.alert:
            self.error_usual += (r2 - self.error_usual) / self.memory


class BodyMap:
    """The map from the model's commands to the body's, and the lens's zoom, fitted as the
    model works (module docstring)."""

    def __init__(self, sense: BodySense, limits, memory: float = 600.0, deadband: float = 0.4,
                 bounds: tuple[float, float] = (0.3, 3.0), huber: float = 3.0, prior: float = 1.0,
                 surprise: float = 4.0, recent: float = 25.0, alert_memory: float = 100.0, warmup: int = 100,
                 zoom_deadband: float = 0.2, fitting: bool = True, shape: str = "features"):
        if not (deadband >= 0 and zoom_deadband >= 0 and 0 < bounds[0] <= 1 <= bounds[1] and warmup >= 0):
            raise ValueError("a body map needs deadbands >= 0, bounds around 1 and warmup >= 0")
        fit = dict(memory=memory, huber=huber, prior=prior, surprise=surprise, recent=recent,
                   alert_memory=alert_memory)
        self.sense, self.limits = sense, np.asarray(limits, float)
        self.motors = ForgettingFit(sense.ideal, **fit)     # the read-out's changes: M
        self.lens = ForgettingFit(np.eye(2), **fit)          # the image shift's, read through P0: L
        self.deadband, self.zoom_deadband, self.bounds, self.warmup = deadband, zoom_deadband, bounds, warmup
        self._ideal_inv, self._pixels_inv = np.linalg.inv(sense.ideal), np.linalg.inv(sense.pixels)
        self._hann = cv2.createHanningWindow((SHIFT_WINDOW, SHIFT_WINDOW), cv2.CV_32F)
        self.fitting = fitting   # False: the map and zoom in use stay as they are (a model trained adapting, frozen)
        if shape not in ("features", "pixels"):
            raise ValueError(f"a body map's shape is read from 'features' or 'pixels', not {shape!r}")
        self.shape = shape       # what the map's shape is read from (module docstring)
        self.forget()

    def forget(self) -> None:
        """Forget the body: back to the one the model was calibrated in."""
        self.motors.forget()
        self.lens.forget()
        self.B = np.eye(2)                    # the map in use
        self.engaged = False                  # does the map in use follow the fit?
        self.zoom = 1.0                       # the zoom in use
        self.reset()

    def reset(self) -> None:
        """A new scene: forget the last frame, readings and commands sent, not the body."""
        self._frame = self._shift = None
        self._reading = self._shift_reading = None
        self._sent = [np.zeros(2), np.zeros(2), np.zeros(2)]   # c(k-3), c(k-2), c(k-1)

    def state_dict(self) -> dict:
        """What it learned of the body and the readings of the last frame: a training checkpoint
        resumes it where it stopped, and a model trained adapting starts its test from it."""
        return {"motors": self.motors.state_dict(), "lens": self.lens.state_dict(), "B": self.B.copy(),
                "engaged": self.engaged, "zoom": self.zoom,
                "frame": None if self._frame is None else self._frame.copy(),
                **{k: None if v is None else np.array(v, float) for k, v in
                   (("shift", self._shift), ("reading", self._reading), ("shift_reading", self._shift_reading))},
                "sent": [c.copy() for c in self._sent]}

    def load_state_dict(self, s: dict) -> None:
        self.motors.load_state_dict(s["motors"])
        self.lens.load_state_dict(s["lens"])
        self.B, self.engaged, self.zoom = np.array(s["B"], float), bool(s["engaged"]), float(s["zoom"])
        self._frame = None if s["frame"] is None else np.array(s["frame"], np.float32)
        self._shift, self._reading, self._shift_reading = (None if s[k] is None else np.array(s[k], float)
                                                           for k in ("shift", "reading", "shift_reading"))
        self._sent = [np.array(c, float) for c in s["sent"]]

    @property
    def estimate(self) -> np.ndarray:
        """The fit's map of the body, ``M0^-1 M``."""
        return self._ideal_inv @ self.motors.M

    def see(self, frame: np.ndarray, side: int) -> np.ndarray:
        """A frame (float32): the central ``side x side`` window the model is to see, through
        the zoom in use; the image's shift since the previous frame is kept for :meth:`step`."""
        if min(frame.shape) < SHIFT_WINDOW:
            raise ValueError(f"a body map reads the lens from the central {SHIFT_WINDOW} pixels; the frame is "
                             f"{frame.shape}")
        if self.fitting:
            raw = np.ascontiguousarray(central(frame, SHIFT_WINDOW), np.float32)
            self._shift = None if self._frame is None else image_shift(self._frame, raw, self._hann)
            self._frame = raw
        return unzoomed(frame, side, self.zoom)

    def step(self, D: np.ndarray | None, known_jump: bool, command: np.ndarray) -> np.ndarray:
        """One frame: fit on the read-out of its odd features ``D`` (pair ``(k-1, k)``; None: no
        pair yet; ``known_jump``: the model knows the pair spans a jump) and on the image's
        shift (:meth:`see`), then the command to send for the model's ``command``, clipped
        to the eye's limits."""
        if self.fitting:
            s = None if D is None or known_jump else self.sense.readout(D)
            p = None if self._shift is None or known_jump else self._pixels_inv @ self._shift
            dc = self._sent[1] - self._sent[0]
            if s is not None and self._reading is not None:
                self.observe(s - self._reading, dc)
            if p is not None and self._shift_reading is not None:
                self.observe_lens(p - self._shift_reading, dc)
            self._reading, self._shift_reading = s, p
        sent = np.clip(np.linalg.solve(self.B, np.asarray(command, float)), -self.limits, self.limits)
        self._sent = [self._sent[1], self._sent[2], sent]
        return sent

    def observe(self, ds: np.ndarray, dc: np.ndarray) -> None:
        """One change of the read-out ``ds`` after a change ``dc`` of the command sent; the map
        in use follows (module docstring)."""
        self.motors.observe(ds, dc)
        if self.motors.seen < self.warmup or self.shape == "pixels":   # too little seen yet to tell a change
            return                                                     # from noise; or the pixels tell it
        lens = bounded(self.lens.M, self.bounds) if self.lens.seen >= self.warmup else None
        self._follow(one_motor(bounded(self.estimate, self.bounds), lens))

    def _follow(self, B: np.ndarray) -> None:
        """The map in use: ``B`` while it follows the fit (:func:`follows`), else the identity."""
        self.engaged = follows(self.engaged, float(np.linalg.norm(B - np.eye(2))), self.deadband)
        self.B = B if self.engaged else np.eye(2)

    def observe_lens(self, dp: np.ndarray, dc: np.ndarray) -> None:
        """One change of the image's shift ``dp`` (read through ``P0``) after a change ``dc`` of
        the command sent; the zoom in use follows (module docstring)."""
        self.lens.observe(dp, dc)
        if self.lens.seen < self.warmup:
            return
        L = bounded(self.lens.M, self.bounds)
        z = nearest_one(L)
        self.zoom = z if follows(self.zoom != 1.0, abs(np.log(z)), self.zoom_deadband) else 1.0
        if self.shape == "pixels":
            self._follow(L / z)
