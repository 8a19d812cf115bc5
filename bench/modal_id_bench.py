"""Benchmark: the observed-modes estimator (hop_monitor.observe) against the model's truth, in four tables.

  (1) frequency error and damping ratio bias and spread of ``identify_modes`` for bounce zeta 0.02-0.2 (the loaded
      truck's passive modes, tyre damping scaled; 60 s windows at 100 Hz, class D road at 30 km/h, IMU noise), over
      --seeds seeds, with PyOMA2's SSI-cov (an independent implementation: ``pyoma2_modes``) on the same windows
      beside ours. The road is Gaussian (``iso8608_road(..., amplitudes="rayleigh")``: Rayleigh amplitudes, the
      honest case) unless --fixed-road (the simulator's default fixed-amplitude sum, which varies less from seed
      to seed). Physics bound on the spread: a mode of frequency f and damping zeta observed for T seconds under
      random (locally white) excitation has sd(zeta) >= sqrt(zeta / (2 pi f T)) (the Cramer-Rao bound of the
      continuous AR(2) drift 2 zeta omega, Fisher information T / (4 zeta omega)): 0.0106 at zeta 0.05, 1.18 Hz,
      60 s, so the issue's spread target < 0.01 is not reachable with 60 s windows (it needs T >~ 67 s at the
      bound); the table prints it as "bound"
  (2) the envelope detector's delay against the growth rate sigma of unstable operating points (lift-off on,
      1 mm kick at t = 0 = onset; smooth road and classes A, B): the deadline is 3 / sigma (three e-folds)
  (3) false detections of the envelope detector on a stable, lightly damped truck (bounce zeta 0.02) over
      --hours simulated hours, 10-minute runs cycling through classes C, D, E, every 1 s on the last 60 s,
      both channels at both modal frequencies
  (4) update time per window (identify_modes on 60 s at 100 Hz; envelope_growth on one channel)

    ./dev.sh bench modal_id_bench [--seeds 50] [--hours 10] [--skip zeta,delay,false,time] [--fixed-road]
                                  [--no-oracle] [--seed-base 1000]

PyOMA2 (``pyoma-2``, requirements/dev.txt) is a test and bench dependency only: hop_monitor never imports it.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.truck import load_truck
from hop_monitor.observe import (BOUNCE, DEFAULT_IMU_NOISE, PITCH, envelope_growth, identify_modes, imu_window,
                                 model_modes, passive_truck_at_zeta)
from hop_monitor.sim.imu import imu_measurement
from hop_monitor.sim.response import simulate, truck_model
from hop_monitor.sim.road import iso8608_road, zero_road

RATE_HZ = 100.0
WINDOW_S = 60.0
SPEED_MPS = 30 / 3.6
ZETAS = (0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2)
UNSTABLE = {"truck.tyre_stiffness_front_n_per_m": 6.0e6, "truck.tyre_stiffness_rear_n_per_m": 4.75e6,
            "truck.iyy_full_kg_m2": 3.5e6, "truck.h_full_m": 5.0615}  # test_simulate.py's truck, damping varied
UNSTABLE_POINTS = ((5000.0, 40.0), (5000.0, 56.0), (5000.0, 70.0), (0.0, 56.0), (0.0, 70.0))  # (c N s/m, km/h)


@dataclass(frozen=True, slots=True)
class OracleMode:
    """One mode as PyOMA2 reads it (its Fn is the natural frequency |s| / 2 pi; here the damped one, as ours)."""

    frequency_hz: float  # damped: |s| sqrt(1 - zeta^2) / 2 pi (eq. 4.2)
    zeta: float  # -Re s / |s| (eq. 4.1)
    order: int  # the model order PyOMA2's mpe picked


PYOMA2_DECIMATION = 8  # 100 Hz -> 12.5 Hz, ours' analysis rate (ModalIdOptions.analysis_rate_hz)
PYOMA2_BLOCK_ROWS = 19  # lags up to 2 x 19 / 12.5 Hz ~ 3 s, ours' max_lag_s
PYOMA2_MAX_ORDER = 30  # ours' max_order, even orders (step 2)


def pyoma2_modes(samples: np.ndarray, rate_hz: float, frequencies_hz: list[float]) -> list[OracleMode | None]:
    """PyOMA2's SSI-cov on the same window as ``identify_modes`` (N x channels at ``rate_hz``): its own linear
    detrend and FIR decimation to ours' analysis rate, block rows and orders matching ours, no hard criteria but
    0 < zeta < 0.5, its default soft (stabilisation) criteria; then its ``mpe`` at ``frequencies_hz`` with
    order_in "find_min" (the lowest order at which a stable pole sits within 5 % of every frequency asked). One
    entry per frequency asked, in that order; None where PyOMA2 found nothing."""
    # PyOMA2's progress bars off while it runs, and the environment put back: a test that imports this (the
    # oracle test) must not leave TQDM_DISABLE to every later subprocess (it silenced replay's progress bars)
    saved = os.environ.get("TQDM_DISABLE")
    os.environ["TQDM_DISABLE"] = "1"
    try:
        return _pyoma2_modes(samples, rate_hz, frequencies_hz)
    finally:
        if saved is None:
            os.environ.pop("TQDM_DISABLE", None)
        else:
            os.environ["TQDM_DISABLE"] = saved


def _pyoma2_modes(samples: np.ndarray, rate_hz: float, frequencies_hz: list[float]) -> list[OracleMode | None]:
    from pyoma2.algorithms import SSI
    from pyoma2.setup.single import SingleSetup
    logging.getLogger("pyoma2").setLevel(logging.ERROR)
    setup = SingleSetup(np.array(samples, dtype=np.float64), fs=rate_hz)
    setup.detrend_data(type="linear")
    if PYOMA2_DECIMATION > 1:
        setup.decimate_data(q=PYOMA2_DECIMATION, ftype="fir")
    alg = SSI(name="ssicov", method="cov", br=PYOMA2_BLOCK_ROWS, ordmax=PYOMA2_MAX_ORDER, step=2,
              hc={"xi_max": 0.5, "mpc_lim": None, "mpd_lim": None, "CoV_max": None})
    setup.add_algorithms(alg)
    setup.run_by_name("ssicov")
    order = np.argsort(frequencies_hz)  # find_min compares its (sorted) poles with the list as given
    setup.mpe("ssicov", sel_freq=[float(frequencies_hz[i]) for i in order], order_in="find_min", rtol=0.05)
    r = alg.result
    out: list[OracleMode | None] = [None] * len(frequencies_hz)
    if r.order_out is None or len(r.Fn) != len(frequencies_hz):
        return out
    for k, i in enumerate(order):
        fn, xi = float(r.Fn[k]), float(r.Xi[k])
        out[i] = OracleMode(frequency_hz=fn * math.sqrt(max(1.0 - xi * xi, 0.0)), zeta=xi, order=int(r.order_out))
    return out


def zeta_bound(frequency_hz: float, zeta: float, duration_s: float) -> float:
    """The Cramer-Rao bound on sd(zeta) from ``duration_s`` of one mode under locally white random excitation:
    sqrt(zeta / (omega T)) (module docstring); checked by a full-state maximum-likelihood fit of a simulated
    single mode (1.18 Hz, zeta 0.05, 60 s: 0.0113 over 400 runs against the bound's 0.0106)."""
    return math.sqrt(zeta / (2 * math.pi * frequency_hz * duration_s))


def zeta_table(seeds: int, gaussian: bool, oracle: bool) -> None:
    print(f"\n(1) identify_modes, {seeds} seeds per row, 60 s at 100 Hz, class D at 30 km/h, IMU noise "
          f"{DEFAULT_IMU_NOISE.accel_std_mps2[2]:g} m/s^2 / {DEFAULT_IMU_NOISE.gyro_std_rad_s[1]:g} rad/s, "
          + ("a Gaussian road (Rayleigh amplitudes)" if gaussian else "the simulator's fixed-amplitude road")
          + ("; PyOMA2 SSI-cov on the same windows" if oracle else ""))
    print("  zeta_b | mode    truth f  truth z  bound | ours: found f err mean  |max|  z bias   z sd  z sd(rep) "
          "rep/obs" + (" | PyOMA2: found f err mean  |max|  z bias   z sd | ours - PyOMA2: z mean  z sd"
                       if oracle else ""))
    for zeta in ZETAS:
        model = passive_truck_at_zeta(zeta)
        truth = model_modes(model)
        labels = (BOUNCE, PITCH)
        ours = {lab: [] for lab in labels}
        theirs = {lab: [] for lab in labels}
        for seed in range(seeds):
            road = iso8608_road("D", SPEED_MPS, model.wheelbase_m, WINDOW_S, RATE_HZ, seed=seed,
                                amplitudes="rayleigh" if gaussian else "fixed")
            y = imu_window(model, WINDOW_S, RATE_HZ, seed=seed, road=road)
            est = identify_modes(y, RATE_HZ)
            found = pyoma2_modes(y, RATE_HZ, [truth[lab].frequency_hz for lab in labels]) if oracle else [None] * 2
            for label, o in zip(labels, found):
                m = est.mode(label)
                ours[label].append((m.frequency_hz, m.zeta, m.zeta_std) if m is not None else (math.nan,) * 3)
                theirs[label].append((o.frequency_hz, o.zeta) if o is not None else (math.nan,) * 2)
        for label in labels:
            tr = truth[label]
            a, b = np.array(ours[label]), np.array(theirs[label])
            ok_a, ok_b = np.isfinite(a[:, 0]), np.isfinite(b[:, 0])
            line = (f"  {zeta:6.3f} | {label:6s} {tr.frequency_hz:8.4f} {tr.zeta:8.4f} "
                    f"{zeta_bound(tr.frequency_hz, tr.zeta, WINDOW_S):6.4f} | {_stats(a[ok_a], tr, seeds)}")
            if ok_a.sum() >= 2:
                zs_rep, z_obs = np.nanmedian(a[ok_a, 2]), np.std(a[ok_a, 1], ddof=1)
                line += f" {zs_rep:9.4f} {zs_rep / z_obs:6.2f}"
            else:
                line += " " * 17
            if oracle:
                both = ok_a & ok_b
                d = a[both, 1] - b[both, 1]
                diff = f"{np.mean(d):+7.4f} {np.std(d, ddof=1):6.4f}" if d.size >= 2 else "      -      -"
                line += f" | {_stats(b[ok_b], tr, seeds)} | {diff}"
            print(line)


def _stats(rows: np.ndarray, tr, seeds: int) -> str:
    """found, mean and max |relative frequency error|, zeta bias and sd (1 sigma over the seeds found)."""
    if rows.shape[0] < 2:
        return f"{rows.shape[0]:3d}/{seeds} {'-':>33s}"
    err = rows[:, 0] / tr.frequency_hz - 1.0
    return (f"{rows.shape[0]:3d}/{seeds} {np.mean(err):+9.4f} {np.max(np.abs(err)):7.4f} "
            f"{np.mean(rows[:, 1]) - tr.zeta:+8.4f} {np.std(rows[:, 1], ddof=1):6.4f}")


def _unstable(damping: float, speed_kmh: float):
    overrides = dict(UNSTABLE, **{"truck.tyre_damping_front_n_s_per_m": damping,
                                  "truck.tyre_damping_rear_n_s_per_m": damping})
    vp = load_truck(None, overrides)[0].at_payload(227e3)
    return truck_model(vp, operating_point(vp, speed_kmh / 3.6, grade_percent_to_rad(-16.0)), blocking_flags=0xF7)


def delay_table() -> None:
    print("\n(2) envelope detector on unstable runs (lift-off on, 1 mm kick at onset t = 0, -16 % grade, 227 t), "
          "streamed every 0.5 s over the last <= 60 s, both channels at the hop frequency")
    print("  c N s/m  km/h road | sigma 1/s  f Hz  | deadline 3/sigma s | detected s  e-folds | growth read | "
          "first lift-off s")
    for damping, speed in UNSTABLE_POINTS:
        model = _unstable(damping, speed)
        w, V = np.linalg.eig(model.state_matrix)
        i = int(np.argmax(np.where(w.imag > 0, w.real, -np.inf)))
        sigma, f_hz = float(w[i].real), float(w[i].imag / (2 * np.pi))
        y0 = 1e-3 * np.real(V[:, i] / V[np.argmax(np.abs(V[:2, i])), i])
        for road_class in (None, "A", "B"):
            duration = min(3.0 / sigma + 20.0, 90.0)
            road = (zero_road(duration, RATE_HZ) if road_class is None
                    else iso8608_road(road_class, model.speed_mps, model.wheelbase_m, duration, RATE_HZ, seed=1))
            r = simulate(model, road, y0, lift_off=True, rtol=1e-6)
            imu = imu_measurement(r, noise=DEFAULT_IMU_NOISE, rng=1)
            lifted = np.flatnonzero((r.tyre_force_front_n <= 0) | (r.tyre_force_rear_n <= 0))
            t_lift = f"{r.t_s[lifted[0]]:.1f}" if lifted.size else "none"
            found = None
            for k in range(50, r.t_s.size + 1, 50):
                for x in (imu.accel_z_mps2, -imu.gyro_y_rad_s):
                    g = envelope_growth(x[max(0, k - int(WINDOW_S * RATE_HZ)):k], RATE_HZ, f_hz)
                    if g.is_hop:
                        found = (k / RATE_HZ, g.growth_rate_per_s)
                        break
                if found:
                    break
            det = f"{found[0]:8.1f}  {sigma * found[0]:7.2f}  | {found[1]:9.3f}" if found else "   never          |         -"
            print(f"  {damping:7.0f} {speed:5.0f} {road_class or '-':>4s} | {sigma:9.3f} {f_hz:6.3f} | {3 / sigma:12.1f}"
                  f"       | {det}   | {t_lift}")


def false_table(hours: float, seed_base: int) -> None:
    model = passive_truck_at_zeta(0.02)
    modes = model_modes(model)
    chunk_s = 600.0
    n_chunks = max(1, int(math.ceil(hours * 3600 / chunk_s)))
    win, step = int(WINDOW_S * RATE_HZ), int(RATE_HZ)
    windows = fired = events = 0
    firings: list[str] = []
    worst = -math.inf
    t0 = time.perf_counter()
    for c in range(n_chunks):
        road_class = "CDE"[c % 3]
        y = imu_window(model, chunk_s, RATE_HZ, road_class=road_class, seed=seed_base + c)
        state = {}
        for k in range(win, y.shape[0] + 1, step):
            for mi, mode in enumerate(modes.values()):
                for ch, x in enumerate(y[k - win:k].T):
                    g = envelope_growth(x, RATE_HZ, mode.frequency_hz)
                    windows += 1
                    fired += g.is_hop
                    if g.is_hop and not state.get((mi, ch), False):
                        events += 1
                        hit = next(f for f in g.fits if f.fires)
                        firings.append(f"run {c} class {road_class} t {k / RATE_HZ:.0f} s, {mode.label} "
                                       f"{mode.frequency_hz:.3f} Hz, channel {('f_z', 'pitch rate')[ch]}: "
                                       f"{hit.cycles:g} cycles, {hit.growth_rate_per_s:.3f} 1/s, "
                                       f"{hit.log_growth:.2f} neper, R^2 {hit.r2:.4f}")
                    state[(mi, ch)] = g.is_hop
                    worst = max(worst, g.growth_rate_per_s)
    print(f"\n(3) false detections on a stable truck (bounce zeta 0.02, pitch {modes[PITCH].zeta:.3f}), classes C/D/E, "
          f"{n_chunks * chunk_s / 3600:.1f} simulated hours ({n_chunks} runs of {chunk_s / 60:.0f} min, first 60 s of "
          f"each skipped), {windows} detector calls: {fired} firing windows, {events} detection events; largest growth "
          f"read {worst:.3f} 1/s ({time.perf_counter() - t0:.0f} s wall)")
    for line in firings:
        print("    " + line)


def time_table() -> None:
    y = imu_window(passive_truck_at_zeta(0.05), WINDOW_S, RATE_HZ, seed=3)
    identify_modes(y, RATE_HZ)
    ts = []
    for _ in range(30):
        t0 = time.perf_counter()
        identify_modes(y, RATE_HZ)
        ts.append(time.perf_counter() - t0)
    te = []
    for _ in range(200):
        t0 = time.perf_counter()
        envelope_growth(y[:, 0], RATE_HZ, 1.18)
        te.append(time.perf_counter() - t0)
    print(f"\n(4) update time per 60 s window at 100 Hz: identify_modes median {np.median(ts) * 1e3:.1f} ms, p95 "
          f"{np.percentile(ts, 95) * 1e3:.1f} ms; envelope_growth (one channel) median {np.median(te) * 1e3:.2f} ms, "
          f"p95 {np.percentile(te, 95) * 1e3:.2f} ms")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--hours", type=float, default=10.0)
    ap.add_argument("--skip", default="", help="comma-separated: zeta, delay, false, time")
    ap.add_argument("--fixed-road", action="store_true", help="table (1) on the simulator's fixed-amplitude road "
                    "instead of the Gaussian one")
    ap.add_argument("--no-oracle", action="store_true", help="table (1) without PyOMA2")
    ap.add_argument("--seed-base", type=int, default=1000, help="road seeds of the false-detection runs (the "
                    "thresholds were set on seeds 100-159)")
    args = ap.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    if "time" not in skip:
        time_table()
    if "zeta" not in skip:
        zeta_table(args.seeds, gaussian=not args.fixed_road, oracle=not args.no_oracle)
    if "delay" not in skip:
        delay_table()
    if "false" not in skip:
        false_table(args.hours, args.seed_base)
    return 0


if __name__ == "__main__":
    sys.exit(main())
