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

from .protocol.evaluation import PAPER


def _read(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] else np.nan for r in rows]) for k in rows[0]} if rows else {}


def _smooth(y: np.ndarray, n: int = 20) -> np.ndarray:
    """Running mean over ``n`` rows (the per-interval errors swing with the texture)."""
    if len(y) < n:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    head = c[1:n] / np.arange(1, n)
    return np.concatenate([head, (c[n:] - c[:-n]) / n])


def mean_curve(curves: list[list[dict]], key: str) -> tuple[list[int], list[float], list[float]]:
    """The iterations every trial has, and the mean and SD over trials of ``key`` there."""
    common = sorted(set.intersection(*({q["iteration"] for q in c} for c in curves)))
    v = np.array([[next(q[key] for q in c if q["iteration"] == k) for k in common] for c in curves])
    return common, v.mean(0).tolist(), v.std(0).tolist()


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
    change = _body_change(run)
    if change:                                       # a change of the body mid-run (docs/body.md)
        for a in axes:
            a.axvline(change, color="k", ls="--", lw=0.8)
    ax = axes[0]
    ax.plot(m["iteration"], m["mae_pan"], label="pan")
    ax.plot(m["iteration"], m["mae_tilt"], label="tilt")
    ax.set(xlabel="iteration", ylabel="|v_eye - v_obj| (deg/s)", title="training MAE (exploring)")
    ax.legend()
    ax = axes[1]
    for key in (k for k in m if k.startswith("error_")):          # every active scale
        ok = np.isfinite(m[key])                                   # rows written before it was logged: empty
        ax.plot(m["iteration"][ok], _smooth(m[key][ok]), label=f"e {key.removeprefix('error_')}")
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


def _body_change(run: Path) -> int:
    """The iteration at which a run's body changed (0: none, or from its start)."""
    from .config import Config, ConfigError

    try:
        body = Config.from_toml(run / "config.toml").body
    except ConfigError:
        return 0
    return body.change_at if body.changed else 0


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


def tracking_figure(frame: np.ndarray, frame_time: float, times: np.ndarray, eye: np.ndarray, truth: np.ndarray,
                    errors: np.ndarray, out: str | Path) -> Path:
    """``pursuit track --synthetic``'s picture: one annotated frame of its video (BGR, at
    ``frame_time`` s), and the eye's velocity against the object's over time, per axis;
    ``errors`` is :func:`pursuit.worlds.video.segment_errors`'s, whose means the title gives."""
    plt = _pyplot()
    fig = plt.figure(figsize=(11, 4.2))
    grid = fig.add_gridspec(2, 2, width_ratios=(1, 1.35))
    ax = fig.add_subplot(grid[:, 0])
    ax.imshow(frame[..., ::-1])
    ax.set_title(f"the video at {frame_time:.1f} s")
    ax.axis("off")
    for i, axis in enumerate(("pan", "tilt")):
        a = fig.add_subplot(grid[i, 1])
        a.plot(times, truth[:, i], color="0.6", lw=2, label="object")
        a.plot(times, eye[:, i], color="C0", lw=1, label="eye")
        a.set_ylabel(f"{axis} (deg/s)")
        if i == 0:
            a.set_title(f"velocity; error before each change: pan {errors[:, 0].mean():.2f}, "
                        f"tilt {errors[:, 1].mean():.2f} deg/s", fontsize=10)
            a.legend(loc="upper right", fontsize=8, ncol=2)
        else:
            a.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return Path(out)


# --------------------------------------------------------------- the paper's figures (pursuit reproduce)
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, name: str) -> Path:
    """Write a figure as PNG and PDF; returns the PNG."""
    fig.tight_layout()
    png = out / f"{name}.png"
    fig.savefig(png, dpi=110)
    fig.savefig(out / f"{name}.pdf")
    _pyplot().close(fig)
    return png


def fig5_histograms(r: dict, out: Path) -> Path:
    """Fig. 5: distribution of the test velocity errors, initial (a) and trained (b) model."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
    bins = np.arange(-40.5, 41.5, 1.0)
    for row, (key, label) in enumerate((("errors_initial", "initial"), ("errors_trained", "trained"))):
        e = np.array(r[key])
        for col, axis in enumerate(("pan", "tilt")):
            ax = axes[row, col]
            ax.hist(e[:, col], bins, color="C0" if row else "C7")
            mae, sd = np.abs(e[:, col]).mean(), np.abs(e[:, col]).std()
            paper = f"; paper {PAPER[f'mae_{axis}']}" if row else ""
            ax.set_title(f"{label}, {axis}: MAE {mae:.2f} (SD {sd:.2f}){paper} deg/s", fontsize=9)
            ax.set_ylabel("measurements")
    for ax in axes[1]:
        ax.set_xlabel("v_eye - v_obj (deg/s)")
    return _save(fig, out, "fig5_errors")


def fig6_examples(r: list, frames: dict, out: Path) -> Path:
    """Fig. 6: anaglyphs of frames k-1, k at the start and the end of a constant-velocity
    period, and the object and eye pan velocities, for two textures."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, len(r), figsize=(4.6 * len(r), 9))
    for n, case in enumerate(r):
        for row, key in enumerate((f"start{n}", f"end{n}")):
            prev, cur = frames[key]
            h, w = cur.shape
            crop = (slice(h // 2 - 60, h // 2 + 60), slice(w // 2 - 80, w // 2 + 80))
            axes[row, n].imshow(anaglyph(prev[crop], cur[crop]))
            axes[row, n].set_title(f"({'ab'[n]}{row + 1}) {case['texture']}: "
                                   f"{'first' if row == 0 else 'last'} frames", fontsize=9)
            axes[row, n].axis("off")
        ax = axes[2, n]
        k = np.arange(len(case["eye"]))
        ax.plot(k, [v[0] for v in case["object"]], "o", color="r", label="object")
        ax.plot(k, [v[0] for v in case["eye"]], "x", color="b", label="eye")
        ax.set(xlabel="iteration", ylabel="pan velocity (deg/s)")
        ax.legend(fontsize=8)
    return _save(fig, out, "fig6_examples")


def fig7_speed(rows: list, out: Path) -> Path:
    """Fig. 7: pan MAE against the object speed, SD over the test sequences."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    s = [r["speed"] for r in rows]
    ax.errorbar(s, [r["mae"] for r in rows], [r["sd"] for r in rows], fmt="o-", capsize=3, label="the model")
    _floor(ax, rows, "floor")
    ax.axvline(20, color="k", ls="--", lw=0.8, label="paper: degrades from ~20 deg/s")
    ax.set(xlabel="object speed (deg/s)", ylabel="pan MAE (deg/s)", title="constant-velocity test sequences")
    ax.legend(fontsize=8)
    return _save(fig, out, "fig7_speed")


def _floor(ax, rows: list, key: str) -> None:
    """A perfect stabiliser's Fig. 7 (grey), if the rows hold it."""
    if rows and key in rows[0]:
        ax.plot([r["speed"] for r in rows], [r[key] for r in rows], "s:", color="0.5",
                label="a perfect stabiliser (no perception, no delay)")


def fig8_scales(r: dict, out: Path) -> Path:
    """Fig. 8: test pan MAE along training for fine-only, coarse-only and two-scale models
    (error bars: half the SD over sequences, as in the paper)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for model, color in (("fine", "C0"), ("coarse", "C2"), ("two_scale", "C3")):
        rows = r[model]
        ax.errorbar([q["iteration"] for q in rows], [q["mae_pan"] for q in rows],
                    [q["sd_pan"] / 2 for q in rows], fmt="o-", color=color, capsize=3,
                    label=model.replace("_", "-"))
    ax.set(xlabel="training iterations", ylabel="pan MAE (deg/s)", title="one or two scales")
    ax.legend(fontsize=8)
    return _save(fig, out, "fig8_scales")


def fig9_weights(r: dict, out: Path) -> Path:
    """Fig. 9: the norm of each pan action's weight vector over coarse and fine features
    (mean over trials, error bars: SD)."""
    plt = _pyplot()
    d = r["pan"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    x = np.arange(len(d["actions"]))
    for ax, scale in zip(axes, ("coarse", "fine")):
        w = np.array([t[scale] for t in d["trials"]])
        ax.bar(x, w.mean(0), yerr=w.std(0) if len(w) > 1 else None, color="C2" if scale == "coarse" else "C0")
        ax.set_xticks(x, [f"{a:g}" for a in d["actions"]])
        ax.set(xlabel="pan action (deg/s)", title=f"{scale} scale")
    axes[0].set_ylabel("||theta_a||")
    return _save(fig, out, "fig9_weights")


def fig10_perturbation(r: dict, preset, out: Path) -> Path:
    """Fig. 10: mean pan training MAE with a rotation introduced at the end of the nominal
    training, SD over trials."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(r), figsize=(5 * len(r), 3.6), sharey=True)
    for ax, (angle, c) in zip(np.atleast_1d(axes), r.items()):
        k, m, s = (np.array(c[key]) for key in ("iteration", "mean", "sd"))
        shown = k > preset.iterations - (preset.perturbed_iterations - preset.iterations)
        ax.plot(k[shown], m[shown], color="C0")
        ax.fill_between(k[shown], (m - s)[shown], (m + s)[shown], color="C0", alpha=0.3)
        ax.axvline(preset.iterations, color="k", ls="--", lw=0.8)
        ax.set(xlabel="training iterations", title=f"{angle} deg rotation ({len(c['pre'])} trials)")
    np.atleast_1d(axes)[0].set_ylabel("pan MAE (deg/s)")
    return _save(fig, out, "fig10_perturbation")


def fig11_orientations(r: dict, out: Path) -> Path:
    """Fig. 11: pan weight norm of each basis against its Gabor orientation; the red curve is
    the mean over 30 degree bins, the grey bars the density of bases per 10 degrees."""
    plt = _pyplot()
    models = r["models"]
    fig, axes = plt.subplots(1, len(models), figsize=(4.6 * len(models), 3.8), sharey=True)
    for ax, (name, m) in zip(axes, models.items()):
        o, w = np.array(m["orientation"]), np.array(m["norm"])
        density = np.histogram(o, np.arange(-90, 91, 10))[0]
        for i, d in enumerate(density):
            ax.axvspan(-90 + 10 * i, -80 + 10 * i, color=str(1 - d / max(density.max(), 1)), alpha=0.5, lw=0)
        ax.scatter(o, w, s=10, facecolors="none", edgecolors=["C2" if s == "coarse" else "C0" for s in m["scale"]])
        edges = np.arange(-90, 91, 30)
        idx = np.clip(np.digitize(o, edges) - 1, 0, len(edges) - 2)
        means = [w[idx == i].mean() if np.any(idx == i) else np.nan for i in range(len(edges) - 1)]
        ax.plot(edges[:-1] + 15, means, "r-", lw=2)
        title = "nominal" if name == "nominal" else f"after {name} deg rotation"
        if name != "nominal":
            title += f" (shift {r['shifts'][name]['weights']:+.0f})"
        ax.set(xlabel="orientation (deg)", title=title, xlim=(-90, 90))
    axes[0].set_ylabel("pan weight norm (scaled to [0, 1])")
    return _save(fig, out, "fig11_orientations")


def sweep_figure(spec, rows: list[dict], path: Path) -> Path:
    """A sweep's test MAE per axis against its first swept parameter (one line per value of
    the second; the mean over seeds, bars one SD of the seeds' MAE); a list of points is
    drawn point by point."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    params = spec.params
    x_key = params[0] if params else "point"
    xs = list(dict.fromkeys(r[x_key] for r in rows))
    numeric = bool(params) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs)
    groups = list(dict.fromkeys(r[params[1]] for r in rows)) if len(params) > 1 else [None]
    for ax, axis in zip(axes, ("pan", "tilt")):
        for n, g in enumerate(groups):
            mean, sd = [], []
            for x in xs:
                v = np.array([r[f"mae_{axis}"] for r in rows
                              if r[x_key] == x and (g is None or r[params[1]] == g)])
                mean.append(v.mean() if len(v) else np.nan)
                sd.append(v.std() if len(v) > 1 else 0.0)
            pos = np.array(xs, float) if numeric else np.arange(len(xs))
            label = None if g is None else f"{params[1].rsplit('.', 1)[-1]} = {g}"
            ax.errorbar(pos, mean, yerr=sd, marker="o", capsize=3, color=f"C{n}", label=label)
        if not numeric:
            ax.set_xticks(np.arange(len(xs)), [str(x) for x in xs], rotation=20, ha="right")
        ax.axhline({"pan": 2.6, "tilt": 2.2}[axis], color="k", ls="--", lw=0.8, label="paper (1M iterations)" if axis == "pan" else None)
        ax.set(xlabel=x_key, title=f"{axis} (mean over {len(spec.seeds)} seeds)")
    axes[0].set_ylabel("test MAE (deg/s)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def body_recovery(changes: dict, change_at: int, end: int, out: Path, name: str = "body_recovery") -> Path:
    """The pan and tilt training MAE through each change of the body (``changes``: name -> its
    label and curves), at ``change_at`` with training continued to ``end``, SD over trials; the
    change (dashed) and the recovery of their mean (green)."""
    plt = _pyplot()
    cols = 4
    rows = -(-len(changes) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), sharey=True, squeeze=False)
    span = end - change_at
    for ax, c in zip(axes.flat, changes.values()):
        k = np.array(c["iteration"])
        shown = (k > change_at - span) & (k <= end)
        for axis, color in (("pan", "C0"), ("tilt", "C1")):
            m, s = np.array(c[axis]), np.array(c[f"{axis}_sd"])
            ax.plot(k[shown], m[shown], color=color, label=axis)
            ax.fill_between(k[shown], (m - s)[shown], (m + s)[shown], color=color, alpha=0.25)
        ax.axvline(change_at, color="k", ls="--", lw=0.8)
        if c["recovery"]["recovered_at"] is not None:
            ax.axvline(c["recovery"]["recovered_at"], color="C2", lw=0.8)
        ax.set(title=c["label"], xlabel="training iterations")
    axes.flat[0].legend(fontsize=8)
    for ax in axes.flat[len(changes):]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("training MAE (deg/s)")
    return _save(fig, out, name)


def body_tests(r: dict, out: Path) -> Path:
    """Test MAE (mean of pan and tilt) of the model and the servo for each change of the body."""
    plt = _pyplot()
    changes = r["changes"]

    def level(tests):
        tests = tests if isinstance(tests, list) else [tests]
        return float(np.mean([(t["mae_pan"] + t["mae_tilt"]) / 2 for t in tests]))

    bars = (("model before", lambda c: level(r["nominal"]["tests"]), "C0"),
            ("model just after", lambda c: level(c["just_after"]), "C3"),
            ("model recovered", lambda c: level(c["recovered"]), "C2"),
            ("servo, old calibration", lambda c: level(c["servo_old"]), "C7"),
            ("servo, recalibrated", lambda c: level(c["servo_new"]), "k"))
    fig, ax = plt.subplots(figsize=(11, 3.8))
    x = np.arange(len(changes))
    w = 0.8 / len(bars)
    for i, (label, get, color) in enumerate(bars):
        ax.bar(x + (i - (len(bars) - 1) / 2) * w, [get(c) for c in changes.values()], w, label=label, color=color)
    ax.set_xticks(x, [c["label"] for c in changes.values()], rotation=15, ha="right", fontsize=8)
    ax.set(ylabel="test MAE (deg/s)")
    _plain_log_axis(ax)
    ax.legend(fontsize=8, ncol=5, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    return _save(fig, out, "body_tests")


def body_adaptation(r: dict, out: Path, name: str = "body_adaptation") -> Path:
    """The error (mean of pan and tilt) per window of frames after each change of the body
    (:func:`pursuit.experiments.adaptation.through_changes`): the model adapting and frozen,
    the mean over models with their range; the servo with its old calibration and
    recalibrated; the level the model must come back to."""
    plt = _pyplot()
    changes = r["changes"]
    cols = 4
    rows = -(-len(changes) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), sharex=True, squeeze=False)
    for ax, c in zip(axes.flat, changes.values()):
        for mode, color in (("frozen", "C7"), ("adapting", "C0")):
            s = c[mode]
            ax.plot(s["frames"], s["curve"], color=color, marker=".", label=f"model, {mode}")
            ax.fill_between(s["frames"], np.min(s["per_model"], 0), np.max(s["per_model"], 0), color=color,
                            alpha=0.2)
        for key, ls, label in (("servo_old", ":", "servo, old calibration"), ("servo_new", "--", "servo, recalibrated")):
            ax.axhline((c[key]["mae_pan"] + c[key]["mae_tilt"]) / 2, color="C1", ls=ls, lw=1, label=label)
        ax.axhline(c["adapting"]["bound"], color="C2", lw=0.8, label="back: 1.25x before, or +0.3")
        ax.set(title=c["label"], xlabel="frames after the change", yscale="log")
        _plain_log_axis(ax)
    axes.flat[0].legend(fontsize=7)
    for ax in axes.flat[len(changes):]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("MAE, mean of pan and tilt (deg/s)")
    fig.suptitle(f"The body changes after {r['before']:,} frames, unannounced ({len(r['models'])} models; "
                 f"band: their range; window {r['window']} frames)", fontsize=10)
    return _save(fig, out, name)


def _plain_log_axis(ax) -> None:
    """A log y axis labelled 1.5, 2, 3 rather than 1.5 x 10^0 (matplotlib labels the minor
    ticks of a range under a decade in scientific notation); over wider ranges 1, 2, 5 per decade.
    Call it after the data are drawn."""
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    lo, hi = ax.get_ylim()
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    if hi < 10 * lo:
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
    else:
        ax.yaxis.set_major_locator(LogLocator(10, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_minor_formatter(NullFormatter())


def _variants_then_others(r: dict, others: str) -> list[tuple[dict, str]]:
    """The table's variants (solid) and the other runs of ``r[others]`` (dashed), with their line format."""
    return [(c, "o-") for c in r["variants"].values()] + [(c, "s--") for c in r.get(others, {}).values()]


def beyond_curves(r: dict, out: Path) -> Path:
    """Test MAE along training of every variant of the table beyond the paper, pan and tilt,
    mean and SD over trials, and the runs of ``r["curves_others"]`` dashed; the paper's 1M level."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    curves = _variants_then_others(r, "curves_others")
    for ax, axis in zip(axes, ("pan", "tilt")):
        for i, (c, fmt) in enumerate(curves):
            k, m, s = (np.array(x) for x in mean_curve(c["curves"], f"mae_{axis}"))
            ax.plot(k, m, fmt, ms=3, color=f"C{i}", label=c["label"])
            if len(c["curves"]) > 1:
                ax.fill_between(k, m - s, m + s, color=f"C{i}", alpha=0.2)
        ax.axhline(PAPER[f"mae_{axis}"], color="k", ls="--", lw=0.8, label="the paper at 1M")
        ax.set(xlabel="training iterations", ylabel=f"{axis} test MAE (deg/s)", title=axis)
        _plain_log_axis(ax)
    axes[0].legend(fontsize=8)
    return _save(fig, out, "beyond_curves")


def fig7_variants(r: dict, out: Path) -> Path:
    """Fig. 7 of every variant in one figure (pan MAE against a constant object speed), and of
    the runs in ``r["fig7_others"]`` (e.g. the model before a change), dashed; as the protocol
    and, where measured, started clear of the eye's resets (a second panel); a perfect
    stabiliser's in grey."""
    plt = _pyplot()
    curves = _variants_then_others(r, "fig7_others")
    ways = [("", "as the protocol", "floor")]
    if all("mae_clear" in c["fig7"][0] for c, _ in curves):
        ways.append(("_clear", "each sequence started clear of the eye's resets", "floor_clear"))
    fig, axes = plt.subplots(1, len(ways), figsize=(6.5 * len(ways), 4), sharey=True, squeeze=False)
    for ax, (suffix, title, floor) in zip(axes[0], ways):
        for i, (c, fmt) in enumerate(curves):
            rows = c["fig7"]
            ax.errorbar([q["speed"] for q in rows], [q["mae" + suffix] for q in rows],
                        [q["sd" + suffix] for q in rows], fmt=fmt, capsize=3, color=f"C{i}", label=c["label"],
                        alpha=0.85)
        _floor(ax, curves[0][0]["fig7"], floor)
        ax.axvline(20, color="k", ls="--", lw=0.8, label="paper: degrades from ~20 deg/s")
        ax.set(xlabel="object speed (deg/s)", ylabel="pan MAE (deg/s)", title=f"constant speed, {title}")
    axes[0][0].legend(fontsize=7)
    return _save(fig, out, "fig7_variants")
