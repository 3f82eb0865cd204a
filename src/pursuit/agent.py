"""The active efficient coding agent: two sparse coders and a natural actor-critic (Fig. 1).

One :meth:`Agent.step` is one iteration ``k`` of the model, seen from the eye:

1. patches of frame ``k`` at each scale; stacked with those of frame ``k-1`` (eq. 1);
2. matching pursuit, pooled features ``f(k)`` (eq. 4) and reconstruction errors
   ``e^C(k), e^F(k)``; the bases learn (eq. 3);
3. the reward ``r(k) = -(e^C(k) + e^F(k))`` (eq. 5) closes the transition of the
   action taken two steps ago, ``(x(k-2), a(k-2), r(k), x(k))`` (Fig. 4);
4. an action ``a(k)`` per axis, and the command ``v(k+1) = v(k-1) + a(k)`` (eq. 9),
   clipped to the eye's velocity limits.

Feature scaling (a documented departure, design.md §4)
------------------------------------------------------
The pooled features are squared matching-pursuit coefficients of unit-norm
patches: each is of order ``1/N`` and the feature vector's norm is about 0.1,
so the paper's learning rates of 0.4 make steps a hundred times smaller than
they read. With ``actor_critic.feature_norm = "zscore"`` (default) the
actor-critic sees ``x = (f - mean) / (sd * sqrt(2N))`` with a running mean and
variance (rate ``feature_norm_rate``, frozen at test time): unit-norm input,
so the rates mean what they say. ``"none"`` feeds ``f`` as in the paper.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from . import retina
from .actor_critic import NaturalActorCritic
from .config import Config
from .sparse import SparseCoder, pooled_features, reconstruction_error


class FeatureNormaliser:
    """Running z-score of the features, scaled to unit expected norm."""

    def __init__(self, n: int, rate: float, enabled: bool):
        self.enabled = enabled
        self.rate = rate
        self.scale = 1.0 / np.sqrt(n)
        self.t = 0
        self.m1 = np.zeros(n)   # running E[f]   (bias-corrected at use)
        self.m2 = np.zeros(n)   # running E[f^2]

    def update(self, f: np.ndarray) -> None:
        if not self.enabled:
            return
        self.t += 1
        self.m1 += self.rate * (f - self.m1)
        self.m2 += self.rate * (f * f - self.m2)

    def __call__(self, f: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return f
        if self.t == 0:
            return np.zeros_like(f)
        corr = 1.0 - (1.0 - self.rate) ** self.t
        mean = self.m1 / corr
        var = np.maximum(self.m2 / corr - mean * mean, 0.0)
        return (f - mean) * (self.scale / np.sqrt(var + 1e-12))

    def state_dict(self) -> dict:
        return {"t": self.t, "m1": self.m1.copy(), "m2": self.m2.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.t = int(s["t"])
        self.m1 = np.array(s["m1"], float)
        self.m2 = np.array(s["m2"], float)


@dataclass
class StepInfo:
    """What one agent step measured (for metrics)."""

    errors: dict            # scale name -> normalised reconstruction error e
    reward: float | None    # r(k), None on the first frame
    actions: tuple          # action indices (pan, tilt), None on the first frame


class Agent:
    """Sensory encoding + motor control of one eye (paper §2).

    Parameters
    ----------
    cfg : Config
    seed : numpy.random.SeedSequence or int
        Parent seed; the two dictionaries, the weights and the exploration each
        get a child generator, in that fixed order.
    """

    def __init__(self, cfg: Config, seed: np.random.SeedSequence | int):
        self.cfg = cfg
        if not isinstance(seed, np.random.SeedSequence):
            seed = np.random.SeedSequence(seed)
        gens = [np.random.default_rng(s) for s in seed.spawn(4)]
        self.scales = {name: getattr(cfg.coding, name) for name in cfg.coding.active}
        scale_gen = {"coarse": gens[0], "fine": gens[1]}
        self.coders = {name: SparseCoder(sc, scale_gen[name], cfg.coding.gram_refresh) for name, sc in self.scales.items()}
        n_features = sum(sc.n_bases for sc in self.scales.values())
        self.normaliser = FeatureNormaliser(n_features, cfg.actor_critic.feature_norm_rate,
                                            cfg.actor_critic.feature_norm == "zscore")
        self.ac = NaturalActorCritic(n_features, cfg.actor_critic, gens[2])
        self.explore = gens[3]
        self.limits = np.array([cfg.eye.max_pan_velocity, cfg.eye.max_tilt_velocity])
        self.window = cfg.max_window
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the previous frame, the pending transitions and the velocity history."""
        self.previous = None                       # scale -> patches of frame k-1
        self.history = np.zeros((2, 2))            # rows: v(k-1), v(k), deg/s
        self.pending = deque(maxlen=2)             # (x, actions, probs) of steps k-2, k-1

    # ------------------------------------------------------------------ step
    def step(self, window: np.ndarray, learn: bool = True) -> tuple[np.ndarray, StepInfo]:
        """One iteration on the central window of frame ``k``; returns ``(v(k+1), info)``.

        ``window`` is at least ``cfg.max_window`` pixels square (float32 in [0, 1]).
        With ``learn=False`` nothing is updated and actions are greedy (test mode).
        """
        current = {name: retina.scale_patches(window, sc) for name, sc in self.scales.items()}
        previous, self.previous = self.previous, current
        if previous is None:
            return self._command(None), StepInfo({}, None, None)

        feats, errors = [], {}
        for name, coder in self.coders.items():
            X = retina.spatiotemporal(previous[name], current[name])
            code = coder.encode(X)
            errors[name] = reconstruction_error(X, code)
            feats.append(pooled_features(code))
            if learn:
                coder.learn(code)
        f = np.concatenate(feats)
        reward = -sum(errors.values())
        if learn:
            self.normaliser.update(f)
        x = self.normaliser(f)

        if learn and len(self.pending) == 2:
            x_old, a_old, pi_old = self.pending[0]
            self.ac.update(x_old, a_old, pi_old, reward, x)

        if learn:
            probs = [p.probabilities(x) for p in self.ac.policies]
            actions = tuple(int(self.explore.choice(len(pi), p=pi)) for pi in probs)
            self.pending.append((x, actions, probs))
        else:
            actions = tuple(p.greedy(x) for p in self.ac.policies)
        return self._command(actions), StepInfo(errors, reward, actions)

    def _command(self, actions) -> np.ndarray:
        """Eq. (9): ``v(k+1) = v(k-1) + a(k)``, clipped; shifts the velocity history."""
        v = self.history[0].copy()
        if actions is not None:
            v += [p.actions[a] for p, a in zip(self.ac.policies, actions)]
        v = np.clip(v, -self.limits, self.limits)
        self.history = np.stack([self.history[1], v])
        return v

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        s = {"coders": {n: c.state_dict() for n, c in self.coders.items()},
             "normaliser": self.normaliser.state_dict(), "ac": self.ac.state_dict(),
             "explore": self.explore.bit_generator.state, "history": self.history.copy(),
             "previous": None if self.previous is None else {n: p.copy() for n, p in self.previous.items()},
             "pending": [(x.copy(), list(a), [p.copy() for p in pi]) for x, a, pi in self.pending]}
        return s

    def load_state_dict(self, s: dict) -> None:
        for n, c in self.coders.items():
            c.load_state_dict(s["coders"][n])
        self.normaliser.load_state_dict(s["normaliser"])
        self.ac.load_state_dict(s["ac"])
        self.explore.bit_generator.state = s["explore"]
        self.history = np.array(s["history"], float)
        self.previous = None if s["previous"] is None else {n: np.array(p) for n, p in s["previous"].items()}
        self.pending = deque(((np.array(x), tuple(int(v) for v in a), [np.array(p) for p in pi])
                              for x, a, pi in s["pending"]), maxlen=2)
