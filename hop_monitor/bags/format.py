"""rosbag2 bags in the form Jazzy's ``ros2 bag record`` writes them, through rosbags (no ROS imports).

rosbags (pinned in requirements/constraints.txt) writes valid rosbag2 bags, but not quite what
Jazzy's rosbag2 (0.26) writes. This module plugs two storage classes into rosbags' ``Writer`` (its
``STORAGE_PLUGINS`` hook) and rewrites ``metadata.yaml`` after ``close``, so that a bag has:

* ``ros_distro: jazzy`` in metadata.yaml, in the metadata embedded in the storage file (the MCAP
  ``rosbag2`` metadata record, the sqlite3 ``metadata`` table) and in the sqlite3 ``schema`` table
  (rosbags writes ``rosbags``);
* on every MCAP channel the two user-data keys rosbag2_storage_mcap writes: ``offered_qos_profiles``
  and ``topic_type_hash`` (the RIHS01 type hash; rosbags writes only the first);
* the metadata in yaml-cpp's layout and key order (rosbag2_storage/yaml.hpp), ``offered_qos_profiles``
  a list in metadata.yaml (version 9) and a YAML string in the storage file, compression mode in
  rosbag2_compression's spelling (``FILE``, ``MESSAGE``; empty when not compressed);
* MCAP compression as MCAP zstd *chunk* compression (rosbags' ``CompressionMode.STORAGE``), the
  kind of file ``ros2 bag record -s mcap --storage-preset-profile zstd_fast`` (or ``zstd_small``, or a
  storage config with ``compression: Zstd``) writes: metadata ``compression_format: ""``,
  ``compression_mode: ""`` (the storage plugin compresses, not rosbag2_compression). The file stays
  a plain, indexed ``.mcap`` that the mcap library, Foxglove and ``ros2 bag`` open; rosbag2's own
  ``--compression-mode file`` makes a ``.mcap.zstd`` that only rosbag2 opens, and Jazzy refuses
  ``--compression-mode message`` with MCAP (rosbag2_storage_mcap ``update_metadata``).

sqlite3 has no storage-side compression; there ``compress`` is rosbag2's file compression
(``--compression-mode file --compression-format zstd``: ``<bag>.db3.zstd``, metadata ``FILE``/``zstd``),
which ``ros2 bag`` and rosbags read but plain sqlite tools do not.
"""

from __future__ import annotations

import functools
import json
import re
import sys
from io import BytesIO
from pathlib import Path
from typing import Any, Sequence

import yaml
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2 import storage_mcap as _mcap
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

if sys.version_info >= (3, 14):
    from compression import zstd
else:  # the backport rosbags itself uses
    from backports import zstd

__all__ = ["ROS_DISTRO", "MCAP_ZSTD_LEVEL", "JazzyWriter", "qos_yaml", "jazzy_metadata", "dump_yaml"]

ROS_DISTRO = "jazzy"  # the typestore is Stores.ROS2_JAZZY: definitions and type hashes are Jazzy's
# zstd level of the MCAP chunks (1 MiB of messages each, rosbags' chunk size; rosbag2's presets:
# zstd_fast = "Fastest", zstd_small = "Slowest" with 4 MiB chunks). A chunk is compressed inside
# ``write`` -- in a live recording, inside the subscription callback: level 9 takes ~15 ms per chunk
# and is within 12 % of level 19's size, which takes ~0.4 s (long enough to overflow the queues).
MCAP_ZSTD_LEVEL = 9

# rosbag2_compression's spelling of the modes (compression_options.cpp); rosbags reads any case
_MODE_NAMES = {"": "", "none": "", "file": "FILE", "message": "MESSAGE"}
# BagMetadata in the order yaml.hpp's convert<BagMetadata>::encode emits it
_BAG_KEYS = ("version", "storage_identifier", "duration", "starting_time", "message_count",
             "topics_with_message_count", "compression_format", "compression_mode", "relative_file_paths",
             "files", "custom_data", "ros_distro")
_TOPIC_KEYS = ("name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash")
_FILE_KEYS = ("path", "starting_time", "duration", "message_count")
_QOS_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
             "liveliness_lease_duration", "avoid_ros_namespace_conventions")


# ---------------------------------------------------------------- YAML as yaml-cpp emits it
_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_/.\-]*")
_RESERVED = {"true", "false", "yes", "no", "on", "off", "null", "y", "n"}


def _scalar(v: Any) -> str:
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    if _PLAIN.fullmatch(s) and s.lower() not in _RESERVED:
        return s
    return json.dumps(s, ensure_ascii=False)  # a JSON string is a double-quoted YAML scalar: "" for empty


def _emit(v: Any, indent: int, out: list[str]) -> None:
    pad = " " * indent
    if isinstance(v, dict):
        for k, x in v.items():
            if isinstance(x, (dict, list)) and x:
                out.append(f"{pad}{_scalar(k)}:")
                _emit(x, indent + 2, out)
            else:
                out.append(f"{pad}{_scalar(k)}: {'[]' if x == [] else '{}' if x == {} else _scalar(x)}")
    else:  # a list: items indented under their key, as yaml-cpp does
        for x in v:
            if isinstance(x, (dict, list)) and x:
                sub: list[str] = []
                _emit(x, indent + 2, sub)
                out.append(f"{pad}- {sub[0].lstrip()}")
                out.extend(sub[1:])
            else:
                out.append(f"{pad}- {_scalar(x)}")


def dump_yaml(data: dict | list, indent: int = 0) -> str:
    """Block-style YAML in yaml-cpp's layout (what rosbag2 writes); checked to load back to ``data``."""
    lines: list[str] = []
    _emit(data, indent, lines)
    text = "\n".join(lines) + "\n"
    if yaml.safe_load(text) != data:  # cannot happen for bag metadata: a guard for odd custom_data
        raise ValueError("bag metadata does not survive a YAML round trip")
    return text


# ---------------------------------------------------------------- metadata as Jazzy writes it
def _time(t) -> dict[str, int]:
    return {"sec": int(t.sec), "nsec": int(t.nsec)}


def _qos_dicts(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    return [{"history": q.history.name.lower(), "depth": int(q.depth), "reliability": q.reliability.name.lower(),
             "durability": q.durability.name.lower(), "deadline": _time(q.deadline), "lifespan": _time(q.lifespan),
             "liveliness": q.liveliness.name.lower(), "liveliness_lease_duration": _time(q.liveliness_lease_duration),
             "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions)} for q in profiles]


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """offered_qos_profiles as rosbag2 stores them in a storage file (serialize_rclcpp_qos_vector):
    a YAML string of the list (``[]`` for none)."""
    return dump_yaml(_qos_dicts(profiles)).rstrip("\n") if profiles else "[]"


def _ordered(d: dict, keys: Sequence[str]) -> dict:
    return {k: d[k] for k in keys if k in d} | {k: v for k, v in d.items() if k not in keys}


def jazzy_metadata(info: dict[str, Any]) -> dict[str, Any]:
    """rosbags' ``rosbag2_bagfile_information`` made Jazzy's: key order, ros_distro, mode spelling,
    QoS lists in rosbag2's key order."""
    info = dict(info)
    info["ros_distro"] = ROS_DISTRO
    mode = str(info.get("compression_mode") or "")
    info["compression_mode"] = _MODE_NAMES.get(mode.lower(), mode)
    info["compression_format"] = str(info.get("compression_format") or "") if info["compression_mode"] else ""
    info["custom_data"] = info.get("custom_data") or None
    topics = []
    for entry in info.get("topics_with_message_count", []):
        tm = dict(entry["topic_metadata"])
        qos = tm.get("offered_qos_profiles") or []
        if isinstance(qos, str):
            qos = yaml.safe_load(qos) or []
        tm["offered_qos_profiles"] = [_ordered({k: _ordered(v, ("sec", "nsec")) if isinstance(v, dict) else v
                                                for k, v in q.items()}, _QOS_KEYS) for q in qos]
        topics.append({"topic_metadata": _ordered(tm, _TOPIC_KEYS), "message_count": entry["message_count"]})
    info["topics_with_message_count"] = topics
    info["files"] = [_ordered(f, _FILE_KEYS) for f in info.get("files", [])]
    return _ordered(info, _BAG_KEYS)


def _storage_metadata(text: str) -> str:
    """The metadata text stored inside the bag file (YAML::Dump of BagMetadata, not wrapped)."""
    return dump_yaml(jazzy_metadata(yaml.safe_load(text)))


# ---------------------------------------------------------------- storage plugins
class _McapStorage(_mcap.McapWriter):
    """rosbags' MCAP writer with rosbag2_storage_mcap's channel user data and Jazzy's metadata record."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        if compression == CompressionMode.STORAGE:
            self.compressor = functools.partial(zstd.compress, level=MCAP_ZSTD_LEVEL)

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", qos_yaml(connection.ext.offered_qos_profiles)),
                           ("topic_type_hash", connection.digest)):
            _mcap.write_string(metadata, key)
            _mcap.write_string(metadata, value)
        self.channels.append(_mcap.Channel(connection.id, connection.msgtype, connection.topic,
                                           connection.ext.serialization_format, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        _mcap.write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _storage_metadata(metadata))


class _Sqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 writer (schema version 4, message_definitions: as Jazzy's) with Jazzy's distro
    in the schema table and Jazzy's metadata in the metadata table."""

    SQLITE_SCHEMA = Sqlite3Writer.SQLITE_SCHEMA.replace("'rosbags'", f"'{ROS_DISTRO}'")

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        super().add_connection(connection, qos_yaml(connection.ext.offered_qos_profiles))

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _storage_metadata(metadata))


class JazzyWriter(Writer):
    """rosbags' ``Writer`` (metadata version 9) writing bags as Jazzy's rosbag2 does; see the module doc.
    ``compress``: MCAP zstd chunk compression for mcap, zstd file compression for sqlite3."""

    STORAGE_PLUGINS = {StoragePlugin.SQLITE3: _Sqlite3Storage, StoragePlugin.MCAP: _McapStorage}

    def __init__(self, path: Path | str, storage_plugin: StoragePlugin, compress: bool = False) -> None:
        super().__init__(path, version=9, storage_plugin=storage_plugin)
        if compress:
            mode = CompressionMode.STORAGE if storage_plugin == StoragePlugin.MCAP else CompressionMode.FILE
            self.set_compression(mode, CompressionFormat.ZSTD)

    def close(self) -> None:
        super().close()
        meta = yaml.safe_load(self.metapath.read_text())["rosbag2_bagfile_information"]
        tmp = self.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(dump_yaml({"rosbag2_bagfile_information": jazzy_metadata(meta)}))
        tmp.replace(self.metapath)
