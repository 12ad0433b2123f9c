# Paper scenario A (section VI): one cylinder between the start and the set-point.
# The paper gives the cylinder's position, not its size: radius 0.5 m is our choice.
name: A
title: One cylinder ahead
description: >-
  A vertical cylinder (radius 0.5 m) at (0, 2.5) on the straight line from the start to
  the set-point (0, 5, 2). The vehicle must go around it and reach the set-point.
expect: reached
start_m: [0.0, 0.0, 0.0]
goal: {position_m: [0.0, 5.0, 2.0], velocity_mps: [0.0, 0.0, 0.0]}
duration_s: 40.0
goal_tolerance_m: 0.1
body_radius_m: 0.25
lidar:
  num_beams: 360
  max_range_m: 10.0
  # Beams start a quarter degree off -pi: the cloud of a cylinder dead ahead is then not
  # mirror-symmetric about the line of flight. An exactly symmetric cloud makes the
  # straight path a saddle point where any local method stays (it stops in front); a
  # real sensor never produces one (the paper's simulation had noise).
  angle_min_rad: -3.137229
  range_noise_std_m: 0.0
obstacles:
  - {type: cylinder, center: [0.0, 2.5], radius: 0.5}
