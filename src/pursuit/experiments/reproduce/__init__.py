"""``pursuit reproduce``: every result of the paper regenerated, beside the paper's numbers.

One command trains the runs the paper's figures need (or reuses those already in
the output directory), tests them, fits the bases, draws Figs. 5-11 (PNG and PDF)
and writes ``report.md`` and ``report.html``, where each of the paper's claims is
checked by a stated rule and marked as reproduced or not.

The runs (``DIR/runs/NAME``, each an ordinary run directory)::

    two_scale/seed{s}   the paper's model, one per trial s (seed 0 is the main model)
    default/seed{s}     the body presets only: pursuit train's default, with its senses
    fine/seed0          fine scale only (Fig. 8)
    coarse/seed0        coarse scale only (Fig. 8)
    rot30/seed{s}       branched from two_scale/seed{s} at the end of its training,
    rot90/seed{s}       the input images rotated by 30 (90) degrees, training
                        continued (Fig. 10, 11)

The ``body`` presets (:mod:`.body`, docs/body.md) train ``two_scale/seed{s}`` alike
and branch them into ``body/CHANGE/seed{s}``: the lens or the motors changed,
training continued; their report sets the model against a calibrated servo.
The ``beyond`` presets (:mod:`.beyond`, docs/beyond.md) train ``VARIANT/seed{s}``
for each variant of :data:`.plan.VARIANTS` (discrete or continuous policy, the eye's
resets told or not) and report them in one table, paper-strict beside each.

Interrupted (Ctrl-C, SIGTERM, a crash), the same command continues: runs resume
from their checkpoints and finished analyses (``DIR/results/``) are reused.
The runs and the tests are Dask tasks (:mod:`pursuit.experiments.cluster`): on a
LocalCluster of ``--workers`` processes on this machine, or on an existing
scheduler's workers (``--scheduler``), which must share ``DIR``. Each run's
result does not depend on where it trained, to rounding (one local worker
trains each run with two threads, several with one each).

The package: :mod:`.plan` (presets and runs), :mod:`.scheduler` (training them),
:mod:`.analyses` (the tests and fits of each figure), :mod:`.claims` (the paper's
claims and their rules), :mod:`.report` (the report).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ...config import ConfigError
from ...store import checkpoint
from ..cluster import client
from .analyses import (Lab, fig5_accuracy, fig6_examples, fig7_speed, fig8_scales, fig9_weights, fig10_perturbation,
                       fig11_orientations, orientation_shift)
from .beyond import beyond_table
from .body import body_changes
from .claims import Claim, claims
from .plan import ANGLES, PRESETS, Preset, RunSpec, plan, run_dir
from .report import write_report
from .scheduler import Interrupted, RunFailed, train_runs

__all__ = ["ANGLES", "PRESETS", "Claim", "Interrupted", "Preset", "RunFailed", "RunSpec", "claims",
           "orientation_shift", "plan", "reproduce", "run_dir"]


def reproduce(preset_name: str = "quick", out: str | Path | None = None, workers: int | None = None,
              log=print, scheduler: str | None = None) -> Path:
    """Train what is missing, analyse, draw and report; returns the path of ``report.md``."""
    from ... import figures

    if preset_name not in PRESETS:
        raise ConfigError(f"--preset {preset_name!r} is not one of {', '.join(PRESETS)}")
    preset = PRESETS[preset_name]
    out = Path(out or f"runs/reproduce-{preset_name}")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a directory")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers = {workers} must be >= 1")
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "reproduce.json"
    state = {"preset": preset_name, "wall_s": 0.0, "invocations": 0, "training_s": {}}
    if state_path.exists():
        try:
            state = json.loads(state_path.read_text())
        except ValueError:
            raise ConfigError(f"{state_path} is damaged; remove it to start the bookkeeping again "
                              f"(the runs are kept)") from None
        if state.get("preset") != preset_name:
            raise ConfigError(f"{out} holds a reproduction with preset {state.get('preset')!r}; "
                              f"use another --out for preset {preset_name!r}")
    state["invocations"] += 1
    t0 = time.perf_counter()

    def save_state():
        state["wall_s"] += time.perf_counter() - save_state.t
        save_state.t = time.perf_counter()
        checkpoint.write_json(state_path, state, indent=1)

    save_state.t = t0
    log(f"pursuit reproduce, preset '{preset_name}' ({preset.description}), in {out}")
    try:
        with client(scheduler, workers, log) as c:
            train_runs(out, preset, c, log, state["training_s"])
            log("analysing")
            lab = Lab(out, preset, log, c)
            if preset.kind == "body":
                r = {"body": body_changes(lab)}
            elif preset.kind == "beyond":
                r = {"beyond": beyond_table(lab)}
            else:
                r = {"fig5": fig5_accuracy(lab), "fig6": fig6_examples(lab), "fig7": fig7_speed(lab),
                     "fig8": fig8_scales(lab), "fig9": fig9_weights(lab), "fig10": fig10_perturbation(lab),
                     "fig11": fig11_orientations(lab)}
    finally:
        save_state()
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    if preset.kind in ("body", "beyond"):
        if preset.kind == "body":
            ch = r["body"]["changes"]
            figs = {"recovery": figures.body_recovery(ch, preset.iterations, preset.perturbed_iterations, fig_dir),
                    "recovery_adapting": figures.body_recovery(
                        {n: {"label": c["label"], **c["trained_adapting"]} for n, c in ch.items()},
                        preset.iterations, preset.iterations + preset.adapt_training, fig_dir,
                        "body_recovery_adapting"),
                    "tests": figures.body_tests(r["body"], fig_dir),
                    **{f"adapt_{k}": figures.body_adaptation(a["changes"], fig_dir, f"body_adaptation_{k}")
                       for k, a in r["body"]["adapt"].items()}}
        else:
            figs = {"curves": figures.beyond_curves(r["beyond"], fig_dir),
                    "fig7": figures.fig7_variants(r["beyond"], fig_dir)}
        save_state()
        return write_report(out, preset, r, figs, state)
    with np.load(lab.results / "fig6_frames.npz") as frames:
        figs = {"fig5": figures.fig5_histograms(r["fig5"], fig_dir),
                "fig6": figures.fig6_examples(r["fig6"], dict(frames), fig_dir),
                "fig7": figures.fig7_speed(r["fig7"], fig_dir), "fig8": figures.fig8_scales(r["fig8"], fig_dir),
                "fig9": figures.fig9_weights(r["fig9"], fig_dir),
                "fig10": figures.fig10_perturbation(r["fig10"], preset, fig_dir),
                "fig11": figures.fig11_orientations(r["fig11"], fig_dir)}
    save_state()
    return write_report(out, preset, r, figs, state)
