"""The iCub's eye in MuJoCo (pursuit.worlds.icub): the same world, another renderer."""

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pursuit.config import Config, ConfigError  # noqa: E402
from pursuit.worlds.icub import HEAD, ICubWorld  # noqa: E402
from tests.test_world import _blob_texture, _centroid  # noqa: E402


@pytest.fixture(scope="module")
def blob_world():
    try:
        world = ICubWorld(Config().override(["world.simulator=icub"]), [_blob_texture(sigma=3.0)],
                          np.random.default_rng(0))
        world.frame()
    except Exception as exc:               # no OpenGL here (OSMesa missing): say so, do not pass
        pytest.skip(f"MuJoCo cannot render here: {exc}")
    return world


def test_the_head_ships_with_its_attribution():
    assert HEAD.is_file() and (HEAD.parent / "ATTRIBUTION.md").read_text().count("CC BY") + \
        (HEAD.parent / "ATTRIBUTION.md").read_text().count("Attribution 4.0") >= 1
    text = HEAD.read_text()
    for joint in ("eyes_tilt", "r_eye_pan_joint", "l_eye_pan_joint"):
        assert f'name="{joint}"' in text


def test_the_icub_eye_sees_the_plane_where_the_world_puts_it(blob_world):
    """The object straight ahead images at the centre; a degree of pan or tilt moves it by about
    4.49 px the other way (a little more: the camera sits 3 cm in front of the eye's centre of
    rotation, so the plane is 0.97 m from it, and it moves sideways as the eye turns)."""
    w = blob_world
    w.eye[:] = 0
    w.obj[:] = 0
    img = w.frame()
    assert img.shape == (240, 320) and img.dtype == np.float32 and 0 <= img.min() and img.max() <= 1
    x0, y0 = _centroid(img)
    assert (x0, y0) == (pytest.approx(160.0, abs=0.3), pytest.approx(120.0, abs=0.3))
    px = 257.0 * math.tan(math.radians(2.0))
    w.eye[:] = [2.0, 0.0]
    x1, y1 = _centroid(w.frame())
    assert x0 - x1 == pytest.approx(px, rel=0.08) and y1 == pytest.approx(y0, abs=0.3)
    w.eye[:] = [0.0, 2.0]
    x2, y2 = _centroid(w.frame())
    assert y2 - y0 == pytest.approx(px, rel=0.08) and x2 == pytest.approx(x0, abs=0.3)
    w.eye[:] = 0
    w.obj[:] = [2.0, 0.0]                  # the object moved right: the image too
    x3, _ = _centroid(w.frame())
    assert x3 - x0 == pytest.approx(px, rel=0.08)


def test_the_icub_world_keeps_the_schedule_of_the_world(blob_world):
    """Only the renderer differs: velocities, resets and textures follow the same draws."""
    from pursuit.model.world import World

    cfg = Config()
    a = World(cfg, [_blob_texture()], np.random.default_rng(4))
    b = ICubWorld(cfg.override(["world.simulator=icub"]), [_blob_texture()], np.random.default_rng(4))
    for command in ([5.0, -3.0], [40.0, 0.0], [-12.0, 25.0]) * 4:
        a.advance(command)
        b.advance(command)
        np.testing.assert_array_equal(a.obj_velocity, b.obj_velocity)
        np.testing.assert_array_equal(a.eye, b.eye)
    assert b.window(96).shape == (96, 96)


def test_what_the_icub_world_cannot_render_is_an_error():
    with pytest.raises(ConfigError, match="world.rotation"):
        ICubWorld(Config().override(["world.simulator=icub", "world.rotation=30"]), [_blob_texture()],
                  np.random.default_rng(0))


def test_pursuit_test_in_the_icub_world(blob_world, tmp_path, capsys):
    from pursuit.cli import main
    from tests.test_cli import SMALL

    out = tmp_path / "run"
    assert main(["train", "--iterations", "20", "--out", str(out), *SMALL]) == 0
    assert main(["test", str(out), "--sequences", "1", "--world", "icub", "--json"]) == 0
    res = __import__("json").loads(capsys.readouterr().out.splitlines()[-1])
    assert res["measurements"] == 2
