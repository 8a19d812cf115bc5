"""Bags: shipped bags replay to their stored summaries; storage formats agree; live == offline; errors."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from hop_monitor.bags import TYPESTORE, open_writer, replay, summarize, write_replay_outputs, write_synth
from hop_monitor.errors import BagError
from hop_monitor.ros.demo import stop_node

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / "bags"
WORN = REPO / "config" / "worn_tyres_truck.yaml"
SHIPPED = {"synth/haul_cycle": None, "synth/haul_cycle_sqlite3": None, "synth/steep_loaded_descent": None,
           "synth/sensor_dropout": None, "synth/noisy_sensors": None, "synth/unstable": WORN,
           "live/steep_loaded_descent": None, "live/unstable": WORN}
_CACHE: dict[str, object] = {}


def replayed(name: str, estimator: str = "compiled"):
    if (name, estimator) not in _CACHE:
        # the filterpy replays compare the margin path with the compiled one: the IMU's observed modes (the
        # same on either backend, ~2 s a bag) are left out of them to keep the suite under 10 minutes
        _CACHE[name, estimator] = replay(BAGS / name, config=SHIPPED[name], estimator=estimator,
                                         overrides={"observe.enabled": False} if estimator == "filterpy" else None)
    return _CACHE[name, estimator]


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "hop_monitor.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def recorded(bag: Path, topic: str) -> list:
    r = Reader(bag)
    r.open()
    try:
        return [TYPESTORE.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages() if c.topic == topic]
    finally:
        r.close()


def rle(seq):
    out = []
    for v in seq:
        if not out or out[-1] != v:
            out.append(v)
    return out


def _node_style(name: str, estimator: str = "compiled"):
    """The bag fed the way the node feeds its monitor: feed per message, step per tick."""
    from hop_monitor.bags import read_inputs
    from hop_monitor.model.truck import load_truck
    from hop_monitor.monitor import INPUT_NAMES, Monitor, MonitorSettings

    truck, params = load_truck(SHIPPED[name])
    msgs, _ = read_inputs(BAGS / name, params)
    mon = Monitor(truck, MonitorSettings.from_params({**params, "estimator.backend": estimator}))
    period = int(round(1e9 / params["monitor.rate_hz"]))
    t0 = int(msgs.receive_ns[0])
    n = (int(msgs.receive_ns[-1]) - t0) // period + 1
    out, k = [], 0
    for c in range(n):
        tick = t0 + c * period
        while k < len(msgs) and msgs.receive_ns[k] <= tick:
            rs = int(msgs.receive_ns[k]) * 1e-9
            st = msgs.stamp_s[k]
            mon.feed(INPUT_NAMES[msgs.which[k]], rs if np.isnan(st) else float(st), float(msgs.value_si[k]), rs)
            k += 1
        out.append(mon.step(tick * 1e-9))
    return out


@pytest.mark.parametrize("name,estimator", [("synth/noisy_sensors", "compiled"), ("synth/sensor_dropout", "compiled"),
                                            ("synth/unstable", "compiled"), ("live/steep_loaded_descent", "compiled"),
                                            ("synth/noisy_sensors", "filterpy"), ("synth/unstable", "filterpy")])
def test_offline_replay_is_the_node_path_to_the_bit(name, estimator):
    """bags.replay (filters over the whole bag, the model in batches of cycles) gives, cycle by cycle,
    exactly what feed/step per message and tick give (the node's path): every number, the text too,
    on either estimator backend."""
    offline = replayed(name, estimator).results
    live = _node_style(name, estimator)
    assert len(offline) == len(live) > 100
    nums = ("time_s", "margin", "robust_margin", "zeta_min", "frequency_hz", "growth_rate_per_s",
            "max_safe_speed_mps", "speed_mps", "accel_mps2", "grade_rad", "payload_kg")
    for a, b in zip(offline, live):
        assert (a.verdict, a.raw_class, a.level) == (b.verdict, b.raw_class, b.level)
        np.testing.assert_array_equal([getattr(a, f) for f in nums], [getattr(b, f) for f in nums])
    for a, b in list(zip(offline, live))[::25]:  # the text, built on demand, on a sample of cycles
        assert (a.message, a.values, a.inputs) == (b.message, b.values, b.inputs)
        assert [m.as_row() for m in a.modes] == [m.as_row() for m in b.modes]
    kinds = {(r.verdict.name, r.level) for r in offline}
    assert len(kinds) >= 2, kinds  # more than one verdict or level: the comparison covered a change


@pytest.mark.parametrize("name", list(SHIPPED))
def test_filterpy_and_compiled_backends_agree_on_every_shipped_bag(name):
    """The node's filterpy filters and the replay's compiled ones: the same verdict on every cycle,
    margins (and the estimates behind them) within 1e-9."""
    a, b = replayed(name, "compiled").results, replayed(name, "filterpy").results
    assert len(a) == len(b) > 100
    assert [r.verdict for r in a] == [r.verdict for r in b]
    assert [r.raw_class for r in a] == [r.raw_class for r in b]
    for field in ("margin", "robust_margin", "speed_mps", "accel_mps2", "grade_rad", "payload_kg"):
        x, y = (np.array([getattr(r, field) for r in rs]) for rs in (a, b))
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=field)
        scale = 1.0 if field != "payload_kg" else 1e5
        np.testing.assert_allclose(x[~np.isnan(x)], y[~np.isnan(y)], rtol=0, atol=1e-9 * scale, err_msg=field)
    assert replayed(name, "filterpy").settings.estimator_backend == "filterpy"


@pytest.mark.parametrize("name", list(SHIPPED))
def test_no_false_stable_and_no_warning_across_a_standstill(name):
    """On every cycle of every shipped bag: STABLE only at margin > 0; after a standstill no warning
    until the band is entered again; never 'slow to <= X km/h' with X at or above the current speed."""
    import re

    still = False
    for r in replayed(name).results:
        if r.verdict.name == "STABLE":
            assert r.margin > 0, (r.time_s, r.margin)
        if r.verdict.name == "INFEASIBLE" and "standstill" in r.message:
            still = True
        elif r.raw_class.name in ("POTENTIALLY_UNSTABLE", "UNSTABLE"):
            still = False
        elif still and r.raw_class.name == "STABLE":
            assert r.verdict.name == "STABLE" and not r.alarm, (r.time_s, r.margin, r.message)
        if r.verdict.name in ("POTENTIALLY_UNSTABLE", "UNSTABLE") and r.time_s == r.time_s:
            hit = re.search(r"slow to <= (\d+) km/h", r.message) if r.alarm else None
            if hit:
                assert float(hit.group(1)) < r.speed_mps * 3.6, (r.time_s, r.message)


def test_shipped_bags_stay_small():
    total = sum(f.stat().st_size for f in BAGS.rglob("*") if f.is_file())
    assert total < 5 * 1024 * 1024


@pytest.mark.parametrize("name", list(SHIPPED))
def test_shipped_bag_matches_stored_summary(name):
    exp = json.loads((BAGS / "expected" / f"{name.replace('/', '_')}.json").read_text())
    got = summarize(replayed(name))
    for key in ("verdict_sequence", "time_s", "warnings_raised", "rejected_inputs", "cycles", "distance_m"):
        assert got[key] == exp[key], key
    assert got["worst_margin"]["margin"] == pytest.approx(exp["worst_margin"]["margin"], abs=1e-12)
    assert got["worst_margin"]["t_s"] == exp["worst_margin"]["t_s"]


def test_scenarios_show_what_they_are_for():
    assert "UNSTABLE" in replayed("synth/unstable").verdict_sequence()
    assert replayed("synth/steep_loaded_descent").verdict_sequence()[-1] == "POTENTIALLY_UNSTABLE"
    assert "STALE" in replayed("synth/sensor_dropout").verdict_sequence()
    noisy = summarize(replayed("synth/noisy_sensors"))["rejected_inputs"]
    assert min(noisy.values()) > 20  # outliers and non-finite readings are rejected and counted


def test_sqlite3_and_mcap_give_identical_results():
    a, b = replayed("synth/haul_cycle"), replayed("synth/haul_cycle_sqlite3")
    assert len(a.results) == len(b.results)
    assert [r.margin for r in a.results] == pytest.approx([r.margin for r in b.results], abs=0, nan_ok=True)
    assert all((x.margin == y.margin) or (np.isnan(x.margin) and np.isnan(y.margin)) for x, y in zip(a.results, b.results))
    assert [r.verdict for r in a.results] == [r.verdict for r in b.results]


@pytest.mark.parametrize("name", ["live/steep_loaded_descent", "live/unstable"])
def test_recorded_bags_replay_to_their_recorded_outputs(name):
    live = [m.data for m in recorded(BAGS / name, "/hop_monitor/verdict")]
    live = [v for v in live if v != "STALE"] or live
    assert rle(live) == [v for v in replayed(name).verdict_sequence() if v != "STALE"]


def test_synth_is_reproducible_and_seeded(tmp_path):
    for p, seed in (("a", 3), ("b", 3), ("c", 4)):
        write_synth(tmp_path / p, "noisy_sensors", seed=seed, duration_s=20)
    data = {p: [raw for _, _, raw in _messages(tmp_path / p)] for p in "abc"}
    assert data["a"] == data["b"] and data["a"] != data["c"]
    meta = (tmp_path / "a" / "metadata.yaml").read_text()
    assert "version: 9" in meta and "std_msgs/msg/Float64" in meta


def _messages(bag):
    r = Reader(bag)
    r.open()
    try:
        return list(r.messages())
    finally:
        r.close()


def _connections(bag: Path) -> dict:
    """A bag's connections by topic."""
    with Reader(bag) as r:
        return {c.topic: c for c in r.connections}


def test_results_bag_holds_inputs_and_outputs_with_qos(tmp_path):
    res = replay(BAGS / "synth/steep_loaded_descent")
    write_replay_outputs(res, tmp_path, plot=False)
    bag = tmp_path / "results_bag"
    conns = _connections(bag)
    assert {"/speed", "/grade", "/payload", "/hop_monitor/margin", "/hop_monitor/robust_margin",
            "/hop_monitor/verdict", "/hop_monitor/modes", "/hop_monitor/max_safe_speed", "/diagnostics"} <= set(conns)
    assert conns["/hop_monitor/verdict"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert conns["/speed"].ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
    assert conns["/hop_monitor/margin"].msgcount == len(res.results)
    verdicts = [m.data for m in recorded(bag, "/hop_monitor/verdict")]
    assert verdicts == res.verdict_sequence()
    diag = recorded(bag, "/diagnostics")
    assert diag[0].status[0].name == "/hop_monitor: power hop" and diag[0].status[0].hardware_id == "reference-250t"
    # the inputs in the results bag are the originals: replaying it gives the same answer
    again = replay(bag)
    assert [x.margin for x in again.results] == [x.margin for x in res.results]
    files = {p.name for p in tmp_path.iterdir()}
    assert {"timeline.csv", "summary.json", "results_bag"} <= files


# sha256 over (topic, bag time, CDR bytes) of every message of the results bag of a shipped bag, as the
# code before the bags package was split wrote it (and, since issue 14, with the IMU's observed modes); it
# changes only with the expected summaries (a model change)
RESULTS_BAG_DIGESTS = {"synth/steep_loaded_descent": (12275, "3c398051582f8dea845ab58ea32c9b966c7809d6136fd1fba302db160d259b04"),
                       "live/unstable": (10600, "408a3666a78a06a44e080868c05b3ac097596593d0c9f50fa03d80e6a1232fae")}


@pytest.mark.parametrize("name", sorted(RESULTS_BAG_DIGESTS))
def test_results_bag_messages_are_those_of_the_reference_run(tmp_path, name):
    import hashlib

    write_replay_outputs(replayed(name), tmp_path, plot=False)
    msgs = _messages(tmp_path / "results_bag")
    digest = hashlib.sha256()
    for c, t_ns, raw in msgs:
        digest.update(c.topic.encode() + b"\0" + str(t_ns).encode() + b"\0" + bytes(raw))
    assert (len(msgs), digest.hexdigest()) == RESULTS_BAG_DIGESTS[name]


def test_results_bag_writes_every_output_channel_by_its_publish_rule(tmp_path):
    """Each OutputChannel on its resolved topic with its type and QoS; every-cycle outputs once per cycle with
    the cycle's values, the verdict when it changes, /diagnostics when DiagnosticsThrottle says so."""
    from hop_monitor.bags import rosbags_qos
    from hop_monitor.monitor import OUTPUTS, RESULTS_NODE_NAME, DiagnosticsThrottle, Publish, diagnostic_statuses

    res = replayed("live/steep_loaded_descent")
    write_replay_outputs(res, tmp_path, plot=False)
    bag = tmp_path / "results_bag"
    conns = _connections(bag)
    assert {ch.publish for ch in OUTPUTS} == set(Publish)
    for ch in OUTPUTS:
        c = conns[ch.resolved()]
        assert c.msgtype == ch.msgtype and c.ext.offered_qos_profiles == [rosbags_qos(ch.qos)], ch.name
    stamps = [int(round(x.time_s * 1e9)) for x in res.results]
    got = {}
    for c, t_ns, raw in _messages(bag):
        got.setdefault(c.topic, []).append((t_ns, TYPESTORE.deserialize_cdr(raw, c.msgtype)))
    same = lambda a, b: a == b or (np.isnan(a) and np.isnan(b))  # noqa: E731
    for topic, field in (("margin", "margin"), ("robust_margin", "robust_margin"), ("max_safe_speed", "max_safe_speed_mps")):
        seen = got[f"{RESULTS_NODE_NAME}/{topic}"]
        assert [t for t, _ in seen] == stamps
        assert all(same(m.data, getattr(x, field)) for (_, m), x in zip(seen, res.results)), topic
    modes = got[f"{RESULTS_NODE_NAME}/modes"]
    assert [t for t, _ in modes] == stamps
    for (_, m), x in zip(modes, res.results):
        assert [d.size for d in m.layout.dim] == [len(x.modes), 6]
        assert m.data.tolist() == [v for mode in x.modes for v in mode.as_row()]
    changes = [(t, x.verdict.name) for t, x in zip(stamps, res.results)]
    changes = [c for i, c in enumerate(changes) if i == 0 or changes[i - 1][1] != c[1]]
    assert [(t, m.data) for t, m in got[f"{RESULTS_NODE_NAME}/verdict"]] == changes
    throttle = DiagnosticsThrottle()
    due = [(t, x) for t, x in zip(stamps, res.results) if throttle.due(x, res.settings.diagnostics_period_s)]
    diag = got["/diagnostics"]
    assert len(res.results) > len(diag) > 1 and [t for t, _ in diag] == [t for t, _ in due]
    for (t, m), (_, x) in zip(diag, due):
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
        want = diagnostic_statuses(x, res.truck.id, res.info["topics"], RESULTS_NODE_NAME)
        assert [(s.name, s.level, s.message, s.hardware_id, {kv.key: kv.value for kv in s.values}) for s in m.status] \
            == [(n, int(lv), msg, hw, {k: str(v) for k, v in vals.items()}) for n, lv, msg, hw, vals in want]


def test_array_conversions_equal_the_node_conversion_bit_for_bit():
    """read_inputs converts whole columns; each input and unit gives what ``InputChannel.converter`` (the node's
    per-message reading_to_si) gives, NaN, +-inf and overflowing readings included."""
    from hop_monitor.bags.inputs import to_si
    from hop_monitor.model.params import ALL_PARAMS
    from hop_monitor.monitor import INPUTS

    rng = np.random.default_rng(0)
    readings = np.concatenate([rng.normal(0, 30, 2000), rng.uniform(-1e3, 1e3, 2000), [0.0, -0.0, np.nan, np.inf, -np.inf,
                               1e306, -1e306, 1e-310, 5e-324, 1.7e308, -1.7e308, 100.0, -100.0, 45.0]])
    choices = {p.name: p.choices for p in ALL_PARAMS}
    checked = 0
    for ch in INPUTS:
        for unit in (choices[ch.unit_param] if ch.unit_param else (None,)):
            params = {ch.unit_param: unit} if ch.unit_param else {}
            convert = ch.converter(params)
            want = np.array([convert(x) for x in readings])
            got = to_si(ch, params, readings.copy())
            assert got.dtype == np.float64 and np.array_equal(got.view(np.int64), want.view(np.int64)), (ch.name, unit)
            checked += 1
    assert checked >= 6


def test_replay_cli_writes_report(tmp_path):
    out = cli("replay", str(BAGS / "synth/steep_loaded_descent"), "--out", str(tmp_path / "r"), "--no-progress")
    assert out.returncode == 0, out.stderr
    # the loaded 14 % descent is in the band from its first cycle: no STABLE shown before the alarm is raised
    assert "x real time" in out.stdout and "verdicts: POTENTIALLY_UNSTABLE" in out.stdout
    assert "whole command" in out.stdout  # the analysis time and the whole time, both
    assert (tmp_path / "r" / "report.png").stat().st_size > 20_000


# ---------------------------------------------------------------- error paths
def _bad_bags(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    out = {}
    good = tmp_path / "good"
    write_synth(good, "steep_loaded_descent", duration_s=30)
    # wrong type on /speed
    wrong = tmp_path / "wrong"
    with open_writer(wrong, "mcap") as w:
        c = w.add_connection("/speed", "std_msgs/msg/String", typestore=TYPESTORE)
        g = w.add_connection("/grade", "std_msgs/msg/Float64", typestore=TYPESTORE)
        p = w.add_connection("/payload", "std_msgs/msg/Float64", typestore=TYPESTORE)
        String = TYPESTORE.types["std_msgs/msg/String"]
        w.write(c, 1, TYPESTORE.serialize_cdr(String(data="fast"), "std_msgs/msg/String"))
        for conn in (g, p):
            w.write(conn, 1, TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/Float64"](data=1.0), "std_msgs/msg/Float64"))
    out["wrong type"] = (wrong, "topic /speed has type std_msgs/msg/String, expected std_msgs/msg/Float64")
    empty = tmp_path / "empty"
    with open_writer(empty, "mcap") as w:
        for t in ("/speed", "/grade", "/payload"):
            w.add_connection(t, "std_msgs/msg/Float64", typestore=TYPESTORE)
    out["empty"] = (empty, "bag is empty")
    missing = tmp_path / "missing"
    with open_writer(missing, "sqlite3") as w:
        c = w.add_connection("/speed", "std_msgs/msg/Float64", typestore=TYPESTORE)
        w.write(c, 1, TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/Float64"](data=1.0), "std_msgs/msg/Float64"))
    out["missing topic"] = (missing, "missing topic /grade")
    trunc = tmp_path / "truncated"
    shutil.copytree(good, trunc)
    mcap = next(trunc.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    out["truncated"] = (trunc, "truncated")
    nometa = tmp_path / "nometa"
    write_synth(nometa, "steep_loaded_descent", duration_s=5, storage="sqlite3")
    (nometa / "metadata.yaml").unlink()
    out["sqlite3 without metadata"] = (nometa, "cannot open bag")
    out["no such bag"] = (tmp_path / "nope", "no such bag")
    return out


def test_every_bad_bag_gets_one_line_and_exit_2(tmp_path):
    for what, (bag, needle) in _bad_bags(tmp_path).items():
        with pytest.raises(BagError) as exc:
            replay(bag)
        assert needle in str(exc.value) and str(bag) in str(exc.value), what
        out = cli("replay", str(bag), "--out", str(tmp_path / "o"), "--no-progress")
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and needle in lines[0], (what, out.stderr)
        assert "Traceback" not in out.stderr


@contextlib.contextmanager
def live_node(node_args, topic, msgtype, callback, qos, extra=()):
    """hop_monitor_node in its own process (sim time) and a listener on ``topic``; yields spin(seconds or
    until a condition). Tears everything down."""
    import rclpy

    node = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-p", "use_sim_time:=true",
                             *node_args], env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    sub = rclpy.create_node("test_listener", context=ctx)
    sub.create_subscription(msgtype, topic, callback, qos)
    for args in extra:  # more (topic, type, callback, qos) subscriptions
        sub.create_subscription(args[1], args[0], args[2], args[3])
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(sub)

    def spin_until(cond, timeout, what):
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline and node.poll() is None, f"timed out waiting for {what}"
            ex.spin_once(timeout_sec=0.05)
    try:
        spin_until(lambda: sub.count_publishers(topic) > 0, 30, "the node to start")
        yield spin_until
    finally:
        exited = stop_node(node, timeout_s=15)  # never leave a node running; and say so
        ex.shutdown()
        sub.destroy_node()
        rclpy.try_shutdown(context=ctx)
        assert exited, "hop_monitor_node did not exit within 15 s of SIGINT"


def play_process(bag, *args):
    return subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", "play", str(bag), *args], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


# ---------------------------------------------------------------- live == offline
def _runs(times, verdicts, end):
    """(verdict, start, end) runs of a step function given at change times."""
    out = []
    for k, (t, v) in enumerate(zip(times, verdicts)):
        t_next = times[k + 1] if k + 1 < len(times) else end
        if out and out[-1][0] == v:
            out[-1] = (v, out[-1][1], t_next)
        else:
            out.append((v, t, t_next))
    return out


def _lasting(runs, min_s):
    """The verdict sequence of the runs that last at least ``min_s`` (STALE left out), merged."""
    return rle([v for v, a, b in runs if b - a >= min_s and v != "STALE"])


# played live (20x, ~10-20 s each): the haul cycle (every verdict) and the hop (the recorded one; synth/unstable
# is the same scenario); the steep descent and the fault variants replay offline only (their live paths: test_faults, test_node_live, the record
# test) -- the suite must stay under 10 minutes
LIVE_BAGS = ["synth/haul_cycle", "live/unstable"]


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("name", LIVE_BAGS)
def test_every_shipped_bag_played_live_agrees_with_the_offline_replay(name):
    """The live node (own process, sim time) fed by `hop-monitor play --rate 20` and the offline replay
    of the same bag: the same verdict at >= 97 % of the time both have one, and the same sequence of
    the verdicts that last 1 s or more. What may differ, and why (docs/reliability.md): the node ticks
    on its sim-time timer, whose phase against the bag and whose catch-up after each /clock step differ
    from the replay's exact t0 + k/rate ticks, and Float64 inputs are stamped with the node clock at
    receipt; so a margin within a hair of 0 can fall on either side for a cycle or two."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from hop_monitor.monitor import output_channel
    from hop_monitor.ros.qos import qos_profile
    VERDICT_QOS = qos_profile(output_channel("verdict").qos)

    clock = [0.0]
    changes: list[tuple[float, str]] = []

    first_clock: list[float] = []

    def on_clock(m):
        clock[0] = m.clock.sec + m.clock.nanosec * 1e-9
        if not first_clock:
            first_clock.append(clock[0])

    args = ["--params-file", str(SHIPPED[name])] if SHIPPED[name] else []
    with live_node(args, "/hop_monitor/verdict", String, lambda m: changes.append((clock[0], m.data)), VERDICT_QOS,
                   extra=[("/clock", Clock, on_clock, 10)]) as spin_until:
        player = play_process(BAGS / name, "--rate", "20", "--topics", "/speed", "/grade", "/payload")
        try:
            spin_until(lambda: player.poll() is not None, 180, "play to finish")
            assert player.returncode == 0, player.stderr.read().decode()
            end = time.monotonic() + 1.0
            spin_until(lambda: time.monotonic() > end, 5, "the last verdicts")
        finally:
            if player.poll() is None:
                player.kill()
    res = replayed(name)
    t_off = np.array([r.time_s for r in res.results])
    v_off = [r.verdict.name for r in res.results]
    t_end = float(t_off[-1])
    # a verdict that arrived before this listener's first /clock (a loaded machine: the player's /clock
    # may reach the node first) was in force from the bag's start: time it at the first clock seen
    live = [(t if t > 0 else (first_clock[0] if first_clock else 0.0), v) for t, v in changes]
    live = [(t, v) for t, v in live if t > 0]
    assert live, changes
    t_live = np.array([t for t, _ in live])
    idx = np.searchsorted(t_live, t_off, side="right") - 1  # the live verdict in force at each offline tick
    both = [(v_off[k], live[i][1]) for k, i in enumerate(idx) if i >= 0 and live[i][1] != "STALE"
            and v_off[k] != "STALE"]
    agree = sum(a == b for a, b in both) / len(both)
    # coverage: at 20x on a loaded 2-core machine the live node may lag into STALE for a while
    assert len(both) > 0.5 * len(v_off) and agree >= 0.97, (agree, len(both), len(v_off))
    # the sequences are compared from the live node's first fresh verdict on: on a loaded machine it may
    # still be discovering the player's topics while the bag's first seconds go by (it is STALE then)
    t_fresh = next((t for t, v in live if v != "STALE"), t_end)
    keep = t_off >= t_fresh
    off_runs = _runs(list(t_off[keep]), [v for v, k in zip(v_off, keep) if k], t_end + 0.05)
    live_runs = _runs(list(t_live), [v for _, v in live], t_end + 0.05)
    assert _lasting(live_runs, 1.0) == _lasting(off_runs, 1.0), (live_runs, off_runs)
    if name.endswith("unstable"):
        assert "UNSTABLE" in _lasting(live_runs, 1.0)  # the power hop is seen live too


@pytest.mark.ros
@pytest.mark.slow
def test_record_live_node_then_replay_gives_the_recorded_verdicts(tmp_path):
    """`hop-monitor record --scenario`: the live node recorded through ROS; its bag replays to its own verdicts."""
    out = tmp_path / "live"
    # --no-imu: at 10x sim speed the IMU is 1,000 messages and 5 observed-modes updates (~26 ms each) per wall
    # second on the node's one thread, which can hold a cycle back by over 1 s of sim time on a loaded machine
    # (at 1x, ~4 % of a core); the margin path is what this test is about (test_node_observed covers the IMU)
    run = cli("record", "--out", str(out), "--scenario", "steep_loaded_descent", "--speedup", "10", "--no-imu",
              timeout=180)
    assert run.returncode == 0, run.stderr
    r = Reader(out)
    r.open()
    topics = {c.topic: c.msgcount for c in r.connections}
    margin_conn = [c for c in r.connections if c.topic == "/hop_monitor/margin"]
    stamps = np.array([t for _, t, _ in r.messages(connections=margin_conn)]) * 1e-9
    r.close()
    # what the design promises, not a count a loaded machine may miss: every input recorded, a margin
    # every cycle with no gap longer than the input timeout (1 s), diagnostics at ~1 Hz
    assert topics["/speed"] > 1000 and topics["/diagnostics"] > 50
    span = stamps[-1] - stamps[0]
    assert span > 100 and np.max(np.diff(stamps)) <= 1.0, np.max(np.diff(stamps))
    assert topics["/hop_monitor/margin"] >= 0.5 * span * 20  # 20 Hz cycles, half of them at the very least
    live = [m.data for m in recorded(out, "/hop_monitor/verdict") if m.data != "STALE"]
    assert rle(live) == [v for v in replay(out).verdict_sequence() if v != "STALE"] == ["POTENTIALLY_UNSTABLE"]


def test_replay_stamped_speed_uses_header_stamps(tmp_path):
    """geometry_msgs/TwistStamped speed (header stamps 40 ms before the bag time) replays like Float64."""
    plain = tmp_path / "plain"
    stamped = tmp_path / "stamped"
    write_synth(plain, "steep_loaded_descent", duration_s=20)
    TS = TYPESTORE.types["geometry_msgs/msg/TwistStamped"]
    Header, Time, Twist, Vec = (TYPESTORE.types[t] for t in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time",
                                                             "geometry_msgs/msg/Twist", "geometry_msgs/msg/Vector3"))
    with open_writer(stamped, "mcap") as w:
        conns = {}
        for c, t_ns, raw in _messages(plain):
            if c.topic not in conns:
                mt = "geometry_msgs/msg/TwistStamped" if c.topic == "/speed" else c.msgtype
                conns[c.topic] = w.add_connection(c.topic, mt, typestore=TYPESTORE)
            if c.topic == "/speed":
                v = TYPESTORE.deserialize_cdr(raw, c.msgtype).data
                st = t_ns - 40_000_000
                msg = TS(header=Header(stamp=Time(sec=st // 10**9, nanosec=st % 10**9), frame_id="base_link"),
                         twist=Twist(linear=Vec(x=v, y=0.0, z=0.0), angular=Vec(x=0.0, y=0.0, z=0.0)))
                raw = TYPESTORE.serialize_cdr(msg, "geometry_msgs/msg/TwistStamped")
            w.write(conns[c.topic], t_ns, raw)
    with pytest.raises(BagError, match="has type geometry_msgs/msg/TwistStamped"):
        replay(stamped)  # default input.speed_type is float64
    a = replay(plain)
    b = replay(stamped, overrides={"input.speed_type": "twist_stamped"})
    assert b.verdict_sequence() == a.verdict_sequence()
    assert b.results[-1].margin == pytest.approx(a.results[-1].margin, abs=1e-4)
    assert b.results[-1].margin != a.results[-1].margin  # the header stamps really were used


@pytest.mark.ros
@pytest.mark.slow
def test_looped_play_resets_the_live_node(tmp_path):
    """`play --loop` sends /clock back at every loop: the node resets filters and hysteresis each time."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hop_monitor.monitor import output_channel
    from hop_monitor.ros.qos import qos_profile
    OUTPUT_QOS = qos_profile(output_channel("diagnostics").qos)

    bag = tmp_path / "short"
    write_synth(bag, "steep_loaded_descent", duration_s=8)
    resets: list[int] = []

    def on_diag(msg):
        for st in msg.status:
            if st.name == "/hop_monitor: power hop":
                resets.append(int({kv.key: kv.value for kv in st.values}.get("clock_resets", 0)))
    with live_node(["-p", "monitor.diagnostics_period_s:=0.5"], "/diagnostics", DiagnosticArray, on_diag,
                   OUTPUT_QOS) as spin_until:
        player = play_process(bag, "--rate", "4", "--loop")
        try:
            spin_until(lambda: resets and max(resets) >= 2, 60, f"resets (seen {resets[-5:]})")
        finally:
            player.send_signal(signal.SIGINT)
            player.wait(timeout=10)
    assert max(resets) >= 2  # one per loop


def test_replay_counts_infinite_readings_as_non_finite_like_the_node(tmp_path):
    """+-inf on the grade (percent: atan(inf) would be a finite pi/2) and on the payload (tonnes) is
    non_finite offline as on the node, never out_of_range or accepted."""
    plain = tmp_path / "plain"
    bad = tmp_path / "inf"
    write_synth(plain, "steep_loaded_descent", duration_s=10)
    F64 = TYPESTORE.types["std_msgs/msg/Float64"]
    n = {"/grade": 0, "/payload": 0}
    msgs = _messages(plain)
    t_mid = (msgs[0][1] + msgs[-1][1]) // 2
    with open_writer(bad, "mcap") as w:
        conns = {}
        for c, t_ns, raw in msgs:
            if c.topic not in conns:
                conns[c.topic] = w.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
            if c.topic in n and n[c.topic] < 3 and t_ns > t_mid:  # three readings mid-bag: +inf, -inf, +inf
                n[c.topic] += 1
                raw = TYPESTORE.serialize_cdr(F64(data=float("inf") if n[c.topic] % 2 else -float("inf")),
                                              "std_msgs/msg/Float64")
            w.write(conns[c.topic], t_ns, raw)
    assert n == {"/grade": 3, "/payload": 3}
    last = replay(bad).results[-1]
    st = {s.name: s.values for s in last.inputs}
    for name in ("grade", "payload"):
        assert st[name]["rejected_non_finite"] == "3", (name, st[name])
        assert st[name]["rejected_out_of_range"] == "0", (name, st[name])


@pytest.mark.ros
def test_record_namespace_records_a_namespaced_node(tmp_path):
    """`record --namespace truck7` records /truck7/hop_monitor/* (the default list would miss them all)."""
    node = subprocess.Popen([sys.executable, "-m", "hop_monitor.ros.node", "--ros-args", "-r", "__ns:=/truck7"],
                            env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = tmp_path / "ns"
        run = cli("record", "--out", str(out), "--duration", "6", "--namespace", "truck7", timeout=60)
        assert run.returncode == 0, run.stderr
    finally:
        stop_node(node, timeout_s=15)
    r = Reader(out)
    r.open()
    counts = {c.topic: c.msgcount for c in r.connections}
    r.close()
    assert counts.get("/truck7/hop_monitor/margin", 0) > 10 and counts.get("/truck7/hop_monitor/verdict", 0) >= 1
    assert "/hop_monitor/margin" not in counts
