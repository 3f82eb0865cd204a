"""pursuit sweep: the sweep file, the Dask tasks, the table, a worker killed mid-run."""

import csv
import os
import signal
import threading
import time

import numpy as np
import pytest

from pursuit.config import ConfigError
from pursuit.experiments.sweep import load, sweep
from pursuit.store import checkpoint

# the machinery, not the model: small coders, and the paper's 81 fine patches (half the cost of 289)
SMALL = ["coding.coarse.n_bases=24", "coding.fine.n_bases=24", "coding.fine.stride=8",
         "training.metrics_every=50", "training.mae_window=20", "training.snapshot_every=0",
         "sense.calibrate=false"]


def _sets(sets) -> str:
    return "set = [" + ", ".join(f"'{s}'" for s in sets) + "]\n"


def _spec(tmp_path, body: str, name="s.toml"):
    p = tmp_path / name
    p.write_text(body)
    return p


def test_a_grid_is_every_combination_and_a_list_is_its_points(tmp_path):
    s = load(_spec(tmp_path, '[sweep]\niterations = 500\nseeds = "0-2"\nsequences = 7\n'
                             '[grid]\n"actor_critic.alpha_p" = [0.2, 0.4]\n"coding.scales" = ["fine", "coarse+fine"]\n'))
    assert s.seeds == (0, 1, 2) and s.sequences == 7 and s.iterations == 500
    assert s.params == ("actor_critic.alpha_p", "coding.scales")
    assert [p.name for p in s.points] == ["alpha_p=0.2,scales=fine", "alpha_p=0.2,scales=coarse+fine",
                                          "alpha_p=0.4,scales=fine", "alpha_p=0.4,scales=coarse+fine"]
    assert s.points[1].overrides == ("actor_critic.alpha_p=0.2", 'coding.scales="coarse+fine"')
    s = load(_spec(tmp_path, '[sweep]\nseeds = [3]\n[[point]]\nname = "a"\nset = ["actor_critic.gamma=0.5"]\n'
                             '[[point]]\nname = "b"\n'))
    assert [(p.name, p.overrides) for p in s.points] == [("a", ("actor_critic.gamma=0.5",)), ("b", ())]
    assert s.seeds == (3,) and s.iterations == 1_000_000


@pytest.mark.parametrize("body, message", [
    ("[sweep\n", "is not valid TOML"),
    ("[sweep]\nworkers = 2\n[grid]\n'actor_critic.gamma' = [0.3]\n", "unknown key(s) workers in [sweep]"),
    ("[sweeps]\n", "unknown table(s) sweeps"),
    ("[sweep]\n", "give either a [grid] or [[point]]"),
    ("[grid]\n'actor_critic.gamma' = 0.3\n", "[grid] actor_critic.gamma must be a non-empty list"),
    ("[grid]\n'actor_critic.gamma' = [0.3, 7.0]\n", "point 'gamma=7.0': actor_critic.gamma = 7.0 is out of range"),
    ("[grid]\n'actor_critic.gama' = [0.3]\n", "point 'gama=0.3'"),
    ("[sweep]\nseeds = [-1]\n[grid]\n'actor_critic.gamma' = [0.3]\n", "seeds = [-1] must be seeds >= 0"),
    ("[sweep]\nsequences = 0\n[grid]\n'actor_critic.gamma' = [0.3]\n", "sequences = 0 must be"),
    ("[[point]]\nname = 'a'\n[[point]]\nname = 'a'\n", "two points share the name 'a'"),
])
def test_a_bad_sweep_file_is_one_line_naming_it(tmp_path, body, message):
    with pytest.raises(ConfigError) as e:
        load(_spec(tmp_path, body))
    assert message in str(e.value) and "s.toml" in str(e.value) and "\n" not in str(e.value)


def test_a_missing_sweep_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="cannot read sweep .*nothere.toml"):
        load(tmp_path / "nothere.toml")


@pytest.mark.slow
def test_a_sweep_trains_tests_tables_and_plots_then_reuses(tmp_path, texture_folder):
    folder = texture_folder
    spec = _spec(tmp_path, '[sweep]\niterations = 300\nseeds = [0, 1]\nsequences = 4\n'
                 + _sets([*SMALL, f'world.textures="{folder}"']) + '[grid]\n"actor_critic.alpha_p" = [0.2, 0.4]\n')
    out = tmp_path / "out"
    log = []
    md = sweep(spec, out, workers=2, log=log.append)
    assert any("dashboard http" in line for line in log), log
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["point"], r["seed"]) for r in rows] == [("alpha_p=0.2", "0"), ("alpha_p=0.2", "1"),
                                                       ("alpha_p=0.4", "0"), ("alpha_p=0.4", "1")]
    assert all(r["iterations"] == "300" and float(r["mae_pan"]) > 0 and float(r["train_s"]) > 0 for r in rows)
    assert "| alpha_p=0.4 |" in md.read_text() and (out / "sweep.png").stat().st_size > 1000
    for r in rows:
        run = out / "runs" / r["point"] / f"seed{r['seed']}"
        assert checkpoint.load(run / "model.npz")["config"]["actor_critic"]["alpha_p"] == float(r["actor_critic.alpha_p"])
    # again: nothing retrained or retested, the same table
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/*/*.npz")}
    sweep(spec, out, workers=1, log=log.append)
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/*/*.npz")} == mtimes
    with open(out / "results.csv") as f:
        assert [r["mae_pan"] for r in csv.DictReader(f)] == [r["mae_pan"] for r in rows]


@pytest.mark.rounding
@pytest.mark.slow
def test_a_worker_killed_mid_run_is_retried_from_its_checkpoint(tmp_path, texture_folder):
    """A LocalCluster of 2 workers; the worker training seed 0 is killed (SIGKILL) after
    its run's first checkpoints: Dask retries the task, the retry resumes from the
    checkpoint, and both runs end bit for bit as an uninterrupted training."""
    from distributed import Client, LocalCluster

    from pursuit.config import Config
    from pursuit.training import train

    folder = texture_folder
    sets = [*SMALL, f'world.textures="{folder}"', "training.checkpoint_every=10"]
    spec = _spec(tmp_path, '[sweep]\niterations = 4000\nseeds = [0, 1]\nsequences = 2\n'
                 + _sets(sets) + '[[point]]\nname = "p"\n')
    out = tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as c:
        errors, log = [], []

        def run():
            try:
                sweep(spec, out, scheduler=cluster.scheduler_address, log=log.append)
            except BaseException as exc:
                errors.append(exc)

        t = threading.Thread(target=run)
        t.start()
        ckpt = out / "runs" / "p" / "seed0" / "checkpoint.npz"
        deadline = time.time() + 120
        while checkpoint.iteration(ckpt) in (None, 0) and time.time() < deadline:
            time.sleep(0.05)
        at = checkpoint.iteration(ckpt)
        assert at, "no checkpoint to resume from"
        busy = {w: keys for w, keys in c.processing().items() if any("seed0" in str(k) for k in keys)}
        (worker,) = busy
        pid = c.run(os.getpid, workers=[worker])[worker]
        os.kill(pid, signal.SIGKILL)
        t.join(300)
    assert not t.is_alive() and not errors, errors
    (line,) = [x for x in log if "finished p/seed0" in x]
    assert int(line.split("resumed from iteration ")[1].rstrip(")").replace(",", "")) >= at, log
    for seed in (0, 1):
        cfg = Config().override([*sets, "training.iterations=4000", f"training.seed={seed}", "training.threads=1"])
        ref = checkpoint.load(train(cfg, tmp_path / f"ref{seed}", progress=False).out / "model.npz")
        got = checkpoint.load(out / "runs" / "p" / f"seed{seed}" / "model.npz")
        for name in ("coarse", "fine"):
            np.testing.assert_array_equal(got["agent"]["coders"][name]["D"], ref["agent"]["coders"][name]["D"])
        for key in ("W_pan", "W_tilt", "v"):
            np.testing.assert_array_equal(got["agent"]["ac"][key], ref["agent"]["ac"][key])
        assert got["world"]["rng"] == ref["world"]["rng"]
