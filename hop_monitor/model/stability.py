"""Damping ratios, the stability verdict and the margin (docs/model.md §4).

``evaluate`` is the one entry point that the node, the replay, ``point`` and
the sweep's eigenvalue route all call: operating point -> matrices ->
eigenvalues -> verdict, for any batch shape.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .dynamics import Matrices, eigenvalues, matrices, state_matrix
from .operating_point import Feasibility, OperatingPoint, operating_point
from .params import spec
from .truck import VehicleParams

__all__ = ["StabilityClass", "DiagnosticLevel", "ModelOptions", "Verdict", "Prepared", "damping_ratio",
           "undamped_entries", "undamped_criteria", "classify", "prepare", "finish", "evaluate", "ZERO_ROOT_TOL",
           "pitch_dominated"]

# |s| below this (1/s) is the rigid-body zero root, never a mode.
ZERO_ROOT_TOL = 1e-9
# An eigenvalue is oscillatory when |omega| > OSC_TOL |s| (LAPACK returns exact
# zeros for real eigenvalues; the tolerance only guards rounding).
OSC_TOL = 1e-12


class StabilityClass(enum.IntEnum):
    """docs/model.md §4 classes, plus the node's STALE (no fresh inputs)."""

    STABLE = 0
    POTENTIALLY_UNSTABLE = 1
    UNSTABLE = 2
    INFEASIBLE = 3
    STALE = 4


class DiagnosticLevel(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels; only the node converts to bytes."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


# ModelOptions field -> the parameter it comes from (model/params.py declares its default and range)
_OPTION_PARAMS = {"zeta_sm": "monitor.zeta_sm", "full_pitch": "monitor.full_pitch_equation",
                  "power_includes_slip": "monitor.power_check_includes_slip", "speed_kind": "input.speed_kind"}
_ALL_BITS = np.uint8(0xFF)
_ALL_BUT_POWER = np.uint8(~Feasibility.POWER_LIMIT & 0xFF)


@dataclass(frozen=True)
class ModelOptions:
    """Model switches and the verdict threshold; defaults are the parameter schema's (``_OPTION_PARAMS``)."""

    zeta_sm: float = spec("monitor.zeta_sm").default
    # the full pitch equation (docs/model.md eq. 3.8, §7.6): the rigorous form
    full_pitch: bool = spec("monitor.full_pitch_equation").default
    power_includes_slip: bool = spec("monitor.power_check_includes_slip").default
    power_limit_infeasible: bool = True  # study: True; onboard the power check is advisory
    # the speed given is the ground speed, or the wheel-based omega_r0 r_r (§7.12)
    speed_kind: str = spec("input.speed_kind").default

    @classmethod
    def from_params(cls, params: Mapping[str, Any], **changes: Any) -> "ModelOptions":
        value = lambda name: params.get(_OPTION_PARAMS[name], spec(_OPTION_PARAMS[name]).default)  # noqa: E731
        opts = cls(zeta_sm=float(value("zeta_sm")), full_pitch=bool(value("full_pitch")),
                   power_includes_slip=bool(value("power_includes_slip")), speed_kind=str(value("speed_kind")))
        return opts if not changes else cls(**{**opts.__dict__, **changes})

    @property
    def blocking_flags(self) -> np.uint8:
        """The Feasibility bits that make a case infeasible: all, or all but POWER_LIMIT where the power
        check is advisory (onboard: the truck *is* at that speed)."""
        return _ALL_BITS if self.power_limit_infeasible else _ALL_BUT_POWER


@dataclass(frozen=True)
class Verdict:
    """Per-case verdict; array fields share the batch shape (eigenvalues add a 5)."""

    stability_class: NDArray[np.int8]
    flags: NDArray[np.uint8]  # Feasibility bits (POWER_LIMIT kept even when advisory)
    eigenvalues: NDArray[np.complex128]  # (..., 5), 5-state form, sorted by damping ratio
    zeta_min: NDArray[np.float64]  # least damping ratio over oscillatory modes; NaN if infeasible
    margin: NDArray[np.float64]  # zeta_min - zeta_SM
    frequency_hz: NDArray[np.float64]  # of the least-damped mode (0 for a real root)
    growth_rate_per_s: NDArray[np.float64]  # sigma of the least-damped mode
    D: NDArray[np.float64]  # undamped criterion (docs/model.md eq. 4.3)
    H_hat: NDArray[np.float64]  # k12 k21 (docs/model.md eq. 4.4)
    op: OperatingPoint
    mx: Matrices
    zeta_sm: float

    def case(self, index: Any = ()) -> dict[str, Any]:
        """One case as plain Python values (for JSON, tables and messages)."""
        eig = self.eigenvalues[index]
        cls = StabilityClass(int(self.stability_class[index]))
        flags = Feasibility(int(self.flags[index]))
        return {
            "class": cls.name, "feasibility": flags.describe(),
            "zeta_min": float(self.zeta_min[index]), "margin": float(self.margin[index]),
            "frequency_hz": float(self.frequency_hz[index]),
            "growth_rate_per_s": float(self.growth_rate_per_s[index]),
            "D": float(self.D[index]), "H_hat": float(self.H_hat[index]),
            "eigenvalues": [complex(s) for s in eig],
        }


def pitch_dominated(eigvecs: ArrayLike, half_wheelbase_m: float) -> NDArray[np.bool_]:
    """The bounce/pitch label of each mode (docs/model.md §7.10): pitch when its pitch angle times half the
    wheelbase (the axle displacement it causes) exceeds its bounce displacement. ``eigvecs`` (..., states, modes)
    with state 0 = z and 1 = theta, as ``np.linalg.eig`` returns them for the 5-state matrix (eq. 3.7);
    (..., modes) booleans."""
    v = np.asarray(eigvecs)
    return np.abs(v[..., 1, :]) * half_wheelbase_m > np.abs(v[..., 0, :])


def damping_ratio(s: ArrayLike) -> NDArray[np.float64]:
    """zeta = -Re(s)/|s| (docs/model.md eq. 4.1); NaN for the zero root (|s| <= ZERO_ROOT_TOL), never a divide by 0."""
    s = np.asarray(s, dtype=np.complex128)
    mag = np.abs(s)
    nonzero = mag > ZERO_ROOT_TOL
    return np.where(nonzero, -s.real / np.where(nonzero, mag, 1.0), np.nan)


def undamped_entries(k11, k12, k21, k22, m, I):
    """D and H_hat (docs/model.md eqs. 4.3-4.4) from K's entries, m and I_yy: plain arithmetic on floats
    or arrays alike (``undamped_criteria`` and the study's compiled grid loop call this very function)."""
    t = k11 / m - k22 / I
    return t * t + 4.0 * k21 * k12 / (m * I), k12 * k21


def undamped_criteria(mx: Matrices) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """D and H_hat of docs/model.md eqs. 4.3-4.4 from K (C dropped)."""
    K = mx.stiffness
    return undamped_entries(K[..., 0, 0], K[..., 0, 1], K[..., 1, 0], K[..., 1, 1], mx.mass_diag[..., 0],
                            mx.mass_diag[..., 1])


def classify(eig: NDArray[np.complex128], zeta_sm: float) -> dict[str, NDArray[Any]]:
    """Verdict quantities from eigenvalues (..., n) (docs/model.md §4, §7.3). NaN rows -> NaN/-1 class."""
    zeta = damping_ratio(eig)
    mag = np.abs(eig)
    nonzero = mag > ZERO_ROOT_TOL  # NaN rows are False
    oscillatory = nonzero & (np.abs(eig.imag) > OSC_TOL * mag)
    unstable_any = np.any(nonzero & (eig.real > 0), axis=-1)
    real_unstable = nonzero & ~oscillatory & (eig.real > 0)
    # Least damping over oscillatory modes; a growing real root counts as zeta = -1;
    # with neither, the motion is overdamped: zeta_min = 1.
    zeta_osc = np.where(oscillatory, zeta, np.inf)
    zeta_osc = np.where(real_unstable, -1.0, zeta_osc)
    idx = np.argmin(zeta_osc, axis=-1)
    zeta_min = np.take_along_axis(zeta_osc, idx[..., None], axis=-1)[..., 0]
    s_min = np.take_along_axis(eig, idx[..., None], axis=-1)[..., 0]
    none = ~np.isfinite(zeta_min)
    zeta_min = np.where(none, 1.0, zeta_min)
    valid = np.all(np.isfinite(eig), axis=-1)
    potential = np.any(oscillatory & (zeta <= zeta_sm), axis=-1)
    cls = np.where(unstable_any, StabilityClass.UNSTABLE,
                   np.where(potential, StabilityClass.POTENTIALLY_UNSTABLE, StabilityClass.STABLE))
    cls = np.where(valid, cls, StabilityClass.INFEASIBLE).astype(np.int8)
    nan = np.nan
    freq = np.where(none, 0.0, np.abs(s_min.imag) / (2 * np.pi))
    growth = np.where(none, np.where(valid, np.max(np.where(nonzero, eig.real, -np.inf), axis=-1), nan), s_min.real)
    zeta_min = np.where(valid, zeta_min, nan)
    # Order each case's eigenvalues by damping ratio (least damped first), conjugates together.
    order_key = np.where(np.isfinite(zeta), zeta, 2.0) + 1e-6 * np.where(eig.imag < 0, 1.0, 0.0)
    eig_sorted = np.take_along_axis(eig, np.argsort(order_key, axis=-1, kind="stable"), axis=-1)
    return {"class": cls, "zeta_min": zeta_min, "margin": zeta_min - zeta_sm,
            "frequency_hz": np.where(valid, freq, nan), "growth_rate_per_s": np.where(valid, growth, nan),
            "eigenvalues": eig_sorted}


@dataclass(frozen=True)
class Prepared:
    """The front half of ``evaluate``: operating point, matrices, state matrices, feasibility."""

    op: OperatingPoint
    mx: Matrices
    A: NDArray[np.float64]
    D: NDArray[np.float64]
    H_hat: NDArray[np.float64]
    flags: NDArray[np.uint8]
    feasible: NDArray[np.bool_]
    options: ModelOptions

    def take(self, index: Any) -> "Prepared":
        """The cases at ``index`` of a 1-D batch (a slice or an index array)."""
        op = type(self.op)(**{f.name: np.asarray(getattr(self.op, f.name))[index] for f in fields(self.op)})
        mx = Matrices(self.mx.mass_diag[index], self.mx.damping[index], self.mx.stiffness[index])
        return Prepared(op, mx, self.A[index], self.D[index], self.H_hat[index], self.flags[index],
                        self.feasible[index], self.options)

    def worst_margin(self, hint_zeta: float = math.nan) -> float:
        """Least margin over the feasible cases: bisection on the Hurwitz test for the non-growing
        ones, eigenvalues for the growing ones (whose margins are below any non-growing one)."""
        from .routh import worst_zeta

        f = np.flatnonzero(self.feasible)
        if f.size == 0:
            return math.nan
        z, growing = worst_zeta(self.mx.mass_diag[f], self.mx.damping[f], self.mx.stiffness[f], hint=hint_zeta)
        if growing.any():
            return float(np.nanmin(finish(self.take(f[growing])).margin))
        return z - self.options.zeta_sm


def prepare(vp: VehicleParams, speed_mps: ArrayLike, grade_rad: ArrayLike, accel_mps2: ArrayLike = 0.0,
            options: ModelOptions = ModelOptions()) -> Prepared:
    """Operating point -> M, C, K -> 5-state matrices and feasibility, broadcast over any batch."""
    with np.errstate(all="ignore"):  # garbage-in rows are flagged INVALID below, not warned
        op = operating_point(vp, speed_mps, grade_rad, accel_mps2,
                             power_includes_slip=options.power_includes_slip, speed_kind=options.speed_kind)
        mx = matrices(vp, op, full_pitch=options.full_pitch)
        A = state_matrix(mx)
        D, H_hat = undamped_criteria(mx)
    flags = op.flags.copy()
    finite_A = np.all(np.isfinite(A), axis=(-2, -1))
    flags |= np.where(finite_A | (flags != 0), 0, Feasibility.INVALID_INPUT).astype(np.uint8)
    feasible = ((flags & options.blocking_flags) == 0) & finite_A
    return Prepared(op, mx, A, D, H_hat, flags, feasible, options)


def finish(p: Prepared) -> Verdict:
    """Eigenvalues and the verdict for every feasible case of ``p``."""
    eig = eigenvalues(p.A, p.feasible)
    q = classify(eig, p.options.zeta_sm)
    feasible = p.feasible
    cls = np.where(feasible, q["class"], StabilityClass.INFEASIBLE).astype(np.int8)
    nan_out = lambda x: np.where(feasible, x, np.nan)  # noqa: E731
    return Verdict(stability_class=cls, flags=p.flags, eigenvalues=q["eigenvalues"],
                   zeta_min=q["zeta_min"], margin=q["margin"], frequency_hz=q["frequency_hz"],
                   growth_rate_per_s=q["growth_rate_per_s"], D=nan_out(p.D), H_hat=nan_out(p.H_hat),
                   op=p.op, mx=p.mx, zeta_sm=p.options.zeta_sm)


def evaluate(vp: VehicleParams, speed_mps: ArrayLike, grade_rad: ArrayLike, accel_mps2: ArrayLike = 0.0,
             options: ModelOptions = ModelOptions()) -> Verdict:
    """Operating point -> M, C, K -> eigenvalues -> verdict, broadcast over any batch."""
    return finish(prepare(vp, speed_mps, grade_rad, accel_mps2, options))
