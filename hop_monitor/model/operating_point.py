"""Operating point and feasibility checks (docs/model.md §2), vectorised.

Every function broadcasts over any batch shape of its inputs. Entries that
fail a check carry NaN in the quantities that do not exist for them (slip,
lambda, omega) and the reason in ``flags``; nothing here warns or raises.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import SPEED_KINDS
from .truck import GRAVITY_MPS2, VehicleParams

__all__ = ["Feasibility", "OperatingPoint", "operating_point", "grade_percent_to_rad", "equilibrium", "traction",
           "feasibility", "slip", "ground_and_wheel_speed", "SPEED_KINDS", "TRACTION_ASYMPTOTE",
           "MIN_SPEED_MPS"]

TRACTION_ASYMPTOTE = 1.02  # Zoz-Brixius: mu_g(s) = 1.02 (1 - e^(-C s)) + rho
MIN_SPEED_MPS = 0.1  # below this the slip model (omega -> 0) is not defined


class Feasibility(enum.IntFlag):
    """Why a case is infeasible (docs/model.md §2 checks, eqs. 2.15-2.18), as bit flags."""

    OK = 0
    FRONT_WHEEL_LIFT = 1  # N_f0 <= 0
    REAR_WHEEL_LIFT = 2  # N_r0 <= 0
    TRACTION_LIMIT = 4  # mu_r0 beyond the traction curve's maximum
    POWER_LIMIT = 8  # driving (or retarding) power above the limit
    INVALID_INPUT = 16  # non-finite input or model quantity
    BELOW_MIN_SPEED = 32  # standstill or creeping: the slip model needs omega > 0

    def describe(self) -> str:
        if self == Feasibility.OK:
            return "feasible"
        names = {Feasibility.FRONT_WHEEL_LIFT: "front wheel lift", Feasibility.REAR_WHEEL_LIFT: "rear wheel lift",
                 Feasibility.TRACTION_LIMIT: "traction limit", Feasibility.POWER_LIMIT: "power limit",
                 Feasibility.INVALID_INPUT: "invalid input",
                 Feasibility.BELOW_MIN_SPEED: f"speed below {MIN_SPEED_MPS} m/s"}
        return ", ".join(text for flag, text in names.items() if self & flag)


# ---------------------------------------------------------------- the equations
# Plain arithmetic on floats or arrays alike: the vectorised ``operating_point`` below and the
# compiled per-cycle kernels (``margins``) call these very functions, so the equations exist once.

def equilibrium(W, m, ax, cb, sb, a, b, h, h_f, h_r, rho):
    """F_r0, N_f0, N_r0 (docs/model.md eqs. 2.5-2.7); grade plus d'Alembert force: W sin(beta) -> W sin(beta) + m a_x
    (eq. 2.19)."""
    along = W * sb + m * ax
    F_r = along + rho * W * cb  # F_r0 = W (sin b + rho cos b)
    denom = a + b + (h_r - h_f) * rho
    N_f = (W * b * cb - h * along - (h - h_r) * rho * W * cb) / denom
    N_r = (W * a * cb + h * along + (h - h_f) * rho * W * cb) / denom
    return F_r, N_f, N_r


def traction(F_r, N_r, n_rear, rubber_constant, width, diameter, rho):
    """Zoz-Brixius per rear tyre (docs/model.md eqs. 2.8-2.10, 2.16): wheel numeric C, mu_r0, the slip log argument,
    mu_max."""
    R_r = N_r / n_rear
    C = rubber_constant * width * diameter / R_r
    mu = F_r / N_r
    log_arg = 1.0 - (mu - rho) / TRACTION_ASYMPTOTE
    mu_max = TRACTION_ASYMPTOTE * (1.0 - np.exp(-C)) + rho
    return C, mu, log_arg, mu_max


# Feasibility bits as plain ints (the compiled kernels see them as constants)
_FRONT, _REAR = int(Feasibility.FRONT_WHEEL_LIFT), int(Feasibility.REAR_WHEEL_LIFT)
_TRACTION, _INVALID, _SLOW = int(Feasibility.TRACTION_LIMIT), int(Feasibility.INVALID_INPUT), \
    int(Feasibility.BELOW_MIN_SPEED)


def feasibility(V, beta, ax, N_f, N_r, mu, mu_max, log_arg):
    """Feasibility bits bar the power check (docs/model.md §2 checks, eqs. 2.15-2.16): a non-finite input or
    load (INVALID_INPUT); then, for finite ones, a wheel lift (N <= 0), speed below MIN_SPEED_MPS and, where
    both axles carry load, mu_r0 off the traction curve. ``mu``, ``mu_max``, ``log_arg``: ``traction`` at
    N_r0 (any positive stand-in where N_r0 <= 0: those are flagged here without it). 0: feasible."""
    finite = np.isfinite(V) & np.isfinite(beta) & np.isfinite(ax) & np.isfinite(N_f) & np.isfinite(N_r)
    loaded = finite & (N_f > 0.0) & (N_r > 0.0)
    on_curve = (mu <= mu_max) & (log_arg > 0)  # below the traction curve's maximum, with a real slip
    return (_FRONT * (finite & (N_f <= 0.0)) | _REAR * (finite & (N_r <= 0.0))
            | _TRACTION * (loaded & np.logical_not(on_curve))
            | _INVALID * np.logical_not(finite) | _SLOW * (finite & (V < MIN_SPEED_MPS)))


def slip(log_arg, C):
    """s_r0 from mu_g(s) = mu_r0 and lambda_r = dmu/ds at s_r0 (docs/model.md eqs. 2.12-2.13)."""
    s = -np.log(log_arg) / C
    return s, TRACTION_ASYMPTOTE * C * np.exp(-C * s)


def ground_and_wheel_speed(speed, r_r, s, wheel_based):
    """(V, omega_r0) from a measured or prescribed speed (docs/model.md eq. 2.14, §7.12): a ground speed
    (GPS, odometry) is V itself, omega_r0 = V / (r_r (1 - s)); a wheel-based speed V0 = omega_r0 r_r
    (what a driven-wheel speed sensor reads, and the source study's table speed) gives
    omega_r0 = V0 / r_r and the truck's ground speed V = omega_r0 r_r (1 - s)."""
    if wheel_based:
        return speed * (1.0 - s), speed / r_r
    return speed, speed / (r_r * (1.0 - s))  # eq. 2.14


def grade_percent_to_rad(grade_percent: ArrayLike) -> NDArray[np.float64]:
    """Road grade G % to angle: beta = atan(G/100) (docs/model.md eq. 2.1, §7.1)."""
    return np.arctan(np.asarray(grade_percent, dtype=np.float64) / 100.0)


@dataclass(frozen=True)
class OperatingPoint:
    """Steady (or accelerating) operating point; every field has the batch shape."""

    speed_mps: NDArray[np.float64]
    grade_rad: NDArray[np.float64]
    accel_mps2: NDArray[np.float64]
    force_rear_n: NDArray[np.float64]  # F_r0, < 0 when retarding
    load_front_n: NDArray[np.float64]  # N_f0
    load_rear_n: NDArray[np.float64]  # N_r0
    mu: NDArray[np.float64]  # mu_r0 = F_r0 / N_r0
    wheel_numeric: NDArray[np.float64]  # C
    slip: NDArray[np.float64]  # s_r0
    traction_slope: NDArray[np.float64]  # lambda_r = dmu/ds at s_r0
    wheel_speed_rad_s: NDArray[np.float64]  # omega_r0
    power_w: NDArray[np.float64]  # P_r0
    flags: NDArray[np.uint8]  # Feasibility bits; POWER_LIMIT included

    @property
    def shape(self) -> tuple[int, ...]:
        return self.speed_mps.shape


def operating_point(vp: VehicleParams, speed_mps: ArrayLike, grade_rad: ArrayLike,
                    accel_mps2: ArrayLike = 0.0, *, power_includes_slip: bool = True,
                    speed_kind: str = "ground") -> OperatingPoint:
    """Static equilibrium, traction and feasibility (docs/model.md §2 and its a_x extension, eq. 2.19).

    ``speed_kind``: ``ground`` -- ``speed_mps`` is the truck's speed over the road; ``wheel`` -- it is
    the wheel-based speed omega_r0 r_r, and the ground speed is that times (1 - s_r0) (§7.12). The
    result's ``speed_mps`` is always the ground speed V that the dynamics use."""
    if speed_kind not in SPEED_KINDS:
        raise ValueError(f"speed_kind {speed_kind!r}: expected one of {', '.join(SPEED_KINDS)}")
    # The batch shape is that of the inputs and of every vehicle field together.
    shape = np.broadcast_shapes(*(np.shape(x) for x in (speed_mps, grade_rad, accel_mps2)),
                                *(np.shape(getattr(vp, f.name)) for f in fields(vp)))
    V, beta, ax = (np.broadcast_to(np.asarray(x, dtype=np.float64), shape)
                   for x in (speed_mps, grade_rad, accel_mps2))
    m, a, b, h = (np.asarray(x, dtype=np.float64) for x in (vp.mass_kg, vp.a_m, vp.b_m, vp.h_m))
    rho, r_f, r_r = (np.asarray(x, dtype=np.float64) for x in (vp.rho, vp.r_front_m, vp.r_rear_m))
    W = m * GRAVITY_MPS2
    h_f, h_r = h - r_f, h - r_r
    cb, sb = np.cos(beta), np.sin(beta)
    F_r, N_f, N_r = equilibrium(W, m, ax, cb, sb, a, b, h, h_f, h_r, rho)
    # Zoz-Brixius traction per rear tyre; where the rear axle carries no load a stand-in keeps it finite.
    loaded_rear = np.where(np.isfinite(N_r) & (N_r > 0), N_r, 1.0)
    C, mu, log_arg, mu_max = traction(F_r, loaded_rear, vp.n_rear, vp.rubber_constant_n_per_m2, vp.tyre_width_m,
                                      vp.tyre_diameter_m, rho)
    flags = feasibility(V, beta, ax, N_f, N_r, mu, mu_max, log_arg).astype(np.uint8)
    ok_load = (flags & np.uint8(Feasibility.FRONT_WHEEL_LIFT | Feasibility.REAR_WHEEL_LIFT
                                | Feasibility.INVALID_INPUT)) == 0  # both axles carry load: mu, C exist
    ok = flags == 0
    s, lam = slip(np.where(ok, log_arg, 1.0), C)
    V, omega = ground_and_wheel_speed(V, r_r, s, speed_kind == "wheel")
    # P_r0 = F_r0 r_r omega_r0 / eta (with slip) or F_r0 V / eta (without); docs/model.md eqs. 2.17, 2.17b, §7.2.
    # With a wheel-based speed V0, r_r omega_r0 = V0: the power check is F_r0 V0, whatever the slip.
    # Checked only where every other check passes; onboard it is advisory (stability.blocking_flags).
    power = F_r * (r_r * omega if power_includes_slip else V) / vp.efficiency
    over_drive = power > vp.power_max_w
    retard_max = np.asarray(vp.retarding_power_max_w, dtype=np.float64)
    over_retard = (retard_max > 0) & (-power > retard_max)
    flags |= ((ok & (over_drive | over_retard)) * np.uint8(Feasibility.POWER_LIMIT)).astype(np.uint8)
    nan = np.nan
    bc = lambda x: x if np.shape(x) == shape else np.broadcast_to(x, shape)  # noqa: E731
    return OperatingPoint(
        speed_mps=bc(V), grade_rad=beta, accel_mps2=ax,
        force_rear_n=bc(F_r), load_front_n=bc(N_f), load_rear_n=bc(N_r),
        mu=bc(np.where(ok_load, mu, nan)), wheel_numeric=bc(np.where(ok_load, C, nan)),
        slip=bc(np.where(ok, s, nan)), traction_slope=bc(np.where(ok, lam, nan)),
        wheel_speed_rad_s=bc(np.where(ok, omega, nan)), power_w=bc(np.where(ok, power, nan)),
        flags=flags,
    )
