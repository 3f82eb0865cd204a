"""Where each model's reward peaks, beside the velocity offset its pursuit holds.

For each run, the reconstruction error ``e^C + e^F (+ e^coarser)`` (the reward of
eq. 5, negated) of frame pairs of the held-out photographs with an imposed slip on
one axis (:func:`pursuit.diagnostics.slip.reward_by_slip`), and, with ``--sequences``, the
test protocol's mean signed error ``v_eye - v_obj`` (the bias) on the same model.
Printed: the slip of the smallest error per axis and the bias; drawn: the mean
error against slip, relative to its value at zero slip, a panel per axis::

    python examples/reward_by_slip.py runs/cont/sg_s0 runs/cont/sg_s1 --draws 200 \\
        --sequences 1000 --out runs/reward-by-slip.png --json runs/reward-by-slip.json
"""

import argparse
import json

import numpy as np

from pursuit import Controller
from pursuit.protocol.evaluation import evaluate
from pursuit.diagnostics.slip import AXES, reward_by_slip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run directories or model files")
    ap.add_argument("--draws", type=int, default=100, help="frame pairs per slip (default 100)")
    ap.add_argument("--range", type=float, default=1.5, help="slips from -RANGE to RANGE deg/s (default 1.5)")
    ap.add_argument("--step", type=float, default=0.125, help="slip step, deg/s (default 0.125)")
    ap.add_argument("--blur", type=float, nargs="*", default=[1.0],
                    help="also the optimum under a Gaussian spread of these SDs, deg/s (default 1)")
    ap.add_argument("--sequences", type=int, default=0, help="test sequences for the bias (default 0: none)")
    ap.add_argument("--out", help="the figure (PNG)")
    ap.add_argument("--json", help="the numbers (JSON)")
    args = ap.parse_args()
    if args.step <= 0 or args.range < args.step:
        raise SystemExit(f"reward_by_slip: --step must be positive and at most --range (got {args.step}, {args.range})")
    k = int(np.floor(args.range / args.step + 1e-9))
    slips = np.round(args.step * np.arange(-k, k + 1), 6)           # zero on the grid: the curves' reference
    rows = []
    for run in args.runs:
        ctrl = Controller.load(run)
        tuning = reward_by_slip(ctrl, slips, args.draws)
        row = {"run": run, "iteration": ctrl.iteration,
               "optimum": [tuning.optimum(a) for a in range(2)],
               "curvature": [tuning.curvature(a) for a in range(2)],
               "blurred": {str(b): [tuning.optimum(a, b) for a in range(2)] for b in args.blur},
               "curve": [(tuning.mean(a) - tuning.mean(a)[k]).tolist() for a in range(2)]}   # slips[k] = 0
        if args.sequences:
            row["bias"] = np.mean(evaluate(ctrl, args.sequences, 0).errors, axis=0).tolist()
        rows.append(row)
        bias = "  bias " + " / ".join(f"{b:+.2f}" for b in row["bias"]) if "bias" in row else ""
        print(f"{run}: error smallest at slip " + " / ".join(f"{o:+.2f}" for o in row["optimum"])
              + " deg/s (pan / tilt), curvature " + " / ".join(f"{c:.4f}" for c in row["curvature"])
              + " per (deg/s)^2" + "".join(f"; spread {b}: " + " / ".join(f"{o:+.2f}" for o in row["blurred"][str(b)])
                                          for b in args.blur) + bias, flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"slips": slips.tolist(), "draws": args.draws, "sequences": args.sequences, "runs": rows},
                      f, indent=1)
    if args.out:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
        for a, ax in enumerate(axes):
            for row in rows:
                line, = ax.plot(slips, row["curve"][a], label=row["run"])
                ax.axvline(row["optimum"][a], color=line.get_color(), lw=0.8)
                if "bias" in row:
                    ax.plot(row["bias"][a], 0, "v", color=line.get_color(), ms=8)
            ax.axvline(0, color="k", lw=0.5, ls=":")
            ax.set(xlabel=f"imposed {AXES[a]} slip (deg/s)", title=f"{AXES[a]}: error's minimum (line)"
                   + (", test bias (triangle)" if args.sequences else ""))
        axes[0].set_ylabel("reconstruction error - its value at zero slip")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.out, dpi=110)
        print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
