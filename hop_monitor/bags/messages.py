"""The messages bags hold, serialised for rosbags' Jazzy typestore (no ROS imports): one builder per
message type, from the value an ``OutputChannel`` (or an input's first form) carries.

A builder takes ``(value, stamp_ns)`` and returns the CDR bytes; ``stamp_ns`` (bag time, ns) fills the
header of stamped types and is ignored by the others. ``builder(msgtype)`` finds the one for a type.
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from rosbags.typesys import Stores, get_typestore

from ..monitor import ModesValue

__all__ = ["TYPESTORE", "Builder", "float64", "string", "float64_multi_array", "diagnostic_array", "time_msg",
           "BUILDERS", "builder"]

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_T = TYPESTORE.types
_serialize = TYPESTORE.serialize_cdr

Builder = Callable[[Any, int], bytes]  # (value, stamp_ns) -> CDR bytes

# CDR of std_msgs/Float64: the little-endian encapsulation header (00 01 00 00), then the float64 (aligned,
# no padding): what TYPESTORE.serialize_cdr writes, 12 bytes (bags.inputs reads it back the same way)
_CDR_LE_HEADER = b"\x00\x01\x00\x00"
_pack_f64 = struct.Struct("<d").pack


def float64(value: float, stamp_ns: int = 0) -> bytes:
    """std_msgs/Float64."""
    return _CDR_LE_HEADER + _pack_f64(float(value))


def string(value: str, stamp_ns: int = 0) -> bytes:
    """std_msgs/String."""
    return _serialize(_T["std_msgs/msg/String"](data=value), "std_msgs/msg/String")


def float64_multi_array(value: ModesValue, stamp_ns: int = 0) -> bytes:
    """std_msgs/Float64MultiArray: ``value.dims`` (label, size, stride) outermost first, data row-major."""
    MAD = _T["std_msgs/msg/MultiArrayDimension"]
    layout = _T["std_msgs/msg/MultiArrayLayout"](dim=[MAD(label=label, size=size, stride=stride)
                                                      for label, size, stride in value.dims], data_offset=0)
    return _serialize(_T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.array(value.data, dtype=np.float64)),
                      "std_msgs/msg/Float64MultiArray")


def time_msg(t_ns: int):
    """builtin_interfaces/Time of a time in ns."""
    return _T["builtin_interfaces/msg/Time"](sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9))


def diagnostic_array(value: Sequence[tuple[str, int, str, str, Mapping[str, Any]]], stamp_ns: int) -> bytes:
    """diagnostic_msgs/DiagnosticArray stamped ``stamp_ns``, from ``monitor.diagnostic_statuses``' (name, level,
    message, hardware_id, key-values) tuples; values as strings."""
    Status, KeyValue = _T["diagnostic_msgs/msg/DiagnosticStatus"], _T["diagnostic_msgs/msg/KeyValue"]
    status = [Status(level=int(level), name=name, message=message, hardware_id=hardware_id,
                     values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
              for name, level, message, hardware_id, values in value]
    header = _T["std_msgs/msg/Header"](stamp=time_msg(stamp_ns), frame_id="")
    return _serialize(_T["diagnostic_msgs/msg/DiagnosticArray"](header=header, status=status),
                      "diagnostic_msgs/msg/DiagnosticArray")


BUILDERS: Mapping[str, Builder] = {
    "std_msgs/msg/Float64": float64,
    "std_msgs/msg/String": string,
    "std_msgs/msg/Float64MultiArray": float64_multi_array,
    "diagnostic_msgs/msg/DiagnosticArray": diagnostic_array,
}


def builder(msgtype: str) -> Builder:
    """The builder of ``msgtype`` (a channel of a new message type needs one in ``BUILDERS``)."""
    try:
        return BUILDERS[msgtype]
    except KeyError:
        raise KeyError(f"no message builder for {msgtype} (add one to hop_monitor/bags/messages.py)") from None
