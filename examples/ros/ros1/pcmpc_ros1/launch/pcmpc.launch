<!-- roslaunch pcmpc_ros1 pcmpc.launch [params:=FILE] [cmd:=TOPIC]
     Parameters: the ROS 2 style file (shared with the ROS 2 node), then the private
     parameters below, which override it (nested names: safety/distance_m). -->
<launch>
  <arg name="params" default="$(dirname)/../../../pcmpc_ros2.yaml"/>
  <arg name="cmd" default="/mavros/setpoint_velocity/cmd_vel"/>
  <node pkg="pcmpc_ros1" type="pcmpc_ros1_node" name="pcmpc_backup_controller" output="screen" required="false">
    <param name="params_file" value="$(arg params)"/>
    <rosparam>
      stale_timeout_s: 0.5
      safety: {distance_m: 0.7}
    </rosparam>
    <remap from="cmd_vel" to="$(arg cmd)"/>
  </node>
</launch>
