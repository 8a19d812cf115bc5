"""The monitor's inputs and outputs, each declared once (ROS-free).

Everything that reads or writes a topic -- the node, the offline replay, ``record``, ``play``, the
demo and the CLI -- loops over ``INPUTS`` and ``OUTPUTS`` instead of naming topics itself:

- an ``InputChannel`` is one input: its name (also its topic, relative to the node's namespace), the
  message types it accepts and where the reading is in each (``MessageForm``), the parameter choosing
  the type and the one naming the reading's unit with the conversion to SI, the filter model, the QoS.
- an ``OutputChannel`` is one output: topic, message type, QoS kind, when it is published and the
  value it carries, taken from a ``CycleResult``.
- ``QOS_POLICIES`` maps a ``QosKind`` to its policies; ``ros.qos`` turns them into rclpy profiles and
  ``bags`` into the rosbags ``Qos`` that rosbag2 metadata stores: one table, two translations.

Adding an output of a message type already used: one ``OutputChannel`` here (test_channels.py proves
it); of a new type, also its builder in ``ros/messages.py`` and ``bags/messages.py``. Adding an input: one
``InputChannel`` here, its ``input.*`` parameters in ``model.params`` if it has a unit or a type choice,
its role in the operating point (``pipeline``, index in ``batches``) and its synthetic series
(``bags/scenarios``); the node, replay, record, play, demo and CLI follow from here.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from operator import attrgetter
from typing import TYPE_CHECKING, Any, Callable, Mapping

from .estimator import GRADE, PAYLOAD, SPEED, FilterConfig
from .units import grade_to_rad, payload_to_kg, reading_to_si

if TYPE_CHECKING:
    from .observed import ObservedModes
    from .result import CycleResult

__all__ = ["QosKind", "QosPolicy", "QOS_POLICIES", "MessageForm", "InputChannel", "INPUTS", "INPUT_NAMES",
           "input_channel", "StreamChannel", "IMU_INPUT", "STREAMS", "Publish", "OutputChannel", "OUTPUTS", "output_channel", "MODE_FIELDS",
           "MODES_LABEL_NOTE", "ModesValue", "OutputContext", "RESULTS_NODE_NAME"]


# ---------------------------------------------------------------- QoS
class QosKind(enum.Enum):
    """The three kinds of QoS the monitor's topics use."""

    SENSOR = "sensor"  # rclpy's qos_profile_sensor_data: best effort, keep last 5, volatile
    RELIABLE = "reliable"  # reliable, keep last 10, volatile
    LATCHED = "latched"  # reliable, keep last 1, transient local: a late subscriber gets the last message


@dataclass(frozen=True)
class QosPolicy:
    reliable: bool  # RELIABLE, else BEST_EFFORT
    transient_local: bool  # TRANSIENT_LOCAL, else VOLATILE
    depth: int  # KEEP_LAST depth


QOS_POLICIES: Mapping[QosKind, QosPolicy] = {
    QosKind.SENSOR: QosPolicy(reliable=False, transient_local=False, depth=5),
    QosKind.RELIABLE: QosPolicy(reliable=True, transient_local=False, depth=10),
    QosKind.LATCHED: QosPolicy(reliable=True, transient_local=True, depth=1),
}


# ---------------------------------------------------------------- inputs
@dataclass(frozen=True)
class MessageForm:
    """One message type an input accepts, and where its reading is."""

    key: str  # the value of the input's type parameter that selects this form ("float64", "odometry")
    msgtype: str  # ROS 2 name, "nav_msgs/msg/Odometry"
    value_field: str  # dotted path of the reading in the message, "twist.twist.linear.x"
    stamped: bool  # header.stamp, when nonzero, is the sample time; otherwise the time of receipt

    def reading(self, msg: Any) -> float:
        """The reading of a message (an rclpy message or a rosbags one: the fields are the same)."""
        return attrgetter(self.value_field)(msg)

    @staticmethod
    def stamp_s(msg: Any) -> float:
        """header.stamp in seconds (0.0 when unset)."""
        st = msg.header.stamp
        return st.sec + st.nanosec * 1e-9


FLOAT64 = MessageForm("float64", "std_msgs/msg/Float64", "data", stamped=False)


@dataclass(frozen=True)
class InputChannel:
    """One input of the monitor."""

    name: str  # the input's name, and its topic relative to the node's namespace
    quantity: str  # what it measures, with its SI unit, for messages and --help
    forms: tuple[MessageForm, ...]  # accepted message types; the first is the default
    filter: FilterConfig  # its Kalman filter model (monitor.estimator)
    type_param: str | None = None  # the parameter choosing among ``forms`` (by MessageForm.key)
    unit_param: str | None = None  # the parameter naming the unit of the reading
    to_si: Callable[[float, str], float] | None = None  # (reading, unit) -> SI; None: already SI
    qos: QosKind = QosKind.SENSOR
    required: bool = True  # every cycle needs a fresh sample of it
    fixed_param: str | None = None  # the parameter giving its value when ``input.<name>_source`` is fixed
    fixed_to_si: Callable[[float], float] = float  # that parameter's value -> SI

    @property
    def topic(self) -> str:
        return self.name

    @property
    def source_param(self) -> str:
        return f"input.{self.name}_source"

    def from_topic(self, params: Mapping[str, Any]) -> bool:
        """Whether the input is read from its topic (``input.<name>_source: topic``, the default)."""
        return params.get(self.source_param, "topic") == "topic"

    def fixed_si(self, params: Mapping[str, Any]) -> float | None:
        """The input's fixed value in SI when the parameters fix it (``input.<name>_source: fixed``), else None:
        then it is read from its topic."""
        if self.fixed_param is None or params.get(self.source_param, "topic") != "fixed":
            return None
        return self.fixed_to_si(float(params[self.fixed_param]))

    def form(self, params: Mapping[str, Any]) -> MessageForm:
        """The message form the parameters select."""
        if self.type_param is None:
            return self.forms[0]
        key = params[self.type_param]
        for f in self.forms:
            if f.key == key:
                return f
        raise ValueError(f"{self.type_param}: {key!r} is not one of {[f.key for f in self.forms]}")

    def form_of_msgtype(self, msgtype: str) -> MessageForm | None:
        return next((f for f in self.forms if f.msgtype == msgtype), None)

    def unit(self, params: Mapping[str, Any]) -> str | None:
        return params[self.unit_param] if self.unit_param else None

    def converter(self, params: Mapping[str, Any]) -> Callable[[float], float]:
        """reading -> SI value, for the unit the parameters give (``units.reading_to_si``)."""
        if self.to_si is None:
            return float
        convert, unit = self.to_si, self.unit(params)
        return lambda value: reading_to_si(convert, value, unit)


INPUTS: tuple[InputChannel, ...] = (
    InputChannel("speed", "longitudinal speed, m/s",
                 (FLOAT64, MessageForm("odometry", "nav_msgs/msg/Odometry", "twist.twist.linear.x", stamped=True),
                  MessageForm("twist_stamped", "geometry_msgs/msg/TwistStamped", "twist.linear.x", stamped=True)),
                 SPEED, type_param="input.speed_type", fixed_param="input.speed_fixed_mps"),
    InputChannel("grade", "road grade, rad (positive uphill)", (FLOAT64,), GRADE,
                 unit_param="input.grade_unit", to_si=grade_to_rad, fixed_param="input.grade_fixed_percent",
                 fixed_to_si=lambda percent: grade_to_rad(percent, "percent")),
    InputChannel("payload", "payload mass, kg", (FLOAT64,), PAYLOAD,
                 unit_param="input.payload_unit", to_si=payload_to_kg, fixed_param="input.payload_fixed_t",
                 fixed_to_si=lambda tonnes: payload_to_kg(tonnes, "tonnes")),
)
INPUT_NAMES: tuple[str, ...] = tuple(ch.name for ch in INPUTS)


def input_channel(name: str) -> InputChannel:
    return INPUTS[INPUT_NAMES.index(name)]


@dataclass(frozen=True)
class StreamChannel:
    """An input that is not part of the operating point: no Kalman filter, never required, read as a whole
    message (``monitor.observed``): the IMU, from which the observed modes come (docs/model.md §10)."""

    name: str  # also its topic, relative to the node's namespace
    msgtype: str
    quantity: str
    qos: QosKind = QosKind.SENSOR

    @property
    def topic(self) -> str:
        return self.name


IMU_INPUT = StreamChannel("imu", "sensor_msgs/msg/Imu", "frame IMU: specific force (m/s^2), angular rate (rad/s) "
                          "and orientation, in the IMU's frame (imu.* parameters: its mount on base_link)")
STREAMS: tuple[StreamChannel, ...] = (IMU_INPUT,)


# ---------------------------------------------------------------- outputs
class Publish(enum.Enum):
    """When an output is published."""

    EVERY_CYCLE = "every cycle"
    ON_CHANGE = "when its value changes"
    THROTTLED = "every diagnostics period, and at once when the level or the verdict changes"
    ON_OBSERVATION = "every observed-modes update (observe.update_period_s), off the margin cycle"


MODE_FIELDS = ("sigma_per_s", "omega_rad_s", "zeta", "frequency_hz", "passive_zeta", "label")
MODES_LABEL_NOTE = " (label: 0=bounce, 1=pitch)"
RESULTS_NODE_NAME = "/hop_monitor"  # the node name the offline replay's results bag speaks for


@dataclass(frozen=True)
class ModesValue:
    """~/modes as a Float64MultiArray: ``dims`` (label, size, stride) outermost first, ``data`` row-major."""

    dims: tuple[tuple[str, int, int], ...]
    data: list[float]


@dataclass(frozen=True)
class OutputContext:
    """What an output's value needs besides the cycle: who speaks, and the inputs' resolved topics."""

    node_name: str  # fully qualified, "/truck7/hop_monitor"
    hardware_id: str  # the truck's id
    input_topics: Mapping[str, str]  # input name -> resolved topic, as the statuses name them


@dataclass(frozen=True)
class OutputChannel:
    """One output of the monitor."""

    name: str
    topic: str  # "~/margin" (private to the node) or an absolute "/diagnostics"
    msgtype: str
    qos: QosKind
    publish: Publish
    # float, str, ModesValue or diagnostic statuses, from a CycleResult (an ObservedModes for ON_OBSERVATION)
    value: Callable[[Any, OutputContext], Any]
    description: str

    def resolved(self, node_name: str = RESULTS_NODE_NAME) -> str:
        """The topic as a node named ``node_name`` publishes it."""
        return node_name.rstrip("/") + self.topic[1:] if self.topic.startswith("~") else self.topic


def _modes(r: "CycleResult", ctx: OutputContext) -> ModesValue:
    n, w = len(r.modes), len(MODE_FIELDS)
    return ModesValue((("mode", n, n * w), (",".join(MODE_FIELDS) + MODES_LABEL_NOTE, w, w)),
                      [x for m in r.modes for x in m.as_row()])


def _observed_modes(o: "ObservedModes", ctx: OutputContext) -> ModesValue:
    from .observed import OBSERVED_FIELDS
    n, w = len(o.modes), len(OBSERVED_FIELDS)
    return ModesValue((("mode", n, n * w), (",".join(OBSERVED_FIELDS) + MODES_LABEL_NOTE, w, w)),
                      [x for m in o.modes for x in m.as_row()])


def _diagnostics(r: "CycleResult", ctx: OutputContext):
    from .status import diagnostic_statuses
    return diagnostic_statuses(r, ctx.hardware_id, ctx.input_topics, ctx.node_name)


OUTPUTS: tuple[OutputChannel, ...] = (
    OutputChannel("margin", "~/margin", "std_msgs/msg/Float64", QosKind.RELIABLE, Publish.EVERY_CYCLE,
                  lambda r, ctx: r.margin, "zeta_min - zeta_SM (NaN when there is no verdict)"),
    OutputChannel("robust_margin", "~/robust_margin", "std_msgs/msg/Float64", QosKind.RELIABLE, Publish.EVERY_CYCLE,
                  lambda r, ctx: r.robust_margin, "worst margin over the uncertainty set"),
    OutputChannel("max_safe_speed", "~/max_safe_speed", "std_msgs/msg/Float64", QosKind.RELIABLE,
                  Publish.EVERY_CYCLE, lambda r, ctx: r.max_safe_speed_mps,
                  "highest scanned speed (m/s) up to which every scanned speed has margin > 0; NaN if none"),
    OutputChannel("verdict", "~/verdict", "std_msgs/msg/String", QosKind.LATCHED, Publish.ON_CHANGE,
                  lambda r, ctx: r.verdict.name, "STABLE, POTENTIALLY_UNSTABLE, UNSTABLE, INFEASIBLE or STALE"),
    OutputChannel("modes", "~/modes", "std_msgs/msg/Float64MultiArray", QosKind.RELIABLE, Publish.EVERY_CYCLE,
                  _modes, "oscillatory modes, least damped first: " + ", ".join(MODE_FIELDS) + MODES_LABEL_NOTE),
    OutputChannel("observed_modes", "~/observed_modes", "std_msgs/msg/Float64MultiArray", QosKind.RELIABLE,
                  Publish.ON_OBSERVATION, _observed_modes,
                  "modes observed in the IMU window (bounce row, then pitch; NaN when not identified) beside the "
                  "predicted ones: frequency_hz, frequency_std_hz, zeta, zeta_std, envelope_growth_per_s, "
                  "predicted_frequency_hz, predicted_zeta, hop (1: this mode's hop rule fired), label" + MODES_LABEL_NOTE),
    OutputChannel("diagnostics", "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", QosKind.RELIABLE,
                  Publish.THROTTLED, _diagnostics, "power hop status, one status per input, and the observed modes when an IMU is watched"),
)


def output_channel(name: str) -> OutputChannel:
    for ch in OUTPUTS:
        if ch.name == name:
            return ch
    raise KeyError(name)


# input.speed_type's choices (model.params) are the speed input's message forms
from ..model.params import ALL_PARAMS as _ALL_PARAMS  # noqa: E402

assert {p.name: p for p in _ALL_PARAMS}["input.speed_type"].choices == tuple(f.key for f in INPUTS[0].forms), \
    "input.speed_type's choices (model/params.py) and the speed input's message forms"
