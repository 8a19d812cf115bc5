"""argparse types shared by every ``hop-monitor`` subcommand (cli.py, sim/cli_simulate.py,
calibration/cli_calibrate.py): a finite number, and a number or integer in a range, each refusing bad text in
the one line argparse prints (exit 2)."""

from __future__ import annotations

import argparse
import math

__all__ = ["finite", "in_range"]


def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not finite")
    return value


def in_range(lo: float | None, hi: float | None, unit: str = "", *, lo_open: bool = False,
              integer: bool = False):
    """An argparse type: a finite number (an integer with ``integer``) in [lo, hi] ((lo, hi] with ``lo_open``)."""
    u = f" {unit}" if unit else ""

    def parse(text: str) -> float | int:
        if integer:
            try:
                value: float | int = int(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
        else:
            value = finite(text)
        if (lo is not None and (value <= lo if lo_open else value < lo)) or (hi is not None and value > hi):
            if hi is None:
                allowed = f"{'>' if lo_open else '>='} {lo:g}{u}"
            elif lo is None:
                allowed = f"<= {hi:g}{u}"
            else:
                allowed = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]{u}"
            raise argparse.ArgumentTypeError(f"{text}{u} is out of range: allowed {allowed}")
        return value
    parse.__name__ = "integer" if integer else "number"
    return parse
