"""Regenerate docs/data/slip-sense-curve.png: the default's test error along its training, with
and without the slip sense it calibrates from its own commands.

    python docs/make_sense_curve.py [JSON ...]

Reads the JSON files ``examples/slip_sense.py --json`` writes (default: the four seeds'
snapshots at 100k-500k and their final models at 1M, measured in docs/continuous.md) and
draws, per axis, each run's MAE (thin) and the mean over the runs at each iteration (thick).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent / "data"
DEFAULT = ("slip-sense-curve.json", "slip-sense-1m.json", "slip-sense-1m-seeds23.json")
TESTS = (("with_sense", "with its slip sense", "C0"), ("without", "without it", "C3"))


def _run_of(path: str) -> str:
    """The run directory of a run or of one of its snapshots."""
    p = Path(path)
    return str(p.parent.parent if p.parent.name == "snapshots" else p)


def main(files: list[str], out: Path = HERE / "slip-sense-curve.png") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for f in files for r in json.loads(Path(f).read_text())["runs"]]
    seeds = sorted({_run_of(r["run"]) for r in runs})
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for a, (ax, axis) in enumerate(zip(axes, ("pan", "tilt"))):
        for key, label, colour in TESTS:
            by_seed: dict[str, list] = {}
            for r in runs:
                by_seed.setdefault(_run_of(r["run"]), []).append((r["iteration"], r[key]["mae"][a]))
            for points in by_seed.values():
                k, e = zip(*sorted(points))
                ax.plot(k, e, color=colour, lw=0.6, alpha=0.5)
            ks = sorted({r["iteration"] for r in runs})
            mean = [np.mean([r[key]["mae"][a] for r in runs if r["iteration"] == k]) for k in ks]
            ax.plot(ks, mean, "o-", color=colour, lw=2, label=f"{label} (mean of {len(seeds)})")
        ax.axhline(0.8, color="k", ls=":", lw=1, label="target 0.8 deg/s")
        ax.set_xscale("log")
        ax.set_xlabel("training iterations")
        ax.set_title(f"{axis}: test MAE, held-out photographs")
    axes[0].set_ylabel("deg/s")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:] or [str(HERE / f) for f in DEFAULT])
