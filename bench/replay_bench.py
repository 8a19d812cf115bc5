"""Benchmark: offline replay throughput on a one-hour synthetic haul bag with 50 Hz inputs.

Side by side in the same run: reading + deserialising the bag alone, the input filters alone
(the same InputFilter objects, fed the same messages), and the whole replay (filters + a monitor
cycle every 50 ms of bag time: verdict, safe-speed scan, 243-case robust margin).

    ./dev.sh bench replay_bench [--minutes 60]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from hop_monitor.bags import read_inputs, replay, write_synth
from hop_monitor.estimator import GRADE, PAYLOAD, SPEED, InputFilter
from hop_monitor.truck import load_truck


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "haul_1h"
        t0 = time.perf_counter()
        write_synth(bag, "haul_cycle", rate_hz=50.0, duration_s=args.minutes * 60)
        t_write = time.perf_counter() - t0
        _, params = load_truck()
        t0 = time.perf_counter()
        msgs, _ = read_inputs(bag, params)
        t_read = time.perf_counter() - t0
        filters = {"speed": InputFilter(SPEED), "grade": InputFilter(GRADE), "payload": InputFilter(PAYLOAD)}
        t0 = time.perf_counter()
        for m in msgs:
            filters[m.name].update(m.receive_ns * 1e-9, m.value_si)
        t_filters = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = replay(bag)
        t_replay = time.perf_counter() - t0
    span = args.minutes * 60
    print(f"bag: {span / 60:.0f} min haul cycle (looped), 3 inputs at 50 Hz = {len(msgs):,} messages "
          f"(written in {t_write:.1f} s); {len(res.results):,} cycles at 20 Hz")
    print(f"  read + deserialise only      {t_read:7.2f} s   {span / t_read:8.0f}x real time")
    print(f"  input filters only (filterpy){t_filters:7.2f} s   {span / t_filters:8.0f}x real time")
    print(f"  full replay                  {t_replay:7.2f} s   {span / t_replay:8.0f}x real time   "
          f"(target >= 1000x: {'MET' if span / t_replay >= 1000 else 'MISSED'})")
    cyc = t_replay - t_read - t_filters
    print(f"  of which monitor cycles      {cyc:7.2f} s   {cyc / len(res.results) * 1e6:8.0f} us per cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
