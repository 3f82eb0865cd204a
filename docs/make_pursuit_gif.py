"""Regenerate docs/data/pursuit.gif: a trained eye pursuing a held-out photograph.

    python docs/make_pursuit_gif.py RUN_DIR

Two sequences of the test protocol's kind (constant object velocity for 20
iterations, the eye starting at rest): at each iteration the anaglyph of the
coarse scale's window in frames k-1 (red) and k (cyan), grey where the two
agree, and the eye's and the object's velocity so far.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pursuit import Controller
from pursuit.protocol.evaluation import SEQUENCE, test_world
from pursuit.figures import anaglyph
from pursuit.model.retina import central
from pursuit.model.world import gaze_angles
from pursuit.textures import TEST, load_set

CASES = ((0, (15.0, 6.0), (-14.0, -5.0)), (1, (-20.0, -8.0), (18.0, 7.0)))   # texture, velocity, start gaze


def main(run: str, out: Path = Path(__file__).parent / "data" / "pursuit.gif") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    ctrl = Controller.load(run)
    side = ctrl.config.coding.coarse.window
    shots = []                                   # (anaglyph, eye velocities so far, object velocity, title)
    for tex, velocity, gaze in CASES:
        world = test_world(ctrl.config, [load_set("test")[tex]], 0, constant=True)
        world.eye[:] = gaze
        world.obj[:] = gaze_angles(*world.eye)
        world.obj_velocity = np.array(velocity)
        ctrl.reset()
        previous, eye = world.frame(), []
        for k in range(SEQUENCE):
            frame = world.frame()
            command = ctrl.step(frame)
            eye.append(world.eye_velocity.copy())
            shots.append((anaglyph(central(previous, side), central(frame, side)), np.array(eye), np.array(velocity),
                          f"{TEST[tex]}: iteration {k}"))
            previous = frame
            world.advance(command)

    fig, (left, right) = plt.subplots(1, 2, figsize=(7.2, 3.3), gridspec_kw={"width_ratios": [1, 1.4]})

    def draw(i):
        img, eye, obj, title = shots[i]
        left.clear()
        left.imshow(img, interpolation="nearest")
        left.set_title(title, fontsize=9)
        left.axis("off")
        right.clear()
        for axis, colour in ((0, "C0"), (1, "C1")):
            right.axhline(obj[axis], color=colour, ls="--", lw=1)
            right.plot(np.arange(len(eye)), eye[:, axis], "o-", color=colour, ms=3,
                       label=("pan" if axis == 0 else "tilt") + " (dashed: object)")
        right.set(xlim=(-0.5, SEQUENCE - 0.5), ylim=(-32, 32), xlabel="iteration", ylabel="eye velocity (deg/s)")
        right.legend(fontsize=7, loc="upper right")
        fig.tight_layout()

    FuncAnimation(fig, draw, frames=len(shots)).save(out, writer=PillowWriter(fps=4), dpi=72)
    plt.close(fig)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KB)")


if __name__ == "__main__":
    main(sys.argv[1])
