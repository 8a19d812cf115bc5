"""Benchmark: the node's cycle time and its end-to-end latency on loopback.

1. Per-cycle compute over 10,000 cycles (estimate + verdict + max-safe-speed scan + robust margin +
   message building and publishing, in a real HopMonitorNode), p50/p99, against the design's budget
   (cycle p99 < 2 ms; robust margin over 243 cases < 10 ms), with the node's filterpy input filters.
   Side by side in the same run: the same cycle on the compiled filters, with a 1-member uncertainty
   set (robust margin off), and a bare eigenvalue call on one case.
2. End-to-end latency: hop_monitor_node in its own process; this process publishes speed/grade/
   payload at 50 Hz and toggles speed between two values; latency = first changed ~/margin received
   minus the first publish of the new value (includes the wait for the node's next timer tick).

    ./dev.sh bench node_bench [--cycles N] [--latency-steps N]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import signal
import subprocess
import sys
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from hop_monitor.monitor import output_channel  # noqa: E402
from hop_monitor.ros.node import HopMonitorNode  # noqa: E402
from hop_monitor.ros.qos import qos_profile  # noqa: E402
from hop_monitor.model.stability import evaluate  # noqa: E402


def pct(x, q):
    return float(np.percentile(np.asarray(x) * 1e3, q))


def cycle_times(n: int, levels: int, backend: str = "filterpy") -> np.ndarray:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = HopMonitorNode(context=ctx, parameter_overrides=[Parameter("monitor.uncertainty_levels", value=levels),
                                                             Parameter("monitor.rate_hz", value=0.1),
                                                             Parameter("estimator.backend", value=backend)])
    assert node.monitor.settings.estimator_backend == backend
    mon = node.monitor
    gc.freeze()  # as hop_monitor.ros.node.main() does after start-up
    out = np.empty(n)
    rng = np.random.default_rng(0)
    try:
        for k in range(n + 200):
            t = k * 0.05
            t0 = time.perf_counter()
            mon.feed("speed", t, 11.0 + 0.05 * rng.normal(), t)
            mon.feed("grade", t, math.atan(-0.10 + 0.002 * rng.normal()), t)
            mon.feed("payload", t, 227e3 + 2000 * rng.normal(), t)
            node.publish_result(mon.step(t))
            if k >= 200:
                out[k - 200] = time.perf_counter() - t0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return out


def latency(steps: int, rate_hz: float) -> np.ndarray:
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-p",
                             f"monitor.rate_hz:={rate_hz}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("latency_probe", context=ctx)
    pubs = {k: node.create_publisher(Float64, k, qos_profile_sensor_data) for k in ("speed", "grade", "payload")}
    got: list[tuple[float, float]] = []
    node.create_subscription(Float64, "/hop_monitor/margin", lambda m: got.append((time.perf_counter(), m.data)),
                             qos_profile(output_channel("margin").qos))
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    lat = []
    try:
        deadline = time.monotonic() + 30
        while pubs["speed"].get_subscription_count() == 0 or node.count_publishers("/hop_monitor/margin") == 0:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError("node did not come up")
        speeds = (11.0, 11.2)  # inside the innovation gate: a 4 m/s jump would wait for step detection
        last_pub = 0.0

        def publish(v):
            pubs["speed"].publish(Float64(data=v))
            pubs["grade"].publish(Float64(data=-10.0))
            pubs["payload"].publish(Float64(data=227.0))

        k = 0
        value = speeds[0]
        t_switch = None
        steady = None
        rng = np.random.default_rng(1)
        settle_until = time.perf_counter() + 1.5
        while len(lat) < steps:
            now = time.perf_counter()
            if now - last_pub >= 0.02:  # 50 Hz inputs
                publish(value)
                last_pub = now
            ex.spin_once(timeout_sec=0.001)
            if t_switch is None and now > settle_until and got:
                steady = got[-1][1]
                k += 1
                value = speeds[k % 2]
                got.clear()
                publish(value)
                t_switch = last_pub = time.perf_counter()
            elif t_switch is not None:
                changed = [t for t, m in got if math.isfinite(m) and abs(m - steady) > 1e-7]
                if changed:
                    lat.append(changed[0] - t_switch)
                    t_switch = None
                    settle_until = time.perf_counter() + 0.8 + 0.2 * rng.random()  # random phase vs the timer
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
    return np.array(lat)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=10_000)
    ap.add_argument("--latency-steps", type=int, default=40)
    args = ap.parse_args()
    from hop_monitor.model.truck import default_truck
    vp = default_truck().at_payload(227e3)
    evaluate(vp, 11.0, -0.1)
    base = []
    for _ in range(2000):
        t0 = time.perf_counter()
        evaluate(vp, 11.0, -0.1)
        base.append(time.perf_counter() - t0)
    full = cycle_times(args.cycles, 3, "filterpy")
    fast = cycle_times(args.cycles, 3, "compiled")
    lean = cycle_times(args.cycles, 1, "filterpy")
    print(f"per-cycle compute, {args.cycles:,} cycles (feed 3 inputs + step + build and publish all messages):")
    print(f"  full cycle, filterpy filters (node default) p50 {pct(full, 50):6.3f} ms   p99 {pct(full, 99):6.3f} ms"
          f"   budget: p99 < 2 ms -> {'MET' if pct(full, 99) < 2 else 'MISSED'}")
    print(f"  full cycle, compiled filters               p50 {pct(fast, 50):6.3f} ms   p99 {pct(fast, 99):6.3f} ms"
          f"   budget: p99 < 2 ms -> {'MET' if pct(fast, 99) < 2 else 'MISSED'}")
    print(f"  filterpy's share (difference)              p50 {pct(full, 50) - pct(fast, 50):6.3f} ms")
    print(f"  filterpy, 1-member uncertainty set          p50 {pct(lean, 50):6.3f} ms   p99 {pct(lean, 99):6.3f} ms")
    print(f"  robust margin's share (difference)         p50 {pct(full, 50) - pct(lean, 50):6.3f} ms"
          f"               budget: < 10 ms -> {'MET' if pct(full, 99) - pct(lean, 50) < 10 else 'MISSED'}")
    print(f"  baseline: one bare evaluate() of one case  p50 {pct(base, 50):6.3f} ms   p99 {pct(base, 99):6.3f} ms")
    for rate in (20.0, 200.0):
        lat = latency(args.latency_steps, rate)
        print(f"end-to-end latency input publish -> ~/margin received, node at {rate:g} Hz, {len(lat)} steps: "
              f"p50 {pct(lat, 50):6.2f} ms  p99 {pct(lat, 99):6.2f} ms  max {lat.max() * 1e3:6.2f} ms "
              f"(timer period {1000 / rate:g} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
