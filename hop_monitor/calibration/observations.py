"""What calibration fits to: the observed modes of a recording, window by window, each with the operating
points the truck went through during its window (docs/model.md §12).

A recording is replayed as the node runs it (``bags.replay``: the same estimator, the same ``ImuTracker``), with
the observed modes' window and update period both ``window_s``, so the windows do not overlap and their
estimates are independent. A window counts when its IMU estimate is OK and the model could be evaluated at
most of its cycles (moving, feasible); each identified mode with a finite uncertainty becomes a
``ModeObservation``. Its predicted counterpart is the model's mode of the same label averaged over the
window's cycles (``fit.predict``), which is how the tracker compares them onboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..bags import replay
from ..errors import BagError
from ..model.truck import TruckDescription
from ..monitor import OBSERVED_LABELS, ObservedState

__all__ = ["WindowOperatingPoints", "ModeObservation", "RecordingSpan", "ObservationSet", "gather_observations",
           "DEFAULT_WINDOW_S", "FREQUENCY_FLOOR_FRACTION", "ZETA_FLOOR", "ZETA_SYSTEMATIC", "MIN_EVALUATED_FRACTION",
           "MAX_POINTS_PER_WINDOW", "LOADED_FRACTION"]

DEFAULT_WINDOW_S = 60.0  # the node's own identification window (observe.window_s)
FREQUENCY_FLOOR_FRACTION = 0.015  # the least 1-sigma credited to an observed frequency, x the frequency
ZETA_FLOOR = 0.01  # the least 1-sigma credited to an observed damping ratio
# added in quadrature to every observed zeta's 1-sigma: the identifier's window-to-window scatter on a drive beyond
# its own jackknife estimate (bench/calibration_bench.py section 0: 0.010-0.025 for the loaded bounce)
ZETA_SYSTEMATIC = 0.02
MIN_EVALUATED_FRACTION = 0.9  # a window counts when the model was evaluated at this share of its cycles
MAX_POINTS_PER_WINDOW = 12  # the window's cycles, thinned to at most this many operating points for the fit
LOADED_FRACTION = 0.5  # payload above this fraction of capacity: a loaded-truck window (identifiability notes)


@dataclass(frozen=True, slots=True)
class WindowOperatingPoints:
    """The operating points of one window's evaluated cycles (thinned to ``MAX_POINTS_PER_WINDOW``), SI."""

    speed_mps: NDArray[np.float64]
    grade_rad: NDArray[np.float64]
    payload_kg: NDArray[np.float64]
    accel_mps2: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.speed_mps.size)


@dataclass(frozen=True, slots=True)
class ModeObservation:
    """One mode observed in one window, and where the truck was meanwhile."""

    recording: str  # the bag's path
    start_s: float  # the window, bag time (s since the epoch)
    end_s: float
    label: str  # bounce or pitch
    frequency_hz: float
    frequency_std_hz: float  # 1 sigma, at least FREQUENCY_FLOOR_FRACTION x frequency
    zeta: float
    zeta_std: float  # 1 sigma: the identifier's (at least ZETA_FLOOR) and ZETA_SYSTEMATIC in quadrature
    points: WindowOperatingPoints

    @property
    def mean_payload_kg(self) -> float:
        return float(np.mean(self.points.payload_kg))

    @property
    def mean_speed_mps(self) -> float:
        return float(np.mean(self.points.speed_mps))


@dataclass(frozen=True, slots=True)
class RecordingSpan:
    """A recording's share of the data (the provenance the calibrated file states)."""

    path: str
    start_ns: int
    end_ns: int
    windows: int  # identification windows replayed
    used: int  # windows that gave at least one observation


@dataclass(frozen=True, slots=True)
class ObservationSet:
    observations: tuple[ModeObservation, ...]
    recordings: tuple[RecordingSpan, ...]
    window_s: float
    skipped: Mapping[str, int] = field(default_factory=dict)  # why windows or modes were left out -> count

    def __len__(self) -> int:
        return len(self.observations)

    def count(self, label: str) -> int:
        return sum(o.label == label for o in self.observations)

    def payload_fractions(self, truck: TruckDescription) -> NDArray[np.float64]:
        return np.array([float(truck.payload_fraction(o.mean_payload_kg)) for o in self.observations])


def _thin(values: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    if values.size <= n:
        return values
    return values[np.linspace(0, values.size - 1, n).round().astype(np.int64)]


def gather_observations(recordings: Sequence[str | Path], *, config: str | Path | None = None,
                        overrides: Mapping[str, Any] | None = None, window_s: float = DEFAULT_WINDOW_S,
                        imu_topic: str = "/imu", topics: Mapping[str, str] | None = None,
                        progress: Callable[[str], None] | None = None) -> ObservationSet:
    """Replay each recording (``config``'s truck and settings, ``window_s`` windows that do not overlap) and
    collect its observed modes. Raises BagError naming a recording without IMU messages."""
    settings = {**dict(overrides or {}), "observe.enabled": True, "observe.window_s": float(window_s),
                "observe.update_period_s": float(window_s)}
    out: list[ModeObservation] = []
    spans: list[RecordingSpan] = []
    skipped: dict[str, int] = {}

    def skip(reason: str) -> None:
        skipped[reason] = skipped.get(reason, 0) + 1

    for path in recordings:
        if progress is not None:
            progress(str(path))
        res = replay(path, config=config, overrides=settings, topics=topics, imu_topic=imu_topic, imu_required=True)
        times = np.array([r.time_s for r in res.results])
        evaluated = np.array([math.isfinite(r.margin) for r in res.results])
        used = 0
        for upd in res.observed:
            if upd.state is not ObservedState.OK:
                skip(f"window: {upd.state.value}")
                continue
            start, end = upd.time_s - upd.window_s, upd.time_s
            rows = np.flatnonzero((times > start) & (times <= end))
            good = rows[evaluated[rows]]
            if rows.size == 0 or good.size < MIN_EVALUATED_FRACTION * rows.size:
                skip("window: the model not evaluated (standing, or infeasible) for part of it")
                continue
            good = _thin(good.astype(np.float64), MAX_POINTS_PER_WINDOW).astype(np.int64)
            rs = [res.results[i] for i in good]
            points = WindowOperatingPoints(np.array([r.speed_mps for r in rs]), np.array([r.grade_rad for r in rs]),
                                           np.array([r.payload_kg for r in rs]),
                                           np.nan_to_num(np.array([r.accel_mps2 for r in rs])))
            n_before = len(out)
            for m in upd.modes:
                if not math.isfinite(m.frequency_hz):
                    continue
                if not (math.isfinite(m.zeta) and math.isfinite(m.zeta_std) and math.isfinite(m.frequency_std_hz)):
                    skip(f"{m.label}: identified without an uncertainty")
                    continue
                out.append(ModeObservation(str(path), start, end, m.label, m.frequency_hz,
                                           max(m.frequency_std_hz, FREQUENCY_FLOOR_FRACTION * m.frequency_hz),
                                           m.zeta, math.hypot(max(m.zeta_std, ZETA_FLOOR), ZETA_SYSTEMATIC), points))
            used += len(out) > n_before
        spans.append(RecordingSpan(str(path), int(res.info.get("start_ns", res.t0_ns)),
                                   int(res.info.get("end_ns", res.t0_ns)), len(res.observed), used))
    if not out:
        names = ", ".join(str(p) for p in recordings)
        why = "; ".join(f"{k} x{v}" for k, v in sorted(skipped.items())) or "no window replayed"
        raise BagError(f"{names}: no observed mode to calibrate from ({why}); calibration needs the truck driving "
                       f"for {window_s:g} s stretches with its IMU on")
    assert set(o.label for o in out) <= set(OBSERVED_LABELS)
    return ObservationSet(tuple(out), tuple(spans), float(window_s), skipped)
