"""``hop-monitor simulate``: the parser and the command (cli.py wires them: ``add_parser(sub)``).

``add_parser(subparsers)`` adds the subcommand and sets ``func=run``; ``run(args)`` forwards to
``run.run_simulation`` and writes ``--out``/timeseries.csv, summary.json and (``--plot``) response.png.
Bad input raises ``ConfigError`` (cli.main prints it in one line, exit 2). scipy and matplotlib are
imported only when the command runs.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np  # (scipy and matplotlib wait for run)

from ..cli_types import in_range

__all__ = ["add_parser", "run", "EXAMPLE"]

EXAMPLE = ("hop-monitor simulate --speed-kmh 40 --grade-percent -10 --payload-t 227 --road-class D "
           "--duration 30 --mount 2.5 0 1.0 --out sim_out --plot")
_MAX_SPEED_KMH = 216.0  # as the point command's 60 m/s
_ROAD_CHOICES = ("A", "B", "C", "D", "E", "F", "G", "H", "none")


def _road_class(text: str) -> str:
    key = text.strip()
    key = key.lower() if key.lower() == "none" else key.upper()
    if key not in _ROAD_CHOICES:
        raise argparse.ArgumentTypeError(f"'{text}' is not an ISO 8608 class: expected one of "
                                         f"{', '.join(_ROAD_CHOICES)}")
    return key


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``simulate`` to ``subparsers`` (argparse's ``add_subparsers`` result); returns the new parser."""
    sp = subparsers.add_parser(
        "simulate", help="time response of the 3-DOF model on a rough road, and what a frame IMU measures",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Simulate the model's linearised 3-DOF equations (docs/model.md §3) about the operating "
                    "point of --speed-kmh, --grade-percent, --payload-t, driven by an ISO 8608 road (classes A-H; "
                    "the rear axle sees the front's profile wheelbase / speed later), optionally with tyre "
                    "lift-off (tyre forces never pull: an unstable hop becomes a bounded limit cycle). Writes "
                    "timeseries.csv (road, z, theta, rates, accelerations, tyre forces, IMU specific force with "
                    "gravity, gyro and orientation quaternion in the IMU frame, REP 103), summary.json and, "
                    "with --plot, response.png to --out.",
        epilog="Examples:\n  " + EXAMPLE + "\n"
               "  hop-monitor simulate --payload-t 227 --road-class none --initial-z 0.05 --out decay"
               "     # free decay\n"
               "  hop-monitor simulate --speed-kmh 56 --grade-percent -16 --payload-t 227 --lift-off --duration 120 "
               "--set tyre_damping_front_n_s_per_m=5000 --set tyre_damping_rear_n_s_per_m=5000 "
               "--set tyre_stiffness_front_n_per_m=6000000 --set tyre_stiffness_rear_n_per_m=4750000 "
               "--set iyy_full_kg_m2=3500000 --set h_full_m=5.0615 --out hop   # unstable: limit cycle")
    sp.add_argument("--config", metavar="YAML", help="truck params file (default: the reference truck)")
    sp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter, e.g. tyre_damping_rear_n_s_per_m=5000 (repeatable)")
    sp.add_argument("--speed-kmh", type=in_range(0.0, _MAX_SPEED_KMH, "km/h", lo_open=True), default=30.0,
                    metavar="KMH", help=f"ground speed, > 0 and <= {_MAX_SPEED_KMH:g} km/h (default 30)")
    sp.add_argument("--grade-percent", type=in_range(-100.0, 100.0, "%"), default=0.0, metavar="PCT",
                    help="road grade, positive uphill, -100 to 100 (default 0)")
    sp.add_argument("--payload-t", type=in_range(0.0, None, "t"), default=0.0, metavar="T",
                    help="payload in tonnes, 0 to 1.5 x capacity (default 0)")
    sp.add_argument("--accel-mps2", type=in_range(-10.0, 10.0, "m/s^2"), default=0.0, metavar="A",
                    help="the truck's steady forward acceleration (docs/model.md eq. 2.19; default 0)")
    sp.add_argument("--road-class", type=_road_class, default="C", metavar="CLASS",
                    help="ISO 8608 class A (smooth) to H, or none (default C; mine haul roads are C-E)")
    sp.add_argument("--duration", type=in_range(0.0, 86400.0, "s", lo_open=True), default=60.0, metavar="S",
                    help="simulated seconds (default 60)")
    sp.add_argument("--rate-hz", type=in_range(0.0, 10000.0, "Hz", lo_open=True), default=200.0, metavar="HZ",
                    help="sample rate of the outputs (default 200)")
    sp.add_argument("--seed", type=in_range(0, None, integer=True), default=0, help="random seed (road, noise)")
    sp.add_argument("--lift-off", action="store_true",
                    help="tyre forces never pull (clipped at 0): solve_ivp instead of the exact linear response")
    sp.add_argument("--initial-z", type=in_range(-1.0, 1.0, "m"), default=0.0, metavar="M",
                    help="initial bounce z (down +) about the operating point (default 0)")
    sp.add_argument("--initial-theta", type=in_range(-0.5, 0.5, "rad"), default=0.0, metavar="RAD",
                    help="initial pitch theta (nose up +) about the operating point (default 0)")
    sp.add_argument("--mount", type=in_range(-50.0, 50.0, "m"), nargs=3, default=[0.0, 0.0, 0.0],
                    metavar=("X", "Y", "Z"), help="IMU position in base_link, m (x forward, y left, z up; "
                                                  "default 0 0 0 = at the CG)")
    rot = sp.add_mutually_exclusive_group()
    rot.add_argument("--mount-rpy", type=in_range(-2 * math.pi, 2 * math.pi, "rad"), nargs=3, default=None,
                     metavar=("ROLL", "PITCH", "YAW"), help="IMU rotation base_link -> imu, rad (default 0 0 0)")
    rot.add_argument("--mount-quat", type=in_range(-1.0, 1.0), nargs=4, default=None, metavar=("X", "Y", "Z", "W"),
                     help="IMU rotation base_link -> imu as a unit quaternion")
    sp.add_argument("--cg-in-base-link", type=in_range(-50.0, 50.0, "m"), nargs=3, default=[0.0, 0.0, 0.0],
                    metavar=("X", "Y", "Z"), help="where the CG is in base_link, m (default 0 0 0)")
    sp.add_argument("--accel-noise", type=in_range(0.0, 100.0, "m/s^2"), default=0.02, metavar="STD",
                    help="accelerometer white noise std per axis, m/s^2 (default 0.02)")
    sp.add_argument("--accel-bias", type=in_range(-100.0, 100.0, "m/s^2"), nargs=3, default=[0.0, 0.0, 0.0],
                    metavar=("X", "Y", "Z"), help="accelerometer bias per axis, m/s^2 (default 0)")
    sp.add_argument("--gyro-noise", type=in_range(0.0, 10.0, "rad/s"), default=0.002, metavar="STD",
                    help="gyro white noise std per axis, rad/s (default 0.002)")
    sp.add_argument("--gyro-bias", type=in_range(-10.0, 10.0, "rad/s"), nargs=3, default=[0.0, 0.0, 0.0],
                    metavar=("X", "Y", "Z"), help="gyro bias per axis, rad/s (default 0)")
    sp.add_argument("--out", default="simulate_out", metavar="DIR", help="output directory (default simulate_out)")
    sp.add_argument("--plot", action="store_true", help="also write response.png")
    sp.set_defaults(func=run)
    return sp


def run(args: argparse.Namespace) -> int:
    """Run ``hop-monitor simulate``; returns the exit code (0). Bad input raises ConfigError."""
    from ..errors import ConfigError
    from ..model.params import parse_override
    from .imu import ImuMount, ImuNoise
    from .run import SimulationSetup, run_simulation, write_csv, write_plot, write_summary

    started = time.perf_counter()
    out = Path(args.out)
    if not str(args.out).strip():
        raise ConfigError("--out: the output path is empty")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {args.out}: is a file, not a directory")
    try:
        if args.mount_quat is not None:
            mount = ImuMount(translation_m=args.mount, rotation_xyzw=args.mount_quat,
                             cg_in_base_link_m=args.cg_in_base_link)
        else:
            mount = ImuMount.from_rpy(args.mount, *(args.mount_rpy or (0.0, 0.0, 0.0)),
                                      cg_in_base_link_m=args.cg_in_base_link)
    except ConfigError as exc:
        raise ConfigError(f"--mount: {exc}") from None
    noise = ImuNoise(accel_std_mps2=args.accel_noise, accel_bias_mps2=args.accel_bias,
                     gyro_std_rad_s=args.gyro_noise, gyro_bias_rad_s=args.gyro_bias)
    setup = SimulationSetup(speed_kmh=args.speed_kmh, grade_percent=args.grade_percent, payload_t=args.payload_t,
                            accel_mps2=args.accel_mps2, road_class=None if args.road_class == "none" else args.road_class,
                            duration_s=args.duration, rate_hz=args.rate_hz, seed=args.seed, lift_off=args.lift_off,
                            initial_state=(args.initial_z, args.initial_theta, 0.0, 0.0, 0.0), mount=mount,
                            noise=noise)
    sim = run_simulation(setup, config=args.config, overrides=dict(parse_override(o) for o in args.set))
    solved = time.perf_counter() - started
    out.mkdir(parents=True, exist_ok=True)
    written = [write_csv(sim, out / "timeseries.csv").name, write_summary(sim, out / "summary.json").name]
    if args.plot:
        written.append(write_plot(sim, out / "response.png").name)
    r = sim.response
    modes = ", ".join(f"{m.frequency_hz:.3f} Hz zeta {m.zeta:+.4f}" for m in sim.modes if m.imag_rad_per_s > 0)
    print(f"hop-monitor simulate — truck {sim.truck_id}: {args.speed_kmh:g} km/h, {args.grade_percent:g} %, "
          f"{args.payload_t:g} t; verdict {sim.verdict}; modes {modes}")
    print(f"{sim.road.description}; {r.t_s[-1]:g} s at {args.rate_hz:g} Hz ({r.t_s.size} samples)"
          + ("; lift-off on" if r.lift_off else "")
          + f"; rms z {np.sqrt(np.mean(r.z_m**2)) * 1e3:.2f} mm, theta {np.degrees(np.sqrt(np.mean(r.theta_rad**2))):.4f} deg"
          + f"; airborne front {np.mean(r.airborne_front) * 100:.1f} %, rear {np.mean(r.airborne_rear) * 100:.1f} %")
    print(f"simulated in {solved:.2f} s; outputs in {out}/: {' '.join(written)}")
    return 0

