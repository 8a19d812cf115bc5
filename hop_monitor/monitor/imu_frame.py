"""The IMU's mount (ROS-free): readings from the IMU's frame into base_link (REP 103: x forward, y left, z up),
one implementation for the observed modes and the grade from the IMU, per message (the node) and per bag (the
replay) alike.

``MountRotation.component(row, v)`` is row ``row`` of R v, with R the base_link <- imu rotation of the mount
(``imu.roll_rad``/``pitch_rad``/``yaw_rad``, fixed axes x, y, z as tf2's setRPY and a URDF joint). One reading
``v`` (3,) or many (n, 3) go through the same operations in the same order, so the node's per-message values and
the replay's columns agree to the bit; an identity mount is skipped.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = ["MountRotation", "rpy_to_xyzw"]


def rpy_to_xyzw(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """The mount's rotation as a quaternion (x, y, z, w), from roll, pitch, yaw about fixed axes x, y, z."""
    return tuple(float(x) for x in Rotation.from_euler("xyz", (roll_rad, pitch_rad, yaw_rad)).as_quat())


class MountRotation:
    """base_link <- imu for the IMU's readings (module docstring)."""

    def __init__(self, rotation_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> None:
        m = Rotation.from_quat(rotation_xyzw).as_matrix()
        self.matrix: NDArray[np.float64] | None = None if np.allclose(m, np.eye(3), rtol=0.0, atol=1e-15) else m

    def component(self, row: int, v: ArrayLike) -> NDArray[np.float64] | np.float64:
        """Row ``row`` (0 x, 1 y, 2 z) of the reading(s) ``v`` (..., 3) in base_link."""
        v = np.asarray(v, dtype=np.float64)
        r = self.matrix
        if r is None:
            return v[..., row]
        return r[row, 0] * v[..., 0] + r[row, 1] * v[..., 1] + r[row, 2] * v[..., 2]
