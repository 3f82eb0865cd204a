"""Command line: ``pursuit train``, ``pursuit test``, ``pursuit reproduce``, ``pursuit sweep`` and ``pursuit plot``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from .config import BodyConfig, Config, ConfigError
from .model.agent import NumericalError
from .store.checkpoint import CheckpointError
from .textures import TextureError
from .worlds.video import VideoError

TRAIN_HELP = """\
Train the model online on the bundled training textures (or your own folder).

The defaults are the paper's setup (1,000,000 iterations of 100 ms, the object
velocity redrawn every 20 iterations and reversed every 10, a new texture every
200) with the additions this project measured to learn faster and track closer
(docs/results.md; listed below, after the parameters); --config paper trains the
paper's own setup. The run directory
receives config.toml, environment.json (the CPU, BLAS and package versions),
metrics.csv (MAE over the last 1000 measurements, reward, reconstruction errors),
initial.npz, checkpoint.npz (every training.checkpoint_every iterations) and
model.npz at the end. A completed training then calibrates the model's slip
sense from its own commands into model.npz (half a minute: pursuit calibrate,
[sense]; sense.calibrate = false, as in the paper's setup, leaves it out).
Running the same command on a directory that holds a checkpoint resumes it;
Ctrl-C or SIGTERM saves a checkpoint and exits with status 130. With --seeds,
one run per seed trains in this one process, in OUT/seed<S>: the same runs, bit
for bit, as --seed S --set training.threads=1 would give (to rounding as the
default two threads), stepped by one thread per core (the progress line counts
agent-iterations per second over all of them).

examples:
  pursuit train --out runs/default                     # 1M iterations, the defaults
  pursuit train --config paper --out runs/paper        # the paper's setup (bundled), 1M iterations
  pursuit train --seeds 0-3 --out runs/trials          # 4 trials: runs/trials/seed0 ... seed3
  pursuit train --iterations 20000 --out runs/short    # a quick look
  pursuit train --config my.toml --set actor_critic.temperature=0.5 --out runs/t05
  pursuit train --from runs/paper --set world.simulator=icub --iterations 1020000 --out runs/icub
"""

TEST_HELP = """\
Test a trained run with the paper's protocol (§3.2): frozen bases and weights,
greedy actions, held-out textures, 200 sequences of 20 iterations (new texture
and velocity each, reversed at iteration 10), the velocity error measured just
before each velocity change. Reports MAE and SD per axis for the initial model
(before training) and the trained one.

The body (--body: the lens and the motors, docs/body.md) is the one the model
trained in unless given: a model tested in a body it never saw. --servo tests
the calibrated visual servo instead of a model (calibrated for the ideal body,
or with --recalibrate for the body it is tested in). --adapt lets the model
calibrate its body while it works, from its frames and its own commands
(docs/body.md, "Self-calibration while it works"); --change-at FRAME changes
the body only from that frame of the test, unannounced, and the error is then
reported per --window of frames after it.

examples:
  pursuit test runs/paper
  pursuit test runs/paper --sequences 50 --json
  pursuit test runs/paper --body pan_gain=2
  pursuit test --servo --body focal_scale=2
  pursuit test pretrained --adapt --body pan_gain=-1 --change-at 2000 --sequences 300
"""


CALIBRATE_HELP = """\
Calibrate a trained model's slip sense from its own commands and write it into
the model file (docs/continuous.md, "A slip sense from the efference copy").
The model watches the training photographs move with its greedy policy, its
commands jittered by --sigma deg/s; it fits a linear read-out of the slip from
the difference between each frame pair's features and those of the pair played
backwards, on the changes of the velocities it commanded itself: no label from
the world. From then on `pursuit test`, `track` and Controller.load use it for
the small velocity changes (--no-sense / paper_strict leave it out);
calibrating again replaces it. `pursuit train` does this when a training
completes (sense.calibrate); the options' defaults are the run's [sense].
It then calibrates the body sense too (sense.body, half a minute), which a
model that adapts to its body fits on (pursuit test --adapt); --body-only
calibrates that alone and keeps the slip sense.

examples:
  pursuit calibrate runs/default
  pursuit calibrate runs/default --sequences 100 && pursuit test runs/default
  pursuit calibrate runs/default --body-only && pursuit test runs/default --adapt
"""


TRACK_HELP = """\
Move a virtual eye over a video: the model sees a 320x240 window of each frame
(the camera), and its velocity commands move the window (deg/s at the camera's
4.49 px per degree, one model step every 0.1 s of video). Writes OUT, the video
with the camera window and each scale's foveal window drawn and named in a
legend, and a CSV of the gaze per frame. --synthetic makes its own video of
known motion from a held-out photograph, prints the tracking error,
|v_eye - v_obj| before each velocity change, as the test protocol measures it,
and draws OUT.png: a frame, and the eye's velocity against the object's.

examples:
  pursuit track --synthetic --run pretrained --out demo.mp4
  pursuit track clip.mp4 --run runs/default --out tracked.mp4
"""


PRETRAINED_HELP = """\
The bundled model: the default configuration trained to its full length
(seed 0), with its slip sense. Wherever a run directory is taken, the name
`pretrained` stands for it (a `pretrained` of yours in the working directory
is taken first, with a warning). This command prints where it is, how it was
made and what it measured; --copy makes a run directory of it, which
`pursuit calibrate` can write and `pursuit train --from` can branch from.

examples:
  pursuit test pretrained
  pursuit pretrained --copy runs/mine && pursuit calibrate runs/mine
"""


REPRODUCE_HELP = """\
Regenerate every result of the paper: train the runs it needs (the two-scale
model over several trials, fine-only and coarse-only models, 30 and 90 degree
rotations of the images introduced after the nominal training), test them,
fit Gabor functions to the bases, and write Figs. 5-11 (PNG and PDF, in
OUT/figures) and a report (OUT/report.md and OUT/report.html) that checks each
of the paper's claims by a stated rule. Runs already in OUT are reused; an
interrupted reproduction, started again, continues where it stopped.

The runs and tests are Dask tasks: on a LocalCluster of --workers processes
here (its dashboard address is printed), or on the workers of an existing Dask
scheduler (--scheduler), which must all see OUT at the same path.

examples:
  pursuit reproduce                       # preset quick, into runs/reproduce-quick
  pursuit reproduce --preset paper --out runs/paper-figures
  pursuit reproduce --preset paper --out /shared/paper --scheduler tcp://head:8786
"""

SWEEP_HELP = """\
Train and test a grid (or list) of configuration overrides x seeds, as Dask
tasks, and gather the results: OUT/results.csv and results.md (swept values,
seed, MAE and SD per axis on the held-out protocol, iterations, training wall
time) and OUT/sweep.png (MAE against the swept parameter). Each run is an
ordinary run directory, OUT/runs/POINT/seed<S>; the same command again reuses
finished runs and resumes started ones. See docs/sweeps.md for the file format
and for running on a cluster.

examples:
  pursuit sweep examples/sweeps/actor_rate.toml --out runs/sweep-actor
  pursuit sweep SPEC.toml --out /shared/sweep --scheduler tcp://head:8786
"""


def _parameters() -> str:
    """Every configuration key with its default and help (for --set and TOML files)."""
    from .build import registered
    from .config import departures_text, describe

    rows, names = describe(), registered()
    width = max(len(k) for k, _, _ in rows)
    lines = ["parameters (TOML sections = the dotted prefix; --set KEY=VALUE overrides one):"]
    lines += [f"  {k:<{width}}  {d:<12} {h}" + (f" [registered: {', '.join(names[k])}]" if k in names else "")
              for k, d, h in rows]
    lines += ["", "the defaults that depart from the paper's setup (--config paper):", departures_text("  ")]
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pursuit", description="Active efficient coding of smooth pursuit "
                                "(Teulière et al. 2015): train and test the model.")
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train (or resume) a model", description=TRAIN_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_parameters())
    t.add_argument("--config", type=Path, help="TOML file of parameters (see README for every key), or "
                   "'paper': the paper's setup, bundled")
    t.add_argument("--iterations", type=int, help="training iterations (default 1,000,000)")
    seed = t.add_mutually_exclusive_group()
    seed.add_argument("--seed", type=int, help="random seed (default 0)")
    seed.add_argument("--seeds", help="several seeds at once, e.g. 0-3 or 0,2,5: runs in OUT/seed<S>")
    t.add_argument("--out", type=Path, default=Path("runs/default"), help="run directory (default runs/default)")
    t.add_argument("--textures", help="'train' (default), 'test' or a folder of your own images")
    t.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override any parameter, e.g. --set coding.fine.eta=0.2 (repeatable)")
    t.add_argument("--from", dest="start_from", type=Path, metavar="RUN",
                   help="branch from another run's model (a run directory or checkpoint): its full training "
                        "state and its configuration, changed by --set; --iterations counts from that run's "
                        "start (e.g. 1020000 for 20,000 more after 1M)")
    t.add_argument("--quiet", action="store_true", help="no progress line")

    e = sub.add_parser("test", help="test a trained model", description=TEST_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("run", type=Path, nargs="?", help="run directory (or a checkpoint file; 'pretrained': the bundled model)")
    e.add_argument("--sequences", type=int, default=200, help="test sequences (default 200)")
    e.add_argument("--seed", type=int, default=0, help="seed of the test velocities and textures (default 0)")
    e.add_argument("--textures", default="test", help="'test' (default, held out), 'low_texture' (the held-out "
                   "low-texture probe, rocket), 'train' or a folder")
    e.add_argument("--reset-each-sequence", action="store_true",
                   help="reset the controller before every sequence (each sequence a new scene) instead of once")
    e.add_argument("--hold-on-jumps", action="store_true",
                   help="diagnostic, not the paper's protocol: tell the controller when a frame pair spans an eye "
                        "reset or a texture change, and let it hold its command there (the difference is what those "
                        "pairs cost)")
    e.add_argument("--per-texture", action="store_true", help="also the MAE on each test texture")
    e.add_argument("--by-speed", action="store_true",
                   help="also where the error lies: the MAE, median and lead by the object's speed (five "
                        "bins per axis), and with and without an eye reset since the previous measurement")
    e.add_argument("--paper-strict", action="store_true",
                   help="test as the paper's protocol measures: the current actor weights (not their running "
                        "average) and the feature normaliser frozen")
    e.add_argument("--body", action="append", default=[], metavar="KEY=VALUE",
                   help="test in a changed body, e.g. --body pan_gain=-1 or --body focal_scale=2 (keys of "
                        "[body]; repeatable)")
    e.add_argument("--world", choices=("pursuit", "icub"),
                   help="the world to test in: the project's renderer (default: the run's) or the iCub's eye in "
                        "MuJoCo (pip install 'pursuit[icub]')")
    e.add_argument("--servo", action="store_true",
                   help="test the calibrated phase-correlation servo instead of a model (no RUN)")
    e.add_argument("--recalibrate", action="store_true", help="with --servo: calibrate it for the --body tested")
    e.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    e.add_argument("--snapshots", action="store_true",
                   help="test every snapshot of the run too: the learning curve (written to test_curve.csv)")
    e.add_argument("--no-sense", action="store_true",
                   help="leave out a slip sense the model file holds (pursuit calibrate): the policy's own changes")
    e.add_argument("--adapt", action="store_true",
                   help="the model calibrates its body while it works (Controller.load(path, adapt=True); the "
                        "model file needs a body sense: pursuit calibrate)")
    e.add_argument("--change-at", type=int, default=0, metavar="FRAME",
                   help="the --body holds from this frame of the test, before it the ideal body (default 0)")
    e.add_argument("--window", type=int, default=500, metavar="FRAMES",
                   help="with --change-at or --adapt: the error per window of this many frames (default 500)")
    c = sub.add_parser("calibrate", help="calibrate a trained model's slip sense from its own commands",
                       description=CALIBRATE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("run", type=Path, help="run directory (or a checkpoint file); the sense is written into it")
    c.add_argument("--sequences", type=int,
                   help="sequences of 20 frames watched (default: the run's sense.sequences, 300: ~6,000 frame pairs)")
    c.add_argument("--sigma", type=float,
                   help="jitter on each command, deg/s (default: sense.sigma, 2; it and --ridge chosen on the "
                        "training photographs)")
    c.add_argument("--ridge", type=float, help="the read-out's ridge penalty per change (default: sense.ridge, 1)")
    c.add_argument("--small", type=float,
                   help="the policy's changes up to this size (deg/s) come from the sense (default: sense.small, 2.5)")
    c.add_argument("--span", type=float, help="the largest sensed slip trusted, deg/s (default: sense.span, 3)")
    c.add_argument("--wide", type=float, help="the wider range also tried, deg/s, kept where it earns a better reward "
                                              "(default: sense.wide, 40; 0: not)")
    c.add_argument("--confidence", type=float, help="standard errors by which the wide range's reward must be "
                                                    "better to be kept (default: sense.confidence, 2)")
    c.add_argument("--seed", type=int, default=1, help="seed of the sequences watched (default 1)")
    c.add_argument("--body-only", action="store_true",
                   help="calibrate only the body sense that --adapt fits on (sense.body_*), keeping the slip sense")
    c.add_argument("--textures", help="'train', 'test' or a folder (default: the run's training textures)")
    r = sub.add_parser("reproduce", help="regenerate the paper's figures and check its claims",
                       description=REPRODUCE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--preset", default="quick", choices=("smoke", "quick", "paper", "body", "body-smoke", "beyond", "beyond-quick",
                                                       "beyond-smoke"),
                   help="lengths: quick (default, ~8 min on 2 cores), paper (1M iterations, 4 trials "
                        "to 1.5M: hours), smoke (seconds, a pipeline check); body: the self-calibration "
                        "tests (the body changed 7 ways after 1M iterations, to 1.2M, against a calibrated "
                        "servo: hours), body-smoke (its pipeline check); beyond: the table beyond the "
                        "paper (discrete / continuous policies, the eye's resets told or not, paper-strict "
                        "beside each, 4 trials x 1M, 1,000 test sequences: many hours), beyond-quick (the "
                        "same at 200,000 iterations), beyond-smoke (its pipeline check)")
    r.add_argument("--out", type=Path, help="output directory (default runs/reproduce-PRESET)")
    _dask_arguments(r)
    w = sub.add_parser("sweep", help="train and test a grid of configurations x seeds on Dask",
                       description=SWEEP_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    w.add_argument("spec", type=Path, help="sweep file (TOML: [sweep], then [grid] or [[point]])")
    w.add_argument("--out", type=Path, required=True, help="output directory")
    _dask_arguments(w)
    k = sub.add_parser("track", help="move a virtual eye driven by a trained model over a video",
                       description=TRACK_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    k.add_argument("video", type=Path, nargs="?", help="video file (anything OpenCV reads)")
    src = k.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", type=Path, help="run directory or checkpoint of the model ('pretrained': the bundled one)")
    src.add_argument("--servo", action="store_true", help="the calibrated servo instead of a model")
    k.add_argument("--out", type=Path, required=True, help="annotated video to write (MP4)")
    k.add_argument("--csv", type=Path, help="gaze per frame (default: OUT with .csv)")
    k.add_argument("--scale", type=float, default=1.0, help="resize the video's frames by this first")
    k.add_argument("--synthetic", action="store_true",
                   help="instead of VIDEO: write a video of a held-out photograph moving at known velocities "
                        "(the test protocol's) next to OUT, track it and print the tracking error")
    k.add_argument("--seed", type=int, default=0, help="with --synthetic: seed of the velocities (default 0)")
    b = sub.add_parser("pretrained", help="the bundled trained model: its provenance, or a copy of it",
                       description=PRETRAINED_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("--copy", type=Path, metavar="DIR", help="copy it and its provenance into the new run directory DIR")
    g = sub.add_parser("plot", help="draw a run's learning curves into DIR/training.png",
                       description="Draw the training MAE, the reconstruction errors and (after "
                       "'pursuit test DIR --snapshots') the test learning curve into DIR/training.png.")
    g.add_argument("run", type=Path, help="run directory")
    return p


def _dask_arguments(p) -> None:
    p.add_argument("--workers", type=int, help="runs trained at once on this machine: the worker processes of "
                   "a Dask LocalCluster (default: the CPU count, at most 4)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (e.g. tcp://head:8786) "
                   "instead of a LocalCluster; its workers must share OUT")


def _sweep(args) -> int:
    from .experiments.cluster import Interrupted, RunFailed
    from .experiments.sweep import sweep

    try:
        md = sweep(args.spec, args.out, args.workers, args.scheduler)
    except Interrupted as exc:
        print(f"pursuit sweep: {exc}", file=sys.stderr)
        return 130
    except RunFailed as exc:
        print(f"pursuit sweep: error: {exc}", file=sys.stderr)
        return 1
    print(md.read_text())
    print(f"results: {md}, {md.with_suffix('.csv')}, {md.parent / 'sweep.png'}")
    return 0


def _plot(args) -> int:
    from .figures import training_figure

    try:
        print(training_figure(args.run))
    except (FileNotFoundError, ValueError) as exc:
        raise ConfigError(f"cannot plot {args.run}: {exc}") from None
    return 0


def _reproduce(args) -> int:
    from .experiments.reproduce import Interrupted, RunFailed, reproduce

    try:
        report = reproduce(args.preset, args.out, args.workers, scheduler=args.scheduler)
    except Interrupted as exc:
        print(f"pursuit reproduce: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:        # during the analyses: what is finished is kept in OUT/results
        print("pursuit reproduce: interrupted; run the same command to continue where it stopped", file=sys.stderr)
        return 130
    except RunFailed as exc:
        print(f"pursuit reproduce: error: {exc}", file=sys.stderr)
        return 1
    print(f"report: {report} (and {report.with_suffix('.html')})")
    return 0


def _train(args) -> int:
    from .training.loop import parse_seeds, train, train_seeds

    start_from = None
    if args.start_from is not None:
        from .protocol.controller import resolve
        from .store import checkpoint

        if args.seeds is not None:
            raise ConfigError("--from branches one run: use --seed, not --seeds")
        start_from = resolve(args.start_from)
        parent = Config.from_saved(checkpoint.load(start_from)["config"])
    cfg = Config.from_toml(args.config) if args.config else (parent if start_from else Config())
    sets = list(args.overrides)
    if args.iterations is not None:
        sets.append(f"training.iterations={args.iterations}")
    if args.seed is not None:
        sets.append(f"training.seed={args.seed}")
    if args.textures is not None:
        sets.append(f"world.textures={json.dumps(str(args.textures))}")
    cfg = cfg.override(sets)
    if args.seeds is not None:
        results = train_seeds(cfg, parse_seeds(args.seeds), args.out, progress=not args.quiet)
    else:
        results = [train(cfg, args.out, progress=not args.quiet, start_from=start_from)]
    for res in results:
        print(f"{res.iterations:,} iterations in {res.seconds:.0f} s; training MAE pan {res.mae_pan:.2f} "
              f"tilt {res.mae_tilt:.2f} deg/s; run in {res.out}")
        if res.sense is not None:
            from .training.calibration import describe

            print(describe(res.sense))
    # interrupted (saved, resumable): not a success, so that `pursuit train ... && pursuit test ...` stops
    done = all(r.iterations >= cfg.training.iterations and not r.sense_stopped for r in results)
    return 0 if done else 130


def _test(args) -> int:
    from . import pretrained
    from .protocol.controller import Controller, resolve
    from .protocol.evaluation import evaluate
    from .store import checkpoint
    from .textures import load_set, set_names

    if args.sequences < 1:
        raise ConfigError(f"--sequences = {args.sequences} must be >= 1")
    if args.seed < 0:
        raise ConfigError(f"--seed = {args.seed} must be >= 0")
    if (args.run is None) != args.servo:
        raise ConfigError("give a RUN to test, or --servo (not both)")
    if args.recalibrate and not args.servo:
        raise ConfigError("--recalibrate is an option of --servo")
    if args.change_at < 0 or args.window < 1:
        raise ConfigError(f"--change-at = {args.change_at} must be >= 0 and --window = {args.window} >= 1")
    if args.change_at and not args.body:
        raise ConfigError("--change-at needs a --body to change to")
    if args.adapt and (args.servo or args.paper_strict or args.snapshots):
        raise ConfigError("--adapt is for a model's own test: not with --servo, --paper-strict or --snapshots")
    windowed = bool(args.adapt or args.change_at)
    body = Config().override([f"body.{b.removeprefix('body.')}" for b in args.body]).body if args.body else None
    textures = load_set(args.textures)
    names = set_names(args.textures)

    def test(path, trained=False):
        ctrl = Controller.load(path, paper_strict=args.paper_strict, adapt=args.adapt and trained)
        if args.no_sense:
            ctrl.sense = None
        print(f"testing {path} ({args.sequences} sequences)...", file=sys.stderr, flush=True)
        r = evaluate(ctrl, args.sequences, args.seed, textures, args.reset_each_sequence,
                     hold_on_jumps=args.hold_on_jumps, body=body, simulator=args.world, change_at=args.change_at)
        w = ctrl.config.world
        return {**r.summary(), "paper_strict": args.paper_strict, "slip_sense": ctrl.sense is not None,
                **({"adapt": ctrl.body_map.fitting, "body_map": ctrl.body_map.B.tolist(),
                    "zoom": ctrl.body_map.zoom}
                   if ctrl.body_map is not None else {}),
                **({"change_at": args.change_at, "windows": r.windows(args.window, args.change_at)} if trained and windowed else {}),
                **({"per_texture": r.per_texture(names)} if trained and args.per_texture else {}),
                **({"by_speed": r.by_speed((w.max_pan_speed, w.max_tilt_speed))}
                   if trained and args.by_speed else {})}

    if args.servo:
        from .protocol.servo import VisualServo

        servo = VisualServo(Config(), body if args.recalibrate else None)
        r = evaluate(servo, args.sequences, args.seed, textures, args.reset_each_sequence, body=body,
                     simulator=args.world)
        res = {**r.summary(), "calibrated_for": dataclasses.asdict(servo.calibration),
               "body": dataclasses.asdict(body or BodyConfig())}
        if args.json:
            print(json.dumps(res))
        else:
            print(f"test of the visual servo ({'recalibrated for the body tested' if args.recalibrate else 'calibrated for the ideal body'}): "
                  f"{args.sequences} sequences, seed {args.seed}, textures {args.textures}, body {' '.join(args.body) or 'ideal'}")
            print(f"{'MAE pan':>10}{'SD pan':>10}{'MAE tilt':>10}{'SD tilt':>10}   (deg/s)")
            print(f"{res['mae_pan']:>10.2f}{res['sd_pan']:>10.2f}{res['mae_tilt']:>10.2f}{res['sd_tilt']:>10.2f}")
        return 0
    model = resolve(args.run)
    run_dir = model.parent.parent if model.parent.name == "snapshots" else model.parent
    if args.snapshots and pretrained.is_bundled(model):
        raise ConfigError("--snapshots: the bundled model has no snapshots (and is read-only)")
    res = {"trained": test(model, trained=True)}
    if (run_dir / "initial.npz").exists() and not args.adapt:
        res["initial"] = test(run_dir / "initial.npz")
    if args.snapshots:
        rows = [(0, res.get("initial"))]
        for snap in sorted((run_dir / "snapshots").glob("model_*.npz")):
            rows.append((int(snap.stem.split("_")[1]), test(snap)))
        rows.append((int(checkpoint.load(model)["iteration"]), res["trained"]))
        rows = sorted({k: r for k, r in rows if r is not None}.items())
        with open(run_dir / "test_curve.csv", "w") as f:
            f.write("iteration,mae_pan,sd_pan,mae_tilt,sd_tilt\n")
            for k, r in rows:
                f.write(f"{k},{r['mae_pan']:.4f},{r['sd_pan']:.4f},{r['mae_tilt']:.4f},{r['sd_tilt']:.4f}\n")
        res["curve"] = [{"iteration": k, **r} for k, r in rows]
    if args.json:
        out = dict(res["trained"])
        for key in ("initial", "curve"):
            if key in res:
                out[key] = res[key]
        print(json.dumps(out))
    else:
        reset = "before every sequence" if args.reset_each_sequence else "once"
        print(f"test of {args.run}: {args.sequences} sequences, seed {args.seed}, textures {args.textures}, "
              f"controller reset {reset}" + ("; command held on the frame pairs across a jump (diagnostic)"
                                             if args.hold_on_jumps else "")
              + ("; paper-strict: current weights, normaliser frozen" if args.paper_strict else "")
              + ("; with its slip sense" if res["trained"]["slip_sense"] else "")
              + (f"; body {' '.join(args.body)}" if args.body else "")
              + (f" from frame {args.change_at}" if args.change_at else "")
              + ("; adapting to its body" if args.adapt else "")
              + (f"; world {args.world}" if args.world else ""))
        print(f"{'model':<10}{'MAE pan':>10}{'SD pan':>10}{'MAE tilt':>10}{'SD tilt':>10}   (deg/s)")
        for name in ("initial", "trained"):
            if name in res:
                r = res[name]
                print(f"{name:<10}{r['mae_pan']:>10.2f}{r['sd_pan']:>10.2f}{r['mae_tilt']:>10.2f}{r['sd_tilt']:>10.2f}")
        print(f"{'paper':<10}{2.6:>10.2f}{2.4:>10.2f}{2.2:>10.2f}{1.7:>10.2f}   (after 1M iterations)")
        if args.per_texture:
            print("\ntrained model per texture:")
            print(f"{'texture':<24}{'MAE pan':>10}{'MAE tilt':>10}{'n':>6}")
            for name, r in res["trained"]["per_texture"].items():
                print(f"{name:<24}{r['mae_pan']:>10.2f}{r['mae_tilt']:>10.2f}{r['measurements']:>6}")
        if args.by_speed:
            _print_by_speed(res["trained"]["by_speed"])
        if windowed:
            _print_windows(res["trained"])
        if "curve" in res:
            print(f"\nlearning curve ({run_dir / 'test_curve.csv'}):")
            print(f"{'iteration':>10}{'MAE pan':>10}{'MAE tilt':>10}")
            for r in res["curve"]:
                print(f"{r['iteration']:>10,}{r['mae_pan']:>10.2f}{r['mae_tilt']:>10.2f}")
    return 0


def _print_windows(res: dict) -> None:
    """The error per window of frames, the body's change marked, and the body map learned."""
    print(f"\nper window of frames{' (the body changes at frame ' + format(res['change_at'], ',') + ')' if res['change_at'] else ''}:")
    print(f"{'frames':>16}{'MAE pan':>10}{'MAE tilt':>10}{'n':>6}")
    for w in res["windows"]:
        mark = "  <- changed" if res["change_at"] and w["from"] <= res["change_at"] < w["to"] else ""
        print(f"{w['from']:>7,}-{w['to']:<8,}{w['mae_pan']:>10.2f}{w['mae_tilt']:>10.2f}{w['measurements']:>6}{mark}")
    if "body_map" in res:
        from .model.self_calibration import map_text

        print(f"body map in use at the end: {map_text(res['body_map'])} (eye velocity per command, "
              f"pan and tilt); zoom {res['zoom']:.2f} (the lens's magnification, undone in the frames it sees)")


def _calibrate(args) -> int:
    from .protocol.controller import resolve
    from .model.self_calibration import BodySense
    from .store import checkpoint
    from .training.calibration import calibrate_body_run, calibrate_run, describe, describe_body

    if args.seed < 0:
        raise ConfigError(f"--seed = {args.seed} >= 0 is required")
    options = {}                                        # unset: the run's [sense]
    for name, least, strict in (("sequences", 1, False), ("sigma", 0, False), ("ridge", 0, True),
                                ("small", 0, False), ("span", 0, True), ("wide", 0, False),
                                ("confidence", 0, False)):
        value = getattr(args, name)
        if value is None:
            continue
        if value < least or (strict and value == least):
            raise ConfigError(f"--{name} = {value} must be {'>' if strict else '>='} {least}")
        options[name] = value
    if args.body_only:
        if options:
            raise ConfigError(f"--body-only keeps the slip sense: not with --{', --'.join(options)}")
        body = calibrate_body_run(args.run, args.textures, sys.stderr, seed=args.seed)
        print(describe_body(body))
        print(f"wrote it into {resolve(args.run)}")
        return 0
    sense = calibrate_run(args.run, args.textures, sys.stderr, seed=args.seed, **options)
    print(describe(sense))
    body = checkpoint.load(resolve(args.run)).get("body_sense")
    if body is not None:
        print(describe_body(BodySense.from_state(body)))
    print(f"wrote it into {resolve(args.run)}")
    return 0


def _pretrained(args) -> int:
    from . import pretrained

    if args.copy is not None:
        path = pretrained.copy_to(args.copy)
        print(f"copied the bundled model into {path}")
        return 0
    p = pretrained.provenance()
    t = p["test"]
    print(f"the bundled model: {pretrained.model_file()} ({p['bytes'] / 1e6:.2f} MB)")
    print(f"  configuration {p['configuration']}, seed {p['seed']}, {p['iterations']:,} iterations, "
          f"with its slip sense; trained at commit {p['commit']}")
    print(f"  held-out protocol, {t['sequences']:,} sequences: MAE pan {t['mae_pan']:.2f}, tilt {t['mae_tilt']:.2f} deg/s "
          f"(SD {t['sd_pan']:.2f} / {t['sd_tilt']:.2f})")
    print(f"  trained by: {p['trained_by']}; packaged by: {p['command']}")
    return 0


def _print_by_speed(b: dict) -> None:
    def f(x, sign=""):
        return "" if x is None else format(x, f"{sign}.2f")

    print("\ntrained model by the object's speed (lead: the mean error along the motion, + ahead):")
    print(f"{'axis':<6}{'|v_obj| deg/s':>14}{'share':>8}{'MAE':>8}{'median':>8}{'lead':>8}{'MAE, no reset':>15}")
    for axis in ("pan", "tilt"):
        for r in b[axis]:
            print(f"{axis:<6}{r['from']:>6.0f} - {r['to']:<5.0f}{r['share']:>8.0%}{f(r.get('mae')):>8}"
                  f"{f(r.get('median')):>8}{f(r.get('lead'), '+'):>8}"
                  f"{f(r.get('mae_no_reset')):>15}")
    n = b["reset"]["measurements"] + b["no_reset"]["measurements"]
    print(f"measurements after an eye reset (since the previous one): {b['reset']['measurements'] / max(n, 1):.1%}, "
          f"MAE {f(b['reset']['mae_pan'])} / {f(b['reset']['mae_tilt'])}; "
          f"the others {f(b['no_reset']['mae_pan'])} / {f(b['no_reset']['mae_tilt'])}")


def _track(args) -> int:
    import numpy as np

    from .worlds.video import protocol_velocities, segment_errors, synthetic_video, track

    if (args.video is None) != args.synthetic:
        raise ConfigError("give a VIDEO to track, or --synthetic (not both)")
    if not args.scale > 0:
        raise ConfigError(f"--scale = {args.scale} must be > 0")
    if args.servo:
        from .protocol.servo import VisualServo

        ctrl = VisualServo()
    else:
        from .protocol.controller import Controller

        ctrl = Controller.load(args.run)
    csv_path = args.csv or args.out.with_suffix(".csv")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    video = args.video
    if args.synthetic:
        from .textures import TEST, load_set

        video = args.out.with_name(args.out.stem + "_source.mp4")
        velocities = protocol_velocities(seed=args.seed)
        truth = synthetic_video(video, load_set("test")[0], velocities, seconds_each=1.0)
        print(f"wrote {video}: the held-out photograph {TEST[0]} at {len(velocities)} velocities, 1 s each")
    result = track(video, ctrl, args.out, csv_path, args.scale, log=lambda m: print(m, file=sys.stderr))
    print(f"tracked {len(result.rows)} frames ({result.fps:g} fps, a model step every {result.frames_per_step}); "
          f"wrote {args.out} and {csv_path}")
    if args.synthetic:
        from .figures import tracking_figure
        from .worlds.video import read_frame

        e = segment_errors(result, truth, round(result.fps))
        print(f"tracking error before each velocity change ({len(e)}): MAE pan {e[:, 0].mean():.2f}, "
              f"tilt {e[:, 1].mean():.2f} deg/s; median {np.median(e[:, 0]):.2f} / {np.median(e[:, 1]):.2f}")
        n = min(len(truth), len(result.rows))
        times = np.array([r["time_s"] for r in result.rows[:n]])
        at = n // 3
        png = tracking_figure(read_frame(args.out, at), times[at], times, result.velocity[:n], truth[:n], e,
                              args.out.with_suffix(".png"))
        print(f"wrote {png}: a frame, and the eye's velocity against the object's")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"train": _train, "test": _test, "plot": _plot, "reproduce": _reproduce, "track": _track,
                "sweep": _sweep, "calibrate": _calibrate, "pretrained": _pretrained}[args.command](args)
    except (ConfigError, TextureError, CheckpointError, VideoError) as exc:
        print(f"pursuit {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except NumericalError as exc:
        print(f"pursuit {args.command}: numerical error: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
