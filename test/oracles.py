"""Test-only oracles: independent or slower routes that the tests compare the kernels against.

They lived in the kernels (``dynamics.state_matrix_6``, ``stability.Prepared.fast_class``) though no
code but the tests used them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hop_monitor.model.dynamics import Matrices
from hop_monitor.model.routh import classify_batch
from hop_monitor.model.stability import Prepared, StabilityClass


def state_matrix_6(mx: Matrices) -> NDArray[np.float64]:
    """Full 6x6 first-order form on (q, q') (docs/model.md §3); has the exact s = 0 root that the
    5-state form (``dynamics.state_matrix``) drops."""
    shape = mx.damping.shape[:-2]
    inv_m = 1.0 / mx.mass_diag
    A = np.zeros(shape + (6, 6))
    A[..., :3, 3:] = np.eye(3)
    A[..., 3:, :3] = -inv_m[..., :, None] * mx.stiffness
    A[..., 3:, 3:] = -inv_m[..., :, None] * mx.damping
    return A


def fast_class(p: Prepared) -> NDArray[np.int8]:
    """Class of each case of ``p`` by the eigenvalue-free Routh-Hurwitz route (``routh.classify_batch``);
    INFEASIBLE where not feasible."""
    out = np.full(p.feasible.shape, StabilityClass.INFEASIBLE, dtype=np.int8)
    f = p.feasible
    if np.any(f):
        out[f] = classify_batch(p.mx.mass_diag[f], p.mx.damping[f], p.mx.stiffness[f], p.options.zeta_sm)
    return out
