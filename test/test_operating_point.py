"""Operating point and feasibility (docs/model.md §2)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hop_monitor.model.operating_point import (TRACTION_ASYMPTOTE, Feasibility, grade_percent_to_rad,
                                         operating_point)
from hop_monitor.model.truck import GRAVITY_MPS2, load_truck

GRADES = np.linspace(-16, 16, 9)


@pytest.mark.parametrize("payload_kg", [0.0, 113_500.0, 227_000.0])
def test_static_equilibrium_residuals_vanish(truck, payload_kg):
    vp = truck.at_payload(payload_kg)
    beta = grade_percent_to_rad(GRADES)
    op = operating_point(vp, 10.0, beta)
    W, rho = vp.mass_kg * GRAVITY_MPS2, vp.rho
    h_f, h_r = vp.h_m - vp.r_front_m, vp.h_m - vp.r_rear_m
    F, Nf, Nr = op.force_rear_n, op.load_front_n, op.load_rear_n
    # the three equilibrium equations of docs/model.md §2
    r1 = F - rho * Nf - rho * Nr - W * np.sin(beta)
    r2 = W * np.cos(beta) - Nf - Nr
    r3 = Nf * vp.a_m - Nr * vp.b_m + F * vp.h_m - rho * Nr * h_r - rho * Nf * h_f
    assert_allclose(r1, 0, atol=1e-6 * W)
    assert_allclose(r2, 0, atol=1e-6 * W)
    assert_allclose(r3, 0, atol=1e-6 * W * vp.h_m)
    assert_allclose(Nf + Nr, W * np.cos(beta), rtol=1e-12)


def test_closed_form_equals_linear_solve(truck):
    rng = np.random.default_rng(1)
    for _ in range(50):
        vp = truck.at_payload(rng.uniform(0, 227e3)).replace(rho=rng.uniform(0.01, 0.05),
                                                             h_m=rng.uniform(2.5, 5.9))
        beta = np.arctan(rng.uniform(-0.16, 0.16))
        ax = rng.uniform(-1, 1)
        op = operating_point(vp, 8.0, beta, ax)
        W, m, rho = vp.mass_kg * GRAVITY_MPS2, vp.mass_kg, vp.rho
        h_f, h_r = vp.h_m - vp.r_front_m, vp.h_m - vp.r_rear_m
        # unknowns (F_r0, N_f0, N_r0); grade term with the a_x extension
        A = np.array([[1.0, -rho, -rho], [0.0, 1.0, 1.0], [vp.h_m, vp.a_m - rho * h_f, -vp.b_m - rho * h_r]])
        rhs = np.array([W * np.sin(beta) + m * ax, W * np.cos(beta), 0.0])
        F, Nf, Nr = np.linalg.solve(A, rhs)
        assert_allclose([op.force_rear_n, op.load_front_n, op.load_rear_n], [F, Nf, Nr], rtol=1e-10)


def test_slip_sign_follows_drive_or_retard(truck):
    vp = truck.at_payload(227e3)
    op = operating_point(vp, 8.0, grade_percent_to_rad(GRADES))
    driving = op.force_rear_n > 0
    assert driving.any() and (~driving).any()
    assert np.all(op.slip[driving] > 0)
    assert np.all(op.slip[~driving] < 0)
    # wheel turns slower than free rolling when retarding, faster when driving
    free = 8.0 / vp.r_rear_m
    assert np.all(op.wheel_speed_rad_s[driving] > free) and np.all(op.wheel_speed_rad_s[~driving] < free)


def test_slip_solves_traction_curve_and_lambda_is_its_derivative(truck):
    vp = truck.at_payload(100e3)
    op = operating_point(vp, 8.0, grade_percent_to_rad(GRADES))
    C, s = op.wheel_numeric, op.slip
    mu_g = lambda s_: TRACTION_ASYMPTOTE * (1 - np.exp(-C * s_)) + vp.rho  # noqa: E731
    assert_allclose(mu_g(s), op.mu, rtol=1e-10, atol=1e-12)
    ds = 1e-6
    fd = (mu_g(s + ds) - mu_g(s - ds)) / (2 * ds)
    assert_allclose(op.traction_slope, fd, rtol=1e-7)


def test_traction_limit_flags_beyond_curve_maximum(truck):
    # narrow tyres: small wheel numeric C, so the curve tops out low
    vp = truck.at_payload(0.0).replace(tyre_width_m=0.08)
    op = operating_point(vp, 5.0, grade_percent_to_rad(30.0))
    assert op.mu > TRACTION_ASYMPTOTE * (1 - np.exp(-op.wheel_numeric)) + vp.rho
    assert op.flags & Feasibility.TRACTION_LIMIT
    assert np.isnan(op.slip)
    ok = operating_point(vp, 5.0, grade_percent_to_rad(5.0))
    assert not ok.flags & Feasibility.TRACTION_LIMIT and np.isfinite(ok.slip)


def test_wheel_lift_flags():
    from hop_monitor.model.truck import default_truck
    vp = default_truck().at_payload(0.0).replace(h_m=12.0)
    op = operating_point(vp, 5.0, grade_percent_to_rad([60.0, -60.0, 0.0]))
    assert op.flags[0] & Feasibility.FRONT_WHEEL_LIFT  # steep climb unloads the front
    assert op.flags[1] & Feasibility.REAR_WHEEL_LIFT  # steep descent unloads the rear
    assert op.flags[2] == 0


def test_invalid_speed_is_flagged_not_computed(truck):
    vp = truck.at_payload(0.0)
    op = operating_point(vp, np.array([np.nan, np.inf, -1.0, 0.0, 5.0]), 0.0)
    assert list(op.flags & Feasibility.INVALID_INPUT) == [16, 16, 0, 0, 0]
    assert list(op.flags & Feasibility.BELOW_MIN_SPEED) == [0, 0, 32, 32, 0]
    assert np.isnan(op.slip[:4]).all() and np.isfinite(op.slip[4])


def test_reference_grid_corners_feasibility_matches_formulas(truck):
    """docs/model.md §5 corners: flags equal an independent evaluation of each check."""
    P_max, n_r = 1.864e6, 4
    for payload, (a_lo, a_hi), _iyy_range in [(0.0, (2.950, 3.186), (5e5, 3e6)),
                                                 (227e3, (3.540, 4.130), (2e6, 8e6))]:
        base = truck.at_payload(payload)
        for g, V, rho, h, a in itertools.product((-16, 16), (8 / 3.6, 56.3 / 3.6), (0.01, 0.05),
                                                 (2.531, 5.905), (a_lo, a_hi)):
            vp = base.replace(rho=rho, h_m=h, a_m=a, b_m=5.9 - a)
            beta = np.arctan(g / 100)
            op = operating_point(vp, V, beta)
            W = vp.mass_kg * GRAVITY_MPS2
            F = W * (np.sin(beta) + rho * np.cos(beta))
            Nr = W * (a * np.cos(beta) + h * np.sin(beta)) / 5.9  # r_f = r_r: h_f = h_r
            Nr += W * rho * np.cos(beta) * (h - (h - 1.687)) / 5.9
            C = 400e3 * 1.117 * 3.562 / (Nr / n_r)
            mu = F / Nr
            s = -np.log(1 - (mu - rho) / 1.02) / C
            power = F * V / (1 - s)
            assert op.flags & Feasibility.FRONT_WHEEL_LIFT == 0  # published: 0 wheel lift
            assert op.flags & Feasibility.REAR_WHEEL_LIFT == 0
            assert bool(op.flags & Feasibility.TRACTION_LIMIT) == bool(mu > 1.02 * (1 - np.exp(-C)) + rho)
            assert bool(op.flags & Feasibility.POWER_LIMIT) == bool(power > P_max), (g, V, rho, h, a)
        # sanity of the mapping itself: uphill at top speed is over the power limit
        assert operating_point(base, 56.3 / 3.6, np.arctan(0.16)).flags & Feasibility.POWER_LIMIT


def test_power_check_without_slip_is_F_times_V(truck):
    vp = truck.at_payload(227e3)
    op = operating_point(vp, 10.0, grade_percent_to_rad(4.0), power_includes_slip=False)
    assert_allclose(op.power_w, op.force_rear_n * 10.0)
    with_slip = operating_point(vp, 10.0, grade_percent_to_rad(4.0))
    assert with_slip.power_w > op.power_w  # positive slip: the wheel turns faster than V / r


def test_retarding_power_limit_applies_only_when_configured(truck):
    vp = truck.at_payload(227e3)
    beta = grade_percent_to_rad(-12.0)
    assert operating_point(vp, 15.0, beta).flags == 0
    limited = vp.replace(retarding_power_max_w=2e6)
    assert operating_point(limited, 15.0, beta).flags & Feasibility.POWER_LIMIT


def test_acceleration_raises_rear_load_like_grade(truck):
    vp = truck.at_payload(227e3)
    a_x = 0.5
    accel = operating_point(vp, 10.0, 0.0, a_x)
    # m a_x enters exactly where W sin(beta) does (docs/model.md eq. 2.19)
    beta_eq = np.arcsin(a_x / GRAVITY_MPS2)
    W = vp.mass_kg * GRAVITY_MPS2
    assert_allclose(accel.force_rear_n, W * (np.sin(beta_eq) + vp.rho), rtol=1e-12)
    assert accel.load_rear_n > operating_point(vp, 10.0, 0.0).load_rear_n


def test_wheel_based_speed_is_the_same_physics_at_the_ground_speed_it_implies():
    """A wheel-based speed V0 = omega r_r: omega_r0 = V0 / r_r and the truck's ground speed is
    V0 (1 - s_r0); evaluated there, the ground-speed form gives the same operating point and matrices."""
    from hop_monitor.model.dynamics import matrices

    truck, _ = load_truck()
    vp = truck.at_payload(np.array([0.0, 120e3, 227e3]))
    V0, beta = 10.0, np.arctan(0.12)
    wheel = operating_point(vp, V0, beta, 0.3, speed_kind="wheel")
    np.testing.assert_allclose(wheel.wheel_speed_rad_s, V0 / truck.rolling_radius_rear_m, rtol=1e-15)
    np.testing.assert_allclose(wheel.speed_mps, V0 * (1 - wheel.slip), rtol=1e-15)
    assert np.all(wheel.slip > 0) and np.all(wheel.speed_mps < V0)
    ground = operating_point(vp, wheel.speed_mps, beta, 0.3)
    for f in ("slip", "wheel_speed_rad_s", "power_w", "load_rear_n", "traction_slope"):
        np.testing.assert_allclose(getattr(ground, f), getattr(wheel, f), rtol=1e-12, err_msg=f)
    mw, mg = matrices(vp, wheel), matrices(vp, ground)
    np.testing.assert_allclose(mw.damping, mg.damping, rtol=1e-12)
    np.testing.assert_allclose(mw.stiffness, mg.stiffness, rtol=1e-12)


def test_wheel_based_power_check_is_f_times_v0_whatever_a_and_h():
    """With the table speed as wheel speed the power check is P = F_r0 V0 (r_r omega_r0 = V0): it does not
    depend on the CG position a or height h, which only move the axle loads and so the slip; with a
    ground speed it does (through 1/(1 - s))."""
    truck, _ = load_truck()
    base = truck.at_payload(227e3)
    a = np.linspace(3.54, 4.13, 5)[:, None]
    h = np.linspace(2.531, 5.905, 5)[None, :]
    vp = base.replace(a_m=a, b_m=truck.wheelbase_m - a, h_m=h)
    V0, beta = 12.0, np.arctan(0.08)
    wheel = operating_point(vp, V0, beta, speed_kind="wheel")
    F = wheel.force_rear_n
    np.testing.assert_allclose(wheel.power_w, F * V0 / base.efficiency, rtol=1e-14)
    assert np.ptp(wheel.power_w) <= 1e-9 * wheel.power_w.max()
    ground = operating_point(vp, V0, beta)
    assert np.ptp(ground.power_w) > 1e-4 * ground.power_w.max()


def test_unknown_speed_kind_is_named():
    truck, _ = load_truck()
    with pytest.raises(ValueError, match="speed_kind 'gps'"):
        operating_point(truck.at_payload(0.0), 10.0, 0.0, speed_kind="gps")
