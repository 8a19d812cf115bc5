"""Fault injection on the live node: each case checks diagnostics, counters, and that the node still answers."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64, String

from hop_monitor.monitor import output_channel
from hop_monitor.ros.qos import qos_profile
from hop_monitor.ros.demo import time_msg
from hop_monitor.model.stability import DiagnosticLevel
from ros_harness import Harness, kv

pytestmark = pytest.mark.ros


def still_answers(h: Harness) -> None:
    """The node keeps cycling and publishing after the fault."""
    n = len(h.out["margin"])
    h.run(0.5, 11.0, -5.0, 100.0)
    h.settle()
    assert len(h.out["margin"]) >= n + 10 and math.isfinite(h.out["margin"][-1].data)
    assert h.out["verdict"][-1].data in ("STABLE", "POTENTIALLY_UNSTABLE")


@pytest.mark.parametrize("harness", [dict(overrides={"input.speed_type": "twist_stamped"},
                                          inputs={"grade": "/grade", "payload": "/payload"})], indirect=True)
def test_out_of_order_duplicated_and_future_stamps(harness):
    h = harness
    pub = h.drv.create_publisher(TwistStamped, "/speed", qos_profile_sensor_data)
    h.wait_for(lambda: pub.get_subscription_count() > 0, what="twist subscription")

    def speed(stamp_s: float, v: float = 11.0) -> None:
        m = TwistStamped()
        m.header.stamp = time_msg(stamp_s)
        m.twist.linear.x = v
        pub.publish(m)

    for _ in range(30):
        speed(h.t + 0.05)
        h.step(None, -5.0, 100.0)
    t = h.t
    speed(t - 5.0)  # older than the last accepted: out of order
    speed(t)  # the last one again, twice: duplicates
    speed(t)
    speed(t + 60.0)  # a stamp a minute ahead of the clock
    for _ in range(20):
        speed(h.t + 0.05)
        h.step(None, -5.0, 100.0)
    h.settle()
    st = kv(h.status("/hop_monitor: input /speed"))
    assert st["rejected_out_of_order"] == "1" and st["rejected_future_stamp"] == "1"
    assert int(st["rejected_duplicate"]) >= 1
    assert h.out["verdict"][-1].data == "STABLE" and math.isfinite(h.out["margin"][-1].data)


def test_clock_jumps_back_and_forward(harness):
    h = harness
    h.run(1.0, 11.0, -5.0, 100.0)
    h.clock(h.t + 30.0)  # forward: everything is old now
    h.step(None, None, None)
    h.settle()
    assert h.out["verdict"][-1].data == "STALE" and math.isnan(h.out["margin"][-1].data)
    h.run(0.5, 11.0, -5.0, 100.0)
    h.clock(h.t - 20.0)  # back
    h.wait_for(lambda: h.node.monitor.clock_resets == 1, what="reset")
    still_answers(h)
    assert kv(h.status())["clock_resets"] == "1"


def test_bad_parameter_update_refused_and_node_answers(harness):
    h = harness
    h.run(0.5, 11.0, -5.0, 100.0)
    res = h.node.set_parameters([Parameter("monitor.hysteresis", value=-1.0)])[0]
    assert not res.successful and "monitor.hysteresis" in res.reason and "out of range" in res.reason
    res = h.node.set_parameters([Parameter("monitor.enter_cycles", value="three")])[0]
    assert not res.successful and "monitor.enter_cycles = 'three' has the wrong type" in res.reason
    res = h.node.set_parameters([Parameter("monitor.rate_hz", value=50.0)])[0]
    assert not res.successful and "read-only" in res.reason.lower()
    assert h.node.monitor.settings.hysteresis == 0.01
    still_answers(h)


@pytest.mark.slow
def test_burst_of_2000_messages_per_second(harness):
    h = harness
    h.run(0.5, 11.0, -5.0, 100.0)
    cycles0 = h.node.monitor.cycles
    n_margin0 = len(h.out["margin"])
    sent = 0
    t_start = time.monotonic()
    k = 0
    steps = 0
    while time.monotonic() - t_start < 10.0:  # 100 speed messages per 50 ms of wall time: 2,000/s
        for _ in range(100):
            h.pub["speed"].publish(Float64(data=11.0 + 1e-4 * (k % 7)))
            k += 1
        sent += 100
        h.step(None, -5.0, 100.0)
        steps += 1
        pause = t_start + steps * 0.05 - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    elapsed = time.monotonic() - t_start
    cycles = h.node.monitor.cycles - cycles0
    h.settle()
    f = h.node.monitor.filters["speed"]
    seen = f.accepted + sum(f.rejected.values())
    # the burst is far above the 50 Hz design rate even where a loaded machine slows the publisher itself
    assert sent / elapsed >= 500, sent / elapsed
    assert cycles >= steps  # the node ran a cycle for every 50 ms (sim-time) step of the burst
    # sensor-data QoS is best effort, depth 5: DDS keeps the newest of each spurt; what the node
    # sees is all accounted for (accepted, or rejected with a reason), and speed never went stale
    assert f.accepted >= steps and seen >= f.accepted
    during = [m.data for m in h.out["margin"][n_margin0:n_margin0 + steps]]
    assert len(during) >= 0.9 * steps and all(math.isfinite(x) for x in during)
    vals = kv(h.status("/hop_monitor: input /speed"))
    assert int(vals["accepted"]) <= f.accepted
    still_answers(h)


# ---------------------------------------------------------------- real processes
def _start_node(*extra):
    return subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", *extra], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


class _Listener:
    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("fault_listener", context=self.ctx)
        self.diag: list = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append,
                                      qos_profile(output_channel("diagnostics").qos))
        self.verdicts: list[str] = []
        self.node.create_subscription(String, "/hop_monitor/verdict", lambda m: self.verdicts.append(m.data),
                                      qos_profile(output_channel("verdict").qos))
        self.pubs = {k: self.node.create_publisher(Float64, k, qos_profile_sensor_data) for k in ("speed", "grade", "payload")}
        self.ex = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def main_status(self):
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name == "/hop_monitor: power hop":
                    return st
        return None

    def spin_until(self, cond, timeout, what, feed=True):
        deadline = time.monotonic() + timeout
        last = 0.0
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            if feed and time.monotonic() - last > 0.05:
                values = {"speed": 11.0, "grade": -10.0, "payload": 227.0}  # loaded: WARN (inherent)
                for k, p in self.pubs.items():
                    p.publish(Float64(data=values[k]))
                last = time.monotonic()
            self.ex.spin_once(timeout_sec=0.01)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_exits_cleanly_with_final_stale(sig):
    proc = _start_node("-p", "monitor.diagnostics_period_s:=0.2")
    lis = _Listener()
    try:
        lis.spin_until(lambda: (st := lis.main_status()) is not None and st.level == bytes([DiagnosticLevel.WARN]),
                       30, "a running verdict")
        proc.send_signal(sig)
        # the inputs keep coming while the node stops (a truck does not stop its sensors): no cycle may
        # follow the final STALE, or a late subscriber sees the dead node's verdict latched (it did)
        lis.spin_until(lambda: proc.poll() is not None, 15, "the node to exit")
        rc = proc.returncode
        end = time.monotonic() + 0.5
        lis.spin_until(lambda: time.monotonic() > end, 5, "the last messages", feed=False)
        st = lis.main_status()
        assert rc == 0, proc.stderr.read().decode()
        assert st.level == bytes([DiagnosticLevel.STALE]) and signal.Signals(sig).name in st.message
        assert lis.verdicts and lis.verdicts[-1] == "STALE", lis.verdicts[-5:]
        assert "Traceback" not in proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
        lis.close()


def test_publisher_dies_mid_run():
    proc = _start_node("-p", "monitor.diagnostics_period_s:=0.2")
    lis = _Listener()
    code = ("import os, time, rclpy\n"
            "from std_msgs.msg import Float64\nfrom rclpy.qos import qos_profile_sensor_data\n"
            "rclpy.init(); n = rclpy.create_node('doomed')\n"
            "p = n.create_publisher(Float64, 'grade', qos_profile_sensor_data)\n"
            "while True:\n    p.publish(Float64(data=-10.0)); time.sleep(0.02)\n")
    doomed = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
    try:
        lis.pubs.pop("grade")  # only the doomed process sends grade now

        def level(want):
            st = lis.main_status()
            return st is not None and st.level == bytes([want])
        lis.spin_until(lambda: level(DiagnosticLevel.WARN), 30, "a running verdict")
        doomed.kill()  # SIGKILL: no goodbye
        t0 = time.monotonic()
        lis.spin_until(lambda: level(DiagnosticLevel.STALE), 5, "STALE after the publisher died")
        assert time.monotonic() - t0 < 1.0 + 1.5  # input timeout 1 s (+ cycle, diagnostics period, loaded CI)
        assert "grade" in lis.main_status().message
        # the node still answers: a new grade publisher brings it back
        lis.pubs["grade"] = lis.node.create_publisher(Float64, "grade", qos_profile_sensor_data)
        lis.spin_until(lambda: level(DiagnosticLevel.WARN), 15, "recovery")
        assert proc.poll() is None
    finally:
        doomed.kill()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=15)
        lis.close()
