"""Pictures of a run: what the eye sees and how it learned.

``pursuit plot DIR`` writes ``DIR/training.png``: the training MAE per axis
(windows of 1000 measurements, paper §3.2), the reward and the two
reconstruction errors, and, when ``pursuit test DIR --snapshots`` has been run,
the test MAE of each snapshot against the paper's figures.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

PAPER = {"mae_pan": 2.6, "mae_tilt": 2.2}


def _read(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def _smooth(y: np.ndarray, n: int = 20) -> np.ndarray:
    """Running mean over ``n`` rows (the per-interval errors swing with the texture)."""
    if len(y) < n:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    head = c[1:n] / np.arange(1, n)
    return np.concatenate([head, (c[n:] - c[:-n]) / n])


def anaglyph(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Red = frame k-1, cyan = frame k (paper Fig. 6): aligned frames look grey."""
    return np.stack([previous, current, current], axis=-1).clip(0, 1)


def training_figure(run: str | Path, out: str | Path | None = None) -> Path:
    """Plot a run's metrics (and its test curve if present) into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    m = _read(run / "metrics.csv")
    if not m:
        raise ValueError(f"{run / 'metrics.csv'} holds no rows yet")
    curve = _read(run / "test_curve.csv") if (run / "test_curve.csv").exists() else {}
    fig, axes = plt.subplots(1, 3 if curve else 2, figsize=(15 if curve else 10, 3.6))
    ax = axes[0]
    ax.plot(m["iteration"], m["mae_pan"], label="pan")
    ax.plot(m["iteration"], m["mae_tilt"], label="tilt")
    ax.set(xlabel="iteration", ylabel="|v_eye - v_obj| (deg/s)", title="training MAE (exploring)")
    ax.legend()
    ax = axes[1]
    ax.plot(m["iteration"], _smooth(m["error_coarse"]), label="e coarse")
    ax.plot(m["iteration"], _smooth(m["error_fine"]), label="e fine")
    ax.plot(m["iteration"], _smooth(-m["reward"]), label="-reward", color="k", lw=0.8)
    ax.set(xlabel="iteration", ylabel="normalised error", title="reconstruction error (running mean)")
    ax.legend()
    if curve:
        ax = axes[2]
        for key, label in (("mae_pan", "pan"), ("mae_tilt", "tilt")):
            line, = ax.plot(curve["iteration"], curve[key], "o-", label=f"test {label}")
            ax.axhline(PAPER[key], color=line.get_color(), ls="--", lw=0.8)
        ax.set(xlabel="iteration", ylabel="MAE (deg/s)", title="test protocol (greedy, held-out); -- paper")
        ax.legend()
    fig.tight_layout()
    out = Path(out) if out else run / "training.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def overview_figure(frames: tuple[np.ndarray, np.ndarray], cfg, out: str | Path) -> Path:
    """A camera frame with the two foveal windows, and the anaglyph of frames k-1, k."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as patches
    import matplotlib.pyplot as plt

    prev, cur = frames
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    axes[0].imshow(cur, cmap="gray", vmin=0, vmax=1)
    h, w = cur.shape
    for name, color, ls in (("coarse", "lime", "-"), ("fine", "orange", "--")):
        side = getattr(cfg.coding, name).window
        axes[0].add_patch(patches.Rectangle(((w - side) / 2, (h - side) / 2), side, side, fill=False,
                                            color=color, ls=ls, lw=1.5, label=f"{name} {side}x{side}"))
    axes[0].legend(loc="lower right", fontsize=8)
    axes[0].set_title("what the eye sees (320x240)")
    axes[1].imshow(anaglyph(prev, cur))
    axes[1].set_title("frames k-1 (red) and k (cyan)")
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return Path(out)
