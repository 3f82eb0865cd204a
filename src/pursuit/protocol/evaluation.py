"""The test protocol of paper §3.2 (docs/design.md §5), run through the Controller API.

Bases and weights frozen, greedy policy, held-out textures. 200 sequences;
each draws a new texture and object velocity, lasts 20 iterations and reverses
the velocity at iteration 10. The error ``|v_eye - v_obj|`` per axis is measured
at the last iteration before each velocity change (iterations 10 and 20 of a
sequence): 400 measurements. The eye carries its state from one sequence to the
next, as in training; it starts at rest, looking straight ahead. With
``reset_each_sequence`` the controller is reset before every sequence instead
(as a driver that treats each sequence as a new scene would do); the eye
itself is left where it is.

Two variants serve the paper's Figs. 7 and 8 ("testing sequences of constant
object velocity"): ``constant=True`` keeps each sequence's velocity for all 20
iterations and measures once, at its end; ``speed=s`` gives every sequence the
object velocity ``(+-s, 0)`` deg/s (the sign drawn), the pan axis of Fig. 7.

The body (``cfg.body``: the lens and the motors) is the one the model trained in
at its checkpoint (a body that changes at ``body.change_at`` holds in the test of a
model trained past it), or the one given as ``body``: a model tested in a body it
never saw, or the calibrated servo of :mod:`pursuit.protocol.servo` in a changed body.

Any :class:`~pursuit.protocol.controller.Controller` can be tested: the protocol calls
only ``reset()`` and ``step(frame, eye_reset=...)``. It tells the controller when the
eye was re-centred between two frames (``eye_reset=True``, the robot's efference copy,
docs/design.md §6); what a controller does with it is its own (a model's: ``[jumps]``).
The world (camera, eye limits, schedule, body) is the one given (``config``), else the
controller's own ``config``, else the defaults.

A diagnostic that is not the paper's protocol: ``hold_on_jumps`` tells the
controller (``step(frame, hold=True)``, the trained model's controller only) when the
frame pair spans a jump of the image, an eye reset or the texture change that starts
a sequence, and it takes no action there. The difference to the protocol's result is
what those pairs cost.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..build import build_world
from ..config import BodyConfig, Config
from ..model.world import IDEAL_BODY, World, gaze_angles
from ..textures import load_set
from .controller import Controller

# the paper's trained model after 1M iterations (§3.2.1), deg/s
PAPER = {"mae_pan": 2.6, "sd_pan": 2.4, "mae_tilt": 2.2, "sd_tilt": 1.7}
SEQUENCE = 20  # iterations per test sequence


@dataclass
class TestResult:
    """Velocity errors of a test (deg/s), ``(n_measurements, 2)`` as (pan, tilt)."""

    errors: np.ndarray
    sequences: int
    seed: int
    reset_each_sequence: bool = False
    texture: np.ndarray | None = None     # index of the texture seen at each measurement
    hold_on_jumps: bool = False
    slips: np.ndarray | None = None       # the foveal slip at each measurement (World.slip)
    velocities: np.ndarray | None = None  # the object velocity v_obj at each measurement, (n, 2)
    resets: np.ndarray | None = None      # was the eye re-centred since the previous measurement?
    frames: np.ndarray | None = None      # the frame of each measurement, from the test's first

    @property
    def reset_share(self) -> float | None:
        """The share of the measurements whose stretch (the frames since the previous
        measurement) holds an eye reset; None if not recorded."""
        return None if self.resets is None or not len(self.resets) else float(np.mean(self.resets))

    @property
    def lead(self) -> np.ndarray:
        """The mean error along the motion per axis, ``(v_eye - v_obj) sign(v_obj)``, deg/s
        (positive: the eye runs ahead of the object); NaN if the velocities were not recorded."""
        if self.velocities is None:
            return np.full(2, np.nan)
        return _lead(self.errors, self.velocities)

    @property
    def mae(self) -> np.ndarray:
        return np.mean(np.abs(self.errors), axis=0)

    @property
    def sd(self) -> np.ndarray:
        return np.std(np.abs(self.errors), axis=0)

    def summary(self) -> dict:
        out = {"mae_pan": float(self.mae[0]), "mae_tilt": float(self.mae[1]),
               "sd_pan": float(self.sd[0]), "sd_tilt": float(self.sd[1]),
               "measurements": int(len(self.errors)), "sequences": self.sequences, "seed": self.seed,
               "reset_each_sequence": self.reset_each_sequence, "hold_on_jumps": self.hold_on_jumps}
        if self.resets is not None:
            out["reset_share"] = self.reset_share
        if self.slips is not None:
            seen = ~np.isnan(self.slips[:, 0])
            a = np.abs(self.slips[seen])
            stats = (a.mean(0).tolist() + a.std(0).tolist()) if seen.any() else [None] * 4
            out.update(zip(("slip_mae_pan", "slip_mae_tilt", "slip_sd_pan", "slip_sd_tilt"), stats),
                       slip_measurements=int(seen.sum()))
        return out

    def by_speed(self, limits: tuple[float, float], bins: int = 5) -> dict:
        """Where the error lies: per axis, the measurements binned by the object's speed
        ``|v_obj|`` into ``bins`` equal bins of ``[0, limit]`` (the world's ``max_pan_speed``,
        ``max_tilt_speed``; a speed at the limit falls in the last bin), each bin's share, MAE,
        median, lead (:attr:`lead`) and the MAE of its measurements whose stretch holds no eye
        reset; then the MAE of the measurements with and without a reset."""
        if self.velocities is None or self.resets is None:
            raise ValueError("by_speed needs the object velocities and the eye's resets of the test")
        e, s, clear = np.abs(self.errors), np.abs(self.velocities), ~self.resets
        out: dict = {}
        for axis, name, limit in ((0, "pan", limits[0]), (1, "tilt", limits[1])):
            edges = np.linspace(0.0, limit, bins + 1)
            at = np.clip(np.searchsorted(edges, s[:, axis], side="right") - 1, 0, bins - 1)
            rows = []
            for b in range(bins):
                m = at == b
                rows.append({"from": float(edges[b]), "to": float(edges[b + 1]), "measurements": int(m.sum()),
                             "share": float(m.mean()),
                             **({"mae": float(e[m, axis].mean()), "median": float(np.median(e[m, axis])),
                                 "lead": float(_lead(self.errors[m, axis], self.velocities[m, axis])),
                                 "mae_no_reset": float(e[m & clear, axis].mean()) if (m & clear).any() else None}
                                if m.any() else {})})
            out[name] = rows
        for key, m in (("no_reset", clear), ("reset", ~clear)):
            out[key] = {"measurements": int(m.sum()), "mae_pan": float(e[m, 0].mean()) if m.any() else None,
                        "mae_tilt": float(e[m, 1].mean()) if m.any() else None}
        return out

    def windows(self, size: int, at: int = 0) -> list[dict]:
        """The MAE per axis over windows of ``size`` frames, one of them starting at frame ``at``
        (a change of the body, ``evaluate(change_at=...)``): ``from``, ``to``, ``mae_pan``,
        ``mae_tilt``, ``measurements``; the first and last windows may be shorter."""
        if self.frames is None:
            raise ValueError("windows needs the frame of each measurement")
        if size < 1:
            raise ValueError(f"a window of {size} frames: it must be >= 1")
        out, e = [], np.abs(self.errors)
        last = int(self.frames.max()) + 1 if len(self.frames) else 0
        first = -(-at % size)          # at or before frame 0, a whole number of windows before `at`
        for lo in range(first, last, size):
            m = (self.frames >= lo) & (self.frames < lo + size)
            if m.any():
                out.append({"from": max(lo, 0), "to": min(lo + size, last), "mae_pan": float(e[m, 0].mean()),
                            "mae_tilt": float(e[m, 1].mean()), "measurements": int(m.sum())})
        return out

    def per_texture(self, names: list[str]) -> dict:
        """MAE, SD and the number of measurements per texture (``names`` in the set's order)."""
        out = {}
        for i, name in enumerate(names):
            e = np.abs(self.errors[self.texture == i])
            if len(e):
                out[name] = {"mae_pan": float(e[:, 0].mean()), "mae_tilt": float(e[:, 1].mean()),
                             "sd_pan": float(e[:, 0].std()), "sd_tilt": float(e[:, 1].std()),
                             "measurements": int(len(e))}
        return out


def _lead(errors: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """The mean error along the motion, ``(v_eye - v_obj) sign(v_obj)``, per axis (or of one)."""
    return np.mean(errors * np.sign(velocities), axis=0)


def test_world(cfg: Config, textures: list[np.ndarray], seed: int, constant: bool = False,
               body: BodyConfig | None = None, simulator: str | None = None, change_at: int = 0) -> World:
    """A world on the test schedule: a new texture and velocity every sequence, reversed
    half-way (or, if ``constant``, kept for the whole sequence), in ``body`` (default:
    ``cfg.body``) from frame ``change_at`` (before it: the ideal body), rendered by
    ``simulator`` (default: ``cfg.world.simulator``)."""
    w = dataclasses.replace(cfg.world, texture_interval=SEQUENCE, velocity_interval=SEQUENCE,
                            reversal_interval=SEQUENCE if constant else SEQUENCE // 2,
                            simulator=simulator or cfg.world.simulator)
    if change_at < 0:
        raise ValueError(f"change_at = {change_at}: a frame of the test, >= 0")
    b = dataclasses.replace(cfg.body if body is None else body, change_at=change_at)
    return build_world(dataclasses.replace(cfg, world=w, body=b), textures, np.random.default_rng(seed))


def config_of(controller: Controller, config: Config | None = None) -> Config:
    """The configuration of the world a controller is tested in: ``config``, else the
    controller's own (``controller.config``), else the defaults."""
    return config if config is not None else getattr(controller, "config", None) or Config()


def body_of(controller: Controller, config: Config | None = None) -> BodyConfig:
    """The body a controller's model was in at its checkpoint (a controller that does not
    say its iteration: its config's body)."""
    body = config_of(controller, config).body
    k = getattr(controller, "iteration", None)
    return body if k is None or k >= body.change_at else IDEAL_BODY


def evaluate(controller: Controller, sequences: int = 200, seed: int = 0,
             textures: list[np.ndarray] | None = None, reset_each_sequence: bool = False,
             constant: bool = False, speed: float | None = None, hold_on_jumps: bool = False,
             body: BodyConfig | None = None, simulator: str | None = None,
             clear_of_resets: bool = False, config: Config | None = None, change_at: int = 0) -> TestResult:
    """Run the test protocol with the held-out textures (or the given ones).

    ``constant`` and ``speed`` select the variants of Figs. 7-8 (``clear_of_resets``: each
    sequence of a fixed speed starts where its pursuit reaches no eye reset, :func:`_begin`),
    ``hold_on_jumps`` the diagnostic, ``body`` the eye's optics and motors (module docstring),
    ``simulator`` the world's renderer (``"icub"``: the iCub's eye in MuJoCo, :mod:`pursuit.worlds.icub`),
    ``config`` the world's configuration for a controller that has none (:func:`config_of`),
    ``change_at`` the frame from which ``body`` holds (before it: the ideal body; the driver
    changes it and tells the controller nothing, :meth:`TestResult.windows`).
    """
    cfg = config_of(controller, config)
    world = test_world(cfg, textures if textures is not None else load_set("test"), seed, constant,
                       body_of(controller, cfg) if body is None else body, simulator, change_at)
    signs = np.random.default_rng([seed, 7])          # the sign of a fixed speed, apart from the world's draws
    controller.reset()
    record = _Record()
    for i in range(sequences * SEQUENCE):
        if i % SEQUENCE == 0:
            if speed is not None:
                _begin(world, speed, signs, clear_of_resets)
            if reset_each_sequence and i > 0:
                controller.reset()
        if hold_on_jumps and world.jumped:
            v = controller.step(world.frame(), eye_reset=world.recentred, hold=True)
        else:                            # the API of docs/design.md §6
            v = controller.step(world.frame(), eye_reset=world.recentred)
        record(world, placed=i % SEQUENCE == 0 and speed is not None and clear_of_resets)
        world.advance(v)
    return record.result(sequences, seed, reset_each_sequence, hold_on_jumps)


class _Record:
    """The measurements of a test, frame by frame: the error, slip, texture and object velocity
    where the world measures, and whether the eye was re-centred since the previous measurement
    (a sequence whose eye was ``placed`` anew at its start starts afresh)."""

    def __init__(self):
        self.errors, self.slips, self.seen, self.velocities, self.resets, self.frames = [], [], [], [], [], []
        self.reset = False

    def __call__(self, world: World, placed: bool = False) -> None:
        self.reset = not placed and (self.reset or world.recentred)
        if world.measuring:
            self.errors.append(world.error.copy())
            self.slips.append(world.slip)
            self.seen.append(world.texture_index)
            self.velocities.append(world.obj_velocity.copy())
            self.resets.append(self.reset)
            self.frames.append(world.k)
            self.reset = False

    def result(self, sequences: int, seed: int, reset_each_sequence: bool = False,
               hold_on_jumps: bool = False) -> TestResult:
        return TestResult(np.array(self.errors), sequences, seed, reset_each_sequence, np.array(self.seen),
                          hold_on_jumps, np.array(self.slips), np.array(self.velocities),
                          np.array(self.resets, bool), np.array(self.frames, int))


def _begin(world: World, speed: float, signs: np.random.Generator, clear_of_resets: bool) -> None:
    """The start of a sequence of Fig. 7: the object velocity ``(+-speed, 0)``, the sign drawn
    from ``signs``; if ``clear_of_resets``, the eye turned against the motion, as far as the
    sequence will carry it past the centre (at most 0.96 of the reset angle), tilt level,
    and the object where it looks.

    Why: 20 iterations at 12.5 deg/s or more carry an eye that starts near the centre past
    its 25 deg reset, and after the reset no pursuit that holds the image still can match the
    protocol's ``v_obj`` (:func:`perfect_stabiliser`); started clear, a sequence below
    ``25 / (SEQUENCE dt / 2)`` = 25 deg/s reaches no reset for an eye that pursues from its
    first frame, and its error is pursuit's. A model's eye keeps the previous sequence's
    velocity for a frame or two; where that sequence moved the other way it is carried past
    its reset from about 20 deg/s (``examples/fig7_resets.py`` counts them).
    The move comes with the sequence's new photograph: the same frame pair is a jump anyway."""
    world.obj_velocity = np.array([speed * (1.0 if signs.random() < 0.5 else -1.0), 0.0])
    if clear_of_resets:
        reach = min(speed * SEQUENCE * world.dt / 2, 0.96 * world.resets[0])
        world.eye[:] = (-np.sign(world.obj_velocity[0]) * reach, 0.0)
        world.obj[:] = gaze_angles(*world.eye)


def perfect_stabiliser(cfg: Config, sequences: int = 200, seed: int = 0,
                       textures: list[np.ndarray] | None = None, constant: bool = False,
                       speed: float | None = None, clear_of_resets: bool = False) -> TestResult:
    """The protocol's error of an eye that stabilises the seen point perfectly: no perception,
    no delay, its velocity the :meth:`World.stabilising_velocity` of every frame within the
    eye's limits; the same sequences as :func:`evaluate` with the same arguments.

    The floor of the protocol's error for any pursuit that holds the image still: where the eye
    has been reset away from the object (Fig. 7's constant speeds above ~12.5 deg/s carry
    it past 25 deg), holding the image still is not ``v_eye = v_obj``. Where the line of
    sight has left the plane it holds its velocity."""
    world = test_world(cfg, textures if textures is not None else load_set("test"), seed, constant,
                       IDEAL_BODY)
    signs = np.random.default_rng([seed, 7])
    limits = np.array([cfg.eye.max_pan_velocity, cfg.eye.max_tilt_velocity])
    record = _Record()
    for i in range(sequences * SEQUENCE):
        if i % SEQUENCE == 0 and speed is not None:
            _begin(world, speed, signs, clear_of_resets)
        v = world.stabilising_velocity()
        if not np.isnan(v).any():
            world.eye_velocity = np.clip(v, -limits, limits)
        record(world, placed=i % SEQUENCE == 0 and speed is not None and clear_of_resets)
        world.move()
    return record.result(sequences, seed)
