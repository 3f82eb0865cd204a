"""Time to accuracy: the wall time from ``pursuit train`` to a model that tracks at a given error.

    python benchmarks/time_to_accuracy.py [--config LABEL=PRESET ...] [--set LABEL:KEY=VALUE ...]
        [--seeds 0-3] [--at 30000,100000,200000,300000] [--sequences 1000] [--out runs/time-to-accuracy]

Each configuration (by default ``default=``, the defaults, and ``paper=paper``, the
paper's setup; ``--config fast=`` adds one more on the defaults, ``--set
fast:actor_critic.alpha_p=0.3`` changes it) trains each seed as ``pursuit train`` does
(two threads, one run at a time), stopping at each iteration of ``--at``. There its
model is copied, given its slip sense where the configuration calibrates one (the
calibration's time counts, as ``pursuit train`` spends it), and tested by the protocol
of ``pursuit test`` (``--sequences`` held-out sequences, seed 0, the test photographs);
``--sense-range 40/40`` tests it again with its sense trusted over that range (a range the
calibration chose is tested once; ``sense_small`` / ``sense_span`` in the table say which).

It prints, per configuration and point, the error (mean over the seeds, and their
range) against iterations and against wall time, and the training's it/s beside
the it/s of two references measured on the same host just before each run: the
naive NumPy port of the paper's iteration (``benchmarks/naive_port.py``) and the
plain model (``training.engine = "plain"``). A loaded host slows all three; a slow
change slows only its own ratio. Writes ``results.csv``, ``results.md`` and
``time_to_accuracy.png`` (error against minutes and against iterations, one line per
configuration) into ``--out``; the same command again reuses what is done and resumes
the runs.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from pursuit.config import Config
from pursuit.engine.timing import single_threaded_libraries
from pursuit.protocol.controller import Controller
from pursuit.protocol.evaluation import PAPER, evaluate
from pursuit.textures import load_set
from pursuit.training import Trainer, parse_seeds, train
from pursuit.training.calibration import calibrate_run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from naive_port import NaivePort, rate  # noqa: E402

FIELDS = ("label", "seed", "iteration", "train_s", "sense_s", "wall_s", "it_per_s", "naive_it_per_s",
          "plain_it_per_s", "sense_small", "sense_span", "mae_pan", "sd_pan", "mae_tilt", "sd_tilt")
# the targets: the paper's result, 1.0 / 0.6, and the default's at 1M before this benchmark
TARGETS = {"the paper's 2.6 / 2.2": (PAPER["mae_pan"], PAPER["mae_tilt"]), "1.0 / 0.6": (1.0, 0.6),
           "the 1M default's 0.78 / 0.44": (0.78, 0.44)}


def configurations(specs: list[str], sets: list[str]) -> dict[str, Config]:
    """``LABEL=PRESET`` (empty: the defaults) with each ``LABEL:KEY=VALUE`` applied."""
    out = {}
    for spec in specs:
        label, _, preset = spec.partition("=")
        if not label or "/" in label:
            sys.exit(f"time_to_accuracy: --config {spec!r}: give LABEL=PRESET (a label without '/')")
        out[label] = Config.from_toml(preset) if preset else Config()
    for s in sets:
        label, _, kv = s.partition(":")
        if label not in out:
            sys.exit(f"time_to_accuracy: --set {s!r}: no --config named {label!r}")
        out[label] = out[label].override([kv])
    return out


def reference_rates(cfg: Config, textures) -> tuple[float, float]:
    """it/s of the naive port and of the plain model of ``cfg`` (one thread), measured now."""
    with single_threaded_libraries():
        naive = rate(NaivePort(textures), 150, warmup=10)
        plain = Trainer(cfg.override(["training.engine=plain", "training.threads=1"]), textures)
        for _ in range(3):
            plain.step()
        t0 = time.perf_counter()
        for _ in range(10):
            plain.step()
    return naive, 10 / (time.perf_counter() - t0)


def measure(label: str, cfg: Config, seed: int, at: list[int], sequences: int, out: Path,
            done: dict, textures, ranges: list[tuple[float, float]] = ()) -> list[dict]:
    """Train one seed through the points of ``at``; each point's model calibrated and tested, and
    tested again with its sense trusted over each of ``ranges`` (``(small, span)``, deg/s: the
    same model and wall time, labelled ``LABEL sense SMALL/SPAN``)."""
    run = out / "runs" / label / f"seed{seed}"
    rows, train_s, k_prev = [], 0.0, 0
    extra = [(f"{label} sense {small:g}/{span:g}", small, span) for small, span in ranges] \
        if cfg.sense.calibrate else []
    naive = plain = None
    for k in at:
        model = run / f"at_{k:09d}.npz"
        row = done.get((label, seed, k))
        if row is None:
            if naive is None:
                naive, plain = reference_rates(cfg, textures)
            stage = cfg.override([f"training.seed={seed}", f"training.iterations={k}",
                                  "training.snapshot_every=0", "sense.calibrate=false"])
            t0 = time.perf_counter()
            result = train(stage, run, progress=False, textures=textures)
            seconds = time.perf_counter() - t0
            if result.iterations < k:
                sys.exit(f"time_to_accuracy: {run} stopped at iteration {result.iterations:,}; run again to resume")
            if result.resumed_from > k_prev:      # resumed past the last point measured: time unknown
                seconds = float("nan")
            shutil.copyfile(run / "model.npz", model)
            t0 = time.perf_counter()
            sense = calibrate_run(model, textures) if cfg.sense.calibrate else None
            sense_s = time.perf_counter() - t0
            row = {"label": label, "seed": seed, "iteration": k, "train_s": seconds, "sense_s": sense_s,
                   "wall_s": train_s + seconds + sense_s, "it_per_s": (k - k_prev) / seconds,
                   "naive_it_per_s": naive, "plain_it_per_s": plain,
                   "sense_small": sense.small if sense else float("nan"),
                   "sense_span": sense.span if sense else float("nan"), **test(model, sequences)}
            report(row)
            done[(label, seed, k)] = row
            write_csv(out / "results.csv", done.values())
        rows.append(row)
        train_s = row["wall_s"] - row["sense_s"]          # the training's time to k, from the row
        k_prev = k
        for name, small, span in extra:
            if (name, seed, k) not in done:
                if (small, span) == (row["sense_small"], row["sense_span"]):
                    done[(name, seed, k)] = dict(row, label=name)     # the range the calibration chose: tested
                elif not model.exists():
                    sys.exit(f"time_to_accuracy: {model} is gone; remove its rows from results.csv to measure it again")
                else:
                    done[(name, seed, k)] = dict(row, label=name, sense_small=small, sense_span=span,
                                                 **test(model, sequences, (small, span)))
                    report(done[(name, seed, k)])
                write_csv(out / "results.csv", done.values())
            rows.append(done[(name, seed, k)])
    return rows


def test(model: Path, sequences: int, sense_range: tuple[float, float] | None = None) -> dict:
    """The protocol of ``pursuit test`` on the held-out photographs; the sense's range replaced if given."""
    controller = Controller.load(model)
    if sense_range is not None:
        controller.sense.small, controller.sense.span = sense_range
    r = evaluate(controller, sequences, 0, load_set("test")).summary()
    return {f: r[f] for f in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt")}


def report(row: dict) -> None:
    sense = "" if np.isnan(row["sense_small"]) else f" (sense {row['sense_small']:g}/{row['sense_span']:g})"
    print(f"  {row['label']} seed {row['seed']} at {row['iteration']:,}{sense}: {row['mae_pan']:.2f} / "
          f"{row['mae_tilt']:.2f} deg/s after {row['wall_s'] / 60:.1f} min ({row['it_per_s']:.0f} it/s, "
          f"{row['it_per_s'] / row['naive_it_per_s']:.1f}x the naive port's {row['naive_it_per_s']:.0f})", flush=True)


def write_csv(path: Path, rows) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def read_csv(path: Path) -> dict:
    if not path.exists():
        return {}
    with open(path) as f:
        rows = [{k: (v if k == "label" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
    for r in rows:
        r["seed"], r["iteration"] = int(r["seed"]), int(r["iteration"])
    return {(r["label"], r["seed"], r["iteration"]): r for r in rows}


def _recorded(values) -> np.ndarray:
    """The finite ones of ``values`` (the seeds that recorded them), or one NaN where none is."""
    v = np.array(values, float)
    return v[np.isfinite(v)] if np.isfinite(v).any() else np.array([np.nan])


def summary(rows: list[dict]) -> list[dict]:
    """Per configuration and point: the seeds' mean (and range) of the error, wall time and rates.
    A timing is the mean of the seeds that recorded one (a run resumed past its last point
    has none), NaN where none did."""
    out = []
    for label in dict.fromkeys(r["label"] for r in rows):
        for k in sorted({r["iteration"] for r in rows if r["label"] == label}):
            g = [r for r in rows if r["label"] == label and r["iteration"] == k]
            s = {"label": label, "iteration": k, "seeds": len(g)}
            for f in ("wall_s", "it_per_s", "naive_it_per_s", "plain_it_per_s", "mae_pan", "mae_tilt",
                      "sd_pan", "sd_tilt"):
                v = _recorded([r[f] for r in g])
                s[f], s[f + "_lo"], s[f + "_hi"] = float(np.mean(v)), float(np.min(v)), float(np.max(v))
            for f, ref in (("vs_naive", "naive_it_per_s"), ("vs_plain", "plain_it_per_s")):
                s[f] = float(np.mean(_recorded([r["it_per_s"] / r[ref] for r in g])))
            out.append(s)
    return out


def table(stats: list[dict]) -> str:
    lines = ["| configuration | iterations | seeds | MAE pan | MAE tilt | SD pan / tilt | wall time | it/s "
             "| x naive port | x plain model |", "|---|---|---|---|---|---|---|---|---|---|"]
    for s in stats:
        lines.append(
            f"| {s['label']} | {s['iteration']:,} | {s['seeds']} | {s['mae_pan']:.2f} ({s['mae_pan_lo']:.2f}-"
            f"{s['mae_pan_hi']:.2f}) | {s['mae_tilt']:.2f} ({s['mae_tilt_lo']:.2f}-{s['mae_tilt_hi']:.2f}) | "
            f"{s['sd_pan']:.2f} / {s['sd_tilt']:.2f} | {s['wall_s'] / 60:.1f} min | {s['it_per_s']:.0f} | "
            f"{s['vs_naive']:.1f} | {s['vs_plain']:.1f} |")
    lines.append("")
    for name, (pan, tilt) in TARGETS.items():
        for label in dict.fromkeys(s["label"] for s in stats):
            hit = [s for s in stats if s["label"] == label and s["mae_pan"] <= pan and s["mae_tilt"] <= tilt]
            lines.append(f"- {label}, {name}: " + (f"at {hit[0]['iteration']:,} iterations, "
                                                    f"{hit[0]['wall_s'] / 60:.1f} min" if hit else "not reached"))
    return "\n".join(lines) + "\n"


def figure(stats: list[dict], path: Path) -> Path:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharey="col")
    for label in dict.fromkeys(s["label"] for s in stats):
        g = [s for s in stats if s["label"] == label]
        for col, axis in enumerate(("pan", "tilt")):
            y = [s[f"mae_{axis}"] for s in g]
            lo, hi = [s[f"mae_{axis}_lo"] for s in g], [s[f"mae_{axis}_hi"] for s in g]
            for row, x in enumerate(([s["wall_s"] / 60 for s in g], [s["iteration"] for s in g])):
                ax = axes[row, col]
                ax.plot(x, y, "o-", label=label)
                ax.fill_between(x, lo, hi, alpha=0.2)
    for col, axis in enumerate(("pan", "tilt")):
        for row, xlabel in enumerate(("wall time to the tested model (min)", "training iterations")):
            ax = axes[row, col]
            ax.axhline(PAPER[f"mae_{axis}"], color="grey", ls=":", label="the paper at 1M")
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"{axis} MAE, held-out (deg/s)")
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend()
    fig.suptitle("Time to accuracy: mean of the seeds, their range shaded")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", action="append", metavar="LABEL=PRESET",
                   help="a configuration to measure (repeat; default: default= and paper=paper)")
    p.add_argument("--set", action="append", default=[], metavar="LABEL:KEY=VALUE")
    p.add_argument("--seeds", default="0-3")
    p.add_argument("--at", default="30000,100000,200000,300000", help="iterations at which to test")
    p.add_argument("--sequences", type=int, default=1000, help="held-out test sequences per point")
    p.add_argument("--out", type=Path, default=Path("runs/time-to-accuracy"))
    p.add_argument("--report", action="store_true",
                   help="train and test nothing: the table and figure of every row in --out's results.csv")
    p.add_argument("--sense-range", action="append", default=[], metavar="SMALL/SPAN",
                   help="also test each calibrated point with its sense trusted over this range (deg/s; "
                        "[sense] small and span), e.g. 40/40")
    args = p.parse_args()
    try:
        ranges = [tuple(float(v) for v in r.split("/")) for r in args.sense_range]
    except ValueError:
        sys.exit("time_to_accuracy: --sense-range takes SMALL/SPAN, e.g. 40/40")
    if any(len(r) != 2 or r[0] < 0 or r[1] <= 0 for r in ranges):
        sys.exit("time_to_accuracy: --sense-range takes SMALL/SPAN with SMALL >= 0 and SPAN > 0")

    if args.report:
        rows = list(read_csv(args.out / "results.csv").values())
        if not rows:
            sys.exit(f"time_to_accuracy: no rows in {args.out / 'results.csv'} to report")
        stats = summary(rows)
        seeds = len({r["seed"] for r in rows})
        write_report(stats, args.out, f"{seeds} seed(s), as measured (python benchmarks/time_to_accuracy.py "
                                      f"{' '.join(sys.argv[1:])})")
        return
    configs = configurations(args.config or ["default=", "paper=paper"], args.set)
    at = sorted({int(k.replace("_", "")) for k in args.at.split(",")})
    if not at or at[0] < 1 or args.sequences < 1:
        sys.exit("time_to_accuracy: --at needs iterations >= 1 and --sequences >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "configs.json").write_text(json.dumps({k: c.to_dict() for k, c in configs.items()}, indent=1))
    done = read_csv(args.out / "results.csv")
    textures = load_set("train")
    rows = []
    for label, cfg in configs.items():
        for seed in parse_seeds(args.seeds):
            rows += measure(label, cfg, seed, at, args.sequences, args.out, done, textures, ranges)
    write_report(summary(rows), args.out, f"{len(parse_seeds(args.seeds))} seed(s), {args.sequences} held-out "
                 f"sequences per point (python benchmarks/time_to_accuracy.py {' '.join(sys.argv[1:])})")


def write_report(stats: list[dict], out: Path, what: str) -> None:
    """``results.md`` and ``time_to_accuracy.png`` of ``stats`` into ``out``; the table printed."""
    text = f"Time to accuracy: {what}\n\n" + table(stats)
    (out / "results.md").write_text(text)
    print(text)
    print(f"figure: {figure(stats, out / 'time_to_accuracy.png')}")


if __name__ == "__main__":
    main()
