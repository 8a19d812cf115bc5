"""The offline replay's files (no ROS imports): timeline.csv, summary.json, report.png and the results bag,
staged in ``out/.replay-partial/`` and renamed in once all are complete.

With a second params file (``compare``: the same bag's replay under it, ``replay.compare_replays``), the
files gain, and change nothing they already hold: timeline.csv two last columns (``COMPARE_TIMELINE_FIELDS``:
the compare file's margin and verdict in the same cycle), summary.json a last ``compare`` section
(``ReplayComparison.as_json``), report.png the compare file's margin on the margin panel, the legend naming
both files. observed_modes.csv and the results bag are the main file's alone.

The results bag holds the inputs exactly as recorded and every output of ``monitor.OUTPUTS`` as the node
publishes it: the channel's topic (as ``monitor.RESULTS_NODE_NAME``), message type, QoS and Publish rule.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from rosbags.interfaces import Connection

from ..errors import BagError
from ..monitor import (INPUTS, OBSERVED_FIELDS, OBSERVED_LABELS, OUTPUTS, RESULTS_NODE_NAME, DiagnosticsThrottle,
                       OutputChannel, OutputContext, Publish)
from ..staging import clear_stage
from .messages import TYPESTORE, Builder, builder
from .qos import rosbags_qos
from .replay import ReplayComparison, ReplayResult, series, summarize
from .storage import WRITTEN_BY, discard_partial, not_our_bag, open_writer, remove_bag

__all__ = ["Progress", "TIMELINE_FIELDS", "COMPARE_TIMELINE_FIELDS", "OBSERVED_TIMELINE_FIELDS", "write_timeline",
           "write_observed_timeline", "write_results_bag", "write_replay_outputs", "config_label"]

Progress = Callable[[str, int, int], None]  # (stage, done, total)

TIMELINE_FIELDS = ("t_s", "stamp_ns", "verdict", "raw_class", "level", "margin", "robust_margin", "zeta_min",
                   "frequency_hz", "growth_rate_per_s", "max_safe_speed_mps", "speed_mps", "accel_mps2",
                   "grade_percent", "payload_t", "message")
COMPARE_TIMELINE_FIELDS = ("compare_margin", "compare_verdict")  # after TIMELINE_FIELDS, with a compare file


def write_timeline(res: ReplayResult, path: Path, progress: Progress | None = None,
                   compare: ReplayResult | None = None) -> None:
    """timeline.csv: one row per cycle (``TIMELINE_FIELDS``; margins with every digit, readings to 6); with
    ``compare`` (the same cycles under a second params file) ``COMPARE_TIMELINE_FIELDS`` after them."""
    s = series(res)
    extra = compare.results if compare is not None else None
    n = len(res.results)
    g = lambda x: "nan" if not np.isfinite(x) else f"{x:.6g}"  # noqa: E731
    tmp = path.with_name(f".{path.name}.partial")  # ``path`` appears only complete
    try:
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TIMELINE_FIELDS + (COMPARE_TIMELINE_FIELDS if extra is not None else ()))
            for i, r in enumerate(res.results):
                row = [f"{s['t_s'][i]:.3f}", int(round(r.time_s * 1e9)), r.verdict.name, r.raw_class.name,
                       r.level.name, repr(r.margin), repr(r.robust_margin), repr(r.zeta_min),
                       repr(r.frequency_hz), repr(r.growth_rate_per_s), repr(r.max_safe_speed_mps),
                       g(s["speed_mps"][i]), g(s["accel_mps2"][i]), g(s["grade_percent"][i]),
                       g(s["payload_t"][i]), r.message]
                if extra is not None:
                    row += [repr(extra[i].margin), extra[i].verdict.name]
                w.writerow(row)
                if progress and (i % 2000 == 0 or i == n - 1):
                    progress("timeline.csv", i + 1, n)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


OBSERVED_TIMELINE_FIELDS = ("t_s", "stamp_ns", "state", "level", "hop_detected", "out_of_calibration",
                            *(f"{label}_{name}" for label in OBSERVED_LABELS for name in OBSERVED_FIELDS[:-2]),
                            "message")


def write_observed_timeline(res: ReplayResult, path: Path) -> None:
    """observed_modes.csv: one row per observed-modes update (``OBSERVED_TIMELINE_FIELDS``): observed beside
    predicted frequency and zeta per mode, the hop and calibration rules' outcome."""
    t0 = res.t0_ns * 1e-9
    tmp = path.with_name(f".{path.name}.partial")
    try:
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(OBSERVED_TIMELINE_FIELDS)
            for o in res.observed:
                w.writerow([f"{o.time_s - t0:.3f}", int(round(o.time_s * 1e9)), o.state.name, o.level_name,
                            int(o.hop_detected), " ".join(o.out_of_calibration),
                            *(repr(x) for label in OBSERVED_LABELS for x in o.mode(label).as_row()[:-2]),
                            o.message(res.info["topics"].get("imu", "/imu"))])
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def _observed_series(res: ReplayResult):
    """The report's observed-modes panels (study.plots.ObservedSeries) from the replay's updates."""
    from ..study.plots import ObservedSeries
    obs, t0 = res.observed, res.t0_ns * 1e-9

    def col(name: str) -> dict[str, np.ndarray]:
        return {label: np.array([getattr(o.mode(label), name) for o in obs]) for label in OBSERVED_LABELS}
    return ObservedSeries(np.array([o.time_s - t0 for o in obs]), col("frequency_hz"), col("frequency_std_hz"),
                          col("zeta"), col("zeta_std"), col("predicted_frequency_hz"), col("predicted_zeta"),
                          np.array([o.hop_detected for o in obs]))


# ---------------------------------------------------------------- results bag
_UNSET = object()


@dataclass(slots=True)
class _OutputStream:
    """One output channel being written: its connection, builder and Publish rule state."""

    channel: OutputChannel
    connection: Connection
    build: Builder
    last: Any = _UNSET  # Publish.ON_CHANGE: the last value written


def write_results_bag(res: ReplayResult, path: Path, storage: str = "mcap", compress: bool = False,
                      progress: Progress | None = None) -> None:
    """Inputs (as read) and every output channel, cycle by cycle by its Publish rule (the verdict when it
    changes, diagnostics throttled by ``monitor.DiagnosticsThrottle``), with the node's QoS in the metadata."""
    ctx = OutputContext(node_name=RESULTS_NODE_NAME, hardware_id=res.truck.id, input_topics=res.info["topics"])
    period_s = res.settings.diagnostics_period_s
    throttle = DiagnosticsThrottle()
    input_qos = {ch.name: rosbags_qos(ch.qos) for ch in INPUTS}
    with open_writer(path, storage, compress) as w:  # an exception aborts it: no metadata.yaml, never complete-looking
        w.set_custom_data(WRITTEN_BY, "hop-monitor replay")
        msgs = res.inputs
        # the input topics exactly as recorded, each with its input's QoS
        name_of = {topic: name for name, topic in res.info["topics"].items()}
        inputs = [w.add_connection(topic, msgtype, typestore=TYPESTORE,
                                   offered_qos_profiles=[input_qos[name_of[topic]]])
                  for topic, msgtype in msgs.topics]
        streams = [_OutputStream(ch, w.add_connection(ch.resolved(), ch.msgtype, typestore=TYPESTORE,
                                                      offered_qos_profiles=[rosbags_qos(ch.qos)]), builder(ch.msgtype))
                   for ch in OUTPUTS if ch.publish is not Publish.ON_OBSERVATION]
        observed_streams = [_OutputStream(ch, w.add_connection(ch.resolved(), ch.msgtype, typestore=TYPESTORE,
                                                               offered_qos_profiles=[rosbags_qos(ch.qos)]),
                                          builder(ch.msgtype))
                            for ch in OUTPUTS if ch.publish is Publish.ON_OBSERVATION]
        j, n_obs = 0, len(res.observed)
        k, n_in = 0, len(msgs)
        n = len(res.results)
        for i, r in enumerate(res.results):
            if progress and (i % 2000 == 0 or i == n - 1):
                progress("results_bag", i + 1, n)
            t_ns = int(round(r.time_s * 1e9))
            while k < n_in and msgs.receive_ns[k] <= t_ns:
                if msgs.connection[k] >= 0:  # -1: a sample derived in the replay (the grade from the IMU)
                    w.write(inputs[msgs.connection[k]], int(msgs.receive_ns[k]), msgs.raw[k])
                k += 1
            while j < n_obs and res.observed[j].time_s <= r.time_s:  # the IMU timer's outputs, at their updates
                o, o_ns = res.observed[j], int(round(res.observed[j].time_s * 1e9))
                for s in observed_streams:
                    w.write(s.connection, o_ns, s.build(s.channel.value(o, ctx), o_ns))
                j += 1
            diagnostics_due = None
            for s in streams:  # in OUTPUTS' order: the order the node publishes them in a cycle
                publish = s.channel.publish
                if publish is Publish.THROTTLED:
                    if diagnostics_due is None:
                        diagnostics_due = throttle.due(r, period_s)
                    if not diagnostics_due:
                        continue
                    value = s.channel.value(r, ctx)
                elif publish is Publish.ON_CHANGE:
                    value = s.channel.value(r, ctx)
                    if value == s.last:
                        continue
                    s.last = value
                else:
                    value = s.channel.value(r, ctx)
                w.write(s.connection, t_ns, s.build(value, t_ns))


# ---------------------------------------------------------------- all of them
def write_replay_outputs(res: ReplayResult, out_dir: str | Path, *, results_bag: bool = True,
                         storage: str = "mcap", plot: bool = True, progress: Progress | None = None,
                         compare: ReplayResult | None = None,
                         comparison: ReplayComparison | None = None) -> dict[str, Any]:
    """timeline.csv, summary.json, report.png and results_bag/ in ``out_dir``; returns the summary.

    ``compare`` and ``comparison`` (both or neither): the same bag's replay under a second params file and
    ``compare_replays`` of the two; they add the compare columns, section and margin line (module docstring).

    All are written in ``out_dir/.replay-partial/`` and renamed into ``out_dir`` once all are complete,
    summary.json last (the "complete" marker): an interrupted or failed run leaves none of them. Outputs of
    an earlier run in ``out_dir`` are removed first, by name, summary.json first; an existing results_bag/
    only if it is a bag hop-monitor wrote (anything else there is refused: BagError, nothing touched)."""
    if (compare is None) != (comparison is None):
        raise ValueError("write_replay_outputs: compare and comparison go together (replay.compare_replays)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = ("summary.json", "timeline.csv", "observed_modes.csv", "report.png")
    for name in files:
        if (out / name).is_dir() and not (out / name).is_symlink():
            raise BagError(f"{out / name}: is a directory, not an output of hop-monitor replay (use another --out)")
    bag = out / "results_bag"
    stale_bag = bag.exists() or bag.is_symlink()
    why = not_our_bag(bag) if stale_bag else None
    if why and results_bag:
        raise BagError(f"{bag}: refusing to replace it: {why}")
    stage = out / ".replay-partial"
    _clear_partial_dir(stage, files, strict=True)  # left by a killed run
    for name in files:
        (out / name).unlink(missing_ok=True)
    if stale_bag and not why:
        remove_bag(bag)
    stage.mkdir()
    try:
        summ = summarize(res)
        if comparison is not None:
            summ["compare"] = comparison.as_json()
        write_timeline(res, stage / "timeline.csv", progress, compare)
        if res.observed:
            write_observed_timeline(res, stage / "observed_modes.csv")
        if plot:
            from ..study.plots import ComparedMargin, replay_report
            s = series(res)
            versus = f" vs truck {comparison.truck}" if comparison is not None else ""
            title = f"hop_monitor replay: {Path(res.info['path']).name} (truck {res.truck.id}{versus})"
            compared = None
            if comparison is not None:
                compared = ComparedMargin(config_label(comparison.main_config), config_label(comparison.config),
                                          series(compare)["margin"])
            replay_report(s["t_s"], s, np.array([r.verdict.name for r in res.results]), res.settings.zeta_sm,
                          title, stage / "report.png", hysteresis=res.settings.hysteresis,
                          observed=_observed_series(res) if res.observed else None, compare=compared)
        if results_bag:
            write_results_bag(res, stage / "results_bag", storage, progress=progress)
        (stage / "summary.json").write_text(json.dumps(summ, indent=2))
        for name in ("timeline.csv", "observed_modes.csv", "report.png", "results_bag", "summary.json"):  # summary last
            if (stage / name).exists():
                (stage / name).replace(out / name)
    except KeyboardInterrupt as exc:
        raise type(exc)(f"no replay outputs written to {out} (incomplete ones discarded)") from None
    finally:
        _clear_partial_dir(stage, files, strict=False)
    return summ


def config_label(path: str | Path) -> str:
    """A params file as the report and the printed summary name it: as given, or its file name if absolute."""
    p = Path(path)
    return p.name if p.is_absolute() else str(path)


def _clear_partial_dir(stage: Path, files: tuple[str, ...], strict: bool) -> None:
    """Remove ``write_replay_outputs``' staging directory: the named files, their ``.partial`` temporaries and
    a results_bag/ (finished or not); with ``strict``, anything else in it is refused (BagError)."""
    clear_stage(stage, files, strict=strict, error=BagError, directories={
        "results_bag": lambda p: remove_bag(p) if not_our_bag(p) is None else discard_partial(p)})
