"""Covariance-driven stochastic subspace identification (SSI-COV) of one window of IMU data, with a
stabilisation check across model orders (docs/model.md §10).

Steps, for a window y (N samples x l channels: vertical specific force, pitch rate):

1. Each channel's mean (gravity) and linear trend are removed, and each is scaled to unit variance (the shape is
   scaled back at the end). The window is decimated (zero-phase FIR anti-alias filter) to about
   ``analysis_rate_hz``: the modes sit at 0.5-3 Hz, and at 100 Hz their discrete poles would crowd z = 1.
2. Output correlations R_i = E[y_{k+i} y_k^T], i = 1..2p-1, from the products y_{k+i} y_k^T over one common range
   of k for every lag (a growing oscillation then reads as growing), summed per block of the window
   (``n_blocks`` contiguous blocks by k): their sum is the window's estimate, and dropping one block gives a
   delete-a-block jackknife replicate.
3. The block Hankel (Toeplitz) matrix H = [R_{i+j-1}] (i, j = 1..p, pl x pl), its SVD H = U S V^T; for each model
   order n the observability matrix Gamma = U_1 S_1^(1/2), A from its shift invariance
   (Gamma_up A = Gamma_down, least squares), C = Gamma's first block row.
4. Discrete poles mu -> s = ln(mu) / dt; f = |Im s| / 2 pi (docs/model.md eq. 4.2), zeta = -Re s / |s| (eq. 4.1);
   shape C psi.
5. Stabilisation: a pole at order n is stable if the previous order has a pole within ``frequency_tol`` in f,
   ``zeta_tol`` (or ``zeta_tol_abs``) in zeta and with MAC >= ``mac_min``. Stable poles in ``band_hz`` are
   clustered by frequency; a cluster stable at >= ``min_stable_orders`` orders whose pole carries at least
   ``min_share`` of the lag-1 correlation (R_k = C A^(k-1) G per mode: white noise's poles carry ~1/sqrt(N)) is a
   physical mode: its f and zeta are the medians over those orders. Spurious and noise poles do not stabilise.
6. Uncertainty: the same estimate from each delete-a-block replicate of H (at each of the mode's stable orders the
   replicate's pole nearest the window's, the mean shift), jackknife variance (g-1)/g sum (x_j - mean)^2.
   Measured (bench/modal_id_bench.py, 50 seeds, zeta 0.02-0.075): 1.6-2.7 x the seed-to-seed spread on the
   simulator's fixed-amplitude road, 0.6-0.9 x on a Gaussian road of the same PSD (the honest case; 6 blocks read
   0.85-0.95 x there, but 2.8 x on the fixed road, past test_ssi's bound).

Labels: ``modes.label_modes`` (docs/model.md §7.10; among several poles on one side of the rule, the one carrying
the most correlation). Bad input never raises: the result carries a reason.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from .modes import ModalEstimate, ObservedMode, Stabilisation, label_modes, pitch_index

__all__ = ["ModalIdOptions", "identify_modes", "REFERENCE_WHEELBASE_M"]

REFERENCE_WHEELBASE_M = 5.9  # a + b of the reference truck (config/): the pitch label's lever L (§7.10)


@dataclass(frozen=True, slots=True)
class ModalIdOptions:
    """Settings of ``identify_modes`` (module docstring). Defaults suit the haul truck's modes at 0.5-3 Hz."""

    band_hz: tuple[float, float] = (0.5, 3.0)  # where the physical modes are looked for (docs/model.md §10)
    analysis_rate_hz: float = 12.0  # decimate to about this rate (never below 2.5 x the band's top)
    max_lag_s: float = 3.0  # 2p dt: the longest correlation lag used
    max_order: int = 30  # largest model order n (even; capped at (p - 1) l)
    min_order: int = 4
    frequency_tol: float = 0.02  # relative change of f between consecutive orders (0.01 lost the bounce mode in 13 %
    # of Gaussian-road windows at zeta 0.05, and more of those it read as damped: a zeta bias of -0.005, now -0.004)
    zeta_tol: float = 0.05  # relative change of zeta between consecutive orders ...
    zeta_tol_abs: float = 0.01  # ... or this absolute change, whichever is larger
    mac_min: float = 0.98  # modal assurance criterion between consecutive orders
    min_stable_orders: int = 6  # a physical mode is stable at at least this many orders
    min_share: float = 0.1  # a mode carries at least this share of the lag-1 correlation (white noise: ~1/sqrt(N))
    max_abs_zeta: float = 0.5  # poles damped more than this (or growing faster) are not modes
    n_blocks: int = 4  # blocks of the window for the jackknife uncertainty (more blocks inflate the order jitter)
    replicate_frequency_tol: float = 0.03  # a replicate's pole matches the window's within this relative change of f
    min_duration_s: float = 10.0  # shorter windows give a reason, not a result
    wheelbase_m: float = REFERENCE_WHEELBASE_M  # L for the bounce/pitch label (docs/model.md §7.10)
    accel_channel: int = 0  # the vertical specific force column (m/s^2)
    pitch_rate_channel: int = 1  # the pitch rate column (rad/s, nose up)


@dataclass(frozen=True, slots=True)
class _Poles:
    """The oscillatory poles (Im s > 0) of one model order."""

    frequency_hz: NDArray[np.float64]
    zeta: NDArray[np.float64]
    s: NDArray[np.complex128]
    shape: NDArray[np.complex128]  # (k, l), in the scaled channels
    share: NDArray[np.float64]  # (k,): the pole pair's share of the lag-1 correlation, 2 |c| |g| / trace R_0


def _fail(reason: str, duration_s: float, rate_hz: float, channels: int, t0: float,
          analysis_rate_hz: float = math.nan) -> ModalEstimate:
    return ModalEstimate(modes=(), reason=reason, duration_s=duration_s, rate_hz=rate_hz,
                         analysis_rate_hz=analysis_rate_hz, channels=channels, elapsed_s=time.perf_counter() - t0)


def _decimate(y: NDArray[np.float64], factor: int) -> NDArray[np.float64]:
    """Zero-phase FIR anti-alias filter and downsampling, in stages of at most 10 (scipy's advice)."""
    while factor > 1:
        q = next((q for q in range(min(factor, 10), 1, -1) if factor % q == 0), factor)  # a prime > 10: at once
        y = scipy.signal.decimate(y, q, ftype="fir", axis=0, zero_phase=True)
        factor //= q
    return y


def _block_hankels(y: NDArray[np.float64], p: int, n_blocks: int) -> NDArray[np.float64]:
    """(n_blocks, p l, p l): each block's share of the block Hankel matrix [R_{i+j-1}] (i, j = 1..p). Every lag
    i = 1..2p-1 sums y_{k+i} y_k^T over the same k = 0..M-1 (M = N - 2p + 1), split into blocks by k, divided by M.
    The common range matters for a growing oscillation: with k < N - i instead, the longer lags would miss the
    newest (largest) products and a growth e^{sigma t} would read as a decay."""
    n, l = y.shape
    lags = 2 * p - 1
    m = n - lags
    starts = np.linspace(0, m, n_blocks + 1).astype(int)[:-1]
    R = np.empty((n_blocks, lags + 1, l, l))
    ref = y[:m]
    for i in range(1, lags + 1):
        prod = y[i:i + m, :, None] * ref[:, None, :]  # (M, l, l): y_{k+i} y_k^T
        R[:, i] = np.add.reduceat(prod, starts, axis=0) / m
    H = np.empty((n_blocks, p * l, p * l))
    for i in range(p):
        for j in range(p):
            H[:, i * l:(i + 1) * l, j * l:(j + 1) * l] = R[:, i + j + 1]
    return H


@dataclass(frozen=True, slots=True)
class _Subspace:
    """The SVD of one block Hankel matrix H = U S V^T, with the shift-invariance Gram matrices of U's nested
    column sets: for order n, Gamma = U_n S_n^(1/2) and Gamma_up A = Gamma_down in least squares is
    A = S_n^(-1/2) B S_n^(1/2), B = (U_up^T U_up)_n^(-1) (U_up^T U_down)_n: A and B share their eigenvalues, and
    the shape C psi_A is U_n's first block row times psi_B."""

    u_top: NDArray[np.float64]  # U's first block row (l, r)
    g_left: NDArray[np.float64]  # S V^T's first block column (r, l): G = Delta's first block column, scaled (see _poles)
    variance: float  # trace R_0 of the scaled, decimated window
    gram: NDArray[np.float64]  # U_up^T U_up (r, r)
    cross: NDArray[np.float64]  # U_up^T U_down (r, r)


def _subspace(H: NDArray[np.float64], l: int, r: int, variance: float) -> _Subspace:
    U, sv, Vt = np.linalg.svd(H)
    U = U[:, :r]
    up, down = U[:-l], U[l:]
    return _Subspace(u_top=U[:l], g_left=sv[:r, None] * Vt[:r, :l], gram=up.T @ up, cross=up.T @ down,
                     variance=variance)


def _poles(sub: _Subspace, order: int, dt: float, max_abs_zeta: float, shapes: bool = True) -> _Poles:
    try:
        B = np.linalg.solve(sub.gram[:order, :order], sub.cross[:order, :order])
        if shapes:
            mu, psi = np.linalg.eig(B)
        else:
            mu, psi = np.linalg.eigvals(B), None
    except np.linalg.LinAlgError:  # a rank-deficient Hankel (no content at this order): no poles
        return _Poles(frequency_hz=np.empty(0), zeta=np.empty(0), s=np.empty(0, dtype=np.complex128),
                      shape=np.empty((0, sub.u_top.shape[0]), dtype=np.complex128), share=np.empty(0))
    keep = mu.imag > 0.0  # one of each conjugate pair (never mu = 0)
    s = np.log(mu[keep]) / dt
    zeta = -s.real / np.abs(s)
    ok = np.abs(zeta) <= max_abs_zeta
    if psi is None:
        shape, share = np.empty((0, sub.u_top.shape[0]), dtype=np.complex128), np.full(int(np.sum(ok)), np.nan)
    else:
        # R_k = C A^(k-1) G (H = Gamma Delta, G = Delta's first block column): per mode, c = U_top psi_B and
        # g = psi_B^-1 (S V^T)_n's first block column; the pair's lag-1 correlation is 2 Re(c g^T)
        try:
            g = np.linalg.solve(psi, sub.g_left[:order])[keep][ok]
        except np.linalg.LinAlgError:
            g = np.full((int(np.sum(ok)), sub.g_left.shape[1]), np.nan)
        c = (sub.u_top[:, :order] @ psi[:, keep][:, ok]).T
        shape = c
        share = 2.0 * np.linalg.norm(c, axis=1) * np.linalg.norm(g, axis=1) / sub.variance
    return _Poles(frequency_hz=np.abs(s.imag[ok]) / (2 * np.pi), zeta=zeta[ok], s=s[ok], shape=shape, share=share)


def _mac(a: NDArray[np.complex128], b: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Modal assurance criterion between the rows of a (k, l) and b (m, l): (k, m)."""
    num = np.abs(a.conj() @ b.T) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=1), np.sum(np.abs(b) ** 2, axis=1))
    return num / np.where(den > 0.0, den, np.inf)


def _diagram(sub: _Subspace, orders: list[int], dt: float, o: ModalIdOptions) -> list[_Poles]:
    return [_poles(sub, n, dt, o.max_abs_zeta) for n in orders]


def _stable_flags(diagram: list[_Poles], o: ModalIdOptions) -> list[NDArray[np.bool_]]:
    flags = [np.zeros(diagram[0].frequency_hz.size, dtype=bool)]
    for prev, cur in zip(diagram[:-1], diagram[1:]):
        if cur.frequency_hz.size == 0 or prev.frequency_hz.size == 0:
            flags.append(np.zeros(cur.frequency_hz.size, dtype=bool))
            continue
        df = np.abs(cur.frequency_hz[:, None] - prev.frequency_hz[None, :]) / cur.frequency_hz[:, None]
        dz = np.abs(cur.zeta[:, None] - prev.zeta[None, :])
        ztol = np.maximum(o.zeta_tol * np.abs(cur.zeta)[:, None], o.zeta_tol_abs)
        mac = _mac(cur.shape, prev.shape)
        flags.append(np.any((df <= o.frequency_tol) & (dz <= ztol) & (mac >= o.mac_min), axis=1))
    return flags


@dataclass(frozen=True, slots=True)
class _Cluster:
    orders: tuple[int, ...]  # indices into the orders list
    pole_index: tuple[int, ...]  # the pole at each of those orders
    frequency_hz: float
    zeta: float
    share: float


def _clusters(diagram: list[_Poles], flags: list[NDArray[np.bool_]], o: ModalIdOptions) -> list[_Cluster]:
    lo, hi = o.band_hz
    pts = [(d.frequency_hz[j], k, j) for k, (d, f) in enumerate(zip(diagram, flags))
           for j in np.flatnonzero(f) if lo <= d.frequency_hz[j] <= hi]
    pts.sort()
    groups: list[list[tuple[float, int, int]]] = []
    for p in pts:
        if groups and p[0] - groups[-1][-1][0] <= o.frequency_tol * p[0]:
            groups[-1].append(p)
        else:
            groups.append([p])
    out = []
    for g in groups:
        f_med = float(np.median([p[0] for p in g]))
        best: dict[int, tuple[float, int]] = {}
        for f, k, j in g:  # one pole per order: the one nearest the group's median
            if k not in best or abs(f - f_med) < best[k][0]:
                best[k] = (abs(f - f_med), j)
        if len(best) < o.min_stable_orders:
            continue
        if float(np.median([diagram[k].share[j] for k, (_, j) in best.items()])) < o.min_share:
            continue  # a pole that carries no correlation: noise that happened to stabilise
        ks = tuple(sorted(best))
        js = tuple(best[k][1] for k in ks)
        out.append(_Cluster(orders=ks, pole_index=js,
                            frequency_hz=float(np.median([diagram[k].frequency_hz[j] for k, j in zip(ks, js)])),
                            zeta=float(np.median([diagram[k].zeta[j] for k, j in zip(ks, js)])),
                            share=float(np.median([diagram[k].share[j] for k, j in zip(ks, js)]))))
    return out


def _replicate(sub: _Subspace, diagram: list[_Poles], c: _Cluster, orders: list[int], dt: float,
               o: ModalIdOptions) -> tuple[float, float]:
    """A jackknife replicate of a mode: at each of its stable orders the replicate's pole nearest the window's pole
    there (within replicate_frequency_tol in f and half its zeta, or 0.02); the replicate's estimate is the window's
    plus the mean shift over the orders matched (NaN if fewer than a third match)."""
    df, dz = [], []
    for k, j in zip(c.orders, c.pole_index):
        f0, z0 = diagram[k].frequency_hz[j], diagram[k].zeta[j]
        r = _poles(sub, orders[k], dt, o.max_abs_zeta, shapes=False)
        if r.frequency_hz.size == 0:
            continue
        i = int(np.argmin(np.abs(r.frequency_hz - f0) / f0 + np.abs(r.zeta - z0)))
        near_f = abs(r.frequency_hz[i] - f0) <= o.replicate_frequency_tol * f0
        if near_f and abs(r.zeta[i] - z0) <= max(0.5 * abs(z0), 0.02):
            df.append(r.frequency_hz[i] - f0)
            dz.append(r.zeta[i] - z0)
    if len(df) < max(2, len(c.orders) // 3):
        return math.nan, math.nan
    return c.frequency_hz + float(np.mean(df)), c.zeta + float(np.mean(dz))


def _jackknife_std(values: list[float]) -> float:
    v = np.asarray([x for x in values if math.isfinite(x)])
    g = v.size
    if g < 3:
        return math.nan
    return float(np.sqrt((g - 1) / g * np.sum((v - v.mean()) ** 2)))


def identify_modes(samples: ArrayLike, rate_hz: float | None = None, *, t_s: ArrayLike | None = None,
                   options: ModalIdOptions = ModalIdOptions()) -> ModalEstimate:
    """The bounce and pitch modes of one window (module docstring).

    ``samples``: (N, channels) array, by default column 0 the vertical specific force (m/s^2, gravity included:
    the mean is removed) and column 1 the pitch rate (rad/s, nose up; the sign does not matter here). The sample
    rate comes from ``rate_hz`` or from the uniform time stamps ``t_s`` (s). Never raises on bad data: a window
    too short, non-finite, constant or without a stable mode gives ``ModalEstimate.ok`` False and a reason."""
    t0 = time.perf_counter()
    o = options
    y = np.asarray(samples, dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2:
        return _fail(f"samples must be (N, channels), got shape {y.shape}", math.nan, math.nan, 0, t0)
    n, l = y.shape
    if t_s is not None:
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        if t.size != n or n < 2 or not np.all(np.isfinite(t)):
            return _fail("time stamps: expected one finite stamp per sample", math.nan, math.nan, l, t0)
        dt_all = np.diff(t)
        dt_med = float(np.median(dt_all))
        if not dt_med > 0.0 or np.max(np.abs(dt_all - dt_med)) > 0.01 * dt_med:
            return _fail("time stamps are not uniform (within 1 %): resample first", math.nan, math.nan, l, t0)
        rate_hz = 1.0 / dt_med
    if rate_hz is None or not (math.isfinite(rate_hz) and rate_hz > 0.0):
        return _fail(f"sample rate {rate_hz!r}: expected a positive number (or time stamps)", math.nan, math.nan, l, t0)
    rate_hz = float(rate_hz)
    duration = n / rate_hz
    if l < 1 or n < 2:
        return _fail("empty window", duration, rate_hz, l, t0)
    if duration < o.min_duration_s:
        return _fail(f"window too short: {duration:.3g} s < {o.min_duration_s:g} s", duration, rate_hz, l, t0)
    if not np.all(np.isfinite(y)):
        bad = int(np.count_nonzero(~np.isfinite(y)))
        return _fail(f"window has {bad} non-finite value(s) (NaN/inf)", duration, rate_hz, l, t0)
    lo, hi = o.band_hz
    if rate_hz < 2.5 * hi:
        return _fail(f"sample rate {rate_hz:g} Hz too low for modes up to {hi:g} Hz", duration, rate_hz, l, t0)
    y = scipy.signal.detrend(y, axis=0, type="linear")
    std = y.std(axis=0)
    scale = np.maximum(1.0, np.max(np.abs(np.asarray(samples, dtype=np.float64).reshape(n, l)), axis=0))
    flat = np.flatnonzero(std <= 1e-12 * scale)  # constant to rounding (gravity alone, a stuck gyro)
    if flat.size:
        return _fail(f"constant channel(s) {flat.tolist()}: nothing to identify", duration, rate_hz, l, t0)
    y = y / std
    factor = max(1, int(rate_hz / max(o.analysis_rate_hz, 2.5 * hi)))
    y = _decimate(y, factor)
    fs = rate_hz / factor
    dt = 1.0 / fs
    p = max(2, int(round(o.max_lag_s * fs / 2)))
    if y.shape[0] < 10 * p:
        return _fail(f"window too short for lags of {o.max_lag_s:g} s", duration, rate_hz, l, t0, fs)
    H_blocks = _block_hankels(y, p, o.n_blocks)
    H = H_blocks.sum(axis=0)
    variance = float(np.sum(y * y) / y.shape[0])  # trace R_0
    n_max = min(o.max_order, (p - 1) * l)  # Gamma_up has (p - 1) l rows: its rank bounds the order
    orders = list(range(max(2, o.min_order), n_max + 1, 2))
    if len(orders) < o.min_stable_orders:
        return _fail("too few model orders for the stabilisation check", duration, rate_hz, l, t0, fs)
    r_max = orders[-1]
    diagram = _diagram(_subspace(H, l, r_max, variance), orders, dt, o)
    flags = _stable_flags(diagram, o)
    clusters = _clusters(diagram, flags, o)
    if not clusters:
        return ModalEstimate(modes=(), reason=f"no pole stabilised in {lo:g}-{hi:g} Hz over orders "
                             f"{orders[0]}-{orders[-1]}", duration_s=duration, rate_hz=rate_hz, analysis_rate_hz=fs,
                             channels=l, orders_tried=tuple(orders), elapsed_s=time.perf_counter() - t0)
    # delete-a-block jackknife: the whole estimate (the mean shift over the mode's stable orders) per replicate
    replicas = [_subspace(H - H_blocks[b], l, r_max, variance) for b in range(o.n_blocks)] if o.n_blocks >= 3 else []
    modes = []
    indices = []
    for c in clusters:
        i_rep = int(np.argmin([abs(diagram[k].frequency_hz[j] - c.frequency_hz) for k, j in zip(c.orders, c.pole_index)]))
        k_rep, j_rep = c.orders[i_rep], c.pole_index[i_rep]
        shape_scaled = diagram[k_rep].shape[j_rep]
        reps = [_replicate(sub, diagram, c, orders, dt, o) for sub in replicas]
        shape = shape_scaled * std  # back to the channels' units
        shape = shape / shape[int(np.argmax(np.abs(shape)))]  # largest entry 1 + 0j
        f_all = np.array([diagram[k].frequency_hz[j] for k, j in zip(c.orders, c.pole_index)])
        z_all = np.array([diagram[k].zeta[j] for k, j in zip(c.orders, c.pole_index)])
        omega_d = 2 * np.pi * c.frequency_hz
        magnitude = omega_d / math.sqrt(max(1.0 - c.zeta**2, 1e-12))  # |s| from omega and zeta (eq. 4.1)
        ix = pitch_index(shape, omega_d, 0.5 * o.wheelbase_m, o.accel_channel, o.pitch_rate_channel) if l >= 2 \
            else math.nan
        indices.append(ix)
        modes.append(dict(frequency_hz=c.frequency_hz, frequency_std_hz=_jackknife_std([r[0] for r in reps]),
                          zeta=c.zeta, zeta_std=_jackknife_std([r[1] for r in reps]),
                          natural_frequency_hz=magnitude / (2 * np.pi), growth_rate_per_s=-c.zeta * magnitude,
                          shape=shape, pitch_index=ix,
                          stabilisation=Stabilisation(orders=tuple(orders[k] for k in c.orders),
                                                      orders_tried=tuple(orders),
                                                      frequency_spread_hz=float(np.ptp(f_all)),
                                                      zeta_spread=float(np.ptp(z_all)),
                                                      correlation_share=c.share)))
    labels = label_modes(indices, [c.share for c in clusters]) if l >= 2 else ["other"] * len(modes)
    result = tuple(ObservedMode(label=lab, **m) for lab, m in zip(labels, modes))
    return ModalEstimate(modes=result, reason="", duration_s=duration, rate_hz=rate_hz, analysis_rate_hz=fs,
                         channels=l, orders_tried=tuple(orders), elapsed_s=time.perf_counter() - t0)
