"""ROS integration of pcmpc: ROS 2 (rclpy) and ROS 1 (rospy) nodes.

By role, none of them importing a ROS package:

* :mod:`pcmpc.ros.params` — the parameter schema (names, types, defaults, units,
  validation, the dotted ControllerConfig fields) and parameter files;
* :mod:`pcmpc.ros.messages` — message conversion to and from numpy / pcmpc types, duck
  typed on the message fields (also used by :mod:`pcmpc.replay` for bags);
* :mod:`pcmpc.ros.loop` — the control loop: staleness, the hover command, throttled
  logs, the diagnostics.

:mod:`pcmpc.ros.ros2_node` and :mod:`pcmpc.ros.ros1_node` only wire topics, timers and
parameters to them. Importing this package imports no middleware. See docs/ros.md.
"""

__all__: list[str] = []
