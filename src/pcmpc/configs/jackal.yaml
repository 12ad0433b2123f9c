# A Clearpath Jackal (differential drive) for `pcmpc bench-worlds --plant diff_drive` and
# ground deployments: the diff_drive model in the OCP, the Jackal's 0.508 x 0.430 m
# footprint (covered by 2 circles of 0.25 m, docs/design.md "Footprints"), d_s measured
# from the footprint. Load with pcmpc.load_config(...) or `--config jackal`.
horizon_steps: 20                 # 2 s at 0.1 s
model:
  kind: diff_drive
  sample_time_s: 0.1
  velocity_gain: 1.0
  time_constant_s: 0.5            # speed lag (a conservative stand-in for the base's response)
  diff_drive:
    # Forward only. Reverse (e.g. -0.5) is safe with the perception section below: it
    # backs only into space the lidar observed before (behind the base is the 270-degree
    # scanner's blind wedge), but on the 30 BARN worlds it gains the pinned worlds and
    # loses as many others, where the base backs toward a waypoint behind and stops at
    # the edge of what memory has seen (25/30 at -0.1, 22/30 at -0.05 and -0.25; forward only
    # 26/30; docs/results_ground.md, "Reverse into the blind wedge").
    speed_min_mps: 0.0
    speed_max_mps: 1.0            # below the Jackal's 2.0 m/s
    yaw_rate_max_radps: 2.0
footprint:
  kind: polygon                   # default vertices: the Jackal's rectangle
safety:
  # The clearance of the footprint's covering circles: the narrowest BARN passages leave
  # 0.37 m for the centre, i.e. 0.12 m beside the 0.25 m side circles; 0.08 m plus the
  # cloud's and the memory's 1 cm spacings keeps 2 cm of that.
  distance_m: 0.08
cost_to_go:
  # The terminal heading term of pcmpc.ground_terminal (docs/results_ground.md, "A heading
  # to go"): at rest with the waypoint beside or behind, u = 0 is a stationary point of the
  # unicycle's cost; w_h sin^2((theta_N - phi) / 2) prices ending the horizon facing away
  # from it (where nothing blocks the way to it).
  heading_weight: 50.0
perception:
  memory:
    # Long enough to back out the way the base came: a pocket 1.5 m deep entered at the
    # planner's 0.8 m/s and left at -0.5 m/s is 3.25 s/m x 1.5 m = 5 s, plus the time
    # spent stopping and turning in it (the default 3 s let the space behind expire).
    memory_s: 8.0
  unknown_space:
    # The OCP gives the rear covering circle (centre 0.127 m behind the origin) no room
    # behind its place unless memory has seen it: the current disc is 0.127 + d_u
    # (clearance_m 0.15) and the remembered regions keep no disc; the side-aware check
    # then lets the origin move inside the body back to the rear circle's centre
    # (perception.pipeline.rear_strip_length_m). Without this, a reverse planned into a
    # remembered disc is refused by the check and the base brakes, step after step.
    self_radius_m: 0.277
    # d_u stays 0.15 m (the default 0.28 m is for holonomic bodies that slide along the
    # edge of their view; a diff-drive base moves along its heading, the view's axis).
    clearance_m: 0.15
    remembered_self_discs: false
solver:
  initial_penalty: 10000.0        # as ground_robot.yaml (goals 10 m away)
  time_budget_s: 0.05
