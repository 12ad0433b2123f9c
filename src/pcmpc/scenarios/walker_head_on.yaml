# Issue 12 target "people": the vehicle holds a set-point while one person walks at it.
name: walker_head_on
title: Walker head-on
description: >-
  The vehicle holds the set-point (0, 0, 1) while a person (a 0.25 m disc, a column seen at
  every height) starts 7 m away on +x and walks straight through the set-point at 1.2 m/s
  (normal walking speed). The vehicle must sidestep: no contact, clearance >= d_s - 5 cm.
expect: safe
start_m: [0.0, 0.0, 1.0]
goal: {position_m: [0.0, 0.0, 1.0]}
duration_s: 15.0
body_radius_m: 0.25
stop_at_goal: false
stuck_window_s: 0.0
lidar: {preset: default_360, angle_min_rad: -3.137229}
obstacles: []
walkers:
  - {generator: toward, target: [0.0, 0.0], speed_mps: 1.2, start_distance_m: 7.0, approach_bearing_rad: 0.0}
