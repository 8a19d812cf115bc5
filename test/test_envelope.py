"""The growing-envelope hop detector (hop_monitor.observe.envelope): a synthetic growth and decay read at their
rates; every simulated unstable run (lift-off on, an unstable operating point) detected before the amplitude has
grown e-fold three times from onset; silence on a stable, lightly damped truck on class C-E roads; bad windows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.truck import load_truck
from hop_monitor.observe import (DEFAULT_IMU_NOISE, EnvelopeOptions, envelope_growth, hop_detected, imu_window,
                                 model_modes, passive_truck_at_zeta)
from hop_monitor.sim.imu import imu_measurement
from hop_monitor.sim.response import simulate, truck_model
from hop_monitor.sim.road import iso8608_road, zero_road

RATE_HZ = 100.0
WINDOW_S = 60.0
STEP_S = 0.5  # the detector re-evaluated every 0.5 s on the last (up to) 60 s
# the sim's unstable truck (test_simulate.py): worn, lightly damped tyres, front stiffer; tyre damping varied
UNSTABLE = {"truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
            "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}


def _synthetic(sigma, f_hz=1.2, duration_s=30.0, noise=0.01, seed=0):
    t = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    rng = np.random.default_rng(seed)
    return np.exp(sigma * t) * np.cos(2 * np.pi * f_hz * t + 0.3) + noise * rng.standard_normal(t.size)


@pytest.mark.parametrize("method", ["demodulate", "hilbert"])
@pytest.mark.parametrize("sigma", [0.1, 0.3])
def test_synthetic_growth_is_read_at_its_rate(sigma, method):
    g = envelope_growth(_synthetic(sigma), RATE_HZ, 1.2, EnvelopeOptions(method=method))
    print(f"{method}: sigma {sigma}: read {g.growth_rate_per_s:.4f} 1/s, fits "
          f"{[(f.cycles, round(f.growth_rate_per_s, 4), round(f.r2, 4)) for f in g.fits]}")
    assert g.ok and g.is_hop and hop_detected(math.nan, [g])
    assert g.growth_rate_per_s == pytest.approx(sigma, rel=0.03 if method == "demodulate" else 0.1)


def test_synthetic_decay_is_no_hop():
    g = envelope_growth(_synthetic(-0.15, noise=1e-4), RATE_HZ, 1.2)
    assert g.ok and not g.is_hop and not hop_detected(0.02, [g])
    assert g.growth_rate_per_s == pytest.approx(-0.15, rel=0.05)
    assert hop_detected(-0.01, [g])  # observed damping < 0 alone is a hop


def _unstable_model(damping_n_s_per_m, speed_kmh):
    overrides = dict(UNSTABLE, **{"truck.tyre_damping_front_n_s_per_m": damping_n_s_per_m,
                                  "truck.tyre_damping_rear_n_s_per_m": damping_n_s_per_m})
    vp = load_truck(None, overrides)[0].at_payload(227e3)
    return truck_model(vp, operating_point(vp, speed_kmh / 3.6, grade_percent_to_rad(-16.0)), blocking_flags=0xF7)


def _first_detection(model, road_class, seed=1):
    """The unstable mode kicked by 1 mm at t = 0 (onset), lift-off on; the detector streamed over both IMU channels
    at the model's hop frequency. Returns (sigma, detection time or None, growth read then)."""
    w, V = np.linalg.eig(model.state_matrix)
    i = int(np.argmax(np.where(w.imag > 0, w.real, -np.inf)))
    sigma, f_hz = float(w[i].real), float(w[i].imag / (2 * np.pi))
    y0 = 1e-3 * np.real(V[:, i] / V[np.argmax(np.abs(V[:2, i])), i])
    duration = min(3.0 / sigma + 5.0, 70.0)
    road = (zero_road(duration, RATE_HZ) if road_class is None
            else iso8608_road(road_class, model.speed_mps, model.wheelbase_m, duration, RATE_HZ, seed=seed))
    r = simulate(model, road, y0, lift_off=True, rtol=1e-6)
    imu = imu_measurement(r, noise=DEFAULT_IMU_NOISE, rng=seed)
    channels = (imu.accel_z_mps2, -imu.gyro_y_rad_s)
    win, step = int(WINDOW_S * RATE_HZ), int(STEP_S * RATE_HZ)
    for k in range(step, r.t_s.size + 1, step):
        for x in channels:
            g = envelope_growth(x[max(0, k - win):k], RATE_HZ, f_hz)
            if g.is_hop:
                return sigma, k / RATE_HZ, g.growth_rate_per_s
    return sigma, None, math.nan


@pytest.mark.parametrize("damping, speed_kmh, road_class", [
    (5000.0, 40.0, None), (5000.0, 56.0, None), (5000.0, 70.0, None), (0.0, 70.0, None),
    (5000.0, 56.0, "A"), (0.0, 70.0, "A"),
])
def test_fires_on_every_unstable_run_before_three_e_folds(damping, speed_kmh, road_class):
    sigma, t_detect, read = _first_detection(_unstable_model(damping, speed_kmh), road_class)
    print(f"c {damping:g} N s/m, {speed_kmh:g} km/h, road {road_class}: sigma {sigma:.3f} 1/s, deadline 3/sigma "
          f"{3 / sigma:.1f} s, detected at {t_detect} s ({sigma * (t_detect or math.inf):.2f} e-folds), "
          f"growth read {read:.3f} 1/s")
    assert sigma > 0.05
    assert t_detect is not None and t_detect < 3.0 / sigma
    if road_class is None:  # on a road the first detection also sees the road-forced build-up from rest
        assert read == pytest.approx(sigma, rel=0.2)


@pytest.mark.parametrize("road_class", ["C", "D", "E"])
def test_quiet_on_a_stable_lightly_damped_truck(road_class):
    """zeta 0.02 (the loaded truck's bounce mode; pitch 0.015), 10 simulated minutes per class: no window fires
    at either mode's frequency on either channel (bench/modal_id_bench.py runs >= 10 hours)."""
    model = passive_truck_at_zeta(0.02)
    modes = model_modes(model)
    y = imu_window(model, 600.0, RATE_HZ, road_class=road_class, seed={"C": 11, "D": 12, "E": 13}[road_class])
    win, step = int(WINDOW_S * RATE_HZ), int(1.0 * RATE_HZ)
    fired, worst = 0, -math.inf
    for k in range(win, y.shape[0] + 1, step):  # from the first full window: the run starts at rest
        for mode in modes.values():
            for x in y[k - win:k].T:
                g = envelope_growth(x, RATE_HZ, mode.frequency_hz)
                assert g.ok
                fired += g.is_hop
                worst = max(worst, g.growth_rate_per_s)
    print(f"class {road_class}: {fired} firing windows; largest growth read {worst:.3f} 1/s")
    assert fired == 0


def test_bad_windows_give_a_reason_not_a_hop():
    x = _synthetic(0.2)
    cases = {"short": (x[:300], RATE_HZ, 1.2), "nan": (np.where(np.arange(x.size) == 5, np.nan, x), RATE_HZ, 1.2),
             "constant": (np.full(3000, 9.81), RATE_HZ, 1.2), "rate": (x, 0.0, 1.2), "frequency": (x, RATE_HZ, -1.0),
             "nyquist": (x, RATE_HZ, 49.0)}
    for name, (sig, rate, f) in cases.items():
        g = envelope_growth(sig, rate, f)
        assert not g.ok and not g.is_hop and g.reason and math.isnan(g.growth_rate_per_s), name
    bad = envelope_growth(x, RATE_HZ, 1.2, EnvelopeOptions(method="fft"))
    assert not bad.ok and "method" in bad.reason
