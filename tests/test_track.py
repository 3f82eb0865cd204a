"""pursuit track: a virtual eye over a video."""

import csv

import numpy as np
import pytest

from pursuit.cli import main
from pursuit.protocol.servo import VisualServo
from pursuit.worlds.video import COLUMNS, VideoError, protocol_velocities, segment_errors, synthetic_video, track


def test_the_calibrated_servo_tracks_a_video_of_known_motion(tmp_path, texture):
    """The geometry and the timeline of the virtual eye: a servo that pursues in the world
    pursues the same motion in a video (signs, pixels per degree, the command's latency)."""
    velocities = protocol_velocities(pairs=3, seed=1)
    truth = synthetic_video(tmp_path / "in.mp4", texture[:200, :300], velocities, seconds_each=1.0, size=(480, 360))
    result = track(tmp_path / "in.mp4", VisualServo(), tmp_path / "out.mp4", tmp_path / "gaze.csv")
    assert result.fps == 30 and result.frames_per_step == 3 and len(result.rows) == len(truth) == 180
    e = segment_errors(result, truth, 30)
    assert e.shape == (6, 2) and e.mean() < 1.0, e
    # the eye moves between the steps at its velocity: the gaze follows the photograph
    with open(tmp_path / "gaze.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 180
    assert (tmp_path / "out.mp4").stat().st_size > 10_000


def test_a_window_that_would_leave_the_video_is_put_back_at_its_centre(tmp_path, texture):
    synthetic_video(tmp_path / "in.mp4", texture[:200, :300], [(25.0, 0.0)], seconds_each=3.0, size=(400, 300))
    result = track(tmp_path / "in.mp4", VisualServo())
    resets = [r["frame"] for r in result.rows if r["reset"]]
    assert resets and all(abs(r["gaze_x_px"] - 200) <= 40 for r in result.rows)   # a 320 px window in 400


def test_video_errors_are_one_line(tmp_path, capsys, texture):
    assert main(["track", str(tmp_path / "none.mp4"), "--servo", "--out", str(tmp_path / "o.mp4")]) == 2
    assert "cannot read the video" in capsys.readouterr().err
    synthetic_video(tmp_path / "small.mp4", texture[:50, :50], [(0.0, 0.0)], seconds_each=0.2, size=(200, 150))
    assert main(["track", str(tmp_path / "small.mp4"), "--servo", "--out", str(tmp_path / "o.mp4")]) == 2
    assert "smaller than the eye's 320x240 camera" in capsys.readouterr().err
    assert main(["track", "--servo", "--out", str(tmp_path / "o.mp4")]) == 2
    assert "give a VIDEO" in capsys.readouterr().err
    with pytest.raises(VideoError, match="frame rate|cannot read"):
        (tmp_path / "bad.mp4").write_bytes(b"not a video")
        track(tmp_path / "bad.mp4", VisualServo())


def test_track_synthetic_from_the_command_line(tmp_path, capsys, monkeypatch):
    import pursuit.worlds.video as tr

    monkeypatch.setattr(tr, "protocol_velocities", lambda seed=0: [(10.0, 5.0), (-10.0, -5.0)])
    assert main(["track", "--synthetic", "--servo", "--out", str(tmp_path / "sub" / "s.mp4")]) == 0
    out = capsys.readouterr().out
    assert "tracking error before each velocity change (2)" in out
    err = [float(x) for x in out.split("MAE pan ")[1].split(" deg/s")[0].replace("tilt ", "").split(", ")]
    assert np.max(err) < 1.0
    assert (tmp_path / "sub" / "s.png").stat().st_size > 10_000 and "wrote" in out.splitlines()[-1]


def test_the_video_names_each_box_in_a_legend(tmp_path, texture):
    from pursuit.config import Config
    from pursuit.worlds.video import _annotate, legend

    cfg = Config()
    labels = [label for label, _, _ in legend(cfg)]
    assert labels == ["camera 320x240", "coarser scale 192 px", "coarse scale 96 px", "fine scale 72 px"]
    paper = cfg.override(["coding.scales=coarse+fine"])
    assert [label.split()[0] for label, _, _ in legend(paper)] == ["camera", "coarse", "fine"]
    raw = np.full((600, 800), 128, np.uint8)
    img = _annotate(raw, np.array([400.0, 300.0]), np.zeros(2), cfg)
    corner = img[-110:, :200]
    for _, _, colour in legend(cfg):                                    # each box's colour is in the legend
        assert np.any(np.all(corner == colour, axis=-1)), colour


def test_any_controller_drives_the_eye_over_a_video(tmp_path, texture):
    """A Controller of one's own, with no config: the default camera and eye; a still eye's
    gaze stays where it started."""

    class StillEye:
        def reset(self):
            pass

        def step(self, frame, *, eye_reset=False):
            assert frame.shape == (240, 320)
            return 0.0, 0.0

    synthetic_video(tmp_path / "in.mp4", texture[:200, :300], [(10.0, 0.0)], seconds_each=1.0, size=(400, 300))
    result = track(tmp_path / "in.mp4", StillEye())
    assert len(result.rows) == 30 and all(r["gaze_x_px"] == 200 and r["v_pan"] == 0 for r in result.rows)


def test_the_step_after_the_window_is_put_back_says_so(tmp_path, texture):
    """The driver's efference copy: eye_reset=True on the first step after a reset, else False."""

    class Pursues:
        def __init__(self):
            self.told = []

        def reset(self):
            pass

        def step(self, frame, *, eye_reset=False):
            self.told.append(eye_reset)
            return 25.0, 0.0

    synthetic_video(tmp_path / "in.mp4", texture[:200, :300], [(0.0, 0.0)], seconds_each=3.0, size=(400, 300))
    ctrl = Pursues()
    result = track(tmp_path / "in.mp4", ctrl)
    steps = [r for r in result.rows if r["step"]]
    assert len(steps) == len(ctrl.told) == 30
    reset_frames = [r["frame"] for r in result.rows if r["reset"]]
    assert reset_frames
    # each reset happens between two steps; the step after it (the next frame that steps) is told
    expected = [any(prev["frame"] <= f < s["frame"] for f in reset_frames)
                for prev, s in zip([{"frame": -1}] + steps[:-1], steps)]
    assert ctrl.told == expected and any(expected)
