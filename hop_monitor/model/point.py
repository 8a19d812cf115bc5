"""One operating point on a truck, evaluated and reported (``hop-monitor point`` prints it).

``point_report`` runs the model's own chain (``stability.evaluate``: operating point §2 -> M, C, K §3 ->
eigenvalues -> verdict §4) and collects what a reader checks by hand into a ``PointReport``: the
inputs, the truck at that payload, its tyres' loads and stiffness (docs/model.md §11), the operating point, the feasibility checks, every eigenvalue with
its damping ratio (``stability.damping_ratio``, docs/model.md eq. 4.1) and frequency (eq. 4.2), and
the verdict. ``PointReport.as_dict`` is the JSON form (field names are the JSON keys).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..errors import HopMonitorError
from .params import MAX_PAYLOAD_FRACTION
from .operating_point import Feasibility, grade_percent_to_rad
from .stability import ModelOptions, damping_ratio, evaluate
from .truck import TruckDescription, VehicleParams, load_truck

__all__ = ["KMH_PER_MPS", "eigenvalue_records", "PointInputs", "PointVehicle", "PointTyres", "PointOperatingPoint",
           "PointFeasibility", "PointEigenvalue", "PointChoices", "PointReport", "point_report"]

KMH_PER_MPS = 3.6


@dataclass(frozen=True, slots=True)
class PointInputs:
    speed_mps: float
    speed_kmh: float
    grade_percent: float  # positive uphill
    grade_deg: float  # beta = atan(grade_percent / 100), in degrees
    payload_t: float  # metric tonnes
    accel_mps2: float


@dataclass(frozen=True, slots=True)
class PointVehicle:
    """The truck at the point's payload (docs/model.md §1)."""

    mass_kg: float
    iyy_kg_m2: float
    a_m: float  # CG to front axle
    b_m: float  # CG to rear axle
    h_m: float  # CG height


@dataclass(frozen=True, slots=True)
class PointTyres:
    """One tyre of each axle at the point (docs/model.md §11): its static load and radial stiffness."""

    stiffness_model: str  # truck.tyre_stiffness_model: "constant" or "load_table"
    load_per_tyre_front_n: float  # N_f0 / n_f
    load_per_tyre_rear_n: float  # N_r0 / n_r
    stiffness_front_n_per_m: float  # k_tf (per tyre)
    stiffness_rear_n_per_m: float  # k_tr
    # load_table: is the load within the table's loads? (beyond them the end segment's slope holds, eq. 11.2);
    # None for a constant stiffness
    front_load_within_table: bool | None
    rear_load_within_table: bool | None


@dataclass(frozen=True, slots=True)
class PointOperatingPoint:
    """The steady operating point (docs/model.md §2); NaN where it does not exist."""

    force_rear_n: float
    load_front_n: float
    load_rear_n: float
    mu: float
    wheel_numeric: float
    slip: float
    traction_slope: float
    wheel_speed_rad_s: float
    power_w: float


@dataclass(frozen=True, slots=True)
class PointFeasibility:
    front_wheel_lift: bool
    rear_wheel_lift: bool
    traction_limit: bool
    power_limit: bool
    invalid_input: bool
    power_limit_is_advisory: bool


@dataclass(frozen=True, slots=True)
class PointEigenvalue:
    """One root s = sigma + j omega of the 5-state form."""

    real_per_s: float
    imag_rad_per_s: float
    zeta: float | None  # -Re(s)/|s| (eq. 4.1); None for a zero root
    frequency_hz: float  # |omega| / 2 pi (eq. 4.2)


def eigenvalue_records(roots) -> tuple[PointEigenvalue, ...]:
    """Roots s of the 5-state form as records: zeta by eq. 4.1 (``stability.damping_ratio``; None for a zero
    root), frequency |omega| / 2 pi (eq. 4.2). Used by ``point`` and ``hop-monitor simulate``."""
    roots = [complex(s) for s in roots]
    zetas = damping_ratio(roots) if roots else []
    return tuple(PointEigenvalue(real_per_s=s.real, imag_rad_per_s=s.imag, zeta=float(z) if z == z else None,
                                 frequency_hz=abs(s.imag) / (2 * math.pi)) for s, z in zip(roots, zetas))


@dataclass(frozen=True, slots=True)
class PointChoices:
    """The model choices the numbers depend on, in words."""

    grade_to_angle: str
    power_check: str
    full_pitch_equation: bool


@dataclass(frozen=True, slots=True)
class PointReport:
    """One operating point, evaluated (NaN: no value, e.g. an infeasible point)."""

    truck: str
    inputs: PointInputs
    vehicle: PointVehicle
    tyres: PointTyres
    operating_point: PointOperatingPoint
    feasibility: PointFeasibility
    eigenvalues: list[PointEigenvalue]  # least damped first; empty when infeasible
    verdict: str  # StabilityClass name
    reason: str  # what made the point infeasible ("" if feasible)
    zeta_sm: float
    zeta_min: float
    margin: float  # zeta_min - zeta_SM
    frequency_hz: float  # of the least-damped mode
    growth_rate_per_s: float  # sigma of the least-damped mode
    D: float  # undamped criterion (eq. 4.3)
    H_hat: float  # k12 k21 (eq. 4.4)
    choices: PointChoices

    def as_dict(self) -> dict[str, Any]:
        """The report as nested plain dicts and lists, keys in field order (NaN kept: JSON writers decide)."""
        return dataclasses.asdict(self)


def _tyres(truck: TruckDescription, vp: VehicleParams, load_front_n: float, load_rear_n: float) -> PointTyres:
    per_front, per_rear = load_front_n / truck.tyres_front, load_rear_n / truck.tyres_rear
    rules = truck.tyre_stiffness_rules
    front_in, rear_in = (None, None) if rules is None else (bool(rules[0].covers(per_front)),
                                                            bool(rules[1].covers(per_rear)))
    return PointTyres(stiffness_model=truck.tyre_stiffness_model, load_per_tyre_front_n=per_front,
                      load_per_tyre_rear_n=per_rear,
                      stiffness_front_n_per_m=float(vp.k_front_n_per_m) / truck.tyres_front,
                      stiffness_rear_n_per_m=float(vp.k_rear_n_per_m) / truck.tyres_rear,
                      front_load_within_table=front_in, rear_load_within_table=rear_in)


def point_report(speed_mps: float, grade_percent: float, payload_t: float, *,
                 config: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
                 accel_mps2: float = 0.0, power_advisory: bool = False) -> PointReport:
    """Evaluate one operating point on the truck of ``config`` (default: the reference truck) with
    parameter ``overrides`` (validated names -> values); ``power_advisory``: the power limit does not
    make the point infeasible (as in the node)."""
    truck, params = load_truck(config, dict(overrides or {}))
    max_payload_kg = truck.payload_capacity_kg * MAX_PAYLOAD_FRACTION
    if not 0.0 <= payload_t * 1000.0 <= max_payload_kg:
        raise HopMonitorError(f"payload {payload_t:g} t is out of range: allowed [0, "
                              f"{max_payload_kg / 1000:g}] t ({MAX_PAYLOAD_FRACTION:g} x capacity)")
    options = ModelOptions.from_params(params, power_limit_infeasible=not power_advisory)
    beta = grade_percent_to_rad(grade_percent)
    vp = truck.at_operating_point(payload_t * 1000.0, beta, accel_mps2)
    v = evaluate(vp, speed_mps, beta, accel_mps2, options)
    op, flags = v.op, Feasibility(int(v.flags))
    case = v.case()
    roots = [s for s in case["eigenvalues"] if s == s]  # NaN roots: infeasible, no modes
    eigen = list(eigenvalue_records(roots))
    return PointReport(
        truck=truck.id,
        inputs=PointInputs(speed_mps=speed_mps, speed_kmh=speed_mps * KMH_PER_MPS, grade_percent=grade_percent,
                           grade_deg=math.degrees(float(op.grade_rad)), payload_t=payload_t, accel_mps2=accel_mps2),
        vehicle=PointVehicle(mass_kg=float(vp.mass_kg), iyy_kg_m2=float(vp.iyy_kg_m2), a_m=float(vp.a_m),
                             b_m=float(vp.b_m), h_m=float(vp.h_m)),
        tyres=_tyres(truck, vp, float(op.load_front_n), float(op.load_rear_n)),
        operating_point=PointOperatingPoint(
            force_rear_n=float(op.force_rear_n), load_front_n=float(op.load_front_n),
            load_rear_n=float(op.load_rear_n), mu=float(op.mu), wheel_numeric=float(op.wheel_numeric),
            slip=float(op.slip), traction_slope=float(op.traction_slope),
            wheel_speed_rad_s=float(op.wheel_speed_rad_s), power_w=float(op.power_w)),
        feasibility=PointFeasibility(front_wheel_lift=bool(flags & Feasibility.FRONT_WHEEL_LIFT),
                                     rear_wheel_lift=bool(flags & Feasibility.REAR_WHEEL_LIFT),
                                     traction_limit=bool(flags & Feasibility.TRACTION_LIMIT),
                                     power_limit=bool(flags & Feasibility.POWER_LIMIT),
                                     invalid_input=bool(flags & Feasibility.INVALID_INPUT),
                                     power_limit_is_advisory=power_advisory),
        eigenvalues=eigen,
        verdict=case["class"], reason=case["feasibility"],
        zeta_sm=options.zeta_sm, zeta_min=case["zeta_min"], margin=case["margin"],
        frequency_hz=case["frequency_hz"], growth_rate_per_s=case["growth_rate_per_s"],
        D=case["D"], H_hat=case["H_hat"],
        choices=PointChoices(grade_to_angle="beta = atan(grade_percent / 100)",
                             power_check="P = F_r0 r_r omega_r0 / eta (slip included)"
                             if options.power_includes_slip else "P = F_r0 V / eta (slip excluded)",
                             full_pitch_equation=options.full_pitch),
    )
