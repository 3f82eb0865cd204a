"""Calibrating a trained model's slip sense (:mod:`pursuit.model.slip_sense`) from its own commands.

The model watches moving textures (by default the training photographs, on the test
schedule) with its greedy policy, its commands jittered by ``N(0, sigma)`` deg/s (2 by default), as an eye
that drifts a little; at each frame pair it keeps its odd features ``D``, the velocity it
held across the pair and whether it knows the pair spans a jump (its efference copy of an
eye reset, its jump detector). Nothing the world knows enters the fit: the renderer only
makes the frames. :func:`save_sense` writes the result into the model file, where
:meth:`pursuit.Controller.load` finds it (``pursuit calibrate RUN``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from .. import pretrained
from ..model.self_calibration import BodyMap, BodySense, fit_map, map_text
from ..model.slip_sense import SlipSense, fit_sense, odd_features
from ..protocol.controller import ModelController, resolve
from ..protocol.evaluation import SEQUENCE, evaluate
from ..store import checkpoint
from ..textures import load_set
from .progress import eta


class _Stopped(Exception):
    """The calibration was asked to stop (a signal)."""


class _Jittered(ModelController):
    """The greedy model (no slip sense), each command jittered; keeps the rows :func:`fit_sense` reads.
    A model trained adapting (``training.adapt``) sees and commands through the body map it
    learned, held as it is: its sense is fitted in the body as the map restores it."""

    def __init__(self, controller: ModelController, sigma: float, seed: int, total: int, stream=None, stop=None):
        self.rows, self.sigma, self.rng = [], float(sigma), np.random.default_rng([seed, 13])
        self.total, self.stream, self.stop, self.t0 = total, stream, stop, time.perf_counter()
        self.last = self.t0
        super().__init__(controller.agent, controller.iteration, body_map=controller.body_map)

    def reset(self) -> None:
        super().reset()
        self.rows.append(None)

    def step(self, frame, *, eye_reset: bool = False, hold: bool = False) -> tuple[float, float]:
        if self.stop is not None and self.stop():
            raise _Stopped
        agent = self.agent
        held = agent.history[0].copy()                     # v(k-1): the eye's velocity across this pair
        v, info = agent.step(self._window(self._check(frame)), learn=False, hold=hold, eye_reset=eye_reset)
        self.rows.append((odd_features(agent, info.features), held, bool(eye_reset or info.jump)) if info.errors else None)
        v = np.clip(v + self.rng.normal(0.0, self.sigma, 2), -agent.limits, agent.limits)
        agent.history[1] = v
        if self.body_map is not None:   # trained adapting: through the map it learned, as it works (frozen)
            v = self.body_map.step(None, False, v)
        self._report()
        return float(v[0]), float(v[1])

    def _report(self) -> None:
        now = time.perf_counter()
        if self.stream is None or now - self.last < 30.0:
            return
        self.last = now
        k = len(self.rows)
        rate = k / (now - self.t0)
        self.stream.write(f"slip sense: {k:,}/{self.total:,} frames, {rate:.0f} frames/s, "
                          f"ETA {eta((self.total - k) / rate)}\n")
        self.stream.flush()


def calibrate(controller: ModelController, sequences: int = 300, sigma: float = 2.0, seed: int = 1,
              textures: list[np.ndarray] | None = None, ridge: float = 1.0, small: float = 2.5,
              span: float = 3.0, stream=None, stop=None, wide: float = 0.0,
              trial_sequences: int = 60, confidence: float = 2.0) -> SlipSense | None:
    """The slip sense of ``controller``'s model, fitted on ``sequences`` test-schedule sequences
    of ``textures`` (default: the training photographs; seed ``seed``) with the commands
    jittered by ``sigma`` deg/s, trusted over ``(small, span)``; or, where ``wide`` > 0, over
    ``(small, span)`` or ``(wide, wide)``: the first unless the wide one earns a better reward on
    ``trial_sequences`` more sequences by ``confidence`` standard errors (:func:`choose_range`).
    ``stream``: where a progress line goes every 30 s; ``stop``, asked at every frame: ends the
    calibration early, and then it returns None."""
    if sequences < 1 or sigma < 0:
        raise ValueError(f"calibrate needs sequences >= 1 and sigma >= 0, got {sequences} and {sigma}")
    textures = textures if textures is not None else load_set("train")
    jittered = _Jittered(controller, sigma, seed, sequences * SEQUENCE, stream, stop)
    try:
        evaluate(jittered, sequences, seed, textures)
    except _Stopped:
        return None
    finally:
        controller.reset()
    sense = fit_sense(jittered.rows, ridge, small=small, span=span)
    if wide <= 0 or (wide, wide) == (small, span):
        return sense
    if stream is not None:
        stream.write(f"slip sense: trying it over {small:g}/{span:g} and {wide:g}/{wide:g} deg/s on "
                     f"{trial_sequences} sequences each...\n")
        stream.flush()
    chosen = choose_range(controller, sense, [(small, span), (wide, wide)], trial_sequences, seed + 1, textures, stop,
                          confidence)
    return None if chosen is None else chosen[0]


class _Rewarded:
    """A model with its slip sense, as a :class:`Controller` that keeps the reward of each step
    and the sequence it came in (``SEQUENCE`` steps each)."""

    def __init__(self, controller: ModelController, stop=None):
        self.controller, self.config, self.stop = controller, controller.config, stop
        self.rewards, self.sequence, self.k = [], [], 0

    def reset(self) -> None:
        self.controller.reset()

    def step(self, frame, *, eye_reset: bool = False) -> tuple[float, float]:
        if self.stop is not None and self.stop():
            raise _Stopped
        v = self.controller.step(frame, eye_reset=eye_reset)
        if self.controller.info.reward is not None:
            self.rewards.append(self.controller.info.reward)
            self.sequence.append(self.k // SEQUENCE)
        self.k += 1
        return v

    def per_sequence(self) -> np.ndarray:
        """The mean reward of each sequence."""
        seq, r = np.array(self.sequence), np.array(self.rewards)
        return np.bincount(seq, r) / np.maximum(np.bincount(seq), 1)


def paired_gain(first: np.ndarray, other: np.ndarray) -> float:
    """How much ``other`` earns over ``first`` on the same sequences (their per-sequence mean
    rewards), in standard errors of the mean paired difference; inf where every difference is
    the same positive number, 0 where there is none."""
    d = np.asarray(other, float) - np.asarray(first, float)
    if len(d) < 2:
        return 0.0
    se = float(np.std(d, ddof=1)) / np.sqrt(len(d))
    m = float(np.mean(d))
    return m / se if se > 0 else (math.inf if m > 0 else 0.0)


def trial_rewards(controller: ModelController, sense: SlipSense, ranges: list[tuple[float, float]],
                  sequences: int = 60, seed: int = 2, textures: list[np.ndarray] | None = None,
                  stop=None) -> list[np.ndarray] | None:
    """Per range ``(small, span)`` of ``sense``: the mean reward (eq. 5) of each of ``sequences``
    test-schedule sequences of ``textures`` (seed ``seed``; the same sequences for every range)
    that the greedy model earns with the sense over that range. None where ``stop`` ended it.
    The controller is left without a sense."""
    trials, textures = [], textures if textures is not None else load_set("train")
    try:
        for small, span in ranges:
            controller.sense = dataclasses.replace(sense, small=small, span=span)
            trial = _Rewarded(controller, stop)
            evaluate(trial, sequences, seed, textures)
            trials.append(trial.per_sequence())
    except _Stopped:
        return None
    finally:
        controller.sense = None
        controller.reset()
    return trials


def choose_range(controller: ModelController, sense: SlipSense, ranges: list[tuple[float, float]],
                 sequences: int = 60, seed: int = 2, textures: list[np.ndarray] | None = None,
                 stop=None, confidence: float = 2.0) -> tuple[SlipSense, list[float]] | None:
    """Of the ``ranges`` ``(small, span)`` over which ``sense`` may take the policy's changes,
    the first, unless another earns a higher reward (eq. 5: the model's own coding error, no
    label from the world) on the same ``sequences`` sequences (:func:`trial_rewards`) by more
    than ``confidence`` standard errors of the paired difference of the sequences' mean rewards
    (:func:`paired_gain`); of those that do, the one earning most. The first range is the
    prior: another must earn its place beyond the trial's noise (docs/continuous.md). Returns
    the sense with that range and each range's mean reward; None where ``stop`` ended it. The
    controller is left without a sense."""
    trials = trial_rewards(controller, sense, ranges, sequences, seed, textures, stop)
    if trials is None:
        return None
    means = [float(np.mean(t)) for t in trials]
    better = [i for i in range(1, len(ranges)) if paired_gain(trials[0], trials[i]) > confidence]
    best = max(better, key=lambda i: means[i]) if better else 0
    small, span = ranges[best]
    return dataclasses.replace(sense, small=small, span=span), means


def calibrate_run(path: str | Path, textures: str | list[np.ndarray] | None = None, stream=None,
                  stop=None, seed: int = 1, **options) -> SlipSense | None:
    """Calibrate the model behind ``path`` (a run directory or a model file) by its own
    configuration's ``[sense]``, with ``options`` (``sequences``, ``sigma``, ``ridge``, ``small``,
    ``span``, ``wide``, ``trial_sequences``, ``confidence``) in place of its values, on ``textures`` (a set's
    name or the images; default its training textures), and write the sense into the file: what ``pursuit train`` does when a
    training completes, and ``pursuit calibrate``. ``stream``: where it says what it does.
    None where ``stop`` ended it (the file is left as it was). The bundled model
    (``pretrained``) is read-only: a one-line error before any work."""
    pretrained.check_writable(resolve(path))
    ctrl = ModelController.load(path)
    ctrl.sense = None                                   # calibrated on the policy alone
    s = dataclasses.replace(ctrl.config.sense, **options)
    name = textures if isinstance(textures, str) else ctrl.config.world.textures
    if stream is not None:
        stream.write(f"calibrating the slip sense of {path} on {s.sequences} sequences of the {name} textures...\n")
        stream.flush()
    images = _images(textures, ctrl)
    sense = calibrate(ctrl, s.sequences, s.sigma, seed, images, s.ridge, s.small, s.span, stream, stop,
                      s.wide, s.trial_sequences, s.confidence)
    if sense is not None:
        save_sense(path, sense)
        if s.body and calibrate_body_run(path, images, stream, stop, seed) is None:
            return None
    return sense


def _images(textures: str | list[np.ndarray] | None, controller: ModelController) -> list[np.ndarray]:
    """The images a calibration watches: ``textures`` (a set's name or the images), by default
    the model's training textures."""
    if textures is None or isinstance(textures, str):
        return load_set(textures or controller.config.world.textures)
    return textures


class _Recording(BodyMap):
    """A body map that only keeps the changes it is shown (the ideal maps' data), its map the
    identity and its zoom 1: the read-out's changes, and the image shift's in pixels."""

    def __init__(self, sense: BodySense, limits, stop=None):
        self.changes, self.shifts, self.stop = [], [], stop
        super().__init__(sense, limits)

    def observe(self, ds: np.ndarray, dc: np.ndarray) -> None:
        if self.stop is not None and self.stop():
            raise _Stopped
        self.changes.append((ds.copy(), dc.copy()))

    def observe_lens(self, dp: np.ndarray, dc: np.ndarray) -> None:
        self.shifts.append((dp.copy(), dc.copy()))


def calibrate_body(controller: ModelController, sequences: int = 100, sigma: float = 8.0,
                   ideal_sequences: int = 150, seed: int = 1, textures: list[np.ndarray] | None = None,
                   ridge: float = 1.0, stream=None, stop=None) -> BodySense | None:
    """The body sense of ``controller``'s model (:mod:`pursuit.model.self_calibration`): a slip
    read-out fitted like the slip sense (:func:`calibrate`) on ``sequences`` sequences with the
    commands jittered by ``sigma`` deg/s, then the maps of the sent commands' changes, ``M0``
    for the read-out's changes and ``P0`` for the image shift's, fitted while the model (with
    its slip sense, unjittered, as it works) watches ``ideal_sequences`` more, in the body it
    is in. None where ``stop`` ended it."""
    textures = textures if textures is not None else load_set("train")
    own, controller.sense = controller.sense, None
    try:
        readout = calibrate(controller, sequences, sigma, seed, textures, ridge, 40.0, 40.0, stream, stop)
    finally:
        controller.sense = own
    if readout is None:
        return None
    if stream is not None:
        stream.write(f"body sense: its map of the commands, over {ideal_sequences} sequences...\n")
        stream.flush()
    recording = _Recording(BodySense(readout, np.eye(2), np.eye(2)), controller.agent.limits, stop)
    try:
        evaluate(ModelController(controller.agent, controller.iteration, own, recording), ideal_sequences,
                 seed + 2, textures)
    except _Stopped:
        return None
    finally:
        controller.reset()
    ds, dc = (np.array(x) for x in zip(*recording.changes))
    dp, dcp = (np.array(x) for x in zip(*recording.shifts))
    return BodySense(readout, fit_map(ds, dc), fit_map(dp, dcp))


def calibrate_body_run(path: str | Path, textures: str | list[np.ndarray] | None = None, stream=None,
                       stop=None, seed: int = 1) -> BodySense | None:
    """Calibrate the body sense of the model behind ``path`` by its configuration's ``[sense]``
    and write it into the file, leaving its slip sense as it is (``pursuit calibrate
    --body-only``); None where ``stop`` ended it (the file is left as it was)."""
    pretrained.check_writable(resolve(path))
    ctrl = ModelController.load(path)
    s = ctrl.config.sense
    images = _images(textures, ctrl)
    if stream is not None:
        stream.write(f"calibrating the body sense of {path}: a wide read-out on {s.body_sequences} sequences, "
                     f"jitter {s.body_sigma:g} deg/s...\n")
        stream.flush()
    body = calibrate_body(ctrl, s.body_sequences, s.body_sigma, s.body_ideal_sequences, seed, images, s.ridge,
                          stream, stop)
    if body is not None:
        save_state(path, "body_sense", body)
    return body


def save_sense(path: str | Path, sense: SlipSense) -> Path:
    """Write ``sense`` into the model file behind ``path`` (a run directory or a checkpoint),
    atomically (the model is never half-written); returns the file."""
    return save_state(path, "sense", sense)


def save_state(path: str | Path, key: str, readout: SlipSense | BodySense) -> Path:
    """Write ``readout`` (its ``state_dict()``) as ``key`` into the model file behind ``path``,
    atomically (the model is never half-written); returns the file."""
    path = resolve(path)
    pretrained.check_writable(path)
    state = checkpoint.load(path)
    n = sum(int(np.size(c["D"], 0)) for c in state["agent"]["coders"].values())
    if readout.n_features != n:
        raise ValueError(f"the {key.replace('_', ' ')} reads {readout.n_features} features, the model in {path} "
                         f"has {n}")
    state[key] = readout.state_dict()
    checkpoint.save(path, state)
    return path


def describe(sense: SlipSense) -> str:
    """One line: what the fit kept and how closely it fits the command changes."""
    return (f"slip sense: {sense.n_features} odd features; kept {sense.kept[0]:.0%} / {sense.kept[1]:.0%} of the "
            f"command changes (pan / tilt), their residual {sense.spread[0]:.2f} / {sense.spread[1]:.2f} deg/s; "
            f"replaces the policy's changes up to {sense.small:g} deg/s where the sensed slip is within "
            f"{sense.span:g} deg/s")


def describe_body(body: BodySense) -> str:
    """One line: the body sense's read-out and its map of the commands in the calibrated body."""
    return (f"body sense: a read-out of {body.readout.n_features} odd features, its residual "
            f"{body.readout.spread[0]:.2f} / {body.readout.spread[1]:.2f} deg/s; per command change in this body, "
            f"its change {map_text(body.ideal)} and the image's shift {map_text(body.pixels)} px "
            f"(Controller.load(path, adapt=True) fits both anew)")
