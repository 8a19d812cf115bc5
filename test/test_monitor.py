"""The ROS-free monitor core: verdicts from the core, hysteresis, staleness, advisory outputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hop_monitor.monitor import Hysteresis, Monitor, MonitorSettings
from hop_monitor.model.operating_point import grade_percent_to_rad
from hop_monitor.model.stability import DiagnosticLevel, StabilityClass as SC, evaluate
from hop_monitor.model.truck import load_truck

DT = 0.05
UNSTABLE_TRUCK = {"truck.tyre_damping_front_n_s_per_m": 5000.0, "truck.tyre_damping_rear_n_s_per_m": 5000.0,
                  "truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
                  "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}
# front much stiffer than rear: loaded on +16 % the margin is clear at low speed and in the band at speed
DRIVING_TRUCK = {"truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 2.25e6}


def make(overrides=None, **settings):
    truck, params = load_truck(None, overrides or {})
    return Monitor(truck, MonitorSettings(**{**MonitorSettings.from_params(params).__dict__, **settings}))


def drive(m: Monitor, seconds: float, speed, grade_pct, payload_t, t0: float = 0.0, skip=()):
    """Constant (or callable of t) inputs at 20 Hz, one cycle per sample; returns the results."""
    out = []
    for k in range(int(round(seconds / DT))):
        t = t0 + k * DT
        vals = {"speed": speed, "grade": grade_pct, "payload": payload_t}
        vals = {n: (v(t) if callable(v) else v) for n, v in vals.items()}
        if "speed" not in skip:
            m.feed("speed", t, vals["speed"], t)
        if "grade" not in skip:
            m.feed("grade", t, float(grade_percent_to_rad(vals["grade"])), t)
        if "payload" not in skip:
            m.feed("payload", t, vals["payload"] * 1000.0, t)
        out.append(m.step(t))
    return out


@pytest.mark.parametrize("overrides,speed,grade,payload,expected", [
    (None, 12.0, 0.0, 0.0, SC.STABLE),
    (None, 11.1, -10.0, 227.0, SC.POTENTIALLY_UNSTABLE),
    (UNSTABLE_TRUCK, 15.6, -16.0, 227.0, SC.UNSTABLE),
])
def test_verdict_and_margin_are_the_cores(overrides, speed, grade, payload, expected):
    m = make(overrides)
    r = drive(m, 2.0, speed, grade, payload)[-1]
    v = evaluate(m.truck.at_payload(payload * 1000), speed, grade_percent_to_rad(grade), 0.0,
                 m.settings.model_options)
    assert r.verdict == expected and r.raw_class == SC(int(v.stability_class))
    assert_allclose(r.margin, float(v.margin), rtol=1e-9)
    assert_allclose(r.frequency_hz, float(v.frequency_hz), rtol=1e-9)
    assert r.level == {SC.STABLE: DiagnosticLevel.OK, SC.POTENTIALLY_UNSTABLE: DiagnosticLevel.WARN,
                       SC.UNSTABLE: DiagnosticLevel.ERROR}[expected]


def test_robust_margin_is_worst_case_of_the_243_set():
    m = make()
    r = drive(m, 1.0, 11.1, -10.0, 227.0)[-1]
    u = m._uncertainty.members
    members = np.stack([u.k_front, u.k_rear, u.damping, u.iyy, u.cg_height], axis=1)
    assert members.shape == (243, 5)
    truck = m.truck
    vp = truck.at_payload(227e3)
    worst = math.inf
    for f in members:  # plain loop over the set, one case at a time
        case = vp.replace(k_front_n_per_m=vp.k_front_n_per_m * f[0], k_rear_n_per_m=vp.k_rear_n_per_m * f[1],
                          c_front_n_s_per_m=vp.c_front_n_s_per_m * f[2], c_rear_n_s_per_m=vp.c_rear_n_s_per_m * f[2],
                          iyy_kg_m2=vp.iyy_kg_m2 * f[3], h_m=vp.h_m * f[4])
        worst = min(worst, float(evaluate(case, 11.1, grade_percent_to_rad(-10.0), 0.0, m.settings.model_options).margin))
    # worst zeta by bisection on the Hurwitz test (to 2^-28) vs one-by-one eigenvalues
    assert r.robust_margin == pytest.approx(worst, abs=1e-8)
    assert r.robust_margin < r.margin


def test_robust_margin_with_growing_members_uses_their_eigenvalues():
    m = make(UNSTABLE_TRUCK)
    r = drive(m, 1.0, 15.6, -16.0, 227.0)[-1]
    assert r.raw_class == SC.UNSTABLE and r.robust_margin <= r.margin < -0.05


def test_max_safe_speed_marks_the_band_edge():
    m = make(DRIVING_TRUCK)
    speeds = np.linspace(2.2, 15.64, 200)
    opts = m.settings.model_options
    r = drive(m, 1.0, 8.0, 16.0, 227.0)[-1]
    v = evaluate(m.truck.at_payload(227e3), speeds, grade_percent_to_rad(16.0), 0.0, opts)
    clear = v.margin > 0
    assert clear[0] and not clear.all(), "test point must straddle the band"
    edge = speeds[np.argmin(clear) - 1]
    assert r.max_safe_speed_mps == pytest.approx(edge, abs=0.11)  # 128-speed scan: 0.106 m/s steps
    # and the advisory is really clear just below it, in the band just above it
    at, above = evaluate(m.truck.at_payload(227e3), [r.max_safe_speed_mps, r.max_safe_speed_mps + 0.11],
                         grade_percent_to_rad(16.0), 0.0, opts).margin
    assert at > 0 >= above


def test_loaded_reference_truck_warns_as_inherent_and_driving_warns_differently():
    inherent = drive(make(), 2.0, 11.1, -10.0, 227.0)[-1]
    assert inherent.verdict == SC.POTENTIALLY_UNSTABLE
    m0 = inherent.modes[0]
    assert m0.label == "bounce" and m0.passive_zeta < 0.05
    assert "inherent" in inherent.message and "bounce mode" in inherent.message and "passive" in inherent.message
    driving = drive(make(DRIVING_TRUCK), 2.0, 15.6, 16.0, 227.0)[-1]
    assert driving.verdict == SC.POTENTIALLY_UNSTABLE
    assert driving.modes[0].zeta < 0.05 and math.isfinite(driving.max_safe_speed_mps)
    assert "driving-induced: slow to <=" in driving.message and "inherent" not in driving.message
    assert f"passive {driving.modes[0].passive_zeta:.3f}" in driving.message


def test_modes_are_labelled_and_match_passive_frequencies():
    r = drive(make(), 1.0, 8.0, 0.0, 0.0)[-1]
    assert sorted(m.label for m in r.modes) == ["bounce", "pitch"]
    truck = make().truck
    bounce = next(m for m in r.modes if m.label == "bounce")
    k = 2 * truck.tyre_stiffness_front_n_per_m + 4 * truck.tyre_stiffness_rear_n_per_m
    assert bounce.frequency_hz == pytest.approx(math.sqrt(k / truck.mass_empty_kg) / (2 * math.pi), rel=0.15)
    assert all(m.zeta == pytest.approx(-m.sigma_per_s / math.hypot(m.sigma_per_s, m.omega_rad_s)) for m in r.modes)


def test_hysteresis_enter_exit_and_unstable_at_once():
    """The verdict enters the band on the first cycle in it (never STABLE at margin <= 0); the
    alarm (level) is what needs enter_cycles; leaving needs exit_cycles above the band."""
    h = Hysteresis(enter_cycles=3, exit_cycles=4, hysteresis=0.01)
    seq = [(v := h.step(SC.POTENTIALLY_UNSTABLE, -0.01), h.level(v)) for _ in range(3)]
    assert seq == [(SC.POTENTIALLY_UNSTABLE, DiagnosticLevel.OK)] * 2 + [(SC.POTENTIALLY_UNSTABLE, DiagnosticLevel.WARN)]
    assert [h.step(SC.STABLE, 0.005) for _ in range(6)] == [SC.POTENTIALLY_UNSTABLE] * 6  # inside the band
    assert h.level(SC.POTENTIALLY_UNSTABLE) == DiagnosticLevel.WARN
    assert [h.step(SC.STABLE, 0.02) for _ in range(4)] == [SC.POTENTIALLY_UNSTABLE] * 3 + [SC.STABLE]
    assert not h.active
    h.reset()
    assert h.step(SC.UNSTABLE, -0.06) == SC.UNSTABLE  # at once
    assert h.level(SC.UNSTABLE) == DiagnosticLevel.ERROR
    assert [h.step(SC.POTENTIALLY_UNSTABLE, -0.04) for _ in range(4)] == [SC.UNSTABLE] * 3 + [SC.POTENTIALLY_UNSTABLE]


def test_a_blip_into_the_band_is_reported_but_raises_no_alarm():
    h = Hysteresis(enter_cycles=3, exit_cycles=4, hysteresis=0.01)
    assert h.step(SC.STABLE, 0.03) == SC.STABLE
    out = [h.step(SC.POTENTIALLY_UNSTABLE, -0.0003)] + [h.step(SC.STABLE, 0.03) for _ in range(5)]
    assert out == [SC.POTENTIALLY_UNSTABLE] * 4 + [SC.STABLE] * 2
    assert not h.active  # one cycle in the band: the truth is shown, no warning raised


def test_no_warning_carries_across_a_standstill():
    """A warning raised before a stop (loading, dumping) does not survive it: after the stop a raw
    STABLE cycle is STABLE, not the old WARN (replay of haul_cycle showed WARN at margin +0.0034)."""
    m = make()
    drive(m, 3.0, 12.0, -10.0, 227.0)  # loaded descent: the inherent warning
    assert m.hysteresis.active
    drive(m, 3.0, 0.0, -10.0, 227.0, t0=3.0)  # stop
    assert not m.hysteresis.active and not m.hysteresis.in_band
    empty = drive(m, 2.0, 12.0, 0.0, 0.0, t0=6.0)  # empty, level road: clear
    # until the payload filter sees the dump the truck is still "loaded": the band may re-enter then,
    # but only from a cycle of its own in the band after the stop, never carried over from before it
    first_in_band = next((k for k, r in enumerate(empty) if r.raw_class != SC.STABLE), len(empty))
    assert all(r.verdict == SC.STABLE and not r.alarm for r in empty[:first_in_band])
    assert empty[-1].verdict == SC.STABLE and empty[-1].level == DiagnosticLevel.OK


def test_never_advises_slowing_to_a_speed_above_the_current_one():
    """At 3.6 km/h leaving a standstill (below the 8 km/h scan start) or when steady driving would
    clear the band, the message does not say 'slow to <= X km/h' with X above the truck's speed."""
    import re

    m = make()
    out = drive(m, 2.0, 1.2, -16.0, 227.0) + drive(m, 3.0, lambda t: 1.2 + 2.0 * t, -16.0, 227.0, t0=2.0)
    for r in out:
        if r.verdict in (SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE):
            hit = re.search(r"slow to <= (\d+) km/h", r.message)
            if hit:
                assert float(hit.group(1)) < r.speed_mps * 3.6, r.message


def test_dithering_at_threshold_does_not_flap():
    rng = np.random.default_rng(5)
    h = Hysteresis(enter_cycles=3, exit_cycles=10, hysteresis=0.01)
    out = []
    for _ in range(2000):
        margin = rng.uniform(-0.004, 0.004)  # dithering at the threshold, never >= hysteresis
        out.append(h.step(SC.POTENTIALLY_UNSTABLE if margin <= 0 else SC.STABLE, margin))
    changes = sum(a != b for a, b in zip(out, out[1:]))
    assert changes == 1  # enters once, never clears inside the band


def test_stale_input_gives_stale_and_nan_then_recovers():
    m = make(input_timeout_s=1.0)
    drive(m, 2.0, 12.0, 0.0, 0.0)
    results = drive(m, 2.0, 12.0, 0.0, 0.0, t0=2.0, skip=("grade",))
    stale_at = next(k for k, r in enumerate(results) if r.verdict == SC.STALE)
    assert stale_at * DT <= 1.0 + DT + 1e-9  # within timeout + one cycle
    r = results[-1]
    assert r.level == DiagnosticLevel.STALE and math.isnan(r.margin) and math.isnan(r.robust_margin)
    assert "grade" in r.message
    back = drive(m, 0.5, 12.0, 0.0, 0.0, t0=4.0)
    assert back[-1].verdict == SC.STABLE and math.isfinite(back[-1].margin)


def test_never_received_is_stale():
    m = make()
    m.feed("speed", 0.0, 10.0, 0.0)
    r = m.step(0.05)
    assert r.verdict == SC.STALE and "never received" in r.message


def test_bad_inputs_rejected_counted_and_margin_unaffected():
    clean = drive(make(), 2.0, 11.0, -5.0, 100.0)[-1]
    m = make()
    drive(m, 1.0, 11.0, -5.0, 100.0)
    for k, bad in enumerate([math.nan, math.inf, -500.0]):
        t = 1.0 + 0.01 + 0.001 * k
        assert m.feed("payload", t, bad * 1000.0 if math.isfinite(bad) else bad, t) in ("non_finite", "out_of_range")
    r = drive(m, 1.0, 11.0, -5.0, 100.0, t0=1.0)[-1]
    assert r.margin == pytest.approx(clean.margin, abs=1e-12)
    counts = m.rejected_counts()
    assert counts["payload.non_finite"] == 2 and counts["payload.out_of_range"] == 1
    assert r.values["payload_rejected"] == "3"
    payload_status = next(s for s in r.inputs if s.name == "payload")
    assert payload_status.values["rejected_non_finite"] == "2" and payload_status.values["rejected_out_of_range"] == "1"


def test_future_stamp_rejected():
    m = make()
    assert m.feed("speed", 10.0, 5.0, now_s=1.0) == "future_stamp"
    assert m.rejected_counts()["speed.future_stamp"] == 1


def test_backward_clock_jump_resets_filters_and_hysteresis():
    m = make()
    drive(m, 3.0, 11.1, -10.0, 227.0, t0=100.0)
    assert m.hysteresis.active
    r = m.step(50.0)  # looped bag: time went back 53 s
    assert m.clock_resets == 1 and not m.hysteresis.active
    assert r.verdict == SC.STALE  # filters forgot everything; old data is not reused


def test_standstill_does_not_flap_with_noisy_speed():
    rng = np.random.default_rng(2)
    m = make()
    res = drive(m, 10.0, lambda t: max(0.0, 0.45 + rng.normal(0, 0.1)), 0.0, 0.0)
    assert {r.verdict for r in res[20:]} == {SC.INFEASIBLE}
    assert all(r.level == DiagnosticLevel.OK and "standstill" in r.message for r in res[20:])


def test_power_over_rating_is_advisory_warn():
    r = drive(make(), 2.0, 10.0, 14.0, 227.0)[-1]  # loaded, 36 km/h up 14 %: far over 1.864 MW
    assert r.verdict != SC.INFEASIBLE and math.isfinite(r.margin)
    assert r.level >= DiagnosticLevel.WARN and "exceeds the rated" in r.message


def test_wheel_lift_is_infeasible_with_nan_margin():
    m = make({"truck.h_empty_m": 12.0, "truck.h_full_m": 12.0})
    r = drive(m, 2.0, 3.0, 55.0, 0.0)[-1]
    assert r.verdict == SC.INFEASIBLE and math.isnan(r.margin) and "wheel lift" in r.message
    assert r.level == DiagnosticLevel.WARN


def test_live_setting_change_applies():
    m = make()
    before = drive(m, 1.0, 11.1, -10.0, 227.0)[-1].margin
    m.update_settings(zeta_sm=0.02)
    after = drive(m, 0.2, 11.1, -10.0, 227.0, t0=1.0)[-1].margin
    assert after == pytest.approx(before + 0.03, abs=1e-6)


def test_implausible_acceleration_is_clipped_and_reported():
    m = make()
    # a speed sensor that jumps 3 m/s per 50 ms for a while: the filter's rate runs away
    res = drive(m, 0.5, lambda t: 5.0 + 20.0 * t, 0.0, 0.0)  # 20 m/s^2: no haul truck does that
    r = res[-1]
    assert r.values.get("accel_clipped") == "true" and "clipped" in r.message
    assert abs(float(r.values["accel_mps2"])) <= 5.0


def test_wheel_based_speed_input_is_evaluated_as_one():
    """input.speed_kind: wheel -- the monitor's margin is the core's at that wheel-based speed (ground speed
    V0 (1 - s)), and differs from reading the same number as a ground speed."""
    truck, params = load_truck(None, {"input.speed_kind": "wheel"})
    m = Monitor(truck, MonitorSettings.from_params(params))
    assert m.settings.speed_kind == "wheel" and m.settings.model_options.speed_kind == "wheel"
    r = drive(m, 2.0, 11.1, -10.0, 227.0)[-1]
    opts = m.settings.model_options
    v = evaluate(truck.at_payload(227e3), 11.1, grade_percent_to_rad(-10.0), 0.0, opts)
    assert_allclose(r.margin, float(v.margin), rtol=1e-9)
    g = drive(make(), 2.0, 11.1, -10.0, 227.0)[-1]
    assert abs(g.margin - r.margin) > 1e-6


def test_modes_of_a_batch_with_non_finite_rows_are_still_labelled():
    """A grade read in the wrong unit (percent values as radians) puts some cycles of an evaluation batch
    beyond the model (non-finite state matrices): the other cycles' modes are still labelled, and asking
    for them never raises (it did: one eigen-solve over the whole batch met the NaN rows)."""
    from pathlib import Path

    from hop_monitor.bags import replay, summarize

    bag = Path(__file__).resolve().parents[1] / "bags" / "synth" / "sensor_dropout"
    res = replay(bag, overrides={"input.grade_unit": "radians"})
    summary = summarize(res)  # builds every reported cycle's text and modes
    verdicts = [r for r in res.results if r.verdict in (SC.STABLE, SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE)]
    assert verdicts and summary
    assert all(r.modes and math.isfinite(r.modes[0].zeta) for r in verdicts)
