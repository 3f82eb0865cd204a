"""Self-calibration while it works (docs/body.md): the body changes during a test, unannounced.

For each trained model (a run directory or model file with a body sense: ``pursuit calibrate
RUN --body-only``) and each of the seven changes of the body preset, the test protocol runs
``--before`` frames in the body the model knows, then the changed body for ``--after``
frames, the model frozen and the model adapting (``Controller.load(path, adapt=True)``).
Beside them the calibrated servo, with its old calibration and recalibrated, in the changed
body. It prints the table, writes the rows as JSON and draws the error against the frames
after the change.

    python -m pursuit.experiments.adaptation runs/adapt/seed0 runs/adapt/seed1 --out runs/adapt/result

``pursuit reproduce --preset body`` runs the same on its trained models.

The adaptation time is the end of the first window of ``--window`` frames after the change
whose error (the mean of pan and tilt over the models) is back within 1.25x its level before
the change, or within 0.3 deg/s of it, and stays back on average: the mean of that window and
every later one is within the same bound (:func:`back_after`). ``--unchanged N`` instead tests each model on N
sequences in the body it knows, adapting and not: what adapting costs where nothing changed.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..config import BodyConfig, Config
from ..engine.timing import single_threaded_libraries
from ..protocol.controller import Controller
from ..protocol.evaluation import SEQUENCE, evaluate
from ..protocol.servo import VisualServo
from ..textures import load_set
from .reproduce.plan import BODY_CHANGES

BACK = 1.25       # back within this factor of the level before the change ...
OR_WITHIN = 0.3   # ... or within this many deg/s of it
LATE = 3000       # frames after the change from which its level is "after 3,000 frames"


def body_of(name: str) -> BodyConfig:
    return Config().override(list(BODY_CHANGES[name][1])).body


def model_windows(path: str, change: str, adapt: bool, before: int, after: int,
                  window: int) -> tuple[list[dict], dict | None]:
    """The windows of one model through one change (``before`` frames in the known body, then
    ``after`` in the changed one), adapting or frozen; and, adapting, what it ended with: the
    body map in use and the zoom."""
    with single_threaded_libraries():
        ctrl = Controller.load(path, adapt=adapt)
        r = evaluate(ctrl, (before + after) // SEQUENCE, 0, load_set("test"), body=body_of(change), change_at=before)
    learned = None if ctrl.body_map is None else {"map": ctrl.body_map.B.tolist(), "zoom": ctrl.body_map.zoom}
    return r.windows(window, before), learned


def unchanged_test(path: str, adapt: bool, sequences: int) -> dict:
    """The test protocol of one model in the body it knows, adapting or frozen."""
    with single_threaded_libraries():
        return evaluate(Controller.load(path, adapt=adapt), sequences, 0, load_set("test")).summary()


def servo_test(change: str, recalibrated: bool, sequences: int) -> dict:
    """The calibrated servo in the changed body, with its old calibration or recalibrated."""
    body = body_of(change)
    with single_threaded_libraries():
        servo = VisualServo(Config(), body if recalibrated else None)
        return evaluate(servo, sequences, 0, load_set("test"), body=body).summary()


def in_turn(fn, *lists) -> list:
    """``[fn(*a) for a in zip(*lists)]``: the tests one after another (the default mapper)."""
    return [fn(*a) for a in zip(*lists)]


def through_changes(models: list[str], changes: list[str], before: int, after: int, window: int,
                    mapper=None) -> dict:
    """Every model through every change, adapting and frozen, beside the servo: the result the
    table and the figure are made of. ``mapper(fn, *lists)``: how the independent tests run
    (default: :func:`in_turn`)."""
    mapper = mapper or in_turn
    jobs = [(m, c, a) for c in changes for a in (True, False) for m in models]
    windows = mapper(model_windows, *zip(*[(m, c, a, before, after, window) for m, c, a in jobs]))
    got = dict(zip(jobs, windows))
    servos = [(c, r) for c in changes for r in (False, True)]
    n = (before + after) // SEQUENCE
    servo = dict(zip(servos, mapper(servo_test, *zip(*[(c, r, n) for c, r in servos]))))
    out = {"before": before, "after": after, "window": window, "models": list(models), "changes": {}}
    for c in changes:
        out["changes"][c] = {
            "label": BODY_CHANGES[c][0],
            **{mode: summarise([got[(m, c, a)][0] for m in models], before, window)
               for mode, a in (("adapting", True), ("frozen", False))},
            "servo_old": servo[(c, False)], "servo_new": servo[(c, True)]}
        out["changes"][c]["adapting"]["learned"] = [got[(m, c, True)][1] for m in models]
    return out


def without_change(models: list[str], sequences: int, mapper=None) -> dict:
    """Each model in the body it knows, adapting and frozen: what adapting costs there."""
    mapper = mapper or in_turn
    jobs = [(m, a) for a in (False, True) for m in models]
    tests = dict(zip(jobs, mapper(unchanged_test, *zip(*[(m, a, sequences) for m, a in jobs]))))
    out = {"sequences": sequences, "models": list(models)}
    for mode, a in (("frozen", False), ("adapting", True)):
        r = [tests[(m, a)] for m in models]
        out[mode] = {"mae_pan": float(np.mean([x["mae_pan"] for x in r])),
                     "mae_tilt": float(np.mean([x["mae_tilt"] for x in r])), "per_model": r}
    return out


def mean_error(windows: list[dict]) -> np.ndarray:
    """Per window, the mean of the pan and the tilt MAE."""
    return np.array([(w["mae_pan"] + w["mae_tilt"]) / 2 for w in windows])


def back_after(curve, bound: float, ends) -> int | None:
    """The end (``ends``, frames after the change) of the first window of ``curve`` within
    ``bound`` from which the mean error of the windows to the end is within it too; None if
    none is. A window that dips under the bound while the error is not back for good does
    not count."""
    curve = np.asarray(curve, float)
    tail = np.cumsum(curve[::-1])[::-1] / np.arange(len(curve), 0, -1)      # mean from each window on
    back = np.flatnonzero((curve <= bound) & (tail <= bound))
    return int(ends[back[0]]) if len(back) else None


def summarise(curves: list[list[dict]], before: int, window: int) -> dict:
    """Of one change's windows per model: the level before, just after, after 3,000 frames,
    and the adaptation time (module docstring)."""
    starts = np.array([w["from"] for w in curves[0]])
    e = np.mean([mean_error(c) for c in curves], axis=0)
    pan = np.mean([[w["mae_pan"] for w in c] for c in curves], axis=0)
    tilt = np.mean([[w["mae_tilt"] for w in c] for c in curves], axis=0)
    pre, post = starts < before, starts >= before
    level = float(e[pre].mean())
    bound = max(BACK * level, level + OR_WITHIN)
    late = starts >= before + min(LATE, starts[-1] - before)     # a test shorter than LATE: its last window
    return {"before": [float(pan[pre].mean()), float(tilt[pre].mean())],
            "just_after": [float(pan[post][0]), float(tilt[post][0])],
            "after_3000": [float(pan[late].mean()), float(tilt[late].mean())],
            "back_at": back_after(e[post], bound, starts[post] - before + window), "bound": bound, "frames": (starts[post] - before + window).tolist(), "curve": e[post].tolist(),
            "per_model": [mean_error(c)[post].tolist() for c in curves]}


def pt(x) -> str:
    """'pan / tilt' of a pair, '-' for None."""
    return "-" if x is None else f"{x[0]:.2f} / {x[1]:.2f}"


def table(result: dict) -> tuple[list[str], list[list[str]]]:
    """The header and rows of the table of :func:`through_changes`'s result, MAE pan / tilt."""
    head = ["change", "before, frozen", "before, adapting", "just after", "frozen, 3,000+ after",
            "adapting, 3,000+ after", "back after (frames)", "servo, old calibration", "servo, recalibrated"]
    rows = []
    for r in result["changes"].values():
        a, f = r["adapting"], r["frozen"]
        so, sn = ([r[k]["mae_pan"], r[k]["mae_tilt"]] for k in ("servo_old", "servo_new"))
        rows.append([r["label"], pt(f["before"]), pt(a["before"]), pt(a["just_after"]), pt(f["after_3000"]),
                     pt(a["after_3000"]),
                     "not back" if a["back_at"] is None else f"{a['back_at']:,}", pt(so), pt(sn)])
    return head, rows


def main(argv=None) -> int:
    from .. import figures

    p = argparse.ArgumentParser(prog="python -m pursuit.experiments.adaptation", description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", help="run directories or model files, each with a body sense")
    p.add_argument("--changes", default=",".join(BODY_CHANGES), help="which changes (default: all seven)")
    p.add_argument("--before", type=int, default=2000, help="frames in the known body (default 2000)")
    p.add_argument("--after", type=int, default=5000, help="frames in the changed body (default 5000)")
    p.add_argument("--window", type=int, default=500, help="frames per window (default 500)")
    p.add_argument("--unchanged", type=int, default=0, metavar="N",
                   help="instead: N sequences in the known body, adapting and not")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--out", type=Path, required=True, help="OUT.json (and OUT.png) are written")
    args = p.parse_args(argv)
    for n, name in ((args.before, "--before"), (args.after, "--after"), (args.window, "--window")):
        if n < SEQUENCE or n % SEQUENCE:
            raise SystemExit(f"{name} = {n}: a positive multiple of {SEQUENCE} frames")
    changes = args.changes.split(",")
    unknown = [c for c in changes if c not in BODY_CHANGES]
    if unknown:
        raise SystemExit(f"unknown change {unknown[0]!r}: one of {', '.join(BODY_CHANGES)}")
    for m in args.models:
        Controller.load(m, adapt=True)          # a one-line error now, not in a worker later
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.workers) as pool:
        def mapper(fn, *lists):
            return list(pool.map(fn, *lists))

        if args.unchanged:
            result = without_change(args.models, args.unchanged, mapper)
            for mode in ("frozen", "adapting"):
                r = result[mode]
                print(f"{mode:>9}: {r['mae_pan']:.2f} / {r['mae_tilt']:.2f} deg/s (per model: "
                      + ", ".join(f"{x['mae_pan']:.2f} / {x['mae_tilt']:.2f}" for x in r["per_model"]) + ")")
            args.out.with_suffix(".json").write_text(json.dumps(result, indent=1))
            return 0
        result = through_changes(args.models, changes, args.before, args.after, args.window, mapper)
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    figures.body_adaptation(result, args.out.parent, args.out.name)
    head, rows = table(result)
    print(f"MAE pan / tilt (deg/s), mean of {len(args.models)} models; the body changes after {args.before:,} frames")
    widths = [max(len(x) for x in col) for col in zip(head, *rows)]
    for row in (head, *rows):
        print("  ".join(x.ljust(w) for x, w in zip(row, widths)))
    print(f"wrote {args.out.with_suffix('.json')} and {args.out.with_suffix('.png')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
