"""``hop-monitor demo``: the live node on synthetic telemetry, echoed like ``ros2 topic echo``.

Starts ``hop_monitor_node`` as its own process with ``use_sim_time``; this
process publishes ``/clock`` (running ``speedup`` times faster than the wall),
the haul-cycle telemetry on every input of ``monitor.INPUTS`` (``/speed``,
``/grade``, ``/payload``), and prints what the node publishes on ``~/margin``,
``~/verdict`` and ``/diagnostics``.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from typing import Callable

import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..bags import generate
from ..bags.messages import IMU_FRAME_ID, ImuCovariances, ImuFields, imu as imu_cdr
from ..bags.scenarios import scenario_imu
from ..errors import HopMonitorError
from ..monitor import IMU_INPUT, INPUTS, OUTPUTS, format_number as _fmt, output_channel
from .messages import float64, message_class
from .qos import qos_profile

__all__ = ["run_demo", "TelemetryPublisher", "ensure_local_discovery", "time_msg", "spawn_node", "stop_node"]


def ensure_local_discovery() -> None:
    """DDS discovery stays on this machine; pick a private domain unless one is set."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(20 + os.getpid() % 70))


def _yaml_float(x: float) -> str:
    """A float as ros2 topic echo prints it (YAML: .nan, .inf)."""
    if math.isnan(x):
        return ".nan"
    if math.isinf(x):
        return ".inf" if x > 0 else "-.inf"
    return repr(x)


def spawn_node(*ros_args: str) -> subprocess.Popen:
    """hop_monitor_node in its own process on sim time (this process drives /clock)."""
    return subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-p", "use_sim_time:=true",
                             *ros_args], env=dict(os.environ))


def stop_node(proc: subprocess.Popen, timeout_s: float = 10.0) -> bool:
    """SIGINT (the node publishes its final STALE and exits), SIGKILL if it does not: never left running.
    True if it exited on SIGINT (or had already exited), False if it had to be killed."""
    if proc.poll() is not None:
        return True
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
        return True
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return False


def time_msg(t_s: float) -> Time:
    """Seconds -> builtin_interfaces/Time, rounding to whole nanoseconds (carry included)."""
    sec, nsec = divmod(int(round(t_s * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


class TelemetryPublisher(Node):
    """Publishes /clock and a scenario's inputs (speed m/s, grade %, payload t: each input's default units)
    in each input's default message form, std_msgs/Float64, and (``imu``) the scenario truck's frame IMU
    (``bags.scenarios.scenario_imu``, the same series ``synth`` writes, stamped with sim time) as
    sensor_msgs/Imu on ``monitor.IMU_INPUT``'s topic. Beyond one period (``loops``) the IMU's period repeats."""

    def __init__(self, scenario: str = "haul_cycle", seed: int = 0, loops: int = 1, rate_hz: float = 20.0,
                 imu: bool = True, **kw) -> None:
        super().__init__("hop_monitor_telemetry", **kw)
        self.tel = generate(scenario, seed=seed, loops=loops, rate_hz=rate_hz)
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        assert all(ch.forms[0].msgtype == "std_msgs/msg/Float64" for ch in INPUTS), "telemetry is published as Float64"
        self.pubs = {ch.name: self.create_publisher(message_class(ch.forms[0].msgtype), ch.topic, qos_profile(ch.qos))
                     for ch in INPUTS}
        self.index = 0
        self.t0 = 1000.0  # sim time at scenario start (non-zero: 0 means "unset" in ROS)
        self.imu = scenario_imu(scenario, seed=seed) if imu else None  # one period (IMU_STREAM: its own stream)
        self.imu_pub = None
        self.imu_index = 0
        if self.imu is not None:
            from sensor_msgs.msg import Imu
            assert IMU_INPUT.msgtype == "sensor_msgs/msg/Imu", "the IMU is published as sensor_msgs/Imu"
            self.imu_pub = self.create_publisher(Imu, IMU_INPUT.topic, qos_profile(IMU_INPUT.qos))
            d = self.imu
            self._imu_cov = ImuCovariances.diagonal(d.orientation_variance_rad2, d.gyro_variance_rad2_s2,
                                                    d.accel_variance_mps2_sq)
            self._imu_series = (d.imu.orientation_xyzw, d.imu.gyro_rad_s, d.imu.accel_mps2)
            self._imu_period_samples = d.imu.t_s.size - 1  # the lap's last sample is the next lap's first
            self._imu_rate_hz = (d.imu.t_s.size - 1) / float(d.imu.t_s[-1] - d.imu.t_s[0])
            self._imu_count = int(round(self.tel.duration_s * self._imu_rate_hz)) + 1

    @property
    def done(self) -> bool:
        return self.index >= len(self.tel.t_s)

    def rewind(self) -> None:
        """Start the scenario over (after the samples published while waiting for subscribers)."""
        self.index = 0
        self.imu_index = 0

    def advance_to(self, t_scenario: float) -> None:
        """Publish the clock at ``t_scenario`` and every sample up to it."""
        self.pub_clock.publish(Clock(clock=time_msg(self.t0 + t_scenario)))
        tel = self.tel
        while self.index < len(tel.t_s) and tel.t_s[self.index] <= t_scenario:
            i = self.index
            for key, pub in self.pubs.items():
                if tel.sent[key][i]:
                    pub.publish(float64(float(tel.meas[key][i])))
            self.index += 1
        if self.imu is not None:
            q, w, a = self._imu_series
            while self.imu_index < self._imu_count and self.imu_index / self._imu_rate_hz <= t_scenario:
                j = self.imu_index
                i = j if j <= self._imu_period_samples else j % self._imu_period_samples
                fields = ImuFields(q[i], w[i], a[i], self._imu_cov, IMU_FRAME_ID)
                stamp_ns = int(round((self.t0 + j / self._imu_rate_hz) * 1e9))
                self.imu_pub.publish(imu_cdr(fields, stamp_ns))  # already CDR: published as-is
                self.imu_index += 1


class _Echo(Node):
    """Subscribes to the outputs named in ``handlers`` (output name -> callback), each with its QoS."""

    def __init__(self, handlers: dict[str, Callable], **kw) -> None:
        super().__init__("hop_monitor_demo_echo", **kw)
        for ch in OUTPUTS:
            if ch.name in handlers:
                self.create_subscription(message_class(ch.msgtype), ch.resolved(), handlers[ch.name],
                                         qos_profile(ch.qos))


def run_demo(duration_s: float | None = None, forever: bool = False, speedup: float = 10.0,
             echo_period_s: float = 5.0, out=sys.stdout) -> int:
    """Run the demo; prints the echo stream and returns 0 on a clean run."""
    if not (isinstance(speedup, (int, float)) and math.isfinite(speedup) and speedup > 0):
        # 0 would freeze sim time (the demo never ends), < 0 run it backwards
        raise HopMonitorError(f"speedup {speedup!r} must be a finite number > 0")
    ensure_local_discovery()
    node_proc = spawn_node()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    state = {"sim_t": 0.0, "last_echo": -1e9, "verdicts": [], "margin": None}
    margin_topic, verdict_topic = output_channel("margin").resolved(), output_channel("verdict").resolved()

    def on_margin(msg) -> None:  # std_msgs/Float64
        state["margin"] = msg.data

    def on_diag(msg) -> None:  # diagnostic_msgs/DiagnosticArray
        # The node publishes a cycle's margin, then (at 1 Hz and on every change) its diagnostics:
        # the comment is that status's message, shown only beside the margin of the same cycle
        # (its "margin" key-value formats the same number), and never cut.
        m = state["margin"]
        if m is None or state["sim_t"] - state["last_echo"] < echo_period_s:
            return
        for st in msg.status:
            if st.name.endswith(": power hop"):
                kv = {v.key: v.value for v in st.values}
                if kv.get("margin") == _fmt(m):
                    state["last_echo"] = state["sim_t"]
                    print(f"# {margin_topic}  (t = {state['sim_t']:6.1f} s)   {st.message}", file=out)
                    print(f"data: {_yaml_float(m)}\n---", file=out, flush=True)

    def on_verdict(msg) -> None:  # std_msgs/String
        state["verdicts"].append((round(state["sim_t"], 1), msg.data))
        print(f"# {verdict_topic}  (t = {state['sim_t']:6.1f} s)", file=out)
        print(f"data: {msg.data}\n---", file=out, flush=True)

    pub = TelemetryPublisher(context=ctx, loops=1000 if forever else 1)
    echo = _Echo({"margin": on_margin, "verdict": on_verdict, "diagnostics": on_diag}, context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(pub)
    executor.add_node(echo)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    try:
        # wait until the node is up and subscribed (discovery on loopback)
        deadline = time.monotonic() + 30
        while (any(p.get_subscription_count() == 0 for p in pub.pubs.values())
               or echo.count_publishers(margin_topic) == 0):
            if time.monotonic() > deadline or node_proc.poll() is not None:
                print("hop-monitor demo: error: hop_monitor_node did not come up", file=sys.stderr)
                return 1
            pub.advance_to(0.0)
            executor.spin_once(timeout_sec=0.05)
        end = duration_s if duration_s is not None else pub.tel.duration_s
        if forever:
            end = math.inf
        print(f"# hop_monitor demo: scenario haul_cycle, {'until Ctrl-C' if forever else f'{end:.0f} s'} of "
              f"telemetry at {speedup:g}x (ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, LOCALHOST discovery)",
              file=out, flush=True)
        wall0 = time.monotonic()
        while not stop and not pub.done:
            t = (time.monotonic() - wall0) * speedup
            if t > end:
                break
            state["sim_t"] = t
            pub.advance_to(t)
            executor.spin_once(timeout_sec=0.005)
        # let the last outputs arrive
        settle = time.monotonic() + 0.5
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        seq = " -> ".join(v for _, v in state["verdicts"])
        print(f"# verdict sequence: {seq}", file=out, flush=True)
        return 0
    finally:
        stop_node(node_proc)
        executor.shutdown()
        pub.destroy_node()
        echo.destroy_node()
        rclpy.try_shutdown(context=ctx)
