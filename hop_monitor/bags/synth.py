"""``synth``: a scenario's telemetry (bags.scenarios) written as a bag of the registry's inputs and its frame
IMU (no ROS imports)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..monitor import IMU_INPUT, INPUTS
from .messages import IMU_FRAME_ID, TYPESTORE, ImuCovariances, builder, imu_series
from .qos import rosbags_qos
from .scenarios import SCENARIOS, generate, scenario_imu
from .storage import WRITTEN_BY, discard_partial, open_writer, prepare_output
from .topics import input_topic

__all__ = ["BAG_EPOCH_NS", "write_synth", "imu_messages"]

BAG_EPOCH_NS = 1_767_225_600 * 10**9  # synthetic bags start at 2026-01-01T00:00:00Z


def imu_messages(scenario: str, t0_ns: int, *, seed: int = 0, duration_s: float | None = None,
                 loops: int = 1, truck_config: str | Path | None = None) -> tuple[np.ndarray, list[bytes]]:
    """The scenario's IMU (``scenarios.scenario_imu``) as (stamps ns, sensor_msgs/Imu CDR bytes), stamped
    ``t0_ns`` + the sample time, in frame ``messages.IMU_FRAME_ID``, the covariances the noise variances."""
    d = scenario_imu(scenario, seed=seed, duration_s=duration_s, loops=loops, truck_config=truck_config)
    stamps = t0_ns + np.round(d.imu.t_s * 1e9).astype(np.int64)
    cov = ImuCovariances.diagonal(d.orientation_variance_rad2, d.gyro_variance_rad2_s2, d.accel_variance_mps2_sq)
    return stamps, imu_series(stamps, d.imu.orientation_xyzw, d.imu.gyro_rad_s, d.imu.accel_mps2, cov, IMU_FRAME_ID)


def write_synth(path: str | Path, scenario: str, *, seed: int = 0, storage: str = "mcap", rate_hz: float = 10.0,
                duration_s: float | None = None, loops: int = 1, overwrite: bool = False,
                compress: bool = False, imu: bool = True, truck_config: str | Path | None = None) -> dict[str, Any]:
    """Write scenario telemetry at ``rate_hz``: every input of ``monitor.INPUTS`` on its topic, in its default
    message form (std_msgs/Float64) and the units of the default parameters (/speed m/s, /grade %, /payload t);
    with ``imu``, also the scenario truck's frame IMU on ``monitor.IMU_INPUT``'s topic (/imu, sensor_msgs/Imu,
    100 Hz: ``imu_messages``), of ``truck_config``'s truck when given (a "true" truck for calibration). The telemetry
    does not depend on ``imu`` (the IMU has its own random stream)."""
    path = Path(path)
    tel = generate(scenario, rate_hz=rate_hz, seed=seed, duration_s=duration_s, loops=loops)
    imu_stamps, imu_raw = (imu_messages(scenario, BAG_EPOCH_NS, seed=seed, duration_s=duration_s, loops=loops,
                                        truck_config=truck_config)
                           if imu else (np.zeros(0, dtype=np.int64), []))
    prepare_output(path, overwrite)  # after the input checks: a bad argument deletes nothing
    started = False
    try:
        with open_writer(path, storage, compress) as w:
            started = True
            w.set_custom_data(WRITTEN_BY, f"hop-monitor synth {scenario}"
                              + (f" --truck {truck_config}" if imu and truck_config is not None else ""))
            streams = [(w.add_connection(input_topic(ch), ch.forms[0].msgtype, typestore=TYPESTORE,
                                         offered_qos_profiles=[rosbags_qos(ch.qos)]),
                        builder(ch.forms[0].msgtype), tel.meas[ch.name], tel.sent[ch.name]) for ch in INPUTS]
            imu_conn = (w.add_connection("/" + IMU_INPUT.topic, IMU_INPUT.msgtype, typestore=TYPESTORE,
                                         offered_qos_profiles=[rosbags_qos(IMU_INPUT.qos)]) if imu else None)
            k, n_imu = 0, len(imu_raw)
            for i, t in enumerate(tel.t_s):
                stamp = BAG_EPOCH_NS + int(round(t * 1e9))
                for conn, build, meas, sent in streams:
                    if sent[i]:
                        w.write(conn, stamp, build(meas[i], stamp))
                while k < n_imu and imu_stamps[k] <= stamp:  # in time order, as recorded (IMU after telemetry)
                    w.write(imu_conn, int(imu_stamps[k]), imu_raw[k])
                    k += 1
            for j in range(k, n_imu):
                w.write(imu_conn, int(imu_stamps[j]), imu_raw[j])
    except BaseException as exc:  # interrupted or failed: no half-written bag left behind
        if started:
            discard_partial(path)
        if isinstance(exc, KeyboardInterrupt):
            raise type(exc)(f"{path}: no bag written") from None  # SIGTERM stays SIGTERM
        raise
    return {"scenario": scenario, "description": SCENARIOS[scenario].description, "seed": seed,
            "storage": storage, "rate_hz": rate_hz, "duration_s": tel.duration_s,
            "truck_overrides": tel.overrides if truck_config is None else {},
            "imu_truck": str(truck_config) if imu and truck_config is not None else None}
