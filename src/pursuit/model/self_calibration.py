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
  divided by its singular value nearest 1 (:func:`one_motor`): a sign, a swap and the ratio of
  the axes' gains are learned, and a change is read as a change of one motor. A gain common
  to both motors, or a zoom, is not learned.
* **Noticing a change.** The fit follows its own prediction error. While the recent error
  (over ``recent`` changes) is ``surprise`` times its usual level, a change of the body is
  suspected, and the fit forgets over ``alert_memory`` frames instead of ``memory``: the old
  body is dropped within a few hundred frames.
* **The map in use.** ``B`` stays the identity while the fit's map is within ``deadband``
  (Frobenius norm) of it, and for the first ``warmup`` changes: the fit's noise alone must
  not move it. Beyond it the map follows the fit, until the fit is back within half the
  deadband of the identity.
* **Use.** The command sent is ``B^-1 v``, ``v`` the model's own command (the policy's
  changes and the sense's): the eye then moves as the model meant it to. The map's singular
  values are held within ``bounds``, so that no estimate can blow a command up.

The model's own command changes excite the fit enough: no jitter is needed while it works.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .slip_sense import SlipSense


@dataclass
class BodySense:
    """The read-out the body map is fitted on, and ``ideal``: the map ``M0`` (2x2) of its
    changes on the sent commands' changes in the body the model was calibrated in."""

    readout: SlipSense
    ideal: np.ndarray

    def __post_init__(self):
        self.ideal = np.asarray(self.ideal, float)
        if self.ideal.shape != (2, 2) or not np.all(np.isfinite(self.ideal)):
            raise ValueError(f"a body sense needs a finite 2x2 ideal map, got shape {self.ideal.shape}")
        if abs(np.linalg.det(self.ideal)) < 1e-6:
            raise ValueError("a body sense needs an invertible ideal map: its read-out does not follow the commands")

    @property
    def n_features(self) -> int:
        return self.readout.n_features

    def state_dict(self) -> dict:
        return {"readout": self.readout.state_dict(), "ideal": self.ideal.copy()}

    @classmethod
    def from_state(cls, s: dict) -> "BodySense":
        return cls(SlipSense.from_state(s["readout"]), s["ideal"])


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


def one_motor(B: np.ndarray) -> np.ndarray:
    """``B`` divided by its singular value nearest 1 (in ratio): the map's one part a camera can
    tell from the scene. How strongly the read-out answers a slip depends on the photograph
    (its detail and contrast), a factor common to both axes that no frame tells from a gain
    common to both motors or from a zoom. What the frames do tell is the map's shape: a sign,
    a swap, the ratio of the axes' gains. Taking the gain nearest 1 as unchanged reads that
    shape as a change of one motor."""
    sv = np.linalg.svd(B, compute_uv=False)
    return B / sv[np.argmin(np.abs(np.log(sv)))]


class BodyMap:
    """The map from the model's commands to the body's, fitted as the model works (module docstring)."""

    def __init__(self, sense: BodySense, limits, memory: float = 600.0, deadband: float = 0.4,
                 bounds: tuple[float, float] = (0.3, 3.0), huber: float = 3.0, prior: float = 1.0,
                 surprise: float = 4.0, recent: float = 25.0, alert_memory: float = 100.0, warmup: int = 100):
        if not (memory >= alert_memory >= 1 and recent >= 1 and deadband >= 0 and 0 < bounds[0] <= 1 <= bounds[1]
                and huber > 0 and prior > 0 and surprise > 1 and warmup >= 0):
            raise ValueError("a body map needs memory >= alert_memory >= 1, recent >= 1, deadband >= 0, bounds "
                             "around 1, huber > 0, prior > 0, surprise > 1 and warmup >= 0")
        self.sense, self.limits = sense, np.asarray(limits, float)
        self.memory, self.deadband, self.bounds, self.huber, self.prior = memory, deadband, bounds, huber, prior
        self.surprise, self.recent, self.alert_memory, self.warmup = surprise, recent, alert_memory, warmup
        self._ideal_inv = np.linalg.inv(sense.ideal)
        self.forget()

    def forget(self) -> None:
        """Forget the body: back to the one the model was calibrated in."""
        self.sxy, self.sxx = np.zeros((2, 2)), np.zeros((2, 2))
        self.M = self.sense.ideal.copy()
        self.B = np.eye(2)                    # the map in use
        self.engaged = False                  # does the map in use follow the fit?
        self.seen = 0                         # changes fitted since it forgot the body
        self.error_recent = self.error_usual = None   # mean squared prediction error, recent and usual
        self.alert = False                    # is a change of the body suspected?
        self.reset()

    def reset(self) -> None:
        """A new scene: forget the last reading and the commands sent, not the body."""
        self._reading = None
        self._sent = [np.zeros(2), np.zeros(2), np.zeros(2)]   # c(k-3), c(k-2), c(k-1)

    @property
    def estimate(self) -> np.ndarray:
        """The fit's map of the body, ``M0^-1 M``."""
        return self._ideal_inv @ self.M

    def step(self, D: np.ndarray | None, known_jump: bool, command: np.ndarray) -> np.ndarray:
        """One frame: fit on the read-out of its odd features ``D`` (pair ``(k-1, k)``; None: no
        pair yet; ``known_jump``: the model knows the pair spans a jump), then the command to
        send for the model's ``command``, clipped to the eye's limits."""
        s = None if D is None or known_jump else self.sense.readout(D)
        if s is not None and self._reading is not None:
            self.observe(s - self._reading, self._sent[1] - self._sent[0])
        self._reading = s
        sent = np.clip(np.linalg.solve(self.B, np.asarray(command, float)), -self.limits, self.limits)
        self._sent = [self._sent[1], self._sent[2], sent]
        return sent

    def observe(self, ds: np.ndarray, dc: np.ndarray) -> None:
        """One change of the read-out ``ds`` after a change ``dc`` of the command sent; the map
        in use follows (module docstring)."""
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
        B = one_motor(bounded(self.estimate, self.bounds))
        off = np.linalg.norm(B - np.eye(2))
        if self.seen < self.warmup:            # too little seen yet to tell a change from noise
            return
        if self.engaged and off < self.deadband / 2:
            self.engaged = False
        elif not self.engaged and off > self.deadband:
            self.engaged = True
        self.B = B if self.engaged else np.eye(2)

    def _surprised(self, r2: float) -> None:
        """Follow the prediction error: a change is suspected while its recent mean (over
        ``recent`` changes) exceeds ``surprise`` times its usual level (over ``memory``, kept
        while no change is suspected); the fit then forgets over ``alert_memory`` instead."""
        r2 = min(r2, 100.0 * self.huber ** 2)          # a new scene is one bad change, not a body
        if self.error_recent is None:
            self.error_recent = self.error_usual = r2
            return
        self.error_recent += (r2 - self.error_recent) / self.recent
        self.alert = self.error_recent > self.surprise * self.error_usual
        if not self.alert:
            self.error_usual += (r2 - self.error_usual) / self.memory

