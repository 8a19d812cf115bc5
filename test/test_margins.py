"""Compiled per-cycle margins (margins.py) against the vectorised core and the reference bisection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oracles import fast_class

from hop_monitor.model.margins import member_multipliers, robust_worst_zeta, safe_scan, vehicle_rows
from hop_monitor.model.params import SCAN_START_SPEED_MPS
from hop_monitor.model.routh import cos_table, worst_zeta
from hop_monitor.model.stability import ModelOptions, StabilityClass, finish, prepare
from hop_monitor.model.truck import load_truck
from hop_monitor.model.uncertainty import UncertaintySet

OPTS = ModelOptions(power_limit_infeasible=False)
LEVELS = np.linspace(0.85, 1.15, 3)


def _random_points(n, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(0, 240e3), rng.uniform(-0.2, 0.2), rng.uniform(0.5, 17.0), rng.uniform(-1.5, 1.5))
            for _ in range(n)]


@pytest.mark.parametrize("full_pitch,speed_kind", [(False, "ground"), (True, "ground"), (False, "wheel"),
                                                   (True, "wheel")])
def test_safe_scan_classifies_each_speed_as_the_core_does(full_pitch, speed_kind):
    truck, _ = load_truck()
    opts = ModelOptions(full_pitch=full_pitch, power_limit_infeasible=False, speed_kind=speed_kind)
    speeds = np.linspace(SCAN_START_SPEED_MPS, 15.64, 128)
    clear = np.empty(speeds.size, np.bool_)
    n_clear = 0
    for payload, grade, _, _ in _random_points(150, 1):
        vp = truck.at_payload(payload)
        safe_scan(vehicle_rows(vp, 1)[0], grade, speeds, full_pitch, speed_kind == "wheel", cos_table(0.05), clear)
        core = fast_class(prepare(vp, speeds, grade, 0.0, opts)) == StabilityClass.STABLE
        np.testing.assert_array_equal(clear, core)
        # and the eigenvalue route agrees: clear <=> margin > 0
        margin = finish(prepare(vp, speeds, grade, 0.0, opts)).margin
        np.testing.assert_array_equal(clear, np.nan_to_num(margin, nan=-1.0) > 0)
        n_clear += clear.sum()
    assert 0 < n_clear < 150 * speeds.size  # both outcomes occur


@pytest.mark.parametrize("speed_kind", ["ground", "wheel"])
def test_robust_worst_zeta_is_the_reference_bisection_for_any_pivot(speed_kind):
    """Same answer as routh.worst_zeta over the core's member matrices, whatever member is tried first;
    and within the bisection resolution of the least eigenvalue-route zeta of the set."""
    truck, _ = load_truck()
    opts = ModelOptions(power_limit_infeasible=False, speed_kind=speed_kind)
    unc = UncertaintySet.build(0.15, 3)
    np.testing.assert_array_equal(unc.levels, LEVELS)
    inner = member_multipliers(LEVELS)
    np.testing.assert_array_equal(unc.inner, inner)
    n = unc.size
    code, growing = np.empty(n, np.int8), np.empty(n, np.bool_)
    checked = 0
    for payload, grade, speed, accel in _random_points(60, 2):
        vp = truck.at_payload(payload)
        p = prepare(unc.apply(vp), speed, grade, accel, opts)
        f = np.flatnonzero(p.feasible)
        results = {robust_worst_zeta(vehicle_rows(vp, 1)[0], grade, accel, speed, LEVELS, inner, opts.full_pitch,
                                     speed_kind == "wheel", pivot,
                                     28, code, growing)[0] for pivot in (-1, 0, 121, 242)}
        assert len(results) == 1
        z = results.pop()
        if f.size == 0:
            assert math.isnan(z)
            continue
        ref, ref_growing = worst_zeta(p.mx.mass_diag[f], p.mx.damping[f], p.mx.stiffness[f])
        np.testing.assert_array_equal(growing[f], ref_growing)
        if ref_growing.all():
            continue
        assert z == ref
        exact = np.nanmin(finish(p.take(f[~ref_growing])).zeta_min)
        assert exact <= z <= exact + 2.0**-27
        checked += 1
    assert checked > 30


_EDGE_SCRIPT = r'''
import numpy as np
from hop_monitor.model.margins import robust_worst_zeta, vehicle_rows
from hop_monitor.model.routh import worst_zeta
from hop_monitor.model.stability import ModelOptions, prepare
from hop_monitor.model.truck import load_truck
from hop_monitor.model.uncertainty import UncertaintySet

truck, _ = load_truck(CONFIG)
opts = ModelOptions(power_limit_infeasible=False)
unc = UncertaintySet.build(0.15, 3)
vp = truck.at_payload(220e3)
vrow, grade = vehicle_rows(vp, 1)[0], float(np.arctan(-0.16))
code, growing = np.empty(unc.size, np.int8), np.empty(unc.size, np.bool_)

def robust(V, iters=28, pivot=-1):
    z, _ = robust_worst_zeta(vrow, grade, 0.0, V, unc.levels, unc.inner, opts.full_pitch, False, pivot, iters,
                             code, growing)
    return z, growing.copy()

speeds = np.linspace(8.0, 22.0, 57)
counts = [robust(V)[1].sum() for V in speeds]
edges = 0
for i in np.flatnonzero(np.diff(counts))[:3]:  # a member of the set turns growing between these speeds
    a, b = speeds[i], speeds[i + 1]
    while np.nextafter(a, b) != b:  # to the last representable speed: that member's zeta is ~ 0 (rounding)
        m = 0.5 * (a + b)
        if m in (a, b):
            break
        a, b = (m, b) if robust(m)[1].sum() == counts[i] else (a, m)
    for V in (a, b):
        p = prepare(unc.apply(vp), V, grade, 0.0, opts)
        f = np.flatnonzero(p.feasible)
        ref, ref_growing = worst_zeta(p.mx.mass_diag[f], p.mx.damping[f], p.mx.stiffness[f])
        for iters in (0, 28):
            for pivot in (-1, 0):
                z, g = robust(V, iters, pivot)
                assert iters == 0 or np.array_equal(g[f], ref_growing), (V, iters, pivot)
                assert iters == 0 or z == ref, (V, z, ref)
    edges += 1
assert edges >= 2, counts
print("ended at", edges, "edges")
'''


def test_robust_worst_zeta_ends_when_a_member_is_on_the_edge_of_stability():
    """A member of the robust set whose damping ratio is zero to rounding (the speed where it turns growing,
    bisected to the last bit) -- the unstable truck passes such speeds. The sector test at z = 0 cannot be trusted
    there, and the tournament used to pick that member again and again: the node hung in its cycle (found as a
    node that did not exit on SIGINT). It must end, at any bisection depth and pivot, with the reference's answer.
    Run in its own process so that a hang fails the test instead of stalling the suite."""
    import subprocess
    import sys
    from pathlib import Path
    config = Path(__file__).resolve().parents[1] / "config" / "worn_tyres_truck.yaml"
    try:
        run = subprocess.run([sys.executable, "-c", f"CONFIG = {str(config)!r}\n" + _EDGE_SCRIPT],
                             capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("robust_worst_zeta did not return for a member on the edge of stability (hang)")
    assert run.returncode == 0 and "ended at" in run.stdout, run.stderr[-2000:]
