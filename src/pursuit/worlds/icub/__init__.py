"""The iCub's right eye in MuJoCo: the paper's second world (``world.simulator = "icub"``).

The paper trained in the iCub simulator and ran on the iCub. This world keeps
the schedule, the body and the bookkeeping of :class:`pursuit.model.world.World`
(the object's velocities and textures, the resets, the motors) and replaces its
renderer by MuJoCo's: the iCub's head (its URDF and meshes from pyCub, CC BY
4.0, see ``head/ATTRIBUTION.md``), the right eye's camera at its pupil, 3 cm in
front of the eye's centre of rotation as on the robot (a turn of the eye also
moves the camera: an offset the model must cope with), the paper's intrinsics
(320x240, f = 257 px: a vertical field of view of 50.1 deg), and a textured plane
at 1 m from the eye, moved by setting its pose in the simulator (a mocap body).
The pan joint is ``r_eye_pan_joint``, the tilt joint ``eyes_tilt`` (the outer
gimbal, as in the project's own world); the joints follow the velocity commands
exactly (no motor dynamics; gravity does not reach them). MuJoCo's lighting (one
directional light from behind the head, no headlight) and texture filtering
(8-bit textures, mipmapped), not ours, make the image; a ray that misses the
plane sees MuJoCo's black background.

Rendering without a display uses OSMesa (``MUJOCO_GL=osmesa``, the default set
here; ``libosmesa6`` on Debian); with a GPU, ``MUJOCO_GL=egl``.
"""

from __future__ import annotations

import atexit
import math
import os
import weakref
from pathlib import Path

import numpy as np

from ...config import ConfigError
from ...model.retina import central
from ...model.world import World

HEAD = Path(__file__).parent / "head" / "icub_head.urdf"
EYE = "r_eye"
PAN_JOINT, TILT_JOINT = "r_eye_pan_joint", "eyes_tilt"
PUPIL = 0.03         # m, the camera in front of the eye's centre of rotation (pyCub's pupil)
_SCENES = weakref.WeakSet()      # closed at exit, while the GL bindings still exist


@atexit.register
def _close_all() -> None:
    for scene in list(_SCENES):
        scene.close()


def _mujoco():
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    try:
        import mujoco
    except ImportError:
        raise ConfigError("world.simulator = 'icub' needs MuJoCo: pip install 'pursuit[icub]' "
                          "(and, without a display, OSMesa: apt install libosmesa6)") from None
    return mujoco


class ICubScene:
    """The MuJoCo model of the head, the eye camera and the plane, and its renderer."""

    def __init__(self, cfg, textures: list[np.ndarray]):
        mujoco = self.mujoco = _mujoco()
        cam = cfg.camera
        spec = mujoco.MjSpec.from_file(str(HEAD))
        spec.compiler.discardvisual = False          # keep what is added below (URDF's default drops it)
        for g in spec.geoms:
            g.group = 3                              # the head's own meshes: not in the eye's view
        fovy = math.degrees(2 * math.atan(cam.height / 2 / cam.focal_px))
        # MuJoCo's camera looks along its -z with y up; the eye link looks along +z with y down
        spec.body(EYE).add_camera(name="eye", pos=[0, 0, PUPIL], quat=[0, 1, 0, 0], fovy=fovy)
        for i, tex in enumerate(textures):
            rgb = np.repeat((np.clip(tex, 0, 1) * 255 + 0.5).astype(np.uint8)[..., None], 3, axis=2)
            t = spec.add_texture(name=f"photo{i}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                                 width=rgb.shape[1], height=rgb.shape[0], nchannel=3)
            t.data = rgb.tobytes()
            spec.add_material(name=f"photo{i}").textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"photo{i}"
        # the plane's front face towards the head, its texture upright (a half turn about y)
        plane = spec.worldbody.add_body(name="plane", mocap=True, quat=[0, 0, 1, 0])
        plane.add_geom(name="photo", type=mujoco.mjtGeom.mjGEOM_BOX, size=[1, 1, 0.001], material="photo0")
        spec.worldbody.add_light(pos=[0, 0.5, -1], dir=[0, 0, 1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                                 diffuse=[0.7, 0.7, 0.7], ambient=[0.3, 0.3, 0.3], castshadow=False)
        spec.visual.headlight.active = 0
        self.model = m = spec.compile()
        self.data = mujoco.MjData(m)
        self.pan = m.joint(PAN_JOINT).qposadr[0]
        self.tilt = m.joint(TILT_JOINT).qposadr[0]
        self.geom = m.geom("photo").id
        self.materials = [m.material(f"photo{i}").id for i in range(len(textures))]
        self.aspect = [t.shape[0] / t.shape[1] for t in textures]
        mujoco.mj_forward(m, self.data)
        self.centre = self.data.xpos[m.body(EYE).id].copy()      # the eye's centre of rotation at rest
        self.size = (cam.height, cam.width)
        self.renderer = None
        self.option = mujoco.MjvOption()
        self.option.geomgroup[3] = 0
        _SCENES.add(self)

    def render(self, pan_deg: float, tilt_deg: float, obj_deg, texture: int, plane_width: float,
               distance: float) -> np.ndarray:
        """The eye camera's ``(height, width)`` grey image, float32 in [0, 1]."""
        mujoco, m, d = self.mujoco, self.model, self.data
        if self.renderer is None:
            try:
                self.renderer = mujoco.Renderer(m, *self.size)
            except Exception as exc:         # no OpenGL context: OSMesa missing, or MUJOCO_GL set too late
                raise ConfigError(f"MuJoCo cannot render here ({str(exc).splitlines()[0]}): without a display "
                                  f"install OSMesa (apt install libosmesa6) and set MUJOCO_GL=osmesa before "
                                  f"mujoco is first imported") from None
        d.qpos[self.pan] = math.radians(pan_deg)
        d.qpos[self.tilt] = math.radians(tilt_deg)
        # the head's frame: x left, y up, z forward; the object at angular position obj from the eye
        th, tv = (math.tan(math.radians(a)) for a in obj_deg)
        d.mocap_pos[0] = self.centre + distance * np.array([-th, tv, 1.0])
        half_w = plane_width / 2
        m.geom_size[self.geom] = [half_w, half_w * self.aspect[texture], 0.001]
        m.geom_rbound[self.geom] = half_w * math.hypot(1.0, self.aspect[texture])
        m.geom_matid[self.geom] = self.materials[texture]
        mujoco.mj_forward(m, d)
        self.renderer.update_scene(d, camera="eye", scene_option=self.option)
        rgb = self.renderer.render()
        return (rgb.mean(axis=2) / 255.0).astype(np.float32)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


class ICubWorld(World):
    """:class:`World` (schedule, body, resets) seen through the iCub's eye in MuJoCo."""

    def __init__(self, cfg, textures: list[np.ndarray], rng: np.random.Generator):
        if cfg.world.rotation or cfg.body.lens_k1 or cfg.body.focal_scale != 1.0:
            raise ConfigError("world.simulator = 'icub' renders none of world.rotation, body.lens_k1, "
                              "body.focal_scale (the iCub's own optics)")
        super().__init__(cfg, textures, rng)
        self.scene = ICubScene(cfg, textures)

    def frame(self) -> np.ndarray:
        w = self.cfg.world
        return self.scene.render(self.eye[0], self.eye[1], self.obj, self.texture_index, w.plane_width,
                                 w.plane_distance)

    def window(self, side: int) -> np.ndarray:
        return np.ascontiguousarray(central(self.frame(), side))
