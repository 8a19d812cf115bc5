"""No lost data, no false "complete": --overwrite deletes only our own bags; record survives Ctrl-C/SIGTERM
with a finished bag; an interrupted or failed replay/sweep leaves no complete-looking outputs.

Everything runs the real command in a subprocess (interrupts are real signals, failures come from real
inputs in the output directory).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import Reader

from hop_monitor.bags import TYPESTORE, open_writer, write_synth

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / "bags"
REPLAY_OUTPUTS = ("summary.json", "timeline.csv", "report.png", "results_bag")
REPORT_FILES = ("counts.json", "table.txt", "unstable_cases.csv", "histograms_unstable.png",
                "histograms_potentially_unstable.png", "root_locus.png")


def cli(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "hop_monitor.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=dict(os.environ))


def one_line_error(run, *needles):
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def tree(path: Path) -> dict[str, bytes | None]:
    """Every entry under ``path`` (relative name -> file bytes, None for directories)."""
    return {str(p.relative_to(path)): (None if p.is_dir() else p.read_bytes()) for p in sorted(path.rglob("*"))}


def user_dir(path: Path) -> Path:
    """A directory of someone's own files: nothing hop-monitor may delete."""
    path.mkdir(parents=True)
    (path / "notes.txt").write_text("field notes, truck 7\n")
    (path / "sub").mkdir()
    (path / "sub" / "data.csv").write_text("t,speed\n0,1\n")
    return path


# ---------------------------------------------------------------- 5. --overwrite deletes only our bags
def test_synth_overwrite_refuses_the_current_directory(tmp_path):
    """`synth --out . --overwrite` used to empty the directory, then crash."""
    d = user_dir(tmp_path / "work")
    before = tree(d)
    run = cli("synth", "haul_cycle", "--out", ".", "--overwrite", "--duration", "5", cwd=d)
    one_line_error(run, "refusing to overwrite", "not a rosbag2 bag")
    assert tree(d) == before


def test_synth_overwrite_refuses_anything_that_is_not_our_bag(tmp_path):
    foreign = tmp_path / "foreign"  # a rosbag2 bag some other tool wrote (no hop-monitor marker)
    with open_writer(foreign, "mcap") as w:
        c = w.add_connection("/camera/info", "std_msgs/msg/String", typestore=TYPESTORE)
        w.write(c, 1, TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
    ours_plus = tmp_path / "ours_plus"  # our bag, but someone put a file of theirs into it
    write_synth(ours_plus, "unstable", duration_s=5)
    (ours_plus / "README.txt").write_text("keep me\n")
    plain_file = tmp_path / "file.mcap"
    plain_file.write_bytes(b"not a directory")
    link = tmp_path / "link"
    link.symlink_to(user_dir(tmp_path / "target"), target_is_directory=True)
    for target, why in ((user_dir(tmp_path / "dir"), "not a rosbag2 bag"), (foreign, "did not write"),
                        (ours_plus, "not part of the bag"), (plain_file, "not a directory"),
                        (link, "symbolic link")):
        before = tree(tmp_path)
        run = cli("synth", "haul_cycle", "--out", str(target), "--overwrite", "--duration", "5")
        one_line_error(run, str(target), "refusing to overwrite", why)
        assert tree(tmp_path) == before, target


def test_synth_overwrite_replaces_bags_it_wrote(tmp_path):
    bag = tmp_path / "bag"
    assert cli("synth", "haul_cycle", "--out", str(bag), "--duration", "5").returncode == 0
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["hop_monitor.written_by"] == "hop-monitor synth haul_cycle"
    run = cli("synth", "unstable", "--out", str(bag), "--overwrite", "--duration", "5", "--storage", "sqlite3")
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in bag.iterdir()) == ["bag.db3", "metadata.yaml"]
    # the shipped bags predate the marker: bags/make_bags.sh still regenerates them in place
    legacy = tmp_path / "legacy"
    shutil.copytree(BAGS / "synth" / "unstable", legacy)
    run = cli("synth", "unstable", "--out", str(legacy), "--overwrite", "--duration", "5")
    assert run.returncode == 0, run.stderr
    # without --overwrite: refused, as before
    one_line_error(cli("synth", "unstable", "--out", str(bag), "--duration", "5"), str(bag), "already exists")


def test_record_overwrite_refuses_anything_that_is_not_our_bag(tmp_path):
    d = user_dir(tmp_path / "dir")
    before = tree(d)
    run = cli("record", "--out", str(d), "--overwrite", "--duration", "1", timeout=120)
    one_line_error(run, str(d), "refusing to overwrite", "not a rosbag2 bag")
    assert tree(d) == before


def test_replay_refuses_a_results_bag_it_did_not_write(tmp_path):
    out = tmp_path / "out"
    bag_dir = user_dir(out / "results_bag")
    before = tree(out)
    run = cli("replay", str(BAGS / "synth/steep_loaded_descent"), "--out", str(out), "--no-progress", "--no-plot")
    one_line_error(run, str(bag_dir), "refusing to replace it")
    assert tree(out) == before  # nothing deleted, nothing written (no summary.json)


# ---------------------------------------------------------------- 6. record stopped by a signal
def _decode_with_mcap(mcap_file: Path) -> dict[str, list]:
    """Every message of an MCAP file through the independent mcap + mcap-ros2-support readers."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    got: dict[str, list] = {}
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()  # needs the footer and summary section: a finished file
        assert summary is not None and summary.statistics is not None
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            got.setdefault(channel.topic, []).append(decoded)
        assert sum(summary.statistics.channel_message_counts.values()) == sum(map(len, got.values()))
    return got


def _read_with_rosbags(bag: Path) -> dict[str, list]:
    r = Reader(bag)
    r.open()
    try:
        got: dict[str, list] = {}
        for c, _, raw in r.messages():
            got.setdefault(c.topic, []).append(TYPESTORE.deserialize_cdr(raw, c.msgtype))
        assert r.message_count == sum(map(len, got.values()))
        return got
    finally:
        r.close()


def _storage_file(bag: Path) -> Path:
    files = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["relative_file_paths"]
    assert len(files) == 1 and files[0].endswith(".mcap"), files
    return bag / files[0]


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_record_stopped_by_a_signal_writes_a_complete_bag(tmp_path, sig):
    """`record` without --duration's end is stopped by Ctrl-C (or SIGTERM): it must close the bag as
    `ros2 bag record` does (metadata.yaml, MCAP footer), say what it recorded and exit 0."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, String

    bag = tmp_path / "rec"
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", "record", "--out", str(bag), "--duration", "600"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_publisher", context=ctx)
    values = [i + 0.25 for i in range(200)]
    try:
        margin = node.create_publisher(Float64, "/hop_monitor/margin",
                                       QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        verdict = node.create_publisher(String, "/hop_monitor/verdict",
                                        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 60
        while margin.get_subscription_count() == 0 or verdict.get_subscription_count() == 0:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the recorder did not subscribe"
            ex.spin_once(timeout_sec=0.05)
        time.sleep(1.0)  # discovery is two-sided: let the recorder match the publishers too
        verdict.publish(String(data="STABLE"))
        for v in values:
            margin.publish(Float64(data=v))
            time.sleep(0.005)
        time.sleep(1.0)
        assert proc.poll() is None
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert f"stopped by {sig.name}" in out and "recorded 201 messages" in out, out
    assert "/hop_monitor/margin 200" in out and "/hop_monitor/verdict 1" in out, out
    for got in (_read_with_rosbags(bag), _decode_with_mcap(_storage_file(bag))):
        assert [m.data for m in got["/hop_monitor/margin"]] == values
        assert [m.data for m in got["/hop_monitor/verdict"]] == ["STABLE"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 201
    # a bag it wrote is one --overwrite may replace
    run = cli("record", "--out", str(bag), "--overwrite", "--duration", "0.5", timeout=120)
    assert run.returncode == 0, run.stderr


@pytest.mark.ros
@pytest.mark.slow
def test_record_scenario_stopped_by_ctrl_c_writes_a_complete_bag(tmp_path):
    """`record --scenario`: Ctrl-C (SIGINT to the process group, as a terminal sends it: the node gets it
    too) mid-run leaves a finished bag of the live node's inputs and outputs."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from hop_monitor.monitor import output_channel
    from hop_monitor.ros.qos import qos_profile
    OUTPUT_QOS = qos_profile(output_channel("margin").qos)

    bag = tmp_path / "live"
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", "record", "--out", str(bag), "--scenario",
                             "haul_cycle", "--speedup", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ), start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_listener", context=ctx)
    seen: list[float] = []
    node.create_subscription(Float64, "/hop_monitor/margin", lambda m: seen.append(m.data), OUTPUT_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 90
        while len(seen) < 100:  # the live node is running and being recorded
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the live node published nothing"
            ex.spin_once(timeout_sec=0.05)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped by SIGINT" in out, (out, err)
    for got in (_read_with_rosbags(bag), _decode_with_mcap(_storage_file(bag))):
        # about what the test saw before Ctrl-C (100 margins at 20 Hz; inputs at 10 Hz of sim time)
        assert len(got["/hop_monitor/margin"]) >= 80 and len(got["/speed"]) >= 40, {k: len(v) for k, v in got.items()}
        assert all(isinstance(m.data, float) for m in got["/speed"])


# ---------------------------------------------------------------- 7. interrupted replay / sweep
class _Stderr:
    """Collects a subprocess's stderr in a thread (progress bars write without newlines)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.text = ""
        self._t = threading.Thread(target=self._run, args=(proc,), daemon=True)
        self._t.start()

    def _run(self, proc) -> None:
        while chunk := os.read(proc.stderr.fileno(), 4096):
            self.text += chunk.decode(errors="replace")

    def wait_for(self, needle: str, proc: subprocess.Popen, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while needle not in self.text:
            assert proc.poll() is None, f"exited before {needle!r}: {self.text[-2000:]}"
            assert time.monotonic() < deadline, f"no {needle!r} in {self.text[-2000:]}"
            time.sleep(0.02)

    def join(self) -> str:
        self._t.join(timeout=10)
        return self.text


def _interrupted_line(err: str) -> str:
    assert "Traceback" not in err, err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert "interrupted:" in last, err[-2000:]
    return last


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_interrupted_replay_leaves_no_complete_looking_outputs(tmp_path, sig, code):
    long_bag = tmp_path / "long"
    write_synth(long_bag, "haul_cycle", duration_s=1800, imu=False)
    out = tmp_path / "out"
    first = cli("replay", str(BAGS / "synth/steep_loaded_descent"), "--out", str(out), "--no-progress")
    assert first.returncode == 0, first.stderr
    # an earlier run's complete set (the steep descent has /imu: its observed modes too)
    assert {p.name for p in out.iterdir()} == set(REPLAY_OUTPUTS) | {"observed_modes.csv"}
    (out / "mine.txt").write_text("not an output of hop-monitor\n")
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", "replay", str(long_bag), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ),
                            start_new_session=True)
    err = _Stderr(proc)
    try:
        err.wait_for("timeline.csv:", proc, timeout=120)  # writing its outputs (the timeline first)
        time.sleep(0.3)
        os.killpg(proc.pid, sig)  # Ctrl-C, or a service manager's SIGTERM
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # neither this run's partial outputs nor the earlier run's (they were stale) remain; the user's file does
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]
    assert proc.returncode == code
    assert "no replay outputs" in _interrupted_line(err.join())


@pytest.mark.ros
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_interrupted_play_says_so_and_exits_130_or_143(sig, code):
    """`play` stopped by Ctrl-C or SIGTERM, as the README says of every offline command: one line, 130 or
    143 (it used to stop silently with 0 on Ctrl-C, and with no line on SIGTERM)."""
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", "play", str(BAGS / "synth/haul_cycle"),
                             "--rate", "1", "--no-clock", "--wait", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=dict(os.environ), start_new_session=True)
    err = _Stderr(proc)
    try:
        first = proc.stdout.readline()  # "playing ..." at once (--wait 0: no subscriber to wait for)
        assert b"playing" in first, (first, err.join()[-2000:])
        time.sleep(0.5)
        os.killpg(proc.pid, sig)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err.join()[-2000:]
    assert "hop-monitor play: interrupted" in _interrupted_line(err.join())


def test_failing_replay_leaves_no_complete_looking_outputs(tmp_path):
    """A real failure while writing outputs (report.png cannot be written: a directory holds its name)
    used to leave summary.json and timeline.csv, which look like a finished replay."""
    out = tmp_path / "out"
    (out / "report.png").mkdir(parents=True)
    run = cli("replay", str(BAGS / "synth/steep_loaded_descent"), "--out", str(out), "--no-progress")
    one_line_error(run, "report.png")
    assert sorted(p.name for p in out.iterdir()) == ["report.png"]  # and it is still the directory it was
    assert not any((out / "report.png").iterdir())


def _grid(tmp_path: Path, speeds: int) -> Path:
    g = yaml.safe_load((REPO / "config" / "physical_grid.yaml").read_text())  # the percent / km/h axes
    g["parameters"]["speed_kmh"]["count"] = speeds
    p = tmp_path / f"grid_{speeds}.yaml"
    p.write_text(yaml.safe_dump(g))
    return p


def _small_grid(tmp_path: Path) -> Path:
    g = yaml.safe_load((REPO / "config" / "physical_grid.yaml").read_text())  # the percent / km/h axes
    for k in ("tyre_stiffness_front_n_per_m", "tyre_stiffness_rear_n_per_m", "tyre_damping_front_n_s_per_m",
              "tyre_damping_rear_n_s_per_m", "rolling_resistance", "h_m"):
        g["parameters"][k]["count"] = 2
    g["parameters"]["grade_percent"]["count"] = 3
    g["parameters"]["speed_kmh"]["count"] = 2
    p = tmp_path / "grid_small.yaml"
    p.write_text(yaml.safe_dump(g))
    return p


@pytest.mark.slow
def test_interrupted_sweep_leaves_no_report_and_resume_finishes(tmp_path):
    out = tmp_path / "study"
    first = cli("sweep", "--grid", str(_small_grid(tmp_path)), "--out", str(out), "--workers", "1", "--no-progress")
    assert first.returncode == 0, first.stderr
    assert all((out / f).is_file() for f in REPORT_FILES)  # an earlier, complete report
    big = _grid(tmp_path, 30)  # 17 x 30 chunks of 390,625 cases: some seconds on 2 workers
    args = ["sweep", "--grid", str(big), "--scenario", "full", "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen([sys.executable, "-m", "hop_monitor.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=dict(os.environ), start_new_session=True)
    err = _Stderr(proc)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "chunks").glob("full_*.json"))) < 20:
            assert proc.poll() is None, err.join()[-2000:]
            assert time.monotonic() < deadline
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the workers get it too
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert not any((out / f).exists() for f in REPORT_FILES), sorted(p.name for p in out.iterdir())
    assert sorted(p.name for p in out.iterdir()) == ["chunks"]
    assert proc.returncode == 130
    line = _interrupted_line(err.join())  # one line, and no worker tracebacks
    assert "--resume" in line
    kept = len(list((out / "chunks").glob("full_*.json")))
    assert 20 <= kept < 17 * 30
    again = cli(*args, "--resume", "--no-progress")
    assert again.returncode == 0, again.stderr
    doc = json.loads((out / "counts.json").read_text())
    assert doc["chunks_reused"] >= kept and doc["chunks_reused"] + doc["chunks_recomputed"] == 17 * 30
    assert sum(v for k, v in doc["scenarios"]["full"]["table"].items()
               if k in ("stable", "potentially unstable", "unstable", "infeasible (any)")) == 17 * 30 * 5 ** 8
    assert all((out / f).is_file() for f in REPORT_FILES)


def test_failing_sweep_leaves_no_report(tmp_path):
    """A report file that cannot be written (a directory holds root_locus.png's name) used to leave
    counts.json, table.txt and the histograms: a report without its root locus."""
    out = tmp_path / "study"
    (out / "root_locus.png").mkdir(parents=True)
    run = cli("sweep", "--grid", str(_small_grid(tmp_path)), "--out", str(out), "--workers", "1", "--no-progress")
    one_line_error(run, "root_locus.png")
    assert not any((out / f).is_file() for f in REPORT_FILES), sorted(p.name for p in out.iterdir())


def test_damaged_resume_chunk_is_computed_again(tmp_path):
    """A chunk file that does not parse (or holds another chunk) is recomputed on --resume, not trusted."""
    grid = _small_grid(tmp_path)
    out = tmp_path / "study"
    args = ["sweep", "--grid", str(grid), "--out", str(out), "--workers", "1", "--no-progress"]
    assert cli(*args).returncode == 0
    want = json.loads((out / "counts.json").read_text())["scenarios"]
    chunks = sorted((out / "chunks").glob("full_*.json"))
    chunks[0].write_text('{"chunk": [0, ')  # truncated
    shutil.copy(chunks[2], chunks[1])  # another chunk's data under this name
    run = cli(*args, "--resume")
    assert run.returncode == 0, run.stderr
    doc = json.loads((out / "counts.json").read_text())
    assert doc["chunks_recomputed"] == 2 and doc["scenarios"] == want
