"""Soak: hop_monitor_node with 50 Hz inputs for 10 minutes; memory, cycle-time drift, drops, misses.

A publisher process sends speed/grade/payload at 50 Hz (the haul cycle, looped, with sensor noise);
this process runs a real HopMonitorNode (wall clock, 20 Hz) and measures every cycle.

    ./dev.sh bench soak_bench [--minutes 10]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def publisher() -> int:
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Float64

    from hop_monitor.bags.scenarios import generate
    rclpy.init()
    node = rclpy.create_node("soak_publisher")
    pubs = {k: node.create_publisher(Float64, k, qos_profile_sensor_data) for k in ("speed", "grade", "payload")}
    tel = generate("haul_cycle", rate_hz=50.0, loops=1000)
    sent = 0
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    deadline = time.monotonic() + 30
    while pubs["speed"].get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # let the node's readers match too (discovery is not symmetric)
    t0 = time.monotonic()
    i = 0
    while not stop and i < len(tel.t_s):
        due = t0 + tel.t_s[i]
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)
        for k, p in pubs.items():
            p.publish(Float64(data=float(tel.meas[k][i])))
            sent += 1
        i += 1
    print(sent, flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.publisher:
        return publisher()
    from hop_monitor.ros.node import HopMonitorNode
    rclpy.init()
    node = HopMonitorNode()
    import gc
    gc.freeze()
    cap = int(args.minutes * 60 * 20 * 1.2) + 1000
    tick_t = np.zeros(cap)  # preallocated: the bench itself must not grow the process
    tick_d = np.zeros(cap)
    n_ticks = [0]
    inner = node._tick

    def timed_tick():
        t0 = time.perf_counter()
        inner()
        k = n_ticks[0]
        if k < cap:
            tick_t[k], tick_d[k] = t0, time.perf_counter() - t0
            n_ticks[0] = k + 1
    node.timer.destroy()
    node.timer = node.create_timer(1.0 / 20.0, timed_tick)
    ex = rclpy.executors.SingleThreadedExecutor()
    ex.add_node(node)
    pub = subprocess.Popen([sys.executable, __file__, "--publisher"], stdout=subprocess.PIPE, text=True)
    mem = [(0.0, rss_mb())]
    try:
        while node.monitor.filters["speed"].accepted == 0:
            ex.spin_once(timeout_sec=0.05)
        start = time.perf_counter()
        n_ticks[0] = 0
        end = start + args.minutes * 60
        next_mem = start + 10
        while time.perf_counter() < end:
            ex.spin_once(timeout_sec=0.05)
            if time.perf_counter() >= next_mem:
                mem.append((time.perf_counter() - start, rss_mb()))
                next_mem += 10
        pub.send_signal(signal.SIGINT)
        sent = int(pub.communicate(timeout=30)[0].strip().splitlines()[-1])
        settle = time.perf_counter() + 0.5
        while time.perf_counter() < settle:
            ex.spin_once(timeout_sec=0.05)
        wall = time.perf_counter() - start
    finally:
        if pub.poll() is None:
            pub.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    f = node.monitor.filters
    received = sum(x.accepted + sum(x.rejected.values()) for x in f.values())
    rejected = {k: dict((r, c) for r, c in x.rejected.items() if c) for k, x in f.items()}
    t = tick_t[:n_ticks[0]] - start
    d = tick_d[:n_ticks[0]] * 1e3
    expected = int(wall * 20)
    print(f"soak: {wall / 60:.1f} min, inputs at 50 Hz x 3 topics, node at 20 Hz (wall clock)")
    print(f"  memory RSS: start {mem[0][1]:.1f} MB, after 10 s {mem[1][1]:.1f} MB, end {mem[-1][1]:.1f} MB "
          f"(growth after warm-up {mem[-1][1] - mem[1][1]:+.1f} MB)")
    minute = (t // 60).astype(int)
    p99 = [float(np.percentile(d[minute == m], 99)) for m in range(int(minute.max()) + 1)]
    print("  cycle time p99 per minute (ms): " + " ".join(f"{x:.2f}" for x in p99)
          + f"   (p50 overall {np.percentile(d, 50):.2f} ms, max {d.max():.2f} ms)")
    print(f"  cycles: {n_ticks[0]} of {expected} expected ({expected - n_ticks[0]} missed)")
    print(f"  inputs: {sent} sent, {received} received by the node ({sent - received} dropped); rejected {rejected}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
