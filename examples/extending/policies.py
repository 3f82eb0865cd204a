"""A policy of one's own, in one file (docs/extending.md, third example).

    pursuit train --set actor_critic.policy=examples/extending/policies.py:VanillaSoftmax --out runs/vanilla

``VanillaSoftmax`` is the paper's softmax over the velocity changes (eqs. 7-8), learned by
the plain policy gradient instead of the natural one of Algorithm 3: the actor steps
along ``delta psi`` directly, with no estimate ``w`` of the natural gradient in between.
It satisfies :class:`pursuit.model.policies.Policy`, which is all the actor-critic, the
agent, the checkpoints and the Controller need of it; no package file changes. The
compiled engine has no kernels for it and runs it as written (the run says so once).
"""

from __future__ import annotations

import numpy as np


class VanillaSoftmax:
    """One axis: ``pi = softmax(W x / T)`` over ``actions``; ``W += alpha_p (delta psi - lambda W)``."""

    def __init__(self, actions, n_features: int, cfg, rng: np.random.Generator):
        self.actions = np.asarray(actions, float)                 # deg/s velocity changes
        self.T = cfg.temperature
        self.W = rng.uniform(-cfg.actor_init, cfg.actor_init, (len(self.actions), n_features))
        self.W_mean = self.W.copy()                               # for the greedy action

    def distribution(self, x: np.ndarray) -> np.ndarray:
        z = self.W @ x / self.T
        e = np.exp(z - z.max())
        return e / e.sum()

    def sample(self, pi: np.ndarray, rng: np.random.Generator) -> int:
        return min(int(np.searchsorted(np.cumsum(pi), rng.random() * pi.sum(), side="right")), len(pi) - 1)

    def greedy(self, x: np.ndarray) -> int:
        return int(np.argmax(self.W_mean @ x))

    def increment(self, a: int) -> float:
        return float(self.actions[a])

    def action_of(self, value) -> int:
        return int(value)

    def update(self, x, a, pi, delta, cfg, mean_rate: float = 1.0) -> None:
        psi = np.outer(-pi / self.T, x)                           # grad log pi(a | x)
        psi[a] += x / self.T
        self.W *= 1.0 - cfg.alpha_p * cfg.weight_decay
        self.W += cfg.alpha_p * delta * psi
        self.W_mean += mean_rate * (self.W - self.W_mean)

    def use_current_weights(self) -> None:
        self.W_mean = self.W.copy()

    def state_dict(self) -> dict:
        return {"W": self.W.copy(), "W_mean": self.W_mean.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.W = np.array(s["W"], float)
        self.W_mean = np.array(s["W_mean"], float)
