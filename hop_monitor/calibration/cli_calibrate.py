"""``hop-monitor calibrate``: the parser and the command (cli.py wires them: ``add_parser(sub)``).

``run(args)``: ``gather_observations`` over the bags (one replay each, a progress line per bag), ``calibrate``,
the table of starting vs calibrated values with their 95 % intervals and identifiability, ``write_truck_file``
(and ``--json``). Bad input raises a HopMonitorError (cli.main prints it in one line, exit 2); nothing is
written unless the fit ran.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from ..cli_types import in_range

__all__ = ["add_parser", "run", "EXAMPLE"]

EXAMPLE = ("hop-monitor synth long_haul --truck config/true_truck_example.yaml --out true_haul\n"
           "  hop-monitor calibrate true_haul --truck config/reference_truck.yaml --out my_truck.yaml")
_MIN_WINDOW_S, _MAX_WINDOW_S = 20.0, 600.0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``calibrate`` to ``subparsers``; returns the new parser."""
    cp = subparsers.add_parser(
        "calibrate", help="fit the truck's tyre damping/stiffness and pitch inertia to the IMU's observed modes",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Replay each BAG (telemetry and /imu) through the monitor, collect the bounce and pitch modes "
                    "the IMU shows in non-overlapping windows, and fit the uncertain truck parameters -- tyre "
                    "damping front/rear, tyre stiffness front/rear (or a load-deflection table's scale), I_yy empty "
                    "and full -- so that the model's modes at the recorded operating points match them "
                    "(scipy.optimize.least_squares, weighted by the observed uncertainties; docs/model.md §12).\n\n"
                    "Prints each parameter's starting and calibrated value, its 95 % interval, and whether the "
                    "data pin it (an empty-truck recording cannot fix the loaded I_yy: it says so). Writes a "
                    "params file the node, point, replay and sweep accept, its provenance in a comment block.",
        epilog="Example (the calibration loop on synthetic data, README 'Calibrating the model to your truck'):\n  "
               + EXAMPLE + "\n  hop-monitor replay true_haul --config my_truck.yaml "
                           "--compare-config config/reference_truck.yaml --out replay_calibrated")
    cp.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bag directories with the inputs and an IMU")
    cp.add_argument("--truck", required=True, metavar="YAML",
                    help="the starting params file (its other settings are kept in the output)")
    cp.add_argument("--out", required=True, metavar="YAML", help="the calibrated params file to write")
    cp.add_argument("--window", type=in_range(_MIN_WINDOW_S, _MAX_WINDOW_S, "s"), default=60.0, metavar="S",
                    help=f"identification window, {_MIN_WINDOW_S:g}-{_MAX_WINDOW_S:g} s (default 60, the node's)")
    cp.add_argument("--imu-topic", default="/imu", metavar="TOPIC", help="IMU topic (default /imu)")
    cp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter of the starting file (e.g. input.payload_source=fixed)")
    cp.add_argument("--resamples", type=in_range(0, 1000, integer=True), default=None, metavar="N",
                    help="bootstrap refits over the windows for the intervals (default 30; 0: the covariance alone)")
    cp.add_argument("--json", default=None, metavar="FILE", help="also write the result as JSON")
    cp.add_argument("--overwrite", action="store_true", help="replace an existing --out / --json")
    cp.set_defaults(func=run)
    return cp


def format_table(result) -> list[str]:
    rows = [("parameter", "starting", "best fit", "95 % interval", "written", "pinned by the data")]
    for p in result.parameters:
        q = p.parameter
        unit = f" ({q.unit})" if q.unit else ""
        rows.append((f"{q.symbol}{unit}", f"{q.shown(p.start):.4g}", f"{q.shown(p.value):.4g}",
                     f"[{q.shown(p.low95):.3g}, {q.shown(p.high95):.3g}]", f"{q.shown(p.written):.4g}",
                     "yes" if p.pinned else f"no: {p.note}"))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    return ["  ".join(c.ljust(w) for c, w in zip(r[:5], widths)) + "  " + r[5] for r in rows]


def _as_json(result, out: str) -> dict:
    d = result.data
    return {"calibrated_file": out, "window_s": d.window_s, "observations": len(d),
            "recordings": [{"path": r.path, "start_ns": r.start_ns, "end_ns": r.end_ns, "windows": r.windows,
                            "used": r.used} for r in d.recordings],
            "left_out": dict(d.skipped), "chi2_before": result.chi2_before, "chi2_after": result.chi2_after,
            "residuals": result.n_residuals, "converged": result.converged,
            "zeta_min": {"start": result.zeta_min_start, "best_fit": result.zeta_min_best,
                         "written": result.zeta_min_written},
            "chi2_written": result.chi2_written,
            "parameters": [{"name": p.parameter.name, "start": p.start, "value": p.value, "low95": p.low95,
                            "high95": p.high95, "written": p.written, "pinned": p.pinned, "note": p.note}
                           for p in result.parameters],
            "fits": [{"start_s": f.observation.start_s, "end_s": f.observation.end_s, "label": f.observation.label,
                      "frequency_hz": f.observation.frequency_hz, "frequency_std_hz": f.observation.frequency_std_hz,
                      "zeta": f.observation.zeta, "zeta_std": f.observation.zeta_std,
                      "payload_t": f.observation.mean_payload_kg / 1e3, "speed_mps": f.observation.mean_speed_mps,
                      "before": [f.frequency_before_hz, f.zeta_before], "after": [f.frequency_after_hz, f.zeta_after]}
                     for f in result.fits]}


def _check_output(flag: str, path: Path, overwrite: bool) -> None:
    """Refuse an output path that cannot be written, before any replay."""
    from ..errors import ConfigError
    if not str(path).strip():
        raise ConfigError(f"{flag}: the output path is empty")
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a directory, expected a file name")
    if path.exists() and not overwrite:
        raise ConfigError(f"{flag} {path}: exists (use --overwrite to replace it)")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: the directory {parent} is not writable")


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..model.params import parse_override
    from ..model.truck import load_truck
    from .fit import calibrate
    from .observations import gather_observations
    from .truck_file import write_truck_file, written_lines

    started = time.perf_counter()
    out = Path(args.out)
    start_file = Path(args.truck)
    _check_output("--out", out, args.overwrite)
    if start_file.exists() and out.exists() and out.resolve() == start_file.resolve():
        raise ConfigError(f"--out {out}: is the starting --truck file; write the calibrated truck elsewhere")
    if args.json is not None:
        _check_output("--json", Path(args.json), args.overwrite)
        if Path(args.json).resolve() == out.resolve():
            raise ConfigError(f"--json {args.json}: is the --out file; give the JSON report a name of its own")
    for bag in args.bags:
        if not Path(bag).exists():
            raise ConfigError(f"{bag}: no such bag")
    overrides = dict(parse_override(o) for o in args.set)
    _, params = load_truck(start_file, overrides)  # a bad starting file is refused before any replay
    n = len(args.bags)
    seen = [0]

    def progress(path: str) -> None:
        seen[0] += 1
        print(f"replaying {path} ({seen[0]}/{n}) ...", file=sys.stderr, flush=True)

    data = gather_observations(args.bags, config=start_file, overrides=overrides, window_s=args.window,
                               imu_topic=args.imu_topic, progress=progress)
    result = calibrate(params, data, resamples=args.resamples)
    d = result.data
    print(f"{len(d)} observed modes ({d.count('bounce')} bounce, {d.count('pitch')} pitch) in {d.window_s:g} s windows"
          + "".join(f"; left out: {k} x{v}" for k, v in sorted(d.skipped.items())))
    for line in format_table(result):
        print(line)
    print(f"fit: chi^2 {result.chi2_before:.1f} -> {result.chi2_after:.1f} over {result.n_residuals} residuals "
          f"({result.zeta_fitted} of {len(d)} damping ratios readable)"
          + ("" if result.converged else f" (did not converge: {result.message})"))
    for line in written_lines(result):
        print(line)
    command = {"bags": [str(b) for b in args.bags], "window_s": args.window, "imu_topic": args.imu_topic,
               "set": list(args.set), "resamples": result.resamples}
    text_json = json.dumps({**_as_json(result, str(out)), "command": command}, indent=1) if args.json else None
    write_truck_file(out, result, str(start_file), overwrite=args.overwrite, command=command)
    if text_json is not None:
        tmp = Path(args.json).with_name(f".{Path(args.json).name}.partial")
        try:
            tmp.write_text(text_json)
            os.replace(tmp, args.json)
        except BaseException:
            tmp.unlink(missing_ok=True)
            out.unlink(missing_ok=True)  # both or neither
            raise
    pinned = [p for p in result.parameters if p.pinned]
    print(f"wrote {out} (replays and fit {time.perf_counter() - started:.1f} s)"
          + (f"; run the node with it: hop_monitor_node --ros-args --params-file {out}" if pinned else
             "; the data pin nothing: it holds the starting truck's values (record more, see above)"))
    return 0
