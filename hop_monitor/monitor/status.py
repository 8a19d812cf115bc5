"""The monitor's wording: what a cycle's diagnostics say, built from numbers alone (no Monitor needed).

Like a diagnostic_updater task, each builder fills a status (level, message, key-values as strings)
from a ``CycleResult`` and its ``batches.CycleContext``: ``verdict_text`` (a verdict), ``infeasible_text``
(the model does not apply), ``no_verdict_text`` (stale inputs, standstill, a failed eigen-solve), each
with ``input_statuses`` (one per input). ``ModeLabeller`` labels the oscillatory modes bounce or pitch
(``label_modes``) and attaches their passive damping. ``diagnostic_statuses`` lists what /diagnostics
publishes, ``DiagnosticsThrottle`` decides when.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

import numpy as np

from ..model.dynamics import state_matrix, tyre_matrices
from ..model.operating_point import Feasibility
from ..model.params import SCAN_START_SPEED_MPS
from ..model.stability import DiagnosticLevel, StabilityClass, damping_ratio, pitch_dominated
from ..model.truck import TruckDescription
from .batches import (COUNT_ACCEPTED, COUNT_REJECTED, COUNT_STEPS, SAMPLE_AGE_S, SAMPLE_ARRIVAL_RATE_HZ, CycleContext,
                      CycleKind, Evaluation, EvaluationFailure, InputReadings, MonitorCounters, StatusFacts)
from .channels import INPUT_NAMES
from .estimator import REJECT_REASONS
from .settings import MAX_ACCEL_MPS2, REJECT_WINDOW_S
from .units import format_number

if TYPE_CHECKING:
    from .observed import ObservedModes
    from .result import CycleResult

__all__ = ["Mode", "InputStatus", "StatusText", "StatusFacts", "label_modes", "ModeLabeller", "input_statuses",
           "common_values", "point_values", "operating_point_values", "verdict_message", "no_verdict_text",
           "infeasible_text", "verdict_text", "status_name", "diagnostic_statuses", "DiagnosticsThrottle",
           "stopped_message", "no_clock_text", "observed_status"]

_fmt = format_number
_SCAN_START_KMH = SCAN_START_SPEED_MPS * 3.6  # "from 8 km/h" in the messages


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


@dataclass(frozen=True, slots=True)
class StatusText:
    """A cycle's text: the power-hop status's message and key-values, and one status per input."""

    message: str
    values: dict[str, str]
    inputs: tuple[InputStatus, ...]


# ---------------------------------------------------------------- modes
def label_modes(eigvals: np.ndarray, eigvecs: np.ndarray, half_wheelbase_m: float) -> list[tuple[complex, str]]:
    """Oscillatory eigenvalues (omega > 0) with a bounce/pitch label from the eigenvector.

    A mode is pitch-dominated when the pitch angle times half the wheelbase (the
    axle displacement it causes) exceeds the bounce displacement.
    """
    out = []
    pitch = pitch_dominated(eigvecs, half_wheelbase_m)
    for k, s in enumerate(eigvals):
        if s.imag > 1e-12 * abs(s):
            out.append((complex(s), "pitch" if pitch[k] else "bounce"))
    return sorted(out, key=lambda e: e[0].imag)


class ModeLabeller:
    """A cycle's labelled modes with their passive damping ratios, for one truck."""

    def __init__(self, truck: TruckDescription) -> None:
        self.truck = truck
        self._passive_cache: tuple[float, list[tuple[complex, str]]] | None = None

    def __call__(self, r: "CycleResult", ctx: CycleContext) -> tuple[Mode, ...]:
        """Label the case's oscillatory modes and attach their passive damping ratios. The eigenvectors
        of a whole evaluation batch are taken at once, the first time one of its cycles needs them."""
        ev, k = ctx.evaluation, ctx.row
        if ev.eig is None:  # a batch may hold cycles beyond the model (non-finite matrices): solve the rest
            a = ev.state_matrix
            finite = np.isfinite(a).all(axis=(-2, -1))
            values, vectors = np.full(a.shape[:-1], np.nan, complex), np.full(a.shape, np.nan, complex)
            if finite.any():
                values[finite], vectors[finite] = np.linalg.eig(a[finite])
            ev.eig = (values, vectors)
        active = label_modes(ev.eig[0][k], ev.eig[1][k], 0.5 * self.truck.wheelbase_m)
        passive = self.passive_modes(r.payload_kg)
        out = []
        for sv, label in active:
            same = [p for p, lab in passive if lab == label] or [p for p, _ in passive]
            p = min(same, key=lambda p: abs(p.imag - sv.imag)) if same else complex(math.nan)
            out.append(Mode(sv.real, sv.imag, float(damping_ratio(sv)), sv.imag / (2 * math.pi),
                            float(damping_ratio(p)), label))
        return tuple(sorted(out, key=lambda m: m.zeta))

    def passive_modes(self, payload_kg: float) -> list[tuple[complex, str]]:
        """Tyre-only modes of the truck at this payload, to the nearest tonne (well inside the payload
        sensor's noise), cached: they change only with the load. No operating point here: a load-table
        truck's tyres at the level-road static load (grade 0, a_x 0; docs/model.md §11)."""
        key = float(round(payload_kg / 1000.0))
        cached = self._passive_cache
        if cached is None or cached[0] != key:
            pw, pvec = np.linalg.eig(state_matrix(tyre_matrices(self.truck.at_operating_point(key * 1000.0, 0.0))))
            cached = self._passive_cache = (key, label_modes(pw, pvec, 0.5 * self.truck.wheelbase_m))
        return cached[1]


# ---------------------------------------------------------------- inputs
def input_statuses(readings: InputReadings, cycle: int, input_timeout_s: float,
                   fixed: Mapping[str, str] | None = None) -> tuple[InputStatus, ...]:
    """One status per input at cycle ``cycle`` of a batch: STALE (never received, or older than the
    timeout; saying so when samples arrive but are all refused), WARN when many were rejected lately, OK;
    an input fixed by a parameter (``fixed``: name -> what it says) is OK and says so."""
    fixed = fixed or {}
    smp, have, counts = readings.samples[cycle], readings.have[cycle], readings.counts[cycle]
    # counter increments: over the last REJECT_WINDOW_S, over the last input timeout
    recent, arriving = readings.recent[cycle], readings.arriving[cycle]
    out = []
    for i, name in enumerate(INPUT_NAMES):
        n = counts[i]
        accepted, rejected = int(n[COUNT_ACCEPTED]), {r: int(x) for r, x in zip(REJECT_REASONS, n[COUNT_REJECTED])}
        age, rate = (float(smp[i][SAMPLE_AGE_S]), float(smp[i][SAMPLE_ARRIVAL_RATE_HZ])) if have[i] else (math.nan, 0.0)
        total = sum(rejected.values())
        values = {"age_s": _fmt(age), "rate_hz": _fmt(rate, ".3g"), "accepted": str(accepted),
                  "rejected": str(total), "steps": str(int(n[COUNT_STEPS]))}
        values.update({f"rejected_{r}": str(x) for r, x in rejected.items()})
        recent_rej = {r: int(x) for r, x in zip(REJECT_REASONS, recent[i][COUNT_REJECTED])}
        values[f"rejected_last_{REJECT_WINDOW_S:g}s"] = str(sum(recent_rej.values()))
        # samples that came in within the input timeout but were all refused: say so, not just "stale"
        refused = [f"{int(x)} {r}" for r, x in zip(REJECT_REASONS, arriving[i][COUNT_REJECTED]) if x]
        why = (f"stale: samples arriving but rejected ({', '.join(refused)} in the last "
               f"{input_timeout_s:g} s); ") if refused else ""
        if name in fixed:
            out.append(InputStatus(name, DiagnosticLevel.OK, fixed[name], {**values, "fixed": "true"}))
        elif not have[i]:
            out.append(InputStatus(name, DiagnosticLevel.STALE,
                                   f"{why}none accepted yet" if why else "never received", values))
        elif age > input_timeout_s:
            out.append(InputStatus(name, DiagnosticLevel.STALE,
                                   f"{why or 'stale: '}last accepted sample {age:.2f} s ago", values))
        else:
            # "many rejected" over the recent window, so an old burst does not warn for the node's lifetime
            bad = recent_rej["outlier"] + recent_rej["non_finite"] + recent_rej["out_of_range"]
            level = (DiagnosticLevel.WARN if bad > 0.05 * max(int(recent[i][COUNT_ACCEPTED]), 1)
                     else DiagnosticLevel.OK)
            out.append(InputStatus(name, level, f"fresh, {rate:.1f} Hz" + (", many rejected" if level else ""),
                                   values))
    return tuple(out)


# ---------------------------------------------------------------- key-values
def common_values(inputs: tuple[InputStatus, ...], readings: InputReadings, cycle: int,
                  counters: MonitorCounters) -> dict[str, str]:
    """The key-values every power-hop status has: input ages and reject totals, the monitor's counters."""
    counts = readings.counts[cycle]
    vals = {f"{st.name}_age_s": st.values["age_s"] for st in inputs}
    # totals here; per-reason counts are in each input's own status
    vals.update({f"{n}_rejected": str(int(counts[i, COUNT_REJECTED].sum())) for i, n in enumerate(INPUT_NAMES)})
    vals.update({"clock_resets": str(counters.clock_resets), "eigen_failures": str(counters.eigen_failures),
                 "warning_active": str(counters.warning_active).lower()})
    return vals


def point_values(r: "CycleResult") -> dict[str, str]:
    """The operating point's inputs, in the units an operator reads."""
    return {"speed_mps": _fmt(r.speed_mps), "accel_mps2": _fmt(r.accel_mps2),
            "grade_percent": _fmt(100 * math.tan(r.grade_rad)), "payload_t": _fmt(r.payload_kg / 1000)}


def operating_point_values(r: "CycleResult", ev: Evaluation, k: int) -> dict[str, str]:
    """``point_values`` and what the model made of them at row ``k``: mass, axle loads, traction, power."""
    op = ev.verdict.op
    return {**point_values(r), "mass_kg": _fmt(float(np.asarray(ev.vehicle.mass_kg)[k])),
            "load_front_n": _fmt(float(op.load_front_n[k])), "load_rear_n": _fmt(float(op.load_rear_n[k])),
            "mu": _fmt(float(op.mu[k])), "slip": _fmt(float(op.slip[k])), "power_w": _fmt(float(op.power_w[k]))}


# ---------------------------------------------------------------- messages
def verdict_message(r: "CycleResult", modes: tuple[Mode, ...], flags: Feasibility, power_w: float,
                    facts: StatusFacts) -> str:
    """The power-hop message of a cycle with a verdict: what the least-damped mode is, what causes the
    warning (the driving, the truck, the operating point) and what the operator can do."""
    s, speed_mps, max_safe, margin = facts.settings, r.speed_mps, r.max_safe_speed_mps, r.margin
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
                     "or the low speed takes the damping away") if speed_mps >= facts.scan_start_mps else \
                (f"low speed ({speed_mps * 3.6:.1f} km/h, below the {facts.scan_start_mps * 3.6:.0f} km/h the "
                 "safe-speed scan starts at): the band clears once under way")
        elif m.passive_zeta <= s.zeta_sm:
            cause = (f"inherent: the truck's own tyre damping is below zeta_SM and no speed from "
                     f"{_SCAN_START_KMH:.0f} km/h clears it; check tyre damping (config or tyres), not the driving")
        else:
            cause = f"operating point: no speed from {_SCAN_START_KMH:.0f} km/h clears it at this grade and payload"
    if r.verdict == StabilityClass.UNSTABLE:
        now = f"power hop grows at {r.growth_rate_per_s:.3f} 1/s" if r.raw_class == StabilityClass.UNSTABLE else \
            f"held: was growing within the last {s.exit_cycles} cycles (margin now {margin:+.3f})"
        msg = f"UNSTABLE: {now}; {desc}; cut power or speed"
    elif r.verdict == StabilityClass.POTENTIALLY_UNSTABLE:
        msg = f"POTENTIALLY_UNSTABLE: margin {margin:+.3f}; {desc}; {cause}"
        if not r.alarm:
            msg += f" (not yet a warning: {s.enter_cycles} cycles in the band raise it)"
    else:
        msg = f"STABLE: margin {margin:+.3f}; least damped {desc}"
    if flags & Feasibility.POWER_LIMIT:
        msg += (f"; power {power_w / 1e6:.2f} MW exceeds the rated {facts.power_max_w / 1e6:.2f} MW: "
                "check the config or the speed/grade/payload sensors")
    return msg


def no_verdict_text(r: "CycleResult", ctx: CycleContext) -> StatusText:
    """A cycle the model did not run on: stale inputs, a standstill, or a failed eigen-solve
    (``ctx.evaluation`` an ``EvaluationFailure``)."""
    inputs = input_statuses(ctx.readings, ctx.cycle, ctx.facts.settings.input_timeout_s, ctx.facts.fixed_inputs)
    kind = ctx.decisions.kind[ctx.cycle]
    opv: dict[str, str] = {}
    if kind == CycleKind.STALE:
        why = "; ".join(f"{st.name} {st.message}" for st in inputs if st.level == DiagnosticLevel.STALE)
        message = f"STALE: {why}"
    elif kind == CycleKind.STANDSTILL:
        message = (f"INFEASIBLE: standstill (speed {r.speed_mps:.2f} m/s): no power hop possible, "
                   "model not applicable")
        opv = point_values(r)
    else:
        exc = ctx.evaluation.error if isinstance(ctx.evaluation, EvaluationFailure) else None
        message = f"ERROR: eigen-solve failed ({type(exc).__name__}: {exc})"
    values = {"margin": "nan", "robust_margin": "nan", "zeta_min": "nan", "raw_class": r.raw_class.name, **opv,
              **common_values(inputs, ctx.readings, ctx.cycle, ctx.counters)}
    return StatusText(message, values, inputs)


def infeasible_text(r: "CycleResult", ctx: CycleContext) -> StatusText:
    """A cycle the model ran on but does not apply to (standstill, wheel lift, ...; non-finite numbers)."""
    ev, k = ctx.evaluation, ctx.row
    flags = Feasibility(ev.flags[k])
    inputs = input_statuses(ctx.readings, ctx.cycle, ctx.facts.settings.input_timeout_s, ctx.facts.fixed_inputs)
    if flags & Feasibility.INVALID_INPUT:
        message = "ERROR: non-finite model matrices or eigenvalues; verdict withheld"
    elif flags & Feasibility.BELOW_MIN_SPEED:
        message = f"INFEASIBLE: standstill ({flags.describe()}): no power hop possible, model not applicable"
    else:
        message = f"INFEASIBLE: {flags.describe()} at this operating point: model not applicable"
    values = {"margin": "nan", "robust_margin": "nan", "zeta_min": "nan", "raw_class": r.raw_class.name,
              **operating_point_values(r, ev, k), **common_values(inputs, ctx.readings, ctx.cycle, ctx.counters)}
    return StatusText(message, values, inputs)


def verdict_text(r: "CycleResult", ctx: CycleContext) -> StatusText:
    """A cycle with a verdict: the message, the margins and the model's numbers."""
    ev, k, s = ctx.evaluation, ctx.row, ctx.facts.settings
    flags = Feasibility(ev.flags[k])
    v = ev.verdict
    inputs = input_statuses(ctx.readings, ctx.cycle, s.input_timeout_s, ctx.facts.fixed_inputs)
    message = verdict_message(r, r.modes, flags, float(v.op.power_w[k]), ctx.facts)
    values = {"margin": _fmt(r.margin), "robust_margin": _fmt(r.robust_margin), "zeta_min": _fmt(r.zeta_min),
              "zeta_sm": _fmt(s.zeta_sm), "raw_class": r.raw_class.name, "frequency_hz": _fmt(r.frequency_hz),
              "growth_rate_per_s": _fmt(r.growth_rate_per_s), "D": _fmt(float(v.D[k])),
              "H_hat": _fmt(float(v.H_hat[k])), "max_safe_speed_mps": _fmt(r.max_safe_speed_mps),
              **operating_point_values(r, ev, k), **common_values(inputs, ctx.readings, ctx.cycle, ctx.counters)}
    if ctx.decisions.accel_clipped[ctx.cycle]:
        values["accel_clipped"] = "true"
        message += (f"; speed-rate estimate beyond +-{MAX_ACCEL_MPS2:g} m/s^2 (clipped): check the speed "
                    "sensor")
    return StatusText(message, values, inputs)


# ---------------------------------------------------------------- /diagnostics
class DiagnosticsThrottle:
    """When to publish /diagnostics: every ``period_s`` of clock time, and at once when the level or
    the verdict changes (or the clock goes back). Shared by the node and the offline replay."""

    def __init__(self) -> None:
        self._last: tuple[float, int, str, str] | None = None

    def due(self, r: "CycleResult", period_s: float) -> bool:
        last = self._last
        observed = r.observed.level_name if r.observed is not None else ""
        if (last is None or r.time_s - last[0] >= period_s or r.time_s < last[0]
                or int(r.level) != last[1] or r.verdict.name != last[2] or observed != last[3]):
            self._last = (r.time_s, int(r.level), r.verdict.name, observed)
            return True
        return False


def stopped_message(how: str) -> str:
    """The message of every status the node publishes last, as it stops: ``how`` says why ("(node stopped
    by SIGINT)")."""
    return f"STALE: monitor stopped {how}"


def no_clock_text(seconds_without_clock: float) -> str:
    """Why a node on sim time has no verdict: no /clock for this many wall seconds (the message is
    "STALE: " + this; the node logs it too)."""
    return f"no /clock received for {seconds_without_clock:.0f} s (use_sim_time is true)"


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
    if r.observed is not None:
        out.append(observed_status(r.observed, hardware_id, input_names.get("imu", "/imu"), node_name))
    return out


def observed_status(o: "ObservedModes", hardware_id: str, imu_topic: str = "/imu",
                    node_name: str = "/hop_monitor") -> tuple[str, DiagnosticLevel, str, str, dict[str, str]]:
    """The "observed modes" status: ERROR "hop detected: ..." (whatever the model says), WARN "model out of
    calibration: ...", OK with the observed modes beside the predicted ones, STALE when the IMU went quiet
    (monitor.observed: the rules)."""
    return (status_name(node_name, "observed modes"), DiagnosticLevel[o.level_name], o.message(imu_topic),
            hardware_id, o.values())
