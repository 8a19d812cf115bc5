"""Eigenvalue-free stability classification (docs/model.md §4.1), compiled with numba.

With K's third column zero, det(M s^2 + C s + K) = s p(s): p is a real quintic
whose roots are the 5-state eigenvalues. Then

* unstable            <=> p is not Hurwitz (some root has Re s >= 0);
* some zeta <= zeta_SM <=> r is not Hurwitz, where q(w) = p(w e^{j phi}),
  phi = asin(zeta_SM), and r(w) = q(w) conj(q)(w) is real of degree 10:
  r_n = sum_{i+j=n} a_i a_j cos((i - j) phi).  (Rotating by +-phi sends a
  root with zeta <= zeta_SM, and only such a root, into the closed right half.)

Both tests are Routh arrays on the monic coefficients (``monic``), the rotation's cos table
comes from ``cos_multiples`` and the sector test is ``sector_clear``: each exists once, here.
Classes match ``stability.StabilityClass``: 0 stable, 1 potentially
unstable, 2 unstable. Roots exactly on a boundary are measure-zero; near one
the two routes may differ, and the cross-check reports how near.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["quintic", "quintic_entries", "monic", "cos_multiples", "cos_table", "rotated", "hurwitz5", "hurwitz10",
           "hurwitz5_all", "hurwitz10_all", "sector_clear", "classify_one", "classify_batch", "worst_zeta"]


@njit(cache=True, inline="always")
def quintic_entries(m, I, C11, C12, C21, C22, C23, C31, C32, C33, K11, K12, K21, K22, K31, K32):
    """Coefficients a0..a5 of p(s) = det(M s^2 + C s + K) / s from the matrix entries (C13 = 0, K's third
    column 0)."""
    # expand along the first row; the third column is s (0, C23, m s + C33)
    x3 = I * m
    x2 = I * C33 + C22 * m
    x1 = C22 * C33 + K22 * m - C23 * C32
    x0 = K22 * C33 - C23 * K32
    y2 = C21 * m
    y1 = C21 * C33 + K21 * m - C23 * C31
    y0 = K21 * C33 - C23 * K31
    a5 = m * x3
    a4 = m * x2 + C11 * x3
    a3 = m * x1 + C11 * x2 + K11 * x3 - C12 * y2
    a2 = m * x0 + C11 * x1 + K11 * x2 - (C12 * y1 + K12 * y2)
    a1 = C11 * x0 + K11 * x1 - (C12 * y0 + K12 * y1)
    a0 = K11 * x0 - K12 * y0
    return a0, a1, a2, a3, a4, a5


@njit(cache=True, inline="always")
def quintic(m, I, C, K):
    """Coefficients a0..a5 of p(s) = det(M s^2 + C s + K) / s; C, K flat row-major (9,)."""
    return quintic_entries(m, I, C[0], C[1], C[3], C[4], C[5], C[6], C[7], C[8], K[0], K[1], K[3], K[4], K[6], K[7])


@njit(cache=True, inline="always")
def monic(a):
    """b0..b4 of p / a5 (b5 = 1) from a = (a0..a5): the Routh test is scale-invariant, this only keeps the r_n
    of the rotated product (degree 10) moderate. a5 = m^2 I_yy > 0, so each b_k has the sign of a_k."""
    inv5 = 1.0 / a[5]
    return a[0] * inv5, a[1] * inv5, a[2] * inv5, a[3] * inv5, a[4] * inv5


@njit(cache=True, inline="always")
def cos_multiples(z):
    """cos(d phi), d = 1..5, phi = asin(z): the rotation's cos table (docs/model.md §4.1) for sector zeta <= z."""
    phi = math.asin(z)
    return math.cos(phi), math.cos(2 * phi), math.cos(3 * phi), math.cos(4 * phi), math.cos(5 * phi)


def _routh_source(n: int, name: str, branch_free: bool = False) -> str:
    """Straight-line Routh test for degree n on scalars c0..cn (c_n > 0 assumed): True iff Hurwitz.

    Generated once at import; scalar code lets numba keep everything in registers. The branch-free
    form (every condition and-ed, no early return) lets a loop over many polynomials run in SIMD
    lanes; a failed pivot only poisons entries whose result is already False.
    """
    lines = [f"def {name}({', '.join(f'c{k}' for k in range(n + 1))}):"]
    positive = " & ".join(f"(c{k} > 0.0)" for k in range(n))
    lines.append(f"    ok = {positive}" if branch_free else
                 "    if not (" + " and ".join(f"c{k} > 0.0" for k in range(n)) + "):\n        return False")
    rows = [[f"c{n - 2 * j}" for j in range(n // 2 + 1)], [f"c{n - 1 - 2 * j}" for j in range((n - 1) // 2 + 1)]]
    for k in range(2, n + 1):
        top, bot = rows[-2], rows[-1]
        lines.append(f"    ok = ok & ({bot[0]} > 0.0)" if branch_free else
                     f"    if not {bot[0]} > 0.0:\n        return False")
        lines.append(f"    q{k} = {top[0]} / {bot[0]}")
        new = []
        for j in range((n - k) // 2 + 1):
            t = top[j + 1] if j + 1 < len(top) else "0.0"
            b = bot[j + 1] if j + 1 < len(bot) else "0.0"
            v = f"r{k}_{j}"
            lines.append(f"    {v} = {t} - q{k} * {b}" if b != "0.0" else f"    {v} = {t}")
            new.append(v)
        rows.append(new)
    lines.append(f"    return ok & ({rows[-1][0]} > 0.0)" if branch_free else f"    return {rows[-1][0]} > 0.0")
    return "\n".join(lines)


def _product_source() -> str:
    """r_n = sum_{i+j=n} b_i b_j cos(|i-j| phi) as explicit terms (pairs i<j counted twice)."""
    lines = ["def _rotated(b0, b1, b2, b3, b4, b5, k1, k2, k3, k4, k5):"]
    for n in range(11):
        terms = []
        for i in range(max(0, n - 5), n // 2 + 1):
            j = n - i
            if i == j:
                terms.append(f"b{i} * b{i}")
            else:
                terms.append(f"2.0 * k{j - i} * b{i} * b{j}")
        lines.append(f"    r{n} = " + " + ".join(terms))
    lines.append("    return " + ", ".join(f"r{n}" for n in range(11)))
    return "\n".join(lines)


_ns: dict = {}
exec(_routh_source(5, "hurwitz5"), _ns)  # noqa: S102 - generated from the Routh recursion above
exec(_routh_source(10, "hurwitz10"), _ns)  # noqa: S102
exec(_routh_source(5, "hurwitz5_all", branch_free=True), _ns)  # noqa: S102
exec(_routh_source(10, "hurwitz10_all", branch_free=True), _ns)  # noqa: S102
exec(_product_source(), _ns)  # noqa: S102
# The Hurwitz tests of degree 5 (p) and 10 (the rotated product r), each from the one Routh recursion in two
# compiled forms: early-exit (one polynomial at a time: the study's grid loop) and branch-free (loops over
# many polynomials in SIMD lanes: the monitor's margins). Both give the same answer on every input.
hurwitz5 = njit(cache=False, inline="always")(_ns["hurwitz5"])
hurwitz10 = njit(cache=False, inline="always")(_ns["hurwitz10"])
hurwitz5_all = njit(cache=False, inline="always")(_ns["hurwitz5_all"])
hurwitz10_all = njit(cache=False, inline="always")(_ns["hurwitz10_all"])
rotated = njit(cache=False, inline="always")(_ns["_rotated"])
rotated.__doc__ = "r_0..r_10 of r(w) = q(w) conj(q)(w), q(w) = p(w e^{j phi}), from monic b0..b5 and k_d = cos(d phi)."


@njit(cache=True, inline="always")
def sector_clear(b0, b1, b2, b3, b4, k1, k2, k3, k4, k5):
    """No root of the monic quintic has zeta <= z (k_d = cos(d asin z), ``cos_multiples``): the rotated
    product r is Hurwitz (docs/model.md §4.1). Branch-free."""
    r = rotated(b0, b1, b2, b3, b4, 1.0, k1, k2, k3, k4, k5)
    return hurwitz10_all(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10])


@njit(cache=True)
def classify_one(m, I, C, K, cos_k):
    """Class of one case (0 stable, 1 potentially unstable, 2 unstable); cos_k = ``cos_table(zeta_SM)``."""
    b0, b1, b2, b3, b4 = monic(quintic(m, I, C, K))
    if not b0 > 0.0:  # a real root at or right of 0
        return 2
    if not hurwitz5(b0, b1, b2, b3, b4, 1.0):
        return 2
    r0, r1, r2, r3, r4, r5, r6, r7, r8, r9, r10 = rotated(b0, b1, b2, b3, b4, 1.0, cos_k[1], cos_k[2],
                                                          cos_k[3], cos_k[4], cos_k[5])
    if hurwitz10(r0, r1, r2, r3, r4, r5, r6, r7, r8, r9, r10):
        return 0
    return 1


def cos_table(zeta_sm: float) -> np.ndarray:
    """(6,) cos(d asin zeta_SM), d = 0..5 (``cos_multiples`` with cos 0 = 1 in front)."""
    return np.array((1.0,) + cos_multiples(zeta_sm))


@njit(cache=True)
def _classify_batch(m, I, C, K, cos_k, out):
    for k in range(m.shape[0]):
        out[k] = classify_one(m[k], I[k], C[k], K[k], cos_k)


def classify_batch(mass_diag: np.ndarray, damping: np.ndarray, stiffness: np.ndarray, zeta_sm: float) -> np.ndarray:
    """Fast class for a batch of (M, C, K) as the core's ``Matrices`` fields give them (any batch shape)."""
    shape = damping.shape[:-2]
    md = np.ascontiguousarray(mass_diag.reshape(-1, 3))
    C = np.ascontiguousarray(damping.reshape(-1, 9))
    K = np.ascontiguousarray(stiffness.reshape(-1, 9))
    out = np.empty(md.shape[0], dtype=np.int8)
    _classify_batch(md[:, 0].copy(), md[:, 1].copy(), C, K, cos_table(zeta_sm), out)
    return out.reshape(shape)


@njit(cache=True)
def _worst_zeta(m, I, C, K, iters, hi0, unstable):
    n = m.shape[0]
    B = np.empty((n, 5))
    cand = np.empty(n, dtype=np.int64)
    n_c = 0
    for k in range(n):
        B[k, 0], B[k, 1], B[k, 2], B[k, 3], B[k, 4] = monic(quintic(m[k], I[k], C[k], K[k]))
        if not (B[k, 0] > 0.0 and hurwitz5(B[k, 0], B[k, 1], B[k, 2], B[k, 3], B[k, 4], 1.0)):
            unstable[k] = True
        else:
            cand[n_c] = k
            n_c += 1
    if n_c == 0:
        return np.nan
    # Bisection on z with pruning. Invariant: every member has zeta_min > lo; some candidate has
    # zeta_min <= hi, and only candidates can (a member that passed at z has zeta_min > z >= hi).
    lo, hi = 0.0, 1.0
    z = hi0
    for it in range(iters + 1):
        if it > 0 or not (0.0 < z < 1.0):
            z = 0.5 * (lo + hi)
        k1, k2, k3, k4, k5 = cos_multiples(z)
        n_hit = 0
        for j in range(n_c):
            k = cand[j]
            if not sector_clear(B[k, 0], B[k, 1], B[k, 2], B[k, 3], B[k, 4], k1, k2, k3, k4, k5):
                cand[n_hit] = k  # keep only the members at or below z
                n_hit += 1
        if n_hit > 0:
            hi = z
            n_c = n_hit
        else:
            lo = z
    return hi


def worst_zeta(mass_diag: np.ndarray, damping: np.ndarray, stiffness: np.ndarray,
               iters: int = 28, hint: float = math.nan) -> tuple[float, np.ndarray]:
    """Least zeta_min over a batch of non-growing cases, by bisection on the rotated Hurwitz test
    ("some mode has zeta <= z" is monotone in z), to 2**-iters; and the mask of growing (unstable)
    cases, which the test cannot rank (the caller takes their eigenvalues). NaN: all are growing.
    ``hint``: a likely value (e.g. the nominal member's exact zeta_min) tried first; it only saves work."""
    md = np.ascontiguousarray(mass_diag.reshape(-1, 3))
    C = np.ascontiguousarray(damping.reshape(-1, 9))
    K = np.ascontiguousarray(stiffness.reshape(-1, 9))
    unstable = np.zeros(md.shape[0], dtype=np.bool_)
    z = _worst_zeta(md[:, 0].copy(), md[:, 1].copy(), C, K, iters, float(hint), unstable)
    return float(z), unstable
