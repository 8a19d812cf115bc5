"""Bad command-line input never crashes, hangs or gives a silent wrong answer.

Every case runs the real CLI (``python -m hop_monitor.cli``) in a subprocess with a timeout, so a
hang fails the test (its whole process group is stopped: no node is left running). The rule: one
line naming the problem on stderr, exit code 2, no traceback.
"""

from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

HANG_S = 20.0  # any of these must answer in a couple of seconds; a hang fails at this timeout
REPO = Path(__file__).resolve().parents[1]

# a small grid: 2 chunks per scenario, 32 cases each
TINY = {
    "zeta_sm": 0.05,
    "parameters": {
        "tyre_stiffness_front_n_per_m": 4.0e6, "tyre_stiffness_rear_n_per_m": 4.0e6,
        "tyre_damping_front_n_s_per_m": {"min": 5000.0, "max": 17500.0, "count": 2},
        "tyre_damping_rear_n_s_per_m": {"min": 5000.0, "max": 17500.0, "count": 2},
        "rolling_resistance": 0.03, "grade_percent": -10.0, "h_m": {"min": 4.2, "max": 5.9, "count": 2},
        "speed_kmh": {"min": 32.0, "max": 56.0, "count": 2},
    },
    "scenarios": {
        "empty": {"payload_t": 0.0, "iyy_kg_m2": {"min": 1.1e6, "max": 1.7e6, "count": 2}, "a_m": 3.0},
        "full": {"payload_t": 227.0, "iyy_kg_m2": {"min": 3.5e6, "max": 5.0e6, "count": 2}, "a_m": 3.8},
    },
}


@dataclass
class Run:
    returncode: int
    stdout: str
    stderr: str
    wall_s: float


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGINT to the whole session (the CLI and any node it spawned), SIGKILL if that is not enough."""
    for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait)
            break
        except subprocess.TimeoutExpired:
            continue
    proc.communicate()


def cli(*args: str, cwd: Path, timeout: float = HANG_S, stdout=subprocess.PIPE) -> Run:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "MPLBACKEND": "Agg"}
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", *args], stdout=stdout, stderr=subprocess.PIPE,
                            text=True, cwd=cwd, env=env, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _stop_group(proc)
        pytest.fail(f"hop-monitor {' '.join(args)}: still running after {timeout:g} s (hangs)")
    return Run(proc.returncode, out or "", err, time.monotonic() - t0)


def refused(r: Run, *needles: str) -> str:
    """Exit 2, exactly one stderr line (naming the problem: every needle in it), no traceback."""
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    assert len(lines) == 1 and "error:" in lines[0], r.stderr[-2000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A scratch directory with a regular file, a tiny grid, a small good bag and some broken bags."""
    from hop_monitor.bags import write_synth

    d = tmp_path_factory.mktemp("bad_input")
    (d / "afile").write_text("not a directory\n")
    (d / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    write_synth(d / "good", "haul_cycle", duration_s=3.0)
    mcap = next((d / "good").glob("*.mcap"))
    (d / "lone").mkdir()
    (d / "lone" / mcap.name).write_bytes(mcap.read_bytes())
    return d


def _grid(work: Path, name: str, mutate) -> Path:
    doc = copy.deepcopy(TINY)
    mutate(doc)
    p = work / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


# ---------------------------------------------------------------- --out that cannot be written
@pytest.mark.parametrize("command", ["sweep", "replay", "synth", "record"])
@pytest.mark.parametrize("where", ["file", "under a file", "/proc"])
def test_unwritable_out_is_one_line(work, command, where):
    if where == "file" and command in ("synth", "record"):
        pytest.skip("an existing --out bag is 'already exists (use --overwrite)' (test_bags)")
    out = {"file": "afile", "under a file": "afile/sub", "/proc": f"/proc/hop_monitor_test_{os.getpid()}/sub"}[where]
    args = {"sweep": ["sweep", "--grid", "tiny.yaml", "--no-progress"],
            "replay": ["replay", "good", "--no-progress", "--no-plot", "--no-bag"],
            "synth": ["synth", "haul_cycle", "--duration", "2"],
            "record": ["record", "--duration", "0.5"]}[command]
    line = refused(cli(*args, "--out", out, cwd=work))
    if where != "/proc":
        assert "afile" in line and "not a directory" in line, line
    else:
        assert "/proc/hop_monitor_test" in line, line


# ---------------------------------------------------------------- synth / record / demo arguments
@pytest.mark.parametrize("args,needle", [
    (["--rate-hz", "0"], "--rate-hz: 0 Hz is out of range"),
    (["--rate-hz", "-10"], "--rate-hz: -10 Hz is out of range"),
    (["--duration", "0"], "--duration: 0 s is out of range"),
    (["--duration", "-1"], "--duration: -1 s is out of range"),
    (["--seed", "-1"], "--seed: -1 is out of range"),
    (["--duration", "86400", "--rate-hz", "100"], "8,640,000 samples per topic"),
])
def test_synth_refuses_nonsense(work, tmp_path, args, needle):
    refused(cli("synth", "haul_cycle", "--out", str(tmp_path / "never"), *args, cwd=work), needle)
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("args,needle", [
    (["record", "--out", "NEVER", "--duration", "-1"], "--duration: -1 s is out of range"),
    (["record", "--out", "NEVER", "--duration", "0"], "--duration: 0 s is out of range"),
    (["record", "--out", "NEVER", "--scenario", "haul_cycle", "--speedup", "0"], "--speedup: 0 is out of range"),
    (["record", "--out", "NEVER", "--scenario", "haul_cycle", "--speedup", "-2"], "--speedup: -2 is out of range"),
    (["demo", "--speedup", "0"], "--speedup: 0 is out of range"),
    (["demo", "--speedup", "-1"], "--speedup: -1 is out of range"),
    (["demo", "--duration", "-5"], "--duration: -5 s is out of range"),
])
def test_live_commands_refuse_before_starting_ros(work, tmp_path, args, needle):
    never = tmp_path / "never"
    r = cli(*[str(never) if a == "NEVER" else a for a in args], cwd=work)
    refused(r, needle)
    assert not never.exists() and "[INFO]" not in r.stderr  # refused before any node started


def test_run_demo_refuses_a_frozen_clock(work):
    """The library entry point too (sim time at 0x never reaches the end of the cycle)."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.Popen([sys.executable, "-c", "from hop_monitor.ros.demo import run_demo; run_demo(speedup=0.0)"],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=work,
                            start_new_session=True)
    try:
        _, err = proc.communicate(timeout=HANG_S)
    except subprocess.TimeoutExpired:
        _stop_group(proc)
        pytest.fail("run_demo(speedup=0) hangs")
    assert proc.returncode != 0 and "HopMonitorError" in err and "speedup 0.0 must be" in err, err[-1500:]


# ---------------------------------------------------------------- point
@pytest.mark.parametrize("args,needle", [
    (["--speed-kmh", "-5"], "--speed-kmh: -5 km/h is out of range: allowed [0, 216] km/h"),
    (["--speed-kmh", "300"], "--speed-kmh: 300 km/h is out of range"),
    (["--speed-mps", "-0.5"], "--speed-mps: -0.5 m/s is out of range: allowed [0, 60] m/s"),
    (["--speed-mps", "61"], "--speed-mps: 61 m/s is out of range"),
    (["--speed-kmh", "30", "--grade-percent", "150"], "--grade-percent: 150 % is out of range: allowed [-100, 100] %"),
    (["--speed-kmh", "30", "--grade-percent", "-101"], "--grade-percent: -101 % is out of range"),
    (["--speed-kmh", "30", "--accel-mps2", "50"], "--accel-mps2: 50 m/s^2 is out of range: allowed [-10, 10] m/s^2"),
    (["--speed-kmh", "30", "--accel-mps2", "-11"], "--accel-mps2: -11 m/s^2 is out of range"),
    (["--speed-kmh", "30", "--payload-t", "-1"], "-1 t is out of range"),
    (["--speed-kmh", "30", "--payload-t", "341"], "payload 341 t is out of range: allowed [0, 340.5] t"),
])
def test_point_refuses_unphysical_inputs(work, args, needle):
    base = {"--grade-percent": "0", "--payload-t": "100"}
    for k, v in base.items():
        if k not in args:
            args = [*args, k, v]
    refused(cli("point", *args, cwd=work), needle)


def _strict_json(text: str):
    def no_constant(name: str):
        raise ValueError(f"bare {name} in JSON")
    return json.loads(text, parse_constant=no_constant)


@pytest.mark.parametrize("point,verdict", [
    (["--speed-kmh", "50", "--grade-percent", "16", "--payload-t", "227"], "INFEASIBLE"),
    (["--speed-kmh", "0", "--grade-percent", "0", "--payload-t", "0"], "INFEASIBLE"),
    (["--speed-kmh", "40", "--grade-percent", "-10", "--payload-t", "227"], None),
])
def test_point_json_is_valid_json(work, point, verdict):
    r = cli("point", *point, "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    doc = _strict_json(r.stdout)
    if verdict == "INFEASIBLE":
        assert doc["verdict"] == "INFEASIBLE" and doc["margin"] is None and doc["zeta_min"] is None
    else:
        assert isinstance(doc["margin"], float) and len(doc["eigenvalues"]) == 5


@pytest.mark.parametrize("fmt", [[], ["--json"]])
def test_closed_stdout_pipe_exits_quietly(work, fmt):
    """``hop-monitor point ... | head -c 10``: the reader is gone before we write."""
    rd, wr = os.pipe()
    os.close(rd)
    try:
        r = cli("point", "--speed-kmh", "30", "--grade-percent", "0", "--payload-t", "0", *fmt, cwd=work, stdout=wr)
    finally:
        os.close(wr)
    assert r.stderr == "" and r.returncode == 141, (r.returncode, r.stderr[-2000:])


# ---------------------------------------------------------------- sweep
def test_sweep_scheduler_garbage(work):
    refused(cli("sweep", "--grid", "tiny.yaml", "--out", "sw", "--scheduler", "garbage", "--no-progress", cwd=work),
            "'garbage' is not a Dask scheduler address")


def test_sweep_unreachable_scheduler_fails_fast(work):
    """Nothing listens on port 9: the default connect timeout (5 s) ends it, not distributed's 20-30 s."""
    pytest.importorskip("distributed")
    r = cli("sweep", "--grid", "tiny.yaml", "--out", "sw", "--scheduler", "tcp://127.0.0.1:9", "--no-progress",
            cwd=work)
    refused(r, "cannot connect to the Dask scheduler at 'tcp://127.0.0.1:9' within 5 s")
    assert r.wall_s < 12, r.wall_s


def test_sweep_scheduler_timeout_option(work):
    pytest.importorskip("distributed")
    r = cli("sweep", "--grid", "tiny.yaml", "--out", "sw", "--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout",
            "0.5", "--no-progress", cwd=work)
    refused(r, "within 0.5 s")
    assert r.wall_s < 8, r.wall_s


@pytest.mark.parametrize("args,needle", [
    (["--cross-check", "0"], "--cross-check: 0 is out of range: allowed >= 1"),
    (["--workers", "100000"], "--workers: 100000 is out of range: allowed [1, 256]"),
    (["--workers", "257"], "--workers: 257 is out of range"),
])
def test_sweep_refuses_bad_numbers(work, args, needle):
    refused(cli("sweep", "--grid", "tiny.yaml", "--out", "sw_bad", "--no-progress", *args, cwd=work), needle)


def test_sweep_caps_workers_to_cores_and_chunks(work):
    r = cli("sweep", "--grid", "tiny.yaml", "--out", "sw_cap", "--workers", "8", "--no-progress", cwd=work,
            timeout=120)
    assert r.returncode == 0, r.stderr
    used = json.loads((work / "sw_cap" / "counts.json").read_text())["workers"]
    assert 1 <= used <= min(os.cpu_count() or 1, 4)  # 4 chunks in all
    assert f"note: --workers 8: using {used}" in r.stderr and "Traceback" not in r.stderr
    # honest figures: the classification time and the whole command's time, both printed
    assert "Classification wall time" in r.stdout and "Whole command" in r.stdout


@pytest.mark.parametrize("name,mutate,needles", [
    ("huge", lambda d: d["parameters"].update(grade_percent={"min": -16.0, "max": 16.0, "count": 1_000_000_000}),
     ["scenario 'empty' has 32,000,000,000 cases", "beyond the limit of 10,000,000,000 cases"]),
    ("heavy", lambda d: d["scenarios"]["full"].update(payload_t=400.0),
     ["scenario 'full' payload_t = 400 t is out of range: allowed [0, 340.5] t"]),
    ("negative_payload", lambda d: d["scenarios"]["empty"].update(payload_t=-5.0),
     ["scenario 'empty' payload_t = -5 t is out of range"]),
    ("negative_speed", lambda d: d["parameters"].update(speed_kmh={"min": -20.0, "max": 56.0, "count": 2}),
     ["speed_kmh = -20 to 56 km/h is out of range"]),
    ("standstill", lambda d: d["parameters"].update(speed_kmh=0.0), ["speed_kmh = 0 km/h is out of range"]),
    ("text_payload", lambda d: d["scenarios"]["full"].update(payload_t="full"), ["payload_t = 'full' must be a number"]),
    ("steep", lambda d: d["parameters"].update(grade_percent=250.0), ["grade_percent = 250 % is out of range"]),
    ("cg_behind_rear_axle", lambda d: d["scenarios"]["full"].update(a_m=7.0), ["a_m up to 7 m is out of range"]),
])
def test_sweep_refuses_bad_grids(work, name, mutate, needles):
    grid = _grid(work, name, mutate)
    refused(cli("sweep", "--grid", str(grid), "--out", f"sw_{name}", "--no-progress", cwd=work), str(grid), *needles)
    assert not (work / f"sw_{name}" / "counts.json").exists()


# ---------------------------------------------------------------- bags
def test_corrupt_metadata_yaml(work, tmp_path):
    import shutil
    bad = tmp_path / "corrupt"
    shutil.copytree(work / "good", bad)
    for text, detail in (("rosbag2_bagfile_information: [\n", "not valid YAML"),
                         ("rosbag2_bagfile_information:\n  version: 9\n", "has no storage_identifier"),
                         ("", "the file is empty"), ("hello\n", "no 'rosbag2_bagfile_information' mapping")):
        (bad / "metadata.yaml").write_text(text)
        refused(cli("replay", str(bad), "--out", str(tmp_path / "o"), "--no-progress", cwd=work),
                str(bad), "metadata.yaml is not valid rosbag2 metadata", detail)


def test_directory_with_only_an_mcap(work):
    refused(cli("replay", "lone", "--out", "o_lone", "--no-progress", cwd=work),
            "lone: cannot open bag: no metadata.yaml, only ", ".mcap")


@pytest.mark.parametrize("command", ["replay", "play"])
def test_mcap_file_instead_of_its_bag_directory(work, command):
    mcap = next((work / "good").glob("*.mcap"))
    extra = ["--out", "o_file", "--no-progress"] if command == "replay" else []
    refused(cli(command, str(mcap), *extra, cwd=work), f"{mcap} is an MCAP file: pass its bag directory {work / 'good'}")
    lone = next((work / "lone").glob("*.mcap"))
    refused(cli(command, str(lone), *extra, cwd=work), f"{lone} is an MCAP file, not a rosbag2 bag directory")


@pytest.mark.parametrize("out", ["good", "good/outputs"])
def test_replay_refuses_to_write_into_the_bag_it_replays(work, out):
    before = sorted(p.name for p in (work / "good").iterdir())
    refused(cli("replay", "good", "--out", out, "--no-progress", cwd=work), "would write into", "good")
    assert sorted(p.name for p in (work / "good").iterdir()) == before


def test_demo_forever_and_duration_exclude_each_other(work):
    refused(cli("demo", "--forever", "--duration", "5", cwd=work), "--forever and --duration")


def test_record_duration_beyond_a_week_is_refused(work):
    refused(cli("record", "--out", "r_long", "--duration", "1e300", cwd=work), "--duration", "604800")
