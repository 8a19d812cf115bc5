"""The road grade from the IMU (ROS-free), for a truck with no grade topic (``input.grade_source: imu``).

An accelerometer fixed to the frame measures the specific force f = a - g (docs/model.md §9 "IMU"). Along the
frame's x axis (base_link, after the mount rotation ``imu.*``), on a road of grade beta while the truck
accelerates at dV/dt:  f_x = g sin(beta) + dV/dt  (plus the pitch and bounce oscillation, which averages out).
That apparent tilt is also what an attitude filter's pitch converges on in a vehicle, and it is wrong by the
acceleration: so the grade is  beta = asin((f_x - dV/dt) / g),  with dV/dt the slope of the speed readings.

``ImuGrade`` takes the speed readings and the IMU samples as they arrive; every ``BLOCK_S`` of IMU time it emits
one grade sample (the mean f_x over the last ``AVERAGE_S``, the speed slope over the last ``SLOPE_S``), which the caller feeds to the
grade input's Kalman filter like a reading from a grade topic. The node and the replay both use it, in receive
order, so they agree.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from ..model.truck import GRAVITY_MPS2
from .imu_frame import MountRotation

__all__ = ["ImuGrade", "GradeSample", "BLOCK_S", "AVERAGE_S", "SLOPE_S"]

BLOCK_S = 0.5  # one grade sample per this much IMU time (2 Hz into the grade filter) ...
AVERAGE_S = 2.0  # ... each the mean f_x over this much (2-3 cycles of the 1-1.5 Hz bounce and pitch: they average out)
SLOPE_S = 1.0  # dV/dt: least-squares slope of the speed readings over this much time


@dataclass(frozen=True, slots=True)
class GradeSample:
    stamp_s: float  # the IMU stamp it was formed at (the end of its AVERAGE_S)
    grade_rad: float  # positive uphill; NaN when |f_x - dV/dt| > g (garbage: the grade filter rejects and counts it)


class ImuGrade:
    """Grade samples from the IMU's longitudinal specific force, corrected for the speed's rate (module docstring)."""

    def __init__(self, mount_rotation_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> None:
        self.mount = MountRotation(mount_rotation_xyzw)
        self._speed: deque[tuple[float, float]] = deque()  # (stamp s, speed m/s) over the last SLOPE_S
        self._recent: deque[tuple[float, float]] = deque()  # (stamp, f_x base_link) over the last AVERAGE_S
        self._last_emit: float | None = None

    def feed_speed(self, stamp_s: float, speed_mps: float) -> None:
        """A speed reading (m/s); non-finite ones are ignored (the speed filter counts them)."""
        if not (math.isfinite(stamp_s) and math.isfinite(speed_mps)):
            return
        if self._speed and stamp_s < self._speed[-1][0]:  # the clock went back: start again
            self._speed.clear()
        self._speed.append((stamp_s, speed_mps))
        while self._speed and self._speed[0][0] < stamp_s - SLOPE_S:
            self._speed.popleft()

    def acceleration_mps2(self) -> float:
        """dV/dt: the least-squares slope of the speed readings of the last SLOPE_S (NaN with fewer than 2)."""
        if len(self._speed) < 2:
            return math.nan
        t, v = np.array(self._speed).T
        dt = t - t.mean()
        denom = float(dt @ dt)
        return float(dt @ (v - v.mean()) / denom) if denom > 0.0 else math.nan

    def feed_imu(self, stamp_s: float, accel_mps2: Sequence[float]) -> GradeSample | None:
        """An IMU sample's specific force (IMU frame, m/s^2); a grade sample when a block is complete. Non-finite
        or out-of-order samples are skipped (the observed-modes tracker counts them)."""
        a = np.asarray(accel_mps2, dtype=np.float64)
        if not (math.isfinite(stamp_s) and np.all(np.isfinite(a))):
            return None
        return self.feed_forward_force(stamp_s, float(self.mount.component(0, a)))

    def feed_forward_force(self, stamp_s: float, f_x_mps2: float) -> GradeSample | None:
        """``feed_imu`` with the specific force already along base_link x (the replay rotates a whole bag at once:
        ``mount.component(0, accel)``, the same numbers)."""
        if not (math.isfinite(stamp_s) and math.isfinite(f_x_mps2)) or (self._recent and stamp_s <= self._recent[-1][0]):
            return None
        if self._recent and stamp_s - self._recent[-1][0] > AVERAGE_S:  # a gap: start again
            self._recent.clear()
            self._last_emit = None
        self._recent.append((stamp_s, f_x_mps2))
        while self._recent[0][0] <= stamp_s - AVERAGE_S:
            self._recent.popleft()
        if self._last_emit is None:
            self._last_emit = stamp_s
        if stamp_s - self._last_emit < BLOCK_S:
            return None
        self._last_emit = stamp_s
        return self._emit(stamp_s)

    def _emit(self, stamp_s: float) -> GradeSample | None:
        fx = np.fromiter((f for _, f in self._recent), dtype=np.float64, count=len(self._recent))
        accel = self.acceleration_mps2()
        if not math.isfinite(accel):  # no speed yet: no grade (not a rejected reading)
            return None
        s = (float(fx.mean()) - accel) / GRAVITY_MPS2
        grade = math.asin(s) if abs(s) <= 1.0 else math.nan  # NaN (|f_x - a| > g): the grade filter rejects it
        return GradeSample(stamp_s, grade)
