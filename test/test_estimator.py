"""Kalman input filters on synthetic signals with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from hop_monitor.monitor.estimator import GRADE, PAYLOAD, SPEED, InputFilter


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


# ---------------------------------------------------------------- filterpy is the oracle
def _filterpy_reference(cfg, t, z):
    """The same screened filter built on filterpy.KalmanFilter (the estimator's first implementation):
    the compiled filter must follow it."""
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    dim = 2 if cfg.with_rate else 1
    kf = KalmanFilter(dim_x=dim, dim_z=1)
    kf.H = np.eye(1, dim)
    kf.R = np.array([[cfg.meas_std**2]])
    out, t_last = [], None
    for ti, zi in zip(t, z):
        if t_last is None:
            kf.x = np.zeros((dim, 1))
            kf.x[0, 0] = zi
            kf.P = np.diag([cfg.meas_std**2] + ([(5 * cfg.process_std) ** 2] if cfg.with_rate else []))
        else:
            dt = ti - t_last
            if cfg.with_rate:
                F, Q = np.array([[1.0, dt], [0.0, 1.0]]), Q_discrete_white_noise(2, dt, cfg.process_std**2)
            else:
                F, Q = np.eye(1), np.array([[cfg.process_std**2 * dt]])
            kf.predict(F=F, Q=Q)
            kf.update(np.array([[zi]]))
        t_last = ti
        out.append((kf.x[:, 0].copy(), kf.P.copy()))
    return out


@pytest.mark.parametrize("cfg", [SPEED, GRADE, PAYLOAD], ids=lambda c: c.name)
def test_compiled_filter_follows_filterpy(cfg):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.01, 0.1, 400))  # irregular sampling
    z = (cfg.lo + cfg.hi) / 2 + 0.3 * cfg.meas_std * np.cumsum(rng.normal(size=t.size)) * 0.1 \
        + rng.normal(0, cfg.meas_std, t.size)
    ref = _filterpy_reference(cfg, t, z)
    f = InputFilter(cfg)
    for k, (ti, zi) in enumerate(zip(t, z)):
        assert f.update(ti, zi) is None  # nothing gated: the reference has no gate
        x, P = ref[k]
        st = f.state
        assert st[1] == pytest.approx(x[0], rel=1e-12, abs=1e-12 * cfg.meas_std)
        assert st[3] == pytest.approx(P[0, 0], rel=1e-9)
        if cfg.with_rate:
            assert st[2] == pytest.approx(x[1], rel=1e-9, abs=1e-12)
            assert st[4] == pytest.approx(P[0, 1], rel=1e-9)
            assert st[5] == pytest.approx(P[1, 1], rel=1e-9)
    assert f.accepted == t.size


def test_replay_pass_is_the_per_message_filter_to_the_bit():
    """run_filters (offline) and feed/sample per message (node) execute the same compiled code."""
    from hop_monitor.monitor.estimator import COUNT_FIELDS, SAMPLE_FIELDS, STATE_SIZE, run_filters

    rng = np.random.default_rng(5)
    cfgs = [SPEED, GRADE, PAYLOAD]
    n = 3000
    which = rng.integers(0, 3, n).astype(np.int64)
    recv = np.sort(rng.uniform(0, 60, n))
    value = np.array([rng.normal(5, 0.2), rng.normal(0.05, 0.005), rng.normal(1e5, 5e3)])[which]
    value[rng.random(n) < 0.02] = np.nan
    value[rng.random(n) < 0.02] *= 40  # outliers / out of range
    ticks = np.arange(0, 60, 0.05)
    tick_end = np.searchsorted(recv, ticks, side="right")
    states = np.zeros((3, STATE_SIZE))
    counts = np.zeros((3, len(COUNT_FIELDS)), np.int64)
    samples = np.zeros((ticks.size, 3, len(SAMPLE_FIELDS)))
    have = np.zeros((ticks.size, 3), np.bool_)
    snap = np.zeros((ticks.size, 3, len(COUNT_FIELDS)), np.int64)
    run_filters(states, np.stack([c.as_array() for c in cfgs]), counts, which, recv, value, recv, ticks, tick_end,
                samples, have, snap)
    filters = [InputFilter(c) for c in cfgs]
    k = 0
    for c, tick in enumerate(ticks):
        while k < tick_end[c]:
            filters[which[k]].update(recv[k], value[k], recv[k])
            k += 1
        for i, f in enumerate(filters):
            s = f.sample(tick)
            assert have[c, i] == (s is not None)
            if s is not None:
                np.testing.assert_array_equal(samples[c, i], [s.value, s.rate, s.std, s.age_s, s.arrival_rate_hz])
            np.testing.assert_array_equal(snap[c, i], f.counts)
    assert sum(f.rejected["non_finite"] for f in filters) > 0 and sum(f.rejected["out_of_range"] for f in filters) > 0


# ---------------------------------------------------------------- the node's backend: filterpy itself
@pytest.mark.parametrize("cfg", [SPEED, GRADE, PAYLOAD], ids=lambda c: c.name)
def test_filterpy_backend_follows_the_reference_and_runs_on_filterpy(cfg):
    from filterpy.kalman import KalmanFilter

    from hop_monitor.monitor.estimator import FilterpyInputFilter

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.01, 0.1, 400))
    z = (cfg.lo + cfg.hi) / 2 + 0.03 * cfg.meas_std * np.cumsum(rng.normal(size=t.size)) \
        + rng.normal(0, cfg.meas_std, t.size)
    ref = _filterpy_reference(cfg, t, z)
    f = FilterpyInputFilter(cfg)
    assert isinstance(f.kf, KalmanFilter)
    for k, (ti, zi) in enumerate(zip(t, z)):
        assert f.update(ti, zi) is None
        x, P = ref[k]
        np.testing.assert_allclose(f.kf.x[:, 0], x, rtol=1e-12, atol=1e-12 * cfg.meas_std)
        np.testing.assert_allclose(f.kf.P, P, rtol=1e-9)


def _messy(cfg, rng, n=3000):
    """Irregular stamps with NaN, inf, out-of-range, duplicates, out-of-order, outliers, a step, a gap."""
    t = np.cumsum(rng.uniform(0.005, 0.12, n))
    t[n // 2:] += 8.0  # a gap longer than max_gap_s: restart
    mid = (cfg.lo + cfg.hi) / 4
    z = mid + rng.normal(0, cfg.meas_std, n)
    z[n // 3:] += 40 * cfg.meas_std  # a step
    bad = rng.random(n)
    z[bad < 0.01] = np.nan
    z[(bad > 0.01) & (bad < 0.015)] = np.inf
    z[(bad > 0.02) & (bad < 0.03)] += 12 * cfg.meas_std  # outliers
    z[(bad > 0.04) & (bad < 0.045)] = cfg.hi * 10  # out of range
    dup = np.flatnonzero((bad > 0.05) & (bad < 0.06))
    t[dup[dup > 0]] = t[dup[dup > 0] - 1]
    z[dup[dup > 0]] = z[dup[dup > 0] - 1]
    back = np.flatnonzero((bad > 0.07) & (bad < 0.075))
    t[back[back > 0]] = t[back[back > 0] - 1] - 0.05
    return t, z


@pytest.mark.parametrize("cfg", [SPEED, GRADE, PAYLOAD], ids=lambda c: c.name)
def test_filterpy_and_compiled_backends_reject_the_same_and_agree(cfg):
    """Both backends screen with the same functions: every return code and counter equal, every
    estimate within rounding, through NaN/inf, outliers, duplicates, out-of-order stamps, a step, a gap."""
    from hop_monitor.monitor.estimator import make_filter

    rng = np.random.default_rng(11)
    t, z = _messy(cfg, rng)
    a, b = make_filter(cfg, "compiled"), make_filter(cfg, "filterpy")
    assert (a.backend, b.backend) == ("compiled", "filterpy")
    codes = []
    for ti, zi in zip(t, z):
        ra, rb = a.update(ti, zi, ti), b.update(ti, zi, ti)
        assert ra == rb
        codes.append(ra)
        sa, sb = a.sample(ti + 0.01), b.sample(ti + 0.01)
        assert (sa is None) == (sb is None)
        if sa is not None:
            np.testing.assert_allclose([sa.value, sa.rate, sa.std], [sb.value, sb.rate, sb.std],
                                       rtol=1e-9, atol=1e-9 * cfg.meas_std)
            assert (sa.age_s, sa.arrival_rate_hz) == (sb.age_s, sb.arrival_rate_hz)
    np.testing.assert_array_equal(a.counts, b.counts)
    seen = set(codes)
    assert {None, "non_finite", "out_of_range", "outlier", "duplicate", "out_of_order"} <= seen, seen
    assert a.steps >= 1


def test_unknown_backend_is_named():
    from hop_monitor.monitor.estimator import make_filter

    with pytest.raises(ValueError, match="unknown estimator backend 'kalman'"):
        make_filter(SPEED, "kalman")
