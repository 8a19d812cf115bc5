"""The onboard monitor, ROS-free: estimates -> operating point -> verdict -> outputs.

The node feeds ``Monitor.feed`` from its subscriptions and calls
``Monitor.step`` on its timer; the offline replay calls the very same methods
in message-time order, so live and offline verdicts agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

import numpy as np

from .dynamics import state_matrix, tyre_matrices
from .estimator import GRADE, PAYLOAD, SPEED, InputFilter
from .operating_point import Feasibility, grade_percent_to_rad
from .stability import DiagnosticLevel, ModelOptions, StabilityClass, damping_ratio, finish, prepare
from .truck import TruckDescription, VehicleParams

__all__ = ["MonitorSettings", "Hysteresis", "Mode", "CycleResult", "InputStatus", "Monitor", "INPUTS",
           "MODE_FIELDS", "STATUS_NAME", "DiagnosticsThrottle", "diagnostic_statuses", "grade_to_rad",
           "payload_to_kg"]

INPUTS = ("speed", "grade", "payload")
STATUS_NAME = "hop_monitor: power hop"
MODE_FIELDS = ("sigma_per_s", "omega_rad_s", "zeta", "frequency_hz", "passive_zeta", "label")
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
    full_pitch: bool = False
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
        return cls(**kw)

    @property
    def model_options(self) -> ModelOptions:
        # Onboard the power check is advisory: the truck *is* at that speed.
        return ModelOptions(zeta_sm=self.zeta_sm, full_pitch=self.full_pitch,
                            power_includes_slip=self.power_includes_slip, power_limit_infeasible=False)


class Hysteresis:
    """Warning state machine, so the verdict does not flap (design.md "Warnings").

    * entering the warning band needs ``enter_cycles`` consecutive cycles in it;
    * UNSTABLE is reported at once, and held until ``exit_cycles`` cycles without
      a growing mode (then the warning continues as POTENTIALLY_UNSTABLE);
    * leaving the band needs margin >= ``hysteresis`` for ``exit_cycles`` cycles.
    STALE and INFEASIBLE pass through and freeze the counters; a warning stays.
    """

    def __init__(self, enter_cycles: int, exit_cycles: int, hysteresis: float) -> None:
        self.enter_cycles, self.exit_cycles, self.hysteresis = enter_cycles, exit_cycles, hysteresis
        self.reset()

    def reset(self) -> None:
        self.active = False  # a warning (POTENTIALLY_UNSTABLE or UNSTABLE) is being reported
        self.unstable = False
        self._enter = 0
        self._exit = 0
        self._calm = 0

    def step(self, raw: StabilityClass, margin: float) -> StabilityClass:
        if raw in (StabilityClass.STALE, StabilityClass.INFEASIBLE):
            self._enter = self._exit = self._calm = 0
            return raw
        if raw == StabilityClass.UNSTABLE:
            self.active, self.unstable = True, True
            self._enter = self._exit = self._calm = 0
            return raw
        if self.unstable:
            self._calm += 1
            if self._calm < self.exit_cycles:
                return StabilityClass.UNSTABLE
            self.unstable, self._calm = False, 0
        if self.active:
            self._exit = self._exit + 1 if margin >= self.hysteresis else 0
            if self._exit >= self.exit_cycles:
                self.active, self._exit = False, 0
                return StabilityClass.STABLE
            return StabilityClass.POTENTIALLY_UNSTABLE
        self._enter = self._enter + 1 if raw == StabilityClass.POTENTIALLY_UNSTABLE else 0
        if self._enter >= self.enter_cycles:
            self.active, self._enter = True, 0
            return StabilityClass.POTENTIALLY_UNSTABLE
        return StabilityClass.STABLE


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


@dataclass(frozen=True)
class CycleResult:
    """Everything one cycle publishes."""

    time_s: float
    verdict: StabilityClass  # after hysteresis
    raw_class: StabilityClass
    margin: float
    robust_margin: float
    zeta_min: float
    frequency_hz: float
    growth_rate_per_s: float
    max_safe_speed_mps: float
    modes: tuple[Mode, ...]
    level: DiagnosticLevel
    message: str
    values: dict[str, str]
    inputs: tuple[InputStatus, ...] = field(default=())


def grade_to_rad(value: float, unit: str) -> float:
    """A grade reading in ``unit`` (percent: beta = atan(G/100), degrees, radians) to radians."""
    if unit == "percent":
        return float(grade_percent_to_rad(value))
    return math.radians(value) if unit == "degrees" else float(value)


def payload_to_kg(value: float, unit: str) -> float:
    """A payload reading in ``unit`` (tonnes or kg) to kg."""
    return value * 1000.0 if unit == "tonnes" else float(value)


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


def diagnostic_statuses(r: "CycleResult", hardware_id: str,
                        input_names: Mapping[str, str]) -> list[tuple[str, DiagnosticLevel, str, str, dict[str, str]]]:
    """(name, level, message, hardware_id, key-values) of every status a cycle publishes."""
    out = [(STATUS_NAME, r.level, r.message, hardware_id, r.values)]
    for s in r.inputs:
        out.append((f"hop_monitor: input {input_names.get(s.name, s.name)}", s.level, s.message, hardware_id,
                    s.values))
    return out


def _fmt(x: float, spec: str = ".4g") -> str:
    return "nan" if x is None or not math.isfinite(x) else format(x, spec)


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


class Monitor:
    """The monitor core. Times are seconds on the node clock (or message time offline)."""

    def __init__(self, truck: TruckDescription, settings: MonitorSettings = MonitorSettings()) -> None:
        self.truck = truck
        self.settings = settings
        self.filters: dict[str, InputFilter] = {
            "speed": InputFilter(SPEED),
            "grade": InputFilter(GRADE),
            "payload": InputFilter(PAYLOAD, hi=1.5 * max(truck.payload_capacity_kg, 1.0)),
        }
        self.hysteresis = Hysteresis(settings.enter_cycles, settings.exit_cycles, settings.hysteresis)
        self.clock_resets = 0
        self.eigen_failures = 0
        self.cycles = 0
        self._last_now: float | None = None
        self.standstill = False
        self._passive_cache: tuple[float, list] | None = None
        self._build_uncertainty()
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled kernels now, not in the first cycle (a first call costs ~0.5 s)."""
        vp = self.truck.at_payload(np.zeros(2))
        p = prepare(vp, np.array([5.0, 8.0]), 0.0, 0.0, self.settings.model_options)
        p.fast_class()
        p.worst_margin()

    # ------------------------------------------------------------ settings
    def update_settings(self, **changes: Any) -> None:
        """Apply live-safe setting changes (thresholds, hysteresis, filters)."""
        self.settings = replace(self.settings, **changes)
        h = self.hysteresis
        h.enter_cycles, h.exit_cycles, h.hysteresis = (self.settings.enter_cycles, self.settings.exit_cycles,
                                                       self.settings.hysteresis)
        self._build_uncertainty()

    def _build_uncertainty(self) -> None:
        """Multipliers of the robust-margin set: levels^5 combinations of
        (front tyre stiffness, rear tyre stiffness, tyre damping, I_yy, CG height)."""
        s = self.settings
        lv = np.linspace(1 - s.uncertainty_fraction, 1 + s.uncertainty_fraction, s.uncertainty_levels) \
            if s.uncertainty_levels > 1 else np.ones(1)
        grid = np.meshgrid(*([lv] * 5), indexing="ij")
        self._unc = np.stack([g.ravel() for g in grid], axis=-1)  # (levels^5, 5)
        # from the reference study's lowest speed, 8 km/h (model.md §5), to the top speed
        self._scan = np.linspace(min(8.0 / 3.6, s.top_speed_mps), s.top_speed_mps, s.safe_speed_steps)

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

    def _input_status(self, name: str, now: float, smp) -> InputStatus:
        f = self.filters[name]
        rate = smp.arrival_rate_hz if smp else 0.0
        rejected = sum(f.rejected.values())
        values = {"age_s": _fmt(smp.age_s if smp else math.nan), "rate_hz": _fmt(rate, ".3g"),
                  "accepted": str(f.accepted), "rejected": str(rejected), "steps": str(f.steps)}
        values.update({f"rejected_{r}": str(c) for r, c in f.rejected.items()})
        if smp is None:
            return InputStatus(name, DiagnosticLevel.STALE, "never received", values)
        if smp.age_s > self.settings.input_timeout_s:
            return InputStatus(name, DiagnosticLevel.STALE,
                               f"stale: last accepted sample {smp.age_s:.2f} s ago", values)
        level = DiagnosticLevel.WARN if rejected and f.rejected["outlier"] + f.rejected["non_finite"] \
            + f.rejected["out_of_range"] > 0.05 * max(f.accepted, 1) else DiagnosticLevel.OK
        return InputStatus(name, level, f"fresh, {rate:.1f} Hz" + (", many rejected" if level else ""), values)

    # ------------------------------------------------------------ cycle
    def step(self, now_s: float) -> CycleResult:
        """One verdict cycle at clock time ``now_s``."""
        self.cycles += 1
        if self._last_now is not None and now_s < self._last_now - BACKWARD_JUMP_S:
            self.clock_jumped_back(now_s)
        self._last_now = now_s
        samples = {n: self.filters[n].sample(now_s) for n in INPUTS}
        inputs = tuple(self._input_status(n, now_s, samples[n]) for n in INPUTS)
        stale = [s for s in inputs if s.level == DiagnosticLevel.STALE]
        if stale:
            self.hysteresis.step(StabilityClass.STALE, math.nan)
            why = "; ".join(f"{s.name} {s.message}" for s in stale)
            return self._empty(now_s, StabilityClass.STALE, DiagnosticLevel.STALE, f"STALE: {why}", inputs, samples)
        speed = samples["speed"].value
        accel = samples["speed"].rate if self.settings.use_acceleration else 0.0
        accel_clipped = abs(accel) > MAX_ACCEL_MPS2
        accel = max(-MAX_ACCEL_MPS2, min(MAX_ACCEL_MPS2, accel))
        grade = samples["grade"].value
        payload = min(max(samples["payload"].value, 0.0), 1.5 * self.truck.payload_capacity_kg)
        self.standstill = speed < (STANDSTILL_EXIT_MPS if self.standstill else STANDSTILL_ENTER_MPS)
        if self.standstill and math.isfinite(speed):
            self.hysteresis.step(StabilityClass.INFEASIBLE, math.nan)
            return self._empty(now_s, StabilityClass.INFEASIBLE, DiagnosticLevel.OK,
                               f"INFEASIBLE: standstill (speed {speed:.2f} m/s): no power hop possible, "
                               "model not applicable", inputs, samples,
                               {"speed_mps": _fmt(speed), "accel_mps2": _fmt(accel),
                                "grade_percent": _fmt(100 * math.tan(grade)), "payload_t": _fmt(payload / 1000)})
        try:
            r = self._evaluate(now_s, speed, accel, grade, payload, inputs, samples)
            if accel_clipped:
                r.values["accel_clipped"] = "true"
                r = replace(r, message=r.message + f"; speed-rate estimate beyond +-{MAX_ACCEL_MPS2:g} m/s^2 "
                            "(clipped): check the speed sensor")
            return r
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            self.eigen_failures += 1
            self.hysteresis.step(StabilityClass.INFEASIBLE, math.nan)
            return self._empty(now_s, StabilityClass.INFEASIBLE, DiagnosticLevel.ERROR,
                               f"ERROR: eigen-solve failed ({type(exc).__name__}: {exc})", inputs, samples)

    def _batch(self, vp: VehicleParams, speed: float, accel: float) -> tuple[VehicleParams, np.ndarray, np.ndarray]:
        """One batch per cycle (the numpy overhead is paid once): [the case] + [steady speed scan for
        max_safe_speed] + [the uncertainty set at the case's speed and acceleration]. The set multiplies
        front tyre stiffness, rear tyre stiffness, tyre damping (both axles), I_yy and CG height."""
        unc, n_scan = self._unc, len(self._scan)
        lead = np.ones(1 + n_scan)
        col = lambda k: np.concatenate([lead, unc[:, k]])  # noqa: E731
        c_mult = col(2)
        vpb = vp.replace(k_front_n_per_m=vp.k_front_n_per_m * col(0), k_rear_n_per_m=vp.k_rear_n_per_m * col(1),
                         c_front_n_s_per_m=vp.c_front_n_s_per_m * c_mult, c_rear_n_s_per_m=vp.c_rear_n_s_per_m * c_mult,
                         iyy_kg_m2=vp.iyy_kg_m2 * col(3), h_m=vp.h_m * col(4))
        speeds = np.concatenate([[speed], self._scan, np.full(len(unc), speed)])
        accels = np.concatenate([[accel], np.zeros(n_scan), np.full(len(unc), accel)])
        return vpb, speeds, accels

    def _max_safe_speed(self, clear: np.ndarray) -> float:
        """Highest scanned speed such that every scanned speed from 8 km/h up to it is clear
        (margin > 0). NaN: even the lowest speed is in the warning band."""
        if not clear[0]:
            return math.nan
        return float(self._scan[-1] if clear.all() else self._scan[int(np.argmin(clear)) - 1])

    def _evaluate(self, now, speed, accel, grade, payload, inputs, samples) -> CycleResult:
        s = self.settings
        vp = self.truck.at_payload(payload)
        vpb, speeds, accels = self._batch(vp, speed, accel)
        n_scan = len(self._scan)
        batch = prepare(vpb, speeds, grade, accels, s.model_options)  # one pass of the core for all rows
        v = finish(batch.take(slice(0, 1)))  # the case itself: eigenvalues, exact margin
        raw = StabilityClass(int(v.stability_class[0]))
        flags = Feasibility(int(v.flags[0]))
        op = v.op
        opv = {"speed_mps": _fmt(speed), "accel_mps2": _fmt(accel), "grade_percent": _fmt(100 * math.tan(grade)),
               "payload_t": _fmt(payload / 1000), "mass_kg": _fmt(float(vp.mass_kg)),
               "load_front_n": _fmt(float(op.load_front_n[0])), "load_rear_n": _fmt(float(op.load_rear_n[0])),
               "mu": _fmt(float(op.mu[0])), "slip": _fmt(float(op.slip[0])), "power_w": _fmt(float(op.power_w[0]))}
        if raw == StabilityClass.INFEASIBLE:
            self.hysteresis.step(raw, math.nan)
            if flags & Feasibility.BELOW_MIN_SPEED and not flags & Feasibility.INVALID_INPUT:
                return self._empty(now, raw, DiagnosticLevel.OK,
                                   f"INFEASIBLE: standstill ({flags.describe()}): no power hop possible, "
                                   "model not applicable", inputs, samples, opv)
            if flags & Feasibility.INVALID_INPUT:
                self.eigen_failures += 1
                return self._empty(now, raw, DiagnosticLevel.ERROR,
                                   "ERROR: non-finite model matrices or eigenvalues; verdict withheld",
                                   inputs, samples, opv)
            return self._empty(now, raw, DiagnosticLevel.WARN,
                               f"INFEASIBLE: {flags.describe()} at this operating point: model not applicable",
                               inputs, samples, opv)
        margin = float(v.margin[0])
        verdict = self.hysteresis.step(raw, margin)
        # margin > 0 is exactly class STABLE, so the scan needs no eigenvalues
        max_safe = self._max_safe_speed(batch.take(slice(1, 1 + n_scan)).fast_class() == StabilityClass.STABLE)
        robust_margin = batch.take(slice(1 + n_scan, None)).worst_margin(hint_zeta=float(v.zeta_min[0]) + 1e-12)
        modes = self._modes(vp, v, payload)
        level, message = self._message(verdict, raw, margin, modes, float(v.growth_rate_per_s[0]), max_safe, flags,
                                       float(op.power_w[0]))
        values = {"margin": _fmt(margin), "robust_margin": _fmt(robust_margin), "zeta_min": _fmt(float(v.zeta_min[0])),
                  "zeta_sm": _fmt(s.zeta_sm), "raw_class": raw.name,
                  "frequency_hz": _fmt(float(v.frequency_hz[0])),
                  "growth_rate_per_s": _fmt(float(v.growth_rate_per_s[0])), "D": _fmt(float(v.D[0])),
                  "H_hat": _fmt(float(v.H_hat[0])), "max_safe_speed_mps": _fmt(max_safe), **opv,
                  **self._common_values(inputs)}
        return CycleResult(now, verdict, raw, margin, robust_margin, float(v.zeta_min[0]), float(v.frequency_hz[0]),
                           float(v.growth_rate_per_s[0]), max_safe, modes, level, message, values, inputs)

    def _modes(self, vp: VehicleParams, v, payload_kg: float) -> tuple[Mode, ...]:
        """Label the case's oscillatory modes and attach their passive damping ratios."""
        half_l = 0.5 * self.truck.wheelbase_m
        A = state_matrix(type(v.mx)(v.mx.mass_diag[0], v.mx.damping[0], v.mx.stiffness[0]))
        w, vec = np.linalg.eig(A)
        active = label_modes(w, vec, half_l)
        passive = self._passive_modes(vp, payload_kg)
        out = []
        for s, label in active:
            same = [p for p, lab in passive if lab == label] or [p for p, _ in passive]
            p = min(same, key=lambda p: abs(p.imag - s.imag)) if same else complex(math.nan)
            out.append(Mode(s.real, s.imag, float(damping_ratio(s)), s.imag / (2 * math.pi),
                            float(damping_ratio(p)), label))
        return tuple(sorted(out, key=lambda m: m.zeta))

    def _passive_modes(self, vp: VehicleParams, payload_kg: float) -> list[tuple[complex, str]]:
        """Tyre-only modes of the truck at this payload, to the nearest tonne (well inside the payload
        sensor's noise), cached: they change only with the load."""
        key = float(round(payload_kg / 1000.0))
        cached = self._passive_cache
        if cached is None or cached[0] != key:
            pw, pvec = np.linalg.eig(state_matrix(tyre_matrices(self.truck.at_payload(key * 1000.0))))
            cached = self._passive_cache = (key, label_modes(pw, pvec, 0.5 * self.truck.wheelbase_m))
        return cached[1]

    def _message(self, verdict, raw, margin, modes, growth, max_safe, flags, power_w) -> tuple[DiagnosticLevel, str]:
        s = self.settings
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
            if math.isfinite(max_safe):
                cause = f"driving-induced: slow to <= {max_safe * 3.6:.0f} km/h to clear it"
            elif m.passive_zeta <= s.zeta_sm:
                cause = ("inherent: the truck's own tyre damping is below zeta_SM and no speed from 8 km/h "
                         "clears it; check tyre damping (config or tyres), not the driving")
            else:
                cause = "operating point: no speed from 8 km/h clears it at this grade and payload"
        if verdict == StabilityClass.UNSTABLE:
            now = f"power hop grows at {growth:.3f} 1/s" if raw == StabilityClass.UNSTABLE else \
                f"held: was growing within the last {s.exit_cycles} cycles (margin now {margin:+.3f})"
            level, msg = DiagnosticLevel.ERROR, f"UNSTABLE: {now}; {desc}; cut power or speed"
        elif verdict == StabilityClass.POTENTIALLY_UNSTABLE:
            level, msg = DiagnosticLevel.WARN, f"POTENTIALLY_UNSTABLE: margin {margin:+.3f}; {desc}; {cause}"
        else:
            level, msg = DiagnosticLevel.OK, f"STABLE: margin {margin:+.3f}; least damped {desc}"
        if flags & Feasibility.POWER_LIMIT:
            level = max(level, DiagnosticLevel.WARN)
            msg += (f"; power {power_w / 1e6:.2f} MW exceeds the rated {self.truck.power_max_w / 1e6:.2f} MW: "
                    "check the config or the speed/grade/payload sensors")
        return level, msg

    def _common_values(self, inputs) -> dict[str, str]:
        vals = {f"{s.name}_age_s": s.values["age_s"] for s in inputs}
        # totals here; per-reason counts are in each input's own status
        vals.update({f"{n}_rejected": str(sum(f.rejected.values())) for n, f in self.filters.items()})
        vals.update({"clock_resets": str(self.clock_resets), "eigen_failures": str(self.eigen_failures),
                     "warning_active": str(self.hysteresis.active).lower()})
        return vals

    def _empty(self, now, cls, level, message, inputs, samples, opv=None) -> CycleResult:
        nan = math.nan
        values = {"margin": "nan", "robust_margin": "nan", "zeta_min": "nan", "raw_class": cls.name,
                  **(opv or {}), **self._common_values(inputs)}
        return CycleResult(now, cls, cls, nan, nan, nan, nan, nan, nan, (), level, message, values, inputs)
