"""``hop-monitor``: one entry point, subcommands forwarding to library functions.

Errors in the user's input print one line ``hop-monitor CMD: error: ...`` and
exit with code 2 (no traceback unless ``--debug``).
"""

from __future__ import annotations

import argparse
import time
import json
import math
import os
import re
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .cli_types import finite as _finite
from .cli_types import in_range as _in_range
from .errors import HopMonitorError
from .model.params import ESTIMATOR_BACKENDS, parse_override
from .monitor import IMU_INPUT, INPUTS, OUTPUTS
from .model.point import KMH_PER_MPS, PointReport, point_report
from .model.stability import ModelOptions
from .model.truck import load_truck
from .calibration import cli_calibrate
from .sim import cli_simulate

_STARTED = time.perf_counter()  # the command's start, for the whole-command time it prints

__all__ = ["main", "format_point_table"]


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad arguments in one line, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


# Physical bounds of the command-line inputs (stated in --help).
MAX_SPEED_MPS = 60.0  # 216 km/h, as monitor.top_speed_mps; haul trucks top out near 65 km/h
MAX_GRADE_PERCENT = 100.0  # 45 degrees; haul roads stay under about 20 %
MAX_ACCEL_MPS2 = 10.0  # about 1 g, beyond any traction limit
MAX_SPEEDUP = 1000.0  # sim time vs wall time in demo/record
MAX_RATE_HZ = 1000.0
MAX_SYNTH_DURATION_S = 86_400.0
MAX_SYNTH_SAMPLES = 5_000_000  # per topic (rate x duration): an hour at 1000 Hz, a day at 50 Hz
_SCHEDULER = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


def _scheduler_address(text: str) -> str:
    m = _SCHEDULER.match(text.strip())
    if not m or not 1 <= int(m.group(1)) <= 65535:
        raise argparse.ArgumentTypeError(f"'{text}' is not a Dask scheduler address: expected tcp://HOST:PORT "
                                         "(e.g. tcp://10.0.0.5:8786)")
    return text.strip()


def _out_path(kind: str):
    """An argparse type for an output path: ``kind`` 'dir' (must be a directory if it exists) or 'bag'
    (an existing path is handled by --overwrite); either way it must be creatable: the nearest existing
    ancestor a writable directory. (Whatever still fails when writing, e.g. in /proc, is reported by main.)"""
    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError("the output path is empty")
        p = Path(text)
        if kind == "dir" and p.exists() and not p.is_dir():
            raise argparse.ArgumentTypeError(f"'{text}' is a file, not a directory")
        anc = p.parent if p.exists() else p
        anc = Path(os.path.abspath(anc))
        while not anc.exists() and anc != anc.parent:
            anc = anc.parent
        if not anc.is_dir():
            raise argparse.ArgumentTypeError(f"'{text}' cannot be created: {anc} is a file, not a directory")
        if not os.access(anc, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"'{text}' cannot be created: {anc} is not writable")
        return text
    parse.__name__ = "path"
    return parse


def _check_args(args: argparse.Namespace) -> str | None:
    """Checks that involve more than one argument; the problem in one line, or None."""
    if args.command == "synth" and args.duration is not None and args.duration * args.rate_hz > MAX_SYNTH_SAMPLES:
        return (f"--duration {args.duration:g} s at --rate-hz {args.rate_hz:g} is "
                f"{args.duration * args.rate_hz:,.0f} samples per topic: beyond the limit of {MAX_SYNTH_SAMPLES:,}")
    if args.command == "record" and args.no_imu and not args.scenario:
        return "--no-imu applies to --scenario (the live demo's publisher); a plain record takes what is published"
    if args.command == "synth" and args.duration is not None and not args.no_imu:
        from .sim import IMU_RATE_HZ
        if args.duration * IMU_RATE_HZ > MAX_SYNTH_SAMPLES:
            return (f"--duration {args.duration:g} s is {args.duration * IMU_RATE_HZ:,.0f} IMU samples "
                    f"({IMU_RATE_HZ:g} Hz): beyond the limit of {MAX_SYNTH_SAMPLES:,} (use --no-imu for a longer bag)")
    return None


def _json_safe(x: Any) -> Any:
    """JSON-ready copy: NaN and infinities (no value: infeasible point, undefined criterion) become null."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ---------------------------------------------------------------- point
def format_point_table(r: PointReport) -> str:
    """Human-readable table of a ``model.point.PointReport``."""
    i, v, o, f = r.inputs, r.vehicle, r.operating_point, r.feasibility
    yes = lambda b: "FAIL" if b else "ok"  # noqa: E731
    lines = [
        f"hop-monitor point — truck {r.truck}",
        "",
        "Operating point",
        f"  speed            {i.speed_kmh:10.2f} km/h  ({i.speed_mps:.3f} m/s)",
        f"  grade            {i.grade_percent:10.2f} %     ({i.grade_deg:.3f} deg, atan mapping)",
        f"  payload          {i.payload_t:10.1f} t     mass {v.mass_kg / 1000:.1f} t",
        f"  acceleration     {i.accel_mps2:10.3f} m/s^2",
        f"  geometry         a {v.a_m:.3f} m  b {v.b_m:.3f} m  h {v.h_m:.3f} m  I_yy {v.iyy_kg_m2:.3g} kg m^2",
        f"  rear force F_r0  {o.force_rear_n / 1000:10.1f} kN",
        f"  axle loads       N_f0 {o.load_front_n / 1000:.1f} kN   N_r0 {o.load_rear_n / 1000:.1f} kN",
        f"  traction         mu {o.mu:.4f}   C {o.wheel_numeric:.3f}   slip {o.slip:.5f}   "
        f"lambda {o.traction_slope:.3f}",
        f"  wheel speed      {o.wheel_speed_rad_s:10.3f} rad/s",
        f"  power P_r0       {o.power_w / 1000:10.1f} kW",
    ]
    t = r.tyres
    if t is not None and t.stiffness_model == "load_table":  # (a constant stiffness is the truck file's own)
        beyond = lambda inside: "" if inside else "  OUTSIDE THE TABLE: its end slope is used"  # noqa: E731
        lines += [f"  tyres (table)    front {t.load_per_tyre_front_n / 1000:.1f} kN/tyre -> "
                  f"{t.stiffness_front_n_per_m / 1000:.0f} kN/m{beyond(t.front_load_within_table)}",
                  f"                   rear  {t.load_per_tyre_rear_n / 1000:.1f} kN/tyre -> "
                  f"{t.stiffness_rear_n_per_m / 1000:.0f} kN/m{beyond(t.rear_load_within_table)}"]
    lines += [
        "",
        "Feasibility",
        f"  front wheel lift {yes(f.front_wheel_lift)}   rear wheel lift {yes(f.rear_wheel_lift)}   "
        f"traction {yes(f.traction_limit)}   power {yes(f.power_limit)}"
        + ("  (advisory)" if f.power_limit_is_advisory else "")
        + (f"   input {yes(True)}" if f.invalid_input else ""),
        "",
    ]
    if r.eigenvalues:
        lines.append("Eigenvalues (5-state form; the exact s = 0 root of x is removed)")
        lines.append(f"  {'sigma 1/s':>12} {'omega rad/s':>12} {'zeta':>9} {'freq Hz':>8}")
        for e in r.eigenvalues:
            z = "   -" if e.zeta is None else f"{e.zeta:9.4f}"
            lines.append(f"  {e.real_per_s:12.4f} {e.imag_rad_per_s:12.4f} {z} {e.frequency_hz:8.3f}")
        lines.append("")
    if r.verdict == "INFEASIBLE":
        return "\n".join(lines + [f"Verdict          INFEASIBLE  ({r.reason}): no stability class, margin n/a"])
    lines += [
        f"Verdict          {r.verdict}",
        f"  zeta_min       {r.zeta_min:.4f}   (zeta_SM {r.zeta_sm:g})",
        f"  margin         {r.margin:+.4f}",
        f"  least-damped   {r.frequency_hz:.3f} Hz, growth rate {r.growth_rate_per_s:+.4f} 1/s",
        f"  D              {r.D:.4g}   ({'> 0: no undamped flutter' if r.D > 0 else '<= 0: undamped flutter' if r.D == r.D else 'n/a'})",
        f"  H_hat          {r.H_hat:.4g}   ({'> 0: passes the sufficient test' if r.H_hat > 0 else '<= 0: not proven stable' if r.H_hat == r.H_hat else 'n/a'})",
    ]
    return "\n".join(lines)


def _cmd_point(args: argparse.Namespace) -> int:
    speed_mps = args.speed_mps if args.speed_mps is not None else args.speed_kmh / KMH_PER_MPS
    r = point_report(speed_mps, args.grade_percent, args.payload_t, config=args.config,
                     overrides=dict(parse_override(o) for o in args.set), accel_mps2=args.accel_mps2,
                     power_advisory=args.power_advisory)
    print(json.dumps(_json_safe(r.as_dict()), indent=2, default=_json_default, allow_nan=False) if args.json
          else format_point_table(r))
    return 0


def _json_default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x).__name__)


# ---------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hop-monitor", description=(
        "Power-hop stability tools for mining haul trucks: evaluate operating points, run the "
        "live demo, and analyse telemetry offline. point, replay and sweep read the same ROS 2 "
        "params file as the node (--config; default: the reference 250-ton truck)."),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Examples:\n  hop-monitor point --speed-kmh 40 --grade-percent -10 --payload-t 227\n"
               "  hop-monitor point --speed-mps 11 --grade-percent 8 --payload-t 0 --json\n"
               "  hop-monitor demo --duration 60")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    pt = sub.add_parser("point", help="evaluate one operating point and print the verdict table",
                        description="Evaluate one operating point: operating point, feasibility checks, "
                                    "every eigenvalue with zeta and Hz, verdict, margin, D and H_hat.",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog="Examples:\n  hop-monitor point --speed-kmh 40 --grade-percent -10 --payload-t 227"
                               "            # loaded descent: POTENTIALLY_UNSTABLE\n"
                               "  hop-monitor point --speed-kmh 40 --grade-percent -10 --payload-t 227 "
                               "--set tyre_damping_front_n_s_per_m=50000 --set tyre_damping_rear_n_s_per_m=50000"
                               "   # better dampers: STABLE")
    speed = pt.add_mutually_exclusive_group(required=True)
    speed.add_argument("--speed-kmh", type=_in_range(0.0, MAX_SPEED_MPS * KMH_PER_MPS, "km/h"), metavar="KMH",
                       help=f"ground speed in km/h, 0 to {MAX_SPEED_MPS * KMH_PER_MPS:g}")
    speed.add_argument("--speed-mps", type=_in_range(0.0, MAX_SPEED_MPS, "m/s"), metavar="MPS",
                       help=f"ground speed in m/s, 0 to {MAX_SPEED_MPS:g}")
    pt.add_argument("--grade-percent", type=_in_range(-MAX_GRADE_PERCENT, MAX_GRADE_PERCENT, "%"), required=True,
                    metavar="PCT", help=f"road grade in percent, positive uphill, -{MAX_GRADE_PERCENT:g} to "
                                        f"{MAX_GRADE_PERCENT:g} (45 deg)")
    pt.add_argument("--payload-t", type=_in_range(0.0, None, "t"), required=True, metavar="T",
                    help="payload in metric tonnes, 0 to 1.5 x the truck's capacity (where the monitor clips)")
    pt.add_argument("--accel-mps2", type=_in_range(-MAX_ACCEL_MPS2, MAX_ACCEL_MPS2, "m/s^2"), default=0.0,
                    metavar="A", help=f"longitudinal acceleration in m/s^2, -{MAX_ACCEL_MPS2:g} to {MAX_ACCEL_MPS2:g} "
                                      "(docs/model.md eq. 2.19; default 0 = steady state)")
    pt.add_argument("--config", metavar="YAML", help="ROS 2 params file (default: reference truck)")
    pt.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter, e.g. tyre_damping_rear_n_s_per_m=50000 or "
                         "monitor.zeta_sm=0.08 (repeatable)")
    pt.add_argument("--power-advisory", action="store_true",
                    help="treat the power limit as advisory (as the node does) instead of infeasible")
    pt.add_argument("--json", action="store_true", help="print JSON instead of a table")
    pt.set_defaults(func=_cmd_point)

    sw = sub.add_parser("sweep", help="the sensitivity study: counts, criteria, frequency bands, plots",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Classify every case of a parameter grid (default: the reference study of "
                                    "docs/model.md §5, 2 x 33,203,125 cases, with the source's conventions: preset "
                                    "thesis; --preset physical for this project's choices) with the Routh-Hurwitz fast path; compute "
                                    "eigenvalues only for unstable cases and a root-locus sample. Writes counts.json, "
                                    "table.txt, unstable_cases.csv, histograms_*.png and root_locus.png to --out.",
                        epilog="Examples:\n  hop-monitor sweep --out study                    # thesis preset\n"
                               "  hop-monitor sweep --preset physical --out study_physical\n"
                               "  hop-monitor sweep --scenario full --grid my_grid.yaml --out fine --workers 2\n"
                               "  hop-monitor sweep --out study --resume          # after Ctrl-C: finish the rest\n"
                               "  hop-monitor sweep --cross-check 1000000        # fast path vs eigenvalues\n"
                               "  hop-monitor sweep --scheduler tcp://10.0.0.5:8786 --out big   # Dask cluster")
    sw.add_argument("--scenario", default="both", metavar="NAME",
                    help="scenario of the grid to run: empty, full, or both (default; all scenarios)")
    gsel = sw.add_mutually_exclusive_group()
    gsel.add_argument("--grid", metavar="YAML", help="grid file (default: the thesis preset, config/reference_grid.yaml)")
    gsel.add_argument("--preset", choices=("thesis", "physical"), default=None,
                      help="a shipped grid: thesis (default; config/reference_grid.yaml: the source's conventions, "
                           "reproduces the published feasibility rows) or physical (config/physical_grid.yaml: "
                           "percent grades, km/h, ground speed, slip in the power check, no full pitch)")
    sw.add_argument("--config", metavar="YAML", help="truck params file (default: reference truck)")
    sw.add_argument("--out", type=_out_path("dir"), default=None, metavar="DIR",
                    help="output directory (default: sweep_out)")
    sw.add_argument("--workers", type=_in_range(1, 256, integer=True), default=None, metavar="N",
                    help="processes, 1 to 256 (default: all cores; never more than the cores or the chunks)")
    sw.add_argument("--resume", action="store_true", help="reuse the chunk results already in DIR")
    sw.add_argument("--scheduler", type=_scheduler_address, metavar="ADDRESS",
                    help="run chunks on a Dask distributed scheduler, tcp://HOST:PORT")
    sw.add_argument("--scheduler-timeout", type=_in_range(0.0, 600.0, "s", lo_open=True), default=5.0, metavar="S",
                    help="give up connecting to the scheduler after S seconds (default 5)")
    sw.add_argument("--cross-check", type=_in_range(1, None, integer=True), metavar="N", default=None,
                    help="instead of the study: compare fast path and eigenvalues on >= N grid cases (N >= 1)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    sy = sub.add_parser("synth", help="write a synthetic telemetry bag (MCAP or sqlite3) for a named scenario",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Write /speed (m/s), /grade (%), /payload (t) as std_msgs/Float64 and the scenario "
                                    "truck's frame IMU as /imu (sensor_msgs/Imu, 100 Hz) into a rosbag2 bag (metadata "
                                    "v9, message definitions embedded), reproducibly from --seed.\n\n"
                                    "Scenarios:\n" + "\n".join(f"  {k:22s} {v}" for k, v in _scenarios().items()),
                        epilog="Examples:\n  hop-monitor synth haul_cycle --out my_haul_cycle --storage sqlite3\n"
                               "  hop-monitor synth long_haul --truck config/true_truck_example.yaml --out true_haul")
    sy.add_argument("scenario", choices=list(_scenarios()), metavar="SCENARIO", help="one of: " + ", ".join(_scenarios()))
    sy.add_argument("--out", type=_out_path("bag"), required=True, metavar="BAG", help="bag directory to create")
    sy.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    sy.add_argument("--seed", type=_in_range(0, None, integer=True), default=0, help="random seed, >= 0 (default 0)")
    sy.add_argument("--rate-hz", type=_in_range(0.0, MAX_RATE_HZ, "Hz", lo_open=True), default=10.0,
                    help=f"sample rate of every input, > 0 and <= {MAX_RATE_HZ:g} (default 10)")
    sy.add_argument("--duration", type=_in_range(0.0, MAX_SYNTH_DURATION_S, "s", lo_open=True), default=None,
                    metavar="S", help=f"seconds, > 0 and <= {MAX_SYNTH_DURATION_S:g}, at most "
                                      f"{MAX_SYNTH_SAMPLES:,} samples (default: one scenario)")
    sy.add_argument("--no-imu", action="store_true",
                    help="no /imu (by default the scenario truck's frame IMU is simulated at 100 Hz: "
                         "sensor_msgs/Imu, the observed modes' input)")
    sy.add_argument("--truck", metavar="YAML", default=None,
                    help="the truck whose IMU is simulated: this params file's (default: the scenario's own). "
                         "A 'true' truck for calibration, e.g. config/true_truck_example.yaml")
    sy.add_argument("--overwrite", action="store_true")
    sy.add_argument("--compress", action="store_true", help="zstd compression as ros2 bag record does it: MCAP zstd chunks (every MCAP reader opens it); sqlite3: rosbag2 file compression (.db3.zstd)")
    sy.set_defaults(func=_cmd_synth)

    rp = sub.add_parser("replay", help="run the monitor over a bag: timeline, summary, report PNG, results bag",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Feed a rosbag2 bag (sqlite3 or MCAP) through the node's own core in message-time "
                                    "order, a cycle every 1/monitor.rate_hz of bag time, and write timeline.csv, "
                                    "summary.json, report.png and results_bag/ (inputs + every output topic).\n\n"
                                    "Two truck files side by side (--config A.yaml --compare-config B.yaml): the bag is\n"
                                    "replayed a second time, the same way, under B, with observe.enabled false (the IMU's\n"
                                    "observed modes do not depend on the truck file: A's run has them). A's outputs stay\n"
                                    "as they are; timeline.csv gains two last columns, compare_margin and compare_verdict;\n"
                                    "summary.json a 'compare' section (B's time and distance per verdict, its warning\n"
                                    "episodes, the cycles whose verdicts differ); report.png B's margin on A's axes. The\n"
                                    "results bag and observed_modes.csv are A's. --set applies to both files.",
                        epilog="Examples:\n  hop-monitor replay bags/synth/haul_cycle --out replay_haul\n  hop-monitor replay bags/synth/haul_cycle --estimator filterpy --no-bag --no-plot\n"
                               "  hop-monitor replay truck7.mcap_dir --speed-topic /can/speed --set input.grade_unit=degrees\n"
                               "  hop-monitor replay bags/synth/haul_cycle --compare-config config/true_truck_example.yaml "
                               "--out replay_cmp\n"
                               "      (the reference truck, as --config defaults to, beside the 'true' truck: e.g. a "
                               "starting file and the one hop-monitor calibrate wrote)")
    rp.add_argument("bag", metavar="BAG", help="rosbag2 bag directory")
    rp.add_argument("--out", type=_out_path("dir"), default=None, metavar="DIR",
                    help="output directory (default: replay_<bag name>)")
    rp.add_argument("--config", metavar="YAML", help="truck/monitor params file (default: reference truck)")
    rp.add_argument("--compare-config", metavar="YAML", default=None,
                    help="a second truck/monitor params file: the margin and verdicts under it beside --config's "
                         "(same bag, same cycles; see above)")
    rp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter")
    for ch in INPUTS:  # --speed-topic, --grade-topic, --payload-topic
        rp.add_argument(f"--{ch.name}-topic", default=f"/{ch.topic}", metavar="TOPIC",
                        help=f"{ch.name} topic (default /{ch.topic})")
    rp.add_argument(f"--{IMU_INPUT.name}-topic", default=f"/{IMU_INPUT.topic}", metavar="TOPIC",
                    help=f"IMU topic (sensor_msgs/Imu; default /{IMU_INPUT.topic}): observed modes when the bag has it "
                         "(observe.enabled)")
    rp.add_argument("--estimator", choices=ESTIMATOR_BACKENDS, default="compiled",
                    help="input filters' backend: compiled (default, fast) or filterpy (the node's default; "
                         "same estimates to rounding, ~30x slower)")
    rp.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="results bag storage")
    rp.add_argument("--no-bag", action="store_true", help="skip the results bag")
    rp.add_argument("--no-plot", action="store_true", help="skip report.png")
    rp.add_argument("--no-progress", action="store_true")
    rp.set_defaults(func=_cmd_replay)

    pl = sub.add_parser("play", help="publish a bag live with /clock (like ros2 bag play --clock)",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Publish a bag's messages at their recorded pace (x --rate) with /clock from the "
                                    "bag timestamps, so hop_monitor_node with use_sim_time:=true can be fed from a bag.",
                        epilog="Examples:\n  hop-monitor play bags/synth/haul_cycle --rate 10\n"
                               "  (feed a namespaced node by remapping its inputs: hop_monitor_node --ros-args "
                               "-r __ns:=/truck7 " + " ".join(f"-r {ch.topic}:=/{ch.topic}" for ch in INPUTS) + ")")
    pl.add_argument("bag", metavar="BAG")
    pl.add_argument("--rate", type=_finite, default=1.0, help="playback speed factor (default 1)")
    pl.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    pl.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    pl.add_argument("--loop", action="store_true", help="start again at the end (the node resets on the jump)")
    pl.add_argument("--wait", type=_in_range(0.0, 3600.0, "s"), default=10.0, metavar="S",
                    help="wait up to S seconds for a subscriber before playing (default 10; 0: play at once)")
    pl.set_defaults(func=_cmd_play)

    rc = sub.add_parser("record", help="record hop_monitor topics into a bag, or record the live demo",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Record inputs and outputs (raw CDR) with rosbags. With --scenario, runs "
                                    "hop_monitor_node on the synthetic publisher (sim time) and records one run.",
                        epilog="Examples:\n  hop-monitor record --out live --duration 60\n"
                               "  hop-monitor record --out truck7_shift --duration 3600 --namespace truck7\n"
                               "  hop-monitor record --out live_haul_cycle --scenario haul_cycle")
    rc.add_argument("--out", type=_out_path("bag"), required=True, metavar="BAG")
    rc.add_argument("--duration", type=_in_range(0.0, 7 * 86400.0, "s", lo_open=True), default=60.0, metavar="S",
                    help="wall seconds, > 0 and at most a week (without --scenario; default 60; Ctrl-C ends it "
                         "early with a complete bag)")
    rc.add_argument("--scenario", choices=list(_scenarios()), default=None)
    rc.add_argument("--speedup", type=_in_range(0.0, MAX_SPEEDUP, lo_open=True), default=5.0, metavar="X",
                    help=f"sim-time speed with --scenario, > 0 and <= {MAX_SPEEDUP:g} (default 5)")
    rc.add_argument("--namespace", default="", metavar="NS",
                    help="the node's namespace (without --scenario): records "
                         + ", ".join(f"NS/{ch.topic}" for ch in INPUTS) + ", NS/hop_monitor/* and "
                         + " ".join(ch.topic for ch in OUTPUTS if ch.topic.startswith("/")))
    rc.add_argument("--no-imu", action="store_true", help="with --scenario: the publisher sends no /imu")
    rc.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    rc.add_argument("--overwrite", action="store_true")
    rc.add_argument("--compress", action="store_true", help="MCAP zstd chunk compression (sqlite3: .db3.zstd file compression)")
    rc.set_defaults(func=_cmd_record)

    dm = sub.add_parser("demo", help="live node on synthetic telemetry, margins echoed like ros2 topic echo",
                        description="Start hop_monitor_node on the default truck plus a synthetic telemetry "
                                    "publisher driving a haul cycle, and print the margin/verdict stream.")
    dm.add_argument("--duration", type=_in_range(0.0, None, "s", lo_open=True), default=None, metavar="S",
                    help="seconds of telemetry to run, > 0 (default: one whole haul cycle)")
    dm.add_argument("--forever", action="store_true", help="loop the haul cycle until Ctrl-C")
    dm.add_argument("--speedup", type=_in_range(0.0, MAX_SPEEDUP, lo_open=True), default=10.0, metavar="X",
                    help=f"sim time (/clock) runs X times faster than wall time, > 0 and <= {MAX_SPEEDUP:g} "
                         "(default 10)")
    dm.set_defaults(func=_cmd_demo)
    cli_simulate.add_parser(sub)
    cli_calibrate.add_parser(sub)
    return p


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .study import sweep

    truck, params = load_truck(args.config)
    grid_path = args.grid if args.grid is not None else sweep.preset_grid_path(args.preset or "thesis")
    grid = sweep.load_grid(grid_path, truck=truck)
    # the grid's model: and truck: blocks go on top of these inside run_sweep / cross_check
    options = ModelOptions.from_params(params, zeta_sm=grid.zeta_sm)
    if args.cross_check is not None:
        r = sweep.cross_check(grid, args.cross_check, truck=truck, options=options, progress=not args.no_progress)
        print(json.dumps(r, indent=2))
        return 0 if r["differ_far"] == 0 else 1
    names = None if args.scenario == "both" else [args.scenario]
    if args.out is None:  # checked only now: --cross-check writes nothing
        try:
            args.out = _out_path("dir")("sweep_out")
        except argparse.ArgumentTypeError as exc:
            raise HopMonitorError(f"--out (default): {exc}") from None
    if args.workers is not None and not args.scheduler:
        n_chunks = sum(len(sc.chunks()) for n, sc in grid.scenarios.items() if names is None or n in names)
        used = sweep.usable_workers(args.workers, n_chunks)
        if n_chunks and used < args.workers:  # (no chunks: an unknown --scenario, refused by run_sweep)
            sys.stderr.write(f"hop-monitor sweep: note: --workers {args.workers}: using {used} "
                             f"({sweep.usable_cores()} cores, {n_chunks} chunks)\n")
    res = sweep.run_sweep(grid, args.out, truck=truck, options=options, scenarios=names, workers=args.workers,
                          resume=args.resume, scheduler=args.scheduler, progress=not args.no_progress,
                          scheduler_timeout_s=args.scheduler_timeout)
    summ = sweep.write_report(res, args.out)
    print(sweep.format_table(summ))
    print(f"Whole command {time.perf_counter() - _STARTED:.2f} s (classification, eigenvalue details, "
          "report, plots)")
    print(f"outputs in {args.out}/: counts.json table.txt unstable_cases.csv histograms_unstable.png "
          "histograms_potentially_unstable.png root_locus.png")
    return 0


def _scenarios() -> dict[str, str]:
    from .bags import describe
    return describe()


def _cmd_synth(args: argparse.Namespace) -> int:
    from .bags import write_synth
    info = write_synth(args.out, args.scenario, seed=args.seed, storage=args.storage, rate_hz=args.rate_hz,
                       duration_s=args.duration, overwrite=args.overwrite, compress=args.compress,
                       imu=not args.no_imu, truck_config=args.truck)
    if args.truck is not None and args.no_imu:
        print(f"note: --truck {args.truck} has no effect with --no-imu (the telemetry does not depend on the truck)")
    print(f"wrote {args.out} ({args.storage}): {info['description']}; {info['duration_s']:.0f} s at "
          f"{info['rate_hz']:g} Hz, seed {info['seed']}"
          + (f"; meant for truck overrides {info['truck_overrides']}" if info["truck_overrides"] else "")
          + (f"; IMU of the truck in {info['imu_truck']}" if info["imu_truck"] else ""))
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    """The bag through ``bags.replay`` and its outputs. With --compare-config the bag is replayed a second
    time through the very same ``bags.replay`` under that file, with observe.enabled false to save time (the
    IMU's observed modes do not depend on the truck file: the first run's stand for both), and
    ``bags.compare_replays`` sets the two side by side; the compare file is checked before anything runs."""
    from .bags import compare_replays, config_label, replay, write_replay_outputs
    from .errors import ConfigError
    from .model.params import default_config_path
    overrides = dict(parse_override(o) for o in args.set)
    out = args.out or f"replay_{Path(args.bag).name}"
    bag_dir, out_dir = Path(args.bag).resolve(), Path(out).resolve()
    if out_dir == bag_dir or bag_dir in out_dir.parents:
        raise HopMonitorError(f"--out {out}: would write into (or over) the bag being replayed, {args.bag}; "
                              "choose a directory outside it")
    main_config = args.config if args.config is not None else str(default_config_path())
    if args.compare_config is not None:  # before any replay: a bad file costs nothing and writes nothing
        try:
            _, compare_params = load_truck(args.compare_config, overrides)
        except HopMonitorError as exc:
            raise type(exc)(f"--compare-config: {exc}") from None
        _, main_params = load_truck(args.config, overrides)
        if compare_params["monitor.rate_hz"] != main_params["monitor.rate_hz"]:
            raise ConfigError(f"--compare-config {args.compare_config}: monitor.rate_hz "
                              f"{compare_params['monitor.rate_hz']:g} differs from {main_config}'s "
                              f"{main_params['monitor.rate_hz']:g}: a side-by-side needs the same cycles")
    open_bars: list[Any] = []

    def progress_bar(desc: str):  # the bar appears once the bag has been read
        bar = None

        def progress(done: int, total: int) -> None:
            nonlocal bar
            _check_interrupted()
            if args.no_progress:
                return
            if bar is None:
                from tqdm import tqdm
                bar = tqdm(total=total, unit="cycle", desc=desc, unit_scale=True)
                open_bars.append(bar)
            bar.n = done
            bar.refresh()
        return progress
    imu_topic = getattr(args, f"{IMU_INPUT.name}_topic")
    how = {"topics": {ch.name: getattr(args, f"{ch.name}_topic") for ch in INPUTS}, "estimator": args.estimator,
           "imu_topic": imu_topic}
    t0 = time.perf_counter()
    res = replay(args.bag, config=args.config, overrides=overrides, progress=progress_bar("replay"),
                 imu_required=imu_topic != f"/{IMU_INPUT.topic}", **how)
    wall = time.perf_counter() - t0
    compare = comparison = None
    if args.compare_config is not None:
        for bar in open_bars:  # one bar at a time
            bar.close()
        try:
            compare = replay(args.bag, config=args.compare_config, overrides={**overrides, "observe.enabled": False},
                             progress=progress_bar("compare"), **how)
            comparison = compare_replays(res, compare, main_config=main_config, compare_config=args.compare_config)
        except HopMonitorError as exc:
            raise type(exc)(f"--compare-config {args.compare_config}: {exc}") from None
    compare_wall = time.perf_counter() - t0 - wall
    for bar in open_bars:
        bar.close()
    _check_interrupted()  # before any output is written
    bars: dict[str, Any] = {}

    def out_progress(stage: str, done: int, total: int) -> None:  # one bar per output file
        _check_interrupted()
        if args.no_progress:
            return
        if stage not in bars:
            from tqdm import tqdm
            for b in bars.values():
                b.close()
            bars[stage] = tqdm(total=total, unit="cycle", desc=stage, unit_scale=True)
        bars[stage].n = done
        bars[stage].refresh()
    t_out = time.perf_counter()
    summ = write_replay_outputs(res, out, results_bag=not args.no_bag, storage=args.storage, plot=not args.no_plot,
                                progress=out_progress, compare=compare, comparison=comparison)
    for b in bars.values():
        b.close()
    whole = time.perf_counter() - _STARTED
    span = summ["duration_s"]
    print(f"{span:.1f} s of bag, {summ['cycles']} cycles: analysis {wall:.2f} s ({span / wall:.0f}x real time), "
          f"outputs {time.perf_counter() - t_out:.2f} s, whole command {whole:.2f} s ({span / whole:.0f}x)")
    print("time in verdict: " + ", ".join(f"{k} {v:.1f} s" for k, v in summ["time_s"].items()))
    if summ["worst_margin"]:
        w = summ["worst_margin"]
        print(f"worst margin {w['margin']:+.4f} at t = {w['t_s']:.1f} s ({w['verdict']})")
    seq = summ["verdict_sequence"]
    shown = " -> ".join(seq[:12]) + (f" -> ... ({len(seq) - 12} more changes; all in summary.json)" if len(seq) > 12 else "")
    print(f"warning episodes: {summ['warnings_raised']}; verdicts: {shown}")
    obs = summ.get("observed")
    if obs:
        modes = "; ".join(f"{label} {m['frequency_hz']} Hz zeta {m['zeta']} (predicted {m['predicted_frequency_hz']} Hz "
                          f"zeta {m['predicted_zeta']})" for label, m in obs["modes"].items() if m["identified"])
        print(f"observed modes ({obs['topic']}, {obs['updates']} updates): {modes or 'none identified'}; "
              f"hop detected: {obs['hops_detected']} episode(s)"
              + "".join(f"\n  hop at {e['start_s']:.0f}-{e['end_s']:.0f} s: {e['reason']}" for e in obs["hop_episodes"][:5]))
    else:
        print(f"observed modes: none (no messages on {imu_topic}"
              + ("" if overrides.get("observe.enabled", True) else "; observe.enabled is false") + ")")
    cmp = summ.get("compare")
    if cmp:
        a, b = config_label(cmp["main_config"]), config_label(cmp["config"])
        verdicts = [v for v in ("STABLE", "POTENTIALLY_UNSTABLE", "UNSTABLE", "INFEASIBLE", "STALE")
                    if v in summ["time_s"] or v in cmp["time_s"]]
        name_w = max(len(a), len(b), len("file"))
        truck_w = max(len(summ["truck"]), len(cmp["truck"]), len("truck"))
        print(f"side by side, the same {cmp['cycles']} cycles (compare replay {compare_wall:.2f} s, without the "
              "observed modes: the IMU's do not depend on the truck file):")
        print(f"  {'file':<{name_w}}  {'truck':<{truck_w}}" + "".join(f"  {v:>{max(len(v), 9)}}" for v in verdicts)
              + "  warnings  worst margin")
        for name, s in ((a, summ), (b, cmp)):
            worst = f"{s['worst_margin']['margin']:+12.4f}" if s["worst_margin"] else f"{'n/a':>12}"
            print(f"  {name:<{name_w}}  {s['truck']:<{truck_w}}"
                  + "".join(f"  {s['time_s'].get(v, 0.0):>{max(len(v), 9) - 2}.1f} s" for v in verdicts)
                  + f"  {s['warnings_raised']:>8}  {worst}")
        diffs = "; ".join(f"{d['main']} under {a}, {d['compare']} under {b}: {d['cycles']} ({d['time_s']:.1f} s)"
                          for d in cmp["verdict_differences"][:6])
        print(f"verdicts differ in {cmp['cycles_differing']} of {cmp['cycles']} cycles" + (f": {diffs}" if diffs else "")
              + ("; ... (all in summary.json)" if len(cmp["verdict_differences"]) > 6 else ""))
        print(f"warning raised under {a} only: {cmp['warning_cycles_main_only']} cycles; under {b} only: "
              f"{cmp['warning_cycles_compare_only']} cycles")
    print(f"outputs in {out}/: timeline.csv" + (" (+ compare_margin, compare_verdict)" if cmp else "")
          + (" observed_modes.csv" if obs else "") + " summary.json"
          + ("" if args.no_plot else " report.png") + ("" if args.no_bag else " results_bag/"))
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    from .ros.play_record import play
    return play(args.bag, rate=args.rate, topics=args.topics, clock=not args.no_clock, loop=args.loop,
                wait_for_subscribers=args.wait)


def _cmd_record(args: argparse.Namespace) -> int:
    from .ros.play_record import record, record_live_demo
    if args.scenario:
        from .bags import SCENARIOS
        info = record_live_demo(args.out, scenario=args.scenario, speedup=args.speedup, storage=args.storage,
                                overrides=dict(SCENARIOS[args.scenario].overrides), overwrite=args.overwrite,
                                compress=args.compress, imu=not args.no_imu)
        what = "messages of the live node"
    else:
        from .ros.play_record import record_topics
        topics = record_topics(args.namespace)
        info = {}
        record(args.out, duration_s=args.duration, topics=topics, storage=args.storage, overwrite=args.overwrite,
               compress=args.compress, stats=info)
        what = "messages"
        if not info["messages"]:
            sys.stderr.write(f"hop-monitor record: warning: nothing was published on "
                             f"{', '.join(t.topic for t in topics)} "
                             f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; a namespaced node needs "
                             "--namespace)\n")
    # stopped by Ctrl-C / SIGTERM: the bag is closed and complete up to then (as ros2 bag record), exit 0
    stopped = f"stopped by {info['stopped_by']} after {info['seconds']:.1f} s: " if info["stopped_by"] else ""
    per_topic = ", ".join(f"{t} {n}" for t, n in info["topics"].items() if n)
    print(f"{stopped}recorded {info['messages']} {what} into {args.out}" + (f" ({per_topic})" if per_topic else ""))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .ros.demo import run_demo  # rclpy lives in hop_monitor.ros only

    if args.forever and args.duration is not None:
        raise HopMonitorError("--forever and --duration exclude each other (--forever runs until Ctrl-C)")
    return run_demo(duration_s=args.duration, forever=args.forever, speedup=args.speedup)


_OFFLINE_COMMANDS = ("point", "sweep", "synth", "replay", "simulate", "calibrate", "play")  # play: also its own, once playing; record and demo: their own


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so it unwinds (and cleans up) as Ctrl-C does."""


_SIGNALLED: list[int] = []  # signals received: one that landed where Python swallows exceptions (a
# weakref or GC callback prints "Exception ignored") still ends the command at its next check


def _interrupt(signum, frame) -> None:
    _SIGNALLED.append(signum)
    _raise_interrupt()


def _raise_interrupt() -> None:
    if _SIGNALLED[-1] == signal.SIGTERM:
        raise _Terminated("stopped by SIGTERM before it finished")
    raise KeyboardInterrupt()


def _check_interrupted() -> None:
    """Raise the interrupt now if a signal came and was swallowed (called between stages and from
    progress callbacks)."""
    if _SIGNALLED:
        _raise_interrupt()


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    problem = _check_args(args)
    if problem:
        sys.stderr.write(f"hop-monitor {args.command}: error: {problem} (see --help)\n")
        return 2
    if args.command in _OFFLINE_COMMANDS:  # SIGINT and SIGTERM: cleaned up, one line, 130 / 143
        signal.signal(signal.SIGINT, _interrupt)
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return rc
    except BrokenPipeError:
        # stdout's reader went away (``| head``): stop quietly, as a tool killed by SIGPIPE does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 128 + 13
    except HopMonitorError as exc:
        if args.debug:
            raise
        sys.stderr.write(f"hop-monitor {args.command}: error: {exc}\n")
        return 2
    except OSError as exc:  # the file system said no: unwritable --out, full disk, /proc ...
        if args.debug:
            raise
        what = f"{exc.filename}: " if exc.filename else ""
        sys.stderr.write(f"hop-monitor {args.command}: error: {what}{exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C: one line, no traceback (the library says what is kept, if it can)
        tqdm = getattr(sys.modules.get("tqdm"), "tqdm", None)
        for bar in list(getattr(tqdm, "_instances", ())):  # end open progress bars' lines first
            bar.close()
        sys.stderr.write(f"hop-monitor {args.command}: interrupted: {str(exc) or 'stopped before it finished'}\n")
        return 143 if isinstance(exc, _Terminated) else 130


if __name__ == "__main__":
    sys.exit(main())
