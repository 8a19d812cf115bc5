"""An input fixed by a parameter instead of read from its topic (``input.<name>_source: fixed``): a truck
without a payload system, a level test track. The replay (and the node, test_node_observed/test_node_live)
then need no topic for it, and the cycle uses the value as a fresh, unchanging sample."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, Writer

from hop_monitor.bags import replay
from hop_monitor.bags.messages import TYPESTORE
from hop_monitor.errors import BagError, ConfigError
from hop_monitor.monitor import Monitor, MonitorSettings, input_channel
from hop_monitor.model.truck import default_truck

BAGS = Path(__file__).resolve().parents[1] / "bags" / "synth"


def _without(topic: str, src: Path, out: Path) -> Path:
    """A copy of bag ``src`` without ``topic``."""
    with Reader(src) as r, Writer(out, version=8) as w:
        conns = {}
        for c in r.connections:
            if c.topic != topic:
                conns[c.id] = w.add_connection(c.topic, c.msgtype, typestore=TYPESTORE, serialization_format="cdr",
                                               offered_qos_profiles=c.ext.offered_qos_profiles)
        for c, t, raw in r.messages(connections=[c for c in r.connections if c.id in conns]):
            w.write(conns[c.id], t, raw)
    return out


def test_a_bag_without_payload_replays_with_the_payload_fixed(tmp_path):
    bag = _without("/payload", BAGS / "steep_loaded_descent", tmp_path / "no_payload")
    with pytest.raises(BagError, match="missing topic /payload"):
        replay(bag)
    fixed = {"input.payload_source": "fixed", "input.payload_fixed_t": 227.0}
    res = replay(bag, overrides=fixed)
    full = replay(BAGS / "steep_loaded_descent")
    assert len(res.results) == len(full.results)
    evaluated = [r for r in res.results if math.isfinite(r.payload_kg)]
    assert len(evaluated) > 0.9 * len(res.results)
    assert all(r.payload_kg == 227000.0 for r in evaluated)
    status = res.results[-1].inputs[2]
    assert status.name == "payload" and int(status.level) == 0 and status.values["fixed"] == "true"
    assert status.message.startswith("fixed at 227 t (input.payload_fixed_t")
    # the scenario's payload is 227 t with sensor noise: the same verdicts for nearly all of the descent
    same = np.mean([a.verdict == b.verdict for a, b in zip(res.results, full.results)])
    assert same > 0.95, same
    assert "payload" not in res.info["topics"]


def test_a_fixed_grade_is_read_in_percent_whatever_the_topic_unit():
    ch = input_channel("grade")
    params = {"input.grade_source": "fixed", "input.grade_fixed_percent": 10.0, "input.grade_unit": "degrees"}
    assert ch.fixed_si(params) == pytest.approx(math.atan(0.10))
    assert ch.fixed_si({**params, "input.grade_source": "topic"}) is None


def test_a_fixed_input_is_always_fresh_and_a_read_one_still_goes_stale():
    settings = MonitorSettings(grade_source="fixed", grade_fixed_percent=-8.0, payload_source="fixed",
                               payload_fixed_t=100.0)
    mon = Monitor(default_truck(), settings)
    assert mon.fixed_inputs == {"grade", "payload"}
    for k in range(20):
        mon.feed("speed", 0.05 * k, 8.0, 0.05 * k)
    r = mon.step(1.0)
    assert r.verdict.name != "STALE" and r.grade_rad == pytest.approx(math.atan(-0.08)) and r.payload_kg == 100e3
    late = mon.step(10.0)  # the speed went stale; the fixed ones did not
    assert late.verdict.name == "STALE"
    assert [int(s.level) for s in late.inputs] == [3, 0, 0]


def test_every_input_fixed_is_refused(tmp_path):
    everything = {f"input.{n}_source": "fixed" for n in ("speed", "grade", "payload")}
    with pytest.raises(ConfigError, match="no input is read from its topic"):
        replay(BAGS / "steep_loaded_descent", overrides=everything)


# ---------------------------------------------------------------- the grade from the IMU
def test_imu_grade_corrects_the_apparent_tilt_for_the_acceleration():
    """f_x = g sin(beta) + dV/dt (monitor/imu_grade.py): a truck accelerating at 1 m/s^2 on a 10 % climb reads an
    apparent tilt of ~16 %; the grade is the 10 %."""
    from hop_monitor.model.truck import GRAVITY_MPS2
    from hop_monitor.monitor import ImuGrade
    beta, accel = math.atan(0.10), 1.0
    est = ImuGrade()
    out = []
    for k in range(300):  # 3 s at 100 Hz; speed at 50 Hz
        t = 0.01 * k
        if k % 2 == 0:
            est.feed_speed(t, 5.0 + accel * t)
        g = est.feed_imu(t, [GRAVITY_MPS2 * math.sin(beta) + accel, 0.0, GRAVITY_MPS2 * math.cos(beta)])
        if g is not None:
            out.append(g)
    assert len(out) == 5 and all(abs(math.tan(g.grade_rad) - 0.10) < 1e-9 for g in out)
    apparent = math.atan((GRAVITY_MPS2 * math.sin(beta) + accel) / (GRAVITY_MPS2 * math.cos(beta)))
    assert math.tan(apparent) > 0.155  # what an uncorrected tilt would say


def test_a_bag_without_grade_replays_with_the_grade_from_its_imu(tmp_path):
    bag = _without("/grade", BAGS / "steep_loaded_descent", tmp_path / "no_grade")
    with pytest.raises(BagError, match="missing topic /grade"):
        replay(bag)
    res = replay(bag, overrides={"input.grade_source": "imu"})
    ref = replay(BAGS / "steep_loaded_descent")
    g, g_ref = (np.array([r.grade_rad for r in x.results]) for x in (res, ref))
    both = np.isfinite(g) & np.isfinite(g_ref)
    assert both.mean() > 0.95
    err = np.abs(np.tan(g[both]) - np.tan(g_ref[both])) * 100  # percent grade
    assert err.mean() < 1.5 and np.percentile(err, 95) < 3.5, (err.mean(), np.percentile(err, 95))
    assert np.mean([a.verdict == b.verdict for a, b in zip(res.results, ref.results)]) > 0.95
    assert int(res.results[-1].inputs[1].level) == 0 and res.info["topics"]["grade"] == "/imu (imu)"
    no_imu = _without("/imu", BAGS / "steep_loaded_descent", tmp_path / "no_imu")
    with pytest.raises(BagError, match="input.grade_source is imu but the bag has no messages on /imu"):
        replay(no_imu, overrides={"input.grade_source": "imu"})


def test_imu_grade_per_message_and_per_bag_agree_to_the_bit():
    """The node rotates each IMU message (``ImuGrade.feed_imu``), the replay a whole bag at once
    (``mount.component`` then ``feed_forward_force``): with a tilted mount they give the same grade samples."""
    from hop_monitor.monitor import ImuGrade, rpy_to_xyzw
    rng = np.random.default_rng(1)
    n = 600
    t = np.arange(n) / 100.0
    accel = rng.normal(0.0, 0.5, (n, 3)) + [1.0, 0.0, 9.7]
    q = rpy_to_xyzw(0.02, -0.05, 0.1)
    one, many = ImuGrade(q), ImuGrade(q)
    fx = many.mount.component(0, accel)
    a, b = [], []
    for k in range(n):
        if k % 2 == 0:
            one.feed_speed(t[k], 6.0 + 0.1 * t[k])
            many.feed_speed(t[k], 6.0 + 0.1 * t[k])
        a.append(one.feed_imu(t[k], accel[k]))
        b.append(many.feed_forward_force(t[k], float(fx[k])))
    assert a == b and sum(g is not None for g in a) >= 10
