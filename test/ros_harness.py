"""Drive a real HopMonitorNode over DDS from a test: sim-time /clock, inputs, recorded outputs.

Everything runs in one private rclpy Context (LOCALHOST discovery, private
domain from conftest). Waits are on conditions with wall-clock deadlines.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from hop_monitor.monitor import INPUTS, OUTPUTS
from hop_monitor.ros.demo import time_msg
from hop_monitor.ros.messages import message_class
from hop_monitor.ros.node import HopMonitorNode
from hop_monitor.ros.qos import qos_profile

DT = 0.05


class Harness:
    def __init__(self, *, overrides: dict[str, Any] | None = None, namespace: str = "", remap: list[str] | None = None,
                 sim_time: bool = True, inputs: dict[str, str] | None = None) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        if sim_time:
            params.append(Parameter("use_sim_time", value=True))
        cli = ["--ros-args"] + [a for r in (remap or []) for a in ("-r", r)] if remap else None
        self.node = HopMonitorNode(context=self.ctx, namespace=namespace, parameter_overrides=params, cli_args=cli)
        self.drv = rclpy.create_node("test_driver", context=self.ctx)
        ns = namespace.rstrip("/")
        topics = inputs or {ch.name: f"{ns}/{ch.topic}" for ch in INPUTS}
        qos = {ch.name: ch.qos for ch in INPUTS}
        self.pub = {k: self.drv.create_publisher(Float64, t, qos_profile(qos[k])) for k, t in topics.items()}
        self.pub_clock = self.drv.create_publisher(Clock, "/clock", 10)
        self.out: dict[str, list] = {ch.name: [] for ch in OUTPUTS}  # every output, by name
        base = f"{ns}/hop_monitor"
        for ch in OUTPUTS:
            self.drv.create_subscription(message_class(ch.msgtype), ch.resolved(base), self._rec(ch.name),
                                         qos_profile(ch.qos))
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.drv)
        self.t = 1000.0
        read = {ch.name for ch in INPUTS if ch.from_topic(dict(overrides or {}))}  # not fixed, not from the IMU
        self.wait_for(lambda: all(p.get_subscription_count() > 0 for k, p in self.pub.items() if k in read)
                      and (not sim_time or self.pub_clock.get_subscription_count() > 0)
                      and self.drv.count_publishers(f"{base}/margin") > 0, what="discovery")

    def _rec(self, name: str) -> Callable:
        return lambda msg: self.out[name].append(msg)

    def spin(self, seconds: float = 0.05) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.005)

    def wait_for(self, cond: Callable[[], bool], timeout: float = 15.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what} (sim t {self.t:.3f}, node clock {self.node.now_s():.3f}, cycles {self.node.monitor.cycles})")
            self.ex.spin_once(timeout_sec=0.01)

    def clock(self, t: float) -> None:
        self.t = t
        self.pub_clock.publish(Clock(clock=time_msg(t)))

    def _resend_clock(self) -> bool:
        self.pub_clock.publish(Clock(clock=time_msg(self.t)))
        return False

    def step(self, speed: float | None, grade: float | None, payload: float | None) -> None:
        """Advance sim time one cycle: clock, then inputs (None = silent); wait for the cycle."""
        cycles = self.node.monitor.cycles
        self.clock(self.t + DT)
        # wait until the node's clock has the new time before sending inputs stamped at receipt
        # (/clock is best effort on the node side: resend until it lands)
        self.wait_for(lambda: self.node.now_s() >= self.t - 1e-6 or self._resend_clock(), what="clock")
        for key, val in (("speed", speed), ("grade", grade), ("payload", payload)):
            if val is not None:
                self.pub[key].publish(Float64(data=float(val)))
        self.wait_for(lambda: self.node.monitor.cycles > cycles, what="a cycle")
        self.spin(0.002)

    def run(self, seconds: float, speed, grade, payload) -> None:
        for _ in range(int(round(seconds / DT))):
            k = self.t
            self.step(*(v(k) if callable(v) else v for v in (speed, grade, payload)))

    def settle(self) -> None:
        """Wait until every cycle's margin has arrived (reliable QoS: none is lost)."""
        self.wait_for(lambda: len(self.out["margin"]) >= self.node.monitor.cycles, timeout=5.0, what="outputs")
        self.spin(0.02)

    def status(self, name: str = "/hop_monitor: power hop"):
        for arr in reversed(self.out["diagnostics"]):
            for st in arr.status:
                if st.name == name:
                    return st
        return None

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self.drv.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def kv(status) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def is_nan(x: float) -> bool:
    return isinstance(x, float) and math.isnan(x)
