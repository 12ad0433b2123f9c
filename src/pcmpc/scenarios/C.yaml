# Paper scenario C (section VI): a maze of walls. The layout is our choice: a 6 m wide
# corridor crossed by three rows of walls, each leaving a 2 m opening, alternating
# right / left / right of the centre line, 2.5 m apart.
name: C
title: Maze of walls
description: >-
  A corridor between walls at x = -3 and x = 3, crossed at y = 2.5, 5 and 7.5 by walls
  that leave 2 m openings centred at x = 0.6, -0.6 and 0.6. The vehicle must thread
  through the openings to the set-point (0, 10, 2).
expect: reached
start_m: [0.0, 0.0, 0.0]
goal: {position_m: [0.0, 10.0, 2.0], velocity_mps: [0.0, 0.0, 0.0]}
duration_s: 60.0
goal_tolerance_m: 0.1
body_radius_m: 0.25
lidar:
  num_beams: 360
  max_range_m: 10.0
  angle_min_rad: -3.137229
  range_noise_std_m: 0.0
obstacles:
  - {type: wall, start: [-3.0, -1.0], end: [-3.0, 11.0], thickness: 0.2}
  - {type: wall, start: [3.0, -1.0], end: [3.0, 11.0], thickness: 0.2}
  - {type: wall, start: [-3.0, 2.5], end: [-0.4, 2.5], thickness: 0.2}
  - {type: wall, start: [1.6, 2.5], end: [3.0, 2.5], thickness: 0.2}
  - {type: wall, start: [-3.0, 5.0], end: [-1.6, 5.0], thickness: 0.2}
  - {type: wall, start: [0.4, 5.0], end: [3.0, 5.0], thickness: 0.2}
  - {type: wall, start: [-3.0, 7.5], end: [-0.4, 7.5], thickness: 0.2}
  - {type: wall, start: [1.6, 7.5], end: [3.0, 7.5], thickness: 0.2}
