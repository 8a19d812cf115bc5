"""rosbag2 bags with rosbags (no ROS imports): synthetic telemetry, offline replay, results bags.

``replay`` feeds a bag through the very ``Monitor`` the node runs, in message-time order,
ticking at ``monitor.rate_hz`` of message time, so offline and live verdicts agree.
"""

from __future__ import annotations

import csv
import gc
import json
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ..errors import BagError, ConfigError
from ..monitor.estimator import BACKENDS
from ..staging import clear_stage
from ..monitor.pipeline import (INPUTS, MODE_FIELDS, CycleResult, DiagnosticsThrottle, Monitor, MonitorSettings,
                      diagnostic_statuses, grade_to_rad, payload_to_kg, reading_to_si)
from ..model.operating_point import grade_percent_to_rad
from .scenarios import SCENARIOS, generate
from ..model.stability import StabilityClass
from ..model.truck import TruckDescription, load_truck

__all__ = ["TYPESTORE", "INPUT_MSGTYPES", "OUTPUT_TOPICS", "write_synth", "read_inputs", "replay", "ReplayResult",
           "write_replay_outputs", "open_writer", "InputMessages", "sensor_qos", "reliable_qos", "latched_qos", "BAG_EPOCH_NS"]

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
INPUT_MSGTYPES = {"float64": "std_msgs/msg/Float64", "odometry": "nav_msgs/msg/Odometry",
                  "twist_stamped": "geometry_msgs/msg/TwistStamped"}
BAG_EPOCH_NS = 1_767_225_600 * 10**9  # synthetic bags start at 2026-01-01T00:00:00Z
_T0 = QosTime(0, 0)
_INF = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE (rmw/time.h): INT64_MAX ns as sec + nsec


def _qos(reliability: QosReliability, durability: QosDurability, depth: int) -> Qos:
    """A publisher's offered QoS as Jazzy's ``ros2 bag record`` stores it: what graph discovery reports
    (rmw_get_publishers_info_by_topic), i.e. history ``unknown`` and depth 0 (discovery does not carry
    them: ``depth`` is the node's queue, documentation only), infinite durations, automatic liveliness."""
    del depth
    return Qos(QosHistory.UNKNOWN, 0, reliability, durability, _INF, _INF, QosLiveliness.AUTOMATIC, _INF, False)


def sensor_qos() -> Qos:
    return _qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 5)


def reliable_qos() -> Qos:
    return _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10)


def latched_qos() -> Qos:
    return _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1)


# output topic -> (msgtype, qos factory)
OUTPUT_TOPICS = {
    "/hop_monitor/margin": ("std_msgs/msg/Float64", reliable_qos),
    "/hop_monitor/robust_margin": ("std_msgs/msg/Float64", reliable_qos),
    "/hop_monitor/max_safe_speed": ("std_msgs/msg/Float64", reliable_qos),
    "/hop_monitor/verdict": ("std_msgs/msg/String", latched_qos),
    "/hop_monitor/modes": ("std_msgs/msg/Float64MultiArray", reliable_qos),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", reliable_qos),
}


def _storage(fmt: str) -> StoragePlugin:
    try:
        return {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[fmt]
    except KeyError:
        raise ConfigError(f"storage '{fmt}' is not one of mcap, sqlite3") from None


def open_writer(path: Path, storage: str, compress: bool = False) -> Writer:
    """A rosbag2 writer (metadata v9) writing bags as Jazzy's ``ros2 bag record`` does (bag_format).
    ``compress``: mcap: MCAP zstd chunk compression (a plain .mcap that the mcap library, Foxglove and
    ros2 bag open; metadata compression ""/""); sqlite3: rosbag2's zstd file compression (.db3.zstd,
    metadata FILE/zstd: ros2 bag and rosbags read it, plain sqlite tools do not)."""
    from .format import JazzyWriter
    return JazzyWriter(path, _storage(storage), compress)


def _prepare_out(path: Path, overwrite: bool) -> None:
    """Make room for a new bag at ``path``: nothing there, or (``overwrite``) a bag hop-monitor wrote,
    deleted file by file (never anything outside it); anything else is refused with a one-line BagError."""
    if not (path.exists() or path.is_symlink()):
        return
    if not overwrite:
        raise BagError(f"{path}: already exists (use --overwrite)")
    why = _not_our_bag(path)
    if why:
        raise BagError(f"{path}: refusing to overwrite: {why}")
    _remove_bag(path)


# custom_data key in the metadata of every bag hop-monitor writes (value: the command)
WRITTEN_BY = "hop_monitor.written_by"


def _not_our_bag(path: Path) -> str | None:
    """None if ``path`` is a bag directory hop-monitor wrote (metadata.yaml plus exactly the storage files it
    lists, regular files only; WRITTEN_BY in custom_data, or -- bags from before the marker -- written by
    rosbags with only hop_monitor topics); otherwise why not, in a few words."""
    import os

    import yaml

    if path.is_symlink():
        return "it is a symbolic link, not a bag directory"
    if not path.is_dir():
        return "it is not a directory (a rosbag2 bag is a directory)"
    try:
        entries = sorted(os.listdir(path))
    except OSError as exc:
        return f"cannot list it ({exc.strerror or exc})"
    some = lambda names: ", ".join(sorted(names)[:3]) + (", ..." if len(names) > 3 else "")  # noqa: E731
    if "metadata.yaml" not in entries:
        return "it is not a rosbag2 bag (no metadata.yaml)" + (f"; it holds {some(entries)}" if entries else "")
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        files = list(info["relative_file_paths"])
        topics = {t["topic_metadata"]["name"] for t in info.get("topics_with_message_count") or []}
    except Exception:
        return "its metadata.yaml is not rosbag2 metadata"
    if not all(isinstance(f, str) and f == Path(f).name and f not in ("", ".", "..", "metadata.yaml") for f in files):
        return "its metadata.yaml names storage files outside the bag directory"
    extra = set(entries) - {"metadata.yaml", *files}
    if extra:
        return f"it holds files that are not part of the bag ({some(extra)})"
    for name in entries:
        if (path / name).is_symlink() or not (path / name).is_file():
            return f"{name} in it is not a regular file"
    custom = info.get("custom_data")
    if isinstance(custom, dict) and WRITTEN_BY in custom:
        return None
    if info.get("ros_distro") == "rosbags" and topics <= {f"/{k}" for k in INPUTS} | set(OUTPUT_TOPICS):
        return None  # written by hop-monitor before the marker existed
    return f"it is a bag hop-monitor did not write (no {WRITTEN_BY} in its custom_data)"


def _remove_bag(path: Path) -> None:
    """Delete a bag ``_not_our_bag`` accepted: its storage files, metadata.yaml last, then the directory."""
    import yaml

    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for name in info["relative_file_paths"]:
        (path / name).unlink(missing_ok=True)
    (path / "metadata.yaml").unlink()
    path.rmdir()


def _discard_partial(path: Path) -> None:
    """Best effort: remove the bag this very call started at ``path`` and could not finish -- only the files
    rosbags names after the bag (and metadata.yaml), then the directory if that left it empty."""
    try:
        for p in path.iterdir():
            if p.is_file() and (p.name.startswith(path.name + ".") or p.name in ("metadata.yaml", "metadata.yaml.tmp")):
                p.unlink()
        path.rmdir()
    except OSError:
        pass


# ---------------------------------------------------------------- serialization helpers
T = TYPESTORE.types
Float64, String = T["std_msgs/msg/Float64"], T["std_msgs/msg/String"]


def _f64(x: float) -> bytes:
    return TYPESTORE.serialize_cdr(Float64(data=float(x)), "std_msgs/msg/Float64")


def _time(t_ns: int):
    return T["builtin_interfaces/msg/Time"](sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9))


# ---------------------------------------------------------------- synth
def write_synth(path: str | Path, scenario: str, *, seed: int = 0, storage: str = "mcap", rate_hz: float = 10.0,
                duration_s: float | None = None, loops: int = 1, overwrite: bool = False,
                compress: bool = False) -> dict[str, Any]:
    """Write scenario telemetry: /speed (m/s), /grade (%), /payload (t), std_msgs/Float64, at ``rate_hz``."""
    path = Path(path)
    tel = generate(scenario, rate_hz=rate_hz, seed=seed, duration_s=duration_s, loops=loops)
    _prepare_out(path, overwrite)  # after the input checks: a bad argument deletes nothing
    started = False
    try:
        with open_writer(path, storage, compress) as w:
            started = True
            w.set_custom_data(WRITTEN_BY, f"hop-monitor synth {scenario}")
            conns = {k: w.add_connection(f"/{k}", "std_msgs/msg/Float64", typestore=TYPESTORE,
                                         offered_qos_profiles=[sensor_qos()]) for k in ("speed", "grade", "payload")}
            for i, t in enumerate(tel.t_s):
                stamp = BAG_EPOCH_NS + int(round(t * 1e9))
                for k, conn in conns.items():
                    if tel.sent[k][i]:
                        w.write(conn, stamp, _f64(tel.meas[k][i]))
    except BaseException as exc:  # interrupted or failed: no half-written bag left behind
        if started:
            _discard_partial(path)
        if isinstance(exc, KeyboardInterrupt):
            raise type(exc)(f"{path}: no bag written") from None  # SIGTERM stays SIGTERM
        raise
    return {"scenario": scenario, "description": SCENARIOS[scenario].description, "seed": seed,
            "storage": storage, "rate_hz": rate_hz, "duration_s": tel.duration_s,
            "truck_overrides": tel.overrides}


# ---------------------------------------------------------------- reading
@dataclass(frozen=True)
class InputMessages:
    """A bag's input messages in receive order, column by column (SI values)."""

    which: np.ndarray  # (n,) index into INPUTS
    receive_ns: np.ndarray  # (n,) int64 bag timestamps: when the recorder (or the node) got it
    stamp_s: np.ndarray  # (n,) header stamp of stamped types (s), NaN for plain Float64
    value_si: np.ndarray  # (n,) m/s, rad, kg
    connection: np.ndarray  # (n,) index into ``topics``
    topics: tuple[tuple[str, str], ...]  # (topic, msgtype) per connection
    raw: list[bytes]  # the CDR bytes as recorded

    def __len__(self) -> int:
        return int(self.which.size)


_STORAGE_SUFFIXES = (".mcap", ".db3", ".mcap.zstd", ".db3.zstd")


def _metadata_problem(meta: Path) -> str | None:
    """What is wrong with a bag's metadata.yaml at first sight (rosbags' own errors are terse), or None."""
    import yaml
    try:
        doc = yaml.safe_load(meta.read_bytes())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        return f"not valid YAML{where} ({getattr(exc, 'problem', None) or type(exc).__name__})"
    except (OSError, UnicodeDecodeError) as exc:
        return f"unreadable ({getattr(exc, 'strerror', None) or type(exc).__name__})"
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return "no 'rosbag2_bagfile_information' mapping" + ("" if doc else " (the file is empty)")
    missing = [k for k in ("version", "storage_identifier", "relative_file_paths", "topics_with_message_count")
               if k not in info]
    if missing:
        return f"rosbag2_bagfile_information has no {', '.join(missing)}"
    return None


def _open(path: Path) -> Reader:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_file():
        name = path.name.lower()
        kind = ("an MCAP file" if name.endswith((".mcap", ".mcap.zstd")) else
                "a sqlite3 bag file" if name.endswith((".db3", ".db3.zstd")) else
                "the bag's metadata file" if name == "metadata.yaml" else "a file")
        if (path.parent / "metadata.yaml").is_file():
            raise BagError(f"{path} is {kind}: pass its bag directory {path.parent}")
        raise BagError(f"{path} is {kind}, not a rosbag2 bag directory (metadata.yaml + storage files)"
                       + (": put it in a directory of its own and run ros2 bag reindex on that"
                          if kind != "a file" else ""))
    meta = path / "metadata.yaml"
    if not meta.is_file():
        files = sorted(p.name for p in path.iterdir() if p.is_file() and p.name.lower().endswith(_STORAGE_SUFFIXES))
        if files:
            raise BagError(f"{path}: cannot open bag: no metadata.yaml, only {', '.join(files[:3])}"
                           f"{' ...' if len(files) > 3 else ''} (rebuild it with: ros2 bag reindex {path})")
        raise BagError(f"{path}: cannot open bag: not a rosbag2 bag directory (no metadata.yaml)")
    problem = _metadata_problem(meta)
    if problem:
        raise BagError(f"{path}: cannot open bag: metadata.yaml is not valid rosbag2 metadata: {problem}")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several types for broken bags
        detail = str(exc).splitlines()[0] if str(exc) else "no detail"
        if "metadata" in detail.lower() or "yaml" in detail.lower():
            raise BagError(f"{path}: cannot open bag: metadata.yaml is not valid rosbag2 metadata: {detail}") from None
        raise BagError(f"{path}: cannot open bag ({type(exc).__name__}: {detail})") from None
    return reader


@contextmanager
def _gc_paused():
    """The replay allocates a few objects per message and per cycle and frees none of them until the
    end: the cyclic collector would re-scan them over and over (it doubled the replay's run time)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _float64_values(raws: list[bytes]) -> np.ndarray | None:
    """std_msgs/Float64 payloads at once: 4-byte little-endian CDR header, then the float64.
    None if any message has another layout (then each is deserialised)."""
    if not raws or set(map(len, raws)) != {12}:
        return None
    buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(-1, 12)
    if not (np.all(buf[:, 0] == 0) and np.all(buf[:, 1] == 1)):
        return None
    return buf[:, 4:].copy().view("<f8").ravel()


def _decode(raws: list[bytes], msgtype: str) -> tuple[np.ndarray, np.ndarray]:
    """(value, header stamp s or NaN) of each message of one connection."""
    if msgtype == "std_msgs/msg/Float64":
        fast = _float64_values(raws)
        if fast is not None:
            return fast, np.full(fast.size, np.nan)
    value, stamp = np.empty(len(raws)), np.full(len(raws), np.nan)
    for k, raw in enumerate(raws):
        msg = TYPESTORE.deserialize_cdr(raw, msgtype)
        if msgtype == "std_msgs/msg/Float64":
            value[k] = msg.data
            continue
        twist = msg.twist.twist if msgtype == "nav_msgs/msg/Odometry" else msg.twist
        value[k] = twist.linear.x
        st = msg.header.stamp
        if st.sec or st.nanosec:
            stamp[k] = st.sec + st.nanosec * 1e-9
    return value, stamp


def read_inputs(path: str | Path, params: Mapping[str, Any], topics: Mapping[str, str] | None = None
                ) -> tuple[InputMessages, dict[str, Any]]:
    """All input messages of a bag in bag-time order, converted to SI; raises BagError naming the problem."""
    with _gc_paused():  # half a million small tuples, none of them garbage
        return _read_inputs(Path(path), params, topics)


def _read_inputs(path: Path, params: Mapping[str, Any], topics: Mapping[str, str] | None
                 ) -> tuple[InputMessages, dict[str, Any]]:
    topics = {**{k: f"/{k}" for k in INPUTS}, **(topics or {})}
    want = {"speed": INPUT_MSGTYPES[params["input.speed_type"]], "grade": "std_msgs/msg/Float64",
            "payload": "std_msgs/msg/Float64"}
    grade_unit, payload_unit = params["input.grade_unit"], params["input.payload_unit"]
    reader = _open(path)
    try:
        if reader.message_count == 0:
            raise BagError(f"{path}: bag is empty (no messages)")
        by_topic = {c.topic: c for c in reader.connections}
        conns = {}
        for name, topic in topics.items():
            conn = by_topic.get(topic)
            if conn is None:
                raise BagError(f"{path}: missing topic {topic} ({name} input); bag has "
                               f"{', '.join(sorted(by_topic)) or 'no topics'}")
            if conn.msgtype != want[name]:
                raise BagError(f"{path}: topic {topic} has type {conn.msgtype}, expected {want[name]} "
                               f"(see input.speed_type)" if name == "speed" else
                               f"{path}: topic {topic} has type {conn.msgtype}, expected {want[name]}")
            conns[conn.id] = (name, conn)
        order = list(conns)
        seen: list[tuple] = []
        try:
            seen.extend(reader.messages(connections=[c for _, c in conns.values()]))
        except Exception as exc:
            raise BagError(f"{path}: bag is truncated or corrupt after {len(seen)} messages "
                           f"({type(exc).__name__})") from None
        msg_conns, stamps_ns, raws = (list(col) for col in zip(*seen)) if seen else ([], [], [])
        ids = [c.id for c in msg_conns]
        del seen, msg_conns
        info = {"path": str(path), "start_ns": reader.start_time, "end_ns": reader.end_time,
                "message_count": reader.message_count, "topics": {n: c.topic for n, c in conns.values()}}
    finally:
        reader.close()
    slot = np.zeros(max(order) + 1, dtype=np.int64)
    slot[order] = np.arange(len(order))
    connection = slot[np.array(ids, dtype=np.int64)] if ids else np.zeros(0, dtype=np.int64)
    receive_ns = np.array(stamps_ns, dtype=np.int64)
    value, stamp = np.empty(connection.size), np.full(connection.size, np.nan)
    for k, cid in enumerate(order):
        name, conn = conns[cid]
        sel = np.flatnonzero(connection == k)
        try:
            value[sel], stamp[sel] = _decode([raws[i] for i in sel], conn.msgtype)
        except Exception as exc:
            raise BagError(f"{path}: topic {conn.topic}: a message does not decode as {conn.msgtype} "
                           f"({type(exc).__name__})") from None
        if name == "grade" and grade_unit == "percent":  # reading_to_si(grade_to_rad, ...) per message, bit for bit
            raw = value[sel]
            value[sel] = np.where(np.isfinite(raw), grade_percent_to_rad(raw), raw)
        elif name == "grade":
            value[sel] = [reading_to_si(grade_to_rad, x, grade_unit) for x in value[sel]]
        elif name == "payload" and payload_unit != "kg":
            value[sel] = [reading_to_si(payload_to_kg, x, payload_unit) for x in value[sel]]
    which = np.array([INPUTS.index(conns[cid][0]) for cid in order], dtype=np.int64)[connection] \
        if connection.size else connection
    by_time = np.argsort(receive_ns, kind="stable")  # stable: keeps storage order for equal stamps
    return InputMessages(which[by_time], receive_ns[by_time], stamp[by_time], value[by_time], connection[by_time],
                         tuple((conns[cid][1].topic, conns[cid][1].msgtype) for cid in order),
                         [raws[i] for i in by_time]), info


# ---------------------------------------------------------------- replay
@dataclass
class ReplayResult:
    results: list[CycleResult]
    info: dict[str, Any]
    truck: TruckDescription
    settings: MonitorSettings
    inputs: InputMessages | None = None
    t0_ns: int = 0

    def verdict_sequence(self) -> list[str]:
        """Run-length-encoded verdicts: the order of distinct verdicts."""
        seq: list[str] = []
        for r in self.results:
            if not seq or seq[-1] != r.verdict.name:
                seq.append(r.verdict.name)
        return seq


def replay(path: str | Path, *, config: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
           topics: Mapping[str, str] | None = None, progress: Callable[[int, int], None] | None = None,
           estimator: str = "compiled") -> ReplayResult:
    """Run the monitor over a bag: inputs fed in bag-time order, a cycle every 1/rate_hz of bag time
    (``Monitor.run_offline``: the node's feed/step, a whole bag at a time). ``estimator`` is the
    input filters' backend: compiled (default, fast) or filterpy (the node's default); the params
    file's ``estimator.backend`` is the node's and does not apply here."""
    if estimator not in BACKENDS:
        raise ConfigError(f"--estimator {estimator!r}: expected one of {', '.join(BACKENDS)}")
    truck, params = load_truck(config, overrides)
    settings = replace(MonitorSettings.from_params(params), estimator_backend=estimator)
    with _gc_paused():
        return _replay(path, truck, params, settings, topics, progress)


def _replay(path, truck, params, settings, topics, progress) -> ReplayResult:
    msgs, info = read_inputs(path, params, topics)
    mon = Monitor(truck, settings)
    period_ns = int(round(1e9 / params["monitor.rate_hz"]))
    t0 = int(msgs.receive_ns[0])
    n_cycles = (int(msgs.receive_ns[-1]) - t0) // period_ns + 1
    tick_ns = t0 + np.arange(n_cycles, dtype=np.int64) * period_ns
    receive_s = msgs.receive_ns * 1e-9
    stamp_s = np.where(np.isnan(msgs.stamp_s), receive_s, msgs.stamp_s)
    results = mon.run_offline(msgs.which, stamp_s, msgs.value_si, receive_s, tick_ns * 1e-9,
                              np.searchsorted(msgs.receive_ns, tick_ns, side="right"), progress)
    info["cycles"] = n_cycles
    info["rate_hz"] = params["monitor.rate_hz"]
    return ReplayResult(results, info, truck, settings, msgs, t0)


# ---------------------------------------------------------------- outputs
TIMELINE_FIELDS = ("t_s", "stamp_ns", "verdict", "raw_class", "level", "margin", "robust_margin", "zeta_min",
                   "frequency_hz", "growth_rate_per_s", "max_safe_speed_mps", "speed_mps", "accel_mps2",
                   "grade_percent", "payload_t", "message")


def _series(res: ReplayResult) -> dict[str, np.ndarray]:
    rs = res.results
    speed = np.array([r.speed_mps for r in rs])
    return {"t_s": np.array([r.time_s - res.t0_ns * 1e-9 for r in rs]),
            "margin": np.array([r.margin for r in rs]), "robust_margin": np.array([r.robust_margin for r in rs]),
            "speed_mps": speed, "speed_kmh": speed * 3.6,
            "grade_percent": 100 * np.tan(np.array([r.grade_rad for r in rs])),
            "payload_t": np.array([r.payload_kg for r in rs]) / 1000, "accel_mps2": np.array([r.accel_mps2 for r in rs])}


def summarize(res: ReplayResult) -> dict[str, Any]:
    """Time and distance in each verdict, worst margin and when, warning episodes."""
    s = _series(res)
    dt = 1.0 / res.info["rate_hz"]
    verdicts = [r.verdict.name for r in res.results]
    speed = np.nan_to_num(s["speed_mps"], nan=0.0)
    time_in = {v.name: 0.0 for v in StabilityClass}
    dist_in = {v.name: 0.0 for v in StabilityClass}
    for v, sp in zip(verdicts, speed):
        time_in[v] += dt
        dist_in[v] += float(sp) * dt
    margins = s["margin"]
    finite = np.isfinite(margins)
    worst = int(np.nanargmin(np.where(finite, margins, np.inf))) if finite.any() else None
    episodes = []
    start = None
    alarms = [r.alarm for r in res.results] + [False]
    for i, v in enumerate(verdicts + ["END"]):
        warn = v in ("POTENTIALLY_UNSTABLE", "UNSTABLE") and alarms[i]  # the raised (debounced) warning
        if warn and start is None:
            start = i
        elif not warn and start is not None:
            seg = slice(start, i)
            m = margins[seg]
            episodes.append({"start_s": round(float(s["t_s"][start]), 3), "end_s": round(float(s["t_s"][i - 1] + dt), 3),
                             "peak": "UNSTABLE" if "UNSTABLE" in verdicts[seg] else "POTENTIALLY_UNSTABLE",
                             "worst_margin": float(np.nanmin(m)) if np.isfinite(m).any() else None,
                             "message": res.results[start].message})
            start = None
    rejected: dict[str, int] = {}
    last = res.results[-1] if res.results else None
    if last:
        for st in last.inputs:
            rejected[st.name] = int(st.values["rejected"])
    return {"bag": res.info["path"], "truck": res.truck.id, "cycles": len(res.results), "rate_hz": res.info["rate_hz"],
            "duration_s": round(len(res.results) * dt, 3),
            "time_s": {k: round(v, 3) for k, v in time_in.items() if v > 0},
            "distance_m": {k: round(v, 1) for k, v in dist_in.items() if time_in[k] > 0},
            "worst_margin": None if worst is None else {"margin": float(margins[worst]), "t_s": round(float(s["t_s"][worst]), 3),
                                                         "verdict": verdicts[worst], "message": res.results[worst].message},
            "warning_episodes": episodes, "warnings_raised": len(episodes),
            "verdict_sequence": res.verdict_sequence(), "rejected_inputs": rejected,
            "clock_resets": int(last.values.get("clock_resets", 0)) if last else 0,
            "input_messages": len(res.inputs)}


Progress = Callable[[str, int, int], None]  # (stage, done, total)


def write_timeline(res: ReplayResult, path: Path, progress: Progress | None = None) -> None:
    s = _series(res)
    n = len(res.results)
    g = lambda x: "nan" if not np.isfinite(x) else f"{x:.6g}"  # noqa: E731
    tmp = path.with_name(f".{path.name}.partial")  # ``path`` appears only complete
    try:
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TIMELINE_FIELDS)
            for i, r in enumerate(res.results):
                w.writerow([f"{s['t_s'][i]:.3f}", int(round(r.time_s * 1e9)), r.verdict.name, r.raw_class.name,
                            r.level.name, repr(r.margin), repr(r.robust_margin), repr(r.zeta_min),
                            repr(r.frequency_hz), repr(r.growth_rate_per_s), repr(r.max_safe_speed_mps),
                            g(s["speed_mps"][i]), g(s["accel_mps2"][i]), g(s["grade_percent"][i]),
                            g(s["payload_t"][i]), r.message])
                if progress and (i % 2000 == 0 or i == n - 1):
                    progress("timeline.csv", i + 1, n)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_results_bag(res: ReplayResult, path: Path, storage: str = "mcap", compress: bool = False,
                      progress: Progress | None = None) -> None:
    """Inputs (as read, re-serialised) and every output topic, with the node's QoS in the metadata."""
    DiagArray, DiagStatus, KeyValue = (T["diagnostic_msgs/msg/DiagnosticArray"], T["diagnostic_msgs/msg/DiagnosticStatus"],
                                       T["diagnostic_msgs/msg/KeyValue"])
    Header, MAL, MAD = T["std_msgs/msg/Header"], T["std_msgs/msg/MultiArrayLayout"], T["std_msgs/msg/MultiArrayDimension"]
    F64MA = T["std_msgs/msg/Float64MultiArray"]
    ser = TYPESTORE.serialize_cdr
    throttle = DiagnosticsThrottle()
    with open_writer(path, storage, compress) as w:  # an exception aborts it: no metadata.yaml, never complete-looking
        w.set_custom_data(WRITTEN_BY, "hop-monitor replay")
        msgs = res.inputs
        # the input topics exactly as recorded
        inputs = [w.add_connection(topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[sensor_qos()])
                  for topic, msgtype in msgs.topics]
        outs = {t: w.add_connection(t, mt, typestore=TYPESTORE, offered_qos_profiles=[q()]) for t, (mt, q) in OUTPUT_TOPICS.items()}
        k, n_in = 0, len(msgs)
        last_verdict = None
        n = len(res.results)
        for i, r in enumerate(res.results):
            if progress and (i % 2000 == 0 or i == n - 1):
                progress("results_bag", i + 1, n)
            t_ns = int(round(r.time_s * 1e9))
            while k < n_in and msgs.receive_ns[k] <= t_ns:
                w.write(inputs[msgs.connection[k]], int(msgs.receive_ns[k]), msgs.raw[k])
                k += 1
            w.write(outs["/hop_monitor/margin"], t_ns, _f64(r.margin))
            w.write(outs["/hop_monitor/robust_margin"], t_ns, _f64(r.robust_margin))
            w.write(outs["/hop_monitor/max_safe_speed"], t_ns, _f64(r.max_safe_speed_mps))
            if r.verdict.name != last_verdict:
                w.write(outs["/hop_monitor/verdict"], t_ns, ser(String(data=r.verdict.name), "std_msgs/msg/String"))
                last_verdict = r.verdict.name
            rows = np.array([x for m in r.modes for x in m.as_row()], dtype=np.float64)
            layout = MAL(dim=[MAD(label="mode", size=len(r.modes), stride=len(r.modes) * len(MODE_FIELDS)),
                              MAD(label=",".join(MODE_FIELDS) + " (label: 0=bounce, 1=pitch)", size=len(MODE_FIELDS),
                                  stride=len(MODE_FIELDS))], data_offset=0)
            w.write(outs["/hop_monitor/modes"], t_ns, ser(F64MA(layout=layout, data=rows), "std_msgs/msg/Float64MultiArray"))
            if throttle.due(r, res.settings.diagnostics_period_s):
                status = [DiagStatus(level=int(lv), name=n, message=msg, hardware_id=hw,
                                     values=[KeyValue(key=k, value=str(v)) for k, v in vals.items()])
                          for n, lv, msg, hw, vals in diagnostic_statuses(r, res.truck.id, res.info["topics"],
                                                                              node_name="/hop_monitor")]
                w.write(outs["/diagnostics"], t_ns, ser(DiagArray(header=Header(stamp=_time(t_ns), frame_id=""),
                                                                  status=status), "diagnostic_msgs/msg/DiagnosticArray"))


def write_replay_outputs(res: ReplayResult, out_dir: str | Path, *, results_bag: bool = True,
                         storage: str = "mcap", plot: bool = True, progress: Progress | None = None) -> dict[str, Any]:
    """timeline.csv, summary.json, report.png and results_bag/ in ``out_dir``; returns the summary.

    All are written in ``out_dir/.replay-partial/`` and renamed into ``out_dir`` once all are complete,
    summary.json last (the "complete" marker): an interrupted or failed run leaves none of them. Outputs of
    an earlier run in ``out_dir`` are removed first, by name, summary.json first; an existing results_bag/
    only if it is a bag hop-monitor wrote (anything else there is refused: BagError, nothing touched)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = ("summary.json", "timeline.csv", "report.png")
    for name in files:
        if (out / name).is_dir() and not (out / name).is_symlink():
            raise BagError(f"{out / name}: is a directory, not an output of hop-monitor replay (use another --out)")
    bag = out / "results_bag"
    stale_bag = bag.exists() or bag.is_symlink()
    why = _not_our_bag(bag) if stale_bag else None
    if why and results_bag:
        raise BagError(f"{bag}: refusing to replace it: {why}")
    stage = out / ".replay-partial"
    _clear_partial_dir(stage, files, strict=True)  # left by a killed run
    for name in files:
        (out / name).unlink(missing_ok=True)
    if stale_bag and not why:
        _remove_bag(bag)
    stage.mkdir()
    try:
        summ = summarize(res)
        write_timeline(res, stage / "timeline.csv", progress)
        if plot:
            from ..study.plots import replay_report
            s = _series(res)
            replay_report(s["t_s"], s, np.array([r.verdict.name for r in res.results]), res.settings.zeta_sm,
                          f"hop_monitor replay: {Path(res.info['path']).name} (truck {res.truck.id})",
                          stage / "report.png", hysteresis=res.settings.hysteresis)
        if results_bag:
            write_results_bag(res, stage / "results_bag", storage, progress=progress)
        (stage / "summary.json").write_text(json.dumps(summ, indent=2))
        for name in ("timeline.csv", "report.png", "results_bag", "summary.json"):  # summary.json last
            if (stage / name).exists():
                (stage / name).replace(out / name)
    except KeyboardInterrupt as exc:
        raise type(exc)(f"no replay outputs written to {out} (incomplete ones discarded)") from None
    finally:
        _clear_partial_dir(stage, files, strict=False)
    return summ


def _clear_partial_dir(stage: Path, files: tuple[str, ...], strict: bool) -> None:
    """Remove ``write_replay_outputs``' staging directory: the named files, their ``.partial`` temporaries and
    a results_bag/ (finished or not); with ``strict``, anything else in it is refused (BagError)."""
    clear_stage(stage, files, strict=strict, error=BagError, directories={
        "results_bag": lambda p: _remove_bag(p) if _not_our_bag(p) is None else _discard_partial(p)})
