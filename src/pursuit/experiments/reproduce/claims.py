"""The paper's claims, each checked by a stated rule against what the analyses found."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...protocol.evaluation import PAPER
from .plan import Preset


@dataclass
class Claim:
    """One claim of the paper, the rule that checks it, and what we found."""

    text: str
    rule: str
    found: str
    reproduced: bool


def _low_speed(rows: list[dict], key: str = "mae") -> float:
    """Fig. 7's level: the mean pan MAE (``key``) at speeds <= 10 deg/s."""
    low = [q[key] for q in rows if q["speed"] <= 10]
    return float(np.mean(low)) if low else rows[0][key]


def onset(rows: list[dict], key: str = "mae") -> float | None:
    """Fig. 7's onset: the first speed whose pan MAE (``key`` of each row) exceeds twice (and by
    1 deg/s) the mean MAE at speeds <= 10 deg/s; None if none does."""
    base = _low_speed(rows, key)
    return next((q["speed"] for q in rows if q[key] > max(2 * base, base + 1.0)), None)


def _floor_onset(rows: list[dict]) -> str:
    """What the same rule says of a perfect stabiliser (the rows' ``floor``), if measured."""
    if "floor" not in rows[0]:
        return ""
    at = onset(rows, "floor")
    return "; a perfect stabiliser's (no perception, no delay): " + \
        (f"{at:g} deg/s (the eye's resets, not the patches' reach)" if at is not None else "none")


def claims(r: dict, preset: Preset) -> list[Claim]:
    out = []
    trials = r["fig5"]["trials"]
    pan = float(np.mean([t["mae_pan"] for t in trials]))
    tilt = float(np.mean([t["mae_tilt"] for t in trials]))
    per = ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in trials)
    out.append(Claim("After training, the test MAE is about 2.6 deg/s pan and 2.2 deg/s tilt (§3.2.1).",
                     "mean test MAE over the trials <= 2.6 pan and <= 2.2 tilt",
                     f"{pan:.2f} / {tilt:.2f} deg/s (trials: {per}; initial "
                     f"{r['fig5']['initial']['mae_pan']:.2f} / {r['fig5']['initial']['mae_tilt']:.2f})",
                     pan <= PAPER["mae_pan"] and tilt <= PAPER["mae_tilt"]))

    final = {m: rows[-1]["mae_pan"] for m, rows in r["fig8"].items()}
    out.append(Claim("Two scales give a smaller final error than either scale alone (§3.2.2, Fig. 8).",
                     "final pan test MAE (constant-velocity sequences): two-scale < fine and < coarse",
                     f"two-scale {final['two_scale']:.2f}, fine {final['fine']:.2f}, coarse {final['coarse']:.2f} deg/s",
                     final["two_scale"] < min(final["fine"], final["coarse"])))

    rows = r["fig7"]
    base = _low_speed(rows)
    at = onset(rows)
    out.append(Claim("The error starts to grow for object speeds around 20 deg/s (§3.2.1, Fig. 7).",
                     "the first speed whose pan MAE exceeds twice (and by 1 deg/s) the mean MAE at "
                     "speeds <= 10 deg/s lies in [15, 25] deg/s",
                     f"MAE {base:.2f} deg/s up to 10 deg/s; " +
                     (f"onset at {at:g} deg/s" if at is not None else "no onset up to "
                      f"{rows[-1]['speed']:g} deg/s") + _floor_onset(rows),
                     at is not None and 15 <= at <= 25))

    for angle, c in r["fig10"].items():
        pre, peak, fin = (float(np.mean(c[k])) for k in ("pre", "peak", "final"))
        out.append(Claim(f"After a {angle} deg rotation of the images the error rises, and training "
                         f"largely recovers from it (§3.2.3, Fig. 10).",
                         "pan training MAE (mean over trials): the peak in the first 20 % after the "
                         "perturbation exceeds 1.5x the level before it, and the level at the end has "
                         "undone more than half of the rise",
                         f"before {pre:.2f}, peak {peak:.2f}, end {fin:.2f} deg/s; test after: " +
                         ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in c["tests"]),
                         peak > 1.5 * pre and fin < pre + 0.5 * (peak - pre)))

    d = r["fig9"]["pan"]
    acts = np.abs(np.array(d["actions"]))
    share = np.mean([np.array(t["fine"]) / (np.array(t["fine"]) + np.array(t["coarse"])) for t in d["trials"]], 0)
    small, large = float(share[acts <= 4].mean()), float(share[acts >= 16].mean())
    out.append(Claim("Fine-scale bases are linked to the small actions, coarse-scale bases to the large "
                     "ones (§3.2.2, Fig. 9).",
                     "fine share of the pan weight norm, ||theta_fine|| / (||theta_fine|| + ||theta_coarse||): "
                     "larger for |a| <= 4 than for |a| >= 16 deg/s (mean over trials)",
                     f"fine share {small:.2f} for the small actions, {large:.2f} for the large ones",
                     small > large))

    nominal = r["fig11"]["models"]["nominal"]
    o, w = np.array(nominal["orientation"]), np.array(nominal["norm"])
    strong = float(np.mean(np.abs(o[w >= np.quantile(w, 0.9)]) <= 30))
    everyone = float(np.mean(np.abs(o) <= 30))
    out.append(Claim("Before the perturbation, pan is driven mostly by bases of vertical orientation "
                     "(0 deg) (§3.2.3, Fig. 11a).",
                     "among the 10 % of bases with the largest pan weights, the fraction within 30 deg "
                     "of vertical exceeds that of all bases",
                     f"{strong:.0%} of the strongest bases against {everyone:.0%} of all",
                     strong > everyone))
    from ...diagnostics.gabor import wrap

    for angle, s in r["fig11"]["shifts"].items():
        off = abs(float(wrap(abs(s["weights"]) - float(angle))))
        out.append(Claim(f"After the {angle} deg rotation, the orientations that drive pan shift by about "
                         f"{angle} deg (§3.2.3, Fig. 11).",
                         "the circular lag that best aligns the weight-norm histograms (10 deg bins) is "
                         f"within 15 deg of {angle} (either sign)",
                         f"weights shifted by {s['weights']:+.0f} deg, the density of bases by "
                         f"{s['density']:+.0f} deg", off <= 15))
    return out
