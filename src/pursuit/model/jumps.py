"""Frame pairs that span a jump of the image: an eye reset or a new scene (this project's addition).

A pair ``(k-1, k)`` across a jump shows two unrelated images. Its reward ``r(k)``
measures no consequence of any action, and its features describe no motion: the
paper's agent learns from the one and acts on the other (docs/jumps.md: what those
pairs cost the protocol). Two sources tell the agent of a jump
(``[jumps]``, docs/jumps.md):

- the **efference copy** of its own re-centring saccade: the eye is the robot's,
  so the robot knows when it put it back (``Agent.step(..., eye_reset=True)``);
- the **learned detector** for a new scene, which no signal announces. No label
  from the world trains it: the agent makes its own examples of a jump. Every
  ``jumps.every`` iterations it also codes a pair of its own making, the patches
  of a frame it remembered ``jumps.memory`` iterations ago (another scene, as
  far as it can tell: the training shows a new photograph every 200) beside the
  current ones, and a logistic read-out of the features and errors learns to
  tell that pair (a jump) from the real one (no jump). Its input is what the
  actor-critic sees, the normalised features ``x``, and the two scales'
  reconstruction errors.

A threshold on the total reconstruction error alone does not separate the two kinds
of pair (docs/jumps.md); a read-out of the features does.
"""

from __future__ import annotations

import math

import numpy as np


class JumpDetector:
    """A logistic read-out ``P(jump) = sigmoid(u . [x, e^C, e^F, 1])`` learned from made-up jumps
    (one error per scale, at least two entries).

    Parameters
    ----------
    n_features : int
        The length of ``x``.
    rate : float
        The read-out's learning rate (a step of logistic regression per example).
    threshold : float
        ``P(jump)`` above which a pair is a jump.
    n_errors : int
        Entries for the scales' reconstruction errors (a missing scale's entry is 0).
    """

    def __init__(self, n_features: int, rate: float, threshold: float, n_errors: int = 2):
        self.rate, self.threshold, self.n_errors = rate, threshold, n_errors
        self.u = np.zeros(n_features + n_errors + 1)
        self.examples = 0

    def inputs(self, x: np.ndarray, errors: dict[str, float]) -> np.ndarray:
        e = list(errors.values()) + [0.0] * (self.n_errors - len(errors))
        return np.concatenate([x, e, [1.0]])

    def probability(self, z: np.ndarray) -> float:
        s = float(self.u @ z)
        return 1.0 / (1.0 + math.exp(-s)) if s > -500 else 0.0

    def is_jump(self, x: np.ndarray, errors: dict[str, float]) -> bool:
        return self.examples > 0 and self.probability(self.inputs(x, errors)) > self.threshold

    def learn(self, z: np.ndarray, jump: bool) -> None:
        """One step of logistic regression on the example ``z`` labelled ``jump``."""
        self.u += self.rate * ((1.0 if jump else 0.0) - self.probability(z)) * z
        self.examples += 1

    def state_dict(self) -> dict:
        return {"u": self.u.copy(), "examples": self.examples}

    def load_state_dict(self, s: dict) -> None:
        self.u = np.array(s["u"], float)
        self.examples = int(s["examples"])
