"""Bags open with every tool, as Jazzy's ``ros2 bag record`` writes them.

Each bag is read twice, by rosbags and by readers that share no code with it: the mcap library with
mcap-ros2-support for MCAP, the sqlite3 module with mcap-ros2-support's decoder (fed the bag's own
``message_definitions``) for sqlite3. Every message must decode to the same values in both, and the
metadata must carry what Jazzy's rosbag2 (0.26, metadata version 9) writes.
"""

from __future__ import annotations

import dataclasses
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml
import zstandard
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from hop_monitor.bags import TYPESTORE, open_writer, replay, rosbags_qos, write_replay_outputs, write_synth
from hop_monitor.bags.format import dump_yaml
from hop_monitor.monitor import QosKind

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.parent.relative_to(REPO / "bags").as_posix() for p in (REPO / "bags").glob("*/*/metadata.yaml"))
INF = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE
JAZZY_KEYS = ["version", "storage_identifier", "duration", "starting_time", "message_count",
              "topics_with_message_count", "compression_format", "compression_mode", "relative_file_paths",
              "files", "custom_data", "ros_distro"]
QOS_KEYS = ["history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions"]


# ---------------------------------------------------------------- helpers
def plain(x):
    """A decoded message as nested dicts/lists/numbers, whichever library decoded it."""
    if hasattr(x, "__dataclass_fields__"):  # rosbags
        return {f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)
                if not (f.name.startswith("__") or f.name.isupper())}  # not __msgtype__, not constants
    if hasattr(type(x), "__slots__") and not isinstance(x, (str, bytes)):  # mcap_ros2
        return {k: plain(getattr(x, k)) for k in type(x).__slots__}
    if isinstance(x, np.ndarray):
        return [plain(v) for v in x.tolist()]
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, (bytes, bytearray)):
        return list(x)
    if isinstance(x, (np.integer, np.floating)):
        return x.item()
    return x


def same(a, b) -> bool:
    """Equal, NaN equal to NaN (margins are NaN while an input is stale)."""
    if isinstance(a, float) or isinstance(b, float):
        return (isinstance(a, (int, float)) and isinstance(b, (int, float))
                and (a == b or (math.isnan(a) and math.isnan(b))))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def rosbags_read(bag: Path):
    """(ros_distro, connections by topic, messages) with rosbags."""
    r = Reader(bag)
    r.open()
    try:
        msgs = [(c.topic, t, bytes(raw), plain(TYPESTORE.deserialize_cdr(raw, c.msgtype))) for c, t, raw in r.messages()]
        return r.ros_distro, {c.topic: c for c in r.connections}, msgs
    finally:
        r.close()


def mcap_read(path: Path):
    """(summary, rosbag2 metadata record, messages) with the independent reader; raises on a bad file."""
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        msgs = [(ch.topic, m.log_time, bytes(m.data), plain(dec))
                for _, ch, m, dec in reader.iter_decoded_messages(log_time_order=False)]
    return summary, records, msgs


def sqlite_read(db: Path):
    """(schema rows, metadata rows, topics, definitions, messages) with sqlite3 and mcap_ros2's decoder."""
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        schema = con.execute("SELECT schema_version, ros_distro FROM schema").fetchall()
        meta = con.execute("SELECT metadata_version, metadata FROM metadata").fetchall()
        topics = {r[0]: r for r in con.execute(
            "SELECT id, name, type, serialization_format, offered_qos_profiles, type_description_hash FROM topics")}
        defs = {r[0]: r for r in con.execute(
            "SELECT topic_type, encoding, encoded_message_definition, type_description_hash FROM message_definitions")}
        factory, decoders = DecoderFactory(), {}
        for tid, (_, name, msgtype, fmt, _, _) in topics.items():
            _, enc, text, _ = defs[msgtype]
            decoders[tid] = factory.decoder_for(fmt, Schema(id=tid, name=msgtype, encoding=enc, data=text.encode()))
        msgs = [(topics[tid][1], t, bytes(raw), plain(decoders[tid](bytes(raw)))) for tid, t, raw in con.execute(
            "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")]
    finally:
        con.close()
    return schema, meta, topics, defs, msgs


def metadata(bag: Path) -> dict:
    text = (bag / "metadata.yaml").read_text()
    return yaml.safe_load(text)["rosbag2_bagfile_information"]


def assert_jazzy_metadata(info: dict, storage: str) -> None:
    assert list(info) == JAZZY_KEYS, "metadata.yaml: Jazzy's fields in yaml.hpp's order"
    assert info["version"] == 9 and info["ros_distro"] == "jazzy" and info["storage_identifier"] == storage
    assert "custom_data" in info
    assert info["message_count"] == sum(t["message_count"] for t in info["topics_with_message_count"])
    for t in info["topics_with_message_count"]:
        tm = t["topic_metadata"]
        assert tm["type_description_hash"] == TYPESTORE.hash_rihs01(tm["type"])
        assert isinstance(tm["offered_qos_profiles"], list), "version 9: a list, not a YAML string"
        for q in tm["offered_qos_profiles"]:
            assert list(q) == QOS_KEYS and q["history"] == "unknown" and q["depth"] == 0
            assert q["reliability"] in ("reliable", "best_effort") and q["durability"] in ("volatile", "transient_local")
            assert q["deadline"] == q["lifespan"] == q["liveliness_lease_duration"] == INF
            assert list(q["deadline"]) == ["sec", "nsec"]


def assert_mcap_bag(bag: Path, compressed: bool | None = None) -> list:
    """Open an MCAP bag with both readers and compare them message by message; returns the messages."""
    files = sorted(p.name for p in bag.iterdir() if p.name != "metadata.yaml")
    assert len(files) == 1 and files[0].endswith(".mcap"), files  # a plain .mcap, no .mcap.zstd
    info = metadata(bag)
    assert_jazzy_metadata(info, "mcap")
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == files
    summary, records, msgs = mcap_read(bag / files[0])
    assert summary is not None and summary.statistics.message_count == info["message_count"] == len(msgs)
    chunks = {ci.compression for ci in summary.chunk_indexes}
    if compressed is not None:
        assert chunks == ({"zstd"} if compressed else {""}), chunks
    if compressed:
        assert sum(ci.compressed_size for ci in summary.chunk_indexes) < sum(
            ci.uncompressed_size for ci in summary.chunk_indexes) / 2
    schemas = {s.id: s for s in summary.schemas.values()}
    for ch in summary.channels.values():
        schema = schemas[ch.schema_id]
        assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
        assert schema.data.decode() == TYPESTORE.generate_msgdef(schema.name, ros_version=2)[0]
        assert ch.metadata["topic_type_hash"] == TYPESTORE.hash_rihs01(schema.name), ch.topic
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert isinstance(ch.metadata["offered_qos_profiles"], str) and [list(q) for q in qos] == [QOS_KEYS] * len(qos)
    embedded = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert embedded["ros_distro"] == "jazzy" and embedded["version"] == 9 and list(embedded) == JAZZY_KEYS
    distro, _, rmsgs = rosbags_read(bag)
    assert distro == "jazzy"
    assert_same_messages(rmsgs, msgs)
    return rmsgs


def assert_same_messages(rmsgs: list, msgs: list) -> None:
    """rosbags' messages and the independent reader's: the same (topic, stamp, bytes), decoded alike."""
    assert len(rmsgs) == len(msgs) and sorted(m[:3] for m in rmsgs) == sorted(m[:3] for m in msgs)
    by_key = {m[:3]: m[3] for m in msgs}
    for topic, t, raw, val in rmsgs:
        assert same(val, by_key[topic, t, raw]), (topic, t, val, by_key[topic, t, raw])


def assert_sqlite3_bag(bag: Path) -> list:
    info = metadata(bag)
    assert_jazzy_metadata(info, "sqlite3")
    (name,) = info["relative_file_paths"]
    db = bag / name
    if name.endswith(".zstd"):  # rosbag2 file compression: FILE / zstd
        assert (info["compression_mode"], info["compression_format"]) == ("FILE", "zstd")
        plain_db = db.with_suffix("")
        with db.open("rb") as src, plain_db.open("wb") as dst:
            zstandard.ZstdDecompressor().copy_stream(src, dst)
        db = plain_db
    else:
        assert (info["compression_mode"], info["compression_format"]) == ("", "")
    schema, meta, topics, defs, msgs = sqlite_read(db)
    assert schema == [(4, "jazzy")]
    ((version, text),) = meta
    embedded = yaml.safe_load(text)
    assert version == 9 and embedded["ros_distro"] == "jazzy" and list(embedded) == JAZZY_KEYS
    for _, _, msgtype, fmt, qos, rihs in topics.values():
        assert fmt == "cdr" and rihs == TYPESTORE.hash_rihs01(msgtype)
        assert all(list(q) == QOS_KEYS for q in yaml.safe_load(qos))
        _, enc, definition, def_hash = defs[msgtype]
        assert enc == "ros2msg" and def_hash == rihs
        assert definition == TYPESTORE.generate_msgdef(msgtype, ros_version=2)[0]
    if db != bag / name:
        db.unlink()
    distro, _, rmsgs = rosbags_read(bag)
    assert distro == "jazzy" and len(msgs) == info["message_count"]
    assert_same_messages(rmsgs, msgs)
    return rmsgs


# ---------------------------------------------------------------- written bags
@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zstd-chunks"])
def test_synth_mcap_opens_with_both_readers(tmp_path, compress):
    bag = tmp_path / "synth"
    write_synth(bag, "noisy_sensors", duration_s=40, compress=compress)
    msgs = assert_mcap_bag(bag, compressed=compress)
    assert {m[0] for m in msgs} == {"/speed", "/grade", "/payload", "/imu"}
    # the noisy scenario has NaN and inf readings: they survive both decoders
    values = [m[3]["data"] for m in msgs if m[0] != "/imu"]
    assert any(math.isnan(v) for v in values) or any(math.isinf(v) for v in values)


def test_compressed_mcap_is_smaller_and_the_same_data(tmp_path):
    write_synth(tmp_path / "a", "haul_cycle", compress=False)
    write_synth(tmp_path / "b", "haul_cycle", compress=True)
    a, b = (next((tmp_path / p).glob("*.mcap")) for p in "ab")
    assert b.stat().st_size < 0.7 * a.stat().st_size
    assert [m[:3] for m in mcap_read(a)[2]] == [m[:3] for m in mcap_read(b)[2]]


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zstd-file"])
def test_synth_sqlite3_opens_with_both_readers(tmp_path, compress):
    bag = tmp_path / "synth"
    write_synth(bag, "sensor_dropout", duration_s=100, storage="sqlite3", compress=compress)
    files = sorted(p.name for p in bag.iterdir() if p.name != "metadata.yaml")
    assert files == (["synth.db3.zstd"] if compress else ["synth.db3"])
    msgs = assert_sqlite3_bag(bag)
    assert len(msgs) > 2000


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_results_bag_opens_with_both_readers(tmp_path, storage):
    write_synth(tmp_path / "in", "steep_loaded_descent", duration_s=30)
    res = replay(tmp_path / "in")
    write_replay_outputs(res, tmp_path / "out", plot=False, storage=storage)
    bag = tmp_path / "out" / "results_bag"
    msgs = assert_mcap_bag(bag) if storage == "mcap" else assert_sqlite3_bag(bag)
    by_topic: dict[str, list] = {}
    for topic, _, _, val in msgs:
        by_topic.setdefault(topic, []).append(val)
    assert [v["data"] for v in by_topic["/hop_monitor/verdict"]] == res.verdict_sequence()
    assert same([v["data"] for v in by_topic["/hop_monitor/margin"]], [r.margin for r in res.results])
    diag = by_topic["/diagnostics"][0]
    assert "power hop" in diag["status"][0]["name"] and diag["status"][0]["values"]
    modes = by_topic["/hop_monitor/modes"][0]
    assert modes["layout"]["dim"][0]["label"] == "mode" and len(modes["data"]) == 2 * 6
    verdict_qos = next(t for t in metadata(bag)["topics_with_message_count"]
                       if t["topic_metadata"]["name"] == "/hop_monitor/verdict")["topic_metadata"]["offered_qos_profiles"]
    assert verdict_qos[0]["durability"] == "transient_local" and verdict_qos[0]["reliability"] == "reliable"


def test_open_writer_keeps_its_signature_and_empty_qos(tmp_path):
    """Callers pass (path, storage, compress) and may add connections without QoS: rosbag2 stores ``[]``."""
    for storage in ("mcap", "sqlite3"):
        bag = tmp_path / storage
        with open_writer(bag, storage, compress=False) as w:
            c = w.add_connection("/x", "std_msgs/msg/String", typestore=TYPESTORE)
            d = w.add_connection("/y", "std_msgs/msg/String", typestore=TYPESTORE, offered_qos_profiles=[rosbags_qos(QosKind.LATCHED)])
            for conn, s in ((c, "a"), (d, "b")):
                w.write(conn, 5, TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data=s), "std_msgs/msg/String"))
        info = metadata(bag)
        qos = [t["topic_metadata"]["offered_qos_profiles"] for t in info["topics_with_message_count"]]
        assert qos[0] == [] and qos[1][0]["durability"] == "transient_local"
        msgs = assert_mcap_bag(bag, compressed=False) if storage == "mcap" else assert_sqlite3_bag(bag)
        assert [m[3]["data"] for m in msgs] == ["a", "b"]


def test_metadata_text_is_yaml_cpp_layout(tmp_path):
    write_synth(tmp_path / "b", "unstable", duration_s=5, compress=True)
    text = (tmp_path / "b" / "metadata.yaml").read_text()
    assert 'compression_format: ""\n  compression_mode: ""\n' in text
    assert "\n  custom_data:" in text and text.endswith("\n  ros_distro: jazzy\n")
    assert "\n  topics_with_message_count:\n    - topic_metadata:\n        name: /speed\n" in text
    assert "sec: 2147483647" not in text and "nsec: 4294967295" not in text
    # the emitter quotes what YAML would misread, and refuses what it cannot round-trip
    odd = {"a": "", "b": "yes", "c": "1.5", "d": "x: y", "e": [], "f": None, "g": [{"h": 1, "i": "ü 😀\n"}], "j k": "~"}
    assert yaml.safe_load(dump_yaml(odd)) == odd


# ---------------------------------------------------------------- shipped bags
def test_shipped_bags_are_all_found():
    assert len(SHIPPED) >= 8 and "synth/haul_cycle" in SHIPPED and "live/unstable" in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_bag_opens_with_both_readers(name):
    bag = REPO / "bags" / name
    if metadata(bag)["storage_identifier"] == "mcap":
        msgs = assert_mcap_bag(bag)
    else:
        msgs = assert_sqlite3_bag(bag)
    assert msgs


def test_shipped_bags_fit_in_5_mib():
    total = sum(p.stat().st_size for p in (REPO / "bags").rglob("*") if p.is_file())
    assert total < 5 * 2**20, f"bags/ holds {total / 2**20:.2f} MiB"
