"""The active efficient coding agent: two sparse coders and a natural actor-critic (Fig. 1).

One :meth:`Agent.step` is one iteration ``k`` of the model, seen from the eye:

1. patches of frame ``k`` at each scale; stacked with those of frame ``k-1`` (eq. 1);
2. matching pursuit, pooled features ``f(k)`` (eq. 4) and reconstruction errors
   ``e^C(k), e^F(k)``; the bases learn (eq. 3);
3. the reward ``r(k) = -(e^C(k) + e^F(k))`` (eq. 5) closes the transition of the
   action taken two steps ago, ``(x(k-2), a(k-2), r(k), x(k))`` (Fig. 4): the
   action ``a(k-2)`` set ``v(k-1)``, which moved the eye between frames ``k-1`` and
   ``k``, the pair whose encoding ``r(k)`` measures;
4. an action ``a(k)`` per axis (eqs. 7-8), and the command ``v(k+1) = v(k-1) + a(k)``
   (eq. 9), clipped to the eye's velocity limits.

The features reach the actor-critic through the running z-score of
:mod:`pursuit.model.features` (this project's addition; ``actor_critic.feature_norm``).
A frame pair known to span a jump (:mod:`pursuit.model.jumps`, ``[jumps]``: the eye's
own reset, told by an efference copy, or a new scene the agent detects) gets no action
and closes no transition (another addition; off by default).
The reward is a rule (``actor_critic.reward``: :data:`REWARDS` or ``module:function``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..config import Config
from . import retina
from .actor_critic import NaturalActorCritic
from .features import FeatureNormaliser
from .jumps import JumpDetector
from .rules import resolve
from .sparse import BASIS_RULES, SparseCoder


class NumericalError(RuntimeError):
    """A non-finite value in the model (the message names the quantity and the iteration)."""


def coding_reward(errors: dict[str, float]) -> float:
    """Eq. (5): ``r = -(e^C + e^F)``, the sum of the scales' normalised errors, negated."""
    return -sum(errors.values())


# A reward: (scale name -> normalised reconstruction error e) -> r. ``actor_critic.reward``
# names one: a key of this table or "module:function".
REWARDS = {"coding": coding_reward}


@dataclass
class StepInfo:
    """What one agent step measured (for metrics)."""

    errors: dict            # scale name -> normalised reconstruction error e
    reward: float | None    # r(k), None on the first frame
    actions: tuple          # actions (pan, tilt): indices (softmax) or deg/s (Gaussian); None on the
                            # first frame or a jump
    jump: bool = False      # the pair (k-1, k) was taken to span a jump ([jumps])
    features: np.ndarray | None = None   # f(k), the pooled features (eq. 4) before the normaliser


class Agent:
    """Sensory encoding + motor control of one eye (paper §2), as the paper writes it.

    The parts are class attributes, so that the engine (or a researcher's subclass)
    can put other implementations of the same interfaces in their place.

    Parameters
    ----------
    cfg : Config
    seed : numpy.random.SeedSequence or int
        Parent seed; the two dictionaries, the weights and the exploration each
        get a child generator, in that fixed order.
    """

    Coder = SparseCoder
    Normaliser = FeatureNormaliser
    ActorCritic = NaturalActorCritic
    patches = staticmethod(retina.scale_patches)

    def __init__(self, cfg: Config, seed: np.random.SeedSequence | int):
        self.cfg = cfg
        if not isinstance(seed, np.random.SeedSequence):
            seed = np.random.SeedSequence(seed)
        gens = [np.random.default_rng(s) for s in seed.spawn(5)]
        self.scales = {name: getattr(cfg.coding, name) for name in cfg.coding.active}
        scale_gen = {"coarse": gens[0], "fine": gens[1], "coarser": gens[4]}
        rule = resolve(cfg.coding.basis_rule, BASIS_RULES, "coding.basis_rule")
        self.coders = {name: self.coder(sc, scale_gen[name], rule) for name, sc in self.scales.items()}
        n_features = sum(sc.n_bases for sc in self.scales.values())
        ac = cfg.actor_critic
        self.normaliser = self.Normaliser(n_features, ac.feature_norm_rate, ac.feature_norm == "zscore",
                                          ac.feature_prior_rate)
        self.ac = self.ActorCritic(n_features, ac, gens[2])
        self.reward = resolve(ac.reward, REWARDS, "actor_critic.reward")
        self.explore = gens[3]
        j = cfg.jumps
        self.detector = (JumpDetector(n_features, j.rate, j.threshold, max(2, len(self.scales)))
                         if j.detector == "learned" else None)
        self.remembered = {}                       # the detector's frames: "older", "newer" patches per scale
        self.steps = 0                             # training steps that coded a pair: coding.learn_every, the detector
        self.recent = deque(maxlen=j.slip_lag + 1)  # the last p(k) per scale, for the detector's slip pairs
        self.since_reset = 0                       # steps since the eye was last re-centred (told)
        self.limits = np.array([cfg.eye.max_pan_velocity, cfg.eye.max_tilt_velocity])
        self.window = cfg.max_window
        self.reset()

    def coder(self, scale, rng: np.random.Generator, rule):
        """One scale's sparse coder."""
        return self.Coder(scale, rng, rule, self.cfg.coding.gram_every)

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the previous frame, the pending transitions and the velocity history."""
        # per scale, the spatio-temporal patches x = [p(k-1) | p(k)] of eq. (1)
        self.X = {name: np.zeros((sc.n_patches, sc.dim), self.coders[name].D.dtype)
                  for name, sc in self.scales.items()}
        self.primed = False                        # is p(k-1) there yet?
        self.history = np.zeros((2, 2))            # rows: v(k-1), v(k), deg/s
        self.pending = deque(maxlen=2)             # (x, actions, probs) of steps k-2, k-1; None: no action

    # ------------------------------------------------------------------ step
    def step(self, window: np.ndarray, learn: bool = True, hold: bool = False,
             eye_reset: bool = False) -> tuple[np.ndarray, StepInfo]:
        """One iteration on the central window of frame ``k``; returns ``(v(k+1), info)``.

        ``window`` is at least ``cfg.max_window`` pixels square (float32 in [0, 1]).
        With ``learn=False`` nothing is updated and actions are greedy (test mode).
        In training the bases take their step (eq. 3) on every ``coding.learn_every``-th
        coded pair (every one by default).
        ``hold`` (test mode only) takes no action: ``v(k+1) = v(k-1)``, the command
        eq. (9) gives with ``a(k) = 0``, for a frame pair known to span a jump.
        ``eye_reset``: the eye was re-centred between frames ``k-1`` and ``k`` (the
        efference copy; heeded if ``jumps.efference_copy``): the pair is a jump.
        """
        if hold and learn:
            raise ValueError("hold is a test-mode option (learn=False)")
        self.see(window)                                           # eq. (1)
        if not self.primed:                                        # no frame pair yet
            self.primed = True
            return self.command(None), StepInfo({}, None, None)
        learn_bases = learn and self.steps % self.cfg.coding.learn_every == 0
        if learn:
            self.steps += 1
        results = self.code(learn_bases)                           # eqs. (2)-(4), per scale
        f = np.concatenate([f for f, _ in results.values()])       # a copy: the coders reuse theirs
        errors = {name: e for name, (_, e) in results.items()}
        reward = self.reward(errors)                               # eq. (5)
        x = self.normaliser.normalise(f, learn or self.cfg.actor_critic.adapt_at_test, learn).copy()
        told = eye_reset and self.cfg.jumps.efference_copy
        jump = told or (self.detector is not None and self.detector.is_jump(x, errors))
        if learn and not jump:                                     # a jump's r(k) measures no action
            self.credit(reward, x)
        if learn and self.detector is not None:
            self.practise(x, errors, told)
        actions = self.act(x, learn, hold or jump)                 # eqs. (7)-(8)
        return self.command(actions), StepInfo(errors, reward, actions, jump, f)   # eq. (9)

    def practise(self, x: np.ndarray, errors: dict[str, float], told: bool) -> None:
        """The jump detector's lesson (:mod:`.jumps`): every ``jumps.every`` steps the real pair
        (no jump, unless the efference copy says so) and a pair made of a remembered frame and
        this one (a jump); with ``jumps.slip_lag`` also this frame beside the one ``slip_lag``
        steps back, one scene moved by several steps' slip (no jump; skipped if the eye was
        re-centred between them, as far as the agent is told). Every ``jumps.memory`` steps
        the remembered frames move on."""
        j, det = self.cfg.jumps, self.detector
        current = {name: self.X[name][:, sc.patch ** 2:] for name, sc in self.scales.items()}   # p(k)
        if j.slip_lag:
            self.recent.append({n: p.copy() for n, p in current.items()})
            self.since_reset = 0 if told else self.since_reset + 1
        if self.steps % j.memory == 0:
            self.remembered = {"older": self.remembered.get("newer"),
                               "newer": {n: p.copy() for n, p in current.items()}}
        older = self.remembered.get("older")
        if older is None or self.steps % j.every:
            return
        det.learn(self.made_pair(older, current), True)
        det.learn(det.inputs(x, errors), told)
        if j.slip_lag and len(self.recent) == self.recent.maxlen and self.since_reset >= j.slip_lag:
            det.learn(self.made_pair(self.recent[0], current), False)       # [p(k-lag) | p(k)], one scene

    def made_pair(self, older: dict, current: dict) -> np.ndarray:
        """The detector's input for a pair of the agent's making, ``[older | p(k)]`` per scale."""
        made, made_errors = [], {}
        for name, coder in self.coders.items():
            f, e = coder.step(np.concatenate([older[name], current[name]], axis=1), learn=False)
            made.append(f.copy())
            made_errors[name] = e
        x_made = self.normaliser.normalise(np.concatenate(made), False).copy()
        return self.detector.inputs(x_made, made_errors)

    def see(self, window: np.ndarray) -> None:
        """Eq. (1): per scale, shift p(k) into the p(k-1) half of x and extract the new p(k)."""
        for name, sc in self.scales.items():
            X, half = self.X[name], sc.patch ** 2
            X[:, :half] = X[:, half:]
            self.patches(window, sc, out=X[:, half:])

    def code(self, learn: bool) -> dict[str, tuple[np.ndarray, float]]:
        """Eqs. (2)-(4) at each scale: ``{name: (f, e)}``; the bases learn (eq. 3) if ``learn``."""
        out = {}
        for name, coder in self.coders.items():
            f, e = coder.step(self.X[name], learn)
            self.check(name, f, e)
            out[name] = (f, e)
        return out

    @staticmethod
    def check(name: str, f: np.ndarray, e: float) -> None:
        # a sum of finite features is finite (they are squares of unit-scale coefficients, far from
        # overflow), and NaN or inf carries into it: one reduction instead of a mask (measured 26 us)
        if not (math.isfinite(e) and math.isfinite(float(f.sum()))):   # the bases have not learned from it
            raise NumericalError(f"non-finite features or reconstruction error of the {name} scale")

    def credit(self, reward: float, x: np.ndarray) -> None:
        """The two-step credit assignment (Fig. 4): ``r(k)`` and ``x(k)`` close the
        transition of the action taken at ``k-2``, the oldest pending one."""
        if len(self.pending) == 2 and self.pending[0] is not None:
            x_old, a_old, pi_old = self.pending[0]
            self.ac.update(x_old, a_old, pi_old, reward, x)

    def act(self, x: np.ndarray, learn: bool, hold: bool) -> tuple | None:
        """Eqs. (7)-(8): an action per axis, sampled (training, and kept pending until its
        reward arrives) or greedy (test); none if ``hold`` (in training: a jump)."""
        policies = self.ac.policies
        if learn and hold:
            self.pending.append(None)
            return None
        if learn:
            probs = [p.distribution(x) for p in policies]
            actions = tuple(p.sample(pi, self.explore) for p, pi in zip(policies, probs))
            self.pending.append((x, actions, probs))
            return actions
        if hold:
            return None
        return tuple(p.greedy(x) for p in policies)

    def command(self, actions) -> np.ndarray:
        """Eq. (9): ``v(k+1) = v(k-1) + a(k)``, clipped; shifts the velocity history."""
        h = self.history
        v = h[0].copy()
        for axis in range(2):
            if actions is not None:
                v[axis] += self.ac.policies[axis].increment(actions[axis])
            v[axis] = min(max(v[axis], -self.limits[axis]), self.limits[axis])
        h[0] = h[1]
        h[1] = v
        return v

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        return {"coders": {n: c.state_dict() for n, c in self.coders.items()},
                "normaliser": self.normaliser.state_dict(), "ac": self.ac.state_dict(),
                "explore": self.explore.bit_generator.state, "history": self.history.copy(),
                "X": {n: X.copy() for n, X in self.X.items()}, "primed": self.primed, "steps": self.steps,
                "pending": [None if p is None else (p[0].copy(), list(p[1]), [q.copy() for q in p[2]])
                            for p in self.pending],
                **({"detector": self.detector.state_dict(),
                    "remembered": self.remembered, "since_reset": self.since_reset,
                    "recent": list(self.recent)} if self.detector is not None else {})}

    def load_state_dict(self, s: dict) -> None:
        for n, c in self.coders.items():
            c.load_state_dict(s["coders"][n])
        self.normaliser.load_state_dict(s["normaliser"])
        self.ac.load_state_dict(s["ac"])
        self.explore.bit_generator.state = s["explore"]
        self.history = np.array(s["history"], float)
        self.X = {n: np.array(s["X"][n], self.coders[n].D.dtype) for n in self.scales}
        self.primed = bool(s["primed"])
        self.steps = int(s.get("steps", 0))           # a model saved before learn_every without a detector: none
        self.pending = deque((None if p is None else
                              (np.array(p[0]), tuple(pol.action_of(v) for pol, v in zip(self.ac.policies, p[1])),
                               [np.array(q) for q in p[2]])
                              for p in s["pending"]), maxlen=2)
        if self.detector is not None and "detector" in s:
            self.detector.load_state_dict(s["detector"])
            self.remembered = {k: None if v is None else {n: np.array(p, self.X[n].dtype) for n, p in v.items()}
                               for k, v in s["remembered"].items()}
            self.since_reset = int(s.get("since_reset", 0))
            self.recent = deque(({n: np.array(p, self.X[n].dtype) for n, p in r.items()} for r in s.get("recent", [])),
                                maxlen=self.cfg.jumps.slip_lag + 1)
