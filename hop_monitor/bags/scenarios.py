"""Synthetic haul-truck telemetry scenarios, seeded and reproducible (no ROS imports).

A scenario is a piecewise-linear truth profile (speed m/s, grade %, payload t)
plus a sensor model (noise, outliers, dropouts). The demo publishes it live;
``synth`` writes it to a bag; tests use the truth to check the estimator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Telemetry", "SCENARIOS", "generate", "describe"]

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


SCENARIOS: dict[str, _Spec] = {
    "haul_cycle": _Spec(_HAUL, "full haul cycle: queue, load (4 passes to 227 t), loaded 10 % climb, "
                        "dump, empty descent at 54 km/h"),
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
    speed = np.interp(tp, kf[:, 0], kf[:, 1])
    grade = np.interp(tp, kf[:, 0], kf[:, 2])
    payload = np.interp(tp, kf[:, 0], kf[:, 3])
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
