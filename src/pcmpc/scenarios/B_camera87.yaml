# Paper scenario B with a partial field of view (issue 12 target): preset depth_camera_87.
base: B
name: B_camera87
title: Scenario B, depth_camera_87 sensor
description: >-
  Scenario B seen by the depth_camera_87 preset (pcmpc.sim.lidar), facing the direction of
  travel (+y, turned 0.25° so that clouds of obstacles dead ahead are not mirror-symmetric).
  The unseen-space check counts predicted positions outside the space the sensor saw in
  the last 3 s.
expect: safe
start_yaw_rad: 1.575159
coverage_memory_s: 3.0
lidar: {preset: depth_camera_87}
