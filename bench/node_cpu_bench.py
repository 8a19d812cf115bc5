"""Benchmark (issue 16, deliverable 4): the node's process CPU beside the floor of the executor itself.

Side by side in one run, each target in its own process, fed by this process over loopback DDS with
/speed, /grade and /payload (std_msgs/Float64, sensor-data QoS) at ``--input-hz`` (50 Hz) each:

* **bare**: a bare rclpy node that subscribes the same three inputs (the same QoS) and publishes one
  Float64 on a 20 Hz timer -- what any node that does nothing but listen and talk costs;
* **hop_monitor_node** at monitor.rate_hz 20 (its defaults: filterpy filters, robust margin, safe-speed
  scan, every output and /diagnostics; no IMU published, so its observed modes idle).

Each target's CPU is read from /proc/PID/stat (utime + stime) over ``--seconds`` after a warm-up, for
``--rounds`` alternating rounds (bare, node, bare, node, ...), so a load change on the shared machine
hits both alike. Printed: percent of one core per round, the medians, and node / bare (target <= 1.3).

    ./dev.sh bench node_cpu_bench [--seconds 20] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

INPUTS = ("speed", "grade", "payload")
WARM_UP_S = 5.0

BARE_NODE = """
import rclpy
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node("bare_floor")
last = {}
for name in ("speed", "grade", "payload"):
    node.create_subscription(Float64, name, lambda m, n=name: last.__setitem__(n, m.data), qos_profile_sensor_data)
pub = node.create_publisher(Float64, "~/margin", 10)
node.create_timer(0.05, lambda: pub.publish(Float64(data=sum(last.values()))))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
"""


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process, seconds (/proc/PID/stat fields 14 and 15)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(cmd: list[str], seconds: float, input_hz: float) -> float:
    """Start ``cmd``, feed it the inputs, and return its CPU as a percent of one core over ``seconds``."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("cpu_bench_feeder", context=ctx)
    pubs = [node.create_publisher(Float64, name, qos_profile_sensor_data) for name in INPUTS]
    values = (8.0, 2.0, 227.0)
    node.create_timer(1.0 / input_hz, lambda: [p.publish(Float64(data=v)) for p, v in zip(pubs, values)])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 30
        while not all(p.get_subscription_count() for p in pubs):
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"{cmd[-1]}: did not subscribe the inputs")
        end = time.monotonic() + WARM_UP_S
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        c0, t0 = cpu_seconds(proc.pid), time.monotonic()
        while time.monotonic() < t0 + seconds:
            ex.spin_once(timeout_sec=0.01)
        c1, t1 = cpu_seconds(proc.pid), time.monotonic()
        return 100.0 * (c1 - c0) / (t1 - t0)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="measured span per round (default 20)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds (default 2)")
    ap.add_argument("--input-hz", type=float, default=50.0, help="rate of each input (default 50)")
    args = ap.parse_args()
    targets = {"bare rclpy node (3 subscriptions, 1 publisher at 20 Hz)": [sys.executable, "-c", BARE_NODE],
               "hop_monitor_node (20 Hz, defaults)": [sys.executable, "-m", "hop_monitor.ros.node", "--ros-args",
                                                      "-p", "monitor.rate_hz:=20.0"]}
    got: dict[str, list[float]] = {k: [] for k in targets}
    for r in range(args.rounds):
        for name, cmd in targets.items():
            pct = measure(cmd, args.seconds, args.input_hz)
            got[name].append(pct)
            print(f"round {r + 1}: {name:56s} {pct:6.1f} % of one core", flush=True)
    med = {k: statistics.median(v) for k, v in got.items()}
    bare, ours = med.values()
    print(f"\nmedian over {args.rounds} rounds of {args.seconds:g} s, inputs {len(INPUTS)} x {args.input_hz:g} Hz:")
    for name, v in med.items():
        print(f"  {name:56s} {v:6.1f} % of one core")
    print(f"  node / bare floor: {ours / bare:.2f}x (target <= 1.3x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
