import numpy as np
import pytest
from test_controller import _train

from pursuit import Controller
from pursuit.build import build_agent
from pursuit.diagnostics.slip import slipping_pairs
from pursuit.model.retina import central
from pursuit.model.slip_sense import SlipSense, command_changes, fit_sense, odd_features
from pursuit.protocol import evaluation
from pursuit.store import checkpoint
from pursuit.store.checkpoint import CheckpointError
from pursuit.training.calibration import calibrate, save_sense


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return _train(tmp_path_factory.mktemp("run"))


def _windows(cfg, n, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.random((cfg.max_window, cfg.max_window)).astype(np.float32) for _ in range(n)]


def test_odd_features_vanish_on_a_still_pair_and_flip_with_its_order(small_cfg):
    """D is odd in time: a pair of two equal frames reads exactly zero, and the same two frames
    in the other order read -D."""
    agent = build_agent(small_cfg, 3)
    a, b = _windows(small_cfg, 2)
    agent.see(a)
    agent.see(a)
    assert not np.any(odd_features(agent))
    agent.see(b)                                              # the pair [a | b]
    d_ab = odd_features(agent)
    forward = np.concatenate([f.copy() for f, _ in agent.code(learn=False).values()])
    np.testing.assert_allclose(odd_features(agent, forward), d_ab, rtol=1e-6, atol=1e-9)
    agent.see(a)                                              # the pair [b | a]
    assert np.abs(d_ab).max() > 0
    np.testing.assert_allclose(odd_features(agent), -d_ab, rtol=1e-6, atol=1e-9)   # one code path: exact to rounding
    assert d_ab.shape == (sum(sc.n_bases for sc in agent.scales.values()),)


def _experience(rng, M, steps=4000, noise=0.05, reversal=10):
    """Rows an agent would keep: the object's stabilising velocity ``u`` holds for ``reversal``
    steps then flips (not told), the held velocity is ``u`` plus a wandering slip, and the odd
    features are linear in the slip; every 50th pair is a known jump with garbage features."""
    rows, s, u = [None], np.zeros(2), rng.uniform(-15, 15, 2)
    for k in range(steps):
        if k % reversal == 0:
            u = -u if rng.random() < 0.7 else rng.uniform(-15, 15, 2)
        s = np.clip(0.6 * s + rng.normal(0, 1.0, 2), -3, 3)
        jump = k % 50 == 49
        D = rng.normal(0, 100, len(M)) if jump else M @ s + rng.normal(0, noise, len(M))
        rows.append((D, u + s, jump))
    return rows


def test_fit_sense_learns_the_slip_from_command_changes_alone():
    """No slip label enters: the held velocities are the slip plus an unknown velocity that
    changes every 10 steps; the trimmed fit reads fresh slips to a tenth of a deg/s, and the
    reversals are what it leaves out."""
    rng = np.random.default_rng(0)
    M = rng.normal(0, 1, (30, 2)) * rng.uniform(0.2, 3.0, (30, 1))
    rows = _experience(rng, M)
    sense = fit_sense(rows, ridge=1e-4)
    s = rng.uniform(-3, 3, (500, 2))
    D = s @ M.T + rng.normal(0, 0.05, (500, len(M)))
    err = np.abs(sense(D) - s).mean(0)
    assert np.all(err < 0.1), err                                                # measured: ~0.03
    assert all(0.75 < k < 0.95 for k in sense.kept), sense.kept                  # ~1 change in 10 trimmed
    untrimmed = fit_sense(rows, ridge=1e-4, passes=0)
    assert np.all(np.abs(untrimmed(D) - s).mean(0) > 2 * err)
    dD, dv = command_changes(rows)
    assert len(dD) == len(dv) < len(rows) - 1                                    # none across a known jump


def test_fit_sense_and_slip_sense_name_bad_input():
    rows = [(np.ones(3), np.zeros(2), False), None, (np.ones(3), np.zeros(2), False)]
    with pytest.raises(ValueError, match="no two successive frame pairs"):
        fit_sense(rows)
    with pytest.raises(ValueError, match="ridge > 0"):
        fit_sense(rows, ridge=0)
    with pytest.raises(ValueError, match=r"weights \(n, 2\)"):
        SlipSense(np.ones(3), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="finite weights"):
        SlipSense(np.ones(3), np.full((3, 2), np.nan))
    with pytest.raises(ValueError, match="span > 0"):
        SlipSense(np.ones(3), np.zeros((3, 2)), span=0)


class _Fixed(SlipSense):
    """A sense that reads the same slip from every pair."""

    def __call__(self, D):
        return np.array([1.0, 5.0])


def test_the_sense_replaces_the_small_changes_within_its_span(run_dir):
    """Pan (sensed 1 deg/s, within the span): ``v(k+1) = v(k-1) - 1`` where the policy's change
    is at most ``small``; tilt (5 deg/s, beyond the span) keeps the policy's command."""
    agent = Controller.load(run_dir).agent
    n = sum(sc.n_bases for sc in agent.scales.values())
    rng = np.random.default_rng(1)
    checked = set()
    for k in range(12):
        earlier = agent.history[0].copy()
        v, info = agent.step(rng.random((agent.window, agent.window)).astype(np.float32), learn=False)
        if info.actions is None:
            continue
        policy = v.copy()
        change = abs(agent.ac.policies[0].increment(info.actions[0]))
        small = (0.0, np.inf)[k % 2]
        corrected = _Fixed(np.ones(n), np.zeros((n, 2)), small=small).correct(agent, earlier, info)
        np.testing.assert_array_equal(agent.history[1], corrected)           # kept as v(k+1)
        assert corrected[1] == policy[1]
        replaced = change <= small
        checked.add(replaced)
        expect = np.clip(earlier[0] - 1.0, -agent.limits[0], agent.limits[0]) if replaced else policy[0]
        assert corrected[0] == pytest.approx(expect)
    assert True in checked                          # small = inf replaced every pan change it saw


def test_calibrate_save_load_and_paper_strict(run_dir, tmp_path):
    """The calibrated sense goes into the model file and comes back with it; paper-strict
    leaves it out; a damaged or mismatched sense is named, and the file is never half-written."""
    rng = np.random.default_rng(0)
    textures = [rng.random((200, 200)).astype(np.float32)]
    ctrl = Controller.load(run_dir)
    sense = calibrate(ctrl, sequences=3, textures=textures)
    n = sum(sc.n_bases for sc in ctrl.agent.scales.values())
    assert sense.n_features == n and np.all(np.isfinite(sense.weights))
    model = tmp_path / "model.npz"
    model.write_bytes((run_dir / "model.npz").read_bytes())
    assert save_sense(model, sense) == model
    loaded = Controller.load(model)
    np.testing.assert_array_equal(loaded.sense.weights, sense.weights)
    assert Controller.load(model, paper_strict=True).sense is None
    assert Controller.load(run_dir).sense is None
    with pytest.raises(ValueError, match=f"reads 3 features, the model in {model} has {n}"):
        save_sense(model, SlipSense(np.ones(3), np.zeros((3, 2))))
    np.testing.assert_array_equal(Controller.load(model).sense.weights, sense.weights)   # untouched
    state = checkpoint.load(model)
    state["sense"]["weights"] = np.zeros((n + 1, 2))
    checkpoint.save(model, state)
    with pytest.raises(CheckpointError, match=f"checkpoint {model}: its slip sense is damaged"):
        Controller.load(model)


def test_the_calibration_keeps_the_range_its_own_reward_prefers(run_dir, monkeypatch):
    """With ``wide`` the calibration tries the sense over both ranges and keeps the one whose
    commands earned the higher mean reward, read from the model's own steps (no label of the
    world); without, it keeps small / span. The controller is left as it was given."""
    from pursuit.training import calibration

    textures = [np.random.default_rng(4).random((200, 200)).astype(np.float32)]
    ctrl = Controller.load(run_dir)
    narrow = calibrate(ctrl, sequences=3, textures=textures, wide=0.0)
    assert (narrow.small, narrow.span) == (2.5, 3.0) and ctrl.sense is None
    ranges = [(2.5, 3.0), (40.0, 40.0)]
    sense, means = calibration.choose_range(ctrl, narrow, ranges, 3, 2, textures, confidence=0.0)
    assert len(means) == 2 and all(np.isfinite(means)) and means[0] != means[1]
    assert (sense.small, sense.span) == ranges[int(np.argmax(means))]       # no margin: the higher mean
    np.testing.assert_array_equal(sense.weights, narrow.weights)
    assert ctrl.sense is None
    sure, again = calibration.choose_range(ctrl, narrow, ranges, 3, 2, textures, confidence=100.0)
    assert again == means and (sure.small, sure.span) == ranges[0]          # the first, unless beyond doubt
    # the rewards decide: a range whose trial earns more wins, whichever it is
    for better in (0, 1):
        monkeypatch.setattr(calibration, "choose_range", lambda c, s, ranges, *a, b=better: (
            SlipSense(s.scale, s.weights, *ranges[b]), [0.0, 0.0]))
        chosen = calibrate(ctrl, sequences=3, textures=textures, wide=40.0, trial_sequences=3)
        assert (chosen.small, chosen.span) == [(2.5, 3.0), (40.0, 40.0)][better]


def test_a_range_must_earn_more_than_its_noise():
    """The gain of one range over the first is the mean paired difference of the sequences' rewards
    in its standard errors: a consistent small gain counts, a large mean from one lucky sequence less."""
    from pursuit.training.calibration import paired_gain

    first = np.array([-0.30, -0.32, -0.28, -0.31])
    assert paired_gain(first, first + 0.01) == np.inf and paired_gain(first, first) == 0.0
    d = np.array([0.02, -0.01, 0.03, 0.0])
    assert paired_gain(first, first + d) == pytest.approx(d.mean() / (d.std(ddof=1) / 2))
    assert paired_gain(first, first - d) == pytest.approx(-paired_gain(first, first + d))
    lucky = np.array([0.2, -0.01, -0.01, -0.01])              # a higher mean, from one sequence
    assert lucky.mean() > d.mean() and paired_gain(first, first + lucky) < paired_gain(first, first + d)
    assert paired_gain(first[:1], first[:1] + 1.0) == 0.0     # one sequence: no error to measure


def test_training_ends_with_its_slip_sense_calibrated_once(tmp_path, monkeypatch):
    """pursuit train's default: a completed run calibrates its sense into model.npz by its
    [sense] (as pursuit.training.calibration.calibrate_run would), once; opened again, the run keeps its model
    file; a run resumes under other [sense] values; a stopped calibration leaves the model
    without a sense, and the next call calibrates it; the paper's setup calibrates none."""
    from pursuit import training
    from pursuit.config import Config
    from pursuit.training import loop
    from pursuit.training.calibration import calibrate_run

    quick = ("sense.body_sequences=2", "sense.body_ideal_sequences=3")      # the body sense: tested elsewhere
    out = _train(tmp_path / "run", "sense.calibrate=true", "sense.sequences=3", "sense.small=1.5", "sense.wide=0",
                 *quick)
    model = out / "model.npz"
    sense = Controller.load(out).sense
    assert sense is not None and sense.small == 1.5
    copy = tmp_path / "copy.npz"
    state = checkpoint.load(model)
    del state["sense"]
    checkpoint.save(copy, state)
    rng = np.random.default_rng(0)
    again = calibrate_run(copy, [rng.random((200, 200)).astype(np.float32)])   # _train's texture
    # training limits BLAS to one thread; here it has the cores: the same fit to rounding
    np.testing.assert_allclose(again.weights, sense.weights, rtol=1e-3, atol=1e-6)

    before = model.read_bytes()
    called = []
    monkeypatch.setattr("pursuit.training.calibration.calibrate", lambda *a, **k: called.append(1))
    _train(out, "sense.calibrate=true", "sense.sequences=5")   # complete, [sense] changed: resumes
    assert model.read_bytes() == before and not called
    monkeypatch.undo()

    cfg = Config.from_dict(checkpoint.load(model)["config"])
    result = training.TrainResult(out, 60, 0.0, 0.0, 0.0, 60)
    checkpoint.save(model, state)                       # the sense taken out again
    stopped = loop._sense(result, cfg, None, False, stop=lambda: True)
    assert stopped.sense_stopped and stopped.sense is None and "sense" not in checkpoint.load(model)
    # a sweep or reproduction reuses a run only when it is complete: here, with its sense
    assert not training.complete(out, cfg) and training.complete(out, cfg.override(["sense.calibrate=false"]))
    _train(out, "sense.calibrate=true", "sense.sequences=3", "sense.small=1.5", "sense.wide=0", *quick)
    np.testing.assert_array_equal(Controller.load(out).sense.weights, sense.weights)
    assert training.complete(out, cfg) and not training.complete(out, cfg.override(["training.iterations=61"]))
    assert not training.complete(tmp_path / "nothing", cfg)

    paper = Config.from_toml("paper")
    assert not paper.sense.calibrate and Config().sense.calibrate


def test_a_self_calibrated_sense_reads_the_slip_it_never_saw_labelled(small_cfg, texture):
    """Behaviour, on rendered frames: bases taught on slipping pairs of a texture; an eye that
    holds the image nearly still (the world's stabilising velocity plus N(0, 1) deg/s, as a
    trained policy keeps the slip small) watches it on the test schedule, and the sense is
    fitted from its held velocities and odd features alone (new scenes and reversals untold);
    read on labelled slipping pairs it reports the slip. Measured: gain 0.83 / 0.76 (the ridge
    shrinks it), correlation 0.98 / 0.99, MAE 0.25 / 0.30 deg/s."""
    cfg = small_cfg.override(["coding.fine.eta=1.0", "coding.coarse.eta=1.0"])
    agent = build_agent(cfg, 3)
    for _, _, _, before, after in slipping_pairs(cfg, np.linspace(-4, 4, 9), 30, seed=5, textures=[texture]):
        agent.reset()
        agent.see(before)
        agent.see(after)
        agent.code(learn=True)
    world, rng, rows, held = evaluation.test_world(cfg, [texture], 3), np.random.default_rng(4), [None], None
    for k in range(400):
        agent.see(central(world.frame(), agent.window))
        if held is not None:
            rows.append((odd_features(agent), held, world.recentred))     # what the agent knows
        u = world.stabilising_velocity()
        world.steer(np.where(np.isnan(u), world.obj_velocity, u) + rng.normal(0, 1.0, 2))
        held = world.eye_velocity.copy()
        world.move()
    sense = fit_sense(rows, ridge=1.0)         # 64 features, not the default model's 864
    slips = np.linspace(-2, 2, 5)
    read = {0: [], 1: []}
    for _, axis, j, before, after in slipping_pairs(cfg, slips, 12, seed=9, textures=[texture]):
        agent.reset()
        agent.see(before)
        agent.see(after)
        read[axis].append((slips[j], sense(odd_features(agent))[axis]))
    for axis in range(2):
        s, e = np.array(read[axis]).T
        gain, r, mae = np.polyfit(s, e, 1)[0], np.corrcoef(s, e)[0, 1], np.abs(e - s).mean()
        assert 0.6 < gain < 1.2 and r > 0.9 and mae < 0.45, (axis, gain, r, mae)
