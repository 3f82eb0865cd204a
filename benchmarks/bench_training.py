"""Training throughput: the fast iteration against the plain NumPy reference, in one run.

    python benchmarks/bench_training.py [--iterations 3000] [--reference-iterations 200] [--set KEY=VALUE ...]

Prints it/s of the full training iteration (default configuration, bundled
training textures; with the two scales in two threads, the default, and in
one), agent-iterations/s of several seeds trained at once in one process as
``pursuit train --seeds`` does (one thread per core, each stepping its runs,
one thread inside each), the time per stage (one thread), the rate of the plain
model (``training.engine = "plain"``: pursuit.model as written, NumPy renderer,
textbook matching pursuit, dense basis step), their ratio, the flops of one
iteration against the GEMM rate measured in the same run, and the peak memory.
"""

from __future__ import annotations

import argparse
import os
import resource
import threading
import time

import numpy as np

from pursuit.config import Config
from pursuit.textures import load_set
from pursuit.engine.timing import StageTimer, single_threaded_libraries
from pursuit.training import Trainer


def rate(trainer: Trainer, n: int, warmup: int, parts: int = 1) -> tuple[float, float, float]:
    """Iterations per second of the real loop (no stage timer): ``(median, lowest, highest)``
    over ``parts`` consecutive chunks of ``n / parts`` iterations (a shared host's bursts of
    load move a single measurement)."""
    for _ in range(warmup):
        trainer.step()
    chunk = max(n // parts, 1)
    rates = []
    for _ in range(parts):
        t0 = time.perf_counter()
        for _ in range(chunk):
            trainer.step()
        rates.append(chunk / (time.perf_counter() - t0))
    return float(np.median(rates)), min(rates), max(rates)


def seeds_rate(cfg: Config, textures, seeds: int, n: int, warmup: int) -> float:
    """Agent-iterations per second of ``seeds`` runs stepped by one thread per core
    (the scheme of ``training.train_seeds``)."""
    trainers = [Trainer(cfg.override([f"training.seed={s}"]), textures) for s in range(seeds)]
    for t in trainers:
        for _ in range(warmup):
            t.step()
    workers = min(seeds, os.cpu_count() or 1)

    def work(group):
        for _ in range(n):
            for t in group:
                t.step()

    threads = [threading.Thread(target=work, args=(trainers[i::workers],)) for i in range(workers)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return seeds * n / (time.perf_counter() - t0)


def stages(trainer: Trainer, n: int) -> dict:
    """Seconds per iteration of each stage (the scales run one after the other here)."""
    trainer.agent.timer = StageTimer()
    for _ in range(n):
        trainer.step()
    out = {k: v / n for k, v in trainer.agent.timer.totals.items()}
    trainer.agent.timer = None
    return out


def gemm_rate(dtype, seconds: float = 1.0) -> float:
    """Single-thread GEMM rate (flop/s) on a 288x128x288 product, the Gram's shape."""
    a = np.random.default_rng(0).random((288, 128)).astype(dtype)
    b = a.T.copy()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a @ b
        n += 1
    return n * 2 * 288 * 128 * 288 / (time.perf_counter() - t0)


def flops_per_iteration(cfg: Config, dense_gram: bool = False) -> int:
    """Flops of the fast path's arithmetic per iteration, per scale: correlations ``X D^T``,
    the Gram updates of matching pursuit, the reconstruction, ``M = E E^T``, the sparse basis
    step and the low-rank Gram update (``dense_gram``: recomputing ``D D^T`` instead, as the
    plain reference does)."""
    total = 0
    for name in cfg.coding.active:
        s = getattr(cfg.coding, name)
        n, N, d, k = s.n_patches, s.n_bases, s.dim, s.n_coefficients
        total += 2 * n * d * N          # correlations X D^T
        total += 2 * n * k * N          # Gram updates of the correlations
        total += 2 * n * k * d          # reconstruction
        total += 2 * n * n * d          # M = E E^T
        total += 2 * n * k * (d + n)    # basis step and T = rate coef^T M
        total += 2 * n * k * N          # U = rate coef^T Y
        total += 3 * N * N              # G = (G + U + U^T) / (s s^T)
        if dense_gram:
            total += 2 * N * N * d
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=3000)
    p.add_argument("--reference-iterations", type=int, default=200)
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--seeds", type=int, default=2, help="runs trained at once for the agent-it/s line")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a configuration override, as pursuit train's (e.g. actor_critic.policy=softmax)")
    args = p.parse_args()

    textures = load_set("train")
    cfg1 = Config().override([*args.set, "training.threads=1"])
    cfg2 = Config().override([*args.set, "training.threads=2"])
    with single_threaded_libraries():
        fast2_trainer = Trainer(cfg2, textures)
        fast2, *fast2_spread = rate(fast2_trainer, args.iterations, args.warmup, parts=5)
        fast2_stages = stages(fast2_trainer, max(args.iterations // 3, 1))
        fast1_trainer = Trainer(cfg1, textures)
        fast1, *fast1_spread = rate(fast1_trainer, args.iterations, args.warmup, parts=5)
        many = seeds_rate(cfg1, textures, args.seeds, args.iterations // args.seeds, args.warmup // args.seeds)
        fast_stages = stages(fast1_trainer, max(args.iterations // 3, 1))
        ref_trainer = Trainer(cfg1.override(["training.engine=plain"]), textures)
        ref, *_ = rate(ref_trainer, args.reference_iterations, 5)
        gemm = gemm_rate(np.dtype(cfg1.coding.precision))
    flops = flops_per_iteration(cfg1)

    what = "default configuration" + (" with " + ", ".join(args.set) if args.set else "")
    print(f"training iteration, {what} ({args.iterations} iterations fast, "
          f"{args.reference_iterations} reference); sparse coders in {cfg1.coding.precision}, "
          f"reference in float64; BLAS single-threaded")
    print(f"{'stage (1 thread)':<20}{'compiled us':>12}")
    for stage, t in fast_stages.items():
        print(f"{stage:<20}{t * 1e6:>12.1f}")
    print(f"{'total':<20}{sum(fast_stages.values()) * 1e6:>12.1f}   (the plain model: {1e6 / ref:.0f} us)")
    print("the default, two threads (the scales' whole steps at once, the next frame rendered beside the "
          "coarse one; the rest on one core):")
    for stage, t in fast2_stages.items():
        print(f"  {stage:<38}{t * 1e6:>8.1f} us")
    print(f"  {'total':<38}{sum(fast2_stages.values()) * 1e6:>8.1f} us")
    print(f"fast, 2 threads (default): {fast2:8.0f} it/s   (the scales in parallel; median of 5 chunks, "
          f"{fast2_spread[0]:.0f}-{fast2_spread[1]:.0f})")
    print(f"fast, 1 thread:            {fast1:8.0f} it/s   (the stages above; median of 5 chunks, "
          f"{fast1_spread[0]:.0f}-{fast1_spread[1]:.0f})")
    print(f"{args.seeds} seeds in one process:    {many:8.0f} agent-it/s   (pursuit train --seeds, "
          f"{min(args.seeds, os.cpu_count() or 1)} threads)")
    print(f"plain model (engine=plain): {ref:7.0f} it/s")
    print(f"speed-up over reference:   {fast1 / ref:8.1f} x (1 thread), {fast2 / ref:.1f} x (2 threads)")
    print(f"floor: {flops / 1e6:.1f} Mflop per iteration ({flops_per_iteration(cfg1, True) / 1e6:.1f} with the "
          f"Gram matrix recomputed) at the measured {cfg1.coding.precision} GEMM rate of {gemm / 1e9:.1f} Gflop/s "
          f"= {gemm / flops:.0f} it/s on one core, {2 * gemm / flops:.0f} on two; the fast path runs at "
          f"{fast1 * flops / gemm:.0%} of the one-core floor (1 thread), {fast2 * flops / (2 * gemm):.0%} of the "
          f"two-core floor (2 threads)")
    print(f"peak memory (max RSS): {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
