"""``pursuit reproduce``: every result of the paper regenerated, beside the paper's numbers.

One command trains the runs the paper's figures need (or reuses those already in
the output directory), tests them, fits the bases, draws Figs. 5-11 (PNG and PDF)
and writes ``report.md`` and ``report.html``, where each of the paper's claims is
checked by a stated rule and marked as reproduced or not.

The runs (``DIR/runs/NAME``, each an ordinary run directory)::

    two_scale/seed{s}   the paper's model, one per trial s (seed 0 is the main model)
    fine/seed0          fine scale only (Fig. 8)
    coarse/seed0        coarse scale only (Fig. 8)
    rot30/seed{s}       branched from two_scale/seed{s} at the end of its training,
    rot90/seed{s}       the input images rotated by 30 (90) degrees, training
                        continued (Fig. 10, 11)

Interrupted (Ctrl-C, SIGTERM, a crash), the same command continues: runs resume
from their checkpoints and finished analyses (``DIR/results/``) are reused.
Several runs train at once in separate processes (``--workers``; each run's
result does not depend on it: the same config and seed give the same run).
"""

from __future__ import annotations

import base64
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import checkpoint
from .config import Config, ConfigError
from .figures import PAPER

ANGLES = (30, 90)               # the perturbations of §3.2.3, deg


@dataclass(frozen=True)
class Preset:
    """The lengths of one reproduction."""

    name: str
    iterations: int             # the nominal training (paper: 1M)
    perturbed_iterations: int   # where a perturbed run stops (paper: 1.5M)
    trials: int                 # seeds of the two-scale model and of each perturbation (paper: 4)
    sequences: int              # test sequences (paper: 200)
    curve_every: int            # snapshot interval of the Fig. 8 learning curves
    speeds: tuple = tuple(range(0, 41, 5))   # object speeds of Fig. 7, deg/s
    checkpoint_every: int = 50_000
    description: str = ""


PRESETS = {
    "smoke": Preset("smoke", 2_000, 3_000, 2, 6, 1_000, (0, 20, 40), 1_000,
                    "a smoke test of the whole pipeline (seconds of training; numbers meaningless)"),
    "quick": Preset("quick", 120_000, 180_000, 2, 60, 20_000, checkpoint_every=20_000,
                    description="every figure in about 8 minutes on 2 cores; short trainings, "
                                "so the errors stay well above the paper's"),
    "paper": Preset("paper", 1_000_000, 1_500_000, 4, 200, 100_000,
                    description="the paper's lengths: 1M iterations, 4 trials to 1.5M, 200 test sequences"),
}


@dataclass(frozen=True)
class RunSpec:
    """One training run of the reproduction."""

    name: str                                   # e.g. "two_scale/seed0"
    seed: int
    iterations: int
    overrides: tuple = ()                       # --set style "key=value" pairs
    parent: str | None = None                   # branched from this run's final model
    snapshot_every: int = 0

    def config(self, preset: Preset, threads: int) -> Config:
        sets = [f"training.seed={self.seed}", f"training.iterations={self.iterations}",
                f"training.snapshot_every={self.snapshot_every or preset.checkpoint_every}",
                f"training.checkpoint_every={preset.checkpoint_every}", f"training.threads={threads}",
                *self.overrides]
        return Config().override(sets)


def plan(preset: Preset) -> list[RunSpec]:
    """The runs a preset needs, parents before their branches."""
    runs = [RunSpec(f"two_scale/seed{s}", s, preset.iterations,
                    snapshot_every=preset.curve_every if s == 0 else 0) for s in range(preset.trials)]
    runs += [RunSpec(f"{scale}/seed0", 0, preset.iterations, (f'coding.scales="{scale}"',),
                     snapshot_every=preset.curve_every) for scale in ("fine", "coarse")]
    runs += [RunSpec(f"rot{a}/seed{s}", s, preset.perturbed_iterations, (f"world.rotation={a}",),
                     parent=f"two_scale/seed{s}") for a in ANGLES for s in range(preset.trials)]
    return runs


def run_dir(out: Path, name: str) -> Path:
    return out / "runs" / name


def _model_iteration(path: Path) -> int | None:
    """The iteration of a run's final model, or None if it has none (or an unreadable one)."""
    try:
        return int(checkpoint.load(path)["iteration"]) if path.is_file() else None
    except checkpoint.CheckpointError:
        return None


def _finished(out: Path, spec: RunSpec) -> bool:
    return _model_iteration(run_dir(out, spec.name) / "model.npz") == spec.iterations


# ------------------------------------------------------------------ training
def _train_child(out: str, spec: RunSpec, preset: Preset, threads: int) -> None:
    """A worker process: train one run (resuming it if it was started); exit 4 if interrupted."""
    from .model.agent import NumericalError
    from .textures import TextureError
    from .training import train

    out = Path(out)
    d = run_dir(out, spec.name)
    try:
        with _RunLock(d):
            cfg = spec.config(preset, threads)
            start = run_dir(out, spec.parent) / "model.npz" if spec.parent else None
            res = train(cfg, d, progress=False, start_from=start)
    except (ConfigError, TextureError, checkpoint.CheckpointError, NumericalError) as exc:
        print(f"pursuit reproduce: run {spec.name}: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(0 if res.iterations >= spec.iterations else 4)


class _RunLock:
    """``DIR/.lock`` holding the training process's pid, so that a second reproduction of
    the same directory (the first one's orphans, say) cannot train the same run at once.
    A lock whose process is gone is taken over."""

    def __init__(self, d: Path):
        self.path = d / ".lock"

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                try:
                    pid = int(self.path.read_text() or 0)
                    os.kill(pid, 0)
                except (ValueError, ProcessLookupError, FileNotFoundError):
                    self.path.unlink(missing_ok=True)        # stale: its process is gone
                    continue
                except PermissionError:
                    pass
                raise ConfigError(f"{self.path.parent} is being trained by process {pid}") from None
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            return self
        raise ConfigError(f"cannot lock {self.path.parent}")

    def __exit__(self, *exc):
        self.path.unlink(missing_ok=True)


def _start(spec: RunSpec, runs: list[RunSpec]) -> int:
    """The iteration a run starts from (a branch starts where its parent stopped)."""
    return next(p.iterations for p in runs if p.name == spec.parent) if spec.parent else 0


def _progress(out: Path, spec: RunSpec, start: int) -> int:
    """Iterations a run has trained itself so far (from the last row of its metrics)."""
    try:
        with open(run_dir(out, spec.name) / "metrics.csv") as f:
            k = int(f.readlines()[-1].split(",")[0])
    except (OSError, IndexError, ValueError):
        return 0
    return min(max(0, k - start), spec.iterations - start)


class Interrupted(RuntimeError):
    """The reproduction was interrupted; what was done is kept."""


class RunFailed(RuntimeError):
    """A training run of the reproduction failed (the message names it)."""


def train_runs(out: Path, preset: Preset, workers: int, log=print, timing: dict | None = None) -> dict:
    """Train every run of the plan that is not finished, ``workers`` at a time.

    ``timing`` (run name -> wall seconds spent training it, over all invocations) is
    updated as runs end, interrupted or not, and returned.
    """
    runs = plan(preset)
    todo = [s for s in runs if not _finished(out, s)]
    timing = {} if timing is None else timing
    if not todo:
        return timing
    threads = 2 if workers == 1 else 1
    start = {s.name: _start(s, runs) for s in runs}
    length = {s.name: s.iterations - start[s.name] for s in runs}
    total = sum(length.values())

    def trained() -> int:
        return sum(length[s.name] if s.name in done else _progress(out, s, start[s.name])
                   for s in runs)

    log(f"training {len(todo)} of {len(runs)} runs ({total:,} agent-iterations in all), {workers} at a time")
    ctx = mp.get_context("spawn")           # GNU OpenMP does not survive fork
    running: dict[str, tuple] = {}
    done = {s.name for s in runs if s not in todo}
    stop = False

    def on_signal(signum, frame):
        nonlocal stop
        stop = True
        for proc, _, _ in running.values():
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGTERM)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    t0 = last = time.perf_counter()
    start_done = trained()
    try:
        while (todo or running) and not (stop and not running):
            for spec in list(todo):
                if stop or len(running) >= workers:
                    break
                if spec.parent is None or spec.parent in done:
                    proc = ctx.Process(target=_train_child, args=(str(out), spec, preset, threads),
                                       name=spec.name)
                    proc.start()
                    running[spec.name] = (proc, spec, time.perf_counter())
                    todo.remove(spec)
                    log(f"  started {spec.name}")
            for name, (proc, spec, t_start) in list(running.items()):
                if proc.exitcode is None:
                    continue
                del running[name]
                timing[name] = timing.get(name, 0.0) + time.perf_counter() - t_start
                if proc.exitcode == 0:
                    done.add(name)
                    log(f"  finished {name} in {timing[name]:.0f} s")
                elif proc.exitcode == 4 or stop:
                    stop = True
                else:
                    for p, _, _ in running.values():
                        os.kill(p.pid, signal.SIGTERM)
                    for p, _, _ in running.values():
                        p.join()
                    raise RunFailed(f"training {name} failed (exit code {proc.exitcode}); see its "
                                    f"messages above; {run_dir(out, name)} keeps its last checkpoint")
            now = time.perf_counter()
            if now - last >= 30.0 and running:
                last = now
                k = trained()
                rate = (k - start_done) / max(now - t0, 1e-9)
                eta = (total - k) / rate if rate > 0 else math.inf
                eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "?"
                log(f"  {k:,}/{total:,} agent-iterations ({100 * k / total:.0f}%), {rate:.0f} it/s, "
                    f"ETA {eta_s}; running: {', '.join(running)}")
            time.sleep(0.5)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if stop:
        raise Interrupted("interrupted; run the same command to continue where it stopped")
    return timing


# ------------------------------------------------------------------ analyses
class Lab:
    """The tests and fits of a reproduction, each cached in ``DIR/results/`` under a key
    (the model's iteration and the preset's lengths), so that a rerun reuses them."""

    def __init__(self, out: Path, preset: Preset, log=print, workers: int = 1):
        self.out, self.preset, self.log = out, preset, log
        self.results = out / "results"
        self.results.mkdir(parents=True, exist_ok=True)
        self.workers = workers
        self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def _saved(self, name: str, key):
        """The saved result under ``key`` (already JSON-normalised), or None."""
        path = self.results / f"{name}.json"
        if path.exists():
            try:
                saved = json.loads(path.read_text())
                if saved.get("key") == key:
                    return saved
            except (OSError, ValueError):
                pass                                  # recompute a damaged or partial file
        return None

    def is_cached(self, name: str, key) -> bool:
        return self._saved(name, json.loads(json.dumps(key))) is not None

    def cached(self, name: str, key, compute):
        key = json.loads(json.dumps(key))             # tuples become lists, as when read back
        saved = self._saved(name, key)
        if saved is not None:
            return saved["value"]
        path = self.results / f"{name}.json"
        self.log(f"  {name}...")
        value = compute()
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps({"key": key, "value": value}))
        tmp.replace(path)
        return value

    def model(self, run: str, file: str = "model.npz") -> Path:
        return run_dir(self.out, run) / file

    def controller(self, path: Path):
        from .controller import Controller

        return Controller.load(path)

    def map(self, fn, *args) -> list:
        """``[fn(*a) for a in zip(*args)]``, in ``workers`` processes when there are several
        calls (each test and each fit is independent and deterministic)."""
        if self.workers <= 1 or len(args[0]) <= 1:
            return [fn(*a) for a in zip(*args)]
        if self._pool is None:
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"))
        return list(self._pool.map(fn, *args))

    def tests(self, jobs: list[tuple[Path, dict]]) -> list:
        """Test protocols ``(model, evaluate keywords)``, with the preset's sequences."""
        return self.map(_test_job, [str(p) for p, _ in jobs],
                        [{"sequences": self.preset.sequences, **kw} for _, kw in jobs])

    def key(self, *paths: Path, **extra) -> dict:
        from .textures import SETS

        return {"models": [[str(p.relative_to(self.out)), _model_iteration(p)] for p in paths],
                "sequences": self.preset.sequences, "sets": SETS, **extra}


_TEXTURES: dict = {}


def _texture_set(which: str) -> list[np.ndarray]:
    """A bundled texture set, loaded once per process."""
    if which not in _TEXTURES:
        from .textures import load_set

        _TEXTURES[which] = load_set(which)
    return _TEXTURES[which]


def _test_job(path: str, kw: dict):
    """One test protocol on one model, on the held-out textures (``kw["set"]``, default 'test')."""
    from .controller import Controller
    from .evaluation import evaluate
    from .engine.timing import single_threaded_libraries

    kw = dict(kw)
    textures = _texture_set(kw.pop("set", "test"))
    with single_threaded_libraries():
        return evaluate(Controller.load(path), textures=textures, seed=0, **kw)


def fig5_accuracy(lab: Lab) -> dict:
    """Test errors of the initial and the trained two-scale models (Fig. 5), every trial."""
    paths = [lab.model(f"two_scale/seed{s}") for s in range(lab.preset.trials)]
    initial = lab.model("two_scale/seed0", "initial.npz")

    def compute():
        from .textures import TEST

        n = len(paths)
        first, *rest = lab.tests([(p, {}) for p in (initial, *paths)] + [(p, {"set": "low_texture"}) for p in paths])
        trials, probe = rest[:n], rest[n:]
        return {"initial": first.summary(), "errors_initial": first.errors.tolist(),
                "trials": [t.summary() for t in trials], "errors_trained": trials[0].errors.tolist(),
                "per_texture": trials[0].per_texture(list(TEST)),
                "low_texture": [t.summary() for t in probe]}

    return lab.cached("fig5_accuracy", lab.key(initial, *paths), compute)


def fig6_examples(lab: Lab) -> dict:
    """Two constant-velocity test sequences (Fig. 6): anaglyphs at the start and the end, velocities."""
    from .evaluation import SEQUENCE, test_world
    from .textures import TEST
    from .model.world import gaze_angles

    path = lab.model("two_scale/seed0")
    # (test texture, object velocity deg/s, starting gaze deg): the gaze starts where the 20
    # iterations of pursuit will not reach an eye reset (25 deg pan, 15 tilt), as in the paper's figure
    cases = ((0, (15.0, 6.0), (-14.0, -5.0)), (1, (-20.0, -8.0), (18.0, 7.0)))

    def compute():
        ctrl = lab.controller(path)
        value, images = [], {}
        for n, (tex, velocity, gaze) in enumerate(cases):
            world = test_world(ctrl.config, [_texture_set("test")[tex]], 0, constant=True)
            world.eye[:] = gaze
            world.obj[:] = gaze_angles(*world.eye)         # the object where the eye looks
            world.obj_velocity = np.array(velocity)
            ctrl.reset()
            frames, eye, obj = [], [], []
            for _ in range(SEQUENCE):
                frame = world.frame()
                frames.append(frame)
                command = ctrl.step(frame)
                eye.append(world.eye_velocity.tolist())
                obj.append(world.obj_velocity.tolist())
                world.advance(command)
            images[f"start{n}"] = np.stack(frames[0:2])
            images[f"end{n}"] = np.stack(frames[-2:])
            value.append({"texture": TEST[tex], "eye": eye, "object": obj})
        np.savez_compressed(lab.results / "fig6_frames.npz", **images)
        return value

    if not (lab.results / "fig6_frames.npz").exists():          # the pictures go with the numbers
        (lab.results / "fig6_examples.json").unlink(missing_ok=True)
    return lab.cached("fig6_examples", lab.key(path, cases=cases), compute)


def fig7_speed(lab: Lab) -> dict:
    """Pan MAE against object speed, constant-velocity sequences (Fig. 7)."""
    path = lab.model("two_scale/seed0")

    def compute():
        res = lab.tests([(path, {"constant": True, "speed": float(s)}) for s in lab.preset.speeds])
        rows = []
        for s, r in zip(lab.preset.speeds, res):
            e = np.abs(r.errors[:, 0])
            rows.append({"speed": float(s), "mae": float(e.mean()), "sd": float(e.std())})
        return rows

    return lab.cached("fig7_speed", lab.key(path, speeds=list(lab.preset.speeds)), compute)


def fig8_scales(lab: Lab) -> dict:
    """Test MAE along training for the fine-only, coarse-only and two-scale models (Fig. 8)."""
    out = {}
    for model in ("fine", "coarse", "two_scale"):
        d = run_dir(lab.out, f"{model}/seed0")
        paths = [d / "initial.npz", *sorted((d / "snapshots").glob("model_*.npz")), d / "model.npz"]

        def compute(paths=paths):
            unique = {}
            for p in paths:
                unique.setdefault(_model_iteration(p), p)
            ks = sorted(unique)
            res = lab.tests([(unique[k], {"constant": True}) for k in ks])
            return [{"iteration": k, **{m: r.summary()[m] for m in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt")}}
                    for k, r in zip(ks, res)]

        out[model] = lab.cached(f"fig8_{model}", lab.key(*paths), compute)
    return out


def _policy_weights(path: Path) -> dict:
    """The actor weights and the feature layout of a model."""
    state = checkpoint.load(path)
    cfg = Config.from_dict(state["config"])
    ac = state["agent"]["ac"]
    sizes = {s: getattr(cfg.coding, s).n_bases for s in cfg.coding.active}
    return {"pan": np.asarray(ac["W_pan"]), "tilt": np.asarray(ac["W_tilt"]), "sizes": sizes, "cfg": cfg,
            "bases": {s: np.asarray(state["agent"]["coders"][s]["D"]) for s in cfg.coding.active}}


def fig9_weights(lab: Lab) -> dict:
    """Norm of each action's weight vector over the coarse and the fine features (Fig. 9)."""
    paths = [lab.model(f"two_scale/seed{s}") for s in range(lab.preset.trials)]

    def compute():
        value = {}
        for axis in ("pan", "tilt"):
            per_trial = []
            for p in paths:
                w = _policy_weights(p)
                n_coarse = w["sizes"]["coarse"]
                W = w[axis]
                per_trial.append({"coarse": np.linalg.norm(W[:, :n_coarse], axis=1).tolist(),
                                  "fine": np.linalg.norm(W[:, n_coarse:], axis=1).tolist()})
            cfg = w["cfg"].actor_critic
            value[axis] = {"actions": list(getattr(cfg, f"{axis}_actions")), "trials": per_trial}
        return value

    return lab.cached("fig9_weights", lab.key(*paths), compute)


def _curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return (np.array([int(r["iteration"]) for r in rows]), np.array([float(r["mae_pan"]) for r in rows]))


def _window(k: np.ndarray, lo: int, hi: int, last: bool = False) -> np.ndarray:
    """The rows with ``lo < k <= hi``; if there are none, the row nearest to that window
    (the last one before it with ``last``, else the first one after it)."""
    m = (k > lo) & (k <= hi)
    if not m.any():
        i = np.searchsorted(k, hi, side="right") - 1 if last else np.searchsorted(k, lo, side="right")
        m[min(max(i, 0), len(k) - 1)] = True
    return m


def fig10_perturbation(lab: Lab) -> dict:
    """Pan training MAE through the 30 and 90 degree rotations, mean and SD over trials (Fig. 10)."""
    p = lab.preset
    out = {}
    for angle in ANGLES:
        runs = [f"rot{angle}/seed{s}" for s in range(p.trials)]
        paths = [lab.model(r) for r in runs]

        def compute(runs=runs, paths=paths):
            curves = [_curve(run_dir(lab.out, r) / "metrics.csv") for r in runs]
            k = curves[0][0]
            for c in curves[1:]:
                k = np.intersect1d(k, c[0])
            mae = np.array([c[1][np.isin(c[0], k)] for c in curves])
            # windows of 10 % of the nominal training before the perturbation and at the end,
            # the first 20 % after it for the peak
            span = max(p.iterations // 10, 1)
            pre = mae[:, _window(k, p.iterations - span, p.iterations, last=True)].mean(axis=1)
            peak = mae[:, _window(k, p.iterations, p.iterations + 2 * span)].max(axis=1)
            final = mae[:, _window(k, p.perturbed_iterations - span, p.perturbed_iterations, last=True)].mean(axis=1)
            tests = [t.summary() for t in lab.tests([(q, {}) for q in paths])]
            return {"iteration": k.tolist(), "mean": mae.mean(0).tolist(), "sd": mae.std(0).tolist(),
                    "pre": pre.tolist(), "peak": peak.tolist(), "final": final.tolist(), "tests": tests}

        out[str(angle)] = lab.cached(f"fig10_rot{angle}", lab.key(*paths), compute)
    return out


def _orientations(path: Path) -> dict:
    from .gabor import fit_bases

    w = _policy_weights(path)
    orientation, explained, scale, norm = [], [], [], []
    n0 = 0
    for s, n in w["sizes"].items():
        side = getattr(w["cfg"].coding, s).patch
        fit = fit_bases(w["bases"][s], side)
        orientation += fit.orientation.tolist()
        explained += fit.explained.tolist()
        scale += [s] * n
        norm += np.linalg.norm(w["pan"][:, n0:n0 + n], axis=0).tolist()
        n0 += n
    norm = np.array(norm)
    return {"orientation": orientation, "explained": explained, "scale": scale,
            "norm": (norm / norm.max()).tolist()}


def _histogram(orientation, weights=None, width: float = 10.0) -> np.ndarray:
    edges = np.arange(-90.0, 90.0 + width, width)
    return np.histogram(np.asarray(orientation), edges, weights=weights)[0].astype(float)


def orientation_shift(nominal: dict, perturbed: dict, weighted: bool, width: float = 10.0) -> float:
    """The circular lag (deg, period 180) that best aligns the perturbed orientation
    histogram with the nominal one (pan weight norms as weights, or counts)."""
    a = _histogram(nominal["orientation"], nominal["norm"] if weighted else None, width)
    b = _histogram(perturbed["orientation"], perturbed["norm"] if weighted else None, width)
    a, b = a - a.mean(), b - b.mean()
    scores = [float(np.dot(np.roll(a, k), b)) for k in range(len(a))]
    from .gabor import wrap

    return float(wrap(width * int(np.argmax(scores))))


def fig11_orientations(lab: Lab) -> dict:
    """Gabor orientation of every basis against its pan weight norm, nominal and after
    each perturbation (Fig. 11), and the shift of the distributions."""
    models = {"nominal": lab.model("two_scale/seed0"), **{str(a): lab.model(f"rot{a}/seed0") for a in ANGLES}}
    missing = [n for n, p in models.items() if not lab.is_cached(f"fig11_{n}", lab.key(p))]
    fitted = dict(zip(missing, lab.map(_orientations, [models[n] for n in missing])))
    value = {name: lab.cached(f"fig11_{name}", lab.key(p), lambda name=name: fitted[name])
             for name, p in models.items()}
    shifts = {str(a): {"weights": orientation_shift(value["nominal"], value[str(a)], True),
                       "density": orientation_shift(value["nominal"], value[str(a)], False)}
              for a in ANGLES}
    return {"models": value, "shifts": shifts}


# ------------------------------------------------------------------ claims
@dataclass
class Claim:
    """One claim of the paper, the rule that checks it, and what we found."""

    text: str
    rule: str
    found: str
    reproduced: bool


def claims(r: dict, preset: Preset) -> list[Claim]:
    out = []
    trials = r["fig5"]["trials"]
    pan = float(np.mean([t["mae_pan"] for t in trials]))
    tilt = float(np.mean([t["mae_tilt"] for t in trials]))
    per = ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in trials)
    out.append(Claim("After training, the test MAE is about 2.6 deg/s pan and 2.2 deg/s tilt (§3.2.1).",
                     "mean test MAE over the trials <= 2.6 pan and <= 2.2 tilt",
                     f"{pan:.2f} / {tilt:.2f} deg/s (trials: {per}; initial "
                     f"{r['fig5']['initial']['mae_pan']:.2f} / {r['fig5']['initial']['mae_tilt']:.2f})",
                     pan <= PAPER["mae_pan"] and tilt <= PAPER["mae_tilt"]))

    final = {m: rows[-1]["mae_pan"] for m, rows in r["fig8"].items()}
    out.append(Claim("Two scales give a smaller final error than either scale alone (§3.2.2, Fig. 8).",
                     "final pan test MAE (constant-velocity sequences): two-scale < fine and < coarse",
                     f"two-scale {final['two_scale']:.2f}, fine {final['fine']:.2f}, coarse {final['coarse']:.2f} deg/s",
                     final["two_scale"] < min(final["fine"], final["coarse"])))

    rows = r["fig7"]
    low = [q["mae"] for q in rows if q["speed"] <= 10]
    base = float(np.mean(low)) if low else rows[0]["mae"]
    onset = next((q["speed"] for q in rows if q["mae"] > max(2 * base, base + 1.0)), None)
    out.append(Claim("The error starts to grow for object speeds around 20 deg/s (§3.2.1, Fig. 7).",
                     "the first speed whose pan MAE exceeds twice (and by 1 deg/s) the mean MAE at "
                     "speeds <= 10 deg/s lies in [15, 25] deg/s",
                     f"MAE {base:.2f} deg/s up to 10 deg/s; " +
                     (f"onset at {onset:g} deg/s" if onset is not None else "no onset up to "
                      f"{rows[-1]['speed']:g} deg/s"),
                     onset is not None and 15 <= onset <= 25))

    for angle, c in r["fig10"].items():
        pre, peak, fin = (float(np.mean(c[k])) for k in ("pre", "peak", "final"))
        out.append(Claim(f"After a {angle} deg rotation of the images the error rises, and training "
                         f"largely recovers from it (§3.2.3, Fig. 10).",
                         "pan training MAE (mean over trials): the peak in the first 20 % after the "
                         "perturbation exceeds 1.5x the level before it, and the level at the end has "
                         "undone more than half of the rise",
                         f"before {pre:.2f}, peak {peak:.2f}, end {fin:.2f} deg/s; test after: " +
                         ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in c["tests"]),
                         peak > 1.5 * pre and fin < pre + 0.5 * (peak - pre)))

    d = r["fig9"]["pan"]
    acts = np.abs(np.array(d["actions"]))
    share = np.mean([np.array(t["fine"]) / (np.array(t["fine"]) + np.array(t["coarse"])) for t in d["trials"]], 0)
    small, large = float(share[acts <= 4].mean()), float(share[acts >= 16].mean())
    out.append(Claim("Fine-scale bases are linked to the small actions, coarse-scale bases to the large "
                     "ones (§3.2.2, Fig. 9).",
                     "fine share of the pan weight norm, ||theta_fine|| / (||theta_fine|| + ||theta_coarse||): "
                     "larger for |a| <= 4 than for |a| >= 16 deg/s (mean over trials)",
                     f"fine share {small:.2f} for the small actions, {large:.2f} for the large ones",
                     small > large))

    nominal = r["fig11"]["models"]["nominal"]
    o, w = np.array(nominal["orientation"]), np.array(nominal["norm"])
    strong = float(np.mean(np.abs(o[w >= np.quantile(w, 0.9)]) <= 30))
    everyone = float(np.mean(np.abs(o) <= 30))
    out.append(Claim("Before the perturbation, pan is driven mostly by bases of vertical orientation "
                     "(0 deg) (§3.2.3, Fig. 11a).",
                     "among the 10 % of bases with the largest pan weights, the fraction within 30 deg "
                     "of vertical exceeds that of all bases",
                     f"{strong:.0%} of the strongest bases against {everyone:.0%} of all",
                     strong > everyone))
    from .gabor import wrap

    for angle, s in r["fig11"]["shifts"].items():
        off = abs(float(wrap(abs(s["weights"]) - float(angle))))
        out.append(Claim(f"After the {angle} deg rotation, the orientations that drive pan shift by about "
                         f"{angle} deg (§3.2.3, Fig. 11).",
                         "the circular lag that best aligns the weight-norm histograms (10 deg bins) is "
                         f"within 15 deg of {angle} (either sign)",
                         f"weights shifted by {s['weights']:+.0f} deg, the density of bases by "
                         f"{s['density']:+.0f} deg", off <= 15))
    return out


# ------------------------------------------------------------------ report
@dataclass
class Report:
    """Blocks rendered both as Markdown and as HTML with the figures inline."""

    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str):
        self.blocks.append(("h", level, text))

    def p(self, text: str):
        self.blocks.append(("p", text))

    def table(self, header: list, rows: list):
        self.blocks.append(("table", header, rows))

    def figure(self, png: Path, caption: str):
        self.blocks.append(("img", png, caption))

    def markdown(self, root: Path) -> str:
        lines = []
        for b in self.blocks:
            if b[0] == "h":
                lines += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                lines += [b[1], ""]
            elif b[0] == "table":
                lines += ["| " + " | ".join(b[1]) + " |", "|" + "---|" * len(b[1])]
                lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in b[2]] + [""]
            else:
                lines += [f"![{b[2]}]({b[1].relative_to(root)})", "", f"*{b[2]}*", ""]
        return "\n".join(lines)

    def html(self) -> str:
        from html import escape

        body = []
        for b in self.blocks:
            if b[0] == "h":
                body.append(f"<h{b[1]}>{escape(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                body.append(f"<p>{escape(b[1])}</p>")
            elif b[0] == "table":
                head = "".join(f"<th>{escape(str(c))}</th>" for c in b[1])
                rows = "".join("<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in row) + "</tr>" for row in b[2])
                body.append(f"<table><tr>{head}</tr>{rows}</table>")
            else:
                data = base64.b64encode(b[1].read_bytes()).decode()
                body.append(f'<figure><img src="data:image/png;base64,{data}" alt="{escape(b[2])}">'
                            f"<figcaption>{escape(b[2])}</figcaption></figure>")
        style = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;line-height:1.4}"
                 "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.2em .5em}"
                 "img{max-width:100%}figcaption{font-style:italic}")
        return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pursuit reproduce</title>"
                f"<style>{style}</style></head><body>{''.join(body)}</body></html>")


def _f2(x: float) -> str:
    return f"{x:.2f}"


def write_report(out: Path, preset: Preset, r: dict, figs: dict, state: dict) -> Path:
    from . import __version__, provenance

    rep = Report()
    rep.h(1, f"Teulière et al. 2015, reproduced: preset '{preset.name}'")
    rep.p(f"Preset '{preset.name}': {preset.description}. Nominal training {preset.iterations:,} iterations, "
          f"perturbed runs to {preset.perturbed_iterations:,}, {preset.trials} trials (seeds "
          f"{', '.join(str(s) for s in range(preset.trials))}), {preset.sequences} test sequences. "
          f"Wall time {state['wall_s'] / 60:.1f} min in all ({state['invocations']} invocation(s)) on "
          f"{os.cpu_count()} CPU(s) ({provenance.environment()['cpu']['model']}); pursuit {__version__}, "
          f"written {time.strftime('%Y-%m-%d %H:%M')}. Each run's environment.json names the machine and "
          f"package versions it was trained with.")
    cl = claims(r, preset)
    rep.h(2, f"Claims: {sum(c.reproduced for c in cl)} of {len(cl)} reproduced")
    rep.table(["claim", "rule", "found", "reproduced"],
              [[c.text, c.rule, c.found, "yes" if c.reproduced else "**no**"] for c in cl])

    f5 = r["fig5"]
    rep.h(2, "Fig. 5: test errors, initial and trained")
    rows = [["initial (seed 0)", *(_f2(f5["initial"][k]) for k in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt"))]]
    rows += [[f"trained, seed {s}", *(_f2(t[k]) for k in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt"))]
             for s, t in enumerate(f5["trials"])]
    rows += [["paper", *(_f2(PAPER[k]) for k in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt"))]]
    rep.table(["model", "MAE pan", "SD pan", "MAE tilt", "SD tilt"], rows)
    rep.p("Per held-out photograph (seed 0), pan/tilt MAE: " + "; ".join(
        f"{n} {v['mae_pan']:.2f}/{v['mae_tilt']:.2f}" for n, v in f5["per_texture"].items()) + " deg/s. "
        "The low-texture probe (rocket: a plain night sky and one thin rocket, outside the paper's "
        "premise of textured objects; not in the test set), same protocol, per trial: " + ", ".join(
        f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in f5["low_texture"]) + " deg/s.")
    rep.figure(figs["fig5"], "Fig. 5: distribution of the test velocity errors, initial and trained model (seed 0).")

    rep.h(2, "Fig. 6: two constant-velocity test sequences")
    rep.p("; ".join(f"{c['texture']}: object pan {c['object'][0][0]:+.0f} deg/s, eye pan "
                    f"{c['eye'][-1][0]:+.0f} deg/s at the end" for c in r["fig6"]) + ".")
    rep.figure(figs["fig6"], "Fig. 6: frames k-1 (red) and k (cyan) at the start and the end of a period of "
               "constant object velocity; object (red dots) and eye (blue crosses) pan velocity.")

    rep.h(2, "Fig. 7: error against object speed")
    rep.p("The paper sees the error grow from about 20 deg/s: 2 deg of shift between frames 100 ms apart, "
          "more than the 1.8 deg a fine-scale patch covers. Mind that 20 iterations at a constant 12.5 deg/s "
          "or more carry the eye past its 25 deg reset, whose frame pair cannot be encoded, so the curve "
          "measures the resets as well.")
    rep.table(["speed (deg/s)", *(f"{q['speed']:g}" for q in r["fig7"])],
              [["pan MAE", *(_f2(q["mae"]) for q in r["fig7"])], ["SD", *(_f2(q["sd"]) for q in r["fig7"])]])
    rep.figure(figs["fig7"], "Fig. 7: pan MAE of constant-velocity test sequences against the object speed; "
               "error bars one SD.")

    rep.h(2, "Fig. 8: one or two scales")
    by_k = {m: {q["iteration"]: q["mae_pan"] for q in rows} for m, rows in r["fig8"].items()}
    ks = sorted(set().union(*by_k.values()))
    rep.table(["iteration", *(m.replace("_", "-") for m in r["fig8"])],
              [[f"{k:,}", *(_f2(by_k[m][k]) if k in by_k[m] else "" for m in r["fig8"])] for k in ks])
    rep.figure(figs["fig8"], "Fig. 8: pan test MAE along training; error bars half the SD over sequences.")

    rep.h(2, "Fig. 9: weights of each action over the coarse and the fine features")
    d = r["fig9"]["pan"]
    rep.table(["pan action", *(f"{a:g}" for a in d["actions"])],
              [[scale, *(_f2(x) for x in np.mean([t[scale] for t in d["trials"]], 0))] for scale in ("coarse", "fine")])
    rep.figure(figs["fig9"], "Fig. 9: norm of each pan action's weight vector over the coarse and the fine "
               "features, mean over trials.")

    rep.h(2, "Fig. 10: perturbations")
    rep.table(["rotation", "before", "peak after", "end", "test after (pan/tilt)"],
              [[f"{a} deg", _f2(np.mean(c["pre"])), _f2(np.mean(c["peak"])), _f2(np.mean(c["final"])),
                ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in c["tests"])]
               for a, c in r["fig10"].items()])
    rep.figure(figs["fig10"], "Fig. 10: pan training MAE (windows of 1000 measurements) with the input images "
               "rotated from the end of the nominal training on; mean and SD over trials.")

    rep.h(2, "Fig. 11: orientations of the bases that drive pan")
    sh = r["fig11"]["shifts"]
    rep.p("Shift of the pan weight distribution against the nominal model: " + "; ".join(
        f"{a} deg rotation: weights {s['weights']:+.0f} deg, density of bases {s['density']:+.0f} deg"
        for a, s in sh.items()) + ". Mean fraction of each basis explained by its Gabor fit: " + ", ".join(
        f"{n} {np.mean(m['explained']):.2f}" for n, m in r["fig11"]["models"].items()) + ".")
    rep.figure(figs["fig11"], "Fig. 11: pan weight norm of each basis (circles: green coarse, blue fine) "
               "against its Gabor orientation; red: mean over 30 deg bins; grey: density of bases.")

    rep.h(2, "Runs")
    rows = []
    for spec in plan(preset):
        secs = state["training_s"].get(spec.name)
        rows.append([spec.name, f"{spec.iterations:,}", spec.parent or "", " ".join(spec.overrides),
                     f"{secs:.0f}" if secs is not None else "(earlier)"])
    rep.table(["run", "iterations", "branched from", "settings", "training s"], rows)
    (out / "report.md").write_text(rep.markdown(out))
    (out / "report.html").write_text(rep.html())
    return out / "report.md"


# ------------------------------------------------------------------ the command
def reproduce(preset_name: str = "quick", out: str | Path | None = None, workers: int | None = None,
              log=print) -> Path:
    """Train what is missing, analyse, draw and report; returns the path of ``report.md``."""
    from . import figures

    if preset_name not in PRESETS:
        raise ConfigError(f"--preset {preset_name!r} is not one of {', '.join(PRESETS)}")
    preset = PRESETS[preset_name]
    out = Path(out or f"runs/reproduce-{preset_name}")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a directory")
    if workers is None:
        workers = max(1, min(os.cpu_count() or 1, 4))
    if workers < 1:
        raise ConfigError(f"--workers = {workers} must be >= 1")
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "reproduce.json"
    state = {"preset": preset_name, "wall_s": 0.0, "invocations": 0, "training_s": {}}
    if state_path.exists():
        try:
            state = json.loads(state_path.read_text())
        except ValueError:
            raise ConfigError(f"{state_path} is damaged; remove it to start the bookkeeping again "
                              f"(the runs are kept)") from None
        if state.get("preset") != preset_name:
            raise ConfigError(f"{out} holds a reproduction with preset {state.get('preset')!r}; "
                              f"use another --out for preset {preset_name!r}")
    state["invocations"] += 1
    t0 = time.perf_counter()

    def save_state():
        state["wall_s"] += time.perf_counter() - save_state.t
        save_state.t = time.perf_counter()
        tmp = state_path.with_name(state_path.name + ".tmp")
        tmp.write_text(json.dumps(state, indent=1))
        tmp.replace(state_path)

    save_state.t = t0
    log(f"pursuit reproduce, preset '{preset_name}' ({preset.description}), in {out}")
    try:
        train_runs(out, preset, workers, log, state["training_s"])
        log("analysing")
        lab = Lab(out, preset, log, workers)
        try:
            r = {"fig5": fig5_accuracy(lab), "fig6": fig6_examples(lab), "fig7": fig7_speed(lab),
                 "fig8": fig8_scales(lab), "fig9": fig9_weights(lab), "fig10": fig10_perturbation(lab),
                 "fig11": fig11_orientations(lab)}
        finally:
            lab.close()
    finally:
        save_state()
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    with np.load(lab.results / "fig6_frames.npz") as frames:
        figs = {"fig5": figures.fig5_histograms(r["fig5"], fig_dir),
                "fig6": figures.fig6_examples(r["fig6"], dict(frames), fig_dir),
                "fig7": figures.fig7_speed(r["fig7"], fig_dir), "fig8": figures.fig8_scales(r["fig8"], fig_dir),
                "fig9": figures.fig9_weights(r["fig9"], fig_dir),
                "fig10": figures.fig10_perturbation(r["fig10"], preset, fig_dir),
                "fig11": figures.fig11_orientations(r["fig11"], fig_dir)}
    save_state()
    return write_report(out, preset, r, figs, state)
