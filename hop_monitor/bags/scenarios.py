"""Synthetic haul-truck telemetry scenarios, seeded and reproducible (no ROS imports).

A scenario is a piecewise-linear truth profile (speed m/s, grade %, payload t)
plus a sensor model (noise, outliers, dropouts). The demo publishes it live;
``synth`` writes it to a bag; tests use the truth to check the estimator.

``scenario_imu``: what the scenario's truck's frame IMU measures along the same truth (``sim.drive``: the
3-DOF model at each instant's operating point on an ISO 8608 road of the scenario's class, 100 Hz), from a
random stream of its own, so the telemetry of a seed is the same with or without the IMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ..model.truck import TruckDescription
    from ..sim import DriveImu

__all__ = ["Telemetry", "Truth", "SCENARIOS", "generate", "truth", "describe", "scenario_truck", "scenario_imu",
           "IMU_STREAM"]

IMU_STREAM = 14  # the IMU's seed is SeedSequence([seed, IMU_STREAM]); the telemetry's is default_rng(seed)

# (t_s, speed_mps, grade_percent, payload_t) keyframes; linear in between.
_HAUL = [
    (0, 2.0, 0.0, 0.0), (10, 2.0, 0.0, 0.0),  # queue at the shovel
    (14, 0.0, 0.0, 0.0),
    (18, 0.0, 0.0, 0.0), (18.5, 0.0, 0.0, 57.0),  # loading: four passes
    (26, 0.0, 0.0, 57.0), (26.5, 0.0, 0.0, 114.0),
    (34, 0.0, 0.0, 114.0), (34.5, 0.0, 0.0, 170.0),
    (42, 0.0, 0.0, 170.0), (42.5, 0.0, 0.0, 227.0),
    (48, 0.0, 0.0, 227.0), (60, 5.0, 0.0, 227.0),  # pull away
    (70, 3.0, 10.0, 227.0), (140, 3.0, 10.0, 227.0),  # loaded climb at 10 %, 11 km/h (within P_max)
    (150, 6.0, 0.0, 227.0), (165, 6.0, 0.0, 227.0),  # level haul to the dump
    (172, 0.0, 0.0, 227.0), (176, 0.0, 0.0, 227.0),
    (182, 0.0, 0.0, 0.0), (186, 0.0, 0.0, 0.0),  # dump
    (196, 8.0, -4.0, 0.0), (206, 15.0, -10.0, 0.0), (260, 15.0, -10.0, 0.0),  # empty descent
    (270, 6.0, 0.0, 0.0), (280, 2.0, 0.0, 0.0),
]
# a haul cycle as long as a real one (23 min), with plateaus of 3-4 min: what calibration needs (issue 15,
# docs/model.md §12): the modes of the loaded and of the empty truck, each at several speeds and grades
_LONG_HAUL = [
    (0, 0.0, 0.0, 0.0), (5, 0.0, 0.0, 57.0), (15, 0.0, 0.0, 114.0), (25, 0.0, 0.0, 170.0),  # loading
    (35, 0.0, 0.0, 227.0), (45, 0.0, 0.0, 227.0), (60, 8.0, 0.0, 227.0),
    (240, 8.0, 0.0, 227.0), (255, 4.0, 8.0, 227.0), (495, 4.0, 8.0, 227.0),  # level haul, 8 % ramp at 14 km/h
    (505, 7.0, 0.0, 227.0), (685, 7.0, 0.0, 227.0), (700, 0.0, 0.0, 227.0),  # level to the dump
    (710, 0.0, 0.0, 0.0), (725, 9.0, 0.0, 0.0), (905, 9.0, 0.0, 0.0),  # dump, empty level
    (915, 10.0, -8.0, 0.0), (1155, 10.0, -8.0, 0.0), (1165, 12.0, 0.0, 0.0),  # empty down the ramp
    (1345, 12.0, 0.0, 0.0), (1380, 0.0, 0.0, 0.0),
]
_STEEP_DESCENT = [(0, 4.0, 0.0, 227.0), (15, 8.0, -8.0, 227.0), (25, 12.0, -14.0, 227.0),
                  (90, 15.0, -14.0, 227.0), (100, 8.0, -4.0, 227.0), (110, 5.0, 0.0, 227.0)]
_LOADED_FAST = [(0, 4.0, 0.0, 227.0), (15, 10.0, -6.0, 227.0), (35, 15.6, -16.0, 227.0),
                (70, 15.6, -16.0, 227.0), (85, 8.0, -4.0, 227.0), (95, 5.0, 0.0, 227.0)]


@dataclass(frozen=True)
class _Spec:
    keyframes: list[tuple[float, float, float, float]]
    description: str
    noise: tuple[float, float, float] = (0.05, 0.1, 1.0)  # speed m/s, grade %, payload t (1 sigma)
    outlier_rate: float = 0.0
    dropouts: tuple[tuple[str, float, float], ...] = ()  # (input, start_s, end_s)
    overrides: tuple[tuple[str, float], ...] = ()  # truck params the scenario is meant for
    road_class: str = "C"  # ISO 8608 class of the road the IMU's truck drives on (sim.drive)


SCENARIOS: dict[str, _Spec] = {
    "haul_cycle": _Spec(_HAUL, "full haul cycle: queue, load (4 passes to 227 t), loaded 10 % climb, "
                        "dump, empty descent at 54 km/h"),
    "long_haul": _Spec(_LONG_HAUL, "a 23-minute haul cycle with 3-4 min plateaus: load to 227 t, level haul at 29 km/h, "
                       "8 % ramp at 14 km/h, dump, empty return down the ramp at 36 km/h (calibration's data)"),
    "steep_loaded_descent": _Spec(_STEEP_DESCENT, "loaded truck descending 14 % at up to 54 km/h "
                                  "(enters the warning band)"),
    "unstable": _Spec(_LOADED_FAST, "loaded truck on worn, lightly damped tyres (5 kN s/m, front stiffer "
                      "than rear) descending 16 % at 56 km/h: power hop sets in (unstable)",
                      overrides=(("truck.tyre_damping_front_n_s_per_m", 5000.0),
                                 ("truck.tyre_damping_rear_n_s_per_m", 5000.0),
                                 ("truck.tyre_stiffness_front_n_per_m", 6000000.0),
                                 ("truck.tyre_stiffness_rear_n_per_m", 4750000.0),
                                 ("truck.iyy_full_kg_m2", 3500000.0),
                                 ("truck.h_full_m", 5.0615))),
    "sensor_dropout": _Spec(_HAUL, "haul cycle with the grade sensor silent 80-95 s and speed silent 210-214 s",
                            dropouts=(("grade", 80.0, 95.0), ("speed", 210.0, 214.0))),
    "noisy_sensors": _Spec(_HAUL, "haul cycle with 5x sensor noise and 1 % gross outliers",
                           noise=(0.25, 0.5, 5.0), outlier_rate=0.01),
}


@dataclass(frozen=True)
class Telemetry:
    """Sampled telemetry: truth and what the sensors say (NaN where nothing was sent)."""

    name: str
    t_s: NDArray[np.float64]
    speed_mps: NDArray[np.float64]  # truth
    grade_percent: NDArray[np.float64]
    payload_t: NDArray[np.float64]
    meas: dict[str, NDArray[np.float64]]  # "speed" m/s, "grade" %, "payload" t (may hold NaN/inf readings)
    sent: dict[str, NDArray[np.bool_]]  # False where the sensor was silent (dropout)
    overrides: dict[str, float]

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) else 0.0


@dataclass(frozen=True, slots=True)
class Truth:
    """A scenario's truth profile on a time grid: what the truck does (no sensor model)."""

    t_s: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    grade_percent: NDArray[np.float64]
    payload_t: NDArray[np.float64]


def truth(name: str, t_s: NDArray[np.float64], *, repeat: bool = False) -> Truth:
    """Scenario ``name``'s keyframes, linear in between, at ``t_s``; ``repeat``: the profile back to back
    (t modulo its period), as ``generate`` does beyond one period."""
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario '{name}' (known: {', '.join(SCENARIOS)})")
    kf = np.array(SCENARIOS[name].keyframes, dtype=np.float64)
    tp = np.mod(t_s, kf[-1, 0]) if repeat else t_s
    return Truth(t_s, np.interp(tp, kf[:, 0], kf[:, 1]), np.interp(tp, kf[:, 0], kf[:, 2]),
                 np.interp(tp, kf[:, 0], kf[:, 3]))


def describe() -> dict[str, str]:
    return {k: v.description for k, v in SCENARIOS.items()}


def generate(name: str, *, rate_hz: float = 20.0, seed: int = 0, duration_s: float | None = None,
             loops: int = 1) -> Telemetry:
    """Sample scenario ``name`` at ``rate_hz``; ``loops`` repeats the profile back to back."""
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario '{name}' (known: {', '.join(SCENARIOS)})")
    spec = SCENARIOS[name]
    kf = np.array(spec.keyframes, dtype=np.float64)
    period = kf[-1, 0]
    total = duration_s if duration_s is not None else period * loops
    t = np.arange(0.0, total + 1e-9, 1.0 / rate_hz)
    tp = np.mod(t, period) if total > period else t
    tr = truth(name, t, repeat=total > period)
    speed, grade, payload = tr.speed_mps, tr.grade_percent, tr.payload_t
    rng = np.random.default_rng(seed)
    sv, sg, sp = spec.noise
    meas = {"speed": np.maximum(speed + rng.normal(0, sv, t.size), 0.0),
            "grade": grade + rng.normal(0, sg, t.size),
            "payload": payload + rng.normal(0, sp, t.size)}
    if spec.outlier_rate > 0:
        scale = {"speed": 8.0, "grade": 15.0, "payload": 150.0}
        for key, arr in meas.items():
            hit = rng.random(t.size) < spec.outlier_rate
            arr[hit] += rng.choice([-1.0, 1.0], hit.sum()) * scale[key]
        # a few non-finite readings, as a failing sensor sends
        for key, arr in meas.items():
            arr[rng.choice(t.size, 3, replace=False)] = np.nan if key != "payload" else np.inf
    sent = {key: np.ones(t.size, dtype=bool) for key in meas}
    for key, start, end in spec.dropouts:
        sent[key][(tp >= start) & (tp < end)] = False
    return Telemetry(name, t, speed, grade, payload, meas, sent, dict(spec.overrides))


def scenario_truck(name: str) -> "TruckDescription":
    """The truck a scenario is meant for: config/reference_truck.yaml with the scenario's overrides (the
    ``unstable`` scenario's are config/worn_tyres_truck.yaml's truck)."""
    from ..model.truck import load_truck
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario '{name}' (known: {', '.join(SCENARIOS)})")
    return load_truck(None, dict(SCENARIOS[name].overrides))[0]


def scenario_imu(name: str, *, seed: int = 0, duration_s: float | None = None, loops: int = 1,
                 rate_hz: float | None = None, truck_config: "str | Path | None" = None) -> "DriveImu":
    """The frame IMU of scenario ``name``'s truck along its truth (``generate``'s span: ``duration_s`` or
    ``loops`` periods) at ``rate_hz`` (default ``sim.IMU_RATE_HZ``, 100 Hz), on an ISO 8608 road of the
    scenario's class; seeded by ``seed`` through a stream of its own (``IMU_STREAM``). ``truck_config``: the
    truck that drives is that params file's (the scenario's overrides do not apply): the "true" truck of a
    calibration study, whose modes the IMU shows whatever truck the monitor is told about."""
    from ..model.operating_point import grade_percent_to_rad
    from ..model.stability import ModelOptions
    from ..model.truck import load_truck
    from ..sim import IMU_RATE_HZ, DriveSettings, DriveTruth, drive_imu
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario '{name}' (known: {', '.join(SCENARIOS)})")
    spec = SCENARIOS[name]
    rate = IMU_RATE_HZ if rate_hz is None else float(rate_hz)
    truck, params = load_truck(truck_config) if truck_config is not None else load_truck(None, dict(spec.overrides))
    period = float(spec.keyframes[-1][0])
    total = duration_s if duration_s is not None else period * loops
    t = np.arange(int(np.floor(total * rate + 1e-9)) + 1) / rate
    tr = truth(name, t, repeat=total > period)
    return drive_imu(truck, DriveTruth(t, tr.speed_mps, grade_percent_to_rad(tr.grade_percent), tr.payload_t * 1000.0),
                     DriveSettings(road_class=spec.road_class, rate_hz=rate),
                     seed=np.random.SeedSequence([int(seed), IMU_STREAM]),
                     options=ModelOptions.from_params(params, power_limit_infeasible=False))
