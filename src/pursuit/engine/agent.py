"""The engine's agent: the model's :class:`~pursuit.model.agent.Agent` on the compiled parts,
the scales coded in two threads, the next frame rendered during the step, stage timers.

Nothing here changes what the model computes: :class:`CompiledAgent` swaps the
model's parts for their compiled twins (:mod:`pursuit.engine.sparse`,
:mod:`~pursuit.engine.features`, :mod:`~pursuit.engine.actor_critic`,
:mod:`~pursuit.engine.retina`) and overrides only :meth:`code` (both scales in one
parallel kernel) and :meth:`step` (a render job run beside the coding).
"""

from __future__ import annotations

import numba
import numpy as np

from ..config import Config
from ..model.agent import Agent, StepInfo
from . import retina
from .actor_critic import CompiledActorCritic
from .features import CompiledNormaliser
from .sparse import CompiledSparseCoder, code_kernel
from .world import render_kernel


@numba.njit(cache=True, nogil=True)
def _put(out, s, r):
    """Scale ``s``'s ``(energy, error energy, learned)`` from :func:`sparse.code_kernel` into ``out[s]``."""
    out[s, 0] = r[0]
    out[s, 1] = r[1]
    out[s, 2] = 1.0 if r[2] else 0.0


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _code_pair_kernel(args0, args1, out, render, tex, p, row0, col0, img):
    """:func:`sparse.code_kernel` of two scales at once, one per thread; ``out[s]`` gets
    scale ``s``'s ``(energy, error energy, learned)``. Numba's thread pool (OpenMP where
    available) wakes its worker faster than a Python thread would. If ``render``, the
    first thread then renders the next frame (``world.render_kernel`` into ``img``): its
    scale, the coarse one, has the shorter step alone (fewer of its atoms move per basis
    step), so the frame fills time the thread would otherwise wait for the fine one."""
    for s in numba.prange(2):
        if s == 0:
            _put(out, 0, code_kernel(*args0))
            if render:
                render_kernel(tex, p, row0, col0, img)
        else:
            _put(out, 1, code_kernel(*args1))


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _code_three_kernel(args0, args1, args2, out, render, render_on, tex, p, row0, col0, img):
    """Three scales on two threads (:func:`_code_pair_kernel`'s twin): the first thread codes
    the first two (the coarser and the coarse scale), the second the fine one; the thread
    ``render_on`` then renders the next frame. With the default's patches the three steps
    cost about the same and the frame less, so it goes on the second thread; with more fine
    patches (``coding.fine.stride = 4``: 289 against 81 + 81) on the first."""
    for s in numba.prange(2):
        if s == 0:
            _put(out, 0, code_kernel(*args0))
            _put(out, 1, code_kernel(*args1))
        else:
            _put(out, 2, code_kernel(*args2))
        if render and s == render_on:
            render_kernel(tex, p, row0, col0, img)


# the render arguments' types when there is no frame to render (not read)
_NO_FRAME = (np.zeros((2, 2), np.float32), np.zeros(20), 0, 0, np.zeros((1, 1), np.float32))


def _step_pair(coders: list[CompiledSparseCoder], Xs: list[np.ndarray], learn: bool,
               render: tuple | None, render_on: int) -> list[tuple[np.ndarray, float]]:
    """:meth:`CompiledSparseCoder.step` of two (or three) coders in two parallel threads (the
    same results to rounding: the kernels inlined in a parallel region are another
    compilation of them), and the ``render`` job (:meth:`CompiledWorld.window_job`) if
    given (three coders: on thread ``render_on``, :attr:`CompiledAgent.render_on`). A coder
    whose basis rule has no kernel codes here and learns after, in plain NumPy."""
    out = np.empty((len(coders), 3))
    job = (True, *render) if render is not None else (False, *_NO_FRAME)
    args = [c._kernel_args(X, learn and c.compiled_rule) for c, X in zip(coders, Xs)]
    if len(coders) == 2:
        _code_pair_kernel(*args, out, *job)
    else:
        _code_three_kernel(*args, out, job[0], render_on, *job[1:])
    return [c._finish(float(o[0]), float(o[1]), bool(o[2]), learn) for c, o in zip(coders, out)]


class CompiledAgent(Agent):
    """:class:`model.agent.Agent` on the compiled parts.

    Parameters
    ----------
    cfg, seed
        As the model's agent (the same random draws, in the same order).
    threads : int
        2 codes the scales in two parallel threads (:func:`_step_pair`; three scales: two
        on one thread; the same results as 1, to rounding).
    """

    Normaliser = CompiledNormaliser
    ActorCritic = CompiledActorCritic
    patches = staticmethod(retina.scale_patches)

    def __init__(self, cfg: Config, seed: np.random.SeedSequence | int, threads: int = 1):
        super().__init__(cfg, seed)
        self.parallel = threads > 1 and len(self.scales) in (2, 3)
        n = [sc.n_patches for sc in self.scales.values()]   # three scales: the first thread codes two
        self.render_on = 0 if len(n) == 3 and n[2] > n[0] + n[1] else 1   # the frame beside fewer patches
        self.timer = None                          # a StageTimer, for benchmarks
        self._job = None

    def coder(self, scale, rng: np.random.Generator, rule) -> CompiledSparseCoder:
        coding = self.cfg.coding
        return CompiledSparseCoder(scale, rng, coding.gram_refresh, np.dtype(coding.precision), rule,
                                   coding.gram_update, coding.gram_every)

    def step(self, window: np.ndarray, learn: bool = True, hold: bool = False, eye_reset: bool = False,
             render: tuple | None = None) -> tuple[np.ndarray, StepInfo]:
        """:meth:`model.agent.Agent.step`, and the ``render`` job (:meth:`CompiledWorld.window_job`:
        the next frame, which does not depend on this step's command) run during it: beside
        the coding in two threads, else after it; the pixels are the same either way."""
        timer = self.timer
        self._job = render
        try:
            command, info = super().step(window, learn, hold, eye_reset)
            if timer:
                timer.lap("actor-critic")
            if self._job is not None:               # not rendered beside the coding
                render_kernel(*self._job)
                if timer:
                    timer.lap("render")
        finally:
            self._job = None
        return command, info

    def see(self, window: np.ndarray) -> None:
        super().see(window)
        if self.timer:
            self.timer.lap("retina")

    def code(self, learn: bool) -> dict[str, tuple[np.ndarray, float]]:
        """Both scales in one parallel kernel (with the render job), or one after the other.

        With a stage timer the parts of each scale run as separate calls so that each can
        be timed (the same arithmetic to rounding); two scales in two threads are timed
        together, as one stage.
        """
        timer, names = self.timer, list(self.coders)
        if self.parallel:
            results = _step_pair([self.coders[n] for n in names], [self.X[n] for n in names], learn, self._job,
                                 self.render_on)
            out = dict(zip(names, results))
            for name, (f, e) in out.items():
                self.check(name, f, e)
            if timer:
                timer.lap(f"code, {len(names)} scales at once" + (" + next frame" if self._job is not None else ""))
            self._job = None
            return out
        if timer is None:
            return super().code(learn)
        out = {}
        for name, coder in self.coders.items():
            X = self.X[name]
            code = coder.encode(X)
            f, e = coder.summarise(X, code)
            timer.lap("encode")
            self.check(name, f, e)
            if learn:
                coder.learn(code)
                timer.lap("learn bases")
            out[name] = (f, e)
        return out
