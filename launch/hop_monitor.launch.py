"""Start the hop_monitor node: ``ros2 launch hop_monitor hop_monitor.launch.py [ARG:=VALUE ...]``.

Arguments (``ros2 launch hop_monitor hop_monitor.launch.py --show-args``):

  params_file   ROS 2 params YAML for the node (default: the installed reference truck)
  namespace     namespace of the node (default: none)
  use_sim_time  true to follow /clock (default: false)
  log_level     debug, info, warn, error or fatal (default: info)

use_sim_time goes to the node as ``-p use_sim_time:=...`` (a launch_ros Parameter description),
not as a parameter dictionary: launch_ros writes a dictionary to a temporary params file holding
only that one key, keyed by the node's full name, which the node would have to layer with the truck
file; one ``-p`` is simpler and what a user would type.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch.substitutions import PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import Parameter
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    default_params = PathJoinSubstitution([FindPackageShare('hop_monitor'), 'config', 'reference_truck.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=default_params,
            description="ROS 2 params YAML for the node. Its section key must apply to the node's full "
                        "name: '/**/hop_monitor:' (the shipped files: any namespace), '/truck7/hop_monitor:', "
                        "or '/**:'; a bare 'hop_monitor:' means /hop_monitor only, and the node refuses a "
                        "file that does not apply to it. Default: the installed reference 250-ton truck."),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description="Namespace of the node, e.g. truck7 (topics become /truck7/hop_monitor/...). "
                        "Default: none."),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='true to take time from /clock (bag replay, simulation); false for wall time.'),
        DeclareLaunchArgument(
            'log_level', default_value='info',
            description='Node log level: debug, info, warn, error or fatal.'),
        Node(
            package='hop_monitor',
            executable='hop_monitor_node',
            name='hop_monitor',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                Parameter('use_sim_time', LaunchConfiguration('use_sim_time'), value_type=bool),
            ],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            output='screen',
            emulate_tty=True,
        ),
    ])
