"""What a frame-mounted IMU measures on the simulated truck (docs/model.md §9 "IMU").

Frames (ROS REP 103 / REP 105): base_link is the body frame, x forward, y left, z up; its origin is
the CG unless ``ImuMount.cg_in_base_link_m`` says where the CG is. The IMU frame is the fixed
base_link -> imu transform of ``ImuMount`` (translation + rotation). A rotation about +y is nose
DOWN, so the model's theta (nose up) is minus REP 103 pitch, and a truck climbing a grade beta has
REP 103 pitch -(beta + theta) in the world (x along the heading, z up).

Kinematics (small angles, as the linear model): a point P at x_P forward of and z_P above the CG
moves up by -z + x_P theta and forward by x - z_P theta, so its acceleration along the road is
a_fwd = dV/dt + x'' - z_P theta'' and normal to it a_up = -z'' + x_P theta''. (The y offset does not
matter in the pitch plane; centripetal terms are second order and dropped.) The accelerometer
measures specific force f = a - g_vec (gravity included): in the world f = R_y(-beta) (a_fwd, 0, a_up)
+ (0, 0, g), then rotated into base_link (pitch -(beta + theta)) and into the IMU. At rest on a climb
beta: f_x = +g sin beta, f_z = +g cos beta. The gyro measures (0, -theta', 0) in base_link, rotated
into the IMU. Orientation: world -> imu as a quaternion (x, y, z, w), heading along world x.
Each channel gets a bias and white Gaussian noise from a seeded ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..model.truck import GRAVITY_MPS2
from .response import Response

__all__ = ["ImuMount", "ImuNoise", "ImuRecord", "imu_measurement", "IMU_COLUMNS"]


def _vec3(value, name: str) -> NDArray[np.float64]:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{name}: expected 3 finite numbers, got {value!r}")
    return v


@dataclass(frozen=True, slots=True)
class ImuMount:
    """The base_link -> imu transform: the IMU's origin in base_link (m) and its rotation (x, y, z, w)."""

    translation_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    rotation_xyzw: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    cg_in_base_link_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))  # base_link -> CG

    def __post_init__(self) -> None:
        object.__setattr__(self, "translation_m", _vec3(self.translation_m, "IMU translation"))
        object.__setattr__(self, "cg_in_base_link_m", _vec3(self.cg_in_base_link_m, "CG position in base_link"))
        q = np.asarray(self.rotation_xyzw, dtype=np.float64).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not abs(np.linalg.norm(q) - 1.0) < 1e-6:
            raise ConfigError(f"IMU rotation: expected a unit quaternion (x, y, z, w), got {self.rotation_xyzw!r}")
        object.__setattr__(self, "rotation_xyzw", q / np.linalg.norm(q))

    @classmethod
    def from_rpy(cls, translation_m=(0.0, 0.0, 0.0), roll_rad: float = 0.0, pitch_rad: float = 0.0,
                 yaw_rad: float = 0.0, cg_in_base_link_m=(0.0, 0.0, 0.0)) -> "ImuMount":
        """From roll, pitch, yaw (rad, fixed axes x, y, z: as tf2's setRPY and a URDF joint's rpy)."""
        rpy = _vec3((roll_rad, pitch_rad, yaw_rad), "IMU roll, pitch, yaw")
        return cls(translation_m=translation_m, rotation_xyzw=Rotation.from_euler("xyz", rpy).as_quat(),
                   cg_in_base_link_m=cg_in_base_link_m)

    @property
    def rotation(self) -> Rotation:
        return Rotation.from_quat(self.rotation_xyzw)

    @property
    def lever_arm_m(self) -> NDArray[np.float64]:
        """The IMU's position relative to the CG, base_link axes (x forward, y left, z up)."""
        return self.translation_m - self.cg_in_base_link_m


@dataclass(frozen=True, slots=True)
class ImuNoise:
    """Per channel (IMU axes x, y, z): white-noise standard deviation and constant bias."""

    accel_std_mps2: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    accel_bias_mps2: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    gyro_std_rad_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    gyro_bias_rad_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    orientation_std_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))  # small rotation noise

    def __post_init__(self) -> None:
        for name in ("accel_std_mps2", "accel_bias_mps2", "gyro_std_rad_s", "gyro_bias_rad_s", "orientation_std_rad"):
            v = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), (3,)).copy()
            object.__setattr__(self, name, _vec3(v, name))
            if "_std_" in name and np.any(v < 0):
                raise ConfigError(f"{name} = {v.tolist()}: a standard deviation cannot be negative")


IMU_COLUMNS = ("accel_x_mps2", "accel_y_mps2", "accel_z_mps2", "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s",
               "orientation_x", "orientation_y", "orientation_z", "orientation_w")


@dataclass(frozen=True, slots=True)
class ImuRecord:
    """What the IMU reports (sensor_msgs/Imu's content): specific force and angular velocity in the IMU frame,
    orientation world -> imu."""

    t_s: NDArray[np.float64]
    accel_x_mps2: NDArray[np.float64]  # specific force, gravity included
    accel_y_mps2: NDArray[np.float64]
    accel_z_mps2: NDArray[np.float64]
    gyro_x_rad_s: NDArray[np.float64]
    gyro_y_rad_s: NDArray[np.float64]
    gyro_z_rad_s: NDArray[np.float64]
    orientation_xyzw: NDArray[np.float64]  # (N, 4), w >= 0

    @property
    def accel_mps2(self) -> NDArray[np.float64]:
        return np.column_stack([self.accel_x_mps2, self.accel_y_mps2, self.accel_z_mps2])

    @property
    def gyro_rad_s(self) -> NDArray[np.float64]:
        return np.column_stack([self.gyro_x_rad_s, self.gyro_y_rad_s, self.gyro_z_rad_s])

    def columns(self) -> dict[str, NDArray[np.float64]]:
        """``IMU_COLUMNS`` -> values (for a CSV)."""
        return dict(zip(IMU_COLUMNS, (*self.accel_mps2.T, *self.gyro_rad_s.T, *self.orientation_xyzw.T)))


def imu_measurement(response: Response, mount: ImuMount = ImuMount(), noise: ImuNoise = ImuNoise(),
                    rng: np.random.Generator | int | None = 0) -> ImuRecord:
    """The IMU's readings along ``response`` (module docstring: kinematics, frames, signs)."""
    x_p, _, z_p = mount.lever_arm_m
    beta = response.grade_rad
    a_fwd = response.accel_mps2 + response.x_accel_mps2 - z_p * response.theta_accel_rad_s2
    a_up = -response.z_accel_mps2 + x_p * response.theta_accel_rad_s2
    zero = np.zeros_like(a_fwd)
    road_to_world = Rotation.from_euler("y", -beta)
    f_world = road_to_world.apply(np.column_stack([a_fwd, zero, a_up])) + np.array([0.0, 0.0, GRAVITY_MPS2])
    world_to_base = Rotation.from_euler("y", -(beta + response.theta_rad)[:, None])  # REP 103 pitch = -(beta + theta)
    world_to_imu = world_to_base * mount.rotation
    accel = world_to_imu.inv().apply(f_world)
    gyro = mount.rotation.inv().apply(np.column_stack([zero, -response.theta_rate_rad_s, zero]))
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = a_fwd.size
    accel = accel + noise.accel_bias_mps2 + gen.standard_normal((n, 3)) * noise.accel_std_mps2
    gyro = gyro + noise.gyro_bias_rad_s + gen.standard_normal((n, 3)) * noise.gyro_std_rad_s
    if np.any(noise.orientation_std_rad):
        world_to_imu = world_to_imu * Rotation.from_rotvec(gen.standard_normal((n, 3)) * noise.orientation_std_rad)
    q = world_to_imu.as_quat()
    q = np.where(q[:, 3:4] < 0.0, -q, q)  # one of the two equal quaternions: w >= 0
    return ImuRecord(t_s=response.t_s, accel_x_mps2=accel[:, 0], accel_y_mps2=accel[:, 1], accel_z_mps2=accel[:, 2],
                     gyro_x_rad_s=gyro[:, 0], gyro_y_rad_s=gyro[:, 1], gyro_z_rad_s=gyro[:, 2], orientation_xyzw=q)
