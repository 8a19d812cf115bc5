"""rclpy messages from the registry's values, one builder per message type (``monitor.channels``).

An ``OutputChannel``'s value (a float, a verdict name, a ``ModesValue``, the diagnostic statuses) becomes
its message here; ``builder(msgtype)`` gives the node one callable per output, ``message_class``
the class of any message type the monitor's topics (and /clock) use, the IMU's sensor_msgs/Imu included.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Callable, Iterable, Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, MultiArrayLayout, String

from ..model.stability import DiagnosticLevel, StabilityClass
from ..monitor import INPUTS, OUTPUTS, STREAMS, ModesValue

__all__ = ["MESSAGE_TYPES", "CLOCK_MSGTYPE", "DIAGNOSTIC_ARRAY", "message_class", "float64", "string",
           "float64_multi_array", "diagnostic_status", "diagnostic_array", "cleared_values", "builder", "Builder", "STALE_VALUES"]

CLOCK_MSGTYPE = "rosgraph_msgs/msg/Clock"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"  # the outputs whose value is a list of statuses
# every message type on the monitor's topics: the inputs' accepted forms, the stream inputs (the IMU), the
# outputs, and /clock
MESSAGE_TYPES: frozenset[str] = frozenset([f.msgtype for ch in INPUTS for f in ch.forms]
                                          + [ch.msgtype for ch in STREAMS]
                                          + [ch.msgtype for ch in OUTPUTS] + [CLOCK_MSGTYPE])

# What a held output says once the monitor has no current value (stopped, or no /clock on sim time):
# numbers NaN, the verdict STALE. (~/modes is not held: nothing is published for it.)
STALE_VALUES: Mapping[str, Any] = {"std_msgs/msg/Float64": math.nan,
                                   "std_msgs/msg/String": StabilityClass.STALE.name}

Status = tuple[str, DiagnosticLevel, str, str, Mapping[str, str]]  # monitor.diagnostic_statuses' rows
# (value, stamp) -> message; ``stamp`` is called only by the message types that carry a header
Builder = Callable[[Any, Callable[[], Time]], Any]


def message_class(msgtype: str) -> type:
    """The rclpy class of ``msgtype`` ("std_msgs/msg/Float64"); LookupError for a type the monitor's
    topics do not use."""
    if msgtype not in MESSAGE_TYPES:
        raise LookupError(msgtype)
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def float64(value: float) -> Float64:
    return Float64(data=value)


def string(value: str) -> String:
    return String(data=value)


def float64_multi_array(value: ModesValue) -> Float64MultiArray:
    """``ModesValue`` -> Float64MultiArray: one dimension per (label, size, stride), outermost first."""
    return Float64MultiArray(data=value.data, layout=MultiArrayLayout(
        dim=[MultiArrayDimension(label=label, size=size, stride=stride) for label, size, stride in value.dims],
        data_offset=0))


def diagnostic_status(name: str, level: DiagnosticLevel, message: str, hardware_id: str,
                      values: Mapping[str, str]) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([int(level)]), name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def diagnostic_array(statuses: Iterable[Status], stamp: Time) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [diagnostic_status(*st) for st in statuses]
    return msg


def cleared_values(values: Mapping[str, str]) -> dict[str, str]:
    """Key-values of a status that is no longer current: every number becomes "nan" (text stays)."""
    def numeric(v: str) -> bool:
        try:
            float(v)
            return True
        except (TypeError, ValueError):
            return False
    return {k: ("nan" if numeric(v) else v) for k, v in values.items()}


_BUILDERS: Mapping[str, Builder] = {
    "std_msgs/msg/Float64": lambda value, stamp: Float64(data=value),
    "std_msgs/msg/String": lambda value, stamp: String(data=value),
    "std_msgs/msg/Float64MultiArray": lambda value, stamp: float64_multi_array(value),
    DIAGNOSTIC_ARRAY: lambda statuses, stamp: diagnostic_array(statuses, stamp()),
}


def builder(msgtype: str) -> Builder:
    """The builder of an output's message type: ``builder(ch.msgtype)(ch.value(result, ctx), stamp)``."""
    return _BUILDERS[msgtype]


# every output's message type has a builder
assert {ch.msgtype for ch in OUTPUTS} <= set(_BUILDERS), "an OutputChannel's msgtype without a builder"
