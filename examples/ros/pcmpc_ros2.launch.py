"""ROS 2 launch file for the pcmpc backup controller (pip-installed console script).

    ros2 launch examples/ros/pcmpc_ros2.launch.py
    ros2 launch examples/ros/pcmpc_ros2.launch.py params:=examples/ros/pcmpc_mavros.yaml

pcmpc is a pip package, not an ament package, so the node is started as a process
(``pcmpc-ros2-node``) rather than with launch_ros' Node(package=...). Needs the ``launch``
package of a ROS 2 installation (it is not among the PyPI wheels pcmpc pins).
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration


def generate_launch_description():
    default = str(Path(__file__).with_name("pcmpc_ros2.yaml"))
    return LaunchDescription([
        DeclareLaunchArgument("params", default_value=default, description="ROS 2 parameter file"),
        ExecuteProcess(
            cmd=["pcmpc-ros2-node", "--ros-args", "--params-file", LaunchConfiguration("params"),
                 "-r", "cmd_vel:=/mavros/setpoint_velocity/cmd_vel"],
            output="screen",
        ),
    ])
