"""The sensitivity study (docs/model.md §5): chunked, resumable, multi-process or Dask.

Data flow per chunk (one grade x one speed): the core's ``operating_point``
for every (rho, h, a) combination -> the core's ``matrices`` at unit tyre
stiffness/damping (M, C, K are affine in k_f, k_r, c_f, c_r, so these bases
give every inner case exactly) -> the compiled Routh-Hurwitz classifier
(``routh``) over (I_yy, k_f, k_r, c_f, c_r). Eigenvalues, through the
core's ``evaluate``, only for the unstable cases and the root-locus sample.

A grid file fixes the study's conventions too (docs/model.md §7.13): grade axis ``grade_deg`` or
``grade_percent``, speed axis ``speed_mph`` or ``speed_kmh``, a ``model:`` block (speed kind, full pitch,
power check) and a ``truck:`` block over the params file. Presets: ``thesis`` (config/reference_grid.yaml,
the default: the source's conventions) and ``physical`` (config/physical_grid.yaml).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import yaml
from numba import njit
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..model import stability
from ..model.dynamics import matrices
from ..model.operating_point import MIN_SPEED_MPS, SPEED_KINDS, Feasibility, grade_percent_to_rad, operating_point
from ..model.params import MAX_PAYLOAD_FRACTION, TRUCK_PARAMS, default_config_path, spec, validate_value
from ..model.routh import classify_one, cos_table
from ..model.stability import ModelOptions, StabilityClass, evaluate
from ..model.truck import TruckDescription, VehicleParams, load_truck
from ..staging import clear_stage

__all__ = ["AXES", "GRADE_AXES", "SPEED_AXES", "MODEL_KEYS", "PRESETS", "GRID_SCHEMA", "CHUNK_SCHEMA", "FLAGS",
           "Grid", "Scenario", "ChunkResult", "load_grid", "default_grid_path", "preset_grid_path", "run_sweep",
           "chunk_result", "chunk_operating_points", "beta_of_chunk", "tyre_load_factors", "write_chunk", "read_chunk",
           "scenario_params", "SweepResult",
           "choices"]

# Axis order of every case index: the chunk axes first (grade, speed), then the operating-point
# axes, then the inner (classifier) axes. AXES is the order with the percent / km/h axis names; a
# scenario's own names (``Scenario.names``) have its grade axis (GRADE_AXES) and speed axis
# (SPEED_AXES) in the first two places (docs/model.md §7.1, §7.13).
AXES = ("grade_percent", "speed_kmh", "rolling_resistance", "h_m", "a_m", "iyy_kg_m2",
        "tyre_stiffness_front_n_per_m", "tyre_stiffness_rear_n_per_m",
        "tyre_damping_front_n_s_per_m", "tyre_damping_rear_n_s_per_m")
MPS_PER_MPH = 0.44704  # exact (international mile)
# grade axis -> what its values mean; speed axis -> m/s per unit
GRADE_AXES = {"grade_percent": "percent grade G, beta = atan(G / 100) (eq. 2.1): evenly spaced in percent",
              "grade_deg": "angle in degrees, beta = grade_deg pi / 180: evenly spaced in angle"}
SPEED_AXES = {"speed_kmh": 1.0 / 3.6, "speed_mph": MPS_PER_MPH}
UNITS = {"grade_percent": "%", "grade_deg": "deg", "speed_kmh": "km/h", "speed_mph": "mph", "rolling_resistance": "",
         "h_m": "m", "a_m": "m", "iyy_kg_m2": "kg m^2", "tyre_stiffness_front_n_per_m": "N/m",
         "tyre_stiffness_rear_n_per_m": "N/m", "tyre_damping_front_n_s_per_m": "N s/m",
         "tyre_damping_rear_n_s_per_m": "N s/m"}
# The grid file's ``model:`` block: key -> (ModelOptions field, allowed values)
MODEL_KEYS = {"speed_kind": ("speed_kind", SPEED_KINDS), "full_pitch": ("full_pitch", (False, True)),
              "power_check_includes_slip": ("power_includes_slip", (False, True))}
# ``hop-monitor sweep --preset NAME``: grid files shipped in config/ (docs/model.md §5)
PRESETS = {"thesis": "reference_grid.yaml", "physical": "physical_grid.yaml"}
# Version of what a chunk means (grid axes and units, model block, truck block): part of the resume
# fingerprint and of the manifest, so chunks written under another version are refused by --resume.
GRID_SCHEMA = 2
# Version of a chunk file's layout (``ChunkResult``, ``write_chunk``/``read_chunk``): in the resume fingerprint,
# the manifest and every chunk file. A resume over chunks of another layout is refused (manifest) or
# recomputes the chunk (a chunk file), never read into the wrong fields. 1: the untyped files before it.
CHUNK_SCHEMA = 2
# The feasibility checks a study counts, in the order of ``ChunkResult.flag_counts``
FLAGS = (Feasibility.FRONT_WHEEL_LIFT, Feasibility.REAR_WHEEL_LIFT, Feasibility.TRACTION_LIMIT,
         Feasibility.POWER_LIMIT, Feasibility.INVALID_INPUT, Feasibility.BELOW_MIN_SPEED)


@dataclass(frozen=True)
class Scenario:
    name: str
    payload_t: float
    axes: dict[str, np.ndarray]  # every entry of ``names``, 1-D, in the grid's units

    @property
    def names(self) -> tuple[str, ...]:
        """Axis names in case-index order: its grade axis, its speed axis, then AXES[2:]."""
        grade = next(k for k in GRADE_AXES if k in self.axes)
        speed = next(k for k in SPEED_AXES if k in self.axes)
        return (grade, speed) + AXES[2:]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.axes[a]) for a in self.names)

    def grade_rad(self, values: ArrayLike) -> np.ndarray:
        """Road angle beta of grade-axis values: atan(G/100) for percent (eq. 2.1), radians for degrees."""
        if self.names[0] == "grade_deg":
            return np.deg2rad(np.asarray(values, dtype=np.float64))
        return grade_percent_to_rad(values)

    def speed_mps(self, values: ArrayLike) -> np.ndarray:
        """Speed-axis values in m/s (the table speed: ground or wheel-based, as the model's speed_kind)."""
        return np.asarray(values, dtype=np.float64) * SPEED_AXES[self.names[1]]

    @property
    def n_cases(self) -> int:
        return int(np.prod(self.shape))

    def chunks(self) -> list[tuple[int, int]]:
        return [(g, v) for g in range(self.shape[0]) for v in range(self.shape[1])]


@dataclass(frozen=True)
class Grid:
    zeta_sm: float
    scenarios: dict[str, Scenario]
    source: str = "reference"
    # the grid file's ``model:`` block (MODEL_KEYS; keys it leaves out come from the options the caller
    # passes, i.e. the params file) and ``truck:`` block (truck parameter -> value, over the params file)
    model: Mapping[str, Any] = field(default_factory=dict)
    truck: Mapping[str, Any] = field(default_factory=dict)

    def model_options(self, options: ModelOptions | None = None) -> ModelOptions:
        """``options`` (default: ModelOptions at the grid's zeta_SM) with the grid's model block on top."""
        options = options or ModelOptions(zeta_sm=self.zeta_sm)
        return replace(options, **{MODEL_KEYS[k][0]: v for k, v in self.model.items()})

    def truck_for(self, truck: TruckDescription) -> TruckDescription:
        """``truck`` with the grid's truck block applied (idempotent)."""
        return _truck_with(truck, self.truck, self.source)

    def fingerprint(self, truck: TruckDescription, options: ModelOptions) -> str:
        h = hashlib.sha256()
        h.update(repr((GRID_SCHEMA, CHUNK_SCHEMA, self.zeta_sm, truck, options)).encode())
        for name, sc in self.scenarios.items():
            h.update(name.encode() + repr(sc.payload_t).encode())
            for a in sc.names:  # the names carry the units: 9.1 deg is not 9.1 %
                h.update(a.encode() + np.ascontiguousarray(sc.axes[a]).tobytes())
        return h.hexdigest()[:16]


def default_grid_path() -> Path:
    """The default study: config/reference_grid.yaml, the source's conventions (preset ``thesis``)."""
    return preset_grid_path("thesis")


def preset_grid_path(name: str) -> Path:
    """The shipped grid file of a preset (PRESETS), next to the reference truck's params file."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return default_config_path().with_name(PRESETS[name])


_TRUCK_FIELDS = tuple(s.name.split(".", 1)[1] for s in TRUCK_PARAMS if s.name != "truck.id")


def _truck_with(truck: TruckDescription, overrides: Mapping[str, Any], source: str) -> TruckDescription:
    if not overrides:
        return truck
    out = replace(truck, **overrides)
    out.check_consistency(f"{source} (truck: block over truck {truck.id})")
    return out


# Limits on a grid: beyond them a typo (count: 1000000000) would exhaust memory or run for days.
MAX_AXIS_COUNT = 10_000  # values per parameter (histograms and chunk files hold one row per value)
MAX_CASES = 10_000_000_000  # cases per scenario: 300 x the reference study's 33,203,125
MAX_CHUNK_CASES = 20_000_000  # cases per chunk (one grade x one speed): 8 bytes each per worker
MAX_CHUNKS = 100_000  # grade x speed values per scenario: one chunk file each
MAX_WORKERS = 256
# Physical bounds of each grid parameter (the truck params file's bounds, params.py, for the truck
# quantities; speed from the slip model's MIN_SPEED_MPS, below which every case would be infeasible
# with no row of the table saying why, to monitor.top_speed_mps' 60 m/s = 216 km/h; grade to 45 degrees).
AXIS_BOUNDS: dict[str, tuple[float, float, bool]] = {  # (lo, hi, lo_open)
    "grade_percent": (-100.0, 100.0, False), "grade_deg": (-45.0, 45.0, False),
    "speed_kmh": (MIN_SPEED_MPS * 3.6, 216.0, False), "speed_mph": (MIN_SPEED_MPS / MPS_PER_MPH, 60.0 / MPS_PER_MPH, False),
    "rolling_resistance": (0.0, 0.5, False), "h_m": (0.0, 20.0, True), "a_m": (0.0, 20.0, True),
    "iyy_kg_m2": (1.0e3, 1.0e9, False), "tyre_stiffness_front_n_per_m": (1.0e3, 1.0e9, False),
    "tyre_stiffness_rear_n_per_m": (1.0e3, 1.0e9, False), "tyre_damping_front_n_s_per_m": (0.0, 1.0e8, False),
    "tyre_damping_rear_n_s_per_m": (0.0, 1.0e8, False)}


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x))


def _axis_count(name: str, spec: Any, where: str) -> int:
    """How many values ``spec`` has; checks its form (not its size)."""
    if isinstance(spec, Mapping):
        unknown = set(spec) - {"min", "max", "count"}
        if unknown or not {"min", "max", "count"} <= set(spec):
            raise ConfigError(f"{where}: {name} must be a number or {{min, max, count}} (got keys {sorted(spec)})")
        lo, hi, n = spec["min"], spec["max"], spec["count"]
        if not all(_is_number(x) for x in (lo, hi)) or not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ConfigError(f"{where}: {name} = {dict(spec)} needs numeric min/max and an integer count >= 1")
        if n > 1 and not hi > lo:
            raise ConfigError(f"{where}: {name} max {hi} must exceed min {lo}")
        return n
    if _is_number(spec):
        return 1
    raise ConfigError(f"{where}: {name} = {spec!r} must be a number or {{min, max, count}}")


def _axis(name: str, spec: Any, where: str) -> np.ndarray:
    n = _axis_count(name, spec, where)
    if n > MAX_AXIS_COUNT:
        raise ConfigError(f"{where}: {name} count {n:,} is beyond the limit of {MAX_AXIS_COUNT:,} values per parameter")
    values = np.linspace(float(spec["min"]), float(spec["max"]), n) if n > 1 else \
        np.array([float(spec["min"] if isinstance(spec, Mapping) else spec)])
    lo, hi, lo_open = AXIS_BOUNDS[name]
    vmin, vmax = float(values[0]), float(values[-1])
    if (vmin <= lo if lo_open else vmin < lo) or vmax > hi:
        unit = f" {UNITS[name]}" if UNITS[name] else ""
        got = f"{vmin:g}" if n == 1 else f"{vmin:g} to {vmax:g}"
        raise ConfigError(f"{where}: {name} = {got}{unit} is out of range: allowed "
                          f"{'(' if lo_open else '['}{lo:g}, {hi:g}]{unit}")
    return values


def _number(value: Any, what: str, where: str) -> float:
    if not _is_number(value):
        raise ConfigError(f"{where}: {what} = {value!r} must be a number")
    return float(value)


def load_grid(path: str | Path | None = None, truck: TruckDescription | None = None) -> Grid:
    """Read a grid YAML (see config/reference_grid.yaml); every parameter named and checked.

    With ``truck``, payloads beyond MAX_PAYLOAD_FRACTION x its capacity (where the monitor clips) and CG
    positions outside its wheelbase are refused too."""
    path = Path(path) if path is not None else default_grid_path()
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read grid file: {exc.strerror or exc}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid YAML: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    where = str(path)
    if not isinstance(doc, Mapping) or not isinstance(doc.get("scenarios"), Mapping) or not doc["scenarios"]:
        raise ConfigError(f"{where}: needs a 'scenarios:' mapping (e.g. empty: {{payload_t: 0}})")
    unknown = set(doc) - {"zeta_sm", "parameters", "scenarios", "model", "truck"}
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(map(str, unknown)))} "
                          "(known: zeta_sm, model, truck, parameters, scenarios)")
    zeta = spec("monitor.zeta_sm")
    zeta_sm = _number(doc.get("zeta_sm", zeta.default), "zeta_sm", where)
    if not zeta.lo < zeta_sm < zeta.hi:  # open at both ends: zeta_SM = 0 would warn of nothing
        raise ConfigError(f"{where}: zeta_sm = {zeta_sm} is out of range: allowed ({zeta.lo:g}, {zeta.hi:g})")
    model = _MODEL_BLOCK.read(doc.get("model"), where)
    truck_over = _TRUCK_BLOCK.read(doc.get("truck"), where)
    if truck is not None:
        truck = _truck_with(truck, truck_over, where)
    common = doc.get("parameters") or {}
    if not isinstance(common, Mapping):
        raise ConfigError(f"{where}: 'parameters:' must be a mapping of parameter: value")
    common = dict(common)
    cap_t = None if truck is None else MAX_PAYLOAD_FRACTION * truck.payload_capacity_kg / 1000.0
    known = tuple(GRADE_AXES) + tuple(SPEED_AXES) + AXES[2:]
    scenarios = {}
    for name, sc in doc["scenarios"].items():
        sc = sc or {}
        if not isinstance(sc, Mapping):
            raise ConfigError(f"{where}: scenario '{name}' must be a mapping (e.g. {{payload_t: 0}})")
        sc = dict(sc)
        if "payload_t" not in sc:
            raise ConfigError(f"{where}: scenario '{name}' needs payload_t")
        payload = _number(sc.pop("payload_t"), f"scenario '{name}' payload_t", where)
        if payload < 0 or (cap_t is not None and payload > cap_t):
            allowed = (f"[0, {cap_t:g}] t ({MAX_PAYLOAD_FRACTION:g} x the capacity of truck {truck.id})"
                       if cap_t is not None else ">= 0 t")
            raise ConfigError(f"{where}: scenario '{name}' payload_t = {payload:g} t is out of range: allowed {allowed}")
        # a scenario's value replaces the common one, also across units (speed_mph replaces speed_kmh)
        merged = {**common, **sc}
        for group in (GRADE_AXES, SPEED_AXES):
            if any(k in sc for k in group):
                merged = {k: v for k, v in merged.items() if k not in group or k in sc}
        bad = set(merged) - set(known)
        if bad:
            raise ConfigError(f"{where}: unknown parameter(s) {', '.join(sorted(map(str, bad)))} "
                              f"(known: {', '.join(known)}, payload_t)")
        for what, group in (("grade", GRADE_AXES), ("speed", SPEED_AXES)):
            given = [k for k in group if k in merged]
            if len(given) > 1:
                raise ConfigError(f"{where}: scenario '{name}' has {' and '.join(given)}: give the {what} axis "
                                  f"exactly once, as one of {', '.join(group)}")
        names = tuple(next((k for k in group if k in merged), next(iter(group))) for group in (GRADE_AXES, SPEED_AXES))
        names += AXES[2:]
        missing = [a for a in names if a not in merged]
        if missing:
            alt = {"grade_percent": "grade_percent or grade_deg", "speed_kmh": "speed_kmh or speed_mph"}
            raise ConfigError(f"{where}: scenario '{name}' has no value for {', '.join(alt.get(a, a) for a in missing)}")
        if scenarios and names != next(iter(scenarios.values())).names:
            first = next(iter(scenarios.values()))
            raise ConfigError(f"{where}: scenario '{name}' has axes {names[0]}, {names[1]} but scenario "
                              f"'{first.name}' has {first.names[0]}, {first.names[1]}: every scenario needs the same units")
        # sizes before any array is made
        counts = [_axis_count(a, merged[a], f"{where} [{name}]") for a in names]
        n_cases, n_chunks, n_chunk = math.prod(counts), counts[0] * counts[1], math.prod(counts[2:])
        dims = " x ".join(f"{c:,}" for c in counts)
        if n_cases > MAX_CASES:
            raise ConfigError(f"{where}: scenario '{name}' has {n_cases:,} cases ({dims}): beyond the limit of "
                              f"{MAX_CASES:,} cases per scenario")
        if n_chunks > MAX_CHUNKS or n_chunk > MAX_CHUNK_CASES:
            raise ConfigError(f"{where}: scenario '{name}' ({n_cases:,} cases, {dims}) has {n_chunks:,} chunks "
                              f"(grade x speed) of {n_chunk:,} cases: beyond the limits of {MAX_CHUNKS:,} chunks "
                              f"and {MAX_CHUNK_CASES:,} cases per chunk")
        axes = {a: _axis(a, merged[a], f"{where} [{name}]") for a in names}
        if truck is not None and not axes["a_m"][-1] < truck.wheelbase_m:
            raise ConfigError(f"{where} [{name}]: a_m up to {axes['a_m'][-1]:g} m is out of range: allowed "
                              f"(0, {truck.wheelbase_m:g}) m (the CG between the axles of truck {truck.id})")
        scenarios[str(name)] = Scenario(str(name), payload, axes)
    return Grid(zeta_sm, scenarios, str(path), model, truck_over)


@dataclass(frozen=True)
class _OverrideBlock:
    """A grid file's block of overrides (``model:``, ``truck:``): a mapping of known keys, each value checked."""

    name: str  # the block's key in the grid file
    shape: str  # what it must be, for "'name:' must be ..."
    unknown: str  # what an unknown key is called, for "unknown ... in 'name:'"
    known_hint: str  # the keys it knows, in words
    keys: tuple[str, ...]
    check: Callable[[str, Any, str], Any]  # (key, value, where) -> the checked value, or ConfigError

    def read(self, block: Any, where: str) -> dict[str, Any]:
        if block is None:
            return {}
        if not isinstance(block, Mapping):
            raise ConfigError(f"{where}: '{self.name}:' must be {self.shape}")
        bad = set(block) - set(self.keys)
        if bad:
            raise ConfigError(f"{where}: unknown {self.unknown} {', '.join(sorted(map(str, bad)))} in '{self.name}:' "
                              f"({self.known_hint})")
        return {key: self.check(key, value, where) for key, value in block.items()}


def _model_value(key: str, value: Any, where: str) -> Any:
    allowed = MODEL_KEYS[key][1]
    if not (value in allowed and isinstance(value, bool) == isinstance(allowed[0], bool)):
        text = "true or false" if isinstance(allowed[0], bool) else "one of " + ", ".join(allowed)
        raise ConfigError(f"{where}: model.{key} = {value!r} is not allowed: expected {text}")
    return value


# {speed_kind: ground|wheel, full_pitch: bool, power_check_includes_slip: bool}, each optional
_MODEL_BLOCK = _OverrideBlock("model", "a mapping (e.g. {speed_kind: wheel, full_pitch: true})", "key(s)",
                              f"known: {', '.join(MODEL_KEYS)}", tuple(MODEL_KEYS), _model_value)
# truck parameters (names as in the params file, without 'truck.') that the study uses instead of the
# params file's, each checked against its range
_TRUCK_BLOCK = _OverrideBlock("truck", "a mapping of truck parameter: value (e.g. {power_max_w: 1864250.0})",
                              "truck parameter(s)", "names as in the truck params file without 'truck.', "
                              "e.g. power_max_w", _TRUCK_FIELDS,
                              lambda key, value, where: validate_value(f"truck.{key}", value, source=where))


# ---------------------------------------------------------------- the compiled loop
_undamped = njit(inline="always")(stability.undamped_entries)


@njit(cache=True)
def _classify_grid(K0, Kf, Kr, C0, Cf, Cr, feasible, op_axes, m, I_axis, kf_axis, kr_axis, cf_axis, cr_axis,
                   cos_k, counts, hist, tally, unstable, n_unstable, classes):
    """Classify every (op, I, k_f, k_r, c_f, c_r) case and tally as it goes.

    counts[class]; hist[axis, value, class] over the 8 in-chunk axes (rho, h, a, I, kf, kr, cf, cr);
    tally[criterion (0 D, 1 H), criterion > 0, unstable]; unstable[:n] = local flat indices;
    classes[local flat index] = class, when ``classes`` is not empty (cross-checks).
    """
    keep = classes.shape[0] > 0
    C = np.empty(9)
    K = np.empty(9)
    nI, nkf, nkr, ncf, ncr = I_axis.shape[0], kf_axis.shape[0], kr_axis.shape[0], cf_axis.shape[0], cr_axis.shape[0]
    n_inner = nI * nkf * nkr * ncf * ncr
    for o in range(K0.shape[0]):
        ir, ih, ia = op_axes[0, o], op_axes[1, o], op_axes[2, o]
        if not feasible[o]:
            if keep:
                classes[o * n_inner:(o + 1) * n_inner] = 3
            counts[3] += n_inner
            hist[0, ir, 3] += n_inner
            hist[1, ih, 3] += n_inner
            hist[2, ia, 3] += n_inner
            for i in range(nI):
                hist[3, i, 3] += n_inner // nI
            for p in range(nkf):
                hist[4, p, 3] += n_inner // nkf
            for q in range(nkr):
                hist[5, q, 3] += n_inner // nkr
            for u in range(ncf):
                hist[6, u, 3] += n_inner // ncf
            for v in range(ncr):
                hist[7, v, 3] += n_inner // ncr
            continue
        for i in range(nI):
            I = I_axis[i]
            for p in range(nkf):
                for q in range(nkr):
                    for e in range(9):
                        K[e] = K0[o, e] + kf_axis[p] * Kf[o, e] + kr_axis[q] * Kr[o, e]
                    D, H_hat = _undamped(K[0], K[1], K[3], K[4], m, I)  # docs/model.md eqs. 4.3-4.4
                    dpos = 1 if D > 0 else 0
                    hpos = 1 if H_hat > 0 else 0
                    for u in range(ncf):
                        for v in range(ncr):
                            for e in range(9):
                                C[e] = C0[o, e] + cf_axis[u] * Cf[o, e] + cr_axis[v] * Cr[o, e]
                            c = classify_one(m, I, C, K, cos_k)
                            counts[c] += 1
                            hist[0, ir, c] += 1
                            hist[1, ih, c] += 1
                            hist[2, ia, c] += 1
                            hist[3, i, c] += 1
                            hist[4, p, c] += 1
                            hist[5, q, c] += 1
                            hist[6, u, c] += 1
                            hist[7, v, c] += 1
                            un = 1 if c == 2 else 0
                            tally[0, dpos, un] += 1
                            tally[1, hpos, un] += 1
                            if un or keep:
                                local = ((((o * nI + i) * nkf + p) * nkr + q) * ncf + u) * ncr + v
                                if keep:
                                    classes[local] = c
                                if un:
                                    unstable[n_unstable[0]] = local
                                    n_unstable[0] += 1


def scenario_params(truck: TruckDescription, sc: Scenario, index: tuple[np.ndarray, ...] | None = None) -> tuple[
        VehicleParams, np.ndarray, np.ndarray]:
    """VehicleParams, speed (m/s: the table speed, ground or wheel-based as the model's speed_kind), grade
    (rad) for cases of a scenario (``index``: arrays per axis, or the full broadcast grid when None)."""
    ax = sc.axes
    names = sc.names
    if index is None:
        n = len(names)
        vals = {a: ax[a].reshape([-1 if k == j else 1 for k in range(n)]) for j, a in enumerate(names)}
    else:
        vals = {a: ax[a][index[j]] for j, a in enumerate(names)}
    base = truck.at_payload(sc.payload_t * 1000.0)
    a = vals["a_m"]
    vp = base.replace(
        rho=vals["rolling_resistance"], h_m=vals["h_m"], a_m=a, b_m=truck.wheelbase_m - a,
        iyy_kg_m2=vals["iyy_kg_m2"],
        c_front_n_s_per_m=truck.tyres_front * vals["tyre_damping_front_n_s_per_m"],
        c_rear_n_s_per_m=truck.tyres_rear * vals["tyre_damping_rear_n_s_per_m"])
    grade = sc.grade_rad(vals[names[0]])
    factor_f, factor_r = tyre_load_factors(truck, sc, vp, grade)
    vp = vp.replace(k_front_n_per_m=truck.tyres_front * vals["tyre_stiffness_front_n_per_m"] * factor_f,
                    k_rear_n_per_m=truck.tyres_rear * vals["tyre_stiffness_rear_n_per_m"] * factor_r)
    return vp, sc.speed_mps(vals[names[1]]), grade


def tyre_load_factors(truck: TruckDescription, sc: Scenario, vp: VehicleParams, grade_rad: Any,
                      loads: tuple[Any, Any] | None = None) -> tuple[Any, Any]:
    """(front, rear) multipliers of a stiffness axis value at each case (docs/model.md §11, eq. 11.6): 1.0 for a
    constant-stiffness truck; for a load-table truck an axis value k_grid (N/m per tyre) is the table scaled so
    that its slope at the truck's level-road static load (grade 0, a_x 0, the scenario's payload) is k_grid, so
    k(case) = k_grid x slope(N(case)) / slope(N_level). ``loads``: the cases' (N_f0, N_r0) when known, else
    computed from ``vp`` on ``grade_rad`` (the sweep's steady state, a_x 0)."""
    rules = truck.tyre_stiffness_rules
    if rules is None:
        return 1.0, 1.0
    front, rear = rules
    level = truck.static_axle_loads(truck.at_payload(sc.payload_t * 1000.0), 0.0, 0.0)
    if loads is None:
        here = truck.static_axle_loads(vp, grade_rad, 0.0)
        loads = (here.front_n, here.rear_n)
    with np.errstate(all="ignore"):  # infeasible cases (no load) are never classified by their k
        return (front.stiffness_n_per_m(loads[0] / truck.tyres_front) / front.stiffness_n_per_m(level.per_tyre_front_n),
                rear.stiffness_n_per_m(loads[1] / truck.tyres_rear) / rear.stiffness_n_per_m(level.per_tyre_rear_n))


# the tyre springs and dampers zeroed: M, C, K are affine in them (chunk_result's bases)
_NO_TYRES = dict(k_front_n_per_m=0.0, k_rear_n_per_m=0.0, c_front_n_s_per_m=0.0, c_rear_n_s_per_m=0.0)


def _flat9(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x.reshape(-1, 9))


def beta_of_chunk(sc: Scenario, chunk: tuple[int, int]) -> float:
    """The grade (rad) of the chunk's grade index chunk[0]."""
    return float(sc.grade_rad(sc.axes[sc.names[0]][chunk[0]]))


def chunk_operating_points(truck: TruckDescription, sc: Scenario, chunk: tuple[int, int],
                           options: ModelOptions) -> tuple[VehicleParams, Any]:
    """The chunk's vehicles (tyre springs and dampers zeroed) and operating points over (rho, h, a), flattened
    in that order: the core's ``operating_point``, vectorised, with the model's speed kind and power check."""
    ax = sc.axes
    base = truck.at_payload(sc.payload_t * 1000.0)
    R, H, A = np.meshgrid(ax["rolling_resistance"], ax["h_m"], ax["a_m"], indexing="ij")
    R, H, A = R.ravel(), H.ravel(), A.ravel()
    vp = base.replace(rho=R, h_m=H, a_m=A, b_m=truck.wheelbase_m - A, **_NO_TYRES)
    V = float(sc.speed_mps(ax[sc.names[1]][chunk[1]]))
    beta = beta_of_chunk(sc, chunk)
    with np.errstate(all="ignore"):
        op = operating_point(vp, V, beta, 0.0, power_includes_slip=options.power_includes_slip,
                             speed_kind=options.speed_kind)
    return vp, op


@dataclass(frozen=True, eq=False)
class ChunkResult:
    """One chunk's tallies (grade index chunk[0], speed index chunk[1]), as saved and reused by --resume."""

    chunk: tuple[int, int]
    counts: np.ndarray  # (4,) int64: cases per StabilityClass (stable, potentially unstable, unstable, infeasible)
    flag_counts: np.ndarray  # (len(FLAGS),) int64: cases failing each check of FLAGS
    hist: dict[str, np.ndarray]  # in-chunk axis (AXES[2:]) -> (4, axis length) int64: cases per class and value
    tally: np.ndarray  # (2, 2, 2) int64: [criterion (0 D, 1 H_hat), criterion > 0, unstable]
    unstable_index: np.ndarray  # (n,) int64: scenario flat indices of the unstable cases, sorted
    n_cases: int
    classes: np.ndarray | None = None  # (n_cases,) int8: every case's class in chunk order (cross-checks only)


def chunk_result(truck: TruckDescription, sc: Scenario, chunk: tuple[int, int], options: ModelOptions,
                 keep_classes: bool = False) -> ChunkResult:
    """Classify every case with grade index chunk[0] and speed index chunk[1]; small summary arrays
    (plus every case's class in chunk order when ``keep_classes``)."""
    gi, vi = chunk
    ax = sc.axes
    shape = sc.shape
    base = truck.at_payload(sc.payload_t * 1000.0)
    vp, op = chunk_operating_points(truck, sc, chunk, options)
    R = vp.rho
    flags = op.flags
    feasible = (flags & options.blocking_flags) == 0
    # bases: M, C, K are affine in (k_f, k_r, c_f, c_r); the unit parts have loads (and so G) zeroed
    no_load = replace(op, load_front_n=np.zeros_like(op.load_front_n), load_rear_n=np.zeros_like(op.load_rear_n))
    fp = options.full_pitch
    with np.errstate(all="ignore"):
        m0 = matrices(vp, op, full_pitch=fp)
        unit = lambda **kw: matrices(vp.replace(**{**_NO_TYRES, **kw}), no_load, full_pitch=fp)  # noqa: E731
        mkf, mkr = unit(k_front_n_per_m=1.0), unit(k_rear_n_per_m=1.0)
        mcf, mcr = unit(c_front_n_s_per_m=1.0), unit(c_rear_n_s_per_m=1.0)
    clean = lambda x: np.where(feasible[:, None], _flat9(x), 0.0)  # noqa: E731
    # a load-table truck: each op row's stiffness axis values scaled to its loads (tyre_load_factors); K is affine
    # in k, so the row's unit stiffness bases take the factor and _classify_grid is unchanged
    kf_basis, kr_basis = mkf.stiffness, mkr.stiffness
    if truck.tyre_stiffness_rules is not None:
        factor_f, factor_r = tyre_load_factors(truck, sc, vp, beta_of_chunk(sc, chunk),
                                               (op.load_front_n, op.load_rear_n))
        kf_basis, kr_basis = kf_basis * factor_f[:, None, None], kr_basis * factor_r[:, None, None]
    n_chunk = int(np.prod(shape[2:]))
    counts = np.zeros(4, dtype=np.int64)
    width = max(shape[2:])
    hist = np.zeros((8, width, 4), dtype=np.int64)
    tally = np.zeros((2, 2, 2), dtype=np.int64)
    unstable = np.empty(n_chunk, dtype=np.int64)
    n_unstable = np.zeros(1, dtype=np.int64)
    op_axes = np.stack(np.unravel_index(np.arange(len(R)), shape[2:5])).astype(np.int64)
    classes = np.empty(n_chunk if keep_classes else 0, dtype=np.int8)
    _classify_grid(clean(m0.stiffness), clean(kf_basis), clean(kr_basis), clean(m0.damping),
                   clean(mcf.damping), clean(mcr.damping), feasible, op_axes, float(base.mass_kg),
                   ax["iyy_kg_m2"], truck.tyres_front * ax["tyre_stiffness_front_n_per_m"],
                   truck.tyres_rear * ax["tyre_stiffness_rear_n_per_m"],
                   truck.tyres_front * ax["tyre_damping_front_n_s_per_m"],
                   truck.tyres_rear * ax["tyre_damping_rear_n_s_per_m"], cos_table(options.zeta_sm),
                   counts, hist, tally, unstable, n_unstable, classes)
    n_inner = int(np.prod(shape[5:]))
    fl = flags.reshape(shape[2:5])
    flag_counts = np.array([np.count_nonzero(fl & f) * n_inner for f in FLAGS], dtype=np.int64)
    hist_out = {name: hist[k, :shape[2 + k], :].T.copy() for k, name in enumerate(AXES[2:])}
    base_index = np.ravel_multi_index((gi, vi) + (0,) * (len(AXES) - 2), shape)
    return ChunkResult(chunk=(int(gi), int(vi)), counts=counts, flag_counts=flag_counts, hist=hist_out, tally=tally,
                       unstable_index=base_index + np.sort(unstable[:n_unstable[0]]), n_cases=n_chunk,
                       classes=classes if keep_classes else None)


# ---------------------------------------------------------------- running and saving
def _chunk_path(root: Path, scenario: str, chunk: tuple[int, int]) -> Path:
    return root / "chunks" / f"{scenario}_g{chunk[0]:03d}_v{chunk[1]:03d}.json"


def write_chunk(path: Path, res: ChunkResult) -> None:
    """Save a chunk's tallies (JSON, CHUNK_SCHEMA), atomically: an interrupted write never leaves a half chunk."""
    tmp = path.with_suffix(".tmp")
    doc = {"schema": CHUNK_SCHEMA, "chunk": list(res.chunk), "counts": res.counts.tolist(),
           "flag_counts": res.flag_counts.tolist(), "hist": {k: v.tolist() for k, v in res.hist.items()},
           "tally": res.tally.tolist(), "unstable_index": res.unstable_index.tolist(), "n_cases": res.n_cases}
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, path)


def read_chunk(path: Path, sc: Scenario, chunk: tuple[int, int]) -> ChunkResult | None:
    """The saved tallies of ``chunk`` of ``sc``; None when the file is unreadable, of another CHUNK_SCHEMA,
    not that chunk or not shaped as that scenario's chunk (a damaged or foreign file: --resume computes the
    chunk again instead of failing or counting wrong data)."""
    n_cases = math.prod(sc.shape[2:])
    try:
        doc = json.loads(path.read_text())
        if doc["schema"] != CHUNK_SCHEMA or tuple(doc["chunk"]) != tuple(chunk) or doc["n_cases"] != n_cases:
            return None
        r = ChunkResult(chunk=tuple(chunk), counts=np.array(doc["counts"], dtype=np.int64),
                        flag_counts=np.array(doc["flag_counts"], dtype=np.int64),
                        hist={k: np.array(v, dtype=np.int64) for k, v in doc["hist"].items()},
                        tally=np.array(doc["tally"], dtype=np.int64),
                        unstable_index=np.array(doc["unstable_index"], dtype=np.int64), n_cases=n_cases)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, IndexError):
        return None
    lo = np.ravel_multi_index(tuple(chunk) + (0,) * (len(AXES) - 2), sc.shape)
    shaped = (r.counts.shape == (4,) and r.flag_counts.shape == (len(FLAGS),) and r.tally.shape == (2, 2, 2)
              and set(r.hist) == set(sc.names[2:])
              and all(r.hist[a].shape == (4, len(sc.axes[a])) for a in sc.names[2:])
              and r.unstable_index.ndim == 1
              and bool(np.all((r.unstable_index >= lo) & (r.unstable_index < lo + n_cases))))
    return r if shaped else None


_WORKER_STATE: dict[str, Any] = {}


def _worker_signals() -> None:
    """A pool worker leaves Ctrl-C to the parent (which cleans up and says what is kept) and dies
    quietly on the SIGTERM the pool sends when it is terminated (not the parent's own handler)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _worker_run(task: tuple[str, tuple[int, int]]) -> ChunkResult:
    st = _WORKER_STATE
    return chunk_result(st["truck"], st["grid"].scenarios[task[0]], task[1], st["options"])


def _dask_run(truck, grid, options, task):
    return chunk_result(truck, grid.scenarios[task[0]], task[1], options)


@dataclass
class SweepResult:
    grid: Grid
    options: ModelOptions
    scenarios: dict[str, dict[str, Any]] = field(default_factory=dict)
    wall_s: float = 0.0
    workers: int = 1
    recomputed_chunks: int = 0
    reused_chunks: int = 0
    truck: TruckDescription | None = None  # the truck the study used (the grid's truck block applied)


def _warm_kernel() -> None:
    """Compile (or load from cache) the kernel once, before any worker forks."""
    t = load_truck()[0]
    tiny = Scenario("warm", 0.0, {a: np.array([v]) for a, v in zip(AXES, (0.0, 30.0, 0.03, 3.0, 3.0, 2e6, 3e6, 3e6, 3e4, 3e4))})
    chunk_result(t, tiny, (0, 0), ModelOptions())


def run_sweep(grid: Grid, out_dir: str | Path, *, truck: TruckDescription | None = None,
              options: ModelOptions | None = None, scenarios: Iterable[str] | None = None, workers: int | None = None,
              resume: bool = False, scheduler: str | None = None, progress: bool = True,
              eigen_sample: int = 20000, scheduler_timeout_s: float = 5.0) -> SweepResult:
    """Classify every chunk of the study into ``out_dir/chunks/`` (one file per chunk and a manifest;
    ``resume`` reuses the chunks already there) and aggregate them; ``write_report`` writes the report files.

    The grid file defines the study: its ``truck:`` block is applied over ``truck`` (default: the reference
    truck) and its ``model:`` block over ``options`` (default: ModelOptions at the grid's zeta_SM); what the
    grid leaves out comes from those."""
    truck = grid.truck_for(truck or load_truck()[0])
    options = grid.model_options(options)
    names = list(scenarios) if scenarios else list(grid.scenarios)
    for n in names:
        if n not in grid.scenarios:
            raise ConfigError(f"unknown scenario '{n}' (grid has: {', '.join(grid.scenarios)})")
    out = Path(out_dir)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    _remove_report(out)  # an earlier report describes other chunks: write_report writes this run's
    manifest = out / "chunks" / "manifest.json"
    fp = grid.fingerprint(truck, options)
    if resume:
        try:
            doc = json.loads(manifest.read_text()) if manifest.exists() else None
            old, schema = (None, None) if doc is None else (doc.get("fingerprint"), doc.get("schema", 1))
        except (OSError, ValueError, AttributeError):
            doc, old, schema = None, "unreadable", None
        if old is None and any(p.name != "manifest.json" for p in (out / "chunks").glob("*.json")):
            old = "missing"
        if old is not None and schema is not None and schema != GRID_SCHEMA:
            raise ConfigError(f"{out}: --resume over chunks written by another hop-monitor version (grid schema "
                              f"{schema}, this one writes {GRID_SCHEMA}: axes, units and model conventions may "
                              f"differ); use a new --out or drop --resume")
        chunk_schema = None if doc is None or old in (None, "unreadable") else doc.get("chunk_schema", 1)
        if chunk_schema is not None and chunk_schema != CHUNK_SCHEMA:
            raise ConfigError(f"{out}: --resume over chunk files of another layout (chunk schema {chunk_schema}, "
                              f"this one writes {CHUNK_SCHEMA}); use a new --out or drop --resume")
        if old is not None and old != fp:
            raise ConfigError(f"{out}: --resume with a different grid, truck or options than the chunks on disk "
                              f"(fingerprint {old} != {fp}); use a new --out or drop --resume")
    else:  # chunks on disk, whatever made them, are not this run's
        for p in (out / "chunks").glob("*.json"):
            p.unlink()
    tmp = manifest.with_suffix(".tmp")
    tmp.write_text(json.dumps({"schema": GRID_SCHEMA, "chunk_schema": CHUNK_SCHEMA, "fingerprint": fp,
                               "grid": grid.source}))
    os.replace(tmp, manifest)  # atomic, as the chunks
    tasks = [(n, c) for n in names for c in grid.scenarios[n].chunks()]
    done: dict[tuple[str, tuple[int, int]], ChunkResult] = {}
    todo = []
    for t in tasks:
        p = _chunk_path(out, *t)
        r = read_chunk(p, grid.scenarios[t[0]], t[1]) if resume and p.exists() else None
        if r is not None:
            done[t] = r
        else:
            todo.append(t)
    n_workers = usable_workers(workers, len(todo))
    total_cases = sum(grid.scenarios[n].n_cases for n in names)
    res = SweepResult(grid, options, workers=n_workers, reused_chunks=len(done), recomputed_chunks=len(todo),
                      truck=truck)
    t0 = time.perf_counter()
    bar = _progress(total_cases, progress, initial=sum(d.n_cases for d in done.values()))

    def finish(task, r: ChunkResult) -> None:
        write_chunk(_chunk_path(out, *task), r)
        done[task] = r
        bar(r.n_cases)

    try:
        if todo and scheduler:
            _run_dask(scheduler, truck, grid, options, todo, finish, timeout_s=scheduler_timeout_s)
        elif todo and n_workers == 1:
            for t in todo:
                finish(t, chunk_result(truck, grid.scenarios[t[0]], t[1], options))
        elif todo:
            _warm_kernel()
            import multiprocessing as mp
            _WORKER_STATE.update(truck=truck, grid=grid, options=options)
            ctx = mp.get_context("fork")
            # Ctrl-C reaches the whole process group: workers ignore it, this process stops them (no tracebacks)
            with ctx.Pool(n_workers, initializer=_worker_signals) as pool:
                for t, r in zip(todo, pool.imap(_worker_run, todo, chunksize=1)):
                    finish(t, r)
    except KeyboardInterrupt as exc:  # Ctrl-C or (from the CLI) SIGTERM: keep its type
        bar(None)
        raise type(exc)(f"{len(done)} of {len(tasks)} chunks done, kept in {out / 'chunks'}; "
                        "rerun with --resume to finish (no report written)") from None
    bar(None)
    res.wall_s = time.perf_counter() - t0
    for n in names:
        res.scenarios[n] = _aggregate(truck, grid.scenarios[n], [done[t] for t in tasks if t[0] == n], options,
                                      eigen_sample)
    return res


def usable_cores() -> int:
    """CPUs this process may run on (the affinity mask, as in a container), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def usable_workers(requested: int | None, n_chunks: int) -> int:
    """Processes to start: ``requested`` (default: all cores), never more than the cores or the chunks
    to compute (more only fight over the cores and multiply the memory); beyond MAX_WORKERS is refused."""
    if requested is not None and not 1 <= requested <= MAX_WORKERS:
        raise ConfigError(f"workers = {requested} is out of range: allowed [1, {MAX_WORKERS}]")
    return max(1, min(requested or usable_cores(), usable_cores(), n_chunks))


def _run_dask(address: str, truck, grid, options, todo, finish: Callable, timeout_s: float = 5.0) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--scheduler needs the optional dependency 'distributed' (pip install dask[distributed])") from None
    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, ValueError, TypeError) as exc:  # unreachable (OSError: timed out), malformed address
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"cannot connect to the Dask scheduler at {address!r} within {timeout_s:g} s "
                          f"({detail})") from None
    with client:
        futs = {client.submit(_dask_run, truck, grid, options, t, pure=False): t for t in todo}
        for fut in as_completed(futs):
            finish(futs[fut], fut.result())


def _progress(total: int, enabled: bool, initial: int = 0) -> Callable[[int | None], None]:
    if not enabled:
        return lambda n: None
    from tqdm import tqdm
    bar = tqdm(total=total, initial=initial, unit="case", unit_scale=True, desc="sweep", smoothing=0.1)

    def step(n: int | None) -> None:
        if n is None:
            bar.close()
        else:
            bar.update(n)
    return step


def _aggregate(truck, sc: Scenario, chunks: list[ChunkResult], options: ModelOptions, eigen_sample: int) -> dict[str, Any]:
    counts = sum((c.counts for c in chunks), np.zeros(4, np.int64))
    flag_counts = sum((c.flag_counts for c in chunks), np.zeros(len(FLAGS), np.int64))
    flags = {f.name: int(n) for f, n in zip(FLAGS, flag_counts)}
    tally_total = sum((c.tally for c in chunks), np.zeros((2, 2, 2), np.int64))
    # ``D_pos_unstable`` etc.: the criterion (D, H_hat), its sign, whether unstable
    tally = {f"{crit}_{'pos' if sgn else 'neg'}_{'unstable' if un else 'not_unstable'}": int(tally_total[ci, sgn, un])
             for ci, crit in enumerate(("D", "H")) for sgn in (0, 1) for un in (0, 1)}
    # histograms: chunk axes from the chunk index, the rest summed over chunks
    hist = {a: np.zeros((4, len(sc.axes[a])), dtype=np.int64) for a in sc.names}
    for c in chunks:
        gi, vi = c.chunk
        hist[sc.names[0]][:, gi] += c.counts
        hist[sc.names[1]][:, vi] += c.counts
        for k, v in c.hist.items():
            hist[k] += v
    unstable = np.sort(np.concatenate([c.unstable_index for c in chunks])) if chunks else np.zeros(0, np.int64)
    eig = _eigen_details(truck, sc, unstable, options)
    sample = _root_locus_sample(truck, sc, options, eigen_sample)
    return {"counts": counts, "flags": flags, "tally": tally, "hist": hist, "unstable_index": unstable,
            "unstable": eig, "sample": sample, "n_cases": sc.n_cases}


def _eigen_details(truck, sc: Scenario, flat: np.ndarray, options: ModelOptions, batch: int = 200_000) -> dict[str, Any]:
    """Eigenvalues (the core's ``evaluate``) for the given cases."""
    parts = []
    for s in range(0, len(flat), batch):
        idx = np.unravel_index(flat[s:s + batch], sc.shape)
        vp, V, beta = scenario_params(truck, sc, idx)
        v = evaluate(vp, V, beta, 0.0, options)
        parts.append({"class": v.stability_class, "eig": v.eigenvalues, "zeta_min": v.zeta_min,
                      "freq": v.frequency_hz, "growth": v.growth_rate_per_s, "D": v.D, "H": v.H_hat,
                      "index": np.stack(idx, axis=-1)})
    if not parts:
        return {"class": np.zeros(0, np.int8), "eig": np.zeros((0, 5), complex), "zeta_min": np.zeros(0),
                "freq": np.zeros(0), "growth": np.zeros(0), "D": np.zeros(0), "H": np.zeros(0),
                "index": np.zeros((0, len(AXES)), np.int64)}
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _root_locus_sample(truck, sc: Scenario, options: ModelOptions, n: int) -> dict[str, Any]:
    rng = np.random.default_rng(12345)  # deterministic sample
    flat = np.unique(rng.integers(0, sc.n_cases, size=min(n, sc.n_cases)))
    return _eigen_details(truck, sc, flat, options)


# ---------------------------------------------------------------- report
def choices(grid: Grid, options: ModelOptions, truck: TruckDescription | None = None) -> dict[str, str]:
    """The conventions a study used, in words (table.txt's "Choices" line, counts.json's ``choices``;
    docs/model.md §7)."""
    sc = next(iter(grid.scenarios.values()))
    grade, speed = sc.names[0], sc.names[1]
    wheel = options.speed_kind == "wheel"
    out = {"grade_to_angle": "beta = atan(grade_percent / 100), grid evenly spaced in percent"
           if grade == "grade_percent" else "beta = grade_deg pi / 180, grid evenly spaced in angle",
           "speed_grid": "speed_kmh / 3.6" if speed == "speed_kmh" else f"speed_mph x {MPS_PER_MPH} m/s",
           "speed_kind": "wheel: the table speed is V0 = omega_r0 r_r, ground speed V = V0 (1 - s_r0)" if wheel
           else "ground: the table speed is V, omega_r0 = V / (r_r (1 - s_r0))"}
    if options.power_includes_slip:
        out["power_check"] = ("P_r0 = F_r0 r_r omega_r0 / eta = F_r0 V0 / eta (wheel speed: no slip term)" if wheel
                              else "P_r0 = F_r0 r_r omega_r0 / eta, slip included (omega_r0 = V / (r_r (1 - s_r0)))")
    else:
        out["power_check"] = ("P_r0 = F_r0 V / eta = F_r0 V0 (1 - s_r0) / eta, slip excluded" if wheel
                              else "P_r0 = F_r0 V / eta, slip excluded")
    if truck is not None:
        out["power_max"] = f"P_max = {truck.power_max_w:,.0f} W" + (" (grid truck: block)" if "power_max_w" in grid.truck
                                                                     else "")
    out["full_pitch"] = ("on: eq. 3.8, K21 += mu_r0 N_r0, K22 += -rho a N_f0 + rho b N_r0" if options.full_pitch
                         else "off: eqs. 3.4-3.5 only")
    return out


def summary(res: SweepResult) -> dict[str, Any]:
    """The publication's tables for every scenario, JSON-ready."""
    out: dict[str, Any] = {"zeta_sm": res.options.zeta_sm, "choices": choices(res.grid, res.options, res.truck),
                           "grid": res.grid.source,
                           "wall_s": round(res.wall_s, 3), "workers": res.workers,
                           "chunks_recomputed": res.recomputed_chunks, "chunks_reused": res.reused_chunks,
                           "scenarios": {}}
    for name, sc in res.scenarios.items():
        c, f, t = sc["counts"], sc["flags"], sc["tally"]
        n_unst = int(c[2])
        u = sc["unstable"]
        grow = u["eig"].real > 0
        osc = grow & (np.abs(u["eig"].imag) > 0)
        freqs = np.abs(u["eig"].imag[osc]) / (2 * np.pi)
        rates = u["eig"].real[grow]
        eig_cls = np.bincount(u["class"], minlength=4)
        out["scenarios"][name] = {
            "table": {"possible cases": sc["n_cases"], "margin used": res.options.zeta_sm, "stable": int(c[0]),
                      "power limit": f["POWER_LIMIT"], "traction limit": f["TRACTION_LIMIT"],
                      "front wheel lift": f["FRONT_WHEEL_LIFT"], "rear wheel lift": f["REAR_WHEEL_LIFT"],
                      "potentially unstable": int(c[1]), "unstable": n_unst, "infeasible (any)": int(c[3])},
            "criteria_over_unstable": {
                "unstable cases": n_unst,
                "D <= 0 (undamped flutter predicted)": t["D_neg_unstable"],
                "D > 0 (criterion misses it)": t["D_pos_unstable"],
                "H_hat <= 0 (not proven stable)": t["H_neg_unstable"],
                "H_hat > 0 (criterion wrongly says stable)": t["H_pos_unstable"],
                "D agreement %": round(100 * t["D_neg_unstable"] / n_unst, 2) if n_unst else None,
                "H_hat agreement %": round(100 * t["H_neg_unstable"] / n_unst, 2) if n_unst else None},
            "criteria_over_feasible": {k: v for k, v in t.items()},
            "unstable_modes": {
                "frequency_hz": [float(freqs.min()), float(freqs.max())] if freqs.size else None,
                "frequency_hz_median": float(np.median(freqs)) if freqs.size else None,
                "growth_rate_per_s": [float(rates.min()), float(rates.max())] if rates.size else None,
                "eigen_route_agrees_on_unstable": int(eig_cls[2]), "eigen_route_differs": int(n_unst - eig_cls[2])},
        }
    return out


def format_table(summ: dict[str, Any]) -> str:
    names = list(summ["scenarios"])
    rows = list(next(iter(summ["scenarios"].values()))["table"])
    w = max(len(r) for r in rows) + 2
    lines = [f"{'':{w}}" + "".join(f"{n:>16}" for n in names)]
    for r in rows:
        cells = []
        for n in names:
            v = summ["scenarios"][n]["table"][r]
            cells.append(f"{v:>16g}" if isinstance(v, float) else f"{v:>16,}")
        lines.append(f"{r:{w}}" + "".join(cells))
    lines.append("")
    lines.append("Criteria over the unstable cases (agreement with the eigenvalue verdict)")
    crit = ("D <= 0 (undamped flutter predicted)", "H_hat <= 0 (not proven stable)", "D agreement %",
            "H_hat agreement %")
    wc = max(len(k) for k in crit) + 2
    lines.append(f"{'':{wc}}" + "".join(f"{n:>16}" for n in names))
    for key in crit:
        cells = [f"{v:,}" if isinstance(v, int) else "n/a" if v is None else f"{v:.2f}"  # n/a: no unstable case
                 for v in (summ["scenarios"][n]["criteria_over_unstable"][key] for n in names)]
        lines.append(f"{key:{wc}}" + "".join(f"{c:>16}" for c in cells))
    lines.append("")
    lines.append("Unstable modes")
    for n in names:
        um = summ["scenarios"][n]["unstable_modes"]
        if um["frequency_hz"]:
            lines.append(f"  {n}: {um['frequency_hz'][0]:.2f}-{um['frequency_hz'][1]:.2f} Hz (median "
                         f"{um['frequency_hz_median']:.2f}), growth {um['growth_rate_per_s'][0]:.4f}-"
                         f"{um['growth_rate_per_s'][1]:.4f} 1/s")
        else:
            lines.append(f"  {n}: none")
    lines.append("")
    lines.append("Choices: " + "; ".join(f"{k}: {v}" for k, v in summ["choices"].items()))
    reused = summ.get("chunks_reused", 0)
    if reused and not summ.get("chunks_recomputed", 0):
        lines.append(f"Classification: all {reused:,} chunks reused from the earlier run (--resume); none classified now")
    else:
        lines.append(f"Classification wall time {summ['wall_s']:.2f} s on {summ['workers']} worker(s) "
                     "(the chunks; eigenvalue details, outputs and start-up come on top)"
                     + (f"; {reused:,} chunks reused" if reused else ""))
    return "\n".join(lines)


def write_report(res: SweepResult, out_dir: str | Path) -> dict[str, Any]:
    """counts.json, table.txt, unstable_cases.csv, histogram and root-locus PNGs in ``out_dir``.

    They are written in ``out_dir/.sweep-partial/`` and renamed into ``out_dir`` once all are complete,
    counts.json last (the "complete" marker); an earlier report there is removed first (by name, counts.json
    first). An interrupted or failed call leaves no report files at all; the chunks are not touched."""
    from . import plots

    out = Path(out_dir)
    _remove_report(out)
    stage = out / ".sweep-partial"
    stage.mkdir()
    try:
        summ = summary(res)
        (stage / "counts.json").write_text(json.dumps(summ, indent=2))
        (stage / "table.txt").write_text(format_table(summ) + "\n")
        _write_unstable_csv(res, stage / "unstable_cases.csv")
        axes_values = {n: res.grid.scenarios[n].axes for n in res.scenarios}
        plots.sweep_histograms(res.scenarios, axes_values, 2, "Unstable cases per parameter value",
                               stage / "histograms_unstable.png")
        plots.sweep_histograms(res.scenarios, axes_values, 1, "Potentially unstable cases per parameter value",
                               stage / "histograms_potentially_unstable.png")
        plots.root_locus(res.scenarios, res.options.zeta_sm, stage / "root_locus.png")
        for name in reversed(REPORT_FILES):  # counts.json last
            (stage / name).replace(out / name)
    except KeyboardInterrupt as exc:
        raise type(exc)(f"no report written to {out}; the chunks are kept (rerun with --resume)") from None
    finally:
        _clear_stage(stage, strict=False)
    return summ


# what write_report writes, the "complete" marker first
REPORT_FILES = ("counts.json", "table.txt", "unstable_cases.csv", "histograms_unstable.png",
                "histograms_potentially_unstable.png", "root_locus.png")


def _remove_report(out: Path) -> None:
    """Remove the report files of an earlier run in ``out`` (by name, counts.json first) and write_report's
    staging directory left by a killed run; a directory where a report file belongs is refused."""
    for name in REPORT_FILES:
        if (out / name).is_dir() and not (out / name).is_symlink():
            raise ConfigError(f"{out / name}: is a directory, not a sweep output (use another --out)")
    _clear_stage(out / ".sweep-partial", strict=True)
    for name in REPORT_FILES:
        (out / name).unlink(missing_ok=True)


def _clear_stage(stage: Path, strict: bool) -> None:
    """Remove write_report's staging directory (only report files and their ``.partial`` temporaries in it);
    with ``strict``, anything else in it is refused (ConfigError)."""
    clear_stage(stage, REPORT_FILES, strict=strict, error=ConfigError)


def _write_unstable_csv(res: SweepResult, path: Path) -> None:
    names = next(iter(res.grid.scenarios.values())).names  # every scenario has the same axes (load_grid)
    cols = ["scenario", "case_index"] + [f"{a}" for a in names] + [
        "class_eigen", "zeta_min", "frequency_hz", "growth_rate_per_s", "D", "H_hat"] + [
        f"eig{k}_{p}" for k in range(1, 6) for p in ("re", "im")]
    tmp = path.with_name(f".{path.name}.partial")  # ``path`` appears only complete
    try:
        with tmp.open("w") as fh:
            fh.write(",".join(cols) + "\n")
            for name, sc in res.scenarios.items():
                u = sc["unstable"]
                axes = res.grid.scenarios[name].axes
                for k in range(len(u["class"])):
                    idx = u["index"][k]
                    vals = [name, str(int(sc["unstable_index"][k]))]
                    vals += [repr(float(axes[a][idx[j]])) for j, a in enumerate(names)]
                    vals += [StabilityClass(int(u["class"][k])).name] + [repr(float(u[x][k])) for x in
                                                                         ("zeta_min", "freq", "growth", "D", "H")]
                    vals += [repr(float(getattr(e, p))) for e in u["eig"][k] for p in ("real", "imag")]
                    fh.write(",".join(vals) + "\n")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


# ---------------------------------------------------------------- fast path vs eigenvalues
def cross_check(grid: Grid, n_cases: int, *, truck: TruckDescription | None = None,
                options: ModelOptions | None = None, tol: float = 1e-6, seed: int = 0,
                progress: bool = False) -> dict[str, Any]:
    """Classify whole chunks both ways (grid kernel vs the core's eigenvalues) until ``n_cases``.

    A disagreement is "near a boundary" when the eigen route's largest growth rate
    is within ``tol`` |s| of 0 (unstable vs not) or its zeta_min within ``tol`` of
    zeta_SM (potentially unstable vs stable).
    """
    truck = grid.truck_for(truck or load_truck()[0])
    options = grid.model_options(options)
    rng = np.random.default_rng(seed)
    tasks = [(n, c) for n, sc in grid.scenarios.items() for c in sc.chunks()]
    order = rng.permutation(len(tasks))
    checked = agree = near = far = 0
    far_examples = []
    for k in order:
        if checked >= n_cases:
            break
        name, chunk = tasks[k]
        sc = grid.scenarios[name]
        fast = chunk_result(truck, sc, chunk, options, keep_classes=True).classes
        flat = np.ravel_multi_index((chunk[0], chunk[1]) + (0,) * (len(AXES) - 2), sc.shape) + np.arange(fast.size)
        idx = np.unravel_index(flat, sc.shape)
        vp, V, beta = scenario_params(truck, sc, idx)
        v = evaluate(vp, V, beta, 0.0, options)
        slow = v.stability_class
        diff = np.flatnonzero(fast != slow)
        checked += fast.size
        agree += fast.size - diff.size
        if diff.size:
            e = v.eigenvalues[diff]
            mag = np.abs(e)
            grow = np.nanmax(np.where(mag > 0, e.real / np.where(mag > 0, mag, 1), -np.inf), axis=-1)
            zmin = v.zeta_min[diff]
            is_near = (np.abs(grow) < tol) | (np.abs(zmin - options.zeta_sm) < tol)
            near += int(is_near.sum())
            far += int((~is_near).sum())
            far_examples += [(name, int(flat[i]), int(fast[i]), int(slow[i])) for i in diff[~is_near][:5]]
        if progress:
            print(f"cross-check: {checked:,} cases, {checked - agree} differ", flush=True)
    return {"cases": checked, "agree": agree, "differ_near_boundary": near, "differ_far": far,
            "tolerance": tol, "far_examples": far_examples[:20]}
