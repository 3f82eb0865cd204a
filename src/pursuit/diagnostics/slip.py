"""The coding reward as a function of the retinal slip: where a trained model's reward peaks.

The reward of eq. (5), ``r = -(e^C + e^F)``, is all the actor-critic learns from, so the
slip at which a model's reconstruction error is smallest is the slip its reward would hold
the eye at. :func:`reward_by_slip` measures the error of a model's coders (bases frozen) on
frame pairs of the held-out photographs with a slip imposed on one axis: the eye turns at
the velocity that holds the seen point still (:meth:`World.stabilising_velocity`) plus
``slip`` deg/s, for one frame. Every slip sees the same draws (photograph, eye angle,
object position and velocity), so the differences between slips are paired.

Not the paper's; a diagnostic of this project (docs/continuous.md: by 1M each run's reward
peaks near the velocity offset its pursuit holds).

:func:`fit_readout` asks the other half of the question, how much of the slip the model's
features hold: a ridge read-out of the slip from the pooled features of such pairs, fitted
with the imposed slips as labels (which the model never has). :class:`ReadoutPursuit` runs a
model with that read-out in place of its policy's small increments: the precision its
perception allows, beside the precision its learning reached."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.retina import central
from ..model.world import gaze_angles
from ..protocol.controller import ModelController
from ..protocol.evaluation import test_world
from ..textures import load_set

AXES = ("pan", "tilt")


@dataclass
class SlipTuning:
    """Reconstruction errors of frame pairs with an imposed slip.

    ``errors[name]`` is ``(draws, len(slips), 2)``: scale ``name``'s normalised error ``e``
    (eq. 3) for each draw, slip and axis (the slip on that axis only)."""

    slips: np.ndarray
    errors: dict

    @property
    def total(self) -> np.ndarray:
        """``e^C + e^F (+ e^coarser)``, the reward negated (eq. 5): ``(draws, len(slips), 2)``."""
        return sum(self.errors.values())

    def mean(self, axis: int, blur: float = 0.0) -> np.ndarray:
        """The mean error on ``axis`` at each slip; with ``blur`` (deg/s) its expectation under a
        Gaussian spread of that SD around each slip (the reward an intended velocity earns when
        the velocity reached varies), weights renormalised at the grid's edges."""
        m = self.total[:, :, axis].mean(0)
        if not blur:
            return m
        w = np.exp(-0.5 * ((self.slips[None, :] - self.slips[:, None]) / blur) ** 2)
        return (w @ m) / w.sum(1)

    def optimum(self, axis: int, blur: float = 0.0, points: int = 5) -> float:
        """The slip (deg/s) of the smallest (``blur``-ed) mean error on ``axis``: the vertex of a
        parabola fitted to the ``points`` slips around the grid's minimum (the grid point itself
        at the grid's edge)."""
        m = self.mean(axis, blur)
        j, near = _around_minimum(m, points)
        if j in (0, len(m) - 1) or near.stop - near.start < 3:
            return float(self.slips[j])
        a, b, _ = np.polyfit(self.slips[near], m[near], 2)
        return float(-b / (2 * a)) if a > 0 else float(self.slips[j])

    def curvature(self, axis: int, points: int = 5) -> float:
        """The mean error's second-order coefficient around its minimum, per (deg/s)^2."""
        m = self.mean(axis)
        _, near = _around_minimum(m, points)
        return float(np.polyfit(self.slips[near], m[near], 2)[0])


def _around_minimum(m: np.ndarray, points: int) -> tuple[int, slice]:
    """The index of the smallest value and the ``points`` indices centred on it, cut at the ends."""
    j = int(np.argmin(m))
    return j, slice(max(j - points // 2, 0), min(j + points // 2 + 1, len(m)))


def slipping_pairs(cfg, slips, draws: int, seed: int = 0, textures: list[np.ndarray] | None = None):
    """Frame pairs of the held-out photographs (or ``textures``) with a slip imposed on one axis:
    yields ``(draw, axis, j, before, after)``, the central windows of two successive frames,
    ``after`` one frame on with the eye at the stabilising velocity plus ``slips[j]`` deg/s on
    ``axis``.

    A draw: a photograph (the test schedule's), the eye anywhere within 15 deg pan and 9 deg
    tilt, the object centred up to 3 deg off the line of sight, its velocity uniform in the
    training range; draws whose line of sight misses the plane are drawn again. Every slip and
    axis of a draw sees the same scene."""
    slips = np.asarray(slips, dtype=float)
    if slips.ndim != 1 or not len(slips) or not np.all(np.isfinite(slips)):
        raise ValueError("slips must be a non-empty 1-D sequence of finite velocities (deg/s)")
    if draws < 1:
        raise ValueError(f"draws must be at least 1, got {draws}")
    world = test_world(cfg, textures if textures is not None else load_set("test"), seed)
    return _pairs(world, np.random.default_rng([seed, 11]), slips, draws, cfg.max_window)


def _pairs(world, rng: np.random.Generator, slips: np.ndarray, draws: int, side: int):
    """:func:`slipping_pairs`' generator (its input checked when it is called, not first iterated)."""
    i = 0
    while i < draws:
        world.move()                                   # the schedule's next photograph
        world.eye[:] = rng.uniform(-1, 1, 2) * (15.0, 9.0)
        world.obj[:] = np.add(gaze_angles(*world.eye), rng.uniform(-3, 3, 2))
        world.obj_velocity = rng.uniform(-world.speeds, world.speeds)
        still = world.stabilising_velocity()
        if np.isnan(still).any():
            continue
        start = world.state_dict()
        before = world.window(side)                    # frame k: the same whatever the slip
        before.flags.writeable = False                 # (one array, yielded with every slip)
        for axis in range(2):
            for j, s in enumerate(slips):
                world.load_state_dict(start)
                world.eye_velocity = still + np.eye(2)[axis] * s
                world.eye += world.eye_velocity * world.dt      # one frame on, no reset, no schedule
                world.obj += world.obj_velocity * world.dt
                yield i, axis, j, before, world.window(side)
        world.load_state_dict(start)
        i += 1


def reward_by_slip(controller: ModelController, slips, draws: int = 100, seed: int = 0,
                   textures: list[np.ndarray] | None = None) -> SlipTuning:
    """The coders' errors (bases frozen) on the :func:`slipping_pairs` of ``draws`` scenes at
    each imposed ``slip`` (deg/s) on each axis."""
    slips = np.asarray(slips, dtype=float)
    errors = {name: np.zeros((draws, len(slips), 2)) for name in controller.agent.coders}
    for i, axis, j, coded in _coded(controller, slips, draws, seed, textures):
        for name, (_, e) in coded.items():
            errors[name][i, j, axis] = e
    return SlipTuning(slips, errors)


def _coded(controller: ModelController, slips: np.ndarray, draws: int, seed: int, textures):
    """``(draw, axis, j, {scale: (f, e)})``: each :func:`slipping_pairs` pair coded by the model's
    frozen coders (the features are the coders' own buffers: copy what is kept); the
    controller is reset when done."""
    agent = controller.agent
    for i, axis, j, before, after in slipping_pairs(agent.cfg, slips, draws, seed, textures):
        agent.reset()
        agent.see(before)
        agent.see(after)
        yield i, axis, j, agent.code(learn=False)
    controller.reset()


def slip_features(controller: ModelController, slips, draws: int = 100, seed: int = 0,
                  textures: list[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The pooled features (eq. 4, before the normaliser) of the :func:`slipping_pairs` of
    ``draws`` scenes and the slip imposed on each: ``(F, S)``, ``(pairs, n_features)`` and
    ``(pairs, 2)`` deg/s (pan, tilt; zero on the axis not slipped)."""
    slips = np.asarray(slips, dtype=float)
    F, S = [], []
    for _, axis, j, coded in _coded(controller, slips, draws, seed, textures):
        F.append(np.concatenate([f for f, _ in coded.values()]))
        S.append(np.eye(2)[axis] * slips[j])
    return np.array(F), np.array(S)


@dataclass
class SlipReadout:
    """A linear read-out of the slip (deg/s, pan and tilt) from pooled features:
    ``((f - mean) / scale) @ weights + offset``, fitted on the slips ``range`` reaches."""

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    offset: np.ndarray
    range: float

    def __call__(self, F: np.ndarray) -> np.ndarray:
        return ((F - self.mean) / self.scale) @ self.weights + self.offset

    def errors(self, F: np.ndarray, S: np.ndarray) -> np.ndarray:
        """``|estimate - slip|`` per pair and axis."""
        return np.abs(self(F) - S)


def fit_readout(F: np.ndarray, S: np.ndarray, ridge: float = 1.0) -> SlipReadout:
    """Ridge regression of the slips ``S`` on the features ``F`` (each feature z-scored over
    ``F``), the penalty ``ridge`` per pair: ``W = (A^T A + ridge n I)^-1 A^T (S - mean S)``."""
    F, S = np.asarray(F, float), np.asarray(S, float)
    if F.ndim != 2 or S.shape != (len(F), 2) or len(F) < 2:
        raise ValueError(f"fit_readout needs features (pairs, n) and slips (pairs, 2), got {F.shape} and {S.shape}")
    mean, scale = F.mean(0), F.std(0) + 1e-12
    A = (F - mean) / scale
    W = np.linalg.solve(A.T @ A + ridge * len(A) * np.eye(A.shape[1]), A.T @ (S - S.mean(0)))
    return SlipReadout(mean, scale, W, S.mean(0), float(np.abs(S).max()))


class ReadoutPursuit(ModelController):
    """A model whose small velocity changes come from a :class:`SlipReadout` of its own features.

    Each step runs the model as a :class:`Controller` does; where its greedy change on an
    axis is at most ``small`` deg/s and the read-out's slip is within the slips it was
    fitted on, the change becomes ``-slip`` (eq. 9: ``v(k+1) = v(k-1) - slip``). Large
    changes (a reversal, a new object) stay the policy's. Not a model: a measure of what the
    features allow near pursuit, the read-out trained on labels the model never has."""

    def __init__(self, controller: ModelController, readout: SlipReadout, small: float = 2.5):
        self.readout, self.small = readout, float(small)
        super().__init__(controller.agent, controller.iteration)

    def step(self, frame, *, eye_reset: bool = False, hold: bool = False) -> tuple[float, float]:
        agent = self.agent
        earlier = agent.history[0].copy()                             # v(k-1)
        v, info = agent.step(central(self._check(frame), agent.window), learn=False, hold=hold,
                             eye_reset=eye_reset)
        if info.actions is not None:
            f = np.concatenate([f for f, _ in agent.code(learn=False).values()])   # this pair's again
            slip = self.readout(f)
            for axis, policy in enumerate(agent.ac.policies):
                if abs(policy.increment(info.actions[axis])) <= self.small and abs(slip[axis]) <= self.readout.range:
                    v[axis] = np.clip(earlier[axis] - slip[axis], -agent.limits[axis], agent.limits[axis])
            agent.history[1] = v                                       # v(k+1), as eq. (9) keeps it
        return float(v[0]), float(v[1])
