"""One simulation from a truck params file to its outputs (what ``hop-monitor simulate`` runs).

``run_simulation``: the truck at a payload (docs/model.md §1.1) -> operating point (§2) -> the model's
linear system (``response.truck_model``) -> road input (``road``) -> response (``response.simulate``) ->
IMU readings (``imu``), plus the model's verdict at that point (``stability.evaluate``) to compare the
response with. ``write_csv`` / ``write_plot`` / ``write_summary`` write the outputs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError
from ..model.operating_point import grade_percent_to_rad, operating_point
from ..model.params import MAX_PAYLOAD_FRACTION
from ..model.point import KMH_PER_MPS, PointEigenvalue, eigenvalue_records
from ..model.stability import ModelOptions, evaluate, StabilityClass
from ..model.truck import load_truck
from .imu import ImuMount, ImuNoise, ImuRecord, imu_measurement
from .response import N_STATES, Response, TruckModel, settled_state, simulate, truck_model
from .road import ROAD_CLASSES, RoadInput, iso8608_road, zero_road

__all__ = ["SimulationSetup", "Simulation", "run_simulation", "time_series", "write_csv", "write_plot",
           "write_summary", "MAX_SAMPLES"]

MAX_SAMPLES = 5_000_000  # rate x duration, as the synth command's limit


@dataclass(frozen=True, slots=True)
class SimulationSetup:
    """What to simulate. ``road_class`` None: a smooth road (only ``initial_state`` moves the truck)."""

    speed_kmh: float = 30.0
    grade_percent: float = 0.0  # positive uphill
    payload_t: float = 0.0
    accel_mps2: float = 0.0
    road_class: str | None = "C"
    duration_s: float = 60.0
    rate_hz: float = 200.0
    seed: int = 0
    lift_off: bool = False
    # offsets from the state settled on the road at t = 0: z m, theta rad, z' m/s, theta' rad/s, x' m/s
    initial_state: tuple[float, ...] = (0.0,) * N_STATES
    mount: ImuMount = field(default_factory=ImuMount)
    noise: ImuNoise = field(default_factory=ImuNoise)


@dataclass(frozen=True, slots=True)
class Simulation:
    truck_id: str
    setup: SimulationSetup
    model: TruckModel
    road: RoadInput
    response: Response
    imu: ImuRecord
    verdict: str  # the model's class at the operating point (StabilityClass name)
    modes: tuple[PointEigenvalue, ...]  # the upper-half-plane roots (omega >= 0)


def _check_setup(s: SimulationSetup) -> None:
    for name in ("speed_kmh", "grade_percent", "payload_t", "accel_mps2", "duration_s", "rate_hz"):
        if not math.isfinite(getattr(s, name)):
            raise ConfigError(f"{name} = {getattr(s, name)!r} is not a finite number")
    if s.speed_kmh <= 0.0:
        raise ConfigError(f"speed {s.speed_kmh:g} km/h: the model needs a moving truck (> 0)")
    if s.duration_s <= 0.0 or s.rate_hz <= 0.0:
        raise ConfigError(f"duration {s.duration_s:g} s and rate {s.rate_hz:g} Hz must both be > 0")
    if s.duration_s * s.rate_hz > MAX_SAMPLES:
        raise ConfigError(f"duration {s.duration_s:g} s at {s.rate_hz:g} Hz is {s.duration_s * s.rate_hz:,.0f} "
                          f"samples: beyond the limit of {MAX_SAMPLES:,}")
    if s.road_class is not None and str(s.road_class).upper() not in ROAD_CLASSES:
        raise ConfigError(f"road class {s.road_class!r}: expected one of {', '.join(ROAD_CLASSES)} (or none)")


def run_simulation(setup: SimulationSetup, *, config: str | Path | None = None,
                   overrides: Mapping[str, Any] | None = None) -> Simulation:
    """Simulate ``setup`` on the truck of ``config`` (default: the reference truck) with parameter ``overrides``.
    The model's switches (full pitch equation, power check, speed kind) come from the params file; the power
    limit is advisory (the truck *is* at that speed). Bad input raises ConfigError with one line."""
    _check_setup(setup)
    truck, params = load_truck(config, dict(overrides or {}))
    max_payload_kg = truck.payload_capacity_kg * MAX_PAYLOAD_FRACTION
    if not 0.0 <= setup.payload_t * 1000.0 <= max_payload_kg:
        raise ConfigError(f"payload {setup.payload_t:g} t is out of range: allowed [0, {max_payload_kg / 1000:g}] t "
                          f"({MAX_PAYLOAD_FRACTION:g} x capacity)")
    options = ModelOptions.from_params(params, power_limit_infeasible=False)
    speed, beta = setup.speed_kmh / KMH_PER_MPS, float(grade_percent_to_rad(setup.grade_percent))
    vp = truck.at_operating_point(setup.payload_t * 1000.0, beta, setup.accel_mps2)  # a load table's k (§11)
    op = operating_point(vp, speed, beta, setup.accel_mps2, power_includes_slip=options.power_includes_slip,
                         speed_kind=options.speed_kind)
    model = truck_model(vp, op, full_pitch=options.full_pitch, blocking_flags=int(options.blocking_flags))
    verdict = evaluate(vp, speed, beta, setup.accel_mps2, options)
    if setup.road_class is None:
        road = zero_road(setup.duration_s, setup.rate_hz)
    else:
        road = iso8608_road(str(setup.road_class), model.speed_mps, model.wheelbase_m, setup.duration_s,
                            setup.rate_hz, seed=np.random.default_rng(setup.seed))
    # start settled on the road under the tyres, plus the requested offsets
    initial = settled_state(model, road) + np.asarray(setup.initial_state, dtype=np.float64)
    response = simulate(model, road, initial, lift_off=setup.lift_off)
    imu = imu_measurement(response, setup.mount, setup.noise, np.random.default_rng([setup.seed, 1]))
    modes = eigenvalue_records([s for s in model.eigenvalues if s.imag >= 0])
    return Simulation(truck_id=truck.id, setup=setup, model=model, road=road, response=response, imu=imu,
                      verdict=StabilityClass(int(verdict.stability_class)).name, modes=modes)


def time_series(sim: Simulation) -> dict[str, np.ndarray]:
    """Column name (units in the name) -> values: road, body motion, tyre forces, IMU."""
    r, road = sim.response, sim.road
    cols = {"t_s": r.t_s, "road_front_m": road.front_m, "road_rear_m": road.rear_m,
            "road_front_rate_mps": road.front_rate_mps, "road_rear_rate_mps": road.rear_rate_mps,
            "z_m": r.z_m, "theta_rad": r.theta_rad, "z_rate_mps": r.z_rate_mps, "theta_rate_rad_s": r.theta_rate_rad_s,
            "x_rate_mps": r.x_rate_mps, "z_accel_mps2": r.z_accel_mps2, "theta_accel_rad_s2": r.theta_accel_rad_s2,
            "x_accel_mps2": r.x_accel_mps2, "tyre_force_front_n": r.tyre_force_front_n,
            "tyre_force_rear_n": r.tyre_force_rear_n}
    cols.update({f"imu_{k}": v for k, v in sim.imu.columns().items()})
    return cols


def write_csv(sim: Simulation, path: str | Path) -> Path:
    """The time series as CSV, one header row of ``time_series`` names."""
    path = Path(path)
    cols = time_series(sim)
    data = np.column_stack(list(cols.values()))
    with open(path, "w", newline="") as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.9g")
    return path


def write_summary(sim: Simulation, path: str | Path) -> Path:
    """The setup, the modes at the operating point and a few response figures, as JSON (NaN -> null)."""
    r = sim.response
    s = sim.setup
    setup = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in
             ((f.name, getattr(s, f.name)) for f in dataclasses.fields(s)) if k not in ("mount", "noise")}
    setup["mount"] = {f.name: getattr(s.mount, f.name).tolist() for f in dataclasses.fields(s.mount)}
    setup["noise"] = {f.name: getattr(s.noise, f.name).tolist() for f in dataclasses.fields(s.noise)}
    nan_none = lambda x: None if isinstance(x, float) and not math.isfinite(x) else x  # noqa: E731
    doc = {"truck": sim.truck_id, "setup": setup, "verdict": sim.verdict, "road": sim.road.description,
           "rear_delay_s": sim.road.rear_delay_s,
           "modes": [{k: nan_none(v) for k, v in dataclasses.asdict(m).items()} for m in sim.modes],
           "rms": {"z_m": float(np.sqrt(np.mean(r.z_m**2))), "theta_rad": float(np.sqrt(np.mean(r.theta_rad**2))),
                   "imu_accel_z_mps2": float(np.std(sim.imu.accel_z_mps2))},
           "airborne_fraction": {"front": float(np.mean(r.airborne_front)), "rear": float(np.mean(r.airborne_rear))}}
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")
    return Path(path)


def write_plot(sim: Simulation, path: str | Path) -> Path:
    """Road, body motion, IMU and tyre forces over time (PNG, matplotlib Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r, road, imu = sim.response, sim.road, sim.imu
    fig, ax = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    ax[0].plot(road.t_s, road.front_m * 1e3, lw=0.8, label="front")
    ax[0].plot(road.t_s, road.rear_m * 1e3, lw=0.8, label=f"rear (front + {road.rear_delay_s:.2f} s)")
    ax[0].set_ylabel("road mm")
    ax[0].set_title(f"{sim.truck_id}: {sim.setup.speed_kmh:g} km/h, {sim.setup.grade_percent:g} %, "
                    f"{sim.setup.payload_t:g} t, {road.description}, verdict {sim.verdict}"
                    + (", lift-off" if r.lift_off else ""), fontsize=9)
    ax[1].plot(r.t_s, r.z_m * 1e3, lw=0.8, label="z mm (down +)")
    ax[1].plot(r.t_s, np.degrees(r.theta_rad) * 100, lw=0.8, label="theta centideg (nose up +)")
    ax[2].plot(imu.t_s, imu.accel_z_mps2, lw=0.6, label="IMU f_z m/s^2")
    ax[2].plot(imu.t_s, imu.accel_x_mps2, lw=0.6, label="IMU f_x m/s^2")
    ax[2].plot(imu.t_s, imu.gyro_y_rad_s * 10, lw=0.6, label="IMU gyro_y x10 rad/s")
    ax[3].plot(r.t_s, r.tyre_force_front_n / 1e3, lw=0.8, label="front tyres kN")
    ax[3].plot(r.t_s, r.tyre_force_rear_n / 1e3, lw=0.8, label="rear tyres kN")
    ax[3].set_xlabel("t s")
    for a in ax:
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
