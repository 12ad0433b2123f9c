# Paper scenario A with a partial field of view (issue 12 target): preset sick_180.
base: A
name: A_180
title: Scenario A, sick_180 sensor
description: >-
  Scenario A seen by the sick_180 preset (pcmpc.sim.lidar), facing the direction of
  travel (+y, turned 0.25° so that clouds of obstacles dead ahead are not mirror-symmetric).
  The unseen-space check counts predicted positions outside the space the sensor saw in
  the last 3 s.
expect: safe
start_yaw_rad: 1.575159
coverage_memory_s: 3.0
lidar: {preset: sick_180}
