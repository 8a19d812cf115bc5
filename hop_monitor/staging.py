"""Staged outputs (no ROS imports): a command writes its outputs into a staging directory and renames
them in when complete, so an interrupted run never leaves a complete-looking set (docs/reliability.md).

``clear_stage`` removes such a directory again -- only what the command writes there, by name."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Iterable, Mapping

__all__ = ["clear_stage"]


def clear_stage(stage: Path, names: Iterable[str], *, strict: bool, error: type[Exception],
                directories: Mapping[str, Callable[[Path], None]] | None = None) -> None:
    """Remove staging directory ``stage``: the files ``names``, their ``.NAME.partial`` temporaries and
    the sub-directories in ``directories`` (each removed by its own function). Anything else is left;
    with ``strict`` a stage holding anything else is refused (``error``)."""
    if not (stage.exists() or stage.is_symlink()):
        return
    if stage.is_dir() and not stage.is_symlink():
        ours = set(names)
        ours |= {f".{n}.partial" for n in ours}
        for p in stage.iterdir():
            if directories and p.name in directories and p.is_dir() and not p.is_symlink():
                directories[p.name](p)
            elif p.name in ours and (p.is_file() or p.is_symlink()):
                p.unlink()
        try:
            stage.rmdir()
            return
        except OSError:
            pass
    if strict:
        raise error(f"{stage}: holds files hop-monitor did not write there; remove it or use another --out")
