"""Training speed of this working tree against a git revision, in one process, paired.

    python benchmarks/compare.py [REV] [--config NAME|FILE] [--rev-config NAME|FILE|default] [--threads 2] [--rounds 30] [--chunk 200] [--set KEY=VALUE ...] [--rev-set KEY=VALUE ...]

REV (default ``HEAD``: the last commit) is exported into a temporary folder and
imported under another package name beside this tree's ``pursuit``. Both train
the default configuration, or ``--config`` (a bundled preset such as ``paper``, or
a TOML file, as ``pursuit train --config``; ``--rev-config`` gives REV another one, e.g.
``default`` for a revision from before the preset, whose defaults were the paper's),
with ``--set`` overrides if given (``--rev-set``: REV's own instead, so that
``compare.py HEAD --set coding.gram_every=4 --rev-set coding.gram_every=1`` weighs
one setting against another on the same code), in turns of ``--chunk`` iterations (after a few to refill the caches),
the order alternating; the ratio of each pair of turns
cancels most of a shared host's drift (``bench_training.py``'s absolute it/s
moved by 20 % between runs here; the same code against itself, ``REV = HEAD``
on a clean tree, gave 0.98 with quartiles 0.95-1.04 over 40 turns: it resolves
changes of ~5 %). At the end both have trained the same
iterations, and it says whether they are the same run, bit for bit (the
weights, bases and Gram matrices): what a speed change should keep.
"""

from __future__ import annotations

import argparse
import importlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def export(rev: str, into: Path, name: str) -> None:
    """``src/pursuit`` of ``rev`` as the package ``into/name``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/pursuit"],
                             capture_output=True, check=False)
    if archive.returncode:
        sys.exit(f"compare: cannot export src/pursuit at {rev!r}: {archive.stderr.decode().strip()}")
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(into, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    (into / "src" / "pursuit").rename(into / name)


def trainer(package: str, threads: int, overrides: list[str], preset: str | None = None):
    config = importlib.import_module(f"{package}.config")
    training = importlib.import_module(f"{package}.training")
    textures = importlib.import_module(f"{package}.textures")
    try:
        base = config.Config.from_toml(preset) if preset else config.Config()
        cfg = base.override([*overrides, f"training.threads={threads}"])
    except config.ConfigError as e:
        sys.exit(f"compare: --config/--set: {e}")
    return training.Trainer(cfg, textures.load_set("train"))


def arrays(t) -> dict:
    """The learned arrays of a trainer's state."""
    a = t.state_dict()["agent"]
    out = {f"{k} {n}": c[k] for n, c in a["coders"].items() for k in ("D", "G")}
    out.update({k: v for k, v in a["ac"].items() if isinstance(v, np.ndarray)})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rev", nargs="?", default="HEAD")
    p.add_argument("--config", help="a bundled preset (paper) or a TOML file; default: the defaults")
    p.add_argument("--rev-config", help="REV's configuration if not --config's ('default': REV's defaults)")
    p.add_argument("--threads", type=int, default=2, choices=(1, 2))
    p.add_argument("--rounds", type=int, default=30)
    p.add_argument("--chunk", type=int, default=200)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a configuration override, as pursuit train's (e.g. coding.fine.stride=4)")
    p.add_argument("--rev-set", action="append", default=None, metavar="KEY=VALUE",
                   help="REV's overrides instead of --set's")
    args = p.parse_args()

    from pursuit.engine.timing import single_threaded_libraries

    with tempfile.TemporaryDirectory() as tmp:
        export(args.rev, Path(tmp), "pursuit_at_rev")
        sys.path.insert(0, tmp)
        names = {"this tree": "pursuit", args.rev: "pursuit_at_rev"}
        with single_threaded_libraries():
            rev_config = args.config if args.rev_config is None else \
                (None if args.rev_config == "default" else args.rev_config)
            configs = {"this tree": args.config, args.rev: rev_config}
            sets = {"this tree": args.set, args.rev: args.set if args.rev_set is None else args.rev_set}
            trainers = {label: trainer(pkg, args.threads, sets[label], configs[label]) for label, pkg in names.items()}
            for t in trainers.values():
                for _ in range(300):
                    t.step()
            rates: dict[str, list[float]] = {label: [] for label in trainers}
            labels = list(trainers)
            for r in range(args.rounds):
                for label in (labels if r % 2 == 0 else labels[::-1]):
                    t = trainers[label]
                    for _ in range(20):              # caches refilled after the other's turn
                        t.step()
                    t0 = time.perf_counter()
                    for _ in range(args.chunk):
                        t.step()
                    rates[label].append(args.chunk / (time.perf_counter() - t0))
            states = {label: arrays(t) for label, t in trainers.items()}

    a, b = labels
    ratios = sorted(x / y for x, y in zip(rates[a], rates[b]))
    q = [ratios[int(f * (len(ratios) - 1))] for f in (0.25, 0.5, 0.75)]
    setup = (f"configuration {args.config}" if args.config else "default configuration") + \
        (f" ({args.rev}: {args.rev_config})" if args.rev_config else "") + \
        (f" with {', '.join(args.set)}" if args.set else "") + \
        (f" ({args.rev}: {', '.join(args.rev_set) or 'none'})" if args.rev_set is not None else "")
    print(f"{setup}, {args.threads} thread(s), {args.rounds} turns of {args.chunk} iterations each")
    for label in labels:
        print(f"  {label:<14} median {statistics.median(rates[label]):7.0f} it/s")
    print(f"  this tree / {b}: {q[1]:.3f} (quartiles of the paired turns {q[0]:.3f} - {q[2]:.3f})")
    same = all(np.array_equal(states[a][k], states[b][k]) for k in states[a]) and states[a].keys() == states[b].keys()
    iterations = 300 + args.rounds * (20 + args.chunk)
    print(f"  the same run bit for bit after {iterations:,} iterations: {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
