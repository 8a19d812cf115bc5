"""Parameter schema and ROS 2 params-file loading (no ROS imports).

One schema serves the node (it becomes ParameterDescriptors), the offline
tools and validation, so a value the node would refuse is refused offline too.
A params file is the ROS 2 form::

    hop_monitor:
      ros__parameters:
        truck:
          mass_empty_kg: 153000.0
          ...
        monitor:
          rate_hz: 20.0

Nested keys become dotted names (``truck.mass_empty_kg``).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import ConfigError

__all__ = [
    "ParamSpec",
    "TRUCK_PARAMS",
    "MONITOR_PARAMS",
    "INPUT_PARAMS",
    "ESTIMATOR_PARAMS",
    "ALL_PARAMS",
    "NODE_NAME",
    "default_config_path",
    "load_params_file",
    "validate_value",
    "validate_params",
    "parse_override",
]

NODE_NAME = "hop_monitor"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: type, allowed range, unit and meaning."""

    name: str
    kind: type  # float, int, bool or str
    description: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # True: value must be > lo (not >=)
    default: Any = None  # None: required in the params file
    read_only: bool = True  # False: may change while the node runs
    choices: tuple[str, ...] = ()

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a non-empty string"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        bracket = "(" if self.lo_open else "["
        return f"{bracket}{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")


def _f(name: str, desc: str, unit: str, lo: float, hi: float, *, lo_open: bool = False,
       default: Any = None, read_only: bool = True) -> ParamSpec:
    return ParamSpec(name, float, desc, unit, lo, hi, lo_open, default, read_only)


# Truck description (model.md §1, §5). Required: no defaults here, the values
# live in config/reference_truck.yaml. Ranges are physical plausibility bounds,
# wide enough for any haul truck, not the reference-study grid.
TRUCK_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("truck.id", str, "truck identifier, used as diagnostics hardware_id"),
    _f("truck.mass_empty_kg", "empty vehicle mass m_EVW", "kg", 1.0e3, 2.0e6),
    _f("truck.mass_full_kg", "gross vehicle mass at full payload m_GVW", "kg", 1.0e3, 2.0e6),
    _f("truck.iyy_empty_kg_m2", "pitch inertia about the CG, empty", "kg m^2", 1.0e3, 1.0e9),
    _f("truck.iyy_full_kg_m2", "pitch inertia about the CG, full payload", "kg m^2", 1.0e3, 1.0e9),
    _f("truck.a_empty_m", "front axle to CG (along road), empty", "m", 0.0, 20.0, lo_open=True),
    _f("truck.a_full_m", "front axle to CG (along road), full payload", "m", 0.0, 20.0, lo_open=True),
    _f("truck.h_empty_m", "CG height above road, empty", "m", 0.0, 20.0, lo_open=True),
    _f("truck.h_full_m", "CG height above road, full payload", "m", 0.0, 20.0, lo_open=True),
    _f("truck.wheelbase_m", "wheelbase L = a + b", "m", 0.5, 30.0),
    _f("truck.rolling_radius_front_m", "front rolling radius r_f", "m", 0.1, 5.0),
    _f("truck.rolling_radius_rear_m", "rear rolling radius r_r", "m", 0.1, 5.0),
    ParamSpec("truck.tyres_front", int, "tyres on the front axle n_f", "", 1, 16),
    ParamSpec("truck.tyres_rear", int, "tyres on the rear (driven) axle n_r", "", 1, 16),
    _f("truck.tyre_stiffness_front_n_per_m", "radial stiffness of one front tyre k_tf", "N/m", 1.0e3, 1.0e9),
    _f("truck.tyre_stiffness_rear_n_per_m", "radial stiffness of one rear tyre k_tr", "N/m", 1.0e3, 1.0e9),
    _f("truck.tyre_damping_front_n_s_per_m", "radial damping of one front tyre c_tf", "N s/m", 0.0, 1.0e8),
    _f("truck.tyre_damping_rear_n_s_per_m", "radial damping of one rear tyre c_tr", "N s/m", 0.0, 1.0e8),
    _f("truck.tyre_width_m", "rear tyre section width b_t", "m", 0.05, 5.0),
    _f("truck.tyre_diameter_m", "rear tyre unloaded overall diameter d_t", "m", 0.2, 10.0),
    _f("truck.rolling_resistance", "rolling-resistance coefficient rho", "", 0.0, 0.5),
    _f("truck.power_max_w", "maximum driving power at the axle P_max", "W", 0.0, 1.0e8, lo_open=True),
    _f("truck.retarding_power_max_w", "maximum retarding power; 0 means no retarding limit", "W", 0.0, 1.0e8),
    _f("truck.efficiency", "powertrain efficiency eta", "", 0.0, 1.0, lo_open=True),
    _f("truck.rubber_constant_n_per_m2", "Zoz-Brixius rubber constant k_rubber", "N/m^2", 0.0, 1.0e8, lo_open=True),
)

# Model and monitor settings: all have defaults, so a params file may omit them.
MONITOR_PARAMS: tuple[ParamSpec, ...] = (
    _f("monitor.zeta_sm", "stability margin zeta_SM on the damping ratio", "", 0.0, 0.5,
       default=0.05, read_only=False),
    ParamSpec("monitor.full_pitch_equation", bool,
              "add the optional full pitch-equation terms (model.md §3)", default=False),
    ParamSpec("monitor.power_check_includes_slip", bool,
              "power check uses P = F r omega (with slip); false uses P = F V", default=True),
    ParamSpec("monitor.use_acceleration", bool,
              "include the estimated acceleration in the operating point", default=True,
              read_only=False),
    _f("monitor.rate_hz", "verdict cycle rate", "Hz", 0.1, 1000.0, default=20.0),
    _f("monitor.input_timeout_s", "an input older than this is stale", "s", 0.0, 60.0,
       lo_open=True, default=1.0, read_only=False),
    _f("monitor.diagnostics_period_s", "/diagnostics period; a level or verdict change is published at once",
       "s", 0.0, 60.0, default=1.0, read_only=False),
    ParamSpec("monitor.enter_cycles", int, "consecutive cycles in the warning band before WARN",
              "cycles", 1, 1000, default=3, read_only=False),
    ParamSpec("monitor.exit_cycles", int, "consecutive clear cycles before a WARN clears",
              "cycles", 1, 1000, default=10, read_only=False),
    _f("monitor.hysteresis", "margin needed to leave the warning band", "", 0.0, 0.5,
       default=0.01, read_only=False),
    _f("monitor.top_speed_mps", "top speed considered by max_safe_speed", "m/s", 0.5, 60.0,
       default=15.64, read_only=False),
    ParamSpec("monitor.safe_speed_steps", int, "speeds scanned (8 km/h to top speed) by max_safe_speed", "", 2, 2000,
              default=128, read_only=False),
    _f("monitor.uncertainty_fraction", "relative +- spread of the robust-margin uncertainty set",
       "", 0.0, 0.9, default=0.15, read_only=False),
    ParamSpec("monitor.uncertainty_levels", int,
              "levels per uncertain parameter in the robust-margin set (5 parameters)", "", 1, 5,
              default=3, read_only=False),
)

# How inputs are read (node and replay alike).
INPUT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("input.speed_type", str, "message type on 'speed': std_msgs/Float64 (m/s), nav_msgs/Odometry "
              "or geometry_msgs/TwistStamped (twist.linear.x)", default="float64",
              choices=("float64", "odometry", "twist_stamped")),
    ParamSpec("input.grade_unit", str, "unit of the std_msgs/Float64 on 'grade', positive uphill",
              default="percent", choices=("percent", "degrees", "radians")),
    ParamSpec("input.payload_unit", str, "unit of the std_msgs/Float64 on 'payload'", default="tonnes",
              choices=("tonnes", "kg")),
)

# How the inputs are estimated. The node runs filterpy (the design's Kalman filters); the offline
# replay defaults to the compiled backend (``replay --estimator``), which agrees to rounding.
ESTIMATOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("estimator.backend", str, "Kalman filter implementation of the input filters: filterpy "
              "(filterpy.kalman.KalmanFilter) or compiled (the same equations, numba)", default="filterpy",
              choices=("filterpy", "compiled")),
)

ALL_PARAMS: tuple[ParamSpec, ...] = TRUCK_PARAMS + MONITOR_PARAMS + INPUT_PARAMS + ESTIMATOR_PARAMS
_BY_NAME: dict[str, ParamSpec] = {p.name: p for p in ALL_PARAMS}


def default_config_path() -> Path:
    """The shipped reference-truck params file (source tree, pip or colcon install)."""
    here = Path(__file__).resolve().parent
    candidates = [
        here.parent / "config" / "reference_truck.yaml",  # source tree / editable
        Path(sys.prefix) / "share" / NODE_NAME / "config" / "reference_truck.yaml",
    ]
    # colcon: install/hop_monitor/lib/python3.X/site-packages/hop_monitor
    if len(here.parents) >= 4:
        candidates.append(here.parents[3] / "share" / NODE_NAME / "config" / "reference_truck.yaml")
    for c in candidates:
        if c.is_file():
            return c
    raise ConfigError("reference_truck.yaml not found in " + ", ".join(str(c) for c in candidates))


def validate_value(name: str, value: Any, *, source: str = "") -> Any:
    """Return ``value`` coerced to the parameter's type, or raise ConfigError naming it."""
    where = f"{source}: " if source else ""
    spec = _BY_NAME.get(name)
    if spec is None:
        raise ConfigError(f"{where}unknown parameter '{name}'")
    if spec.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}{name} = {value!r} has the wrong type: expected true or false")
        return value
    if spec.kind is str:
        if not isinstance(value, str) or not value.strip():
            raise ConfigError(f"{where}{name} = {value!r} has the wrong type: expected a non-empty string")
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"{where}{name} = {value!r} is not allowed: expected {spec.range_text()}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}{name} = {value!r} has the wrong type: expected a number ({spec.unit or 'dimensionless'})")
    if spec.kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(f"{where}{name} = {value!r} has the wrong type: expected a whole number")
        value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where}{name} = {value!r} is not finite: allowed range {spec.range_text()}")
    below = spec.lo is not None and (value <= spec.lo if spec.lo_open else value < spec.lo)
    above = spec.hi is not None and value > spec.hi
    if below or above:
        raise ConfigError(f"{where}{name} = {value!r} is out of range: allowed {spec.range_text()}")
    return value


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def validate_params(flat: Mapping[str, Any], *, source: str = "") -> dict[str, Any]:
    """Validate a flat dotted-name mapping; fill monitor defaults; require every truck field."""
    where = f"{source}: " if source else ""
    out: dict[str, Any] = {}
    for name, value in flat.items():
        out[name] = validate_value(name, value, source=source)
    for spec in ALL_PARAMS:
        if spec.name not in out:
            if spec.default is None:
                raise ConfigError(f"{where}missing required parameter '{spec.name}' ({spec.description})")
            out[spec.name] = spec.default
    return out


def load_params_file(path: str | Path, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Read a ROS 2 params YAML for node ``hop_monitor`` and validate it.

    ``overrides`` (dotted names) are applied on top before validation.
    """
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{src}: cannot read params file: {exc.strerror or exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{src}: not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{src}: expected a mapping 'hop_monitor: ros__parameters: ...', got {type(doc).__name__}")
    node_key = next((k for k in (NODE_NAME, f"/{NODE_NAME}", "/**") if k in doc), None)
    if node_key is None:
        raise ConfigError(f"{src}: no '{NODE_NAME}:' section (found: {', '.join(map(str, doc)) or 'nothing'})")
    section = doc[node_key]
    if not isinstance(section, Mapping) or not isinstance(section.get("ros__parameters"), Mapping):
        raise ConfigError(f"{src}: '{node_key}:' must contain a 'ros__parameters:' mapping")
    flat = _flatten(section["ros__parameters"])
    flat.pop("use_sim_time", None)  # a standard ROS parameter, not ours
    flat.update(overrides or {})
    return validate_params(flat, source=src)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``name=value`` (value as YAML scalar); ``truck.`` may be omitted."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' must look like NAME=VALUE")
    name, raw = text.split("=", 1)
    name = name.strip()
    if name not in _BY_NAME and f"truck.{name}" in _BY_NAME:
        name = f"truck.{name}"
    if name not in _BY_NAME and f"monitor.{name}" in _BY_NAME:
        name = f"monitor.{name}"
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    return name, validate_value(name, value, source="override")
