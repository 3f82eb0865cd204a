"""The slip sense: a read-out of the retinal slip that the agent calibrates from its own commands.

Not the paper's; this project's addition (docs/continuous.md, "A slip sense from the
efference copy"). The reward of eq. (5) is nearly flat within ~1 deg/s of no slip, so the
actor-critic learns the small corrections poorly, while the pooled features (eq. 4) hold the
slip to a few tenths of a deg/s. The slip sense reads it out, learned without any label from
the world:

* **Odd features.** ``D(k) = f([p(k-1) | p(k)]) - f([p(k) | p(k-1)])``: the pooled features
  of the frame pair less those of the same pair played backwards, both coded by the model's
  frozen bases (eqs. 2-4). Playing a pair backwards reverses its slip, so ``D`` is odd in the
  slip and exactly zero where the two frames agree: no slip reads no slip, with no offset to
  learn (a read-out of ``f`` itself must learn its zero, and that is where one fitted on
  command changes alone fails).
* **The efference copy.** The pair ``(k-1, k)`` slips by ``s(k) = v(k-1) - u``, ``u`` the eye
  velocity that would hold the image still (eq. 9's timing: ``v(k-1)`` is held between frames
  ``k-1`` and ``k``). While ``u`` holds, two successive pairs differ by ``s(k+1) - s(k) =
  v(k) - v(k-1)``, a change the agent commanded itself. So ``s = (D / sigma_D) w`` is fitted
  by ridge regression of those command changes on the changes of ``D``. Pairs across a change
  of ``u`` (a reversal of the object, a new scene: the agent is not told of them) are
  outliers of that regression and are trimmed by their residual; pairs the agent knows span a
  jump (the efference copy of an eye reset, its jump detector) are left out.
* **Use.** Where the policy's greedy change on an axis is small (``|a| <= small``) and the
  sensed slip is within the range it was calibrated on, the command becomes ``v(k+1) =
  v(k-1) - s`` (eq. 9 with ``a = -s``): the fine corrections come from the sense, the large
  ones (a reversal, a new object) stay the policy's.

Because the read-out is fitted in the units of the agent's commands, a motor gain or a
rotated camera is calibrated into it as well: what it learns is the command change that
undoes what it sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def pair_features(agent, reverse: bool = False) -> np.ndarray:
    """The pooled features (eq. 4, before the normaliser) of the agent's current frame pair
    ``[p(k-1) | p(k)]`` per scale, or of ``[p(k) | p(k-1)]`` (``reverse``), coded by its frozen
    bases. A new array (the coders reuse their buffers)."""
    out = []
    for name, coder in agent.coders.items():
        X, half = agent.X[name], agent.scales[name].patch ** 2
        if reverse:
            X = np.ascontiguousarray(np.concatenate([X[:, half:], X[:, :half]], axis=1))
        f, _ = coder.step(X, learn=False)
        out.append(np.array(f, dtype=float))
    return np.concatenate(out)


def odd_features(agent, forward: np.ndarray | None = None) -> np.ndarray:
    """``D(k)``: the features of the current pair (``forward``, if the step already pooled
    them) less those of the pair played backwards."""
    return (pair_features(agent) if forward is None else forward) - pair_features(agent, reverse=True)


@dataclass
class SlipSense:
    """``s = (D / scale) @ weights`` (deg/s, pan and tilt), and where it replaces the policy.

    ``small``: the policy's greedy changes (deg/s) it replaces; ``span``: the largest sensed
    slip it trusts (the slips it was calibrated on); ``kept`` and ``spread``: the share of
    command changes the fit kept and the robust SD of their residual (deg/s), per axis."""

    scale: np.ndarray
    weights: np.ndarray
    small: float = 2.5
    span: float = 3.0
    kept: tuple = (1.0, 1.0)
    spread: tuple = (0.0, 0.0)

    def __post_init__(self):
        self.scale, self.weights = np.asarray(self.scale, float), np.asarray(self.weights, float)
        if self.scale.ndim != 1 or self.weights.shape != (len(self.scale), 2):
            raise ValueError(f"a slip sense needs scale (n,) and weights (n, 2), got {self.scale.shape} "
                             f"and {self.weights.shape}")
        if not (np.all(np.isfinite(self.weights)) and np.all(self.scale > 0)):
            raise ValueError("a slip sense needs finite weights and positive scales")
        if not (self.small >= 0 and self.span > 0):
            raise ValueError(f"a slip sense needs small >= 0 and span > 0, got {self.small} and {self.span}")

    @property
    def n_features(self) -> int:
        return len(self.scale)

    def __call__(self, D: np.ndarray) -> np.ndarray:
        """The sensed slip (deg/s) of odd features ``D`` (one pair, or rows of pairs)."""
        return (np.asarray(D, float) / self.scale) @ self.weights

    def correct(self, agent, earlier: np.ndarray, info, D: np.ndarray | None = None) -> np.ndarray:
        """After ``agent.step`` (test mode) took greedy actions from ``v(k-1) = earlier`` (its
        ``StepInfo`` ``info``): the command with the small changes replaced by ``-s`` (eq. 9),
        kept as ``v(k+1)``. ``D``: the pair's odd features, if already computed."""
        v, actions = agent.history[1].copy(), info.actions
        slip = self(odd_features(agent, info.features) if D is None else D)
        for axis, policy in enumerate(agent.ac.policies):
            if abs(policy.increment(actions[axis])) <= self.small and abs(slip[axis]) <= self.span:
                v[axis] = min(max(earlier[axis] - slip[axis], -agent.limits[axis]), agent.limits[axis])
        agent.history[1] = v
        return v

    def state_dict(self) -> dict:
        return {"scale": self.scale.copy(), "weights": self.weights.copy(), "small": float(self.small),
                "span": float(self.span), "kept": list(map(float, self.kept)),
                "spread": list(map(float, self.spread))}

    @classmethod
    def from_state(cls, s: dict) -> "SlipSense":
        return cls(s["scale"], s["weights"], s["small"], s["span"], tuple(s["kept"]), tuple(s["spread"]))


def command_changes(rows: list) -> tuple[np.ndarray, np.ndarray]:
    """``(dD, dv)``: the changes of ``D`` and of the held velocity between successive pairs.

    ``rows``: per step, ``(D(k), v(k-1), known_jump)``, or None where there was no pair (the
    first frame after a reset); pairs next to a known jump give no change."""
    dD, dv = [], []
    for a, b in zip(rows[:-1], rows[1:]):
        if a is None or b is None or a[2] or b[2]:
            continue
        dD.append(b[0] - a[0])
        dv.append(np.subtract(b[1], a[1]))
    if not dD:
        raise ValueError("no two successive frame pairs to calibrate the slip sense on")
    return np.array(dD), np.array(dv)


def fit_sense(rows: list, ridge: float = 1.0, trim: float = 3.0, passes: int = 4,
              small: float = 2.5, span: float = 3.0) -> SlipSense:
    """Fit a :class:`SlipSense` to the agent's own experience ``rows`` (:func:`command_changes`).

    Per axis, ridge regression (penalty ``ridge`` per change, features scaled by their SD over
    the pairs, not centred: ``D = 0`` must read no slip) of the command changes on the changes
    of ``D``, refitted ``passes`` times on the changes whose residual is within ``trim`` robust
    SDs (1.4826 MAD) of the last fit's: a reversal or a new scene the agent was not told of
    changes the slip by far more than the command did."""
    if ridge <= 0 or trim <= 0 or passes < 0:
        raise ValueError(f"fit_sense needs ridge > 0, trim > 0 and passes >= 0, got {ridge}, {trim}, {passes}")
    D = np.array([r[0] for r in rows if r is not None and not r[2]])
    scale = D.std(0) + 1e-9 * (np.abs(D).max() + 1e-30)
    dD, dv = command_changes(rows)
    A = dD / scale
    n = A.shape[1]
    weights, kept, spread = np.zeros((n, 2)), [], []
    for axis in range(2):
        keep = np.ones(len(A), bool)
        for _ in range(passes + 1):
            a = A[keep]
            w = np.linalg.solve(a.T @ a + ridge * len(a) * np.eye(n), a.T @ dv[keep, axis])
            r = np.abs(A @ w - dv[:, axis])
            sd = 1.4826 * float(np.median(r[keep]))
            keep = r <= trim * sd
        weights[:, axis] = w
        kept.append(float(keep.mean()))
        spread.append(sd)
    return SlipSense(scale, weights, small, span, tuple(kept), tuple(spread))
