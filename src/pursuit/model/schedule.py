"""Learning rates annealed once the bases settle (``[schedule]``; the paper keeps them constant).

With constant rates the bases and the actor's weights never settle: each step moves them by
as much late in training as early, and a model frozen at one iteration is one draw from
their wandering (the averaged actor weights of ``policy_average_rate`` are the other
answer to that). The schedule lowers the rates from ``schedule.start`` on as a
stochastic-approximation step does::

    rate(k) = rate * max(floor, (start / k) ** power)      for k > start

``power = 1`` is Robbins and Monro's ``1/k``. The factor is a function of the iteration
alone, held for :data:`BLOCK` iterations at a time, so that a resumed run sets the rates it
had. ``exploration`` lowers the softmax temperature ``T`` of eq. (8) by the same factor.
"""

from __future__ import annotations

import dataclasses

from ..config import Config

BLOCK = 100                     # iterations between changes of the factor


def factor(cfg: Config, k: int) -> float:
    """The rates' factor at iteration ``k``: 1 before ``schedule.start``, then
    ``max(floor, (start / k) ** power)`` at ``k`` rounded down to a multiple of :data:`BLOCK`."""
    s = cfg.schedule
    k = k - k % BLOCK
    if s.start <= 0 or k <= s.start:
        return 1.0
    return max(s.floor, (s.start / k) ** s.power)


def anneal(agent, cfg: Config, f: float) -> None:
    """Set ``agent``'s rates to ``cfg``'s times ``f``, for the rates ``schedule.rates`` names.

    ``agent`` is either engine's (:class:`pursuit.model.agent.Agent` or the compiled one): each
    reads its rates from the configs its coders and actor-critic hold, which are replaced
    here, never changed in place, so that ``cfg`` and what a run saves keep the configured
    values."""
    rates = set(cfg.schedule.rates.split("+"))
    if "bases" in rates:
        for name, coder in agent.coders.items():
            base = getattr(cfg.coding, name)
            coder.cfg = dataclasses.replace(base, eta=base.eta * f)
    ac = cfg.actor_critic
    changes = {}
    if "actor" in rates:
        changes.update(alpha_n=ac.alpha_n * f, alpha_p=ac.alpha_p * f, cacla_rate=ac.cacla_rate * f)
    if "critic" in rates:
        changes["alpha_v"] = ac.alpha_v * f
    if changes:
        agent.ac.cfg = dataclasses.replace(ac, **changes)
    if "exploration" in rates:
        for policy in agent.ac.policies:
            softmax = getattr(policy, "choice", policy)        # softmax_gaussian: its softmax over increments
            if hasattr(softmax, "T"):
                softmax.T = ac.temperature * f
