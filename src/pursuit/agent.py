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
variance (rate ``feature_norm_rate``): unit-norm input, so the rates mean
what they say. ``"none"`` feeds ``f`` as in the paper.

The rate 0.01 (a memory of about 100 iterations, half a texture period) was
measured to learn faster than 1e-3 and 1e-4 (training MAE at 124k iterations,
seed 0, an earlier texture split: 7.8 / 5.8 deg/s against 10.5 / 10.3 for
1e-3; 1e-4 was slower still):
the normaliser then adapts to the current texture, like a gain control, so
what is left in ``x`` is mostly the motion. Being part of the sensory front
end, the normaliser keeps adapting in test mode (``adapt_at_test``, default);
the bases and the weights stay frozen. Measured at 200k iterations (seed 0,
test protocol): 3.8 / 5.1 deg/s adapting against 6.3 / 7.1 frozen. z-scoring
the reward as well was measured to slow learning down and is not offered.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np

from . import retina
from .actor_critic import NaturalActorCritic, sample
from .config import Config
from .sparse import SparseCoder, _code_kernel
from .world import _render_kernel


class NumericalError(RuntimeError):
    """A non-finite value in the model (the message names the quantity and the iteration)."""


@numba.njit(cache=True, nogil=True)
def _zscore(m1, m2, f, rate, update, corr, scale, out):
    """Optionally move the running moments towards ``f``; then ``out = (f - mean) scale / sd``."""
    for j in range(f.shape[0]):
        if update:
            m1[j] += rate * (f[j] - m1[j])
            m2[j] += rate * (f[j] * f[j] - m2[j])
        mean = m1[j] / corr
        var = max(m2[j] / corr - mean * mean, 0.0)
        out[j] = (f[j] - mean) * (scale / np.sqrt(var + 1e-12))


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _code_pair_kernel(args0, args1, out, render, tex, p, row0, col0, img):
    """:func:`sparse._code_kernel` of two scales at once, one per thread; ``out[s]`` gets
    scale ``s``'s ``(energy, error energy, learned)``. Numba's thread pool (OpenMP where
    available) wakes its worker faster than a Python thread would. If ``render``, the
    first thread then renders the next frame (``world._render_kernel`` into ``img``): its
    scale, the coarse one, has the shorter step alone (fewer of its atoms move per basis
    step), so the frame fills time the thread would otherwise wait for the fine one."""
    for s in numba.prange(2):
        if s == 0:
            r = _code_kernel(*args0)
            if render:
                _render_kernel(tex, p, row0, col0, img)
        else:
            r = _code_kernel(*args1)
        out[s, 0] = r[0]
        out[s, 1] = r[1]
        out[s, 2] = 1.0 if r[2] else 0.0


def _step_pair(coders: list[SparseCoder], Xs: list[np.ndarray], learn: bool,
               render: tuple | None) -> list[tuple[np.ndarray, float]]:
    """:meth:`SparseCoder.step` of two compiled coders in parallel threads (the same results to
    rounding: the kernels inlined in a parallel region are another compilation of them),
    and the ``render`` job (:meth:`World.window_job`) if given."""
    a, b = coders
    out = np.empty((2, 3))
    job = (True, *render) if render is not None else (False, *_NO_FRAME)
    _code_pair_kernel(a._kernel_args(Xs[0], learn), b._kernel_args(Xs[1], learn), out, *job)
    return [c._finish(float(o[0]), float(o[1]), bool(o[2])) for c, o in zip(coders, out)]


# the render arguments' types when there is no frame to render (not read)
_NO_FRAME = (np.zeros((2, 2), np.float32), np.zeros(20), 0, 0, np.zeros((1, 1), np.float32))


class FeatureNormaliser:
    """Running z-score of the features, scaled to unit expected norm.

    Two sets of running moments see the same features: the fast ones (``rate``,
    a memory of ~1/rate iterations) normalise; the slow ones (``prior_rate``)
    are never used in training and are the scene-independent state that
    :meth:`restore_prior` installs, so that a controller starts every new scene
    from the average of many textures rather than from the last one it trained on.
    """

    def __init__(self, n: int, rate: float, enabled: bool, prior_rate: float = 1e-4):
        self.enabled = enabled
        self.rate = rate
        self.prior_rate = prior_rate
        self.scale = 1.0 / np.sqrt(n)
        self.t = 0
        self.m1 = np.zeros(n)   # running E[f]   (bias-corrected at use)
        self.m2 = np.zeros(n)   # running E[f^2]
        self.prior = {"t": 0, "m1": np.zeros(n), "m2": np.zeros(n)}   # the same at prior_rate
        self.out = np.empty(n)

    def normalise(self, f: np.ndarray, update: bool, track_prior: bool = False) -> np.ndarray:
        """``x`` for the features ``f`` (a buffer reused by the next call), after updating
        the running moments with ``f`` if ``update`` (and the prior's if ``track_prior``)."""
        if not self.enabled:
            return f
        if track_prior:
            p = self.prior
            p["t"] += 1
            _zscore(p["m1"], p["m2"], f, self.prior_rate, True, 1.0, 0.0, self.out)
        if update:
            self.t += 1
        if self.t == 0:
            self.out[:] = 0.0
            return self.out
        corr = 1.0 - (1.0 - self.rate) ** self.t
        _zscore(self.m1, self.m2, f, self.rate, update, corr, self.scale, self.out)
        return self.out

    def restore_prior(self) -> None:
        """Make the slow moments the current ones (a no-op before any were tracked)."""
        p = self.prior
        if p["t"] == 0:
            return
        corr = 1.0 - (1.0 - self.prior_rate) ** p["t"]
        self.m1, self.m2 = p["m1"] / corr, p["m2"] / corr
        self.t = 10**9                  # moments already unbiased: the correction is 1

    def state_dict(self) -> dict:
        return {"t": self.t, "m1": self.m1.copy(), "m2": self.m2.copy(),
                "prior": {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.prior.items()}}

    def load_state_dict(self, s: dict) -> None:
        self.t = int(s["t"])
        self.m1 = np.array(s["m1"], float)
        self.m2 = np.array(s["m2"], float)
        n = self.m1.shape[0]
        p = s.get("prior", {"t": 0, "m1": np.zeros(n), "m2": np.zeros(n)})   # older checkpoints
        self.prior = {"t": int(p["t"]), "m1": np.array(p["m1"], float), "m2": np.array(p["m2"], float)}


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
    reference : bool
        Plain NumPy sparse coding instead of the compiled kernels (tests, benchmarks).
    threads : int
        2 codes the two scales in parallel threads (:func:`_step_pair`; the
        same results as 1, to rounding).
    """

    def __init__(self, cfg: Config, seed: np.random.SeedSequence | int, reference: bool = False,
                 threads: int = 1):
        self.cfg = cfg
        if not isinstance(seed, np.random.SeedSequence):
            seed = np.random.SeedSequence(seed)
        gens = [np.random.default_rng(s) for s in seed.spawn(4)]
        self.scales = {name: getattr(cfg.coding, name) for name in cfg.coding.active}
        scale_gen = {"coarse": gens[0], "fine": gens[1]}
        self.coders = {name: SparseCoder(sc, scale_gen[name], cfg.coding.gram_refresh, reference,
                                         np.dtype(cfg.coding.precision))
                       for name, sc in self.scales.items()}
        n_features = sum(sc.n_bases for sc in self.scales.values())
        self.normaliser = FeatureNormaliser(n_features, cfg.actor_critic.feature_norm_rate,
                                            cfg.actor_critic.feature_norm == "zscore",
                                            cfg.actor_critic.feature_prior_rate)
        self.ac = NaturalActorCritic(n_features, cfg.actor_critic, gens[2])
        self.explore = gens[3]
        self.limits = np.array([cfg.eye.max_pan_velocity, cfg.eye.max_tilt_velocity])
        self.window = cfg.max_window
        self.timer = None                          # a StageTimer, for benchmarks
        # two scales in two threads: compiled coders only (the reference stays plain)
        self.parallel = threads > 1 and len(self.scales) == 2 and not reference
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the previous frame, the pending transitions and the velocity history."""
        # per scale, the spatio-temporal patches x = [p(k-1) | p(k)] of eq. (1)
        self.X = {name: np.zeros((sc.n_patches, sc.dim), self.coders[name].dtype)
                  for name, sc in self.scales.items()}
        self.primed = False                        # is p(k-1) there yet?
        self.history = np.zeros((2, 2))            # rows: v(k-1), v(k), deg/s
        self.pending = deque(maxlen=2)             # (x, actions, probs) of steps k-2, k-1

    # ------------------------------------------------------------------ step
    def _see(self, name: str, window: np.ndarray) -> None:
        """Shift p(k) into the p(k-1) half of x and extract the new p(k) (eq. 1)."""
        X, half = self.X[name], self.scales[name].patch ** 2
        X[:, :half] = X[:, half:]
        retina.scale_patches(window, self.scales[name], out=X[:, half:])

    def _code(self, name: str, learn: bool) -> tuple[np.ndarray, float]:
        """Encode one scale: pooled features (eq. 4) and error (eq. 3); the bases learn.

        With a stage timer the parts run as separate calls so that each can be
        timed; otherwise as one (:meth:`SparseCoder.step`): the same arithmetic.
        (Two scales in two threads are timed together, as one stage.)
        """
        coder, X, timer = self.coders[name], self.X[name], self.timer
        if timer is None:
            f, e = coder.step(X, learn)
        else:
            code = coder.encode(X)
            f, e = coder.summarise(X, code)
            timer.lap("encode")
        self._check(name, f, e)
        if timer is not None and learn:
            coder.learn(code)
            timer.lap("learn bases")
        return f, e

    @staticmethod
    def _check(name: str, f: np.ndarray, e: float) -> None:
        # a sum of finite features is finite (they are squares of unit-scale coefficients, far from
        # overflow), and NaN or inf carries into it: one reduction instead of a mask (measured 26 us)
        if not (math.isfinite(e) and math.isfinite(float(f.sum()))):   # the bases have not learned from it
            raise NumericalError(f"non-finite features or reconstruction error of the {name} scale")

    def step(self, window: np.ndarray, learn: bool = True, hold: bool = False,
             render: tuple | None = None) -> tuple[np.ndarray, StepInfo]:
        """One iteration on the central window of frame ``k``; returns ``(v(k+1), info)``.

        ``window`` is at least ``cfg.max_window`` pixels square (float32 in [0, 1]).
        With ``learn=False`` nothing is updated and actions are greedy (test mode).
        ``hold`` (test mode only) takes no action: ``v(k+1) = v(k-1)``, the command
        eq. (9) gives with ``a(k) = 0``, for a frame pair known to span a jump.
        ``render`` (:meth:`World.window_job`: the next frame, which does not depend on
        this step's command) is rendered during the step: beside the coding in two
        threads, else after it; the pixels are the same either way.
        """
        if hold and learn:
            raise ValueError("hold is a test-mode option (learn=False)")
        timer = self.timer
        for name in self.scales:
            self._see(name, window)
        if timer:
            timer.lap("retina")
        if not self.primed:
            self.primed = True
            if render is not None:
                _render_kernel(*render)
            return self._command(None), StepInfo({}, None, None)

        names = list(self.scales)
        if self.parallel:
            # the scales are independent until their features meet
            results = _step_pair([self.coders[n] for n in names], [self.X[n] for n in names], learn, render)
            for n, (f, e) in zip(names, results):
                self._check(n, f, e)
            if timer:
                timer.lap("code, 2 scales at once" + (" + next frame" if render is not None else ""))
        else:
            results = [self._code(n, learn) for n in names]
            if render is not None:
                _render_kernel(*render)
                if timer:
                    timer.lap("render")
        f = np.concatenate([r[0] for r in results])   # a copy: summarise reuses its buffer
        errors = {n: r[1] for n, r in zip(names, results)}
        reward = -sum(errors.values())
        x = self.normaliser.normalise(f, learn or self.cfg.actor_critic.adapt_at_test, learn).copy()

        if learn and len(self.pending) == 2:
            x_old, a_old, pi_old = self.pending[0]
            self.ac.update(x_old, a_old, pi_old, reward, x)

        if learn:
            probs = [p.probabilities(x) for p in self.ac.policies]
            actions = tuple(sample(pi, self.explore) for pi in probs)
            self.pending.append((x, actions, probs))
        elif not hold:
            actions = tuple(p.greedy(x) for p in self.ac.policies)
        else:
            actions = None
        command = self._command(actions)
        if timer:
            timer.lap("actor-critic")
        return command, StepInfo(errors, reward, actions)

    def _command(self, actions) -> np.ndarray:
        """Eq. (9): ``v(k+1) = v(k-1) + a(k)``, clipped; shifts the velocity history."""
        h = self.history
        v = h[0].copy()
        for axis in range(2):
            if actions is not None:
                v[axis] += self.ac.policies[axis].actions[actions[axis]]
            v[axis] = min(max(v[axis], -self.limits[axis]), self.limits[axis])
        h[0] = h[1]
        h[1] = v
        return v

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        s = {"coders": {n: c.state_dict() for n, c in self.coders.items()},
             "normaliser": self.normaliser.state_dict(), "ac": self.ac.state_dict(),
             "explore": self.explore.bit_generator.state, "history": self.history.copy(),
             "X": {n: X.copy() for n, X in self.X.items()}, "primed": self.primed,
             "pending": [(x.copy(), list(a), [p.copy() for p in pi]) for x, a, pi in self.pending]}
        return s

    def load_state_dict(self, s: dict) -> None:
        for n, c in self.coders.items():
            c.load_state_dict(s["coders"][n])
        self.normaliser.load_state_dict(s["normaliser"])
        self.ac.load_state_dict(s["ac"])
        self.explore.bit_generator.state = s["explore"]
        self.history = np.array(s["history"], float)
        self.X = {n: np.array(s["X"][n], self.coders[n].dtype) for n in self.scales}
        self.primed = bool(s["primed"])
        self.pending = deque(((np.array(x), tuple(int(v) for v in a), [np.array(p) for p in pi])
                              for x, a, pi in s["pending"]), maxlen=2)
