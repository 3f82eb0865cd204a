"""Training the runs of a plan, ``workers`` at a time, one process each; interrupted, resumable."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys
import time
from pathlib import Path

from .. import checkpoint
from ..config import ConfigError
from ..progress import StopOnSignal, eta
from .plan import Preset, RunSpec, _finished, plan, run_dir


def _train_child(out: str, spec: RunSpec, preset: Preset, threads: int) -> None:
    """A worker process: train one run (resuming it if it was started); exit 4 if interrupted."""
    from ..model.agent import NumericalError
    from ..textures import TextureError
    from ..training import train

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

    def forward() -> None:                  # each run saves its state and stops
        for proc, _, _ in running.values():
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGTERM)

    t0 = last = time.perf_counter()
    start_done = trained()
    with StopOnSignal(forward) as signals:
        stop = False
        while (todo or running) and not (stop and not running):
            stop = stop or signals.stop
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
                log(f"  {k:,}/{total:,} agent-iterations ({100 * k / total:.0f}%), {rate:.0f} it/s, "
                    f"ETA {eta((total - k) / rate if rate > 0 else math.inf)}; running: {', '.join(running)}")
            time.sleep(0.5)
        stop = stop or signals.stop
    if stop:
        raise Interrupted("interrupted; run the same command to continue where it stopped")
    return timing
