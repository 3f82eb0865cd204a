"""Frame pairs across a jump ([jumps]): the efference copy of the eye's reset, the surprise detector."""


import numpy as np
import pytest

from pursuit import Controller
from pursuit.build import build_agent
from pursuit.config import Config
from pursuit.model.jumps import JumpDetector
from pursuit.protocol.controller import ModelController
from pursuit.protocol.evaluation import evaluate
from pursuit.store import checkpoint
from pursuit.training import train

JUMPS = ["jumps.efference_copy=true", "jumps.detector=learned", "jumps.memory=30", "jumps.every=3"]


def test_the_detector_learns_to_tell_two_made_up_classes_apart():
    """The read-out is logistic regression: on two separable clouds it learns the boundary."""
    rng = np.random.default_rng(0)
    det = JumpDetector(8, rate=0.05, threshold=0.5)
    centre = rng.normal(0, 1, 8) / np.sqrt(8)
    errors = {"coarse": 0.2, "fine": 0.2}
    assert not det.is_jump(centre, errors)                     # nothing learned: never a jump
    for _ in range(2000):
        det.learn(det.inputs(centre + rng.normal(0, 0.1, 8), {"coarse": 0.4, "fine": 0.3}), True)
        det.learn(det.inputs(-centre + rng.normal(0, 0.1, 8), errors), False)
    assert det.is_jump(centre, {"coarse": 0.4, "fine": 0.3}) and not det.is_jump(-centre, errors)
    other = JumpDetector(8, 0.05, 0.5)
    other.load_state_dict(det.state_dict())
    np.testing.assert_array_equal(other.u, det.u)


@pytest.mark.parametrize("engine", ["plain", "compiled"])
def test_a_jump_pair_takes_no_action_and_closes_no_transition(texture, engine):
    """With the efference copy, the pair across the eye's reset (step j) gets no action
    (v(k+1) = v(k-1)) and its reward r(j) closes nothing; nor does r(j+2), the reward of
    that missing action: every other reward closes the transition of two steps back."""
    from pursuit.engine.agent import CompiledAgent
    from pursuit.model.agent import Agent

    cfg = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"',
                             "jumps.efference_copy=true"])
    agent = (Agent if engine == "plain" else CompiledAgent)(cfg, 0)
    updates = []
    agent.ac.update = lambda x, a, pi, r, x_next: updates.append(r)
    rng = np.random.default_rng(2)
    rewards, commands, jumps, j = [], [], [], 6
    for k in range(12):
        r0, c0 = rng.integers(0, 300, 2)
        v, info = agent.step(texture[r0:r0 + 96, c0:c0 + 96].copy(), learn=True, eye_reset=k == j)
        rewards.append(info.reward)
        commands.append(v.copy())
        jumps.append(info.jump)
    assert jumps == [k == j for k in range(12)]
    np.testing.assert_array_equal(commands[j], commands[j - 2])          # eq. (9) with a = 0
    assert updates == [rewards[k] for k in range(3, 12) if k not in (j, j + 2)]


def test_without_the_efference_copy_eye_reset_changes_nothing(texture):
    from pursuit.model.agent import Agent

    cfg = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"',
                             "jumps.efference_copy=false"])
    a, b = Agent(cfg, 0), Agent(cfg, 0)
    rng = np.random.default_rng(3)
    for k in range(10):
        r0, c0 = rng.integers(0, 300, 2)
        w = texture[r0:r0 + 96, c0:c0 + 96].copy()
        va, ia = a.step(w, learn=True)
        vb, ib = b.step(w, learn=True, eye_reset=k % 3 == 0)
        np.testing.assert_array_equal(va, vb)
        assert not ib.jump


def test_the_controller_holds_on_eye_reset_if_the_model_heeds_it():
    frames = [np.random.default_rng(10 + i).random((240, 320)) for i in range(5)]
    for heeds in (True, False):
        cfg = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"',
                                 f"jumps.efference_copy={str(heeds).lower()}"])
        ctrl = ModelController(build_agent(cfg, 0))
        out = [ctrl.step(f) for f in frames[:4]]
        told = ctrl.step(frames[4], eye_reset=True)
        ctrl.reset()
        plain = [ctrl.step(f) for f in frames]
        assert out == plain[:4] and plain[4] != out[2]
        assert (told == out[2]) if heeds else (told == plain[4])


class _Told:
    """A controller that pans at its limit, so that the eye resets, and records eye_reset."""

    def __init__(self, config):
        self.config, self.n, self.told = config, 0, []

    def reset(self):
        pass

    def step(self, frame, eye_reset=False):
        if eye_reset:
            self.told.append(self.n)
        self.n += 1
        return 30.0, 0.0


def test_the_protocol_tells_the_controller_when_the_eye_was_recentred():
    tex = [np.random.default_rng(2).random((200, 200)).astype(np.float32)]
    ctrl = _Told(Config())
    evaluate(ctrl, sequences=3, seed=1, textures=tex)
    # 30 deg/s for 0.1 s: 3 deg a frame, 25 deg reached after 9 moves; the first command acts
    # from the second frame, so the eye is put back on frames 10, 19, 28, ...
    assert ctrl.told == list(range(10, 60, 9))


def test_training_with_jump_handling_resumes_bit_for_bit(small_cfg, texture, tmp_path):
    cfg = small_cfg.override([*JUMPS, "jumps.slip_lag=3"])     # every piece of the detector's state
    full = cfg.override(["training.iterations=300"])
    train(full, tmp_path / "a", progress=False, textures=[texture])
    train(cfg.override(["training.iterations=170"]), tmp_path / "b", progress=False, textures=[texture])
    train(full, tmp_path / "b", progress=False, textures=[texture])
    sa = checkpoint.load(tmp_path / "a" / "model.npz")["agent"]
    sb = checkpoint.load(tmp_path / "b" / "model.npz")["agent"]
    assert sa["detector"]["examples"] == sb["detector"]["examples"] > 100
    np.testing.assert_array_equal(sa["detector"]["u"], sb["detector"]["u"])
    assert [p is None for p in sa["pending"]] == [p is None for p in sb["pending"]]
    for k, x in sa["ac"].items():
        np.testing.assert_array_equal(x, sb["ac"][k], err_msg=k)
    for name, coder in sa["coders"].items():
        np.testing.assert_array_equal(coder["D"], sb["coders"][name]["D"], err_msg=name)


@pytest.mark.parametrize("engine", ["plain", "compiled"])
def test_the_made_up_pairs_teach_the_detector_and_not_the_bases(texture, engine):
    """The detector's own jump pairs are coded without learning: the bases of an agent with
    the detector are those of one without it, on the same frames; the read-out learns."""
    from pursuit.engine.agent import CompiledAgent
    from pursuit.model.agent import Agent

    base = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"'])
    cls = Agent if engine == "plain" else CompiledAgent
    plain, with_detector = cls(base, 0), cls(base.override(["jumps.detector=learned", "jumps.memory=5",
                                                            "jumps.every=2"]), 0)
    rng = np.random.default_rng(4)
    for _ in range(40):
        r0, c0 = rng.integers(0, 300, 2)
        w = texture[r0:r0 + 96, c0:c0 + 96].copy()
        plain.step(w, learn=True)
        with_detector.step(w, learn=True)
    for name in plain.coders:
        np.testing.assert_array_equal(plain.coders[name].D, with_detector.coders[name].D)
    # 39 steps after the priming one; made-up pairs from step 10 (an older memory exists), every 2nd: 2 examples each
    assert with_detector.detector.examples == 2 * len(range(10, 40, 2)) and np.any(with_detector.detector.u)


@pytest.mark.parametrize("engine", ["plain", "compiled"])
def test_the_slip_pairs_are_one_scene_and_skip_the_eyes_resets(texture, engine):
    """jumps.slip_lag: each lesson adds the pair [p(k - lag) | p(k)] as no jump, unless the
    eye was re-centred (told) between the two frames; the bases do not learn from it."""
    from pursuit.engine.agent import CompiledAgent
    from pursuit.model.agent import Agent

    base = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"',
                              "jumps.detector=learned",
                              "jumps.memory=5", "jumps.every=2", "jumps.efference_copy=true"])
    cls = Agent if engine == "plain" else CompiledAgent
    without, with_lag = cls(base, 0), cls(base.override(["jumps.slip_lag=3"]), 0)
    rng = np.random.default_rng(4)
    for i in range(40):
        r0, c0 = rng.integers(0, 300, 2)
        w = texture[r0:r0 + 96, c0:c0 + 96].copy()
        told = i == 20                  # the eye was re-centred before frame 20: step 20 (frame 0 primes)
        without.step(w, learn=True, eye_reset=told)
        with_lag.step(w, learn=True, eye_reset=told)
    for name in without.coders:
        np.testing.assert_array_equal(without.coders[name].D, with_lag.coders[name].D)
    lessons = range(10, 40, 2)                               # the detector's steps, as above
    # a slip pair once 3 steps have passed since the reset at step 20 (the pairs of steps 20 and 22 span it)
    slips = [k for k in lessons if not 20 <= k < 23]
    assert without.detector.examples == 2 * len(lessons)
    assert with_lag.detector.examples == 2 * len(lessons) + len(slips) and len(slips) == len(lessons) - 2
    assert not np.array_equal(without.detector.u, with_lag.detector.u)


def test_paper_strict_ignores_the_drivers_eye_reset(small_cfg, texture, tmp_path):
    train(small_cfg.override(["jumps.efference_copy=true", "training.iterations=30"]), tmp_path,
          progress=False, textures=[texture])
    frames = [np.random.default_rng(20 + i).random((240, 320)) for i in range(5)]
    for strict in (False, True):
        ctrl = Controller.load(tmp_path, paper_strict=strict)
        out = [ctrl.step(f) for f in frames[:4]]
        told = ctrl.step(frames[4], eye_reset=True)
        ctrl.reset()
        plain = [ctrl.step(f) for f in frames]
        assert plain[4] != out[2]                   # else the check below could not fail
        assert told == (plain[4] if strict else out[2])
