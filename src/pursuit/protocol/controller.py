"""The Controller API: how a robot, a video or another simulator drives a model (docs/design.md §6).

::

    from pursuit import Controller
    ctrl = Controller.load(path)       # a run directory, a checkpoint file or "pretrained"
    ctrl.reset()                       # forget the previous frame and velocities
    v_pan, v_tilt = ctrl.step(frame)   # frame: full 240x320 greyscale camera image

:class:`Controller` is a protocol: anything with ``reset()`` and ``step(frame, *,
eye_reset=False) -> (v_pan, v_tilt)`` is one, and a driver written against it (the
test protocol, :func:`pursuit.evaluate`; ``pursuit track``; a robot's loop) runs any of
them: the trained model (:class:`ModelController`, what ``Controller.load`` gives), the
calibrated servo (:class:`pursuit.protocol.servo.VisualServo`), a Gymnasium policy
(:class:`pursuit.envs.PolicyController`), the slip read-outs
(:class:`pursuit.diagnostics.slip.ReadoutPursuit`), or a class of yours.

``step`` returns the velocity command (deg/s, within the eye's limits) that the eye
should hold between the next frame and the one after (eq. 9, Fig. 4).
``eye_reset=True`` says that the eye was re-centred between the previous frame and this
one (the driver's efference copy); a controller may ignore it.

The trained model's controller is greedy and deterministic and learns nothing: the
bases and the weights are frozen (the greedy policy reads the running average of the
actor's weights, ``actor_critic.policy_average_rate``); only the feature normaliser
keeps adapting to what it sees (``actor_critic.adapt_at_test``), from the state that
``reset`` restores: the long-memory average over the training textures (its slow
moments), so that a new scene starts from the same state whichever texture training
ended on. After ``reset`` the controller assumes the eye is at rest. A model file that
holds a slip sense (:mod:`pursuit.model.slip_sense`) gives a controller whose small
velocity changes come from it; ``paper_strict`` leaves it out.

``Controller.load(path, adapt=True)`` gives a controller that goes on calibrating its body
while it works (:mod:`pursuit.model.self_calibration`): from the frames and its own commands
it fits how the body maps them (a motor's gain or sign, swapped axes) and sends its
commands through the inverse. ``reset()`` keeps what it learned of the body; ``forget_body()``
drops it. The model file must hold a body sense (``pursuit calibrate``). A model trained
adapting (``training.adapt``) holds the body map it learned: with ``adapt`` the controller
starts from it, without it uses that map as it is.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from .. import pretrained
from ..build import build_agent
from ..config import Config
from ..model.agent import Agent
from ..model.retina import central
from ..model.self_calibration import BodyMap, BodySense
from ..model.slip_sense import SlipSense, odd_features
from ..store import checkpoint

MODEL_FILES = checkpoint.MODEL_FILES


def resolve(path: str | Path) -> Path:
    """The checkpoint file behind a run directory (final model first) or a file path; the
    bundled model's file for the name ``pretrained`` (:func:`pursuit.pretrained.locate`)."""
    bundled = pretrained.locate(path)
    if bundled is not None:
        return bundled
    path = Path(path)
    if path.is_dir():
        for name in MODEL_FILES:
            if (path / name).is_file():
                return path / name
        raise checkpoint.CheckpointError(f"{path} is not a pursuit run directory "
                                         f"(it holds neither {' nor '.join(MODEL_FILES)})")
    return path


class _Loads(type(Protocol)):
    """``Controller.load(path)``: the protocol's class gives the trained model's controller,
    as the API of docs/design.md §6 writes it, without making ``load`` a member that every
    controller must have."""

    def load(cls, path: str | Path, paper_strict: bool = False, adapt: bool = False) -> "ModelController":
        """:meth:`ModelController.load`."""
        return ModelController.load(path, paper_strict, adapt)


@runtime_checkable
class Controller(Protocol, metaclass=_Loads):
    """What a driver needs of a controller: frames in, eye velocity commands out."""

    def reset(self) -> None:
        """Forget the previous frame and velocities: a new scene, the eye at rest."""

    def step(self, frame: np.ndarray, *, eye_reset: bool = False) -> tuple[float, float]:
        """The command ``(v_pan, v_tilt)`` in deg/s for the frame after ``frame``, a full
        camera image (a one-line ``ValueError`` for a frame of the wrong shape or type)."""


class ModelController:
    """A trained model, frozen and greedy, as a :class:`Controller`."""

    def __init__(self, agent: Agent, iteration: int | None = None, sense: SlipSense | None = None,
                 body_map: BodyMap | None = None):
        self.agent = agent
        self.iteration = iteration          # of the training the model comes from, if known
        self.sense = sense                  # the model's slip sense, if calibrated
        self.body_map = body_map            # what it learns of its body while it works (adapt)
        cam = agent.cfg.camera
        self.shape = (cam.height, cam.width)
        self._normaliser = agent.normaliser.state_dict()   # the trained state, restored by reset
        self._detector = agent.detector.state_dict() if agent.detector is not None else None
        self.reset()

    @classmethod
    def load(cls, path: str | Path, paper_strict: bool = False, adapt: bool = False) -> "ModelController":
        """The model in a run directory or checkpoint file. ``adapt``: it calibrates its body
        while it works (module docstring; a one-line error where the file holds no body
        sense, or with ``paper_strict``). ``paper_strict``: as the paper's
        protocol measures a model, without this project's test-time additions: the
        greedy policy reads the current actor weights (not their running average), the
        feature normaliser is frozen (at the long-memory state ``reset`` restores), and an
        ``eye_reset`` from the driver is ignored (a learned jump detector is the model's
        own and stays), and so are a slip sense and a body map the model file holds. An
        untrained model's normaliser has seen nothing to freeze (it would map every frame
        to zero features): it adapts, as by default."""
        path = resolve(path)
        state = checkpoint.load(path)
        cfg = Config.from_saved(state["config"])
        trained_normaliser = int(state["agent"]["normaliser"]["t"]) > 0
        if paper_strict:                   # the paper's protocol tells a model nothing of its resets
            cfg = cfg.override(["jumps.efference_copy=false"]
                               + (["actor_critic.adapt_at_test=false"] if trained_normaliser else []))
        agent = build_agent(cfg, 0)
        agent.load_state_dict(state["agent"])
        if paper_strict:
            for policy in agent.ac.policies:
                policy.use_current_weights()
        sense = None
        if "sense" in state and not paper_strict:
            sense = read_readout(path, state, "sense", SlipSense.from_state, agent)
        body_map = None
        if adapt and paper_strict:
            raise ValueError("adapt is not part of the paper's protocol: leave out paper_strict")
        if adapt and "body_sense" not in state:
            raise checkpoint.CheckpointError(f"checkpoint {path} holds no body sense to adapt with: "
                                             f"pursuit calibrate {path} --body-only")
        if adapt or ("body_map" in state and not paper_strict):
            body_map = BodyMap(read_readout(path, state, "body_sense", BodySense.from_state, agent), agent.limits,
                               fitting=adapt)
            read_body_map(path, state, body_map)
        return cls(agent, int(state["iteration"]), sense, body_map)

    @property
    def config(self) -> Config:
        return self.agent.cfg

    def reset(self) -> None:
        """Forget the previous frame, the velocity history (the eye is taken to be at rest)
        and any adaptation of the feature normaliser: it restarts from its slow moments."""
        self.agent.reset()
        self.info = None                     # the agent's StepInfo of the last step
        self.agent.normaliser.load_state_dict(self._normaliser)
        self.agent.normaliser.restore_prior()
        if self._detector is not None:
            self.agent.detector.load_state_dict(self._detector)
        if self.body_map is not None:
            self.body_map.reset()              # a new scene; the body is still the one it learned

    def forget_body(self) -> None:
        """Forget what it learned of its body (``adapt``): back to the body it was calibrated in."""
        if self.body_map is not None:
            self.body_map.forget()

    def step(self, frame, *, eye_reset: bool = False, hold: bool = False) -> tuple[float, float]:
        """The command ``(v_pan, v_tilt)`` in deg/s for the frame after this one.

        ``eye_reset=True``: the eye was re-centred between the previous frame and this one
        (the driver's efference copy, docs/design.md §6). A model trained with
        ``jumps.efference_copy`` then takes no action on this frame; others ignore it.

        ``hold=True`` (optional, not part of the API of docs/design.md §6) takes no action on this
        frame: the command is the one of two frames back (eq. 9 with ``a = 0``). It is
        for a driver that knows this frame and the previous one do not show the same
        scene (it has just re-centred the eye, or the scene has cut), which the model
        cannot tell from a large slip; the test's ``--hold-on-jumps`` diagnostic uses it.
        """
        img = self._check(frame)
        earlier = self.agent.history[0].copy()                        # v(k-1)
        v, info = self.agent.step(self._window(img), learn=False, hold=hold, eye_reset=eye_reset)
        self.info = info                     # what the model measured itself: its errors, its reward
        D = None                             # the odd features, for the senses that read them
        if info.actions is not None and (self.sense is not None or (self.body_map is not None
                                                                    and self.body_map.fitting)):
            D = odd_features(self.agent, info.features)
        if self.sense is not None and D is not None:
            v = self.sense.correct(self.agent, earlier, info, D)
        if self.body_map is not None:
            v = self.body_map.step(D, bool(eye_reset or info.jump), v)
        return float(v[0]), float(v[1])

    def _check(self, frame) -> np.ndarray:
        return check_frame(frame, self.shape)

    def _window(self, img: np.ndarray) -> np.ndarray:
        """The central window the model sees of a checked frame: through the body map's zoom, if any."""
        side = self.agent.window
        return central(img, side) if self.body_map is None else self.body_map.see(img, side)


def read_readout(path: Path, state: dict, key: str, build, agent: Agent):
    """The read-out ``build(state[key])`` of a loaded model file (its slip sense or its body
    sense), or a one-line CheckpointError: damaged, or reading another number of features than
    the model has."""
    what = {"sense": "slip sense", "body_sense": "body sense"}[key]
    try:
        readout = build(state[key])
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"checkpoint {path}: its {what} is damaged ({exc})") from None
    n = sum(sc.n_bases for sc in agent.scales.values())
    if readout.n_features != n:
        raise checkpoint.CheckpointError(f"checkpoint {path}: its {what} reads {readout.n_features} "
                                         f"features, the model has {n}")
    return readout


def read_body_map(path: Path, state: dict, body_map: BodyMap) -> None:
    """What a model file trained adapting (``training.adapt``) learned of its body, loaded into
    ``body_map``; nothing where it holds none; a one-line CheckpointError where it is damaged."""
    if "body_map" not in state:
        return
    try:
        body_map.load_state_dict(state["body_map"])
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"checkpoint {path}: its body map is damaged ({exc})") from None


def check_frame(frame, shape: tuple[int, int]) -> np.ndarray:
    """A camera frame as float32 in [0, 1], or a one-line ValueError saying what is wrong with it."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array, got {type(frame).__name__}")
    if frame.shape != shape:
        raise ValueError(f"frame has shape {frame.shape}, expected {shape} (rows, cols) greyscale")
    if frame.dtype == np.uint8:
        return frame.astype(np.float32) / 255.0
    if frame.dtype not in (np.float32, np.float64):
        raise ValueError(f"frame has dtype {frame.dtype}, expected uint8 or float32/float64 in [0, 1]")
    if not np.all(np.isfinite(frame)):
        raise ValueError("frame contains NaN or infinite values")
    lo, hi = float(frame.min()), float(frame.max())
    if lo < -1e-6 or hi > 1 + 1e-6:
        raise ValueError(f"float frame values span [{lo:.3g}, {hi:.3g}], expected [0, 1]")
    return frame.astype(np.float32, copy=False)
