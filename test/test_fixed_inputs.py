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
    with pytest.raises(ConfigError, match="every input is fixed"):
        replay(BAGS / "steep_loaded_descent", overrides=everything)
