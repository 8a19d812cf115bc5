"""Load-dependent tyre stiffness (docs/model.md §11, issue 15): hand-worked slopes, the operating point's
loads, a constant-slope table equal to the constant truck everywhere, bad tables refused in one line."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hop_monitor.errors import ConfigError
from hop_monitor.model.operating_point import grade_percent_to_rad, operating_point
from hop_monitor.model.params import default_config_path, validate_value
from hop_monitor.model.point import point_report
from hop_monitor.model.stability import evaluate
from hop_monitor.model.truck import load_truck
from hop_monitor.model.tyres import LoadDeflectionTable, TyreStiffness
from hop_monitor.monitor import Monitor, MonitorSettings
from hop_monitor.study.sweep import Scenario, chunk_result, cross_check, load_grid

REPO = Path(__file__).resolve().parents[1]
TABLE_TRUCK = REPO / "config" / "load_table_truck.yaml"
REF = default_config_path().read_text()

# the brief's hand-worked table: segment slopes 3.0, 4.0, 5.0 MN/m at mid-loads 75, 250, 475 kN
DEFLECTION = [0.0, 0.05, 0.10, 0.15]
LOAD = [0.0, 150e3, 350e3, 600e3]


def _table(pressures=(600.0,), rows=(LOAD,)) -> LoadDeflectionTable:
    return LoadDeflectionTable.build("front", DEFLECTION, pressures, [x for r in rows for x in r])


def test_hand_worked_slopes():
    t = _table()
    assert np.allclose(t.segment_slope_n_per_m, [[3.0e6, 4.0e6, 5.0e6]], rtol=1e-12)
    assert np.allclose(t.mid_load_n, [[75e3, 250e3, 475e3]])
    loads = np.array([0.0, 75e3, 162.5e3, 250e3, 362.5e3, 475e3, 600e3, 2e6])
    # below the first mid-load the first slope, between mid-loads linear in load, beyond the last the last
    expected = [3.0e6, 3.0e6, 3.5e6, 4.0e6, 4.5e6, 5.0e6, 5.0e6, 5.0e6]
    assert np.allclose(t.stiffness_n_per_m(loads, 600.0), expected, rtol=1e-12)
    assert t.stiffness_n_per_m(loads.reshape(2, 4), 600.0).shape == (2, 4)  # vectorised, any shape
    assert t.covers([0.0, 600e3], 600.0).all() and not t.covers(600.1e3, 600.0)
    # continuous in load: no jump at a mid-load or a table point
    fine = np.linspace(0.0, 700e3, 70001)
    assert np.max(np.abs(np.diff(t.stiffness_n_per_m(fine, 600.0)))) < 1e-3 * 3e6


def test_pressure_interpolation_and_scale():
    # the 800 kPa curve carries twice the load: slopes 6, 8, 10 MN/m at mid-loads 150, 500, 950 kN
    t = _table((600.0, 800.0), (LOAD, [2 * x for x in LOAD]))
    # at 500 kN: 5.0 MN/m on the 600 kPa curve (beyond its last mid-load), 8.0 on the 800 kPa one
    assert math.isclose(float(t.stiffness_n_per_m(500e3, 600.0)), 5.0e6, rel_tol=1e-12)
    assert math.isclose(float(t.stiffness_n_per_m(500e3, 800.0)), 8.0e6, rel_tol=1e-12)
    assert math.isclose(float(t.stiffness_n_per_m(500e3, 650.0)), 0.75 * 5.0e6 + 0.25 * 8.0e6, rel_tol=1e-12)
    assert t.load_range_n(700.0) == (0.0, 900e3)
    params = {"truck.tyre_table_rear_deflection_m": DEFLECTION, "truck.tyre_table_rear_pressure_kpa": (600.0, 800.0),
              "truck.tyre_table_rear_load_n": LOAD + [2 * x for x in LOAD], "truck.tyre_pressure_rear_kpa": 650.0,
              "truck.tyre_table_scale_rear": 1.2}
    rule = TyreStiffness.from_params("rear", params)
    assert math.isclose(float(rule.stiffness_n_per_m(500e3)), 1.2 * 5.75e6, rel_tol=1e-12)


def _hand_slope(deflection, loads, N):
    """The slope rule written out: segment slopes at mid-loads, linear between, held beyond."""
    mids = [(loads[j] + loads[j + 1]) / 2 for j in range(len(loads) - 1)]
    slopes = [(loads[j + 1] - loads[j]) / (deflection[j + 1] - deflection[j]) for j in range(len(loads) - 1)]
    if N <= mids[0]:
        return slopes[0]
    for j in range(len(mids) - 1):
        if N <= mids[j + 1]:
            return slopes[j] + (slopes[j + 1] - slopes[j]) * (N - mids[j]) / (mids[j + 1] - mids[j])
    return slopes[-1]


def test_climb_moves_load_and_stiffness_to_the_rear():
    truck, params = load_truck(TABLE_TRUCK)
    beta = float(grade_percent_to_rad(10.0))
    level, climb = truck.at_operating_point(227e3, 0.0), truck.at_operating_point(227e3, beta)
    assert climb.k_rear_n_per_m > level.k_rear_n_per_m and climb.k_front_n_per_m < level.k_front_n_per_m
    op = operating_point(truck.at_payload(227e3), 8.0, beta)  # the loads the operating point computes
    d = params["truck.tyre_table_rear_deflection_m"]
    for axle, n, load, k in (("front", 2, op.load_front_n, climb.k_front_n_per_m),
                             ("rear", 4, op.load_rear_n, climb.k_rear_n_per_m)):
        rows = np.reshape(params[f"truck.tyre_table_{axle}_load_n"], (2, -1))  # 600 and 700 kPa
        p = params[f"truck.tyre_pressure_{axle}_kpa"]
        w = (p - 600.0) / 100.0
        N = float(load) / n
        hand = (1 - w) * _hand_slope(d, rows[0], N) + w * _hand_slope(d, rows[1], N)
        assert math.isclose(float(k), n * hand, rel_tol=1e-12), axle
    # vectorised over payload, grade and acceleration; braking moves load forward
    vp = truck.at_operating_point(np.array([0.0, 227e3, 227e3]), np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, -2.0]))
    assert vp.k_front_n_per_m.shape == (3,) and vp.k_front_n_per_m[2] > vp.k_front_n_per_m[1]
    # the shipped table truck is around the reference's 3.5 MN/m, 3-4.5 MN/m near its static loads
    for pl in (0.0, 227e3):
        v = truck.at_operating_point(pl, 0.0)
        assert 3.0e6 <= v.k_front_n_per_m / 2 <= 4.5e6 and 2.9e6 <= v.k_rear_n_per_m / 4 <= 4.5e6


def test_constant_truck_is_at_payload_exactly(truck):
    assert truck.tyre_stiffness_rules is None
    assert truck.at_operating_point(227e3, 0.1, 1.0) == truck.at_payload(227e3)


def _flat_table_overrides(k=3.5e6):
    """A table whose slope is k everywhere (exact binary deflections: the slope is k to the bit)."""
    d = [0.0, 0.125, 0.25, 0.5]
    out = {"truck.tyre_stiffness_model": "load_table"}
    for axle in ("front", "rear"):
        out |= {f"truck.tyre_table_{axle}_deflection_m": d, f"truck.tyre_table_{axle}_pressure_kpa": [700.0],
                f"truck.tyre_table_{axle}_load_n": [k * x for x in d], f"truck.tyre_pressure_{axle}_kpa": 700.0}
    return out


def test_constant_slope_table_equals_the_constant_truck_in_point_monitor_and_sweep(truck):
    flat_truck = load_truck(None, _flat_table_overrides())[0]
    assert flat_truck.tyre_stiffness_rules is not None
    for args in ((11.1, -10.0, 227.0), (8.0, 10.0, 227.0), (12.0, 3.0, 0.0)):
        a = point_report(*args, accel_mps2=0.4, power_advisory=True)
        b = point_report(*args, accel_mps2=0.4, power_advisory=True, overrides=_flat_table_overrides())
        assert a.tyres.stiffness_model == "constant" and b.tyres.front_load_within_table is True
        assert math.isfinite(a.margin) and len(a.eigenvalues) == 5
        assert (a.margin, a.zeta_min, a.eigenvalues) == (b.margin, b.zeta_min, b.eigenvalues), args
    results = []
    for t in (truck, flat_truck):
        m = Monitor(t, MonitorSettings())
        out = []
        for accel in (0.0, 0.6, -0.8):  # the load table's scan redone where a_x != 0
            s = np.array([11.1, 9.0, 12.0])
            out.append(m._evaluate(s, np.full(3, accel), np.array([-0.1, 0.05, 0.0]), np.array([227e3, 100e3, 0.0])))
        results.append([(e.margin, e.robust_margin, e.max_safe_speed_mps) for e in out])
    np.testing.assert_array_equal(np.array(results[0]), np.array(results[1]))  # to the bit (NaN: no safe speed)
    assert np.isfinite(np.array(results[0])).sum() > 20
    sc = Scenario("tiny", 227.0, {a: np.array(v) for a, v in zip(
        ("grade_percent", "speed_kmh", "rolling_resistance", "h_m", "a_m", "iyy_kg_m2", "tyre_stiffness_front_n_per_m",
         "tyre_stiffness_rear_n_per_m", "tyre_damping_front_n_s_per_m", "tyre_damping_rear_n_s_per_m"),
        ([-10.0, 10.0], [40.0], [0.02, 0.04], [4.2, 5.0], [3.6, 4.0], [5e6], [3e6, 6e6], [2.5e6, 4.75e6],
         [5e3, 3e4], [5e3, 3e4]))})
    from hop_monitor.model.stability import ModelOptions
    for chunk in ((0, 0), (1, 0)):
        a, b = (chunk_result(t, sc, chunk, ModelOptions(), keep_classes=True) for t in (truck, flat_truck))
        assert np.array_equal(a.classes, b.classes) and np.array_equal(a.counts, b.counts)


def test_sweep_on_a_table_truck_agrees_with_the_eigen_route(tmp_path):
    """The grid kernel's per-row stiffness factors (k_grid x slope(N) / slope(N_level)) vs the core's
    eigenvalues on scenario_params' own k, case by case; the level-road row keeps k_grid."""
    table_truck = load_truck(TABLE_TRUCK)[0]
    grid = {"zeta_sm": 0.05, "parameters": {
        "tyre_stiffness_front_n_per_m": {"min": 3.0e6, "max": 6.0e6, "count": 2},
        "tyre_stiffness_rear_n_per_m": {"min": 2.25e6, "max": 4.75e6, "count": 2},
        "tyre_damping_front_n_s_per_m": {"min": 5000.0, "max": 30000.0, "count": 2},
        "tyre_damping_rear_n_s_per_m": {"min": 5000.0, "max": 30000.0, "count": 2},
        "rolling_resistance": 0.03, "grade_percent": {"min": -12.0, "max": 12.0, "count": 3},
        "h_m": 4.218, "speed_kmh": {"min": 30.0, "max": 50.0, "count": 2}},
        "scenarios": {"full": {"payload_t": 227.0, "iyy_kg_m2": 5.0e6, "a_m": 3.835}}}
    f = tmp_path / "g.yaml"
    f.write_text(yaml.safe_dump(grid))
    r = cross_check(load_grid(f), 96, truck=table_truck)
    assert r["cases"] >= 96 and r["differ_far"] == 0 and r["agree"] + r["differ_near_boundary"] == r["cases"]
    from hop_monitor.study.sweep import scenario_params
    sc = load_grid(f).scenarios["full"]
    vp, _, beta = scenario_params(table_truck, sc)
    assert np.ravel(beta)[1] == 0.0  # grades -12, 0, +12 %
    k_f = np.take(np.broadcast_to(vp.k_front_n_per_m, sc.shape), 0, axis=6)  # the first front stiffness, 3 MN/m
    assert np.allclose(k_f[1], 2 * 3.0e6, rtol=1e-12)  # the level road: k_grid itself
    assert np.all(k_f[0] > 2 * 3.0e6) and np.all(k_f[2] < 2 * 3.0e6)  # downhill loads the front, uphill unloads it


@pytest.mark.parametrize("edit,needle", [
    ({"truck.tyre_table_rear_deflection_m": [0.0, 0.04, 0.04, 0.12, 0.16, 0.20, 0.24]},
     "truck.tyre_table_rear_deflection_m"),
    ({"truck.tyre_table_front_load_n": [0.0, 104e3, 220e3, 200e3, 488e3, 640e3, 804e3] * 2},
     "truck.tyre_table_front_load_n: the row of pressure 600 kPa"),
    ({"truck.tyre_table_front_load_n": [0.0, 104e3, 220e3]}, "truck.tyre_table_front_load_n has 3 values: expected"),
    ({"truck.tyre_table_rear_pressure_kpa": [700.0, 600.0]}, "truck.tyre_table_rear_pressure_kpa"),
    ({"truck.tyre_pressure_rear_kpa": 800.0}, "truck.tyre_pressure_rear_kpa = 800 is out of range"),
    ({"truck.tyre_table_front_deflection_m": []}, "truck.tyre_table_front_deflection_m is empty"),
    ({"truck.tyre_table_scale_front": 0.0}, "truck.tyre_table_scale_front = 0.0 is out of range"),
    ({"truck.tyre_table_front_load_n": [0.0, "x"]}, "truck.tyre_table_front_load_n[1] = 'x' has the wrong type"),
])
def test_bad_tables_one_line_naming_the_parameter(edit, needle):
    with pytest.raises(ConfigError) as exc:
        load_truck(TABLE_TRUCK, edit)
    assert "\n" not in str(exc.value) and needle in str(exc.value), str(exc.value)


def test_point_with_a_bad_table_file_exits_2_with_one_line(tmp_path):
    text = TABLE_TRUCK.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("tyre_pressure_rear_kpa: 700.0", "tyre_pressure_rear_kpa: 800.0"))
    assert bad.read_text() != text
    needle = "truck.tyre_pressure_rear_kpa = 800 is out of range: allowed [600, 700] kPa"
    out = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "point", "--config", str(bad), "--speed-kmh", "30",
                          "--grade-percent", "0", "--payload-t", "227"], capture_output=True, text=True, timeout=60)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and needle in lines[0] and "bad.yaml" in lines[0], out.stderr


def test_load_table_without_tables_is_refused():
    with pytest.raises(ConfigError, match=re.escape("truck.tyre_table_front_deflection_m is empty: "
                                                    "truck.tyre_stiffness_model = 'load_table' needs")):
        load_truck(None, {"truck.tyre_stiffness_model": "load_table"})


def test_float_array_kind():
    assert validate_value("truck.tyre_table_front_load_n", [1, 2.5]) == (1.0, 2.5)
    assert validate_value("truck.tyre_table_front_load_n", np.array([1.0, 2.0])) == (1.0, 2.0)
    for bad, needle in ((3.0, "has the wrong type"), ("1,2", "has the wrong type"), ([1.0, math.inf], "[1] = inf"),
                        ([True], "[0] = True has the wrong type")):
        with pytest.raises(ConfigError, match=re.escape(needle)):
            validate_value("truck.tyre_table_front_load_n", bad)


def test_point_says_when_the_load_is_outside_the_table():
    # a light table: the loaded truck's rear tyres carry more than it lists
    small = {"truck.tyre_table_rear_load_n": [0.0, 52e3, 110e3, 174e3, 244e3, 320e3, 402e3] * 2}
    r = point_report(8.0, 0.0, 227.0, config=TABLE_TRUCK, overrides=small)
    assert r.tyres.load_per_tyre_rear_n > 402e3 and r.tyres.rear_load_within_table is False
    assert math.isclose(r.tyres.stiffness_rear_n_per_m, 82e3 / 0.04, rel_tol=1e-12)  # the last segment's slope
    assert r.tyres.front_load_within_table is True


@pytest.mark.ros
def test_node_accepts_the_load_table_truck(tmp_path):
    """In-process node start (no DDS traffic): the tables declare as double arrays, an integer list is a list of
    doubles, an empty list (a constant truck stating its empty tables) is accepted and round-trips."""
    import rclpy
    from rclpy.parameter import Parameter

    from hop_monitor.ros.node import HopMonitorNode

    ints = tmp_path / "ints.yaml"
    ints.write_text(TABLE_TRUCK.read_text().replace("tyre_table_front_deflection_m: [0.0, 0.04, 0.08, 0.12, 0.16, "
                                                    "0.20, 0.24]", "tyre_table_front_deflection_m: [0, 1, 2, 3, 4, 5, 6]"))
    empty = tmp_path / "empty.yaml"
    empty.write_text(REF.replace("      rubber_constant_n_per_m2: 400000.0\n", "      rubber_constant_n_per_m2: 400000.0\n"
                                 "      tyre_table_front_load_n: []\n"))
    assert ints.read_text() != TABLE_TRUCK.read_text() and empty.read_text() != REF
    for f in (TABLE_TRUCK, ints, empty):
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = None
        try:
            node = HopMonitorNode(context=ctx, cli_args=["--ros-args", "--params-file", str(f)])
            p = node.get_parameter("truck.tyre_table_front_deflection_m")
            if f is empty:
                assert node.truck.tyre_stiffness_rules is None and list(p.value) == []
                assert list(node.get_parameter("truck.tyre_table_front_load_n").value) == []
            else:
                assert p.type_ == Parameter.Type.DOUBLE_ARRAY and all(isinstance(x, float) for x in p.value)
                assert node.truck.tyre_stiffness_rules is not None
                assert node.truck.tyre_table_front_deflection_m == tuple(float(x) for x in p.value)
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown(context=ctx)


def test_monitor_on_a_table_truck_is_the_core_at_the_operating_point():
    """The cycle's margin is the core's on the truck at its operating point (a_x included); the safe-speed scan
    (steady speeds, a_x = 0) is the same whatever the cycle's a_x."""
    # front tyres much stiffer than rear: loaded on a climb the scan meets its boundary below the top speed
    truck = load_truck(TABLE_TRUCK, {"truck.tyre_table_scale_front": 1.5, "truck.tyre_table_scale_rear": 0.55})[0]
    m = Monitor(truck, MonitorSettings())
    grade = np.repeat(grade_percent_to_rad(np.array([8.0, 10.0, 12.0, 14.0, 16.0])), 3)
    accel = np.tile([0.0, 1.0, -1.5], 5)
    speed, payload = np.full(15, 3.0), np.full(15, 227e3)
    ev = m._evaluate(speed, accel, grade, payload)
    core = evaluate(truck.at_operating_point(payload, grade, accel), speed, grade, accel, m.settings.model_options)
    np.testing.assert_array_equal(ev.margin, core.margin)
    other = evaluate(truck.at_payload(payload), speed, grade, accel, m.settings.model_options)
    assert np.all(np.abs(np.array(ev.margin) - other.margin) > 1e-6)  # the table's k, not the constant k_tf
    safe = np.array(ev.max_safe_speed_mps).reshape(5, 3)
    np.testing.assert_array_equal(safe, np.repeat(safe[:, :1], 3, axis=1))
    assert np.all(safe < m.settings.top_speed_mps) and np.all(np.diff(safe[:, 0]) < 0)
