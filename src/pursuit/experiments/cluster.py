"""Many training runs at once, on Dask: one machine's cores or a cluster's.

``pursuit reproduce`` and ``pursuit sweep`` hand their runs to :func:`run_jobs`,
which submits each as a Dask task: by default to a ``distributed.LocalCluster``
on this machine (one worker process per run trained at once), or to an existing
scheduler (``--scheduler tcp://HOST:8786``: a ``dask-jobqueue`` SLURM or PBS
cluster, workstations running ``dask worker``). Every worker must see the output
directory at the same path: a shared file system.

A task trains one run directory with :func:`pursuit.training.train`, in a child
process of its worker, so what holds for a run holds for a task: a finished run
is reused, a started one resumes from its checkpoint. A worker that dies mid-run
(killed, out of memory, its node lost) is replaced by Dask and its task retried;
the orphaned training notices within a second, saves and exits, and the retry
resumes from the run's last checkpoint: the run ends identical to an
uninterrupted one. Ctrl-C or SIGTERM on the submitting process sets a Dask
``Event`` that every task polls: each run saves its state and stops, resumable
by the same command.

:class:`RunLock` keeps two processes (two sweeps of one directory, a retry and
the training it replaces) from training one run at once.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..config import Config, ConfigError
from ..training.progress import StopOnSignal, eta

STOP_POLL_S = 1.0               # how often a task asks whether the submitter was interrupted

# A LocalCluster's workers, set for the work they do in their own thread (the analyses'
# tests; training runs in a child process, see _train_task): every wake-up of a worker's
# event loop takes the GIL from that thread between its kernels, and Dask's 20 ms tick,
# 100 ms memory and 500 ms system monitors and 10 ms statistical profiler made a run
# trained in the worker's thread 1-18 % slower than in a plain process
# (benchmarks/bench_dask.py). No OMP_NUM_THREADS / OPENBLAS_NUM_THREADS = 1 is set before a
# worker starts: a run limits its own threads (threadpoolctl, training.threads), as
# pursuit train does.
WORKER_CONFIG = {"distributed.admin.tick.interval": "1s", "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s", "distributed.worker.profile.enabled": False,
                 "distributed.nanny.pre-spawn-environ": {}}


class RunLock:
    """``DIR/.lock`` naming the host and process that train the run, refreshed while it is
    held (a lease). A lock is taken over when its process is gone (same host) or when
    it has not been refreshed for :attr:`LEASE` seconds (another host that died)."""

    LEASE = 120.0

    def __init__(self, d: Path, wait: float = 0.0):
        self.path = Path(d) / ".lock"
        self.wait = wait                    # seconds to wait for a live holder to let go
        self._done = threading.Event()

    def _stale(self) -> tuple[bool, str]:
        try:
            age = time.time() - self.path.stat().st_mtime
            host, pid = self.path.read_text().split()
        except FileNotFoundError:
            return True, "?"                     # let go meanwhile
        except (OSError, ValueError):            # being written now, or its writer died half-way
            return age > 5.0, "a process taking the lock"
        holder = f"process {pid} on {host}"
        if age > self.LEASE:
            return True, holder
        if host == socket.gethostname():
            try:
                os.kill(int(pid), 0)
            except ProcessLookupError:
                return True, holder
            except (PermissionError, ValueError):
                pass
        return False, holder

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        deadline = time.monotonic() + self.wait
        while True:
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                stale, holder = self._stale()
                if stale:
                    self.path.unlink(missing_ok=True)
                    continue
                if time.monotonic() < deadline:
                    time.sleep(0.2)
                    continue
                raise ConfigError(f"{self.path.parent} is being trained by {holder}") from None
            os.write(fd, f"{socket.gethostname()} {os.getpid()}".encode())
            os.close(fd)
            threading.Thread(target=self._refresh, daemon=True).start()
            return self

    def _refresh(self) -> None:
        while not self._done.wait(self.LEASE / 4):
            with contextlib.suppress(OSError):
                os.utime(self.path)

    def __exit__(self, *exc):
        self._done.set()
        self.path.unlink(missing_ok=True)


@dataclass
class Job:
    """One run to train: its directory, configuration and (for a branch) the job it
    continues from. ``after`` is called on the worker with the finished run's directory
    (a test, say) and its result is returned with the job's."""

    name: str
    out: Path
    cfg: Config
    start: int = 0                          # the iteration it starts from (a branch: its parent's end)
    parent: str | None = None
    start_from: Path | None = None          # the parent's final model
    after: Callable | None = None
    seconds: float = field(default=0.0)     # training wall time so far, over every invocation

    @property
    def finished(self) -> bool:
        """Its run holds its final model, with its slip sense where [sense] asks for one (a run
        reused, not trained again; one whose calibration was stopped is opened again for it)."""
        from ..training.loop import complete

        return complete(self.out, self.cfg)

    @property
    def length(self) -> int:
        return self.cfg.training.iterations - self.start

    def trained(self) -> int:
        """Iterations trained so far, read from the run's metrics (the submitter's view of a
        worker's progress, through the shared file system)."""
        try:
            with open(self.out / "metrics.csv") as f:
                k = int(f.readlines()[-1].split(",")[0])
        except (OSError, IndexError, ValueError):
            return 0
        return min(max(0, k - self.start), self.length)


def _unfinished(job: Job, seconds: float = 0.0) -> dict:
    """The result of a task that stopped before its run (and its test) was complete."""
    return {"name": job.name, "iterations": 0, "seconds": seconds, "finished": False, "after": None}


def _train_task(job: Job, stop_event: str, _parent=None) -> dict:
    """On a worker: train (or resume) one run in a child process, stopping it when the
    submitter says so; then ``job.after``. ``_parent`` (the parent's result) only orders a
    branch after its parent.

    The run trains in a process of its own (:func:`_child`), not in the worker's thread: the
    worker's event loop (heartbeats, monitors, the profiler) would take the GIL from the
    training loop between its kernels (docs/sweeps.md), and a
    crash of compiled code ends the child, not the worker."""
    from distributed import Event

    if _parent is not None and not _parent["finished"]:     # the parent was interrupted
        return _unfinished(job)
    if job.finished:                                        # finished before: reused
        return {"name": job.name, "iterations": job.cfg.training.iterations, "seconds": 0.0,
                "finished": True, "reused": True,
                "after": job.after(job.out) if job.after else None}
    event = Event(stop_event)
    read, write = os.pipe()
    proc = subprocess.Popen([sys.executable, "-c", f"from pursuit.experiments.cluster import _child; _child({write})"],
                            stdin=subprocess.PIPE, pass_fds=(write,))
    os.close(write)
    with os.fdopen(read, "rb") as answer:
        proc.stdin.write(pickle.dumps(job))
        proc.stdin.close()
        stopping = False
        while proc.poll() is None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(STOP_POLL_S)
            if not stopping and proc.poll() is None and event.is_set():
                proc.send_signal(signal.SIGTERM)            # the run saves its state and stops
                stopping = True
        data = answer.read()
    if stopping and (proc.returncode != 0 or not data):     # stopped during its test, say: not a failure
        return _unfinished(job)
    if proc.returncode != 0 or not data:
        raise RuntimeError(f"the training process of {job.name} ended with status {proc.returncode}"
                           + (f" ({signal.Signals(-proc.returncode).name})" if proc.returncode < 0 else ""))
    result = pickle.loads(data)
    if "error" in result:
        raise result["error"]
    return result


def _child(fd: int) -> None:
    """The training process of one task: the job from stdin, the result (or the error) to
    ``fd``. It holds the run's lock, and stops (saved) if its worker dies, so that a retry
    never trains the run beside it."""
    from ..training.loop import train

    job = pickle.loads(sys.stdin.buffer.read())
    parent, last = os.getppid(), [0.0]

    def orphaned() -> bool:
        now = time.monotonic()
        if now - last[0] < STOP_POLL_S:
            return False
        last[0] = now
        return os.getppid() != parent

    res = None
    try:
        with RunLock(job.out, wait=RunLock.LEASE):
            res = train(job.cfg, job.out, progress=False, start_from=job.start_from, stop=orphaned)
            finished = res.iterations >= job.cfg.training.iterations and not res.sense_stopped
            extra = job.after(job.out) if finished and job.after and not orphaned() else None
        result = {"name": job.name, "iterations": res.iterations, "seconds": res.seconds,
                  "finished": finished, "after": extra, "resumed_from": res.resumed_from}
    except KeyboardInterrupt:               # Ctrl-C reached the process group during the test
        result = _unfinished(job, res.seconds if res is not None else 0.0)
    except Exception as exc:                # the worker raises it: the task fails with it
        result = {"error": exc}
    with os.fdopen(fd, "wb") as f:
        f.write(pickle.dumps(result))


class Interrupted(RuntimeError):
    """The runs were interrupted; what was done is kept."""


class RunFailed(RuntimeError):
    """A run failed (the message names it)."""


@contextlib.contextmanager
def client(scheduler: str | None = None, workers: int | None = None, log=print):
    """A Dask client: connected to ``scheduler``, else to a LocalCluster of ``workers``
    single-threaded worker processes (default: the CPU count, at most 4), whose dashboard
    address is logged."""
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as c:
            log(f"Dask scheduler {scheduler}: {len(c.scheduler_info()['workers'])} workers, "
                f"dashboard {c.dashboard_link}")
            yield c
        return
    if workers is None:
        workers = max(1, min(os.cpu_count() or 1, 4))
    if workers < 1:
        raise ConfigError(f"--workers = {workers} must be >= 1")
    import dask

    with dask.config.set(WORKER_CONFIG), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                         dashboard_address=":0", silence_logs=logging.ERROR) as cluster, Client(cluster) as c:
        log(f"Dask LocalCluster: {workers} workers, dashboard {c.dashboard_link}")
        yield c


def threads_per_run(c) -> int:
    """Threads each run's kernels use: a LocalCluster's cores shared between its workers
    (as ``pursuit train`` uses two threads on two cores); one on a remote cluster,
    whose workers' own slots are its parallelism."""
    from distributed import LocalCluster

    if isinstance(getattr(c, "cluster", None), LocalCluster):
        n = len(c.scheduler_info()["workers"])
        return 2 if n == 1 and (os.cpu_count() or 1) >= 2 else 1
    return 1


def run_jobs(c, jobs: list[Job], log=print, every_s: float = 30.0) -> dict[str, dict]:
    """Train every job on the client's workers, branches after their parents; one progress
    line every ``every_s`` seconds (runs done, agent-iterations per second over all workers,
    ETA). Returns each job's result by name; each job's ``seconds`` grows by its time.
    Interrupted (SIGINT/SIGTERM): every run saves its state, then :class:`Interrupted`."""
    from distributed import Event, as_completed

    if not jobs:
        return {}
    stop_event = f"pursuit-stop-{uuid.uuid4().hex}"
    event = Event(stop_event, client=c)
    by_name = {j.name: j for j in jobs}
    total = sum(j.length for j in jobs)
    results: dict[str, dict] = {}
    futures = {}
    for j in jobs:                          # parents come first in every plan; a parent not
        parent = futures.get(j.parent)      # among the jobs is finished: nothing to wait for
        futures[j.name] = c.submit(_train_task, j, stop_event, parent, key=f"train-{j.name}-{uuid.uuid4().hex[:8]}",
                                   pure=False)
    names = {f.key: n for n, f in futures.items()}
    log(f"training {len(jobs)} runs ({total:,} agent-iterations in all) on "
        f"{len(c.scheduler_info()['workers'])} Dask workers")

    def trained() -> int:
        return sum(by_name[n].length if n in results else by_name[n].trained() for n in by_name)

    t0 = last = time.perf_counter()
    done_before = trained()
    failed = None
    with StopOnSignal(event.set) as signals:
        pending = as_completed(list(futures.values()), with_results=False)
        while not pending.is_empty():
            for fut in pending.next_batch(block=False) if pending.has_ready() else ():
                name = names[fut.key]
                if fut.status == "error":
                    failed = failed or (name, fut.exception())
                    event.set()
                    continue
                if fut.status == "cancelled":
                    continue
                r = fut.result()
                by_name[name].seconds += r["seconds"]
                if r["finished"]:
                    results[name] = r
                    resumed = r.get("resumed_from", 0) > by_name[name].start
                    log(f"  reused {name} (finished before)" if r.get("reused") else
                        f"  finished {name} in {by_name[name].seconds:.0f} s"
                        + (f" (resumed from iteration {r['resumed_from']:,})" if resumed else ""))
            now = time.perf_counter()
            if now - last >= every_s and not pending.is_empty():
                last = now
                k = trained()
                rate = (k - done_before) / max(now - t0, 1e-9)
                log(f"  {len(results)}/{len(jobs)} runs done, {k:,}/{total:,} agent-iterations "
                    f"({100 * k / max(total, 1):.0f}%), {rate:.0f} agent-it/s, "
                    f"ETA {eta((total - k) / rate if rate > 0 else math.inf)}")
            time.sleep(0.2)
        stopped = signals.stop
    if failed:
        name, exc = failed
        raise RunFailed(f"run {name} failed: {exc}; {by_name[name].out} keeps its last checkpoint") from exc
    if stopped or len(results) < len(jobs):
        raise Interrupted("interrupted; run the same command to continue where it stopped")
    return results

