"""The body map (pursuit.model.self_calibration): fitted from the model's own commands, it
learns a sign, a swap and the ratio of the motors' gains, and from the image's shift a zoom;
it stays the identity in the body the model knows, and a controller that adapts keeps it
across a new scene."""

import cv2
import numpy as np
import pytest
from test_controller import _train

from pursuit import Controller
from pursuit.model.retina import central
from pursuit.model.self_calibration import BodyMap, BodySense, fit_map, image_shift, one_motor, unzoomed
from pursuit.model.slip_sense import SlipSense
from pursuit.protocol.evaluation import evaluate
from pursuit.store import checkpoint
from pursuit.store.checkpoint import CheckpointError
from pursuit.training.calibration import calibrate_body_run

M0 = np.array([[0.7, 0.05], [0.02, 0.85]])     # a read-out's change per command change, as calibrated
P0 = np.diag([-0.45, 0.44])                     # the image shift's (pixels), as calibrated


def _sense() -> BodySense:
    """A read-out that reads D's first two entries as the slip (the map is fed ds directly)."""
    return BodySense(SlipSense(np.ones(2), np.eye(2)), M0, P0)


def _changes(B, n, rng, scene=1.0, noise=0.5, outliers=0.05):
    """n command changes and the read-out's changes in a body B, the read-out's gain on the
    scene ``scene``; a share ``outliers`` of the changes are a new scene (the read-out jumps)."""
    dc = rng.normal(0, 3.0, (n, 2))
    ds = scene * dc @ (M0 @ B).T + rng.normal(0, noise, (n, 2))   # the read-out answers the eye: M0 B
    cut = rng.random(n) < outliers
    ds[cut] = rng.normal(0, 30.0, (cut.sum(), 2))
    return ds, dc


def test_fit_map_recovers_the_map_through_outliers():
    rng = np.random.default_rng(0)
    ds, dc = _changes(np.eye(2), 3000, rng, outliers=0.1)
    np.testing.assert_allclose(fit_map(ds, dc), M0, atol=0.05)
    with pytest.raises(ValueError, match="fit_map needs"):
        fit_map(ds[:2], dc[:2])


def test_one_motor_keeps_the_shape_and_drops_the_scene_gain():
    """A gain common to both axes (the scene, a zoom) is not told; the shape is."""
    np.testing.assert_allclose(one_motor(1.35 * np.diag([2.0, 1.0])), np.diag([2.0, 1.0]))
    np.testing.assert_allclose(one_motor(1.35 * np.diag([0.5, 1.0])), np.diag([0.5, 1.0]))
    np.testing.assert_allclose(one_motor(0.8 * np.diag([-1.0, 1.0])), np.diag([-1.0, 1.0]))
    swap = np.array([[0.0, 1.0], [1.0, 0.0]])
    np.testing.assert_allclose(one_motor(1.3 * swap), swap)
    np.testing.assert_allclose(one_motor(1.3 * np.eye(2)), np.eye(2))


def test_one_motor_takes_the_scene_gain_from_the_lens_fit():
    """Where the read-out's gain makes a weak motor as near 1 as the other axis, the pixels
    (which no photograph scales) tell which axis changed; a zoom is left to the lens."""
    weak = np.diag([0.5, 1.0])
    np.testing.assert_allclose(one_motor(1.45 * weak), np.diag([1.0, 2.0]))   # read the wrong way
    np.testing.assert_allclose(one_motor(1.45 * weak, lens=weak), weak)
    np.testing.assert_allclose(one_motor(0.7 * np.eye(2), lens=2.0 * np.eye(2)), np.eye(2))
    swap = np.array([[0.0, 1.0], [1.0, 0.0]])
    np.testing.assert_allclose(one_motor(1.3 * swap, lens=2.0 * swap), swap)
    # a lens fit of the other sign is not trusted: the shape's own gain nearest 1
    np.testing.assert_allclose(one_motor(1.3 * np.diag([-1.0, 1.0]), lens=np.diag([1.0, -1.0])),
                               np.diag([-1.0, 1.0]))


@pytest.mark.parametrize("B", [np.diag([-1.0, 1.0]), np.diag([2.0, 1.0]), np.diag([1.0, 0.5]),
                               np.array([[0.0, 1.0], [1.0, 0.0]])])
def test_the_map_learns_a_changed_body_after_the_known_one(B):
    rng = np.random.default_rng(1)
    m = BodyMap(_sense(), (30.0, 30.0))
    for ds, dc in zip(*_changes(np.eye(2), 1500, rng, scene=1.3)):
        m.observe(ds, dc)
    assert not m.engaged and np.array_equal(m.B, np.eye(2))     # the scene's gain alone: no change
    for ds, dc in zip(*_changes(B, 500, rng, scene=1.3)):
        m.observe(ds, dc)
    assert m.engaged
    np.testing.assert_allclose(m.B, B, atol=0.15)
    v = np.array([4.0, -2.0])
    np.testing.assert_allclose(B @ m.step(None, False, v), v, atol=1.0)   # the eye moves as the model meant
    m.forget()
    assert not m.engaged and np.array_equal(m.B, np.eye(2))


def test_the_map_stays_the_identity_in_the_known_body():
    rng = np.random.default_rng(2)
    m = BodyMap(_sense(), (30.0, 30.0))
    for scene in (0.8, 1.0, 1.4):                          # photographs that the read-out reads differently
        for ds, dc in zip(*_changes(np.eye(2), 1000, rng, scene=scene)):
            m.observe(ds, dc)
            assert not m.engaged
    assert np.array_equal(m.step(None, False, np.array([3.0, 1.0])), [3.0, 1.0])


def test_the_map_steps_with_the_timing_of_eq_9():
    """The read-out's change at frame k follows the change of the commands sent at k-2 and k-3."""
    seen = []

    class Watching(BodyMap):
        def observe(self, ds, dc):
            seen.append((ds.copy(), dc.copy()))

    m = Watching(_sense(), (100.0, 100.0))
    sent = [m.step(np.array([float(k), 0.0]), k == 4, np.array([10.0 * k, 0.0])) for k in range(7)]
    assert [s[0] for s in sent] == [0, 10, 20, 30, 40, 50, 60]
    # frames 1-3 follow frames 0-2; frame 4 is a known jump, so frames 4 and 5 give none
    assert [(ds[0], dc[0]) for ds, dc in seen] == [(1, 0), (1, 0), (1, 10), (1, 10)]
    with pytest.raises(ValueError, match="a body map needs"):
        BodyMap(_sense(), (30.0, 30.0), memory=10, alert_memory=100)
    with pytest.raises(ValueError, match="invertible ideal map"):
        BodySense(SlipSense(np.ones(2), np.eye(2)), np.zeros((2, 2)), P0)
    with pytest.raises(ValueError, match="invertible pixels map"):
        BodySense(SlipSense(np.ones(2), np.eye(2)), M0, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="predates the lens"):
        BodySense.from_state({"readout": SlipSense(np.ones(2), np.eye(2)).state_dict(), "ideal": M0})


def _smooth(shape, seed=0, sigma=3.0):
    """A smooth random photograph (float32)."""
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), sigma)


def test_unzoomed_is_the_central_window_at_zoom_1_and_undoes_a_zoom():
    frame = _smooth((240, 320))
    np.testing.assert_array_equal(unzoomed(frame, 96, 1.0), central(frame, 96))
    # a lens of twice the focal length: the central half of the frame, magnified 2x
    zoomed = cv2.resize(frame[60:180, 80:240], (320, 240), interpolation=cv2.INTER_LINEAR)
    seen = unzoomed(zoomed, 96, 2.0)
    assert seen.shape == (96, 96)
    err = np.abs(seen - central(frame, 96)).mean() / central(frame, 96).std()
    assert err < 0.1, err                                  # the view the model trained on, to resampling
    assert np.abs(unzoomed(zoomed, 96, 1.0) - central(frame, 96)).mean() / central(frame, 96).std() > 0.5
    # beyond the frame: its mean grey
    small = _smooth((100, 100))
    wide = unzoomed(small, 80, 2.0)
    np.testing.assert_allclose(wide[:5, :5], small.mean(), atol=1e-5)


def test_image_shift_reads_the_pixels_slip():
    scene = _smooth((200, 200), 1, sigma=1.0)
    before = np.ascontiguousarray(scene[40:168, 40:168])
    after = np.ascontiguousarray(scene[42:170, 37:165])    # the scene 3 columns right, 2 rows up
    np.testing.assert_allclose(image_shift(before, after, cv2.createHanningWindow((128, 128), cv2.CV_32F)),
                               [3.0, -2.0], atol=0.15)


@pytest.mark.parametrize("z, B", [(2.0, np.eye(2)), (0.5, np.eye(2)), (1.0, np.diag([2.0, 1.0])),
                                  (1.0, np.array([[0.0, 1.0], [1.0, 0.0]])), (2.0, np.diag([-1.0, 1.0]))])
def test_the_lens_fit_reads_a_zoom_and_only_a_zoom(z, B):
    """The image's shift per command change, read through P0, is ``z B``: the zoom is its gain
    common to both axes, and a motor's change alone leaves it at 1."""
    rng = np.random.default_rng(3)
    m = BodyMap(_sense(), (30.0, 30.0))
    for changed in (False, True):
        dc = rng.normal(0, 3.0, (800, 2))
        dp = dc @ (z * B if changed else np.eye(2)).T + rng.normal(0, 0.3, (800, 2))
        cut = rng.random(800) < 0.05
        dp[cut] = rng.normal(0, 20.0, (cut.sum(), 2))      # a new scene
        for a, b in zip(dp, dc):
            m.observe_lens(a, b)
        if not changed:
            assert m.zoom == 1.0
    assert m.zoom == pytest.approx(z, rel=0.1)
    m.forget()
    assert m.zoom == 1.0


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = _train(tmp_path_factory.mktemp("run"))
    rng = np.random.default_rng(0)
    body = calibrate_body_run(out, [rng.random((200, 200)).astype(np.float32)])
    return out, body


def test_calibrate_body_writes_a_body_sense_that_adapt_loads(calibrated, tmp_path):
    out, body = calibrated
    assert np.all(np.isfinite(body.ideal)) and abs(np.linalg.det(body.ideal)) > 1e-6
    ctrl = Controller.load(out, adapt=True)
    np.testing.assert_array_equal(ctrl.body_map.sense.ideal, body.ideal)
    assert Controller.load(out).body_map is None
    with pytest.raises(ValueError, match="paper_strict"):
        Controller.load(out, paper_strict=True, adapt=True)
    bare = tmp_path / "bare.npz"
    state = checkpoint.load(out / "model.npz")
    del state["body_sense"]
    checkpoint.save(bare, state)
    with pytest.raises(CheckpointError, match=f"{bare} holds no body sense.*--body-only"):
        Controller.load(bare, adapt=True)
    state["body_sense"] = {"readout": state.get("sense", {}), "ideal": np.eye(2)}
    checkpoint.save(bare, state)
    with pytest.raises(CheckpointError, match="its body sense is damaged"):
        Controller.load(bare, adapt=True)


def test_reset_keeps_what_the_controller_learned_of_its_body(calibrated):
    out, _ = calibrated
    ctrl = Controller.load(out, adapt=True)
    rng = np.random.default_rng(0)
    tex = [rng.random((200, 200)).astype(np.float32)]
    evaluate(ctrl, 5, 0, tex)
    ctrl.body_map.B = np.diag([-1.0, 1.0])                 # as if it had learned an inverted pan motor
    ctrl.reset()
    assert np.array_equal(ctrl.body_map.B, np.diag([-1.0, 1.0]))
    ctrl.forget_body()
    assert np.array_equal(ctrl.body_map.B, np.eye(2))


class _Constant:
    """A controller that always commands the same velocity."""

    def reset(self):
        pass

    def step(self, frame, *, eye_reset=False):
        return 10.0, 0.0


def test_a_body_changed_during_the_test_holds_from_its_frame(texture):
    """evaluate(change_at=...): the driver changes the body at that frame, and the windows follow it."""
    from pursuit.config import BodyConfig

    r = evaluate(_Constant(), 10, 0, [texture], body=BodyConfig(pan_gain=-1.0), change_at=100)
    eye = r.errors + r.velocities                            # v_eye = error + v_obj
    np.testing.assert_allclose(eye[r.frames < 100, 0], 10.0)
    np.testing.assert_allclose(eye[r.frames > 101, 0], -10.0)
    w = r.windows(60, 100)
    assert [(x["from"], x["to"]) for x in w] == [(0, 40), (40, 100), (100, 160), (160, 200)]
    assert sum(x["measurements"] for x in w) == len(r.errors) == 20
    with pytest.raises(ValueError, match="change_at = -1"):
        evaluate(_Constant(), 1, 0, [texture], change_at=-1)


def test_pursuit_test_adapt_reports_windows_and_names_bad_options(calibrated, capsys):
    import json

    from pursuit.cli import main

    out, _ = calibrated
    assert main(["test", str(out), "--adapt", "--body", "pan_gain=-1", "--change-at", "100", "--sequences", "10",
                 "--window", "100", "--textures", "train", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["adapt"] and res["change_at"] == 100 and len(res["windows"]) == 2 and "initial" not in res
    assert np.array(res["body_map"]).shape == (2, 2)
    assert main(["test", str(out), "--adapt", "--sequences", "5", "--textures", "train"]) == 0
    assert "per window of frames" in capsys.readouterr().out
    for bad, says in ((["--change-at", "100"], "needs a --body"), (["--adapt", "--paper-strict"], "--adapt is for"),
                      (["--window", "0"], "--window = 0")):
        assert main(["test", str(out), *bad]) == 2
        assert says in capsys.readouterr().err
    assert main(["calibrate", str(out), "--body-only", "--sigma", "3"]) == 2
    assert "--body-only keeps the slip sense" in capsys.readouterr().err


def test_the_bundled_model_learns_an_inverted_pan_motor_as_it_works():
    """Behavioural, on the held-out photographs: a pan motor wired backwards from the first
    frame, never told. Frozen, the eye runs away from every object (~30 deg/s pan error);
    adapting, the map finds the sign within a few hundred frames and the error comes back to
    a few deg/s (the tolerance leaves room for other CPUs' rounding)."""
    from pursuit.config import BodyConfig
    from pursuit.engine.timing import single_threaded_libraries
    from pursuit.textures import load_set

    with single_threaded_libraries():
        ctrl = Controller.load("pretrained", adapt=True)
        r = evaluate(ctrl, 150, 0, load_set("test"), body=BodyConfig(pan_gain=-1.0))
    assert ctrl.body_map.B[0, 0] < -0.7 and abs(ctrl.body_map.B[1, 1] - 1) < 0.3
    late = [w for w in r.windows(500) if w["from"] >= 1000]
    assert np.mean([w["mae_pan"] for w in late]) < 3.0 and np.mean([w["mae_tilt"] for w in late]) < 2.0


def test_the_adaptation_experiment_writes_its_table_json_and_figure(calibrated, tmp_path, capsys):
    """python -m pursuit.experiments.adaptation, shortened: one change, two models, a few windows."""
    import json

    from pursuit.experiments import adaptation

    out, _ = calibrated
    assert adaptation.main([str(out), str(out), "--changes", "inverted_pan", "--before", "40", "--after", "60",
                            "--window", "20", "--workers", "1", "--out", str(tmp_path / "r")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    c = r["changes"]["inverted_pan"]
    assert len(c["adapting"]["frames"]) == 3 and len(c["frozen"]["per_model"]) == 2
    assert [set(x) for x in c["adapting"]["learned"]] == [{"map", "zoom"}] * 2 and "learned" not in c["frozen"]
    assert (tmp_path / "r.png").stat().st_size > 1000
    printed = capsys.readouterr().out
    assert "pan motor wired backwards" in printed and "before, frozen" in printed
    with pytest.raises(SystemExit, match="unknown change 'tilt'"):
        adaptation.main([str(out), "--changes", "tilt", "--out", str(tmp_path / "r")])


@pytest.mark.rounding
def test_a_body_map_resumes_from_its_state_bit_for_bit():
    """BodyMap.state_dict: a map loaded from it goes on as the one it was taken from."""
    rng = np.random.default_rng(3)
    a, b = BodyMap(_sense(), (30.0, 20.0)), BodyMap(_sense(), (30.0, 20.0))
    frames = [_smooth((240, 320), seed=i) for i in range(6)]

    def run(m, frames, seed):
        r = np.random.default_rng(seed)
        return [m.step(None if i == 0 else r.normal(size=2), False, r.normal(size=2) * 5)
                for i, f in enumerate(frames) if m.see(f, 64) is not None]

    for _ in range(150):                               # enough changes to leave the warm-up
        a.observe(*(lambda dc: (M0 @ np.diag([-1.0, 1.0]) @ dc, dc))(rng.normal(size=2) * 3))
    run(a, frames[:3], 0)
    b.load_state_dict(checkpoint._unflatten(*_round_trip(a.state_dict())))
    assert np.array_equal(a.B, b.B) and a.engaged == b.engaged
    np.testing.assert_array_equal(run(a, frames[3:], 1), run(b, frames[3:], 1))
    np.testing.assert_array_equal(a.motors.M, b.motors.M)
    np.testing.assert_array_equal(a.lens.M, b.lens.M)


def _round_trip(state):
    """A state through a checkpoint's JSON skeleton and arrays, as saving and loading does."""
    import json

    arrays = {}
    doc = json.loads(json.dumps(checkpoint._flatten(state, arrays, "")))
    return doc, arrays


@pytest.fixture(scope="module")
def adapted(calibrated, tmp_path_factory):
    """A toy default branched from a model with a body sense, its pan motor inverted, trained on
    adapting (training.adapt): in one go, and stopped half-way and resumed."""
    from pursuit.config import Config
    from pursuit.training.loop import train

    parent, _ = calibrated
    start = checkpoint.iteration(parent / "model.npz")
    cfg = Config.from_dict(checkpoint.load(parent / "model.npz")["config"]).override(
        ["training.adapt=true", "body.pan_gain=-1", f"body.change_at={start}", "training.checkpoint_every=20",
         "sense.calibrate=true", "sense.sequences=2", "sense.wide=0"])
    tex = [np.random.default_rng(0).random((200, 200)).astype(np.float32)]
    whole, halves = tmp_path_factory.mktemp("whole"), tmp_path_factory.mktemp("halves")
    train(cfg.override([f"training.iterations={start + 40}"]), whole, progress=False, textures=tex,
          start_from=parent / "model.npz")
    train(cfg.override([f"training.iterations={start + 20}"]), halves, progress=False, textures=tex,
          start_from=parent / "model.npz")
    train(cfg.override([f"training.iterations={start + 40}"]), halves, progress=False, textures=tex)
    return parent, whole, halves


@pytest.mark.rounding
def test_training_adapt_keeps_the_body_sense_refits_the_slip_sense_and_resumes_bit_for_bit(adapted):
    parent, whole, halves = adapted
    a, b, p = (checkpoint.load(d / "model.npz") for d in (whole, halves, parent))
    np.testing.assert_array_equal(a["body_sense"]["readout"]["weights"], p["body_sense"]["readout"]["weights"])
    assert "sense" in a and "sense" not in p                   # the slip sense fitted when the run completed
    assert a["body_map"]["motors"]["seen"] > 0                 # it fitted as it trained
    (doc_a, arr_a), (doc_b, arr_b) = _round_trip(a), _round_trip(b)
    assert doc_a == doc_b and arr_a.keys() == arr_b.keys()     # the whole state: agent, world, body map
    for key in arr_a:
        np.testing.assert_array_equal(arr_a[key], arr_b[key])


def test_a_model_trained_adapting_starts_from_its_body_map(adapted):
    _, whole, _ = adapted
    state = checkpoint.load(whole / "model.npz")
    going_on, frozen = Controller.load(whole, adapt=True), Controller.load(whole)
    for ctrl in (going_on, frozen):
        np.testing.assert_array_equal(ctrl.body_map.B, state["body_map"]["B"])
    assert going_on.body_map.fitting and not frozen.body_map.fitting
    seen = frozen.body_map.motors.seen
    evaluate(frozen, 2, 0, [np.random.default_rng(1).random((200, 200)).astype(np.float32)])
    assert frozen.body_map.motors.seen == seen                 # frozen, it uses the map as it is


def test_training_adapt_needs_a_body_sense(calibrated, tmp_path):
    from pursuit.config import Config, ConfigError
    from pursuit.training.loop import train

    parent, _ = calibrated
    cfg = Config.from_dict(checkpoint.load(parent / "model.npz")["config"]).override(["training.adapt=true"])
    with pytest.raises(ConfigError, match="branch from one"):
        train(cfg, tmp_path / "fresh", progress=False, textures=[np.ones((200, 200), np.float32)])
    bare = tmp_path / "bare.npz"
    state = checkpoint.load(parent / "model.npz")
    del state["body_sense"]
    checkpoint.save(bare, state)
    more = cfg.override([f"training.iterations={int(state['iteration']) + 10}"])
    with pytest.raises(ConfigError, match=f"{bare} holds none"):
        train(more, tmp_path / "branch", progress=False, textures=[np.ones((200, 200), np.float32)], start_from=bare)


def test_the_bundled_model_trained_on_adapting_learns_an_inverted_pan_motor(tmp_path):
    """Behavioural: the bundled model, its pan motor wired backwards, trained on with
    training.adapt; the map it fits from its own commands finds the sign within 2,000
    iterations, and the eye follows the objects again (the training MAE of the last 100
    measurements, against ~30 deg/s frozen; the tolerance leaves room for other CPUs'
    rounding)."""
    from pursuit import pretrained
    from pursuit.config import Config
    from pursuit.training.loop import train

    src = pretrained.model_file()
    state = checkpoint.load(src)
    k = int(state["iteration"])
    cfg = Config.from_dict(state["config"]).override(
        ["training.adapt=true", "body.pan_gain=-1", f"body.change_at={k}", f"training.iterations={k + 2000}",
         "training.threads=1", "training.mae_window=100", "training.checkpoint_every=100000",
         "sense.calibrate=false"])
    r = train(cfg, tmp_path / "run", progress=False, start_from=src)
    B = checkpoint.load(tmp_path / "run" / "model.npz")["body_map"]["B"]
    assert B[0, 0] < -0.6 and abs(B[1, 1] - 1) < 0.4
    assert r.mae_pan < 5.0 and r.mae_tilt < 3.0


def test_a_damaged_body_map_is_a_one_line_error(adapted, tmp_path):
    _, whole, _ = adapted
    state = checkpoint.load(whole / "model.npz")
    del state["body_map"]["motors"]
    bad = tmp_path / "bad.npz"
    checkpoint.save(bad, state)
    with pytest.raises(CheckpointError, match=f"{bad}: its body map is damaged"):
        Controller.load(bad, adapt=True)


def test_a_model_trained_adapting_calibrates_its_slip_sense_through_its_map(adapted, texture):
    """The jittered commands of the calibration go to the motors through the map the model
    learned (held as it is); the rows keep the model's own commands."""
    from pursuit.training.calibration import _Jittered

    _, whole, _ = adapted
    ctrl = Controller.load(whole)
    ctrl.body_map.B = np.array([[-1.0, 0.0], [0.0, 0.5]])
    j = _Jittered(ctrl, 1.0, 0, 10)
    frame = texture[:240, :320]
    for _ in range(3):
        sent = np.array(j.step(frame))
        own = j.agent.history[1]
        np.testing.assert_allclose(sent, np.clip([-own[0], 2 * own[1]], -j.agent.limits, j.agent.limits))


def test_a_map_shaped_by_the_pixels_ignores_a_biased_read_out():
    """shape="pixels" (training.adapt): the map is the lens fit's ``L / z``; a read-out whose gains
    are off per axis (as the exploration's command changes make them) does not move it."""
    rng = np.random.default_rng(5)
    for shape, expect in (("pixels", np.diag([-1.0, 1.0])), ("features", None)):
        m = BodyMap(_sense(), (30.0, 20.0), shape=shape)
        for _ in range(600):
            dc = rng.normal(size=2) * 3
            m.observe(M0 @ np.diag([1.4, 0.8]) @ np.diag([-1.0, 1.0]) @ dc, dc)
            m.observe_lens(np.diag([-1.0, 1.0]) @ dc + rng.normal(size=2) * 0.05, dc)
        if expect is not None:
            np.testing.assert_allclose(m.B, expect, atol=0.05)
            assert m.zoom == 1.0
        else:                                    # the read-out's bias is in the features' map
            assert abs(m.B[0, 0] / m.B[1, 1]) > 1.3
    with pytest.raises(ValueError, match="shape"):
        BodyMap(_sense(), (30.0, 20.0), shape="both")
