"""QoS kinds (``monitor.QOS_POLICIES``) as the rosbags ``Qos`` that rosbag2 metadata stores (no ROS imports).

The policies are declared once, in ``monitor.channels``; ``ros.qos`` turns them into rclpy profiles,
this module into the offered QoS a bag's topic carries.
"""

from __future__ import annotations

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ..monitor import QOS_POLICIES, QosKind

__all__ = ["rosbags_qos"]

_INF = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE (rmw/time.h): INT64_MAX ns as sec + nsec


def rosbags_qos(kind: QosKind) -> Qos:
    """A publisher's offered QoS of ``kind`` as Jazzy's ``ros2 bag record`` stores it: what graph discovery
    reports (rmw_get_publishers_info_by_topic), i.e. history ``unknown`` and depth 0 (discovery does not carry
    them: the policy's depth is the node's queue, not stored), infinite durations, automatic liveliness."""
    policy = QOS_POLICIES[kind]
    return Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE if policy.reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if policy.transient_local else QosDurability.VOLATILE,
               _INF, _INF, QosLiveliness.AUTOMATIC, _INF, False)
