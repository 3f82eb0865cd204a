"""The table of docs/continuous.md, "The sense's range, chosen by the reward".

    python docs/make_range_table.py [--out runs/time-to-accuracy] [--label default]

Reads a run of ``benchmarks/time_to_accuracy.py`` made with ``--sense-range 2.5/3
--sense-range 40/40`` (its model at each point, and each point tested over both ranges),
runs the calibration's trial on each model again (:func:`pursuit.training.calibration.trial_rewards`:
the same sequences of the training photographs as ``choose_range``), and prints, per
model, the held-out error over each range, the wide range's gain in the trial, and the
range each rule keeps: the higher mean reward, and the first range unless the wide one
earns more by two standard errors (``sense.confidence``). Then the mean over the seeds
of each rule's held-out error, per point.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from pursuit.protocol.controller import ModelController
from pursuit.textures import load_set
from pursuit.training.calibration import paired_gain, trial_rewards

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from time_to_accuracy import read_csv  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/time-to-accuracy"))
    p.add_argument("--label", default="default")
    args = p.parse_args()
    rows = read_csv(args.out / "results.csv")
    textures = load_set("train")
    print("| model | held-out, sense over 2.5 / 3 | over 40 / 40 | trial: the wide range's gain in mean reward "
          "| in standard errors | kept by the higher mean | kept by 2 SE |\n|---|---|---|---|---|---|---|")
    means = {}
    for model in sorted((args.out / "runs" / args.label).glob("seed*/at_*.npz"),
                        key=lambda m: (m.name, m.parent.name)):
        seed, k = int(re.sub(r"\D", "", model.parent.name)), int(re.sub(r"\D", "", model.stem))
        tested = [rows.get((f"{args.label} sense {r}", seed, k)) for r in ("2.5/3", "40/40")]
        if None in tested:
            continue
        ctrl = ModelController.load(model)
        s = ctrl.config.sense
        first, wide = trial_rewards(ctrl, ctrl.sense, [(s.small, s.span), (s.wide, s.wide)], s.trial_sequences,
                                    2, textures)
        gain, t = float(np.mean(wide - first)), paired_gain(first, wide)
        worse = max(tested, key=lambda r: r["mae_pan"] + r["mae_tilt"])
        by_mean, by_se = tested[int(gain > 0)], tested[int(t > s.confidence)]

        def name(r):
            return ("40 / 40" if r is tested[1] else "2.5 / 3") + (": the worse" if r is worse else "")

        print(f"| seed {seed}, {k // 1000}k | " + " | ".join(f"{r['mae_pan']:.2f} / {r['mae_tilt']:.2f}" for r in tested)
              + f" | {gain:+.4f} | {t:+.1f} | {name(by_mean)} | {name(by_se)} |", flush=True)
        for rule, r in (("the higher mean", by_mean), ("2 SE", by_se), ("2.5 / 3 alone", tested[0]),
                        ("40 / 40 alone", tested[1])):
            means.setdefault(k, {}).setdefault(rule, []).append((r["mae_pan"], r["mae_tilt"]))
    print("\n| iterations | seeds | " + " | ".join(next(iter(means.values()))) + " |\n|---|---|---|---|---|---|")
    for k, by in sorted(means.items()):
        n = len(next(iter(by.values())))
        print(f"| {k:,} | {n} | " + " | ".join("{:.2f} / {:.2f}".format(*np.mean(v, 0)) for v in by.values()) + " |")


if __name__ == "__main__":
    main()
