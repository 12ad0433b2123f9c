# Paper scenario B (section VI): an impassable wall. Length and thickness are our choice:
# 20 m long, so no way around it is within the lidar's 10 m range from the start.
name: B
title: Impassable wall
description: >-
  A wall across the whole field at y = 2.5 (20 m long, 0.2 m thick) between the start
  and the set-point (0, 4, 2). There is no path: the vehicle must stop in front of the
  wall, at d_s, stable, without passing it or touching it.
expect: stopped
start_m: [0.0, 0.0, 0.0]
goal: {position_m: [0.0, 4.0, 2.0], velocity_mps: [0.0, 0.0, 0.0]}
duration_s: 30.0
goal_tolerance_m: 0.1
body_radius_m: 0.25
lidar:
  num_beams: 360
  max_range_m: 10.0
  angle_min_rad: -3.137229
  range_noise_std_m: 0.0
obstacles:
  - {type: wall, start: [-10.0, 2.5], end: [10.0, 2.5], thickness: 0.2}
