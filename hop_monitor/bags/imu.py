"""Reading a bag's IMU (no ROS imports): ``monitor.IMU_INPUT`` (sensor_msgs/msg/Imu) as columns.

sensor_msgs/Imu is fixed-size after its header's frame_id, so the messages of one frame_id length share
their field offsets: they are decoded together with numpy from the CDR bytes (little-endian, the only
encoding rosbag2 writes), not one by one (``test_bag_imu`` checks it against rosbags' own deserializer).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import BagError
from ..monitor import IMU_INPUT, INPUT_NAMES, ImuGrade
from .inputs import InputMessages
from .storage import open_reader

__all__ = ["ImuMessages", "read_imu", "decode_imu", "with_imu_grade", "IMU_TOPIC"]

IMU_TOPIC = "/" + IMU_INPUT.topic  # in a bag of a monitor in the root namespace


@dataclass(frozen=True, slots=True)
class ImuMessages:
    """A bag's IMU messages in receive order."""

    topic: str
    receive_ns: np.ndarray  # (n,) int64 bag timestamps
    stamp_s: np.ndarray  # (n,) header.stamp (s); the receive time where the stamp is zero
    accel_mps2: np.ndarray  # (n, 3) linear_acceleration, IMU frame (specific force, gravity included)
    gyro_rad_s: np.ndarray  # (n, 3) angular_velocity, IMU frame
    orientation_xyzw: np.ndarray  # (n, 4)

    def __len__(self) -> int:
        return int(self.receive_ns.size)


def _align(offset: int, size: int) -> int:
    """CDR alignment is relative to the end of the 4-byte encapsulation header."""
    rel = offset - 4
    return 4 + (rel + size - 1) // size * size


def decode_imu(raws: list[bytes]) -> tuple[np.ndarray, ...]:
    """(stamp_s, orientation (n,4), angular_velocity (n,3), linear_acceleration (n,3)) of CDR-encoded
    sensor_msgs/msg/Imu messages (module docstring)."""
    n = len(raws)
    stamp, quat = np.zeros(n), np.zeros((n, 4))
    gyro, accel = np.zeros((n, 3)), np.zeros((n, 3))
    if n == 0:
        return stamp, quat, gyro, accel
    lengths = np.array([len(r) for r in raws])
    heads = np.frombuffer(b"".join(r[:16] for r in raws), dtype=np.uint8).reshape(n, 16)
    if np.any(heads[:, 1] != 1):
        raise ValueError("not little-endian CDR")
    name_len = heads[:, 12:16].copy().view("<u4")[:, 0]
    for size in np.unique(name_len):
        sel = np.flatnonzero(name_len == size)
        start = _align(16 + int(size), 8)  # orientation: first double after frame_id
        total = start + (4 + 9 + 3 + 9 + 3 + 9) * 8
        if np.any(lengths[sel] < total):
            raise ValueError("message shorter than a sensor_msgs/Imu")
        block = np.frombuffer(b"".join(raws[i][:total] for i in sel), dtype=np.uint8).reshape(sel.size, total)
        sec = block[:, 4:8].copy().view("<i4")[:, 0]
        nsec = block[:, 8:12].copy().view("<u4")[:, 0]
        doubles = block[:, start:total].copy().view("<f8")
        stamp[sel] = sec + nsec * 1e-9
        quat[sel] = doubles[:, 0:4]
        gyro[sel] = doubles[:, 13:16]
        accel[sel] = doubles[:, 25:28]
    return stamp, quat, gyro, accel


def read_imu(path: str | Path, topic: str = IMU_TOPIC) -> ImuMessages | None:
    """The bag's IMU on ``topic``, or None if the bag has no such topic. A topic of another type, or a message
    that does not decode: ``BagError`` naming it."""
    reader = open_reader(Path(path))
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            return None
        if any(c.msgtype != IMU_INPUT.msgtype for c in conns):
            raise BagError(f"{path}: topic {topic} has type {conns[0].msgtype}, expected {IMU_INPUT.msgtype}")
        seen = []
        try:
            seen.extend((t, raw) for _, t, raw in reader.messages(connections=conns))
        except Exception as exc:
            raise BagError(f"{path}: bag is truncated or corrupt after {len(seen)} IMU messages "
                           f"({type(exc).__name__})") from None
    finally:
        reader.close()
    receive = np.array([t for t, _ in seen], dtype=np.int64)
    try:
        stamp, quat, gyro, accel = decode_imu([raw for _, raw in seen])
    except Exception as exc:
        raise BagError(f"{path}: topic {topic}: a message does not decode as {IMU_INPUT.msgtype} ({exc})") from None
    stamp = np.where(stamp > 0.0, stamp, receive * 1e-9)
    order = np.argsort(receive, kind="stable")
    return ImuMessages(topic, receive[order], stamp[order], accel[order], gyro[order], quat[order])


def with_imu_grade(msgs: InputMessages, imu: ImuMessages, mount_rotation_xyzw) -> InputMessages:
    """``msgs`` with the grade samples ``monitor.ImuGrade`` forms from the IMU and the speed readings
    (``input.grade_source: imu``), merged in receive order as the node receives them (speed before IMU at equal
    times). A derived sample has connection -1 and no raw bytes: the results bag records no message for it."""
    speed_i, grade_i = INPUT_NAMES.index("speed"), INPUT_NAMES.index("grade")
    est = ImuGrade(mount_rotation_xyzw)
    fx = est.mount.component(0, imu.accel_mps2)  # the whole bag at once, as the node rotates each message
    is_speed = msgs.which == speed_i
    sp_recv, sp_stamp = msgs.receive_ns[is_speed], msgs.stamp_s[is_speed]
    sp_stamp = np.where(np.isnan(sp_stamp), sp_recv * 1e-9, sp_stamp)
    sp_value = msgs.value_si[is_speed]
    # every speed reading and IMU sample in receive order (speed first at a tie)
    recv = np.concatenate([sp_recv, imu.receive_ns])
    kind = np.concatenate([np.zeros(sp_recv.size, np.int8), np.ones(len(imu), np.int8)])
    order = np.lexsort((kind, recv))
    n_sp = sp_recv.size
    out_recv, out_stamp, out_value = [], [], []
    for k in order.tolist():
        if k < n_sp:
            est.feed_speed(float(sp_stamp[k]), float(sp_value[k]))
        else:
            j = k - n_sp
            g = est.feed_forward_force(float(imu.stamp_s[j]), float(fx[j]))
            if g is not None:
                out_recv.append(int(imu.receive_ns[j]))
                out_stamp.append(g.stamp_s)
                out_value.append(g.grade_rad)
    n = len(out_recv)
    receive = np.concatenate([msgs.receive_ns, np.array(out_recv, dtype=np.int64)])
    by_time = np.argsort(receive, kind="stable")
    cat = lambda a, b: np.concatenate([a, b])[by_time]  # noqa: E731
    raw = msgs.raw + [b""] * n
    return InputMessages(cat(msgs.which, np.full(n, grade_i, dtype=np.int64)), receive[by_time],
                         cat(msgs.stamp_s, np.array(out_stamp)), cat(msgs.value_si, np.array(out_value)),
                         cat(msgs.connection, np.full(n, -1, dtype=np.int64)), msgs.topics,
                         [raw[i] for i in by_time.tolist()])
