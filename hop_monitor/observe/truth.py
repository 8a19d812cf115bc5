"""Known-truth windows for the observed modes: the simulator's truck, its labelled modes from the model's own
eigenvalues, and the IMU window it produces (what the tests and bench/modal_id_bench.py compare against).

The truth of a window is the model's: the eigenvalues of the 5-state matrix (docs/model.md eq. 3.7) of the
simulated ``TruckModel``, labelled bounce/pitch by the eigenvector (docs/model.md §7.10). A truck "at damping
ratio zeta" is the passive truck (eq. 3.9) with both axles' tyre damping scaled by one factor until its bounce
mode has that zeta (the pitch mode's follows: the same factor scales both).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..model.stability import pitch_dominated
from ..model.truck import VehicleParams, load_truck
from ..sim.imu import ImuNoise, imu_measurement
from ..sim.response import TruckModel, passive_model, simulate
from ..sim.road import RoadInput, iso8608_road, zero_road
from .modes import BOUNCE, PITCH

__all__ = ["ModelMode", "model_modes", "passive_truck_at_zeta", "imu_window", "DEFAULT_IMU_NOISE",
           "REFERENCE_PAYLOAD_KG"]

REFERENCE_PAYLOAD_KG = 227e3  # the loaded reference truck (bounce ~1.18 Hz, pitch ~0.91 Hz)
# a frame IMU's white noise: 0.02 m/s^2 and 0.002 rad/s per sample (the simulator's ImuNoise)
DEFAULT_IMU_NOISE = ImuNoise(accel_std_mps2=0.02, gyro_std_rad_s=0.002)


@dataclass(frozen=True, slots=True)
class ModelMode:
    """One oscillatory eigenvalue s = sigma + j omega of the model (Im s > 0)."""

    label: str  # "bounce" or "pitch" (docs/model.md §7.10: |theta| L/2 > |z| -> pitch)
    frequency_hz: float  # |omega| / 2 pi (eq. 4.2)
    zeta: float  # -sigma / |s| (eq. 4.1)
    growth_rate_per_s: float  # sigma


def model_modes(model: TruckModel) -> dict[str, ModelMode]:
    """The model's oscillatory modes by label (the least-damped one of a label if several)."""
    w, V = np.linalg.eig(model.state_matrix)
    out: dict[str, ModelMode] = {}
    pitch = pitch_dominated(V, model.wheelbase_m / 2)
    for i in np.flatnonzero(w.imag > 1e-12 * np.abs(w)):
        label = PITCH if pitch[i] else BOUNCE
        mode = ModelMode(label=label, frequency_hz=float(w[i].imag / (2 * np.pi)), zeta=float(-w[i].real / abs(w[i])),
                         growth_rate_per_s=float(w[i].real))
        if label not in out or mode.zeta < out[label].zeta:
            out[label] = mode
    return out


def passive_truck_at_zeta(zeta_bounce: float, payload_kg: float = REFERENCE_PAYLOAD_KG,
                          vp: VehicleParams | None = None) -> TruckModel:
    """The passive truck (eq. 3.9) at ``payload_kg`` with its tyre damping scaled so that the bounce mode has
    ``zeta_bounce`` (0 < zeta_bounce <~ 0.3 for the reference truck). No operating point: a load-table
    truck's tyres would be at the level-road static load (``at_operating_point(payload_kg, 0.0)``, docs/model.md §11)."""
    base = vp if vp is not None else load_truck(None, {})[0].at_operating_point(payload_kg, 0.0)
    c_f, c_r = float(base.c_front_n_s_per_m), float(base.c_rear_n_s_per_m)

    def model(scale: float) -> TruckModel:
        return passive_model(base.replace(c_front_n_s_per_m=c_f * scale, c_rear_n_s_per_m=c_r * scale))

    def error(scale: float) -> float:
        modes = model_modes(model(scale))
        return (modes[BOUNCE].zeta if BOUNCE in modes else 1.0) - zeta_bounce

    scale = scipy.optimize.brentq(error, 1e-3, 12.0, xtol=1e-10)
    return model(scale)


def imu_window(model: TruckModel, duration_s: float = 60.0, rate_hz: float = 100.0, *, road_class: str | None = "D",
               speed_mps: float = 30 / 3.6, seed: int = 0, noise: ImuNoise = DEFAULT_IMU_NOISE,
               road: RoadInput | None = None) -> NDArray[np.float64]:
    """(N, 2): vertical specific force (m/s^2, gravity included) and pitch rate (rad/s, nose up) of the truck driven
    over a seeded ISO 8608 road (``speed_mps``; a passive model has no speed of its own) from rest, with the IMU at
    the CG. ``road`` overrides the synthesised one."""
    if road is None:
        road = (zero_road(duration_s, rate_hz) if road_class is None else
                iso8608_road(road_class, speed_mps if model.speed_mps <= 0.0 else model.speed_mps, model.wheelbase_m,
                             duration_s, rate_hz, seed=seed))
    imu = imu_measurement(simulate(model, road), noise=noise, rng=seed + 1_000_003)
    # REP 103 pitch rate is about +y (nose down): the model's theta' (nose up) is minus gyro_y
    return np.column_stack([imu.accel_z_mps2, -imu.gyro_y_rad_s])
