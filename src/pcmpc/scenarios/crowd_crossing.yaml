# Issue 12 target "people": a crowd crossing the vehicle's area (seeded).
name: crowd_crossing
title: Crowd crossing
description: >-
  The vehicle holds (0, 0, 1) while 10 people cross a 12 x 12 m square around it from side
  to side and back at 0.5-1.5 m/s (seed 1); no one starts within 1 m of the vehicle's body.
expect: safe
start_m: [0.0, 0.0, 1.0]
goal: {position_m: [0.0, 0.0, 1.0]}
duration_s: 30.0
body_radius_m: 0.25
stop_at_goal: false
stuck_window_s: 0.0
lidar: {preset: default_360, angle_min_rad: -3.137229}
obstacles: []
walkers:
  - {generator: crowd, n: 10, seed: 1, area_m: [-6.0, 6.0, -6.0, 6.0], speed_range_mps: [0.5, 1.5], keep_clear_m: 1.0}
