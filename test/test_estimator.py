"""Kalman input filters on synthetic signals with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from hop_monitor.estimator import GRADE, PAYLOAD, SPEED, InputFilter


def feed(f: InputFilter, t, z):
    out = []
    for ti, zi in zip(t, z):
        f.update(float(ti), float(zi))
        out.append(f.sample(float(ti)))
    return out


def test_speed_converges_and_tracks_rate():
    rng = np.random.default_rng(0)
    t = np.arange(0, 30, 0.02)
    truth = 5 + 0.4 * t
    f = InputFilter(SPEED)
    est = feed(f, t, truth + rng.normal(0, 0.15, t.size))
    late = slice(t.size // 2, None)
    err = np.array([e.value for e in est])[late] - truth[late]
    assert np.sqrt(np.mean(err**2)) < 0.06  # well below the 0.15 m/s sensor noise
    rates = np.array([e.rate for e in est])[late]
    assert abs(np.mean(rates) - 0.4) < 0.03
    assert f.rejected["outlier"] == 0


def test_payload_step_followed_within_seconds_and_noise_smoothed():
    rng = np.random.default_rng(1)
    t = np.arange(0, 80, 0.1)
    truth = np.where(t < 30, 0.0, 227_000.0)
    f = InputFilter(PAYLOAD)
    est = np.array([e.value for e in feed(f, t, truth + rng.normal(0, 5000, t.size))])
    settled = np.argmax((t >= 30) & (np.abs(est - 227_000) < 10_000))
    assert t[settled] - 30 < 3.0  # "loading and dumping are followed in seconds, not minutes"
    assert f.steps == 1
    for part in (slice(50, 300), slice(400, None)):  # steady sections: +-5 t noise smoothed
        assert np.std(est[part] - truth[part]) < 1500


def test_outlier_spike_is_gated_and_counted():
    t = np.arange(0, 10, 0.05)
    z = np.full(t.size, 0.05)  # 5 % grade, as radians-ish level
    z[100] = 0.4  # one gross spike
    f = InputFilter(GRADE)
    est = feed(f, t, z)
    assert f.rejected["outlier"] == 1
    assert abs(est[100].value - 0.05) < 1e-3


@pytest.mark.parametrize("bad,reason", [(float("nan"), "non_finite"), (float("inf"), "non_finite"),
                                        (-float("inf"), "non_finite"), (-50.0, "out_of_range"),
                                        (1e9, "out_of_range")])
def test_bad_values_rejected_with_counters(bad, reason):
    f = InputFilter(SPEED)
    f.update(0.0, 10.0)
    before = f.sample(0.1)
    assert f.update(0.1, bad) == reason
    assert f.rejected[reason] == 1 and f.accepted == 1
    assert f.sample(0.1) == before  # the estimate did not move


def test_out_of_order_and_duplicate_stamps():
    f = InputFilter(SPEED)
    assert f.update(1.0, 10.0) is None
    assert f.update(1.0, 10.0) == "duplicate"
    assert f.update(0.5, 10.2) == "out_of_order"
    assert f.update(1.0, 10.1) is None  # same stamp, new reading: accepted
    assert (f.rejected["duplicate"], f.rejected["out_of_order"], f.accepted) == (1, 1, 2)


def test_age_counts_from_last_accepted_sample_and_gap_restarts():
    f = InputFilter(SPEED)
    f.update(0.0, 10.0)
    for k in range(1, 5):
        f.update(0.1 * k, 10.0)
    f.update(0.6, 50.0)  # gated outlier: does not refresh the age
    assert f.sample(0.6).age_s == pytest.approx(0.2)
    f.update(20.0, 3.0)  # after a long gap: restart at the new reading
    assert f.sample(20.0).value == 3.0 and f.sample(20.0).rate == 0.0


def test_reset_forgets_state_not_counters():
    f = InputFilter(SPEED)
    f.update(0.0, float("nan"))
    f.update(0.0, 5.0)
    f.reset()
    assert f.sample(1.0) is None and f.rejected["non_finite"] == 1
