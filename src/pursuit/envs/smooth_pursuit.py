"""The model's world as a Gymnasium environment: ``gymnasium.make("pursuit/SmoothPursuit-v0")``.

One step is one iteration of the paper's timeline (docs/design.md §2): the action
taken on frame ``k`` sets the eye velocity ``v(k+1)`` (eq. 9: ``v(k+1) = v(k-1) + a(k)``
for the discrete increments, or ``v(k+1)`` itself for continuous velocities, in units
of the eye's velocity limits: ``[-1, 1]`` is +-30 deg/s pan, +-20 tilt), the
world moves to frame ``k+1`` under ``v(k)``, and frame ``k+1`` is the observation.

Rewards (``reward=``):

- ``"coding"``: the paper's intrinsic reward, eq. (5), ``-(e^C + e^F)`` of frames
  ``k, k+1`` coded by the two sparse coders, which learn their bases online as in
  the model (``learn_bases``). The pair ``(k, k+1)`` moved under ``v(k)``, set by the
  action before this one: the reward of an action comes one step later, as in the
  model's two-step credit assignment (Fig. 4).
- ``"extrinsic"``: ``-(|v_pan - v_obj,H| + |v_tilt - v_obj,V|)`` after the action: a
  calibrated reward that needs the object's true velocity, which the paper's model
  does without (an upper bound for comparison).

The world is the one ``pursuit train`` trains in: ``reset(seed=s)`` builds it from
the seed as ``pursuit train --seed s`` does (and the coders from the same seed), so
the same seed and the same commands give the same frames. ``reset()`` without a seed
goes on with the same world and coders (the stream of the paper's training has no
episodes; ``episode_steps`` truncates it into them). ``info`` holds the true eye and
object velocities, the eye's angles, and whether the frame pair ``(k, k+1)`` spans a
jump (an eye reset or a new object).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..build import build_agent, build_world
from ..config import Config
from ..figures import anaglyph
from ..model.retina import central
from ..textures import load_set
from ..training.loop import seeds

ACTIONS = ("discrete", "continuous")
REWARDS = ("coding", "extrinsic")
OBSERVATIONS = ("frame", "windows", "motion")


def motion_observation(previous: np.ndarray, frame: np.ndarray, history: np.ndarray, limits: np.ndarray,
                       side: int) -> dict:
    """The ``"motion"`` observation: the central ``side x side`` pixels of frames ``k-1`` and ``k``
    as a ``uint8`` image of two channels (the image layout convolutional policies expect) and
    the eye's last two velocity commands ``v(k-1), v(k)`` in units of its limits, the
    efference copy an agent needs to turn the slip it sees into a velocity to command."""
    pair = np.stack([central(previous, side), central(frame, side)])
    return {"frames": np.round(np.clip(pair, 0.0, 1.0) * 255.0).astype(np.uint8),
            "commands": (history / limits).astype(np.float32).reshape(4)}


def action_map(cfg: Config) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """What :func:`command_of` needs of a configuration: the eye's velocity limits (deg/s) and the
    discrete increments per axis (``actor_critic.pan_actions`` / ``tilt_actions``)."""
    eye, ac = cfg.eye, cfg.actor_critic
    return (np.array([eye.max_pan_velocity, eye.max_tilt_velocity]),
            (np.asarray(ac.pan_actions, float), np.asarray(ac.tilt_actions, float)))


def command_of(action, action_type: str, history: np.ndarray, increments, limits: np.ndarray) -> np.ndarray:
    """The eye velocity (deg/s, clipped) an action sets: eq. (9)'s ``v(k+1) = v(k-1) + a(k)`` for
    discrete indices into ``increments``, ``action * limits`` for continuous ones."""
    if action_type == "discrete":
        a = np.asarray(action).reshape(2)
        v = history[0] + [increments[0][int(a[0])], increments[1][int(a[1])]]
    else:
        v = np.asarray(action, dtype=float).reshape(2)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"action {action!r} is not finite")
        v = v * limits
    return np.clip(v, -limits, limits)


class SmoothPursuitEnv(gym.Env):
    """A pan-tilt eye watching a moving textured plane (module docstring).

    Parameters
    ----------
    config : Config, optional
        The model's parameters (default: ``Config()``, pursuit train's defaults;
        ``Config.from_toml("paper")`` for the paper's setup).
    action : "discrete" or "continuous"
        ``MultiDiscrete([n_pan, n_tilt])`` indices into ``actor_critic.pan_actions`` /
        ``tilt_actions`` (deg/s increments, eq. 9), or a ``Box(-1, 1, (2,))`` of eye
        velocities as fractions of the eye's limits (the normalised range RL libraries expect).
    reward : "coding" or "extrinsic"
    observation : "frame", "windows" or "motion"
        The camera frame ``(240, 320)`` float32 in [0, 1]; a dict of the frame and the
        central windows the coarse and the fine scale see; or (``"motion"``, for policies
        that learn from pixels) :func:`motion_observation`, frames ``k-1, k`` of the central
        ``motion_window`` pixels and the last two commands.
    textures : list of arrays, optional
        The photographs (default: the config's set, ``world.textures``).
    episode_steps : int
        Steps after which an episode is truncated.
    learn_bases : bool
        With the coding reward, the coders learn their bases online (eq. 3).
    motion_window : int
        The side of the ``"motion"`` observation's window, in pixels.
    render_mode : "rgb_array" or None
        ``render()`` returns the anaglyph of frames ``k-1`` (red) and ``k`` (cyan).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: Config | None = None, action: str = "discrete", reward: str = "coding",
                 observation: str = "frame", textures: list[np.ndarray] | None = None,
                 episode_steps: int = 200, learn_bases: bool = True, render_mode: str | None = None,
                 motion_window: int = 64):
        for name, value, allowed in (("action", action, ACTIONS), ("reward", reward, REWARDS),
                                     ("observation", observation, OBSERVATIONS)):
            if value not in allowed:
                raise ValueError(f"{name} = {value!r} is not one of {', '.join(map(repr, allowed))}")
        if episode_steps < 1:
            raise ValueError(f"episode_steps = {episode_steps} must be >= 1")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode = {render_mode!r} is not 'rgb_array' or None")
        self.cfg = config or Config()
        cam = self.cfg.camera
        if not 8 <= motion_window <= min(cam.height, cam.width):
            raise ValueError(f"motion_window = {motion_window} must be within [8, {min(cam.height, cam.width)}] pixels")
        self.action_type, self.reward_type, self.observation_type = action, reward, observation
        self.textures = textures if textures is not None else load_set(self.cfg.world.textures)
        self.episode_steps, self.learn_bases, self.render_mode = episode_steps, learn_bases, render_mode
        self.limits, self.increments = action_map(self.cfg)
        if action == "discrete":
            self.action_space = spaces.MultiDiscrete([len(self.increments[0]), len(self.increments[1])])
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        frame = spaces.Box(0.0, 1.0, (cam.height, cam.width), np.float32)
        self.motion_window = motion_window
        if observation == "frame":
            self.observation_space = frame
        elif observation == "motion":
            self.observation_space = spaces.Dict(
                {"frames": spaces.Box(0, 255, (2, motion_window, motion_window), np.uint8),
                 "commands": spaces.Box(-1.0, 1.0, (4,), np.float32)})
        else:
            self.windows = {s: getattr(self.cfg.coding, s).window for s in self.cfg.coding.active}
            self.observation_space = spaces.Dict(
                {"frame": frame, **{s: spaces.Box(0.0, 1.0, (w, w), np.float32) for s, w in self.windows.items()}})
        self.world = None

    # ------------------------------------------------------------------ gym
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self.world is None:
            run_seed = seed if seed is not None else int(self.np_random.integers(2**63 - 1))
            world_rng, agent_seq = seeds(run_seed)
            self.world = build_world(self.cfg, self.textures, world_rng)
            self.coder = build_agent(self.cfg, agent_seq, 1) if self.reward_type == "coding" else None
        if self.coder is not None:
            self.coder.reset()
        self.history = np.zeros((2, 2))               # v(k-1), v(k) as commanded
        self.steps = 0
        self.frame = self._render()
        self.previous = self.frame
        if self.coder is not None:
            self.coder.see(central(self.frame, self.coder.window))
        return self._observation(), self._info(jumped=False)

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        command = self._command(action)
        world = self.world
        world.advance(command)                         # frame k -> k+1 under v(k); v(k+1) = command
        self.previous, self.frame = self.frame, self._render()
        info = self._info(world.jumped)
        if self.reward_type == "coding":
            self.coder.see(central(self.frame, self.coder.window))
            errors = {name: e for name, (_, e) in self.coder.code(self.learn_bases).items()}
            reward = float(self.coder.reward(errors))  # eq. (5), of frames k, k+1
            info["coding_errors"] = errors
        else:
            reward = -float(np.abs(world.error).sum())
        self.steps += 1
        return self._observation(), reward, False, self.steps >= self.episode_steps, info

    def render(self):
        if self.render_mode == "rgb_array" and self.world is not None:
            return (anaglyph(self.previous, self.frame) * 255).astype(np.uint8)   # red k-1, cyan k
        return None

    # -------------------------------------------------------------- helpers
    def _render(self) -> np.ndarray:
        """The camera frame; for the ``"motion"`` observation only its central window, and
        the coders' with the coding reward (the same pixels: each is rendered from its ray)."""
        if self.observation_type == "motion":
            side = max(self.motion_window, self.cfg.max_window) if self.reward_type == "coding" else self.motion_window
            return self.world.window(side)
        return self.world.frame()

    def _command(self, action) -> np.ndarray:
        if self.action_type == "discrete" and not self.action_space.contains(np.asarray(action).reshape(2).astype(np.int64)):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        v = command_of(action, self.action_type, self.history, self.increments, self.limits)
        self.history = np.array([self.history[1], v])
        return v

    def _observation(self):
        frame = self.frame.astype(np.float32, copy=False)
        if self.observation_type == "frame":
            return frame
        if self.observation_type == "motion":
            return motion_observation(self.previous, frame, self.history, self.limits, self.motion_window)
        return {"frame": frame, **{s: np.ascontiguousarray(central(frame, w)) for s, w in self.windows.items()}}

    def _info(self, jumped: bool) -> dict:
        w = self.world
        return {"eye_velocity": w.eye_velocity.copy(), "object_velocity": w.obj_velocity.copy(),
                "eye": w.eye.copy(), "jumped": bool(jumped), "iteration": w.k}
