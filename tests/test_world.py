import math

import numpy as np
import pytest

from pursuit.config import Config
from pursuit.engine.world import CompiledWorld as World
from pursuit.engine.world import render
from pursuit.model.world import gaze_angles
from pursuit.model.world import render as render_reference
from pursuit.model.world import rotation


def _world(cfg, texture, seed=0):
    return World(cfg, [texture], np.random.default_rng(seed))


def test_rotation_conventions():
    # positive pan turns the gaze right, positive tilt turns it up
    np.testing.assert_allclose(rotation(90, 0) @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rotation(0, 90) @ [0, 0, 1], [0, 1, 0], atol=1e-12)
    R = rotation(12.0, -7.0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert gaze_angles(0.0, 10.0) == (0.0, 10.0)


def _blob_texture(side=512, sigma=4.0):
    y, x = np.mgrid[0:side, 0:side] - (side - 1) / 2
    return np.exp(-(x ** 2 + y ** 2) / (2 * sigma ** 2)).astype(np.float32)


def _centroid(img):
    """Centroid (x, y) in continuous pixel coordinates (pixel centres at c + 0.5)."""
    rows, cols = np.mgrid[0:img.shape[0], 0:img.shape[1]] + 0.5
    w = img / img.sum()
    return float((w * cols).sum()), float((w * rows).sum())


@pytest.mark.parametrize("axis, expected", [(0, (-1, 0)), (1, (0, 1))])
def test_one_degree_of_pan_or_tilt_shifts_the_centre_by_4_49_px(axis, expected):
    """A static point at the centre moves left under positive pan and down under positive tilt."""
    cfg = Config().override(["world.background=0.0"])
    world = _world(cfg, _blob_texture())
    x0, y0 = _centroid(world.frame())
    assert (x0, y0) == (pytest.approx(160.0, abs=0.02), pytest.approx(120.0, abs=0.02))
    world.eye[axis] = 1.0
    x1, y1 = _centroid(world.frame())
    px = cfg.camera.focal_px * math.tan(math.radians(1.0))
    assert px == pytest.approx(4.486, abs=1e-3)
    assert x1 - x0 == pytest.approx(expected[0] * px, abs=0.02)
    assert y1 - y0 == pytest.approx(expected[1] * px, abs=0.02)


def test_object_motion_moves_the_image_with_it():
    """Positive v_H moves the object right in the image, positive v_V up."""
    cfg = Config().override(["world.background=0.0"])
    world = _world(cfg, _blob_texture())
    x0, y0 = _centroid(world.frame())
    world.obj[:] += [1.0, 1.0]
    x1, y1 = _centroid(world.frame())
    assert x1 - x0 == pytest.approx(4.486, abs=0.02)
    assert y1 - y0 == pytest.approx(-4.486, abs=0.05)


@pytest.mark.rounding
def test_fast_renderer_equals_reference(texture):
    world = _world(Config().override(["world.rotation=30.0"]), texture)
    world.eye[:] = [10.0, -5.0]
    world.obj[:] = [3.0, 2.0]
    view = world.view()
    fast = render(texture, view, 0, 0, 240, 320)
    ref = render_reference(texture, view, 0, 0, 240, 320)
    np.testing.assert_allclose(fast, ref, atol=1e-5)
    # the window starts its rows' rays at its own first column (d0 + j dd from there), the
    # frame at column 0: the same pixel by another sum, equal to ~1e-13 in float64, so to
    # one float32 ulp of 1.0 once rounded
    np.testing.assert_allclose(world.window(96), fast[72:168, 112:208], rtol=0, atol=np.finfo(np.float32).eps)


@pytest.mark.rounding
def test_move_then_steer_is_advance_and_the_window_job_renders_the_window(texture):
    from pursuit.engine.world import render_kernel

    a, b = _world(Config(), texture), _world(Config(), texture)
    for command in ([5.0, -3.0], [40.0, 0.0], [-12.0, 25.0]) * 20:
        a.advance(command)
        b.move()
        out = np.full((96, 96), np.nan, np.float32)
        render_kernel(*b.window_job(96, out))
        b.steer(command)
        assert a.state_dict()["k"] == b.k and a.jumped == b.jumped
        np.testing.assert_array_equal(a.eye, b.eye)
        np.testing.assert_array_equal(a.eye_velocity, b.eye_velocity)
        np.testing.assert_array_equal(a.obj_velocity, b.obj_velocity)
        np.testing.assert_array_equal(out, a.window(96))


def test_background_where_rays_miss(texture):
    cfg = Config().override(["world.background=0.25"])
    world = _world(cfg, texture)
    world.obj[:] = [80.0, 0.0]  # the plane far to the right
    np.testing.assert_array_equal(world.window(96), 0.25)


def test_image_rotation_perturbation(texture):
    """world.rotation rotates the image about its centre (paper §3.2.3)."""
    plain = _world(Config(), texture).frame()
    rotated = _world(Config().override(["world.rotation=90.0"]), texture).frame()
    # a 90 degree rotation maps the central 96x96 square onto itself
    c0 = plain[72:168, 112:208]
    c1 = rotated[72:168, 112:208]
    assert np.abs(np.rot90(c0, 1) - c1).mean() < 0.01 or np.abs(np.rot90(c0, -1) - c1).mean() < 0.01


def test_velocity_limits_and_position_resets(texture):
    cfg = Config()
    world = _world(cfg, texture)
    world.advance([100.0, -100.0])
    np.testing.assert_array_equal(world.eye_velocity, [30.0, -20.0])
    world.eye[:] = [24.0, -14.0]
    world.advance([0.0, 0.0])        # 24 + 30 * 0.1 = 27 >= 25: back to 0; -14 - 2 = -16: back to 0
    np.testing.assert_array_equal(world.eye, [0.0, 0.0])
    world.eye[:] = [1.0, 1.0]
    world.eye_velocity[:] = [10.0, 10.0]
    world.advance([0.0, 0.0])
    np.testing.assert_allclose(world.eye, [2.0, 2.0])


def test_schedule(texture):
    """Velocity every 20 iterations, reversed every 10, texture every 200 placed at the gaze."""
    cfg = Config()
    textures = [texture, texture[::-1].copy(), texture[:, ::-1].copy()]
    world = World(cfg, textures, np.random.default_rng(3))
    velocities, textures_seen, measured = [], [], []
    for k in range(400):
        velocities.append(world.obj_velocity.copy())
        textures_seen.append(world.texture_index)
        measured.append(world.measuring)
        if k == 250:
            world.eye[:] = [5.0, 3.0]
        world.advance(np.zeros(2))
    v = np.array(velocities)
    assert np.all(np.abs(v[:, 0]) <= 25) and np.all(np.abs(v[:, 1]) <= 15)
    for k in range(400):
        if k % 20 == 0:
            continue
        if k % 10 == 0:
            np.testing.assert_array_equal(v[k], -v[k - 1])
        else:
            np.testing.assert_array_equal(v[k], v[k - 1])
    assert not np.allclose(v[20], v[0])
    assert all(textures_seen[k] == textures_seen[k - 1] for k in range(1, 400) if k % 200)
    assert [k for k in range(400) if measured[k]] == list(range(9, 400, 10))
    # at k = 400 a new texture is drawn and placed where the eye looks
    np.testing.assert_allclose(world.obj, gaze_angles(*world.eye))


def test_same_seed_same_schedule(texture):
    a, b = _world(Config(), texture, 5), _world(Config(), texture, 5)
    for _ in range(100):
        a.advance([1.0, 1.0]), b.advance([1.0, 1.0])
    np.testing.assert_array_equal(a.obj, b.obj)
    np.testing.assert_array_equal(a.window(72), b.window(72))


def test_object_placed_at_the_gaze_is_seen_at_the_image_centre():
    cfg = Config().override(["world.background=0.0"])
    world = _world(cfg, _blob_texture())
    world.eye[:] = [12.0, -7.0]
    world.obj[:] = gaze_angles(*world.eye)
    x, y = _centroid(world.frame())
    assert (x, y) == (pytest.approx(160.0, abs=0.05), pytest.approx(120.0, abs=0.05))


def test_test_photographs_are_textured_and_the_probe_is_not():
    """The stated criterion of the split (textures.py): test photographs are textured at the
    fovea's scale; the low-texture probe is not; the sets are disjoint."""
    from pursuit.textures import LOW_TEXTURE, MIN_TEST_CONTRAST, TEST, TRAIN, bundled, median_patch_contrast

    assert not set(TEST) & set(TRAIN) and not set(LOW_TEXTURE) & (set(TEST) | set(TRAIN))
    for name in TEST:
        assert median_patch_contrast(bundled(name)) >= MIN_TEST_CONTRAST, name
    for name in LOW_TEXTURE:
        assert median_patch_contrast(bundled(name)) < MIN_TEST_CONTRAST / 2, name


def test_jumped_flags_resets_and_new_objects(texture):
    cfg = Config().override(["world.texture_interval=5"])
    world = _world(cfg, texture)
    flags = []
    for k in range(12):
        if k == 7:
            world.eye[:] = [24.9, 0.0]
            world.eye_velocity[:] = [10.0, 0.0]
        world.advance(np.zeros(2))
        flags.append(world.jumped)
    # after the advance to frame k + 1: new objects at frames 5 and 10, the pan reset at frame 8
    assert [k + 1 for k, f in enumerate(flags) if f] == [5, 8, 10]


@pytest.mark.parametrize("obj, offset, velocity", [((30.0, 0.0), -0.5, (15.0, 0.0)),
                                                   ((-30.0, 10.0), 0.5, (-12.0, 8.0))])
def test_the_stabilising_velocity_holds_the_seen_point_at_the_centre(obj, offset, velocity):
    """An eye turning at World.stabilising_velocity keeps the point it looks at on the line of
    sight; turning at v_obj it does not, when that point is away from the plane's centre (as
    after an eye reset): the image motion at the fovea is not the object's angular velocity."""
    cfg = Config().override(["world.background=0.0"])
    texture = np.roll(_blob_texture(), int(256 * offset), axis=1)   # the blob `offset` m right of the plane's centre
    shifts = {}
    for how in ("stabilising", "object"):
        world = _world(cfg, texture)
        world.obj[:] = obj
        x, y = np.tan(np.radians(obj)) + [offset, 0.0]         # the blob on the plane (2 m wide, 1 m away)
        tilt = math.atan(y)
        world.eye[:] = np.degrees([math.atan(x * math.cos(tilt)), tilt])
        world.obj_velocity = np.array(velocity)
        c0 = np.array(_centroid(world.frame()))
        assert c0 == pytest.approx([160.0, 120.0], abs=0.1)    # (an oblique view skews the blob)
        world.eye_velocity = world.stabilising_velocity() if how == "stabilising" else world.obj_velocity.copy()
        world.move()
        shifts[how] = np.hypot(*(np.array(_centroid(world.frame())) - c0))
    assert shifts["stabilising"] < 0.05
    assert shifts["object"] > 1.0
    assert np.abs(world.slip).max() > 2.0                    # (the slip of the v_obj eye, now)


def test_the_stabilising_velocity_at_the_centre_is_the_objects_and_nan_off_the_plane(texture):
    world = _world(Config(), texture)
    world.eye[:] = world.obj[:] = (20.0, 0.0)
    world.obj_velocity = np.array([-18.0, 0.0])
    np.testing.assert_allclose(world.stabilising_velocity(), [-18.0, 0.0], atol=1e-9)
    world.eye_velocity = np.array([-18.0, 0.0])
    np.testing.assert_allclose(world.slip, 0.0, atol=1e-9)
    world.obj[:] = (-60.0, 0.0)                              # the plane far to the left of the gaze
    assert np.isnan(world.stabilising_velocity()).all()
