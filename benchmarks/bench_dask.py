"""What running a training run as a Dask task costs, against a plain process, in one run.

    python benchmarks/bench_dask.py [--iterations 30000] [--workers 2]

Trains ``--workers`` runs side by side (default configuration, ``training.threads = 1``,
seeds 0, 1, ...), as ``pursuit sweep`` and ``pursuit reproduce`` do, three ways:

- **processes**: a ``multiprocessing`` pool of spawned processes (what ``pursuit
  reproduce`` used before Dask; the reference);
- **pursuit on Dask**: the runs submitted through :func:`pursuit.experiments.cluster.run_jobs`, as a
  sweep does (each task trains its run in a child process; the polling, the stop event
  and the run lock included), on a LocalCluster under :data:`pursuit.experiments.cluster.WORKER_CONFIG`;
- **in the worker's thread**: each run trained by the task itself, on a LocalCluster as
  Dask makes it (why pursuit does not).

Each way first trains a short warm-up (numba's cache loaded, pages touched), then the
timed runs; prints each run's seconds and the slowdown against the processes. The
machine should be otherwise idle.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def train_one(out: str, seed: int, iterations: int) -> float:
    from pursuit.config import Config
    from pursuit.training import train

    cfg = Config().override([f"training.iterations={iterations}", f"training.seed={seed}",
                             "training.threads=1", "training.snapshot_every=0",
                             f"training.checkpoint_every={iterations}"])
    t = time.perf_counter()
    train(cfg, out, progress=False)
    return time.perf_counter() - t


def _dask_runs(conf: dict, tag: str, root: Path, n: int, iterations: int) -> list[float]:
    """The runs as pursuit submits them (:func:`pursuit.experiments.cluster.run_jobs`), on a LocalCluster
    made under ``conf``; seconds of each run as its training measured it."""
    import dask
    from distributed import Client, LocalCluster

    from pursuit.experiments.cluster import Job, run_jobs
    from pursuit.config import Config

    def jobs(k, its):
        return [Job(f"{tag}{k}{s}", root / f"{tag}{k}{s}",
                    Config().override([f"training.iterations={its}", f"training.seed={s}", "training.threads=1",
                                       "training.snapshot_every=0", f"training.checkpoint_every={its}"]))
                for s in range(n)]

    with dask.config.set(conf), LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             dashboard_address=None) as cl, Client(cl) as c:
        run_jobs(c, jobs("warm", 300), log=lambda *a: None)
        timed = jobs("", iterations)
        t = time.perf_counter()
        run_jobs(c, timed, log=lambda *a: None)
        wall = time.perf_counter() - t
    return [j.seconds for j in timed], wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=30_000)
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    from distributed import Client, LocalCluster

    from pursuit.experiments.cluster import WORKER_CONFIG

    root = Path(tempfile.mkdtemp(prefix="bench_dask_"))
    n = a.workers

    def args(tag):
        return [(str(root / f"{tag}{s}"), s, a.iterations) for s in range(n)]

    def warm(tag):
        return [(str(root / f"{tag}_warm{s}"), s, 300) for s in range(n)]

    rows = {}
    try:
        with mp.get_context("spawn").Pool(n) as pool:
            pool.starmap(train_one, warm("p"))
            t = time.perf_counter()
            rows["processes (reference)"] = pool.starmap(train_one, args("p")), time.perf_counter() - t
        rows["pursuit on Dask"] = _dask_runs(WORKER_CONFIG, "d", root, n, a.iterations)
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as c:
            c.gather([c.submit(train_one, *w, pure=False) for w in warm("x")])
            t = time.perf_counter()
            rows["in the worker's thread"] = (c.gather([c.submit(train_one, *w, pure=False) for w in args("x")]),
                                              time.perf_counter() - t)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    ref, ref_wall = rows["processes (reference)"]
    ref = statistics.mean(ref)
    print(f"{n} runs of {a.iterations:,} iterations side by side, one thread each; training seconds of each "
          f"run, and the batch's wall time from submission to the last result (process starts included)")
    width = max(len(k) for k in rows) + 2
    print(f"{'':<{width}}{'training s per run':>22}{'vs processes':>14}{'batch wall s':>14}{'vs processes':>14}")
    for label, (t, wall) in rows.items():
        print(f"{label:<{width}}{', '.join(f'{x:.1f}' for x in t):>22}{statistics.mean(t) / ref:>13.3f}x"
              f"{wall:>14.1f}{wall / ref_wall:>13.3f}x")


if __name__ == "__main__":
    main()
