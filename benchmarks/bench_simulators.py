"""Milliseconds per 320x240 eye frame: the project's renderer, MuJoCo (pursuit.worlds.icub) and PyBullet.

    pip install -e ".[icub]" pybullet      # PyBullet only for this comparison
    MUJOCO_GL=osmesa python benchmarks/bench_simulators.py [--frames 200]

Each renders the same scene in one run: a held-out photograph on a 2 m plane at
1 m, the eye turning a little every frame (so that nothing is cached). MuJoCo
through OSMesa (CPU), PyBullet through its TinyRenderer (CPU), both with the
iCub's head loaded (pursuit/worlds/icub/head) and the camera at the right eye's pupil;
the project's own renderer for reference (the compiled one, and the plain NumPy
model's). Prints the median and the 10 %-90 % range per frame.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from pursuit.config import Config
from pursuit.engine.world import CompiledWorld
from pursuit.model.world import World
from pursuit.textures import load_set


def _timed(render, frames: int) -> np.ndarray:
    render(0)                                            # warm up (compilation, context, upload)
    out = []
    for i in range(frames):
        t = time.perf_counter()
        render(i)
        out.append(time.perf_counter() - t)
    return np.array(out) * 1000


def _world(cls, cfg, tex):
    w = cls(cfg, [tex], np.random.default_rng(0))

    def render(i):
        w.eye[:] = [5 * math.sin(i / 10), 3 * math.cos(i / 10)]
        return w.frame()
    return render


def _pybullet(cfg, tex):
    import pybullet as pb

    from pursuit.worlds.icub import HEAD

    client = pb.connect(pb.DIRECT)
    pb.setAdditionalSearchPath(str(HEAD.parent), physicsClientId=client)
    # the head's own meshes out of the eye's view (MuJoCo's scene hides them by group), and its
    # link frame at the origin as in MuJoCo (PyBullet puts a base's inertial frame there)
    head = pb.loadURDF(str(HEAD), useFixedBase=True, flags=pb.URDF_IGNORE_VISUAL_SHAPES, physicsClientId=client)
    # the plane: a thin box 2 m wide at 1 m along the head's forward axis (z), the photograph on it
    half = [1.0, 1.0 * tex.shape[0] / tex.shape[1], 0.001]
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    plane = pb.createMultiBody(0, -1, vis, basePosition=[-0.034, 0.105, 1.046], physicsClientId=client)
    import tempfile

    import cv2

    png = tempfile.NamedTemporaryFile(suffix=".png", delete=False).name
    cv2.imwrite(png, cv2.cvtColor((tex * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))   # RGB: a grey PNG loads black
    pb.changeVisualShape(plane, -1, textureUniqueId=pb.loadTexture(png, physicsClientId=client),
                         physicsClientId=client)
    joints = {pb.getJointInfo(head, j, physicsClientId=client)[1].decode(): j
              for j in range(pb.getNumJoints(head, physicsClientId=client))}
    eye = joints["r_eye_pan_joint"]
    cam = cfg.camera
    fovy = math.degrees(2 * math.atan(cam.height / 2 / cam.focal_px))
    proj = pb.computeProjectionMatrixFOV(fovy, cam.width / cam.height, 0.01, 10.0)

    def render(i):
        pb.resetJointState(head, eye, math.radians(5 * math.sin(i / 10)), physicsClientId=client)
        pb.resetJointState(head, joints["eyes_tilt"], math.radians(3 * math.cos(i / 10)), physicsClientId=client)
        pos, orn = pb.getLinkState(head, eye, physicsClientId=client)[4:6]
        R = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        centre = np.array(pos) + 0.03 * R[:, 2]            # the pupil, 3 cm along the eye's axis
        view = pb.computeViewMatrix(centre, centre + R[:, 2], -R[:, 1])
        img = pb.getCameraImage(cam.width, cam.height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                physicsClientId=client)[2]
        return np.asarray(img, np.uint8).reshape(cam.height, cam.width, 4)[..., :3].mean(axis=2) / 255.0
    return render


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    cfg = Config()
    tex = load_set("test")[2]
    rows = [("pursuit, compiled", lambda: _world(CompiledWorld, cfg, tex)),
            ("pursuit, plain NumPy model", lambda: _world(World, cfg, tex)),
            # PyBullet before MuJoCo: once MuJoCo holds an OSMesa context, PyBullet's renderer hung here
            ("PyBullet (TinyRenderer), iCub head", lambda: _pybullet(cfg, tex)),
            ("MuJoCo (OSMesa), iCub head", lambda: _world(ICubWorld, cfg.override(["world.simulator=icub"]), tex))]
    from pursuit.worlds.icub import ICubWorld

    print(f"{'renderer':<38}{'median ms':>10}{'10%':>8}{'90%':>8}   per 320x240 frame, {args.frames} frames")
    for name, make in rows:
        try:
            render = make()
        except Exception as exc:       # noqa: BLE001 - a benchmark reports what it could not run
            print(f"{name:<38} not run ({str(exc).splitlines()[0]})")
            continue
        ms = _timed(render, args.frames)
        print(f"{name:<38}{np.median(ms):>10.2f}{np.quantile(ms, 0.1):>8.2f}{np.quantile(ms, 0.9):>8.2f}", flush=True)


if __name__ == "__main__":
    main()
