"""Settings declared once: MonitorSettings is the parameter schema's monitor part, the filters are the
channel registry's, and the shared limits come from model.params."""

from __future__ import annotations

from dataclasses import fields

from hop_monitor.model.params import ALL_PARAMS, MAX_PAYLOAD_FRACTION, SCAN_START_SPEED_MPS, spec
from hop_monitor.model.truck import load_truck
from hop_monitor.monitor import INPUTS, Monitor, MonitorSettings


def test_every_setting_is_a_parameter_with_the_schemas_default():
    names = MonitorSettings.param_names()
    assert sorted(names.values()) == sorted(f.name for f in fields(MonitorSettings))
    default = MonitorSettings()
    for param, name in names.items():
        assert getattr(default, name) == spec(param).default, param
    # every monitor.* parameter is a setting, but the cycle rate (the node's timer, not the monitor's)
    assert {p.name for p in ALL_PARAMS if p.name.startswith("monitor.")} - set(names) == {"monitor.rate_hz"}
    assert {"estimator.backend", "input.speed_kind"} <= set(names)
    assert MonitorSettings.from_params({}) == default
    assert MonitorSettings.hysteresis == spec("monitor.hysteresis").default  # class-level default (study.plots)


def test_from_params_maps_each_parameter_to_its_field():
    s = MonitorSettings.from_params({"monitor.full_pitch_equation": False, "monitor.power_check_includes_slip": False,
                                     "monitor.zeta_sm": 0.08, "estimator.backend": "compiled",
                                     "input.speed_kind": "wheel", "monitor.rate_hz": 50.0, "truck.id": "t7"})
    assert (s.full_pitch, s.power_includes_slip, s.zeta_sm) == (False, False, 0.08)
    assert (s.estimator_backend, s.speed_kind) == ("compiled", "wheel")
    assert s.model_options.zeta_sm == 0.08 and not s.model_options.full_pitch
    assert s.model_options.speed_kind == "wheel" and not s.model_options.power_limit_infeasible


def test_filters_come_from_the_channels_and_the_payload_limit_from_params():
    truck, params = load_truck()
    m = Monitor(truck, MonitorSettings.from_params({**params, "estimator.backend": "compiled"}))
    assert list(m.filters) == [ch.name for ch in INPUTS]
    assert [f.cfg for f in m.filters.values()] == [ch.filter for ch in INPUTS]
    assert m.filters["payload"].hi == MAX_PAYLOAD_FRACTION * truck.payload_capacity_kg
    assert m.filters["speed"].hi == INPUTS[0].filter.hi
    assert m._scan[0] == SCAN_START_SPEED_MPS
