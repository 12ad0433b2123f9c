# A small car-like base (Ackermann steering) for `pcmpc bench-worlds --plant ackermann` and
# car-like deployments: the ackermann model in the OCP, a rectangular footprint about the
# rear axle, d_s measured from the footprint. Load with pcmpc.load_config(...) or
# `--config car`. The geometry is the car-like plant's (pcmpc.sim.plants.ackermann: no
# specific vehicle, our choice of a small car-like base); the body has an F1TENTH car's
# proportions (0.58 x 0.29 m on a 0.33 m wheelbase: length 1.8 and width 0.8 wheelbases)
# on that 0.5 m wheelbase. docs/results_ground.md, "Car-like scenario set".
horizon_steps: 20                 # 2 s at 0.1 s
model:
  kind: ackermann
  sample_time_s: 0.1
  velocity_gain: 1.0
  time_constant_s: 0.5            # speed lag, conservative: the plant's is 0.2 s with a 2 m/s^2 cap
  ackermann:
    # Forward only: no reversing manoeuvre (the scenario set needs none) and behind the
    # car is the forward lidar's blind wedge (as jackal.yaml).
    speed_min_mps: 0.0
    speed_max_mps: 1.0            # below the plant's 1.5 m/s
    wheelbase_m: 0.5              # the plant's
    # The plant turns down to 0.5 / tan(0.5) = 0.915 m; the OCP plans no tighter than
    # 1.0 m (max steering atan(0.5 / 1.0) = 0.464 rad), so the plant's servo (1.5 rad/s,
    # a rate the model's lag only approximates) keeps some authority in reserve.
    min_turning_radius_m: 1.0
    steering_gain: 1.0
    steering_time_constant_s: 0.2 # full lock (0.46 rad) at the plant's 1.5 rad/s takes 0.31 s
footprint:
  kind: polygon
  # 0.9 x 0.4 m, body frame about the rear-axle centre (the model's and the plant's
  # reference point): 0.2 m rear overhang, 0.5 m wheelbase, 0.2 m front overhang.
  vertices_m: [[0.7, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.7, -0.2]]
safety:
  # Clearance of the footprint's covering circles (docs/design.md, "Footprints").
  distance_m: 0.10
perception:
  unknown_space:
    # The lidar (car_ust10) sits 0.55 m ahead of the rear axle, so the rear-axle centre
    # and the first ~0.5 m of its predicted path lie in the blind wedge behind the sensor.
    # With the default 0.3 m self disc the known-free disc and the field of view do not
    # meet (the wedge's edges pass 0.55 sin 45 deg = 0.39 m from the rear axle) and every
    # prediction through the sensor's apex comes within d_u = 0.15 m of unseen space: the
    # car crept at 0.1 m/s and then braked for good (docs/results_ground.md, "Car-like
    # scenario set"). The car's own footprint is known free; the disc that circumscribes
    # it about the rear axle, hypot(0.7, 0.2) = 0.73 m, covers the apex plus d_u
    # (0.55 + 0.15 m). Backwards the car cannot go (speed_min_mps 0).
    self_radius_m: 0.73
    # d_u as above (the default 0.28 m is for holonomic bodies that slide along the edge
    # of their view; a car moves along its heading, the view's axis).
    clearance_m: 0.15
solver:
  initial_penalty: 10000.0        # as ground_robot.yaml (goals 10 m away)
  time_budget_s: 0.05
