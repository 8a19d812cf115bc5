"""What /diagnostics can be trusted to say: whose status it is, that the monitor stopped, that sim time
has no clock, and what the inputs' rejection counters mean (recent, arriving, non-finite)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hop_monitor.monitor import INPUT_NAMES as INPUTS, Monitor, MonitorSettings
from hop_monitor.ros.demo import stop_node
from hop_monitor.model.stability import DiagnosticLevel

REPO = Path(__file__).resolve().parents[1]
DT = 0.05


# ----------------------------------------------------------------------------- E: input statuses (core, both paths)
def _stream(duration_s: float, grade_at, *, extra_bad=None):
    """20 Hz speed/grade/payload messages (SI units) and a tick after each batch: (messages, ticks);
    grade_at(t) -> value or None (silent); extra_bad(t) -> extra grade values sent just after t."""
    msgs, ticks = [], []
    for k in range(1, int(round(duration_s / DT)) + 1):
        t = round(k * DT, 9)
        msgs += [(0, t, 11.0), (2, t, 100e3)]
        g = grade_at(t)
        if g is not None:
            msgs.append((1, t, g))
        for j, v in enumerate(extra_bad(t) if extra_bad else ()):
            msgs.append((1, t + 0.001 * (j + 1), v))
        ticks.append((t + 0.01, len(msgs)))
    return msgs, ticks


def _node_path(truck, msgs, ticks, settings=MonitorSettings()):
    mon, out, k = Monitor(truck, settings), [], 0
    for tick, end in ticks:
        while k < end:
            i, t, v = msgs[k]
            mon.feed(INPUTS[i], t, v, t)
            k += 1
        out.append(mon.step(tick))
    return out


def _offline(truck, msgs, ticks, settings=MonitorSettings()):
    a = np.array(msgs)
    return Monitor(truck, settings).run_offline(a[:, 0].astype(np.int64), a[:, 1], a[:, 2], a[:, 1].copy(),
                                                np.array([t for t, _ in ticks]), np.array([e for _, e in ticks]))


def _grade(r):
    return next(s for s in r.inputs if s.name == "grade")


def _at(results, t):
    return min(results, key=lambda r: abs(r.time_s - t))


def test_many_rejected_looks_at_a_recent_window_on_both_paths(truck):
    """A burst of NaN grades (3 per good sample for 3 s) warns while it lasts and for the window after;
    10 s later the input is OK again (over the node's lifetime it would stay WARN for minutes). The node's
    feed/step path and the offline whole-bag path say the same on every cycle."""
    msgs, ticks = _stream(17.0, lambda t: -0.05, extra_bad=lambda t: [math.nan] * 3 if 3.0 < t <= 6.0 else [])
    live, offline = _node_path(truck, msgs, ticks), _offline(truck, msgs, ticks)
    assert [r.inputs for r in live] == [r.inputs for r in offline]
    assert [(r.message, r.values) for r in live[::7]] == [(r.message, r.values) for r in offline[::7]]
    during, after = _grade(_at(live, 5.9)), _grade(_at(live, 16.5))
    assert during.level == DiagnosticLevel.WARN and "many rejected" in during.message
    assert after.level == DiagnosticLevel.OK and after.message.startswith("fresh")
    assert during.values["rejected_last_10s"] == str(int(during.values["rejected_non_finite"]))
    assert after.values["rejected_non_finite"] == "180"  # the lifetime counter is still there
    assert after.values["rejected_last_10s"] == "0"
    assert _grade(_at(live, 15.0)).level == DiagnosticLevel.WARN  # still inside the 10 s window


def test_stale_input_whose_samples_arrive_rejected_says_so(truck):
    """Grade keeps arriving, but as NaN: STALE says the samples arrive and are refused, how many and why;
    once they stop arriving it is the plain "last accepted sample" again."""
    msgs, ticks = _stream(8.0, lambda t: -0.05 if t <= 3.0 else (math.nan if t <= 6.0 else None))
    live, offline = _node_path(truck, msgs, ticks), _offline(truck, msgs, ticks)
    assert [r.inputs for r in live] == [r.inputs for r in offline]
    r = _at(live, 5.5)
    g = _grade(r)
    assert g.level == DiagnosticLevel.STALE
    assert g.message == "stale: samples arriving but rejected (20 non_finite in the last 1 s); last accepted sample 2.51 s ago"
    assert r.verdict.name == "STALE" and "samples arriving but rejected (20 non_finite" in r.message
    later = _grade(_at(live, 7.5))
    assert later.level == DiagnosticLevel.STALE and later.message.startswith("stale: last accepted sample 4.51 s ago")


def test_input_never_accepted_but_arriving_is_not_never_received(truck):
    msgs, ticks = _stream(2.0, lambda t: math.inf)
    g = _grade(_node_path(truck, msgs, ticks)[-1])
    assert g.level == DiagnosticLevel.STALE and g.message.startswith("stale: samples arriving but rejected (2")
    assert g.message.endswith(" non_finite in the last 1 s); none accepted yet")  # 20 or 21: the window edge


def test_recent_window_restarts_after_the_clock_goes_back(truck):
    """A looped bag: the clock goes back 100 s; the recent count is what came after the jump, never negative."""
    mon = Monitor(truck, MonitorSettings())
    for k in range(1, 61):
        t = 100.0 + k * DT
        for name, v in (("speed", 11.0), ("grade", math.nan if k % 2 else -0.05), ("payload", 100e3)):
            mon.feed(name, t, v, t)
        mon.step(t + 0.01)
    assert _grade(mon.step(103.02)).values["rejected_last_10s"] == "30"
    for k in range(1, 11):
        t = k * DT
        for name, v in (("speed", 11.0), ("grade", math.nan if k <= 2 else -0.05), ("payload", 100e3)):
            mon.feed(name, t, v, t)
        r = mon.step(t + 0.01)
    assert mon.clock_resets == 1
    assert _grade(r).values["rejected_last_10s"] == "2" and _grade(r).values["rejected_non_finite"] == "32"


# ----------------------------------------------------------------------------- B: whose status
def test_results_bag_statuses_carry_the_offline_node_name(tmp_path):
    from rosbags.rosbag2 import Reader

    from hop_monitor.bags import TYPESTORE, replay, write_replay_outputs, write_synth

    bag = tmp_path / "short"
    write_synth(bag, "steep_loaded_descent", duration_s=6)
    res = replay(bag)
    write_replay_outputs(res, tmp_path / "out", plot=False)
    r = Reader(tmp_path / "out" / "results_bag")
    r.open()
    try:
        diag = [TYPESTORE.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages() if c.topic == "/diagnostics"]
    finally:
        r.close()
    names = {st.name for arr in diag for st in arr.status}
    assert names == {"/hop_monitor: power hop", "/hop_monitor: input /speed", "/hop_monitor: input /grade",
                     "/hop_monitor: input /payload", "/hop_monitor: observed modes"}  # the bag has /imu


@pytest.mark.ros
@pytest.mark.parametrize("harness", [dict(namespace="/truck7")], indirect=True)
def test_two_monitors_never_share_a_status_name(harness):
    """Two trucks' monitors on one /diagnostics: every status name starts with the node's full name."""
    from hop_monitor.ros.node import HopMonitorNode
    from rclpy.parameter import Parameter

    h = harness
    other = HopMonitorNode(context=h.ctx, namespace="/truck8", parameter_overrides=[Parameter("use_sim_time", value=True)])
    h.ex.add_node(other)
    try:
        h.run(1.2, 12.0, 0.0, 0.0)
        h.settle()
        names = {st.name for arr in h.out["diagnostics"] for st in arr.status}
        mine = {f"/truck7/hop_monitor: {w}" for w in ("power hop", "input /truck7/speed", "input /truck7/grade",
                                                      "input /truck7/payload", "observed modes")}
        theirs = {f"/truck8/hop_monitor: {w}" for w in ("power hop", "input /truck8/speed", "input /truck8/grade",
                                                        "input /truck8/payload", "observed modes")}
        assert names == mine | theirs
        assert h.status("/truck7/hop_monitor: power hop").level == bytes([DiagnosticLevel.OK])
        assert h.status("/truck8/hop_monitor: power hop").level == bytes([DiagnosticLevel.STALE])  # no inputs
    finally:
        h.ex.remove_node(other)
        other.destroy_node()


# ----------------------------------------------------------------------------- C: the last word
def _numeric(v: str) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


@pytest.mark.ros
def test_destroying_the_node_publishes_every_status_stale_with_numbers_cleared(harness):
    from ros_harness import kv

    h = harness
    h.run(1.2, 11.1, -10.0, 227.0)
    h.settle()
    before = {st.name for st in h.out["diagnostics"][-1].status}
    assert len(before) == 5 and all(_numeric(v) for v in kv(h.status()).values() if v[:1].isdigit())
    n = len(h.out["diagnostics"])
    h.ex.remove_node(h.node)
    h.node.destroy_node()
    h.wait_for(lambda: len(h.out["diagnostics"]) > n, timeout=5, what="final diagnostics")
    last = h.out["diagnostics"][-1]
    assert {st.name for st in last.status} == before
    for st in last.status:
        assert st.level == bytes([DiagnosticLevel.STALE]) and "monitor stopped" in st.message, st
        vals = kv(st)
        assert vals and all(v == "nan" for v in vals.values() if _numeric(v)), vals
    assert kv(next(st for st in last.status if st.name == "/hop_monitor: power hop"))["margin"] == "nan"
    assert h.out["verdict"][-1].data == "STALE" and math.isnan(h.out["margin"][-1].data)
    h.ex.add_node(h.node)  # the fixture's close() destroys it again: harmless


class _Listener:
    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64

        from hop_monitor.monitor import output_channel
        from hop_monitor.ros.qos import qos_profile
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("trust_listener", context=self.ctx)
        self.diag: list = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append,
                                      qos_profile(output_channel("diagnostics").qos))
        self.pubs = {k: self.node.create_publisher(Float64, k, qos_profile_sensor_data) for k in INPUTS}
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.Float64, self.Clock = Float64, Clock
        self.ex = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def statuses(self):
        return [st for arr in self.diag for st in arr.status]

    def spin_until(self, cond, timeout, what, feed=None):
        deadline = time.monotonic() + timeout
        last = 0.0
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            if feed and time.monotonic() - last > DT:
                feed()
                last = time.monotonic()
            self.ex.spin_once(timeout_sec=0.01)

    def inputs(self):
        for k, v in {"speed": 11.0, "grade": -10.0, "payload": 227.0}.items():
            self.pubs[k].publish(self.Float64(data=v))

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        import rclpy
        rclpy.try_shutdown(context=self.ctx)


def _node_process(*ros_args):
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", *ros_args], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=REPO)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True).start()
    return proc, lines


@pytest.mark.ros
def test_sigterm_sends_every_status_stale():
    from ros_harness import kv

    proc, lines = _node_process("-p", "monitor.diagnostics_period_s:=0.2")
    lis = _Listener()
    try:
        lis.spin_until(lambda: any(st.name.endswith("input /grade") and st.level == bytes([DiagnosticLevel.OK])
                                   for st in lis.statuses()), 30, "running statuses", feed=lis.inputs)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0, "".join(lines)
        lis.spin_until(lambda: any("monitor stopped" in st.message for st in lis.statuses()), 5, "final statuses")
        final = next(arr for arr in reversed(lis.diag) if any("monitor stopped" in st.message for st in arr.status))
        assert {st.name for st in final.status} == {"/hop_monitor: power hop", "/hop_monitor: input /speed",
                                                    "/hop_monitor: input /grade", "/hop_monitor: input /payload",
                                                    "/hop_monitor: observed modes"}
        for st in final.status:
            assert st.level == bytes([DiagnosticLevel.STALE]) and "SIGTERM" in st.message
            assert all(v == "nan" for v in kv(st).values() if _numeric(v))
    finally:
        if proc.poll() is None:
            proc.kill()
        lis.close()


# ----------------------------------------------------------------------------- D: sim time without /clock
@pytest.mark.ros
def test_sim_time_without_clock_says_so_and_recovers():
    from hop_monitor.ros.demo import time_msg

    proc, lines = _node_process("-p", "use_sim_time:=true")
    lis = _Listener()
    try:
        def no_clock():
            return [st for st in lis.statuses() if "no /clock received" in st.message]
        lis.spin_until(lambda: no_clock(), 20, "the no-/clock status")
        stale = {s.name: s for s in no_clock()}
        # the observed modes (their update timer is on the ROS clock too) go STALE beside the power hop status
        assert set(stale) == {"/hop_monitor: power hop", "/hop_monitor: observed modes"}
        assert all(s.level == bytes([DiagnosticLevel.STALE]) for s in stale.values())
        st = stale["/hop_monitor: power hop"]
        assert st.message.endswith("(use_sim_time is true)")
        assert float(st.message.split("for ")[1].split(" s")[0]) >= 3
        lis.spin_until(lambda: any("no /clock received for" in ln and "WARN" in ln for ln in lines), 5,
                       "the warning in the log")
        t = [1000.0]

        def tick():
            t[0] += DT
            lis.clock.publish(lis.Clock(clock=time_msg(t[0])))
            lis.inputs()
        n = len(lis.diag)
        lis.spin_until(lambda: any(st.name == "/hop_monitor: power hop" and st.level == bytes([DiagnosticLevel.WARN])
                                   for arr in lis.diag[n:] for st in arr.status), 30, "a verdict on sim time",
                       feed=tick)
        assert proc.poll() is None
    finally:
        stop_node(proc, timeout_s=15)
        lis.close()


@pytest.mark.ros
@pytest.mark.parametrize("harness", [dict(sim_time=False)], indirect=True)
def test_wall_time_node_has_no_clock_complaint(harness):
    h = harness
    h.spin(4.0)
    assert not [st for arr in h.out["diagnostics"] for st in arr.status if "/clock" in st.message]
    assert getattr(h.node, "_clock_sub", None) is None  # no /clock subscription of ours either


# ----------------------------------------------------------------------------- E: non-finite readings, live
@pytest.mark.ros
def test_infinite_readings_are_non_finite_on_every_input_path(harness):
    """inf in percent grade used to become atan(inf) = pi/2, a finite angle refused as out of range; a finite
    but huge payload in tonnes overflowed to inf. Now: +-inf counts as non_finite, 1e306 t as out_of_range."""
    from ros_harness import kv

    h = harness
    h.run(1.0, 11.0, -5.0, 100.0)
    h.step(11.0, math.inf, 100.0)
    h.step(11.0, -math.inf, math.inf)
    h.step(math.inf, -5.0, 1e306)
    h.run(1.1, 11.0, -5.0, 100.0)
    h.settle()
    grade, payload, speed = (kv(h.status(f"/hop_monitor: input /{n}")) for n in ("grade", "payload", "speed"))
    assert (grade["rejected_non_finite"], grade["rejected_out_of_range"]) == ("2", "0")
    assert (payload["rejected_non_finite"], payload["rejected_out_of_range"]) == ("1", "1")
    assert speed["rejected_non_finite"] == "1"


# ----------------------------------------------------------------------------- D: sim time stops mid-run
@pytest.mark.ros
def test_sim_time_clock_stopping_mid_run_turns_the_outputs_stale_then_recovers(harness):
    """The player stops (no more /clock, no inputs): the cycle timer cannot fire, so the latched verdict would
    hold its last value. The wall-clock watchdog publishes the verdict STALE (latched) and NaN margins, once;
    when /clock comes back the cycles resume and the verdict follows the monitor again."""
    h = harness
    h.run(1.2, 12.0, 0.0, 0.0)
    h.settle()
    assert h.out["verdict"][-1].data == "STABLE" and math.isfinite(h.out["margin"][-1].data)
    cycles = h.node.monitor.cycles
    n = {k: len(v) for k, v in h.out.items()}

    def no_clock_statuses():
        return [st for arr in h.out["diagnostics"][n["diagnostics"]:] for st in arr.status
                if st.name == "/hop_monitor: power hop" and "no /clock received" in st.message]

    def stale_everywhere():
        return (len(h.out["verdict"]) > n["verdict"] and h.out["verdict"][-1].data == "STALE"
                and all(len(h.out[k]) > n[k] and math.isnan(h.out[k][-1].data)
                        for k in ("margin", "robust_margin", "max_safe_speed")))
    # the watchdog notices after 3 wall seconds (checked every 0.5 s); a loaded machine may be slower
    h.wait_for(stale_everywhere, timeout=30, what="verdict STALE and NaN margins without /clock")
    h.wait_for(lambda: len(no_clock_statuses()) >= 2, timeout=30, what="two no-/clock statuses")
    h.spin(0.3)
    assert h.node.monitor.cycles == cycles  # no cycle ran: the watchdog published these
    assert no_clock_statuses()[-1].level == bytes([DiagnosticLevel.STALE])
    # once, not every watchdog period
    assert [m.data for m in h.out["verdict"][n["verdict"]:]] == ["STALE"]
    for k in ("margin", "robust_margin", "max_safe_speed"):
        assert len(h.out[k]) == n[k] + 1 and math.isnan(h.out[k][-1].data), k
    # /clock and inputs come back: normal cycles, and the verdict follows the monitor (republished)
    n_margin, cycles = len(h.out["margin"]), h.node.monitor.cycles
    h.run(0.5, 12.0, 0.0, 0.0)
    h.wait_for(lambda: len(h.out["margin"]) >= n_margin + h.node.monitor.cycles - cycles, timeout=10,
               what="the resumed cycles' margins")
    h.spin(0.05)
    assert h.out["verdict"][-1].data == "STABLE" and math.isfinite(h.out["margin"][-1].data)
    assert math.isfinite(h.out["max_safe_speed"][-1].data)
    st = h.status()  # the no-/clock STALE status is replaced at once, not a diagnostics period later
    assert st.level == bytes([DiagnosticLevel.OK]) and "/clock" not in st.message, st


# ----------------------------------------------------------------------------- F: the node's command line
def _run_node_cli(*args: str, timeout: float = 60.0) -> tuple[int | None, str, list[str]]:
    """``hop_monitor_node ARGS`` in its own process: (exit code, stdout, stderr lines). A node that starts
    running instead of exiting is stopped at once (SIGINT, then kill) and reported with exit code None."""
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", *args], env=dict(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    lines: list[str] = []
    out: list[str] = []
    readers = [threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True),
               threading.Thread(target=lambda: out.append(proc.stdout.read()), daemon=True)]
    for r in readers:
        r.start()
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline and not any("monitoring truck" in ln for ln in lines):
        time.sleep(0.05)
    rc = proc.poll()
    if rc is None:  # it runs: never leave it running
        stop_node(proc, timeout_s=15)
    for r in readers:
        r.join(timeout=5)
    return rc, "".join(out), lines


@pytest.mark.ros
@pytest.mark.parametrize("arg,said", [("monitor.zeta_sm:=9", "monitor.zeta_sm = 9.0 is out of range: allowed [0, 0.5]"),
                                      ("monitor.enter_cycles:=0", "monitor.enter_cycles = 0 is out of range")])
def test_an_out_of_range_parameter_is_refused_in_the_schemas_words(arg, said):
    """`-p` beyond a parameter's range: one line as every other tool says it (it was rclpy's own text)."""
    rc, _, lines = _run_node_cli("--ros-args", "-p", arg)
    err = [ln for ln in lines if ln.strip()]
    assert rc == 2 and len(err) == 1, (rc, lines)
    assert err[0].startswith("hop_monitor_node: error: parameters: ") and said in err[0], err


@pytest.mark.ros
@pytest.mark.parametrize("args,named,hint", [
    (["--params-file", "config/worn_tyres_truck.yaml"], "--params-file", "--ros-args --params-file FILE"),
    (["-p", "monitor.zeta_sm:=0.2"], "-p", "--ros-args -p NAME:=VALUE"),
    (["--bogus"], "--bogus", "--ros-args"),
    (["config/worn_tyres_truck.yaml"], "config/worn_tyres_truck.yaml", "--ros-args"),
    (["--ros-args", "-p", "monitor.zeta_sm:=0.2", "--", "stray"], "stray", "--ros-args"),
])
def test_arguments_outside_ros_args_are_refused_not_ignored(args, named, hint):
    """A forgotten --ros-args used to leave the params file, -p, a typo or a stray word silently unused while
    the node monitored the reference truck: now one line naming the argument, exit 2, no node."""
    rc, _, lines = _run_node_cli(*args)
    err = [ln for ln in lines if ln.strip()]
    assert rc == 2, (rc, lines)
    assert len(err) == 1, err
    assert err[0].startswith(f"hop_monitor_node: error: unexpected argument '{named}' "), err
    assert "ROS arguments go after --ros-args" in err[0] and hint in err[0], err


@pytest.mark.ros
@pytest.mark.parametrize("args", [["--help"], ["-h"], ["--help", "--ros-args", "-p", "monitor.zeta_sm:=0.2"]])
def test_help_still_works(args):
    rc, out, lines = _run_node_cli(*args)
    assert rc == 0 and out.startswith("usage: hop_monitor_node"), (rc, out[:200], lines)
    assert "monitor.zeta_sm" in out
