import csv
import json
import os

import numpy as np
import pytest
from agreement import TRAJECTORY, assert_agree

from pursuit.config import ConfigError
from pursuit.store import checkpoint
from pursuit.training import Trainer, parse_seeds, seeds, train, train_seeds


def _agent_arrays(state):
    a = state["agent"]
    out = {f"D_{n}": c["D"] for n, c in a["coders"].items()}
    out.update({f"G_{n}": c["G"] for n, c in a["coders"].items()})
    out.update({k: np.asarray(v) for k, v in a["ac"].items() if isinstance(v, (np.ndarray, float))})   # J, log_sigma
    return out


@pytest.mark.rounding
def test_same_seed_same_run_bit_for_bit(small_cfg, texture):
    cfg = small_cfg.override(["training.iterations=120"])
    a, b = Trainer(cfg, [texture]), Trainer(cfg, [texture])
    for _ in range(120):
        a.step(), b.step()
    for (k, x), (_, y) in zip(_agent_arrays(a.state_dict()).items(), _agent_arrays(b.state_dict()).items()):
        np.testing.assert_array_equal(x, y, err_msg=k)
    c = Trainer(small_cfg.override(["training.seed=1"]), [texture])
    for _ in range(120):
        c.step()
    assert not np.array_equal(c.agent.ac.policies[0].W, a.agent.ac.policies[0].W)


@pytest.mark.rounding
def test_averaged_actor_weights_leave_training_untouched(small_cfg, texture):
    """Only the greedy policy reads the running average: training with it on or off is the
    same run, bit for bit, but for the average itself."""
    on = Trainer(small_cfg.override(["actor_critic.policy_average_rate=0.01"]), [texture])
    off = Trainer(small_cfg.override(["actor_critic.policy_average_rate=0"]), [texture])
    for _ in range(150):
        on.step(), off.step()
    a, b = _agent_arrays(on.state_dict()), _agent_arrays(off.state_dict())
    for k in a:
        if k.startswith("W_mean"):
            assert not np.array_equal(a[k], b[k]), k
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    np.testing.assert_array_equal(b["W_mean_pan"], b["W_pan"])


@pytest.mark.rounding
@pytest.mark.parametrize("policy", ["softmax", "gaussian"])
def test_resume_equals_uninterrupted(small_cfg, texture, tmp_path, policy):
    small_cfg = small_cfg.override([f"actor_critic.policy={policy}"])
    full = small_cfg.override(["training.iterations=300"])
    train(full, tmp_path / "a", progress=False, textures=[texture])
    train(small_cfg.override(["training.iterations=170"]), tmp_path / "b", progress=False, textures=[texture])
    assert checkpoint.load(tmp_path / "b" / "checkpoint.npz")["iteration"] == 170
    res = train(full, tmp_path / "b", progress=False, textures=[texture])
    assert res.resumed_from == 170 and res.iterations == 300
    sa = checkpoint.load(tmp_path / "a" / "model.npz")
    sb = checkpoint.load(tmp_path / "b" / "model.npz")
    for (k, x), (_, y) in zip(_agent_arrays(sa).items(), _agent_arrays(sb).items()):
        np.testing.assert_array_equal(x, y, err_msg=k)
    assert sa["world"]["rng"] == sb["world"]["rng"]
    rows_a = list(csv.DictReader(open(tmp_path / "a" / "metrics.csv")))
    rows_b = list(csv.DictReader(open(tmp_path / "b" / "metrics.csv")))
    assert [r["iteration"] for r in rows_b] == [r["iteration"] for r in rows_a] == ["50", "100", "150", "200", "250", "300"]
    for ra, rb in zip(rows_a, rows_b):
        assert ra["mae_pan"] == rb["mae_pan"] and ra["reward"] == rb["reward"]


def test_run_directory_contents(small_cfg, texture, tmp_path):
    train(small_cfg.override(["training.iterations=100"]), tmp_path, progress=False, textures=[texture])
    for name in ("config.toml", "metrics.csv", "initial.npz", "checkpoint.npz", "model.npz"):
        assert (tmp_path / name).is_file(), name
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert len(rows) == 2
    assert all(np.isfinite(float(rows[-1][k])) for k in ("mae_pan", "mae_tilt", "reward", "error_fine"))


def test_resume_with_another_model_config_is_refused(small_cfg, texture, tmp_path):
    train(small_cfg.override(["training.iterations=50"]), tmp_path, progress=False, textures=[texture])
    with pytest.raises(ConfigError, match=r"another configuration \(actor_critic.gamma differ\)"):
        train(small_cfg.override(["training.iterations=100", "actor_critic.gamma=0.5"]), tmp_path,
              progress=False, textures=[texture])
    # the engine's ways are not the model: another thread count or Gram update resumes
    res = train(small_cfg.override(["training.iterations=100", 'coding.gram_update="recompute"',
                                    "training.threads=1"]), tmp_path, progress=False, textures=[texture])
    assert res.resumed_from == 50 and res.iterations == 100


def _assert_same_trajectory(a: dict, b: dict, precision: str) -> None:
    """The arrays of two runs agree to :data:`agreement.TRAJECTORY` (different code paths)."""
    for (k, x), (_, y) in zip(_agent_arrays(a).items(), _agent_arrays(b).items()):
        assert_agree(x, y, TRAJECTORY[precision], k)


@pytest.mark.rounding
@pytest.mark.parametrize("precision, scales", [("float32", "coarse+fine"), ("float64", "coarse+fine"),
                                               ("float32", "coarser+coarse+fine")])
def test_two_threads_give_the_same_run(small_cfg, texture, precision, scales):
    """1 and 2 threads: the same commands at every step and the same arrays to rounding.

    Two compilations of the same kernels (``sparse.code_kernel`` alone, and inlined in the
    parallel ``agent._code_pair_kernel`` or, three scales, ``_code_three_kernel``), so not
    bit equality by construction (measured bit for bit with numba's native and Haswell code
    generation and OpenBLAS's SkylakeX and Haswell kernels)."""
    cfg = small_cfg.override([f"coding.precision={precision}", f'coding.scales="{scales}"',
                              "coding.coarser.n_bases=32"])
    a = Trainer(cfg.override(["training.threads=1"]), [texture])
    b = Trainer(cfg.override(["training.threads=2"]), [texture])
    assert not a.agent.parallel and b.agent.parallel
    for k in range(80):
        a.step(), b.step()
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity, err_msg=f"iteration {k}")
    _assert_same_trajectory(a.state_dict(), b.state_dict(), precision)


@pytest.mark.rounding
@pytest.mark.parametrize("threads, scales, fine_stride", [(1, "coarse+fine", 8), (2, "coarse+fine", 8),
                                                         (2, "coarser+coarse+fine", 8), (2, "coarser+coarse+fine", 4)])
def test_rendering_ahead_is_the_plain_loop(small_cfg, texture, threads, scales, fine_stride):
    """The trainer renders frame k+1 during step k (beside the coding in two threads): the
    same run as the loop written plainly, each frame rendered when it is due (three scales:
    on the fine scale's thread, or, with overlapping fine patches, on the two coarser ones').

    One thread: the same kernels called in another order, so the same bits. Two: the
    renderer is inlined in the parallel kernel (another compilation of fast-math code), so
    each pixel to one float32 ulp and the run to :data:`agreement.TRAJECTORY`."""
    cfg = small_cfg.override([f"training.threads={threads}", "world.texture_interval=30",
                              f'coding.scales="{scales}"', "coding.coarser.n_bases=32",
                              f"coding.fine.stride={fine_stride}"])
    a = Trainer(cfg, [texture, texture[::-1].copy()])
    b = Trainer(cfg, [texture, texture[::-1].copy()])
    assert a.agent.render_on == (0 if fine_stride == 4 else 1)      # 289 fine patches against 81 + 81
    for _ in range(90):
        a.step()
        window = b.world.window(b.agent.window)
        command, _ = b.agent.step(window, learn=True)
        b.world.advance(command)
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity)
    assert a._window is not None
    window = b.world.window(b.agent.window)
    if threads == 1:
        np.testing.assert_array_equal(a._window, window)
        for (k, x), (_, y) in zip(_agent_arrays(a.state_dict()).items(), _agent_arrays(b.state_dict()).items()):
            np.testing.assert_array_equal(x, y, err_msg=k)
    else:
        np.testing.assert_allclose(a._window, window, rtol=0, atol=np.finfo(np.float32).eps)
        _assert_same_trajectory(a.state_dict(), b.state_dict(), cfg.coding.precision)


@pytest.mark.rounding
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_trajectory_tolerance_covers_rounding_and_catches_more(small_cfg, texture, precision):
    """What :data:`agreement.TRAJECTORY` rests on: one ulp (of the coders' precision) added to
    every feature, error and basis at every step, more than two rounding orders differ by,
    stays inside it after 80 steps; a critic's learning rate larger by 10 times the
    tolerance does not (80 steps move the arrays by ~0.7 of a relative change in it)."""
    from pursuit.engine import sparse

    cfg = small_cfg.override([f"coding.precision={precision}", "training.threads=1"])
    a, b = Trainer(cfg, [texture]), Trainer(cfg, [texture])
    finish = sparse.CompiledSparseCoder._finish

    def nudged(self, energy, err, learned, learn):           # one ulp of the coder's precision
        f, e = finish(self, energy, err, learned, learn)
        eps = np.finfo(self.dtype).eps
        return f * (1 + eps), e * (1 + eps)

    for k in range(80):
        a.step()
        sparse.CompiledSparseCoder._finish = nudged      # this run's coders only: a steps first
        try:
            b.step()
        finally:
            sparse.CompiledSparseCoder._finish = finish
        for c in b.agent.coders.values():
            c.D[...] = np.nextafter(c.D, np.inf if k % 2 else -np.inf)
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity)
    _assert_same_trajectory(a.state_dict(), b.state_dict(), precision)
    worst = max(np.abs(x - y).max() / np.abs(y).max() for (_, x), (_, y) in
                zip(_agent_arrays(a.state_dict()).items(), _agent_arrays(b.state_dict()).items()))
    assert 0 < worst < TRAJECTORY[precision]
    alpha = cfg.actor_critic.alpha_v * (1 + 10 * TRAJECTORY[precision])
    c = Trainer(cfg.override([f"actor_critic.alpha_v={alpha!r}"]), [texture])
    for _ in range(80):
        c.step()
    with pytest.raises(AssertionError):
        _assert_same_trajectory(a.state_dict(), c.state_dict(), precision)


@pytest.mark.rounding
@pytest.mark.parametrize("precision, tol", [("float64", 1e-8), ("float32", 1e-2)])
def test_fast_path_matches_the_plain_numpy_reference(small_cfg, texture, precision, tol):
    """A short training with the compiled kernels takes the same actions and learns the same
    weights as the plain (float64) reference: to rounding in float64; in float32 to a
    fraction ``tol`` of each array's scale (the running z-score of the features amplifies
    float32's rounding early on, when the feature variances are small, and an atom that
    matching pursuit picks in one precision but not in the other moves another basis:
    see agreement.TRAJECTORY). The actions are discrete and equal: a sample flips only if
    its uniform draw falls within rounding of a boundary of the cumulative probabilities."""
    a = Trainer(small_cfg.override([f"coding.precision={precision}"]), [texture])
    b = Trainer(small_cfg.override(["training.engine=plain"]), [texture])
    for _ in range(60):
        a.step(), b.step()
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity)
    for (k, x), (_, y) in zip(_agent_arrays(a.state_dict()).items(), _agent_arrays(b.state_dict()).items()):
        assert np.abs(x - y).max() <= tol * max(np.abs(y).max(), 1e-12), k


@pytest.mark.rounding
def test_three_scales_fast_path_matches_the_plain_numpy_reference(small_cfg, texture):
    """The third, coarser scale (coding.scales = coarser+coarse+fine) on the compiled engine
    (float64: the scales coded one after the other) trains as the plain reference does."""
    cfg = small_cfg.override(['coding.scales="coarser+coarse+fine"', "coding.coarser.n_bases=32"])
    a = Trainer(cfg.override(["coding.precision=float64"]), [texture])
    b = Trainer(cfg.override(["training.engine=plain"]), [texture])
    assert list(a.agent.coders) == list(b.agent.coders) == ["coarser", "coarse", "fine"]
    for _ in range(30):
        a.step(), b.step()
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity)
    for (k, x), (_, y) in zip(_agent_arrays(a.state_dict()).items(), _agent_arrays(b.state_dict()).items()):
        assert np.abs(x - y).max() <= 1e-8 * max(np.abs(y).max(), 1e-12), k
    assert a.agent.ac.state_dict()["W_pan"].shape[1] == 96


@pytest.mark.rounding
def test_a_lagging_gram_matrix_trains_as_the_plain_reference(small_cfg, texture):
    """``coding.gram_every = 2`` (matching pursuit on a Gram matrix recomputed every other basis
    step) on the compiled engine in two threads, float64, trains as the plain reference does."""
    cfg = small_cfg.override(["coding.gram_every=2", "training.threads=2"])
    a = Trainer(cfg.override(["coding.precision=float64"]), [texture])
    b = Trainer(cfg.override(["training.engine=plain"]), [texture])
    for _ in range(30):
        a.step(), b.step()
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity)
    for (k, x), (_, y) in zip(_agent_arrays(a.state_dict()).items(), _agent_arrays(b.state_dict()).items()):
        assert np.abs(x - y).max() <= 1e-8 * max(np.abs(y).max(), 1e-12), k
    G, D = a.agent.coders["fine"].G, a.agent.coders["fine"].D
    assert not np.allclose(G, D @ D.T, atol=1e-9)          # 29 basis steps: the last one left G behind


@pytest.mark.rounding
def test_gaussian_fast_path_matches_the_plain_numpy_reference(small_cfg, texture):
    """The same with the Gaussian policy in float64, the two agents shown the same frames.
    Its actions are continuous: in closed loop a difference of rounding in a command moves
    the eye by as much, the next frames differ by a sub-pixel shift and the early z-score
    amplifies it (measured: 1e-11 deg/s at step 15, the trajectories apart by step 45), so
    the frames come from one world and the commands and arrays agree to rounding."""
    cfg = small_cfg.override(["actor_critic.policy=gaussian"])
    a = Trainer(cfg.override(["coding.precision=float64"]), [texture]).agent
    world = Trainer(cfg.override(["training.engine=plain"]), [texture])
    b = world.agent
    for _ in range(60):
        window = world.world.window(b.window)
        cmd_a, _ = a.step(window, learn=True, eye_reset=world.world.recentred)
        cmd_b, _ = b.step(window, learn=True, eye_reset=world.world.recentred)
        np.testing.assert_allclose(cmd_a, cmd_b, rtol=0, atol=1e-8)
        world.world.advance(cmd_b)
    assert np.abs(cmd_b).max() > 0
    for (k, x), (_, y) in zip(_agent_arrays({"agent": a.state_dict()}).items(),
                              _agent_arrays({"agent": b.state_dict()}).items()):
        assert np.abs(x - y).max() <= 1e-8 * max(np.abs(y).max(), 1e-12), k


@pytest.mark.rounding
def test_branch_continues_another_run_under_a_perturbation(small_cfg, texture, tmp_path):
    base = small_cfg.override(["training.iterations=200"])
    train(base, tmp_path / "base", progress=False, textures=[texture])
    rotated = small_cfg.override(["training.iterations=300", "world.rotation=30"])
    start = tmp_path / "base" / "model.npz"
    res = train(rotated, tmp_path / "rot", progress=False, textures=[texture], start_from=start)
    assert res.resumed_from == 200 and res.iterations == 300
    assert checkpoint.load(tmp_path / "rot" / "initial.npz")["iteration"] == 200
    rows = list(csv.DictReader(open(tmp_path / "rot" / "metrics.csv")))
    parent = list(csv.DictReader(open(tmp_path / "base" / "metrics.csv")))
    assert [r["iteration"] for r in rows] == ["50", "100", "150", "200", "250", "300"]
    assert rows[:4] == parent                     # the parent's curve, then the branch's
    env = json.loads((tmp_path / "rot" / "environment.json").read_text())["runs"]
    assert env[0]["branched_from"] == str(start.resolve()) and env[0]["from_iteration"] == 200
    # the same branch again: the same run, bit for bit; and it differs from no perturbation
    train(rotated, tmp_path / "rot2", progress=False, textures=[texture], start_from=start)
    plain = small_cfg.override(["training.iterations=300"])
    train(plain, tmp_path / "plain", progress=False, textures=[texture], start_from=start)
    a, b, c = (checkpoint.load(tmp_path / d / "model.npz") for d in ("rot", "rot2", "plain"))
    for (k, x), (_, y) in zip(_agent_arrays(a).items(), _agent_arrays(b).items()):
        np.testing.assert_array_equal(x, y, err_msg=k)
    assert not np.array_equal(a["agent"]["ac"]["W_pan"], c["agent"]["ac"]["W_pan"])
    # and a plain branch equals the uninterrupted run
    train(plain, tmp_path / "straight", progress=False, textures=[texture])
    d = checkpoint.load(tmp_path / "straight" / "model.npz")
    for (k, x), (_, y) in zip(_agent_arrays(c).items(), _agent_arrays(d).items()):
        np.testing.assert_array_equal(x, y, err_msg=k)


def test_branch_from_another_model_is_refused(small_cfg, texture, tmp_path):
    train(small_cfg.override(["training.iterations=100"]), tmp_path / "base", progress=False, textures=[texture])
    other = small_cfg.override(["training.iterations=200", "coding.fine.n_bases=16"])
    with pytest.raises(ConfigError, match=r"its \[coding\] differs"):
        train(other, tmp_path / "b", progress=False, textures=[texture], start_from=tmp_path / "base" / "model.npz")
    short = small_cfg.override(["training.iterations=50"])
    with pytest.raises(ConfigError, match="beyond training.iterations"):
        train(short, tmp_path / "c", progress=False, textures=[texture], start_from=tmp_path / "base" / "model.npz")


def _metrics_without_rate(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "it_per_s"} for r in csv.DictReader(f)]


@pytest.mark.rounding
def test_seeds_in_one_process_equal_each_run_alone(small_cfg, texture, tmp_path):
    """train_seeds: every seed's run directory holds the run that train gives it alone with
    one thread (the same kernels; ``train_seeds`` runs each seed in one thread), bit for bit,
    metrics included. (Against two threads: to rounding, test_two_threads_give_the_same_run.)"""
    cfg = small_cfg.override(["training.iterations=150"])
    results = train_seeds(cfg, [0, 3], tmp_path / "multi", workers=2, progress=False, textures=[texture])
    assert [r.out for r in results] == [tmp_path / "multi" / "seed0", tmp_path / "multi" / "seed3"]
    for seed in (0, 3):
        alone = train(cfg.override([f"training.seed={seed}", "training.threads=1"]), tmp_path / f"alone{seed}",
                      progress=False, textures=[texture])
        a = checkpoint.load(alone.out / "model.npz")
        b = checkpoint.load(tmp_path / "multi" / f"seed{seed}" / "model.npz")
        assert b["iteration"] == 150 and b["config"]["training"]["seed"] == seed
        for (k, x), (_, y) in zip(_agent_arrays(a).items(), _agent_arrays(b).items()):
            np.testing.assert_array_equal(x, y, err_msg=k)
        np.testing.assert_array_equal(a["world"]["eye_velocity"], b["world"]["eye_velocity"])
        assert _metrics_without_rate(alone.out / "metrics.csv") == \
            _metrics_without_rate(tmp_path / "multi" / f"seed{seed}" / "metrics.csv")
    # run again with more iterations: every seed resumes where it stopped
    more = train_seeds(cfg.override(["training.iterations=200"]), [0, 3], tmp_path / "multi", workers=1,
                       progress=False, textures=[texture])
    assert [r.resumed_from for r in more] == [150, 150] and [r.iterations for r in more] == [200, 200]


def test_seeds_failure_in_one_run_keeps_the_others(small_cfg, texture, tmp_path, monkeypatch):
    """A numerical error in one run stops all of them; the healthy ones are saved where they stopped."""
    from pursuit.engine import sparse
    from pursuit.model.agent import NumericalError

    cfg = small_cfg.override(["training.iterations=100"])
    train_seeds(cfg, [0, 1], tmp_path, workers=2, progress=False, textures=[texture])
    real = sparse.CompiledSparseCoder._stepped

    def poisoned(self):
        real(self)
        if self.cfg.window == 72 and self.steps > 120 and self.D[0, 0] > -9:   # one seed only
            if poisoned.victim is None:
                poisoned.victim = id(self)
            if id(self) == poisoned.victim:
                self.D[0, 0] = np.nan

    poisoned.victim = None
    monkeypatch.setattr(sparse.CompiledSparseCoder, "_stepped", poisoned)
    with pytest.raises(NumericalError, match="last good checkpoint in .*seed"):
        train_seeds(cfg.override(["training.iterations=300"]), [0, 1], tmp_path, workers=2, progress=False,
                    textures=[texture])
    iterations = sorted(checkpoint.load(tmp_path / f"seed{s}" / "checkpoint.npz")["iteration"] for s in (0, 1))
    assert iterations[0] == 100 and iterations[1] > 100     # the victim kept its last good one


def test_parse_seeds():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("0,2,5-6,2") == [0, 2, 5, 6]
    assert parse_seeds("7") == [7]
    for bad in ("", "a", "3-1", "-1", "1-"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


def test_seeds_workers_must_be_positive(small_cfg, texture, tmp_path):
    with pytest.raises(ConfigError, match="workers = 0"):
        train_seeds(small_cfg, [0, 1], tmp_path, workers=0, progress=False, textures=[texture])


def test_one_thread_per_library_covers_the_blas_the_kernels_load(tmp_path):
    """Regression: train() limits the BLAS libraries before the first Trainer imports the
    compiled engine, whose np.dot calls SciPy's OpenBLAS; a library loaded after the limit
    ran with its own threads beside the model's (14x slower). A fresh interpreter, as
    `pursuit train` starts."""
    import subprocess
    import sys

    code = ("import json; from pursuit.engine.timing import single_threaded_libraries\n"
            "from threadpoolctl import threadpool_info\n"
            "with single_threaded_libraries():\n"
            "    import pursuit.engine.agent\n"
            "    print(json.dumps([i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "", "OMP_NUM_THREADS": ""})
    threads = json.loads(out.stdout)
    assert len(threads) >= 2 and threads == [1] * len(threads), threads


@pytest.mark.parametrize("annealed, n", [((), 25), (("schedule.start=50",), 150)])
def test_the_model_loop_is_the_plain_training(small_cfg, texture, annealed, n):
    """pursuit.model.loop (frame, step, advance: the paper's loop, plainly) trains the run the
    Trainer trains on the plain engine, bit for bit (the same calls in the same order), with
    its rates annealed by a [schedule] too."""
    from pursuit.model import Agent, World, loop

    cfg = small_cfg.override(["training.engine=plain", *annealed])
    t = Trainer(cfg, [texture])
    world_rng, agent_seed = seeds(cfg.training.seed)
    world, agent = World(cfg, [texture], world_rng), Agent(cfg, agent_seed)
    seen = []
    loop(world, agent, n, observe=lambda w, info: seen.append((w.k, info.reward)))
    for _ in range(n):
        t.step()
    assert [k for k, _ in seen] == list(range(n)) and seen[0][1] is None and seen[-1][1] is not None
    assert agent.coders["fine"].cfg.eta == t.agent.coders["fine"].cfg.eta == (
        cfg.coding.fine.eta * (0.5 if annealed else 1.0))               # 50/100 from k = 100
    for (k, x), (_, y) in zip(_agent_arrays({"agent": agent.state_dict()}).items(),
                              _agent_arrays(t.state_dict()).items()):
        np.testing.assert_array_equal(x, y, err_msg=k)
    np.testing.assert_array_equal(world.eye_velocity, t.world.eye_velocity)


def test_the_plain_engine_trains_end_to_end(small_cfg, texture, tmp_path):
    """``training.engine = "plain"`` (the reference every kernel is tested against): train,
    checkpoint, resume bit for bit, calibrate the slip sense, load and test it; its metrics
    name every active scale."""
    from pursuit import Controller, evaluate

    cfg = small_cfg.override(["training.engine=plain", "sense.calibrate=true", "sense.sequences=2",
                              "sense.trial_sequences=2", "sense.body_sequences=2", "sense.body_ideal_sequences=3",
                              'coding.scales="coarser+coarse+fine"', "coding.coarser.n_bases=16",
                              *(f"coding.{s}.n_coefficients=3" for s in ("coarser", "coarse", "fine"))])
    full = cfg.override(["training.iterations=200"])
    train(full.override(["sense.calibrate=false"]), tmp_path / "a", progress=False, textures=[texture])
    train(cfg.override(["training.iterations=100", "sense.calibrate=false"]), tmp_path / "b", progress=False,
          textures=[texture])
    res = train(full, tmp_path / "b", progress=False, textures=[texture])   # resumed, then calibrated
    assert res.resumed_from == 100 and res.iterations == 200 and res.sense is not None
    sa, sb = (checkpoint.load(tmp_path / r / "model.npz") for r in "ab")
    for (k, x), (_, y) in zip(_agent_arrays(sa).items(), _agent_arrays(sb).items()):
        np.testing.assert_array_equal(x, y, err_msg=k)
    assert "sense" in sb and "sense" not in sa
    rows = list(csv.DictReader(open(tmp_path / "b" / "metrics.csv")))
    assert list(rows[0]) == ["iteration", "mae_pan", "mae_tilt", "reward", "error_coarser", "error_coarse",
                             "error_fine", "it_per_s"]
    assert all(np.isfinite(float(rows[-1][f"error_{s}"])) for s in ("coarser", "coarse", "fine"))
    labels = []                                       # pursuit plot draws every scale's error
    import matplotlib.axes

    real_plot = matplotlib.axes.Axes.plot

    def plot(self, *args, **kwargs):
        labels.append(kwargs.get("label"))
        return real_plot(self, *args, **kwargs)

    from pursuit.figures import training_figure

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(matplotlib.axes.Axes, "plot", plot)
        assert training_figure(tmp_path / "b").is_file()
    assert {"e coarser", "e coarse", "e fine"} <= set(labels)
    ctrl = Controller.load(tmp_path / "b")
    assert ctrl.sense is not None and type(ctrl.agent).__name__ == "Agent"      # the plain model's agent
    r = evaluate(ctrl, 2, 0, textures=[texture])
    assert np.all(np.isfinite(r.errors))
