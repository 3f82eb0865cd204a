"""Self-calibration on the body (``pursuit reproduce --preset body``, docs/body.md).

After the nominal training each trial's model is branched seven ways: the lens or
the motors change (:data:`.plan.BODY_CHANGES`, never told to the model) and
training goes on. For each change this measures

- the training error through the change (mean over trials): its level before,
  its peak after, its level at the end, and when it came back;
- the test protocol on each trial: the nominal model in the old body (before),
  the same model in the new body (just after), the continued model in the new
  body (recovered);
- the calibrated visual servo (:mod:`pursuit.protocol.servo`), in the old body, in the new
  body with its old calibration, and recalibrated for the new body.

The training error of a change is the mean of the pan and the tilt MAE (a
change of one motor moves mostly one axis, a change of the lens both).

Then the same seven changes made while a model works, at test only
(:mod:`pursuit.experiments.adaptation`): ``pursuit train``'s default (``default/seed{s}``)
and the paper's model, each frozen and adapting (``Controller.load(path, adapt=True)``),
the body changed after ``preset.adapt_frames[0]`` frames of the test, unannounced; and
each in the body it knows, adapting and not.
"""

from __future__ import annotations

import csv
import dataclasses
import shutil
from pathlib import Path

import numpy as np

from ...config import BodyConfig, Config
from .analyses import Lab, rows_within, texture_set
from .claims import Claim
from .plan import BODY_CHANGES, Preset, run_dir

RECOVERED = 0.9     # "recovers": the end level undoes more than this fraction of the rise
DISTURBED = 1.25    # a rise counts if the peak exceeds the level before by this factor: the training
                    # MAE of one window of 1000 measurements swings by ~+-20 % from one to the next


def _body(sets: tuple) -> dict:
    """The body fields a change sets, as a dict of BodyConfig keywords."""
    return dataclasses.asdict(Config().override(list(sets)).body) | {"change_at": 0}


def _model_test(path: str, body: dict | None, sequences: int, adapt: bool = False) -> dict:
    """The test protocol of one model, in its own body (``None``) or in ``body``; ``adapt``:
    adapting to its body as it works."""
    from ...engine.timing import single_threaded_libraries
    from ...protocol.controller import Controller
    from ...protocol.evaluation import evaluate

    with single_threaded_libraries():
        r = evaluate(Controller.load(path, adapt=adapt), sequences, 0, texture_set("test"),
                     body=None if body is None else BodyConfig(**body))
    return r.summary()


def _servo_test(calibration: dict, body: dict, sequences: int) -> dict:
    """The test protocol of the servo calibrated for ``calibration``, run in ``body``."""
    from ...protocol.evaluation import evaluate
    from ...protocol.servo import VisualServo

    r = evaluate(VisualServo(Config(), BodyConfig(**calibration)), sequences, 0, texture_set("test"),
                 body=BodyConfig(**body))
    return r.summary()


def _curves(lab: Lab, runs: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Iterations common to the runs' metrics, and the (trials, rows) pan and tilt MAE."""
    rows = []
    for r in runs:
        with open(run_dir(lab.out, r) / "metrics.csv", newline="") as f:
            rows.append({int(q["iteration"]): (float(q["mae_pan"]), float(q["mae_tilt"])) for q in csv.DictReader(f)})
    k = np.array(sorted(set.intersection(*(set(r) for r in rows))))
    pan = np.array([[r[i][0] for i in k] for r in rows])
    tilt = np.array([[r[i][1] for i in k] for r in rows])
    return k, pan, tilt


def recovery(k: np.ndarray, e: np.ndarray, preset: Preset, end: int | None = None) -> dict:
    """Before, peak, end and the recovery of a training-error curve ``e`` (one per row of ``k``)
    through a change at ``preset.iterations``, the training continued to ``end`` (default:
    ``preset.perturbed_iterations``).

    before: mean over the last 10 % of the nominal training; peak: the maximum in the first
    half of the continued training; end: the mean over its last fifth; recovered: the end
    undoes more than 90 % of the rise; recovered_at: the first iteration after the peak
    whose error is back within 10 % of the rise (None if none is); disturbed: the peak exceeds
    the level before by more than the windows' own swing (:data:`DISTURBED`), else there was
    nothing to recover from."""
    p = preset
    last = p.perturbed_iterations if end is None else end
    span = last - p.iterations
    before = float(e[rows_within(k, p.iterations - max(p.iterations // 10, 1), p.iterations, last=True)].mean())
    after = rows_within(k, p.iterations, p.iterations + max(span // 2, 1))
    peak = float(e[after].max())
    end = float(e[rows_within(k, last - max(span // 5, 1), last, last=True)].mean())
    rise = peak - before
    level = before + (1 - RECOVERED) * rise
    i_peak = int(np.flatnonzero(after)[np.argmax(e[after])])
    back = np.flatnonzero((np.arange(len(k)) > i_peak) & (e <= level))
    disturbed = peak > DISTURBED * before
    undone = float((peak - end) / rise) if disturbed else None
    return {"before": before, "peak": peak, "end": end, "undone": undone, "disturbed": bool(disturbed),
            "recovered": bool(not disturbed or end <= level),
            "recovered_at": int(k[back[0]]) if disturbed and len(back) else None}


def body_changes(lab: Lab) -> dict:
    """Every change: its curves, their recovery, the model's and the servo's tests (module docstring)."""
    p = lab.preset
    ideal = dataclasses.asdict(BodyConfig())
    parents = [lab.model(f"two_scale/seed{s}") for s in range(p.trials)]
    n = p.sequences

    def nominal():
        tests = lab.map(_model_test, [str(q) for q in parents], [None] * len(parents), [n] * len(parents))
        servo = _servo_test(ideal, ideal, n)
        return {"tests": tests, "servo": servo}

    base = lab.cached("body_nominal", lab.key(*parents, servo=1), nominal)
    out = {"nominal": base, "changes": {}, "adapt": adaptation_tests(lab),
           "trained_unchanged": trained_adapting(lab, "unchanged", ideal)}
    for name, (label, sets) in BODY_CHANGES.items():
        runs = [f"body/{name}/seed{s}" for s in range(p.trials)]
        paths = [lab.model(r) for r in runs]
        body = _body(sets)

        def compute(paths=paths, body=body):
            m = len(paths)
            tests = lab.map(_model_test, [str(q) for q in parents + paths], [body] * m + [None] * m, [n] * 2 * m)
            servo_old, servo_new = lab.map(_servo_test, [ideal, body], [body, body], [n, n])
            return {"just_after": tests[:m], "recovered": tests[m:], "servo_old": servo_old, "servo_new": servo_new}

        c = dict(lab.cached(f"body_{name}", lab.key(*parents, *paths, body=body, servo=1), compute))
        c.update(_curve_summary(lab, runs, p.perturbed_iterations))
        c["trained_adapting"] = trained_adapting(lab, name, body)
        out["changes"][name] = {"label": label, "sets": list(sets), **c}
    return out


def _curve_summary(lab: Lab, runs: list[str], end: int) -> dict:
    """The runs' training curves through the change (mean and SD over trials) and their recovery
    (:func:`recovery`), from their metrics each time (cheap)."""
    k, pan, tilt = _curves(lab, runs)
    both = (pan + tilt) / 2
    p = lab.preset
    return {"iteration": k.tolist(), "mean": both.mean(0).tolist(), "sd": both.std(0).tolist(),
            "pan": pan.mean(0).tolist(), "pan_sd": pan.std(0).tolist(),
            "tilt": tilt.mean(0).tolist(), "tilt_sd": tilt.std(0).tolist(),
            "recovery": recovery(k, both.mean(0), p, end), "trials": [recovery(k, e, p, end) for e in both]}


def trained_adapting(lab: Lab, name: str, body: dict) -> dict:
    """The default trained on through a change, adapting (``training.adapt``): its training
    curves, and each trial's test in the changed body, adapting from what it learned."""
    p = lab.preset
    runs = [f"body_adapt/{name}/seed{s}" for s in range(p.trials)]
    paths = [lab.model(r) for r in runs]
    m = len(paths)

    def compute():
        return {"tests": lab.map(_model_test, [str(q) for q in paths], [None] * m, [p.sequences] * m, [True] * m)}

    c = dict(lab.cached(f"body_adapt_{name}", lab.key(*paths, body=body), compute))
    c.update(_curve_summary(lab, runs, p.iterations + p.adapt_training))
    return c


MODEL_SETS = {"default": ("pursuit train's default", "default"), "paper": ("the paper's model", "two_scale")}


def with_body_sense(src: str, dst: str) -> str:
    """``src`` itself where it holds a body sense; else ``dst``, a copy of it with one calibrated
    (once: a copy of the same iteration is reused)."""
    from ...engine.timing import single_threaded_libraries
    from ...store import checkpoint
    from ...training.calibration import calibrate_body_run

    state = checkpoint.load(src)
    if "body_sense" in state:
        return src
    out = Path(dst)
    if out.exists() and checkpoint.iteration(out) == int(state["iteration"]) and "body_sense" in checkpoint.load(out):
        return dst
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".part.npz")
    shutil.copyfile(src, tmp)
    with single_threaded_libraries():
        calibrate_body_run(tmp)
    tmp.replace(out)
    return dst


def adaptation_tests(lab: Lab) -> dict:
    """For the default and the paper's models: every change made while they work, adapting
    and frozen, beside the servo; and the unchanged body, adapting and not (module docstring)."""
    return {kind: adaptation_test(lab, kind) for kind in MODEL_SETS}


def adaptation_test(lab: Lab, kind: str) -> dict:
    """One of :data:`MODEL_SETS` through every change made while it works, and unchanged."""
    from ..adaptation import through_changes, without_change

    p = lab.preset
    before, after, window = p.adapt_frames
    sources = [lab.model(f"{MODEL_SETS[kind][1]}/seed{s}") for s in range(p.trials)]

    def compute():
        copies = lab.map(with_body_sense, [str(q) for q in sources],
                         [str(lab.results / "adapt" / f"{kind}_seed{s}.npz") for s in range(p.trials)])
        return {"changes": through_changes(copies, list(BODY_CHANGES), before, after, window, lab.map),
                "unchanged": without_change(copies, p.adapt_sequences, lab.map)}

    return lab.cached(f"adapt_{kind}", lab.key(*sources, frames=list(p.adapt_frames),
                                               unchanged=p.adapt_sequences), compute)


def adaptation_claims(r: dict) -> list[Claim]:
    """Per change, of the default adapting at test: back within 3,000 frames; better than the
    servo with its old calibration where the change touches it; within 1.5x of the servo
    recalibrated. And adapting costs nothing in the body it knows."""
    from ..adaptation import mean_error

    out = []
    res = r["default"]
    for name, c in res["changes"]["changes"].items():
        a = c["adapting"]
        out.append(Claim(f"The default, adapting while it works, is back after the change ({c['label']}) "
                         "within 3,000 frames.",
                         "the first window of frames after the change whose MAE (mean of pan and tilt, mean over "
                         "trials) is within 1.25x the level before it, or within 0.3 deg/s, and from which the mean of "
                         "the later windows stays within it, ends by frame 3,000",
                         f"before {np.mean(a['before']):.2f}, just after {np.mean(a['just_after']):.2f} deg/s; "
                         + ("not back" if a["back_at"] is None else f"back after {a['back_at']:,} frames"),
                         a["back_at"] is not None and a["back_at"] <= 3000))
        late = float(np.mean(a["after_3000"]))
        old, new = (float(mean_error([c[k]])[0]) for k in ("servo_old", "servo_new"))
        # a barrel lens leaves the servo's calibration (the pixels per degree at the centre, the motors) as it was
        touches = not any(x.startswith("body.lens_k1") for x in BODY_CHANGES[name][1])
        out.append(Claim(f"With that change ({c['label']}), the adapting default "
                         + ("beats the servo with its old calibration and " if touches else "")
                         + "is within 1.5x of the servo recalibrated.",
                         "MAE (mean of pan and tilt) from 3,000 frames after the change on: "
                         + ("below the old servo's and " if touches else "") + "at most 1.5x the recalibrated servo's",
                         f"model {late:.2f}, servo old {old:.2f}, recalibrated {new:.2f} deg/s",
                         (late < old or not touches) and late <= 1.5 * new))
    u = res["unchanged"]
    f, a = u["frozen"], u["adapting"]
    out.append(Claim("In the body it knows, adapting costs the default nothing.",
                     f"test MAE on {u['sequences']} sequences per trial, adapting against frozen: the sum of the axes "
                     "no worse than the frozen model's by more than 0.1 deg/s",
                     f"frozen {f['mae_pan']:.2f} / {f['mae_tilt']:.2f}, adapting {a['mae_pan']:.2f} / "
                     f"{a['mae_tilt']:.2f} deg/s",
                     a["mae_pan"] + a["mae_tilt"] <= f["mae_pan"] + f["mae_tilt"] + 0.1))
    return out


def _share(undone: float | None) -> str:
    return "no rise" if undone is None else f"{undone:.0%}"


def mean_of(tests: list[dict], key: str) -> float:
    return float(np.mean([t[key] for t in tests]))


def _pt(tests) -> str:
    """'pan / tilt' MAE of one test summary or the mean of several."""
    tests = tests if isinstance(tests, list) else [tests]
    return f"{mean_of(tests, 'mae_pan'):.2f} / {mean_of(tests, 'mae_tilt'):.2f}"


def body_claims(r: dict, preset: Preset) -> list[Claim]:
    """Per change: does the model recover by itself, and does it end better than the servo that
    kept its calibration; then those of the default adapting at test (:func:`adaptation_claims`)."""
    out = []
    for name, c in r["changes"].items():
        rec = c["recovery"]
        when = (f"back within 10 % of the rise at {rec['recovered_at']:,}" if rec["recovered_at"] is not None
                else "never back within 10 % of the rise")
        if rec["disturbed"]:
            what = f"{rec['undone']:.0%} of the rise undone; {when}"
        else:
            what = f"no rise: the peak is within {DISTURBED:g}x the level before, nothing to recover from"
        out.append(Claim(f"After a change of the body ({c['label']}), training recovers by itself (or the "
                         "change does not disturb it).",
                         "training MAE (mean of pan and tilt, mean over trials): either the peak in the first "
                         f"half of the continued training stays within {DISTURBED:g}x the level before the "
                         f"change, or the level over its last fifth undoes more than {RECOVERED:.0%} of the rise",
                         f"before {rec['before']:.2f}, peak {rec['peak']:.2f}, end {rec['end']:.2f} deg/s "
                         f"({what}); undone per trial: " + ", ".join(_share(t["undone"]) for t in c["trials"]),
                         rec["recovered"]))
        aec = (mean_of(c["recovered"], "mae_pan") + mean_of(c["recovered"], "mae_tilt")) / 2
        servo = (c["servo_old"]["mae_pan"] + c["servo_old"]["mae_tilt"]) / 2
        out.append(Claim(f"With that change ({c['label']}), the model after its recovery tracks better than a "
                         "servo that keeps its calibration.",
                         "test MAE, mean of pan and tilt: the continued model (mean over trials) below the "
                         "servo calibrated for the old body",
                         f"model {_pt(c['recovered'])}, servo {_pt(c['servo_old'])} deg/s (pan / tilt)",
                         aec < servo))
    return out + (trained_adapting_claims(r, preset) + adaptation_claims(r["adapt"]) if "adapt" in r else [])


def trained_adapting_claims(r: dict, preset: Preset) -> list[Claim]:
    """Per change, of the default trained on adapting: its test in the changed body is back
    within 1.25x (or 0.3 deg/s) of its level before the change, as at test (:func:`adaptation_claims`)."""
    from ..adaptation import BACK, OR_WITHIN

    b = _trained_before(r)
    level = (b["mae_pan"] + b["mae_tilt"]) / 2
    bound = max(BACK * level, level + OR_WITHIN)
    end = preset.iterations + preset.adapt_training
    u = r["trained_unchanged"]["tests"]
    e = (mean_of(u, "mae_pan") + mean_of(u, "mae_tilt")) / 2
    out = [Claim(f"The default, trained on adapting to {end:,} with its body unchanged, tracks as well as before.",
                 f"its test MAE (mean of pan and tilt, mean over trials), adapting, within {BACK:g}x the default's "
                 f"before, or within {OR_WITHIN:g} deg/s of it",
                 f"before {level:.2f}, at {end:,} {e:.2f} deg/s ({_pt(u)} pan / tilt)", e <= bound)]
    for c in r["changes"].values():
        tests = c["trained_adapting"]["tests"]
        e = (mean_of(tests, "mae_pan") + mean_of(tests, "mae_tilt")) / 2
        out.append(Claim(f"The default, trained on adapting through the change ({c['label']}), is back by "
                         f"{end:,} iterations.",
                         f"its test MAE (mean of pan and tilt, mean over trials), adapting, within {BACK:g}x the "
                         f"default's before the change, or within {OR_WITHIN:g} deg/s of it",
                         f"before {level:.2f}, at {end:,} {e:.2f} deg/s ({_pt(tests)} pan / tilt)", e <= bound))
    return out


def write_body_report(rep, r: dict, preset: Preset, figs: dict) -> None:
    """The body section of a report (:class:`.report.Report`)."""
    nominal = r["nominal"]
    rep.h(2, "The table: test MAE pan / tilt (deg/s)")
    rep.p(f"Test protocol, {preset.sequences} sequences of the held-out photographs; the model's columns are the "
          f"mean over {preset.trials} trials. Before: the nominal model ({preset.iterations:,} iterations) in the "
          f"body it trained in. Just after: the same model in the changed body. Recovered: trained on in the "
          f"changed body to {preset.perturbed_iterations:,}, when its training error came back (iteration) if it did. "
          f"Servo: phase correlation, calibrated for the old body (its error there: {_pt(nominal['servo'])}), then "
          f"recalibrated for the new one.")
    rows = []
    for name, c in r["changes"].items():
        at = c["recovery"]["recovered_at"]
        when = f" ({at:,})" if at is not None else " (not back)" if c["recovery"]["disturbed"] else " (no rise)"
        rows.append([c["label"], _pt(nominal["tests"]), _pt(c["just_after"]), _pt(c["recovered"]) + when,
                     _pt(c["servo_old"]), _pt(c["servo_new"])])
    rep.table(["change", "model before", "model just after", "model recovered (iteration)",
               "servo, old calibration", "servo, recalibrated"], rows)
    rep.figure(figs["recovery"], "Training MAE (windows of 1000 measurements) of pan and tilt through each change "
               "of the body, mean and SD over trials; dashed: the change; green: where the mean of the two axes "
               "came back within 10 % of its rise.")
    rep.figure(figs["tests"], "Test MAE (mean of pan and tilt) of the model and of the servo, for each change.")
    rep.h(2, "Per trial")
    rep.table(["change", "trial", "just after", "recovered", "training: before / peak / end", "undone"],
              [[c["label"], str(s), _pt(a), _pt(b), f"{t['before']:.2f} / {t['peak']:.2f} / {t['end']:.2f}",
                _share(t["undone"])]
               for c in r["changes"].values()
               for s, (a, b, t) in enumerate(zip(c["just_after"], c["recovered"], c["trials"]))])
    if "adapt" in r:
        _write_trained_adapting(rep, r, preset, figs)
        _write_adaptation(rep, r["adapt"], figs)


def _trained_before(r: dict) -> dict:
    """The default before any change: its frozen test in the body it knows (the unchanged check)."""
    return r["adapt"]["default"]["unchanged"]["frozen"]


def _write_trained_adapting(rep, r: dict, preset: Preset, figs: dict) -> None:
    end = preset.iterations + preset.adapt_training
    before = _trained_before(r)
    rep.h(2, "The default trained on through the change, adapting")
    rep.p(f"pursuit train's default ({preset.iterations:,} iterations), its body changed, trained on to {end:,} "
          "with training.adapt: it fits how its body maps its commands as it learns, as a controller loaded with "
          "adapt=True does. Test protocol, held-out photographs, mean over trials; the test adapting, from what "
          f"training learned of the body. Before: the default frozen in the body it knows "
          f"({r['adapt']['default']['unchanged']['sequences']} sequences per trial). Training MAE over windows of "
          "100 measurements (1,000 iterations): its level before the change, its peak and its end, and the "
          "iteration where it came back within 10 % of the rise. The control is trained on alike with its body "
          "unchanged: what training on costs by itself.")
    u = r["trained_unchanged"]
    rows = [["body unchanged (the control)", f"{before['mae_pan']:.2f} / {before['mae_tilt']:.2f}",
             _pt(u["tests"]), f"{u['recovery']['before']:.2f} / - / {u['recovery']['end']:.2f}", "-",
             _pt(r["nominal"]["servo"]), _pt(r["nominal"]["servo"])]]
    for c in r["changes"].values():
        t = c["trained_adapting"]
        rec = t["recovery"]
        at = rec["recovered_at"]
        when = f"{at:,}" if at is not None else "not back" if rec["disturbed"] else "no rise"
        rows.append([c["label"], f"{before['mae_pan']:.2f} / {before['mae_tilt']:.2f}", _pt(t["tests"]),
                     f"{rec['before']:.2f} / {rec['peak']:.2f} / {rec['end']:.2f}", when,
                     _pt(c["servo_old"]), _pt(c["servo_new"])])
    rep.table(["change", "default before", f"trained on adapting, at {end:,}", "training: before / peak / end",
               "training back at", "servo, old calibration", "servo, recalibrated"], rows)
    rep.figure(figs["recovery_adapting"], "Training MAE (windows of 100 measurements after the change) of pan and "
               "tilt of the default trained on adapting through each change, mean and SD over trials; dashed: the "
               "change; green: where the mean of the two axes came back within 10 % of its rise.")


def _write_adaptation(rep, r: dict, figs: dict) -> None:
    from ..adaptation import table

    rep.h(2, "Adapting while it works: the body changes during a test")
    first = next(iter(r.values()))["changes"]
    rep.p(f"Test protocol on the held-out photographs: {first['before']:,} frames in the body the model knows, "
          f"then the changed body for {first['after']:,} frames, unannounced. The model adapting "
          "(Controller.load(path, adapt=True): it fits how its body maps its commands from the frames and its own "
          "commands) and frozen; the servo in the changed body, with its old calibration and recalibrated. MAE "
          f"pan / tilt (deg/s), mean over trials; windows of {first['window']} frames. Back after: the end of the "
          "first window after the change within 1.25x the level before, or within 0.3 deg/s, from which the mean "
          "of the later windows stays within it.")
    for kind, (label, _) in MODEL_SETS.items():
        rep.h(3, label)
        head, rows = table(r[kind]["changes"])
        rep.table(head, rows)
        u = r[kind]["unchanged"]
        rep.p(f"The body unchanged, {u['sequences']} sequences per trial: frozen "
              f"{u['frozen']['mae_pan']:.2f} / {u['frozen']['mae_tilt']:.2f}, adapting "
              f"{u['adapting']['mae_pan']:.2f} / {u['adapting']['mae_tilt']:.2f} deg/s.")
        rep.figure(figs[f"adapt_{kind}"], f"{label}: the error per window of frames after each change, adapting and "
                   "frozen (the band: the trials' range), beside the servo.")
