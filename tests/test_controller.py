import numpy as np
import pytest

from pursuit import Controller
from pursuit.protocol.evaluation import evaluate
from pursuit.store.checkpoint import CheckpointError
from pursuit.textures import load_set
from pursuit.training import train


def _train(out, *extra):
    """A toy run of pursuit train's defaults (``extra``: overrides) in ``out``."""
    from pursuit.config import Config

    cfg = Config().override(["coding.coarse.n_bases=32", "coding.fine.n_bases=32", "training.iterations=60",
                             "training.metrics_every=30", "training.checkpoint_every=30", "sense.calibrate=false",
                             *extra])
    rng = np.random.default_rng(0)
    train(cfg, out, progress=False, textures=[rng.random((200, 200)).astype(np.float32)])
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return _train(tmp_path_factory.mktemp("run"))


def test_step_returns_commands_within_limits(run_dir):
    ctrl = Controller.load(run_dir)
    rng = np.random.default_rng(1)
    for _ in range(5):
        v = ctrl.step((rng.random((240, 320)) * 255).astype(np.uint8))
        assert len(v) == 2 and abs(v[0]) <= 30 and abs(v[1]) <= 20
    v = ctrl.step(rng.random((240, 320)).astype(np.float32))            # float frames too
    assert isinstance(v, tuple) and all(isinstance(c, float) for c in v) and abs(v[0]) <= 30 and abs(v[1]) <= 20


@pytest.mark.rounding
def test_step_is_deterministic_and_reset_forgets(run_dir):
    frames = [np.random.default_rng(i).random((240, 320)) for i in range(6)]
    a, b = Controller.load(run_dir), Controller.load(run_dir / "model.npz")
    ra = [a.step(f) for f in frames]
    rb = [b.step(f) for f in frames]
    assert ra == rb
    a.reset()
    assert [a.step(f) for f in frames] == ra
    assert ra[0] == (0.0, 0.0)  # no previous frame yet: hold the (resting) velocity


@pytest.mark.parametrize("frame, match", [
    (np.zeros((240, 321)), "shape"),
    (np.zeros((240, 320, 3)), "shape"),
    (np.zeros((240, 320), np.int32), "dtype"),
    (np.full((240, 320), np.nan), "NaN"),
    (np.full((240, 320), 3.0), r"\[0, 1\]"),
    ([[0.0] * 320] * 240, "numpy array"),
])
def test_bad_frames_raise_value_error(run_dir, frame, match):
    ctrl = Controller.load(run_dir)
    with pytest.raises(ValueError, match=match):
        ctrl.step(frame)


def test_load_errors(tmp_path):
    with pytest.raises(CheckpointError, match="not a pursuit run directory"):
        Controller.load(tmp_path)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(CheckpointError, match="corrupt"):
        Controller.load(bad)


def test_evaluation_protocol_counts(run_dir):
    ctrl = Controller.load(run_dir)
    tex = [np.random.default_rng(2).random((200, 200)).astype(np.float32)]
    res = evaluate(ctrl, sequences=3, seed=0, textures=tex)
    assert res.errors.shape == (6, 2)  # measured at iterations 10 and 20 of each sequence
    s = res.summary()
    assert set(s) >= {"mae_pan", "mae_tilt", "sd_pan", "sd_tilt"}
    again = evaluate(ctrl, sequences=3, seed=0, textures=tex)
    np.testing.assert_array_equal(res.errors, again.errors)


def test_controller_learns_nothing(run_dir):
    """Bases and weights stay frozen; the normaliser adapts, and reset restores it."""
    ctrl = Controller.load(run_dir)
    agent = ctrl.agent
    before = {n: c.D.copy() for n, c in agent.coders.items()}
    ac = agent.ac.state_dict()                           # the critic and every policy's weights
    m1 = agent.normaliser.m1.copy()
    for i in range(5):
        ctrl.step(np.random.default_rng(i).random((240, 320)))
    for n, c in agent.coders.items():
        np.testing.assert_array_equal(c.D, before[n])
    after = agent.ac.state_dict()
    assert after.keys() == ac.keys()
    for k in ac:
        np.testing.assert_array_equal(after[k], ac[k], err_msg=k)
    assert not np.array_equal(agent.normaliser.m1, m1)   # adapting (actor_critic.adapt_at_test)
    ctrl.reset()
    np.testing.assert_array_equal(agent.normaliser.m1, m1)


@pytest.mark.parametrize("policy", ["softmax_gaussian", "softmax"])
def test_paper_strict_reads_the_current_weights_and_freezes_the_normaliser(run_dir, tmp_path, policy):
    """The paper's protocol: greedy on the weights themselves (the trained model's averages
    differ from them: W_mean from W, and the residual policy's U_mean from U), and the
    normaliser does not move at test time."""
    from pursuit.config import Config

    if policy != Config().actor_critic.policy:           # the same toy run with the other policy
        run_dir = _train(tmp_path, f'actor_critic.policy="{policy}"')
    default, strict = Controller.load(run_dir), Controller.load(run_dir, paper_strict=True)
    for d, s in zip(default.agent.ac.policies, strict.agent.ac.policies):    # pan and tilt
        ds, ss = d.state_dict(), s.state_dict()
        for weights, mean in (("W", "W_mean"), ("U", "U_mean")):
            if weights in ds:
                np.testing.assert_array_equal(ds[weights], ss[weights])
                assert not np.array_equal(ds[mean], ds[weights])
                np.testing.assert_array_equal(ss[mean], ss[weights])
    m1 = strict.agent.normaliser.m1.copy()
    for i in range(5):
        strict.step(np.random.default_rng(i).random((240, 320)))
    np.testing.assert_array_equal(strict.agent.normaliser.m1, m1)
    for d, s in zip(default.agent.ac.policies, strict.agent.ac.policies):
        ds = d.state_dict()
        x = np.random.default_rng(9).standard_normal(ds["W"].shape[1])
        b = int(np.argmax(ds["W"] @ x))
        assert s.greedy(x) == (b if "U" not in ds else (b, s._within(b, ds["U"][b] @ x)))


def test_paper_strict_leaves_an_untrained_normaliser_adapting(run_dir):
    """An initial model's normaliser has no statistics: frozen, it would map every frame to zero
    features (and the greedy policy to its first action); it adapts instead."""
    ctrl = Controller.load(run_dir / "initial.npz", paper_strict=True)
    assert ctrl.agent.cfg.actor_critic.adapt_at_test
    for i in range(3):
        ctrl.step(np.random.default_rng(i).random((240, 320)))
    assert ctrl.agent.normaliser.t > 0


def test_reset_each_sequence_resets_the_controller(run_dir, monkeypatch):
    ctrl = Controller.load(run_dir)
    tex = load_set("test")[:2]
    calls = []
    real = ctrl.reset
    monkeypatch.setattr(ctrl, "reset", lambda: (calls.append(1), real())[1])
    res = evaluate(ctrl, sequences=3, seed=0, textures=tex, reset_each_sequence=True)
    assert len(calls) == 3 and res.summary()["reset_each_sequence"] is True
    calls.clear()
    evaluate(ctrl, sequences=3, seed=0, textures=tex)
    assert len(calls) == 1


def test_reset_starts_from_the_slow_moments(run_dir):
    """Whatever texture training ended on, a reset controller starts from the long-memory moments."""
    ctrl = Controller.load(run_dir)
    norm = ctrl.agent.normaliser
    p = norm.prior
    assert p["t"] > 0
    corr = 1.0 - (1.0 - norm.prior_rate) ** p["t"]
    np.testing.assert_array_equal(norm.m1, p["m1"] / corr)
    ctrl.step(np.random.default_rng(0).random((240, 320)))
    ctrl.step(np.random.default_rng(1).random((240, 320)))
    assert not np.array_equal(norm.m1, p["m1"] / corr)
    ctrl.reset()
    np.testing.assert_array_equal(norm.m1, p["m1"] / corr)


class _StillEye:
    """A controller that never moves the eye: its error is minus the object's velocity."""

    def __init__(self, config):
        self.config = config

    def reset(self):
        pass

    def step(self, frame, *, eye_reset=False):
        assert frame.shape == (240, 320)
        return 0.0, 0.0


def test_constant_velocity_and_fixed_speed_variants():
    from pursuit.config import Config

    tex = [np.random.default_rng(2).random((200, 200)).astype(np.float32)]
    still = _StillEye(Config())
    res = evaluate(still, sequences=4, seed=1, textures=tex, constant=True)
    assert res.errors.shape == (4, 2)                 # one measurement, at the end of each sequence
    both = evaluate(still, sequences=4, seed=1, textures=tex)
    np.testing.assert_array_equal(res.errors, both.errors[0::2])   # the velocity as first drawn, not reversed
    fixed = evaluate(still, sequences=20, seed=1, textures=tex, constant=True, speed=12.5)
    np.testing.assert_array_equal(np.abs(fixed.errors[:, 0]), 12.5)
    np.testing.assert_array_equal(fixed.errors[:, 1], 0.0)
    assert len(set(np.sign(fixed.errors[:, 0]))) == 2   # both directions


def test_hold_keeps_the_command_of_two_frames_back(run_dir):
    """Controller.step(frame, hold=True): no action, v(k+1) = v(k-1) (eq. 9 with a = 0)."""
    ctrl = Controller.load(run_dir)
    frames = [np.random.default_rng(10 + i).random((240, 320)) for i in range(6)]
    out = [ctrl.step(f) for f in frames[:4]]
    assert ctrl.step(frames[4], hold=True) == out[2]
    assert ctrl.step(frames[5], hold=True) == out[3]
    with pytest.raises(ValueError, match="test-mode"):
        ctrl.agent.step(np.zeros((96, 96), np.float32), learn=True, hold=True)


class _Recorder(_StillEye):
    """A still eye that records on which steps it was told to hold."""

    def __init__(self, config):
        super().__init__(config)
        self.held, self.n = [], 0

    def step(self, frame, *, eye_reset=False, hold=False):
        if hold:
            self.held.append(self.n)
        self.n += 1
        return super().step(frame, eye_reset=eye_reset)


def test_hold_on_jumps_marks_the_pairs_across_a_texture_change_or_a_reset():
    from pursuit.config import Config

    tex = [np.random.default_rng(2).random((200, 200)).astype(np.float32)]
    rec = _Recorder(Config())
    res = evaluate(rec, sequences=5, seed=1, textures=tex, hold_on_jumps=True)
    assert rec.held == [20, 40, 60, 80]              # a still eye never resets: the new objects only
    assert res.summary()["hold_on_jumps"] is True
    plain = _Recorder(Config())
    evaluate(plain, sequences=5, seed=1, textures=tex)
    assert plain.held == []


def test_a_perfect_stabiliser_is_fig7s_floor_and_a_start_clear_of_resets_lifts_it():
    """Past ~12.5 deg/s, 20 iterations carry the eye past its 25 deg reset; after it, even an
    eye that holds the seen point perfectly errs on the protocol's v_eye - v_obj. Started clear
    of the resets (evaluate(..., clear_of_resets=True)) it does not, up to the eye's 30 deg/s."""
    from pursuit.config import Config
    from pursuit.protocol.evaluation import perfect_stabiliser

    tex = [np.random.default_rng(2).random((200, 200)).astype(np.float32)]
    cfg = Config()
    assert perfect_stabiliser(cfg, 40, 1, tex, constant=True, speed=5.0).mae[0] < 0.5
    carried = perfect_stabiliser(cfg, 40, 1, tex, constant=True, speed=20.0)
    assert carried.mae[0] > 2.0 and carried.resets.any()      # 40 deg in a sequence: past the reset,
    assert np.abs(carried.errors[~carried.resets, 0]).max() < 1e-6   # which is all its error
    for speed in (20.0, 30.0):
        clear = perfect_stabiliser(cfg, 40, 1, tex, constant=True, speed=speed, clear_of_resets=True)
        # at 30 the eye passes its reset (the start is at most 24 deg out), but off the centre
        # the stabilising velocity exceeds the eye's 30 deg/s limit, and clipped it is v_obj
        assert clear.mae[0] < 1e-6 and clear.resets.any() == (speed > 25.0)
    assert perfect_stabiliser(cfg, 40, 1, tex, constant=True, speed=35.0, clear_of_resets=True).mae[0] == \
        pytest.approx(5.0)                            # the eye's limit
    still = evaluate(_StillEye(cfg), sequences=6, seed=1, textures=tex, constant=True, speed=10.0,
                     clear_of_resets=True)
    assert still.slips.shape == still.errors.shape and "slip_mae_pan" in still.summary()
    np.testing.assert_array_equal(np.abs(still.errors[:, 0]), 10.0)
    assert set(np.abs(still.velocities[:, 0])) == {10.0} and still.lead[0] == -10.0   # a still eye lags
    assert not still.resets.any() and still.summary()["reset_share"] == 0.0
    from pursuit.protocol.evaluation import TestResult

    off = TestResult(np.ones((2, 2)), 2, 0, slips=np.full((2, 2), np.nan)).summary()   # the plane never seen
    assert off["slip_measurements"] == 0 and off["slip_mae_pan"] is None
    assert "reset_share" not in off and np.isnan(TestResult(np.ones((2, 2)), 2, 0).lead).all()   # not recorded


def test_where_the_error_lies_by_speed():
    from pursuit.protocol.evaluation import TestResult

    v = np.array([[2.0, -1.0], [-12.0, 14.0], [25.0, 15.0], [24.0, 0.0]])      # 25 and 15: the limits
    err = np.array([[1.0, 0.5], [-2.0, -1.0], [3.0, 0.0], [-1.0, 2.0]])     # v_eye - v_obj
    r = TestResult(err, 2, 0, velocities=v, resets=np.array([False, False, True, False]))
    b = r.by_speed((25.0, 15.0))
    pan, tilt = b["pan"], b["tilt"]
    assert [x["measurements"] for x in pan] == [1, 0, 1, 0, 2] and pan[1]["share"] == 0.0
    assert "mae" not in pan[1]                                          # an empty bin
    assert pan[2]["mae"] == 2.0 and pan[2]["lead"] == 2.0     # at -12 deg/s an eye 2 faster along it: ahead
    assert pan[4]["mae"] == 2.0 and pan[4]["lead"] == 1.0 and pan[4]["mae_no_reset"] == 1.0
    assert [x["measurements"] for x in tilt] == [2, 0, 0, 0, 2] and tilt[0]["mae"] == 1.25
    assert b["reset"] == {"measurements": 1, "mae_pan": 3.0, "mae_tilt": 0.0}
    assert b["no_reset"]["mae_pan"] == pytest.approx(4 / 3)
    with pytest.raises(ValueError, match="velocities"):
        TestResult(err, 2, 0).by_speed((25.0, 15.0))


def test_every_controller_of_the_package_satisfies_the_protocol(run_dir):
    """reset() and step(frame, *, eye_reset=False): what evaluate, track and a robot's loop call."""
    import inspect

    from pursuit.diagnostics.slip import ReadoutPursuit
    from pursuit.envs import PolicyController
    from pursuit.protocol.controller import ModelController
    from pursuit.protocol.servo import VisualServo
    from pursuit.training.calibration import _Jittered

    for cls in (ModelController, VisualServo, PolicyController, ReadoutPursuit, _Jittered):
        p = inspect.signature(cls.step).parameters
        assert list(p)[:2] == ["self", "frame"], cls
        assert p["eye_reset"].kind is inspect.Parameter.KEYWORD_ONLY and p["eye_reset"].default is False, cls
        assert callable(getattr(cls, "reset", None)), cls
    model = Controller.load(run_dir)
    assert type(model) is ModelController and isinstance(model, Controller)
    assert isinstance(VisualServo(), Controller) and isinstance(_StillEye(None), Controller)
    assert not isinstance(object(), Controller)
