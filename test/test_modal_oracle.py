"""Our modal identification (hop_monitor.observe.identify_modes) against an independent one: PyOMA2's SSI-cov
(``pyoma-2``, a test and bench dependency only), run by bench/modal_id_bench.py's ``pyoma2_modes`` on the SAME
60 s windows (the loaded truck at bounce zeta 0.05, the simulator's class D road, IMU noise: observe.truth).

Tolerances, from the per-window difference ours - PyOMA2 measured over 60 such windows (seeds 0-59): damping
ratio difference sd 0.0058 (bounce) and 0.0076 (pitch), mean -0.0007 / -0.0011, while each estimator's own
seed-to-seed spread is 0.0045-0.0076 (PyOMA2's mpe reads one model order, ours the median over the stable
orders, so the two differ by about one estimator's spread); relative frequency difference sd 0.8-0.9 %, max 5.6 %
(PyOMA2's single order again). Hence on N_WINDOWS windows: the mean zeta difference within 3 SIGMA_DZ / sqrt(N)
(3 sigma of the mean), the median |zeta difference| within 1.5 SIGMA_DZ (a normal difference's median |.| is
0.67 sigma), the median |relative frequency difference| within 1 % and its signed median within 0.5 %."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hop_monitor.observe import BOUNCE, PITCH, identify_modes, imu_window, model_modes, passive_truck_at_zeta

pytest.importorskip("pyoma2")

RATE_HZ = 100.0
ZETA = 0.05
N_WINDOWS = 8
SIGMA_DZ = 0.008  # sd of ours - PyOMA2's zeta on one window (measured 0.0058-0.0076: module docstring)
LABELS = (BOUNCE, PITCH)


def _bench():
    """bench/modal_id_bench.py as a module (bench/ is not a package): its ``pyoma2_modes`` is the oracle."""
    name = "modal_id_bench"
    if name not in sys.modules:
        path = Path(__file__).resolve().parents[1] / "bench" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # before exec: its dataclasses look their module up
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.fixture(scope="module")
def paired():
    """{label: (N, 4) array of ours f, zeta and PyOMA2's f, zeta (NaN where one found nothing)}, and the truth."""
    oracle = _bench().pyoma2_modes
    model = passive_truck_at_zeta(ZETA)
    truth = model_modes(model)
    rows = {label: [] for label in LABELS}
    for seed in range(N_WINDOWS):
        y = imu_window(model, 60.0, RATE_HZ, seed=seed)
        ours = identify_modes(y, RATE_HZ)
        theirs = oracle(y, RATE_HZ, [truth[label].frequency_hz for label in LABELS])
        for label, o in zip(LABELS, theirs):
            m = ours.mode(label)
            rows[label].append((m.frequency_hz if m else math.nan, m.zeta if m else math.nan,
                                o.frequency_hz if o else math.nan, o.zeta if o else math.nan))
    return truth, {label: np.array(r) for label, r in rows.items()}


@pytest.mark.parametrize("label", LABELS)
def test_ours_agrees_with_pyoma2(paired, label):
    truth, rows = paired
    a = rows[label]
    both = np.all(np.isfinite(a), axis=1)
    f_ours, z_ours, f_py, z_py = a[both].T
    df = f_ours / f_py - 1.0
    dz = z_ours - z_py
    print(f"{label}: both found {both.sum()}/{N_WINDOWS}; truth f {truth[label].frequency_hz:.4f} zeta "
          f"{truth[label].zeta:.4f}; PyOMA2 mean f {np.mean(f_py):.4f} zeta {np.mean(z_py):.4f}; ours - PyOMA2: "
          f"f median |rel| {np.median(np.abs(df)):.4f}, zeta mean {np.mean(dz):+.4f} median |.| "
          f"{np.median(np.abs(dz)):.4f}")
    assert both.sum() >= N_WINDOWS - 1
    # the oracle itself reads the truth (else agreeing with it proves nothing)
    assert np.mean(f_py) == pytest.approx(truth[label].frequency_hz, rel=0.01)
    assert abs(np.mean(z_py) - truth[label].zeta) < 3 * 0.008 / math.sqrt(both.sum()) + 0.005
    # frequency: within 1 % of PyOMA2's (median over the windows), no systematic offset
    assert np.median(np.abs(df)) < 0.01
    assert abs(np.median(df)) < 0.005
    # damping ratio: the mean difference within 3 sigma of the mean, the typical one within 1.5 sigma
    assert abs(np.mean(dz)) < 3 * SIGMA_DZ / math.sqrt(both.sum())
    assert np.median(np.abs(dz)) < 1.5 * SIGMA_DZ


def test_the_oracle_leaves_the_environment_as_it_was(paired):
    """PyOMA2's progress bars are silenced while it runs only: a TQDM_DISABLE left in the test process reached
    every later subprocess and silenced replay's progress bars (test_no_lost_data waits for them)."""
    import os
    assert "TQDM_DISABLE" not in os.environ
