"""ISO 8608 road input (hop_monitor.sim.road): the class PSDs, the synthesised profile's Welch PSD, the
rear axle's delay, seeding."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose, assert_array_equal

from hop_monitor.errors import ConfigError
from hop_monitor.sim.road import (ROAD_CLASSES, displacement_psd_m3, iso8608_profile, iso8608_road, step_road,
                                  zero_road)


def test_class_levels_are_iso8608_geometric_means():
    # docs/model.md §9: G_d(n0) in 1e-6 m^3: A 16, B 64, ... H 262144
    assert_allclose([ROAD_CLASSES[c] * 1e6 for c in "ABCDEFGH"], [16, 64, 256, 1024, 4096, 16384, 65536, 262144])
    assert displacement_psd_m3(0.1, "c") == pytest.approx(256e-6)
    assert displacement_psd_m3(0.2, "C") == pytest.approx(64e-6)  # (n / n0)^-2
    with pytest.raises(ConfigError, match="ISO 8608"):
        displacement_psd_m3(0.1, "Z")


@pytest.mark.parametrize("road_class", ["A", "C", "E"])
def test_profile_psd_matches_class_over_the_band(road_class):
    """Welch PSD of a 4 km profile: each octave 0.02-5.12 cycle/m within 12 % of G_d(n0)(n/n0)^-2, the log-log
    slope -2 within 0.03, the fitted level at n0 within 5 % (measured: octaves within 7 %, slope -1.999)."""
    step = 0.05
    p = iso8608_profile(road_class, 4000.0, step, seed=3)
    n, P = scipy.signal.welch(p.elevation_m, fs=1.0 / step, nperseg=8192)
    n, P = n[1:], P[1:]
    G = displacement_psd_m3(n, road_class)
    edges = 0.02 * 2.0 ** np.arange(9)
    for lo, hi in zip(edges[:-1], edges[1:]):
        s = (n >= lo) & (n < hi)
        assert np.mean(P[s]) / np.mean(G[s]) == pytest.approx(1.0, abs=0.12), (lo, hi)
    band = (n >= 0.02) & (n <= 5.0)
    slope, intercept = np.polyfit(np.log10(n[band] / 0.1), np.log10(P[band]), 1)
    assert slope == pytest.approx(-2.0, abs=0.03)
    assert 10**intercept / ROAD_CLASSES[road_class] == pytest.approx(1.0, abs=0.05)


def test_profile_psd_test_can_fail():
    """The same check on the wrong class is off by 4x."""
    p = iso8608_profile("C", 2000.0, 0.05, seed=3)
    n, P = scipy.signal.welch(p.elevation_m, fs=20.0, nperseg=4096)
    s = (n >= 0.1) & (n <= 1.0)
    assert np.mean(P[s]) / np.mean(displacement_psd_m3(n[s], "D")) == pytest.approx(0.25, rel=0.15)


def test_rear_is_front_delayed_by_wheelbase_over_speed():
    # 10 m/s at 100 Hz: 0.1 m a sample, L = 5.9 m = 59 samples exactly
    r = iso8608_road("D", 10.0, 5.9, 20.0, 100.0, seed=1)
    assert r.rear_delay_s == pytest.approx(0.59)
    assert_allclose(r.rear_m[59:], r.front_m[:-59], atol=1e-12)
    assert_allclose(r.rear_rate_mps[59:], r.front_rate_mps[:-59], atol=1e-10)
    assert np.std(r.front_m) > 1e-3


def test_off_grid_delay_evaluates_the_same_sinusoids():
    from hop_monitor.sim.road import road_spectrum
    V, L, rate = 11.3, 5.9, 100.0
    r = iso8608_road("D", V, L, 10.0, rate, seed=np.random.default_rng(4))
    spec, _ = road_spectrum("D", V * r.t_s[-1] + L + V / rate, V / rate, np.random.default_rng(4))
    n = spec.spatial_frequency_cpm
    for j in range(0, r.t_s.size, 97):
        s = V * r.t_s[j]
        u = lambda x: np.sum(spec.amplitude_m * np.cos(2 * np.pi * n * x + spec.phase_rad))  # noqa: E731
        du = lambda x: -np.sum(spec.amplitude_m * 2 * np.pi * n * np.sin(2 * np.pi * n * x + spec.phase_rad))  # noqa: E731
        assert r.front_m[j] == pytest.approx(u(s), abs=1e-12)
        assert r.rear_m[j] == pytest.approx(u(s - L), abs=1e-12)
        assert r.front_rate_mps[j] == pytest.approx(V * du(s), abs=1e-10)
        assert r.rear_rate_mps[j] == pytest.approx(V * du(s - L), abs=1e-10)


def test_seeded_and_reproducible():
    a = iso8608_road("C", 8.0, 5.9, 5.0, 200.0, seed=7)
    b = iso8608_road("C", 8.0, 5.9, 5.0, 200.0, seed=7)
    c = iso8608_road("C", 8.0, 5.9, 5.0, 200.0, seed=8)
    assert_array_equal(a.front_m, b.front_m)
    assert_array_equal(a.rear_m, b.rear_m)
    assert not np.allclose(a.front_m, c.front_m)
    assert a.t_s.size == 1001 and a.t_s[-1] == pytest.approx(5.0)


def test_zero_and_step_roads_and_bad_input():
    assert zero_road(2.0, 10.0).is_zero
    s = step_road(2.0, 10.0, 0.05, start_s=1.0)
    assert not s.is_zero and s.front_m[9] == 0.0 and s.front_m[10] == 0.05 and s.rear_m[-1] == 0.05
    with pytest.raises(ConfigError, match="positive speed"):
        iso8608_road("C", 0.0, 5.9, 1.0, 10.0)
    with pytest.raises(ConfigError, match="duration"):
        iso8608_road("C", 5.0, 5.9, -1.0, 10.0)


def test_rayleigh_amplitudes_make_a_gaussian_road_of_the_same_psd():
    """``amplitudes="rayleigh"``: the same bins and phases as the default road, each amplitude times a Rayleigh
    variate with E r^2 = 1 (the expected PSD unchanged, the per-bin power scattering as chi^2_2: coefficient of
    variation 1, where the fixed-amplitude road's is 0); seeded; the default is the fixed-amplitude road."""
    from hop_monitor.sim.road import road_spectrum
    fixed, n_fft = road_spectrum("D", 3000.0, 0.1, 5)
    gauss, n_fft_g = road_spectrum("D", 3000.0, 0.1, 5, amplitudes="rayleigh")
    assert n_fft_g == n_fft
    assert_array_equal(gauss.bin_index, fixed.bin_index)
    assert_array_equal(gauss.phase_rad, fixed.phase_rad)
    power = (gauss.amplitude_m / fixed.amplitude_m) ** 2  # r^2: exponential with mean 1
    assert power.size > 10_000
    assert np.mean(power) == pytest.approx(1.0, abs=0.03)
    assert np.std(power) / np.mean(power) == pytest.approx(1.0, abs=0.05)
    assert np.mean(power < np.log(2.0)) == pytest.approx(0.5, abs=0.02)  # the exponential's median is ln 2
    a = iso8608_road("D", 8.0, 5.9, 5.0, 100.0, seed=7, amplitudes="rayleigh")
    b = iso8608_road("D", 8.0, 5.9, 5.0, 100.0, seed=7, amplitudes="rayleigh")
    c = iso8608_road("D", 8.0, 5.9, 5.0, 100.0, seed=7)
    assert_array_equal(a.front_m, b.front_m)
    assert not np.allclose(a.front_m, c.front_m)
    assert_array_equal(c.front_m, iso8608_road("D", 8.0, 5.9, 5.0, 100.0, seed=7, amplitudes="fixed").front_m)
    assert a.description.startswith("Gaussian ISO 8608") and c.description.startswith("ISO 8608")
    with pytest.raises(ConfigError, match="amplitudes"):
        iso8608_road("D", 8.0, 5.9, 5.0, 100.0, amplitudes="gaussian")
    p = iso8608_profile("C", 2000.0, 0.05, seed=3, amplitudes="rayleigh")
    n, P = scipy.signal.welch(p.elevation_m, fs=20.0, nperseg=4096)
    s = (n >= 0.1) & (n <= 1.0)
    assert np.mean(P[s]) / np.mean(displacement_psd_m3(n[s], "C")) == pytest.approx(1.0, abs=0.15)
