"""The model as the paper writes it (Teulière et al. 2015, Fig. 1), in plain NumPy.

One module per box of Fig. 1, each equation numbered where it is computed, with no
threads, timers, workspaces or render jobs in it (those are the engine's,
:mod:`pursuit.engine`, which runs the same model fast)::

    world.py          the eye and the moving textured plane; the timeline of eq. (9)
    retina.py         foveal windows, pyramid, patches; eq. (1)
    sparse.py         matching pursuit, error, basis rule, pooled features; eqs. (2)-(4)
    features.py       the running z-score of the features (this project's addition)
    policies.py       the policy of one axis: the Policy protocol, the paper's softmax
                      (eqs. 7-8), Gaussian ones; the registry actor_critic.policy names
    actor_critic.py   natural actor-critic: critic, TD error, Algorithm 3 (eqs. 5-6)
    agent.py          one iteration: the two scales, the reward, the two-step credit
                      assignment and the command; eqs. (5), (9)
    jumps.py          the learned detector of frame pairs across a new scene
    slip_sense.py     the slip read out of the model's own commands (the efference copy)
    self_calibration.py  the body map a working model fits from its own commands
    schedule.py       the learning rates annealed from schedule.start ([schedule])
    rules.py          the parts a configuration names (basis step, reward, policy)

Data flows one way, world -> retina -> sparse coders -> agent -> world:
:func:`loop` is the whole training.
"""

from __future__ import annotations

from typing import Callable

from . import schedule
from .agent import Agent, StepInfo
from .world import World


def loop(world: World, agent: Agent, iterations: int,
         observe: Callable[[World, StepInfo], None] | None = None) -> None:
    """Train ``agent`` in ``world`` for ``iterations`` iterations (paper §3.1).

    Each iteration the eye sees frame ``k`` (its central window: all the agent reads),
    the agent encodes it, learns and answers with ``v(k+1)``, and the world moves on to
    frame ``k+1``. ``observe(world, info)`` (optional) sees each step, the world still at
    frame ``k``. The rates follow ``[schedule]`` (:mod:`.schedule`).
    """
    for _ in range(iterations):
        if agent.cfg.schedule.start:
            schedule.anneal(agent, agent.cfg, schedule.factor(agent.cfg, world.k))
        frame = world.window(agent.window)
        command, info = agent.step(frame, learn=True, eye_reset=world.recentred)
        if observe is not None:
            observe(world, info)
        world.advance(command)
