"""A virtual eye over real footage: ``pursuit track VIDEO --run RUN --out OUT.mp4``.

A video cannot be turned, so the eye is a camera window (the model's 320x240)
that moves over each video frame: the controller sees the window, its velocity
command (deg/s) moves the window by ``v * px_per_deg`` pixels per second
(``px_per_deg = focal_px * pi / 180``, the camera's scale at its centre, with
the eye's directions: pan right, tilt up). The model runs at its own rate, one
step every ``round(fps * dt)`` video frames (3 at 30 fps and the paper's
dt = 0.1 s); between steps the window moves on at the eye's velocity, so the
annotated video shows every frame. As in the world (docs/design.md §2), the
command of a step is the velocity between the next step and the one after, and
a window that would leave the video is put back at its centre (the eye's
reset), which the next step tells the controller (``step(window,
eye_reset=True)``: the driver's efference copy, docs/design.md §6).

The result: an annotated MP4 (the camera window and the scales' foveal
windows drawn, the eye velocity written) and a CSV of the gaze, one row per
video frame. :func:`synthetic_video` writes a video of known motion (a
photograph sliding over a grey background), whose true velocity makes the
tracking error measurable.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

COLUMNS = ("frame", "time_s", "gaze_x_px", "gaze_y_px", "v_pan", "v_tilt", "step", "reset")


class VideoError(ValueError):
    """A video that cannot be read or written (the message names it)."""


@dataclass
class TrackResult:
    """The gaze over the video: one row per frame (columns :data:`COLUMNS`)."""

    rows: list[dict]
    fps: float
    frames_per_step: int

    @property
    def velocity(self) -> np.ndarray:
        """Eye velocity (deg/s, pan and tilt) at each frame, ``(frames, 2)``."""
        return np.array([[r["v_pan"], r["v_tilt"]] for r in self.rows])


def _grey(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 3:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    return frame.astype(np.float32) / 255.0


def track(video: str | Path, controller, out: str | Path | None = None, csv_path: str | Path | None = None,
          scale: float = 1.0, max_frames: int | None = None, log=None) -> TrackResult:
    """Move a virtual eye driven by ``controller`` (the Controller API) over ``video``.

    ``scale`` resizes the video's frames first (the eye's window is the model's camera,
    320x240 by default: a video smaller than that must be scaled up). Writes the annotated
    ``out`` (MP4) and the gaze ``csv_path`` if given. The camera, the eye's limits and the
    step are the controller's ``config`` where it has one, else the defaults."""
    from ..protocol.controller import check_frame
    from ..protocol.evaluation import config_of

    cfg = config_of(controller)
    cam = cfg.camera
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise VideoError(f"cannot read the video {video}")
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    if not fps > 0:
        raise VideoError(f"the video {video} does not say its frame rate")
    frames_per_step = max(1, round(fps * cfg.world.dt))
    px_per_deg = cam.focal_px * math.pi / 180.0
    limits = np.array([cfg.eye.max_pan_velocity, cfg.eye.max_tilt_velocity])
    writer = None
    rows = []
    controller.reset()
    velocity = np.zeros(2)          # v(k): the eye's velocity now
    command = np.zeros(2)           # v(k+1), from the last step
    recentred = False               # the window was put back since the last step: told to the controller
    i = 0
    try:
        while max_frames is None or i < max_frames:
            ok, raw = cap.read()
            if not ok:
                break
            if scale != 1.0:
                raw = cv2.resize(raw, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            h, w = raw.shape[:2]
            if i == 0:
                if w < cam.width or h < cam.height:
                    raise VideoError(f"the video {video} is {w}x{h} (after --scale {scale:g}), smaller than the "
                                     f"eye's {cam.width}x{cam.height} camera: scale it up")
                gaze = np.array([w / 2, h / 2])
                if out is not None:
                    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
                    if not writer.isOpened():
                        raise VideoError(f"cannot write the video {out}")
            step = i % frames_per_step == 0
            if step:
                velocity = command.copy() if i > 0 else velocity
                # the window at the gaze's sub-pixel position (bilinear), as the eye turns continuously
                window = cv2.getRectSubPix(_grey(raw), (cam.width, cam.height), (float(gaze[0] - 0.5),
                                                                                  float(gaze[1] - 0.5)))
                window = check_frame(np.clip(window, 0.0, 1.0), (cam.height, cam.width))
                command = np.clip(np.array(controller.step(window, eye_reset=recentred), float), -limits, limits)
                recentred = False
            rows.append({"frame": i, "time_s": i / fps, "gaze_x_px": float(gaze[0]), "gaze_y_px": float(gaze[1]),
                         "v_pan": float(velocity[0]), "v_tilt": float(velocity[1]), "step": int(step), "reset": 0})
            if writer is not None:
                writer.write(_annotate(raw, gaze, velocity, cfg))
            gaze = gaze + np.array([velocity[0], -velocity[1]]) * px_per_deg / fps
            half = np.array([cam.width, cam.height]) / 2
            if np.any(gaze - half < 0) or np.any(gaze + half > [w, h]):
                gaze = np.array([w / 2, h / 2])                     # the eye's reset
                rows[-1]["reset"] = 1
                recentred = True
            i += 1
            if log and i % 300 == 0:
                log(f"  {i} frames")
    finally:
        cap.release()
        if writer is not None:
            writer.release()
    if not rows:
        raise VideoError(f"the video {video} has no frames")
    if csv_path is not None:
        with open(csv_path, "w", newline="") as f:
            wr = csv.DictWriter(f, COLUMNS)
            wr.writeheader()
            wr.writerows(rows)
    return TrackResult(rows, fps, frames_per_step)


SCALE_COLOURS = {"coarser": (200, 0, 200), "coarse": (0, 200, 0), "fine": (255, 120, 0)}   # BGR


def legend(cfg) -> list[tuple[str, tuple[int, int], tuple[int, int, int]]]:
    """What :func:`_annotate` draws: ``(label, (width, height) in px, BGR colour)`` per box, the
    camera window first, then each scale's foveal window."""
    cam = cfg.camera
    boxes = [(f"camera {cam.width}x{cam.height}", (cam.width, cam.height), (255, 255, 255))]
    for s in cfg.coding.active:
        w = getattr(cfg.coding, s).window
        boxes.append((f"{s} scale {w} px", (w, w), SCALE_COLOURS[s]))
    return boxes


def _annotate(raw: np.ndarray, gaze: np.ndarray, velocity: np.ndarray, cfg) -> np.ndarray:
    """The frame with the camera window (white) and the windows of the scales that take part:
    coarser (magenta), coarse (green), fine (blue); a legend names them, and the eye's
    command is written above it."""
    img = raw.copy() if raw.ndim == 3 else cv2.cvtColor(raw, cv2.COLOR_GRAY2BGR)
    boxes = legend(cfg)
    for _, (bw, bh), colour in boxes:
        p0 = (int(round(gaze[0] - bw / 2)), int(round(gaze[1] - bh / 2)))
        cv2.rectangle(img, p0, (p0[0] + bw, p0[1] + bh), colour, 2)
    font, size, line = cv2.FONT_HERSHEY_SIMPLEX, 0.5, 20
    rows = [(f"eye {velocity[0]:+5.1f} {velocity[1]:+5.1f} deg/s", (0, 255, 255))]
    rows += [(label, colour) for label, _, colour in boxes]
    width = max(cv2.getTextSize(text, font, size, 1)[0][0] for text, _ in rows) + 34
    y0 = img.shape[0] - line * len(rows) - 8
    cv2.rectangle(img, (4, y0 - 4), (4 + width, img.shape[0] - 4), (0, 0, 0), -1)   # the legend's ground
    for k, (text, colour) in enumerate(rows):
        y = y0 + line * k + 14
        if k:                                                    # a swatch of the box's colour
            cv2.rectangle(img, (10, y - 9), (26, y + 1), colour, 2)
        cv2.putText(img, text, (32 if k else 10, y), font, size, colour, 1, cv2.LINE_AA)
    return img


def read_frame(video: str | Path, index: int) -> np.ndarray:
    """Frame ``index`` of ``video`` (BGR); a :class:`VideoError` where it has no such frame."""
    cap = cv2.VideoCapture(str(video))
    try:
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, frame = cap.read()
    finally:
        cap.release()
    if not ok:
        raise VideoError(f"cannot read frame {index} of the video {video}")
    return frame


def synthetic_video(path: str | Path, photograph: np.ndarray, velocities: list[tuple[float, float]],
                    seconds_each: float = 2.0, fps: float = 30.0, size: tuple[int, int] = (800, 600),
                    px_per_deg: float = 257.0 * math.pi / 180.0) -> np.ndarray:
    """Write a video of ``photograph`` (float in [0, 1]) sliding over a grey background at each
    of ``velocities`` (deg/s, pan right and tilt up, at ``px_per_deg``) for ``seconds_each``;
    returns the true velocity (deg/s) at each frame, ``(frames, 2)``."""
    w, h = size
    ph, pw = photograph.shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise VideoError(f"cannot write the video {path}")
    tex = (np.clip(photograph, 0, 1) * 255).astype(np.uint8)
    centre = np.array([w / 2, h / 2])
    truth = []
    try:
        for v in velocities:
            for _ in range(int(round(seconds_each * fps))):
                x0, y0 = centre - [pw / 2, ph / 2]          # sub-pixel placement, bilinear
                frame = cv2.warpAffine(tex, np.array([[1.0, 0.0, x0], [0.0, 1.0, y0]]), (w, h),
                                       flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128)
                writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
                truth.append(v)
                centre = centre + np.array([v[0], -v[1]]) * px_per_deg / fps
    finally:
        writer.release()
    return np.array(truth, float)


def protocol_velocities(pairs: int = 20, seed: int = 0, max_speed: tuple[float, float] = (25.0, 15.0)) -> list:
    """Velocities as the test protocol draws them (uniform in +-25 x +-15 deg/s), each followed by
    its reversal (so that the photograph stays in view)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(pairs):
        v = rng.uniform(-np.array(max_speed), max_speed)
        out += [tuple(v), tuple(-v)]
    return out


def segment_errors(result: TrackResult, truth: np.ndarray, frames_each: int) -> np.ndarray:
    """``|v_eye - v_obj|`` per axis at the last model step of each constant-velocity segment
    (as the test protocol measures before each velocity change), ``(segments, 2)``."""
    v = result.velocity
    out = []
    for start in range(0, min(len(truth), len(v)) - frames_each + 1, frames_each):
        steps = [i for i in range(start, start + frames_each) if result.rows[i]["step"]]
        out.append(np.abs(v[steps[-1]] - truth[steps[-1]]))
    return np.array(out)
