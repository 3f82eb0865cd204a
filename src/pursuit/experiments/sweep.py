"""``pursuit sweep``: a grid (or list) of configuration overrides x seeds, trained and
tested as Dask tasks (:mod:`.cluster`), gathered into one table and one plot.

A sweep is a TOML file::

    [sweep]
    config = "base.toml"          # optional, relative to this file (default: the defaults)
    iterations = 200000
    seeds = "0-1"                 # or [0, 1]
    sequences = 200               # test sequences per run (the protocol of pursuit test)
    set = ["training.checkpoint_every=20000"]   # optional, for every run

    [grid]                        # every combination of these values ...
    "actor_critic.alpha_actor" = [0.025, 0.05]
    "actor_critic.temperature" = [0.5, 1.0]

    # ... or instead a list of named points:
    # [[point]]
    # name = "paper"
    # set = ["coding.scales=\\"both\\""]

The output directory holds ``runs/POINT/seed<S>`` (ordinary run directories,
each with ``test.json``), ``results.csv`` and ``results.md`` (one row per run:
the swept values, seed, MAE and SD per axis, iterations, training wall time),
``sweep.png`` (MAE against the first swept parameter, one line per value of the
second, mean and SD over seeds) and ``sweep.json`` (the bookkeeping). Running
the same command again reuses finished runs and tests and resumes started ones.
"""

from __future__ import annotations

import csv
import itertools
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..build import check
from ..config import Config, ConfigError, toml_value
from ..store import checkpoint
from .cluster import Job, client, run_jobs, threads_per_run

RESULT_FIELDS = ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt")


@dataclass(frozen=True)
class Point:
    """One configuration of the sweep: its name and overrides, and the swept values."""

    name: str
    overrides: tuple[str, ...]
    values: tuple = ()


@dataclass(frozen=True)
class Sweep:
    base: Config
    iterations: int
    seeds: tuple[int, ...]
    sequences: int
    points: tuple[Point, ...]
    params: tuple[str, ...] = ()        # the grid's keys (empty for a list of points)


def _label(key: str, value) -> str:
    return f"{key.rsplit('.', 1)[-1]}={value}"


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "_", name).strip("_") or "point"


def load(path: str | Path) -> Sweep:
    """Read and check a sweep file; ConfigError naming the file and the entry at fault."""
    from ..training.loop import parse_seeds

    path = Path(path)
    try:
        spec = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read sweep {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"sweep {path} is not valid TOML: {exc}") from None
    unknown = set(spec) - {"sweep", "grid", "point"}
    if unknown:
        raise ConfigError(f"sweep {path}: unknown table(s) {', '.join(sorted(unknown))} "
                          f"(expected [sweep], [grid] or [[point]])")
    s = spec.get("sweep", {})
    extra = set(s) - {"config", "iterations", "seeds", "sequences", "set"}
    if extra:
        raise ConfigError(f"sweep {path}: unknown key(s) {', '.join(sorted(extra))} in [sweep]")
    base = Config.from_toml(path.parent / s["config"]) if "config" in s else Config()
    common = list(s.get("set", []))
    if "iterations" in s:
        common.append(f"training.iterations={s['iterations']}")
    base = base.override(common)
    seeds = s.get("seeds", [0])
    seeds = tuple(parse_seeds(seeds) if isinstance(seeds, str) else seeds)
    if not seeds or not all(isinstance(x, int) and x >= 0 for x in seeds):
        raise ConfigError(f"sweep {path}: seeds = {s.get('seeds')!r} must be seeds >= 0, e.g. \"0-3\" or [0, 1]")
    sequences = s.get("sequences", 200)
    if not isinstance(sequences, int) or sequences < 1:
        raise ConfigError(f"sweep {path}: sequences = {sequences!r} must be an integer >= 1")
    grid, listed = spec.get("grid", {}), spec.get("point", [])
    if bool(grid) == bool(listed):
        raise ConfigError(f"sweep {path}: give either a [grid] or [[point]] entries (one of them)")
    if grid:
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise ConfigError(f"sweep {path}: [grid] {key} must be a non-empty list of values")
        params = tuple(grid)
        points = tuple(Point(",".join(_label(k, v) for k, v in zip(params, combo)),
                             tuple(f"{k}={toml_value(v)}" for k, v in zip(params, combo)), combo)
                       for combo in itertools.product(*grid.values()))
    else:
        params = ()
        points = []
        for i, p in enumerate(listed):
            if not isinstance(p, dict) or set(p) - {"name", "set"} or not isinstance(p.get("set", []), list):
                raise ConfigError(f"sweep {path}: [[point]] {i + 1} must hold name = \"...\" and set = [...]")
            points.append(Point(p.get("name") or ",".join(p.get("set", [])) or "default", tuple(p.get("set", []))))
        points = tuple(points)
    names = [_safe(p.name) for p in points]
    if len(set(names)) != len(names):
        raise ConfigError(f"sweep {path}: two points share the name {max(names, key=names.count)!r}")
    for p in points:
        try:
            check(base.override(list(p.overrides)))
        except ConfigError as exc:
            raise ConfigError(f"sweep {path}: point {p.name!r}: {exc}") from None
    return Sweep(base, base.training.iterations, seeds, sequences, points, params)


def run_name(point: Point, seed: int) -> str:
    return f"{_safe(point.name)}/seed{seed}"


def jobs(spec: Sweep, out: Path, threads: int) -> list[Job]:
    return [Job(run_name(p, s), out / "runs" / run_name(p, s),
                spec.base.override([*p.overrides, f"training.seed={s}", f"training.threads={threads}"]),
                after=_Test(spec.sequences))
            for p in spec.points for s in spec.seeds]


class _Test:
    """After training, on the worker: the protocol of ``pursuit test`` (held-out textures,
    test seed 0), cached in the run's ``test.json`` under the model's iteration."""

    def __init__(self, sequences: int):
        self.sequences = sequences

    def __call__(self, run: Path) -> dict:
        from ..engine.timing import single_threaded_libraries
        from ..protocol.controller import Controller
        from ..protocol.evaluation import evaluate
        from ..textures import load_set

        state = checkpoint.load(run / "model.npz")
        key = {"iteration": int(state["iteration"]), "sequences": self.sequences, "sense": "sense" in state}
        saved = checkpoint.read_cached(run / "test.json", key)
        if saved is not None:
            return saved[0]
        with single_threaded_libraries():
            value = evaluate(Controller.load(run), self.sequences, 0, load_set("test")).summary()
        checkpoint.write_json(run / "test.json", {"key": key, "value": value})
        return value


def sweep(spec: Sweep | str | Path, out: str | Path, workers: int | None = None,
          scheduler: str | None = None, log=print) -> Path:
    """Train and test every run of the sweep (reusing what ``out`` holds); write the
    table and the plot; returns the path of ``results.md``."""
    if not isinstance(spec, Sweep):
        spec = load(spec)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a directory")
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "sweep.json"
    state = {"training_s": {}}
    if state_path.exists():
        try:
            state = json.loads(state_path.read_text())
        except ValueError:
            raise ConfigError(f"{state_path} is damaged; remove it (the runs are kept)") from None
    with client(scheduler, workers, log) as c:
        todo = jobs(spec, out, threads_per_run(c))
        for j in todo:
            j.seconds = state["training_s"].get(j.name, 0.0)
        try:
            results = run_jobs(c, todo, log)
        finally:
            state["training_s"].update({j.name: j.seconds for j in todo})
            checkpoint.write_json(state_path, state, indent=1)
    rows = []
    for p in spec.points:
        for s in spec.seeds:
            name = run_name(p, s)
            r = results[name]
            rows.append({"point": p.name, **{k: v for k, v in zip(spec.params, p.values)}, "seed": s,
                         **{k: r["after"][k] for k in RESULT_FIELDS}, "iterations": r["iterations"],
                         "train_s": round(state["training_s"].get(name, 0.0), 1)})
    return write_results(spec, rows, out)


def write_results(spec: Sweep, rows: list[dict], out: Path) -> Path:
    """``results.csv``, ``results.md`` and ``sweep.png`` from the runs' rows."""
    fields = list(rows[0])
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(rows)

    def cell(v):
        return f"{v:.2f}" if isinstance(v, float) else str(v)

    def n(k, what):
        return f"{k} {what}" + ("s" if k != 1 else "")

    lines = [f"# Sweep: {n(len(spec.points), 'point')} x {n(len(spec.seeds), 'seed')}, {spec.iterations:,} iterations, "
             f"{spec.sequences} test sequences", "",
             "MAE and SD in deg/s on the held-out protocol (`pursuit test`); train_s: training wall time.", "",
             "| " + " | ".join(fields) + " |", "|" + "---|" * len(fields)]
    lines += ["| " + " | ".join(cell(r[k]) for k in fields) + " |" for r in rows]
    lines += ["", "Mean over seeds:", "", "| point | MAE pan | SD pan | MAE tilt | SD tilt |", "|---|---|---|---|---|"]
    for p in spec.points:
        mine = [r for r in rows if r["point"] == p.name]
        lines.append(f"| {p.name} | " + " | ".join(f"{sum(r[k] for r in mine) / len(mine):.2f}"
                                                  for k in RESULT_FIELDS) + " |")
    md = out / "results.md"
    md.write_text("\n".join(lines) + "\n")
    from ..figures import sweep_figure

    sweep_figure(spec, rows, out / "sweep.png")
    return md
