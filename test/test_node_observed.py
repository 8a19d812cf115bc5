"""The live node watches the IMU (issue 14): ~/observed_modes and the "observed modes" status from a simulated
frame IMU at 100 Hz over DDS, on sim time; bad IMU messages counted and kept off the margin path; off when
observe.enabled is false."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from hop_monitor.model.stability import DiagnosticLevel, evaluate
from hop_monitor.model.truck import load_truck
from hop_monitor.model.operating_point import grade_percent_to_rad
from hop_monitor.monitor import MonitorSettings
from hop_monitor.monitor.observed import OBSERVED_FIELDS, OBSERVED_LABELS
from hop_monitor.observe import DEFAULT_IMU_NOISE, model_modes
from hop_monitor.ros.demo import time_msg
from hop_monitor.sim.run import SimulationSetup, run_simulation
from ros_harness import Harness, kv

pytestmark = pytest.mark.ros

RATE_HZ = 100.0
STEP_S = 0.25  # sim time per /clock step: one cycle and 25 IMU messages
OBSERVED = "/hop_monitor: observed modes"
# a best-effort depth-5 subscription would drop a burst of 25: the deployment knob (qos_overrides) makes it reliable
RELIABLE_IMU = {"qos_overrides./imu.subscription.reliability": "reliable",
                "qos_overrides./imu.subscription.depth": 1000}
IMU_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)

# test_node_live.py's unstable truck (bounce zeta -0.01 at 15.6 m/s on -16 %, loaded)
UNSTABLE = {"truck.tyre_damping_front_n_s_per_m": 5000.0, "truck.tyre_damping_rear_n_s_per_m": 5000.0,
            "truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
            "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}
UNSTABLE_POINT = (15.6, -16.0, 227.0)  # m/s, %, t
# the empty reference truck with a heavier pitch inertia: STABLE, bounce 1.89 Hz zeta 0.052, pitch 0.83 Hz zeta 0.09
# (the reference truck's own pitch, zeta ~0.18, is too damped to be identified)
STABLE = {"truck.iyy_empty_kg_m2": 5.0e6}
STABLE_POINT = (12.0, 0.0, 0.0)


@lru_cache(maxsize=None)
def simulated(which: str):
    """The simulated drive (sim.run_simulation): the unstable truck hops into its limit cycle (lift-off on) on a
    class A road; the stable one is driven over class D."""
    if which == "unstable":
        (speed, grade, payload), ov, road, seconds, lift = UNSTABLE_POINT, UNSTABLE, "A", 24.0, True
    else:
        (speed, grade, payload), ov, road, seconds, lift = STABLE_POINT, STABLE, "D", 62.0, False
    return run_simulation(SimulationSetup(speed_kmh=speed * 3.6, grade_percent=grade, payload_t=payload,
                                          road_class=road, duration_s=seconds, rate_hz=RATE_HZ, seed=1,
                                          lift_off=lift, noise=DEFAULT_IMU_NOISE), overrides=ov)


def imu_msg(stamp_s: float, accel, gyro) -> Imu:
    m = Imu()
    m.header.stamp = time_msg(stamp_s)
    m.header.frame_id = "imu_link"
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = (float(x) for x in accel)
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(x) for x in gyro)
    return m


class ImuDrive:
    """A Harness plus an IMU publisher: every step advances /clock by STEP_S, sends speed/grade/payload and the
    IMU messages stamped in that step, and waits until the node has taken them all and run its cycle."""

    def __init__(self, overrides: dict, point: tuple[float, float, float], watch: bool = True) -> None:
        self.h = Harness(overrides={**overrides, **(RELIABLE_IMU if watch else {})})
        self.point = point
        self.t0 = self.h.t
        self.pub = self.h.drv.create_publisher(Imu, "/imu", IMU_QOS)
        self.sent = 0
        if watch:
            self.h.wait_for(lambda: self.pub.get_subscription_count() > 0, what="the IMU subscription")

    def taken(self) -> int:
        c = self.h.node.tracker.counts
        return c.accepted + sum(c.rejected.values())

    def run(self, seconds: float, messages=()) -> None:
        """``messages``: (stamp relative to t0, Imu) in stamp order; each goes out in the step containing it."""
        h, queue = self.h, list(messages)
        for _ in range(int(round(seconds / STEP_S))):
            cycles = h.node.monitor.cycles
            h.clock(h.t + STEP_S)
            h.wait_for(lambda: h.node.now_s() >= h.t - 1e-6 or h._resend_clock(), what="clock")
            for key, value in zip(("speed", "grade", "payload"), self.point):
                h.pub[key].publish(h.pub[key].msg_type(data=float(value)))
            while queue and self.t0 + queue[0][0] <= h.t + 1e-9:
                self.pub.publish(queue.pop(0)[1])
                self.sent += 1
            if h.node.tracker is not None:
                h.wait_for(lambda: self.taken() >= self.sent, what="the IMU messages")
            h.wait_for(lambda: h.node.monitor.cycles > cycles, what="a cycle")

    def observed_statuses(self):
        return [st for arr in self.h.out["diagnostics"] for st in arr.status if st.name == OBSERVED]

    def close(self) -> None:
        self.h.close()


def record_messages(sim, t0_rel: float = 0.0):
    imu = sim.imu
    return [(t0_rel + float(t), imu_msg(0.0, a, w)) for t, a, w in zip(imu.t_s, imu.accel_mps2, imu.gyro_rad_s)]


def stamped(drive: ImuDrive, messages):
    for rel, m in messages:
        m.header.stamp = time_msg(drive.t0 + rel)
    return messages


def observed_rows(msg) -> dict[str, dict[str, float]]:
    """~/observed_modes -> label -> field -> value, checking the labelled layout on the way."""
    rows, cols = msg.layout.dim
    assert rows.label == "mode" and rows.size == len(OBSERVED_LABELS) and rows.stride == rows.size * cols.size
    assert cols.label.startswith(",".join(OBSERVED_FIELDS)) and cols.size == cols.stride == len(OBSERVED_FIELDS)
    assert len(msg.data) == rows.size * cols.size
    data = np.asarray(msg.data).reshape(rows.size, cols.size)
    return {OBSERVED_LABELS[int(r[-1])]: dict(zip(OBSERVED_FIELDS, r)) for r in data}


def core(overrides, point):
    truck, params = load_truck(None, overrides)
    speed, grade, payload = point
    return evaluate(truck.at_payload(payload * 1000), speed, grade_percent_to_rad(grade), 0.0,
                    MonitorSettings.from_params(params).model_options)


def test_unstable_truck_hop_detected():
    sim = simulated("unstable")
    assert sim.verdict == "UNSTABLE"
    d = ImuDrive({**UNSTABLE, "observe.window_s": 21.0, "observe.update_period_s": 1.0}, UNSTABLE_POINT)
    try:
        assert d.h.drv.count_subscribers("/imu") == 1
        d.run(23.0, stamped(d, record_messages(sim)))
        d.h.settle()
        assert d.h.out["verdict"][-1].data == "UNSTABLE"
        assert d.h.out["observed_modes"], "no ~/observed_modes"
        rows = [observed_rows(m) for m in d.h.out["observed_modes"]]
        hops = [r for r in rows if any(row["hop"] == 1.0 for row in r.values())]
        assert hops, [r["bounce"] for r in rows[-3:]]
        bounce = hops[-1]["bounce"]  # the hopping mode, where the model puts it
        assert bounce["predicted_frequency_hz"] == pytest.approx(model_modes(sim.model)["bounce"].frequency_hz, rel=5e-3)
        errors = [st for st in d.observed_statuses() if st.level == bytes([DiagnosticLevel.ERROR])]
        assert errors and errors[-1].message.startswith("hop detected: ")
        assert int(kv(errors[-1])["imu_accepted"]) > 2000
    finally:
        d.close()


def test_stable_truck_ok_with_the_models_frequencies():
    sim = simulated("stable")
    assert sim.verdict == "STABLE"
    truth = model_modes(sim.model)
    d = ImuDrive({**STABLE, "observe.update_period_s": 1.0}, STABLE_POINT)
    try:
        d.run(61.0, stamped(d, record_messages(sim)))
        d.h.settle()
        assert d.h.out["verdict"][-1].data == "STABLE"
        last = observed_rows(d.h.out["observed_modes"][-1])
        for label in OBSERVED_LABELS:
            assert last[label]["frequency_hz"] == pytest.approx(truth[label].frequency_hz, rel=0.02), label
            assert last[label]["predicted_frequency_hz"] == pytest.approx(truth[label].frequency_hz, rel=5e-3), label
            assert last[label]["hop"] == 0.0
        st = d.observed_statuses()[-1]
        assert st.level == bytes([DiagnosticLevel.OK]), st.message
        assert st.message.startswith("observed bounce") and ": agrees" in st.message
        assert kv(st)["state"] == "OK"
    finally:
        d.close()


def test_bad_imu_counted_margin_unchanged():
    sim = simulated("stable")
    imu = sim.imu
    d = ImuDrive({"observe.update_period_s": 0.5}, STABLE_POINT)
    try:
        d.run(0.5)  # before any IMU message: OK, it says so
        st = d.observed_statuses()[-1]
        assert st.level == bytes([DiagnosticLevel.OK]) and st.message.startswith("no IMU data on /imu")
        good = stamped(d, record_messages(sim, 0.5))[:200]  # 2 s
        bad: list = []
        counts = {"non_finite": 0, "out_of_range": 0, "out_of_order": 0}
        for k, (rel, m) in enumerate(good):
            bad.append((rel, m))
            if k % 10 == 3:
                bad.append((rel, imu_msg(d.t0 + rel + 0.001, (math.nan, 0.0, 9.8), imu.gyro_rad_s[k])))
                counts["non_finite"] += 1
            elif k % 10 == 6:
                bad.append((rel, imu_msg(d.t0 + rel + 0.001, (0.0, 0.0, 1e4), (0.0, math.inf, 0.0))))
                counts["non_finite"] += 1  # inf is non-finite before it is out of range
                bad.append((rel, imu_msg(d.t0 + rel + 0.002, (0.0, 0.0, 9.8), (0.0, 50.0, 0.0))))
                counts["out_of_range"] += 1
            elif k % 10 == 8:
                bad.append((rel, imu_msg(d.t0 + rel - 0.5, imu.accel_mps2[k], imu.gyro_rad_s[k])))  # back in time
                counts["out_of_order"] += 1
        d.run(2.5, bad)
        d.run(1.5)  # the IMU goes quiet: the observed modes go STALE, the margin does not care
        d.h.settle()
        v = core({}, STABLE_POINT)
        margins = [m.data for m in d.h.out["margin"]]
        assert len(margins) == d.h.node.monitor.cycles  # one every cycle, none held up
        assert all(m == pytest.approx(float(v.margin), rel=1e-9) for m in margins[4:])
        assert all(m.data == "STABLE" for m in d.h.out["verdict"][1:]) and d.h.out["verdict"][-1].data == "STABLE"
        assert d.h.status().level == bytes([DiagnosticLevel.OK])
        statuses = d.observed_statuses()
        vals = kv(statuses[-1])
        assert {k: int(vals[f"imu_rejected_{k}"]) for k in counts} == counts
        assert int(vals["imu_accepted"]) == len(good)
        assert statuses[-1].level == bytes([DiagnosticLevel.STALE]) and "IMU stale" in statuses[-1].message
        assert len(d.h.out["observed_modes"]) >= 6  # every 0.5 s
        for msg in d.h.out["observed_modes"]:
            assert all(math.isnan(row[f]) for row in observed_rows(msg).values()
                       for f in ("frequency_hz", "zeta", "envelope_growth_per_s"))
        # the last word: the observed status STALE "monitor stopped" with the others, no update after it
        d.h.node.publish_final_stale("(test)")
        updates = len(d.h.out["observed_modes"])
        d.h.clock(d.h.t + 1.0)
        d.h.spin(0.3)
        final = d.h.out["diagnostics"][-1]
        assert OBSERVED in {st.name for st in final.status}
        assert all(st.level == bytes([DiagnosticLevel.STALE]) and "monitor stopped (test)" in st.message
                   for st in final.status)
        assert kv(next(st for st in final.status if st.name == OBSERVED))["imu_accepted"] == "nan"
        assert len(d.h.out["observed_modes"]) == updates
    finally:
        d.close()


def test_observe_disabled_no_imu_no_status():
    d = ImuDrive({"observe.enabled": False}, STABLE_POINT, watch=False)
    try:
        assert d.h.node.tracker is None
        d.h.spin(0.3)
        assert d.h.drv.count_subscribers("/imu") == 0
        d.run(1.5)
        d.h.settle()
        assert d.h.out["diagnostics"] and not d.observed_statuses()
        assert not d.h.out["observed_modes"]
        assert d.h.out["verdict"][-1].data == "STABLE"
    finally:
        d.close()


def test_clock_jump_back_starts_a_new_window():
    """A looped bag with /clock: after the clock goes back the IMU's (earlier) stamps are a new window, not
    out-of-order samples of the old one."""
    sim = simulated("stable")
    d = ImuDrive({"observe.update_period_s": 0.5}, STABLE_POINT)
    try:
        d.run(1.0, stamped(d, record_messages(sim)[:100]))
        assert d.h.node.tracker.counts.accepted == 100
        d.h.clock(d.h.t - 20.0)
        d.h.wait_for(lambda: d.h.node.monitor.clock_resets == 1, what="reset")
        d.run(1.5, stamped(d, record_messages(sim, -19.0)[:100]))
        d.h.settle()
        c = d.h.node.tracker.counts  # the counts go on across the jump; the window starts again
        assert c.accepted == 200 and c.rejected["out_of_order"] == 0
        st = d.observed_statuses()[-1]
        assert kv(st)["imu_accepted"] == "200" and kv(st)["imu_rejected_out_of_order"] == "0"
        assert float(kv(st)["window_s"]) < 1.5  # only the samples after the jump
    finally:
        d.close()


def test_a_truck_with_only_speed_and_an_imu_is_monitored():
    """input.payload_source fixed and input.grade_source imu: no subscription on /grade or /payload, the grade from
    the IMU's longitudinal specific force (8 m/s steady on -8 %: f_x = g sin beta), the payload the parameter's."""
    from hop_monitor.model.truck import GRAVITY_MPS2
    beta = math.atan(-0.08)
    d = ImuDrive({"input.payload_source": "fixed", "input.payload_fixed_t": 227.0, "input.grade_source": "imu"},
                 (8.0, 0.0, 0.0))
    try:
        assert d.h.pub["grade"].get_subscription_count() == 0 and d.h.pub["payload"].get_subscription_count() == 0
        f = (GRAVITY_MPS2 * math.sin(beta), 0.0, GRAVITY_MPS2 * math.cos(beta))
        d.run(4.0, [(k / RATE_HZ, imu_msg(0.0, f, (0.0, 0.0, 0.0))) for k in range(int(4.0 * RATE_HZ))])
        r = d.h.node.last_result
        assert r.verdict.name != "STALE" and r.payload_kg == 227000.0, r.message
        assert abs(math.tan(r.grade_rad) - (-0.08)) < 0.005, math.tan(r.grade_rad)
        grade, payload = r.inputs[1], r.inputs[2]
        assert int(grade.level) == 0 and grade.message.startswith("fresh")
        assert payload.message.startswith("fixed at 227 t")
    finally:
        d.close()
