"""Benchmark: offline replay throughput on a one-hour synthetic haul bag with 50 Hz inputs.

Side by side in the same run, on one core:
  * reading + decoding the bag alone (rosbags);
  * the whole replay analysis (``bags.replay``: read, filters, a monitor cycle every 50 ms of bag
    time with verdict, safe-speed scan and 243-case robust margin; target >= 1000x real time);
  * the baseline: the same monitor driven the way the node drives it, ``feed`` per message and
    ``step`` per tick, on the first minutes of the bag (extrapolated to the hour);
  * writing the outputs (timeline.csv, summary.json, results bag; report.png) -- reported apart.

    ./dev.sh bench replay_bench [--minutes 60]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hop_monitor.bags import read_inputs, replay, summarize, write_replay_outputs, write_synth
from hop_monitor.monitor import INPUTS, Monitor, MonitorSettings
from hop_monitor.truck import load_truck


def node_style(bag: Path, seconds: float) -> tuple[float, int]:
    """feed/step per message and tick, as the node does, over the first ``seconds`` of the bag."""
    truck, params = load_truck()
    msgs, _ = read_inputs(bag, params)
    mon = Monitor(truck, MonitorSettings.from_params(params))
    t0 = int(msgs.receive_ns[0])
    period = 50_000_000
    k, n = 0, len(msgs)
    start = time.perf_counter()
    cycles = int(seconds * 20)
    for c in range(cycles):
        tick = t0 + c * period
        while k < n and msgs.receive_ns[k] <= tick:
            rs = msgs.receive_ns[k] * 1e-9
            mon.feed(INPUTS[msgs.which[k]], rs, float(msgs.value_si[k]), rs)
            k += 1
        mon.step(tick * 1e-9)
    return time.perf_counter() - start, cycles


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--baseline-minutes", type=float, default=2.0)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "haul_1h"
        t0 = time.perf_counter()
        write_synth(bag, "haul_cycle", rate_hz=50.0, duration_s=args.minutes * 60)
        t_write = time.perf_counter() - t0
        _, params = load_truck()
        replay(bag)  # numba kernels and the page cache warm, as for any second run
        t0 = time.perf_counter()
        msgs, _ = read_inputs(bag, params)
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = replay(bag)
        t_replay = time.perf_counter() - t0
        t_base, base_cycles = node_style(bag, args.baseline_minutes * 60)
        t0 = time.perf_counter()
        summ = summarize(res)
        t_summary = time.perf_counter() - t0
        t0 = time.perf_counter()
        write_replay_outputs(res, Path(tmp) / "out", plot=False)
        t_outputs = time.perf_counter() - t0
    span = args.minutes * 60
    n_cyc = len(res.results)
    base_rate = base_cycles / t_base  # cycles per second, node-style
    print(f"bag: {span / 60:.0f} min haul cycle (looped), 3 inputs at 50 Hz = {len(msgs):,} messages "
          f"(written in {t_write:.1f} s); {n_cyc:,} cycles at 20 Hz; one core")
    print(f"  read + decode only                {t_read:7.2f} s   {span / t_read:8.0f}x real time")
    print(f"  replay analysis (bags.replay)     {t_replay:7.2f} s   {span / t_replay:8.0f}x real time   "
          f"(target >= 1000x: {'MET' if span / t_replay >= 1000 else 'MISSED'})")
    print(f"    of which after reading          {t_replay - t_read:7.2f} s   "
          f"{(t_replay - t_read) / n_cyc * 1e6:8.1f} us per cycle")
    print(f"  baseline: node-style feed/step    {n_cyc / base_rate:7.2f} s   {span / (n_cyc / base_rate):8.0f}x real time"
          f"   ({t_base:.1f} s for the first {args.baseline_minutes:g} min; replay is "
          f"{(n_cyc / base_rate) / t_replay:.0f}x faster)")
    print(f"  summary                           {t_summary:7.2f} s")
    print(f"  outputs (timeline, summary, results bag; no plot) {t_outputs:.1f} s "
          f"({span / (t_replay + t_outputs):.0f}x real time for replay + outputs)")
    print(f"  verdicts: {' -> '.join(summ['verdict_sequence'][:7])}{' ...' if len(summ['verdict_sequence']) > 7 else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
