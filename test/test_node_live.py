"""The live node over real DDS: outputs against the core, hysteresis, staleness, QoS, params, sim time."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64, String

from hop_monitor.monitor import MonitorSettings
from hop_monitor.monitor import output_channel
from hop_monitor.ros.qos import qos_profile
from hop_monitor.model.operating_point import grade_percent_to_rad
from hop_monitor.model.stability import DiagnosticLevel, evaluate
from hop_monitor.model.truck import load_truck
from ros_harness import Harness, is_nan, kv

pytestmark = pytest.mark.ros

UNSTABLE = {"truck.tyre_damping_front_n_s_per_m": 5000.0, "truck.tyre_damping_rear_n_s_per_m": 5000.0,
            "truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
            "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}


def core_margin(overrides, speed, grade_pct, payload_t):
    truck, params = load_truck(None, overrides)
    v = evaluate(truck.at_payload(payload_t * 1000), speed, grade_percent_to_rad(grade_pct), 0.0,
                 MonitorSettings.from_params(params).model_options)
    return v


@pytest.mark.parametrize("overrides,speed,grade,payload,verdict,level", [
    ({}, 12.0, 0.0, 0.0, "STABLE", DiagnosticLevel.OK),
    ({}, 11.1, -10.0, 227.0, "POTENTIALLY_UNSTABLE", DiagnosticLevel.WARN),
    (UNSTABLE, 15.6, -16.0, 227.0, "UNSTABLE", DiagnosticLevel.ERROR),
])
def test_outputs_match_the_core(overrides, speed, grade, payload, verdict, level):
    h = Harness(overrides=overrides)
    try:
        h.run(1.5, speed, grade, payload)
        h.settle()
        v = core_margin(overrides, speed, grade, payload)
        assert h.out["verdict"][-1].data == verdict
        assert h.out["margin"][-1].data == pytest.approx(float(v.margin), rel=1e-9)
        st = h.status()
        assert st.level == bytes([level]) and st.hardware_id == "reference-250t"
        vals = kv(st)
        assert float(vals["margin"]) == pytest.approx(float(v.margin), rel=1e-3)
        assert float(vals["frequency_hz"]) == pytest.approx(float(v.frequency_hz), rel=1e-3)
        for key in ("zeta_min", "growth_rate_per_s", "D", "H_hat", "load_front_n", "mu", "slip", "power_w",
                    "speed_age_s", "payload_rejected"):
            assert key in vals
        modes = h.out["modes"][-1]
        assert modes.layout.dim[1].size == 6 and len(modes.data) == 6 * modes.layout.dim[0].size
        assert modes.data[2] == pytest.approx(float(v.zeta_min), rel=1e-9)  # least damped first
        assert {s.name for s in h.out["diagnostics"][-1].status} >= {"/hop_monitor: input /speed"}
        assert h.out["robust_margin"][-1].data <= h.out["margin"][-1].data
    finally:
        h.close()


# front much stiffer than rear: loaded on +16 % the band starts at about 40 km/h
DRIVING = {"truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 2.25e6}


@pytest.mark.parametrize("harness", [dict(overrides=DRIVING)], indirect=True)
def test_hysteresis_no_flapping_on_dithering_signal(harness):
    h = harness
    speeds = np.linspace(8.0, 15.0, 700)
    v = core_margin(DRIVING, speeds, 16.0, 227.0)
    assert v.margin[0] > 0 > v.margin[-1]
    edge = float(speeds[np.argmax(v.margin <= 0)])
    rng = np.random.default_rng(0)
    h.run(1.0, edge - 1.5, 16.0, 227.0)
    h.run(8.0, lambda t: edge + rng.uniform(-0.05, 0.05), 16.0, 227.0)  # dithers across margin = 0
    h.settle()
    margins = [m.data for m in h.out["margin"][-140:]]
    assert min(margins) < 0 < max(margins)  # the raw margin really crosses the threshold
    verdicts = [m.data for m in h.out["verdict"]]
    assert verdicts[-1] == "POTENTIALLY_UNSTABLE"
    assert verdicts.count("POTENTIALLY_UNSTABLE") == 1  # entered once, never cleared inside the band


def test_stale_input_then_recovery(harness):
    h = harness
    h.run(1.0, 12.0, 0.0, 0.0)
    cycles_before = h.node.monitor.cycles
    h.run(1.2, 12.0, None, 0.0)  # grade goes silent; timeout 1.0 s
    h.settle()
    assert h.out["verdict"][-1].data == "STALE"
    stale_at = next(i for i, m in enumerate(h.out["margin"]) if i >= cycles_before and is_nan(m.data))
    assert (stale_at - cycles_before + 1) * 0.05 <= 1.0 + 0.05 + 1e-9  # timeout + one cycle
    assert is_nan(h.out["robust_margin"][-1].data) and is_nan(h.out["max_safe_speed"][-1].data)
    assert h.status().level == bytes([DiagnosticLevel.STALE])
    assert h.status("/hop_monitor: input /grade").level == bytes([DiagnosticLevel.STALE])
    h.run(0.5, 12.0, 0.0, 0.0)
    h.settle()
    assert h.out["verdict"][-1].data == "STABLE" and math.isfinite(h.out["margin"][-1].data)


def test_bad_payload_rejected_counted_margin_unaffected(harness):
    h = harness
    h.run(1.0, 11.0, -5.0, 100.0)
    for bad in (float("nan"), float("inf"), -400.0):
        h.step(11.0, -5.0, bad)
    h.run(0.5, 11.0, -5.0, 100.0)
    h.settle()
    v = core_margin({}, 11.0, -5.0, 100.0)
    assert h.out["margin"][-1].data == pytest.approx(float(v.margin), rel=1e-9)
    assert all(math.isfinite(m.data) for m in h.out["margin"][5:])  # first cycles: inputs not all in yet
    h.run(1.1, 11.0, -5.0, 100.0)  # past the 1 s diagnostics period
    h.settle()
    assert int(kv(h.status())["payload_rejected"]) >= 3  # (+ duplicates: same value, same receipt stamp)
    vals = kv(h.status("/hop_monitor: input /payload"))
    assert vals["rejected_non_finite"] == "2" and vals["rejected_out_of_range"] == "1"


def test_late_subscriber_gets_latched_verdict(harness):
    h = harness
    h.run(1.0, 11.1, -10.0, 227.0)
    h.settle()
    late = []
    h.drv.create_subscription(String, "/hop_monitor/verdict", lambda m: late.append(m.data),
                              qos_profile(output_channel("verdict").qos))
    h.wait_for(lambda: late, what="latched verdict")
    assert late == ["POTENTIALLY_UNSTABLE"]


@pytest.mark.parametrize("harness", [dict(namespace="/truck7", remap=["speed:=/can/ground_speed"],
                                          inputs={"speed": "/can/ground_speed", "grade": "/truck7/grade",
                                                  "payload": "/truck7/payload"})], indirect=True)
def test_remapped_and_namespaced_topics(harness):
    h = harness
    assert h.node.resolve_topic_name("speed") == "/can/ground_speed"
    assert h.node.resolve_topic_name("~/margin") == "/truck7/hop_monitor/margin"
    h.run(1.0, 12.0, 0.0, 0.0)
    h.settle()
    assert h.out["verdict"][-1].data == "STABLE"
    assert h.status("/truck7/hop_monitor: input /can/ground_speed") is not None


def test_parameters_refused_with_reason_and_live_ones_apply(harness):
    h = harness
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(h.drv, "/hop_monitor")
    h.wait_for(lambda: client.services_are_ready(), what="parameter services")

    def set_(name, value):
        fut = client.set_parameters([Parameter(name, value=value)])
        h.wait_for(fut.done, what="set_parameters")
        return fut.result().results[0]

    bad = set_("monitor.zeta_sm", 0.9)
    assert not bad.successful and "monitor.zeta_sm" in bad.reason
    ro = set_("truck.mass_full_kg", 400000.0)
    assert not ro.successful and "read" in ro.reason.lower()
    wrong = set_("monitor.enter_cycles", 0)
    assert not wrong.successful
    ok = set_("monitor.zeta_sm", 0.02)
    assert ok.successful and h.node.monitor.settings.zeta_sm == 0.02
    h.run(0.3, 11.1, -10.0, 227.0)
    h.settle()
    v = evaluate(h.node.truck.at_payload(227e3), 11.1, grade_percent_to_rad(-10.0), 0.0,
                 h.node.monitor.settings.model_options)
    assert h.out["margin"][-1].data == pytest.approx(float(v.margin), rel=1e-9)
    assert float(v.zeta_min) - 0.02 == pytest.approx(h.out["margin"][-1].data)


def test_sim_time_drives_the_cycle(harness):
    h = harness
    h.run(0.5, 12.0, 0.0, 0.0)
    n = h.node.monitor.cycles
    h.spin(0.5)  # wall time passes, /clock does not: no cycles
    assert h.node.monitor.cycles == n
    assert abs(h.node.now_s() - h.t) < 1e-6
    h.run(0.5, 12.0, 0.0, 0.0)
    assert h.node.monitor.cycles == n + 10


def test_backward_clock_jump_resets(harness):
    h = harness
    h.run(1.0, 11.1, -10.0, 227.0)
    assert h.node.monitor.hysteresis.active
    h.clock(h.t - 100.0)
    h.wait_for(lambda: h.node.monitor.clock_resets == 1, what="reset on backward jump")
    assert not h.node.monitor.hysteresis.active
    h.run(1.0, 11.1, -10.0, 227.0)  # the timer keeps running after the jump
    h.settle()
    assert kv(h.status())["clock_resets"] == "1"
    assert h.out["verdict"][-1].data == "POTENTIALLY_UNSTABLE"


def test_input_qos_override_is_applied():
    """qos_overrides./speed.subscription.reliability:=reliable: a best-effort publisher no longer matches."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from hop_monitor.ros.node import HopMonitorNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = HopMonitorNode(context=ctx, parameter_overrides=[
        Parameter("qos_overrides./speed.subscription.reliability", value="reliable")])
    drv = rclpy.create_node("qos_probe", context=ctx)
    try:
        sub = next(s for s in node.subscriptions if s.topic_name == "/speed")
        assert sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        grade = next(s for s in node.subscriptions if s.topic_name == "/grade")
        assert grade.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT  # others keep sensor-data QoS
        best_effort = drv.create_publisher(Float64, "/speed", QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
        reliable = drv.create_publisher(Float64, "/speed", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(drv)
        deadline = time.monotonic() + 10
        while reliable.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert reliable.get_subscription_count() == 1
        assert best_effort.get_subscription_count() == 0  # incompatible with the overridden subscription
        ex.shutdown()
    finally:
        drv.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("harness", [dict(overrides={"input.speed_type": "odometry", "input.grade_unit": "degrees",
                                                     "input.payload_unit": "kg"},
                                          inputs={"grade": "/grade", "payload": "/payload"})], indirect=True)
def test_odometry_speed_degrees_and_kg_inputs(harness):
    """Other input types and units give the margin of the same operating point in default units."""
    from nav_msgs.msg import Odometry

    from hop_monitor.ros.demo import time_msg
    h = harness
    pub = h.drv.create_publisher(Odometry, "/speed", qos_profile_sensor_data)
    h.wait_for(lambda: pub.get_subscription_count() > 0, what="odometry subscription")
    grade_deg = math.degrees(math.atan(-0.10))  # -10 %
    for _ in range(30):
        m = Odometry()
        m.header.stamp = time_msg(h.t + 0.05)
        m.twist.twist.linear.x = 11.1
        pub.publish(m)
        h.step(None, grade_deg, 227_000.0)
    h.settle()
    v = core_margin({}, 11.1, -10.0, 227.0)
    assert h.out["margin"][-1].data == pytest.approx(float(v.margin), rel=1e-9)
    assert h.out["verdict"][-1].data == "POTENTIALLY_UNSTABLE"
