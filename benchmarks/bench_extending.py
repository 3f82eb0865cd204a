"""Training speed of the worked examples of docs/extending.md against the default, in one run.

    python benchmarks/bench_extending.py [--iterations 500] [--threads 2]

The default configuration, the 13-action set (examples/extending/thirteen_actions.toml:
compiled throughout) and the online MOD basis rule (examples/extending/mod_rule.toml: the
basis step in plain NumPy, the rest compiled), each trained on the bundled photographs for
300 iterations to warm up, then three chunks of ``--iterations``; prints the median it/s
and the range. Run it from the repository's root (the rule's path is relative to it).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from pursuit.config import Config
from pursuit.engine.timing import single_threaded_libraries
from pursuit.textures import load_set
from pursuit.training import Trainer

EXAMPLES = Path("examples/extending")
CASES = {"default": None, "13 actions": EXAMPLES / "thirteen_actions.toml",
         "MOD basis rule": EXAMPLES / "mod_rule.toml"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=500)
    p.add_argument("--threads", type=int, default=2, choices=(1, 2))
    args = p.parse_args()
    textures = load_set("train")
    with single_threaded_libraries():
        for name, toml in CASES.items():
            cfg = (Config.from_toml(toml) if toml else Config()).override([f"training.threads={args.threads}"])
            trainer = Trainer(cfg, textures)
            for _ in range(300):
                trainer.step()
            rates = []
            for _ in range(3):
                t0 = time.perf_counter()
                for _ in range(args.iterations):
                    trainer.step()
                rates.append(args.iterations / (time.perf_counter() - t0))
            print(f"{name:<16}{statistics.median(rates):8.0f} it/s  ({min(rates):.0f}-{max(rates):.0f}, "
                  f"{args.threads} thread(s))", flush=True)


if __name__ == "__main__":
    main()
