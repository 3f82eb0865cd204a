"""How closely two code paths must agree, for the tests that compare them.

Bit equality is promised only for the same instructions run twice (the same seed, a
resume, ``--seeds`` against ``--seed`` with one thread per run). Two *different* paths
that compute the same formula (a fused kernel against separate calls, a kernel inlined
in a parallel region against the same kernel alone, compiled code against NumPy, another
BLAS library) may round differently, and how they round depends on the CPU: OpenBLAS
picks its kernels by CPU (Haswell's AVX2 kernels sum in another order than SkylakeX's
AVX-512 ones) and numba compiles for the host. Those tests assert agreement to a stated
tolerance with :func:`assert_agree`; ``.ci/run`` runs them (marker ``rounding``) a
second time under another CPU's kernels.
"""

from __future__ import annotations

import numpy as np

# A training trajectory of ~80 iterations, compared array by array relative to each array's
# largest element. Measured (tests/test_training.py's small configuration, checked by
# test_the_trajectory_tolerance_covers_rounding_and_catches_more): one ulp of the coders'
# precision added to every feature, error and basis at every step moves the arrays by at most
# 5.4e-12 after 80 steps in float64 (the feature z-score amplifies early differences, while
# the variances are small). In float32 by 5e-7, until a nudge flips an atom that matching
# pursuit picks (two correlations within a float32 ulp, a few times in 10^5 picks): the basis
# it would have moved stays and another moves, 3.6e-3 of the fine bases' largest element
# (measured with numba's Haswell code generation). The tolerances allow ~200 times the float64
# drift and ~5 such flips; a critic learning rate off by 1 % moves the arrays by 7e-3.
TRAJECTORY = {"float32": 2e-2, "float64": 1e-9}


def ulps(n: float, dtype) -> float:
    """``n`` units in the last place of 1.0 in ``dtype``, as a relative tolerance."""
    return n * float(np.finfo(dtype).eps)


def assert_agree(actual, desired, rel: float, what: str = "") -> None:
    """``max |actual - desired| <= rel * max |desired|``: agreement relative to the array's
    largest element (an element near zero gets the array's tolerance, not its own)."""
    a, d = np.asarray(actual, np.float64), np.asarray(desired, np.float64)
    assert a.shape == d.shape, f"{what}: shapes {a.shape} and {d.shape}"
    scale = float(np.abs(d).max(initial=0.0))
    err = float(np.abs(a - d).max(initial=0.0))
    assert err <= rel * scale, (f"{what}: differ by {err:.3g}, more than {rel:.3g} of "
                                f"the largest element {scale:.3g} ({err / max(scale, 1e-300):.3g})")
