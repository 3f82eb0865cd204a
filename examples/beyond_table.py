"""The table beyond the paper from runs you trained yourself (docs/beyond.md).

``pursuit reproduce --preset beyond`` trains every variant from scratch; this script
measures runs that already exist, in the same way: per variant, the test protocol
(held-out photographs, test seed 0) of each run's final model as this project tests
and paper-strict, the protocol at the snapshots you name (the learning curve), and
Fig. 7 (constant object speeds 0-40 deg/s, as the protocol and started clear of the eye's
resets, beside a perfect stabiliser's) of the variant's first run. Prints the
table, writes OUT.json (the layout of the preset's results) and, beside it,
OUT_curves.png and OUT_fig7.png. Each test is kept in OUT.jsonl as it ends, so an
interrupted measurement continues where it stopped.

    python examples/beyond_table.py --variant "paper=runs/d200/seed0,runs/d200/seed1" \\
        --variant "finer actions + resets told=runs/fa200/seed0,runs/fa200/seed1" \\
        --snapshots 100000 --sequences 200 --fig7-sequences 100 --out runs/beyond200

``--curve-sequences`` and ``--strict-sequences`` test the learning curve's points and
the paper-strict row on fewer sequences than the final models (e.g. 1,000 for the
table, 200 for the curve); ``--curve LABEL=RUN`` and ``--fig7 LABEL=MODEL``
draw the learning curve of another run and Fig. 7 of another model beside the variants'
(the model before a change, or a snapshot: ``runs/paper/snapshots/model_000600000.npz``).
``--measured LABEL=FILE.json#ENTRY`` puts a variant measured before (its entry ENTRY, by
default LABEL, in an earlier OUT.json, e.g. ``docs/data/continuous-residual-1m.json``) beside
the new ones under LABEL: its rows, its learning curve and its Fig. 7 as they were
measured then, not measured again (its runs need not exist any more). One LABEL named
more than once (by ``--measured``, or by ``--measured`` and ``--variant``) is one variant of all
their runs, the ones measured before first, and Fig. 7 of the first's: the seeds of one setup
trained and measured at different times, on the same snapshots and sequences (e.g. seeds 0-1
in one session, 2-3 in the next)::

    python examples/beyond_table.py --measured "stride 4=runs/fs4_01.json" \
        --variant "stride 4=runs/fs4/seed2,runs/fs4/seed3" --snapshots 50000,100000 ...
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

SPEEDS = tuple(range(0, 41, 5))


def _key(path: str, strict: bool, n: int, speed: float | None, clear: bool = False) -> str:
    k = [str(path), bool(strict), int(n), None if speed is None else float(speed)]
    return json.dumps(k + [True] if clear else k)     # (the keys of a cache from before `clear`)


def _job(args) -> dict:
    path, strict, n, speed, clear = args
    from pursuit.store import checkpoint
    from pursuit.experiments.reproduce.analyses import _test_job
    from pursuit.experiments.reproduce.beyond import _stats

    extra = {} if speed is None else {"constant": True, "speed": float(speed), "clear_of_resets": clear}
    r = _test_job(path, {"sequences": n, "paper_strict": strict, **extra})
    return {"path": path, "strict": strict, "n": n, "speed": speed, "clear": clear,
            "iteration": checkpoint.iteration(path), **_stats(r)}


def _exists(model: Path) -> Path:
    if not model.is_file():
        raise SystemExit(f"beyond_table: {model} does not exist (a run directory holds model.npz once trained)")
    return model


def _snapshot(run: Path, k: int) -> str:
    p = run / "snapshots" / f"model_{k:09d}.npz"
    if not p.exists():
        raise SystemExit(f"beyond_table: {p} does not exist (the run's snapshots: training.snapshot_every)")
    return str(p)


def _merge(label: str, parts: list[dict]) -> dict:
    """One variant of the runs of ``parts`` (entries of an OUT.json, in order), Fig. 7 the first's;
    they must have been tested alike (the same sequences, the same curve iterations)."""
    if len(parts) == 1:
        return parts[0]

    def alike(what, of):
        seen = {json.dumps(of(p)) for p in parts}
        if len(seen) > 1:
            raise SystemExit(f"beyond_table: the parts of {label!r} differ in {what}: {' against '.join(sorted(seen))}")

    alike("their final tests' sequences", lambda p: sorted({t["n"] for t in p["tests"]}))
    alike("their paper-strict tests' sequences", lambda p: sorted({t["n"] for t in p["strict"]}))
    alike("their learning curves' iterations and sequences",
          lambda p: sorted({json.dumps([(q["iteration"], q["n"]) for q in c]) for c in p["curves"]}))
    return {"label": label, **{k: [x for p in parts for x in p[k]] for k in ("runs", "tests", "strict", "curves")},
            "fig7": parts[0]["fig7"], "measured_in": [f for p in parts for f in p.get("measured_in", [])]}


def main() -> None:
    from pursuit.store import checkpoint

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", required=True, metavar="LABEL=RUN,RUN,...")
    ap.add_argument("--curve", action="append", default=[], metavar="LABEL=RUN",
                    help="the learning curve of another run beside the variants' (its --snapshots "
                         "that exist, and its final model)")
    ap.add_argument("--fig7", action="append", default=[], metavar="LABEL=RUN|MODEL",
                    help="Fig. 7 of another run's model.npz (or of a model file: RUN/snapshots/model_*.npz) "
                         "beside the variants' (e.g. the model before a change)")
    ap.add_argument("--measured", action="append", default=[], metavar="LABEL=FILE.json[#ENTRY]",
                    help="a variant measured before: the entry ENTRY (default: LABEL) of an earlier OUT.json, "
                         "shown as LABEL beside the new variants as it was measured (not measured again); "
                         "a LABEL given more than once, or also a --variant's, is one variant of all their runs")
    ap.add_argument("--snapshots", default="", help="iterations of the learning curve, e.g. 50000,100000")
    ap.add_argument("--sequences", type=int, default=200, help="test sequences of each final model")
    ap.add_argument("--strict-sequences", type=int, default=None,
                    help="test sequences of each final model's paper-strict test (default: --sequences)")
    ap.add_argument("--curve-sequences", type=int, default=None,
                    help="test sequences of each point of the learning curve (default: --sequences)")
    ap.add_argument("--fig7-sequences", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="OUT.json, OUT.jsonl, OUT_*.png")
    args = ap.parse_args()
    variants, extra7, extra_curves = {}, {}, {}
    for v in args.variant:
        label, sep, runs = v.partition("=")
        if not sep or not runs:
            raise SystemExit(f"beyond_table: --variant {v!r} is not LABEL=RUN,RUN,...")
        variants[label] = [Path(r) for r in runs.split(",")]
    for v in args.fig7:
        label, sep, run = v.partition("=")
        if not sep or not run or "," in run:
            raise SystemExit(f"beyond_table: --fig7 {v!r} is not LABEL=RUN")
        extra7[label] = Path(run) if run.endswith(".npz") else Path(run) / "model.npz"
    for v in args.curve:
        label, sep, run = v.partition("=")
        if not sep or not run or "," in run:
            raise SystemExit(f"beyond_table: --curve {v!r} is not LABEL=RUN")
        extra_curves[label] = Path(run)
    measured = {}
    for v in args.measured:
        label, sep, file = v.partition("=")
        file, _, entry = file.partition("#")
        entry = entry or label
        if not sep or not file:
            raise SystemExit(f"beyond_table: --measured {v!r} is not LABEL=FILE.json[#ENTRY]")
        try:
            earlier = json.loads(Path(file).read_text())["variants"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise SystemExit(f"beyond_table: --measured {file}: not a beyond_table OUT.json ({e})") from None
        if entry not in earlier:
            raise SystemExit(f"beyond_table: --measured {file} has no variant {entry!r} "
                             f"(it has: {', '.join(map(repr, earlier))})")
        measured.setdefault(label, []).append({**earlier[entry], "label": label, "measured_in": [file]})
    ks = [int(k) for k in args.snapshots.split(",") if k]
    n, n7 = args.sequences, args.fig7_sequences
    nc = n if args.curve_sequences is None else args.curve_sequences
    ns = n if args.strict_sequences is None else args.strict_sequences
    jobs = []
    for label, runs in variants.items():
        for run in runs:
            final = str(run / "model.npz")
            jobs += [(final, False, n, None, False), (final, True, ns, None, False)]
            jobs += [(_snapshot(run, k), False, nc, None, False) for k in ks] + [(final, False, nc, None, False)]
        if label not in measured:                 # else Fig. 7 is the first measured's
            jobs += [(str(runs[0] / "model.npz"), False, n7, s, c) for c in (False, True) for s in SPEEDS]

    def along(run):                      # another run's curve: the named snapshots it has, its final model
        last = checkpoint.iteration(_exists(run / "model.npz"))
        return [str(p) for k in ks if k < last and (p := run / "snapshots" / f"model_{k:09d}.npz").exists()] \
            + [str(run / "model.npz")]

    others = {label: along(run) for label, run in extra_curves.items()}     # reads each final model once
    for paths in others.values():
        jobs += [(p, False, nc, None, False) for p in paths]
    for model in extra7.values():
        jobs += [(str(_exists(model)), False, n7, s, c) for c in (False, True) for s in SPEEDS]
    for path, *_ in jobs:
        _exists(Path(path))
    cache = Path(f"{args.out}.jsonl")
    done = {}
    if cache.exists():
        for line in cache.read_text().splitlines():
            r = json.loads(line)
            done[_key(r["path"], r["strict"], r["n"], r.get("speed"), r.get("clear", False))] = r
    jobs = list(dict.fromkeys(jobs))     # a test shared by a variant and --curve/--fig7: once
    # a run trained on since (`pursuit train` with more --iterations) has a new model.npz at the same path
    now = {path: checkpoint.iteration(path) for path in {j[0] for j in jobs}}
    stale = [k for k, r in done.items() if r["path"] in now and r["iteration"] != now[r["path"]]]
    for k in stale:
        del done[k]
    todo = [j for j in jobs if _key(*j) not in done]
    print(f"{len(jobs)} tests, {len(jobs) - len(todo)} measured before"
          + (f" ({len(stale)} measured of an earlier model at the same path: again)" if stale else ""))
    cache.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.workers) as pool, open(cache, "a") as f:
        for r in pool.map(_job, todo):
            done[_key(r["path"], r["strict"], r["n"], r["speed"], r["clear"])] = r
            f.write(json.dumps(r) + "\n")
            f.flush()
            at = "" if r["speed"] is None else f" at {r['speed']:g} deg/s{', started clear' if r['clear'] else ''}"
            print(f"  {r['path']}{' paper-strict' if r['strict'] else ''}{at}: {r['mae_pan']:.2f} / {r['mae_tilt']:.2f}")

    def got(path, strict, n_, speed=None, clear=False):
        return done[_key(str(path), strict, n_, speed, clear)]

    def fig7_of(final):
        from pursuit.protocol.controller import Controller
        from pursuit.experiments.reproduce.analyses import stabiliser_floor
        from pursuit.experiments.reproduce.beyond import fig7_rows

        floor = stabiliser_floor(Controller.load(final).config, SPEEDS, n7)
        return fig7_rows(SPEEDS, [got(final, False, n7, s) for s in SPEEDS],
                         [got(final, False, n7, s, True) for s in SPEEDS], floor)

    out = {"variants": {}, "default": None,
           "fig7_others": {label: {"label": label, "model": str(model), "fig7": fig7_of(model)}
                           for label, model in extra7.items()},
           "curves_others": {label: {"label": label, "run": str(run),
                                     "curves": [[got(p, False, nc) for p in others[label]]]}
                             for label, run in extra_curves.items()}}
    for label, runs in variants.items():
        finals = [run / "model.npz" for run in runs]
        curves = [[got(_snapshot(run, k), False, nc) for k in ks] + [got(run / "model.npz", False, nc)]
                  for run in runs]
        out["variants"][label] = {"label": label, "runs": [str(r) for r in runs],
                                  "tests": [got(p, False, n) for p in finals],
                                  "strict": [got(p, True, ns) for p in finals], "curves": curves,
                                  "fig7": None if label in measured else fig7_of(finals[0])}
    for label, parts in measured.items():           # the earlier first: before, then after
        out["variants"][label] = _merge(label, parts + [out["variants"][label]] if label in variants else parts)
    out["variants"] = {**{k: out["variants"][k] for k in measured if k not in variants},
                       **{k: out["variants"][k] for k in variants}}
    Path(f"{args.out}.json").write_text(json.dumps(out, indent=1))
    from pursuit.figures import beyond_curves, fig7_variants
    from pursuit.experiments.reproduce.beyond import HEADER as header, _row

    rows = []
    for v in out["variants"].values():
        rows += [_row(v["label"], v["tests"]), _row(f"{v['label']}, paper-strict", v["strict"])]
    print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    import tempfile

    base = Path(args.out)
    with tempfile.TemporaryDirectory() as tmp:
        for name, draw in (("curves", beyond_curves), ("fig7", fig7_variants)):
            draw(out, Path(tmp)).replace(base.parent / f"{base.name}_{name}.png")
    print(f"wrote {base}.json, {base}_curves.png, {base}_fig7.png")


if __name__ == "__main__":
    main()
