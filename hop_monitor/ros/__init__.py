"""Everything that imports rclpy (nothing else in hop_monitor does).

``node``         ``hop_monitor_node``: a thin shell over ``monitor.pipeline``; subscribes every
                 ``monitor.INPUTS`` channel and publishes every ``monitor.OUTPUTS`` channel by its rule
``qos``          the registry's QoS kinds as rclpy profiles (``qos_profile``, ``subscription_qos``)
``messages``     rclpy messages from the registry's values, one builder per message type
``play_record``  ``hop-monitor play`` / ``record``: bags to and from live topics (rosbags writes)
``demo``         ``hop-monitor demo``: the live node on synthetic telemetry, echoed like ``ros2 topic echo``

Each module imports rclpy, so this package re-exports nothing: import the public names from their
module (``from hop_monitor.ros.qos import qos_profile``). Public API:
``node.HopMonitorNode``, ``node.main``; ``qos.qos_profile``, ``qos.subscription_qos``, ``qos.kind_of_offered``;
``messages.message_class``, ``messages.builder`` and the per-type builders; ``play_record.play``,
``play_record.record``, ``play_record.record_live_demo``, ``play_record.record_topics``,
``play_record.RecordTopic``, ``play_record.DEFAULT_RECORD``; ``demo.run_demo``, ``demo.TelemetryPublisher``,
``demo.spawn_node``, ``demo.stop_node``, ``demo.time_msg``, ``demo.ensure_local_discovery``.
"""

__all__: list[str] = []  # see above: the modules' own __all__
