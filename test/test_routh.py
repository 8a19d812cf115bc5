"""The eigenvalue-free classifier against polynomials with known roots and against the eigen route."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hop_monitor.model.routh import classify_batch, cos_table, hurwitz5, hurwitz10, quintic, rotated
from hop_monitor.model.dynamics import state_matrix
from hop_monitor.model.stability import ModelOptions, evaluate


def _coeffs(roots):
    """Ascending real coefficients of prod (s - r)."""
    return np.real(np.poly(roots))[::-1]


def test_routh_matches_roots_on_random_polynomials():
    rng = np.random.default_rng(0)
    for deg, fn in ((5, hurwitz5), (10, hurwitz10)):
        seen = [0, 0]
        for _ in range(3000):
            pairs = [complex(rng.normal(-0.4, 1.0), abs(rng.normal(0, 3))) for _ in range(deg // 2)]
            roots = pairs + [p.conjugate() for p in pairs] + ([rng.normal(-0.5, 1.0)] if deg % 2 else [])
            c = _coeffs(roots)
            stable = max(r.real for r in roots) < 0
            assert fn(*c) == stable, roots
            seen[stable] += 1
        assert min(seen) > 100  # both outcomes exercised


def test_quintic_is_the_characteristic_polynomial(truck):
    v = evaluate(truck.at_payload(227e3), 12.0, math.atan(-0.12))
    mx = v.mx
    m, I = float(mx.mass_diag[0]), float(mx.mass_diag[1])
    a = quintic(m, I, mx.damping.reshape(9), mx.stiffness.reshape(9))
    roots = np.roots(list(a)[::-1])
    eig = np.linalg.eigvals(state_matrix(mx))
    assert np.allclose(np.sort_complex(roots), np.sort_complex(eig), rtol=1e-8)


@pytest.mark.parametrize("zeta_sm", [0.02, 0.05, 0.1])
def test_rotated_product_detects_exactly_the_zeta_sector(zeta_sm):
    """A pair at zeta just below / above zeta_SM flips the degree-10 test."""
    for zeta, expect in ((zeta_sm * 0.98, False), (zeta_sm * 1.02, True)):
        wn = 7.0
        s = complex(-zeta * wn, wn * math.sqrt(1 - zeta * zeta))
        roots = [s, s.conjugate(), complex(-2, 9), complex(-2, -9), -1.5]
        b = _coeffs(roots)
        r = rotated(*b, *cos_table(zeta_sm)[1:])
        assert hurwitz10(*r) == expect
        # r's roots are the roots of p rotated by +-phi
        phi = math.asin(zeta_sm)
        rot = np.concatenate([np.array(roots) * np.exp(1j * phi), np.array(roots) * np.exp(-1j * phi)])
        assert np.allclose(np.sort_complex(np.roots(list(r)[::-1])), np.sort_complex(rot), atol=1e-6)


def test_fast_class_equals_eigen_class_on_random_cases(truck):
    rng = np.random.default_rng(4)
    n = 60_000
    vp = truck.at_payload(rng.choice([0.0, 227e3], n)).replace(
        k_front_n_per_m=2 * rng.uniform(1e6, 6e6, n), k_rear_n_per_m=4 * rng.uniform(1e6, 6e6, n),
        c_front_n_s_per_m=2 * rng.uniform(5e3, 20e3, n), c_rear_n_s_per_m=4 * rng.uniform(5e3, 20e3, n),
        iyy_kg_m2=rng.uniform(5e5, 8e6, n), h_m=rng.uniform(2.5, 5.9, n))
    for full_pitch in (False, True):
        v = evaluate(vp, rng.uniform(8, 15.6, n), np.arctan(rng.uniform(-0.16, 0.16, n)), 0.0,
                     ModelOptions(full_pitch=full_pitch))
        ok = v.stability_class != 3
        fast = classify_batch(v.mx.mass_diag[ok], v.mx.damping[ok], v.mx.stiffness[ok], 0.05)
        slow = v.stability_class[ok]
        assert np.bincount(slow, minlength=3)[2] >= 5  # the sample reaches unstable cases
        assert np.array_equal(fast, slow)
