"""Every invalid params YAML class, through every entry point: one line naming file and problem, exit 2."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hop_monitor.model.params import default_config_path

REF = default_config_path().read_text()
BAG = Path(__file__).resolve().parents[1] / "bags" / "synth" / "steep_loaded_descent"

CASES = {
    "missing field": (REF.replace("      wheelbase_m: 5.9\n", ""), "missing required parameter 'truck.wheelbase_m'"),
    "wrong type": (REF.replace("tyres_rear: 4", "tyres_rear: four"), "truck.tyres_rear = 'four' has the wrong type"),
    "out of range": (REF.replace("rolling_resistance: 0.03", "rolling_resistance: 0.9"),
                     "truck.rolling_resistance = 0.9 is out of range: allowed [0, 0.5]"),
    "unknown key": (REF.replace("      wheelbase_m: 5.9\n", "      wheelbase_m: 5.9\n      wheel_base: 6.0\n"),
                    "unknown parameter 'truck.wheel_base'"),
    "not YAML": ("hop_monitor:\n  ros__parameters: [\n", "not valid YAML"),
}
COMMANDS = {
    "point": lambda f: ["-m", "hop_monitor.cli", "point", "--speed-kmh", "30", "--grade-percent", "0",
                        "--payload-t", "0", "--config", f],
    "replay": lambda f: ["-m", "hop_monitor.cli", "replay", str(BAG), "--config", f, "--no-progress", "--out",
                         str(Path(f).parent / "out")],
    "sweep": lambda f: ["-m", "hop_monitor.cli", "sweep", "--config", f, "--no-progress", "--out",
                        str(Path(f).parent / "sw")],
    "node": lambda f: ["-m", "hop_monitor.ros.node", "--ros-args", "--params-file", f],
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("case", list(CASES))
def test_bad_params_file(tmp_path, command, case):
    text, needle = CASES[case]
    f = tmp_path / "truck.yaml"
    f.write_text(text)
    out = subprocess.run([sys.executable, *COMMANDS[command](str(f))], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ))
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1 and needle in lines[0] and str(f) in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_debug_shows_the_traceback(tmp_path):
    f = tmp_path / "truck.yaml"
    f.write_text(CASES["out of range"][0])
    out = subprocess.run([sys.executable, "-m", "hop_monitor.cli", "--debug", "point", "--speed-kmh", "30",
                          "--grade-percent", "0", "--payload-t", "0", "--config", str(f)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "Traceback" in out.stderr and "ConfigError" in out.stderr
