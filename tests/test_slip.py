import numpy as np
import pytest

from pursuit import Controller
from pursuit.build import build_agent
from pursuit.diagnostics.slip import reward_by_slip, slipping_pairs
from pursuit.protocol.controller import ModelController

SLIPS = np.arange(-6.0, 6.01, 1.5)


def _taught(cfg, texture, slip: float, rule: str = "gradient") -> Controller:
    """A model whose coders learned only from pairs slipping by ``slip`` deg/s in pan."""
    cfg = cfg.override([f"coding.basis_rule={rule}", "coding.fine.eta=1.0", "coding.coarse.eta=1.0"])
    agent = build_agent(cfg, 3)
    for _, axis, _, before, after in slipping_pairs(cfg, [slip], 400, seed=5, textures=[texture]):
        if axis == 0:
            agent.reset()
            agent.see(before)
            agent.see(after)
            agent.code(learn=True)
    return ModelController(agent)


def test_bases_that_learned_a_slip_encode_it_best_and_mirrored_ones_cannot(small_cfg, texture):
    """The reward peaks at the slip the bases learned (how a run's pursuit can keep an offset);
    with the mirrored rule the error is even in the slip: the learned slip and its reverse are
    encoded alike."""
    skewed = reward_by_slip(_taught(small_cfg, texture, 3.0), SLIPS, 40, textures=[texture])
    assert skewed.total.shape == (40, len(SLIPS), 2)
    assert set(skewed.errors) == {"coarse", "fine"}
    assert 1.5 <= skewed.optimum(0) <= 4.5
    assert skewed.curvature(0) > 0
    mirrored = reward_by_slip(_taught(small_cfg, texture, 3.0, "mirrored"), SLIPS, 40, textures=[texture])
    for tuning, even in ((skewed, False), (mirrored, True)):
        m = tuning.total[:, :, 0].mean(0)
        assert (np.max(np.abs(m - m[::-1])) < 0.2 * np.ptp(m)) == even     # measured: 0.67, 0.07


def test_slipping_pairs_move_by_the_slip_and_name_bad_input(small_cfg, texture):
    """At no slip the second frame shows the first one's seen point on the line of sight; a slip
    moves the image by about ``slip * dt * focal`` pixels."""
    pairs = list(slipping_pairs(small_cfg, [0.0, 4.0], 3, textures=[texture]))
    assert [(i, a, j) for i, a, j, _, _ in pairs][:4] == [(0, 0, 0), (0, 0, 1), (0, 1, 0), (0, 1, 1)]
    _, _, _, before, still = pairs[0]
    _, _, _, _, slipped = pairs[1]
    c = before.shape[0] // 2
    assert np.abs(still[c - 8:c + 8, c - 8:c + 8] - before[c - 8:c + 8, c - 8:c + 8]).mean() < \
        0.5 * np.abs(slipped[c - 8:c + 8, c - 8:c + 8] - before[c - 8:c + 8, c - 8:c + 8]).mean()
    with pytest.raises(ValueError, match="slips must be"):
        next(slipping_pairs(small_cfg, [[1.0]], 3, textures=[texture]))
    with pytest.raises(ValueError, match="draws must be at least 1"):
        next(slipping_pairs(small_cfg, [1.0], 0, textures=[texture]))


def test_the_optimum_is_the_vertex_near_the_smallest_mean_and_a_spread_moves_it_downhill():
    from pursuit.diagnostics.slip import SlipTuning

    slips = np.arange(-2.0, 2.01, 0.25)
    skew = np.where(slips > 0.3, 3.0, 1.0) * (slips - 0.3) ** 2       # steeper above the minimum
    errors = np.stack([skew, (slips + 0.5) ** 2], axis=-1)[None] + np.zeros((4, 1, 1))
    t = SlipTuning(slips, {"fine": errors})
    assert t.optimum(1) == pytest.approx(-0.5, abs=1e-9)
    assert t.curvature(1) == pytest.approx(1.0, abs=1e-9)
    assert abs(t.optimum(0) - 0.3) < 0.25                       # a kink: within a grid step
    assert t.optimum(0, blur=0.5) < t.optimum(0) - 0.05         # the spread favours the gentle side
    rising = SlipTuning(slips, {"fine": np.stack([slips, slips], axis=-1)[None]})
    assert rising.optimum(0) == -2.0                             # no minimum inside the grid: its edge


def test_the_example_measures_a_run_and_writes_its_numbers_and_figure(small_cfg, texture, tmp_path):
    """examples/reward_by_slip.py at a toy size: the optimum, the spread's, the bias, the curve
    (zero at zero slip), the JSON and the figure."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from pursuit.training import train

    run = tmp_path / "run"
    train(small_cfg.override(["training.iterations=40"]), run, progress=False, textures=[texture])
    script = Path(__file__).parents[1] / "examples" / "reward_by_slip.py"
    cmd = [sys.executable, str(script), str(run), "--draws", "2", "--range", "1", "--step", "0.4",
           "--blur", "0.5", "--sequences", "1", "--json", str(tmp_path / "s.json"), "--out", str(tmp_path / "s.png")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["slips"] == [-0.8, -0.4, 0.0, 0.4, 0.8]
    row = d["runs"][0]
    assert row["iteration"] == 40 and len(row["bias"]) == 2 and set(row["blurred"]) == {"0.5"}
    assert [c[2] for c in row["curve"]] == [0.0, 0.0] and (tmp_path / "s.png").stat().st_size > 1000
    bad = subprocess.run(cmd[:3] + ["--step", "0"], capture_output=True, text=True, timeout=600)
    assert bad.returncode != 0 and "--step must be positive" in bad.stderr


def test_fig7_resets_counts_the_resets_of_figure_7s_sequences_started_clear(small_cfg, texture, tmp_path):
    """examples/fig7_resets.py at a toy size: one line per speed, its share of sequences with a
    reset the one evaluate records for Fig. 7 started clear."""
    import subprocess
    import sys
    from pathlib import Path

    from pursuit.protocol.evaluation import evaluate
    from pursuit.training import train

    run = tmp_path / "run"
    train(small_cfg.override(["training.iterations=40"]), run, progress=False, textures=[texture])
    fig7 = evaluate(Controller.load(run), 4, 0, constant=True, speed=25.0, clear_of_resets=True)
    assert fig7.resets.shape == (4,) and fig7.velocities.shape == (4, 2)
    script = Path(__file__).parents[1] / "examples" / "fig7_resets.py"
    done = subprocess.run([sys.executable, str(script), str(run), "--speeds", "10", "25", "--sequences", "4"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [ln for ln in done.stdout.splitlines() if "deg/s: MAE" in ln]
    assert len(lines) == 2 and "along the motion" in lines[1]
    assert f"MAE {fig7.mae[0]:.2f}; eye reset in {fig7.reset_share:.0%} of the sequences" in lines[1]


def test_a_readout_of_the_features_tells_the_slip_on_new_scenes(small_cfg, texture):
    """fit_readout on the features of slipping pairs (labels: the imposed slips) estimates the
    slip of pairs from other draws far better than their mean does."""
    from pursuit.diagnostics.slip import fit_readout, slip_features

    ctrl = ModelController(build_agent(small_cfg, 3))             # the initial, random bases
    slips = np.linspace(-3.0, 3.0, 7)
    F, S = slip_features(ctrl, slips, 30, seed=1, textures=[texture])
    assert F.shape == (30 * 2 * 7, 64) and S.shape == (30 * 2 * 7, 2)
    assert set(np.abs(S).sum(1)) == set(np.abs(slips)) and not np.any(S[:, 0] * S[:, 1])   # one axis at a time
    readout = fit_readout(F, S, ridge=1.0)
    Ft, St = slip_features(ctrl, slips, 20, seed=0, textures=[texture])
    guess = np.abs(St - S.mean(0)).mean(0)                         # the slips' own spread: 0.86 per axis
    assert np.all(readout.errors(Ft, St).mean(0) < 0.6 * guess) and readout.range == 3.0   # measured 0.39 / 0.36
    with pytest.raises(ValueError, match="fit_readout needs"):
        fit_readout(F, S[:, :1])


def test_readout_pursuit_replaces_only_the_small_changes(small_cfg, texture, tmp_path):
    """With no change small enough it is the Controller, error for error; with a read-out that
    always says 'no slip', every small change becomes a hold (v(k+1) = v(k-1))."""
    from pursuit.diagnostics.slip import ReadoutPursuit, SlipReadout
    from pursuit.protocol.evaluation import evaluate
    from pursuit.training import train

    run = tmp_path / "run"
    train(small_cfg.override(["training.iterations=60"]), run, progress=False, textures=[texture])
    n = sum(c.D.shape[0] for c in Controller.load(run).agent.coders.values())   # pooled features
    still = SlipReadout(np.zeros(n), np.ones(n), np.zeros((n, 2)), np.zeros(2), 3.0)
    plain = evaluate(Controller.load(run), 3, 0, textures=[texture])
    never = evaluate(ReadoutPursuit(Controller.load(run), still, small=-1.0), 3, 0, textures=[texture])
    np.testing.assert_array_equal(plain.errors, never.errors)
    rng = np.random.default_rng(0)
    frames = [rng.random((240, 320)).astype(np.float32) for _ in range(6)]
    for small, held in ((1e9, True), (-1.0, False)):
        ctrl = ReadoutPursuit(Controller.load(run), still, small=small)
        ctrl.agent.history[:] = [[3.0, -1.0], [5.0, 2.0]]           # v(k-1), v(k): the eye moving
        commands = [ctrl.step(f) for f in frames]
        assert (commands == [(3.0, -1.0), (5.0, 2.0)] * 3) == held  # each the one two steps back


def test_the_slip_readout_example_runs_end_to_end(small_cfg, texture, tmp_path):
    """examples/slip_readout.py at a toy size: the read-out's error, the model with and without it."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from pursuit.training import train

    run = tmp_path / "run"
    train(small_cfg.override(["training.iterations=40"]), run, progress=False, textures=[texture])
    script = Path(__file__).parents[1] / "examples" / "slip_readout.py"
    cmd = [sys.executable, str(script), str(run), "--draws", "3", "--slips", "3", "--sequences", "2",
           "--json", str(tmp_path / "r.json")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "the read-out errs" in done.stdout and "from the read-out: mae" in done.stdout
    row = json.loads((tmp_path / "r.json").read_text())["runs"][0]
    assert len(row["readout_mae"]) == 2 and len(row["policy"]["median"]) == 2 and row["iteration"] == 40
    bad = subprocess.run(cmd[:3] + ["--slips", "1"], capture_output=True, text=True, timeout=600)
    assert bad.returncode != 0 and "--slips at least 2" in bad.stderr
