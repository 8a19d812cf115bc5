"""Params-file and truck validation: every invalid class has its own message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hop_monitor.errors import ConfigError
from hop_monitor.model.params import default_config_path, parse_override
from hop_monitor.model.truck import load_truck

REF = default_config_path().read_text()


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "truck.yaml"
    p.write_text(text)
    return p


def _error(tmp_path, text) -> str:
    assert text != REF, "the edit did not apply: this check would test nothing"
    with pytest.raises(ConfigError) as exc:
        load_truck(_write(tmp_path, text))
    msg = str(exc.value)
    assert "\n" not in msg and "truck.yaml" in msg  # one line, names the file
    return msg


def test_reference_truck_loads_with_reference_values():
    truck, params = load_truck()
    assert truck.mass_empty_kg == 153_000 and truck.mass_full_kg == 380_000
    assert truck.power_max_w == 1.864e6 and truck.wheelbase_m == 5.9
    assert (truck.tyres_front, truck.tyres_rear) == (2, 4)
    assert params["monitor.zeta_sm"] == 0.05


def test_payload_interpolation_is_linear(truck):
    half = truck.at_payload(truck.payload_capacity_kg / 2)
    assert half.mass_kg == pytest.approx((truck.mass_empty_kg + truck.mass_full_kg) / 2)
    assert half.iyy_kg_m2 == pytest.approx((truck.iyy_empty_kg_m2 + truck.iyy_full_kg_m2) / 2)
    assert half.a_m == pytest.approx((truck.a_empty_m + truck.a_full_m) / 2)
    assert half.a_m + half.b_m == pytest.approx(truck.wheelbase_m)
    assert half.h_m == pytest.approx((truck.h_empty_m + truck.h_full_m) / 2)
    full = truck.at_payload(truck.payload_capacity_kg)
    assert full.k_rear_n_per_m == 4 * truck.tyre_stiffness_rear_n_per_m
    vec = truck.at_payload(np.array([0.0, 227e3]))
    assert vec.mass_kg.shape == (2,)


def test_out_of_range_names_field_value_and_range(tmp_path):
    msg = _error(tmp_path, REF.replace("tyre_width_m: 1.117", "tyre_width_m: -3.0"))
    assert "truck.tyre_width_m = -3.0 is out of range: allowed [0.05, 5] m" in msg


def test_wrong_type(tmp_path):
    msg = _error(tmp_path, REF.replace("tyres_rear: 4", "tyres_rear: four"))
    assert "truck.tyres_rear = 'four' has the wrong type" in msg
    msg = _error(tmp_path, REF.replace("tyres_rear: 4", "tyres_rear: 4.5"))
    assert "expected a whole number" in msg
    msg = _error(tmp_path, REF.replace("full_pitch_equation: true", "full_pitch_equation: 1"))
    assert "monitor.full_pitch_equation = 1 has the wrong type: expected true or false" in msg


def test_missing_field(tmp_path):
    msg = _error(tmp_path, REF.replace("      wheelbase_m: 5.9\n", ""))
    assert "missing required parameter 'truck.wheelbase_m'" in msg


def test_unknown_key_refused_by_name(tmp_path):
    msg = _error(tmp_path, REF.replace("      wheelbase_m: 5.9\n", "      wheelbase_m: 5.9\n      wheel_base: 6\n"))
    assert "unknown parameter 'truck.wheel_base'" in msg


def test_not_yaml_and_wrong_structure(tmp_path):
    assert "not valid YAML at line" in _error(tmp_path, "hop_monitor: [unclosed\n  x: {")
    assert "no 'hop_monitor:' section" in _error(tmp_path, "other_node:\n  ros__parameters: {}\n")
    assert "must contain a 'ros__parameters:' mapping" in _error(tmp_path, "hop_monitor:\n  truck: {}\n")
    assert "expected a mapping" in _error(tmp_path, "- 1\n- 2\n")


def test_not_finite(tmp_path):
    assert "is not finite" in _error(tmp_path, REF.replace("rolling_resistance: 0.03", "rolling_resistance: .nan"))


def test_cross_field_rules(tmp_path):
    msg = _error(tmp_path, REF.replace("mass_full_kg: 380000.0", "mass_full_kg: 100000.0"))
    assert "truck.mass_full_kg = 100000 is out of range" in msg and "mass_empty_kg" in msg
    msg = _error(tmp_path, REF.replace("a_full_m: 3.835", "a_full_m: 7.0"))
    assert "truck.a_full_m = 7 is out of range" in msg


def test_unreadable_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read params file"):
        load_truck(tmp_path / "missing.yaml")


def test_overrides():
    assert parse_override("tyre_damping_rear_n_s_per_m=50000") == ("truck.tyre_damping_rear_n_s_per_m", 50000.0)
    assert parse_override("zeta_sm=0.08") == ("monitor.zeta_sm", 0.08)
    with pytest.raises(ConfigError, match="unknown parameter 'truck.nope'"):
        parse_override("truck.nope=1")
    with pytest.raises(ConfigError, match="NAME=VALUE"):
        parse_override("zeta_sm")


def test_float_array_parameters_in_a_file(tmp_path):
    """A float-array parameter (ParamSpec kind FLOAT_ARRAY): a YAML list of numbers, integers accepted as floats;
    a bad entry is named by its index, in one line naming the file."""
    anchor = "      rubber_constant_n_per_m2: 400000.0\n"
    good = REF.replace(anchor, anchor + "      tyre_table_front_deflection_m: [0, 0.05, 0.1]\n")
    truck, params = load_truck(_write(tmp_path, good))
    assert params["truck.tyre_table_front_deflection_m"] == (0.0, 0.05, 0.1)
    assert truck.tyre_table_front_deflection_m == (0.0, 0.05, 0.1) and truck.tyre_stiffness_rules is None
    msg = _error(tmp_path, REF.replace(anchor, anchor + "      tyre_table_rear_load_n: [0.0, 1.0e5, .nan]\n"))
    assert "truck.tyre_table_rear_load_n[2] = nan is not finite" in msg
    msg = _error(tmp_path, REF.replace(anchor, anchor + "      tyre_table_rear_load_n: 5.0\n"))
    assert "truck.tyre_table_rear_load_n = 5.0 has the wrong type: expected a list of finite numbers (N)" in msg
