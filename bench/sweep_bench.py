"""Benchmark: the study's fast path against eigenvalues, side by side in one run.

On one fixed sample of reference-grid cases (the same M, C, K for every route):
  (a) fast path: compiled Routh-Hurwitz classifier (hop_monitor.model.routh)
  (b) batched numpy eigenvalues of the 5-state matrices (np.linalg.eigvals on (n, 5, 5))
  (c) a plain per-case loop (np.linalg.eigvals one matrix at a time)
then the wall time of the full reference study (2 x 33,203,125 cases) under each preset, side by side:
thesis (config/reference_grid.yaml, the source's conventions, the default) and physical
(config/physical_grid.yaml). Budget: <= 10 s wall per full study on 2 cores.

    ./dev.sh bench sweep_bench [--sample N] [--workers N] [--skip-study] [--preset thesis|physical ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from hop_monitor.model.dynamics import state_matrix
from hop_monitor.model.routh import classify_batch
from hop_monitor.model.stability import classify, evaluate
from hop_monitor.study.sweep import PRESETS, load_grid, preset_grid_path, run_sweep, scenario_params
from hop_monitor.model.truck import load_truck


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sample", type=int, default=400_000)
    ap.add_argument("--loop-sample", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--skip-study", action="store_true")
    ap.add_argument("--preset", action="append", choices=list(PRESETS), default=None,
                    help="preset(s) whose full study to time (default: all, side by side)")
    args = ap.parse_args()

    base_truck = load_truck()[0]
    grid = load_grid()  # the thesis preset: the benchmark sample comes from its cases
    truck, options = grid.truck_for(base_truck), grid.model_options()
    rng = np.random.default_rng(0)
    parts = []
    for sc in grid.scenarios.values():
        flat = rng.integers(0, sc.n_cases, args.sample // 2)
        vp, V, beta = scenario_params(truck, sc, np.unravel_index(flat, sc.shape))
        parts.append(evaluate(vp, V, beta, 0.0, options))
    md = np.concatenate([p.mx.mass_diag for p in parts])
    C = np.concatenate([p.mx.damping for p in parts])
    K = np.concatenate([p.mx.stiffness for p in parts])
    ok = np.concatenate([p.stability_class for p in parts]) != 3
    md, C, K = md[ok], C[ok], K[ok]
    n = len(md)
    from hop_monitor.model.dynamics import Matrices
    A = state_matrix(Matrices(md, C, K))
    classify_batch(md[:10], C[:10], K[:10], 0.05)  # compile / load cache outside the timing

    t_fast, fast = best_of(lambda: classify_batch(md, C, K, 0.05))
    t_eig, eig = best_of(lambda: classify(np.linalg.eigvals(A), 0.05)["class"], repeat=1)
    m = min(args.loop_sample, n)
    t_loop, loop = best_of(lambda: np.array([classify(np.linalg.eigvals(A[i]), 0.05)["class"] for i in range(m)]),
                           repeat=1)
    assert np.array_equal(fast, eig), "fast path and eigenvalues disagree on the benchmark sample"
    assert np.array_equal(loop, eig[:m])
    r_fast, r_eig, r_loop = n / t_fast, n / t_eig, m / t_loop
    print(f"sample: {n:,} feasible reference-grid cases (thesis preset, both scenarios); classes agree on all of them")
    print(f"  (a) fast path (Routh-Hurwitz, numba)      {r_fast:14,.0f} cases/s   1.0x")
    print(f"  (b) batched numpy eigenvalues             {r_eig:14,.0f} cases/s   fast path is {r_fast / r_eig:6.1f}x")
    print(f"  (c) plain per-case eigenvalue loop        {r_loop:14,.0f} cases/s   fast path is {r_fast / r_loop:6.1f}x "
          f"(on {m:,} cases)")
    if args.skip_study:
        return 0
    rows = []
    for preset in args.preset or list(PRESETS):
        g = load_grid(preset_grid_path(preset), truck=base_truck)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            res = run_sweep(g, out, truck=base_truck, workers=args.workers, progress=False)
            total = time.perf_counter() - t0
        n_cases = sum(s["n_cases"] for s in res.scenarios.values())
        unstable = "/".join(f"{int(s['counts'][2]):,}" for s in res.scenarios.values())
        rows.append((preset, n_cases, res.wall_s, total, res.workers, unstable))
    print(f"full reference study, {args.workers} workers requested:")
    print(f"  {'preset':10s} {'cases':>12s} {'classify s':>11s} {'total s':>8s} {'workers':>8s} {'cases/s':>12s}  unstable")
    for preset, n_cases, wall, total, workers, unstable in rows:
        print(f"  {preset:10s} {n_cases:>12,} {wall:>11.2f} {total:>8.2f} {workers:>8d} {n_cases / wall:>12,.0f}  {unstable}")
    print("  (classify: the chunked classification; total: with eigenvalues of the unstable cases and the "
          "root-locus sample)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
