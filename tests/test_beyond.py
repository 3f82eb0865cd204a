"""The table beyond the paper (pursuit.experiments.reproduce.beyond): its runs, its rules, its pipeline."""

import numpy as np
import pytest

from pursuit.config import Config
from pursuit.experiments.reproduce import PRESETS, plan, reproduce
from pursuit.experiments.reproduce.beyond import FAST, TAIL, _row, _stats, beyond_claims, default_variant
from pursuit.experiments.reproduce.claims import onset
from pursuit.experiments.reproduce.plan import VARIANTS
from pursuit.figures import mean_curve
from pursuit.protocol.evaluation import TestResult as Measured


def test_every_variant_trains_every_trial_from_scratch_with_its_curve():
    for preset in (p for p in PRESETS.values() if p.kind == "beyond"):
        runs = plan(preset)
        assert [r.name for r in runs] == [f"{v}/seed{s}" for v in VARIANTS for s in range(preset.trials)]
        assert all(r.parent is None and r.iterations == preset.iterations for r in runs)
        assert all(r.snapshot_every == preset.curve_every for r in runs)
        for r in runs:
            r.config(preset, threads=1).validate()
    assert (PRESETS["beyond"].iterations, PRESETS["beyond"].trials, PRESETS["beyond"].sequences) == (1_000_000, 4, 1000)


def test_the_variants_are_changes_to_the_papers_setup():
    from pursuit.experiments.reproduce.plan import BASE

    cfg = {n: Config.from_toml(BASE).override(list(sets)) for n, (_, sets) in VARIANTS.items()}
    assert cfg["discrete"] == Config.from_toml("paper")
    assert cfg["discrete_jumps"].jumps.efference_copy and cfg["discrete_jumps"].actor_critic.policy == "softmax"
    fine = cfg["fine_jumps"].actor_critic
    assert fine.policy == "softmax" and 1.0 in fine.pan_actions and 2.0 in fine.tilt_actions and len(fine.pan_actions) == 13
    for n in ("continuous", "continuous_jumps"):
        assert cfg[n].actor_critic.policy == "gaussian" and cfg[n].actor_critic.gaussian_mean == "mixture"
    assert cfg["continuous_jumps"].jumps.efference_copy and not cfg["continuous"].jumps.efference_copy
    assert all(c.jumps.detector == "off" for c in cfg.values())
    run = plan(PRESETS["beyond"])[0]
    assert run.config(PRESETS["beyond"], 1).actor_critic == cfg["discrete"].actor_critic
    three = cfg["three_fine_jumps"]
    assert three.coding.active == ("coarser", "coarse", "fine") and three.actor_critic.alpha_p == 0.2
    assert three.actor_critic.pan_actions == fine.pan_actions and three.jumps.efference_copy
    residual = cfg["continuous_three_fine_jumps"]
    assert residual.actor_critic.policy == "softmax_gaussian"
    assert residual.override(['actor_critic.policy="softmax"']) == three     # the default before that
    overlap = cfg["continuous_three_fine_jumps_overlap"]
    assert overlap.coding.fine.n_patches == 289 and three.coding.fine.n_patches == 81
    assert overlap.override(["coding.fine.stride=8"]) == residual     # the default before
    annealed = cfg["continuous_three_fine_jumps_overlap_annealed"]
    assert default_variant() == "continuous_three_fine_jumps_overlap_annealed"      # pursuit train's defaults
    assert annealed.override(["schedule.start=0"]) == overlap         # the default before


def _test(pan, tilt, sd=(2.0, 1.5), tail=(0.01, 0.01)):
    return {"mae_pan": pan, "mae_tilt": tilt, "sd_pan": sd[0], "sd_tilt": sd[1], "median_pan": pan / 2,
            "median_tilt": tilt / 2, "tail_pan": tail[0], "tail_tilt": tail[1]}


def _variant(label, pan, tilt, sd=(2.0, 1.5), curve=((100_000, 4.0, 3.0), (200_000, 2.5, 2.1)), top=20):
    curves = [[{"iteration": k, "mae_pan": a, "mae_tilt": b} for k, a, b in curve]] * 2
    fig7 = [{"speed": s, "mae": 1.0 if s < 15 else 6.0, "sd": 1.0, "mae_clear": 1.0 if s < top else 6.0,
             "sd_clear": 1.0, "floor": 0.0 if s < 15 else 5.0, "floor_clear": 0.0 if s < 35 else 5.0}
            for s in range(0, 41, 5)]
    return {"label": label, "tests": [_test(pan, tilt, sd)] * 2, "strict": [_test(pan + 1, tilt + 1)] * 2,
            "curves": curves, "fig7": fig7}


def test_the_targets_follow_their_rules():
    v = {"discrete": _variant("d", 2.4, 2.0), "discrete_jumps": _variant("dj", 1.4, 1.2, top=30),
         "fine_jumps": _variant("fj", 1.6, 1.4), "continuous": _variant("c", 0.9, 0.7),
         "continuous_jumps": _variant("cj", 0.7, 0.8)}
    c = beyond_claims({"variants": v, "default": "discrete", "servo": _test(1, 1)}, PRESETS["beyond"])
    assert [x.reproduced for x in c] == [True, True, True, True]
    assert "cj: 0.70 / 0.80" in c[0].found and "reached at 200,000" in c[2].found
    assert "dj: 30 deg/s (as the protocol: 15 deg/s)" in c[3].found            # judged started clear
    assert "a perfect stabiliser: 35 deg/s started clear, 15 deg/s as the protocol" in c[3].found
    assert c[1].found.startswith("dj: MAE 1.40 / 1.20")      # the better of the discrete variants told
    v["continuous_jumps"] = _variant("cj", 0.7, 0.81)
    v["discrete_jumps"] = _variant("dj", 1.4, 1.2, sd=(2.5, 1.5))        # the spread above the paper's
    v["discrete"] = _variant("d", 2.4, 2.0, curve=((200_000, 2.7, 2.0), (300_000, 2.0, 1.0)))
    c = beyond_claims({"variants": v, "default": "discrete", "servo": _test(1, 1)}, PRESETS["beyond"])
    assert [x.reproduced for x in c] == [False, False, False, False]
    assert c[0].found.startswith("cj: 0.70 / 0.81")     # the better continuous variant (by pan + tilt)
    sensed = {"variants": v, "default": "discrete", "servo": _test(1, 1), "sense": [_test(0.6, 0.5)] * 2}
    c = beyond_claims(sensed, PRESETS["beyond"])
    assert c[0].reproduced and c[0].found.startswith("d + its slip sense: 0.60 / 0.50")
    assert FAST == 200_000 and TAIL == 8.0


def test_a_tests_bias_is_its_mean_signed_error_and_the_table_gives_its_size():
    a = _stats(Measured(np.array([[1.0, -2.0], [3.0, -1.0], [-10.0, -3.0]]), 2, 0))
    b = _stats(Measured(np.array([[1.0, 2.0], [1.0, 2.0]]), 1, 0))
    assert (a["bias_pan"], a["bias_tilt"]) == (-2.0, -2.0) and a["mae_pan"] == pytest.approx(14 / 3)
    assert (a["median_pan"], a["tail_pan"]) == (3.0, pytest.approx(1 / 3))
    row = _row("m", [a, b])
    assert row[5] == "1.50 / 2.00"        # the size of each trial's bias, then the mean: offsets of either sign
    old = {k: v for k, v in a.items() if not k.startswith("bias")}
    assert _row("m", [old, b])[5] == ""            # a test measured before the bias was recorded


def test_fig7_onset_and_the_mean_curve():
    rows = [{"speed": s, "mae": m} for s, m in ((0, 1.0), (10, 1.2), (20, 1.5), (30, 2.5), (40, 9.0))]
    assert onset(rows) == 30                                  # > 2 x 1.1 and > 1.1 + 1
    assert onset(rows[:3]) is None
    k, m, s = mean_curve([[{"iteration": 0, "x": 1.0}, {"iteration": 5, "x": 3.0}],
                          [{"iteration": 5, "x": 5.0}]], "x")
    assert (k, m, s) == ([5], [4.0], [1.0])                   # only iterations every trial has


@pytest.mark.slow
def test_beyond_smoke_preset_end_to_end(tmp_path):
    report = reproduce("beyond-smoke", tmp_path / "b", workers=2, log=lambda *a: None)
    md = report.read_text()
    assert "preset 'beyond-smoke'" in md and md.count("| yes |") + md.count("| **no** |") == 4
    for label, _ in VARIANTS.values():
        assert f"| {label} |" in md and f"| {label}, paper-strict |" in md
    assert "| calibrated servo |" in md and "| the paper (1M iterations) |" in md
    default = VARIANTS[default_variant()][0]
    assert f"| {default} + its slip sense |" in md                   # calibrated from its own commands
    for fig in ("beyond_curves", "fig7_variants"):
        assert (tmp_path / "b" / "figures" / f"{fig}.png").stat().st_size > 1000


def test_the_table_example_measures_runs_you_trained_and_resumes(small_cfg, texture, tmp_path):
    """examples/beyond_table.py at a toy length: the final models on --sequences, the curve on
    --curve-sequences, every test kept so that a second call measures nothing again."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from pursuit.training import train

    run = tmp_path / "run"
    train(small_cfg.override(["training.iterations=60", "training.snapshot_every=30"]), run,
          progress=False, textures=[texture])
    script = Path(__file__).parents[1] / "examples" / "beyond_table.py"
    cmd = [sys.executable, str(script), "--variant", f"toy={run}", "--snapshots", "30", "--sequences", "3",
           "--strict-sequences", "2", "--curve-sequences", "1", "--fig7-sequences", "1", "--workers", "1",
           "--out", str(tmp_path / "t"), "--fig7", f"before={run / 'snapshots' / 'model_000000030.npz'}",
           "--curve", f"again={run}"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    v = json.loads((tmp_path / "t.json").read_text())["variants"]["toy"]
    assert [t["n"] for t in v["tests"] + v["strict"]] == [3, 2] and v["strict"][0]["strict"]
    assert [(q["iteration"], q["n"]) for q in v["curves"][0]] == [(30, 1), (60, 1)]
    assert len(v["fig7"]) == 9 and (tmp_path / "t_curves.png").exists() and (tmp_path / "t_fig7.png").exists()
    assert {"mae_clear", "floor", "floor_clear"} <= set(v["fig7"][0])
    other = json.loads((tmp_path / "t.json").read_text())["fig7_others"]["before"]
    assert len(other["fig7"]) == 9 and other["fig7"] != v["fig7"]      # the 30-iteration model's own curve
    again = json.loads((tmp_path / "t.json").read_text())["curves_others"]["again"]["curves"]
    assert again == v["curves"][:1]                                     # the same run, the same tests
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "40 tests, 40 measured before" in again.stdout
    # trained on: the tests of the run's model.npz (the final three, Fig. 7's 18) are of an earlier model
    train(small_cfg.override(["training.iterations=90", "training.snapshot_every=30"]), run,
          progress=False, textures=[texture])
    on = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert on.returncode == 0 and "40 tests, 19 measured before (21 measured of an earlier" in on.stdout, on.stdout
    v = json.loads((tmp_path / "t.json").read_text())["variants"]["toy"]
    assert [q["iteration"] for q in v["tests"] + v["curves"][0]] == [90, 30, 90]
    # a variant measured before, beside the new one as it was measured: nothing measured again
    earlier = tmp_path / "earlier.json"
    earlier.write_text((tmp_path / "t.json").read_text())
    both = subprocess.run(cmd + ["--measured", f"before={earlier}#toy"], capture_output=True, text=True)
    assert both.returncode == 0 and "40 tests, 40 measured before" in both.stdout, both.stderr
    vs = json.loads((tmp_path / "t.json").read_text())["variants"]
    assert list(vs) == ["before", "toy"] and vs["before"]["tests"] == v["tests"]
    assert vs["before"]["label"] == "before" and vs["before"]["measured_in"] == [str(earlier)]
    assert "| before |" in both.stdout and "| toy |" in both.stdout
    # the seeds of one setup measured at different times: one variant of all their runs
    seeds = subprocess.run(cmd + ["--measured", f"toy={earlier}"], capture_output=True, text=True)
    assert seeds.returncode == 0 and "22 tests, 22 measured before" in seeds.stdout, seeds.stderr  # no Fig. 7
    toy = json.loads((tmp_path / "t.json").read_text())["variants"]["toy"]
    assert toy["runs"] == [str(run)] * 2 and toy["tests"] == v["tests"] * 2 and toy["curves"] == v["curves"] * 2
    assert toy["fig7"] == v["fig7"] and toy["measured_in"] == [str(earlier)]
    assert f"| toy | {_row('toy', v['tests'])[1]} |" in seeds.stdout         # the mean of the two: the same
    unlike = subprocess.run(cmd[:cmd.index("--sequences") + 1] + ["4"] + cmd[cmd.index("--sequences") + 2:]
                            + ["--measured", f"toy={earlier}"], capture_output=True, text=True)
    assert unlike.returncode == 1 and unlike.stderr.strip().splitlines()[-1] == (
        "beyond_table: the parts of 'toy' differ in their final tests' sequences: [3] against [4]")
    wrong = subprocess.run(cmd + ["--measured", f"before={earlier}#nothing"], capture_output=True, text=True)
    assert wrong.returncode == 1 and "has no variant 'nothing' (it has: 'toy')" in wrong.stderr.strip().splitlines()[-1]
    missing = subprocess.run(cmd + ["--fig7", f"gone={tmp_path / 'nowhere'}"], capture_output=True, text=True)
    assert missing.returncode == 1 and "nowhere/model.npz does not exist" in missing.stderr.strip().splitlines()[-1]
