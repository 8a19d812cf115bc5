<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hop_monitor</name>
  <version>0.1.0</version>
  <description>Onboard power-hop (pitch/bounce flutter) stability monitor for mining haul trucks: 3-DOF eigenvalue margin, safe-speed advisory, diagnostics, bag replay and sensitivity study.</description>
  <maintainer email="maintainers@hop-monitor.invalid">hop_monitor maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages: keys are package names of the Jazzy distribution (rosdistro jazzy/distribution.yaml),
       apt ros-jazzy-* on Ubuntu 24.04 noble. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python packages: rosdep keys of rosdistro rosdep/python.yaml. These resolve to the apt
       package of the same name on Ubuntu (noble included). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- No apt package: these keys resolve only through pip (rosdep's pip installer; on Ubuntu 24.04
       it needs PIP_BREAK_SYSTEM_PACKAGES=1, see README "Install"). filterpy runs the node's
       Kalman filters (estimator.backend: filterpy, the node's default). -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-filterpy-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
