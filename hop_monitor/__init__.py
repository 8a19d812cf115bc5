"""hop_monitor: power-hop stability monitoring for mining haul trucks.

The packages are the layers, and data flows one way through them
(config -> operating point -> matrices -> eigenvalues -> verdict -> outputs):

``model``    the physics, ROS-free: truck description and the parameter schema, operating point
             (docs/model.md §2), M/C/K (§3), verdict (§4), the compiled Routh-Hurwitz kernels and margins.
``monitor``  the onboard cycle, ROS-free: the inputs and outputs (channel registry), input filters,
             hysteresis, status text, the cycle pipeline.
``bags``     rosbag2 I/O without ROS: synthetic telemetry, the offline replay, results bags.
``study``    the offline sensitivity sweep and its plots.
``ros``      everything that imports rclpy: the node, play/record, the live demo.

``cli`` is ``hop-monitor``; ``errors`` and ``staging`` are shared by every layer.
"""

__version__ = "0.1.0"
