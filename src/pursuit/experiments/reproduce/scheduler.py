"""Training the runs of a plan as Dask tasks (:mod:`pursuit.experiments.cluster`): interrupted, resumable."""

from __future__ import annotations

from pathlib import Path

from ..cluster import Interrupted, Job, RunFailed, run_jobs, threads_per_run
from .plan import Preset, plan, run_dir

__all__ = ["Interrupted", "RunFailed", "jobs", "train_runs"]


def jobs(out: Path, preset: Preset, threads: int) -> list[Job]:
    """The plan's runs as jobs, parents before their branches."""
    runs = plan(preset)
    end = {s.name: s.iterations for s in runs}
    return [Job(s.name, run_dir(out, s.name), s.config(preset, threads),
                start=end[s.parent] if s.parent else 0, parent=s.parent,
                start_from=run_dir(out, s.parent) / "model.npz" if s.parent else None)
            for s in runs]


def train_runs(out: Path, preset: Preset, client, log=print, timing: dict | None = None) -> dict:
    """Train every run of the plan that is not finished on the client's workers.

    ``timing`` (run name -> wall seconds spent training it, over all invocations) is
    updated as runs end, interrupted or not, and returned.
    """
    timing = {} if timing is None else timing
    todo = [j for j in jobs(out, preset, threads_per_run(client)) if not j.finished]
    for j in todo:
        j.seconds = timing.get(j.name, 0.0)
    if not todo:
        return timing
    try:
        run_jobs(client, todo, log)
    finally:
        timing.update({j.name: j.seconds for j in todo})
    return timing
