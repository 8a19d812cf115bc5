"""Shared fixtures. DDS discovery stays on loopback, on a domain private to this run."""

from __future__ import annotations

import os

# Before anything can import rclpy: never multicast off the machine, and do not
# share a domain with another test run or the demo.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = os.environ.get("HOP_TEST_DOMAIN_ID", str(101 + os.getpid() % 100))
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from hop_monitor.model.truck import TruckDescription, default_truck  # noqa: E402


@pytest.fixture(scope="session")
def truck() -> TruckDescription:
    return default_truck()


@pytest.fixture
def harness(request):
    """A real HopMonitorNode on sim time, driven over DDS (see ros_harness.py); parametrize indirectly."""
    from ros_harness import Harness
    h = Harness(**getattr(request, "param", {}))
    yield h
    h.close()
