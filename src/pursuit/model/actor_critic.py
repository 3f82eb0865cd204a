"""Natural actor-critic with one policy per eye axis (paper §2.3, eqs. 5-8), plain NumPy.

Bhatnagar et al. 2009, Algorithm 3, as the lab's reference code applies it.
With features ``x`` before the action, ``x'`` after it and reward ``r``::

    J     <- (1 - xi_J) J + xi_J r                 # average reward
    delta  = r - J + gamma v.x' - v.x              # TD error, critic V = v.x (eq. 6)
    v     <- v + alpha_v delta x                   # critic
    psi    = ((onehot(a) - pi) / T) outer x        # compatible features, per axis
    w     <- w + alpha_n (delta psi - psi (psi.w)) # natural gradient, per axis
    W     <- W (1 - alpha_p lambda) + alpha_p w    # actor, per axis

The critic and the average reward are shared; each axis has its own policy
(:mod:`pursuit.model.policies`: the paper's softmax of eqs. 7-8, or another named by
``actor_critic.policy``, a user's class included), which takes the last three steps
for its own parameters. The compiled engine (:mod:`pursuit.engine.actor_critic`) runs
the same steps without forming ``psi``; its tests compare the two.

Averaged actor weights for the greedy policy (a documented addition)
--------------------------------------------------------------------
With constant learning rates the actor's weights never settle: they keep
moving around the policy the critic favours, and a model frozen at one
iteration is one draw from that motion. So each policy keeps a running
average ``W_mean`` of its weights (Polyak-Ruppert averaging; rate
``policy_average_rate`` but at least ``10 / updates``: an average over about
the last tenth of the run, and over at most 1/rate iterations), and the greedy
policy of test mode and of the Controller uses it. Training is unchanged: the
exploring policy, and every update, use ``W`` as Algorithm 3 writes it
(docs/results.md has what it measured).
"""

from __future__ import annotations

import numpy as np

from ..config import ActorCriticConfig
from .policies import POLICIES, Policy
from .rules import resolve


def average_rate(rate: float, updates: int) -> float:
    """The rate of the running average of the actor weights after ``updates`` updates:
    ``rate``, but at least ``10 / updates`` (a memory of at most a tenth of the run so
    far) and at most 1; 1 (the current weights) when ``rate`` is 0."""
    if rate == 0.0:
        return 1.0
    return min(1.0, max(rate, 10.0 / updates))


class NaturalActorCritic:
    """Shared linear critic, one policy per axis (pan, tilt): the :class:`~.policies.Policy`
    that ``actor_critic.policy`` names, a key of :attr:`POLICIES` or ``module:Class``."""

    POLICIES: dict[str, type[Policy]] = POLICIES

    @classmethod
    def policy_class(cls, spec: str) -> type[Policy]:
        """The policy class ``spec`` names (:func:`.rules.resolve`)."""
        return resolve(spec, cls.POLICIES, "actor_critic.policy")

    def __init__(self, n_features: int, cfg: ActorCriticConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.v = rng.uniform(-cfg.critic_init, cfg.critic_init, n_features)   # critic weights
        self.J = 0.0                                                           # average reward
        self.updates = 0                                                       # transitions learned from
        Policy = self.policy_class(cfg.policy)
        self.policies = [Policy(cfg.pan_actions, n_features, cfg, rng), Policy(cfg.tilt_actions, n_features, cfg, rng)]

    def value(self, x: np.ndarray) -> float:
        """Eq. (6)."""
        return float(self.v @ x)

    def critic(self, x: np.ndarray, x_next: np.ndarray, r: float) -> float:
        """Average reward, TD error (eq. 5 with the critic of eq. 6) and critic step; the TD error."""
        c = self.cfg
        self.J = (1.0 - c.xi_J) * self.J + c.xi_J * r
        delta = r - self.J + c.gamma * float(self.v @ x_next) - float(self.v @ x)
        self.v += c.alpha_v * delta * x
        return delta

    def update(self, x: np.ndarray, actions, probs, r: float, x_next: np.ndarray) -> float:
        """One step of Algorithm 3 on the transition ``(x, a, r, x')``; returns the TD error."""
        c = self.cfg
        delta = self.critic(x, x_next, float(r))
        self.updates += 1
        mean_rate = average_rate(c.policy_average_rate, self.updates)
        for policy, a, pi in zip(self.policies, actions, probs):
            policy.update(x, a, pi, delta, c, mean_rate)
        return delta

    def state_dict(self) -> dict:
        s = {"v": self.v.copy(), "J": self.J, "updates": self.updates}
        for name, p in zip(("pan", "tilt"), self.policies):
            s.update({f"{key}_{name}": value for key, value in p.state_dict().items()})
        return s

    def load_state_dict(self, s: dict) -> None:
        self.v = np.array(s["v"], float)
        self.J = float(s["J"])
        # models saved before the averaged weights existed: the average starts afresh when such a
        # run resumes
        self.updates = int(s.get("updates", 0))
        for name, p in zip(("pan", "tilt"), self.policies):
            suffix = f"_{name}"
            p.load_state_dict({k[:-len(suffix)]: v for k, v in s.items() if k.endswith(suffix)})
