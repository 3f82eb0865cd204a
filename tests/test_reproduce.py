import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pursuit.experiments.reproduce import ANGLES, PRESETS, claims, orientation_shift, plan, reproduce
from pursuit.experiments.reproduce.plan import BODY_CHANGES


def test_plan_puts_parents_first():
    for preset in (p for p in PRESETS.values() if p.kind != "beyond"):
        runs = plan(preset)
        names = [r.name for r in runs]
        assert len(set(names)) == len(names)
        for i, r in enumerate(runs):
            if r.parent:
                assert r.parent in names[:i]
                adapting = r.name.startswith("body_adapt/")       # the default, trained on adapting
                assert r.iterations == (preset.iterations + preset.adapt_training if adapting
                                        else preset.perturbed_iterations)
                assert adapting == ("training.adapt=true" in r.overrides) == r.parent.startswith("default/")
        assert sum(r.name.startswith("two_scale/") for r in runs) == preset.trials
        branches = 2 * len(BODY_CHANGES) + 1 if preset.kind == "body" else len(ANGLES)   # body: and the control
        assert sum(r.parent is not None for r in runs) == preset.trials * branches
    paper = PRESETS["paper"]
    assert (paper.iterations, paper.perturbed_iterations, paper.trials, paper.sequences) == (1_000_000, 1_500_000, 4, 200)


def _orientations(centre, rng, n=576):
    o = rng.uniform(-90, 90, n)
    w = np.exp(-0.5 * (((o - centre + 90) % 180 - 90) / 15) ** 2) + 0.05 * rng.random(n)
    return {"orientation": o.tolist(), "norm": (w / w.max()).tolist()}


@pytest.mark.parametrize("angle", [30, 90, -40])
def test_orientation_shift_finds_the_lag(angle):
    rng = np.random.default_rng(0)
    nominal, shifted = _orientations(0, rng), _orientations(angle, rng)
    got = orientation_shift(nominal, shifted, weighted=True)
    assert abs(((got - angle) + 90) % 180 - 90) <= 10


def _results(onset=20.0, two_scale=2.0):
    trial = {"mae_pan": 2.4, "mae_tilt": 2.0, "sd_pan": 2, "sd_tilt": 2}
    speeds = [{"speed": s, "mae": 1.0 if s < onset else 5.0, "sd": 1.0} for s in range(0, 41, 5)]
    rng = np.random.default_rng(1)
    rot = {"iteration": [1], "mean": [1], "sd": [0], "pre": [2.0], "peak": [8.0], "final": [3.0], "tests": [trial]}
    return {"fig5": {"initial": trial, "trials": [trial, trial]},
            "fig7": speeds,
            "fig8": {"fine": [{"mae_pan": 4.0}], "coarse": [{"mae_pan": 3.0}], "two_scale": [{"mae_pan": two_scale}]},
            "fig9": {"pan": {"actions": [-32, -16, -8, -4, 0, 4, 8, 16, 32],
                             "trials": [{"fine": [1, 1, 2, 3, 3, 3, 2, 1, 1], "coarse": [3, 3, 2, 1, 1, 1, 2, 3, 3]}]}},
            "fig10": {"30": rot, "90": rot},
            "fig11": {"models": {"nominal": _orientations(0, rng)}, "shifts": {"30": {"weights": -30, "density": 0},
                                                                               "90": {"weights": 50, "density": 0}}}}


def test_claims_follow_their_rules():
    c = claims(_results(), PRESETS["quick"])
    assert [x.reproduced for x in c] == [True, True, True, True, True, True, True, True, False]
    c = claims(_results(onset=35.0, two_scale=3.5), PRESETS["quick"])
    assert not c[1].reproduced and not c[2].reproduced
    assert "onset at 35" in c[2].found


@pytest.mark.slow
def test_smoke_preset_end_to_end_interrupted_and_continued(tmp_path):
    out = tmp_path / "repro"
    proc = subprocess.Popen([sys.executable, "-m", "pursuit.cli", "reproduce", "--preset", "smoke",
                             "--out", str(out), "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.time() + 120
    while not list(out.glob("runs/*/*/checkpoint.npz")) and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    text = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 130, text
    assert "continue where it stopped" in text

    log = []
    report = reproduce("smoke", out, workers=2, log=log.append)
    md = report.read_text()
    assert "preset 'smoke'" in md and md.count("| yes |") + md.count("| **no** |") == 9
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 7
    for fig in ("fig5_errors", "fig6_examples", "fig7_speed", "fig8_scales", "fig9_weights",
                "fig10_perturbation", "fig11_orientations"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 1000
        assert (out / "figures" / f"{fig}.pdf").is_file()
    state = json.loads((out / "reproduce.json").read_text())
    assert state["invocations"] == 2 and set(state["training_s"]) == {r.name for r in plan(PRESETS["smoke"])}

    # a third time: nothing to train, every analysis reused
    log.clear()
    reproduce("smoke", out, workers=2, log=log.append)
    assert not any(line.startswith("training") or line.strip().endswith("...") for line in log), log

    with pytest.raises(Exception, match="holds a reproduction with preset 'smoke'"):
        reproduce("quick", out)


def test_a_run_is_trained_by_one_process_at_a_time(tmp_path):
    import os
    import socket

    from pursuit.config import ConfigError
    from pursuit.experiments.cluster import RunLock

    d = tmp_path / "run"
    me = f"{socket.gethostname()} {os.getpid()}"
    with RunLock(d):
        assert (d / ".lock").read_text() == me
        with pytest.raises(ConfigError, match="is being trained by process"):
            RunLock(d).__enter__()
    assert not (d / ".lock").exists()
    (d / ".lock").write_text(f"{socket.gethostname()} 999999999")     # a process that is gone: taken over
    with RunLock(d):
        assert (d / ".lock").read_text() == me
    (d / ".lock").write_text("another-host 1")        # another host's live lease: kept
    with pytest.raises(ConfigError, match="process 1 on another-host"):
        RunLock(d).__enter__()
    old = time.time() - RunLock.LEASE - 1             # ... until it is no longer refreshed
    os.utime(d / ".lock", (old, old))
    with RunLock(d):
        assert (d / ".lock").read_text() == me


def test_a_run_lock_can_wait_for_its_holder_to_let_go(tmp_path):
    """A retry waits for the process it replaces (an orphaned training saving its state)."""
    import threading

    from pursuit.experiments.cluster import RunLock

    d = tmp_path / "run"
    held = RunLock(d).__enter__()
    threading.Timer(0.5, held.__exit__, (None, None, None)).start()
    t = time.monotonic()
    with RunLock(d, wait=10):
        assert 0.4 < time.monotonic() - t < 5
    (d / ".lock").write_text("")                      # a writer between open and write: held ...
    with pytest.raises(Exception, match="a process taking the lock"):
        RunLock(d).__enter__()
    old = time.time() - 10
    os.utime(d / ".lock", (old, old))                 # ... unless it died there
    with RunLock(d):
        pass


def test_models_along_a_run_are_one_per_iteration_in_order(small_cfg, texture, tmp_path):
    from pursuit.experiments.reproduce.analyses import models_along
    from pursuit.store import checkpoint
    from pursuit.training import train

    cfg = small_cfg.override(["training.iterations=100", "training.snapshot_every=50"])
    train(cfg, tmp_path, progress=False, textures=[texture])
    paths = models_along(tmp_path)
    assert [checkpoint.iteration(p) for p in paths] == [0, 50, 100]
    assert paths[0].name == "initial.npz" and all(p.parent.name == "snapshots" for p in paths[1:])
