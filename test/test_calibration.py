"""Calibration (docs/model.md §12): the fit recovers what the data pin and says what they cannot; the calibrated
file is a params file every tool accepts, with its provenance; the command end to end on a simulated haul cycle
of a "true" truck (config/true_truck_example.yaml) that differs from the reference."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hop_monitor.calibration import (ModeObservation, ObservationSet, RecordingSpan, WindowOperatingPoints,
                                     calibrate, gate, predict, write_truck_file)
from hop_monitor.errors import ConfigError
from hop_monitor.model.operating_point import grade_percent_to_rad
from hop_monitor.model.stability import ModelOptions
from hop_monitor.model.truck import load_truck

ROOT = Path(__file__).resolve().parents[1]
TRUE_FILE = ROOT / "config" / "true_truck_example.yaml"
REF_FILE = ROOT / "config" / "reference_truck.yaml"

# windows of a drive: (speed m/s, grade %, payload t)
LOADED = [(8.0, 0.0, 227.0), (4.0, 8.0, 227.0), (7.0, 0.0, 227.0), (6.0, -6.0, 227.0)]
EMPTY = [(9.0, 0.0, 0.0), (10.0, -8.0, 0.0), (12.0, 0.0, 0.0), (6.0, 4.0, 0.0)]


def _window(speed, grade, payload, n=5) -> WindowOperatingPoints:
    return WindowOperatingPoints(np.full(n, speed), np.full(n, grade_percent_to_rad(grade)), np.full(n, payload * 1e3),
                                 np.zeros(n))


def _observations(truth_params, windows, *, sigma_f=0.01, sigma_z=0.01, seed=0, labels=("bounce", "pitch"),
                  noise=True) -> ObservationSet:
    """What a perfect identifier would report on the true truck's windows, with Gaussian noise of the stated sigma."""
    truck = load_truck(TRUE_FILE)[0] if truth_params is None else truth_params
    options = ModelOptions.from_params(load_truck(REF_FILE)[1], power_limit_infeasible=False)
    rng = np.random.default_rng(seed)
    placeholders = []
    for k, w in enumerate(windows):
        pts = _window(*w)
        for label in labels:
            guess = {"bounce": 1.3 if w[2] > 100 else 2.0, "pitch": 0.7 if w[2] > 100 else 1.2}[label]
            placeholders.append(ModeObservation("sim", 60.0 * k, 60.0 * (k + 1), label, guess, 0.0, 0.0, 0.0, pts))
    f, z = predict(truck, options, ObservationSet(tuple(placeholders), (), 60.0))
    obs = []
    for o, fi, zi in zip(placeholders, f, z):
        df, dz = (rng.normal(0, sigma_f * fi), rng.normal(0, sigma_z)) if noise else (0.0, 0.0)
        obs.append(ModeObservation(o.recording, o.start_s, o.end_s, o.label, fi + df, sigma_f * fi, zi + dz, sigma_z,
                                   o.points))
    return ObservationSet(tuple(obs), (RecordingSpan("sim", 0, int(60e9 * len(windows)), len(windows), len(windows)),),
                          60.0)


class _no_exit:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.fixture(scope="module")
def ref_params():
    return load_truck(REF_FILE)[1]


@pytest.fixture(scope="module")
def true_params():
    return load_truck(TRUE_FILE)[1]


def test_both_modes_at_both_loads_recover_every_parameter(ref_params, true_params):
    exact = calibrate(ref_params, _observations(None, LOADED + EMPTY, noise=False))
    for p in exact.parameters:  # noise-free: what is pinned is found; every interval holds the truth
        truth = true_params[p.parameter.name]
        assert p.low95 <= truth <= p.high95, p
        if p.pinned:
            assert abs(p.value / truth - 1) < 0.02, p
    assert sum(p.pinned for p in exact.parameters) >= 4
    res = calibrate(ref_params, _observations(None, LOADED + EMPTY), resamples=10)
    assert res.converged and res.chi2_after < res.chi2_before / 10
    for p in res.parameters:
        truth = true_params[p.parameter.name]
        if p.pinned:
            assert abs(p.value / truth - 1) < 0.10, (p.parameter.name, p.value, truth)
        else:
            assert p.note
    pinned = {p.parameter.name for p in res.parameters if p.pinned}
    # stiffness and inertia move both modes' frequencies, which a 1 % identifier pins
    assert {"truck.tyre_stiffness_rear_n_per_m", "truck.iyy_empty_kg_m2", "truck.iyy_full_kg_m2"} <= pinned
    # the calibrated truck's modes are the true truck's (noise-free data: to the identifier's 1 %)
    exact = _observations(None, LOADED + EMPTY, noise=False)
    opts = ModelOptions.from_params(ref_params, power_limit_infeasible=False)
    f_cal, _ = predict(res.truck, opts, exact)
    f_ref, _ = predict(load_truck(REF_FILE)[0], opts, exact)
    f_true = np.array([o.frequency_hz for o in exact.observations])
    assert np.max(np.abs(f_cal / f_true - 1)) < 0.02 < np.max(np.abs(f_ref / f_true - 1))


def test_empty_truck_data_cannot_fix_the_loaded_inertia(ref_params):
    res = calibrate(ref_params, _observations(None, EMPTY))
    full = res.parameter("truck.iyy_full_kg_m2")
    assert not full.pinned and "no loaded-truck window" in full.note
    assert abs(full.value / ref_params["truck.iyy_full_kg_m2"] - 1) < 1e-6  # unseen: stays at its prior
    assert full.high95 / full.low95 > 2
    empty = res.parameter("truck.iyy_empty_kg_m2")
    assert empty.low95 < 2.1e6 < empty.high95 and empty.high95 / empty.low95 < full.high95 / full.low95


def test_a_spurious_mode_far_from_every_model_mode_is_left_out(ref_params):
    good = _observations(None, LOADED)
    o = good.observations[0]
    spurious = ModeObservation("sim", 0.0, 60.0, "pitch", 4.5, 0.05, 0.02, 0.01, o.points)  # no mode near 4.5 Hz
    data = ObservationSet(good.observations + (spurious,), good.recordings, 60.0)
    kept, dropped = gate(ref_params, data)
    assert dropped == 1 and spurious not in kept.observations and len(kept) == len(good)
    assert any("no model mode" in k for k in kept.skipped)


def test_calibrated_file_is_a_params_file_with_its_provenance(ref_params, tmp_path):
    res = calibrate(ref_params, _observations(None, LOADED + EMPTY), resamples=0)
    out = write_truck_file(tmp_path / "cal.yaml", res, str(REF_FILE))
    truck, params = load_truck(out)
    for p in res.parameters:
        assert math.isclose(params[p.parameter.name], p.written, rel_tol=1e-5)
        assert p.written == (p.value if p.pinned else p.start)  # only what the data pin changes
    for name in ("truck.mass_full_kg", "monitor.zeta_sm", "input.grade_unit"):
        assert params[name] == ref_params[name]
    text = out.read_text()
    assert "Calibrated by hop-monitor calibrate (hop_monitor " in text and str(REF_FILE) in text and "sim: " in text
    assert "pinned by the data" in text
    with pytest.raises(ConfigError, match="exists"):
        write_truck_file(out, res, str(REF_FILE))
    # the point command runs on it
    r = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "point", "--config", str(out), "--speed-kmh", "30",
                        "--grade-percent", "0", "--payload-t", "227"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


def test_damping_ratios_the_identifier_cannot_read_one_to_one_are_not_fitted(ref_params):
    """An observed zeta above ZETA_READ_LIMIT (the empty truck's bounce: its 60 s windows read it compressed) moves
    nothing: only its frequency is fitted."""
    from hop_monitor.calibration import ZETA_READ_LIMIT
    data = _observations(None, LOADED + EMPTY, noise=False)
    res = calibrate(ref_params, data, resamples=0)
    heavy = [o.zeta > ZETA_READ_LIMIT for o in res.data.observations]
    assert any(heavy) and not all(heavy) and res.zeta_fitted == len(heavy) - sum(heavy)
    misread = ObservationSet(tuple(ModeObservation(o.recording, o.start_s, o.end_s, o.label, o.frequency_hz,
                                                   o.frequency_std_hz, o.zeta * (0.6 if h else 1.0) + (0.05 if h else 0),
                                                   o.zeta_std, o.points) for o, h in zip(res.data.observations, heavy)),
                             data.recordings, 60.0)
    again = calibrate(ref_params, misread, resamples=0)
    for a, b in zip(res.parameters, again.parameters):
        assert math.isclose(a.value, b.value, rel_tol=1e-6), a.parameter.name


@pytest.fixture(scope="module")
def true_haul(tmp_path_factory):
    """One simulated haul cycle (long_haul, 23 min) of the true truck, its IMU at 100 Hz."""
    from hop_monitor.bags import write_synth
    out = tmp_path_factory.mktemp("cal") / "true_haul"
    write_synth(out, "long_haul", truck_config=TRUE_FILE)
    return out


def test_calibrate_command_on_one_haul_cycle_of_the_true_truck(true_haul, true_params, tmp_path, capsys):
    from hop_monitor.cli import main
    out = tmp_path / "my_truck.yaml"
    rc = main(["calibrate", str(true_haul), "--truck", str(REF_FILE), "--out", str(out), "--json",
               str(tmp_path / "cal.json"), "--resamples", "6"])
    r = capsys.readouterr()
    assert rc == 0, r.err
    import json
    doc = json.loads((tmp_path / "cal.json").read_text())
    pinned = {p["name"]: p for p in doc["parameters"] if p["pinned"]}
    assert "truck.tyre_stiffness_rear_n_per_m" in pinned, r.out  # the stiffer rear tyres are found
    for p in doc["parameters"]:  # every interval holds the truth
        assert p["low95"] <= true_params[p["name"]] <= p["high95"], p
    for name, p in pinned.items():
        assert abs(p["value"] / true_params[name] - 1) < 0.10, (name, p["value"], true_params[name])
    for p in doc["parameters"]:
        if not p["pinned"]:
            assert p["note"]
            assert f"no: {p['note'][:20]}" in r.out
    assert doc["chi2_after"] < doc["chi2_before"] / 3
    for p in doc["parameters"]:
        assert p["written"] == (p["value"] if p["pinned"] else p["start"])
    assert doc["chi2_written"] < doc["chi2_before"]
    truck, _ = load_truck(out)
    assert truck.id == "reference-250t-calibrated"


def test_calibrate_refuses_bad_input_in_one_line(tmp_path, capsys):
    from hop_monitor.cli import main
    no_imu = ROOT / "bags" / "live" / "steep_loaded_descent"  # recorded without /imu
    cases = [([str(no_imu), "--truck", str(REF_FILE), "--out", str(tmp_path / "a.yaml")], "/imu"),
             ([str(tmp_path / "nope"), "--truck", str(REF_FILE), "--out", str(tmp_path / "b.yaml")], "no such bag"),
             ([str(no_imu), "--truck", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "c.yaml")],
              "missing.yaml"),
             ([str(no_imu), "--truck", str(REF_FILE), "--out", str(REF_FILE)], "exists"),
             ([str(no_imu), "--truck", str(REF_FILE), "--out", str(tmp_path / "d.yaml"), "--window", "5"], "window")]
    for args, needle in cases:
        with pytest.raises(SystemExit) if needle == "window" else _no_exit():
            rc = main(["calibrate", *args])
            assert rc == 2, args
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, err
        said = [ln for ln in err.strip().splitlines() if not ln.startswith("replaying ")]  # progress lines
        assert len(said) == 1 and said[0].startswith("hop-monitor calibrate: error: "), err
    assert not any(tmp_path.glob("*.yaml"))
