# Ground robot (planar, Jackal-sized), for `pcmpc bench-worlds` and ground deployments.
# Load with pcmpc.load_config(...) or `--config ground_robot`. Same core, same model:
# the holonomic first-order velocity model restricted to the plane. Reasons for every
# number: docs/results_worlds.md, "Ground-robot configuration".
horizon_steps: 20                 # 2 s at 0.1 s, as the paper
model:
  velocity_gain: 1.0
  time_constant_s: 0.5            # the paper's tau_v: braking from 1.41 m/s takes ~0.7 m, inside the horizon
  sample_time_s: 0.1
weights:
  # z position / velocity / input weights 0: the plane is all there is.
  state: [2.0, 2.0, 0.0, 8.0, 8.0, 0.0]
  input: [1.0, 1.0, 0.0]
  input_rate: [20.0, 20.0, 0.0]
limits:
  # Per-axis box in the vehicle frame: |v| <= 1.41 m/s on a diagonal, below the
  # Jackal's 2.0 m/s. z locked: no vertical velocity reference at all.
  lower_mps: [-1.0, -1.0, 0.0]
  upper_mps: [1.0, 1.0, 0.0]
safety:
  # Jackal footprint 0.508 x 0.430 m: circumscribed radius 0.332 m; d_s = that + 1.8 cm,
  # so the whole footprint keeps clear of every point in any heading. The narrowest
  # BARN passages leave 0.37 m of clearance for the centre.
  distance_m: 0.35
solver:
  # Only what this robot relies on; tolerances and caps are the core's (pcmpc.config).
  # c0 = 1e4, explicit because the BARN results depend on it: goals 10 m away make the
  # set-point cost ~100x larger than in the paper's scenarios, and with c0 = 100 the first
  # iterate runs through rows of cylinders and the penalty method settles between two of
  # them, violating d_s by up to 0.15 m (docs/results_worlds.md, "Why c₀ = 1e4").
  initial_penalty: 10000.0
  time_budget_s: 0.05             # half the 0.1 s period
