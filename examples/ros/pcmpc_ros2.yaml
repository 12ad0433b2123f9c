# pcmpc backup controller: parameters for a robot with a 2D lidar and wheel / VIO odometry.
# ROS 2:  pcmpc-ros2-node --ros-args --params-file examples/ros/pcmpc_ros2.yaml
# ROS 1:  pcmpc-ros1-node _params_file:=examples/ros/pcmpc_ros2.yaml   (same file)
# Every parameter, its unit and default: docs/ros.md. Missing ones take the defaults.
pcmpc_backup_controller:
  ros__parameters:
    # --- node ---
    rate_hz: 10.0                 # = 1 / model.sample_time_s
    stale_timeout_s: 0.5          # older scan / odometry -> zero-velocity command
    check_header_stamps: true     # needs the sensor and this node on synchronised clocks
    scan_topic: scan
    pointcloud_topic: ""          # e.g. /velodyne_points to add a 3D lidar (z band below)
    pointcloud_z_min_m: -0.3
    pointcloud_z_max_m: 0.3
    odom_topic: odom
    goal_topic: goal
    cmd_topic: cmd_vel
    path_topic: predicted_path
    diagnostics_topic: /diagnostics
    world_frame: ""               # "" = the odometry's header.frame_id
    command_frame: world          # world-aligned velocity (MAVROS convention) or body
    sensor_x_m: 0.0               # lidar position / yaw on the body
    sensor_y_m: 0.0
    sensor_yaw_rad: 0.0
    scan_max_nan_fraction: 0.5
    log_throttle_s: 2.0
    # --- controller (pcmpc.ControllerConfig, nested or dotted names) ---
    horizon_steps: 20
    model:
      velocity_gain: 1.0
      time_constant_s: 0.5
      sample_time_s: 0.1
    limits:
      lower_mps: [-1.0, -1.0, -1.0]
      upper_mps: [1.0, 1.0, 1.0]
    safety:
      distance_m: 0.7
    solver:
      method: penalty
      time_budget_s: 0.05
