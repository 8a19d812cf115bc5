"""The monitor's per-cycle margins, compiled: safe-speed scan and robust margin (docs/model.md §2-§4,
§7.8-§7.9).

Each cycle the monitor asks about many variants of its operating point: the
steady speeds of the scan (``max_safe_speed``) and the members of the
uncertainty set (``robust_margin``). Both run here through the core's own
equations (``operating_point.equilibrium/traction/feasibility/slip/ground_and_wheel_speed``,
``dynamics.traction_coupling/damping_entries/stiffness_entries``) compiled for scalars, and
``routh``'s quintic, monic form, cos table and branch-free Hurwitz and sector tests, so each loop
over variants is straight arithmetic that runs in SIMD lanes. The uncertainty set's member order
is ``uncertainty.UncertaintySet``'s.

The node (one cycle at a time) and the offline replay (every cycle of a bag)
call these same functions, so their margins agree to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from numba import njit

from . import dynamics, operating_point
from .routh import cos_multiples, hurwitz5_all, monic, quintic_entries, sector_clear
from .truck import GRAVITY_MPS2, VehicleParams
from .uncertainty import member_multipliers

__all__ = ["VP_FIELDS", "VP_INDEX", "vehicle_rows", "safe_scan", "robust_worst_zeta", "member_multipliers",
           "cycle_margins"]

# A vehicle row's columns: VehicleParams' field names in sorted order, so the row layout (and the
# compiled kernels' column constants below, which numba freezes into its cache) does not depend on the
# order the fields are declared in; each kernel reads a field by its name's index.
VP_FIELDS = tuple(sorted(f.name for f in fields(VehicleParams)))
VP_INDEX = {name: i for i, name in enumerate(VP_FIELDS)}
_M, _I, _A, _B, _H = (VP_INDEX[f] for f in ("mass_kg", "iyy_kg_m2", "a_m", "b_m", "h_m"))
_RF, _RR, _NR = (VP_INDEX[f] for f in ("r_front_m", "r_rear_m", "n_rear"))
_KF, _KR, _CF, _CR = (VP_INDEX[f] for f in ("k_front_n_per_m", "k_rear_n_per_m", "c_front_n_s_per_m",
                                            "c_rear_n_s_per_m"))
_W, _D, _RHO, _RUB = (VP_INDEX[f] for f in ("tyre_width_m", "tyre_diameter_m", "rho", "rubber_constant_n_per_m2"))
_SLOW = int(operating_point.Feasibility.BELOW_MIN_SPEED)

_inline = njit(inline="always", error_model="numpy")
_equilibrium = _inline(operating_point.equilibrium)
_traction = _inline(operating_point.traction)
_feasibility = _inline(operating_point.feasibility)
_slip = _inline(operating_point.slip)
_speeds = _inline(operating_point.ground_and_wheel_speed)
_coupling = _inline(dynamics.traction_coupling)
_damping = _inline(dynamics.damping_entries)
_stiffness = _inline(dynamics.stiffness_entries)


def vehicle_rows(vp: VehicleParams, n: int) -> np.ndarray:
    """(n, len(VP_FIELDS)) float rows of a VehicleParams whose fields broadcast to (n,); column
    ``VP_INDEX[name]`` holds field ``name``."""
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(getattr(vp, f), dtype=np.float64), (n,))
                                          for f in VP_FIELDS], axis=-1))


@_inline
def _load_state(v, beta, ax, V, h):
    """Operating point quantities that do not depend on the tyre springs and dampers (docs/model.md §2):
    (feasibility bits, F_r0, N_f0, N_r0, mu, mu_max, log_arg, s, lambda, h_f, h_r), the bits those of
    ``operating_point.feasibility`` at speed V. Power is advisory onboard: not checked. s and lambda are
    the traction curve's whatever V (a scan varies V over one load state)."""
    m, rho = v[_M], v[_RHO]
    h_f, h_r = h - v[_RF], h - v[_RR]
    F_r, N_f, N_r = _equilibrium(m * GRAVITY_MPS2, m, ax, math.cos(beta), math.sin(beta), v[_A], v[_B], h, h_f,
                                 h_r, rho)
    loaded_rear = N_r if math.isfinite(N_r) and N_r > 0.0 else 1.0  # stand-in where flagged (as operating_point)
    C, mu, log_arg, mu_max = _traction(F_r, loaded_rear, v[_NR], v[_RUB], v[_W], v[_D], rho)
    flags = _feasibility(V, beta, ax, N_f, N_r, mu, mu_max, log_arg)
    s, lam = _slip(log_arg if (flags | _SLOW) == _SLOW else 1.0, C)
    return flags, F_r, N_f, N_r, mu, mu_max, log_arg, s, lam, h_f, h_r


@njit(cache=True, error_model="numpy")
def safe_scan(v, beta, speeds, full_pitch, wheel_based, cos_k, clear):
    """clear[j]: steady speed speeds[j] (m/s, accel 0) at grade beta (rad) is STABLE (margin > 0,
    i.e. p Hurwitz and no root with zeta <= zeta_SM; docs/model.md eqs. 4.8, 4.11) and feasible bar power
    (docs/model.md §7.8). ``wheel_based``: the speeds are wheel-based (omega_r0 r_r, §7.12)."""
    h = v[_H]
    _, F_r, N_f, N_r, mu, mu_max, log_arg, s, lam, h_f, h_r = _load_state(v, beta, 0.0, speeds[0], h)
    m, I, a, b, rho, r_r = v[_M], v[_I], v[_A], v[_B], v[_RHO], v[_RR]
    k = _stiffness(v[_KF], v[_KR], a, b, h_f, h_r, rho, mu, mu * h - rho * h_r, N_f, N_r, full_pitch)
    k1, k2, k3, k4, k5 = cos_k[1], cos_k[2], cos_k[3], cos_k[4], cos_k[5]
    for j in range(speeds.shape[0]):
        V = speeds[j]
        ok = _feasibility(V, beta, 0.0, N_f, N_r, mu, mu_max, log_arg) == 0
        Vg, omega = _speeds(V, r_r, s, wheel_based)
        G, Q, e = _coupling(lam, N_r, r_r, omega, h, h_r, Vg, mu, rho)
        c = _damping(v[_CF], v[_CR], a, b, h, h_f, rho, mu, e, G, Q)
        b0, b1, b2, b3, b4 = _monic6(m, I, c, k)
        clear[j] = ok & hurwitz5_all(b0, b1, b2, b3, b4, 1.0) & sector_clear(b0, b1, b2, b3, b4, k1, k2, k3, k4, k5)


@_inline
def _monic6(m, I, c, k):
    """Monic quintic b0..b4 from C row-major (9) and K's first two columns (6, ``stiffness_entries``)."""
    return monic(quintic_entries(m, I, c[0], c[1], c[3], c[4], c[5], c[6], c[7], c[8],
                                  k[0], k[1], k[2], k[3], k[4], k[5]))


_LEVEL_FIELDS = 10  # per CG-height level: feasible, h, h_f, h_r, mu, e, G, Q, N_f, N_r


@_inline
def _levels_state(v, beta, ax, V, wheel_based, levels, out):
    """The operating point of each CG-height level of the set (the only uncertain quantity that moves
    it; docs/model.md §2), and the traction coupling G, Q, e of §3, into out (L, _LEVEL_FIELDS)."""
    r_r, rho = v[_RR], v[_RHO]
    for ih in range(levels.shape[0]):
        h = v[_H] * levels[ih]
        flags, F_r, N_f, N_r, mu, mu_max, log_arg, s, lam, h_f, h_r = _load_state(v, beta, ax, V, h)
        Vg, omega = _speeds(V, r_r, s, wheel_based)
        G, Q, e = _coupling(lam, N_r, r_r, omega, h, h_r, Vg, mu, rho)
        out[ih, 0] = 1.0 if flags == 0 else 0.0
        out[ih, 1], out[ih, 2], out[ih, 3], out[ih, 4], out[ih, 5] = h, h_f, h_r, mu, e
        out[ih, 6], out[ih, 7], out[ih, 8], out[ih, 9] = G, Q, N_f, N_r


@_inline
def _member_b(m, I, a, b, rho, k_f, k_r, c_f, c_r, h, h_f, h_r, mu, e, G, Q, N_f, N_r, full_pitch, mkf, mkr, mc, mI):
    """Monic quintic b0..b4 of a member: tyre stiffness (front, rear), damping and I_yy scaled."""
    c = _damping(c_f * mc, c_r * mc, a, b, h, h_f, rho, mu, e, G, Q)
    k = _stiffness(k_f * mkf, k_r * mkr, a, b, h_f, h_r, rho, mu, e, N_f, N_r, full_pitch)
    return _monic6(m, I * mI, c, k)


@_inline
def _member(v, lvl, inner, full_pitch, ih, j):
    """Monic quintic b0..b4 of member (ih, j)."""
    return _member_b(v[_M], v[_I], v[_A], v[_B], v[_RHO], v[_KF], v[_KR], v[_CF], v[_CR], lvl[ih, 1], lvl[ih, 2],
                     lvl[ih, 3], lvl[ih, 4], lvl[ih, 5], lvl[ih, 6], lvl[ih, 7], lvl[ih, 8], lvl[ih, 9], full_pitch,
                     inner[0, j], inner[1, j], inner[2, j], inner[3, j])


@njit(cache=True, error_model="numpy")
def _member_pass(v, lvl, inner, full_pitch, z, code):
    """Every member at once (one SIMD loop per level): code = 1 usable (feasible, not growing),
    2 growing, 4 has a root with zeta <= z."""
    n_in = inner.shape[1]
    k1, k2, k3, k4, k5 = cos_multiples(z)
    m, I, a, b, rho, k_f, k_r, c_f, c_r = v[_M], v[_I], v[_A], v[_B], v[_RHO], v[_KF], v[_KR], v[_CF], v[_CR]
    kf_m, kr_m, c_m, i_m = inner[0], inner[1], inner[2], inner[3]
    for ih in range(lvl.shape[0]):
        ok = lvl[ih, 0] > 0.0
        h, h_f, h_r, mu, e, G, Q, N_f, N_r = (lvl[ih, 1], lvl[ih, 2], lvl[ih, 3], lvl[ih, 4], lvl[ih, 5],
                                              lvl[ih, 6], lvl[ih, 7], lvl[ih, 8], lvl[ih, 9])
        out = code[ih * n_in:(ih + 1) * n_in]
        for j in range(n_in):
            b0, b1, b2, b3, b4 = _member_b(m, I, a, b, rho, k_f, k_r, c_f, c_r, h, h_f, h_r, mu, e, G, Q, N_f, N_r,
                                           full_pitch, kf_m[j], kr_m[j], c_m[j], i_m[j])
            stable = hurwitz5_all(b0, b1, b2, b3, b4, 1.0)
            hit = not sector_clear(b0, b1, b2, b3, b4, k1, k2, k3, k4, k5)
            out[j] = np.int8(ok & stable) + np.int8(2) * np.int8(ok & (not stable)) \
                + np.int8(4) * np.int8(ok & stable & hit)


@njit(cache=True, error_model="numpy")
def robust_worst_zeta(v, beta, ax, V, levels, inner, full_pitch, wheel_based, pivot, iters, code, growing):
    """(least zeta_min, its member) over the uncertainty set's feasible, non-growing members: the upper
    end of the bisection bracket on [0, 1] after iters + 1 halvings (exactly ``routh.worst_zeta``
    without a hint); (NaN, -1) if there is none. Member ih * L^4 + j: CG height x levels[ih], the rest
    x inner[:, j]. ``pivot``: the member tried first (last cycle's answer; -1: none) -- it changes the
    work, never the result. Marks the growing members (which the test cannot rank) in ``growing``.
    code (n,) int8: scratch."""
    L, n_in = levels.shape[0], inner.shape[1]
    n = L * n_in
    lvl = np.empty((L, _LEVEL_FIELDS))
    _levels_state(v, beta, ax, V, wheel_based, levels, lvl)
    # The bisection on "some member has zeta <= z" follows the path of the least-damped member alone,
    # so it is enough to find that member and bisect it: a tournament. Each round bisects one member,
    # then one SIMD pass over all members finds any below it.
    best = pivot if 0 <= pivot < n else -1
    if best < 0:
        _member_pass(v, lvl, inner, full_pitch, 0.5, code)
        best = _middle(code, 1)
        if best < 0:
            _mark_growing(code, growing)
            return np.nan, -1
    least_hi, least_best = np.inf, -1
    for _round in range(n + 2):  # a round per member at most (lo falls each round); the cap only guards rounding
        b0, b1, b2, b3, b4 = _member(v, lvl, inner, full_pitch, best // n_in, best % n_in)
        lo, hi = 0.0, 1.0
        for it in range(iters + 1):
            z = 0.5 * (lo + hi)
            k1, k2, k3, k4, k5 = cos_multiples(z)
            if sector_clear(b0, b1, b2, b3, b4, k1, k2, k3, k4, k5):
                lo = z
            else:
                hi = z
        # best's zeta is in (lo, hi]; a member at or below lo is less damped, else best's path is the answer
        _member_pass(v, lvl, inner, full_pitch, lo, code)
        if not code[best] & 1:  # the pivot is infeasible or growing: start from a usable member
            best = _middle(code, 1)
            if best < 0:
                _mark_growing(code, growing)
                return np.nan, -1
            continue
        if hi < least_hi:
            least_hi, least_best = hi, best
        # lo == 0: best was not clear at any z tried, so it ends the bisection at the least hi; and the sector
        # test at z = 0 (the rotated product is p(s)^2, repeated roots) cannot be trusted to find members below
        # (a barely stable member "hit" itself there, and the tournament never ended: the node hung)
        nxt = _middle(code, 4) if lo > 0.0 else -1
        if nxt < 0:
            _mark_growing(code, growing)
            return hi, best
        best = nxt
    _mark_growing(code, growing)  # rounding made the tournament cycle: the least damped member met
    return least_hi, least_best


@njit(cache=True)
def _middle(code, bit):
    """The middle member whose code has ``bit`` (-1: none): a pivot that halves any member order."""
    n_hit = 0
    for i in range(code.shape[0]):
        n_hit += (code[i] & bit) != 0
    if n_hit == 0:
        return -1
    seen = 0
    for i in range(code.shape[0]):
        if code[i] & bit:
            if seen == n_hit // 2:
                return i
            seen += 1
    return -1


@njit(cache=True)
def _mark_growing(code, growing):
    for i in range(code.shape[0]):
        growing[i] = (code[i] & 2) != 0


@njit(cache=True, error_model="numpy")
def cycle_margins(vrows, beta, ax, V, feasible, scan, cos_k, levels, inner, full_pitch, wheel_based, iters, pivot,
                  first_unclear, worst_zeta, any_growing, code, growing):
    """Per cycle r (in order): the index of the first scan speed not clear (len(scan): all clear;
    -1: not feasible) and the robust set's least zeta (``robust_worst_zeta``; ``pivot[0]`` carries
    the least-damped member from cycle to cycle)."""
    clear = np.empty(scan.shape[0], dtype=np.bool_)
    for r in range(vrows.shape[0]):
        any_growing[r] = False
        if not feasible[r]:
            first_unclear[r], worst_zeta[r] = -1, np.nan
            continue
        safe_scan(vrows[r], beta[r], scan, full_pitch, wheel_based, cos_k, clear)
        idx = scan.shape[0]
        for j in range(scan.shape[0]):
            if not clear[j]:
                idx = j
                break
        first_unclear[r] = idx
        z, arg = robust_worst_zeta(vrows[r], beta[r], ax[r], V[r], levels, inner, full_pitch, wheel_based, pivot[0],
                                   iters, code, growing)
        if arg >= 0:
            pivot[0] = arg
        worst_zeta[r] = z
        for i in range(growing.shape[0]):
            any_growing[r] = any_growing[r] or growing[i]
