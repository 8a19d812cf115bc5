"""Benchmark: the node's cycle time and its end-to-end latency on loopback.

1. Per-cycle compute over 10,000 cycles (estimate + verdict + max-safe-speed scan + robust margin +
   message building and publishing, in a real HopMonitorNode), p50/p99, against the design's budget
   (cycle p99 < 2 ms; robust margin over 243 cases < 10 ms), with the node's filterpy input filters.
   Side by side in the same run: the same cycle on the compiled filters, with a 1-member uncertainty
   set (robust margin off), and a bare eigenvalue call on one case.
   The IMU (issue 14): the same cycle with observe.enabled false, and on with a simulated frame IMU at 100 Hz
   (5 sensor_msgs/Imu per 20 Hz cycle through the node's IMU callback, the cycle handing the tracker its
   predicted modes), and the tracker's update (SSI + envelope on the 60 s window, every 2 s: on the node's
   other timer, timed on its own); and the cycle while an update runs in another thread (what a
   MultiThreadedExecutor would do to it under the GIL).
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
from sensor_msgs.msg import Imu  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from hop_monitor.monitor import output_channel  # noqa: E402
from hop_monitor.ros.node import HopMonitorNode  # noqa: E402
from hop_monitor.ros.qos import qos_profile  # noqa: E402
from hop_monitor.model.stability import evaluate  # noqa: E402


def pct(x, q):
    return float(np.percentile(np.asarray(x) * 1e3, q))


IMU_HZ = 100.0
CYCLE_S = 0.05  # the node's default 20 Hz


def simulated_imu(seconds: float = 120.0) -> list[Imu]:
    """The loaded reference truck at 30 km/h on a class D road, frame IMU at 100 Hz with noise (hop_monitor.sim),
    as sensor_msgs/Imu (stamps set when sent); the bench loops over it."""
    from hop_monitor.observe import DEFAULT_IMU_NOISE
    from hop_monitor.sim.run import SimulationSetup, run_simulation
    imu = run_simulation(SimulationSetup(speed_kmh=30.0, payload_t=227.0, road_class="D", duration_s=seconds,
                                         rate_hz=IMU_HZ, seed=0, noise=DEFAULT_IMU_NOISE)).imu
    out = []
    for a, w in zip(imu.accel_mps2, imu.gyro_rad_s):
        m = Imu()
        m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = (float(x) for x in a)
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(x) for x in w)
        out.append(m)
    return out


def cycle_times(n: int, levels: int, backend: str = "filterpy", *, observe: bool | None = None,
                imu: list[Imu] | None = None, update_period_s: float = 2.0,
                contended: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-cycle compute of ``n`` cycles (after 200 warm-up ones): feed the 3 inputs (and, with ``imu``, the
    100 Hz IMU messages of the cycle's 50 ms through the node's IMU callback), the node's cycle (step, predicted
    modes to the tracker, publish). ``observe``: observe.enabled (None: the node's default). With an IMU the
    tracker's update runs every ``update_period_s`` between cycles, timed apart; ``contended``: instead, updates
    run back to back in a second thread all along. Returns (cycle s, update s, IMU message s)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    overrides = [Parameter("monitor.uncertainty_levels", value=levels), Parameter("monitor.rate_hz", value=0.1),
                 Parameter("estimator.backend", value=backend), Parameter("observe.update_period_s", value=600.0)]
    if observe is not None:
        overrides.append(Parameter("observe.enabled", value=observe))
    node = HopMonitorNode(context=ctx, parameter_overrides=overrides)
    assert node.monitor.settings.estimator_backend == backend
    assert (node.tracker is not None) == (observe is not False)
    mon = node.monitor
    gc.freeze()  # as hop_monitor.ros.node.main() does after start-up
    out = np.empty(n)
    updates: list[float] = []
    feeds: list[float] = []
    rng = np.random.default_rng(0)
    per_cycle = int(round(IMU_HZ * CYCLE_S))
    every = int(round(update_period_s / CYCLE_S))
    stop = [False]
    now = [1000.0]  # the cycle's time, for the contending updates
    worker = None
    if contended:
        import threading

        def hammer():
            while not stop[0]:
                t1 = time.perf_counter()
                node.tracker.update(now[0])
                updates.append(time.perf_counter() - t1)
        worker = threading.Thread(target=hammer, daemon=True)
    try:
        j = 0
        for k in range(n + 200):
            t = k * CYCLE_S
            batch = []
            if imu is not None:
                for i in range(per_cycle):
                    m = imu[j % len(imu)]
                    sec, nsec = divmod(int(round((t - CYCLE_S + (i + 1) / IMU_HZ) * 1e9)) + 10**9 * 1000, 10**9)
                    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
                    batch.append(m)
                    j += 1
            if worker is not None and k == 1400:  # the window is full (60 s + warm-up): start the contention
                worker.start()
            t0 = time.perf_counter()
            mon.feed("speed", t, 11.0 + 0.05 * rng.normal(), t)
            mon.feed("grade", t, math.atan(-0.10 + 0.002 * rng.normal()), t)
            mon.feed("payload", t, 227e3 + 2000 * rng.normal(), t)
            t_imu = time.perf_counter()
            for m in batch:
                node.feed_imu(m)
            t_imu = time.perf_counter() - t_imu
            now[0] = t + 1000.0
            node.run_cycle(t + 1000.0)
            if k >= 200:
                out[k - 200] = time.perf_counter() - t0
                if batch:
                    feeds.append(t_imu / len(batch))
            if imu is not None and not contended and k % every == every - 1:
                t1 = time.perf_counter()
                node.publish_observed(node.tracker.update(t + 1000.0))
                if t >= node.observe_settings.window_s:  # a full window: the update's real cost
                    updates.append(time.perf_counter() - t1)
    finally:
        stop[0] = True
        if worker is not None and worker.is_alive():
            worker.join()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if contended:
        out = out[1400 - 200:]  # the cycles that ran beside an update
    return out, np.asarray(updates), np.asarray(feeds)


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
    full, _, _ = cycle_times(args.cycles, 3, "filterpy")
    fast, _, _ = cycle_times(args.cycles, 3, "compiled")
    lean, _, _ = cycle_times(args.cycles, 1, "filterpy")
    imu = simulated_imu()
    off, _, _ = cycle_times(args.cycles, 3, "filterpy", observe=False)
    on, upd, feed = cycle_times(args.cycles, 3, "filterpy", observe=True, imu=imu)
    busy, busy_upd, _ = cycle_times(max(args.cycles // 5, 2000), 3, "filterpy", observe=True, imu=imu,
                                    contended=True)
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
    print("the IMU (observe.*; the same cycle, filterpy filters, 3-level uncertainty set):")
    print(f"  IMU off (observe.enabled false)            p50 {pct(off, 50):6.3f} ms   p99 {pct(off, 99):6.3f} ms")
    print(f"  IMU on, 100 Hz (5 Imu msgs + cycle)        p50 {pct(on, 50):6.3f} ms   p99 {pct(on, 99):6.3f} ms"
          f"   budget: p99 <= 2 ms -> {'MET' if pct(on, 99) <= 2 else 'MISSED'}")
    print(f"  the IMU's share (difference)               p50 {pct(on, 50) - pct(off, 50):6.3f} ms   "
          f"p99 {pct(on, 99) - pct(off, 99):6.3f} ms")
    print(f"  one Imu message (callback -> tracker)      p50 {pct(feed, 50):6.3f} ms   p99 {pct(feed, 99):6.3f} ms")
    print(f"  tracker update, 60 s window, {upd.size:4d} runs  p50 {pct(upd, 50):6.3f} ms   p99 {pct(upd, 99):6.3f} ms"
          f"   (own timer, every 2 s: delays the cycle due meanwhile by at most this)")
    print(f"  cycle beside an update in a 2nd thread     p50 {pct(busy, 50):6.3f} ms   p99 {pct(busy, 99):6.3f} ms"
          f"   ({busy.size} cycles; updates then p50 {pct(busy_upd, 50):.1f} ms: a MultiThreadedExecutor's case)")
    for rate in (20.0, 200.0):
        lat = latency(args.latency_steps, rate)
        print(f"end-to-end latency input publish -> ~/margin received, node at {rate:g} Hz, {len(lat)} steps: "
              f"p50 {pct(lat, 50):6.2f} ms  p99 {pct(lat, 99):6.2f} ms  max {lat.max() * 1e3:6.2f} ms "
              f"(timer period {1000 / rate:g} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
