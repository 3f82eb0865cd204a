"""Gymnasium environments (``pip install 'pursuit[gym]'``); importing this registers them::

    import gymnasium as gym
    import pursuit.envs

    env = gym.make("pursuit/SmoothPursuit-v0", reward="extrinsic", action="continuous")

:class:`SmoothPursuitEnv` is the model's world, with the paper's intrinsic coding
reward or an extrinsic one (its docstring); :class:`PolicyController` runs a policy
trained on it through the Controller API, so that the project's test protocol
measures it (``examples/ppo_baseline.py``).
"""

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError("pursuit.envs needs Gymnasium: pip install 'pursuit[gym]'") from exc

from .controller import PolicyController
from .smooth_pursuit import SmoothPursuitEnv

ENV_ID = "pursuit/SmoothPursuit-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="pursuit.envs.smooth_pursuit:SmoothPursuitEnv")

__all__ = ["ENV_ID", "PolicyController", "SmoothPursuitEnv"]
