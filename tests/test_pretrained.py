"""The bundled model (pursuit.pretrained): it loads by name, holds its sense, tracks as its
provenance records, is never shadowed silently and is never written."""

import hashlib
import json

import pytest

from pursuit import Controller, pretrained
from pursuit.cli import main
from pursuit.protocol.controller import resolve
from pursuit.protocol.evaluation import evaluate
from pursuit.store import checkpoint
from pursuit.store.provenance import environment
from pursuit.textures import load_set

# Under other BLAS kernels (OPENBLAS_CORETYPE=Sandybridge, Prescott on an AVX2 host) a test's
# trajectories part after a few frames, and 20 sequences (40 measurements) move with them: the
# bundled model 0.99 / 0.45 deg/s, 1.03 / 0.53 and 0.99 / 0.60 under those two; a sibling model
# (the same weights, its sense calibrated again) 0.99 / 0.49, 1.50 / 0.97 and 1.28 / 0.51. So
# elsewhere the check is that the model tracks: within this of its record and under the paper's
# 2.6 / 2.2 (an untrained model is at ~20 / 15).
OTHER_KERNELS = 0.75      # deg/s
PAPER = (2.6, 2.2)


def test_the_bundled_file_is_the_one_its_provenance_describes():
    p = pretrained.provenance()
    data = pretrained.model_file().read_bytes()
    assert len(data) == p["bytes"] <= 3_000_000
    assert hashlib.sha256(data).hexdigest() == p["sha256"]
    state = checkpoint.load(pretrained.model_file())
    assert int(state["iteration"]) == p["iterations"] == 1_000_000
    assert state["config"]["training"]["seed"] == p["seed"] == 0


@pytest.mark.rounding
def test_the_bundled_model_tracks_at_the_error_its_provenance_records():
    ctrl = Controller.load("pretrained")
    assert ctrl.sense is not None and ctrl.iteration == 1_000_000
    want = pretrained.provenance()["check"]
    r = evaluate(ctrl, want["sequences"], want["seed"], load_set("test")).summary()
    got = (r["mae_pan"], r["mae_tilt"])
    recorded = (want["mae_pan"], want["mae_tilt"])
    here = environment()
    there = pretrained.provenance()["tested_on"]
    if here["blas"] == there["blas"] and here["packages"] == there["packages"]:
        assert got == pytest.approx(recorded, abs=1e-6)       # the same arithmetic: the same trajectories
    else:
        assert got == pytest.approx(recorded, abs=OTHER_KERNELS)
        assert got[0] < PAPER[0] and got[1] < PAPER[1]


def test_the_name_pretrained_finds_the_bundled_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve("pretrained") == pretrained.model_file()
    assert resolve(tmp_path / "elsewhere" / "pretrained") == tmp_path / "elsewhere" / "pretrained"


def test_a_run_of_yours_named_pretrained_is_taken_and_said_so(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    pretrained.copy_to(tmp_path / "pretrained")
    with pytest.warns(UserWarning, match="yours"):
        path = resolve("pretrained")
    assert path.resolve() == tmp_path / "pretrained" / "model.npz"


def test_the_bundled_model_is_never_written(tmp_path, capsys):
    assert main(["calibrate", "pretrained"]) == 2
    assert "read-only" in capsys.readouterr().err
    assert main(["test", "pretrained", "--snapshots"]) == 2
    before = pretrained.model_file().read_bytes()
    with pytest.raises(pretrained.PretrainedError, match="read-only"):
        from pursuit.training.calibration import save_sense

        save_sense("pretrained", None)
    assert pretrained.model_file().read_bytes() == before


def test_a_copy_is_a_run_directory_of_the_same_model(tmp_path, capsys):
    out = tmp_path / "mine"
    assert main(["pretrained", "--copy", str(out)]) == 0
    assert (out / "model.npz").read_bytes() == pretrained.model_file().read_bytes()
    assert {p.name for p in out.iterdir()} >= {"model.npz", "provenance.json", "config.toml"}
    assert Controller.load(out).sense is not None
    assert main(["pretrained", "--copy", str(out)]) == 2               # a model is never overwritten
    assert "already holds a model" in capsys.readouterr().err
    assert main(["pretrained", "--copy", str(out / "model.npz")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_pursuit_pretrained_prints_its_provenance(capsys):
    assert main(["pretrained"]) == 0
    out = capsys.readouterr().out
    p = pretrained.provenance()
    assert str(pretrained.model_file()) in out and p["commit"] in out
    assert f"{p['test']['mae_pan']:.2f}" in out
    assert json.loads(pretrained.PROVENANCE.read_text())["configuration"] == "default"
