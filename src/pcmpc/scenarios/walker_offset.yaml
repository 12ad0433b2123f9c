# As walker_head_on, but the person would pass 0.5 m to the side of the set-point.
base: walker_head_on
name: walker_offset
title: Walker passing 0.5 m aside
description: >-
  The vehicle holds (0, 0, 1); a person walks at 1.2 m/s from 7 m on +x along a line that
  misses the set-point by 0.5 m (inside d_s + body radius: the vehicle must still move).
walkers:
  - {generator: toward, target: [0.0, 0.0], speed_mps: 1.2, start_distance_m: 7.0, approach_bearing_rad: 0.0,
     lateral_offset_m: 0.5}
