"""What Fig. 7's sequences started clear of the eye's resets still meet: the resets, and the lead.

Fig. 7 started clear (``evaluate(..., constant=True, speed=s, clear_of_resets=True)``)
turns the eye against the motion as far as a sequence will carry it past the centre, at
most 0.96 of the 25 deg reset angle: a perfect pursuit ends 1.5 deg short of the reset at
25 deg/s. An eye that runs ahead of the object gets there. For each speed, the same
sequences as Fig. 7's (test seed 0, the same start), with the model's own pursuit:
the share of sequences in which the eye was reset, the MAE (pan) of the sequences with
and without one, and the mean error along the motion (positive: the eye leads)::

    python examples/fig7_resets.py runs/cont/sg_s0 --speeds 15 20 25 --sequences 100
"""

import argparse

import numpy as np

from pursuit import Controller
from pursuit.evaluation import SEQUENCE, _begin, test_world
from pursuit.textures import load_set


def sequences(ctrl: Controller, speed: float, n: int, seed: int = 0):
    """Per sequence of Fig. 7 started clear: (pan error v_eye - v_obj at its end, the sign of the
    motion, whether the eye was reset during it)."""
    world = test_world(ctrl.config, load_set("test"), seed, constant=True)
    signs = np.random.default_rng([seed, 7])           # as evaluate's: the same sequences
    ctrl.reset()
    out, reset = [], False
    for i in range(n * SEQUENCE):
        if i % SEQUENCE == 0:
            _begin(world, speed, signs, True)
            reset = False
        else:
            reset = reset or world.recentred
        v = ctrl.step(world.frame(), eye_reset=world.recentred)
        if world.measuring:
            out.append((world.error[0], np.sign(world.obj_velocity[0]), reset))
        world.advance(v)
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--speeds", type=float, nargs="+", default=[15.0, 20.0, 25.0])
    ap.add_argument("--sequences", type=int, default=100)
    args = ap.parse_args()
    ctrl = Controller.load(args.run)
    for speed in args.speeds:
        r = sequences(ctrl, speed, args.sequences)
        err, sign, reset = r[:, 0], r[:, 1], r[:, 2].astype(bool)
        def mae(m):
            return f"{np.abs(err[m]).mean():.2f}" if m.any() else "-"

        print(f"{speed:4.0f} deg/s: MAE {np.abs(err).mean():.2f}; eye reset in {reset.mean():.0%} of the sequences "
              f"(MAE {mae(reset)}, without {mae(~reset)}); along the motion {np.mean(err * sign):+.2f} "
              f"(without a reset {np.mean((err * sign)[~reset]) if (~reset).any() else float('nan'):+.2f})",
              flush=True)


if __name__ == "__main__":
    main()
