"""The cost of adapting to the body, in training and at test, against not adapting, in one run.

    python benchmarks/bench_adapting.py [--iterations 1000] [--sequences 20] [--parts 3] [--threads 1]

Training: two trainers branched from the bundled model (the default at its full
length, with its body sense), one plain and one with ``training.adapt`` (the
body map between the agent and its motors, the whole frame rendered when due,
no render-ahead), each warmed up for 200 iterations, then ``--parts`` chunks of
``--iterations / --parts``, the two alternating chunk by chunk so that a burst
of load on a shared host falls on both; prints the median it/s, the range and
the ratio. Test: the bundled model's controller through ``--sequences`` of the
held-out protocol, frozen (``Controller.load(path)``) and adapting
(``Controller.load(path, adapt=True)``), alternating likewise; prints frames/s
(rendering included) and the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import time

from pursuit import Controller
from pursuit.config import Config
from pursuit.engine.timing import single_threaded_libraries
from pursuit.pretrained import model_file
from pursuit.protocol.evaluation import SEQUENCE, evaluate
from pursuit.store import checkpoint
from pursuit.textures import load_set
from pursuit.training import Trainer


def trainers(threads: int) -> dict[str, Trainer]:
    """The bundled model's training state, branched plain and adapting."""
    path = model_file()
    state = checkpoint.load(path)
    base = Config.from_saved(state["config"]).override([f"training.threads={threads}"])
    textures = load_set(base.world.textures)
    out = {}
    for name, adapt in (("plain", False), ("training.adapt", True)):
        t = Trainer(base.override([f"training.adapt={str(adapt).lower()}"]), textures)
        t.load_state_dict(state)
        if adapt:
            t.adapting(state, path)
        out[name] = t
    return out


def alternate(cases: dict, work, parts: int) -> dict[str, list[float]]:
    """``work(case)`` -> units per second, run ``parts`` times per case, the cases in turn."""
    rates = {name: [] for name in cases}
    for _ in range(parts):
        for name, case in cases.items():
            rates[name].append(work(case))
    return rates


def show(title: str, unit: str, rates: dict[str, list[float]]) -> None:
    print(title)
    base = None
    for name, r in rates.items():
        med = statistics.median(r)
        base = base or med
        print(f"  {name:<16} {med:8.1f} {unit}  (range {min(r):.1f}-{max(r):.1f})  {med / base:5.2f}x the first")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=1000, help="training iterations per case, in all its parts")
    p.add_argument("--sequences", type=int, default=20, help="test sequences per case and part")
    p.add_argument("--parts", type=int, default=3)
    p.add_argument("--threads", type=int, default=1, choices=(1, 2), help="training.threads")
    args = p.parse_args()
    chunk = max(args.iterations // args.parts, 1)

    def train(t: Trainer) -> float:
        t0 = time.perf_counter()
        for _ in range(chunk):
            t.step()
        return chunk / (time.perf_counter() - t0)

    def test(ctrl) -> float:
        t0 = time.perf_counter()
        evaluate(ctrl, sequences=args.sequences)
        return args.sequences * SEQUENCE / (time.perf_counter() - t0)

    with single_threaded_libraries():
        ts = trainers(args.threads)
        for t in ts.values():
            for _ in range(200):
                t.step()
        show(f"training from the bundled model, training.threads={args.threads}, {args.parts} x {chunk} iterations",
             "it/s", alternate(ts, train, args.parts))
        ctrls = {"frozen": Controller.load("pretrained"), "adapting": Controller.load("pretrained", adapt=True)}
        evaluate(ctrls["frozen"], sequences=1)              # compile and warm the renderer
        show(f"test, {args.parts} x {args.sequences} sequences of {SEQUENCE} frames", "frames/s",
             alternate(ctrls, test, args.parts))


if __name__ == "__main__":
    main()
