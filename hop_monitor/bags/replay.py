"""The offline replay (no ROS imports): a bag's inputs through the very ``Monitor`` the node runs, and the
summary of what it said.

``replay`` feeds a bag in message-time order, ticking at ``monitor.rate_hz`` of message time, so offline
and live verdicts agree; ``summarize`` gives the time and distance in each verdict and the warning episodes;
``compare_replays`` sets the same bag's replay under a second params file beside it (``ReplayComparison``).
Its files (timeline, results bag, report) are ``bags.outputs``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import BagError, ConfigError
from ..model.stability import StabilityClass
from ..model.truck import TruckDescription, load_truck
from ..monitor import (BACKENDS, OBSERVED_LABELS, CycleResult, ImuTracker, Monitor, MonitorSettings, ObservedModes, ObserveSettings,
                       observe_recording)
from .imu import IMU_TOPIC, read_imu, with_imu_grade
from .inputs import InputMessages, gc_paused, read_inputs

__all__ = ["ReplayResult", "replay", "series", "summarize", "summarize_observed", "ReplayComparison",
           "VerdictDifference", "compare_replays"]


@dataclass
class ReplayResult:
    results: list[CycleResult]  # one per cycle, in time order
    info: dict[str, Any]  # the bag: path, start_ns, end_ns, message_count, topics (input name -> topic); cycles, rate_hz
    truck: TruckDescription
    settings: MonitorSettings
    inputs: InputMessages | None = None
    t0_ns: int = 0  # bag time of the first cycle
    observed: list[ObservedModes] = field(default_factory=list)  # the IMU's observed modes, one per update

    def verdict_sequence(self) -> list[str]:
        """Run-length-encoded verdicts: the order of distinct verdicts."""
        seq: list[str] = []
        for r in self.results:
            if not seq or seq[-1] != r.verdict.name:
                seq.append(r.verdict.name)
        return seq


def replay(path: str | Path, *, config: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
           topics: Mapping[str, str] | None = None, progress: Callable[[int, int], None] | None = None,
           estimator: str = "compiled", imu_topic: str = IMU_TOPIC, imu_required: bool = False) -> ReplayResult:
    """Run the monitor over a bag: inputs fed in bag-time order, a cycle every 1/rate_hz of bag time
    (``Monitor.run_offline``: the node's feed/step, a whole bag at a time). ``estimator`` is the
    input filters' backend: compiled (default, fast) or filterpy (the node's default); the params
    file's ``estimator.backend`` is the node's and does not apply here. When the bag has ``imu_topic``
    (and observe.enabled), the IMU goes through the node's ``ImuTracker`` too (``observe_recording``): one
    ``ObservedModes`` per observe.update_period_s, attached to each cycle as the node attaches it.
    ``imu_required``: a bag without messages on ``imu_topic`` is refused (a topic the user named), not skipped."""
    if estimator not in BACKENDS:
        raise ConfigError(f"--estimator {estimator!r}: expected one of {', '.join(BACKENDS)}")
    truck, params = load_truck(config, overrides)
    settings = replace(MonitorSettings.from_params(params), estimator_backend=estimator)
    with gc_paused():
        return _replay(path, truck, params, settings, topics, progress, imu_topic, imu_required)


def _replay(path, truck, params, settings, topics, progress, imu_topic, imu_required) -> ReplayResult:
    msgs, info = read_inputs(path, params, topics)
    grade_from_imu = params["input.grade_source"] == "imu"
    imu = read_imu(path, imu_topic) if (params["observe.enabled"] or grade_from_imu or imu_required) else None
    if imu_required and (imu is None or not len(imu)):
        raise BagError(f"{path}: no messages on {imu_topic} (--imu-topic)" +
                       (": the topic is in the bag but empty" if imu is not None else ""))
    if grade_from_imu:
        if imu is None or not len(imu):
            raise BagError(f"{path}: input.grade_source is imu but the bag has no messages on {imu_topic} "
                           f"(see --imu-topic)")
        msgs = with_imu_grade(msgs, imu, ObserveSettings.from_params(params).mount_rotation_xyzw)
        info["topics"] = {**info["topics"], "grade": f"{imu.topic} (imu)"}
    mon = Monitor(truck, settings)
    period_ns = int(round(1e9 / params["monitor.rate_hz"]))
    t0 = int(msgs.receive_ns[0])
    n_cycles = (int(msgs.receive_ns[-1]) - t0) // period_ns + 1
    tick_ns = t0 + np.arange(n_cycles, dtype=np.int64) * period_ns
    receive_s = msgs.receive_ns * 1e-9
    stamp_s = np.where(np.isnan(msgs.stamp_s), receive_s, msgs.stamp_s)
    results = mon.run_offline(msgs.which, stamp_s, msgs.value_si, receive_s, tick_ns * 1e-9,
                              np.searchsorted(msgs.receive_ns, tick_ns, side="right"), progress)
    info["cycles"] = n_cycles
    info["rate_hz"] = params["monitor.rate_hz"]
    observed: list[ObservedModes] = []
    if params["observe.enabled"] and imu is not None and len(imu) and results:
        tracker = ImuTracker(ObserveSettings.from_params(params))
        period = params["observe.update_period_s"]
        t_first, t_last = results[0].time_s, results[-1].time_s
        update_s = t_first + period * np.arange(1, int((t_last - t_first) // period) + 1)
        observed = observe_recording(tracker, imu.receive_ns * 1e-9, imu.stamp_s, imu.accel_mps2, imu.gyro_rad_s,
                                     results, update_s)
        info["topics"] = {**info["topics"], "imu": imu.topic}
    return ReplayResult(results, info, truck, settings, msgs, t0, observed)


# ---------------------------------------------------------------- summary
def series(res: ReplayResult) -> dict[str, np.ndarray]:
    """Per-cycle series (the report's and the timeline's columns): t_s (since the first cycle), margin,
    robust_margin, speed_mps, speed_kmh, grade_percent, payload_t, accel_mps2."""
    rs = res.results
    speed = np.array([r.speed_mps for r in rs])
    return {"t_s": np.array([r.time_s - res.t0_ns * 1e-9 for r in rs]),
            "margin": np.array([r.margin for r in rs]), "robust_margin": np.array([r.robust_margin for r in rs]),
            "speed_mps": speed, "speed_kmh": speed * 3.6,
            "grade_percent": 100 * np.tan(np.array([r.grade_rad for r in rs])),
            "payload_t": np.array([r.payload_kg for r in rs]) / 1000, "accel_mps2": np.array([r.accel_mps2 for r in rs])}


def summarize(res: ReplayResult) -> dict[str, Any]:
    """Time and distance in each verdict, worst margin and when, warning episodes."""
    s = series(res)
    dt = 1.0 / res.info["rate_hz"]
    verdicts = [r.verdict.name for r in res.results]
    speed = np.nan_to_num(s["speed_mps"], nan=0.0)
    time_in = {v.name: 0.0 for v in StabilityClass}
    dist_in = {v.name: 0.0 for v in StabilityClass}
    for v, sp in zip(verdicts, speed):
        time_in[v] += dt
        dist_in[v] += float(sp) * dt
    margins = s["margin"]
    finite = np.isfinite(margins)
    worst = int(np.nanargmin(np.where(finite, margins, np.inf))) if finite.any() else None
    episodes = []
    start = None
    alarms = [r.alarm for r in res.results] + [False]
    for i, v in enumerate(verdicts + ["END"]):
        warn = v in ("POTENTIALLY_UNSTABLE", "UNSTABLE") and alarms[i]  # the raised (debounced) warning
        if warn and start is None:
            start = i
        elif not warn and start is not None:
            seg = slice(start, i)
            m = margins[seg]
            episodes.append({"start_s": round(float(s["t_s"][start]), 3), "end_s": round(float(s["t_s"][i - 1] + dt), 3),
                             "peak": "UNSTABLE" if "UNSTABLE" in verdicts[seg] else "POTENTIALLY_UNSTABLE",
                             "worst_margin": float(np.nanmin(m)) if np.isfinite(m).any() else None,
                             "message": res.results[start].message})
            start = None
    rejected: dict[str, int] = {}
    last = res.results[-1] if res.results else None
    if last:
        for st in last.inputs:
            rejected[st.name] = int(st.values["rejected"])
    return {"bag": res.info["path"], "truck": res.truck.id, "cycles": len(res.results), "rate_hz": res.info["rate_hz"],
            "duration_s": round(len(res.results) * dt, 3),
            "time_s": {k: round(v, 3) for k, v in time_in.items() if v > 0},
            "distance_m": {k: round(v, 1) for k, v in dist_in.items() if time_in[k] > 0},
            "worst_margin": None if worst is None else {"margin": float(margins[worst]), "t_s": round(float(s["t_s"][worst]), 3),
                                                         "verdict": verdicts[worst], "message": res.results[worst].message},
            "warning_episodes": episodes, "warnings_raised": len(episodes),
            "verdict_sequence": res.verdict_sequence(), "rejected_inputs": rejected,
            "clock_resets": int(last.values.get("clock_resets", 0)) if last else 0,
            "input_messages": len(res.inputs),
            **({"observed": summarize_observed(res)} if res.observed else {})}


def summarize_observed(res: ReplayResult) -> dict[str, Any]:
    """The IMU's observed modes over the bag: updates by state, per mode the median observed frequency and zeta
    beside the median predicted ones at the same updates (those where the mode was identified: a loaded and an
    empty truck's modes differ, so medians over different updates would not compare), time out of calibration,
    and the hop-detected episodes."""
    obs = res.observed
    t0 = res.t0_ns * 1e-9
    period = obs[1].time_s - obs[0].time_s if len(obs) > 1 else 0.0
    states: dict[str, int] = {}
    for o in obs:
        states[o.state.name] = states.get(o.state.name, 0) + 1

    def median(values: list[float]) -> float | None:
        v = np.array(values, dtype=np.float64)
        v = v[np.isfinite(v)]
        return round(float(np.median(v)), 4) if v.size else None

    modes = {}
    for label in OBSERVED_LABELS:
        rows = [o.mode(label) for o in obs]
        seen = [r for r in rows if np.isfinite(r.frequency_hz)]  # the updates that identified it
        modes[label] = {"identified": int(sum(np.isfinite(r.zeta) for r in rows)),
                        "frequency_hz": median([r.frequency_hz for r in seen]),
                        "predicted_frequency_hz": median([r.predicted_frequency_hz for r in seen]),
                        "zeta": median([r.zeta for r in seen]), "predicted_zeta": median([r.predicted_zeta for r in seen]),
                        "out_of_calibration_s": round(period * sum(label in o.out_of_calibration for o in obs), 3)}
    episodes, start = [], None
    for i, o in enumerate(obs + [None]):
        hop = o is not None and o.hop_detected
        if hop and start is None:
            start = i
        elif not hop and start is not None:
            episodes.append({"start_s": round(obs[start].time_s - t0, 3), "end_s": round(obs[i - 1].time_s - t0, 3),
                             "reason": obs[start].hop_reason})
            start = None
    last = obs[-1].counts
    return {"topic": res.info["topics"].get("imu"), "updates": len(obs), "update_period_s": round(period, 6),
            "states": states, "modes": modes, "hop_episodes": episodes, "hops_detected": len(episodes),
            "imu_accepted": last.accepted, "imu_rejected": dict(last.rejected), "imu_gaps": last.gaps}


# ---------------------------------------------------------------- two params files side by side
@dataclass(frozen=True, slots=True)
class VerdictDifference:
    """Cycles whose verdict under the main file is ``main`` and under the compare file ``compare``."""

    main: str  # a StabilityClass name
    compare: str
    cycles: int
    time_s: float  # cycles / monitor.rate_hz


@dataclass(frozen=True, slots=True)
class ReplayComparison:
    """One bag replayed under two params files (``compare_replays``): the compare file's summary beside the
    main one's, and where the two verdicts differ, cycle by cycle. ``time_s``, ``distance_m``, ``worst_margin``,
    ``warning_episodes`` and ``warnings_raised`` are ``summarize`` of the compare file's replay, key for key."""

    config: str  # the compare params file, as given
    main_config: str  # the main params file, as given (the reference truck's file when none was)
    truck: str  # the compare file's truck id
    time_s: dict[str, float]  # per verdict
    distance_m: dict[str, float]  # per verdict
    worst_margin: dict[str, Any] | None
    warning_episodes: list[dict[str, Any]]
    warnings_raised: int  # the compare file's warning episodes
    cycles: int  # of each replay (the same cycles)
    cycles_differing: int  # cycles whose verdicts differ
    verdict_differences: tuple[VerdictDifference, ...]  # by (main, compare) verdict pair, most cycles first
    warning_cycles_main_only: int  # cycles with the (debounced) warning raised under the main file only
    warning_cycles_compare_only: int  # ... under the compare file only

    def as_json(self) -> dict[str, Any]:
        """summary.json's ``compare`` section."""
        return {"config": self.config, "main_config": self.main_config, "truck": self.truck, "time_s": self.time_s,
                "distance_m": self.distance_m, "worst_margin": self.worst_margin,
                "warning_episodes": self.warning_episodes, "warnings_raised": self.warnings_raised,
                "cycles": self.cycles, "cycles_differing": self.cycles_differing,
                "verdict_differences": [{"main": d.main, "compare": d.compare, "cycles": d.cycles, "time_s": d.time_s}
                                        for d in self.verdict_differences],
                "warning_cycles_main_only": self.warning_cycles_main_only,
                "warning_cycles_compare_only": self.warning_cycles_compare_only}


def compare_replays(main: ReplayResult, compare: ReplayResult, *, main_config: str | Path,
                    compare_config: str | Path) -> ReplayComparison:
    """The same bag's replays under two params files, side by side (``hop-monitor replay --compare-config``).

    Both must be ``replay`` of the same bag with the same cycles (the same monitor.rate_hz and inputs),
    else ConfigError naming ``compare_config``. The compare replay may run with observe.enabled false: the
    IMU's observed modes do not depend on the truck file, and only its margins and verdicts are used here."""
    t_main = np.array([r.time_s for r in main.results])
    t_cmp = np.array([r.time_s for r in compare.results])
    if t_main.shape != t_cmp.shape or not np.array_equal(t_main, t_cmp):
        raise ConfigError(f"{compare_config}: its replay's cycles are not the main file's ({len(t_cmp)} cycles at "
                          f"{compare.info['rate_hz']:g} Hz vs {len(t_main)} at {main.info['rate_hz']:g} Hz): "
                          "a side-by-side needs the same monitor.rate_hz and inputs")
    s = summarize(compare)
    dt = 1.0 / main.info["rate_hz"]
    pairs: dict[tuple[str, str], int] = {}
    main_only = compare_only = 0
    for a, b in zip(main.results, compare.results):
        if a.verdict is not b.verdict:
            key = (a.verdict.name, b.verdict.name)
            pairs[key] = pairs.get(key, 0) + 1
        warn_a, warn_b = _warning_raised(a), _warning_raised(b)
        main_only += warn_a and not warn_b
        compare_only += warn_b and not warn_a
    diffs = tuple(VerdictDifference(a, b, n, round(n * dt, 3))
                  for (a, b), n in sorted(pairs.items(), key=lambda kv: (-kv[1], kv[0])))
    return ReplayComparison(str(compare_config), str(main_config), compare.truck.id, s["time_s"], s["distance_m"],
                            s["worst_margin"], s["warning_episodes"], s["warnings_raised"], len(t_main),
                            sum(pairs.values()), diffs, int(main_only), int(compare_only))


def _warning_raised(r: CycleResult) -> bool:
    """The raised (debounced) warning in a cycle, as ``summarize`` counts its episodes."""
    return r.alarm and r.verdict in (StabilityClass.POTENTIALLY_UNSTABLE, StabilityClass.UNSTABLE)
