"""The monitor's cycle, ROS-free: fresh inputs -> operating point -> model -> hysteresis -> ``CycleResult``.

The node feeds ``Monitor.feed`` from its subscriptions and calls ``Monitor.step`` on its timer;
the offline replay calls ``Monitor.run_offline``, which runs the same filters, decisions, model
and hysteresis a whole bag at a time, so live and offline results agree to the last bit. A batch
of cycles goes ``_decide`` (``batches.Decisions``) -> ``_evaluate`` (``batches.Evaluation``) ->
``_conclude`` (a ``CycleResult`` per cycle, its text built by ``status`` on first use).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from ..model.margins import VP_INDEX, cycle_margins, robust_worst_zeta, safe_scan, vehicle_rows
from ..model.operating_point import Feasibility
from ..model.params import MAX_PAYLOAD_FRACTION, SCAN_START_SPEED_MPS, spec
from ..model.routh import cos_table
from ..model.stability import DiagnosticLevel, StabilityClass, finish, prepare
from ..model.truck import TruckDescription, VehicleParams
from ..model.uncertainty import UncertaintySet
from .batches import (GRADE_INPUT, PAYLOAD_INPUT, SAMPLE_AGE_S, SAMPLE_RATE, SAMPLE_VALUE, SPEED_INPUT, CycleContext,
                      CycleKind, DecisionColumns, Decisions, Evaluation, EvaluationFailure, InputReadings,
                      MonitorCounters, SplitEvaluation, StatusFacts)
from .channels import INPUTS as INPUT_CHANNELS
from .estimator import (COUNT_FIELDS, SAMPLE_FIELDS, SPEED, InputFilter, feed_and_sample, make_filter,
                        run_filters)
from .hysteresis import Hysteresis
from .result import CycleResult
from .settings import (BACKWARD_JUMP_S, MAX_ACCEL_MPS2, REJECT_WINDOW_S, STANDSTILL_ENTER_MPS, STANDSTILL_EXIT_MPS,
                       MonitorSettings)
from .status import ModeLabeller, infeasible_text, no_verdict_text, verdict_text

__all__ = ["Monitor", "ROBUST_ITERS", "EVAL_CHUNK"]


_REQUIRED = np.array([ch.required for ch in INPUT_CHANNELS])  # per input, in filter order
_STALE, _STANDSTILL, _EVAL = int(CycleKind.STALE), int(CycleKind.STANDSTILL), int(CycleKind.EVALUATE)
_CLASSES = tuple(StabilityClass)
_INVALID, _BELOW_MIN, _POWER = (int(Feasibility.INVALID_INPUT), int(Feasibility.BELOW_MIN_SPEED),
                                int(Feasibility.POWER_LIMIT))
_NO_VERDICT_LEVEL = {_STALE: DiagnosticLevel.STALE, _STANDSTILL: DiagnosticLevel.OK}  # else ERROR (eigen-solve)
_KF_COLUMN, _KR_COLUMN = VP_INDEX["k_front_n_per_m"], VP_INDEX["k_rear_n_per_m"]  # vehicle rows' tyre springs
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
        # each input's filter model from its channel; the payload's upper bound from the truck's capacity
        hi = {"payload": MAX_PAYLOAD_FRACTION * max(truck.payload_capacity_kg, 1.0)}
        self.filters: dict[str, InputFilter] = {ch.name: make_filter(ch.filter, backend, hi=hi.get(ch.name))
                                                for ch in INPUT_CHANNELS}
        self.hysteresis = Hysteresis(settings.enter_cycles, settings.exit_cycles, settings.hysteresis)
        self.clock_resets = 0
        self.eigen_failures = 0
        self.cycles = 0
        self._last_now: float | None = None
        self.standstill = False
        self._count_ring: tuple[np.ndarray, np.ndarray] | None = None  # (time, counters) of recent cycles
        self._labeller = ModeLabeller(truck)
        self._pivot = np.full(1, -1, dtype=np.int64)  # robust set's least-damped member, cycle to cycle
        self._build_uncertainty()
        self._fix_inputs()
        self._facts = self._status_facts()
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
        self._fix_inputs()
        self._facts = self._status_facts()

    def _fix_inputs(self) -> None:
        """The inputs fixed by a parameter (``input.<name>_source: fixed``): (index, SI value) each."""
        params = self.settings.as_params()
        self._fixed = tuple((i, v) for i, ch in enumerate(INPUT_CHANNELS)
                            if (v := ch.fixed_si(params)) is not None)

    @property
    def fixed_inputs(self) -> frozenset[str]:
        """Names of the inputs fixed by a parameter: the node does not subscribe them, the replay does not read them."""
        return frozenset(INPUT_CHANNELS[i].name for i, _ in self._fixed)

    def _status_facts(self) -> StatusFacts:
        """What the wording quotes: the settings, the rated power, the safe-speed scan's first speed, the fixed inputs."""
        params = self.settings.as_params()
        fixed = {}
        for i, _ in self._fixed:
            ch = INPUT_CHANNELS[i]
            fixed[ch.name] = (f"fixed at {params[ch.fixed_param]:g} {spec(ch.fixed_param).unit} ({ch.fixed_param}; "
                              f"{ch.source_param}: fixed)")
        return StatusFacts(self.settings, self.truck.power_max_w, float(self._scan[0]), fixed)

    def _build_uncertainty(self) -> None:
        """The robust-margin set (``model.uncertainty.UncertaintySet``: levels^5 combinations of multipliers
        of front and rear tyre stiffness, tyre damping, I_yy and CG height), its kernel scratch, and the
        safe-speed scan."""
        s = self.settings
        self._uncertainty = UncertaintySet.build(s.uncertainty_fraction, s.uncertainty_levels)
        n = self._uncertainty.size
        self._scratch = (np.empty(n, np.int8), np.empty(n, np.bool_))
        self._pivot = np.full(1, -1, dtype=np.int64)
        # from the reference study's lowest speed, 8 km/h (docs/model.md §5, §7.8), to the top speed
        self._scan = np.linspace(min(SCAN_START_SPEED_MPS, s.top_speed_mps), s.top_speed_mps, s.safe_speed_steps)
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
        """A whole recording: message k (input ``channels.INPUT_NAMES[which[k]]``, in receive order) is fed before tick c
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
        readings = self._input_readings(now, smp, have, counts)  # windowed counters too, in cycle order
        todo = np.flatnonzero(d.kind == _EVAL)
        chunk_of, row_of = [-1] * now.size, [0] * now.size
        chunks = []
        for start in range(0, todo.size, EVAL_CHUNK):
            idx = todo[start:start + EVAL_CHUNK]
            chunks.append(self._evaluate(d.speed_mps[idx], d.accel_mps2[idx], d.grade_rad[idx], d.payload_kg[idx]))
            for k, c in enumerate(idx.tolist()):
                chunk_of[c], row_of[c] = len(chunks) - 1, k
            if progress:
                progress(min(start + EVAL_CHUNK, todo.size), todo.size)
        cols = d.columns()
        return [self._conclude(readings, cols, c, chunks[chunk_of[c]] if chunk_of[c] >= 0 else None, row_of[c])
                for c in range(now.size)]

    def _decide(self, now: np.ndarray, smp: np.ndarray, have: np.ndarray) -> Decisions:
        """Fresh inputs -> the operating point to evaluate, or why there is none (STALE, standstill),
        for a batch of cycles in time order."""
        s = self.settings
        for i, value in self._fixed:  # a fixed input is always fresh, at its value, not changing
            smp[:, i, :] = (value, 0.0, 0.0, 0.0, 0.0)
            have[:, i] = True
        self.cycles += now.size
        # a cycle needs a fresh sample of every required input (channels.InputChannel.required)
        fresh = np.all((have & (smp[..., SAMPLE_AGE_S] <= s.input_timeout_s)) | ~_REQUIRED, axis=1)
        speed = np.where(fresh, smp[:, SPEED_INPUT, SAMPLE_VALUE], math.nan)
        accel = np.where(fresh, smp[:, SPEED_INPUT, SAMPLE_RATE] if s.use_acceleration else 0.0, math.nan)
        clipped = np.abs(accel) > MAX_ACCEL_MPS2
        accel = np.clip(accel, -MAX_ACCEL_MPS2, MAX_ACCEL_MPS2)
        grade = np.where(fresh, smp[:, GRADE_INPUT, SAMPLE_VALUE], math.nan)
        payload = np.minimum(np.maximum(np.where(fresh, smp[:, PAYLOAD_INPUT, SAMPLE_VALUE], math.nan), 0.0),
                             MAX_PAYLOAD_FRACTION * self.truck.payload_capacity_kg)
        kind = np.where(fresh, _EVAL, _STALE)
        still = self.standstill  # the standstill band moves only with fresh speeds, in time order
        for c, (v, ok) in enumerate(zip(speed.tolist(), fresh.tolist())):
            if ok:
                still = v < (STANDSTILL_EXIT_MPS if still else STANDSTILL_ENTER_MPS)
                if still and math.isfinite(v):
                    kind[c] = _STANDSTILL
        self.standstill = still
        return Decisions(now, kind, speed, accel, grade, payload, clipped)

    def _input_readings(self, now: np.ndarray, smp: np.ndarray, have: np.ndarray,
                        counts: np.ndarray) -> InputReadings:
        """The batch's readings, with how much each counter grew per cycle over the last REJECT_WINDOW_S
        ("recent") and the last input timeout ("arriving") of clock time: against the latest earlier cycle
        at or before that time, from a ring of (time, counters) kept in cycle order -- so cycle by cycle
        (``step``) and a whole bag at once (``run_offline``) give the same numbers. A clock going back
        starts the windows afresh there."""
        ring = self._count_ring
        if ring is None:
            ring = (np.full(1, -math.inf), np.zeros((1,) + counts.shape[1:], dtype=counts.dtype))
        elif now.size and now[0] < ring[0][-1]:  # the clock went back: count from the counters as they were then
            ring = (np.full(1, -math.inf), ring[1][-1:].copy())
        all_t, all_c = np.concatenate([ring[0], now]), np.concatenate([ring[1], counts])
        grown = []
        for span in (REJECT_WINDOW_S, self.settings.input_timeout_s):
            j = np.searchsorted(all_t, now - span, side="right") - 1  # >= 0: the ring starts at -inf
            grown.append(counts - all_c[j])
        keep = max(REJECT_WINDOW_S, self.settings.input_timeout_s)
        k = int(np.searchsorted(all_t, all_t[-1] - keep, side="right")) - 1
        self._count_ring = (all_t[k:], all_c[k:])
        return InputReadings(smp, have, counts, recent=grown[0], arriving=grown[1])

    def _evaluate(self, speed: np.ndarray, accel: np.ndarray, grade: np.ndarray,
                  payload: np.ndarray) -> Evaluation | EvaluationFailure | SplitEvaluation:
        """The model for a batch of cycles: one core pass (operating point, matrices, eigenvalues:
        ``stability.prepare/finish``), then the compiled safe-speed scan and robust margin. The truck at each
        cycle's operating point (``at_operating_point``: a load-table truck's tyre stiffness at the static
        loads, docs/model.md §11). Loads do not depend on speed, so the robust members (which scale the row's
        k) reuse it; the scan's steady speeds (a_x = 0) load the tyres as the cycle does only when a_x = 0,
        so a load-table truck's scan is redone where a_x != 0 on its steady-state rows."""
        n = speed.size
        truck = self.truck
        vp = truck.at_operating_point(payload, grade, accel)
        try:
            batch = prepare(vp, speed, grade, accel, self.settings.model_options)
            v = finish(batch)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            if n == 1:
                return EvaluationFailure(exc)
            # find the failing cycle(s)
            return SplitEvaluation([self._evaluate(speed[r:r + 1], accel[r:r + 1], grade[r:r + 1], payload[r:r + 1])
                                    for r in range(n)])
        s = self.settings
        feasible = v.stability_class != StabilityClass.INFEASIBLE
        vrows = vehicle_rows(vp, n)
        first_unclear = np.empty(n, dtype=np.int64)
        worst = np.empty(n)
        growing = np.zeros(n, dtype=np.bool_)
        u = self._uncertainty
        cycle_margins(vrows, grade, accel, speed, feasible, self._scan, self._cos_k, u.levels, u.inner, s.full_pitch,
                      s.speed_kind == "wheel", ROBUST_ITERS, self._pivot, first_unclear, worst, growing, *self._scratch)
        redo = np.flatnonzero(feasible & (accel != 0.0)) if truck.tyre_stiffness_rules is not None else ()
        if len(redo):
            level = truck.at_operating_point(payload, grade, 0.0)
            steady = vrows.copy()  # the cycle's rows with the tyre springs at a_x = 0
            steady[:, _KF_COLUMN] = np.broadcast_to(level.k_front_n_per_m, (n,))
            steady[:, _KR_COLUMN] = np.broadcast_to(level.k_rear_n_per_m, (n,))
            clear = np.empty(self._scan.size, dtype=np.bool_)
            for r in redo:
                safe_scan(steady[r], grade[r], self._scan, s.full_pitch, s.speed_kind == "wheel", self._cos_k, clear)
                first_unclear[r] = clear.size if clear.all() else int(np.argmin(clear))  # the first not clear
        robust = worst - s.zeta_sm
        for r in np.flatnonzero(growing):
            robust[r] = self._growing_margin(vrows[r], vp, r, speed[r], accel[r], grade[r])
        idx = np.clip(first_unclear - 1, 0, len(self._scan) - 1)
        max_safe = np.where(first_unclear > 0, self._scan[idx], math.nan)
        return Evaluation(v, batch.A, vp, margin=v.margin.tolist(), robust_margin=robust.tolist(),
                          zeta_min=v.zeta_min.tolist(), frequency_hz=v.frequency_hz.tolist(),
                          growth_rate_per_s=v.growth_rate_per_s.tolist(), max_safe_speed_mps=max_safe.tolist(),
                          stability_class=v.stability_class.tolist(), flags=v.flags.tolist())

    def _growing_margin(self, vrow, vp: VehicleParams, r: int, speed, accel, grade) -> float:
        """Growing members of the robust set cannot be ranked by the Hurwitz test: their margins come
        from their eigenvalues (the core), and are below every non-growing member's."""
        code, growing = (np.empty_like(x) for x in self._scratch)
        robust_worst_zeta(vrow, grade, accel, speed, self._uncertainty.levels, self._uncertainty.inner,
                          self.settings.full_pitch,
                          self.settings.speed_kind == "wheel", -1, 0, code, growing)
        one = VehicleParams(**{name: np.asarray(getattr(vp, name))[..., r] if np.ndim(getattr(vp, name)) else
                               getattr(vp, name) for name in VehicleParams.__dataclass_fields__})
        members = self._uncertainty.apply(one, growing)
        return float(np.nanmin(finish(prepare(members, speed, grade, accel, self.settings.model_options)).margin))

    def _conclude(self, readings: InputReadings, cols: DecisionColumns, c: int,
                  ev: Evaluation | EvaluationFailure | SplitEvaluation | None, k: int) -> CycleResult:
        """Hysteresis and cycle c's result (its text is built on first use, by ``status``); ``ev`` is the
        evaluation of c's chunk (None unless c was evaluated), c its row ``k``."""
        now, kind, speed, accel, grade, payload = (cols.now_s[c], cols.kind[c], cols.speed_mps[c], cols.accel_mps2[c],
                                                   cols.grade_rad[c], cols.payload_kg[c])
        nan = math.nan
        if type(ev) is SplitEvaluation:
            ev, k = ev.parts[k], 0
        if kind != _EVAL or type(ev) is EvaluationFailure:
            cls = StabilityClass.STALE if kind == _STALE else StabilityClass.INFEASIBLE
            if kind == _EVAL:
                self.eigen_failures += 1
            if kind == _STANDSTILL:
                self.hysteresis.reset()  # no warning carries across a standstill (a stop, a dump)
            self.hysteresis.step(cls, nan)
            level = _NO_VERDICT_LEVEL.get(kind, DiagnosticLevel.ERROR)
            ctx = CycleContext(self._facts, readings, cols, c, self._counters(), ev)
            return CycleResult(now, cls, cls, nan, nan, nan, nan, nan, nan, level, speed, accel, grade, payload,
                               no_verdict_text, None, ctx)
        raw = _CLASSES[ev.stability_class[k]]
        flags = ev.flags[k]  # Feasibility bits as an int (an IntFlag is built only for text)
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
            ctx = CycleContext(self._facts, readings, cols, c, self._counters(), ev, k)
            return CycleResult(now, raw, raw, nan, nan, nan, nan, nan, nan, level, speed, accel, grade, payload,
                               infeasible_text, None, ctx)
        margin = ev.margin[k]
        verdict = self.hysteresis.step(raw, margin)
        level = self.hysteresis.level(verdict)
        if flags & _POWER and level < DiagnosticLevel.WARN:
            level = DiagnosticLevel.WARN
        counters = self._counters()
        return CycleResult(now, verdict, raw, margin, ev.robust_margin[k], ev.zeta_min[k], ev.frequency_hz[k],
                           ev.growth_rate_per_s[k], ev.max_safe_speed_mps[k], level, speed, accel, grade, payload,
                           verdict_text, self._labeller, CycleContext(self._facts, readings, cols, c, counters, ev, k),
                           alarm=counters.warning_active)

    def _counters(self) -> MonitorCounters:
        return MonitorCounters(self.clock_resets, self.eigen_failures, self.hysteresis.active)
