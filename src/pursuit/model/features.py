"""The feature normaliser: a running z-score of the pooled features (this project's addition).

A documented departure from the paper (docs/design.md §4, docs/decisions.md).

The pooled features are squared matching-pursuit coefficients of unit-norm
patches: each is of order ``1/N`` and the feature vector's norm is about 0.1,
so the paper's learning rates of 0.4 make steps a hundred times smaller than
they read. With ``actor_critic.feature_norm = "zscore"`` (default) the
actor-critic sees ``x = (f - mean) / (sd * sqrt(2N))`` with a running mean and
variance (rate ``feature_norm_rate``): unit-norm input, so the rates mean
what they say. ``"none"`` feeds ``f`` as in the paper.

At the rate 0.01 (a memory of about 100 iterations, half a texture period) the
normaliser adapts to the current texture, like a gain control, so what is left in
``x`` is mostly the motion. Being part of the sensory front end, it keeps adapting
in test mode (``adapt_at_test``, default); the bases and the weights stay frozen.
The reward is not z-scored. docs/decisions.md has what chose the rate, the
adaptation at test and the raw reward.
"""

from __future__ import annotations

import numpy as np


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
            self.zscore(p["m1"], p["m2"], f, self.prior_rate, True, 1.0, 0.0, self.out)
        if update:
            self.t += 1
        if self.t == 0:
            self.out[:] = 0.0
            return self.out
        corr = 1.0 - (1.0 - self.rate) ** self.t
        self.zscore(self.m1, self.m2, f, self.rate, update, corr, self.scale, self.out)
        return self.out

    @staticmethod
    def zscore(m1, m2, f, rate: float, update: bool, corr: float, scale: float, out) -> None:
        """Optionally move the running moments towards ``f``; then ``out = (f - mean) scale / sd``
        with the bias-corrected moments (``corr = 1 - (1 - rate)^t``)."""
        if update:
            m1 += rate * (f - m1)
            m2 += rate * (f * f - m2)
        mean = m1 / corr
        var = np.maximum(m2 / corr - mean * mean, 0.0)
        out[:] = (f - mean) * (scale / np.sqrt(var + 1e-12))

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
