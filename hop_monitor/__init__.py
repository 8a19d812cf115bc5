"""hop_monitor: power-hop stability monitoring for mining haul trucks.

Core (no ROS): ``truck`` (description), ``operating_point`` (docs/model.md §2),
``dynamics`` (§3), ``stability`` (§4 verdict), ``fastclass`` and ``margins``
(compiled Routh-Hurwitz tests, per-cycle scan and robust margin), ``estimator``
(input filters), ``monitor`` (the cycle). ROS 2 lives only in ``node`` and
``ros_*`` modules.
"""

__version__ = "0.1.0"
