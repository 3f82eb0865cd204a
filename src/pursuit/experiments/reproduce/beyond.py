"""Beyond the paper (``pursuit reproduce --preset beyond``, docs/beyond.md).

Each variant of :data:`.plan.VARIANTS` (the paper's discrete policy, a continuous
one, each with and without the eye's resets told) is trained ``trials`` times. For
each this measures

- the test protocol on every trial, as this project tests a model (the averaged actor
  weights, the normaliser adapting, the resets told where the model takes them) and
  **paper-strict** (the current weights, the normaliser frozen, nothing told): what the
  paper's protocol measures of the same model, so that each addition shows what it buys;
- besides MAE and SD per axis, the median error and the share of measurements that err
  by more than :data:`TAIL` deg/s: the failure episodes that carry the mean;
- the learning curve: every snapshot of every trial, tested with ``curve_sequences``;
- Fig. 7 (pan MAE against a constant object speed) of trial 0, all variants in one figure;

once the default variant with its slip sense (:mod:`pursuit.model.slip_sense`: each trial's
model calibrated from its own commands on the training photographs, as ``pursuit
calibrate`` does, then tested as above); and once the calibrated visual servo
(:mod:`pursuit.protocol.servo`), the engineered baseline.
The targets of each addition are checked as claims by stated rules (:func:`beyond_claims`).
"""

from __future__ import annotations

import numpy as np

from ...config import Config
from ...figures import mean_curve
from ...protocol.evaluation import PAPER
from ...store import checkpoint
from .analyses import Lab, models_along, sensed_test_job, stabiliser_floor, texture_set
from .body import mean_of
from .claims import Claim, onset
from .plan import BASE, VARIANTS, Preset, run_dir

TAIL = 8.0                  # deg/s: an error beyond this is a failure, not imprecision
TARGET_CONTINUOUS = (0.8, 0.8)                  # MAE pan / tilt below the discrete actions' floor
TARGET_JUMPS = {"mae": (1.5, 1.3), "sd": (PAPER["sd_pan"], PAPER["sd_tilt"])}
FAST = 200_000              # "faster learning": the paper's MAE reached by this iteration
SENSE_SEQUENCES = Config().sense.sequences    # sequences a slip sense is calibrated on (pursuit train's)


def default_variant() -> str | None:
    """The variant whose model is ``pursuit train``'s default, if one is ([training] aside, and
    [sense]: the variants are trained without one, and the default's is its own row)."""
    def model(cfg: Config) -> dict:
        return {k: v for k, v in cfg.to_dict().items() if k not in ("training", "sense")}

    base = Config.from_toml(BASE)
    return next((n for n, (_, sets) in VARIANTS.items() if model(base.override(list(sets))) == model(Config())), None)


def _stats(r) -> dict:
    """A test's summary with the median error, the tail share and the bias (the mean signed
    error ``v_eye - v_obj``: an offset the model holds whatever the object does) per axis."""
    e = np.abs(r.errors)
    med, tail, bias = np.median(e, axis=0), np.mean(e > TAIL, axis=0), np.mean(r.errors, axis=0)
    return r.summary() | {"median_pan": float(med[0]), "median_tilt": float(med[1]),
                          "tail_pan": float(tail[0]), "tail_tilt": float(tail[1]),
                          "bias_pan": float(bias[0]), "bias_tilt": float(bias[1])}


def _servo(sequences: int) -> dict:
    from ...config import BodyConfig
    from ...protocol.evaluation import evaluate
    from ...protocol.servo import VisualServo

    return _stats(evaluate(VisualServo(Config(), BodyConfig()), sequences, 0, texture_set("test")))


def beyond_table(lab: Lab) -> dict:
    """Every variant's tests, curves and Fig. 7; the servo (module docstring)."""
    p = lab.preset
    out = {"variants": {}, "default": default_variant()}
    for name, (label, sets) in VARIANTS.items():
        runs = [f"{name}/seed{s}" for s in range(p.trials)]
        paths = [lab.model(r) for r in runs]
        n = len(paths)

        def tests(paths=paths, n=n):
            res = lab.tests([(q, {}) for q in paths] + [(q, {"paper_strict": True}) for q in paths])
            return {"tests": [_stats(r) for r in res[:n]], "strict": [_stats(r) for r in res[n:]]}

        c = dict(lab.cached(f"beyond_{name}", lab.key(*paths), tests))
        curves = [models_along(run_dir(lab.out, r)) for r in runs]
        flat = [q for c_ in curves for q in c_]

        def curve(curves=curves, flat=flat):
            res = iter(lab.tests([(q, {"sequences": p.curve_sequences}) for q in flat]))
            return [[{"iteration": checkpoint.iteration(q), **_stats(next(res))} for q in c_] for c_ in curves]

        c["curves"] = lab.cached(f"beyond_curve_{name}", lab.key(*flat, curve_sequences=p.curve_sequences), curve)

        def speed(path=paths[0]):          # at most the paper's 200 sequences per speed
            n7 = min(p.sequences, 200)
            res = lab.tests([(path, {"constant": True, "speed": float(s), "sequences": n7, "clear_of_resets": c})
                             for c in (False, True) for s in p.speeds])
            floor = stabiliser_floor(lab.controller(path).config, p.speeds, n7)
            return fig7_rows(p.speeds, res[:len(p.speeds)], res[len(p.speeds):], floor)

        c["fig7"] = lab.cached(f"beyond_fig7_{name}", lab.key(paths[0], speeds=list(p.speeds), clear=True), speed)
        out["variants"][name] = {"label": label, "sets": list(sets), **c}
    if out["default"] is not None:
        paths = [lab.model(f"{out['default']}/seed{s}") for s in range(p.trials)]
        n_cal = min(SENSE_SEQUENCES, p.sequences)

        def sensed(paths=paths, n_cal=n_cal):
            res = lab.map(sensed_test_job, [str(q) for q in paths],
                          [{"sequences": p.sequences, "calibrate": n_cal}] * len(paths))
            return [_stats(r) for r in res]

        out["sense"] = lab.cached("beyond_sense", lab.key(*paths, calibrate=n_cal), sensed)
    out["servo"] = lab.cached("beyond_servo", {"sequences": p.sequences, "servo": 1}, lambda: _servo(p.sequences))
    return out


def fig7_rows(speeds, protocol: list, clear: list, floor: list[dict]) -> list[dict]:
    """Fig. 7's rows: per speed the pan MAE and SD of the protocol's sequences and of those
    started clear of the eye's resets (``*_clear``), and the perfect stabiliser's
    (:func:`.analyses.stabiliser_floor`); ``protocol`` and ``clear`` are test results or
    their summaries."""
    def summary(r) -> dict:
        return r if isinstance(r, dict) else r.summary()

    rows = []
    for s, a, b, f in zip(speeds, protocol, clear, floor):
        a, b = summary(a), summary(b)
        rows.append({"speed": float(s), "mae": a["mae_pan"], "sd": a["sd_pan"],
                     "mae_clear": b["mae_pan"], "sd_clear": b["sd_pan"], **f})
    return rows


def _reached(v: dict, k_max: int) -> int | None:
    """The first iteration (<= k_max) whose mean test MAE over trials is at the paper's on both axes."""
    k, pan, _ = mean_curve(v["curves"], "mae_pan")
    _, tilt, _ = mean_curve(v["curves"], "mae_tilt")
    return next((i for i, a, b in zip(k, pan, tilt) if i <= k_max and a <= PAPER["mae_pan"]
                 and b <= PAPER["mae_tilt"]), None)


def beyond_claims(r: dict, preset: Preset) -> list[Claim]:
    """The targets of each addition, each by a stated rule."""
    v = r["variants"]
    out = []
    candidates = {v[n]["label"]: v[n]["tests"] for n in v if n.startswith("continuous")}
    if r.get("sense") and r.get("default"):
        candidates[sensed_label(v[r["default"]]["label"])] = r["sense"]
    best = min(candidates, key=lambda n: mean_of(candidates[n], "mae_pan") + mean_of(candidates[n], "mae_tilt"))
    pan, tilt = mean_of(candidates[best], "mae_pan"), mean_of(candidates[best], "mae_tilt")
    out.append(Claim("A continuous policy tracks below the discrete actions' floor.",
                     f"mean test MAE over the trials of the better continuous variant (or the default with "
                     f"its slip sense) <= {TARGET_CONTINUOUS[0]:g} pan and <= {TARGET_CONTINUOUS[1]:g} tilt",
                     f"{best}: {pan:.2f} / {tilt:.2f} deg/s",
                     pan <= TARGET_CONTINUOUS[0] and tilt <= TARGET_CONTINUOUS[1]))
    told = min((n for n in v if n.endswith("_jumps") and not n.startswith("continuous")),
               key=lambda n: mean_of(v[n]["tests"], "mae_pan") + mean_of(v[n]["tests"], "mae_tilt"))
    j = v[told]["tests"]
    m = [mean_of(j, k) for k in ("mae_pan", "mae_tilt", "sd_pan", "sd_tilt")]
    out.append(Claim("Told of its own resets, the discrete model has no failure episodes: its error is "
                     "small and its spread the paper's.",
                     f"the better discrete variant told of its resets, mean over trials: MAE <= "
                     f"{TARGET_JUMPS['mae'][0]:g} / {TARGET_JUMPS['mae'][1]:g} and SD <= "
                     f"{TARGET_JUMPS['sd'][0]:g} / {TARGET_JUMPS['sd'][1]:g} deg/s (pan / tilt)",
                     f"{v[told]['label']}: MAE {m[0]:.2f} / {m[1]:.2f}, SD {m[2]:.2f} / {m[3]:.2f} deg/s; errors > {TAIL:g} deg/s: "
                     f"{mean_of(j, 'tail_pan'):.1%} / {mean_of(j, 'tail_tilt'):.1%}",
                     m[0] <= TARGET_JUMPS["mae"][0] and m[1] <= TARGET_JUMPS["mae"][1]
                     and m[2] <= TARGET_JUMPS["sd"][0] and m[3] <= TARGET_JUMPS["sd"][1]))
    name = r["default"] or "discrete"
    at = _reached(v[name], FAST)
    out.append(Claim(f"The default configuration reaches the paper's accuracy by {FAST:,} iterations.",
                     f"the learning curve of the default ({v[name]['label']}), mean over trials: MAE <= "
                     f"{PAPER['mae_pan']:g} / {PAPER['mae_tilt']:g} at a snapshot <= {FAST:,}",
                     f"reached at {at:,}" if at is not None else "not reached by then", at is not None))
    def said(o, rows) -> str:
        return (f"{o:g}" if o is not None else f"none up to {rows[-1]['speed']:g}") + " deg/s"

    onsets = {n: onset(c["fig7"], "mae_clear") for n, c in v.items()}
    top = max(onsets, key=lambda n: np.inf if onsets[n] is None else onsets[n])
    rows = v[top]["fig7"]
    out.append(Claim("The range of pursuit is wider than the paper's: Fig. 7's error grows from 30 deg/s "
                     "or more.",
                     "the onset (the paper's rule, trial 0) of Fig. 7 started clear of the eye's resets, the "
                     "curve that measures pursuit, of the widest variant >= 30 deg/s (the protocol's own Fig. 7 "
                     "is bounded by what holding the image still scores after a reset: see the floor)",
                     "; ".join(f"{c['label']}: {said(o, c['fig7'])} (as the protocol: "
                               f"{said(onset(c['fig7']), c['fig7'])})"
                               for (n, c), o in zip(v.items(), onsets.values()))
                     + f"; a perfect stabiliser: {said(onset(rows, 'floor_clear'), rows)} started clear, "
                       f"{said(onset(rows, 'floor'), rows)} as the protocol",
                     onsets[top] is None or onsets[top] >= 30))
    return out


def sensed_label(label: str) -> str:
    return f"{label} + its slip sense"


HEADER = ["model", "MAE", "SD", "median", f"tail > {TAIL:g}", "abs. bias", "MAE per trial"]


def _pt(tests: list[dict], a: str, b: str, digits: int = 2) -> str:
    return f"{mean_of(tests, a):.{digits}f} / {mean_of(tests, b):.{digits}f}"


def _row(label: str, tests: list[dict]) -> list[str]:
    """A row of the table; the bias is the mean over trials of its size (the trials' offsets
    differ in sign), blank where a test was measured before the bias was recorded."""
    bias = (" / ".join(f"{np.mean([abs(t[k]) for t in tests]):.2f}" for k in ("bias_pan", "bias_tilt"))
            if all("bias_pan" in t for t in tests) else "")
    return [label, _pt(tests, "mae_pan", "mae_tilt"), _pt(tests, "sd_pan", "sd_tilt"),
            _pt(tests, "median_pan", "median_tilt"),
            f"{mean_of(tests, 'tail_pan'):.1%} / {mean_of(tests, 'tail_tilt'):.1%}", bias,
            ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in tests)]


def write_beyond_report(rep, r: dict, preset: Preset, figs: dict) -> None:
    """The beyond section of a report (:class:`.report.Report`)."""
    v = r["variants"]
    rep.h(2, "The table: test MAE, SD, median (pan / tilt, deg/s)")
    rep.p(f"Test protocol, {preset.sequences} sequences of the held-out photographs per trial, mean over "
          f"{preset.trials} trials ({preset.iterations:,} iterations each). Each variant as this project tests it "
          f"(the averaged actor weights, the feature normaliser adapting, the eye's resets told to a model that "
          f"takes them) and paper-strict (the current weights, the normaliser frozen, nothing told). Tail: the "
          f"share of measurements that err by more than {TAIL:g} deg/s. Abs. bias: the size of the mean signed "
          f"error v_eye - v_obj of each trial, mean over trials. The servo: phase correlation between the "
          f"frames, calibrated for the body (no learning). The slip sense: each trial's default model "
          f"calibrated from its own jittered commands on {min(SENSE_SEQUENCES, preset.sequences)} sequences of the "
          f"training photographs (pursuit calibrate), its small changes read from it. The default of pursuit train: "
          f"{sensed_label(v[r['default']]['label']) if r['default'] else 'none of these'}.")
    rows = []
    for name, c in v.items():
        rows.append(_row(c["label"], c["tests"]))
        rows.append(_row(f"{c['label']}, paper-strict", c["strict"]))
    if r.get("sense"):
        rows.append(_row(sensed_label(v[r["default"]]["label"]), r["sense"]))
    rows.append(_row("calibrated servo", [r["servo"]]))
    rows.append(["the paper (1M iterations)", f"{PAPER['mae_pan']:g} / {PAPER['mae_tilt']:g}",
                 f"{PAPER['sd_pan']:g} / {PAPER['sd_tilt']:g}", "", "", "", ""])
    rep.table(HEADER, rows)
    rep.figure(figs["curves"], "Learning curves: test MAE (pan, tilt) of every snapshot, "
               f"{preset.curve_sequences} sequences each, mean and SD over trials; dashed: the paper at 1M.")
    rep.h(2, "Learning curves (mean over trials)")
    ks = sorted(set().union(*(mean_curve(c["curves"], "mae_pan")[0] for c in v.values())))
    cols = {n: dict(zip(*mean_curve(c["curves"], "mae_pan")[:2])) for n, c in v.items()}
    tilt = {n: dict(zip(*mean_curve(c["curves"], "mae_tilt")[:2])) for n, c in v.items()}
    rep.table(["iteration", *(c["label"] for c in v.values())],
              [[f"{k:,}", *(f"{cols[n][k]:.2f} / {tilt[n][k]:.2f}" if k in cols[n] else "" for n in v)]
               for k in ks])
    rep.h(2, "Fig. 7: error against object speed, every variant")
    rep.p("Constant-velocity sequences of 20 iterations carry the eye past its 25 deg reset from ~12.5 deg/s "
          "on. After a reset the eye looks at another part of the plane than its centre, and the velocity that "
          "holds the image still there is not the object's angular velocity that the protocol's error compares "
          "with: a perfect stabiliser (no perception, no delay) errs too. So Fig. 7 is measured twice: as the "
          "protocol, and with each sequence started where its pursuit reaches no reset (the eye turned against "
          "the motion), the curve that measures pursuit; the perfect stabiliser's error beside both.")
    first = next(iter(v.values()))["fig7"]
    rep.table(["speed (deg/s)", *(f"{q['speed']:g}" for q in first)],
              [[f"{c['label']}{how}", *(f"{q[key]:.2f}" for q in c["fig7"])]
               for key, how in (("mae", ""), ("mae_clear", ", started clear")) for c in v.values()]
              + [["a perfect stabiliser", *(f"{q['floor']:.2f}" for q in first)],
                 ["a perfect stabiliser, started clear", *(f"{q['floor_clear']:.2f}" for q in first)]])
    rep.figure(figs["fig7"], "Fig. 7 for every variant (trial 0): pan MAE of constant-velocity test sequences "
               "against the object speed, as the protocol (left) and started clear of the eye's resets (right); "
               "error bars one SD; grey: a perfect stabiliser.")
