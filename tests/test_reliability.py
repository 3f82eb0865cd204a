"""Checkpoints never lose work, and bad input fails with a clear message."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pursuit.model.agent import NumericalError
from pursuit.store import checkpoint
from pursuit.store.checkpoint import CheckpointError
from pursuit.textures import TextureError, load_set, read_image
from pursuit.training import train


def _state():
    return {"a": np.arange(5.0), "b": {"c": [1, 2, {"d": np.eye(2)}], "e": "text"}, "n": 3}


def test_round_trip_and_previous_kept(tmp_path):
    p = tmp_path / "c.npz"
    checkpoint.save(p, _state())
    s = checkpoint.load(p)
    np.testing.assert_array_equal(s["b"]["c"][2]["d"], np.eye(2))
    assert s["b"]["e"] == "text" and s["n"] == 3
    checkpoint.save(p, {"n": 4}, keep_previous=True)
    assert checkpoint.load(p)["n"] == 4
    assert checkpoint.load(checkpoint.previous(p))["n"] == 3
    assert not list(tmp_path.glob("*.tmp"))


def test_the_checkpoint_never_goes_missing_while_it_is_replaced(tmp_path, monkeypatch):
    """A reader (a monitor, a resume after a kill at any instant) always finds ``path``:
    at every rename inside ``save`` the checkpoint is in place."""
    p = tmp_path / "c.npz"
    checkpoint.save(p, {"n": 1})
    renames = []

    def replace(src, dst):
        assert p.exists(), f"{p.name} missing while {Path(src).name} -> {Path(dst).name}"
        renames.append(Path(dst).name)
        os.rename(src, dst)

    monkeypatch.setattr(checkpoint.os, "replace", replace)
    checkpoint.save(p, {"n": 2}, keep_previous=True)
    checkpoint.save(p, {"n": 3}, keep_previous=True)
    assert renames == ["c.prev.npz", "c.npz"] * 2
    assert checkpoint.load(p)["n"] == 3 and checkpoint.load(checkpoint.previous(p))["n"] == 2


def test_a_cached_value_is_read_back_only_under_its_key(tmp_path):
    p = tmp_path / "r.json"
    assert checkpoint.read_cached(p, [1]) is None                      # missing
    checkpoint.write_json(p, {"key": [1, "a"], "value": {"mae": 2.5}})
    assert checkpoint.read_cached(p, [1, "a"]) == ({"mae": 2.5},)
    assert checkpoint.read_cached(p, [2, "a"]) is None                 # another key
    p.write_text('{"key": [1, "a"], "val')                             # damaged
    assert checkpoint.read_cached(p, [1, "a"]) is None
    p.write_text("[1, 2]")                                             # not a saved value
    assert checkpoint.read_cached(p, [1, "a"]) is None
    assert not list(tmp_path.glob("*.tmp"))


def test_truncated_or_altered_checkpoint_is_detected(tmp_path):
    p = tmp_path / "c.npz"
    checkpoint.save(p, {"big": np.random.default_rng(0).random(5000)})
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        checkpoint.load(p)
    # a flipped byte inside an array member: the zip's own CRC or our checksum catches it
    raw = bytearray(data)
    raw[len(raw) // 2] ^= 0xFF
    p.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="corrupt"):
        checkpoint.load(p)


def test_other_format_version_and_foreign_files(tmp_path, monkeypatch):
    p = tmp_path / "c.npz"
    monkeypatch.setattr(checkpoint, "VERSION", 99)
    checkpoint.save(p, {"n": 1})
    monkeypatch.undo()
    with pytest.raises(CheckpointError, match="format version 99"):
        checkpoint.load(p)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(CheckpointError, match="not a pursuit checkpoint"):
        checkpoint.load(tmp_path / "other.npz")
    with pytest.raises(CheckpointError, match="does not exist"):
        checkpoint.load(tmp_path / "none.npz")


def test_resume_falls_back_to_the_previous_checkpoint(small_cfg, texture, tmp_path):
    full = small_cfg.override(["training.iterations=300"])
    train(full, tmp_path / "a", progress=False, textures=[texture])
    b = tmp_path / "b"
    train(small_cfg.override(["training.iterations=250"]), b, progress=False, textures=[texture])
    (b / "checkpoint.npz").write_bytes(b"garbage")      # the newest checkpoint is damaged
    res = train(full, b, progress=False, textures=[texture])
    assert res.resumed_from == 200                       # the one it replaced
    assert (b / "checkpoint.damaged.npz").read_bytes() == b"garbage"   # set aside, not deleted
    assert checkpoint.load(checkpoint.previous(b / "checkpoint.npz"))["iteration"] == 200  # still the good one
    sa, sb = checkpoint.load(tmp_path / "a" / "model.npz"), checkpoint.load(b / "model.npz")
    np.testing.assert_array_equal(sa["agent"]["ac"]["W_pan"], sb["agent"]["ac"]["W_pan"])
    np.testing.assert_array_equal(sa["agent"]["coders"]["fine"]["D"], sb["agent"]["coders"]["fine"]["D"])


def test_no_readable_checkpoint_is_an_error_not_a_restart(small_cfg, texture, tmp_path):
    train(small_cfg.override(["training.iterations=100"]), tmp_path, progress=False, textures=[texture])
    for name in ("checkpoint.npz", "checkpoint.prev.npz"):
        (tmp_path / name).write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="no readable checkpoint"):
        train(small_cfg.override(["training.iterations=200"]), tmp_path, progress=False, textures=[texture])
    assert (tmp_path / "initial.npz").exists() and (tmp_path / "metrics.csv").exists()


def test_non_finite_values_stop_training_and_keep_the_last_checkpoint(small_cfg, texture, tmp_path, monkeypatch):
    cfg = small_cfg.override(["training.iterations=100"])
    train(cfg, tmp_path, progress=False, textures=[texture])
    good = checkpoint.load(tmp_path / "checkpoint.npz")
    from pursuit.engine import sparse

    real = sparse.CompiledSparseCoder._stepped   # runs after every learning step

    def poisoned(self):
        real(self)
        if self.cfg.window == 72:
            self.D[0, 0] = np.nan

    monkeypatch.setattr(sparse.CompiledSparseCoder, "_stepped", poisoned)
    with pytest.raises(NumericalError, match=r"fine scale at iteration 10\d"):
        train(cfg.override(["training.iterations=200"]), tmp_path, progress=False, textures=[texture])
    assert checkpoint.load(tmp_path / "checkpoint.npz")["iteration"] == good["iteration"] == 100


def test_bad_textures(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"not an image")
    with pytest.raises(TextureError, match="broken.png: cannot be read"):
        read_image(tmp_path / "broken.png")
    import cv2

    cv2.imwrite(str(tmp_path / "small.png"), (np.random.default_rng(0).random((40, 60)) * 255).astype(np.uint8))
    with pytest.raises(TextureError, match="smaller than"):
        read_image(tmp_path / "small.png")
    cv2.imwrite(str(tmp_path / "flat.png"), np.full((200, 200), 128, np.uint8))
    with pytest.raises(TextureError, match="constant"):
        read_image(tmp_path / "flat.png")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(TextureError, match="holds no image files"):
        load_set(str(empty))
    with pytest.raises(TextureError, match="does not exist"):
        load_set(str(tmp_path / "nowhere"))


def test_user_texture_folder(tmp_path):
    import cv2

    rng = np.random.default_rng(1)
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"t{i}.png"), (rng.random((128, 160, 3)) * 255).astype(np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    textures = load_set(str(tmp_path))
    assert len(textures) == 2 and textures[0].shape == (128, 160) and textures[0].dtype == np.float32
    from pursuit.textures import set_names

    assert set_names(str(tmp_path)) == ["t0.png", "t1.png"]   # the names --per-texture prints, in order


KILL_SCRIPT = """
import sys
from pursuit.config import Config
from pursuit.training import train
cfg = Config().override(sys.argv[2:])
train(cfg, sys.argv[1], progress=False)
"""


@pytest.mark.rounding
@pytest.mark.slow
def test_sigkill_at_random_points_then_resume_is_bit_identical(tmp_path, texture_folder):
    """Kill training with SIGKILL 20 times at random moments (checkpoints every 10 iterations,
    so kills land inside checkpoint writes too), resume each time: the final model equals an
    uninterrupted run, bit for bit, and the run directory is readable after every kill."""
    folder = texture_folder
    rng = np.random.default_rng(2)
    sets = [f"world.textures={folder}", "coding.coarse.n_bases=24", "coding.fine.n_bases=24",
            "coding.fine.stride=8",                 # checkpoints under kills, not the model: 81 fine patches
            "training.iterations=10000", "training.checkpoint_every=10", "training.metrics_every=50",
            "training.snapshot_every=0", "training.mae_window=20", "training.threads=1", "sense.calibrate=false"]
    script = tmp_path / "run.py"
    script.write_text(KILL_SCRIPT)
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def run(out, kill=False):
        """Run to the end, or SIGKILL a random moment (0-0.3 s) after the run's first new
        checkpoint, so that every restart makes some progress, but never much."""
        ckpt = out / "checkpoint.npz"

        def mtime():
            try:
                return ckpt.stat().st_mtime_ns
            except FileNotFoundError:
                return None

        before = mtime()
        p = subprocess.Popen([sys.executable, str(script), str(out), *sets], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if not kill:
            _, err = p.communicate(timeout=600)
            assert p.returncode == 0, err.decode()[-2000:]
            return
        deadline = time.time() + 120
        while time.time() < deadline and p.poll() is None:
            if mtime() not in (None, before):
                time.sleep(float(rng.uniform(0.0, 0.3)))
                break
            time.sleep(0.01)
        assert p.poll() is None, "the run ended before it could be killed"
        p.send_signal(signal.SIGKILL)
        p.wait()

    run(tmp_path / "ref")
    out = tmp_path / "killed"
    reached = []
    for _ in range(20):
        run(out, kill=True)
        # the run directory stays usable after every kill
        try:
            state = checkpoint.load(out / "checkpoint.npz")
        except CheckpointError:
            state = checkpoint.load(out / "checkpoint.prev.npz")
        reached.append(state["iteration"])
    assert not (out / "model.npz").exists() and reached == sorted(reached) and reached[-1] < 10000
    run(out)
    ref, got = checkpoint.load(tmp_path / "ref" / "model.npz"), checkpoint.load(out / "model.npz")
    assert got["iteration"] == ref["iteration"] == 10000
    for name in ("coarse", "fine"):
        np.testing.assert_array_equal(got["agent"]["coders"][name]["D"], ref["agent"]["coders"][name]["D"])
        np.testing.assert_array_equal(got["agent"]["coders"][name]["G"], ref["agent"]["coders"][name]["G"])
    for key in ("W_pan", "W_tilt", "w_pan", "w_tilt", "v"):
        np.testing.assert_array_equal(got["agent"]["ac"][key], ref["agent"]["ac"][key])
    assert got["world"]["rng"] == ref["world"]["rng"]
    assert got["agent"]["explore"] == ref["agent"]["explore"]
