"""The registry's QoS kinds (``monitor.QOS_POLICIES``) as rclpy profiles.

A fresh ``QoSProfile`` per call: rclpy applies ``qos_overrides.<topic>.*`` parameters to the profile
object it is given, in place, so a shared object would carry one topic's override to the others.
(The /clock subscription's QoS is rclpy's TimeSource's, not one of these kinds: it stays in the node.)
"""

from __future__ import annotations

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

from ..monitor import QOS_POLICIES, QosKind

__all__ = ["qos_profile", "subscription_qos", "kind_of_offered"]


def qos_profile(kind: QosKind) -> QoSProfile:
    """A new rclpy profile with the policies of ``kind`` (keep last ``depth``)."""
    p = QOS_POLICIES[kind]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=p.depth,
                      reliability=ReliabilityPolicy.RELIABLE if p.reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if p.transient_local else DurabilityPolicy.VOLATILE)


def subscription_qos(kind: QosKind) -> dict[str, Any]:
    """``create_subscription`` keyword arguments for ``kind``: its profile, and for sensor inputs the
    ``qos_overrides.<topic>.subscription.*`` parameters (reliability, durability, history, depth...),
    so a deployment can match a reliable or deeper sensor publisher without code."""
    kw: dict[str, Any] = {"qos_profile": qos_profile(kind)}
    if kind is QosKind.SENSOR:
        kw["qos_overriding_options"] = QoSOverridingOptions.with_default_policies()
    return kw


def kind_of_offered(reliability_name: str | None, durability_name: str | None) -> QosKind:
    """The kind a recorded publisher's offered QoS belongs to (policy names as rosbag2 metadata stores
    them, e.g. "BEST_EFFORT", "TRANSIENT_LOCAL"; None: not recorded, taken as reliable)."""
    if durability_name == "TRANSIENT_LOCAL":
        return QosKind.LATCHED
    if reliability_name == "BEST_EFFORT":
        return QosKind.SENSOR
    return QosKind.RELIABLE
