"""The body (cfg.body): the lens and the motors the model is never told about, and the servo."""

import math

import numpy as np
import pytest

from pursuit.config import BodyConfig, Config, ConfigError
from pursuit.engine.world import CompiledWorld, render
from pursuit.experiments.reproduce.plan import BODY_CHANGES
from pursuit.model.world import World
from pursuit.model.world import render as render_reference
from pursuit.model.world import undistort
from pursuit.protocol.evaluation import body_of, evaluate
from pursuit.protocol.servo import VisualServo
from tests.test_world import _blob_texture, _centroid


def _world(sets, texture, cls=CompiledWorld):
    return cls(Config().override(sets), [texture], np.random.default_rng(0))


@pytest.mark.parametrize("sets, command, velocity", [
    ([], (10.0, -4.0), (10.0, -4.0)),
    (["body.pan_gain=2.0"], (10.0, -4.0), (20.0, -4.0)),
    (["body.pan_gain=-1.0"], (10.0, -4.0), (-10.0, -4.0)),
    (["body.swap_axes=true"], (10.0, -4.0), (-4.0, 10.0)),
    (["body.swap_axes=true"], (50.0, 0.0), (0.0, 30.0)),      # clipped to the pan command's limit first
])
def test_the_motors_turn_the_eye_by_their_gain_times_the_command(texture, sets, command, velocity):
    world = _world(sets, texture)
    world.advance(command)
    np.testing.assert_array_equal(world.eye_velocity, velocity)
    np.testing.assert_array_equal(world.error, np.array(velocity) - world.obj_velocity)


def test_a_body_change_holds_from_its_iteration_on(texture):
    world = _world(["body.pan_gain=-1.0", "body.change_at=3"], texture)
    seen = []
    for _ in range(5):
        world.advance((5.0, 0.0))            # steered at frame k (after the move to it)
        seen.append((world.k, world.eye_velocity[0]))
    assert seen == [(1, 5.0), (2, 5.0), (3, -5.0), (4, -5.0), (5, -5.0)]


def test_a_zoom_scales_the_image_about_its_centre():
    """Doubling the focal length doubles the image shift of a 1 deg turn."""
    shifts = []
    for scale in (1.0, 2.0, 0.5):
        world = _world(["world.background=0.0", f"body.focal_scale={scale}"], _blob_texture(sigma=2.0))
        x0, _ = _centroid(world.frame())
        world.eye[0] = 1.0
        x1, _ = _centroid(world.frame())
        shifts.append(x0 - x1)
    px = 257.0 * math.tan(math.radians(1.0))
    assert shifts == [pytest.approx(px, abs=0.03), pytest.approx(2 * px, abs=0.05), pytest.approx(px / 2, abs=0.03)]


def test_undistort_inverts_the_radial_model():
    r = np.linspace(0.0, 1.2, 50)
    for k1 in (-0.2, 0.1):
        r_d = r * (1 + k1 * r * r)
        np.testing.assert_allclose(undistort(r_d, k1), r, atol=1e-12)
    # past the image of the field of a barrel lens (r_d beyond the maximum of r (1 + k1 r^2)): no ray
    assert np.isnan(undistort(np.array([0.87]), -0.2)[0])


def test_a_barrel_lens_leaves_the_centre_and_pulls_the_periphery_in():
    """A point at the image centre stays; a point off-centre images nearer the centre."""
    ideal = _world(["world.background=0.0"], _blob_texture(sigma=2.0))
    barrel = _world(["world.background=0.0", "body.lens_k1=-0.2"], _blob_texture(sigma=2.0))
    assert _centroid(barrel.frame()) == pytest.approx(_centroid(ideal.frame()), abs=0.01)
    for w in (ideal, barrel):
        w.obj[:] = [15.0, 0.0]
    x_ideal, _ = _centroid(ideal.frame())
    x_barrel, _ = _centroid(barrel.frame())
    r = (x_ideal - 160.0) / 257.0                          # the pinhole radius, focal units
    assert x_barrel - 160.0 == pytest.approx(257.0 * r * (1 - 0.2 * r * r), abs=0.1)


@pytest.mark.rounding
def test_the_compiled_lens_equals_the_model(texture):
    world = _world(["body.lens_k1=-0.2", "world.rotation=20.0"], texture)
    world.eye[:] = [10.0, -5.0]
    view = world.view()
    # the same per-pixel arithmetic in another order (fastmath, float64), rounded to float32
    np.testing.assert_allclose(render(texture, view, 0, 0, 240, 320),
                               render_reference(texture, view, 0, 0, 240, 320), atol=1e-5)


def test_the_ideal_body_is_the_world_without_a_body(texture):
    """Every default of [body] leaves the world as it was: the same frames and velocities, bit for bit."""
    a = _world([], texture, World)
    b = _world(["body.change_at=2"], texture, World)      # the ideal body changed into itself
    for command in ([5.0, -3.0], [40.0, 0.0], [-12.0, 25.0]) * 3:
        np.testing.assert_array_equal(a.frame(), b.frame())
        a.advance(command)
        b.advance(command)
        np.testing.assert_array_equal(a.eye_velocity, b.eye_velocity)


def test_body_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="body.focal_scale"):
        Config().override(["body.focal_scale=0"])
    with pytest.raises(ConfigError, match="body.lens_k1"):
        Config().override(["body.lens_k1=-0.5"])
    with pytest.raises(ConfigError, match="body.swap_axes"):
        Config().override(["body.swap_axes=1"])
    with pytest.raises(ConfigError, match="gain 0"):
        VisualServo(Config(), BodyConfig(pan_gain=0.0))
    assert BodyConfig(pan_gain=2.0).changed and not BodyConfig(change_at=5).changed


def test_a_model_is_tested_in_the_body_of_its_checkpoint():
    class Stub:
        def __init__(self, sets, iteration):
            self.config, self.iteration = Config().override(sets), iteration

    changed = ["body.pan_gain=2.0", "body.change_at=100"]
    assert body_of(Stub(changed, 150)).pan_gain == 2.0
    assert body_of(Stub(changed, 50)) == BodyConfig()          # a snapshot from before the change
    assert body_of(Stub(changed, None)).pan_gain == 2.0


def test_the_servo_measures_the_slip_in_its_calibration(texture):
    """A pure image shift of n px is n / (px_per_deg dt) deg/s, signed as the object moves."""
    servo = VisualServo()
    img = texture[:96, :96].astype(np.float64)
    moved = np.roll(img, (-2, 3), axis=(0, 1))             # 3 px right, 2 px up
    slip, response = servo.slip(img, moved)
    np.testing.assert_allclose(slip, np.array([3.0, 2.0]) / (servo.px_per_deg * 0.1), rtol=0.02)
    assert response > 0.5
    assert VisualServo(calibration=BodyConfig(focal_scale=2.0)).px_per_deg == pytest.approx(2 * servo.px_per_deg)


def test_the_calibrated_servo_pursues_and_loses_its_calibration(texture):
    """Through the test protocol: in the body it was calibrated for, it tracks; with the pan
    motor inverted it cannot; recalibrated, it tracks again."""
    kw = {"sequences": 12, "textures": [texture]}
    inverted = BodyConfig(pan_gain=-1.0)
    calibrated = evaluate(VisualServo(), **kw).mae
    broken = evaluate(VisualServo(), body=inverted, **kw).mae
    recalibrated = evaluate(VisualServo(calibration=inverted), body=inverted, **kw).mae
    assert calibrated[0] < 2.0 and calibrated[1] < 2.0
    assert broken[0] > 10.0 and broken[1] < 2.0
    assert recalibrated[0] < 2.0


def _curve(levels, preset):
    """A training curve every 1000 iterations: ``levels`` = (before, peak, end) with the peak
    right after the change and a linear return."""
    before, peak, end = levels
    k = np.arange(1000, preset.perturbed_iterations + 1, 1000)
    span = preset.perturbed_iterations - preset.iterations
    t = np.clip((k - preset.iterations) / (0.5 * span), 0, 1)
    e = np.where(k <= preset.iterations, before, peak + (end - peak) * t)
    return k, e


def test_recovery_follows_its_rule():
    from pursuit.experiments.reproduce.body import recovery
    from pursuit.experiments.reproduce.plan import PRESETS

    p = PRESETS["body"]
    full = recovery(*_curve((2.0, 10.0, 2.5), p), p)
    assert full["recovered"] and full["undone"] == pytest.approx(0.9375, abs=0.01)
    assert p.iterations < full["recovered_at"] <= p.iterations + (p.perturbed_iterations - p.iterations) // 2
    half = recovery(*_curve((2.0, 10.0, 6.0), p), p)
    assert not half["recovered"] and half["recovered_at"] is None and half["undone"] == pytest.approx(0.5, abs=0.01)
    flat = recovery(*_curve((2.0, 1.5, 1.5), p), p)          # no rise: nothing to recover from
    assert flat["recovered"] and flat["undone"] is None and not flat["disturbed"]
    swing = recovery(*_curve((2.0, 2.4, 2.4), p), p)         # within the windows' swing: not a rise either
    assert swing["recovered"] and not swing["disturbed"]


def test_body_claims_follow_their_rules():
    from pursuit.experiments.reproduce.body import body_claims
    from pursuit.experiments.reproduce.plan import PRESETS

    t = {"mae_pan": 3.0, "mae_tilt": 2.0}
    change = {"label": "pan motor gain x2", "recovery": {"before": 2.0, "peak": 9.0, "end": 2.2, "undone": 0.97,
                                                         "disturbed": True, "recovered": True,
                                                         "recovered_at": 1_100_000},
              "trials": [{"undone": 0.97}], "recovered": [t], "servo_old": {"mae_pan": 20.0, "mae_tilt": 1.0}}
    worse = dict(change, recovery=dict(change["recovery"], recovered=False, undone=0.4, recovered_at=None),
                 servo_old={"mae_pan": 1.0, "mae_tilt": 1.0})
    calm = dict(change, recovery={"before": 2.0, "peak": 2.3, "end": 2.1, "undone": None, "disturbed": False,
                                  "recovered": True, "recovered_at": None}, trials=[{"undone": None}])
    c = body_claims({"changes": {"a": change, "b": worse, "c": calm}}, PRESETS["body"])
    assert [x.reproduced for x in c] == [True, True, False, False, True, True]
    assert "1,100,000" in c[0].found and "never back" in c[2].found and "nothing to recover from" in c[4].found


def test_the_default_trained_on_adapting_is_back_by_its_rule():
    """Back: its test within 1.25x the default's level before the change, or within 0.3 deg/s of it."""
    from pursuit.experiments.reproduce.body import trained_adapting_claims
    from pursuit.experiments.reproduce.plan import PRESETS

    def change(pan, tilt):
        return {"label": "x", "trained_adapting": {"tests": [{"mae_pan": pan, "mae_tilt": tilt}] * 2}}

    r = {"adapt": {"default": {"unchanged": {"frozen": {"mae_pan": 0.8, "mae_tilt": 0.4}, "sequences": 10}}},
         "trained_unchanged": change(1.4, 0.6)["trained_adapting"],
         "changes": {"near": change(1.0, 0.6), "far": change(1.3, 0.7), "better": change(0.5, 0.3)}}
    c = trained_adapting_claims(r, PRESETS["body"])              # level 0.6: back within 0.9 deg/s
    assert [x.reproduced for x in c] == [False, True, False, True] and "1,020,000" in c[1].text
    assert "body unchanged" in c[0].text


def test_recovery_reads_a_shorter_continuation():
    from pursuit.experiments.reproduce.body import recovery
    from pursuit.experiments.reproduce.plan import PRESETS

    p = PRESETS["body"]
    end = p.iterations + p.adapt_training
    k = np.arange(p.iterations - 100_000, end + 1, 1000)
    e = np.where(k <= p.iterations, 1.0, np.where(k <= p.iterations + 2000, 5.0, 1.05))
    r = recovery(k, e, p, end)
    assert r["peak"] == 5.0 and r["end"] == pytest.approx(1.05) and r["recovered_at"] == p.iterations + 3000


@pytest.mark.slow
def test_body_smoke_preset_end_to_end(tmp_path):
    from pursuit.experiments.reproduce import reproduce

    report = reproduce("body-smoke", tmp_path / "body", workers=2, log=lambda *a: None)
    md = report.read_text()
    # per change: recovery and the servo, the default trained on adapting back by the end, adapting at test
    # back in time and the servos; the unchanged body
    assert "preset 'body-smoke'" in md and md.count("| yes |") + md.count("| **no** |") == 5 * len(BODY_CHANGES) + 2
    assert "trained on adapting" in md
    for change in BODY_CHANGES.values():
        assert f"| {change[0]} |" in md
    assert "Adapting while it works" in md
    for fig in ("body_recovery", "body_recovery_adapting", "body_tests", "body_adaptation_default",
                "body_adaptation_paper"):
        assert (tmp_path / "body" / "figures" / f"{fig}.png").stat().st_size > 1000


def test_a_runs_plot_marks_the_change_of_its_body(tmp_path):
    from pursuit.figures import _body_change

    (tmp_path / "config.toml").write_text(Config().override(["body.pan_gain=-1.0", "body.change_at=500"]).to_toml())
    assert _body_change(tmp_path) == 500
    (tmp_path / "config.toml").write_text(Config().override(["body.change_at=500"]).to_toml())
    assert _body_change(tmp_path) == 0                     # the ideal body "changed" into itself


def _windows(levels, before=2000, window=500):
    """Windows of frames at the given mean levels, the first ``before // window`` before the change."""
    return [{"from": i * window, "to": (i + 1) * window, "mae_pan": x, "mae_tilt": x, "measurements": 50}
            for i, x in enumerate(levels)]


def test_adaptation_time_follows_its_rule():
    from pursuit.experiments.adaptation import summarise

    # before 1.0: back at 1.25 (0.3 would allow 1.3: the larger bound counts)
    s = summarise([_windows([1.0] * 4 + [9.0, 3.0, 1.29, 1.0] + [1.1] * 8)], 2000, 500)
    assert s["before"] == [1.0, 1.0] and s["just_after"] == [9.0, 9.0] and s["bound"] == pytest.approx(1.3)
    assert s["back_at"] == 1500 and s["after_3000"] == [pytest.approx(1.1), pytest.approx(1.1)]
    never = summarise([_windows([1.0] * 4 + [9.0] * 12)], 2000, 500)
    assert never["back_at"] is None
    # one window under the bound while the error has not come back for good does not count
    dip = summarise([_windows([1.0] * 4 + [9.0, 1.0, 3.0, 3.0, 1.2, 1.1] + [1.2] * 6)], 2000, 500)
    assert dip["back_at"] == 2500
    # two models: their mean curve decides
    two = summarise([_windows([1.0] * 4 + [9.0, 1.0] + [1.0] * 10), _windows([1.0] * 4 + [9.0, 3.0] + [1.0] * 10)],
                    2000, 500)
    assert two["back_at"] == 1500 and len(two["per_model"]) == 2


def test_adaptation_claims_follow_their_rules():
    from pursuit.experiments.reproduce.body import adaptation_claims

    def change(label, back, late, old, new):
        return {"label": label, "adapting": {"before": [1.0, 0.5], "just_after": [9.0, 2.0], "back_at": back,
                                             "after_3000": [late, late]},
                "servo_old": {"mae_pan": old, "mae_tilt": old}, "servo_new": {"mae_pan": new, "mae_tilt": new}}

    r = {"default": {"changes": {"changes": {
        "inverted_pan": change("pan motor wired backwards (gain -1)", 1000, 0.8, 20.0, 0.7),
        "zoom_in": change("focal length x2", None, 3.0, 2.0, 0.8),
        "barrel": change("barrel lens, k1 = -0.2", 500, 0.8, 0.5, 0.6)}},
        "unchanged": {"sequences": 1000, "frozen": {"mae_pan": 0.8, "mae_tilt": 0.5},
                      "adapting": {"mae_pan": 0.85, "mae_tilt": 0.5}}}}
    c = adaptation_claims(r)
    # the barrel lens leaves the servo's calibration alone: only the recalibrated servo counts there
    assert [x.reproduced for x in c] == [True, True, False, False, True, True, True]
    assert "beats the servo" not in c[5].text and "not back" in c[2].found
    r["default"]["unchanged"]["adapting"]["mae_pan"] = 1.0
    assert not adaptation_claims(r)[-1].reproduced
