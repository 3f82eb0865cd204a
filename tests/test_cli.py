import json

import pytest

from pursuit.cli import main

SMALL = ["--set", "coding.coarse.n_bases=24", "--set", "coding.fine.n_bases=24",
         "--set", "training.metrics_every=20", "--set", "training.checkpoint_every=20",
         "--set", "sense.calibrate=false", "--quiet"]    # the slip sense: tests of its own


def test_train_test_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--iterations", "40", "--seed", "3", "--out", str(out), *SMALL]) == 0
    assert "40 iterations" in capsys.readouterr().out
    assert main(["test", str(out), "--sequences", "2", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {"mae_pan", "mae_tilt", "sd_pan", "sd_tilt", "initial"} <= set(res)
    assert res["measurements"] == 4
    assert main(["test", str(out), "--sequences", "2"]) == 0
    table = capsys.readouterr().out
    assert "initial" in table and "trained" in table and "paper" in table
    assert main(["plot", str(out)]) == 0
    assert (out / "training.png").stat().st_size > 1000
    capsys.readouterr()
    assert main(["test", str(out), "--sequences", "6", "--per-texture", "--reset-each-sequence", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    per = res["per_texture"]
    assert set(per) <= {"chelsea", "coffee", "grace_hopper", "motorcycle_left"}
    assert sum(r["measurements"] for r in per.values()) == 12 and res["reset_each_sequence"] is True
    mean_pan = sum(r["mae_pan"] * r["measurements"] for r in per.values()) / 12
    assert mean_pan == pytest.approx(res["mae_pan"])
    assert main(["test", str(out), "--sequences", "2", "--per-texture", "--by-speed"]) == 0
    table = capsys.readouterr().out
    assert "per texture" in table and "by the object's speed" in table and "after an eye reset" in table
    assert main(["test", str(out), "--sequences", "3", "--by-speed", "--json"]) == 0
    by = json.loads(capsys.readouterr().out)["by_speed"]
    assert sum(x["measurements"] for x in by["pan"]) == 6 == sum(x["measurements"] for x in by["tilt"])
    assert main(["test", str(out), "--sequences", "2", "--body", "pan_gain=-1"]) == 0
    assert "body pan_gain=-1" in capsys.readouterr().out


def test_the_servo_is_tested_calibrated_and_recalibrated(capsys):
    results = []
    for extra in ([], ["--body", "pan_gain=-1"], ["--body", "body.pan_gain=-1", "--recalibrate"]):
        assert main(["test", "--servo", "--sequences", "4", "--json", *extra]) == 0
        results.append(json.loads(capsys.readouterr().out))
    assert results[1]["body"]["pan_gain"] == -1 and results[1]["calibrated_for"]["pan_gain"] == 1
    assert results[2]["calibrated_for"]["pan_gain"] == -1
    assert results[1]["mae_pan"] > 5 * max(results[0]["mae_pan"], results[2]["mae_pan"])


@pytest.mark.parametrize("argv, message", [
    (["train", "--set", "training.iteratons=5"], "training.iteratons"),
    (["train", "--set", "actor_critic.gamma=2"], "actor_critic.gamma"),
    (["train", "--config", "/no/such.toml"], "does not exist"),
    (["train", "--textures", "/no/such/folder"], "world.textures"),
    (["test", "/no/such/run"], "does not exist"),
    (["reproduce", "--workers", "0"], "--workers = 0 must be >= 1"),
    (["train", "--seeds", "3-1"], "--seeds '3-1'"),
    (["test"], "give a RUN to test, or --servo"),
    (["test", "--servo", "--body", "pan_gian=2"], "body.pan_gian"),
    (["test", "--servo", "--body", "focal_scale=-1"], "body.focal_scale"),
    (["test", "/no/such/run", "--recalibrate"], "--recalibrate is an option of --servo"),
])
def test_errors_are_one_line(argv, message, capsys, tmp_path):
    assert main(argv + (["--out", str(tmp_path / "x")] if argv[0] == "train" else [])) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and err.startswith("pursuit ")


def test_sweep_errors_are_one_line(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text("[grid]\n'actor_critic.gamma' = [0.3]\n")
    f = tmp_path / "file"
    f.write_text("precious")
    for argv, message in ((["/no/such.toml", "--out", str(tmp_path / "o")], "cannot read sweep /no/such.toml"),
                          ([str(spec), "--out", str(tmp_path / "o"), "--workers", "0"], "--workers = 0 must be >= 1"),
                          ([str(spec), "--out", str(f)], "is a file")):
        assert main(["sweep", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err and err.startswith("pursuit sweep: error: ")
    assert f.read_text() == "precious"


def test_out_must_be_a_directory(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("precious")
    assert main(["train", "--iterations", "5", "--out", str(f), *SMALL]) == 2
    assert "is a file" in capsys.readouterr().err
    assert f.read_text() == "precious"


def test_train_several_seeds(tmp_path, capsys):
    assert main(["train", "--iterations", "30", "--seeds", "0-1", "--out", str(tmp_path), *SMALL]) == 0
    out = capsys.readouterr().out
    assert out.count("30 iterations") == 2 and "seed0" in out and "seed1" in out
    assert (tmp_path / "seed0" / "model.npz").exists() and (tmp_path / "seed1" / "model.npz").exists()
    with pytest.raises(SystemExit):             # --seed and --seeds exclude each other
        main(["train", "--seed", "0", "--seeds", "0-1", "--out", str(tmp_path)])


def test_interrupted_training_exits_130(tmp_path, capsys, monkeypatch):
    """A run that stops before its length (SIGTERM, Ctrl-C) is saved but is not a success."""
    from pursuit import training

    real = training.Run.step

    def step_then_signal(self):
        real(self)
        if self.trainer.iteration == 15:
            import os
            import signal
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(training.Run, "step", step_then_signal)
    assert main(["train", "--iterations", "40", "--out", str(tmp_path), *SMALL]) == 130
    assert "resume" in capsys.readouterr().err
    monkeypatch.setattr(training.Run, "step", real)
    assert main(["train", "--iterations", "40", "--out", str(tmp_path), *SMALL]) == 0
    assert "40 iterations" in capsys.readouterr().out


def test_calibrate_writes_the_slip_sense_that_test_then_uses(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--iterations", "40", "--seed", "3", "--out", str(out), *SMALL,
                 "--set", "sense.body_sequences=2", "--set", "sense.body_ideal_sequences=3"]) == 0
    assert main(["calibrate", str(out), "--sigma", "-1"]) == 2
    assert "--sigma = -1.0 must be >= 0" in capsys.readouterr().err
    assert main(["calibrate", str(out), "--seed", "-2"]) == 2
    assert "--seed = -2 >= 0" in capsys.readouterr().err
    assert main(["calibrate", str(out), "--sequences", "2", "--textures", "test"]) == 0
    said = capsys.readouterr().out
    assert "slip sense:" in said and f"wrote it into {out / 'model.npz'}" in said
    assert main(["test", str(out), "--sequences", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["slip_sense"] is True
    assert main(["test", str(out), "--sequences", "2", "--no-sense", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["slip_sense"] is False
    assert main(["test", str(out), "--sequences", "2", "--paper-strict"]) == 0
    assert "slip sense" not in capsys.readouterr().out


def test_train_calibrates_the_slip_sense_by_its_config(tmp_path, capsys):
    out = tmp_path / "run"
    sets = [*SMALL, "--set", "sense.calibrate=true", "--set", "sense.sequences=2", "--set", "sense.span=2",
            "--set", "sense.wide=0", "--set", "sense.trial_sequences=2", "--set", "sense.body_sequences=2",
            "--set", "sense.body_ideal_sequences=3"]
    assert main(["train", "--iterations", "20", "--out", str(out), *sets]) == 0
    said = capsys.readouterr().out
    assert "slip sense: 336 odd features" in said and "within 2 deg/s" in said     # 24 + 24 + 288 bases
    assert main(["calibrate", str(out)]) == 0              # the run's [sense]: 2 sequences, span 2
    got = capsys.readouterr()
    assert "on 2 sequences of the train textures" in got.err and "within 2 deg/s" in got.out
    assert main(["calibrate", str(out), "--wide", "40"]) == 0  # and the wider range, tried by the reward
    got = capsys.readouterr()
    assert "trying it over 2.5/2 and 40/40 deg/s on 2 sequences each" in got.err
    assert main(["calibrate", str(out), "--wide", "40", "--confidence", "100"]) == 0
    assert "within 2 deg/s" in capsys.readouterr().out     # the wide range's gain is never 100 SE
    assert main(["calibrate", str(out), "--confidence", "-1"]) == 2
    assert "--confidence = -1.0 must be >= 0" in capsys.readouterr().err
