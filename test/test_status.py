"""The wording on its own (monitor.status): statuses built from hand-made numbers, no Monitor running --
the way diagnostic_updater tests a task: fill the inputs, call the check, assert level and text."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hop_monitor.model.params import SCAN_START_SPEED_MPS
from hop_monitor.model.stability import DiagnosticLevel, StabilityClass as SC
from hop_monitor.monitor import (INPUT_NAMES, CycleContext, CycleKind, CycleResult, DecisionColumns,
                                 DiagnosticsThrottle, EvaluationFailure, InputReadings, Mode, MonitorCounters,
                                 MonitorSettings, StatusFacts, diagnostic_statuses, input_statuses, label_modes,
                                 no_verdict_text, status_name, verdict_message)
from hop_monitor.monitor.batches import (COUNT_ACCEPTED, COUNT_REJECTED, SAMPLE_AGE_S, SAMPLE_ARRIVAL_RATE_HZ,
                                         SAMPLE_VALUE)
from hop_monitor.monitor.estimator import COUNT_FIELDS, REJECT_REASONS, SAMPLE_FIELDS

FACTS = StatusFacts(MonitorSettings(), power_max_w=1.864e6, scan_start_mps=SCAN_START_SPEED_MPS)
NAN = math.nan


def readings(**per_input) -> InputReadings:
    """One cycle's readings; per input: have, age_s, rate_hz, accepted, rejected={reason: n} (lifetime),
    recent={...} (last 10 s), arriving={...} (last input timeout)."""
    n_in = len(INPUT_NAMES)
    smp = np.zeros((1, n_in, len(SAMPLE_FIELDS)))
    have = np.zeros((1, n_in), dtype=np.bool_)
    counts, recent, arriving = (np.zeros((1, n_in, len(COUNT_FIELDS)), dtype=np.int64) for _ in range(3))
    for name, spec in per_input.items():
        i = INPUT_NAMES.index(name)
        have[0, i] = spec.get("have", True)
        smp[0, i, SAMPLE_VALUE] = 1.0
        smp[0, i, SAMPLE_AGE_S] = spec.get("age_s", 0.05)
        smp[0, i, SAMPLE_ARRIVAL_RATE_HZ] = spec.get("rate_hz", 20.0)
        counts[0, i, COUNT_ACCEPTED] = spec.get("accepted", 100)
        recent[0, i, COUNT_ACCEPTED] = spec.get("recent_accepted", 100)
        for arr, key in ((counts, "rejected"), (recent, "recent"), (arriving, "arriving")):
            for reason, x in spec.get(key, {}).items():
                arr[0, i, COUNT_REJECTED.start + REJECT_REASONS.index(reason)] = x
    return InputReadings(smp, have, counts, recent, arriving)


def by_name(statuses):
    return {s.name: s for s in statuses}


def test_input_statuses_fresh_stale_never_received_and_many_rejected():
    r = readings(speed={}, grade={"have": False},
                 payload={"age_s": 2.5, "rejected": {"non_finite": 7}, "arriving": {"non_finite": 4}})
    st = by_name(input_statuses(r, 0, input_timeout_s=1.0))
    assert (st["speed"].level, st["speed"].message) == (DiagnosticLevel.OK, "fresh, 20.0 Hz")
    assert st["speed"].values["age_s"] == "0.05" and st["speed"].values["rate_hz"] == "20"
    assert (st["grade"].level, st["grade"].message) == (DiagnosticLevel.STALE, "never received")
    assert st["grade"].values["age_s"] == "nan"
    assert st["payload"].level == DiagnosticLevel.STALE
    assert st["payload"].message == ("stale: samples arriving but rejected (4 non_finite in the last 1 s); "
                                     "last accepted sample 2.50 s ago")
    assert st["payload"].values["rejected"] == "7" and st["payload"].values["rejected_non_finite"] == "7"
    assert st["payload"].values["rejected_last_10s"] == "0"
    # 6 outliers among 100 recent accepted samples: more than 5 %, a warning; 5 is not
    many = by_name(input_statuses(readings(speed={"recent": {"outlier": 6}}), 0, 1.0))["speed"]
    assert many.level == DiagnosticLevel.WARN and many.message == "fresh, 20.0 Hz, many rejected"
    few = by_name(input_statuses(readings(speed={"recent": {"outlier": 5}}), 0, 1.0))["speed"]
    assert few.level == DiagnosticLevel.OK


def test_stale_cycle_text_names_the_stale_inputs_and_the_counters():
    r = readings(speed={}, grade={"have": False}, payload={})
    cols = DecisionColumns([3.0], [int(CycleKind.STALE)], [NAN], [NAN], [NAN], [NAN], [False])
    ctx = CycleContext(FACTS, r, cols, 0, MonitorCounters(clock_resets=2, eigen_failures=0, warning_active=False))
    res = CycleResult(3.0, SC.STALE, SC.STALE, NAN, NAN, NAN, NAN, NAN, NAN, DiagnosticLevel.STALE,
                      text=no_verdict_text, context=ctx)
    assert res.message == "STALE: grade never received"
    assert res.values["margin"] == "nan" and res.values["raw_class"] == "STALE"
    assert res.values["clock_resets"] == "2" and res.values["warning_active"] == "false"
    assert [s.name for s in res.inputs] == list(INPUT_NAMES)
    assert res.modes == ()


def test_failed_eigen_solve_text_names_the_error():
    cols = DecisionColumns([1.0], [int(CycleKind.EVALUATE)], [10.0], [0.0], [0.0], [0.0], [False])
    ctx = CycleContext(FACTS, readings(speed={}, grade={}, payload={}), cols, 0, MonitorCounters(0, 1, False),
                       EvaluationFailure(np.linalg.LinAlgError("did not converge")))
    res = CycleResult(1.0, SC.INFEASIBLE, SC.INFEASIBLE, NAN, NAN, NAN, NAN, NAN, NAN, DiagnosticLevel.ERROR,
                      text=no_verdict_text, context=ctx)
    assert res.message == "ERROR: eigen-solve failed (LinAlgError: did not converge)"
    assert res.values["eigen_failures"] == "1"


def _result(verdict, raw, margin, speed_mps, max_safe_mps, alarm=True, growth=NAN):
    return CycleResult(0.0, verdict, raw, margin, margin, 0.05 + margin, 2.0, growth, max_safe_mps,
                       DiagnosticLevel.WARN, speed_mps, 0.0, 0.0, 227e3, alarm=alarm)


BOUNCE = Mode(-0.5, 12.0, 0.04, 1.91, 0.03, "bounce")  # the tyres alone: 0.03 < zeta_SM


@pytest.mark.parametrize("speed,max_safe,passive,expected", [
    (12.0, 8.0, 0.03, "driving-induced: slow to <= 29 km/h to clear it"),
    (12.0, 12.5, 0.03, "transient: steady driving at this speed clears it"),
    (1.0, 12.5, 0.03, "low speed (3.6 km/h, below the 8 km/h the safe-speed scan starts at)"),
    (12.0, NAN, 0.03, "inherent: the truck's own tyre damping is below zeta_SM and no speed from 8 km/h clears it"),
    (12.0, NAN, 0.09, "operating point: no speed from 8 km/h clears it at this grade and payload"),
])
def test_the_warning_says_what_causes_it(speed, max_safe, passive, expected):
    mode = Mode(BOUNCE.sigma_per_s, BOUNCE.omega_rad_s, BOUNCE.zeta, BOUNCE.frequency_hz, passive, "bounce")
    msg = verdict_message(_result(SC.POTENTIALLY_UNSTABLE, SC.POTENTIALLY_UNSTABLE, -0.01, speed, max_safe),
                          (mode,), 0, 1e6, FACTS)
    assert msg.startswith("POTENTIALLY_UNSTABLE: margin -0.010; bounce mode 1.91 Hz, zeta 0.040")
    assert expected in msg and "not yet a warning" not in msg


def test_verdict_messages_unstable_held_stable_and_power():
    from hop_monitor.model.operating_point import Feasibility

    grows = verdict_message(_result(SC.UNSTABLE, SC.UNSTABLE, -0.06, 12.0, NAN, growth=0.25), (BOUNCE,), 0, 1e6, FACTS)
    assert grows.startswith("UNSTABLE: power hop grows at 0.250 1/s; bounce mode") and grows.endswith("cut power or speed")
    held = verdict_message(_result(SC.UNSTABLE, SC.POTENTIALLY_UNSTABLE, -0.02, 12.0, NAN), (BOUNCE,), 0, 1e6, FACTS)
    assert "held: was growing within the last 10 cycles (margin now -0.020)" in held
    blip = verdict_message(_result(SC.POTENTIALLY_UNSTABLE, SC.POTENTIALLY_UNSTABLE, -0.01, 12.0, NAN, alarm=False),
                           (BOUNCE,), 0, 1e6, FACTS)
    assert blip.endswith("(not yet a warning: 3 cycles in the band raise it)")
    stable = verdict_message(_result(SC.STABLE, SC.STABLE, 0.02, 12.0, 15.0), (), int(Feasibility.POWER_LIMIT),
                             2.5e6, FACTS)
    assert stable == ("STABLE: margin +0.020; least damped no oscillatory mode; power 2.50 MW exceeds the rated "
                      "1.86 MW: check the config or the speed/grade/payload sensors")


def test_label_modes_by_eigenvector():
    """Pitch when the pitch angle x half the wheelbase moves the axles more than the bounce does."""
    vals = np.array([-1 + 10j, -1 - 10j, -2 + 8j, -3.0])
    vecs = np.zeros((4, 4), dtype=complex)
    vecs[0, 0], vecs[1, 0] = 1.0, 0.1  # bounce: z 1, theta 0.1 rad x 2.95 m = 0.295
    vecs[0, 2], vecs[1, 2] = 0.1, 0.5  # pitch: 0.5 x 2.95 > 0.1
    out = label_modes(vals, vecs, half_wheelbase_m=2.95)
    assert out == [(-2 + 8j, "pitch"), (-1 + 10j, "bounce")]  # oscillatory only, by frequency


def test_diagnostic_statuses_name_the_node_and_each_input():
    r = CycleResult(0.0, SC.STALE, SC.STALE, NAN, NAN, NAN, NAN, NAN, NAN, DiagnosticLevel.STALE,
                    text=no_verdict_text,
                    context=CycleContext(FACTS, readings(speed={}, grade={}, payload={"have": False}),
                                         DecisionColumns([0.0], [0], [NAN], [NAN], [NAN], [NAN], [False]), 0,
                                         MonitorCounters(0, 0, False)))
    out = diagnostic_statuses(r, "truck7", {"speed": "/truck7/speed"}, "/truck7/hop_monitor")
    assert [s[0] for s in out] == ["/truck7/hop_monitor: power hop", "/truck7/hop_monitor: input /truck7/speed",
                                   "/truck7/hop_monitor: input grade", "/truck7/hop_monitor: input payload"]
    assert all(s[3] == "truck7" for s in out) and out[0][2] == "STALE: payload never received"
    assert status_name("/hop_monitor", "power hop") == "/hop_monitor: power hop"


def test_diagnostics_throttle_period_and_changes():
    def at(t, level=DiagnosticLevel.OK, verdict=SC.STABLE):
        return CycleResult(t, verdict, verdict, 0.1, 0.1, 0.15, 2.0, -0.5, 15.0, level)

    th = DiagnosticsThrottle()
    assert th.due(at(0.0), 1.0) and not th.due(at(0.5), 1.0) and th.due(at(1.0), 1.0)
    assert th.due(at(1.1, DiagnosticLevel.WARN, SC.POTENTIALLY_UNSTABLE), 1.0)  # a change: at once
    assert not th.due(at(1.2, DiagnosticLevel.WARN, SC.POTENTIALLY_UNSTABLE), 1.0)
    assert th.due(at(0.2, DiagnosticLevel.WARN, SC.POTENTIALLY_UNSTABLE), 1.0)  # the clock went back


def test_the_nodes_own_stale_wording_lives_here():
    """What the node says as it stops and when sim time has no /clock: worded here, not in ros/node.py."""
    from hop_monitor.monitor import no_clock_text, stopped_message

    assert stopped_message("(node stopped by SIGINT)") == "STALE: monitor stopped (node stopped by SIGINT)"
    assert no_clock_text(12.4) == "no /clock received for 12 s (use_sim_time is true)"
