"""How much of the slip a model's features hold, beside how much its pursuit uses.

For each run: a ridge read-out of the slip from the model's pooled features
(:func:`pursuit.diagnostics.slip.fit_readout`), fitted on frame pairs of the *training* photographs
with imposed slips of -RANGE..RANGE deg/s as labels (the model never has them), scored on
pairs of the held-out photographs; then the test protocol (held-out, test seed 0) of the
model as it is and of the model with the read-out in place of its small velocity changes
(:class:`pursuit.diagnostics.slip.ReadoutPursuit`): MAE, SD and median per axis. A read-out far more
precise than the policy says the gap is in what the policy learned, not in what the coders
see::

    python examples/slip_readout.py runs/cont/sg_s0 --draws 150 --sequences 300 --json runs/readout.json
"""

import argparse
import json

import numpy as np

from pursuit import Controller
from pursuit.protocol.evaluation import evaluate
from pursuit.diagnostics.slip import ReadoutPursuit, fit_readout, slip_features
from pursuit.textures import load_set


def _row(r) -> dict:
    a = np.abs(r.errors)
    return {"mae": r.mae.tolist(), "sd": r.sd.tolist(), "median": np.median(a, 0).tolist()}


def _say(name: str, row: dict) -> str:
    return name + ": " + ", ".join(f"{k} {row[k][0]:.2f} / {row[k][1]:.2f}" for k in ("mae", "sd", "median"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run directories or model files")
    ap.add_argument("--draws", type=int, default=150, help="scenes per set; each gives 2 x slips pairs (default 150)")
    ap.add_argument("--range", type=float, default=3.0, help="slips from -RANGE to RANGE deg/s (default 3)")
    ap.add_argument("--slips", type=int, default=13, help="slips on that range (default 13)")
    ap.add_argument("--ridge", type=float, default=1.0, help="the read-out's ridge penalty per pair (default 1)")
    ap.add_argument("--small", type=float, default=2.5,
                    help="the read-out replaces the policy's changes up to this size, deg/s (default 2.5)")
    ap.add_argument("--sequences", type=int, default=300, help="test sequences (default 300; 0: none)")
    ap.add_argument("--json", help="the numbers (JSON)")
    args = ap.parse_args()
    if args.range <= 0 or args.slips < 2:
        raise SystemExit(f"slip_readout: --range must be positive and --slips at least 2 (got {args.range}, {args.slips})")
    slips = np.linspace(-args.range, args.range, args.slips)
    rows = []
    for run in args.runs:
        ctrl = Controller.load(run)
        readout = fit_readout(*slip_features(ctrl, slips, args.draws, 1, load_set("train")), args.ridge)
        F, S = slip_features(ctrl, slips, args.draws, 0)             # the held-out photographs
        e = readout.errors(F, S)
        near = np.abs(S).max(1) <= 1.0
        row = {"run": run, "iteration": ctrl.iteration, "readout_mae": e.mean(0).tolist(),
               "readout_mae_within_1": e[near].mean(0).tolist()}
        print(f"{run}: the read-out errs {e.mean(0)[0]:.2f} / {e.mean(0)[1]:.2f} deg/s on held-out pairs "
              f"(|slip| <= 1: {e[near].mean(0)[0]:.2f} / {e[near].mean(0)[1]:.2f})", flush=True)
        if args.sequences:
            row["policy"] = _row(evaluate(ctrl, args.sequences, 0))
            row["readout"] = _row(evaluate(ReadoutPursuit(ctrl, readout, args.small), args.sequences, 0))
            print("  " + _say("the model", row["policy"]), flush=True)
            print("  " + _say(f"its changes up to {args.small:g} from the read-out", row["readout"]), flush=True)
        rows.append(row)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"slips": slips.tolist(), "draws": args.draws, "ridge": args.ridge, "small": args.small,
                       "sequences": args.sequences, "runs": rows}, f, indent=1)


if __name__ == "__main__":
    main()
