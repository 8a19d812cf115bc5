"""The synthetic scenarios' frame IMU (``sim.drive``, ``bags.synth``'s /imu): physics and the bag.

At rest the IMU reads gravity turned by the grade; on a road its vertical specific force and pitch rate peak
at the model's bounce and pitch frequencies of that operating point; the ``unstable`` scenario hops (growth,
then a bounded limit cycle with a tyre off the ground) and ``haul_cycle`` does not; the synth bag's /imu is
sensor_msgs/Imu at 100 Hz in imu_link, decoded alike by rosbags and the mcap library, and the telemetry
topics are those of a bag written without the IMU, byte for byte.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from hop_monitor.bags import TYPESTORE, generate, rosbags_qos, write_synth
from hop_monitor.bags.messages import IMU_FRAME_ID, ImuCovariances, ImuFields, imu, imu_series
from hop_monitor.bags.scenarios import scenario_imu
from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.truck import GRAVITY_MPS2, load_truck
from hop_monitor.monitor import IMU_INPUT
from hop_monitor.sim import (MEMS_NOISE, DriveSettings, DriveTruth, ImuQuantisation, RoadInput, drive_imu, simulate,
                             truck_model)

REPO = Path(__file__).resolve().parents[1]
TRUCK = load_truck()[0]


def _truth(duration_s: float, speed_mps: float, grade_percent: float, payload_kg: float) -> DriveTruth:
    t = np.array([0.0, duration_s])
    return DriveTruth(t, np.full(2, speed_mps), np.full(2, float(grade_percent_to_rad(grade_percent))),
                      np.full(2, payload_kg))


# ---------------------------------------------------------------- physics
@pytest.mark.parametrize("grade_percent", [0.0, 10.0, -14.0])
def test_at_rest_the_imu_reads_gravity_turned_by_the_grade(grade_percent):
    d = drive_imu(TRUCK, _truth(20.0, 0.0, grade_percent, 100e3))
    beta = math.atan(grade_percent / 100.0)
    want = np.array([GRAVITY_MPS2 * math.sin(beta), 0.0, GRAVITY_MPS2 * math.cos(beta)]) + MEMS_NOISE.accel_bias_mps2
    tol = 4 * MEMS_NOISE.accel_std_mps2 / math.sqrt(d.imu.t_s.size) + ImuQuantisation().accel_lsb_mps2
    assert not d.moving.any() and not d.airborne.any()
    assert np.all(np.abs(d.imu.accel_mps2.mean(axis=0) - want) < tol)
    assert np.allclose(d.imu.accel_mps2.std(axis=0), MEMS_NOISE.accel_std_mps2, rtol=0.2)  # noise, no motion
    assert np.all(np.abs(d.imu.gyro_rad_s.mean(axis=0) - MEMS_NOISE.gyro_bias_rad_s) < 2e-4)
    # orientation: REP 103 pitch -beta (nose up on a climb is a negative rotation about +y)
    q = d.imu.orientation_xyzw
    pitch = 2 * np.arctan2(q[:, 1], q[:, 3])
    assert np.allclose(pitch, -beta, atol=2e-4) and np.allclose(q[:, [0, 2]], 0.0)


def _modes(speed_mps: float, payload_kg: float) -> dict[str, float]:
    """Damped frequencies (Hz) of the model's two oscillatory modes there, labelled by their shape: bounce is the
    one whose CG motion z outweighs the pitch's motion at the axles (theta L / 2)."""
    vp = TRUCK.at_payload(payload_kg)
    model = truck_model(vp, operating_point(vp, speed_mps, 0.0, 0.0))
    lam, vec = np.linalg.eig(model.state_matrix)
    out = {}
    for s, v in zip(lam, vec.T):
        if s.imag > 0:
            out["bounce" if abs(v[0]) > abs(v[1]) * model.wheelbase_m / 2 else "pitch"] = s.imag / (2 * math.pi)
    assert set(out) == {"bounce", "pitch"}
    return out


# speeds where the wheelbase filter passes the pitch mode (its input u_f - u_r peaks at f = V / 2L) and the
# bounce mode (u_f + u_r vanishes only at odd multiples of V / 2L)
@pytest.mark.parametrize("speed_mps,payload_kg", [(15.0, 0.0), (9.0, 227e3)], ids=["empty-15mps", "loaded-9mps"])
def test_on_the_road_the_spectra_peak_at_the_model_modes(speed_mps, payload_kg):
    d = drive_imu(TRUCK, _truth(200.0, speed_mps, 0.0, payload_kg), DriveSettings(road_class="C"), seed=3)
    assert d.moving.all()
    modes = _modes(speed_mps, payload_kg)
    f, p_az = scipy.signal.welch(d.imu.accel_z_mps2, fs=100.0, nperseg=4096)
    _, p_gy = scipy.signal.welch(d.imu.gyro_y_rad_s, fs=100.0, nperseg=4096)
    band = f > 0.3
    peak_az, peak_gy = f[band][np.argmax(p_az[band])], f[band][np.argmax(p_gy[band])]
    assert abs(peak_az / modes["bounce"] - 1) < 0.12, (peak_az, modes)
    assert abs(peak_gy / modes["pitch"] - 1) < 0.15, (peak_gy, modes)
    assert abs(modes["bounce"] / modes["pitch"] - 1) > 0.3  # the two peaks are told apart


def test_the_linear_segments_are_simulate_exactly():
    """drive's own first-order hold is ``response.simulate``'s (lsim) to rounding."""
    vp = TRUCK.at_payload(227e3)
    model = truck_model(vp, operating_point(vp, 5.0, 0.05, 0.1))
    rng = np.random.default_rng(1)
    t = np.arange(51) * 0.01
    v = rng.normal(size=(51, 4)) * 0.01
    y0 = rng.normal(size=5) * 0.01
    from hop_monitor.sim.drive import _Hold  # the module's own step, checked against the public simulate
    want = simulate(model, RoadInput(t, *v.T, rear_delay_s=1.0, description="test"), y0).states
    assert np.allclose(_Hold.of(model, 0.01).run(y0, v), want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


def _rms_windows(x: np.ndarray, t: np.ndarray, width_s: float) -> tuple[np.ndarray, np.ndarray]:
    edges = np.arange(t[0], t[-1] - width_s + 1e-9, width_s)
    return edges, np.array([np.std(x[(t >= e) & (t < e + width_s)]) for e in edges])


def test_the_unstable_scenario_hops_into_a_bounded_limit_cycle_and_the_haul_cycle_does_not():
    u = scenario_imu("unstable")
    t = u.imu.t_s
    starts, rms = _rms_windows(u.imu.accel_z_mps2, t, 5.0)
    early = rms[starts < 15.0].max()  # accelerating at the top of the descent
    hop = rms[(starts >= 45.0) & (starts < 70.0)]  # at 56 km/h on the 16 % descent, in the limit cycle
    assert hop.min() > 2.5 * early  # it grew ...
    assert hop.max() < 1.6 * hop.min()  # ... and stays bounded
    assert np.abs(u.imu.accel_z_mps2).max() < ImuQuantisation().accel_full_scale_mps2  # never saturated
    airborne = u.airborne[(t >= 45.0) & (t < 75.0)]
    assert 0.05 < airborne.mean() < 0.95 and u.clipped.any()  # a tyre leaves the ground and lands, every cycle
    assert not u.airborne[t < 20.0].any()
    h = scenario_imu("haul_cycle")
    _, rms_h = _rms_windows(h.imu.accel_z_mps2, h.imu.t_s, 5.0)
    assert not h.airborne.any() and rms_h.max() < 2.5 < hop.min()
    assert h.imu.accel_z_mps2.min() > 0.3 * GRAVITY_MPS2  # always pressed into its seat


# ---------------------------------------------------------------- the bag
def test_imu_cdr_is_the_typestores():
    cov = ImuCovariances.diagonal([1e-6] * 3, [2e-7] * 3, [1e-4] * 3)
    raws = imu_series(np.array([5 * 10**9 + 7, 6 * 10**9]), np.array([[0.0, 0.1, 0.0, 0.995]] * 2),
                      np.array([[1.0, 2.0, 3.0]] * 2), np.array([[4.0, 5.0, 6.0]] * 2), cov)
    msg = TYPESTORE.deserialize_cdr(raws[0], IMU_INPUT.msgtype)
    assert TYPESTORE.serialize_cdr(msg, IMU_INPUT.msgtype) == raws[0]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (5, 7, IMU_FRAME_ID)
    assert list(msg.orientation_covariance) == cov.orientation and msg.linear_acceleration.z == 6.0
    one = imu(ImuFields([0.0, 0.1, 0.0, 0.995], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], cov), 6 * 10**9)
    assert one == raws[1]


def _topic_messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    r = Reader(bag)
    r.open()
    try:
        out: dict[str, list[tuple[int, bytes]]] = {}
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t, bytes(raw)))
        return out
    finally:
        r.close()


def test_synth_bag_imu_decodes_at_100_hz_in_imu_link_and_leaves_the_telemetry_alone(tmp_path):
    with_imu, without = tmp_path / "imu", tmp_path / "plain"
    write_synth(with_imu, "steep_loaded_descent", duration_s=30.0, compress=True)
    write_synth(without, "steep_loaded_descent", duration_s=30.0, compress=True, imu=False)
    a, b = _topic_messages(with_imu), _topic_messages(without)
    assert set(a) == {"/speed", "/grade", "/payload", "/imu"} and set(b) == {"/speed", "/grade", "/payload"}
    for topic in b:  # same count, stamps and bytes: the IMU's random stream is its own
        assert a[topic] == b[topic]
    tel = generate("steep_loaded_descent", rate_hz=10.0, duration_s=30.0)
    assert [TYPESTORE.deserialize_cdr(raw, "std_msgs/msg/Float64").data for _, raw in a["/speed"]] == list(tel.meas["speed"])

    r = Reader(with_imu)
    r.open()
    conn = next(c for c in r.connections if c.topic == "/imu")
    r.close()
    assert conn.msgtype == IMU_INPUT.msgtype == "sensor_msgs/msg/Imu"
    assert conn.ext.offered_qos_profiles[0].reliability == rosbags_qos(IMU_INPUT.qos).reliability
    stamps = np.array([t for t, _ in a["/imu"]])
    assert stamps.size == 3001
    rate = 1e9 / np.diff(stamps)
    assert np.all(np.abs(rate / 100.0 - 1) < 0.01)
    msgs = [TYPESTORE.deserialize_cdr(raw, IMU_INPUT.msgtype) for _, raw in a["/imu"]]
    assert all(m.header.frame_id == "imu_link" for m in msgs)
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs] == stamps.tolist()
    d = scenario_imu("steep_loaded_descent", duration_s=30.0)
    assert np.array_equal([m.linear_acceleration.z for m in msgs], d.imu.accel_z_mps2)
    assert np.array_equal([m.angular_velocity.y for m in msgs], d.imu.gyro_y_rad_s)
    q_lsb, a_lsb = ImuQuantisation().orientation_lsb, ImuQuantisation().accel_lsb_mps2
    assert np.all(np.mod(d.imu.accel_mps2 / a_lsb, 1.0) == 0) and np.all(np.mod(d.imu.orientation_xyzw / q_lsb, 1.0) == 0)
    cov = np.array(msgs[0].linear_acceleration_covariance).reshape(3, 3)
    assert np.allclose(np.diag(cov), MEMS_NOISE.accel_std_mps2**2 + a_lsb**2 / 12) and not np.any(cov - np.diag(np.diag(cov)))
    assert np.diag(np.array(msgs[0].angular_velocity_covariance).reshape(3, 3)).min() > 0
    assert np.diag(np.array(msgs[0].orientation_covariance).reshape(3, 3)).min() > 0


@pytest.mark.parametrize("name", ["synth/unstable", "live/unstable"])
def test_shipped_bags_imu_opens_with_the_mcap_library_too(name):
    """The independent reader (mcap + mcap-ros2-support) decodes the shipped /imu as rosbags does."""
    path = next((REPO / "bags" / name).glob("*.mcap"))
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        got = [(m.log_time, dec.header.frame_id, dec.linear_acceleration.z, dec.orientation.w)
               for _, _, m, dec in reader.iter_decoded_messages(topics=["/imu"], log_time_order=True)]
    r = Reader(path.parent)
    r.open()
    try:
        conns = [c for c in r.connections if c.topic == "/imu"]
        want = []
        for _, t, raw in r.messages(connections=conns):
            m = TYPESTORE.deserialize_cdr(raw, IMU_INPUT.msgtype)
            want.append((t, m.header.frame_id, m.linear_acceleration.z, m.orientation.w))
    finally:
        r.close()
    assert len(got) > 5000 and got == want
    assert {g[1] for g in got} == {"imu_link"}
