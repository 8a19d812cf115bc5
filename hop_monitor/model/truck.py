"""Truck description and its payload interpolation (docs/model.md §1, §1.1, §11).

``TruckDescription`` is the validated config; ``VehicleParams`` is the truck at
one payload (``at_payload``) or one operating point (``at_operating_point``: the
tyre stiffness of a load-table truck follows the static load, §11), with every
field a float or a broadcastable numpy array, so the same model functions serve
one case (the node) and millions (the sweep).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from .params import TRUCK_PARAMS, TYRE_AXLES, default_config_path, load_params_file
from .tyres import TyreStiffness

__all__ = ["TruckDescription", "VehicleParams", "AxleLoads", "FloatOrArray", "GRAVITY_MPS2", "load_truck",
           "default_truck"]

GRAVITY_MPS2 = 9.81  # docs/model.md eq. 1.1

FloatOrArray = float | NDArray[np.float64]  # one case, or a batch that broadcasts with the others


@dataclass(frozen=True)
class VehicleParams:
    """The truck at one payload, SI units (docs/model.md §1). Fields broadcast. Code reads the fields by
    name, never by position (``margins.VP_INDEX``), so their order here carries no meaning."""

    mass_kg: FloatOrArray
    iyy_kg_m2: FloatOrArray
    a_m: FloatOrArray  # front axle -> CG
    b_m: FloatOrArray  # CG -> rear axle
    h_m: FloatOrArray  # CG height
    r_front_m: FloatOrArray
    r_rear_m: FloatOrArray
    n_front: FloatOrArray
    n_rear: FloatOrArray
    k_front_n_per_m: FloatOrArray  # axle totals k_f = n_f k_tf
    k_rear_n_per_m: FloatOrArray
    c_front_n_s_per_m: FloatOrArray  # axle totals c_f = n_f c_tf
    c_rear_n_s_per_m: FloatOrArray
    tyre_width_m: FloatOrArray
    tyre_diameter_m: FloatOrArray
    rho: FloatOrArray  # rolling resistance coefficient
    power_max_w: FloatOrArray
    retarding_power_max_w: FloatOrArray  # 0: unlimited
    efficiency: FloatOrArray
    rubber_constant_n_per_m2: FloatOrArray

    def replace(self, **changes: FloatOrArray) -> "VehicleParams":
        return replace(self, **changes)

    def as_arrays(self) -> "VehicleParams":
        return VehicleParams(**{f.name: np.asarray(getattr(self, f.name), dtype=np.float64)
                                for f in fields(self)})


@dataclass(frozen=True, slots=True, eq=False)
class AxleLoads:
    """Static axle loads N_f0, N_r0 (N, docs/model.md eqs. 2.6-2.7 with eq. 2.19) and the load per tyre."""

    front_n: FloatOrArray
    rear_n: FloatOrArray
    per_tyre_front_n: FloatOrArray  # N_f0 / n_f
    per_tyre_rear_n: FloatOrArray  # N_r0 / n_r


@dataclass(frozen=True)
class TruckDescription:
    """Validated truck config: empty and full-payload values (docs/model.md §1, §5), and how the tyre
    stiffness is found (§11): ``tyre_stiffness_model`` "constant" (k_tf, k_tr) or "load_table" (each axle's
    load-deflection table; the table fields are empty for a constant truck)."""

    id: str
    mass_empty_kg: float
    mass_full_kg: float
    iyy_empty_kg_m2: float
    iyy_full_kg_m2: float
    a_empty_m: float
    a_full_m: float
    h_empty_m: float
    h_full_m: float
    wheelbase_m: float
    rolling_radius_front_m: float
    rolling_radius_rear_m: float
    tyres_front: int
    tyres_rear: int
    tyre_stiffness_front_n_per_m: float
    tyre_stiffness_rear_n_per_m: float
    tyre_damping_front_n_s_per_m: float
    tyre_damping_rear_n_s_per_m: float
    tyre_width_m: float
    tyre_diameter_m: float
    rolling_resistance: float
    power_max_w: float
    retarding_power_max_w: float
    efficiency: float
    rubber_constant_n_per_m2: float
    tyre_stiffness_model: str = "constant"
    tyre_table_front_deflection_m: tuple[float, ...] = ()
    tyre_table_front_pressure_kpa: tuple[float, ...] = ()
    tyre_table_front_load_n: tuple[float, ...] = ()  # row-major: one row per pressure
    tyre_pressure_front_kpa: float = 0.0
    tyre_table_scale_front: float = 1.0
    tyre_table_rear_deflection_m: tuple[float, ...] = ()
    tyre_table_rear_pressure_kpa: tuple[float, ...] = ()
    tyre_table_rear_load_n: tuple[float, ...] = ()
    tyre_pressure_rear_kpa: float = 0.0
    tyre_table_scale_rear: float = 1.0

    @property
    def payload_capacity_kg(self) -> float:
        return self.mass_full_kg - self.mass_empty_kg

    @classmethod
    def from_params(cls, params: Mapping[str, Any], *, source: str = "") -> "TruckDescription":
        """Build from validated dotted params (``truck.*``) and check cross-field rules."""
        values = {spec.name.split(".", 1)[1]: params[spec.name] for spec in TRUCK_PARAMS}
        truck = cls(**values)
        truck.check_consistency(source)
        return truck

    def _tyre_rules(self, where: str) -> tuple[TyreStiffness, TyreStiffness] | None:
        if self.tyre_stiffness_model != "load_table":
            return None
        params = {f"truck.{f.name}": getattr(self, f.name) for f in fields(self)}
        front, rear = (TyreStiffness.from_params(axle, params, where=where) for axle in TYRE_AXLES)
        return front, rear

    @cached_property
    def tyre_stiffness_rules(self) -> tuple[TyreStiffness, TyreStiffness] | None:
        """(front, rear) load-table stiffness rules (docs/model.md §11); None for a constant-stiffness truck."""
        return self._tyre_rules("")

    def check_consistency(self, source: str) -> None:
        where = f"{source}: " if source else ""
        self._tyre_rules(where)  # a load-table truck's tables: shapes, order, pressure in range (ConfigError)
        if self.mass_full_kg < self.mass_empty_kg:
            raise ConfigError(f"{where}truck.mass_full_kg = {self.mass_full_kg:g} is out of range: "
                              f"allowed [truck.mass_empty_kg = {self.mass_empty_kg:g}, 2e+06] kg")
        for name in ("a_empty_m", "a_full_m"):
            v = getattr(self, name)
            if v >= self.wheelbase_m:
                raise ConfigError(f"{where}truck.{name} = {v:g} is out of range: allowed "
                                  f"(0, truck.wheelbase_m = {self.wheelbase_m:g}) m (CG between the axles)")

    def payload_fraction(self, payload_kg: ArrayLike) -> NDArray[np.float64]:
        """Payload as a fraction of capacity (0 empty, 1 full); not clipped."""
        cap = self.payload_capacity_kg
        p = np.asarray(payload_kg, dtype=np.float64)
        return p / cap if cap > 0 else np.zeros_like(p)

    def at_payload(self, payload_kg: ArrayLike) -> VehicleParams:
        """The truck carrying ``payload_kg``: mass adds, I_yy, a and h interpolate linearly (docs/model.md eq. 1.6)."""
        f = self.payload_fraction(payload_kg)
        lerp = lambda empty, full: empty + (full - empty) * f  # noqa: E731
        a = lerp(self.a_empty_m, self.a_full_m)
        return VehicleParams(
            mass_kg=self.mass_empty_kg + np.asarray(payload_kg, dtype=np.float64),
            iyy_kg_m2=lerp(self.iyy_empty_kg_m2, self.iyy_full_kg_m2),
            a_m=a,
            b_m=self.wheelbase_m - a,
            h_m=lerp(self.h_empty_m, self.h_full_m),
            r_front_m=self.rolling_radius_front_m,
            r_rear_m=self.rolling_radius_rear_m,
            n_front=float(self.tyres_front),
            n_rear=float(self.tyres_rear),
            k_front_n_per_m=self.tyres_front * self.tyre_stiffness_front_n_per_m,
            k_rear_n_per_m=self.tyres_rear * self.tyre_stiffness_rear_n_per_m,
            c_front_n_s_per_m=self.tyres_front * self.tyre_damping_front_n_s_per_m,
            c_rear_n_s_per_m=self.tyres_rear * self.tyre_damping_rear_n_s_per_m,
            tyre_width_m=self.tyre_width_m,
            tyre_diameter_m=self.tyre_diameter_m,
            rho=self.rolling_resistance,
            power_max_w=self.power_max_w,
            retarding_power_max_w=self.retarding_power_max_w,
            efficiency=self.efficiency,
            rubber_constant_n_per_m2=self.rubber_constant_n_per_m2,
        )


    def static_axle_loads(self, vp: VehicleParams, grade_rad: ArrayLike, accel_mps2: ArrayLike = 0.0) -> AxleLoads:
        """N_f0, N_r0 of the truck ``vp`` on grade ``grade_rad`` (rad) at acceleration ``accel_mps2`` (m/s^2):
        the operating point's own equilibrium (docs/model.md eqs. 2.5-2.7, 2.19), so the same numbers."""
        from .operating_point import equilibrium  # operating_point imports this module

        beta = np.asarray(grade_rad, dtype=np.float64)
        ax = np.asarray(accel_mps2, dtype=np.float64)
        m, a, b, h = (np.asarray(x, dtype=np.float64) for x in (vp.mass_kg, vp.a_m, vp.b_m, vp.h_m))
        rho, r_f, r_r = (np.asarray(x, dtype=np.float64) for x in (vp.rho, vp.r_front_m, vp.r_rear_m))
        _, N_f, N_r = equilibrium(m * GRAVITY_MPS2, m, ax, np.cos(beta), np.sin(beta), a, b, h, h - r_f, h - r_r, rho)
        return AxleLoads(N_f, N_r, N_f / vp.n_front, N_r / vp.n_rear)

    def at_operating_point(self, payload_kg: ArrayLike, grade_rad: ArrayLike, accel_mps2: ArrayLike = 0.0) \
            -> VehicleParams:
        """The truck carrying ``payload_kg`` on grade ``grade_rad`` (rad) at acceleration ``accel_mps2``
        (m/s^2), arrays broadcasting: ``at_payload``, and for a load-table truck the axle stiffness totals
        k_f = n_f k_tf(N_f0 / n_f), k_r = n_r k_tr(N_r0 / n_r) at the static loads (docs/model.md §11,
        eq. 11.5). A constant-stiffness truck: exactly ``at_payload(payload_kg)``. Loads do not depend on
        speed. Where no operating point is known (mode labels, the passive model) the level road at rest
        is used: ``at_operating_point(payload, 0.0)``."""
        vp = self.at_payload(payload_kg)
        rules = self.tyre_stiffness_rules
        if rules is None:
            return vp
        front, rear = rules
        loads = self.static_axle_loads(vp, grade_rad, accel_mps2)
        return vp.replace(k_front_n_per_m=self.tyres_front * front.stiffness_n_per_m(loads.per_tyre_front_n),
                          k_rear_n_per_m=self.tyres_rear * rear.stiffness_n_per_m(loads.per_tyre_rear_n))


def load_truck(path: str | Path | None = None,
               overrides: Mapping[str, Any] | None = None) -> tuple[TruckDescription, dict[str, Any]]:
    """Load and validate a params file; return the truck and all validated params."""
    path = Path(path) if path is not None else default_config_path()
    params = load_params_file(path, overrides)
    source = str(path) + (f" with override(s) {', '.join(overrides)}" if overrides else "")
    return TruckDescription.from_params(params, source=source), params


def default_truck() -> TruckDescription:
    """The reference 250-ton truck shipped in config/reference_truck.yaml."""
    return load_truck()[0]
