"""Property tests on the ROS-free core: any float in, a finite verdict or an explicit reason out."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hop_monitor.errors import ConfigError
from hop_monitor.monitor.estimator import SPEED, InputFilter
from hop_monitor.monitor import Hysteresis, Monitor, MonitorSettings
from hop_monitor.model.operating_point import Feasibility
from hop_monitor.model.params import TRUCK_PARAMS, validate_value
from hop_monitor.model.stability import ModelOptions, StabilityClass as SC, evaluate
from hop_monitor.model.truck import default_truck

ANY = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
FIELDS = ("mass_kg", "iyy_kg_m2", "a_m", "b_m", "h_m", "k_front_n_per_m", "k_rear_n_per_m", "c_front_n_s_per_m",
          "c_rear_n_s_per_m", "rho", "tyre_width_m", "power_max_w", "r_rear_m", "efficiency")
TRUCK = default_truck()
FAST = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _check_verdict(v) -> None:
    cls = SC(int(v.stability_class))
    margin = float(v.margin)
    if cls == SC.INFEASIBLE:
        assert math.isnan(margin) and int(v.flags) != 0  # explicit, with a reason
        assert Feasibility(int(v.flags)).describe() != "feasible"
    else:
        assert math.isfinite(margin)  # a verdict always comes with a number
        if cls == SC.STABLE:
            assert margin > 0
        if cls == SC.UNSTABLE:
            assert margin <= -v.zeta_sm


@FAST
@given(speed=ANY, grade=ANY, accel=ANY, payload=ANY)
def test_any_inputs_give_a_verdict_or_a_reason(speed, grade, accel, payload):
    with np.errstate(all="ignore"):  # garbage payloads may overflow in the interpolation itself
        vp = TRUCK.at_payload(payload)
        _check_verdict(evaluate(vp, speed, grade, accel, ModelOptions(power_limit_infeasible=False)))


@FAST
@given(field=st.sampled_from(FIELDS), value=ANY, speed=st.floats(0.0, 20.0), grade=st.floats(-0.3, 0.3))
def test_any_truck_field_value_gives_a_verdict_or_a_reason(field, value, speed, grade):
    vp = TRUCK.at_payload(150e3).replace(**{field: value})
    _check_verdict(evaluate(vp, speed, grade, 0.0))


@FAST
@given(name=st.sampled_from([p.name for p in TRUCK_PARAMS]), value=st.one_of(ANY, st.integers(), st.text(max_size=5),
                                                                             st.booleans(), st.none()))
def test_truck_validation_raises_only_config_errors(name, value):
    try:
        validate_value(name, value)
    except ConfigError as exc:
        assert name in str(exc)


@FAST
@given(values=st.lists(st.tuples(st.floats(0, 0.2), ANY), min_size=1, max_size=60))
def test_filters_never_raise_and_estimates_stay_finite(values):
    f = InputFilter(SPEED)
    t = 0.0
    for dt, z in values:
        t += dt
        f.update(t, z)
        s = f.sample(t)
        if s is not None:
            assert math.isfinite(s.value) and math.isfinite(s.rate) and math.isfinite(s.std)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stream=st.lists(st.tuples(st.sampled_from(["speed", "grade", "payload"]), ANY, st.floats(-0.5, 0.5)),
                       min_size=5, max_size=80))
def test_monitor_never_raises_and_never_labels_nan_stable(stream):
    m = Monitor(TRUCK, MonitorSettings())
    t = 0.0
    for name, value, jitter in stream:
        t += 0.05
        m.feed(name, t + jitter, value, t)
        r = m.step(t)
        if r.verdict == SC.STABLE:
            assert math.isfinite(r.margin)
        if r.verdict in (SC.STALE, SC.INFEASIBLE):
            assert math.isnan(r.margin) or r.verdict == SC.INFEASIBLE
        assert r.message and r.level is not None


@settings(max_examples=400, deadline=None)
@given(seq=st.lists(st.tuples(st.sampled_from([SC.STABLE, SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE, SC.STALE]),
                              st.floats(-0.1, 0.1)), min_size=1, max_size=200),
       enter=st.integers(1, 5), exit_=st.integers(1, 12), band=st.floats(0.0, 0.05))
def test_hysteresis_never_clears_a_warning_inside_the_band(seq, enter, exit_, band):
    h = Hysteresis(enter, exit_, band)
    out = []
    for raw, margin in seq:
        if raw == SC.STABLE:
            margin = abs(margin)  # a STABLE raw class has margin > 0
        elif raw == SC.POTENTIALLY_UNSTABLE:
            margin = -abs(margin)
        out.append(h.step(raw, margin))
    warned = False
    clear_run = 0
    for (raw, margin), rep in zip(seq, out):
        raw_margin = abs(margin) if raw == SC.STABLE else -abs(margin)
        if raw in (SC.STALE,):
            clear_run = 0
            continue
        clear_run = clear_run + 1 if raw_margin >= band and raw != SC.UNSTABLE else 0
        if rep in (SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE):
            warned = True
        elif rep == SC.STABLE and warned:
            assert clear_run >= exit_, "a warning cleared without exit_cycles in a row above the band"
            warned = False
        if raw == SC.UNSTABLE:
            assert rep == SC.UNSTABLE  # reported at once


@FAST
@given(payload=st.floats(0, 227e3), grade=st.floats(-0.15, 0.15), speed=st.floats(2.5, 15.0),
       kr=st.floats(1e6, 6e6), cr=st.floats(5e3, 55e3))
def test_margin_is_continuous_in_speed_away_from_limits(payload, grade, speed, kr, cr):
    vp = TRUCK.at_payload(payload).replace(k_rear_n_per_m=4 * kr, c_rear_n_s_per_m=4 * cr)
    dv = 1e-5
    v = evaluate(vp, np.array([speed, speed + dv]), grade, 0.0, ModelOptions(power_limit_infeasible=False))
    assume((v.flags == 0).all() or ((v.flags & ~np.uint8(Feasibility.POWER_LIMIT)) == 0).all())
    assume(SC.UNSTABLE not in set(v.stability_class.tolist()))  # a real root crossing 0 jumps by definition
    assert abs(v.margin[1] - v.margin[0]) < 1e-3


@settings(max_examples=400, deadline=None)
@given(seq=st.lists(st.tuples(st.sampled_from([SC.STABLE, SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE, SC.STALE,
                                               SC.INFEASIBLE]), st.floats(1e-9, 0.1)), min_size=1, max_size=200),
       enter=st.integers(1, 5), exit_=st.integers(1, 12), band=st.floats(0.0, 0.05))
def test_stable_is_never_reported_at_a_non_positive_margin(seq, enter, exit_, band):
    """The reliability promise: a STABLE verdict always has margin > 0 (the alarm is debounced, the
    truth is not), and a raised alarm always comes with a warning verdict."""
    h = Hysteresis(enter, exit_, band)
    for raw, size in seq:
        margin = size if raw == SC.STABLE else -size  # the raw class follows the sign of the margin
        rep = h.step(raw, margin)
        if rep == SC.STABLE:
            assert raw == SC.STABLE and margin > 0
        if raw in (SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE):
            assert rep == raw or rep == SC.UNSTABLE
        if h.level(rep) > 0:
            assert rep in (SC.POTENTIALLY_UNSTABLE, SC.UNSTABLE)
