"""The tests, fits and measurements behind each of the paper's figures, cached per model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ...config import Config
from ...store import checkpoint
from .plan import ANGLES, Preset, run_dir


class Lab:
    """The tests and fits of a reproduction, each cached in ``DIR/results/`` under a key
    (the model's iteration and the preset's lengths), so that a rerun reuses them."""

    def __init__(self, out: Path, preset: Preset, log=print, client=None):
        self.out, self.preset, self.log = out, preset, log
        self.results = out / "results"
        self.results.mkdir(parents=True, exist_ok=True)
        self.client = client

    def is_cached(self, name: str, key) -> bool:
        return checkpoint.read_cached(self.results / f"{name}.json", json.loads(json.dumps(key))) is not None

    def cached(self, name: str, key, compute):
        key = json.loads(json.dumps(key))             # tuples become lists, as when read back
        path = self.results / f"{name}.json"
        saved = checkpoint.read_cached(path, key)
        if saved is not None:
            return saved[0]
        self.log(f"  {name}...")
        value = compute()
        checkpoint.write_json(path, {"key": key, "value": value})
        return value

    def model(self, run: str, file: str = "model.npz") -> Path:
        return run_dir(self.out, run) / file

    def controller(self, path: Path):
        from ...protocol.controller import Controller

        return Controller.load(path)

    def map(self, fn, *args) -> list:
        """``[fn(*a) for a in zip(*args)]``, as Dask tasks on the client's workers when there
        are several calls (each test and each fit is independent and deterministic)."""
        if self.client is None or len(args[0]) <= 1:
            return [fn(*a) for a in zip(*args)]
        return self.client.gather(self.client.map(fn, *args, pure=False))

    def tests(self, jobs: list[tuple[Path, dict]]) -> list:
        """Test protocols ``(model, evaluate keywords)``, with the preset's sequences."""
        return self.map(_test_job, [str(p) for p, _ in jobs],
                        [{"sequences": self.preset.sequences, **kw} for _, kw in jobs])

    def key(self, *paths: Path, **extra) -> dict:
        from ...textures import SETS

        return {"models": [[str(p.relative_to(self.out)), checkpoint.iteration(p)] for p in paths],
                "sequences": self.preset.sequences, "sets": SETS, **extra}


_TEXTURES: dict = {}


def texture_set(which: str) -> list[np.ndarray]:
    """A bundled texture set, loaded once per process."""
    if which not in _TEXTURES:
        from ...textures import load_set

        _TEXTURES[which] = load_set(which)
    return _TEXTURES[which]


def _test_job(path: str, kw: dict):
    """One test protocol on one model, on the held-out textures (``kw["set"]``, default 'test'),
    paper-strict if ``kw["paper_strict"]`` (:meth:`pursuit.protocol.controller.Controller.load`)."""
    from ...engine.timing import single_threaded_libraries
    from ...protocol.controller import Controller
    from ...protocol.evaluation import evaluate

    kw = dict(kw)
    textures = texture_set(kw.pop("set", "test"))
    strict = kw.pop("paper_strict", False)
    with single_threaded_libraries():
        return evaluate(Controller.load(path, paper_strict=strict), textures=textures, seed=0, **kw)


def sensed_test_job(path: str, kw: dict):
    """The test protocol of a model with a slip sense calibrated here (``kw["calibrate"]``
    sequences of the training photographs, :func:`pursuit.training.calibration.calibrate`); the model file
    is left as it is."""
    from ...engine.timing import single_threaded_libraries
    from ...protocol.controller import Controller
    from ...protocol.evaluation import evaluate
    from ...training.calibration import calibrate

    kw = dict(kw)
    n = kw.pop("calibrate")
    with single_threaded_libraries():
        ctrl = Controller.load(path)
        s = ctrl.config.sense                   # [sense] as pursuit train would calibrate it
        ctrl.sense = calibrate(ctrl, n, s.sigma, textures=texture_set("train"), ridge=s.ridge, small=s.small,
                               span=s.span, wide=s.wide, trial_sequences=s.trial_sequences,
                               confidence=s.confidence)
        return evaluate(ctrl, textures=texture_set("test"), seed=0, **kw)


def fig5_accuracy(lab: Lab) -> dict:
    """Test errors of the initial and the trained two-scale models (Fig. 5), every trial."""
    paths = [lab.model(f"two_scale/seed{s}") for s in range(lab.preset.trials)]
    initial = lab.model("two_scale/seed0", "initial.npz")

    def compute():
        from ...textures import TEST

        n = len(paths)
        first, *rest = lab.tests([(p, {}) for p in (initial, *paths)] + [(p, {"set": "low_texture"}) for p in paths])
        trials, probe = rest[:n], rest[n:]
        return {"initial": first.summary(), "errors_initial": first.errors.tolist(),
                "trials": [t.summary() for t in trials], "errors_trained": trials[0].errors.tolist(),
                "per_texture": trials[0].per_texture(list(TEST)),
                "low_texture": [t.summary() for t in probe]}

    return lab.cached("fig5_accuracy", lab.key(initial, *paths), compute)


def fig6_examples(lab: Lab) -> dict:
    """Two constant-velocity test sequences (Fig. 6): anaglyphs at the start and the end, velocities."""
    from ...model.world import gaze_angles
    from ...protocol.evaluation import SEQUENCE, test_world
    from ...textures import TEST

    path = lab.model("two_scale/seed0")
    # (test texture, object velocity deg/s, starting gaze deg): the gaze starts where the 20
    # iterations of pursuit will not reach an eye reset (25 deg pan, 15 tilt), as in the paper's figure
    cases = ((0, (15.0, 6.0), (-14.0, -5.0)), (1, (-20.0, -8.0), (18.0, 7.0)))

    def compute():
        ctrl = lab.controller(path)
        value, images = [], {}
        for n, (tex, velocity, gaze) in enumerate(cases):
            world = test_world(ctrl.config, [texture_set("test")[tex]], 0, constant=True)
            world.eye[:] = gaze
            world.obj[:] = gaze_angles(*world.eye)         # the object where the eye looks
            world.obj_velocity = np.array(velocity)
            ctrl.reset()
            frames, eye, obj = [], [], []
            for _ in range(SEQUENCE):
                frame = world.frame()
                frames.append(frame)
                command = ctrl.step(frame)
                eye.append(world.eye_velocity.tolist())
                obj.append(world.obj_velocity.tolist())
                world.advance(command)
            images[f"start{n}"] = np.stack(frames[0:2])
            images[f"end{n}"] = np.stack(frames[-2:])
            value.append({"texture": TEST[tex], "eye": eye, "object": obj})
        np.savez_compressed(lab.results / "fig6_frames.npz", **images)
        return value

    if not (lab.results / "fig6_frames.npz").exists():          # the pictures go with the numbers
        (lab.results / "fig6_examples.json").unlink(missing_ok=True)
    return lab.cached("fig6_examples", lab.key(path, cases=cases), compute)


def fig7_speed(lab: Lab) -> dict:
    """Pan MAE against object speed, constant-velocity sequences (Fig. 7)."""
    path = lab.model("two_scale/seed0")

    def compute():
        res = lab.tests([(path, {"constant": True, "speed": float(s)}) for s in lab.preset.speeds])
        rows = []
        for s, r in zip(lab.preset.speeds, res):
            e = np.abs(r.errors[:, 0])
            rows.append({"speed": float(s), "mae": float(e.mean()), "sd": float(e.std())})
        return rows

    rows = lab.cached("fig7_speed", lab.key(path, speeds=list(lab.preset.speeds)), compute)
    floor = lab.cached("fig7_floor", lab.key(path, speeds=list(lab.preset.speeds)),
                       lambda: stabiliser_floor(lab.controller(path).config, lab.preset.speeds, lab.preset.sequences))
    return [q | f for q, f in zip(rows, floor)]


def stabiliser_floor(cfg, speeds, sequences: int) -> list[dict]:
    """Fig. 7 of a perfect stabiliser in ``cfg``'s world (:func:`pursuit.protocol.evaluation.perfect_stabiliser`,
    the sequences of the model's test): per speed its pan MAE as the protocol measures it
    (``floor``) and started clear of the eye's resets (``floor_clear``)."""
    from ...protocol.evaluation import perfect_stabiliser

    tex = texture_set("test")

    def pan(clear: bool, s) -> float:
        return float(perfect_stabiliser(cfg, sequences, 0, tex, True, float(s), clear).mae[0])

    return [{"floor": pan(False, s), "floor_clear": pan(True, s)} for s in speeds]


def models_along(d: Path) -> list[Path]:
    """A run's models along training, one per iteration, in order: initial, snapshots, final.

    The final model and the last snapshot are often the same iteration; the first one listed is kept.
    """
    unique = {}
    for p in [d / "initial.npz", *sorted((d / "snapshots").glob("model_*.npz")), d / "model.npz"]:
        unique.setdefault(checkpoint.iteration(p), p)
    return [unique[k] for k in sorted(unique)]


def fig8_scales(lab: Lab) -> dict:
    """Test MAE along training for the fine-only, coarse-only and two-scale models (Fig. 8)."""
    out = {}
    for model in ("fine", "coarse", "two_scale"):
        paths = models_along(run_dir(lab.out, f"{model}/seed0"))

        def compute(paths=paths):
            res = lab.tests([(q, {"constant": True}) for q in paths])
            return [{"iteration": checkpoint.iteration(q),
                     **{m: r.summary()[m] for m in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt")}}
                    for q, r in zip(paths, res)]

        out[model] = lab.cached(f"fig8_{model}", lab.key(*paths), compute)
    return out


def _policy_weights(path: Path) -> dict:
    """The actor weights and the feature layout of a model."""
    state = checkpoint.load(path)
    cfg = Config.from_saved(state["config"])
    ac = state["agent"]["ac"]
    sizes = {s: getattr(cfg.coding, s).n_bases for s in cfg.coding.active}
    return {"pan": np.asarray(ac["W_pan"]), "tilt": np.asarray(ac["W_tilt"]), "sizes": sizes, "cfg": cfg,
            "bases": {s: np.asarray(state["agent"]["coders"][s]["D"]) for s in cfg.coding.active}}


def fig9_weights(lab: Lab) -> dict:
    """Norm of each action's weight vector over the coarse and the fine features (Fig. 9)."""
    paths = [lab.model(f"two_scale/seed{s}") for s in range(lab.preset.trials)]

    def compute():
        value = {}
        for axis in ("pan", "tilt"):
            per_trial = []
            for p in paths:
                w = _policy_weights(p)
                n_coarse = w["sizes"]["coarse"]
                W = w[axis]
                per_trial.append({"coarse": np.linalg.norm(W[:, :n_coarse], axis=1).tolist(),
                                  "fine": np.linalg.norm(W[:, n_coarse:], axis=1).tolist()})
            cfg = w["cfg"].actor_critic
            value[axis] = {"actions": list(getattr(cfg, f"{axis}_actions")), "trials": per_trial}
        return value

    return lab.cached("fig9_weights", lab.key(*paths), compute)


def _curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return (np.array([int(r["iteration"]) for r in rows]), np.array([float(r["mae_pan"]) for r in rows]))


def rows_within(k: np.ndarray, lo: int, hi: int, last: bool = False) -> np.ndarray:
    """The rows with ``lo < k <= hi``; if there are none, the row nearest to that window
    (the last one before it with ``last``, else the first one after it)."""
    m = (k > lo) & (k <= hi)
    if not m.any():
        i = np.searchsorted(k, hi, side="right") - 1 if last else np.searchsorted(k, lo, side="right")
        m[min(max(i, 0), len(k) - 1)] = True
    return m


def fig10_perturbation(lab: Lab) -> dict:
    """Pan training MAE through the 30 and 90 degree rotations, mean and SD over trials (Fig. 10)."""
    p = lab.preset
    out = {}
    for angle in ANGLES:
        runs = [f"rot{angle}/seed{s}" for s in range(p.trials)]
        paths = [lab.model(r) for r in runs]

        def compute(runs=runs, paths=paths):
            curves = [_curve(run_dir(lab.out, r) / "metrics.csv") for r in runs]
            k = curves[0][0]
            for c in curves[1:]:
                k = np.intersect1d(k, c[0])
            mae = np.array([c[1][np.isin(c[0], k)] for c in curves])
            # windows of 10 % of the nominal training before the perturbation and at the end,
            # the first 20 % after it for the peak
            span = max(p.iterations // 10, 1)
            pre = mae[:, rows_within(k, p.iterations - span, p.iterations, last=True)].mean(axis=1)
            peak = mae[:, rows_within(k, p.iterations, p.iterations + 2 * span)].max(axis=1)
            final = mae[:, rows_within(k, p.perturbed_iterations - span, p.perturbed_iterations, last=True)].mean(axis=1)
            tests = [t.summary() for t in lab.tests([(q, {}) for q in paths])]
            return {"iteration": k.tolist(), "mean": mae.mean(0).tolist(), "sd": mae.std(0).tolist(),
                    "pre": pre.tolist(), "peak": peak.tolist(), "final": final.tolist(), "tests": tests}

        out[str(angle)] = lab.cached(f"fig10_rot{angle}", lab.key(*paths), compute)
    return out


def _orientations(path: Path) -> dict:
    from ...diagnostics.gabor import fit_bases

    w = _policy_weights(path)
    orientation, explained, scale, norm = [], [], [], []
    n0 = 0
    for s, n in w["sizes"].items():
        side = getattr(w["cfg"].coding, s).patch
        fit = fit_bases(w["bases"][s], side)
        orientation += fit.orientation.tolist()
        explained += fit.explained.tolist()
        scale += [s] * n
        norm += np.linalg.norm(w["pan"][:, n0:n0 + n], axis=0).tolist()
        n0 += n
    norm = np.array(norm)
    return {"orientation": orientation, "explained": explained, "scale": scale,
            "norm": (norm / norm.max()).tolist()}


def _histogram(orientation, weights=None, width: float = 10.0) -> np.ndarray:
    edges = np.arange(-90.0, 90.0 + width, width)
    return np.histogram(np.asarray(orientation), edges, weights=weights)[0].astype(float)


def orientation_shift(nominal: dict, perturbed: dict, weighted: bool, width: float = 10.0) -> float:
    """The circular lag (deg, period 180) that best aligns the perturbed orientation
    histogram with the nominal one (pan weight norms as weights, or counts)."""
    a = _histogram(nominal["orientation"], nominal["norm"] if weighted else None, width)
    b = _histogram(perturbed["orientation"], perturbed["norm"] if weighted else None, width)
    a, b = a - a.mean(), b - b.mean()
    scores = [float(np.dot(np.roll(a, k), b)) for k in range(len(a))]
    from ...diagnostics.gabor import wrap

    return float(wrap(width * int(np.argmax(scores))))


def fig11_orientations(lab: Lab) -> dict:
    """Gabor orientation of every basis against its pan weight norm, nominal and after
    each perturbation (Fig. 11), and the shift of the distributions."""
    models = {"nominal": lab.model("two_scale/seed0"), **{str(a): lab.model(f"rot{a}/seed0") for a in ANGLES}}
    missing = [n for n, p in models.items() if not lab.is_cached(f"fig11_{n}", lab.key(p))]
    fitted = dict(zip(missing, lab.map(_orientations, [models[n] for n in missing])))
    value = {name: lab.cached(f"fig11_{name}", lab.key(p), lambda name=name: fitted[name])
             for name, p in models.items()}
    shifts = {str(a): {"weights": orientation_shift(value["nominal"], value[str(a)], True),
                       "density": orientation_shift(value["nominal"], value[str(a)], False)}
              for a in ANGLES}
    return {"models": value, "shifts": shifts}
