"""The truck parameters calibration fits (issue 15; docs/model.md §12): the ones the source names as guessed
per truck -- tyre damping front and rear, tyre stiffness (or, for a truck with load-deflection tables, each
axle's table scale), and the pitch inertia empty and full. Everything else (masses, geometry, tyre size,
powertrain) is known from the truck's data sheet and stays as the starting file gives it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

__all__ = ["FitParameter", "fit_parameters", "IYY_EMPTY", "IYY_FULL", "DAMPING_NAMES"]

IYY_EMPTY, IYY_FULL = "truck.iyy_empty_kg_m2", "truck.iyy_full_kg_m2"
DAMPING_NAMES = ("truck.tyre_damping_front_n_s_per_m", "truck.tyre_damping_rear_n_s_per_m")


@dataclass(frozen=True, slots=True)
class FitParameter:
    """One fitted parameter: its params-file name, how it is shown, and what it means."""

    name: str  # the params-file name (truck.*)
    symbol: str  # as docs/model.md writes it
    unit: str  # of the shown value
    display_scale: float  # shown value = value x display_scale
    description: str

    def shown(self, value: float) -> float:
        return value * self.display_scale


_DAMPING = (FitParameter("truck.tyre_damping_front_n_s_per_m", "c_tf", "kN s/m", 1e-3, "front tyre damping"),
            FitParameter("truck.tyre_damping_rear_n_s_per_m", "c_tr", "kN s/m", 1e-3, "rear tyre damping"))
_STIFFNESS = (FitParameter("truck.tyre_stiffness_front_n_per_m", "k_tf", "kN/m", 1e-3, "front tyre stiffness"),
              FitParameter("truck.tyre_stiffness_rear_n_per_m", "k_tr", "kN/m", 1e-3, "rear tyre stiffness"))
_TABLE_SCALE = (FitParameter("truck.tyre_table_scale_front", "s_f", "", 1.0,
                             "front tyre load-deflection table scale (its slope x s_f)"),
                FitParameter("truck.tyre_table_scale_rear", "s_r", "", 1.0,
                             "rear tyre load-deflection table scale (its slope x s_r)"))
_INERTIA = (FitParameter(IYY_EMPTY, "I_yy,empty", "t m^2", 1e-3, "pitch inertia, empty"),
            FitParameter(IYY_FULL, "I_yy,full", "t m^2", 1e-3, "pitch inertia, full payload"))


def fit_parameters(params: Mapping[str, Any]) -> tuple[FitParameter, ...]:
    """The parameters fitted for the truck described by validated ``params``: the table scales instead of the
    constant stiffnesses when ``truck.tyre_stiffness_model`` is ``load_table``."""
    tables = params.get("truck.tyre_stiffness_model", "constant") == "load_table"
    return _DAMPING + (_TABLE_SCALE if tables else _STIFFNESS) + _INERTIA
