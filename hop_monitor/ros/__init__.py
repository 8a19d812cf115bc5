"""Everything that imports rclpy (nothing else in hop_monitor does).

``node``         ``hop_monitor_node``: a thin shell over ``monitor.pipeline``
``play_record``  ``hop-monitor play`` / ``record``: bags to and from live topics (rosbags writes)
``demo``         ``hop-monitor demo``: the live node on synthetic telemetry, echoed like ``ros2 topic echo``
"""
