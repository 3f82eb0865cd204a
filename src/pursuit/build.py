"""The builder: a :class:`~pursuit.config.Config` made into a world and an agent.

``training.engine`` chooses the model as the paper writes it (:mod:`pursuit.model`,
plain NumPy) or its compiled twin (:mod:`pursuit.engine`); ``world.simulator`` the
project's renderer or the iCub's eye in MuJoCo (:mod:`pursuit.worlds.icub`). Everything
that runs a model (training, the controller, the test protocol, the Gymnasium
environment) builds it here, so that the choice is made in one place.
"""

from __future__ import annotations

import numpy as np

from .config import Config
from .model.agent import REWARDS, Agent
from .model.policies import POLICIES
from .model.rules import resolve
from .model.sparse import BASIS_RULES
from .model.world import World

# Each plug-in key (pursuit.config.PLUGINS) and the registry its names come from
REGISTRIES = {"coding.basis_rule": BASIS_RULES, "actor_critic.policy": POLICIES,
              "actor_critic.reward": REWARDS}


def registered() -> dict[str, tuple[str, ...]]:
    """The names each plug-in key takes from its registry."""
    return {key: tuple(table) for key, table in REGISTRIES.items()}


def check(cfg: Config) -> None:
    """Resolve every part that ``cfg`` names from a registry or as ``module:name`` (the basis
    rule, the policy, the reward): a :class:`~pursuit.config.ConfigError` naming the key if
    one cannot be found or imported. :meth:`Config.validate` checks only their form."""
    for key, table in REGISTRIES.items():
        resolve(cfg.value(key), table, key)


def build_agent(cfg: Config, seed: np.random.SeedSequence | int, threads: int = 1) -> Agent:
    """The agent of ``cfg.training.engine``: compiled (``threads`` 1 or 2) or plain."""
    if cfg.training.engine == "plain":
        return Agent(cfg, seed)
    from .engine.agent import CompiledAgent

    return CompiledAgent(cfg, seed, threads)


def build_world(cfg: Config, textures: list[np.ndarray], rng: np.random.Generator) -> World:
    """The world of ``cfg.training.engine``: with the compiled renderer, or the plain one; or
    the iCub's eye in MuJoCo (``world.simulator = "icub"``)."""
    if cfg.world.simulator == "icub":
        from .worlds.icub import ICubWorld

        return ICubWorld(cfg, textures, rng)
    if cfg.training.engine == "plain":
        return World(cfg, textures, rng)
    from .engine.world import CompiledWorld

    return CompiledWorld(cfg, textures, rng)
