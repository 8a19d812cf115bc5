"""ament_python packaging for hop_monitor (works with colcon and with pip)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "hop_monitor"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    # ROS 2 packages (rclpy, messages) come from the ROS install or the PyPI
    # ros-* wheels (requirements/ros.txt); only plain Python deps here.
    install_requires=["setuptools", "numpy", "scipy", "numba", "filterpy", "pyyaml", "rosbags", "tqdm", "matplotlib"],
    zip_safe=True,
    maintainer="hop_monitor maintainers",
    maintainer_email="maintainers@hop-monitor.invalid",
    description="Power-hop stability monitor for mining haul trucks (ROS 2).",
    license="Apache-2.0",
    tests_require=["pytest", "hypothesis", "mcap", "mcap-ros2-support"],
    entry_points={
        "console_scripts": [
            "hop_monitor_node = hop_monitor.ros.node:main",
            "hop-monitor = hop_monitor.cli:main",
        ],
    },
)
