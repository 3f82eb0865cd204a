"""What Fig. 7's sequences started clear of the eye's resets still meet: the resets, and the lead.

Fig. 7 started clear (``evaluate(..., constant=True, speed=s, clear_of_resets=True)``)
turns the eye against the motion as far as a sequence will carry it past the centre, at
most 0.96 of the 25 deg reset angle: a perfect pursuit ends 1.5 deg short of the reset at
25 deg/s. An eye that runs ahead of the object gets there. For each speed, the same
sequences as Fig. 7's (test seed 0, the same start), with the model's own pursuit:
the share of sequences in which the eye was reset (``TestResult.resets``), the MAE (pan)
of the sequences with and without one, and the mean error along the motion
(``TestResult.lead``, positive: the eye leads)::

    python examples/fig7_resets.py runs/cont/sg_s0 --speeds 15 20 25 --sequences 100
"""

import argparse

import numpy as np

from pursuit import Controller
from pursuit.protocol.evaluation import evaluate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--speeds", type=float, nargs="+", default=[15.0, 20.0, 25.0])
    ap.add_argument("--sequences", type=int, default=100)
    args = ap.parse_args()
    ctrl = Controller.load(args.run)
    for speed in args.speeds:
        r = evaluate(ctrl, args.sequences, 0, constant=True, speed=speed, clear_of_resets=True)
        err, along, reset = r.errors[:, 0], r.errors[:, 0] * np.sign(r.velocities[:, 0]), r.resets

        def mae(m):
            return f"{np.abs(err[m]).mean():.2f}" if m.any() else "-"

        print(f"{speed:4.0f} deg/s: MAE {np.abs(err).mean():.2f}; eye reset in {r.reset_share:.0%} of the sequences "
              f"(MAE {mae(reset)}, without {mae(~reset)}); along the motion {r.lead[0]:+.2f} "
              f"(without a reset {along[~reset].mean() if (~reset).any() else float('nan'):+.2f})",
              flush=True)


if __name__ == "__main__":
    main()
