"""A policy trained on the environment's ``"motion"`` observation, driven through the Controller API.

The test protocol (:func:`pursuit.protocol.evaluation.evaluate`), ``pursuit track`` and a robot
drive a model through ``reset()`` / ``step(frame)`` (docs/design.md §6).
:class:`PolicyController` gives any policy of the environment that interface: it keeps
the previous frame and its own last two commands, builds the observation the
environment would have given (:func:`~pursuit.envs.smooth_pursuit.motion_observation`,
the same function), and turns the policy's action into a velocity as the
environment does (:func:`~pursuit.envs.smooth_pursuit.command_of`). So a
Stable-Baselines3 agent trained through Gymnasium is measured by the same protocol,
on the same held-out photographs, as the paper's model::

    from stable_baselines3 import PPO
    model = PPO.load("ppo.zip")
    ctrl = PolicyController(lambda obs: model.predict(obs, deterministic=True)[0], Config())
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..config import Config
from ..protocol.controller import check_frame
from .smooth_pursuit import ACTIONS, action_map, command_of, motion_observation


class PolicyController:
    """``policy(observation) -> action`` on the ``"motion"`` observation, as a controller.

    Parameters
    ----------
    policy : callable
        Maps one observation (a dict ``{"frames", "commands"}``) to one action.
    config : Config
        The world's parameters (camera, eye limits, the discrete increments).
    action : "discrete" or "continuous"
        The environment's action space the policy was trained in.
    motion_window : int
        The environment's ``motion_window``.
    """

    def __init__(self, policy: Callable[[dict], np.ndarray], config: Config, action: str = "continuous",
                 motion_window: int = 64):
        if action not in ACTIONS:
            raise ValueError(f"action = {action!r} is not one of {', '.join(map(repr, ACTIONS))}")
        self.policy, self.cfg, self.action, self.side = policy, config, action, motion_window
        self.limits, self.increments = action_map(config)
        self.shape = (config.camera.height, config.camera.width)
        self.reset()

    @property
    def config(self) -> Config:
        return self.cfg

    def reset(self) -> None:
        """Forget the previous frame and the commands (the eye is taken to be at rest)."""
        self.previous = None
        self.history = np.zeros((2, 2))

    def step(self, frame, *, eye_reset: bool = False) -> tuple[float, float]:
        """The command ``(v_pan, v_tilt)`` in deg/s for the frame after this one."""
        img = check_frame(frame, self.shape)
        previous = img if self.previous is None else self.previous   # the first frame: as the env's reset
        obs = motion_observation(previous, img, self.history, self.limits, self.side)
        v = command_of(self.policy(obs), self.action, self.history, self.increments, self.limits)
        self.previous = img
        self.history = np.array([self.history[1], v])
        return float(v[0]), float(v[1])
