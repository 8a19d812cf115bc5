"""Truck description and its payload interpolation (docs/model.md §1, §1.1).

``TruckDescription`` is the validated config; ``VehicleParams`` is the truck at
one payload, with every field a float or a broadcastable numpy array, so the
same model functions serve one case (the node) and millions (the sweep).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from .params import TRUCK_PARAMS, default_config_path, load_params_file

__all__ = ["TruckDescription", "VehicleParams", "FloatOrArray", "GRAVITY_MPS2", "load_truck", "default_truck"]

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


@dataclass(frozen=True)
class TruckDescription:
    """Validated truck config: empty and full-payload values (docs/model.md §1, §5)."""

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

    def check_consistency(self, source: str) -> None:
        where = f"{source}: " if source else ""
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
