"""Observed modes onboard (ROS-free): the IMU's window, what it shows of the bounce and pitch modes, and the
two rules that compare it with the model (docs/model.md §10).

The node feeds every IMU message (``ImuTracker.feed``) and every cycle's predicted modes
(``ImuTracker.feed_prediction``), and calls ``ImuTracker.update`` on its own timer, off the margin cycle; the
offline replay does the same from a bag. ``update`` takes the last ``window_s`` of IMU data, rotated from the
IMU's frame into base_link by the mount (``imu.*`` parameters), resamples it to a uniform grid, and runs

- ``observe.identify_modes`` (SSI-COV with a stabilisation check across model orders) on the vertical specific
  force and the pitch rate: each mode's frequency, damping ratio and their 1-sigma uncertainty;
- ``observe.envelope_growth`` at each mode's frequency (observed, else predicted), on both channels.

Rules (``ObservedModes``):

- **hop detected** (ERROR, whatever the model says): an observed damping ratio below zero by more than
  ``hop_zeta_sigmas`` of its uncertainty (zeta + k sigma < 0: a lightly damped stable truck's estimate scatters
  around its small positive zeta and must not fire), or an envelope growing at a modal frequency over a few
  cycles (``envelope_growth``'s stated thresholds, and at the window's dominant spectral peak). Held for
  ``hop_hold_s`` after the last update that detected it (a hop that grew into its lift-off limit cycle no
  longer grows, but it goes on), as the model's UNSTABLE is held.
- **hop confirmed** (ERROR too): the model's growing mode (predicted zeta < 0) is observed and its observed zeta
  does not contradict the prediction: a hop in its limit cycle no longer grows, but it is the hop.
- **model out of calibration** (WARN): the observed and predicted zeta of the same mode differ by more than
  ``calibration_sigmas`` x sqrt(sigma_obs^2 + sigma_pred^2) (sigma_pred: the prediction's spread over the window,
  at least ``PREDICTION_FLOOR_ZETA``) at every update for ``calibration_hold_s`` or longer.

IMU faults never reach the margin path: a non-finite or out-of-range reading, a stamp that goes back, a gap
(which restarts the window) are counted here, and the observed modes are NaN while the window is not usable.
"""

from __future__ import annotations

import enum
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.signal

from ..model.truck import GRAVITY_MPS2
from ..observe import BOUNCE, PITCH, EnvelopeOptions, ModalIdOptions, envelope_growth, identify_modes
from .imu_frame import MountRotation, rpy_to_xyzw
from .settings import STANDSTILL_ENTER_MPS, STANDSTILL_EXIT_MPS
from .units import format_number

__all__ = ["ObserveSettings", "ObservedState", "ImuCounts", "ObservedModeRow", "ObservedModes", "ImuTracker",
           "OBSERVED_FIELDS", "OBSERVED_LABELS", "predicted_modes", "observe_recording", "PREDICTION_PERIOD_S", "IMU_REJECT_REASONS", "PREDICTION_FLOOR_ZETA", "MAX_ACCEL_G",
           "MAX_RATE_RAD_S"]

OBSERVED_LABELS = (BOUNCE, PITCH)  # the rows of ~/observed_modes, in this order
# the columns of ~/observed_modes (label: 0 bounce, 1 pitch; hop: 1 if this mode's rule fired)
OBSERVED_FIELDS = ("frequency_hz", "frequency_std_hz", "zeta", "zeta_std", "envelope_growth_per_s",
                   "predicted_frequency_hz", "predicted_zeta", "hop", "label")
IMU_REJECT_REASONS = ("non_finite", "out_of_range", "out_of_order")
MAX_ACCEL_G = 16.0  # a reading beyond +-16 g (a MEMS IMU's widest range) on any axis is garbage
MAX_RATE_RAD_S = 35.0  # beyond +-2000 deg/s
_G3 = ".3g"  # three significant digits in messages
PREDICTION_PERIOD_S = 0.5  # the predicted modes are sampled this often (their window mean is what is compared)
PREDICTION_FLOOR_ZETA = 0.005  # the least spread credited to a prediction (rounding of the inputs, the model's own)


@dataclass(frozen=True, slots=True)
class ObserveSettings:
    """``observe.*`` and ``imu.*`` parameters (model/params.py declares them, with their ranges)."""

    enabled: bool = True
    window_s: float = 60.0  # the identification window
    min_window_s: float = 20.0  # a shorter (filling) window gives no estimate yet
    update_period_s: float = 2.0  # how often ``update`` runs
    max_gap_s: float = 0.25  # a longer gap between IMU samples restarts the window
    stale_s: float = 1.0  # no IMU sample for this long: the observed modes are stale
    min_rate_hz: float = 90.0  # the window's mean sample rate must reach this (the IMU is meant to run >= 100 Hz)
    hop_zeta_sigmas: float = 2.0
    hop_hold_s: float = 10.0  # a detected hop is held this long after the last update that detected it
    calibration_sigmas: float = 3.0
    calibration_hold_s: float = 30.0
    mount_rotation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)  # base_link -> imu
    wheelbase_m: float = 5.9  # the pitch label's lever (docs/model.md §7.10)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "ObserveSettings":
        q = rpy_to_xyzw(params.get("imu.roll_rad", 0.0), params.get("imu.pitch_rad", 0.0), params.get("imu.yaw_rad", 0.0))
        d = cls()
        return cls(enabled=bool(params.get("observe.enabled", d.enabled)),
                   window_s=float(params.get("observe.window_s", d.window_s)),
                   min_window_s=min(float(params.get("observe.window_s", d.window_s)), d.min_window_s),
                   update_period_s=float(params.get("observe.update_period_s", d.update_period_s)),
                   hop_zeta_sigmas=float(params.get("observe.hop_zeta_sigmas", d.hop_zeta_sigmas)),
                   hop_hold_s=float(params.get("observe.hop_hold_s", d.hop_hold_s)),
                   calibration_sigmas=float(params.get("observe.calibration_sigmas", d.calibration_sigmas)),
                   calibration_hold_s=float(params.get("observe.calibration_hold_s", d.calibration_hold_s)),
                   mount_rotation_xyzw=q,
                   wheelbase_m=float(params.get("truck.wheelbase_m", d.wheelbase_m)))


class ObservedState(enum.Enum):
    """What an update could do with the window."""

    OK = "modes observed"
    NO_DATA = "no IMU data yet"
    FILLING = "window filling"
    STALE = "IMU stale"
    SLOW = "IMU rate too low"
    NOT_IDENTIFIED = "no mode identified"


@dataclass(frozen=True, slots=True)
class ImuCounts:
    accepted: int
    rejected: Mapping[str, int]  # IMU_REJECT_REASONS -> count since start
    gaps: int  # window restarts


@dataclass(frozen=True, slots=True)
class ObservedModeRow:
    """One of the two modes: observed (NaN when not identified) beside predicted (the window's mean)."""

    label: str  # bounce or pitch
    frequency_hz: float
    frequency_std_hz: float
    zeta: float
    zeta_std: float
    envelope_growth_per_s: float  # the envelope's log-slope at this mode's frequency (the larger of the channels)
    predicted_frequency_hz: float
    predicted_zeta: float
    predicted_zeta_std: float  # spread of the prediction over the window (at least PREDICTION_FLOOR_ZETA)
    hop: bool  # this mode's hop rule fired
    disagrees: bool  # observed and predicted zeta have differed beyond their uncertainty, and not agreed since
    disagreeing_s: float  # since when (0 when they agree)
    comparison: str = "cannot compare"  # at this update: "agrees", "differs" or "cannot compare" (a value or its
    # uncertainty missing: the calibration timer is held, neither reset nor advanced as agreement)

    def as_row(self) -> list[float]:
        return [self.frequency_hz, self.frequency_std_hz, self.zeta, self.zeta_std, self.envelope_growth_per_s,
                self.predicted_frequency_hz, self.predicted_zeta, float(self.hop), float(OBSERVED_LABELS.index(self.label))]


@dataclass(frozen=True, slots=True)
class ObservedModes:
    """One update: the modes (bounce, pitch), the rules' outcome, and the window's facts."""

    time_s: float
    state: ObservedState
    reason: str  # why there is no estimate ("" when OK)
    modes: tuple[ObservedModeRow, ...]  # OBSERVED_LABELS order
    hop_detected: bool
    hop_reason: str
    out_of_calibration: tuple[str, ...]  # labels of the modes out of calibration
    window_s: float  # span of the window used
    rate_hz: float  # its mean sample rate
    counts: ImuCounts
    elapsed_s: float  # wall time of the update

    def mode(self, label: str) -> ObservedModeRow:
        return self.modes[OBSERVED_LABELS.index(label)]

    @property
    def level_name(self) -> str:
        """ERROR (hop detected), WARN (out of calibration), OK, or STALE (the IMU went quiet)."""
        if self.hop_detected:
            return "ERROR"
        if self.out_of_calibration or self.state is ObservedState.SLOW:  # SLOW: the IMU cannot be watched
            return "WARN"
        return "STALE" if self.state is ObservedState.STALE else "OK"

    def message(self, imu_topic: str = "/imu") -> str:
        if self.hop_detected:
            return f"hop detected: {self.hop_reason}"
        if self.out_of_calibration:
            parts = []
            for label in self.out_of_calibration:
                m = self.mode(label)
                parts.append(f"{label} zeta observed {format_number(m.zeta, _G3)} +- {format_number(m.zeta_std, _G3)}, "
                             f"predicted {format_number(m.predicted_zeta, _G3)} for {m.disagreeing_s:.0f} s")
            return "model out of calibration: " + "; ".join(parts)
        if self.state is ObservedState.OK:
            parts = []
            for m in self.modes:
                if not math.isfinite(m.zeta):
                    continue
                if not math.isfinite(m.predicted_zeta):
                    verdict = "no prediction to compare"
                elif m.comparison == "agrees":
                    verdict = f"predicted {format_number(m.predicted_zeta, _G3)}: agrees"
                elif m.comparison == "differs":
                    verdict = f"predicted {format_number(m.predicted_zeta, _G3)}: differs for {m.disagreeing_s:.0f} s"
                else:
                    verdict = f"predicted {format_number(m.predicted_zeta, _G3)}: cannot compare (no uncertainty)"
                parts.append(f"{m.label} {format_number(m.frequency_hz, _G3)} Hz zeta {format_number(m.zeta, _G3)} "
                             f"({verdict})")
            return "observed " + ", ".join(parts)
        if self.state is ObservedState.NO_DATA:
            return f"no IMU data on {imu_topic} (observed modes start when it arrives)"
        if self.state is ObservedState.SLOW:
            return f"IMU rate too low: {self.reason} (observed modes off until it is)"
        return f"{'STALE: ' if self.state is ObservedState.STALE else ''}{self.state.value}: {self.reason}"

    def values(self) -> dict[str, str]:
        out = {"state": self.state.name, "window_s": f"{self.window_s:.1f}", "imu_rate_hz": f"{self.rate_hz:.1f}",
               "imu_accepted": str(self.counts.accepted), "imu_gaps": str(self.counts.gaps)}
        # (no wall time here: a replay's results must not depend on the machine; bench/node_bench.py times updates)
        out.update({f"imu_rejected_{k}": str(v) for k, v in self.counts.rejected.items()})
        for m in self.modes:
            for name in ("frequency_hz", "frequency_std_hz", "zeta", "zeta_std", "envelope_growth_per_s",
                         "predicted_frequency_hz", "predicted_zeta"):
                out[f"{m.label}_{name}"] = format_number(getattr(m, name))
        return out


@dataclass(slots=True)
class _Prediction:
    time_s: deque = field(default_factory=deque)
    frequency_hz: deque = field(default_factory=deque)
    zeta: deque = field(default_factory=deque)


class ImuTracker:
    """The IMU window and the observed-modes rules (module docstring)."""

    def __init__(self, settings: ObserveSettings = ObserveSettings(),
                 modal_options: ModalIdOptions | None = None, envelope_options: EnvelopeOptions = EnvelopeOptions()):
        self.settings = settings
        self._mount = MountRotation(settings.mount_rotation_xyzw)
        self._modal = modal_options or ModalIdOptions(wheelbase_m=settings.wheelbase_m)
        self._envelope = envelope_options
        capacity = int(settings.window_s * 1000.0) + 16  # up to 1 kHz
        self._t: deque[float] = deque(maxlen=capacity)
        self._y: deque[tuple[float, float]] = deque(maxlen=capacity)  # (vertical specific force, pitch rate)
        self._accepted, self._gaps = 0, 0
        self._rejected = {k: 0 for k in IMU_REJECT_REASONS}
        self._pred = {label: _Prediction() for label in OBSERVED_LABELS}
        self._disagree_since: dict[str, float | None] = {label: None for label in OBSERVED_LABELS}
        self._last_prediction_s: float | None = None
        self._standing: bool | None = None  # the truck at its last cycle: standing (None: not known yet)
        self._moving_since_s = -math.inf  # the window holds no sample from before the truck last moved off
        self._last_hop: tuple[float, str] | None = None  # (time, reason) of the last update that detected a hop
        self.latest: ObservedModes | None = None

    # ------------------------------------------------------------ inputs
    def feed(self, stamp_s: float, accel_mps2: Sequence[float], gyro_rad_s: Sequence[float]) -> str | None:
        """One IMU sample in the IMU's frame (specific force m/s^2, angular rate rad/s). Returns a reject reason
        (``IMU_REJECT_REASONS``) or None."""
        a = np.asarray(accel_mps2, dtype=np.float64)
        w = np.asarray(gyro_rad_s, dtype=np.float64)
        if not (math.isfinite(stamp_s) and np.all(np.isfinite(a)) and np.all(np.isfinite(w))):
            return self._reject("non_finite")
        if np.any(np.abs(a) > MAX_ACCEL_G * GRAVITY_MPS2) or np.any(np.abs(w) > MAX_RATE_RAD_S):
            return self._reject("out_of_range")
        if self._t and stamp_s <= self._t[-1]:
            return self._reject("out_of_order")
        if self._t and stamp_s - self._t[-1] > self.settings.max_gap_s:
            self._t.clear()
            self._y.clear()
            self._gaps += 1
        # into base_link: f_z, and the model's pitch rate theta' (nose up) = -omega_y (REP 103)
        self._t.append(float(stamp_s))
        self._y.append((float(self._mount.component(2, a)), -float(self._mount.component(1, w))))
        self._accepted += 1
        return None

    def feed_many(self, stamp_s: np.ndarray, accel_mps2: np.ndarray, gyro_rad_s: np.ndarray) -> None:
        """Many samples in receive order, (n,), (n, 3), (n, 3): the same as ``feed`` on each in turn (the offline
        replay's way; test_observed checks they agree)."""
        t = np.asarray(stamp_s, dtype=np.float64)
        a, w = np.asarray(accel_mps2, dtype=np.float64), np.asarray(gyro_rad_s, dtype=np.float64)
        finite = np.isfinite(t) & np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(w), axis=1)
        with np.errstate(invalid="ignore"):
            in_range = (np.all(np.abs(a) <= MAX_ACCEL_G * GRAVITY_MPS2, axis=1)
                        & np.all(np.abs(w) <= MAX_RATE_RAD_S, axis=1))
        valid = finite & in_range
        prior = np.where(valid, t, -np.inf)
        last = self._t[-1] if self._t else -np.inf
        before = np.maximum.accumulate(np.concatenate([[last], prior]))[:-1]  # the latest accepted stamp before each
        accepted = valid & (t > before)
        self._rejected["non_finite"] += int(np.count_nonzero(~finite))
        self._rejected["out_of_range"] += int(np.count_nonzero(finite & ~in_range))
        self._rejected["out_of_order"] += int(np.count_nonzero(valid & ~accepted))
        idx = np.flatnonzero(accepted)
        if idx.size == 0:
            return
        ta = t[idx]
        self._accepted += int(idx.size)
        gap = np.diff(np.concatenate([[last], ta])) > self.settings.max_gap_s  # the first: against the window's last
        if not self._t:
            gap[0] = False  # an empty window: nothing to restart
        if gap.any():
            self._gaps += int(np.count_nonzero(gap))
            first = int(np.flatnonzero(gap)[-1])
            self._t.clear()
            self._y.clear()
            idx, ta = idx[first:], ta[first:]
        fz, q = self._mount.component(2, a[idx]), -self._mount.component(1, w[idx])  # as ``feed``, to the bit
        self._t.extend(ta.tolist())
        self._y.extend(zip(fz.tolist(), q.tolist()))

    def clock_jumped_back(self) -> None:
        """A backward clock jump (a looped bag): a new window and new predictions; the counts go on."""
        self._t.clear()
        self._y.clear()
        for label in OBSERVED_LABELS:
            self._pred[label] = _Prediction()
            self._disagree_since[label] = None
        self._last_prediction_s = None
        self._last_hop = None
        self._standing, self._moving_since_s = None, -math.inf

    def _reject(self, reason: str) -> str:
        self._rejected[reason] += 1
        return reason

    def feed_cycle(self, r: Any) -> None:
        """A margin cycle's result (``CycleResult``): its predicted modes when it has the model's verdict (not
        STALE or INFEASIBLE) and a prediction is due. The node calls it every cycle, the replay at every cycle up
        to each update: the same predictions are kept. A cycle at which the truck moves off (its speed reaches
        STANDSTILL_EXIT_MPS after being below STANDSTILL_ENTER_MPS, the monitor's standstill band) starts the
        window afresh there: the road's excitation starting from rest is a growing response, not a hop."""
        v = r.speed_mps
        if math.isfinite(v):
            if self._standing and v >= STANDSTILL_EXIT_MPS:
                self._moving_since_s = r.time_s
            if v < STANDSTILL_ENTER_MPS:
                self._standing = True
            elif v >= STANDSTILL_EXIT_MPS:
                self._standing = False
        if r.verdict.name not in ("STALE", "INFEASIBLE") and self.prediction_due(r.time_s):
            self.feed_prediction(r.time_s, predicted_modes(r.modes))

    def prediction_due(self, time_s: float) -> bool:
        """Whether ``feed_prediction`` at this cycle would be kept (one every PREDICTION_PERIOD_S of clock time)."""
        last = self._last_prediction_s
        return last is None or time_s - last >= PREDICTION_PERIOD_S or time_s < last

    def feed_prediction(self, time_s: float, labelled: Mapping[str, tuple[float, float]]) -> None:
        """The model's modes at a cycle: label -> (frequency Hz, zeta) (``predicted_modes``); a label missing: no
        prediction then. Kept once every PREDICTION_PERIOD_S (``prediction_due``): the node may call it every
        cycle, the replay calls it where it is due; both keep the same ones."""
        if not self.prediction_due(time_s):
            return
        self._last_prediction_s = time_s
        horizon = time_s - self.settings.window_s
        for label, p in self._pred.items():
            while p.time_s and (p.time_s[0] < horizon or p.time_s[0] > time_s):  # old, or a clock gone back
                p.time_s.popleft()
                p.frequency_hz.popleft()
                p.zeta.popleft()
            value = labelled.get(label)
            if value is not None and math.isfinite(value[0]) and math.isfinite(value[1]):
                p.time_s.append(time_s)
                p.frequency_hz.append(value[0])
                p.zeta.append(value[1])

    @property
    def counts(self) -> ImuCounts:
        return ImuCounts(self._accepted, dict(self._rejected), self._gaps)

    # ------------------------------------------------------------ update
    def update(self, now_s: float) -> ObservedModes:
        t0 = time.perf_counter()
        s = self.settings
        pred = {label: self._predicted(label) for label in OBSERVED_LABELS}
        if not self._t:
            return self._result(now_s, ObservedState.NO_DATA if not self._accepted else ObservedState.STALE,
                                "no IMU sample in the window", pred, t0)
        if now_s - self._t[-1] > s.stale_s:
            return self._result(now_s, ObservedState.STALE, f"last IMU sample {now_s - self._t[-1]:.1f} s ago",
                                pred, t0)
        t = np.fromiter(self._t, dtype=np.float64, count=len(self._t))
        keep = (t > t[-1] - s.window_s) & (t > self._moving_since_s)
        t = t[keep]
        span = float(t[-1] - t[0]) if t.size > 1 else 0.0
        if span < s.min_window_s - s.max_gap_s:  # (the window holds a little less than window_s: some slack)
            return self._result(now_s, ObservedState.FILLING, f"{span:.0f} of {s.min_window_s:.0f} s", pred, t0,
                                span=span)
        rate = (t.size - 1) / span
        if rate < s.min_rate_hz:
            return self._result(now_s, ObservedState.SLOW, f"{rate:.0f} Hz, needs {s.min_rate_hz:.0f}", pred, t0,
                                span=span, rate=rate)
        y = np.array(self._y, dtype=np.float64)[-t.size:]
        grid = t[0] + np.arange(int(span * rate) + 1) / rate  # uniform: message timing jitters
        yu = np.column_stack([np.interp(grid, t, y[:, 0]), np.interp(grid, t, y[:, 1])])
        est = identify_modes(yu, rate, options=self._modal)
        peak_hz = _spectral_peak_hz(yu, rate, self._modal.band_hz)
        rows, hops = [], []
        for label in OBSERVED_LABELS:
            m = est.mode(label) if est.ok else None
            f_pred, z_pred, z_pred_std = pred[label]
            f0 = m.frequency_hz if m is not None else f_pred
            growth, fired = math.nan, False
            if math.isfinite(f0):
                for ch in (0, 1):
                    g = envelope_growth(yu[:, ch], rate, f0, self._envelope)
                    if g.ok:
                        growth = g.growth_rate_per_s if not math.isfinite(growth) else max(growth, g.growth_rate_per_s)
                        fired = fired or g.is_hop
            zeta = m.zeta if m is not None else math.nan
            zeta_std = m.zeta_std if m is not None else math.nan
            negative = m is not None and zeta + s.hop_zeta_sigmas * np.nan_to_num(zeta_std, nan=0.0) < 0.0
            comparison, since = self._compare(label, now_s, zeta, zeta_std, z_pred, z_pred_std)
            # the model's growing mode observed, and not contradicted: the hop is on (in its lift-off limit cycle the
            # oscillation no longer grows and its fitted zeta is small and positive, but it is the hop the model says)
            confirmed = m is not None and z_pred < 0.0 and comparison != "differs"
            if fired:
                hops.append(f"{label} envelope growing at {format_number(growth, _G3)} 1/s ({format_number(f0, _G3)} Hz)")
            elif negative:
                hops.append(f"{label} observed zeta {format_number(zeta, _G3)} +- {format_number(zeta_std, _G3)} < 0")
            elif confirmed:
                hops.append(f"{label} at {format_number(m.frequency_hz, _G3)} Hz, zeta {format_number(zeta, _G3)} +- "
                            f"{format_number(zeta_std, _G3)}: the model's growing mode (predicted zeta "
                            f"{format_number(z_pred, _G3)}) is oscillating")
            rows.append(ObservedModeRow(
                label, m.frequency_hz if m else math.nan, m.frequency_std_hz if m else math.nan, zeta, zeta_std,
                growth, f_pred, z_pred, z_pred_std, bool(fired or negative or confirmed), since is not None,
                now_s - since if since is not None else 0.0, comparison))
        # the window's dominant oscillation too: a hop the identification could not fit (growing, then clipped by
        # lift-off) still grows at its own frequency, whatever the modes found or predicted
        if math.isfinite(peak_hz) and not any(r.hop for r in rows):
            for ch in (0, 1):
                g = envelope_growth(yu[:, ch], rate, peak_hz, self._envelope)
                if g.ok and g.is_hop:
                    hops.append(f"envelope growing at {format_number(g.growth_rate_per_s, _G3)} 1/s "
                                f"({format_number(peak_hz, _G3)} Hz, the window's dominant oscillation)")
                    break
        state = ObservedState.OK if est.ok else ObservedState.NOT_IDENTIFIED
        if hops:
            self._last_hop = (now_s, "; ".join(hops))
        elif self._last_hop is not None and 0.0 <= now_s - self._last_hop[0] < s.hop_hold_s:
            # held: an oscillation that grew into its limit cycle no longer grows, but it is still the hop
            hops = [f"{self._last_hop[1]} ({now_s - self._last_hop[0]:.0f} s ago)"]
        out = ObservedModes(now_s, state, "" if est.ok else est.reason, tuple(rows), bool(hops), "; ".join(hops),
                            tuple(r.label for r in rows if r.comparison == "differs"
                                  and r.disagreeing_s >= s.calibration_hold_s),
                            span, rate, self.counts, time.perf_counter() - t0)
        self.latest = out
        return out

    def _predicted(self, label: str) -> tuple[float, float, float]:
        p = self._pred[label]
        if not p.zeta:
            return math.nan, math.nan, math.nan
        z = np.fromiter(p.zeta, dtype=np.float64, count=len(p.zeta))
        return float(np.mean(np.fromiter(p.frequency_hz, dtype=np.float64))), float(z.mean()), \
            max(float(z.std()), PREDICTION_FLOOR_ZETA)

    def _compare(self, label: str, now_s: float, zeta: float, zeta_std: float, z_pred: float,
                 z_pred_std: float) -> tuple[str, float | None]:
        """("agrees" | "differs" | "cannot compare", since when they have differed or None). Agreement resets the
        calibration timer; a difference starts it; an update that cannot compare (a value or its uncertainty
        missing) holds it as it was."""
        sigma = math.hypot(zeta_std, z_pred_std)
        since = self._disagree_since[label]
        if since is not None and since > now_s:  # the clock went back
            since = self._disagree_since[label] = None
        if not (math.isfinite(zeta) and math.isfinite(z_pred) and math.isfinite(sigma)):
            return "cannot compare", since
        if abs(zeta - z_pred) <= self.settings.calibration_sigmas * sigma:
            self._disagree_since[label] = None
            return "agrees", None
        if since is None:
            self._disagree_since[label] = since = now_s
        return "differs", since

    def _result(self, now_s: float, state: ObservedState, reason: str, pred, t0: float, span: float = 0.0,
                rate: float = math.nan) -> ObservedModes:
        nan = math.nan
        for label in OBSERVED_LABELS:
            self._disagree_since[label] = None
        rows = tuple(ObservedModeRow(label, nan, nan, nan, nan, nan, pred[label][0], pred[label][1], pred[label][2],
                                     False, False, 0.0, "cannot compare") for label in OBSERVED_LABELS)
        out = ObservedModes(now_s, state, reason, rows, False, "", (), span, rate, self.counts,
                            time.perf_counter() - t0)
        self.latest = out
        return out


def predicted_modes(modes: Sequence[Any]) -> dict[str, tuple[float, float]]:
    """label -> (frequency Hz, zeta) of a cycle's labelled modes (``CycleResult.modes``; the least damped of a
    label if two share it), for ``ImuTracker.feed_prediction``."""
    out: dict[str, tuple[float, float]] = {}
    for m in modes:  # least damped first
        if m.label not in out:
            out[m.label] = (m.frequency_hz, m.zeta)
    return out


def observe_recording(tracker: ImuTracker, imu_receive_s: np.ndarray, imu_stamp_s: np.ndarray,
                      accel_mps2: np.ndarray, gyro_rad_s: np.ndarray, cycles: Sequence[Any],
                      update_s: np.ndarray) -> list[ObservedModes]:
    """A recording through the tracker as the node runs it: before the update at ``update_s[k]``, every IMU
    sample received by then and the predictions of every cycle up to then; then ``update``. Each cycle's
    ``observed`` is set to the last update at or before it (as the node attaches ``tracker.latest``)."""
    out: list[ObservedModes] = []
    i_imu = i_cyc = i_att = 0
    n_cyc = len(cycles)
    for u in update_s.tolist():
        j = int(np.searchsorted(imu_receive_s, u, side="right"))
        if j > i_imu:
            tracker.feed_many(imu_stamp_s[i_imu:j], accel_mps2[i_imu:j], gyro_rad_s[i_imu:j])
            i_imu = j
        while i_cyc < n_cyc and cycles[i_cyc].time_s <= u:
            tracker.feed_cycle(cycles[i_cyc])
            i_cyc += 1
        while i_att < n_cyc and cycles[i_att].time_s < u:
            cycles[i_att].observed = out[-1] if out else None
            i_att += 1
        out.append(tracker.update(u))
    while i_att < n_cyc:
        cycles[i_att].observed = out[-1] if out else None
        i_att += 1
    return out


def _spectral_peak_hz(y: np.ndarray, rate_hz: float, band_hz: tuple[float, float]) -> float:
    """The frequency of the largest peak of the channels' summed Welch spectra (each channel normalised by its
    total power) inside ``band_hz``; NaN if none."""
    f, p = scipy.signal.welch(y - y.mean(axis=0), fs=rate_hz, nperseg=min(y.shape[0], int(20 * rate_hz)), axis=0)
    total = p.sum(axis=0)
    if not np.all(total > 0):
        return math.nan
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    if not band.any():
        return math.nan
    summed = (p[band] / total).sum(axis=1)
    return float(f[band][int(np.argmax(summed))])
