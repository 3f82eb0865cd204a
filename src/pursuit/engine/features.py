"""The compiled feature normaliser (the model: :mod:`pursuit.model.features`).

:func:`_zscore` equals :meth:`model.features.FeatureNormaliser.zscore` bit for bit on
any CPU: the same IEEE operations (each correctly rounded) in the same order,
elementwise, without fast-math (a test compares them).
"""

from __future__ import annotations

import numba
import numpy as np

from ..model.features import FeatureNormaliser


@numba.njit(cache=True, nogil=True)
def _zscore(m1, m2, f, rate, update, corr, scale, out):
    """Optionally move the running moments towards ``f``; then ``out = (f - mean) scale / sd``.
    Equals :meth:`model.features.FeatureNormaliser.zscore`."""
    for j in range(f.shape[0]):
        if update:
            m1[j] += rate * (f[j] - m1[j])
            m2[j] += rate * (f[j] * f[j] - m2[j])
        mean = m1[j] / corr
        var = max(m2[j] / corr - mean * mean, 0.0)
        out[j] = (f[j] - mean) * (scale / np.sqrt(var + 1e-12))


class CompiledNormaliser(FeatureNormaliser):
    """:class:`model.features.FeatureNormaliser` on :func:`_zscore`."""

    zscore = staticmethod(_zscore)
