"""Tyre radial stiffness from a load-deflection table (docs/model.md §11), vectorised.

A tyre maker gives the load F one tyre carries at each radial deflection delta, one curve per inflation
pressure. The stiffness at a static load N is the curve's slope dF/d(delta) there (source §4.2.4):

* each segment j of a curve has the slope (F[j+1] - F[j]) / (delta[j+1] - delta[j]), assigned to the
  segment's mid-load (F[j] + F[j+1]) / 2 (eq. 11.1);
* between two mid-loads the slope interpolates linearly in load; below the first mid-load the first
  segment's slope holds, above the last the last segment's (eq. 11.2) -- so the stiffness is continuous in
  load (no jumps for an optimiser or the hysteresis), and a load beyond the table takes the end segment's
  slope (``LoadDeflectionTable.covers`` says whether it lies within the table);
* between two tabulated pressures the slope interpolates linearly in pressure (eq. 11.3).

``TyreStiffness`` is one axle's table with its pressure in use and the calibration's scale: the stiffness
of one tyre at a load per tyre, k_t = scale x slope (eq. 11.4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from .params import tyre_table_param_names

__all__ = ["LoadDeflectionTable", "TyreStiffness"]


def _strictly_increasing(x: NDArray[np.float64]) -> bool:
    return bool(np.all(np.diff(x) > 0.0))


@dataclass(frozen=True, slots=True, eq=False)
class LoadDeflectionTable:
    """One tyre's load-deflection curves: load per tyre ``load_n[i, j]`` (N) at deflection
    ``deflection_m[j]`` (m) and inflation pressure ``pressure_kpa[i]`` (kPa)."""

    deflection_m: NDArray[np.float64]  # (D,) strictly increasing, D >= 2
    pressure_kpa: NDArray[np.float64]  # (P,) strictly increasing, P >= 1
    load_n: NDArray[np.float64]  # (P, D) strictly increasing along each row
    mid_load_n: NDArray[np.float64]  # (P, D - 1) each segment's mid-load (eq. 11.1)
    segment_slope_n_per_m: NDArray[np.float64]  # (P, D - 1) each segment's slope dF/d(delta) (eq. 11.1)

    @classmethod
    def build(cls, axle: str, deflection_m: ArrayLike, pressure_kpa: ArrayLike, load_n: ArrayLike, *,
              where: str = "") -> "LoadDeflectionTable":
        """The table of ``axle`` from its three parameters (flat, row-major loads); ConfigError naming the
        parameter when a shape or an order is wrong."""
        names = tyre_table_param_names(axle)
        d = np.asarray(deflection_m, dtype=np.float64).ravel()
        p = np.asarray(pressure_kpa, dtype=np.float64).ravel()
        f = np.asarray(load_n, dtype=np.float64).ravel()
        if d.size < 2 or not _strictly_increasing(d):
            raise ConfigError(f"{where}{names['deflection']} = {d.tolist()} must hold at least 2 strictly increasing "
                              "deflections (m)")
        if p.size < 1 or not _strictly_increasing(p):
            raise ConfigError(f"{where}{names['pressure']} = {p.tolist()} must hold at least 1 strictly increasing "
                              "pressure (kPa)")
        if f.size != p.size * d.size:
            raise ConfigError(f"{where}{names['load']} has {f.size} values: expected {p.size} pressures x {d.size} "
                              f"deflections = {p.size * d.size} (one row per pressure, row-major)")
        rows = f.reshape(p.size, d.size)
        for i, row in enumerate(rows):
            if not _strictly_increasing(row):
                raise ConfigError(f"{where}{names['load']}: the row of pressure {p[i]:g} kPa, {row.tolist()}, must be "
                                  "strictly increasing (a tyre carries more the more it deflects)")
        slope = np.diff(rows, axis=1) / np.diff(d)
        mid = 0.5 * (rows[:, 1:] + rows[:, :-1])
        for a in (d, p, rows, slope, mid):
            a.setflags(write=False)
        return cls(d, p, rows, mid, slope)

    def _pressure_weights(self, pressure_kpa: float) -> tuple[int, int, float]:
        """Rows i, i+1 and weight w of ``pressure_kpa`` (within the table): value = (1-w) row i + w row i+1."""
        p = self.pressure_kpa
        if p.size == 1:
            return 0, 0, 0.0
        i = int(np.clip(np.searchsorted(p, pressure_kpa, side="right") - 1, 0, p.size - 2))
        return i, i + 1, float((pressure_kpa - p[i]) / (p[i + 1] - p[i]))

    def covers_pressure(self, pressure_kpa: float) -> bool:
        return bool(self.pressure_kpa[0] <= pressure_kpa <= self.pressure_kpa[-1])

    def stiffness_n_per_m(self, load_per_tyre_n: ArrayLike, pressure_kpa: float) -> NDArray[np.float64]:
        """The slope dF/d(delta) (N/m) at the loads per tyre (N, any shape) and one pressure within the table
        (eqs. 11.1-11.3); NaN for a NaN load."""
        N = np.asarray(load_per_tyre_n, dtype=np.float64)
        i, j, w = self._pressure_weights(pressure_kpa)
        lo = np.interp(N, self.mid_load_n[i], self.segment_slope_n_per_m[i])  # np.interp holds the end values beyond
        if w == 0.0:
            return lo
        return (1.0 - w) * lo + w * np.interp(N, self.mid_load_n[j], self.segment_slope_n_per_m[j])

    def load_range_n(self, pressure_kpa: float) -> tuple[float, float]:
        """The smallest and largest tabulated load per tyre (N) at ``pressure_kpa`` (linear in pressure)."""
        i, j, w = self._pressure_weights(pressure_kpa)
        row = (1.0 - w) * self.load_n[i] + w * self.load_n[j]
        return float(row[0]), float(row[-1])

    def covers(self, load_per_tyre_n: ArrayLike, pressure_kpa: float) -> NDArray[np.bool_]:
        """Whether each load per tyre lies within the table's loads at ``pressure_kpa`` (beyond them the end
        segment's slope holds, eq. 11.2)."""
        lo, hi = self.load_range_n(pressure_kpa)
        N = np.asarray(load_per_tyre_n, dtype=np.float64)
        return (N >= lo) & (N <= hi)


@dataclass(frozen=True, slots=True, eq=False)
class TyreStiffness:
    """One axle's tyre stiffness rule: its table, the inflation pressure in use (kPa) and the scale on the
    slope (calibration's; 1 as the maker's table says). The pressure being fixed, eqs. 11.2-11.4 are one
    piecewise-linear function of load: ``knots_n`` (the mid-loads of both pressure rows) and the stiffness
    there, ``knot_stiffness_n_per_m``, held beyond the ends -- one ``np.interp`` a call."""

    axle: str  # "front" or "rear"
    table: LoadDeflectionTable
    pressure_kpa: float
    scale: float
    knots_n: NDArray[np.float64]
    knot_stiffness_n_per_m: NDArray[np.float64]

    @classmethod
    def build(cls, axle: str, table: LoadDeflectionTable, pressure_kpa: float, scale: float) -> "TyreStiffness":
        i, j, _ = table._pressure_weights(pressure_kpa)
        knots = np.unique(np.concatenate([table.mid_load_n[i], table.mid_load_n[j]]))
        k = scale * table.stiffness_n_per_m(knots, pressure_kpa)
        for a in (knots, k):
            a.setflags(write=False)
        return cls(axle, table, float(pressure_kpa), float(scale), knots, k)

    @classmethod
    def from_params(cls, axle: str, params: Mapping[str, Any], *, where: str = "") -> "TyreStiffness":
        """The axle's rule from its parameters (``params.tyre_table_param_names``); ConfigError naming the parameter
        when the table is missing, malformed, or the pressure is outside it."""
        names = tyre_table_param_names(axle)
        if not (len(params[names["deflection"]]) and len(params[names["pressure"]]) and len(params[names["load"]])):
            missing = [names[k] for k in ("deflection", "pressure", "load") if not len(params[names[k]])]
            raise ConfigError(f"{where}{missing[0]} is empty: truck.tyre_stiffness_model = 'load_table' needs the "
                              f"{axle} tyre's load-deflection table")
        table = LoadDeflectionTable.build(axle, params[names["deflection"]], params[names["pressure"]],
                                          params[names["load"]], where=where)
        p = float(params[names["pressure_in_use"]])
        if not table.covers_pressure(p):
            raise ConfigError(f"{where}{names['pressure_in_use']} = {p:g} is out of range: allowed "
                              f"[{table.pressure_kpa[0]:g}, {table.pressure_kpa[-1]:g}] kPa (the table's pressures, "
                              f"{names['pressure']})")
        return cls.build(axle, table, p, float(params[names["scale"]]))

    def stiffness_n_per_m(self, load_per_tyre_n: ArrayLike) -> NDArray[np.float64]:
        """k_t of one tyre (N/m) at each load per tyre (N): scale x the table's slope (eq. 11.4); the
        table's own ``stiffness_n_per_m`` to rounding (the blend of two piecewise-linear rows is piecewise
        linear on their joint knots)."""
        return np.interp(load_per_tyre_n, self.knots_n, self.knot_stiffness_n_per_m)

    def covers(self, load_per_tyre_n: ArrayLike) -> NDArray[np.bool_]:
        """Whether each load per tyre lies within the table's loads at the pressure in use."""
        return self.table.covers(load_per_tyre_n, self.pressure_kpa)
