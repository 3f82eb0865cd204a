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
never saw, or the calibrated servo of :mod:`pursuit.servo` in a changed body.

The protocol tells a controller when the eye was re-centred between two frames
(``step(frame, eye_reset=True)``, the robot's efference copy, docs/design.md §6), if its
``step`` takes that argument; what a model does with it is its own (``[jumps]``).

A diagnostic that is not the paper's protocol: ``hold_on_jumps`` tells the
controller (``Controller.step(frame, hold=True)``) when the frame pair spans a
jump of the image, an eye reset or the texture change that starts a sequence,
and it takes no action there. The difference to the protocol's result is what
those pairs cost.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass

import numpy as np

from .config import BodyConfig, Config
from .controller import Controller
from .textures import load_set
from . import engine
from .model.world import IDEAL_BODY, World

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

    @property
    def mae(self) -> np.ndarray:
        return np.mean(np.abs(self.errors), axis=0)

    @property
    def sd(self) -> np.ndarray:
        return np.std(np.abs(self.errors), axis=0)

    def summary(self) -> dict:
        return {"mae_pan": float(self.mae[0]), "mae_tilt": float(self.mae[1]),
                "sd_pan": float(self.sd[0]), "sd_tilt": float(self.sd[1]),
                "measurements": int(len(self.errors)), "sequences": self.sequences, "seed": self.seed,
                "reset_each_sequence": self.reset_each_sequence, "hold_on_jumps": self.hold_on_jumps}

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


def test_world(cfg: Config, textures: list[np.ndarray], seed: int, constant: bool = False,
               body: BodyConfig | None = None, simulator: str | None = None) -> World:
    """A world on the test schedule: a new texture and velocity every sequence, reversed
    half-way (or, if ``constant``, kept for the whole sequence), in ``body`` from its first
    frame (default: ``cfg.body``), rendered by ``simulator`` (default: ``cfg.world.simulator``)."""
    w = dataclasses.replace(cfg.world, texture_interval=SEQUENCE, velocity_interval=SEQUENCE,
                            reversal_interval=SEQUENCE if constant else SEQUENCE // 2,
                            simulator=simulator or cfg.world.simulator)
    b = dataclasses.replace(cfg.body if body is None else body, change_at=0)
    return engine.build_world(dataclasses.replace(cfg, world=w, body=b), textures, np.random.default_rng(seed))


def body_of(controller) -> BodyConfig:
    """The body a controller's model was in at its checkpoint (a controller that does not
    say its iteration: its config's body)."""
    body = controller.config.body
    k = getattr(controller, "iteration", None)
    return body if k is None or k >= body.change_at else IDEAL_BODY


def evaluate(controller: Controller, sequences: int = 200, seed: int = 0,
             textures: list[np.ndarray] | None = None, reset_each_sequence: bool = False,
             constant: bool = False, speed: float | None = None, hold_on_jumps: bool = False,
             body: BodyConfig | None = None, simulator: str | None = None) -> TestResult:
    """Run the test protocol with the held-out textures (or the given ones).

    ``constant`` and ``speed`` select the variants of Figs. 7-8, ``hold_on_jumps`` the
    diagnostic, ``body`` the eye's optics and motors (module docstring), ``simulator`` the
    world's renderer (``"icub"``: the iCub's eye in MuJoCo, :mod:`pursuit.icub`).
    """
    cfg = controller.config
    world = test_world(cfg, textures if textures is not None else load_set("test"), seed, constant,
                       body_of(controller) if body is None else body, simulator)
    signs = np.random.default_rng([seed, 7])          # the sign of a fixed speed, apart from the world's draws
    controller.reset()
    efference = "eye_reset" in inspect.signature(controller.step).parameters
    errors, seen = [], []
    for i in range(sequences * SEQUENCE):
        if i % SEQUENCE == 0:
            if speed is not None:
                world.obj_velocity = np.array([speed * (1.0 if signs.random() < 0.5 else -1.0), 0.0])
            if reset_each_sequence and i > 0:
                controller.reset()
        told = {"eye_reset": True} if efference and world.recentred else {}
        if hold_on_jumps and world.jumped:
            v = controller.step(world.frame(), hold=True, **told)
        else:                            # the API of docs/design.md §6
            v = controller.step(world.frame(), **told)
        if world.measuring:
            errors.append(world.error.copy())
            seen.append(world.texture_index)
        world.advance(v)
    return TestResult(np.array(errors), sequences, seed, reset_each_sequence, np.array(seen), hold_on_jumps)
