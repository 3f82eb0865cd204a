"""The slip sense a model calibrates from its own commands: how well it reads the slip, and what it buys.

For each run (a run directory or a model file): the model's slip sense, calibrated here as
``pursuit calibrate`` does (on the *training* photographs, the commands jittered by 2 deg/s)
unless the file holds one; its error on labelled slipping pairs of the *held-out*
photographs (gain, bias and MAE per axis: labels the sense never had); then the test
protocol (held-out photographs, test seed 0) of the model with its sense, without it, and
paper-strict (which leaves it out). The runs are measured in parallel, one process each::

    python examples/slip_sense.py runs/def/seed0 runs/def/seed1 --sequences 1000 --json runs/sense.json
"""

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pursuit import Controller
from pursuit.engine.timing import single_threaded_libraries
from pursuit.protocol.evaluation import evaluate
from pursuit.model.slip_sense import odd_features
from pursuit.training.calibration import calibrate
from pursuit.diagnostics.slip import slipping_pairs


def _row(ctrl, sequences: int) -> dict:
    t = time.perf_counter()
    r = evaluate(ctrl, sequences, 0)
    a = np.abs(r.errors)
    return {"mae": r.mae.tolist(), "sd": r.sd.tolist(), "median": np.median(a, 0).tolist(),
            "tail_8": (a > 8).mean(0).tolist(), "seconds": time.perf_counter() - t,
            "errors": np.round(r.errors, 4).tolist()}


def accuracy(ctrl: Controller, slips: np.ndarray, draws: int) -> list[dict]:
    """Per axis: the sense's gain and bias against the imposed slip (a line fitted to its
    readings) and its MAE, on the held-out photographs' slipping pairs (test seed 0)."""
    agent, read = ctrl.agent, {0: [], 1: []}
    for _, axis, j, before, after in slipping_pairs(agent.cfg, slips, draws, 0):
        agent.reset()
        agent.see(before)
        agent.see(after)
        read[axis].append((slips[j], ctrl.sense(odd_features(agent))[axis]))
    ctrl.reset()
    out = []
    for axis in range(2):
        s, e = np.array(read[axis]).T
        gain, bias = np.polyfit(s, e, 1)
        out.append({"gain": float(gain), "bias": float(bias), "mae": float(np.abs(e - s).mean()),
                    "mae_within_1": float(np.abs(e - s)[np.abs(s) <= 1].mean()),
                    "slips": s.tolist(), "read": np.round(e, 4).tolist()})
    return out


def measure(run: str, args) -> dict:
    with single_threaded_libraries():              # one run per core
        return _measure(run, args)


def _measure(run: str, args) -> dict:
    ctrl = Controller.load(run)
    calibrated_here = ctrl.sense is None
    t = time.perf_counter()
    if calibrated_here:
        ctrl.sense = calibrate(ctrl, args.calibrate)
    seconds = time.perf_counter() - t
    row = {"run": run, "iteration": ctrl.iteration, "calibrated_here": calibrated_here, "calibration_seconds": seconds,
           "kept": list(ctrl.sense.kept), "spread": list(ctrl.sense.spread),
           "accuracy": accuracy(ctrl, np.linspace(-args.range, args.range, args.slips), args.draws)}
    sense = ctrl.sense
    row["with_sense"] = _row(ctrl, args.sequences)
    ctrl.sense = None
    row["without"] = _row(ctrl, args.sequences)
    if args.strict_sequences:
        row["paper_strict"] = _row(Controller.load(run, paper_strict=True), args.strict_sequences)
    ctrl.sense = sense
    return row


def draw(rows: list[dict], out: str) -> None:
    """Per axis: the sensed slip against the imposed one (mean and SD over the held-out scenes,
    each run), and the share of test measurements within each error, with and without the sense."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(10, 8))
    for i, name in enumerate(("pan", "tilt")):
        a = ax[0, i]
        for row in rows:
            s, e = np.array(row["accuracy"][i]["slips"]), np.array(row["accuracy"][i]["read"])
            grid = np.unique(s)
            m = np.array([e[s == g].mean() for g in grid])
            sd = np.array([e[s == g].std() for g in grid])
            a.errorbar(grid, m, sd, marker="o", capsize=3, label=f"{row['run']} ({row['iteration']:,})")
        lim = max(abs(np.array(rows[0]["accuracy"][i]["slips"])).max(), 0.5)
        a.plot([-lim, lim], [-lim, lim], "k--", lw=1, label="the slip itself")
        a.set(xlabel=f"imposed {name} slip (deg/s)", ylabel="sensed slip (deg/s)",
              title=f"{name}: the self-calibrated sense on labelled held-out pairs")
        a.legend(fontsize=7)
        b = ax[1, i]
        for row, style in zip(rows, ("-", "--", ":", "-.") * len(rows)):
            for key, colour in (("with_sense", "C0"), ("without", "C3")):
                err = np.sort(np.abs(np.array(row[key]["errors"])[:, i]))
                b.plot(err, np.arange(1, len(err) + 1) / len(err), style, color=colour,
                       label=f"{row['run']}, {key.replace('_', ' ')}")
        b.set(xlim=(0, 4), ylim=(0, 1), xlabel=f"|v_eye - v_obj| {name} (deg/s)",
              ylabel="share of test measurements within", title=f"{name}: the test's errors")
        b.axvline(0.8, color="grey", lw=0.8)
        b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def _say(row: dict) -> str:
    lines = [f"{row['run']} ({row['iteration']:,} iterations; sense {'calibrated here' if row['calibrated_here'] else 'from the file'}, "
             f"kept {row['kept'][0]:.0%} / {row['kept'][1]:.0%}):"]
    a = row["accuracy"]
    lines.append("  on labelled held-out pairs: " + "; ".join(
        f"{ax} gain {x['gain']:.2f}, bias {x['bias']:+.2f}, MAE {x['mae']:.2f} (|slip| <= 1: {x['mae_within_1']:.2f})"
        for ax, x in zip(("pan", "tilt"), a)))
    for key, name in (("with_sense", "with its sense"), ("without", "without"), ("paper_strict", "paper-strict")):
        if key in row:
            r = row[key]
            lines.append(f"  {name:<15} MAE {r['mae'][0]:.2f} / {r['mae'][1]:.2f}  SD {r['sd'][0]:.2f} / {r['sd'][1]:.2f}  "
                         f"median {r['median'][0]:.2f} / {r['median'][1]:.2f}  > 8 deg/s {r['tail_8'][0]:.1%} / {r['tail_8'][1]:.1%}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run directories or model files")
    ap.add_argument("--calibrate", type=int, default=300, help="sequences to calibrate on, if the file holds no sense (default 300)")
    ap.add_argument("--draws", type=int, default=40, help="held-out scenes for the accuracy; 2 x slips pairs each (default 40)")
    ap.add_argument("--range", type=float, default=2.0, help="labelled slips from -RANGE to RANGE deg/s (default 2)")
    ap.add_argument("--slips", type=int, default=9, help="labelled slips on that range (default 9)")
    ap.add_argument("--sequences", type=int, default=200, help="test sequences, with and without the sense (default 200)")
    ap.add_argument("--strict-sequences", type=int, default=200, help="paper-strict test sequences (default 200; 0: none)")
    ap.add_argument("--workers", type=int, default=2, help="runs measured at once (default 2)")
    ap.add_argument("--json", help="the numbers (JSON)")
    ap.add_argument("--out", help="a figure (PNG): the sensed slip against the imposed one, and the test's errors "
                    "with and without the sense")
    args = ap.parse_args()
    if min(args.calibrate, args.draws, args.sequences, args.workers) < 1 or args.range <= 0 or args.slips < 2:
        raise SystemExit("slip_sense: --calibrate, --draws, --sequences and --workers must be >= 1, --range > 0, --slips >= 2")
    with ProcessPoolExecutor(min(args.workers, len(args.runs))) as pool:
        rows = list(pool.map(measure, args.runs, [args] * len(args.runs)))
    for row in rows:
        print(_say(row))
    if len(rows) > 1:
        for key in ("with_sense", "without", "paper_strict"):
            if key in rows[0]:
                m = np.mean([r[key]["mae"] for r in rows], 0)
                sd = np.mean([r[key]["sd"] for r in rows], 0)
                print(f"mean of {len(rows)}, {key.replace('_', ' ')}: MAE {m[0]:.2f} / {m[1]:.2f}  SD {sd[0]:.2f} / {sd[1]:.2f}")
    if args.out:
        draw(rows, args.out)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"sequences": args.sequences, "strict_sequences": args.strict_sequences, "calibrate": args.calibrate,
                       "draws": args.draws, "range": args.range, "slips": args.slips, "runs": rows}, f, indent=1)


if __name__ == "__main__":
    main()
