"""``synth``: a scenario's telemetry (bags.scenarios) written as a bag of the registry's inputs (no ROS imports)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..monitor import INPUTS
from .messages import TYPESTORE, builder
from .qos import rosbags_qos
from .scenarios import SCENARIOS, generate
from .storage import WRITTEN_BY, discard_partial, open_writer, prepare_output
from .topics import input_topic

__all__ = ["BAG_EPOCH_NS", "write_synth"]

BAG_EPOCH_NS = 1_767_225_600 * 10**9  # synthetic bags start at 2026-01-01T00:00:00Z


def write_synth(path: str | Path, scenario: str, *, seed: int = 0, storage: str = "mcap", rate_hz: float = 10.0,
                duration_s: float | None = None, loops: int = 1, overwrite: bool = False,
                compress: bool = False) -> dict[str, Any]:
    """Write scenario telemetry at ``rate_hz``: every input of ``monitor.INPUTS`` on its topic, in its default
    message form (std_msgs/Float64) and the units of the default parameters (/speed m/s, /grade %, /payload t)."""
    path = Path(path)
    tel = generate(scenario, rate_hz=rate_hz, seed=seed, duration_s=duration_s, loops=loops)
    prepare_output(path, overwrite)  # after the input checks: a bad argument deletes nothing
    started = False
    try:
        with open_writer(path, storage, compress) as w:
            started = True
            w.set_custom_data(WRITTEN_BY, f"hop-monitor synth {scenario}")
            streams = [(w.add_connection(input_topic(ch), ch.forms[0].msgtype, typestore=TYPESTORE,
                                         offered_qos_profiles=[rosbags_qos(ch.qos)]),
                        builder(ch.forms[0].msgtype), tel.meas[ch.name], tel.sent[ch.name]) for ch in INPUTS]
            for i, t in enumerate(tel.t_s):
                stamp = BAG_EPOCH_NS + int(round(t * 1e9))
                for conn, build, meas, sent in streams:
                    if sent[i]:
                        w.write(conn, stamp, build(meas[i], stamp))
    except BaseException as exc:  # interrupted or failed: no half-written bag left behind
        if started:
            discard_partial(path)
        if isinstance(exc, KeyboardInterrupt):
            raise type(exc)(f"{path}: no bag written") from None  # SIGTERM stays SIGTERM
        raise
    return {"scenario": scenario, "description": SCENARIOS[scenario].description, "seed": seed,
            "storage": storage, "rate_hz": rate_hz, "duration_s": tel.duration_s,
            "truck_overrides": tel.overrides}
