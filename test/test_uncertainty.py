"""The robust margin's uncertainty set (model/uncertainty.py) and the kernels' field layout (margins.VP_INDEX)."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest

from hop_monitor.model.margins import VP_FIELDS, VP_INDEX, member_multipliers, vehicle_rows
from hop_monitor.model.truck import VehicleParams
from hop_monitor.model.uncertainty import UncertaintySet


@pytest.mark.parametrize("fraction,levels", [(0.15, 3), (0.1, 2), (0.2, 1)])
def test_set_lists_the_kernels_members_in_order(fraction, levels):
    unc = UncertaintySet.build(fraction, levels)
    lv = np.linspace(1 - fraction, 1 + fraction, levels) if levels > 1 else np.ones(1)
    np.testing.assert_array_equal(unc.levels, lv)
    np.testing.assert_array_equal(unc.inner, member_multipliers(lv))
    assert unc.size == levels ** 5 and unc.fraction == fraction
    # member ih * L^4 + j: CG height x levels[ih], the rest x inner[:, j] (margins.robust_worst_zeta)
    inner = unc.inner
    expected = np.array([(*inner[:, j], lv[ih]) for ih in range(len(lv)) for j in range(inner.shape[1])])
    m = unc.members
    np.testing.assert_array_equal(np.stack([m.k_front, m.k_rear, m.damping, m.iyy, m.cg_height], axis=-1), expected)


def test_apply_scales_each_named_field(truck):
    unc = UncertaintySet.build(0.15, 3)
    vp = truck.at_payload(100e3)
    f = np.array([(*unc.inner[:, j], unc.levels[ih]) for ih in range(3) for j in range(unc.inner.shape[1])])
    got = unc.apply(vp)
    np.testing.assert_array_equal(got.k_front_n_per_m, vp.k_front_n_per_m * f[:, 0])
    np.testing.assert_array_equal(got.k_rear_n_per_m, vp.k_rear_n_per_m * f[:, 1])
    np.testing.assert_array_equal(got.c_front_n_s_per_m, vp.c_front_n_s_per_m * f[:, 2])
    np.testing.assert_array_equal(got.c_rear_n_s_per_m, vp.c_rear_n_s_per_m * f[:, 2])
    np.testing.assert_array_equal(got.iyy_kg_m2, vp.iyy_kg_m2 * f[:, 3])
    np.testing.assert_array_equal(got.h_m, vp.h_m * f[:, 4])
    assert got.mass_kg == vp.mass_kg and got.a_m == vp.a_m  # the rest is the truck's
    which = np.zeros(unc.size, bool)
    which[[3, 100, 242]] = True
    sub = unc.apply(vp, which)
    np.testing.assert_array_equal(sub.h_m, got.h_m[which])
    np.testing.assert_array_equal(sub.iyy_kg_m2, unc.apply(vp, np.flatnonzero(which)).iyy_kg_m2)


def test_vehicle_rows_hold_each_field_in_its_named_column(truck):
    vp = truck.at_payload(50e3).as_arrays()
    rows = vehicle_rows(vp, 2)
    assert set(VP_FIELDS) == {f.name for f in fields(VehicleParams)}
    for name in VP_FIELDS:
        assert (rows[:, VP_INDEX[name]] == float(getattr(vp, name))).all(), name


_REORDERED = r"""
import dataclasses, json, sys
import numpy as np
import hop_monitor.model.truck as truck_module
if sys.argv[1] == "reversed":  # VehicleParams with its fields declared in the opposite order
    original = truck_module.VehicleParams
    spec = [(f.name, f.type) for f in dataclasses.fields(original)][::-1]
    Reversed = dataclasses.make_dataclass("VehicleParams", spec, frozen=True,
                                          namespace={"replace": original.replace, "as_arrays": original.as_arrays})
    truck_module.VehicleParams = Reversed
from hop_monitor.model import margins
from hop_monitor.model.routh import cos_table
from hop_monitor.model.uncertainty import UncertaintySet
truck = truck_module.default_truck()
vp = truck.at_payload(50e3)
assert [f.name for f in dataclasses.fields(vp)][0] == ("rubber_constant_n_per_m2" if sys.argv[1] == "reversed"
                                                        else "mass_kg")
unc = UncertaintySet.build(0.15, 3)
scan = np.linspace(2.0, 15.64, 32)
n = 3
rows = margins.vehicle_rows(vp, n)
out = [np.empty(n, np.int64), np.empty(n), np.empty(n, np.bool_)]
margins.cycle_margins(rows, np.array([-0.1, 0.0, 0.1]), np.zeros(n), np.array([9.0, 12.0, 6.0]), np.ones(n, np.bool_),
                      scan, cos_table(0.05), unc.levels, unc.inner, True, False, 28, np.full(1, -1, np.int64),
                      *out, np.empty(unc.size, np.int8), np.empty(unc.size, np.bool_))
print(json.dumps({"fields": list(margins.VP_FIELDS), "first_unclear": out[0].tolist(), "worst": out[1].tolist()}))
"""


def test_a_reordering_of_vehicle_params_cannot_swap_physics():
    """Declare VehicleParams' fields in the opposite order: the kernels still read each quantity by name
    (same columns, same compiled constants) and the margins are the same to the bit."""
    runs = {}
    for order in ("declared", "reversed"):
        r = subprocess.run([sys.executable, "-c", _REORDERED, order], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        runs[order] = json.loads(r.stdout.splitlines()[-1])
    assert runs["declared"] == runs["reversed"]
    assert runs["declared"]["fields"] == list(VP_FIELDS)
    assert any(u > 0 for u in runs["declared"]["first_unclear"])  # the scan found clear speeds ...
    assert any(u == 0 for u in runs["declared"]["first_unclear"])  # ... and unclear ones: physics ran
