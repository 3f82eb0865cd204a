"""Regenerate docs/data/overview.png: what the eye sees, and a trained run's learning curves.

    python docs/make_overview.py RUN_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pursuit.config import Config
from pursuit.protocol.evaluation import test_world
from pursuit.figures import overview_figure, training_figure
from pursuit.textures import load_set


def main(run: str) -> None:
    if not (Path(run) / "metrics.csv").is_file():          # before anything is written
        sys.exit(f"make_overview: {run} is not a run directory with a metrics.csv")
    here = Path(__file__).parent / "data"
    cfg = Config()
    world = test_world(cfg, load_set("test")[:1], seed=3)
    world.obj_velocity[:] = [15.0, 5.0]       # the object moves; the eye holds still
    prev = world.frame()
    world.advance(np.zeros(2))
    world.obj_velocity[:] = [15.0, 5.0]
    overview_figure((prev, world.frame()), cfg, here / "eye.png")
    training_figure(run, here / "training.png")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.image import imread

    a, b = imread(here / "eye.png"), imread(here / "training.png")
    fig, axes = plt.subplots(2, 1, figsize=(12, 9), gridspec_kw={"height_ratios": [a.shape[0] / a.shape[1], b.shape[0] / b.shape[1]]})
    for ax, img in zip(axes, (a, b)):
        ax.imshow(img)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(here / "overview.png", dpi=100)
    (here / "eye.png").unlink()
    (here / "training.png").unlink()


if __name__ == "__main__":
    main(sys.argv[1])
