"""The messages bags hold, serialised for rosbags' Jazzy typestore (no ROS imports): one builder per
message type, from the value an ``OutputChannel`` (or an input's first form) carries; sensor_msgs/Imu
(``monitor.IMU_INPUT``) from an ``ImuFields``, or a whole series at once (``imu_series``).

A builder takes ``(value, stamp_ns)`` and returns the CDR bytes; ``stamp_ns`` (bag time, ns) fills the
header of stamped types and is ignored by the others. ``builder(msgtype)`` finds the one for a type.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore

from ..monitor import ModesValue

__all__ = ["TYPESTORE", "Builder", "float64", "string", "float64_multi_array", "diagnostic_array", "time_msg",
           "ImuCovariances", "ImuFields", "imu", "imu_series", "IMU_FRAME_ID", "BUILDERS", "builder"]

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


IMU_FRAME_ID = "imu_link"  # the frame the synthetic IMU reports in (REP 145: the sensor's own frame)


@dataclass(frozen=True, slots=True)
class ImuCovariances:
    """sensor_msgs/Imu's three covariances, row-major 3x3 about the IMU's x, y, z (REP 145: the measurement
    noise's; -1 in element 0 where that quantity is not reported)."""

    orientation: Sequence[float]  # rad^2
    angular_velocity: Sequence[float]  # (rad/s)^2
    linear_acceleration: Sequence[float]  # (m/s^2)^2

    @classmethod
    def diagonal(cls, orientation_rad2, angular_velocity_rad2_s2, linear_acceleration_mps2_sq) -> "ImuCovariances":
        """Per-axis variances (3 each) on the diagonals: what a datasheet's noise figures give."""
        diag = lambda v: np.diag(np.broadcast_to(np.asarray(v, dtype=np.float64), (3,))).reshape(9).tolist()  # noqa: E731
        return cls(diag(orientation_rad2), diag(angular_velocity_rad2_s2), diag(linear_acceleration_mps2_sq))


@dataclass(frozen=True, slots=True)
class ImuFields:
    """One sensor_msgs/Imu's content, in the IMU's frame ``frame_id``."""

    orientation_xyzw: Sequence[float]  # world -> imu
    angular_velocity_rad_s: Sequence[float]
    linear_acceleration_mps2: Sequence[float]  # specific force, gravity included
    covariances: ImuCovariances
    frame_id: str = IMU_FRAME_ID


def _imu_layout(frame_id: str) -> np.dtype:
    """sensor_msgs/Imu's CDR body after the encapsulation header: header.stamp (int32 sec, uint32 nanosec),
    frame_id (uint32 length with the NUL, bytes), then 37 float64 aligned to 8 (alignment counts from the
    body's start): orientation (4), its covariance (9), angular_velocity (3), its covariance, linear_acceleration
    (3), its covariance. Every message with a frame_id of that length has this fixed layout."""
    name = len(frame_id.encode()) + 1
    start = -(-(12 + name) // 8) * 8
    return np.dtype({"names": ["sec", "nanosec", "name_len", "name", "values"],
                     "formats": ["<i4", "<u4", "<u4", f"S{name}", ("<f8", (37,))],
                     "offsets": [0, 4, 8, 12, start], "itemsize": start + 37 * 8})


def imu_series(stamp_ns: NDArray[np.int64], orientation_xyzw: NDArray[np.float64],
               angular_velocity_rad_s: NDArray[np.float64], linear_acceleration_mps2: NDArray[np.float64],
               covariances: ImuCovariances, frame_id: str = IMU_FRAME_ID) -> list[bytes]:
    """The CDR bytes of n sensor_msgs/Imu at once: stamped ``stamp_ns`` (n,), values (n, 4), (n, 3), (n, 3), the
    same covariances in each. The very bytes ``TYPESTORE.serialize_cdr`` writes (test/test_synth_imu.py)."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    n = stamp_ns.size
    dt = _imu_layout(frame_id)
    arr = np.zeros(n, dtype=dt)
    arr["sec"], arr["nanosec"] = stamp_ns // 10**9, stamp_ns % 10**9
    arr["name_len"] = dt["name"].itemsize
    arr["name"] = frame_id.encode()
    cov = lambda c: np.broadcast_to(np.asarray(c, dtype=np.float64).reshape(9), (n, 9))  # noqa: E731
    arr["values"] = np.concatenate([np.asarray(orientation_xyzw, dtype=np.float64).reshape(n, 4),
                                    cov(covariances.orientation),
                                    np.asarray(angular_velocity_rad_s, dtype=np.float64).reshape(n, 3),
                                    cov(covariances.angular_velocity),
                                    np.asarray(linear_acceleration_mps2, dtype=np.float64).reshape(n, 3),
                                    cov(covariances.linear_acceleration)], axis=1)
    body, size = arr.tobytes(), dt.itemsize
    return [_CDR_LE_HEADER + body[i * size:(i + 1) * size] for i in range(n)]


def imu(value: ImuFields, stamp_ns: int) -> bytes:
    """sensor_msgs/Imu stamped ``stamp_ns``."""
    return imu_series(np.array([stamp_ns]), np.asarray(value.orientation_xyzw), np.asarray(value.angular_velocity_rad_s),
                      np.asarray(value.linear_acceleration_mps2), value.covariances, value.frame_id)[0]


BUILDERS: Mapping[str, Builder] = {
    "std_msgs/msg/Float64": float64,
    "std_msgs/msg/String": string,
    "std_msgs/msg/Float64MultiArray": float64_multi_array,
    "diagnostic_msgs/msg/DiagnosticArray": diagnostic_array,
    "sensor_msgs/msg/Imu": imu,
}


def builder(msgtype: str) -> Builder:
    """The builder of ``msgtype`` (a channel of a new message type needs one in ``BUILDERS``)."""
    try:
        return BUILDERS[msgtype]
    except KeyError:
        raise KeyError(f"no message builder for {msgtype} (add one to hop_monitor/bags/messages.py)") from None
