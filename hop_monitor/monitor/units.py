"""Readings in the units a truck publishes them, to the SI units the monitor works in."""

from __future__ import annotations

import math
import sys
from typing import Callable

from ..model.operating_point import grade_percent_to_rad

__all__ = ["grade_to_rad", "payload_to_kg", "reading_to_si", "format_number"]


def grade_to_rad(value: float, unit: str) -> float:
    """A grade reading in ``unit`` (percent: beta = atan(G/100), docs/model.md eq. 2.1; degrees; radians)
    to radians."""
    if unit == "percent":
        return float(grade_percent_to_rad(value))
    return math.radians(value) if unit == "degrees" else float(value)


def payload_to_kg(value: float, unit: str) -> float:
    """A payload reading in ``unit`` (tonnes or kg) to kg."""
    return value * 1000.0 if unit == "tonnes" else float(value)


def reading_to_si(convert: Callable[[float, str], float], value: float, unit: str) -> float:
    """A reading in ``unit`` to SI, keeping what the screening must see: NaN and +-inf stay non-finite
    (atan(inf) of a percent grade is a finite pi/2, which would pass as merely out of range), and a
    finite reading stays finite (1e306 t is out of range, not an overflow to inf). The node and the
    offline replay convert every reading through this."""
    value = float(value)
    if not math.isfinite(value):
        return value
    out = convert(value, unit)
    return out if math.isfinite(out) else math.copysign(sys.float_info.max, out)


def format_number(x: float | None, spec: str = ".4g") -> str:
    """A number as the diagnostics key-values show it ("nan" for NaN, inf or None)."""
    return "nan" if x is None or not math.isfinite(x) else format(x, spec)
