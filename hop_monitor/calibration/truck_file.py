"""The calibrated truck as a params file the node, point, replay and sweep accept (docs/model.md §12).

Every parameter of the schema is written (the starting file's values, the fitted ones calibrated), under the
section ``/**/hop_monitor`` (the node in any namespace), after a comment block that states the calibration's
provenance: when, from which recordings and time spans, from which starting file, and each fitted value
with its 95 % interval and whether the data pinned it. The file is written whole or not at all.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..errors import ConfigError
from ..model.params import ALL_PARAMS, NODE_NAME
from .fit import CalibrationResult

__all__ = ["write_truck_file", "provenance_lines", "written_lines", "SECTION", "CALIBRATED_SUFFIX"]

SECTION = f"/**/{NODE_NAME}"
CALIBRATED_SUFFIX = "-calibrated"  # appended to truck.id when the data changed something


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(NODE_NAME)
    except PackageNotFoundError:
        return "source"


def _utc(ns: int) -> str:
    return _dt.datetime.fromtimestamp(ns / 1e9, _dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def provenance_lines(result: CalibrationResult, start_file: str, when: _dt.datetime,
                     command: Mapping[str, Any] | None = None) -> list[str]:
    """The comment block's lines (without the leading '# ')."""
    d = result.data
    lines = [f"Calibrated by hop-monitor calibrate (hop_monitor {_version()}) on {when.strftime('%Y-%m-%dT%H:%M:%SZ')} "
             f"from {start_file}",
             "(docs/model.md §12): the truck parameters whose model modes best match the IMU's observed modes,",
             f"{len(d)} observations ({d.count('bounce')} bounce, {d.count('pitch')} pitch) in {d.window_s:g} s windows of:"]
    for r in d.recordings:
        lines.append(f"  {r.path}: {_utc(r.start_ns)} .. {_utc(r.end_ns)} ({(r.end_ns - r.start_ns) / 1e9:.0f} s), "
                     f"{r.used} of {r.windows} windows used")
    for reason, n in sorted(d.skipped.items()):
        lines.append(f"  left out: {reason} x{n}")
    if command:
        lines.append("with " + ", ".join(f"{k} {v}" for k, v in command.items() if k != "bags" and v not in ([], None)))
    lines.append(f"fit: chi^2 {result.chi2_before:.1f} -> {result.chi2_after:.1f} over {result.n_residuals} residuals ({result.zeta_fitted} of {len(d)} damping ratios readable)"
                 f"{'' if result.converged else ' (the optimiser did not converge: ' + result.message + ')'}")
    lines.extend(written_lines(result))
    lines.append("parameter: starting -> best fit [95 % interval] -> written")
    for p in result.parameters:
        q = p.parameter
        tag = "pinned by the data" if p.pinned else f"NOT PINNED: {p.note}"
        unit = f" ({q.unit})" if q.unit else ""
        lines.append(f"  {q.name}{unit}: {q.shown(p.start):.4g} -> {q.shown(p.value):.4g} [{q.shown(p.low95):.4g}, "
                     f"{q.shown(p.high95):.4g}] -> {q.shown(p.written):.4g}; {tag}")
    return lines


def written_lines(result: CalibrationResult) -> list[str]:
    """What the written truck is, and a warning when it keeps little of the fit."""
    lines = [f"written: what the data pin at its best fit, the rest as it started. The model's least damping ratio "
             f"(mean over the windows' operating points) and chi^2: starting {result.zeta_min_start:.4f} "
             f"({result.chi2_before:.1f}), best fit {result.zeta_min_best:.4f} ({result.chi2_after:.1f}), written "
             f"{result.zeta_min_written:.4f} ({result.chi2_written:.1f})"]
    if not any(p.pinned for p in result.parameters):
        lines.append("NOTE: the data pin no parameter: the written file holds the starting values")
    elif result.chi2_written > 2.0 * max(result.chi2_after, result.n_residuals):
        held = [p.parameter.symbol for p in result.parameters if not p.pinned and "combination" in p.note]
        lines.append(f"NOTE: the written truck keeps little of the fit (chi^2 {result.chi2_written:.1f} against "
                     f"{result.chi2_after:.1f}): {', '.join(held) or 'the unpinned parameters'} moved with the "
                     f"pinned ones in the fit but are held; record more (loaded and empty, several speeds) to pin them")
    return lines


def _nested(flat: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, value in flat.items():
        node = out
        *path, leaf = name.split(".")
        for key in path:
            node = node.setdefault(key, {})
        node[leaf] = list(value) if isinstance(value, tuple) else value
    return out


def _rounded(value: Any) -> Any:
    return float(f"{value:.6g}") if isinstance(value, float) else value


def write_truck_file(path: str | Path, result: CalibrationResult, start_file: str, *, overwrite: bool = False,
                     when: _dt.datetime | None = None, command: Mapping[str, Any] | None = None) -> Path:
    """Write the calibrated params file (module docstring); refuses an existing file unless ``overwrite``."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise ConfigError(f"--out {path}: exists (use --overwrite to replace it)")
    if path.is_dir():
        raise ConfigError(f"--out {path}: is a directory, expected a .yaml file name")
    when = when or _dt.datetime.now(_dt.timezone.utc)
    fitted = {p.parameter.name for p in result.parameters}  # written as result.params holds them
    flat = {s.name: (_rounded(result.params[s.name]) if s.name in fitted else result.params[s.name])
            for s in ALL_PARAMS}
    if any(p.pinned for p in result.parameters) and not str(flat["truck.id"]).endswith(CALIBRATED_SUFFIX):
        flat["truck.id"] = f"{flat['truck.id']}{CALIBRATED_SUFFIX}"  # /diagnostics hardware_id says which file runs
    body = yaml.safe_dump({SECTION: {"ros__parameters": _nested(flat)}}, sort_keys=False, default_flow_style=None,
                          width=120)
    text = "".join(f"# {line}\n" for line in provenance_lines(result, start_file, when, command)) + body
    tmp = path.with_name(f".{path.name}.partial")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
