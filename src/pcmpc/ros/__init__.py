"""ROS integration of pcmpc: ROS 2 (rclpy) and ROS 1 (rospy) nodes.

All the logic (message -> numpy conversion, staleness, parameter mapping, the control
loop) lives in :mod:`pcmpc.ros.common`, which imports no ROS package and is unit-tested
without one. :mod:`pcmpc.ros.ros2_node` and :mod:`pcmpc.ros.ros1_node` only wire
messages to it. Importing this package imports no middleware. See docs/ros.md.
"""

__all__: list[str] = []
