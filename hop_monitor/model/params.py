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

Which sections apply to a node is decided as rcl/rclpy decide it (``section_applies``): the
section key (nested keys above ``ros__parameters`` joined with ``/``) gets a leading ``/``, then
``/*`` matches one name token and ``/**`` any number of namespace tokens, against the node's
fully qualified name. So ``hop_monitor:`` means ``/hop_monitor`` only (root namespace); under
a namespace use ``/truck7/hop_monitor:``, ``/**/hop_monitor:``, ``/truck7/*:`` or ``/**:``.
Scalars are typed as rcl types them (``5e3`` is a double, ``yes`` a bool, quoted text a string).
"""

from __future__ import annotations

import math
import numbers
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..errors import ConfigError

__all__ = [
    "ParamSpec",
    "spec",
    "FLOAT_ARRAY",
    "TYRE_STIFFNESS_MODELS",
    "TYRE_AXLES",
    "tyre_table_param_names",
    "MAX_PAYLOAD_FRACTION",
    "SCAN_START_SPEED_MPS",
    "TRUCK_PARAMS",
    "MONITOR_PARAMS",
    "INPUT_PARAMS",
    "OBSERVE_PARAMS",
    "IMU_PARAMS",
    "ESTIMATOR_PARAMS",
    "SPEED_KINDS",
    "ESTIMATOR_BACKENDS",
    "ALL_PARAMS",
    "NODE_NAME",
    "default_config_path",
    "load_params_file",
    "load_params_files",
    "read_params_file",
    "resolve_params_files",
    "section_applies",
    "is_ros_own",
    "ros_params_files",
    "ParamsSection",
    "DEFAULT_NODE_FQN",
    "validate_value",
    "validate_params",
    "parse_override",
]

NODE_NAME = "hop_monitor"
DEFAULT_NODE_FQN = "/" + NODE_NAME  # the node's fully qualified name without remapping; the offline tools'
# rclpy's own parameters: every rclpy node declares these, `ros2 param dump` writes them
ROS_OWN_PARAMS = ("use_sim_time", "start_type_description_service")
ROS_OWN_PREFIXES = ("qos_overrides.",)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: type, allowed range, unit and meaning."""

    name: str
    kind: type  # float, int, bool, str, or tuple: a tuple of floats (FLOAT_ARRAY)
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
        if self.kind is FLOAT_ARRAY:
            return "a list of finite numbers" + (f" ({self.unit})" if self.unit else "")
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        bracket = "(" if self.lo_open else "["
        return f"{bracket}{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")


FLOAT_ARRAY = tuple  # ParamSpec.kind of a list of floats (validated to a tuple of floats)


def _f(name: str, desc: str, unit: str, lo: float, hi: float, *, lo_open: bool = False,
       default: Any = None, read_only: bool = True) -> ParamSpec:
    return ParamSpec(name, float, desc, unit, lo, hi, lo_open, default, read_only)


def _array(name: str, desc: str, unit: str) -> ParamSpec:
    """A float-array parameter, empty by default; its shape and order are checked across fields
    (``truck.TruckDescription.check_consistency``)."""
    return ParamSpec(name, FLOAT_ARRAY, desc, unit, default=())


# How the tyre stiffness is found (docs/model.md §11): the constant k_tf, k_tr, or each axle's load-deflection
# table's slope at the operating point's static load per tyre.
TYRE_STIFFNESS_MODELS = ("constant", "load_table")
TYRE_AXLES = ("front", "rear")


def tyre_table_param_names(axle: str) -> dict[str, str]:
    """The names of ``axle``'s (front, rear) tyre-table parameters, by role: deflection, pressure, load (the
    table), pressure_in_use, scale."""
    return {"deflection": f"truck.tyre_table_{axle}_deflection_m", "pressure": f"truck.tyre_table_{axle}_pressure_kpa",
            "load": f"truck.tyre_table_{axle}_load_n", "pressure_in_use": f"truck.tyre_pressure_{axle}_kpa",
            "scale": f"truck.tyre_table_scale_{axle}"}


def _tyre_table_params(axle: str) -> tuple[ParamSpec, ...]:
    n = tyre_table_param_names(axle)
    return (
        _array(n["deflection"], f"{axle} tyre load-deflection table: radial deflections (strictly increasing, >= 2)",
               "m"),
        _array(n["pressure"], f"{axle} tyre load-deflection table: inflation pressures (strictly increasing, >= 1)",
               "kPa"),
        _array(n["load"], f"{axle} tyre load-deflection table: load per tyre, one row per pressure, one value per "
               "deflection (row-major, strictly increasing along a row)", "N"),
        _f(n["pressure_in_use"], f"{axle} tyre inflation pressure in use (within the table's pressures; unused when "
           "the stiffness is constant)", "kPa", 0.0, 1.0e4, default=0.0),
        _f(n["scale"], f"multiplies the {axle} table's slope (what calibration fits)", "", 0.0, 10.0, lo_open=True,
           default=1.0),
    )


# Truck description (docs/model.md §1, §5). Required: no defaults here, the values
# live in config/reference_truck.yaml -- bar the tyre stiffness model and its tables (§11), which default
# to the constant stiffness. Ranges are physical plausibility bounds,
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
    ParamSpec("truck.tyre_stiffness_model", str, "tyre stiffness: constant (k_tf, k_tr) or load_table (each "
              "axle's load-deflection slope at the static load per tyre, docs/model.md §11)", default="constant",
              choices=TYRE_STIFFNESS_MODELS),
    *_tyre_table_params("front"),
    *_tyre_table_params("rear"),
)

# Model and monitor settings: all have defaults, so a params file may omit them.
MONITOR_PARAMS: tuple[ParamSpec, ...] = (
    _f("monitor.zeta_sm", "stability margin zeta_SM on the damping ratio", "", 0.0, 0.5,
       default=0.05, read_only=False),
    ParamSpec("monitor.full_pitch_equation", bool,
              "add the full pitch-equation terms, every moment arm varying (docs/model.md eq. 3.8, §7.6)",
              default=True),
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

# The choices of two settings that code elsewhere switches on (operating_point, estimator, cli), declared here.
SPEED_KINDS = ("ground", "wheel")  # input.speed_kind / a grid's model.speed_kind (docs/model.md §7.12)
INPUT_SOURCES = ("topic", "fixed")  # input.*_source: an input read from its topic, or fixed by a parameter
GRADE_SOURCES = INPUT_SOURCES + ("imu",)  # the grade may also come from the IMU (monitor.imu_grade)
ESTIMATOR_BACKENDS = ("filterpy", "compiled")  # estimator.backend (estimator.BACKENDS implements them)

# How inputs are read (node and replay alike).
INPUT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("input.speed_type", str, "message type on 'speed': std_msgs/Float64 (m/s), nav_msgs/Odometry "
              "or geometry_msgs/TwistStamped (twist.linear.x)", default="float64",
              choices=("float64", "odometry", "twist_stamped")),
    ParamSpec("input.grade_unit", str, "unit of the std_msgs/Float64 on 'grade', positive uphill",
              default="percent", choices=("percent", "degrees", "radians")),
    ParamSpec("input.payload_unit", str, "unit of the std_msgs/Float64 on 'payload'", default="tonnes",
              choices=("tonnes", "kg")),
    ParamSpec("input.speed_source", str, "where the speed comes from: its topic, or fixed at input.speed_fixed_mps",
              default="topic", choices=INPUT_SOURCES),
    _f("input.speed_fixed_mps", "the speed when input.speed_source is fixed", "m/s", 0.0, 60.0, default=0.0),
    ParamSpec("input.grade_source", str, "where the grade comes from: its topic, fixed at input.grade_fixed_percent "
              "(e.g. a level test track), or imu: the IMU's longitudinal specific force corrected for dV/dt",
              default="topic", choices=GRADE_SOURCES),
    _f("input.grade_fixed_percent", "the grade when input.grade_source is fixed, positive uphill", "%", -100.0, 100.0,
       default=0.0),
    ParamSpec("input.payload_source", str, "where the payload comes from: its topic, or fixed at "
              "input.payload_fixed_t (a truck without a payload system)", default="topic", choices=INPUT_SOURCES),
    _f("input.payload_fixed_t", "the payload when input.payload_source is fixed", "t", 0.0, 10000.0, default=0.0),
    ParamSpec("input.speed_kind", str, "what 'speed' measures: ground (GPS, odometry: the truck's speed over "
              "the road) or wheel (a driven-wheel speed omega r, which exceeds the ground speed by the slip)",
              default="ground", choices=SPEED_KINDS),
)

# How the inputs are estimated. The node runs filterpy (the design's Kalman filters); the offline
# replay defaults to the compiled backend (``replay --estimator``), which agrees to rounding.
ESTIMATOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("estimator.backend", str, "Kalman filter implementation of the input filters: filterpy "
              "(filterpy.kalman.KalmanFilter) or compiled (the same equations, numba)", default="filterpy",
              choices=ESTIMATOR_BACKENDS),
)

# The observed modes (monitor.observed, docs/model.md §10): the IMU window and its rules.
OBSERVE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("observe.enabled", bool, "watch the IMU on 'imu' and publish ~/observed_modes and the 'observed "
              "modes' status", default=True),
    _f("observe.window_s", "IMU window of the modal identification", "s", 10.0, 600.0, default=60.0),
    _f("observe.update_period_s", "how often the observed modes are identified (off the margin cycle)", "s",
       0.1, 600.0, default=2.0),
    _f("observe.hop_zeta_sigmas", "hop detected when an observed zeta + this many sigma < 0", "", 0.0, 10.0,
       default=2.0),
    _f("observe.hop_hold_s", "a detected hop is held this long after the last update that detected it", "s",
       0.0, 600.0, default=10.0),
    _f("observe.calibration_sigmas", "model out of calibration when observed and predicted zeta differ by more "
       "than this many sigma ...", "", 0.5, 20.0, default=3.0),
    _f("observe.calibration_hold_s", "... for this long", "s", 0.0, 3600.0, default=30.0),
)

# The IMU's mount: the base_link -> imu transform (REP 103 axes; rpy as tf2's setRPY / a URDF joint).
IMU_PARAMS: tuple[ParamSpec, ...] = (
    _f("imu.x_m", "IMU position in base_link, forward", "m", -50.0, 50.0, default=0.0),
    _f("imu.y_m", "IMU position in base_link, left", "m", -50.0, 50.0, default=0.0),
    _f("imu.z_m", "IMU position in base_link, up", "m", -50.0, 50.0, default=0.0),
    _f("imu.roll_rad", "IMU mount roll about base_link x", "rad", -3.1416, 3.1416, default=0.0),
    _f("imu.pitch_rad", "IMU mount pitch about base_link y", "rad", -3.1416, 3.1416, default=0.0),
    _f("imu.yaw_rad", "IMU mount yaw about base_link z", "rad", -3.1416, 3.1416, default=0.0),
)

ALL_PARAMS: tuple[ParamSpec, ...] = (TRUCK_PARAMS + MONITOR_PARAMS + INPUT_PARAMS + ESTIMATOR_PARAMS + OBSERVE_PARAMS
                                     + IMU_PARAMS)
_BY_NAME: dict[str, ParamSpec] = {p.name: p for p in ALL_PARAMS}


def spec(name: str) -> ParamSpec:
    """The declaration of parameter ``name`` (KeyError if there is none): its type, range and default."""
    return _BY_NAME[name]


# Limits used by more than one layer, named once.
MAX_PAYLOAD_FRACTION = 1.5  # the heaviest payload the monitor and the sweep accept, x the truck's capacity
SCAN_START_SPEED_MPS = 8.0 / 3.6  # 8 km/h: the reference study's lowest speed, where safe-speed scans start (docs/model.md §5, §7.8)


def default_config_path() -> Path:
    """The shipped reference-truck params file (source tree, pip or colcon install)."""
    here = Path(__file__).resolve().parents[1]  # the hop_monitor package directory (this is model/params.py)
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
    if spec.kind is FLOAT_ARRAY:
        return _float_array(spec, value, where)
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


def _float_array(spec: ParamSpec, value: Any, where: str) -> tuple[float, ...]:
    """A list (YAML sequence, rclpy array, numpy vector) of finite numbers -> a tuple of floats; an error
    names the parameter and the entry's index."""
    name = spec.name
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{where}{name} = {value!r} has the wrong type: expected {spec.range_text()}")
    out = []
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, numbers.Real):
            raise ConfigError(f"{where}{name}[{i}] = {x!r} has the wrong type: expected a number "
                              f"({spec.unit or 'dimensionless'})")
        if not math.isfinite(float(x)):
            raise ConfigError(f"{where}{name}[{i}] = {x!r} is not finite")
        out.append(float(x))
    return tuple(out)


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


def is_ros_own(name: str) -> bool:
    """A parameter rclpy declares on every node (``use_sim_time``, ``qos_overrides.*``, ...), not ours."""
    return name in ROS_OWN_PARAMS or name.startswith(ROS_OWN_PREFIXES)


# ---------------------------------------------------------------- rcl scalar typing
# rcl_yaml_param_parser types a plain scalar by trying bool words, then strtol (base 0), then
# strtod; anything else, and any quoted scalar, is a string. PyYAML's YAML 1.1 rules differ
# ("5e3" is a string there, "1_000" an int), so the files are read with these rules instead.
_RCL_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_RCL_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_RCL_SPECIAL = {".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan}
_RCL_SPECIAL.update({f"{sign}.{inf}": (-math.inf if sign == "-" else math.inf)
                     for sign in ("", "+", "-") for inf in ("inf", "Inf", "INF")})
_RCL_INT = re.compile(r"[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
_RCL_FLOAT = re.compile(r"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan)", re.IGNORECASE)
_RCL_HEX_FLOAT = re.compile(r"[+-]?0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)([pP][+-]?\d+)?")


def rcl_scalar(text: str) -> Any:
    """A plain (unquoted) YAML scalar typed as rcl types it: bool, int64, double or string."""
    if text in _RCL_TRUE:
        return True
    if text in _RCL_FALSE:
        return False
    if _RCL_INT.fullmatch(text):
        value = int(text, 0) if not re.fullmatch(r"[+-]?0[0-7]+", text) else int(text, 8)
        if -2 ** 63 <= value < 2 ** 63:
            return value
    if text in _RCL_SPECIAL:
        return _RCL_SPECIAL[text]
    if _RCL_FLOAT.fullmatch(text):
        return float(text)
    if _RCL_HEX_FLOAT.fullmatch(text):
        return float.fromhex(text)
    return text


class _RclLoader(yaml.SafeLoader):
    """Safe YAML with rcl's scalar typing; mapping keys stay strings, as rcl reads them."""

    def construct_mapping(self, node, deep=False):
        out = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise yaml.constructor.ConstructorError(None, None, "a key must be a plain name",
                                                        key_node.start_mark)
            out[key_node.value] = self.construct_object(value_node, deep=deep)
        return out


_RclLoader.yaml_implicit_resolvers = {}  # every untagged scalar is a string node: typed below


def _rcl_str(loader: _RclLoader, node: yaml.ScalarNode) -> Any:
    text = loader.construct_scalar(node)
    return text if node.style in ("'", '"', "|", ">") else rcl_scalar(text)


_RclLoader.add_constructor("tag:yaml.org,2002:str", _rcl_str)
_RclLoader.add_constructor("tag:yaml.org,2002:map", lambda loader, node: loader.construct_mapping(node, deep=True))


# ---------------------------------------------------------------- which sections apply to a node
_TOKEN = "[A-Za-z0-9_]+"


def _section_regex(key: str) -> re.Pattern:
    # rclpy (node.cpp) and rclcpp (parameter_map.cpp) alike: a leading '/' if missing, then
    # find_and_replace("/*", "(/\\w+)") -- so "/**" becomes "(/\\w+)*" -- and regex_match the fqn
    name = key if key.startswith("/") else "/" + key
    parts = [re.escape(p).replace(r"\*", "*") for p in name.split("/*")]
    return re.compile(f"(/{_TOKEN})".join(parts))


def section_applies(key: str, fqn: str) -> bool:
    """Does the params-file section ``key`` apply to the node named ``fqn`` (e.g. /truck7/hop_monitor)?"""
    try:
        return _section_regex(key).fullmatch(fqn) is not None
    except re.error:
        return False


def _valid_section_key(key: str) -> bool:
    """rcl_yaml_param_parser's check of a section key: '/**', or NAMESPACE/NAME where the namespace
    is '/**' or a valid namespace and the name is '*' or a valid node name."""
    if key == "/**":
        return True
    ns, _, name = key.rpartition("/")
    if name != "*" and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        return False
    if not ns and "/" not in key:
        return True
    ns = ns if ns.startswith("/") else "/" + ns
    return ns == "/" or ns == "/**" or re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", ns) is not None


def _wildcard_name(key: str) -> bool:
    """A section for any node name ('/**', '/ns/*'): it may hold other nodes' parameters."""
    return key == "/**" or key.endswith("/*") or key == "*"


@dataclass(frozen=True)
class ParamsSection:
    """One ``NODE: ros__parameters:`` section of a params file."""

    key: str  # the node name as rcl builds it (nested keys above ros__parameters joined with '/')
    params: dict[str, Any]  # flat dotted names -> values, typed as rcl types them

    def applies_to(self, fqn: str) -> bool:
        return section_applies(self.key, fqn)

    @property
    def any_node(self) -> bool:
        return _wildcard_name(self.key)


def _join_ns(path: list[str]) -> str:
    out = ""
    for part in path:  # rcl add_name_to_ns: '/' between the names unless one is already there
        out = part if not out else out + ("" if out.endswith("/") else "/") + part
    return out


def read_params_file(path: str | Path) -> list[ParamsSection]:
    """Every section of a ROS 2 params YAML, in file order (structure checked, values not)."""
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{src}: cannot read params file: {exc.strerror or exc}") from None
    try:
        doc = yaml.load(text, Loader=_RclLoader)  # noqa: S506 -- a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{src}: not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{src}: expected a mapping 'hop_monitor: ros__parameters: ...', got {type(doc).__name__}")
    sections: list[ParamsSection] = []

    def walk(tree: Mapping[str, Any], path_: list[str], top: str) -> None:
        for key, value in tree.items():
            if key == "ros__parameters":
                name = _join_ns(path_)
                if not name:
                    raise ConfigError(f"{src}: 'ros__parameters:' needs a node name above it")
                if not isinstance(value, Mapping):
                    raise ConfigError(f"{src}: '{name}:' must contain a 'ros__parameters:' mapping")
                if not _valid_section_key(name):
                    raise ConfigError(f"{src}: section '{name}:' is not a node name ROS 2 accepts (a name, "
                                      "NAMESPACE/NAME, '/**', '/**/NAME', NAMESPACE/* or '/**/*')")
                sections.append(ParamsSection(name, _flatten(value)))
            elif isinstance(value, Mapping):
                walk(value, path_ + [key], top)
            else:
                raise ConfigError(f"{src}: '{top}:' must contain a 'ros__parameters:' mapping")

    for key, value in doc.items():
        before = len(sections)
        if isinstance(value, Mapping):
            walk(value, [key], key)
        if len(sections) == before:
            raise ConfigError(f"{src}: '{key}:' must contain a 'ros__parameters:' mapping")
    return sections


def _applicable(path: str | Path, fqn: str) -> list[ParamsSection]:
    src = str(path)
    sections = read_params_file(path)
    mine = [s for s in sections if s.applies_to(fqn)]
    if not mine:
        found = ", ".join(f"'{s.key}:' ({'/' if not s.key.startswith('/') else ''}{s.key} only)"
                          if "*" not in s.key else f"'{s.key}:'" for s in sections)
        base = fqn.rsplit("/", 1)[-1]
        raise ConfigError(f"{src}: no '{NODE_NAME}:' section applies to node {fqn} (found {found}); "
                          f"use '{fqn}:', '/**/{base}:' or '/**:'")
    for s in mine:
        for name, value in s.params.items():
            if is_ros_own(name) or (s.any_node and name not in _BY_NAME):
                continue  # rclpy's own, or another node's parameter in a section for every node
            validate_value(name, value, source=src)
    return mine


def resolve_params_files(paths: list[str | Path] | tuple, fqn: str = DEFAULT_NODE_FQN) -> tuple[dict[str, Any], set[str]]:
    """The parameters that ``--params-file`` files give the node ``fqn``, as rcl merges them.

    rcl parses every file into one table of sections keyed by the section name, in the order the
    names first appear (a later file's value for the same section and name replaces the earlier
    one in place); rclpy then applies the sections that match the node in that order. Every file
    must have a section that applies, and those sections' values are validated (rclpy's own
    parameters aside). Returns (values, names only wildcard sections gave: other nodes' allowed)."""
    table: dict[str, dict[str, Any]] = {}
    for path in paths:
        for s in _applicable(path, fqn):
            table.setdefault(s.key, {}).update(s.params)
    values: dict[str, Any] = {}
    named: set[str] = set()
    for key, params in table.items():
        values.update(params)
        if not _wildcard_name(key):
            named.update(params)
    return values, {n for n in values if n not in named}


def load_params_files(paths: list[str | Path] | tuple, overrides: Mapping[str, Any] | None = None, *,
                      node: str = DEFAULT_NODE_FQN) -> dict[str, Any]:
    """Layered params files (later wins, as rcl merges them) for node ``node``, validated and complete:
    together they must describe the whole truck. ``overrides`` (dotted names) go on top."""
    values, _ = resolve_params_files(paths, node)
    ours = {k: v for k, v in values.items() if k in _BY_NAME}
    ours.update(overrides or {})
    return validate_params(ours, source=" + ".join(str(p) for p in paths))


def load_params_file(path: str | Path, overrides: Mapping[str, Any] | None = None, *,
                     node: str = DEFAULT_NODE_FQN) -> dict[str, Any]:
    """Read a ROS 2 params YAML for the node ``node`` (default ``/hop_monitor``) and validate it.

    ``overrides`` (dotted names) are applied on top before validation.
    """
    return load_params_files([path], overrides, node=node)


def ros_params_files(args: list[str] | tuple | None) -> list[str]:
    """The ``--params-file`` arguments of a command line, in order (inside ``--ros-args`` only)."""
    out: list[str] = []
    inside = False
    args = list(args or ())
    for i, a in enumerate(args):
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a == "--params-file" and i + 1 < len(args):
            out.append(args[i + 1])
    return out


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
