"""The onboard monitor, ROS-free: estimates -> operating point -> verdict -> outputs.

The node feeds ``Monitor.feed`` from its subscriptions and calls
``Monitor.step`` on its timer; the offline replay calls ``Monitor.run_offline``,
which runs the same filters, decisions, model and hysteresis a whole bag at a
time, so live and offline results agree to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Callable, Mapping

import numpy as np

from ..model.dynamics import state_matrix, tyre_matrices
from .channels import INPUT_NAMES, MODE_FIELDS
from .units import format_number, grade_to_rad, payload_to_kg, reading_to_si  # noqa: F401 (re-exported)
from .estimator import (COUNT_FIELDS, GRADE, PAYLOAD, REJECT_REASONS, SAMPLE_FIELDS, SPEED, InputFilter,
                        feed_and_sample, make_filter, run_filters)
from ..model.routh import cos_table
from ..model.margins import cycle_margins, member_multipliers, robust_worst_zeta, vehicle_rows
from ..model.operating_point import Feasibility
from ..model.stability import DiagnosticLevel, ModelOptions, StabilityClass, damping_ratio, finish, prepare
from ..model.truck import TruckDescription, VehicleParams

__all__ = ["MonitorSettings", "Hysteresis", "Mode", "CycleResult", "InputStatus", "Monitor", "INPUTS",
           "MODE_FIELDS", "DiagnosticsThrottle", "status_name", "diagnostic_statuses", "grade_to_rad",
           "payload_to_kg", "reading_to_si", "format_number"]

INPUTS = INPUT_NAMES  # the inputs, in the order of the filters (channels.INPUTS)
BACKWARD_JUMP_S = 0.5  # the clock going back more than this resets filters and hysteresis
# Standstill band (m/s): below ENTER the truck counts as stopped until it passes EXIT, so a
# noisy speed near zero does not flap between "standstill" and a verdict.
STANDSTILL_ENTER_MPS, STANDSTILL_EXIT_MPS = 0.5, 1.0
# A haul truck's longitudinal acceleration stays well inside this (m/s^2); a larger filter rate is a
# start-up or sensor transient, clipped before it enters the operating point (and reported).
MAX_ACCEL_MPS2 = 5.0


@dataclass(frozen=True)
class MonitorSettings:
    """Monitor and model settings (``monitor.*`` parameters)."""

    zeta_sm: float = 0.05
    full_pitch: bool = True  # the full pitch equation (docs/model.md eq. 3.8, §7.6): the rigorous form
    power_includes_slip: bool = True
    use_acceleration: bool = True
    input_timeout_s: float = 1.0
    diagnostics_period_s: float = 1.0
    enter_cycles: int = 3
    exit_cycles: int = 10
    hysteresis: float = 0.01
    top_speed_mps: float = 15.64
    safe_speed_steps: int = 128
    uncertainty_fraction: float = 0.15
    uncertainty_levels: int = 3
    estimator_backend: str = "compiled"  # estimator.backend: filterpy (the node's default) or compiled
    speed_kind: str = "ground"  # input.speed_kind: the speed input is a ground or a wheel-based speed

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "MonitorSettings":
        names = {f.name for f in fields(cls)}
        alias = {"full_pitch_equation": "full_pitch", "power_check_includes_slip": "power_includes_slip"}
        kw = {}
        for key, value in params.items():
            if key.startswith("monitor."):
                name = alias.get(key[8:], key[8:])
                if name in names:
                    kw[name] = value
        if "estimator.backend" in params:
            kw["estimator_backend"] = params["estimator.backend"]
        if "input.speed_kind" in params:
            kw["speed_kind"] = params["input.speed_kind"]
        return cls(**kw)

    @property
    def model_options(self) -> ModelOptions:
        # Onboard the power check is advisory: the truck *is* at that speed.
        return ModelOptions(zeta_sm=self.zeta_sm, full_pitch=self.full_pitch,
                            power_includes_slip=self.power_includes_slip, power_limit_infeasible=False,
                            speed_kind=self.speed_kind)


class Hysteresis:
    """Debounce the alarm, not the truth (README "Hysteresis", docs/reliability.md).

    The *verdict* never claims more safety than the margin shows: a cycle whose margin is
    <= 0 is never STABLE. It enters the warning band (POTENTIALLY_UNSTABLE) on the first such
    cycle, UNSTABLE at once on a growing mode, and leaves the band only after ``exit_cycles``
    consecutive cycles with margin >= ``hysteresis`` (and > 0), so it does not flap while the
    margin dithers about zero. UNSTABLE is held for ``exit_cycles`` cycles without a growing mode.

    The *alarm* (``active``: the diagnostic WARN/ERROR, a warning episode) is what is debounced:
    it is raised after ``enter_cycles`` consecutive cycles in the band (at once for UNSTABLE) and
    cleared with the band. Until then a POTENTIALLY_UNSTABLE verdict is reported at level OK.

    STALE and INFEASIBLE pass through and freeze the counters; a band or alarm stays across them,
    except across a standstill (``reset``: a stopped truck cannot hop, and a dump or a loading
    changes the truck)."""

    def __init__(self, enter_cycles: int, exit_cycles: int, hysteresis: float) -> None:
        self.enter_cycles, self.exit_cycles, self.hysteresis = enter_cycles, exit_cycles, hysteresis
        self.reset()

    def reset(self) -> None:
        self.in_band = False  # the verdict shows POTENTIALLY_UNSTABLE or UNSTABLE
        self.active = False  # the alarm (WARN/ERROR) is raised
        self.unstable = False
        self._enter = 0
        self._exit = 0
        self._calm = 0

    def step(self, raw: StabilityClass, margin: float) -> StabilityClass:
        if raw in (StabilityClass.STALE, StabilityClass.INFEASIBLE):
            self._enter = self._exit = self._calm = 0
            return raw
        if raw == StabilityClass.UNSTABLE:
            self.in_band = self.active = self.unstable = True
            self._enter = self._exit = self._calm = 0
            return raw
        if self.unstable:
            self._calm += 1
            if self._calm < self.exit_cycles:
                return StabilityClass.UNSTABLE
            self.unstable, self._calm = False, 0
        clear = raw == StabilityClass.STABLE and margin > 0.0 and margin >= self.hysteresis
        if raw == StabilityClass.POTENTIALLY_UNSTABLE:
            self.in_band = True
            self._enter += 1
            if self._enter >= self.enter_cycles:
                self.active = True
        else:
            self._enter = 0
        if not self.in_band:
            return StabilityClass.STABLE
        self._exit = self._exit + 1 if clear else 0
        if self._exit >= self.exit_cycles:
            self.in_band = self.active = False
            self._exit = 0
            return StabilityClass.STABLE
        return StabilityClass.POTENTIALLY_UNSTABLE

    def level(self, verdict: StabilityClass) -> DiagnosticLevel:
        """The diagnostic level of a verdict this state machine gave: ERROR for UNSTABLE, WARN for
        POTENTIALLY_UNSTABLE once the alarm is raised, else OK."""
        if verdict == StabilityClass.UNSTABLE:
            return DiagnosticLevel.ERROR
        if verdict == StabilityClass.POTENTIALLY_UNSTABLE and self.active:
            return DiagnosticLevel.WARN
        return DiagnosticLevel.OK


@dataclass(frozen=True)
class Mode:
    """One oscillatory mode (upper-half-plane eigenvalue) at the operating point."""

    sigma_per_s: float
    omega_rad_s: float
    zeta: float
    frequency_hz: float
    passive_zeta: float  # same truck and payload, tyre springs/dampers only (dynamics.tyre_matrices)
    label: str  # "bounce" or "pitch", from the eigenvector

    def as_row(self) -> list[float]:
        return [self.sigma_per_s, self.omega_rad_s, self.zeta, self.frequency_hz, self.passive_zeta,
                0.0 if self.label == "bounce" else 1.0]


@dataclass(frozen=True)
class InputStatus:
    name: str
    level: DiagnosticLevel
    message: str
    values: dict[str, str]


class CycleResult:
    """Everything one cycle publishes. The numbers are set when the cycle runs; the text (message,
    key-values, input statuses) and the labelled modes are built from them on first use, so an
    offline replay pays for them only where it shows them. ``text`` and ``modes`` are
    (function, args): function(result, *args) builds them."""

    __slots__ = ("time_s", "verdict", "raw_class", "margin", "robust_margin", "zeta_min", "frequency_hz",
                 "growth_rate_per_s", "max_safe_speed_mps", "level", "speed_mps", "accel_mps2", "grade_rad",
                 "payload_kg", "alarm", "_text", "_modes", "_built", "_mode_list")

    def __init__(self, time_s: float, verdict: StabilityClass, raw_class: StabilityClass, margin: float,
                 robust_margin: float, zeta_min: float, frequency_hz: float, growth_rate_per_s: float,
                 max_safe_speed_mps: float, level: DiagnosticLevel, speed_mps: float = math.nan,
                 accel_mps2: float = math.nan, grade_rad: float = math.nan, payload_kg: float = math.nan,
                 text: tuple[Callable[..., tuple], tuple] | None = None,
                 modes: tuple[Callable[..., tuple[Mode, ...]], tuple] | None = None, alarm: bool = False) -> None:
        self.time_s, self.verdict, self.raw_class = time_s, verdict, raw_class
        self.margin, self.robust_margin, self.zeta_min = margin, robust_margin, zeta_min
        self.frequency_hz, self.growth_rate_per_s, self.max_safe_speed_mps = frequency_hz, growth_rate_per_s, \
            max_safe_speed_mps
        self.level = level
        self.speed_mps, self.accel_mps2, self.grade_rad, self.payload_kg = speed_mps, accel_mps2, grade_rad, payload_kg
        self._text, self._modes = text, modes
        self.alarm = alarm  # the debounced warning (Hysteresis.active) is raised
        self._built: tuple | None = None
        self._mode_list: tuple[Mode, ...] | None = None

    def _build(self) -> tuple:
        if self._built is None:
            self._built = self._text[0](self, *self._text[1]) if self._text else ("", {}, ())
            self._text = None
        return self._built

    @property
    def modes(self) -> tuple[Mode, ...]:
        if self._mode_list is None:
            self._mode_list = self._modes[0](self, *self._modes[1]) if self._modes else ()
            self._modes = None
        return self._mode_list

    @property
    def message(self) -> str:
        return self._build()[0]

    @property
    def values(self) -> dict[str, str]:
        return self._build()[1]

    @property
    def inputs(self) -> tuple[InputStatus, ...]:
        return self._build()[2]


class DiagnosticsThrottle:
    """When to publish /diagnostics: every ``period_s`` of clock time, and at once when the level or
    the verdict changes (or the clock goes back). Shared by the node and the offline replay."""

    def __init__(self) -> None:
        self._last: tuple[float, int, str] | None = None

    def due(self, r: "CycleResult", period_s: float) -> bool:
        last = self._last
        if (last is None or r.time_s - last[0] >= period_s or r.time_s < last[0]
                or int(r.level) != last[1] or r.verdict.name != last[2]):
            self._last = (r.time_s, int(r.level), r.verdict.name)
            return True
        return False


REJECT_WINDOW_S = 10.0  # an input's "many rejected" warning counts this much recent clock time


def status_name(node_name: str, what: str) -> str:
    """A /diagnostics status name: the node's fully qualified name first (``/truck7/hop_monitor: power
    hop``), so two monitors' statuses never share a name (aggregators key statuses by name)."""
    return f"{node_name}: {what}"


def diagnostic_statuses(r: "CycleResult", hardware_id: str, input_names: Mapping[str, str],
                        node_name: str = "/hop_monitor") -> list[tuple[str, DiagnosticLevel, str, str, dict[str, str]]]:
    """(name, level, message, hardware_id, key-values) of every status a cycle publishes; ``node_name`` is the
    node's fully qualified name (the offline replay and its results bag use ``/hop_monitor``)."""
    out = [(status_name(node_name, "power hop"), r.level, r.message, hardware_id, r.values)]
    for s in r.inputs:
        out.append((status_name(node_name, f"input {input_names.get(s.name, s.name)}"), s.level, s.message,
                    hardware_id, s.values))
    return out


_fmt = format_number


def label_modes(eigvals: np.ndarray, eigvecs: np.ndarray, half_wheelbase_m: float) -> list[tuple[complex, str]]:
    """Oscillatory eigenvalues (omega > 0) with a bounce/pitch label from the eigenvector.

    A mode is pitch-dominated when the pitch angle times half the wheelbase (the
    axle displacement it causes) exceeds the bounce displacement.
    """
    out = []
    for k, s in enumerate(eigvals):
        if s.imag > 1e-12 * abs(s):
            z, theta = abs(eigvecs[0, k]), abs(eigvecs[1, k])
            out.append((complex(s), "pitch" if theta * half_wheelbase_m > z else "bounce"))
    return sorted(out, key=lambda e: e[0].imag)


_STALE, _STANDSTILL, _EVAL = 0, 1, 2  # what a cycle needs, decided before any model work
_CLASSES = tuple(StabilityClass)
_INVALID, _BELOW_MIN, _POWER = (int(Feasibility.INVALID_INPUT), int(Feasibility.BELOW_MIN_SPEED),
                                int(Feasibility.POWER_LIMIT))
ROBUST_ITERS = 28  # robust margin bisection: iters + 1 halvings of [0, 1], zeta to 2**-29
EVAL_CHUNK = 4096  # cycles per core pass in the offline replay


class Monitor:
    """The monitor core. Times are seconds on the node clock (or message time offline).

    A cycle runs in three steps: ``_decide`` (fresh inputs? standstill? the operating point),
    ``_evaluate`` (the model: one core pass for the cycle, the compiled scan and robust margin) and
    ``_conclude`` (hysteresis, the result). The node does them once per tick; ``run_offline`` does
    each step for a whole bag in turn, with the model for thousands of cycles in one pass -- the
    same functions on the same numbers, so live and offline results agree to the last bit."""

    def __init__(self, truck: TruckDescription, settings: MonitorSettings = MonitorSettings()) -> None:
        self.truck = truck
        self.settings = settings
        backend = settings.estimator_backend
        self.filters: dict[str, InputFilter] = {
            "speed": make_filter(SPEED, backend),
            "grade": make_filter(GRADE, backend),
            "payload": make_filter(PAYLOAD, backend, hi=1.5 * max(truck.payload_capacity_kg, 1.0)),
        }
        self.hysteresis = Hysteresis(settings.enter_cycles, settings.exit_cycles, settings.hysteresis)
        self.clock_resets = 0
        self.eigen_failures = 0
        self.cycles = 0
        self._last_now: float | None = None
        self.standstill = False
        self._passive_cache: tuple[float, list] | None = None
        self._pivot = np.full(1, -1, dtype=np.int64)  # robust set's least-damped member, cycle to cycle
        self._build_uncertainty()
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled kernels now, not in the first cycle (a first call costs ~0.5 s)."""
        two = np.array([5.0, 8.0])
        self._evaluate(two, np.zeros(2), np.zeros(2), np.zeros(2))
        self._pivot[0] = -1
        # the filter functions too, on this monitor's backend (a scratch filter, not this monitor's)
        scratch = make_filter(SPEED, self.settings.estimator_backend)
        for t in (0.0, 0.05, 0.1):
            scratch.update(t, 1.0, t)
        scratch.sample(0.15)

    # ------------------------------------------------------------ settings
    def update_settings(self, **changes: Any) -> None:
        """Apply live-safe setting changes (thresholds, hysteresis, filters)."""
        self.settings = replace(self.settings, **changes)
        h = self.hysteresis
        h.enter_cycles, h.exit_cycles, h.hysteresis = (self.settings.enter_cycles, self.settings.exit_cycles,
                                                       self.settings.hysteresis)
        self._build_uncertainty()

    def _build_uncertainty(self) -> None:
        """The robust-margin set: levels^5 combinations of multipliers of (front tyre stiffness, rear
        tyre stiffness, tyre damping, I_yy, CG height); ``_unc`` lists them in the kernel's member order."""
        s = self.settings
        lv = np.linspace(1 - s.uncertainty_fraction, 1 + s.uncertainty_fraction, s.uncertainty_levels) \
            if s.uncertainty_levels > 1 else np.ones(1)
        self._levels, self._inner = lv, member_multipliers(lv)
        n_in = self._inner.shape[1]
        self._unc = np.array([(*self._inner[:, j], lv[ih]) for ih in range(len(lv)) for j in range(n_in)])
        n = len(self._unc)
        self._scratch = (np.empty(n, np.int8), np.empty(n, np.bool_))
        self._pivot = np.full(1, -1, dtype=np.int64)
        # from the reference study's lowest speed, 8 km/h (docs/model.md §5, §7.8), to the top speed
        self._scan = np.linspace(min(8.0 / 3.6, s.top_speed_mps), s.top_speed_mps, s.safe_speed_steps)
        self._cos_k = cos_table(s.zeta_sm)

    def clock_jumped_back(self, now_s: float) -> None:
        """The clock went back (a looped bag, a restarted simulation): start afresh."""
        self.reset()
        self.clock_resets += 1
        self._last_now = now_s

    def reset(self) -> None:
        """Forget filter state and hysteresis (a backward clock jump, a looped bag)."""
        for f in self.filters.values():
            f.reset()
        self.hysteresis.reset()
        self.standstill = False

    # ------------------------------------------------------------ inputs
    def feed(self, name: str, stamp_s: float, value: float, now_s: float | None = None) -> str | None:
        """One raw input in SI units (speed m/s, grade rad, payload kg). Returns a reject reason or None."""
        return self.filters[name].update(stamp_s, value, now_s)

    def rejected_counts(self) -> dict[str, int]:
        return {f"{n}.{r}": c for n, f in self.filters.items() for r, c in f.rejected.items()}

    # ------------------------------------------------------------ cycle
    def step(self, now_s: float) -> CycleResult:
        """One verdict cycle at clock time ``now_s``."""
        if self._last_now is not None and now_s < self._last_now - BACKWARD_JUMP_S:
            self.clock_jumped_back(now_s)
        self._last_now = now_s
        fs = list(self.filters.values())
        smp = np.zeros((1, len(fs), len(SAMPLE_FIELDS)))
        have = np.zeros((1, len(fs)), dtype=np.bool_)
        for i, f in enumerate(fs):
            have[0, i] = f.sample_into(now_s, smp[0, i])
        return self._cycles(np.array([now_s]), smp, have, np.stack([f.counts for f in fs])[None])[0]

    def run_offline(self, which: np.ndarray, stamp_s: np.ndarray, value_si: np.ndarray, receive_s: np.ndarray,
                    tick_s: np.ndarray, tick_end: np.ndarray,
                    progress: Callable[[int, int], None] | None = None) -> list[CycleResult]:
        """A whole recording: message k (input ``INPUTS[which[k]]``, in receive order) is fed before tick c
        when k < tick_end[c]; a cycle at every tick (nondecreasing, s). Equal, cycle by cycle and bit by
        bit, to ``feed`` and ``step`` called in that order."""
        if tick_s.size and np.any(np.diff(tick_s) < 0):
            raise ValueError("ticks must not go back")
        fs = list(self.filters.values())
        states, counts = np.stack([f.state for f in fs]), np.stack([f.counts for f in fs])
        n = tick_s.size
        samples = np.zeros((n, len(fs), len(SAMPLE_FIELDS)))
        have = np.zeros((n, len(fs)), dtype=np.bool_)
        snap = np.zeros((n, len(fs), len(COUNT_FIELDS)), dtype=np.int64)
        if all(f.backend == "compiled" for f in fs):  # the whole-bag compiled pass
            run_filters(states, np.stack([f.params for f in fs]), counts, which.astype(np.int64), stamp_s, value_si,
                        receive_s, tick_s, tick_end.astype(np.int64), samples, have, snap)
            for i, f in enumerate(fs):
                f.state[:], f.counts[:] = states[i], counts[i]
        else:  # the same loop through each filter's own update (filterpy)
            feed_and_sample(fs, which, stamp_s, value_si, receive_s, tick_s, tick_end, samples, have, snap)
        if n:
            self._last_now = float(tick_s[-1])
        return self._cycles(tick_s, samples, have, snap, progress)

    def _cycles(self, now: np.ndarray, smp: np.ndarray, have: np.ndarray, counts: np.ndarray,
                progress: Callable[[int, int], None] | None = None) -> list[CycleResult]:
        """Cycles at times ``now`` (n,) from the filters' samples smp (n, inputs, SAMPLE_FIELDS), have
        (n, inputs) and counters (n, inputs, COUNT_FIELDS): decide, evaluate (in chunks), conclude."""
        d = self._decide(now, smp, have)
        d.update(smp=smp, have=have, counts=counts)
        d.update(self._recent_counts(now, counts))  # windowed counters for the input statuses, in cycle order
        todo = np.flatnonzero(d["kind"] == _EVAL)
        chunk_of, row_of = [-1] * now.size, [0] * now.size
        chunks = []
        for start in range(0, todo.size, EVAL_CHUNK):
            idx = todo[start:start + EVAL_CHUNK]
            chunks.append(self._evaluate(d["speed"][idx], d["accel"][idx], d["grade"][idx], d["payload"][idx]))
            for k, c in enumerate(idx.tolist()):
                chunk_of[c], row_of[c] = len(chunks) - 1, k
            if progress:
                progress(min(start + EVAL_CHUNK, todo.size), todo.size)
        cols = {key: d[key].tolist() for key in ("now", "kind", "speed", "accel", "grade", "payload", "clipped")}
        return [self._conclude(d, cols, c, chunks[chunk_of[c]] if chunk_of[c] >= 0 else None, row_of[c])
                for c in range(now.size)]

    def _decide(self, now: np.ndarray, smp: np.ndarray, have: np.ndarray) -> dict[str, np.ndarray]:
        """Fresh inputs -> the operating point to evaluate, or why there is none (STALE, standstill),
        for a batch of cycles in time order."""
        s = self.settings
        self.cycles += now.size
        fresh = np.all(have & (smp[..., 3] <= s.input_timeout_s), axis=1)
        speed = np.where(fresh, smp[:, 0, 0], math.nan)
        accel = np.where(fresh, smp[:, 0, 1] if s.use_acceleration else 0.0, math.nan)
        clipped = np.abs(accel) > MAX_ACCEL_MPS2
        accel = np.clip(accel, -MAX_ACCEL_MPS2, MAX_ACCEL_MPS2)
        grade = np.where(fresh, smp[:, 1, 0], math.nan)
        payload = np.minimum(np.maximum(np.where(fresh, smp[:, 2, 0], math.nan), 0.0),
                             1.5 * self.truck.payload_capacity_kg)
        kind = np.where(fresh, _EVAL, _STALE)
        still = self.standstill  # the standstill band moves only with fresh speeds, in time order
        for c, (v, ok) in enumerate(zip(speed.tolist(), fresh.tolist())):
            if ok:
                still = v < (STANDSTILL_EXIT_MPS if still else STANDSTILL_ENTER_MPS)
                if still and math.isfinite(v):
                    kind[c] = _STANDSTILL
        self.standstill = still
        return {"now": now, "kind": kind, "speed": speed, "accel": accel, "grade": grade, "payload": payload,
                "clipped": clipped}

    def _evaluate(self, speed: np.ndarray, accel: np.ndarray, grade: np.ndarray, payload: np.ndarray) -> dict[str, Any]:
        """The model for a batch of cycles: one core pass (operating point, matrices, eigenvalues:
        ``stability.prepare/finish``), then the compiled safe-speed scan and robust margin."""
        n = speed.size
        vp = self.truck.at_payload(payload)
        try:
            batch = prepare(vp, speed, grade, accel, self.settings.model_options)
            v = finish(batch)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            if n == 1:
                return {"error": exc}
            # find the failing cycle(s)
            return {"parts": [self._evaluate(speed[r:r + 1], accel[r:r + 1], grade[r:r + 1], payload[r:r + 1])
                              for r in range(n)]}
        s = self.settings
        feasible = v.stability_class != StabilityClass.INFEASIBLE
        vrows = vehicle_rows(vp, n)
        first_unclear = np.empty(n, dtype=np.int64)
        worst = np.empty(n)
        growing = np.zeros(n, dtype=np.bool_)
        cycle_margins(vrows, grade, accel, speed, feasible, self._scan, self._cos_k, self._levels,
                      self._inner, s.full_pitch, s.speed_kind == "wheel", ROBUST_ITERS, self._pivot, first_unclear,
                      worst, growing,
                      *self._scratch)
        robust = worst - s.zeta_sm
        for r in np.flatnonzero(growing):
            robust[r] = self._growing_margin(vrows[r], vp, r, speed[r], accel[r], grade[r])
        idx = np.clip(first_unclear - 1, 0, len(self._scan) - 1)
        max_safe = np.where(first_unclear > 0, self._scan[idx], math.nan)
        num = np.stack([v.margin, robust, v.zeta_min, v.frequency_hz, v.growth_rate_per_s, max_safe], axis=-1)
        return {"v": v, "A": batch.A, "vp": vp, "num": num.tolist(), "cls": v.stability_class.tolist(),
                "flags": v.flags.tolist()}

    def _growing_margin(self, vrow, vp: VehicleParams, r: int, speed, accel, grade) -> float:
        """Growing members of the robust set cannot be ranked by the Hurwitz test: their margins come
        from their eigenvalues (the core), and are below every non-growing member's."""
        code, growing = (np.empty_like(x) for x in self._scratch)
        robust_worst_zeta(vrow, grade, accel, speed, self._levels, self._inner, self.settings.full_pitch,
                          self.settings.speed_kind == "wheel", -1, 0, code, growing)
        f = self._unc[growing]
        one = VehicleParams(**{name: np.asarray(getattr(vp, name))[..., r] if np.ndim(getattr(vp, name)) else
                               getattr(vp, name) for name in VehicleParams.__dataclass_fields__})
        members = one.replace(k_front_n_per_m=one.k_front_n_per_m * f[:, 0], k_rear_n_per_m=one.k_rear_n_per_m * f[:, 1],
                              c_front_n_s_per_m=one.c_front_n_s_per_m * f[:, 2],
                              c_rear_n_s_per_m=one.c_rear_n_s_per_m * f[:, 2], iyy_kg_m2=one.iyy_kg_m2 * f[:, 3],
                              h_m=one.h_m * f[:, 4])
        return float(np.nanmin(finish(prepare(members, speed, grade, accel, self.settings.model_options)).margin))

    def _conclude(self, d: dict[str, Any], cols: dict[str, list], c: int, rows: dict[str, Any] | None,
                  k: int) -> CycleResult:
        """Hysteresis and cycle c's result (its text is built on first use)."""
        now, kind, speed, accel, grade, payload = (cols[key][c] for key in ("now", "kind", "speed", "accel", "grade",
                                                                          "payload"))
        s, nan = self.settings, math.nan
        if rows is not None and "parts" in rows:
            rows, k = rows["parts"][k], 0
        if kind != _EVAL or "error" in rows:
            cls = StabilityClass.STALE if kind == _STALE else StabilityClass.INFEASIBLE
            if kind == _EVAL:
                self.eigen_failures += 1
            if kind == _STANDSTILL:
                self.hysteresis.reset()  # no warning carries across a standstill (a stop, a dump)
            self.hysteresis.step(cls, nan)
            level = {_STALE: DiagnosticLevel.STALE, _STANDSTILL: DiagnosticLevel.OK}.get(kind, DiagnosticLevel.ERROR)
            snap = self._snapshot()
            exc = rows["error"] if kind == _EVAL else None
            return CycleResult(now, cls, cls, nan, nan, nan, nan, nan, nan, level, speed, accel, grade, payload,
                               (self._text_empty, (kind, exc, d, c, snap, s)))
        raw = _CLASSES[rows["cls"][k]]
        flags = rows["flags"][k]  # Feasibility bits as an int (an IntFlag is built only for text)
        if raw == StabilityClass.INFEASIBLE:
            if flags & _BELOW_MIN:
                self.hysteresis.reset()  # standstill, as above
            self.hysteresis.step(raw, nan)
            if flags & _INVALID:
                self.eigen_failures += 1
                level = DiagnosticLevel.ERROR
            elif flags & _BELOW_MIN:
                level = DiagnosticLevel.OK
            else:
                level = DiagnosticLevel.WARN
            snap = self._snapshot()
            return CycleResult(now, raw, raw, nan, nan, nan, nan, nan, nan, level, speed, accel, grade, payload,
                               (self._text_infeasible, (flags, rows, k, d, c, snap, s)))
        num = rows["num"][k]  # margin, robust margin, zeta_min, frequency, growth rate, max safe speed
        margin = num[0]
        verdict = self.hysteresis.step(raw, margin)
        level = self.hysteresis.level(verdict)
        if flags & _POWER and level < DiagnosticLevel.WARN:
            level = DiagnosticLevel.WARN
        snap = self._snapshot()
        clipped = cols["clipped"][c]
        return CycleResult(now, verdict, raw, margin, num[1], num[2], num[3], num[4], num[5], level,
                           speed, accel, grade, payload,
                           (self._text_verdict, (flags, clipped, rows, k, d, c, snap, s)), (self._modes, (rows, k)),
                           alarm=snap[2])

    def _snapshot(self) -> tuple[int, int, bool]:
        return self.clock_resets, self.eigen_failures, self.hysteresis.active

    # ------------------------------------------------------------ text (built on first use)
    def _input_statuses(self, d, c, s: MonitorSettings) -> tuple[InputStatus, ...]:
        smp, have, counts = d["smp"][c], d["have"][c], d["counts"][c]
        recent, arriving = d["recent"][c], d["arriving"][c]  # counter increments: last REJECT_WINDOW_S, last timeout
        out = []
        for i, name in enumerate(INPUTS):
            c = counts[i]
            accepted, rejected = int(c[0]), {r: int(x) for r, x in zip(REJECT_REASONS, c[2:])}
            age, rate = (float(smp[i][3]), float(smp[i][4])) if have[i] else (math.nan, 0.0)
            total = sum(rejected.values())
            values = {"age_s": _fmt(age), "rate_hz": _fmt(rate, ".3g"), "accepted": str(accepted),
                      "rejected": str(total), "steps": str(int(c[1]))}
            values.update({f"rejected_{r}": str(x) for r, x in rejected.items()})
            recent_rej = {r: int(x) for r, x in zip(REJECT_REASONS, recent[i][2:])}
            values[f"rejected_last_{REJECT_WINDOW_S:g}s"] = str(sum(recent_rej.values()))
            # samples that came in within the input timeout but were all refused: say so, not just "stale"
            refused = [f"{int(x)} {r}" for r, x in zip(REJECT_REASONS, arriving[i][2:]) if x]
            why = (f"stale: samples arriving but rejected ({', '.join(refused)} in the last "
                   f"{s.input_timeout_s:g} s); ") if refused else ""
            if not have[i]:
                out.append(InputStatus(name, DiagnosticLevel.STALE,
                                       f"{why}none accepted yet" if why else "never received", values))
            elif age > s.input_timeout_s:
                out.append(InputStatus(name, DiagnosticLevel.STALE,
                                       f"{why or 'stale: '}last accepted sample {age:.2f} s ago", values))
            else:
                # "many rejected" over the recent window, so an old burst does not warn for the node's lifetime
                bad = recent_rej["outlier"] + recent_rej["non_finite"] + recent_rej["out_of_range"]
                level = DiagnosticLevel.WARN if bad > 0.05 * max(int(recent[i][0]), 1) else DiagnosticLevel.OK
                out.append(InputStatus(name, level, f"fresh, {rate:.1f} Hz" + (", many rejected" if level else ""),
                                       values))
        return tuple(out)

    def _recent_counts(self, now: np.ndarray, counts: np.ndarray) -> dict[str, np.ndarray]:
        """Per cycle, how much each counter grew over the last REJECT_WINDOW_S ("recent") and the last input
        timeout ("arriving") of clock time: against the latest earlier cycle at or before that time, from a
        ring of (time, counters) kept in cycle order -- so cycle by cycle (``step``) and a whole bag at once
        (``run_offline``) give the same numbers. A clock going back starts the windows afresh there."""
        ring = getattr(self, "_count_ring", None)
        if ring is None:
            ring = (np.full(1, -math.inf), np.zeros((1,) + counts.shape[1:], dtype=counts.dtype))
        elif now.size and now[0] < ring[0][-1]:  # the clock went back: count from the counters as they were then
            ring = (np.full(1, -math.inf), ring[1][-1:].copy())
        all_t, all_c = np.concatenate([ring[0], now]), np.concatenate([ring[1], counts])
        out = {}
        for key, span in (("recent", REJECT_WINDOW_S), ("arriving", self.settings.input_timeout_s)):
            j = np.searchsorted(all_t, now - span, side="right") - 1  # >= 0: the ring starts at -inf
            out[key] = counts - all_c[j]
        keep = max(REJECT_WINDOW_S, self.settings.input_timeout_s)
        k = int(np.searchsorted(all_t, all_t[-1] - keep, side="right")) - 1
        self._count_ring = (all_t[k:], all_c[k:])
        return out

    def _common_values(self, inputs, d, c, snap) -> dict[str, str]:
        counts = d["counts"][c]
        vals = {f"{st.name}_age_s": st.values["age_s"] for st in inputs}
        # totals here; per-reason counts are in each input's own status
        vals.update({f"{n}_rejected": str(int(counts[i, 2:].sum())) for i, n in enumerate(INPUTS)})
        vals.update({"clock_resets": str(snap[0]), "eigen_failures": str(snap[1]),
                     "warning_active": str(snap[2]).lower()})
        return vals

    @staticmethod
    def _point_values(r: CycleResult) -> dict[str, str]:
        return {"speed_mps": _fmt(r.speed_mps), "accel_mps2": _fmt(r.accel_mps2),
                "grade_percent": _fmt(100 * math.tan(r.grade_rad)), "payload_t": _fmt(r.payload_kg / 1000)}

    def _text_empty(self, r, kind, exc, d, c, snap, s) -> tuple:
        inputs = self._input_statuses(d, c, s)
        opv: dict[str, str] = {}
        if kind == _STALE:
            why = "; ".join(f"{st.name} {st.message}" for st in inputs if st.level == DiagnosticLevel.STALE)
            message = f"STALE: {why}"
        elif kind == _STANDSTILL:
            message = (f"INFEASIBLE: standstill (speed {r.speed_mps:.2f} m/s): no power hop possible, "
                       "model not applicable")
            opv = self._point_values(r)
        else:
            message = f"ERROR: eigen-solve failed ({type(exc).__name__}: {exc})"
        values = {"margin": "nan", "robust_margin": "nan", "zeta_min": "nan", "raw_class": r.raw_class.name, **opv,
                  **self._common_values(inputs, d, c, snap)}
        return message, values, inputs

    def _op_values(self, r, rows, k) -> dict[str, str]:
        op, vp = rows["v"].op, rows["vp"]
        return {**self._point_values(r), "mass_kg": _fmt(float(np.asarray(vp.mass_kg)[k])),
                "load_front_n": _fmt(float(op.load_front_n[k])), "load_rear_n": _fmt(float(op.load_rear_n[k])),
                "mu": _fmt(float(op.mu[k])), "slip": _fmt(float(op.slip[k])), "power_w": _fmt(float(op.power_w[k]))}

    def _text_infeasible(self, r, flags, rows, k, d, c, snap, s) -> tuple:
        flags = Feasibility(flags)
        inputs = self._input_statuses(d, c, s)
        if flags & Feasibility.INVALID_INPUT:
            message = "ERROR: non-finite model matrices or eigenvalues; verdict withheld"
        elif flags & Feasibility.BELOW_MIN_SPEED:
            message = f"INFEASIBLE: standstill ({flags.describe()}): no power hop possible, model not applicable"
        else:
            message = f"INFEASIBLE: {flags.describe()} at this operating point: model not applicable"
        values = {"margin": "nan", "robust_margin": "nan", "zeta_min": "nan", "raw_class": r.raw_class.name,
                  **self._op_values(r, rows, k), **self._common_values(inputs, d, c, snap)}
        return message, values, inputs

    def _text_verdict(self, r, flags, clipped, rows, k, d, c, snap, s) -> tuple:
        flags = Feasibility(flags)
        v = rows["v"]
        inputs = self._input_statuses(d, c, s)
        modes = r.modes
        message = self._message(r.verdict, r.raw_class, r.margin, modes, r.growth_rate_per_s, r.max_safe_speed_mps,
                                flags, float(v.op.power_w[k]), s, r.speed_mps, r.alarm)
        values = {"margin": _fmt(r.margin), "robust_margin": _fmt(r.robust_margin), "zeta_min": _fmt(r.zeta_min),
                  "zeta_sm": _fmt(s.zeta_sm), "raw_class": r.raw_class.name, "frequency_hz": _fmt(r.frequency_hz),
                  "growth_rate_per_s": _fmt(r.growth_rate_per_s), "D": _fmt(float(v.D[k])),
                  "H_hat": _fmt(float(v.H_hat[k])), "max_safe_speed_mps": _fmt(r.max_safe_speed_mps),
                  **self._op_values(r, rows, k), **self._common_values(inputs, d, c, snap)}
        if clipped:
            values["accel_clipped"] = "true"
            message += (f"; speed-rate estimate beyond +-{MAX_ACCEL_MPS2:g} m/s^2 (clipped): check the speed "
                        "sensor")
        return message, values, inputs

    def _modes(self, r: CycleResult, rows: dict[str, Any], k: int) -> tuple[Mode, ...]:
        """Label the case's oscillatory modes and attach their passive damping ratios. The eigenvectors
        of a whole evaluation batch are taken at once, the first time one of its cycles needs them."""
        eig = rows.get("eig")
        if eig is None:
            eig = rows["eig"] = np.linalg.eig(rows["A"])
        active = label_modes(eig[0][k], eig[1][k], 0.5 * self.truck.wheelbase_m)
        passive = self._passive_modes(r.payload_kg)
        out = []
        for sv, label in active:
            same = [p for p, lab in passive if lab == label] or [p for p, _ in passive]
            p = min(same, key=lambda p: abs(p.imag - sv.imag)) if same else complex(math.nan)
            out.append(Mode(sv.real, sv.imag, float(damping_ratio(sv)), sv.imag / (2 * math.pi),
                            float(damping_ratio(p)), label))
        return tuple(sorted(out, key=lambda m: m.zeta))

    def _passive_modes(self, payload_kg: float) -> list[tuple[complex, str]]:
        """Tyre-only modes of the truck at this payload, to the nearest tonne (well inside the payload
        sensor's noise), cached: they change only with the load."""
        key = float(round(payload_kg / 1000.0))
        cached = self._passive_cache
        if cached is None or cached[0] != key:
            pw, pvec = np.linalg.eig(state_matrix(tyre_matrices(self.truck.at_payload(key * 1000.0))))
            cached = self._passive_cache = (key, label_modes(pw, pvec, 0.5 * self.truck.wheelbase_m))
        return cached[1]

    def _message(self, verdict, raw, margin, modes, growth, max_safe, flags, power_w, s, speed_mps=math.nan,
                 alarm=True) -> str:
        m = modes[0] if modes else None
        if m is None:
            desc, cause = "no oscillatory mode", ""
        else:
            took = m.passive_zeta - m.zeta
            desc = f"{m.label} mode {m.frequency_hz:.2f} Hz, zeta {m.zeta:.3f} (passive {m.passive_zeta:.3f}"
            desc += f", operating point took away {took:.3f})" if took > 0 else f", operating point added {-took:.3f})"
            # What the operator can do decides the wording: if a lower speed clears the
            # band, the warning is caused by how the truck is driven; if none does and the
            # tyres alone are below zeta_SM, it is the truck's own light damping.
            if math.isfinite(max_safe) and max_safe < speed_mps:
                cause = f"driving-induced: slow to <= {max_safe * 3.6:.0f} km/h to clear it"
            elif math.isfinite(max_safe):
                # steady driving at this speed would clear it (the scan is steady state, from
                # 8 km/h): what takes the damping away is the acceleration, or a speed below the scan
                cause = ("transient: steady driving at this speed clears it; the acceleration "
                         "or the low speed takes the damping away") if speed_mps >= self._scan[0] else \
                    (f"low speed ({speed_mps * 3.6:.1f} km/h, below the {self._scan[0] * 3.6:.0f} km/h the "
                     "safe-speed scan starts at): the band clears once under way")
            elif m.passive_zeta <= s.zeta_sm:
                cause = ("inherent: the truck's own tyre damping is below zeta_SM and no speed from 8 km/h "
                         "clears it; check tyre damping (config or tyres), not the driving")
            else:
                cause = "operating point: no speed from 8 km/h clears it at this grade and payload"
        if verdict == StabilityClass.UNSTABLE:
            now = f"power hop grows at {growth:.3f} 1/s" if raw == StabilityClass.UNSTABLE else \
                f"held: was growing within the last {s.exit_cycles} cycles (margin now {margin:+.3f})"
            msg = f"UNSTABLE: {now}; {desc}; cut power or speed"
        elif verdict == StabilityClass.POTENTIALLY_UNSTABLE:
            msg = f"POTENTIALLY_UNSTABLE: margin {margin:+.3f}; {desc}; {cause}"
            if not alarm:
                msg += f" (not yet a warning: {s.enter_cycles} cycles in the band raise it)"
        else:
            msg = f"STABLE: margin {margin:+.3f}; least damped {desc}"
        if flags & Feasibility.POWER_LIMIT:
            msg += (f"; power {power_w / 1e6:.2f} MW exceeds the rated {self.truck.power_max_w / 1e6:.2f} MW: "
                    "check the config or the speed/grade/payload sensors")
        return msg
