"""rclpy tools: ``play`` a bag live with /clock, ``record`` topics into a bag (rosbags writes it).

These are the stand-ins for ``ros2 bag play --clock`` and ``ros2 bag record`` (no ros2 CLI here).
Messages stay serialized end to end: rosbags CDR bytes are published and received as-is.
"""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Sequence

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Writer
from rosgraph_msgs.msg import Clock

from ..bags.replay import OUTPUT_TOPICS, TYPESTORE, _open, _prepare_out, latched_qos, open_writer, reliable_qos, sensor_qos
from ..errors import BagError
from .demo import TelemetryPublisher, ensure_local_discovery, spawn_node, stop_node, time_msg

__all__ = ["play", "record", "record_live_demo"]

_MSG_CLASSES = {
    "std_msgs/msg/Float64": ("std_msgs.msg", "Float64"), "std_msgs/msg/String": ("std_msgs.msg", "String"),
    "std_msgs/msg/Float64MultiArray": ("std_msgs.msg", "Float64MultiArray"),
    "nav_msgs/msg/Odometry": ("nav_msgs.msg", "Odometry"), "geometry_msgs/msg/TwistStamped": ("geometry_msgs.msg", "TwistStamped"),
    "diagnostic_msgs/msg/DiagnosticArray": ("diagnostic_msgs.msg", "DiagnosticArray"),
    "rosgraph_msgs/msg/Clock": ("rosgraph_msgs.msg", "Clock"),
}


def _msg_class(msgtype: str):
    if msgtype not in _MSG_CLASSES:
        raise BagError(f"message type {msgtype} is not one hop_monitor can play or record")
    mod, name = _MSG_CLASSES[msgtype]
    return getattr(__import__(mod, fromlist=[name]), name)


def _rclpy_qos(latched: bool, sensor: bool) -> QoSProfile:
    if latched:
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if sensor:
        return QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def play(path: str | Path, *, rate: float = 1.0, topics: Sequence[str] | None = None, clock: bool = True,
         wait_for_subscribers: float = 10.0, loop: bool = False, quiet: bool = False) -> int:
    """Publish a bag's messages at ``rate`` x recorded pace, with /clock from the bag timestamps."""
    if not rate > 0:
        raise BagError(f"--rate {rate} must be > 0")
    ensure_local_discovery()
    path = Path(path)
    reader = _open(path)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("hop_monitor_player", context=ctx)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:
            raise BagError(f"{path}: none of the topics {list(topics or [])} are in the bag")
        pubs = {}
        for c in conns:
            qos = c.ext.offered_qos_profiles[0] if c.ext.offered_qos_profiles else None
            latched = qos is not None and qos.durability.name == "TRANSIENT_LOCAL"
            sensor = qos is not None and qos.reliability.name == "BEST_EFFORT"
            pubs[c.id] = node.create_publisher(_msg_class(c.msgtype), c.topic, _rclpy_qos(latched, sensor))
        pub_clock = node.create_publisher(Clock, "/clock", 10)
        deadline = time.monotonic() + wait_for_subscribers
        while time.monotonic() < deadline and not any(p.get_subscription_count() for p in pubs.values()):
            time.sleep(0.05)
        if not quiet:
            print(f"playing {path} ({reader.message_count} messages, {reader.duration * 1e-9:.1f} s) at {rate:g}x"
                  + (" with /clock" if clock else ""), flush=True)
        stop: list[int] = []
        old = signal.signal(signal.SIGINT, lambda *_: stop.append(1))
        try:
            while True:
                wall0 = time.monotonic()
                bag0 = None
                last_clock = -math.inf
                for c, t_ns, raw in reader.messages(connections=conns):
                    if stop:
                        break
                    bag0 = t_ns if bag0 is None else bag0
                    due = wall0 + (t_ns - bag0) * 1e-9 / rate
                    while True:
                        now = time.monotonic()
                        if now >= due:
                            break
                        if clock and now - last_clock > 0.01:  # /clock at ~100 Hz while waiting
                            pub_clock.publish(Clock(clock=time_msg((bag0 + (now - wall0) * rate * 1e9) * 1e-9)))
                            last_clock = now
                        time.sleep(min(0.005, due - now))
                    if clock:
                        pub_clock.publish(Clock(clock=time_msg(t_ns * 1e-9)))
                        last_clock = time.monotonic()
                    pubs[c.id].publish(bytes(raw))  # already CDR: published as-is
                if stop or not loop:
                    break
        finally:
            signal.signal(signal.SIGINT, old)
        return 0
    finally:
        reader.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


class _Recorder:
    def __init__(self, node, writer: Writer, topics: dict[str, str]) -> None:
        self.count = 0
        self.counts = dict.fromkeys(topics, 0)  # per topic
        self.conns = {}
        for topic, msgtype in topics.items():
            latched = topic == "/hop_monitor/verdict"
            sensor = topic in ("/speed", "/grade", "/payload")
            qos = latched_qos() if latched else sensor_qos() if sensor else reliable_qos()
            self.conns[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[qos])
            node.create_subscription(_msg_class(msgtype), topic, self._cb(writer, topic, node),
                                     _rclpy_qos(latched, sensor), raw=True)

    def _cb(self, writer, topic, node):
        conn = self.conns[topic]

        def cb(raw: bytes) -> None:
            writer.write(conn, node.get_clock().now().nanoseconds, bytes(raw))
            self.count += 1
            self.counts[topic] += 1
        return cb

    def stats(self, t0: float, stop: list[str]) -> dict:
        return {"messages": self.count, "topics": dict(self.counts), "seconds": time.monotonic() - t0,
                "stopped_by": stop[0] if stop else None}


class _StopOnSignals:
    """While active, SIGINT (Ctrl-C) and SIGTERM ask a recording to stop, as with ``ros2 bag record``, instead
    of killing it mid-write: the handler only appends the signal's name to the list ``with`` yields; the
    recording loop ends and the bag is closed normally. The previous handlers are restored on exit (after
    the bag is closed: a second Ctrl-C does not cut the close short). Outside the main thread: a no-op."""

    def __enter__(self) -> list[str]:
        import threading
        self.stop: list[str] = []
        self.old = {}
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.old[s] = signal.signal(s, lambda signum, _frame: self.stop.append(signal.Signals(signum).name))
        return self.stop

    def __exit__(self, *exc) -> None:
        for s, h in self.old.items():
            signal.signal(s, h)


DEFAULT_RECORD = {"/speed": "std_msgs/msg/Float64", "/grade": "std_msgs/msg/Float64", "/payload": "std_msgs/msg/Float64",
                  **{t: mt for t, (mt, _) in OUTPUT_TOPICS.items()}}


def record(out: str | Path, *, duration_s: float, topics: dict[str, str] | None = None, storage: str = "mcap",
           use_sim_time: bool = False, overwrite: bool = False, compress: bool = False,
           stats: dict | None = None) -> int:
    """Record topics (raw CDR) for ``duration_s`` of wall time into a rosbag2 bag; returns the message count.

    SIGINT (Ctrl-C) or SIGTERM ends the recording early, as with ``ros2 bag record``: the bag is closed
    normally (metadata.yaml, MCAP footer/index) with everything received until then. ``stats``, if given,
    is filled with messages, per-topic counts, seconds and ``stopped_by`` (the signal's name or None)."""
    from rclpy.signals import SignalHandlerOptions

    from ..bags.replay import WRITTEN_BY

    ensure_local_discovery()
    out = Path(out)
    _prepare_out(out, overwrite)
    with _StopOnSignals() as stop:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)  # ours stop the loop instead
        node = rclpy.create_node("hop_monitor_recorder", context=ctx,
                                 parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=use_sim_time)])
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        try:
            t0 = time.monotonic()
            with open_writer(out, storage, compress) as w:
                w.set_custom_data(WRITTEN_BY, "hop-monitor record")
                rec = _Recorder(node, w, topics or DEFAULT_RECORD)
                end = t0 + duration_s
                while time.monotonic() < end and not stop:
                    ex.spin_once(timeout_sec=0.01)
            if stats is not None:
                stats.update(rec.stats(t0, stop))
            return rec.count
        finally:
            ex.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)


def record_live_demo(out: str | Path, *, scenario: str = "haul_cycle", seed: int = 0, speedup: float = 5.0,
                     storage: str = "mcap", overrides: dict[str, float] | None = None, overwrite: bool = False,
                     rate_hz: float = 10.0, compress: bool = False) -> dict:
    """Run hop_monitor_node (own process, sim time) on the scenario publisher and record its input and
    output topics through ROS into a bag, stamped with sim time (the bag replays in scenario time).
    SIGINT/SIGTERM end it early with the bag closed normally, as ``record``; returns ``record``'s stats."""
    from rclpy.signals import SignalHandlerOptions

    from ..bags.replay import WRITTEN_BY, _discard_partial

    ensure_local_discovery()
    out = Path(out)
    _prepare_out(out, overwrite)
    with _StopOnSignals() as stop:
        proc = spawn_node(*[a for k, v in (overrides or {}).items() for a in ("-p", f"{k}:={v}")])
        ctx = rclpy.Context()
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)  # ours stop the loops instead
        pub = TelemetryPublisher(scenario, seed=seed, context=ctx, rate_hz=rate_hz)
        rec_node = rclpy.create_node("hop_monitor_recorder", context=ctx,
                                     parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=True)])
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(pub)
        ex.add_node(rec_node)
        try:
            t0 = time.monotonic()
            try:
                with open_writer(out, storage, compress) as w:
                    w.set_custom_data(WRITTEN_BY, f"hop-monitor record --scenario {scenario}")
                    rec = _Recorder(rec_node, w, DEFAULT_RECORD)
                    deadline = time.monotonic() + 30
                    while (pub.pubs["speed"].get_subscription_count() < 2
                           or rec_node.count_publishers("/hop_monitor/margin") == 0) and not stop:
                        if time.monotonic() > deadline or proc.poll() is not None:
                            raise BagError("hop_monitor_node did not come up for recording")
                        pub.advance_to(0.0)
                        ex.spin_once(timeout_sec=0.05)
                    pub.index = 0
                    wall0 = time.monotonic()
                    while not pub.done and not stop:
                        pub.advance_to((time.monotonic() - wall0) * speedup)
                        ex.spin_once(timeout_sec=0.002)
                    settle = time.monotonic() + (0.0 if stop else 1.0)
                    while time.monotonic() < settle:
                        ex.spin_once(timeout_sec=0.02)
            except BagError:  # nothing recorded: no half-made bag left in the way of a retry
                _discard_partial(out)
                raise
            return rec.stats(t0, stop)
        finally:
            stop_node(proc)
            ex.shutdown()
            pub.destroy_node()
            rec_node.destroy_node()
            rclpy.try_shutdown(context=ctx)
