"""The speed benchmarks' own parts: the naive port they measure against, and the time-to-accuracy tables."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import naive_port  # noqa: E402
import time_to_accuracy as tta  # noqa: E402


def test_the_naive_port_runs_the_paper_iteration():
    """Its bases stay unit norm and learn, its features and weights stay finite, its eye moves."""
    from pursuit.textures import load_set

    port = naive_port.NaivePort(load_set("train")[:2], seed=3)
    D0 = [D.copy() for D in port.D]
    speeds = set()
    for _ in range(40):
        port.step()
        speeds.add(tuple(port.eye_v))
    for D, D_start in zip(port.D, D0):
        np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0, atol=1e-12)
        assert not np.allclose(D, D_start)
    assert all(np.all(np.isfinite(W)) for W in port.W) and np.all(np.isfinite(port.v))
    assert len(speeds) > 5
    assert port.render().shape == (naive_port.SIDE, naive_port.SIDE)


def _row(label, seed, k, mae, wall):
    return {"label": label, "seed": seed, "iteration": k, "train_s": wall, "sense_s": 0.0, "wall_s": wall,
            "it_per_s": 100.0, "naive_it_per_s": 50.0, "plain_it_per_s": 10.0, "sense_small": 2.5,
            "sense_span": 3.0, "mae_pan": mae[0],
            "sd_pan": 1.0, "mae_tilt": mae[1], "sd_tilt": 1.0}


def test_time_to_accuracy_tables_mean_the_seeds_and_find_the_targets():
    rows = [_row("a", 0, 10, (3.0, 2.0), 60), _row("a", 1, 10, (2.0, 2.2), 120),
            _row("a", 0, 20, (1.0, 0.5), 180), _row("a", 1, 20, (0.8, 0.6), 240),
            _row("b", 0, 10, (9.0, 9.0), 30)]
    stats = tta.summary(rows)
    first = stats[0]
    assert (first["label"], first["iteration"], first["seeds"]) == ("a", 10, 2)
    assert first["mae_pan"] == pytest.approx(2.5) and (first["mae_pan_lo"], first["mae_pan_hi"]) == (2.0, 3.0)
    assert first["wall_s"] == pytest.approx(90) and first["vs_naive"] == pytest.approx(2.0)
    text = tta.table(stats)
    assert "- a, the paper's 2.6 / 2.2: at 10 iterations, 1.5 min" in text
    assert "- a, 1.0 / 0.6: at 20 iterations, 3.5 min" in text
    assert "- b, 1.0 / 0.6: not reached" in text
    untimed = dict(_row("a", 2, 20, (0.9, 0.5), 0), wall_s=float("nan"), it_per_s=float("nan"))
    late = [s for s in tta.summary(rows + [untimed]) if s["iteration"] == 20][0]
    assert late["seeds"] == 3 and late["wall_s"] == pytest.approx(210)    # the timed seeds' mean
    assert late["mae_pan"] == pytest.approx(0.9) and late["vs_naive"] == pytest.approx(2.0)


def test_time_to_accuracy_reports_what_is_measured(tmp_path):
    """``--report`` tables and draws every row of results.csv and trains nothing."""
    rows = [_row("a", 0, 10, (3.0, 2.0), 60), _row("a", 0, 20, (1.0, 0.5), 180), _row("b", 0, 10, (9.0, 9.0), 30)]
    tta.write_csv(tmp_path / "results.csv", rows)
    assert list(tta.read_csv(tmp_path / "results.csv").values()) == rows
    cmd = [sys.executable, str(BENCHMARKS / "time_to_accuracy.py"), "--report", "--out", str(tmp_path)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "| a | 20 | 1 | 1.00 (1.00-1.00) |" in done.stdout and "| b | 10 | 1 |" in done.stdout
    assert (tmp_path / "results.md").read_text().startswith("Time to accuracy: 1 seed(s), as measured")
    assert (tmp_path / "time_to_accuracy.png").stat().st_size > 10_000 and not (tmp_path / "runs").exists()
    with pytest.raises(subprocess.CalledProcessError):
        subprocess.run(cmd[:-1] + [str(tmp_path / "none")], capture_output=True, check=True)


def test_time_to_accuracy_configurations():
    cfgs = tta.configurations(["default=", "paper=paper", "fast="], ["fast:actor_critic.alpha_p=0.3"])
    assert cfgs["paper"].coding.scales == "coarse+fine"
    assert cfgs["fast"].actor_critic.alpha_p == 0.3 and cfgs["default"].actor_critic.alpha_p == 0.2
    with pytest.raises(SystemExit, match="no --config named 'x'"):
        tta.configurations(["default="], ["x:actor_critic.alpha_p=0.3"])


@pytest.mark.slow
def test_time_to_accuracy_end_to_end(tmp_path):
    """Two points of one seed: trained, calibrated, tested (also over each sense range; the one the
    calibration chose is not tested twice), tabled, drawn; run again, reused."""
    cmd = [sys.executable, str(BENCHMARKS / "time_to_accuracy.py"), "--config", "small=",
           "--set", "small:coding.scales=coarse", "--set", "small:sense.sequences=5",
           "--set", "small:sense.trial_sequences=2", "--seeds", "0", "--at", "100,200", "--sequences", "3",
           "--sense-range", "2.5/3", "--sense-range", "40/40", "--out", str(tmp_path)]
    first = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "small seed 0 at 200 (sense " in first.stdout
    rows = tta.read_csv(tmp_path / "results.csv")
    ranges = ["small sense 2.5/3", "small sense 40/40"]
    assert sorted(rows) == sorted([("small", 0, k) for k in (100, 200)] + [(r, 0, k) for r in ranges for k in (100, 200)])
    assert all(r["wall_s"] > r["train_s"] > 0 for r in rows.values())
    for k in (100, 200):
        chosen = rows["small", 0, k]
        assert (chosen["sense_small"], chosen["sense_span"]) in [(2.5, 3.0), (40.0, 40.0)]
        same = [r for r in ranges if (rows[r, 0, k]["sense_small"], rows[r, 0, k]["sense_span"]) ==
                (chosen["sense_small"], chosen["sense_span"])]
        assert len(same) == 1 and rows[same[0], 0, k] == dict(chosen, label=same[0])
        assert all(rows[r, 0, k]["wall_s"] == chosen["wall_s"] for r in ranges)
    assert (tmp_path / "time_to_accuracy.png").stat().st_size > 10_000
    assert "| small | 200 | 1 |" in (tmp_path / "results.md").read_text()
    again = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "seed 0 at" not in again.stdout and tta.read_csv(tmp_path / "results.csv") == rows


def test_the_paired_ratio_against_the_naive_port_runs():
    """``naive_port.py --against``: one ratio per round and configuration, positive and finite."""
    ratios = naive_port.paired(["paper"], rounds=2, iterations=3)
    assert list(ratios) == ["paper"] and len(ratios["paper"]) == 2
    assert all(np.isfinite(r) and r > 0 for r in ratios["paper"])


def test_make_pretrained_packages_only_the_default_at_full_length(tmp_path, capsys):
    """benchmarks/make_pretrained.py: a short run of another configuration is refused, naming
    each thing that is not what the bundle promises; the bundle's own file passes."""
    import make_pretrained

    from pursuit import pretrained
    from pursuit.cli import main

    run = tmp_path / "short"
    assert main(["train", "--iterations", "30", "--seed", "2", "--out", str(run), "--quiet",
                 "--set", "coding.scales=coarse", "--set", "sense.calibrate=false"]) == 0
    with pytest.raises(SystemExit, match="not the default.s.*seed is 2.*stopped at 30.*no slip sense.*no body sense"):
        make_pretrained.check(run / "model.npz")
    assert make_pretrained.check(pretrained.model_file())["iteration"] == 1_000_000
    with pytest.raises(SystemExit, match="records no commit: give --commit"):
        make_pretrained.commit_of(tmp_path, None)


def test_the_adapting_benchmark_branches_the_bundled_model_both_ways():
    """Two trainers from the bundled model's state, one through its body map; the cases measured in turn."""
    import bench_adapting

    ts = bench_adapting.trainers(1)
    assert list(ts) == ["plain", "training.adapt"]
    assert ts["plain"].body_map is None and ts["training.adapt"].body_map is not None
    start = {name: t.iteration for name, t in ts.items()}
    assert start["plain"] == start["training.adapt"] > 0
    for t in ts.values():
        for _ in range(3):
            t.step()
    assert {name: t.iteration - start[name] for name, t in ts.items()} == {"plain": 3, "training.adapt": 3}
    order = []
    rates = bench_adapting.alternate({"a": 1.0, "b": 2.0}, lambda x: order.append(x) or x, 2)
    assert order == [1.0, 2.0, 1.0, 2.0] and rates == {"a": [1.0, 1.0], "b": [2.0, 2.0]}
