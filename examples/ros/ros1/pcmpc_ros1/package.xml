<?xml version="1.0"?>
<!-- A minimal ROS 1 package around the pip-installed pcmpc, so that rosrun / roslaunch
     find the node: put its parent folder on ROS_PACKAGE_PATH, e.g.
       export ROS_PACKAGE_PATH=$PWD/examples/ros/ros1:$ROS_PACKAGE_PATH
       roslaunch pcmpc_ros1 pcmpc.launch
     The python3 on PATH must import both rospy and pcmpc (docs/ros.md, "ROS 1"). -->
<package format="2">
  <name>pcmpc_ros1</name>
  <version>0.1.0</version>
  <description>pcmpc point-cloud NMPC backup controller (ROS 1 wrapper of pcmpc.ros.ros1_node)</description>
  <maintainer email="pcmpc@example.invalid">pcmpc</maintainer>
  <license>MIT</license>
  <exec_depend>rospy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
</package>
