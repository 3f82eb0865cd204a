"""Rules of one's own for the model (docs/extending.md): each is a plain function that a
configuration names as "examples/extending/rules.py:NAME".

* :func:`mod_step`: a basis rule other than the paper's gradient step, the online
  Method of Optimal Directions (Engan, Aase & Husoy 1999): the least-squares
  dictionary for this batch's codes, blended into the current one.
* :func:`fine_weighted_reward`: a reward that weighs the fine scale's error twice.
"""

from __future__ import annotations

import numpy as np

from pursuit.model.sparse import Code

BLEND = 0.05     # how far each batch moves the bases towards its least-squares dictionary
RIDGE = 1e-2     # Tikhonov term: atoms the batch did not use stay where they are


def mod_step(D: np.ndarray, code: Code, eta: float) -> np.ndarray:
    """``D <- normalise((1 - b) D + b D_MOD)`` with the ridge least-squares dictionary of the
    batch, ``D_MOD = argmin ||X - A D'||^2 + RIDGE ||D' - D||^2``, ``X = A D + E`` the
    patches and ``A`` their coefficients (``eta`` is not used: ``BLEND`` is the rate)."""
    A = code.coef                                   # (n, N)
    X = A @ D + code.residual                       # the patches, as the code reconstructs them
    N = D.shape[0]
    D_mod = np.linalg.solve(A.T @ A + RIDGE * np.eye(N), A.T @ X + RIDGE * D)
    D = (1.0 - BLEND) * D + BLEND * D_mod
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def fine_weighted_reward(errors: dict[str, float]) -> float:
    """``-(e_C + 2 e_F)``: the fine scale's error counts twice."""
    return -(errors.get("coarse", 0.0) + 2.0 * errors.get("fine", 0.0))
