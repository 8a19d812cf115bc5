"""Benchmark and study: calibration of the model to a truck from its IMU (issue 15, docs/model.md §12).

1. **Time** (pinned to one core): ``hop-monitor calibrate`` on one hour of 100 Hz IMU data (the ``long_haul``
   scenario back to back, the true truck of config/true_truck_example.yaml), split into the replay that collects
   the observed modes and the fit -- target <= 60 s -- beside the baseline measured in the same run: the plain
   replay of the same bag with the node's observed-modes settings (2 s updates of 60 s windows).
2. **Recovery**: one haul cycle (``long_haul``, 23 min) per seed, calibrated from the reference truck: each
   parameter's calibrated value vs the true one, how often the data pin it, and whether the truth is inside the
   95 % interval.
0. **How the identifier reads the damping ratio**: the bounce mode of the true truck, loaded (29 km/h level) and
   empty (36 km/h, -8 %), its tyre damping scaled 0.5 / 1 / 1.5 / 2, driven steadily down one long ISO 8608 class C
   road and cut into 60 s windows through the node's ``ImuTracker``: model zeta vs the mean identified one, its
   scatter and how often it was found -- the evidence for ``fit.ZETA_READ_LIMIT`` and ``ZETA_SYSTEMATIC``.
3. **Warnings before/after** over the shipped scenarios: every shipped synthetic bag replayed with the reference
   truck, the calibrated truck (seed 0) and the true truck; cycles in WARN/ERROR under each, split into those
   the true truck raises too ("true") and those it does not ("false").

    ./dev.sh bench calibration_bench [--seeds 5] [--minutes 60]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hop_monitor.bags import replay, write_synth  # noqa: E402
from hop_monitor.calibration import calibrate, gather_observations, write_truck_file  # noqa: E402
from hop_monitor.model.stability import StabilityClass  # noqa: E402
from hop_monitor.model.truck import load_truck  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "config" / "reference_truck.yaml"
TRUE = ROOT / "config" / "true_truck_example.yaml"
SHIPPED = sorted(p for p in (ROOT / "bags" / "synth").iterdir() if p.is_dir())


def _warned(path: Path, config: Path) -> np.ndarray:
    res = replay(path, config=config, overrides={"observe.enabled": False})
    warn = (StabilityClass.POTENTIALLY_UNSTABLE, StabilityClass.UNSTABLE)
    return np.array([r.verdict in warn for r in res.results], dtype=bool)


def identifier_reading(truck, options, windows: int = 10) -> None:
    from dataclasses import replace as dc_replace

    from hop_monitor.calibration import ModeObservation, ObservationSet, WindowOperatingPoints, predict
    from hop_monitor.model.operating_point import grade_percent_to_rad
    from hop_monitor.monitor import ImuTracker, ObservedState, ObserveSettings
    from hop_monitor.sim import DriveSettings, DriveTruth, drive_imu
    print(f"\n0. the identifier's reading of the bounce mode's zeta: 60 s windows x {windows} of a steady drive, class C")
    print(f"   {'operating point':26s} {'damping x':>9s} {'model zeta':>10s} {'identified':>10s} {'scatter':>8s} {'found':>7s}")
    for payload_t, speed, grade in ((227.0, 8.0, 0.0), (0.0, 10.0, -8.0)):
        for scale in (0.5, 1.0, 1.5, 2.0):
            t = dc_replace(truck, tyre_damping_front_n_s_per_m=truck.tyre_damping_front_n_s_per_m * scale,
                           tyre_damping_rear_n_s_per_m=truck.tyre_damping_rear_n_s_per_m * scale)
            beta = float(grade_percent_to_rad(grade))
            pts = WindowOperatingPoints(np.array([speed]), np.array([beta]), np.array([payload_t * 1e3]), np.zeros(1))
            probe = ModeObservation("", 0, 0, "bounce", 2.0 if payload_t == 0 else 1.25, 1, 0, 1, pts)
            _, z_model = predict(t, options, ObservationSet((probe,), (), 60.0))
            total = 10.0 + 60.0 * windows
            d = drive_imu(t, DriveTruth(np.array([0.0, total]), np.full(2, speed), np.full(2, beta),
                                        np.full(2, payload_t * 1e3)), DriveSettings(segment_s=5.0, lift_off=False),
                          seed=int(scale * 100), options=options)
            tracker = ImuTracker(ObserveSettings(window_s=60.0, update_period_s=60.0, wheelbase_m=t.wheelbase_m))
            got = []
            for w in range(windows):
                sl = (d.imu.t_s > 10.0 + 60.0 * w) & (d.imu.t_s <= 10.0 + 60.0 * (w + 1))
                tracker.feed_many(d.imu.t_s[sl], d.imu.accel_mps2[sl], d.imu.gyro_rad_s[sl])
                u = tracker.update(float(d.imu.t_s[sl][-1]))
                if u.state is ObservedState.OK and np.isfinite(u.mode("bounce").zeta):
                    got.append(u.mode("bounce").zeta)
            where = f"{payload_t:.0f} t, {speed * 3.6:.0f} km/h, {grade:+.0f} %"
            print(f"   {where:26s} {scale:9.1f} {z_model[0]:10.3f} {np.mean(got) if got else float('nan'):10.3f} "
                  f"{np.std(got, ddof=1) if len(got) > 1 else float('nan'):8.3f} {len(got):3d}/{windows}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--minutes", type=float, default=60.0)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    _, ref_params = load_truck(REF)
    true_truck, true_params = load_truck(TRUE)
    from hop_monitor.model.stability import ModelOptions
    identifier_reading(true_truck, ModelOptions.from_params(true_params, power_limit_infeasible=False))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # 1. time
        hour = tmp / "hour"
        t0 = time.perf_counter()
        write_synth(hour, "long_haul", duration_s=args.minutes * 60, truck_config=TRUE)
        print(f"synth {args.minutes:g} min of long_haul with the true truck's IMU: {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        replay(hour, config=REF)
        base = time.perf_counter() - t0
        t0 = time.perf_counter()
        data = gather_observations([hour], config=REF)
        t_gather = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = calibrate(ref_params, data)
        t_fit = time.perf_counter() - t0
        print(f"\n1. calibration of {args.minutes:g} min of 100 Hz IMU, one core")
        print(f"   {'baseline: replay with the node observe settings':52s} {base:7.1f} s")
        print(f"   {'calibrate: collect observed modes (60 s windows)':52s} {t_gather:7.1f} s")
        print(f"   {'calibrate: fit':52s} {t_fit:7.1f} s")
        print(f"   {'calibrate: total (target <= 60 s)':52s} {t_gather + t_fit:7.1f} s  ({len(data)} observations)")
        print("   what one hour pins: " + ", ".join(
            f"{p.parameter.symbol} {p.parameter.shown(p.value):.4g} (true {p.parameter.shown(true_params[p.parameter.name]):.4g})"
            for p in result.parameters if p.pinned) + "; not pinned: "
            + ", ".join(p.parameter.symbol for p in result.parameters if not p.pinned))
        # 2. recovery from one haul cycle per seed
        print(f"\n2. one haul cycle (long_haul, 23 min) per seed, {args.seeds} seeds: calibrated vs true")
        rows: dict[str, list] = {}
        cal_file = None
        for seed in range(args.seeds):
            bag = tmp / f"cycle{seed}"
            write_synth(bag, "long_haul", seed=seed, truck_config=TRUE)
            res = calibrate(ref_params, gather_observations([bag], config=REF))
            if seed == 0:
                cal_file = write_truck_file(tmp / "calibrated.yaml", res, str(REF))
            for p in res.parameters:
                truth = true_params[p.parameter.name]
                rows.setdefault(p.parameter.name, []).append((p, truth))
        print(f"   {'parameter':34s} {'start':>9s} {'true':>9s} {'best fit (mean)':>18s} {'error':>7s} "
              f"{'pinned':>7s} {'pinned err<10%':>15s} {'true in 95 %':>12s}")
        for name, items in rows.items():
            q = items[0][0].parameter
            vals = np.array([p.value for p, _ in items])
            truth = items[0][1]
            pinned = [p for p, _ in items if p.pinned]
            ok = sum(abs(p.value / truth - 1) < 0.10 for p in pinned)
            inside = sum(p.low95 <= truth <= p.high95 for p, _ in items)
            print(f"   {q.symbol + ' (' + (q.unit or '-') + ')':34s} {q.shown(items[0][0].start):9.4g} {q.shown(truth):9.4g} "
                  f"{q.shown(vals.mean()):18.4g} {vals.mean() / truth - 1:+7.1%} {len(pinned):4d}/{len(items)} "
                  f"{ok:12d}/{len(pinned)} {inside:9d}/{len(items)}")
        # 3. warnings before/after over the shipped scenarios
        print("\n3. cycles whose verdict warns (POTENTIALLY_UNSTABLE or UNSTABLE, after the hysteresis) over the shipped synthetic bags")
        print(f"   {'bag':28s} {'true truck':>10s} {'reference: true/false':>22s} {'calibrated: true/false':>23s}")
        tot = np.zeros(5, dtype=np.int64)
        for bag in SHIPPED:
            w_true, w_ref, w_cal = _warned(bag, TRUE), _warned(bag, REF), _warned(bag, cal_file)
            n = min(len(w_true), len(w_ref), len(w_cal))
            w_true, w_ref, w_cal = w_true[:n], w_ref[:n], w_cal[:n]
            row = np.array([w_true.sum(), (w_ref & w_true).sum(), (w_ref & ~w_true).sum(), (w_cal & w_true).sum(),
                            (w_cal & ~w_true).sum()])
            tot += row
            print(f"   {bag.name:28s} {row[0]:10d} {row[1]:>12d}/{row[2]:<9d} {row[3]:>12d}/{row[4]:<10d}")
        print(f"   {'all':28s} {tot[0]:10d} {tot[1]:>12d}/{tot[2]:<9d} {tot[3]:>12d}/{tot[4]:<10d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
