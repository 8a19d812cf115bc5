"""`hop-monitor point`: table, JSON, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hop_monitor.cli import main
from hop_monitor.model.operating_point import grade_percent_to_rad
from hop_monitor.model.stability import evaluate


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hop_monitor.cli", *args], capture_output=True, text=True, timeout=60)


def test_point_table_empty_and_loaded(capsys):
    for payload in ("0", "227"):
        assert main(["point", "--speed-kmh", "30", "--grade-percent", "-8", "--payload-t", payload]) == 0
        out = capsys.readouterr().out
        for word in ("Operating point", "Feasibility", "Eigenvalues", "Verdict", "margin", "D ", "H_hat"):
            assert word in out
        assert out.count(" Hz") >= 1


def test_point_json_agrees_with_core(truck, capsys):
    assert main(["point", "--speed-mps", "11.1", "--grade-percent", "-10", "--payload-t", "227", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    v = evaluate(truck.at_payload(227e3), 11.1, grade_percent_to_rad(-10.0))
    assert r["margin"] == float(v.margin) and r["verdict"] == v.case()["class"]
    assert len(r["eigenvalues"]) == 5
    assert r["choices"]["grade_to_angle"].startswith("beta = atan")


def test_point_override_changes_the_answer(capsys):
    base = ["point", "--speed-kmh", "40", "--grade-percent", "-10", "--payload-t", "227", "--json"]
    main(base)
    light = json.loads(capsys.readouterr().out)
    main(base + ["--set", "tyre_damping_rear_n_s_per_m=55000", "--set", "tyre_damping_front_n_s_per_m=55000"])
    heavy = json.loads(capsys.readouterr().out)
    assert heavy["zeta_min"] > light["zeta_min"]


def test_infeasible_point_says_why(capsys):
    main(["point", "--speed-kmh", "50", "--grade-percent", "16", "--payload-t", "227"])
    out = capsys.readouterr().out
    assert "INFEASIBLE  (power limit)" in out and "power FAIL" in out


@pytest.mark.parametrize("args,needle", [
    (["--speed-kmh", "fast", "--grade-percent", "1", "--payload-t", "0"], "'fast' is not a number"),
    (["--speed-kmh", "nan", "--grade-percent", "1", "--payload-t", "0"], "'nan' is not finite"),
    (["--grade-percent", "1", "--payload-t", "0"], "one of the arguments --speed-kmh --speed-mps is required"),
    (["--speed-kmh", "30", "--grade-percent", "1", "--payload-t", "900"], "payload 900 t is out of range"),
    (["--speed-kmh", "30", "--grade-percent", "1", "--payload-t", "0", "--set", "tyres_rear=0"],
     "truck.tyres_rear = 0 is out of range"),
    (["--speed-kmh", "30", "--grade-percent", "1", "--payload-t", "0", "--set", "truck.mass_full_kg=1000"],
     "with override(s) truck.mass_full_kg: truck.mass_full_kg = 1000 is out of range"),  # the --set, not the file
    (["--speed-kmh", "30", "--grade-percent", "1", "--payload-t", "0", "--config", "/nonexistent.yaml"],
     "cannot read params file"),
])
def test_bad_arguments_one_line_exit_2(args, needle):
    out = run("point", *args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_help_teaches():
    out = run("point", "--help")
    assert out.returncode == 0 and "--speed-kmh" in out.stdout and "Example" in out.stdout
