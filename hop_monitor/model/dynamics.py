"""Linearised 3-DOF equations of motion and their eigenvalues (docs/model.md §3).

q = (z, theta, x): bounce (down +), pitch (nose up +), fore-aft (forward +).
``M q'' + C q' + K q = 0``. All functions take leading batch dimensions and
return ``(..., 3, 3)`` matrices or ``(..., n)`` eigenvalues.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .operating_point import OperatingPoint
from .truck import VehicleParams

__all__ = ["Matrices", "matrices", "tyre_matrices", "state_matrix", "eigenvalues"]


@dataclass(frozen=True)
class Matrices:
    """M (diagonal, as (..., 3)), C and K (..., 3, 3)."""

    mass_diag: NDArray[np.float64]
    damping: NDArray[np.float64]
    stiffness: NDArray[np.float64]

    @property
    def M(self) -> NDArray[np.float64]:
        return self.mass_diag[..., :, None] * np.eye(3)


# ---------------------------------------------------------------- the equations
# Plain arithmetic on floats or arrays alike: ``matrices`` below and the compiled per-cycle kernels
# (``margins``) call these very functions, so the matrix entries exist once.

def traction_coupling(lam, N_r, r_r, omega, h, h_r, V, mu, rho):
    """G = lambda_r N_r / (r_r omega_r0), Q = h_r + V / omega_r0, e = mu h - rho h_r (docs/model.md eq. 3.3)."""
    return lam * N_r / (r_r * omega), h_r + V / omega, mu * h - rho * h_r


def damping_entries(c_f, c_r, a, b, h, h_f, rho, mu, e, G, Q):
    """C row-major (docs/model.md eq. 3.4): tyre dampers plus the slip coupling G."""
    return (c_f + c_r, -c_f * a + c_r * b, 0.0,
            -c_f * a + c_r * b + rho * h_f * c_f - e * c_r,
            c_f * a**2 + c_r * b**2 - rho * h_f * c_f * a - e * c_r * b + h * Q * G, h * G,
            rho * c_f - (mu - rho) * c_r, -rho * c_f * a - (mu - rho) * c_r * b + Q * G, G)


def stiffness_entries(k_f, k_r, a, b, h_f, h_r, rho, mu, e, N_f, N_r, full_pitch):
    """K's first two columns row-major, (k11, k12, k21, k22, k31, k32) (docs/model.md eq. 3.5; the third is 0)."""
    k21 = -k_f * a + k_r * b + rho * h_f * k_f - e * k_r
    k22 = k_f * a**2 + k_r * b**2 - rho * h_f * k_f * a - e * k_r * b - (N_f * h_f + N_r * h_r)
    if full_pitch:  # optional full pitch equation (docs/model.md eq. 3.8)
        k21 = k21 + mu * N_r
        k22 = k22 + (-rho * a * N_f + rho * b * N_r)
    return (k_f + k_r, -k_f * a + k_r * b, k21, k22, rho * k_f - (mu - rho) * k_r,
            -rho * k_f * a - (mu - rho) * k_r * b)


def matrices(vp: VehicleParams, op: OperatingPoint, *, full_pitch: bool = False) -> Matrices:
    """M, C, K at the operating point (docs/model.md eqs. 3.2-3.5)."""
    shape = op.shape
    f64 = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731  (assignments below broadcast)
    m, I, a, b, h = (f64(x) for x in (vp.mass_kg, vp.iyy_kg_m2, vp.a_m, vp.b_m, vp.h_m))
    rho = f64(vp.rho)
    r_r = f64(vp.r_rear_m)
    h_f, h_r = h - f64(vp.r_front_m), h - r_r
    k_f, k_r = f64(vp.k_front_n_per_m), f64(vp.k_rear_n_per_m)
    c_f, c_r = f64(vp.c_front_n_s_per_m), f64(vp.c_rear_n_s_per_m)
    N_f, N_r, V = op.load_front_n, op.load_rear_n, op.speed_mps
    G, Q, e = traction_coupling(op.traction_slope, N_r, r_r, op.wheel_speed_rad_s, h, h_r, V, op.mu, rho)
    C = np.empty(shape + (3, 3))
    (C[..., 0, 0], C[..., 0, 1], C[..., 0, 2], C[..., 1, 0], C[..., 1, 1], C[..., 1, 2], C[..., 2, 0], C[..., 2, 1],
     C[..., 2, 2]) = damping_entries(c_f, c_r, a, b, h, h_f, rho, op.mu, e, G, Q)
    K = np.zeros(shape + (3, 3))  # third column stays 0: x has no spring
    K[..., 0, 0], K[..., 0, 1], K[..., 1, 0], K[..., 1, 1], K[..., 2, 0], K[..., 2, 1] = stiffness_entries(
        k_f, k_r, a, b, h_f, h_r, rho, op.mu, e, N_f, N_r, full_pitch)
    mass_diag = np.empty(shape + (3,))
    mass_diag[..., 0], mass_diag[..., 1], mass_diag[..., 2] = m, I, m
    return Matrices(mass_diag=mass_diag, damping=C, stiffness=K)


def tyre_matrices(vp: VehicleParams) -> Matrices:
    """The passive truck: tyre springs and dampers only (docs/model.md eq. 3.9: §3 with rho, mu, axle loads and
    the slip coupling G all zero). Depends on the truck and payload alone."""
    shape = np.broadcast_shapes(*(np.shape(getattr(vp, f)) for f in ("mass_kg", "iyy_kg_m2", "a_m", "h_m")))
    zero, one = np.zeros(shape), np.ones(shape)
    op = OperatingPoint(speed_mps=one, grade_rad=zero, accel_mps2=zero, force_rear_n=zero, load_front_n=zero,
                        load_rear_n=zero, mu=zero, wheel_numeric=zero, slip=zero, traction_slope=zero,
                        wheel_speed_rad_s=one, power_w=zero, flags=np.zeros(shape, np.uint8))
    return matrices(vp.replace(rho=0.0), op)


def state_matrix(mx: Matrices) -> NDArray[np.float64]:
    """5x5 first-order form on y = (z, theta, z', theta', x') (docs/model.md eq. 3.7).

    x never appears (K's third column is 0), so dropping it removes exactly the
    s = 0 root of the 6-state form.
    """
    shape = mx.damping.shape[:-2]
    inv_m = 1.0 / mx.mass_diag  # M is diagonal: M^-1 is a division, no solve needed
    A = np.zeros(shape + (5, 5))
    A[..., 0, 2] = 1.0
    A[..., 1, 3] = 1.0
    A[..., 2:, :2] = -inv_m[..., :, None] * mx.stiffness[..., :, :2]
    A[..., 2:, 2:] = -inv_m[..., :, None] * mx.damping
    return A


def eigenvalues(A: NDArray[np.float64], valid: NDArray[np.bool_] | None = None) -> NDArray[np.complex128]:
    """Batched eigenvalues of ``A`` (..., n, n); rows not ``valid`` give NaN."""
    n = A.shape[-1]
    if valid is None:
        valid = np.all(np.isfinite(A), axis=(-2, -1))
    else:
        valid = valid & np.all(np.isfinite(A), axis=(-2, -1))
    out = np.full(A.shape[:-1], np.nan + 0j, dtype=np.complex128)
    if np.any(valid):
        out[valid] = np.linalg.eigvals(A[valid])
    return out.reshape(A.shape[:-2] + (n,))
