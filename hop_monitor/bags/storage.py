"""Bag directories on disk (no ROS imports): open and validate a bag, open a writer, the overwrite guard
(only a bag hop-monitor wrote -- ``WRITTEN_BY`` -- is ever replaced) and partial-output cleanup.

Every error is a one-line ``BagError`` (or ``ConfigError`` for a bad storage name) naming the problem.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from ..errors import BagError, ConfigError
from .format import JazzyWriter
from .topics import HOP_MONITOR_TOPICS

__all__ = ["WRITTEN_BY", "STORAGES", "open_writer", "open_reader", "prepare_output", "not_our_bag", "remove_bag",
           "discard_partial"]

# custom_data key in the metadata of every bag hop-monitor writes (value: the command)
WRITTEN_BY = "hop_monitor.written_by"
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}  # --storage name -> rosbags plugin
_STORAGE_SUFFIXES = (".mcap", ".db3", ".mcap.zstd", ".db3.zstd")


# ---------------------------------------------------------------- writing
def open_writer(path: Path, storage: str, compress: bool = False) -> Writer:
    """A rosbag2 writer (metadata v9) writing bags as Jazzy's ``ros2 bag record`` does (bags.format).
    ``compress``: mcap: MCAP zstd chunk compression (a plain .mcap that the mcap library, Foxglove and
    ros2 bag open; metadata compression ""/""); sqlite3: rosbag2's zstd file compression (.db3.zstd,
    metadata FILE/zstd: ros2 bag and rosbags read it, plain sqlite tools do not)."""
    try:
        plugin = STORAGES[storage]
    except KeyError:
        raise ConfigError(f"storage '{storage}' is not one of {', '.join(STORAGES)}") from None
    return JazzyWriter(path, plugin, compress)


# ---------------------------------------------------------------- reading
def _metadata_problem(meta: Path) -> str | None:
    """What is wrong with a bag's metadata.yaml at first sight (rosbags' own errors are terse), or None."""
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


def open_reader(path: Path) -> Reader:
    """An opened rosbags ``Reader`` of the bag directory ``path`` (close it); BagError saying what is wrong
    when it is not one (a storage file, a directory without metadata.yaml, broken metadata, ...)."""
    path = Path(path)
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


# ---------------------------------------------------------------- the overwrite guard
def prepare_output(path: Path, overwrite: bool) -> None:
    """Make room for a new bag at ``path``: nothing there, or (``overwrite``) a bag hop-monitor wrote,
    deleted file by file (never anything outside it); anything else is refused with a one-line BagError."""
    if not (path.exists() or path.is_symlink()):
        return
    if not overwrite:
        raise BagError(f"{path}: already exists (use --overwrite)")
    why = not_our_bag(path)
    if why:
        raise BagError(f"{path}: refusing to overwrite: {why}")
    remove_bag(path)


def not_our_bag(path: Path) -> str | None:
    """None if ``path`` is a bag directory hop-monitor wrote (metadata.yaml plus exactly the storage files it
    lists, regular files only; WRITTEN_BY in custom_data, or -- bags from before the marker -- written by
    rosbags with only the registry's topics, ``topics.HOP_MONITOR_TOPICS``); otherwise why not, in a few words."""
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
    if info.get("ros_distro") == "rosbags" and topics <= HOP_MONITOR_TOPICS:
        return None  # written by hop-monitor before the marker existed
    return f"it is a bag hop-monitor did not write (no {WRITTEN_BY} in its custom_data)"


def remove_bag(path: Path) -> None:
    """Delete a bag ``not_our_bag`` accepted: its storage files, metadata.yaml last, then the directory."""
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for name in info["relative_file_paths"]:
        (path / name).unlink(missing_ok=True)
    (path / "metadata.yaml").unlink()
    path.rmdir()


def discard_partial(path: Path) -> None:
    """Best effort: remove the bag this very call started at ``path`` and could not finish -- only the files
    rosbags names after the bag (and metadata.yaml), then the directory if that left it empty."""
    try:
        for p in path.iterdir():
            if p.is_file() and (p.name.startswith(path.name + ".") or p.name in ("metadata.yaml", "metadata.yaml.tmp")):
                p.unlink()
        path.rmdir()
    except OSError:
        pass
