"""rclpy tools: ``play`` a bag live with /clock, ``record`` topics into a bag (rosbags writes it).

These are the stand-ins for ``ros2 bag play --clock`` and ``ros2 bag record`` (no ros2 CLI here).
Messages stay serialized end to end: rosbags CDR bytes are published and received as-is. What is
recorded, with which type and QoS, comes from the registry (``monitor.INPUTS``, ``monitor.IMU_INPUT``,
``monitor.OUTPUTS``); a bag's /imu (sensor_msgs/Imu) plays with the sensor QoS it was recorded with.
"""

from __future__ import annotations

import importlib
import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import rclpy
from rosbags.rosbag2 import Writer
from rosgraph_msgs.msg import Clock

from ..bags import TYPESTORE, WRITTEN_BY, discard_partial, open_reader, open_writer, prepare_output, rosbags_qos
from ..errors import BagError
from ..model.params import NODE_NAME
from ..monitor import IMU_INPUT, INPUTS, OUTPUTS, STREAMS, QosKind, output_channel
from .demo import TelemetryPublisher, ensure_local_discovery, spawn_node, stop_node, time_msg
from .messages import message_class
from .qos import kind_of_offered, qos_profile

__all__ = ["RecordTopic", "record_topics", "DEFAULT_RECORD", "play", "record", "record_live_demo"]


@dataclass(frozen=True, slots=True)
class RecordTopic:
    """A topic to record: its resolved name, message type and the QoS kind its publisher offers."""

    topic: str
    msgtype: str
    qos: QosKind


def record_topics(namespace: str = "") -> tuple[RecordTopic, ...]:
    """Every input and output of a hop_monitor node in ``namespace`` ("" or "truck7"), as it publishes
    or subscribes them: NS/<input>, NS/imu (``monitor.IMU_INPUT``), NS/hop_monitor/<output>, absolute outputs
    (/diagnostics) as they are. An input is recorded in its default (first) message form."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return (tuple(RecordTopic(f"{ns}/{ch.topic}", ch.forms[0].msgtype, ch.qos) for ch in INPUTS)
            + (RecordTopic(f"{ns}/{IMU_INPUT.topic}", IMU_INPUT.msgtype, IMU_INPUT.qos),)
            + tuple(RecordTopic(ch.resolved(f"{ns}/{NODE_NAME}"), ch.msgtype, ch.qos) for ch in OUTPUTS))


DEFAULT_RECORD: tuple[RecordTopic, ...] = record_topics()  # a node in the root namespace


_STREAM_MSGTYPES = frozenset(ch.msgtype for ch in STREAMS)  # ros.messages.MESSAGE_TYPES does not list them (yet)


def _msg_class(msgtype: str) -> type:
    try:
        return message_class(msgtype)
    except LookupError:
        if msgtype in _STREAM_MSGTYPES:
            package, _, name = msgtype.split("/")
            return getattr(importlib.import_module(f"{package}.msg"), name)
        raise BagError(f"message type {msgtype} is not one hop_monitor can play or record") from None


def play(path: str | Path, *, rate: float = 1.0, topics: Sequence[str] | None = None, clock: bool = True,
         wait_for_subscribers: float = 10.0, loop: bool = False, quiet: bool = False) -> int:
    """Publish a bag's messages at ``rate`` x recorded pace, with /clock from the bag timestamps."""
    if not rate > 0:
        raise BagError(f"--rate {rate} must be > 0")
    ensure_local_discovery()
    path = Path(path)
    reader = open_reader(path)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("hop_monitor_player", context=ctx)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:
            raise BagError(f"{path}: none of the topics {list(topics or [])} are in the bag")
        pubs = {}
        for c in conns:  # each topic with the QoS its recorded publisher offered
            qos = c.ext.offered_qos_profiles[0] if c.ext.offered_qos_profiles else None
            kind = kind_of_offered(qos and qos.reliability.name, qos and qos.durability.name)
            pubs[c.id] = node.create_publisher(_msg_class(c.msgtype), c.topic, qos_profile(kind))
        pub_clock = node.create_publisher(Clock, "/clock", 10)
        stop: list[int] = []  # the signal that stops the playback (Ctrl-C, SIGTERM), from here on
        old = {s: signal.signal(s, lambda signum, _frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
        sent = 0
        try:
            deadline = time.monotonic() + wait_for_subscribers
            while time.monotonic() < deadline and not stop and not any(p.get_subscription_count() for p in pubs.values()):
                time.sleep(0.05)
            if not quiet:
                print(f"playing {path} ({reader.message_count} messages, {reader.duration * 1e-9:.1f} s) at {rate:g}x"
                      + (" with /clock" if clock else ""), flush=True)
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
                    sent += 1
                if stop or not loop:
                    break
        finally:
            for s, handler in old.items():
                signal.signal(s, handler)
        if stop:  # as the other commands: one line, 130 (SIGINT) or 143 (SIGTERM)
            sys.stderr.write(f"hop-monitor play: interrupted: stopped after {sent} messages\n")
            return 128 + stop[0]
        return 0
    finally:
        reader.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


class _Recorder:
    """Subscribes to each topic with its kind's QoS and writes what arrives (raw CDR, receipt time)."""

    def __init__(self, node, writer: Writer, topics: Sequence[RecordTopic]) -> None:
        self.count = 0
        self.counts = dict.fromkeys((t.topic for t in topics), 0)  # per topic
        self.conns = {}
        for t in topics:
            self.conns[t.topic] = writer.add_connection(t.topic, t.msgtype, typestore=TYPESTORE,
                                                        offered_qos_profiles=[rosbags_qos(t.qos)])
            node.create_subscription(_msg_class(t.msgtype), t.topic, self._cb(writer, t.topic, node),
                                     qos_profile(t.qos), raw=True)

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


def record(out: str | Path, *, duration_s: float, topics: Sequence[RecordTopic] | None = None, storage: str = "mcap",
           use_sim_time: bool = False, overwrite: bool = False, compress: bool = False,
           stats: dict | None = None) -> int:
    """Record topics (raw CDR) for ``duration_s`` of wall time into a rosbag2 bag; returns the message count.

    SIGINT (Ctrl-C) or SIGTERM ends the recording early, as with ``ros2 bag record``: the bag is closed
    normally (metadata.yaml, MCAP footer/index) with everything received until then. ``topics``: default
    ``DEFAULT_RECORD`` (``record_topics(namespace)`` for a namespaced node). ``stats``, if given, is filled
    with messages, per-topic counts, seconds and ``stopped_by`` (the signal's name or None)."""
    from rclpy.signals import SignalHandlerOptions

    ensure_local_discovery()
    out = Path(out)
    prepare_output(out, overwrite)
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
                     rate_hz: float = 10.0, compress: bool = False, imu: bool = True) -> dict:
    """Run hop_monitor_node (own process, sim time) on the scenario publisher and record its input and
    output topics through ROS into a bag, stamped with sim time (the bag replays in scenario time).
    ``imu`` False: the publisher sends no /imu (the node then says it has none).
    SIGINT/SIGTERM end it early with the bag closed normally, as ``record``; returns ``record``'s stats."""
    from rclpy.signals import SignalHandlerOptions

    ensure_local_discovery()
    out = Path(out)
    prepare_output(out, overwrite)
    with _StopOnSignals() as stop:
        proc = spawn_node(*[a for k, v in (overrides or {}).items() for a in ("-p", f"{k}:={v}")])
        ctx = rclpy.Context()
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)  # ours stop the loops instead
        pub = TelemetryPublisher(scenario, seed=seed, context=ctx, rate_hz=rate_hz, imu=imu)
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
                    while (any(p.get_subscription_count() < 2 for p in pub.pubs.values())  # node + recorder
                           or rec_node.count_publishers(output_channel("margin").resolved()) == 0) and not stop:
                        if time.monotonic() > deadline or proc.poll() is not None:
                            raise BagError("hop_monitor_node did not come up for recording")
                        pub.advance_to(0.0)
                        ex.spin_once(timeout_sec=0.05)
                    pub.rewind()
                    wall0 = time.monotonic()
                    while not pub.done and not stop:
                        pub.advance_to((time.monotonic() - wall0) * speedup)
                        ex.spin_once(timeout_sec=0.002)
                    settle = time.monotonic() + (0.0 if stop else 1.0)
                    while time.monotonic() < settle:
                        ex.spin_once(timeout_sec=0.02)
            except BagError:  # nothing recorded: no half-made bag left in the way of a retry
                discard_partial(out)
                raise
            return rec.stats(t0, stop)
        finally:
            stop_node(proc)
            ex.shutdown()
            pub.destroy_node()
            rec_node.destroy_node()
            rclpy.try_shutdown(context=ctx)
