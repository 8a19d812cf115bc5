"""The onboard observed modes (monitor/observed.py): the IMU window, its faults, the hop and calibration rules,
the ~/observed_modes layout, and the replay's offline run of the same tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.truck import load_truck
from hop_monitor.monitor import (OBSERVED_FIELDS, ImuTracker, ObservedState, ObserveSettings, OutputContext,
                                 observed_status, output_channel)
from hop_monitor.observe import DEFAULT_IMU_NOISE, model_modes, passive_truck_at_zeta
from hop_monitor.sim import imu_measurement, iso8608_road, simulate, truck_model

RATE_HZ = 100.0
# the "unstable" synth scenario's truck (bags/scenarios.py): worn, lightly damped tyres, front stiffer than rear
UNSTABLE = {"truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
            "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615, "truck.tyre_damping_front_n_s_per_m": 5000.0,
            "truck.tyre_damping_rear_n_s_per_m": 5000.0}


def _imu(model, duration_s, seed, road_class="D", y0=None, lift_off=False):
    road = iso8608_road(road_class, model.speed_mps if model.speed_mps > 0 else 30 / 3.6, model.wheelbase_m,
                        duration_s, RATE_HZ, seed=seed)
    return imu_measurement(simulate(model, road, y0, lift_off=lift_off), noise=DEFAULT_IMU_NOISE, rng=seed + 1)


def _run(tracker, imu, predicted=None, every_s=2.0):
    """Feed the IMU sample by sample (the node's way), predictions every 0.5 s, an update every ``every_s``."""
    out = []
    step = int(every_s * RATE_HZ)
    for k in range(imu.t_s.size):
        tracker.feed(imu.t_s[k], imu.accel_mps2[k], imu.gyro_rad_s[k])
        if predicted is not None and k % 50 == 0:
            tracker.feed_prediction(imu.t_s[k], predicted)
        if k and k % step == 0:
            out.append(tracker.update(imu.t_s[k]))
    return out


@pytest.fixture(scope="module")
def stable():
    model = passive_truck_at_zeta(0.05)
    return model, _imu(model, 64.0, seed=3)


def test_a_stable_truck_is_observed_at_its_model_frequencies_and_agrees(stable):
    model, imu = stable
    truth = model_modes(model)
    predicted = {label: (m.frequency_hz, m.zeta) for label, m in truth.items()}
    tr = ImuTracker(ObserveSettings(calibration_hold_s=0.0))
    updates = _run(tr, imu, predicted, every_s=8.0)
    assert [u.state for u in updates[:2]] == [ObservedState.FILLING] * 2  # < 20 s of window
    last = updates[-1]
    assert last.state is ObservedState.OK and last.level_name == "OK", last.message()
    for label, m in truth.items():
        row = last.mode(label)
        assert abs(row.frequency_hz / m.frequency_hz - 1) < 0.02, (label, row.frequency_hz, m.frequency_hz)
        assert row.predicted_frequency_hz == pytest.approx(m.frequency_hz) and row.predicted_zeta == pytest.approx(m.zeta)
        assert not row.hop and not row.disagrees and row.disagreeing_s == 0.0 and row.comparison == "agrees"
    assert not last.hop_detected and not last.out_of_calibration
    assert last.message().startswith("observed bounce") and last.message().count(": agrees") == 2


def test_a_wrong_model_is_out_of_calibration_only_after_the_hold_time(stable):
    model, imu = stable
    wrong = {label: (m.frequency_hz, m.zeta + 0.15) for label, m in model_modes(model).items()}  # far too damped
    tr = ImuTracker(ObserveSettings(calibration_hold_s=20.0))
    updates = [u for u in _run(tr, imu, wrong, every_s=4.0) if u.state is ObservedState.OK]
    assert len(updates) >= 6
    for label in ("bounce", "pitch"):
        since = [u for u in updates if u.mode(label).disagrees]
        assert since and since[0] in updates[:3]  # a 20 s window may be too uncertain to tell; a longer one tells
        first = since[0].time_s
        for u in updates:
            out = u.time_s - first >= 20.0
            assert (label in u.out_of_calibration) == out, (label, u.time_s - first, u.out_of_calibration)
    assert updates[-1].level_name == "WARN" and "model out of calibration" in updates[-1].message()


def test_an_unstable_truck_is_a_hop_whatever_the_model_says():
    vp = load_truck(None, UNSTABLE)[0].at_payload(227e3)
    model = truck_model(vp, operating_point(vp, 56 / 3.6, grade_percent_to_rad(-16.0)), blocking_flags=0xF7)
    w = np.linalg.eigvals(model.state_matrix)
    assert np.max(w.real) > 0  # the model's truck is unstable here
    imu = _imu(model, 30.0, seed=5, road_class="C", lift_off=True)
    calm = {"bounce": (1.2, 0.2), "pitch": (0.9, 0.2)}  # a model that says all is well
    updates = _run(ImuTracker(ObserveSettings(min_window_s=10.0)), imu, calm, every_s=2.0)
    hops = [u for u in updates if u.hop_detected]
    assert hops, [u.message() for u in updates]
    assert hops[0].level_name == "ERROR" and hops[0].message().startswith("hop detected: ")
    name, level, message, _, values = observed_status(hops[0], "truck7", "/imu", "/hop_monitor")
    assert name == "/hop_monitor: observed modes" and int(level) == 2 and message.startswith("hop detected")


def test_bad_imu_is_counted_and_never_an_estimate():
    tr = ImuTracker(ObserveSettings())
    assert tr.update(0.0).state is ObservedState.NO_DATA
    assert tr.feed(0.0, [math.nan, 0, 9.8], [0, 0, 0]) == "non_finite"
    assert tr.feed(0.0, [0, 0, 1e4], [0, 0, 0]) == "out_of_range"
    assert tr.feed(0.0, [0, 0, 9.8], [0, 99.0, 0]) == "out_of_range"
    assert tr.feed(0.01, [0, 0, 9.8], [0, 0, 0]) is None
    assert tr.feed(0.01, [0, 0, 9.8], [0, 0, 0]) == "out_of_order"
    o = tr.update(5.0)  # the last sample is 5 s old
    assert o.state is ObservedState.STALE and o.level_name == "STALE" and all(math.isnan(m.zeta) for m in o.modes)
    assert o.counts.rejected == {"non_finite": 1, "out_of_range": 2, "out_of_order": 1} and o.counts.accepted == 1
    assert o.values()["imu_rejected_out_of_range"] == "2"
    slow = ImuTracker(ObserveSettings())
    for k in range(30 * 20):  # 20 Hz: too slow for the modal identification
        slow.feed(k / 20, [0, 0, 9.8 + 0.01 * math.sin(k)], [0, 0.001 * math.cos(k), 0])
    assert slow.update(30.0).state is ObservedState.SLOW


def test_feed_many_is_feed_one_by_one():
    """The replay's vectorised feed keeps exactly what the node's per-message feed keeps: rejects, gaps, window."""
    rng = np.random.default_rng(0)
    n = 3000
    t = np.cumsum(np.full(n, 0.01))
    t[1000:] += 1.0  # a gap: the window restarts
    t[1500] = t[1499]  # a repeated stamp
    t[1700] = t[1600]  # one out of order
    a = rng.normal(0, 0.3, (n, 3)) + [0, 0, 9.81]
    w = rng.normal(0, 0.01, (n, 3))
    a[200, 1] = math.nan
    w[300, 2] = 50.0
    a[400, 0] = math.inf
    settings = ObserveSettings(mount_rotation_xyzw=(0.0, 0.0843, 0.0, 0.9964))  # pitched mount
    one, many = ImuTracker(settings), ImuTracker(settings)
    for k in range(n):
        one.feed(t[k], a[k], w[k])
    for lo, hi in ((0, 700), (700, 1001), (1001, 1650), (1650, n)):
        many.feed_many(t[lo:hi], a[lo:hi], w[lo:hi])
    assert one.counts == many.counts and one.counts.gaps == 1
    assert one.counts.rejected == {"non_finite": 2, "out_of_range": 1, "out_of_order": 2}
    assert list(one._t) == list(many._t) and np.array_equal(np.array(one._y), np.array(many._y))


def test_observed_modes_layout_is_labelled(stable):
    model, imu = stable
    tr = ImuTracker(ObserveSettings())
    o = _run(tr, imu, every_s=30.0)[-1]
    value = output_channel("observed_modes").value(o, OutputContext("/hop_monitor", "t", {}))
    (outer, n, stride), (inner, w, _) = value.dims
    assert outer == "mode" and n == 2 and w == len(OBSERVED_FIELDS) and stride == 2 * w
    assert inner.startswith(",".join(OBSERVED_FIELDS)) and "0=bounce, 1=pitch" in inner
    rows = np.array(value.data).reshape(n, w)
    assert rows[:, OBSERVED_FIELDS.index("label")].tolist() == [0.0, 1.0]
    assert rows[0, 0] == o.mode("bounce").frequency_hz and rows[1, 2] == o.mode("pitch").zeta


def test_the_models_growing_mode_observed_is_a_hop_even_when_it_no_longer_grows():
    """In its lift-off limit cycle a hop's fitted zeta is small and positive: when the model says that mode grows
    (predicted zeta < 0) and the observation does not contradict it, the status is the hop (ERROR), never an OK
    "agrees" beside the model's UNSTABLE."""
    model = passive_truck_at_zeta(0.02)
    imu = _imu(model, 64.0, seed=4)  # (seed 3 reads zeta 0.021 +- 0.003: that contradicts -0.001, and is no hop)
    truth = model_modes(model)
    growing = {"bounce": (truth["bounce"].frequency_hz, -0.001), "pitch": (truth["pitch"].frequency_hz, truth["pitch"].zeta)}
    last = _run(ImuTracker(ObserveSettings()), imu, growing, every_s=32.0)[-1]
    bounce = last.mode("bounce")
    assert bounce.comparison == "agrees" and bounce.hop and last.hop_detected and last.level_name == "ERROR"
    assert "the model's growing mode" in last.message()
    calm = _run(ImuTracker(ObserveSettings()), imu, {k: (m.frequency_hz, m.zeta) for k, m in truth.items()},
                every_s=32.0)[-1]
    assert not calm.hop_detected and calm.level_name == "OK"


def test_a_comparison_without_uncertainty_holds_the_calibration_timer():
    """An update whose zeta uncertainty is missing neither agrees nor resets the time the modes have differed."""
    tr = ImuTracker(ObserveSettings())
    assert tr._compare("pitch", 10.0, 0.03, 0.005, 0.30, 0.005) == ("differs", 10.0)
    assert tr._compare("pitch", 12.0, 0.03, math.nan, 0.30, 0.005) == ("cannot compare", 10.0)
    assert tr._compare("pitch", 14.0, 0.03, 0.005, 0.30, 0.005) == ("differs", 10.0)
    assert tr._compare("pitch", 16.0, 0.29, 0.005, 0.30, 0.005) == ("agrees", None)
    assert tr._compare("pitch", 18.0, 0.29, math.nan, 0.30, 0.005) == ("cannot compare", None)


def test_an_imu_too_slow_to_watch_is_a_warning():
    slow = ImuTracker(ObserveSettings())
    for k in range(30 * 50):  # 50 Hz
        slow.feed(k / 50, [0, 0, 9.8 + 0.01 * math.sin(k)], [0, 0.001 * math.cos(k), 0])
    o = slow.update(30.0)
    assert o.state is ObservedState.SLOW and o.level_name == "WARN" and o.message().startswith("IMU rate too low")


def test_a_truck_moving_off_starts_the_window_afresh(stable):
    """The road's excitation starting from rest grows like a hop: the window holds nothing from before the truck
    last moved off (the monitor's standstill band), so the first estimate comes a full min_window_s later."""
    from hop_monitor.model.stability import DiagnosticLevel, StabilityClass
    from hop_monitor.monitor import CycleResult

    _, imu = stable

    def cycle(t, v):
        return CycleResult(t, StabilityClass.INFEASIBLE, StabilityClass.INFEASIBLE, *([math.nan] * 6),
                           DiagnosticLevel.OK, speed_mps=v)

    def tracker_with(speeds):
        tr = ImuTracker(ObserveSettings())
        n = int(40 * RATE_HZ)
        tr.feed_many(imu.t_s[:n], imu.accel_mps2[:n], imu.gyro_rad_s[:n])
        for t, v in speeds:
            tr.feed_cycle(cycle(t, v))
        return tr, float(imu.t_s[n - 1])

    moving, now = tracker_with([(t, 5.0) for t in np.arange(0.0, 40.0, 0.5)])
    assert moving.update(now).state is ObservedState.OK
    moved_off, now = tracker_with([(t, 0.0 if t < 30.0 else 5.0) for t in np.arange(0.0, 40.0, 0.5)])
    first = moved_off.update(now)
    assert first.state is ObservedState.FILLING and first.window_s < 10.5
    creeping, now = tracker_with([(t, 0.8 if t < 30.0 else 5.0) for t in np.arange(0.0, 40.0, 0.5)])
    assert creeping.update(now).state is ObservedState.OK  # inside the band: neither standing nor moved off
