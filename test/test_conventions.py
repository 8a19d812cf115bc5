"""The study's conventions (docs/model.md §5, §7.1, §7.2, §7.6, §7.12, §7.13): each one changes exactly what
it should, the fast classifier agrees with eigenvalues under every combination, and the thesis preset
reproduces the published feasibility rows exactly."""

from __future__ import annotations

import copy
import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from hop_monitor.model.dynamics import matrices
from hop_monitor.errors import ConfigError
from hop_monitor.model.operating_point import Feasibility, operating_point
from hop_monitor.model.stability import ModelOptions
from hop_monitor.study.sweep import (GRID_SCHEMA, _chunk_path, choices, chunk_operating_points, chunk_result,
                               cross_check, load_grid, preset_grid_path, run_sweep, scenario_params)
from hop_monitor.model.truck import GRAVITY_MPS2

PUBLISHED = {"empty": {"power": 5_390_625, "lift": 0, "traction": 0},
             "full": {"power": 11_171_875, "lift": 0, "traction": 0}}
PHYSICAL = {"empty": 5_703_125, "full": 11_406_250}  # the physical preset: the study as it was before the presets


def _feasibility_rows(grid, truck):
    """Wheel lift, traction and power counts of every scenario from the sweep's own operating points (the
    inner I_yy and tyre axes never change feasibility: each (grade, speed, rho, h, a) counts n_inner cases)."""
    truck, options = grid.truck_for(truck), grid.model_options()
    rows = {}
    for name, sc in grid.scenarios.items():
        n_inner = int(np.prod(sc.shape[5:]))
        r = {"lift": 0, "traction": 0, "power": 0, "power_combos": 0}
        for chunk in sc.chunks():
            _, op = chunk_operating_points(truck, sc, chunk, options)
            f = op.flags.reshape(sc.shape[2:5])  # (rho, h, a)
            r["lift"] += int(np.count_nonzero(f & (Feasibility.FRONT_WHEEL_LIFT | Feasibility.REAR_WHEEL_LIFT)))
            r["traction"] += int(np.count_nonzero(f & Feasibility.TRACTION_LIMIT))
            power = (f & Feasibility.POWER_LIMIT) != 0
            r["power"] += int(np.count_nonzero(power))
            # a (grade, speed, rho) combination is power-limited in all of its h, a (and inner) cases or in none
            assert np.all(power == power[:, :1, :1]), (name, chunk)
            r["power_combos"] += int(np.count_nonzero(power[:, 0, 0]))
        rows[name] = {k: v * n_inner if k != "power_combos" else v for k, v in r.items()}
    return rows


# ---------------------------------------------------------------- the presets
def test_thesis_preset_reproduces_the_published_feasibility_rows(truck):
    grid = load_grid()  # the default study is the thesis preset
    assert grid.source == str(preset_grid_path("thesis"))
    rows = _feasibility_rows(grid, truck)
    for name, pub in PUBLISHED.items():
        assert {k: rows[name][k] for k in pub} == pub, name
        assert rows[name]["power"] == rows[name]["power_combos"] * 5 ** 7  # whole multiples of 78,125
    assert [rows[n]["power_combos"] for n in ("empty", "full")] == [69, 143]


def test_physical_preset_keeps_the_previous_study(truck):
    grid = load_grid(preset_grid_path("physical"))
    assert grid.model_options() == ModelOptions(full_pitch=False, power_includes_slip=True, speed_kind="ground")
    assert grid.truck_for(truck) == truck  # no truck: block: P_max from the params file
    rows = _feasibility_rows(grid, truck)
    assert {n: rows[n]["power"] for n in PHYSICAL} == PHYSICAL
    assert all(rows[n]["lift"] == rows[n]["traction"] == 0 for n in PHYSICAL)


def test_presets_state_their_conventions(truck):
    thesis = load_grid(preset_grid_path("thesis"))
    t_opts = thesis.model_options()
    assert t_opts == ModelOptions(full_pitch=True, power_includes_slip=True, speed_kind="wheel")
    assert thesis.truck_for(truck).power_max_w == 2500 * 745.7 == 1_864_250.0
    c = choices(thesis, t_opts, thesis.truck_for(truck))
    assert "evenly spaced in angle" in c["grade_to_angle"] and "mph" in c["speed_grid"]
    assert c["speed_kind"].startswith("wheel") and "F_r0 V0" in c["power_check"] and c["full_pitch"].startswith("on")
    assert "1,864,250 W" in c["power_max"]
    physical = load_grid(preset_grid_path("physical"))
    c = choices(physical, physical.model_options(), truck)
    assert c["grade_to_angle"].startswith("beta = atan") and c["speed_grid"] == "speed_kmh / 3.6"
    assert c["speed_kind"].startswith("ground") and "slip included" in c["power_check"]
    assert c["full_pitch"].startswith("off") and "1,864,000 W" in c["power_max"]


# ---------------------------------------------------------------- 1. grade grid, 2. speed units
def test_grade_deg_axis_is_evenly_spaced_in_angle(truck):
    thesis, physical = load_grid(preset_grid_path("thesis")), load_grid(preset_grid_path("physical"))
    sc = thesis.scenarios["full"]
    assert sc.names[:2] == ("grade_deg", "speed_mph")
    _, _, beta = scenario_params(truck, sc)
    beta = beta.ravel()
    np.testing.assert_array_equal(beta, np.deg2rad(np.linspace(-9.1, 9.1, 17)))
    assert np.ptp(np.diff(beta)) < 1e-15 and beta[-1] == -beta[0]
    _, _, beta_pc = scenario_params(truck, physical.scenarios["full"])
    np.testing.assert_array_equal(beta_pc.ravel(), np.arctan(np.linspace(-16, 16, 17) / 100))
    assert np.ptp(np.diff(beta_pc.ravel())) > 1e-4  # atan of evenly spaced percents is not evenly spaced
    # "16 % (9.1 deg)": the end points agree to the table's rounding, the grid points in between do not
    assert abs(np.degrees(beta_pc.ravel()[-1]) - 9.1) < 0.01


def test_speed_mph_axis(truck):
    sc = load_grid(preset_grid_path("thesis")).scenarios["empty"]
    _, V, _ = scenario_params(truck, sc)
    np.testing.assert_array_equal(V.ravel(), np.array([5.0, 12.5, 20.0, 27.5, 35.0]) * 0.44704)
    np.testing.assert_allclose(V.ravel()[[0, -1]] * 3.6, [8.04672, 56.32704], rtol=1e-12)


def test_same_grid_in_other_units_gives_the_same_cases(tmp_path, truck):
    """grade_deg = degrees(atan(G/100)) and speed_mph = kmh / 1.609344 describe the physical grid's cases."""
    doc = yaml.safe_load(preset_grid_path("physical").read_text())
    p = doc["parameters"]
    G = np.linspace(-16, 16, 17)
    kmh = np.linspace(8.0, 56.3, 5)
    alt = copy.deepcopy(doc)
    del alt["parameters"]["grade_percent"], alt["parameters"]["speed_kmh"]
    alt["parameters"]["grade_deg"] = 0.0
    alt["parameters"]["speed_mph"] = 5.0
    f = tmp_path / "alt.yaml"
    f.write_text(yaml.safe_dump(alt))
    g = load_grid(f)
    sc = g.scenarios["empty"]
    sc.axes["grade_deg"] = np.degrees(np.arctan(G / 100))  # (lists of values are not a grid-file form)
    sc.axes["speed_mph"] = kmh / 1.609344
    ref = load_grid(preset_grid_path("physical")).scenarios["empty"]
    assert p["grade_percent"]["count"] == 17
    for a, b in zip(scenario_params(truck, sc)[1:], scenario_params(truck, ref)[1:]):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-16)


# ---------------------------------------------------------------- 3. speed kind
def test_wheel_speed_power_check_is_F_V0_independent_of_a_and_h(truck):
    grid = load_grid(preset_grid_path("thesis"))
    tr, sc = grid.truck_for(truck), grid.scenarios["full"]
    wheel = grid.model_options()
    ground = ModelOptions(full_pitch=True, power_includes_slip=True, speed_kind="ground")
    varied = 0
    for chunk in sc.chunks():
        V0 = float(sc.speed_mps(sc.axes["speed_mph"][chunk[1]]))
        vp, op = chunk_operating_points(tr, sc, chunk, wheel)
        ok = np.isfinite(op.power_w)
        assert ok.all()
        P = op.power_w.reshape(sc.shape[2:5])  # (rho, h, a)
        assert np.all(P == P[:, :1, :1]), chunk  # exactly: no slip term, nothing from a or h
        np.testing.assert_allclose(op.power_w, op.force_rear_n * V0, rtol=1e-14)
        # the truck's ground speed: V = V0 (1 - s), below V0 when the tyre slips forward (mu_r0 > rho, eq. 2.12),
        # above it when it skids (retarding, or below the rolling-resistance share)
        np.testing.assert_allclose(op.speed_mps, V0 * (1 - op.slip), rtol=1e-15)
        assert np.all(np.sign(V0 - op.speed_mps) == np.sign(op.mu - vp.rho))
        # a ground speed with slip in the power check: P = F V / (1 - s) depends on the loads, so on a and h
        _, og = chunk_operating_points(tr, sc, chunk, ground)
        Pg = og.power_w.reshape(sc.shape[2:5])
        varied += int(np.any(Pg != Pg[:, :1, :1]))
        np.testing.assert_allclose(og.power_w, og.force_rear_n * V0 / (1 - og.slip), rtol=1e-13)
        np.testing.assert_array_equal(og.speed_mps, np.full_like(og.speed_mps, V0))
    assert varied > 0


def test_speed_kind_changes_only_the_speeds_and_what_follows_from_them(truck):
    """Same loads, mu, slip and traction slope; V and omega_r0 as the kinematic relation says; so G and Q
    (eq. 3.3), and with them the traction terms of C, follow; K does not depend on the speed at all."""
    grid = load_grid(preset_grid_path("thesis"))
    tr, sc = grid.truck_for(truck), grid.scenarios["empty"]
    chunk = (16, 4)  # steepest uphill, fastest
    V0 = float(sc.speed_mps(sc.axes["speed_mph"][chunk[1]]))
    vp, w = chunk_operating_points(tr, sc, chunk, ModelOptions(speed_kind="wheel"))
    _, g = chunk_operating_points(tr, sc, chunk, ModelOptions(speed_kind="ground"))
    for f in ("force_rear_n", "load_front_n", "load_rear_n", "mu", "slip", "traction_slope", "flags"):
        np.testing.assert_array_equal(getattr(w, f), getattr(g, f), err_msg=f)
    np.testing.assert_allclose(w.wheel_speed_rad_s, V0 / vp.r_rear_m, rtol=1e-15)
    np.testing.assert_allclose(g.wheel_speed_rad_s, V0 / (vp.r_rear_m * (1 - g.slip)), rtol=1e-15)
    mw, mg = matrices(vp, w), matrices(vp, g)
    np.testing.assert_array_equal(mw.stiffness, mg.stiffness)
    assert not np.allclose(mw.damping, mg.damping, rtol=1e-9, atol=0)


# ---------------------------------------------------------------- 4. full pitch: an independent linearisation
def _generalised_forces(q, vp, op, beta, full):
    """Nonlinear generalised forces (bounce z down, pitch nose up about the CG, fore-aft) on the rigid truck,
    written from the free-body diagram with exact geometry, not from the matrices. Ground forces act where
    the tyres touch the road (directly below the axle centres, at the road, h - z below the CG); rolling
    resistance acts through the wheel centres (body-fixed). ``full``: every moment arm varies; otherwise
    only the vertical forces' arms do and the horizontal forces keep their operating-point arms."""
    z, th = q
    m, a, b, h = vp.mass_kg, vp.a_m, vp.b_m, vp.h_m
    h_f, h_r = h - vp.r_front_m, h - vp.r_rear_m
    W, rho, mu = m * GRAVITY_MPS2, vp.rho, op.mu
    # axle centres relative to the CG after the body rotates by th (x forward, y up)
    x_f, y_f = a * np.cos(th) + h_f * np.sin(th), a * np.sin(th) - h_f * np.cos(th)
    x_r, y_r = -b * np.cos(th) + h_r * np.sin(th), -b * np.sin(th) - h_r * np.cos(th)
    # tyre compressions: how far each axle centre moved down from where it was
    N_f = op.load_front_n + vp.k_front_n_per_m * (z - (y_f + h_f))
    N_r = op.load_rear_n + vp.k_rear_n_per_m * (z - (y_r + h_r))
    F_r = mu * N_r  # drive (or retarding) force at the operating slip: slip perturbations are velocities (C)
    y_ground = -(h - z)
    if not full:
        y_ground, y_f, y_r = -h, -h_f, -h_r
    moment = (x_f * N_f + x_r * N_r  # vertical tyre forces at the contact points
              - y_ground * F_r  # drive force at the rear contact patch
              - y_f * (-rho * N_f) - y_r * (-rho * N_r))  # rolling resistance through the wheel centres
    bounce = W * np.cos(beta) - N_f - N_r  # down positive
    fore = F_r - rho * (N_f + N_r) - W * np.sin(beta)
    return np.array([bounce, moment, fore])


def _stiffness_by_complex_step(vp, op, beta, full):
    step = 1e-30
    cols = [(_generalised_forces(np.array([1j * step, 0.0]), vp, op, beta, full)).imag / step,
            (_generalised_forces(np.array([0.0, 1j * step]), vp, op, beta, full)).imag / step]
    return -np.stack(cols, axis=-1)  # K q = -(force perturbation)


CASES = [(payload, grade_deg, rho, h, kind) for payload, grade_deg, rho, h, kind in itertools.product(
    (0.0, 227.0), (-9.1, 0.0, 9.1), (0.01, 0.05), (2.531, 5.905), ("ground", "wheel"))]


@pytest.mark.parametrize("payload,grade_deg,rho,h,kind", CASES[::3])
def test_full_pitch_is_the_linearised_pitch_balance_with_varying_arms(truck, payload, grade_deg, rho, h, kind):
    vp = truck.at_payload(payload * 1e3).replace(rho=rho, h_m=h, k_front_n_per_m=2 * 4.2e6, k_rear_n_per_m=4 * 2.7e6,
                                                 c_front_n_s_per_m=2 * 2e4, c_rear_n_s_per_m=4 * 3e4, power_max_w=1e8)
    beta = np.deg2rad(grade_deg)
    op = operating_point(vp, 12.0, beta, 0.0, speed_kind=kind)
    assert op.flags == 0
    # the operating point is an equilibrium of the same free-body forces
    f0 = _generalised_forces(np.array([0.0, 0.0]), vp, op, beta, True)
    W = float(vp.mass_kg) * GRAVITY_MPS2
    np.testing.assert_allclose(f0, 0.0, atol=1e-9 * W)
    base, full = matrices(vp, op, full_pitch=False), matrices(vp, op, full_pitch=True)
    for mx, is_full in ((base, False), (full, True)):
        K = mx.stiffness
        assert np.all(K[:, 2] == 0)  # x has no spring
        expect = _stiffness_by_complex_step(vp, op, beta, is_full)
        scale = np.abs(expect).max(axis=1, keepdims=True)
        np.testing.assert_allclose(K[:, :2], expect, rtol=0, atol=1e-12 * scale.max())
    # and what full pitch adds is exactly the appendix's terms, in the appendix's places (k21, k22)
    N_f, N_r, mu = float(op.load_front_n), float(op.load_rear_n), float(op.mu)
    add = full.stiffness - base.stiffness
    expect_add = np.zeros((3, 3))
    expect_add[1, 0] = mu * N_r
    expect_add[1, 1] = -rho * float(vp.a_m) * N_f + rho * float(vp.b_m) * N_r
    np.testing.assert_allclose(add, expect_add, rtol=1e-9, atol=1e-6)
    np.testing.assert_array_equal(full.damping, base.damping)
    np.testing.assert_array_equal(full.mass_diag, base.mass_diag)


def test_full_pitch_changes_no_feasibility(truck):
    grid = load_grid(preset_grid_path("thesis"))
    tr, sc = grid.truck_for(truck), grid.scenarios["full"]
    for chunk in sc.chunks()[::7]:
        a = chunk_operating_points(tr, sc, chunk, ModelOptions(full_pitch=True, speed_kind="wheel"))[1]
        b = chunk_operating_points(tr, sc, chunk, ModelOptions(full_pitch=False, speed_kind="wheel"))[1]
        np.testing.assert_array_equal(a.flags, b.flags)
        np.testing.assert_array_equal(a.power_w, b.power_w)


# ---------------------------------------------------------------- fast path vs eigenvalues, every combination
SMALL = {
    "zeta_sm": 0.05,
    "parameters": {
        "tyre_stiffness_front_n_per_m": {"min": 3.5e6, "max": 6.0e6, "count": 3},
        "tyre_stiffness_rear_n_per_m": {"min": 1.0e6, "max": 6.0e6, "count": 3},
        "tyre_damping_front_n_s_per_m": {"min": 5000.0, "max": 17500.0, "count": 2},
        "tyre_damping_rear_n_s_per_m": {"min": 5000.0, "max": 17500.0, "count": 2},
        "rolling_resistance": {"min": 0.01, "max": 0.05, "count": 2},
        "h_m": {"min": 4.218, "max": 5.905, "count": 2},
    },
    "scenarios": {
        "empty": {"payload_t": 0.0, "iyy_kg_m2": {"min": 1.125e6, "max": 1.75e6, "count": 2},
                  "a_m": {"min": 2.950, "max": 3.186, "count": 2}},
        "full": {"payload_t": 227.0, "iyy_kg_m2": {"min": 3.5e6, "max": 5.0e6, "count": 2},
                 "a_m": {"min": 3.54, "max": 4.13, "count": 2}},
    },
}
UNITS = {"thesis_units": {"grade_deg": {"min": -9.1, "max": 9.1, "count": 3},
                          "speed_mph": {"min": 20.0, "max": 35.0, "count": 2}},
         "physical_units": {"grade_percent": {"min": -16.0, "max": 16.0, "count": 3},
                            "speed_kmh": {"min": 32.15, "max": 56.3, "count": 2}}}


def _small_grid(tmp_path, units, model, truck_block=None):
    doc = copy.deepcopy(SMALL)
    doc["parameters"].update(UNITS[units])
    doc["model"] = model
    if truck_block:
        doc["truck"] = truck_block
    p = tmp_path / f"{units}_{'_'.join(f'{k}{v}' for k, v in model.items())}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


@pytest.mark.parametrize("units", list(UNITS))
@pytest.mark.parametrize("speed_kind,full_pitch,slip", list(itertools.product(("ground", "wheel"), (False, True),
                                                                             (False, True))))
def test_fast_classifier_agrees_with_eigenvalues_under_every_combination(tmp_path, truck, units, speed_kind,
                                                                         full_pitch, slip):
    model = {"speed_kind": speed_kind, "full_pitch": full_pitch, "power_check_includes_slip": slip}
    grid = load_grid(_small_grid(tmp_path, units, model))
    assert grid.model_options() == ModelOptions(speed_kind=speed_kind, full_pitch=full_pitch,
                                                power_includes_slip=slip)
    total = sum(sc.n_cases for sc in grid.scenarios.values())
    r = cross_check(grid, total, truck=truck)
    assert r["cases"] == total and r["agree"] == total, r
    # the combination is exercised: the grid has stable, warning, unstable and power-limited cases
    classes = np.concatenate([chunk_result(truck, sc, c, grid.model_options(), keep_classes=True).classes
                              for sc in grid.scenarios.values() for c in sc.chunks()])
    assert set(np.unique(classes)) == {0, 1, 2, 3}, np.bincount(classes)


# ---------------------------------------------------------------- the grid file's model: and truck: blocks
def test_model_block_wins_over_options_and_fills_from_them(tmp_path, truck):
    grid = load_grid(_small_grid(tmp_path, "thesis_units", {"speed_kind": "wheel"}))
    assert grid.model_options(ModelOptions(full_pitch=True, zeta_sm=0.07, speed_kind="ground")) == \
        ModelOptions(full_pitch=True, zeta_sm=0.07, speed_kind="wheel")
    res = run_sweep(grid, tmp_path / "o", truck=truck, options=ModelOptions(full_pitch=True), workers=1,
                    progress=False, eigen_sample=10)
    assert res.options.speed_kind == "wheel" and res.options.full_pitch


def test_truck_block_overrides_the_params_file(tmp_path, truck):
    p = _small_grid(tmp_path, "thesis_units", {"speed_kind": "wheel"}, {"power_max_w": 1.0e6, "efficiency": 0.9})
    grid = load_grid(p, truck=truck)
    t = grid.truck_for(truck)
    assert (t.power_max_w, t.efficiency, t.mass_empty_kg) == (1.0e6, 0.9, truck.mass_empty_kg)
    res = run_sweep(grid, tmp_path / "o", truck=truck, workers=1, progress=False, eigen_sample=10)
    assert res.truck.power_max_w == 1.0e6
    lower = run_sweep(load_grid(_small_grid(tmp_path, "thesis_units", {"speed_kind": "wheel"})), tmp_path / "o2",
                      truck=truck, workers=1, progress=False, eigen_sample=10)
    for n in res.scenarios:
        assert res.scenarios[n]["flags"]["POWER_LIMIT"] > lower.scenarios[n]["flags"]["POWER_LIMIT"]


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d.update(model={"speed": "wheel"}), "unknown key(s) speed in 'model:'"),
    (lambda d: d.update(model={"speed_kind": "gps"}), "model.speed_kind = 'gps' is not allowed: expected one of ground, wheel"),
    (lambda d: d.update(model={"full_pitch": 1}), "model.full_pitch = 1 is not allowed: expected true or false"),
    (lambda d: d.update(model={"power_check_includes_slip": "yes"}), "model.power_check_includes_slip = 'yes'"),
    (lambda d: d.update(model=["wheel"]), "'model:' must be a mapping"),
    (lambda d: d.update(truck={"power_max": 1e6}), "unknown truck parameter(s) power_max in 'truck:'"),
    (lambda d: d.update(truck={"power_max_w": -5.0}), "truck.power_max_w = -5.0 is out of range"),
    (lambda d: d.update(truck={"power_max_w": "2500 hp"}), "truck.power_max_w = '2500 hp' has the wrong type"),
    (lambda d: d.update(truck={"id": "x"}), "unknown truck parameter(s) id"),
    (lambda d: d["parameters"].update(grade_percent=0.0), "has grade_percent and grade_deg: give the grade axis "
                                                         "exactly once"),
    (lambda d: d["parameters"].update(speed_kmh=30.0), "has speed_kmh and speed_mph: give the speed axis exactly once"),
    (lambda d: d["parameters"].pop("speed_mph"), "has no value for speed_kmh or speed_mph"),
    (lambda d: d["parameters"].pop("grade_deg"), "has no value for grade_percent or grade_deg"),
    (lambda d: d["parameters"].update(grade_deg=50.0), "grade_deg = 50 deg is out of range: allowed [-45, 45] deg"),
    (lambda d: d["parameters"].update(speed_mph=0.1), "speed_mph = 0.1 mph is out of range"),
    (lambda d: d["scenarios"]["full"].update(speed_kmh=30.0),
     "scenario 'full' has axes grade_deg, speed_kmh but scenario 'empty' has grade_deg, speed_mph"),
])
def test_bad_model_truck_and_axis_entries(tmp_path, mutate, needle):
    doc = copy.deepcopy(SMALL)
    doc["parameters"].update(UNITS["thesis_units"])
    mutate(doc)
    p = tmp_path / "g.yaml"
    p.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as exc:
        load_grid(p)
    msg = str(exc.value)
    assert needle in msg and str(p) in msg and "\n" not in msg, msg


def test_a_scenario_may_change_the_units_of_a_common_axis(tmp_path):
    doc = copy.deepcopy(SMALL)
    doc["parameters"].update(UNITS["physical_units"])
    for sc in doc["scenarios"].values():
        sc["speed_mph"] = 20.0
    p = tmp_path / "g.yaml"
    p.write_text(yaml.safe_dump(doc))
    g = load_grid(p)
    assert all(sc.names[:2] == ("grade_percent", "speed_mph") for sc in g.scenarios.values())


# ---------------------------------------------------------------- resume
def test_fingerprint_covers_units_model_and_truck(tmp_path, truck):
    def fp(units, model, truck_block=None):
        g = load_grid(_small_grid(tmp_path, units, model, truck_block))
        return g.fingerprint(g.truck_for(truck), g.model_options())
    base = fp("thesis_units", {"speed_kind": "wheel"})
    assert base == fp("thesis_units", {"speed_kind": "wheel"})
    assert base != fp("thesis_units", {"speed_kind": "ground"})
    assert base != fp("thesis_units", {"speed_kind": "wheel", "full_pitch": not ModelOptions().full_pitch})
    assert base != fp("thesis_units", {"speed_kind": "wheel"}, {"power_max_w": 1.0e6})
    # the same numbers in other units are another grid
    doc = copy.deepcopy(SMALL)
    doc["parameters"].update({"grade_percent": UNITS["thesis_units"]["grade_deg"],
                              "speed_mph": UNITS["thesis_units"]["speed_mph"]})
    doc["model"] = {"speed_kind": "wheel"}
    p = tmp_path / "pc.yaml"
    p.write_text(yaml.safe_dump(doc))
    g = load_grid(p)
    assert g.fingerprint(truck, g.model_options()) != base


def test_resume_refuses_chunks_of_another_schema_or_model(tmp_path, truck):
    out = tmp_path / "o"
    grid = load_grid(_small_grid(tmp_path, "thesis_units", {"speed_kind": "wheel"}))
    run_sweep(grid, out, truck=truck, workers=1, progress=False, eigen_sample=10)
    manifest = out / "chunks" / "manifest.json"
    assert json.loads(manifest.read_text())["schema"] == GRID_SCHEMA
    again = run_sweep(grid, out, truck=truck, workers=1, resume=True, progress=False, eigen_sample=10)
    assert again.recomputed_chunks == 0
    other = load_grid(_small_grid(tmp_path, "thesis_units", {"speed_kind": "ground"}))
    with pytest.raises(ConfigError, match="different grid, truck or options"):
        run_sweep(other, out, truck=truck, workers=1, resume=True, progress=False)
    # a manifest from before the schema existed (an older hop-monitor): refused by name, chunks untouched
    manifest.write_text(json.dumps({"fingerprint": "0123456789abcdef", "grid": "old"}))
    with pytest.raises(ConfigError, match=r"another hop-monitor version \(grid schema 1, this one writes 2"):
        run_sweep(grid, out, truck=truck, workers=1, resume=True, progress=False)
    assert _chunk_path(out, "empty", (0, 0)).exists()


# ---------------------------------------------------------------- CLI
def _cli(*args, cwd):
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "hop_monitor.cli", "sweep", *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd, env=env)


def test_cli_preset_and_grid_are_exclusive_and_presets_load(tmp_path):
    r = _cli("--preset", "physical", "--grid", "x.yaml", "--out", "o", cwd=tmp_path)
    assert r.returncode == 2 and "not allowed with argument" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    for preset in ("thesis", "physical"):  # the preset's grid loads; the unknown scenario is refused before any work
        r = _cli("--preset", preset, "--scenario", "nope", "--out", "o", "--no-progress", cwd=tmp_path)
        assert r.returncode == 2 and "unknown scenario 'nope' (grid has: empty, full)" in r.stderr, r.stderr
