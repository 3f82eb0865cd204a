"""Regenerate the bundled model (``src/pursuit/pretrained/``): train, check, test, package.

    python benchmarks/make_pretrained.py                        # pursuit train --seed 0 (1M), then the rest
    python benchmarks/make_pretrained.py --from runs/pretrained # package a finished run

1. ``pursuit train --out OUT --seed 0``: the default configuration to its full
   length, its slip sense and body sense calibrated at the end (about half an hour
   on 2 cores).
2. Checks: the run is the default configuration with seed 0, trained to its full
   length, and its model holds a slip sense and a body sense.
3. ``pursuit test MODEL --sequences 1000 --json``: the held-out protocol, recorded
   as the model's test result; and the same on 20 sequences, which
   ``tests/test_pretrained.py`` measures again on the installed file.
4. The model file, the run's ``config.toml``, ``environment.json`` and
   ``metrics.csv``, and ``provenance.json`` (the configuration, seed, commit,
   size, digest, both test results, the command) go into ``--into``.

The commit is the one the run's ``environment.json`` recorded at its start; a run
from before that record needs ``--commit``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from pursuit.config import Config  # noqa: E402
from pursuit.protocol.controller import resolve  # noqa: E402
from pursuit.store import checkpoint  # noqa: E402
from pursuit.store.provenance import environment  # noqa: E402

CHECK_SEQUENCES = 20
COPIED = ("config.toml", "environment.json", "metrics.csv")


def pursuit(*args: str) -> str:
    """Run the command line in a fresh process (as a user would) and return its stdout."""
    done = subprocess.run([sys.executable, "-m", "pursuit.cli", *args], stdout=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise SystemExit(f"pursuit {' '.join(args)} failed ({done.returncode})")
    return done.stdout


def _model_keys(cfg: Config) -> dict:
    """The configuration less the keys that say how a run went, not what the model is
    (its length, snapshots, threads; when its sense was calibrated)."""
    d = cfg.to_dict()
    d.pop("training")
    d["sense"] = {k: v for k, v in d["sense"].items() if k != "calibrate"}
    return d


def check(model: Path) -> dict:
    """The run's state, after checking that it is what the bundle promises."""
    state = checkpoint.load(model)
    cfg = Config.from_saved(state["config"])
    want = Config()
    mine, theirs = (_model_keys(c) for c in (cfg, want))
    problems = []
    if mine != theirs:
        problems.append("its configuration is not the default's")
    if cfg.training.seed != 0:
        problems.append(f"its seed is {cfg.training.seed}, not 0")
    if int(state["iteration"]) != want.training.iterations:
        problems.append(f"it stopped at {state['iteration']:,} iterations, not {want.training.iterations:,}")
    if "sense" not in state:
        problems.append("it holds no slip sense (pursuit calibrate)")
    if "body_sense" not in state:
        problems.append("it holds no body sense (pursuit calibrate --body-only)")
    elif "pixels" not in state["body_sense"]:
        problems.append("its body sense predates the lens's map (pursuit calibrate --body-only)")
    if problems:
        raise SystemExit(f"{model}: " + "; ".join(problems))
    return state


def commit_of(run: Path, given: str | None) -> tuple[str, str]:
    """The commit the run was trained at, and where that comes from."""
    try:
        source = json.loads((run / "environment.json").read_text())["runs"][0].get("source")
    except (OSError, ValueError, KeyError, IndexError):
        source = None
    if source:
        return source["commit"] + ("+modified" if source["modified"] else ""), "recorded by the run"
    if given:
        return given, "given by --commit (the run did not record one)"
    raise SystemExit(f"{run}/environment.json records no commit: give --commit")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--from", dest="run", type=Path, help="a finished run directory to package (default: train one)")
    p.add_argument("--out", type=Path, default=Path("runs/pretrained"), help="where to train (default runs/pretrained)")
    p.add_argument("--into", type=Path, default=ROOT / "src/pursuit/pretrained", help="the bundle's folder")
    p.add_argument("--sequences", type=int, default=1000, help="held-out test sequences (default 1000)")
    p.add_argument("--commit", help="the commit a run without one in its environment.json was trained at")
    args = p.parse_args(argv)

    run = args.run
    command = f"python benchmarks/make_pretrained.py --from {run}" if run else "python benchmarks/make_pretrained.py"
    command += f" --commit {args.commit}" if args.commit else ""
    if run is None:
        run = args.out
        t0 = time.perf_counter()
        pursuit("train", "--out", str(run), "--seed", "0")
        print(f"trained {run} in {(time.perf_counter() - t0) / 60:.1f} min")
    model = resolve(run)
    state = check(model)
    commit, commit_source = commit_of(run, args.commit)
    tests = {}
    for n in (args.sequences, CHECK_SEQUENCES):
        print(f"testing {model} on {n} held-out sequences...", flush=True)
        tests[n] = json.loads(pursuit("test", str(model), "--sequences", str(n), "--json"))
    data = model.read_bytes()
    env = environment()                  # the tests ran here
    keep = ("mae_pan", "mae_tilt", "sd_pan", "sd_tilt", "measurements", "sequences", "seed")
    provenance = {
        "configuration": "default", "seed": 0, "iterations": int(state["iteration"]),
        "commit": commit, "commit_source": commit_source, "trained_by": f"pursuit train --out {run} --seed 0",
        "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(),
        "sense": {k: state["sense"][k] for k in ("small", "span") if k in state["sense"]},
        "test": {k: tests[args.sequences][k] for k in keep},
        "check": {k: tests[CHECK_SEQUENCES][k] for k in keep},
        "tested_on": {"cpu": env["cpu"]["model"], "numba_target": env["cpu"]["numba_target"],
                      "blas": env["blas"], "packages": env["packages"]},
        "command": command, "made": time.strftime("%Y-%m-%d"),
    }
    args.into.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, args.into / "model.npz")
    for name in COPIED:
        if (run / name).is_file():
            shutil.copyfile(run / name, args.into / name)
    checkpoint.write_json(args.into / "provenance.json", provenance, indent=1)
    t = provenance["test"]
    print(f"wrote {args.into}: model.npz {len(data) / 1e6:.2f} MB; held-out MAE {t['mae_pan']:.2f} / "
          f"{t['mae_tilt']:.2f} deg/s on {t['sequences']} sequences; the check's on {CHECK_SEQUENCES}: "
          f"{provenance['check']['mae_pan']:.2f} / {provenance['check']['mae_tilt']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
