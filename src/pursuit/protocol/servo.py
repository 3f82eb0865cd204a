"""A calibrated visual servo: what a roboticist would use instead of the learned model.

The retinal slip between two successive frames is measured by phase correlation
on the central window the coarse scale sees (OpenCV's ``phaseCorrelate``, a Hann
window against edge effects), converted to deg/s with the calibration's pixels per
degree, and added to the eye velocity the servo believes it commanded (its motor
model) to estimate the object's velocity, which it then commands::

    v_obj(k-1) ~ v_eye(k-1) + slip(k-1, k) / (px_per_deg * dt)
    command(k) = motor^-1(v_obj(k-1))        (sets v(k+1), docs/design.md §4)

With a true calibration this cancels a constant slip in two frames. The
calibration is a body (:class:`pursuit.config.BodyConfig`): its focal length
gives the pixels per degree at the image centre (a radial distortion does not
change it there), its motor gains and axis swap the motor model. Calibrated for
the ideal body and run in a changed one, it keeps its old calibration, as a
calibrated controller does until someone recalibrates it.

A pair whose correlation peak is weak (``min_response``: no clear common shift,
e.g. across an eye reset or a new scene) is not trusted: the servo keeps its
previous estimate of the object's velocity.

It has the Controller API (``reset``, ``step(frame)``, ``config``), so the test
protocol (:func:`pursuit.protocol.evaluation.evaluate`) measures it as it measures a model.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..config import BodyConfig, Config, ConfigError
from ..model.retina import central
from ..model.world import motor_command, motor_velocity
from .controller import check_frame

MIN_RESPONSE = 0.25  # chosen on the training textures (docs/body.md): jump pairs fall below it, slips do not


class VisualServo:
    """Phase-correlation velocity servo, calibrated for ``calibration`` (default: the ideal body)."""

    def __init__(self, cfg: Config | None = None, calibration: BodyConfig | None = None,
                 min_response: float = MIN_RESPONSE):
        self.cfg = cfg or Config()
        self.calibration = calibration or BodyConfig()
        c = self.calibration
        if c.pan_gain == 0 or c.tilt_gain == 0:
            raise ConfigError("a servo cannot be calibrated for a motor of gain 0")
        cam = self.cfg.camera
        self.shape = (cam.height, cam.width)
        self.window = self.cfg.coding.coarse.window
        self.px_per_deg = cam.focal_px * c.focal_scale * math.pi / 180.0
        self.limits = np.array([self.cfg.eye.max_pan_velocity, self.cfg.eye.max_tilt_velocity])
        self.min_response = min_response
        self._hann = cv2.createHanningWindow((self.window, self.window), cv2.CV_64F)
        self.iteration = None
        self.reset()

    @property
    def config(self) -> Config:
        return self.cfg

    def reset(self) -> None:
        """Forget the previous frame; the eye is taken to be at rest."""
        self._previous = None
        self._commands = [np.zeros(2), np.zeros(2)]    # the commands of steps k-2 and k-1
        self._object = np.zeros(2)

    def slip(self, previous: np.ndarray, current: np.ndarray) -> tuple[np.ndarray, float]:
        """Image motion from ``previous`` to ``current`` (deg/s, (pan, tilt): right and up
        positive) and the correlation peak's strength."""
        (dx, dy), response = cv2.phaseCorrelate(previous, current, self._hann)
        dt = self.cfg.world.dt
        return np.array([dx, -dy]) / (self.px_per_deg * dt), float(response)

    def step(self, frame, *, eye_reset: bool = False) -> tuple[float, float]:
        """The command ``(v_pan, v_tilt)`` in deg/s for the frame after this one."""
        img = central(check_frame(frame, self.shape), self.window).astype(np.float64)
        if self._previous is not None:
            slip, response = self.slip(self._previous, img)
            if response >= self.min_response:
                # the eye velocity its calibration says the command of step k-2 made, plus the slip
                self._object = motor_velocity(self.calibration, self._commands[0]) + slip
        self._previous = img
        command = np.clip(motor_command(self.calibration, self._object), -self.limits, self.limits)
        self._commands = [self._commands[1], command]
        return float(command[0]), float(command[1])
