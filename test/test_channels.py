"""The channel registry (hop_monitor/monitor/channels.py) is the one place an input or an output is declared.

The proof is by doing it: a copy of the package with one more ``OutputChannel`` line in channels.py and no
other change publishes the new topic from the live node and writes it into the replay's results bag.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from hop_monitor.bags import TYPESTORE
from hop_monitor.monitor import INPUTS, OUTPUTS, QOS_POLICIES, QosKind, output_channel

REPO = Path(__file__).resolve().parents[1]
NEW_OUTPUT = ('    OutputChannel("zeta_min", "~/zeta_min", "std_msgs/msg/Float64", QosKind.RELIABLE, Publish.EVERY_CYCLE,\n'
              '                  lambda r, ctx: r.zeta_min, "least damping ratio of the oscillatory modes"),\n')


def test_every_channel_is_declared_once_with_a_known_kind():
    names = [ch.name for ch in INPUTS] + [ch.name for ch in OUTPUTS]
    assert len(names) == len(set(names))
    assert len({ch.resolved() for ch in OUTPUTS}) == len(OUTPUTS)
    assert {ch.qos for ch in INPUTS + OUTPUTS} <= set(QOS_POLICIES) == set(QosKind)
    assert output_channel("verdict").qos == QosKind.LATCHED and QOS_POLICIES[QosKind.LATCHED].transient_local


@pytest.fixture(scope="module")
def package_with_one_more_output(tmp_path_factory) -> Path:
    """A copy of the package (and its config) whose channels.py declares ~/zeta_min: the only change."""
    root = tmp_path_factory.mktemp("one_more_output")
    shutil.copytree(REPO / "hop_monitor", root / "hop_monitor", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "config", root / "config")
    channels = root / "hop_monitor" / "monitor" / "channels.py"
    text = channels.read_text()
    anchor = "\n)\n\n\ndef output_channel("
    assert text.count(anchor) == 1
    channels.write_text(text.replace(anchor, "\n" + NEW_OUTPUT.rstrip("\n") + anchor, 1))
    changed = [p.relative_to(root) for p in (root / "hop_monitor").rglob("*.py")
               if p.read_bytes() != (REPO / p.relative_to(root)).read_bytes()]
    assert changed == [Path("hop_monitor/monitor/channels.py")]
    return root


def _env(root: Path) -> dict[str, str]:
    """Run from ``root`` (``-m`` puts the working directory first on sys.path) with it on PYTHONPATH."""
    return {**os.environ, "PYTHONPATH": str(root), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "MPLBACKEND": "Agg"}


@pytest.mark.slow
def test_an_output_added_to_the_registry_is_in_the_results_bag(package_with_one_more_output, tmp_path):
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "replay", str(REPO / "bags" / "synth" / "haul_cycle"),
                          "--out", str(out), "--no-plot", "--no-progress", "--set", "observe.enabled=false"],
                         capture_output=True, text=True,
                         env=_env(package_with_one_more_output), cwd=package_with_one_more_output, timeout=600)
    assert run.returncode == 0, run.stderr
    with open(out / "timeline.csv", newline="") as f:
        want = np.array([float(row["zeta_min"]) for row in csv.DictReader(f)])
    with Reader(out / "results_bag") as r:
        conns = [c for c in r.connections if c.topic == "/hop_monitor/zeta_min"]
        assert [c.msgtype for c in conns] == ["std_msgs/msg/Float64"]
        got = np.array([TYPESTORE.deserialize_cdr(raw, c.msgtype).data for c, _, raw in r.messages(connections=conns)])
    assert got.size == want.size > 1000  # one per cycle, as the other per-cycle outputs
    finite = np.isfinite(want)
    assert finite.any() and np.array_equal(np.isfinite(got), finite)
    np.testing.assert_allclose(got[finite], want[finite], rtol=1e-6)  # the timeline prints 6+ digits


@pytest.mark.ros
@pytest.mark.slow
def test_an_output_added_to_the_registry_is_published_by_the_node(package_with_one_more_output):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from hop_monitor.ros.qos import qos_profile

    node = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node"], env=_env(package_with_one_more_output),
                            cwd=package_with_one_more_output, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    got: list[float] = []
    listener = rclpy.create_node("zeta_min_listener", context=ctx)
    try:
        listener.create_subscription(Float64, "/hop_monitor/zeta_min", lambda m: got.append(m.data),
                                     qos_profile(QosKind.RELIABLE))
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(listener)
        deadline = time.monotonic() + 120
        while len(got) < 3 and time.monotonic() < deadline and node.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        assert node.poll() is None, node.stderr.read()
        info = listener.get_publishers_info_by_topic("/hop_monitor/zeta_min")
        assert [i.topic_type for i in info] == ["std_msgs/msg/Float64"]
        assert len(got) >= 3 and all(math.isnan(x) for x in got)  # no inputs: STALE, NaN, every cycle
    finally:
        from hop_monitor.ros.demo import stop_node
        stop_node(node)
        listener.destroy_node()
        rclpy.shutdown(context=ctx)
