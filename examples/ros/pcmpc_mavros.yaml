# pcmpc backup controller in front of MAVROS (PX4 / ArduPilot offboard velocity control).
#   pcmpc-ros2-node --ros-args --params-file examples/ros/pcmpc_mavros.yaml
# The planner publishes its waypoint on /pcmpc/goal (geometry_msgs/PoseStamped, frame map);
# pcmpc streams world-aligned (ENU, frame map) velocity set-points to MAVROS at 20 Hz;
# MAVROS' own offboard timeout then stops the vehicle if pcmpc dies.
pcmpc_backup_controller:
  ros__parameters:
    rate_hz: 20.0
    model.sample_time_s: 0.05
    model.time_constant_s: 0.5
    horizon_steps: 40              # 2 s at 0.05 s
    solver.time_budget_s: 0.03     # < 1 / rate_hz
    stale_timeout_s: 0.3
    scan_topic: /scan
    odom_topic: /mavros/local_position/odom     # pose in map, twist in base_link (converted)
    goal_topic: /pcmpc/goal
    cmd_topic: /mavros/setpoint_velocity/cmd_vel
    path_topic: /pcmpc/predicted_path
    world_frame: map
    command_frame: world
    limits.lower_mps: [-2.0, -2.0, -0.5]
    limits.upper_mps: [2.0, 2.0, 0.5]
    safety.distance_m: 0.8
