"""Output-only modal identification (hop_monitor.observe.ssi) on simulated windows whose truth is the model's own
eigenvalues (hop_monitor.observe.truth): frequency, damping ratio and their reported uncertainty over many seeds,
the bounce/pitch labels, spurious poles rejected, bad windows answered with a reason, speed."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.truck import load_truck
from hop_monitor.observe import (BOUNCE, PITCH, ModalIdOptions, hop_detected, identify_modes, imu_window,
                                 label_modes, model_modes, passive_truck_at_zeta)
from hop_monitor.sim.response import simulate, truck_model
from hop_monitor.sim.road import zero_road

RATE_HZ = 100.0
N_SEEDS = 60  # >= 50 (the issue)


@pytest.fixture(scope="module")
def zeta_005_windows():
    """60 windows of 60 s at 100 Hz of the loaded truck with bounce zeta 0.05 on class D roads at 30 km/h."""
    model = passive_truck_at_zeta(0.05)
    windows = [imu_window(model, 60.0, RATE_HZ, road_class="D", seed=seed) for seed in range(N_SEEDS)]
    return model_modes(model), [identify_modes(y, RATE_HZ) for y in windows]


def _collect(estimates, label):
    rows = [(m.frequency_hz, m.frequency_std_hz, m.zeta, m.zeta_std) for m in (e.mode(label) for e in estimates) if m]
    return np.array(rows).reshape(-1, 4)


@pytest.mark.parametrize("label", [BOUNCE, PITCH])
def test_frequency_and_damping_at_zeta_005(zeta_005_windows, label):
    """Frequency within 2 %; zeta bias < 0.005 and spread (1 sigma over the seeds) < 0.01; the reported 1-sigma
    uncertainties consistent with the observed spread (within a factor ~2); the mode found in >= 90 % of windows."""
    truth, estimates = zeta_005_windows
    true = truth[label]
    a = _collect(estimates, label)
    f, f_std, z, z_std = a.T
    f_err = f / true.frequency_hz - 1.0
    bias, spread = float(np.mean(z) - true.zeta), float(np.std(z, ddof=1))
    f_ratio = float(np.nanmedian(f_std) / np.std(f, ddof=1))
    z_ratio = float(np.nanmedian(z_std) / spread)
    print(f"{label}: truth f {true.frequency_hz:.4f} Hz zeta {true.zeta:.4f}; found {len(a)}/{N_SEEDS}; "
          f"f error mean {np.mean(f_err):+.4f} max |{np.max(np.abs(f_err)):.4f}|; zeta bias {bias:+.4f} spread "
          f"{spread:.4f}; reported/observed sigma: f {f_ratio:.2f}, zeta {z_ratio:.2f}")
    assert len(a) >= 0.9 * N_SEEDS
    assert np.mean(np.isfinite(z_std) & np.isfinite(f_std)) >= 0.9  # the jackknife found the mode in its replicates
    assert abs(np.mean(f_err)) < 0.005
    assert np.mean(np.abs(f_err) < 0.02) >= 0.95  # each window within 2 % (3 sigma of a 60 s window: 95 % of them)
    assert abs(bias) < 0.005
    assert spread < 0.01
    # "within a factor ~2": the jackknife is conservative on the simulator's road (measured 1.5-2.3 for zeta,
    # 2.0-2.7 for f): a sum of sinusoids of fixed amplitudes varies less from seed to seed than a Gaussian road of
    # the same PSD, on which the same jackknife reads ~0.6-0.9 of the spread (bench/modal_id_bench.py, whose table (1)
    # is on a Gaussian road: there the zeta spread at zeta 0.05 is 0.014-0.017, above the 0.01 asserted here on the
    # fixed-amplitude road and above the 0.0106 Cramer-Rao bound of any estimator on a 60 s window: the bench's note)
    assert 0.5 <= z_ratio <= 2.5
    assert 0.5 <= f_ratio <= 3.0


def test_labels_follow_the_model(zeta_005_windows):
    """The mode labelled bounce is at the model's bounce frequency, pitch at pitch (docs/model.md §7.10), and
    the shapes say so: the bounce mode is mostly vertical acceleration, the pitch mode mostly pitch rate."""
    truth, estimates = zeta_005_windows
    for e in estimates[:20]:
        for m in e.modes:
            assert m.label in (BOUNCE, PITCH)
            assert m.frequency_hz == pytest.approx(truth[m.label].frequency_hz, rel=0.05)
            assert (m.pitch_index > 1.0) == (m.label == PITCH)
            assert m.shape.shape == (2,) and abs(m.shape).max() == pytest.approx(1.0)


def test_stabilisation_evidence(zeta_005_windows):
    _, estimates = zeta_005_windows
    o = ModalIdOptions()
    for e in estimates[:10]:
        assert e.ok and e.reason == "" and e.analysis_rate_hz == pytest.approx(12.5)
        for m in e.modes:
            s = m.stabilisation
            assert set(s.orders) <= set(s.orders_tried) == set(e.orders_tried)
            assert s.n_stable >= o.min_stable_orders
            assert s.correlation_share >= o.min_share
            assert s.frequency_spread_hz < 0.05 * m.frequency_hz
            assert m.natural_frequency_hz > m.frequency_hz and m.growth_rate_per_s < 0.0


def test_noise_only_has_no_stable_mode():
    """IMU noise alone (white, the gravity offset on f_z): no pole stabilises, in the band or anywhere."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        y = rng.standard_normal((6000, 2)) * [0.05, 0.005] + [9.81, 0.0]
        e = identify_modes(y, RATE_HZ)
        assert not e.ok and e.modes == () and "no pole stabilised" in e.reason
        assert math.isnan(e.min_zeta)


def test_a_stable_truck_is_not_flagged_but_a_growing_hop_is():
    """SSI on a free, growing hop (an unstable operating point, smooth road: the window's correlations grow at
    e^{sigma lag}) observes zeta < 0 at the model's hop frequency: the hop rule's "observed damping < 0"."""
    overrides = {"truck.tyre_damping_front_n_s_per_m": 5000.0, "truck.tyre_damping_rear_n_s_per_m": 5000.0,
                 "truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
                 "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}
    vp = load_truck(None, overrides)[0].at_payload(227e3)
    model = truck_model(vp, operating_point(vp, 56 / 3.6, grade_percent_to_rad(-16.0)), blocking_flags=0xF7)
    w, V = np.linalg.eig(model.state_matrix)
    i = int(np.argmax(np.where(w.imag > 0, w.real, -np.inf)))
    y0 = 1e-3 * np.real(V[:, i] / V[np.argmax(np.abs(V[:2, i])), i])
    r = simulate(model, zero_road(40.0, RATE_HZ), y0)
    rng = np.random.default_rng(0)
    acc = -r.z_accel_mps2 + 9.81 + 0.02 * rng.standard_normal(r.t_s.size)
    y = np.column_stack([acc, r.theta_rate_rad_s + 0.002 * rng.standard_normal(r.t_s.size)])
    e = identify_modes(y, t_s=r.t_s)
    hop = min(e.modes, key=lambda m: m.zeta)
    print(f"model sigma {w[i].real:+.4f} 1/s, f {w[i].imag / 2 / np.pi:.4f} Hz; observed zeta {hop.zeta:+.4f}, "
          f"growth {hop.growth_rate_per_s:+.4f} 1/s at {hop.frequency_hz:.4f} Hz")
    assert hop.zeta < 0.0 and hop_detected(e.min_zeta, [])
    assert hop.frequency_hz == pytest.approx(w[i].imag / 2 / np.pi, rel=0.02)
    assert hop.growth_rate_per_s == pytest.approx(w[i].real, rel=0.2)
    stable = identify_modes(imu_window(passive_truck_at_zeta(0.02), seed=5), RATE_HZ)
    assert stable.ok and stable.min_zeta > 0.0 and not hop_detected(stable.min_zeta, [])


def test_time_stamps_equal_the_rate():
    y = imu_window(passive_truck_at_zeta(0.05), 30.0, RATE_HZ, seed=2)
    t = 100.0 + np.arange(y.shape[0]) / RATE_HZ
    a, b = identify_modes(y, RATE_HZ), identify_modes(y, t_s=t)
    assert a.ok and len(a.modes) == len(b.modes) and b.rate_hz == pytest.approx(RATE_HZ, rel=1e-12)
    assert [m.frequency_hz for m in a.modes] == pytest.approx([m.frequency_hz for m in b.modes], rel=1e-9)
    assert [m.zeta for m in a.modes] == pytest.approx([m.zeta for m in b.modes], rel=1e-6)


def _bad_windows():
    good = imu_window(passive_truck_at_zeta(0.05), 30.0, RATE_HZ, seed=4)
    nan, inf = good.copy(), good.copy()
    nan[100, 0] = np.nan
    inf[2000, 1] = np.inf
    stuck = good.copy()
    stuck[:, 1] = 0.0
    return {
        "too short": (good[:500], dict(rate_hz=RATE_HZ), "too short"),
        "nan": (nan, dict(rate_hz=RATE_HZ), "non-finite"),
        "inf": (inf, dict(rate_hz=RATE_HZ), "non-finite"),
        "constant": (np.full((6000, 2), [9.81, 0.0]), dict(rate_hz=RATE_HZ), "constant"),
        "stuck gyro": (stuck, dict(rate_hz=RATE_HZ), "constant"),
        "no rate": (good, dict(), "sample rate"),
        "zero rate": (good, dict(rate_hz=0.0), "sample rate"),
        "nan rate": (good, dict(rate_hz=float("nan")), "sample rate"),
        "slow rate": (good, dict(rate_hz=5.0), "too low"),
        "3-d": (good[None], dict(rate_hz=RATE_HZ), "shape"),
        "empty": (np.empty((0, 2)), dict(rate_hz=RATE_HZ), ""),
        "uneven stamps": (good, dict(t_s=np.cumsum(np.random.default_rng(0).uniform(0.005, 0.015, good.shape[0]))),
                          "not uniform"),
        "short stamps": (good, dict(t_s=np.arange(10) / RATE_HZ), "one finite stamp per sample"),
    }


@pytest.mark.parametrize("case", sorted(_bad_windows()))
def test_bad_windows_give_a_reason_not_an_exception(case):
    y, kwargs, words = _bad_windows()[case]
    e = identify_modes(y, **kwargs)
    assert not e.ok and e.modes == () and e.reason and words in e.reason
    assert math.isnan(e.min_zeta) and e.mode(BOUNCE) is None


def test_label_rule():
    assert label_modes([0.1]) == [BOUNCE] and label_modes([3.0]) == [PITCH]
    assert label_modes([0.1, 3.0]) == [BOUNCE, PITCH]
    assert label_modes([0.5, 0.2]) == [PITCH, BOUNCE]  # both below 1: the more pitch-like one is pitch
    assert label_modes([2.0, 0.1, 0.7]) == [PITCH, BOUNCE, "other"]
    # with the correlation shares, each side's label goes to the mode carrying the most (a spurious pole that
    # stabilised beside the bounce mode is "other" even if its shape reads more vertical); one side only: as above
    assert label_modes([2.0, 0.1, 0.7], shares=[0.5, 0.1, 0.4]) == [PITCH, "other", BOUNCE]
    assert label_modes([2.0, 0.1, 0.7], shares=[0.5, 0.4, 0.1]) == [PITCH, BOUNCE, "other"]
    assert label_modes([3.0, 1.5, 0.2], shares=[0.1, 0.5, 0.3]) == ["other", PITCH, BOUNCE]
    assert label_modes([0.5, 0.2], shares=[0.1, 0.9]) == [PITCH, BOUNCE]
    assert label_modes([0.1, 3.0], shares=[0.0, 1.0]) == [BOUNCE, PITCH]


def test_one_window_well_under_100_ms():
    y = imu_window(passive_truck_at_zeta(0.05), 60.0, RATE_HZ, seed=9)
    identify_modes(y, RATE_HZ)  # warm up
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        e = identify_modes(y, RATE_HZ)
        times.append(time.perf_counter() - t0)
    print(f"60 s at 100 Hz: median {np.median(times) * 1e3:.1f} ms, max {np.max(times) * 1e3:.1f} ms "
          f"(reported {e.elapsed_s * 1e3:.1f} ms)")
    assert e.ok and np.median(times) < 0.1
