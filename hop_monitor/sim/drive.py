"""The frame IMU along a drive whose speed, grade and payload change with time (docs/model.md §9 "Scenario drive").

The 3-DOF response about the operating point *at each instant*, as short segments (``DriveSettings.segment_s``,
0.5 s): each segment has the model at its own operating point (``response.truck_model`` at the segment's mean
speed, grade, payload and acceleration), and the state (z, theta, z', theta', x': the deviation from that
point's equilibrium) is carried across segment boundaries (the frozen-coefficient approximation: the
operating point moves slowly next to the body modes, ~1-3 Hz).

**Road.** One ISO 8608 profile of the drive's road class, seeded, along the distance travelled
s(t) = integral of V dt, sampled every ``road_step_m``; the front axle is at s(t), the rear at s(t) - L, so a
speed change stretches the road in time as it should and the rear sees the front's road L / V later at any
speed. du/dt = V du/ds. The profile's band stops at ``rate_hz / 4`` at the drive's top speed (and at the
ISO band's 10 cycles/m): the road input is linear between samples (as in ``response.simulate``), and
wavelengths shorter than that are below the tyre's contact patch at those speeds anyway.

**Standstill and crawl.** Below ``crawl_speed_mps`` no road moves under the truck: it sits on its tyres
(``response.passive_model`` on the grade at that payload, zero road), so what was left of the motion decays
and the IMU reads gravity rotated by the grade, plus bias and noise. Where the moving truck's operating point
is infeasible for the model (``blocking_flags``), the passive truck rides the road instead.

**Lift-off.** Each segment is first solved linearly: the exact first-order-hold discretisation that
``response.simulate`` uses (``scipy.signal.lsim``), computed once per operating point with a plain numpy
matrix exponential (scipy's ``expm`` on a 13x13 matrix costs ~1 ms under a multi-threaded OpenBLAS, numpy's
products ~1 us: a scenario has hundreds of segments); where a tyre force of that
trial drops below ``lift_off_guard`` x its static load, the segment is solved again with the clipped tyre
forces (``simulate(..., lift_off=True)``): an unstable truck grows until a tyre leaves the ground and then
hops in its bounded limit cycle. The clipped equations differ from the linear ones only at second order in
the amplitude before a tyre lifts, so the switch at the guard is continuous to that order.

**IMU.** ``imu.imu_measurement`` on the whole drive, with each sample's own grade and dV/dt (so the gravity
direction follows the grade smoothly rather than per segment), seeded from its own stream, then quantised
as a 16-bit MEMS IMU (``ImuQuantisation``). The orientation is world -> imu (heading along world x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..model.operating_point import operating_point
from ..model.stability import ModelOptions
from ..model.truck import TruckDescription, VehicleParams
from .imu import ImuMount, ImuNoise, ImuRecord, imu_measurement
from .response import N_STATES, Response, TruckModel, passive_model, simulate, truck_model
from .road import DEFAULT_BAND_CPM, RoadInput, road_spectrum

__all__ = ["DriveTruth", "ImuQuantisation", "MEMS_NOISE", "DriveSettings", "DriveImu", "drive_imu",
           "IMU_RATE_HZ"]

IMU_RATE_HZ = 100.0

# A mid-range MEMS IMU at 100 Hz output (per channel, 1 sigma): accelerometer ~150 ug/sqrt(Hz) over a ~50 Hz
# band (~0.01 m/s^2), gyro ~0.005 deg/s/sqrt(Hz) (~0.035 deg/s = 6e-4 rad/s); turn-on biases of a few mg and
# ~0.05 deg/s; the fusion filter's orientation error ~0.05 deg per axis.
MEMS_NOISE = ImuNoise(accel_std_mps2=np.array([0.01, 0.01, 0.01]),
                      accel_bias_mps2=np.array([0.02, -0.015, 0.03]),
                      gyro_std_rad_s=np.array([6e-4, 6e-4, 6e-4]),
                      gyro_bias_rad_s=np.array([5e-4, -8e-4, 3e-4]),
                      orientation_std_rad=np.zeros(3))


@dataclass(frozen=True, slots=True)
class DriveTruth:
    """What the truck does, sampled on an increasing time grid (any rate; linear in between)."""

    t_s: NDArray[np.float64]
    speed_mps: NDArray[np.float64]  # ground speed, >= 0
    grade_rad: NDArray[np.float64]  # beta, positive uphill
    payload_kg: NDArray[np.float64]

    def __post_init__(self) -> None:
        arrays = [np.asarray(getattr(self, f), dtype=np.float64).reshape(-1)
                  for f in ("t_s", "speed_mps", "grade_rad", "payload_kg")]
        if len({a.size for a in arrays}) != 1 or arrays[0].size < 2:
            raise ConfigError("drive truth: t, speed, grade and payload need the same length, at least 2")
        if not all(np.all(np.isfinite(a)) for a in arrays) or not np.all(np.diff(arrays[0]) > 0):
            raise ConfigError("drive truth: values must be finite and the times increasing")
        if np.any(arrays[1] < 0.0) or np.any(arrays[3] < 0.0):
            raise ConfigError("drive truth: speed and payload cannot be negative")
        for name, a in zip(("t_s", "speed_mps", "grade_rad", "payload_kg"), arrays):
            object.__setattr__(self, name, a)


@dataclass(frozen=True, slots=True)
class ImuQuantisation:
    """A 16-bit MEMS IMU's output words. The LSBs are powers of two in SI units, so every quantised value is an
    exact float64 with a short mantissa (the bag's zstd chunks compress it): accelerometer 2^-8 m/s^2
    (3.9 mm/s^2, full scale +-128 m/s^2 = +-13 g), gyro 2^-13 rad/s (0.007 deg/s, +-4 rad/s = +-229 deg/s),
    orientation 2^-14 per quaternion component (as a BNO055's fusion output). Beyond full scale a channel
    saturates."""

    bits: int = 16
    accel_lsb_mps2: float = 2.0**-8
    gyro_lsb_rad_s: float = 2.0**-13
    orientation_lsb: float = 2.0**-14

    def _word(self, value: NDArray[np.float64], lsb: float) -> NDArray[np.float64]:
        top = 2 ** (self.bits - 1)
        return np.clip(np.round(value / lsb), -top, top - 1) * lsb

    @property
    def accel_full_scale_mps2(self) -> float:
        return 2 ** (self.bits - 1) * self.accel_lsb_mps2

    @property
    def gyro_full_scale_rad_s(self) -> float:
        return 2 ** (self.bits - 1) * self.gyro_lsb_rad_s

    def apply(self, rec: ImuRecord) -> ImuRecord:
        """The record as the IMU's words say it (quaternion components rounded: unit to ~1e-4)."""
        a, w = self._word(rec.accel_mps2, self.accel_lsb_mps2), self._word(rec.gyro_rad_s, self.gyro_lsb_rad_s)
        q = self._word(rec.orientation_xyzw, self.orientation_lsb)
        return ImuRecord(t_s=rec.t_s, accel_x_mps2=a[:, 0], accel_y_mps2=a[:, 1], accel_z_mps2=a[:, 2],
                         gyro_x_rad_s=w[:, 0], gyro_y_rad_s=w[:, 1], gyro_z_rad_s=w[:, 2], orientation_xyzw=q)


@dataclass(frozen=True, slots=True)
class DriveSettings:
    road_class: str = "C"
    rate_hz: float = IMU_RATE_HZ
    segment_s: float = 0.5  # one operating point per segment
    crawl_speed_mps: float = 0.5  # below it: no road input, the truck at rest on its tyres
    lift_off: bool = True
    lift_off_guard: float = 0.25  # a linear trial whose tyre force falls below this x static is redone clipped
    lift_off_rtol: float = 1e-4  # the clipped integration's relative tolerance (it steps <= 1 sample anyway)
    road_step_m: float = 0.05  # the profile's spatial sampling
    mount: ImuMount = field(default_factory=ImuMount)
    noise: ImuNoise = MEMS_NOISE
    quantisation: ImuQuantisation = field(default_factory=ImuQuantisation)


@dataclass(frozen=True, slots=True)
class DriveImu:
    """The drive's IMU (quantised) and the truth behind it, on the IMU's time grid."""

    imu: ImuRecord
    speed_mps: NDArray[np.float64]
    grade_rad: NDArray[np.float64]
    payload_kg: NDArray[np.float64]
    z_m: NDArray[np.float64]  # body bounce about each segment's equilibrium (down +)
    theta_rad: NDArray[np.float64]  # pitch (nose up +)
    tyre_force_front_n: NDArray[np.float64]
    tyre_force_rear_n: NDArray[np.float64]
    moving: NDArray[np.bool_]  # the road moves under the truck (speed >= crawl)
    clipped: NDArray[np.bool_]  # solved with the clipped (lift-off) equations
    road_class: str
    # REP 145: the measurement noise variances (white noise plus the quantisation's LSB^2 / 12), per IMU axis
    accel_variance_mps2_sq: NDArray[np.float64]
    gyro_variance_rad2_s2: NDArray[np.float64]
    orientation_variance_rad2: NDArray[np.float64]

    @property
    def airborne(self) -> NDArray[np.bool_]:
        """Either axle's tyres off the ground."""
        return (self.tyre_force_front_n <= 0.0) | (self.tyre_force_rear_n <= 0.0)


def _road_along(distance_m: NDArray[np.float64], speed_mps: NDArray[np.float64], wheelbase_m: float,
                settings: DriveSettings, rng: np.random.Generator) -> tuple[NDArray[np.float64], ...]:
    """u_f, u_r, du_f/dt, du_r/dt at the distances travelled (front at s, rear at s - L)."""
    step = settings.road_step_m
    v_max = float(np.max(speed_mps))
    upper = min(DEFAULT_BAND_CPM[1], 0.25 * settings.rate_hz / max(v_max, 1e-9))
    band = (DEFAULT_BAND_CPM[0], max(upper, 2.0 * DEFAULT_BAND_CPM[0]))
    start = -(wheelbase_m + 2.0 * step)  # grid point 0 is at s = start
    length = float(distance_m[-1]) - start + 2.0 * step
    spectrum, _ = road_spectrum(settings.road_class, length, step, rng, band)
    n = int(math.ceil(length / step)) + 1
    s_grid = start + np.arange(n) * step
    elevation = spectrum.on_grid(n, step, shift_m=-start)
    slope = spectrum.on_grid(n, step, shift_m=-start, derivative=True)
    rear_s = distance_m - wheelbase_m
    return (np.interp(distance_m, s_grid, elevation), np.interp(rear_s, s_grid, elevation),
            speed_mps * np.interp(distance_m, s_grid, slope), speed_mps * np.interp(rear_s, s_grid, slope))


def _expm(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """exp(m) by scaling and squaring a degree-16 Taylor series (||m / 2^s|| <= 1/4: error < 1e-22 relative)."""
    norm = float(np.max(np.sum(np.abs(m), axis=1)))
    s = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    x = m / 2.0**s
    result, term = np.eye(m.shape[0]), np.eye(m.shape[0])
    for k in range(1, 17):
        term = term @ x / k
        result = result + term
    for _ in range(s):
        result = result @ result
    return result


@dataclass(frozen=True, slots=True)
class _Hold:
    """The linear system's exact first-order-hold step: y[k+1] = Ad y[k] + B0 v[k] + B1 v[k+1] (lsim's interp=True)."""

    ad: NDArray[np.float64]
    b0: NDArray[np.float64]
    b1: NDArray[np.float64]

    @classmethod
    def of(cls, model: TruckModel, dt_s: float) -> "_Hold":
        a, b = model.state_matrix, model.input_matrix
        n, m = b.shape
        big = np.zeros((n + 2 * m, n + 2 * m))
        big[:n, :n], big[:n, n:n + m], big[n:n + m, n + m:] = a * dt_s, b * dt_s, np.eye(m)
        e = _expm(big)
        return cls(ad=e[:n, :n], b0=e[:n, n:n + m] - e[:n, n + m:], b1=e[:n, n + m:])

    def run(self, y0: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """States (k, 5) from y0 under inputs v (k, 4)."""
        y = np.empty((v.shape[0], y0.size))
        y[0] = y0
        drive = v @ self.b0.T
        drive[:-1] += v[1:] @ self.b1.T
        for k in range(v.shape[0] - 1):
            y[k + 1] = self.ad @ y[k] + drive[k]
        return y


class _Models:
    """The truck's linear system per operating point, each built once (plateaus of a scenario repeat them)."""

    def __init__(self, truck: TruckDescription, options: ModelOptions) -> None:
        self.truck, self.options = truck, options
        self._vp: dict[tuple[float, ...], VehicleParams] = {}
        self._models: dict[tuple, TruckModel] = {}
        self._holds: dict[int, _Hold] = {}

    def hold(self, model: TruckModel, dt_s: float) -> _Hold:
        key = id(model)  # every model lives in self._models as long as this
        if key not in self._holds:
            self._holds[key] = _Hold.of(model, dt_s)
        return self._holds[key]

    def vp(self, payload_kg: float, grade_rad: float, accel_mps2: float) -> VehicleParams:
        """The truck at that operating point: a load-table truck's tyre springs follow the static load
        (docs/model.md §11); a constant-stiffness truck is the same at every grade and acceleration."""
        key = (payload_kg, grade_rad, accel_mps2) if self.truck.tyre_stiffness_rules is not None else (payload_kg,)
        if key not in self._vp:
            self._vp[key] = self.truck.at_operating_point(payload_kg, grade_rad, accel_mps2)
        return self._vp[key]

    def at(self, speed_mps: float, grade_rad: float, payload_kg: float, accel_mps2: float,
           moving: bool) -> TruckModel:
        key = (speed_mps, grade_rad, payload_kg, accel_mps2) if moving else (0.0, grade_rad, payload_kg, 0.0)
        model = self._models.get(key)
        if model is None:
            vp = self.vp(payload_kg, grade_rad, key[3])  # standing: a_x 0
            model = None
            if moving:
                o = self.options
                op = operating_point(vp, speed_mps, grade_rad, accel_mps2, power_includes_slip=o.power_includes_slip,
                                     speed_kind=o.speed_kind)
                try:
                    model = truck_model(vp, op, full_pitch=o.full_pitch, blocking_flags=int(o.blocking_flags))
                except ConfigError:  # infeasible there: the tyres alone carry it over the road
                    model = None
            if model is None:
                model = passive_model(vp, grade_rad)
            self._models[key] = model
        return model


def _measure(t: NDArray[np.float64], y: NDArray[np.float64], dy: NDArray[np.float64], forces: NDArray[np.float64],
             grade: NDArray[np.float64], accel: NDArray[np.float64], per_segment: int, settings: DriveSettings,
             rng: np.random.Generator) -> ImuRecord:
    """``imu_measurement`` segment by segment at the segment's mean grade beta_s, with each sample's own dV/dt;
    the sample's grade deviation beta - beta_s is folded into the pitch, so the orientation and gravity's
    direction are the sample's own exactly (the body's acceleration, ~1 m/s^2, is then turned by that
    deviation too, < 0.005 rad on the scenarios' grade ramps: < 0.005 m/s^2, about one LSB)."""
    parts = []
    n = t.size
    for i0 in range(0, n, per_segment):
        sl = slice(i0, min(i0 + per_segment, n))
        beta_s = float(np.mean(grade[sl]))
        seg = Response(t_s=t[sl], z_m=y[sl, 0], theta_rad=y[sl, 1] + (grade[sl] - beta_s), z_rate_mps=y[sl, 2],
                       theta_rate_rad_s=y[sl, 3], x_rate_mps=y[sl, 4], z_accel_mps2=dy[sl, 0],
                       theta_accel_rad_s2=dy[sl, 1], x_accel_mps2=dy[sl, 2], tyre_force_front_n=forces[sl, 0],
                       tyre_force_rear_n=forces[sl, 1], road=None, lift_off=settings.lift_off,  # type: ignore[arg-type]
                       speed_mps=0.0, grade_rad=beta_s, accel_mps2=accel[sl])  # type: ignore[arg-type]
        parts.append(imu_measurement(seg, settings.mount, settings.noise, rng))
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return ImuRecord(t_s=t, accel_x_mps2=cat("accel_x_mps2"), accel_y_mps2=cat("accel_y_mps2"),
                     accel_z_mps2=cat("accel_z_mps2"), gyro_x_rad_s=cat("gyro_x_rad_s"),
                     gyro_y_rad_s=cat("gyro_y_rad_s"), gyro_z_rad_s=cat("gyro_z_rad_s"),
                     orientation_xyzw=np.concatenate([p.orientation_xyzw for p in parts]))


def drive_imu(truck: TruckDescription, truth: DriveTruth, settings: DriveSettings = DriveSettings(), *,
              seed: int | np.random.SeedSequence = 0,
              options: ModelOptions = ModelOptions(power_limit_infeasible=False)) -> DriveImu:
    """The IMU on ``truck`` along ``truth`` (module docstring), at ``settings.rate_hz`` from truth's first to last
    instant. ``seed`` seeds the road and the IMU noise (two streams of their own). ``options``: the model's
    switches (full pitch equation, power check, speed kind); the power check is advisory, as onboard."""
    if not (settings.rate_hz > 0.0 and math.isfinite(settings.rate_hz) and settings.segment_s > 0.0):
        raise ConfigError(f"IMU rate {settings.rate_hz:g} Hz and segment {settings.segment_s:g} s must be positive")
    n = int(math.floor((truth.t_s[-1] - truth.t_s[0]) * settings.rate_hz + 1e-9)) + 1
    t = truth.t_s[0] + np.arange(n) / settings.rate_hz
    speed, grade, payload = (np.interp(t, truth.t_s, x) for x in (truth.speed_mps, truth.grade_rad, truth.payload_kg))
    accel = np.gradient(speed, t)
    distance = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
    root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    road_rng, imu_rng = (np.random.default_rng(s) for s in root.spawn(2))
    wheelbase = float(truck.wheelbase_m)
    u = np.column_stack(_road_along(distance, speed, wheelbase, settings, road_rng))
    moving = speed >= settings.crawl_speed_mps
    u[~moving] = 0.0

    models = _Models(truck, options)
    y = np.zeros((n, N_STATES))
    dy = np.zeros((n, 3))
    forces = np.zeros((n, 2))
    clipped = np.zeros(n, dtype=bool)
    per_segment = max(1, int(round(settings.segment_s * settings.rate_hz)))
    state = np.zeros(N_STATES)
    for i0 in range(0, max(n - 1, 1), per_segment):
        i1 = min(i0 + per_segment, n - 1)  # the segment's samples i0..i1; i1 starts the next one
        sl = slice(i0, i1 + 1)
        seg_moving = bool(np.mean(speed[sl]) >= settings.crawl_speed_mps)
        model = models.at(float(np.mean(speed[sl])), float(np.mean(grade[sl])), float(np.mean(payload[sl])),
                          float(np.mean(accel[sl])), seg_moving)
        us = u[sl] if seg_moving else np.zeros((i1 - i0 + 1, 4))
        road = RoadInput(t_s=t[sl], front_m=us[:, 0], rear_m=us[:, 1], front_rate_mps=us[:, 2],
                         rear_rate_mps=us[:, 3], rear_delay_s=wheelbase / max(float(np.mean(speed[sl])), 1e-9),
                         description=f"ISO 8608 class {settings.road_class}")
        if not (seg_moving or np.any(state)):  # at rest on its tyres, nothing moving: stays exactly at rest
            ys = np.zeros((i1 - i0 + 1, N_STATES))
        else:
            ys = models.hold(model, 1.0 / settings.rate_hz).run(state, us)
        rates, f_front, f_rear = model.rates(ys.T, us.T, False)
        acc = rates[2:].T  # z'', theta'', x''
        if settings.lift_off and (np.min(f_front) < settings.lift_off_guard * model.front.static_load_n
                                  or np.min(f_rear) < settings.lift_off_guard * model.rear.static_load_n):
            r = simulate(model, road, state, lift_off=True, rtol=settings.lift_off_rtol)
            ys, f_front, f_rear = r.states, r.tyre_force_front_n, r.tyre_force_rear_n
            acc = np.column_stack([r.z_accel_mps2, r.theta_accel_rad_s2, r.x_accel_mps2])
            clipped[sl] = True
        y[sl] = ys
        dy[sl] = acc
        forces[sl] = np.column_stack([f_front, f_rear])
        state = ys[-1]
    raw = _measure(t, y, dy, forces, grade, accel, per_segment, settings, imu_rng)
    q = settings.quantisation
    return DriveImu(imu=q.apply(raw), speed_mps=speed, grade_rad=grade, payload_kg=payload, z_m=y[:, 0],
                    theta_rad=y[:, 1], tyre_force_front_n=forces[:, 0], tyre_force_rear_n=forces[:, 1],
                    moving=moving, clipped=clipped, road_class=settings.road_class,
                    accel_variance_mps2_sq=settings.noise.accel_std_mps2**2 + q.accel_lsb_mps2**2 / 12.0,
                    gyro_variance_rad2_s2=settings.noise.gyro_std_rad_s**2 + q.gyro_lsb_rad_s**2 / 12.0,
                    orientation_variance_rad2=settings.noise.orientation_std_rad**2 + q.orientation_lsb**2 / 12.0)
