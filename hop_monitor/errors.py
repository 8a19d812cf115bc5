"""Exceptions raised by hop_monitor's library code (no ROS imports)."""

from __future__ import annotations

__all__ = ["HopMonitorError", "ConfigError", "BagError"]


class HopMonitorError(Exception):
    """Base class: every message is one line that names the bad input."""


class ConfigError(HopMonitorError, ValueError):
    """A truck description or parameter file is invalid."""


class BagError(HopMonitorError):
    """A rosbag2 bag cannot be used (missing topic, wrong type, truncated...)."""
