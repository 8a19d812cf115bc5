"""The time response (hop_monitor.sim.response): the model's own matrices, free decay at the eigenvalues, the
road input's invariant, rest stays rest, growth at sigma bounded by lift-off, spectrum peaks at the modes."""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.optimize
import scipy.signal
from numpy.testing import assert_allclose, assert_array_equal

from hop_monitor.model.dynamics import matrices, state_matrix
from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.truck import load_truck
from hop_monitor.sim.response import passive_model, settled_state, simulate, truck_model
from hop_monitor.sim.road import iso8608_road, step_road, zero_road

ADVISORY_POWER = 0xF7  # every Feasibility bit but POWER_LIMIT blocks
# the "unstable" synth scenario's truck (bags/scenarios.py): worn, lightly damped tyres, front stiffer
UNSTABLE = {"truck.tyre_damping_front_n_s_per_m": 5000.0, "truck.tyre_damping_rear_n_s_per_m": 5000.0,
            "truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
            "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}


def _model(speed_kmh=40.0, grade_percent=-10.0, payload_t=227.0, overrides=None):
    truck, _ = load_truck(None, overrides or {})
    vp = truck.at_payload(payload_t * 1e3)
    op = operating_point(vp, speed_kmh / 3.6, grade_percent_to_rad(grade_percent))
    return vp, op, truck_model(vp, op, full_pitch=True, blocking_flags=ADVISORY_POWER)


def _mode_initial_state(model, index, amplitude):
    """A real initial state that excites one eigenvalue pair only: Re of its eigenvector."""
    w, V = np.linalg.eig(model.state_matrix)
    v = V[:, index]
    y0 = np.real(v / v[np.argmax(np.abs(v[:2]))])
    return w[index], amplitude * y0


def _fit_damped(t, x, s_guess):
    """Least-squares fit of A e^{sigma t} cos(omega t + phi) (omega = 0: A e^{sigma t})."""
    if abs(s_guess.imag) == 0:
        f = lambda t, A, sig: A * np.exp(sig * t)  # noqa: E731
        p, _ = scipy.optimize.curve_fit(f, t, x, p0=(x[0], s_guess.real * 0.9))
        return complex(p[1], 0.0)
    f = lambda t, A, sig, om, ph: A * np.exp(sig * t) * np.cos(om * t + ph)  # noqa: E731
    p, _ = scipy.optimize.curve_fit(f, t, x, p0=(np.max(np.abs(x)), s_guess.real * 0.9, abs(s_guess.imag) * 0.98, 0.0))
    return complex(p[1], abs(p[2]))


def test_uses_the_models_own_matrices():
    vp, op, m = _model()
    mx = matrices(vp, op, full_pitch=True)
    assert_array_equal(m.matrices.stiffness, mx.stiffness.reshape(3, 3))
    assert_array_equal(m.matrices.damping, mx.damping.reshape(3, 3))
    assert_array_equal(m.state_matrix, state_matrix(mx).reshape(5, 5))


def test_road_enters_through_the_tyre_terms():
    """B_k: the front tyres' share of K's z column is k_f (1, -a + rho h_f, rho) (docs/model.md eq. 3.5 by hand);
    the columns sum to -K(:, z); B_c likewise with C; the tyre shares factor as k g w^T."""
    vp, op, m = _model()
    k_f, a, rho, h_f = vp.k_front_n_per_m, float(vp.a_m), vp.rho, float(vp.h_m) - vp.r_front_m
    assert_allclose(m.road_stiffness[:, 0], -k_f * np.array([1.0, -a + rho * h_f, rho]), rtol=1e-12)
    assert_allclose(m.road_stiffness.sum(axis=1), -m.matrices.stiffness[:, 0], rtol=1e-12)
    assert_allclose(m.road_damping.sum(axis=1), -m.matrices.damping[:, 0], rtol=1e-12)
    b, mu, h, h_r = float(vp.b_m), float(op.mu), float(vp.h_m), float(vp.h_m) - vp.r_rear_m
    e = mu * h - rho * h_r  # eq. 3.3
    assert_allclose(m.rear.direction, [1.0, b - e, -(mu - rho)], rtol=1e-12)
    assert_allclose(m.front.arm, [1.0, -a]) and assert_allclose(m.rear.arm, [1.0, b])
    # the full pitch equation's drive-force arm (K21 += mu N_r) rides on the rear road
    assert m.rear.load_stiffness[1, 0] == pytest.approx(mu * float(op.load_rear_n), rel=1e-12)


def test_linear_rates_are_A_y_plus_B_u():
    _, _, m = _model()
    rng = np.random.default_rng(0)
    y, v = rng.standard_normal((5, 50)) * 0.01, rng.standard_normal((4, 50)) * 0.01
    dy, _, _ = m.rates(y, v, lift_off=False)
    assert_allclose(dy, m.state_matrix @ y + m.input_matrix @ v, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("which", ["hop", "second", "real"])
def test_free_decay_recovers_each_mode(which):
    """Free decay from one mode's initial condition: the fitted sigma and omega are the eigenvalue's, +-1 %."""
    _, _, m = _model()
    w = np.linalg.eigvals(m.state_matrix)
    osc = sorted([i for i in range(5) if w[i].imag > 0], key=lambda i: -w[i].real)
    index = {"hop": osc[0], "second": osc[1], "real": int(np.flatnonzero(w.imag == 0)[0])}[which]
    s, y0 = _mode_initial_state(m, index, 0.02)
    duration = min(20.0, 6.0 / abs(s.real))
    r = simulate(m, zero_road(duration, 200.0), y0)
    x = r.z_m if abs(y0[0]) >= abs(y0[1]) * 3 else r.theta_rad
    fit = _fit_damped(r.t_s, x, s)
    print(f"{which}: eigenvalue {s:.5f}, fitted {fit:.5f}; errors sigma {fit.real / s.real - 1:+.2e}, "
          f"omega {(fit.imag / abs(s.imag) - 1) if s.imag else 0.0:+.2e}")
    assert fit.real == pytest.approx(s.real, rel=0.01)
    assert fit.imag == pytest.approx(abs(s.imag), rel=0.01)
    # the lift-off integration, with no tyre lifting, agrees with the exact discretisation (to the second-order
    # effect of scaling the load terms by N / N0, which grows with the amplitude: here 1 mm or 1 mrad)
    if which == "real":  # the fore-aft mode: mostly x', whose slip coupling rides on N_r / N_r0 with lift-off
        return
    small = simulate(m, zero_road(duration, 200.0), 0.05 * y0)
    nl = simulate(m, zero_road(duration, 200.0), 0.05 * y0, lift_off=True)
    assert np.all(nl.tyre_force_front_n > 0) and np.all(nl.tyre_force_rear_n > 0)
    for a, b in ((nl.z_m, small.z_m), (nl.theta_rad, small.theta_rad)):
        assert_allclose(a, b, atol=5e-3 * np.max(np.abs(b)))


def test_uniform_step_settles_body_at_minus_U():
    """docs/model.md §9's invariant: a uniform step U under the truck settles it at z = -U, theta = 0 (the body rises
    by U): exactly in the steady state, and in the simulated response."""
    U = 0.05
    for m in (passive_model(_model()[0]), _model(speed_kmh=30.0, grade_percent=0.0)[2]):
        road = step_road(80.0, 100.0, U, start_s=1.0)
        ss = settled_state(m, step_road(1.0, 10.0, U))
        assert_allclose(ss, [-U, 0.0, 0.0, 0.0, 0.0], atol=1e-12)
        r = simulate(m, road)
        assert r.z_m[-1] == pytest.approx(-U, abs=1e-6)
        assert abs(r.theta_rad[-1]) < 1e-7
        assert abs(r.z_m[50]) < 1e-15  # nothing before the step


def test_zero_road_and_zero_state_stay_at_rest():
    _, _, m = _model()
    for lift in (False, True):
        r = simulate(m, zero_road(10.0, 100.0), lift_off=lift)
        assert not np.any(r.states) and not np.any(r.z_accel_mps2) and not np.any(r.x_accel_mps2)
        assert_array_equal(r.tyre_force_front_n, m.front.static_load_n)
        assert_array_equal(r.tyre_force_rear_n, m.rear.static_load_n)


def test_unstable_hop_grows_at_sigma_until_lift_off_bounds_it():
    _, _, m = _model(speed_kmh=56.0, grade_percent=-16.0, overrides=UNSTABLE)
    w = np.linalg.eigvals(m.state_matrix)
    index = int(np.argmax(w.real))
    s, y0 = _mode_initial_state(m, index, 0.001)
    assert s.real > 0.05  # the model says UNSTABLE
    road = zero_road(140.0, 100.0)
    lin = simulate(m, road, y0)
    nl = simulate(m, road, y0, lift_off=True, rtol=1e-6)
    # growth at sigma: the linear response, and the clipped one while small (below 1 cm, long before any tyre
    # leaves the ground; larger, the load terms' N / N0 scaling shows)
    lifted = np.flatnonzero((nl.tyre_force_front_n <= 0) | (nl.tyre_force_rear_n <= 0))
    assert lifted.size, "the tyres never left the ground"
    t_lift = nl.t_s[lifted[0]]
    t_small = nl.t_s[np.argmax(np.abs(nl.z_m) > 0.01)]
    assert t_small < t_lift
    for resp, end in ((lin, 140.0), (nl, t_small)):
        sel = nl.t_s <= end
        fit = _fit_damped(resp.t_s[sel], resp.z_m[sel], s)
        print(f"growth fitted {fit:.5f} vs eigenvalue {s:.5f} (up to t = {end:.1f} s; first lift-off {t_lift:.1f} s)")
        print(f"  errors: sigma {fit.real / s.real - 1:+.2e}, omega {fit.imag / s.imag - 1:+.2e}")
        assert fit.real == pytest.approx(s.real, rel=0.01)
        assert fit.imag == pytest.approx(s.imag, rel=0.01)
    # bounded: a limit cycle whose amplitude no longer grows, far below the linear response
    late, before = nl.t_s >= 120.0, (nl.t_s >= 100.0) & (nl.t_s < 120.0)
    a_late, a_before = np.max(np.abs(nl.z_m[late])), np.max(np.abs(nl.z_m[before]))
    print(f"limit cycle |z| max {a_before:.4f} m (100-120 s), {a_late:.4f} m (120-140 s); "
          f"linear {np.max(np.abs(lin.z_m[late])):.1f} m")
    assert a_late == pytest.approx(a_before, rel=0.05)
    assert a_late < 0.5 < np.max(np.abs(lin.z_m[late]))
    assert np.all(nl.tyre_force_front_n >= 0) and np.all(nl.tyre_force_rear_n >= 0)
    assert np.all(np.isfinite(nl.states))


def _peak_hz(x, fs, lo, hi):
    f, S = scipy.signal.welch(x, fs=fs, nperseg=int(50 * fs))
    sel = np.flatnonzero((f >= lo) & (f <= hi))
    i = sel[np.argmax(S[sel])]
    a, b, c = np.log(S[i - 1: i + 2])  # parabolic interpolation of the log peak
    return f[i] + 0.5 * (a - c) / (a - 2 * b + c) * (f[1] - f[0])


def test_response_spectrum_peaks_at_modal_frequencies():
    """On a class D road (20 min at 50 Hz): the passive truck's vertical and pitch accelerations peak at its bounce
    and pitch frequencies, the operating point's vertical acceleration at the least-damped mode, within 2 %."""
    vp, _, m = _model()
    passive = passive_model(vp)
    e = passive.eigenvalues
    f_modes = np.sort(np.abs(e.imag[e.imag > 0]) / (2 * np.pi))  # (pitch, bounce)
    road = iso8608_road("D", 30 / 3.6, passive.wheelbase_m, 1200.0, 50.0, seed=5)
    r = simulate(passive, road)
    f_bounce = _peak_hz(r.z_accel_mps2, 50.0, 0.3, 3.0)
    f_pitch = _peak_hz(r.theta_accel_rad_s2, 50.0, 0.3, 3.0)
    e = m.eigenvalues
    hop = e[np.argmax(np.where(e.imag > 0, e.real, -np.inf))]
    r2 = simulate(m, iso8608_road("D", m.speed_mps, m.wheelbase_m, 1200.0, 50.0, seed=5))
    f_hop = _peak_hz(r2.z_accel_mps2, 50.0, 0.3, 3.0)
    print(f"passive modes {f_modes} Hz: peaks bounce {f_bounce:.4f}, pitch {f_pitch:.4f}; "
          f"hop mode {abs(hop.imag) / 2 / np.pi:.4f} Hz: peak {f_hop:.4f}")
    assert f_bounce == pytest.approx(f_modes[1], rel=0.02)
    assert f_pitch == pytest.approx(f_modes[0], rel=0.02)
    assert f_hop == pytest.approx(abs(hop.imag) / (2 * np.pi), rel=0.02)


def test_sixty_seconds_at_200_hz_well_under_a_second():
    _, _, m = _model()
    simulate(m, zero_road(1.0, 200.0), np.full(5, 1e-3))  # warm up imports
    t0 = time.perf_counter()
    road = iso8608_road("D", m.speed_mps, m.wheelbase_m, 60.0, 200.0, seed=1)
    r = simulate(m, road)
    elapsed = time.perf_counter() - t0
    print(f"60 s at 200 Hz ({r.t_s.size} samples), road + response: {elapsed * 1e3:.1f} ms")
    assert r.t_s.size == 12001 and np.all(np.isfinite(r.states))
    assert elapsed < 0.5
