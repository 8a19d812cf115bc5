"""The study: a small grid, every case checked against the eigen route; resume; Dask; outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from hop_monitor.errors import ConfigError
from hop_monitor.model.stability import ModelOptions, evaluate
from hop_monitor.study.sweep import (AXES, CHUNK_SCHEMA, _chunk_path, chunk_result, cross_check, load_grid,
                                     read_chunk, run_sweep, scenario_params, summary, write_chunk, write_report)

# steep grades, light damping: every class occurs, including power-limited and unstable cases
SMALL = {
    "zeta_sm": 0.05,
    "parameters": {
        "tyre_stiffness_front_n_per_m": {"min": 3.5e6, "max": 6.0e6, "count": 3},
        "tyre_stiffness_rear_n_per_m": {"min": 2.25e6, "max": 6.0e6, "count": 3},
        "tyre_damping_front_n_s_per_m": {"min": 5000.0, "max": 17500.0, "count": 2},
        "tyre_damping_rear_n_s_per_m": {"min": 5000.0, "max": 17500.0, "count": 2},
        "rolling_resistance": {"min": 0.01, "max": 0.05, "count": 2},
        "grade_percent": {"min": -16.0, "max": 16.0, "count": 3},
        "h_m": {"min": 4.218, "max": 5.905, "count": 2},
        "speed_kmh": {"min": 32.15, "max": 56.3, "count": 2},
    },
    "scenarios": {
        "empty": {"payload_t": 0.0, "iyy_kg_m2": {"min": 1.125e6, "max": 1.75e6, "count": 2},
                  "a_m": {"min": 2.950, "max": 3.186, "count": 2}},
        "full": {"payload_t": 227.0, "iyy_kg_m2": {"min": 3.5e6, "max": 5.0e6, "count": 2},
                 "a_m": {"min": 3.54, "max": 4.13, "count": 2}},
    },
}


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("grid") / "small.yaml"
    p.write_text(yaml.safe_dump(SMALL))
    return p


@pytest.fixture(scope="module")
def small_run(grid_file, tmp_path_factory, truck):
    out = tmp_path_factory.mktemp("sweep")
    res = run_sweep(load_grid(grid_file), out, truck=truck, workers=2, progress=False, eigen_sample=500)
    return res, out


def _eigen_counts(truck, sc, options):
    vp, V, beta = scenario_params(truck, sc)
    v = evaluate(vp, V, beta, 0.0, options)
    return np.bincount(v.stability_class.ravel(), minlength=4), v


def test_counts_equal_the_eigen_route_case_by_case(small_run, truck):
    res, _ = small_run
    for name, sc in res.grid.scenarios.items():
        expected, v = _eigen_counts(truck, sc, res.options)
        got = res.scenarios[name]["counts"]
        assert got.tolist() == expected.tolist(), name
        assert got.sum() == sc.n_cases
        unstable = np.flatnonzero(v.stability_class.ravel() == 2)
        assert np.array_equal(res.scenarios[name]["unstable_index"], unstable)
    assert res.scenarios["full"]["counts"][2] > 0 and res.scenarios["full"]["counts"][3] > 0


def test_histograms_and_tallies_are_consistent(small_run, truck):
    res, _ = small_run
    for name, sc in res.scenarios.items():
        for axis in AXES:
            h = sc["hist"][axis]
            assert h.shape == (4, len(res.grid.scenarios[name].axes[axis]))
            assert (h.sum(axis=1) == sc["counts"]).all(), axis
        t = sc["tally"]
        assert t["D_pos_unstable"] + t["D_neg_unstable"] == sc["counts"][2]
        # D and H-hat against an independent computation from the core's matrices
        _, v = _eigen_counts(truck, res.grid.scenarios[name], res.options)
        un = v.stability_class.ravel() == 2
        assert t["D_neg_unstable"] == int(np.count_nonzero(un & ~(v.D.ravel() > 0)))
        assert t["H_neg_unstable"] == int(np.count_nonzero(un & ~(v.H_hat.ravel() > 0)))


def test_outputs_written(small_run):
    res, out = small_run
    summ = write_report(res, out)
    for f in ("counts.json", "table.txt", "unstable_cases.csv", "histograms_unstable.png",
              "histograms_potentially_unstable.png", "root_locus.png"):
        assert (out / f).stat().st_size > 100, f
    doc = json.loads((out / "counts.json").read_text())
    assert doc["choices"]["grade_to_angle"].startswith("beta = atan")
    rows = (out / "unstable_cases.csv").read_text().splitlines()
    n_unstable = sum(s["counts"][2] for s in res.scenarios.values())
    assert len(rows) == 1 + n_unstable
    assert all(",UNSTABLE," in r for r in rows[1:])  # the eigen route agrees on every listed case
    um = summ["scenarios"]["full"]["unstable_modes"]
    assert 0.5 < um["frequency_hz"][0] <= um["frequency_hz"][1] < 3.5  # docs/model.md §6: about 1-3 Hz


def test_resume_recomputes_only_missing_chunks(small_run, grid_file, truck):
    res, out = small_run
    grid = load_grid(grid_file)
    victims = [("full", (1, 0)), ("empty", (2, 1))]
    for v in victims:
        _chunk_path(out, *v).unlink()
    again = run_sweep(grid, out, truck=truck, workers=1, resume=True, progress=False, eigen_sample=500)
    assert again.recomputed_chunks == 2 and again.reused_chunks == len(grid.scenarios) * 6 - 2
    for name in res.scenarios:
        assert again.scenarios[name]["counts"].tolist() == res.scenarios[name]["counts"].tolist()
    with pytest.raises(ConfigError, match="different grid"):
        run_sweep(grid, out, truck=truck, options=ModelOptions(zeta_sm=0.08), workers=1, resume=True,
                  progress=False)


def test_chunk_record_round_trips_and_foreign_chunks_are_recomputed(grid_file, truck, tmp_path):
    """write_chunk/read_chunk are one pair; a chunk file of another layout (the untyped files before
    CHUNK_SCHEMA, or one whose histogram names an axis the scenario lacks: once a KeyError) is computed
    again, and a manifest of another chunk layout is refused in one line."""
    grid = load_grid(grid_file)
    sc = grid.scenarios["full"]
    rec = chunk_result(truck, sc, (1, 0), grid.model_options())
    p = tmp_path / "c.json"
    write_chunk(p, rec)
    back = read_chunk(p, sc, (1, 0))
    assert back is not None and back.chunk == (1, 0) and back.n_cases == rec.n_cases
    for name in ("counts", "flag_counts", "tally", "unstable_index"):
        assert np.array_equal(getattr(back, name), getattr(rec, name)), name
    assert back.hist.keys() == rec.hist.keys() and all(np.array_equal(back.hist[k], rec.hist[k]) for k in rec.hist)
    assert read_chunk(p, sc, (0, 0)) is None  # not that chunk
    out = tmp_path / "run"
    first = run_sweep(grid, out, truck=truck, workers=1, progress=False, eigen_sample=10)
    old_layout = _chunk_path(out, "full", (1, 0))
    doc = json.loads(old_layout.read_text())
    old = {k: v for k, v in doc.items() if k != "schema"}  # the untyped layout: named flags and tallies
    old["flag_counts"] = dict(zip(("FRONT_WHEEL_LIFT", "REAR_WHEEL_LIFT", "TRACTION_LIMIT", "POWER_LIMIT",
                                   "INVALID_INPUT", "BELOW_MIN_SPEED"), doc["flag_counts"]))
    old["tally"] = {"D_neg_not_unstable": 0}
    old_layout.write_text(json.dumps(old))
    foreign = _chunk_path(out, "empty", (2, 1))
    doc = json.loads(foreign.read_text())
    doc["hist"]["wheel_m"] = doc["hist"].pop("h_m")
    foreign.write_text(json.dumps(doc))
    again = run_sweep(grid, out, truck=truck, workers=1, resume=True, progress=False, eigen_sample=10)
    assert again.recomputed_chunks == 2
    for name in first.scenarios:
        assert again.scenarios[name]["counts"].tolist() == first.scenarios[name]["counts"].tolist()
        assert again.scenarios[name]["tally"] == first.scenarios[name]["tally"]
    manifest = out / "chunks" / "manifest.json"
    doc = json.loads(manifest.read_text())
    assert doc["chunk_schema"] == CHUNK_SCHEMA
    doc["chunk_schema"] = CHUNK_SCHEMA - 1
    manifest.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=rf"chunk schema {CHUNK_SCHEMA - 1}, this one writes {CHUNK_SCHEMA}") as exc:
        run_sweep(grid, out, truck=truck, workers=1, resume=True, progress=False)
    assert len(str(exc.value).splitlines()) == 1


def test_deterministic_and_worker_count_independent(small_run, grid_file, truck, tmp_path):
    res, _ = small_run
    one = run_sweep(load_grid(grid_file), tmp_path, truck=truck, workers=1, progress=False, eigen_sample=500)
    for name in res.scenarios:
        a, b = res.scenarios[name], one.scenarios[name]
        assert a["counts"].tolist() == b["counts"].tolist()
        assert np.array_equal(a["unstable"]["eig"], b["unstable"]["eig"])
    assert summary(res)["scenarios"] == summary(one)["scenarios"]


def test_cross_check_fast_vs_eigen(grid_file, truck):
    r = cross_check(load_grid(grid_file), 2000, truck=truck)
    assert r["cases"] >= 2000 and r["differ_far"] == 0


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_counts(small_run, grid_file, truck, tmp_path):
    distributed = pytest.importorskip("distributed")
    res, _ = small_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dres = run_sweep(load_grid(grid_file), tmp_path, truck=truck, scheduler=cluster.scheduler_address,
                         progress=False, eigen_sample=500)
    for name in res.scenarios:
        assert dres.scenarios[name]["counts"].tolist() == res.scenarios[name]["counts"].tolist()


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d["parameters"].pop("h_m"), "has no value for h_m"),
    (lambda d: d["parameters"].update(wheel=1.0), "unknown parameter(s) wheel"),
    (lambda d: d["parameters"].update(h_m={"min": 5, "max": 2, "count": 3}), "must exceed min"),
    (lambda d: d["parameters"].update(h_m={"min": 2, "count": 3}), "must be a number or {min, max, count}"),
    (lambda d: d["scenarios"]["full"].pop("payload_t"), "needs payload_t"),
    (lambda d: d.update(zeta_sm=2), "zeta_sm = 2.0 is out of range"),
])
def test_bad_grid_files(tmp_path, mutate, needle):
    import copy
    d = copy.deepcopy(SMALL)
    mutate(d)
    p = tmp_path / "g.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError) as exc:
        load_grid(p)
    assert needle in str(exc.value) and str(p) in str(exc.value)


@pytest.mark.parametrize("preset,grade_axis", [("thesis", "grade_deg"), ("physical", "grade_percent")])
def test_reference_grid_has_the_published_size(preset, grade_axis):
    from hop_monitor.study.sweep import preset_grid_path
    g = load_grid(preset_grid_path(preset))
    assert [sc.n_cases for sc in g.scenarios.values()] == [33_203_125, 33_203_125]
    assert g.scenarios["full"].axes["a_m"][0] == 3.54 and len(g.scenarios["full"].axes[grade_axis]) == 17
    assert load_grid().source == str(preset_grid_path("thesis"))  # the default study is the thesis preset


def test_cli_sweep(grid_file, tmp_path):
    out = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "sweep", "--grid", str(grid_file), "--out",
                          str(tmp_path), "--workers", "1", "--no-progress"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "potentially unstable" in out.stdout and "unstable" in out.stdout
    assert (tmp_path / "counts.json").exists()
    bad = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "sweep", "--grid", str(tmp_path / "nope.yaml")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "cannot read grid file" in bad.stderr
