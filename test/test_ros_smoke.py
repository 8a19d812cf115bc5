"""rclpy imports and talks over real DDS here (LOCALHOST discovery, private domain)."""

from __future__ import annotations

import os
import time

import pytest

pytestmark = pytest.mark.ros


def test_rclpy_node_pub_sub_on_loopback():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        pub_node = rclpy.create_node("smoke_pub", context=ctx)
        sub_node = rclpy.create_node("smoke_sub", context=ctx)
        got: list[float] = []
        sub_node.create_subscription(Float64, "smoke", lambda m: got.append(m.data), 10)
        pub = pub_node.create_publisher(Float64, "smoke", 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(pub_node)
        ex.add_node(sub_node)
        deadline = time.monotonic() + 15
        while not got and time.monotonic() < deadline:
            pub.publish(Float64(data=4.25))
            ex.spin_once(timeout_sec=0.05)
        assert got and got[0] == 4.25
        assert rclpy.get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
        ex.shutdown()
        pub_node.destroy_node()
        sub_node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
