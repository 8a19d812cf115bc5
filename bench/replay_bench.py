"""Benchmark: offline replay throughput on a one-hour synthetic haul bag with 50 Hz inputs.

Side by side in the same run, pinned to one core, for the same telemetry stored as MCAP and as sqlite3:
  * reading + decoding the bag alone (rosbags);
  * the replay analysis (``bags.replay``: read, filters, a monitor cycle every 50 ms of bag time
    with verdict, safe-speed scan and 243-case robust margin) -- target >= 1000x real time;
  * the same replay on the node's filterpy input filters (``--estimator filterpy``), one run;
  * the baseline: the same monitor driven the way the node drives it, ``feed`` per message and
    ``step`` per tick, over the first minutes of the bag (extrapolated to the whole bag);
  * writing the outputs (timeline.csv, summary.json, results bag; no plot), reported apart.
Times are the median of ``--repeat`` runs (best in brackets).

    ./dev.sh bench replay_bench [--minutes 60] [--repeat 3]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core means one thread too (set before numpy loads)

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from hop_monitor.bags import read_inputs, replay, write_replay_outputs, write_synth  # noqa: E402
from hop_monitor.model.truck import load_truck  # noqa: E402
from hop_monitor.monitor import INPUT_NAMES, Monitor, MonitorSettings  # noqa: E402


def timed(fn, repeat: int) -> tuple[float, float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), out


def node_style(bag: Path, seconds: float) -> tuple[float, int]:
    """feed/step per message and tick, as the node does, over the first ``seconds`` of the bag."""
    truck, params = load_truck()
    msgs, _ = read_inputs(bag, params)
    mon = Monitor(truck, MonitorSettings.from_params(params))  # the node's default: filterpy filters
    t0, period = int(msgs.receive_ns[0]), 50_000_000
    k, n = 0, len(msgs)
    cycles = int(seconds * 20)
    start = time.perf_counter()
    for c in range(cycles):
        tick = t0 + c * period
        while k < n and msgs.receive_ns[k] <= tick:
            rs = msgs.receive_ns[k] * 1e-9
            mon.feed(INPUT_NAMES[msgs.which[k]], rs, float(msgs.value_si[k]), rs)
            k += 1
        mon.step(tick * 1e-9)
    return time.perf_counter() - start, cycles


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline-minutes", type=float, default=2.0)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    span = args.minutes * 60
    _, params = load_truck()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ("mcap", "sqlite3"):
            bag = Path(tmp) / f"haul_1h_{storage}"
            # the margin path (inputs at 50 Hz): the observed modes of an IMU are timed by bench/modal_id_bench.py
            write_synth(bag, "haul_cycle", rate_hz=50.0, duration_s=span, storage=storage, imu=False)
            replay(bag)  # numba kernels and the page cache warm, as for any second run
            t_read, b_read, (msgs, _) = timed(lambda: read_inputs(bag, params), args.repeat)
            t_rep, b_rep, res = timed(lambda: replay(bag), args.repeat)
            rows[storage] = (len(msgs), len(res.results), t_read, b_read, t_rep, b_rep)
            if storage == "mcap":
                t_fp, _, res_fp = timed(lambda: replay(bag, estimator="filterpy"), 1)
                t_base, base_cycles = node_style(bag, args.baseline_minutes * 60)
                t0 = time.perf_counter()
                write_replay_outputs(res, Path(tmp) / "out", plot=False)
                t_out = time.perf_counter() - t0
                verdicts = res.verdict_sequence()
    n_msgs, n_cyc = rows["mcap"][:2]
    print(f"bag: {span / 60:.0f} min haul cycle (looped), 3 inputs at 50 Hz = {n_msgs:,} messages, "
          f"{n_cyc:,} cycles at 20 Hz; one core; median of {args.repeat} [best]")
    for storage, (_, _, t_read, b_read, t_rep, b_rep) in rows.items():
        print(f"  {storage:8s} read + decode only      {t_read:6.2f} s [{b_read:5.2f}]  {span / t_read:6.0f}x real time")
        print(f"  {storage:8s} replay analysis        {t_rep:6.2f} s [{b_rep:5.2f}]  {span / t_rep:6.0f}x real time   "
              f"(target >= 1000x: {'MET' if span / t_rep >= 1000 else 'MISSED'}; "
              f"{(t_rep - t_read) / n_cyc * 1e6:.1f} us per cycle after reading)")
    same = [r.verdict for r in res_fp.results] == [r.verdict for r in res.results]
    print(f"  mcap     replay, filterpy filters {t_fp:6.2f} s           {span / t_fp:6.0f}x real time   "
          f"(--estimator filterpy, one run; verdicts {'identical' if same else 'DIFFER'} on every cycle)")
    t_node = t_base * n_cyc / base_cycles
    print(f"  baseline: node-style feed/step   {t_node:6.2f} s           {span / t_node:6.0f}x real time   "
          f"(measured over the first {args.baseline_minutes:g} min; the replay is {t_node / rows['mcap'][4]:.0f}x faster)")
    print(f"  outputs (timeline.csv, summary.json, results bag; no plot): {t_out:.1f} s "
          f"-> replay + outputs {span / (rows['mcap'][4] + t_out):.0f}x real time")
    print(f"  verdicts: {' -> '.join(verdicts[:7])}{' ...' if len(verdicts) > 7 else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
