"""What a frame IMU measures (hop_monitor.sim.imu) on hand-worked cases, and ``hop-monitor simulate``
(hop_monitor.sim.cli_simulate) through its parser."""

from __future__ import annotations

import argparse
import shlex

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hop_monitor.errors import ConfigError
from hop_monitor.model.truck import GRAVITY_MPS2 as g
from hop_monitor.sim import cli_simulate
from hop_monitor.sim.imu import ImuMount, ImuNoise, imu_measurement
from hop_monitor.sim.response import Response
from hop_monitor.sim.road import zero_road


def _motion(n=3, grade_rad=0.0, accel_mps2=0.0, **arrays):
    """A hand-made body motion: every field zero unless given."""
    names = ("z_m", "theta_rad", "z_rate_mps", "theta_rate_rad_s", "x_rate_mps", "z_accel_mps2",
             "theta_accel_rad_s2", "x_accel_mps2", "tyre_force_front_n", "tyre_force_rear_n")
    fields = {k: np.broadcast_to(np.asarray(arrays.get(k, 0.0), dtype=float), (n,)).copy() for k in names}
    return Response(t_s=np.arange(n) * 0.01, road=zero_road(0.01 * max(n - 1, 1), 100.0), lift_off=False,
                    speed_mps=10.0, grade_rad=grade_rad, accel_mps2=accel_mps2, **fields)


def test_at_rest_on_a_grade_reads_g_sin_beta_g_cos_beta():
    beta = np.arctan(0.10)  # a 10 % climb
    imu = imu_measurement(_motion(grade_rad=beta))
    assert_allclose(imu.accel_x_mps2, g * np.sin(beta), rtol=1e-12)
    assert_allclose(imu.accel_y_mps2, 0.0, atol=1e-12)
    assert_allclose(imu.accel_z_mps2, g * np.cos(beta), rtol=1e-12)
    assert_allclose(imu.gyro_rad_s, 0.0, atol=1e-15)
    # REP 103: a climb is a negative pitch (rotation about +y is nose down)
    assert_allclose(imu.orientation_xyzw, np.tile([0.0, np.sin(-beta / 2), 0.0, np.cos(-beta / 2)], (3, 1)),
                    atol=1e-12)


def test_mount_ahead_of_cg_sees_minus_z_plus_x_theta():
    """Accelerations z'' = 0.4 m/s^2 (down), theta'' = 0.3 rad/s^2 (nose up), x'' = 0.2 m/s^2 at theta = 0: a mount
    2.5 m ahead of and 1.0 m above the CG reads f_z = g - z'' + x_P theta'', f_x = x'' - z_P theta''."""
    m = _motion(z_accel_mps2=0.4, theta_accel_rad_s2=0.3, x_accel_mps2=0.2, theta_rate_rad_s=0.05, accel_mps2=0.1)
    imu = imu_measurement(m, ImuMount.from_rpy((2.5, 0.3, 1.0)))
    assert_allclose(imu.accel_z_mps2, g - 0.4 + 2.5 * 0.3, rtol=1e-12)
    assert_allclose(imu.accel_x_mps2, 0.1 + 0.2 - 1.0 * 0.3, rtol=1e-12)
    assert_allclose(imu.gyro_y_rad_s, -0.05, rtol=1e-12)  # theta' nose up = minus REP 103 pitch rate
    # the CG's own reading, and a base_link that is not at the CG (same IMU position relative to the CG)
    assert_allclose(imu_measurement(m).accel_z_mps2, g - 0.4, rtol=1e-12)
    shifted = ImuMount.from_rpy((3.5, 0.3, 2.0), cg_in_base_link_m=(1.0, 0.0, 1.0))
    assert_allclose(imu_measurement(m, shifted).accel_mps2, imu.accel_mps2, rtol=1e-12)


def test_body_pitch_tilts_gravity():
    theta = 0.02  # nose up on a level road
    imu = imu_measurement(_motion(theta_rad=theta))
    assert_allclose(imu.accel_x_mps2, g * np.sin(theta), rtol=1e-12)
    assert_allclose(imu.accel_z_mps2, g * np.cos(theta), rtol=1e-12)


def test_rotated_mount_sees_the_rotated_specific_force():
    beta = np.arctan(0.08)
    base = (g * np.sin(beta), 0.0, g * np.cos(beta))
    m = _motion(grade_rad=beta, theta_rate_rad_s=0.1)
    yawed = imu_measurement(m, ImuMount.from_rpy(yaw_rad=np.pi / 2))  # imu x = base y, imu y = -base x
    assert_allclose(yawed.accel_mps2[0], [base[1], -base[0], base[2]], atol=1e-12)
    assert_allclose(yawed.gyro_rad_s[0], [-0.1, 0.0, 0.0], atol=1e-12)  # base (0, -0.1, 0) seen on imu x = base y
    alpha = 0.3  # mount pitched by alpha about y: f_imu = R_y(alpha)^T f_base
    pitched = imu_measurement(m, ImuMount.from_rpy(pitch_rad=alpha))
    c, s = np.cos(alpha), np.sin(alpha)
    assert_allclose(pitched.accel_mps2[0], [c * base[0] - s * base[2], 0.0, s * base[0] + c * base[2]], atol=1e-12)
    rolled = imu_measurement(m, ImuMount(rotation_xyzw=[1.0, 0.0, 0.0, 0.0]))  # upside down about x
    assert_allclose(rolled.accel_mps2[0], [base[0], 0.0, -base[2]], atol=1e-12)
    assert_allclose(rolled.gyro_rad_s[0], [0.0, 0.1, 0.0], atol=1e-12)


def test_noise_and_bias_per_channel_seeded():
    noise = ImuNoise(accel_std_mps2=[0.1, 0.2, 0.3], accel_bias_mps2=[0.05, -0.05, 0.1], gyro_std_rad_s=0.01,
                     gyro_bias_rad_s=[0.0, 0.002, 0.0])
    m = _motion(n=20000)
    a = imu_measurement(m, noise=noise, rng=3)
    b = imu_measurement(m, noise=noise, rng=3)
    assert_allclose(a.accel_mps2, b.accel_mps2, rtol=0, atol=0)
    err = a.accel_mps2 - [0.0, 0.0, g]
    assert_allclose(err.mean(axis=0), [0.05, -0.05, 0.1], atol=0.01)
    assert_allclose(err.std(axis=0), [0.1, 0.2, 0.3], rtol=0.03)
    assert_allclose(a.gyro_rad_s.mean(axis=0), [0.0, 0.002, 0.0], atol=3e-4)
    with pytest.raises(ConfigError, match="standard deviation"):
        ImuNoise(accel_std_mps2=-1.0)
    with pytest.raises(ConfigError, match="unit quaternion"):
        ImuMount(rotation_xyzw=[0.0, 0.0, 0.0, 2.0])


# ---------------------------------------------------------------- hop-monitor simulate (parser + run)
def _parse(argv):
    p = argparse.ArgumentParser(prog="hop-monitor")
    cli_simulate.add_parser(p.add_subparsers(dest="command"))
    return p.parse_args(argv)


def test_help_example_runs_as_printed(tmp_path, monkeypatch, capsys):
    argv = shlex.split(cli_simulate.EXAMPLE)[1:]
    assert argv[0] == "simulate"
    monkeypatch.chdir(tmp_path)
    args = _parse(argv)
    assert args.func is cli_simulate.run
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "POTENTIALLY_UNSTABLE" in out and "class D" in out
    header = (tmp_path / "sim_out" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "road_front_m", "road_rear_m"] and "imu_accel_z_mps2" in header
    data = np.loadtxt(tmp_path / "sim_out" / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape == (6001, len(header))
    col = dict(zip(header, data.T))
    beta = np.arctan(-0.10)
    assert np.mean(col["imu_accel_x_mps2"]) == pytest.approx(g * np.sin(beta), abs=0.05)  # the descent's grade
    assert (tmp_path / "sim_out" / "response.png").stat().st_size > 10_000
    assert (tmp_path / "sim_out" / "summary.json").exists()


def test_bad_input_names_the_problem(tmp_path):
    with pytest.raises(ConfigError, match="payload 900 t is out of range"):
        cli_simulate.run(_parse(["simulate", "--payload-t", "900", "--out", str(tmp_path / "x")]))
    with pytest.raises(ConfigError, match="unit quaternion"):
        cli_simulate.run(_parse(["simulate", "--mount-quat", "0", "0", "0", "0.5", "--out", str(tmp_path / "x")]))
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ConfigError, match="not a directory"):
        cli_simulate.run(_parse(["simulate", "--out", str(f)]))
    with pytest.raises(SystemExit) as exc:  # argparse: exit 2
        _parse(["simulate", "--road-class", "Z"])
    assert exc.value.code == 2


def test_wired_into_hop_monitor(tmp_path, capsys):
    """Once cli.py wires the command: bad input is one line, exit 2, no traceback."""
    from hop_monitor import cli
    if "simulate" not in cli.build_parser()._subparsers._group_actions[0].choices:  # noqa: SLF001
        pytest.skip("hop-monitor simulate is not wired into cli.py yet")
    assert cli.main(["simulate", "--payload-t", "900", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "payload 900 t is out of range" in err[0]
    assert cli.main(["simulate", "--road-class", "none", "--duration", "2", "--out", str(tmp_path / "ok")]) == 0
