# Issue 12 target "memory": pass alongside pillars with a forward sensor, then turn back across them.
name: pillars_turn_back
title: Pillars, then back across them (forward camera)
description: >-
  An 87° depth camera faces +y (the start heading). The vehicle flies up a line 1 m left of
  a row of three pillars (x = 1, y = 2, 4, 6) to (0, 7, 1), then gets a set-point (2, 1, 1)
  behind the row: the straight way back crosses the pillar at (1, 4), which has left the
  camera's view. Safe only with a memory of what was seen (and unseen space avoided).
expect: safe
start_m: [0.0, 0.0, 1.0]
start_yaw_rad: 1.575159   # +y, turned 0.25° so the pillars' clouds are not mirror-symmetric
waypoints: [[0.0, 7.0, 1.0], [2.0, 1.0, 1.0]]
switch_radius_m: 0.5
duration_s: 40.0
body_radius_m: 0.25
coverage_memory_s: 5.0
lidar: {preset: depth_camera_87}
obstacles:
  - {type: cylinder, center: [1.0, 2.0], radius: 0.3}
  - {type: cylinder, center: [1.0, 4.0], radius: 0.3}
  - {type: cylinder, center: [1.0, 6.0], radius: 0.3}
