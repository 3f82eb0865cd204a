"""The online training loop (paper §3.1): world -> retina -> coders -> agent -> world.

Everything is updated at every iteration. A run directory holds::

    config.toml      the resolved configuration
    environment.json the CPU, BLAS and package versions that trained it (provenance)
    metrics.csv      one row every ``training.metrics_every`` iterations
    initial.npz      the model before training (for the "initial model" test)
    checkpoint.npz   the latest full training state (resume point)
    snapshots/       the model every ``training.snapshot_every`` iterations (learning curves)
    model.npz        the final model

``train(cfg, out)`` on a directory that already holds ``checkpoint.npz`` resumes
it; the resumed run equals the uninterrupted one, bit for bit, for the same
configuration and seed on the same machine and package versions (every generator
state is in the checkpoint; :mod:`provenance` says what is bit for bit where).

Metrics (paper §3.2): the absolute velocity error ``|v_eye - v_obj|`` per axis is
measured at the last iteration before each object velocity change; ``mae_pan``
and ``mae_tilt`` are the mean over the last ``mae_window`` (1000) measurements.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..build import build_agent, build_world, check
from ..config import Config, ConfigError, differences
from ..engine.timing import single_threaded_libraries
from ..model import schedule
from ..model.agent import NumericalError
from ..store import checkpoint, provenance
from ..textures import load_set
from .progress import Progress, StopOnSignal

METRICS = ("iteration", "mae_pan", "mae_tilt", "reward", "it_per_s")   # and error_<scale> per active scale


def metrics_columns(cfg: Config) -> tuple[str, ...]:
    """The columns of ``metrics.csv``: :data:`METRICS` with the mean normalised error of each
    active scale (``coding.active``) before ``it_per_s``."""
    return METRICS[:-1] + tuple(f"error_{s}" for s in cfg.coding.active) + METRICS[-1:]


def seeds(seed: int) -> tuple[np.random.Generator, np.random.SeedSequence]:
    """The run's generators, derived from one seed in a fixed order: (world, agent)."""
    world_seq, agent_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(world_seq), agent_seq


@dataclass
class TrainResult:
    """What :func:`train` did."""

    out: Path
    iterations: int
    seconds: float
    mae_pan: float
    mae_tilt: float
    resumed_from: int
    sense: object = None        # the slip sense calibrated by this call ([sense]; a SlipSense)
    sense_stopped: bool = False  # the training complete, its calibration was stopped: none in model.npz


class Trainer:
    """The training state of one run: world, agent, metric windows."""

    def __init__(self, cfg: Config, textures: list[np.ndarray] | None = None):
        self.cfg = cfg
        world_rng, agent_seed = seeds(cfg.training.seed)
        textures = textures if textures is not None else load_set(cfg.world.textures)
        self.world = build_world(cfg, textures, world_rng)
        self.agent = build_agent(cfg, agent_seed, cfg.training.threads)
        w = cfg.training.mae_window
        self.errors = (deque(maxlen=w), deque(maxlen=w))   # |v_eye - v_obj| per axis
        self._reset_interval()
        # the compiled engine renders frame k+1 during step k (World.move); the plain model
        # renders each frame when it is due (model.loop)
        side = self.agent.window
        self._frames = ([np.empty((side, side), np.float32) for _ in range(2)]
                        if hasattr(self.world, "window_job") else None)
        self._window = None                                # frame k, when rendered ahead
        self.body_map = None         # training.adapt: the body map between the agent's commands and its motors
        self.carried = {}            # training.adapt: the body sense, as in the state it was loaded from
        self._block = None           # [schedule]: the block of iterations whose rates the agent holds

    def adapting(self, state: dict, source) -> None:
        """``training.adapt``: the agent adapts to its body as it trains, through the body map
        its model's body sense fits (:class:`pursuit.model.self_calibration.BodyMap`), started
        from what ``state`` learned of the body (if anything). The body sense of ``state`` (a
        model file's, read from ``source``) is kept in every state this trainer saves."""
        from ..model.self_calibration import BodyMap, BodySense
        from ..protocol.controller import read_body_map, read_readout

        if "body_sense" not in state:
            raise ConfigError(f"training.adapt needs a body sense to adapt with, and {source} holds none: branch "
                              f"from a model that has one (pursuit calibrate MODEL --body-only)")
        sense = read_readout(Path(source), state, "body_sense", BodySense.from_state, self.agent)
        # the map's shape from the pixels: the exploration's command changes bias the read-out's
        # (fitted on the greedy policy's), the pixels' shift is linear in the slip (docs/body.md)
        self.body_map = BodyMap(sense, self.agent.limits, shape="pixels")
        read_body_map(Path(source), state, self.body_map)
        # the body sense goes on; the slip sense is fitted anew when the run completes, through the map,
        # on the features as training leaves them
        self.carried = {"body_sense": state["body_sense"]}
        self._frames = None                                # it sees the whole frame, rendered when due

    def _reset_interval(self) -> None:
        self.acc = {"reward": 0.0, **{s: 0.0 for s in self.cfg.coding.active}, "n": 0}

    @property
    def iteration(self) -> int:
        return self.world.k

    def mae(self) -> tuple[float, float]:
        return tuple(float(np.mean(e)) if e else math.nan for e in self.errors)

    def step(self) -> None:
        """One training iteration: the body of :func:`pursuit.model.loop` (the world's frame, the
        agent's step, the world advanced by its command) with the metrics; on the compiled
        engine with the next frame rendered during the agent's step (:meth:`_step_ahead`)."""
        world, timer = self.world, getattr(self.agent, "timer", None)
        if timer:
            timer.start()
        k = world.k
        if self.cfg.schedule.start and k // schedule.BLOCK != self._block:
            self._block = k // schedule.BLOCK
            schedule.anneal(self.agent, self.cfg, schedule.factor(self.cfg, k))
        if world.measuring:                            # |v_eye - v_obj| of frame k (paper §3.2)
            err = np.abs(world.error)
            self.errors[0].append(float(err[0]))
            self.errors[1].append(float(err[1]))
        try:
            if self.body_map is not None:
                info = self._step_adapting()
            elif self._frames is not None:
                info = self._step_ahead()
            else:
                cmd, info = self.agent.step(world.window(self.agent.window), learn=True,
                                            eye_reset=world.recentred)
                world.advance(cmd)
        except NumericalError as exc:
            raise NumericalError(f"{exc} at iteration {k:,}") from None
        if info.reward is not None:
            a = self.acc
            a["reward"] += info.reward
            for s, e in info.errors.items():
                a[s] += e
            a["n"] += 1
        if timer:
            timer.lap("bookkeeping")

    def _step_ahead(self):
        """The same iteration with frame ``k+1`` rendered during the agent's step: the world
        moves to frame ``k+1`` before the agent has chosen its command (the command sets
        ``v(k+1)``, which frame ``k+1`` does not depend on: :meth:`World.move`), the agent
        renders it beside its coding, and the command then steers the eye. The same run as
        rendering each frame when it is due: bit for bit in one thread; in two the renderer
        runs inlined in the parallel kernel, another compilation, so to rounding."""
        world, timer = self.world, self.agent.timer
        window = self._window
        if window is None:
            window = world.window(self.agent.window)
            if timer:
                timer.lap("render")
        recentred = world.recentred                    # between frames k-1 and k: before the move
        world.move()
        self._frames.reverse()                         # never the buffer of the window in use
        job = world.window_job(self.agent.window, self._frames[0])
        if timer:
            timer.lap("bookkeeping")
        cmd, info = self.agent.step(window, learn=True, eye_reset=recentred, render=job)
        world.steer(cmd)
        self._window = job[-1]
        return info

    def _step_adapting(self):
        """The iteration of ``training.adapt``: the agent sees the whole frame through the body
        map's zoom and its command goes to the motors through the map, as a controller that
        adapts does at test (:meth:`pursuit.protocol.controller.ModelController.step`), while
        it learns."""
        from ..model.slip_sense import odd_features

        world, agent = self.world, self.agent
        window = self.body_map.see(world.frame(), agent.window)
        recentred = world.recentred
        v, info = agent.step(window, learn=True, eye_reset=recentred)
        D = odd_features(agent, info.features) if info.actions is not None else None
        world.advance(self.body_map.step(D, bool(recentred or info.jump), v))
        return info

    def metrics_row(self, rate: float) -> dict:
        a, n = self.acc, max(self.acc["n"], 1)
        mae = self.mae()
        row = {"iteration": self.iteration, "mae_pan": mae[0], "mae_tilt": mae[1], "reward": a["reward"] / n,
               **{f"error_{s}": a[s] / n for s in self.cfg.coding.active}, "it_per_s": rate}
        self._reset_interval()
        return row

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        return {"iteration": self.iteration, "config": self.cfg.to_dict(),
                "world": self.world.state_dict(), "agent": self.agent.state_dict(),
                "errors": [np.array(e) for e in self.errors], "acc": dict(self.acc), **self.carried,
                **({"body_map": self.body_map.state_dict()} if self.body_map is not None else {})}

    def load_state_dict(self, s: dict) -> None:
        self.world.load_state_dict(s["world"])
        self.agent.load_state_dict(s["agent"])
        self._window = None                            # rendered from the loaded world when due
        w = self.cfg.training.mae_window
        self.errors = tuple(deque((float(x) for x in e), maxlen=w) for e in s["errors"])
        self._reset_interval()
        self.acc.update(s["acc"])          # a checkpoint from before every scale was summed: 0 for the others


def _read_metrics(path: Path, upto: int) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if int(r["iteration"]) <= upto]


def _write_metrics(path: Path, rows: list[dict], columns: tuple[str, ...]) -> None:
    """``rows`` into ``path`` at once (a reader never sees half a file); a column a row lacks
    (read from a file of fewer columns) is left empty."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


# what a resumed run may change: run length, logging, the engine's ways (threads, how the Gram
# matrix is kept: the same model to rounding) and the slip sense calibrated after the training
_RESUMABLE = ("sense.", "coding.gram_update", "training.iterations", "training.checkpoint_every",
              "training.snapshot_every", "training.threads", "training.engine")


def _model_differences(saved: dict, cfg: Config) -> list[str]:
    """The keys in which a checkpoint's config and ``cfg`` differ, beyond :data:`_RESUMABLE`."""
    return [k for k in differences(Config.from_saved(saved), cfg) if not k.startswith(_RESUMABLE)]


def train(cfg: Config, out: str | Path, progress: bool = True,
          textures: list[np.ndarray] | None = None, start_from: str | Path | None = None,
          stop: Callable[[], bool] | None = None) -> TrainResult:
    """Train (or resume) the run in ``out`` up to ``cfg.training.iterations`` iterations.

    ``start_from`` (a checkpoint file) branches a new run from another run's full
    training state, under a configuration that may differ from it (the perturbations
    of paper §3.2.3: ``world.rotation`` switched on after 1M iterations, training
    continued). The branch's ``initial.npz`` is that state, and its ``metrics.csv``
    starts with the parent's rows up to it, so its curves show before and after.
    A directory that already holds a checkpoint resumes it and ignores ``start_from``.
    ``stop``, asked after every iteration, ends the run early as SIGINT does (saved,
    resumable): how a Dask task hears that its sweep was interrupted (:mod:`.cluster`).

    BLAS and OpenCV run single-threaded (:func:`timing.single_threaded_libraries`).
    """
    check(cfg)                                     # before anything is written
    with single_threaded_libraries():
        return _train(cfg, out, progress, textures, start_from, stop)


def _resume_state(out: Path) -> dict | None:
    """The newest readable checkpoint of a run: ``checkpoint.npz``, else the one it replaced."""
    path = out / "checkpoint.npz"
    candidates = [p for p in (path, checkpoint.previous(path)) if p.exists()]
    errors = []
    for p in candidates:
        try:
            state = checkpoint.load(p)
        except checkpoint.CheckpointError as exc:
            errors.append(str(exc))
            print(f"warning: {exc}; trying the previous checkpoint", file=sys.stderr)
            continue
        if p != path:
            # set the damaged file aside (kept for inspection), so that the next checkpoint does
            # not push it over the good previous one
            if path.exists():
                os.replace(path, path.with_name("checkpoint.damaged.npz"))
            print(f"resuming from {p}", file=sys.stderr)
        return state
    if errors:
        raise checkpoint.CheckpointError(f"no readable checkpoint in {out}: " + "; ".join(errors))
    return None


def check_finite(trainer: Trainer) -> None:
    """NumericalError naming the first non-finite quantity of the model."""
    k = trainer.iteration
    agent = trainer.agent
    for name, coder in agent.coders.items():
        G = getattr(coder, "G", None)              # the plain coder keeps one only if it lags (coding.gram_every)
        kept = (("bases", coder.D),) + ((("Gram matrix", G),) if G is not None else ())
        for label, a in kept:
            if not np.all(np.isfinite(a)):
                raise NumericalError(f"non-finite {label} of the {name} scale at iteration {k:,}")
    if not np.all(np.isfinite(agent.ac.v)) or not np.isfinite(agent.ac.J):
        raise NumericalError(f"non-finite critic weights at iteration {k:,}")
    for axis, policy in zip(("pan", "tilt"), agent.ac.policies):
        if not all(np.all(np.isfinite(value)) for value in policy.state_dict().values()):
            raise NumericalError(f"non-finite {axis} actor weights at iteration {k:,}")


def _branch_state(start_from: Path, cfg: Config) -> dict:
    """The training state to branch from, with the new configuration's model checked compatible."""
    state = checkpoint.load(start_from)
    parent = Config.from_saved(state["config"])
    for section in ("camera", "coding", "actor_critic"):
        if getattr(parent, section) != getattr(cfg, section):
            raise ConfigError(f"cannot branch from {start_from}: its [{section}] differs from this configuration's")
    if state["iteration"] > cfg.training.iterations:
        raise ConfigError(f"cannot branch from {start_from}: it is at iteration {state['iteration']:,}, "
                          f"beyond training.iterations = {cfg.training.iterations:,}")
    return state


class Run:
    """One run directory in training: its :class:`Trainer`, metrics, checkpoints and snapshots.

    Opening a run sets the directory up: a new run writes ``initial.npz``; a
    directory that holds a checkpoint resumes it (``start_from`` is then ignored);
    otherwise ``start_from`` branches from another run's state (:func:`train`).
    :meth:`step` is one iteration with its bookkeeping; :meth:`finish` writes the
    final state.
    """

    def __init__(self, cfg: Config, out: str | Path, textures: list[np.ndarray] | None = None,
                 start_from: str | Path | None = None):
        self.cfg = cfg
        self.out = out = Path(out)
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out} is a file, not a run directory")
        out.mkdir(parents=True, exist_ok=True)
        self.trainer = trainer = Trainer(cfg, textures)
        self.ckpt_path, self.metrics_path = out / "checkpoint.npz", out / "metrics.csv"
        self.resumed_from = 0
        state = _resume_state(out)
        if state is not None:
            differ = _model_differences(state["config"], cfg)
            if differ:
                raise ConfigError(f"{out} holds a run with another configuration ({', '.join(differ)} "
                                  f"differ); use another --out or the run's values (see {out / 'config.toml'})")
            trainer.load_state_dict(state)
            if cfg.training.adapt:
                trainer.adapting(state, self.ckpt_path)
            self.resumed_from = trainer.iteration
            self.rows = _read_metrics(self.metrics_path, self.resumed_from)
        elif start_from is not None:
            start_from = Path(start_from)
            branch = _branch_state(start_from, cfg)
            trainer.load_state_dict(branch)
            if cfg.training.adapt:
                trainer.adapting(branch, start_from)
            self.resumed_from = trainer.iteration
            branch["config"] = cfg.to_dict()
            checkpoint.save(out / "initial.npz", branch)
            parent_dir = start_from.parent.parent if start_from.parent.name == "snapshots" else start_from.parent
            self.rows = _read_metrics(parent_dir / "metrics.csv", self.resumed_from)
            _write_metrics(self.metrics_path, self.rows, metrics_columns(self.cfg))
        else:
            if cfg.training.adapt:
                raise ConfigError("training.adapt needs the body sense of a trained model: branch from one "
                                  "(pursuit train --from RUN)")
            checkpoint.save(out / "initial.npz", trainer.state_dict())
            self.rows = []
        (out / "config.toml").write_text(cfg.to_toml())
        provenance.warn_if_changed(out, provenance.record(
            out, trainer.iteration, resumed=state is not None, branched_from=start_from if state is None else None))
        self.total = cfg.training.iterations
        self.saved_at = trainer.iteration if state is not None else -1   # iteration of checkpoint.npz
        self.t0 = self.t_row = time.perf_counter()
        self.k_row = trainer.iteration

    @property
    def done(self) -> bool:
        return self.trainer.iteration >= self.total

    def _save(self, checkpoint_due: bool, others: list[Path]) -> None:
        """Check and build the state once; write the checkpoint (keeping the one it replaces)
        and every other file from it."""
        if not (checkpoint_due or others):
            return
        check_finite(self.trainer)
        state = self.trainer.state_dict()
        if checkpoint_due:
            checkpoint.save(self.ckpt_path, state, keep_previous=True)
            self.saved_at = self.trainer.iteration
        for path in others:
            checkpoint.save(path, state)

    def step(self) -> None:
        """One training iteration, then the metrics row, snapshot and checkpoint that fall due."""
        trainer, tr, out = self.trainer, self.cfg.training, self.out
        trainer.step()
        k = trainer.iteration
        if k % tr.metrics_every == 0:
            now = time.perf_counter()
            self.rows.append(trainer.metrics_row((k - self.k_row) / max(now - self.t_row, 1e-9)))
            self.t_row, self.k_row = now, k
            _write_metrics(self.metrics_path, self.rows, metrics_columns(self.cfg))
        snapshots = []
        if tr.snapshot_every and k % tr.snapshot_every == 0:
            (out / "snapshots").mkdir(exist_ok=True)
            snapshots.append(out / "snapshots" / f"model_{k:09d}.npz")
        self._save(k % tr.checkpoint_every == 0, snapshots)

    def finish(self) -> TrainResult:
        """Write the final state: the checkpoint (unless the last step has just written it, which
        would replace the previous good one with a copy of itself) and, if the run is complete,
        ``model.npz``."""
        model = self.out / "model.npz"
        # a completed run opened again keeps its model file (and the slip sense calibrated into it)
        fresh = self.trainer.iteration != self.resumed_from or not model.exists()
        self._save(self.trainer.iteration != self.saved_at, [model] if self.done and fresh else [])
        mae = self.trainer.mae()
        return TrainResult(self.out, self.trainer.iteration, time.perf_counter() - self.t0, mae[0], mae[1],
                           self.resumed_from)


def complete(out: str | Path, cfg: Config) -> bool:
    """The run in ``out`` holds its final model, with its slip sense where ``[sense]`` asks for one."""
    try:
        state = checkpoint.load(Path(out) / "model.npz")
    except checkpoint.CheckpointError:                  # none yet, or unreadable: train it
        return False
    return int(state["iteration"]) == cfg.training.iterations and (not cfg.sense.calibrate or "sense" in state)


def _sense(result: TrainResult, cfg: Config, textures, progress: bool, stop=None) -> TrainResult:
    """A completed run's slip sense (``[sense]``, :func:`pursuit.training.calibration.calibrate_run`): calibrated
    once into ``model.npz``, unless that file holds one already. SIGINT/SIGTERM stop it; the
    model is then kept without it, and the same command calibrates it."""
    model = result.out / "model.npz"
    if not (cfg.sense.calibrate and result.iterations >= cfg.training.iterations and model.exists()) \
            or "sense" in checkpoint.load(model):
        return result
    from .calibration import calibrate_run

    # trained adapting, the slip sense is fitted through the body map the run learned; the body sense
    # it branched with is kept: fitted anew in the changed body, it would read the change as the norm
    keep_body = {"body": False} if cfg.training.adapt else {}
    with StopOnSignal() as signals:
        sense = calibrate_run(model, textures, sys.stderr if progress else None,
                              lambda: signals.stop or (stop is not None and stop()), **keep_body)
    if sense is None:
        print(f"interrupted while calibrating the slip sense of {result.out}: the model is kept without one; "
              f"run the same command (or pursuit calibrate {result.out}) to calibrate it", file=sys.stderr)
        return dataclasses.replace(result, sense_stopped=True)
    return dataclasses.replace(result, sense=sense)


def _numerical(exc: NumericalError, out: Path) -> NumericalError:
    return NumericalError(f"{exc}; training stopped, the last good checkpoint in {out} is kept")


def _train(cfg, out, progress, textures, start_from=None, stop=None) -> TrainResult:
    run = Run(cfg, out, textures, start_from)
    bar = Progress(run.total, run.resumed_from) if progress else None
    with StopOnSignal() as signals:
        try:
            while not run.done and not signals.stop and not (stop is not None and stop()):
                run.step()
                if bar:
                    bar(run.trainer.iteration, run.trainer.mae)
            result = run.finish()
        except NumericalError as exc:
            raise _numerical(exc, run.out) from None
    if bar:
        bar(run.trainer.iteration, run.trainer.mae, force=True)
    if not run.done:
        print(f"interrupted at iteration {result.iterations:,}; run the same command to resume", file=sys.stderr)
        return result
    return _sense(result, cfg, textures, progress, stop)


def parse_seeds(text: str) -> list[int]:
    """``"0-3"`` -> ``[0, 1, 2, 3]``; ``"0,2,5-6"`` -> ``[0, 2, 5, 6]`` (each seed once, in order)."""
    import re

    seeds: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(\d+)(?:-(\d+))?\s*", part)
        first, last = (int(m[1]), int(m[2] or m[1])) if m else (0, -1)
        if last < first:
            raise ConfigError(f"--seeds {text!r}: expected seeds >= 0 such as 0-3 or 0,2,5")
        seeds += [s for s in range(first, last + 1) if s not in seeds]
    return seeds


def train_seeds(cfg: Config, seeds: list[int], out: str | Path, workers: int | None = None,
                progress: bool = True, textures: list[np.ndarray] | None = None) -> list[TrainResult]:
    """Train (or resume) one run per seed in one process: ``out/seed<S>``, each the same run,
    bit for bit, as ``train`` with that seed and ``training.threads = 1`` would give (the same
    kernels; against two threads, to rounding: :mod:`provenance`).

    ``workers`` threads (default: one per core, at most one per seed) each step their share
    of the runs in turn, one iteration at a time, with one thread per run inside
    (``training.threads = 1``): the compiled kernels release the GIL, so the threads run
    on the cores at once, and the Python between the kernels takes turns
    (docs/performance.md compares it with one run in two threads). Progress
    reports agent-iterations per second over all runs. SIGINT/SIGTERM stop every run after
    its current iteration, saved and resumable.
    """
    if not seeds:
        raise ConfigError("--seeds: no seed given")
    check(cfg)
    if workers is not None and workers < 1:
        raise ConfigError(f"workers = {workers} must be >= 1")
    workers = min(len(seeds), workers or os.cpu_count() or 1)
    out = Path(out)
    if textures is None:
        textures = load_set(cfg.world.textures)            # loaded once, shared read-only
    with single_threaded_libraries():
        runs = [Run(cfg.override([f"training.seed={s}", "training.threads=1"]), out / f"seed{s}", textures)
                for s in seeds]
        results = _train_many(runs, workers, progress)
        if not all(r.iterations >= cfg.training.iterations for r in results):
            return results
        stopped = False
        for i, r in enumerate(results):        # one at a time; a signal stops the rest as well
            results[i] = r = _sense(r, cfg, textures, progress, stop=lambda: stopped)
            stopped = stopped or r.sense_stopped
        return results


def _train_many(runs: list[Run], workers: int, progress: bool) -> list[TrainResult]:
    import threading

    failures: list[tuple[Run, BaseException]] = []
    bar = Progress(sum(r.total for r in runs), sum(r.trainer.iteration for r in runs),
                   unit="agent-it/s") if progress else None

    def count() -> int:
        return sum(r.trainer.iteration for r in runs)

    def mae() -> tuple[float, float]:
        """The mean over the runs of their current MAE, per axis."""
        values = np.array([r.trainer.mae() for r in runs])
        return tuple(float(np.mean(v[np.isfinite(v)])) if np.isfinite(v).any() else math.nan for v in values.T)

    with StopOnSignal() as signals:
        def work(group: list[Run]) -> None:
            active = [r for r in group if not r.done]
            while active and not (signals.stop or failures):
                for r in active:
                    try:
                        r.step()
                    except BaseException as exc:      # the other threads stop after their iteration
                        failures.append((r, exc))
                        return
                active = [r for r in active if not r.done]

        threads = [threading.Thread(target=work, args=(runs[i::workers],), daemon=True) for i in range(workers)]
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            time.sleep(0.2)
            if bar:
                bar(count(), mae)
        failed = [r for r, _ in failures]
        # every healthy run keeps what it has learned; a failed one keeps its last good checkpoint
        results = [r.finish() for r in runs if r not in failed]
    if failures:
        run, exc = failures[0]
        if isinstance(exc, NumericalError):
            raise _numerical(exc, run.out) from None
        raise exc
    if bar:
        bar(count(), mae, force=True)
    if not all(r.done for r in runs):
        print(f"interrupted at {count():,} agent-iterations; run the same command to resume", file=sys.stderr)
    return results
