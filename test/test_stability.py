"""Matrices, eigenvalues, damping ratios and the verdict (docs/model.md §3-4)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from oracles import fast_class, state_matrix_6

from hop_monitor.model.dynamics import Matrices, eigenvalues, matrices, state_matrix
from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.stability import (ModelOptions, StabilityClass, classify, damping_ratio, evaluate,
                                   undamped_criteria)


def _model(truck, payload=227e3, speed=12.0, grade=8.0, **changes):
    vp = truck.at_payload(payload).replace(**changes)
    op = operating_point(vp, speed, grade_percent_to_rad(grade))
    return vp, op, matrices(vp, op)


def _sorted(z):
    z = np.asarray(z)
    return z[np.lexsort((np.round(z.imag, 9), np.round(z.real, 9)))]


def test_six_state_has_exact_zero_and_five_state_keeps_the_rest(truck):
    for grade in (-14.0, -4.0, 0.0, 4.0):
        _, _, mx = _model(truck, grade=grade)
        e6 = np.linalg.eigvals(state_matrix_6(mx))
        e5 = np.linalg.eigvals(state_matrix(mx))
        i0 = np.argmin(np.abs(e6))
        assert abs(e6[i0]) < 1e-9 * np.max(np.abs(e6))
        assert_allclose(_sorted(np.delete(e6, i0)), _sorted(e5), rtol=1e-9, atol=1e-9)


def test_undamped_eigenvalues_are_the_closed_form_quartic_roots(truck):
    for payload, grade in [(0.0, -10.0), (227e3, 8.0), (227e3, -16.0), (100e3, 3.0)]:
        _, _, mx = _model(truck, payload=payload, grade=grade)
        und = Matrices(mx.mass_diag, np.zeros_like(mx.damping), mx.stiffness)
        e5 = np.linalg.eigvals(state_matrix(und))
        m, I = mx.mass_diag[0], mx.mass_diag[1]
        K = mx.stiffness
        k11, k12, k21, k22 = K[0, 0], K[0, 1], K[1, 0], K[1, 1]
        # m I s^4 + (m k22 + I k11) s^2 + (k11 k22 - k12 k21) = 0   (docs/model.md §4)
        quartic = np.roots([m * I, 0.0, m * k22 + I * k11, 0.0, k11 * k22 - k12 * k21])
        nonzero = e5[np.abs(e5) > 1e-6]
        assert len(nonzero) == 4  # the fifth is the x' root, 0 without damping
        assert_allclose(_sorted(nonzero), _sorted(quartic), rtol=1e-8, atol=1e-8)


def test_D_sign_predicts_undamped_flutter():
    """D < 0: s^2 complex, a root in the right half plane; D > 0: all on the axis."""
    rng = np.random.default_rng(7)
    m, I = 3e5, 4e6
    seen = {True: 0, False: 0}
    for _ in range(400):
        k11, k22 = rng.uniform(5e6, 3e7), rng.uniform(5e7, 3e8)
        k12, k21 = rng.uniform(-4e7, 4e7), rng.uniform(-4e7, 4e7)
        if k11 * k22 - k12 * k21 <= 0:
            continue  # divergence, not flutter: outside what D speaks of
        K = np.zeros((3, 3))
        K[:2, :2] = [[k11, k12], [k21, k22]]
        mx = Matrices(np.array([m, I, m]), np.zeros((3, 3)), K)
        D, _ = undamped_criteria(mx)
        e = np.linalg.eigvals(state_matrix(mx))
        stable = np.max(e.real) < 1e-6 * np.max(np.abs(e))
        assert stable == bool(D > 0)
        seen[bool(D > 0)] += 1
    assert seen[True] > 20 and seen[False] > 20


@pytest.mark.parametrize("zeta,wn", [(0.02, 3.0), (0.049, 10.0), (0.3, 7.5), (0.9, 1.2)])
def test_one_dof_oscillator_through_the_damping_code(zeta, wn):
    m = 2.0
    k, c = m * wn**2, 2 * zeta * wn * m
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    e = eigenvalues(A)
    assert_allclose(damping_ratio(e), [zeta, zeta], rtol=1e-12)
    q = classify(e, zeta_sm=0.05)
    assert_allclose(q["zeta_min"], zeta, rtol=1e-12)
    assert_allclose(q["frequency_hz"], wn * np.sqrt(1 - zeta**2) / (2 * np.pi), rtol=1e-12)
    assert_allclose(q["growth_rate_per_s"], -zeta * wn, rtol=1e-12)
    expected = StabilityClass.POTENTIALLY_UNSTABLE if zeta < 0.05 else StabilityClass.STABLE
    assert q["class"] == expected


def test_decoupled_system_has_closed_form_modes():
    m, I = 1e5, 8e5
    kz, kt, cz, ct, cx = 4e6, 6e7, 6e4, 9e5, 2e4
    mx = Matrices(np.array([m, I, m]), np.diag([cz, ct, cx]), np.diag([kz, kt, 0.0]))
    e = eigenvalues(state_matrix(mx))
    zeta = damping_ratio(e)
    expected = sorted([cz / (2 * np.sqrt(kz * m))] * 2 + [ct / (2 * np.sqrt(kt * I))] * 2)
    osc = np.abs(e.imag) > 0
    assert_allclose(np.sort(zeta[osc]), expected, rtol=1e-10)
    assert_allclose(e[~osc].real, [-cx / m], rtol=1e-10)  # the fore-aft root: x' decays at c/m
    q = classify(e, 0.05)
    assert_allclose(q["zeta_min"], min(expected), rtol=1e-10)


def test_zero_root_is_not_a_mode_and_never_divides_by_zero():
    e = np.array([0.0 + 0.0j, -1.0 + 2.0j, -1.0 - 2.0j])
    with np.errstate(all="raise"):
        z = damping_ratio(e)
        q = classify(e, 0.05)
    assert np.isnan(z[0])
    assert_allclose(q["zeta_min"], 1 / np.sqrt(5))
    assert q["class"] == StabilityClass.STABLE


def test_real_growing_root_is_unstable_with_zeta_minus_one():
    q = classify(np.array([0.3 + 0j, -1.0 + 4.0j, -1.0 - 4.0j]), 0.05)
    assert q["class"] == StabilityClass.UNSTABLE
    assert q["zeta_min"] == -1.0 and q["frequency_hz"] == 0.0 and q["growth_rate_per_s"] == 0.3


def test_verdict_classes_follow_eigenvalues(truck):
    """Sweep payload/speed/grade/stiffness: class is exactly the §4 rule on the eigenvalues."""
    rng = np.random.default_rng(3)
    n = 4000
    vp = truck.at_payload(rng.uniform(0, 227e3, n)).replace(
        k_rear_n_per_m=4 * rng.uniform(1e6, 6e6, n), k_front_n_per_m=2 * rng.uniform(1e6, 6e6, n),
        c_rear_n_s_per_m=4 * rng.uniform(5e3, 12e3, n), c_front_n_s_per_m=2 * rng.uniform(5e3, 12e3, n),
        h_m=rng.uniform(2.5, 5.9, n))
    v = evaluate(vp, rng.uniform(8, 15.6, n), np.arctan(rng.choice([-0.16, -0.14, 0.1, 0.16], n)))
    feasible = v.stability_class != StabilityClass.INFEASIBLE
    e = v.eigenvalues[feasible]
    zeta = -e.real / np.abs(e)
    unstable = (e.real > 0).any(axis=1)
    potential = ((np.abs(e.imag) > 0) & (zeta <= 0.05)).any(axis=1) & ~unstable
    cls = v.stability_class[feasible]
    assert_array_equal(cls == StabilityClass.UNSTABLE, unstable)
    assert_array_equal(cls == StabilityClass.POTENTIALLY_UNSTABLE, potential)
    assert_allclose(v.margin[feasible], v.zeta_min[feasible] - 0.05)
    assert unstable.sum() > 0 and potential.sum() > 0 and (cls == 0).sum() > 0  # all classes occur


def test_vectorised_path_equals_per_case_loop_to_the_bit(truck):
    rng = np.random.default_rng(11)
    n = 3000
    payload = rng.uniform(0, 227e3, n)
    speed, grade, accel = rng.uniform(1, 16, n), np.arctan(rng.uniform(-0.18, 0.18, n)), rng.uniform(-0.5, 0.5, n)
    kr = 4 * rng.uniform(1e6, 6e6, n)
    opts = ModelOptions(full_pitch=True)
    batch = evaluate(truck.at_payload(payload).replace(k_rear_n_per_m=kr), speed, grade, accel, opts)
    for i in range(0, n, 7):
        one = evaluate(truck.at_payload(payload[i]).replace(k_rear_n_per_m=kr[i]), speed[i], grade[i], accel[i], opts)
        assert one.stability_class == batch.stability_class[i]
        assert_array_equal(one.eigenvalues, batch.eigenvalues[i])
        assert_array_equal(one.margin, batch.margin[i])
        assert_array_equal(one.frequency_hz, batch.frequency_hz[i])


def test_full_pitch_terms_change_only_K21_K22(truck):
    vp, op, mx = _model(truck)
    full = matrices(vp, op, full_pitch=True)
    dK = full.stiffness - mx.stiffness
    assert_allclose(dK[1, 0], op.mu * op.load_rear_n)
    assert_allclose(dK[1, 1], -vp.rho * vp.a_m * op.load_front_n + vp.rho * vp.b_m * op.load_rear_n)
    dK[1, 0] = dK[1, 1] = 0
    assert np.all(dK == 0) and np.all(full.damping == mx.damping)


def test_more_tyre_damping_raises_the_margin(truck):
    """docs/model.md §6: more tyre damping always reduces instability."""
    c = np.linspace(5e3, 55e3, 11)
    v = evaluate(truck.at_payload(227e3).replace(c_rear_n_s_per_m=4 * c, c_front_n_s_per_m=2 * c),
                 12.0, grade_percent_to_rad(-12.0))
    assert np.all(np.diff(v.zeta_min) > 0)


def test_infeasible_cases_get_nan_margin_and_no_class(truck):
    v = evaluate(truck.at_payload(227e3), 15.0, grade_percent_to_rad(16.0))  # far over the power limit
    assert v.stability_class == StabilityClass.INFEASIBLE and np.isnan(v.margin)
    advisory = evaluate(truck.at_payload(227e3), 15.0, grade_percent_to_rad(16.0),
                        options=ModelOptions(power_limit_infeasible=False))
    assert advisory.stability_class != StabilityClass.INFEASIBLE and np.isfinite(advisory.margin)


def test_prepared_fast_routes_agree_with_eigenvalues(truck):
    from hop_monitor.model.stability import finish, prepare
    rng = np.random.default_rng(8)
    n = 2000
    vp = truck.at_payload(rng.uniform(0, 227e3, n)).replace(
        k_front_n_per_m=2 * rng.uniform(1e6, 6e6, n), c_rear_n_s_per_m=4 * rng.uniform(5e3, 30e3, n))
    p = prepare(vp, rng.uniform(2, 15.6, n), np.arctan(rng.uniform(-0.16, 0.16, n)), 0.0,
                ModelOptions(power_limit_infeasible=False))
    v = finish(p)
    assert_array_equal(fast_class(p), v.stability_class)
    # margin > 0 is exactly class STABLE
    assert_array_equal(v.margin > 0, v.stability_class == StabilityClass.STABLE)
    for sl in (slice(0, 243), slice(500, 520), slice(1000, 1001)):
        assert p.take(sl).worst_margin() == pytest.approx(np.nanmin(v.margin[sl]), abs=1e-8)
