"""The time-domain simulator, ROS-free: the model's 3-DOF equations about an operating point, driven by road
roughness, and what a frame IMU measures (docs/model.md §9).

``road``          ISO 8608 road classes, seeded profiles, the input under each axle (rear = front delayed L/V)
``response``      the linear system from the model's own M, C, K (docs/model.md §3) with the road input
                  B_k u + B_c u', its exact response (``scipy.signal.lsim``) or, with tyre lift-off, solve_ivp
``imu``           the IMU's specific force (gravity and grade included), gyro and orientation (REP 103), with
                  mount transform, noise and bias
``drive``         the IMU along a drive whose speed, grade and payload change (a scenario): the model at each
                  segment's operating point, the state carried across, a distance-based road, lift-off,
                  a 16-bit MEMS IMU's quantisation
``run``           one simulation from a truck params file to its CSV, JSON summary and PNG
``cli_simulate``  ``hop-monitor simulate``: ``add_parser(subparsers)`` and ``run(args)``

The simulator imports the model's public names only (``hop_monitor.model.*``) and nothing of the monitor,
bags, study or ros layers. Other layers import its public names from here (``from hop_monitor.sim import
simulate``); they load on first use, so ``hop-monitor`` starts without scipy.
"""

from __future__ import annotations

from ..lazy import lazy_exports

_PUBLIC = {
    "road": ("ROAD_CLASSES", "AMPLITUDES", "REFERENCE_SPATIAL_FREQUENCY_CPM", "DEFAULT_BAND_CPM", "RoadSpectrum", "RoadProfile",
             "RoadInput", "time_grid", "displacement_psd_m3", "road_spectrum", "iso8608_profile", "iso8608_road",
             "zero_road", "step_road"),
    "response": ("TyreTerms", "TruckModel", "Response", "truck_model", "passive_model", "simulate", "settled_state",
                 "N_STATES", "STATE_NAMES"),
    "imu": ("ImuMount", "ImuNoise", "ImuRecord", "imu_measurement", "IMU_COLUMNS"),
    "drive": ("DriveTruth", "ImuQuantisation", "MEMS_NOISE", "DriveSettings", "DriveImu", "drive_imu", "IMU_RATE_HZ"),
    "run": ("SimulationSetup", "Simulation", "run_simulation", "time_series", "write_csv", "write_plot",
            "write_summary", "MAX_SAMPLES"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, globals(), _PUBLIC)
