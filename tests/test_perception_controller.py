"""The perception layer in the loop (BackupController with stamps): moving obstacles,
partial fields of view and unknown space, memory, latency — closed-loop regressions on
seeded scenarios and a property test, each against an independent check (the simulator's
true geometry and its own coverage test, or a brute-force polar test written here)."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmpc import BackupController, CommandStatus, ControllerConfig, LaserScan
from pcmpc.perception.pipeline import OWN_POSITION_M
from pcmpc.sim.lidar import Lidar
from pcmpc.sim.plants import make_plant
from pcmpc.sim.runner import run_closed_loop
from pcmpc.sim.scenario import resolve_scenario

D_S = ControllerConfig().safety.distance_m
OFF = ControllerConfig(perception={"enabled": False})


def _run(name, cfg=None, plant="kinematic", **run_changes):
    cfg = cfg or ControllerConfig()
    scen = resolve_scenario(name)
    run = dataclasses.replace(scen.run, **run_changes) if run_changes else scen.run
    return run_closed_loop(scen.world, BackupController(cfg), make_plant(plant, cfg.model),
                           Lidar(scen.lidar, np.random.default_rng(0)), scen.waypoint_source(), scen.start_m, run,
                           start_yaw_rad=scen.start_yaw_rad, name=scen.name)


@pytest.mark.parametrize("name", ["walker_head_on", "walker_offset", "crowd_crossing"])
def test_walkers_are_avoided_with_tracking_and_not_without(name):
    body = resolve_scenario(name).run.body_radius_m
    on = _run(name)
    surface = float(np.min(on.moving_clearance_m)) + body
    assert not np.any(on.contact) and on.termination.value != "collision"
    # Target: the centre stays d_s - 5 cm from every walker surface (walkers <= 1.5 m/s).
    assert surface >= D_S - 0.05, surface
    off = _run(name, OFF)
    surface_off = float(np.min(off.moving_clearance_m)) + body
    # Today's behaviour (each scan a static world) lets them come well inside d_s.
    assert surface_off < D_S - 0.1, surface_off


def test_static_walls_are_not_taken_for_moving_obstacles():
    # Scenario C threads openings in walls: wall ends seen edge-on make small clusters whose
    # centroids slide with the view. They must not cost clearance to the static walls.
    log = _run("C")
    assert log.termination.value == "reached"
    assert float(np.min(log.min_lidar_distance_m)) >= D_S - 0.01


def test_memory_keeps_obstacles_that_left_the_view():
    # A forward camera passes three pillars, then the set-point lies behind them. Without
    # perception the vehicle flies back into a pillar; with it, it never enters unseen space
    # (a holonomic vehicle whose camera never turns refuses to back into it: it stays put).
    off = _run("pillars_turn_back", OFF)
    assert off.termination.value == "collision"
    on = _run("pillars_turn_back")
    assert on.termination.value != "collision" and not np.any(on.contact)
    assert int(np.sum(on.unseen_entries)) == 0


@pytest.mark.parametrize("name", ["A_270", "A_180", "A_camera87", "C_270"])
def test_partial_fields_of_view_never_plan_into_unseen_space(name):
    # The simulator's own coverage check (true ranges of the scans in the window) counts
    # predicted positions outside what the sensor truly observed.
    log = _run(name)
    assert int(np.sum(log.unseen_entries)) == 0
    assert log.termination.value != "collision"


@pytest.mark.parametrize("latency", [0.05, 0.1, 0.15])
def test_latency_is_compensated(latency):
    # Scan taken `latency` before it reaches the controller (stamped with its time): the
    # clearance stays within 1 cm of d_s on the kinematic plant (the controller's model).
    log = _run("A", scan_latency_s=latency)
    assert log.termination.value == "reached"
    assert float(np.min(log.min_true_distance_m)) >= D_S - 0.01


def _observed(points, angle_min, inc, ranges, range_max, self_radius):
    """Brute-force polar test of a single scan's observed region (REP 117 beams), sensor at
    the origin: inside the self disc, or at a bearing some beam covers and no farther than
    that beam saw (its return, range_max for +inf, nothing for NaN)."""
    out = np.zeros(len(points), dtype=bool)
    for i, (x, y) in enumerate(points):
        r = math.hypot(x, y)
        if r <= self_radius:
            out[i] = True
            continue
        a = math.atan2(y, x)
        for b, rb in enumerate(ranges):
            beam = angle_min + b * inc
            if abs(math.remainder(a - beam, 2 * math.pi)) <= 0.5 * inc + 1e-12:
                seen = range_max if math.isinf(rb) and rb > 0 else (0.0 if math.isnan(rb) else min(rb, range_max))
                if r <= seen:
                    out[i] = True
                    break
    return out


@settings(max_examples=25, deadline=None)
@given(
    span_deg=st.sampled_from([87.0, 180.0, 270.0]),
    heading=st.floats(-math.pi, math.pi),
    goal_bearing=st.floats(-math.pi, math.pi),
    wall=st.floats(0.5, 3.0),
    nan_fraction=st.floats(0.0, 0.3),
    seed=st.integers(0, 2**31 - 1),
)
def test_no_predicted_position_in_unseen_space(span_deg, heading, goal_bearing, wall, nan_fraction, seed):
    # A vehicle at rest with a partial scan (a wall `wall` m away in some directions, no
    # return elsewhere, NaN dropouts): every predicted position of the command lies in the
    # space the scan observed (or the vehicle's own disc), whatever the set-point.
    rng = np.random.default_rng(seed)
    n = int(span_deg) * 2 + 1
    inc = math.radians(span_deg) / (n - 1)
    angle_min = heading - math.radians(span_deg) / 2
    ranges = np.where(rng.random(n) < 0.5, wall + rng.uniform(0, 2, n), np.inf)
    ranges[rng.random(n) < nan_fraction] = np.nan
    scan = LaserScan(ranges, angle_min_rad=angle_min, angle_increment_rad=inc, range_min_m=0.05, range_max_m=8.0)
    ctrl = BackupController(ControllerConfig())
    goal = 4.0 * np.array([math.cos(goal_bearing), math.sin(goal_bearing), 0.0])
    cmd = ctrl.step([0, 0, 0], goal, scan, position_m=[0, 0, 0], stamp_s=1.0)
    # Only the vehicle's own position counts as observed without a beam (the self disc
    # moves with the vehicle: counting it would allow creeping backwards).
    P = cmd.predicted_positions_m[:, :2]
    inside = _observed(P, angle_min, inc, ranges, 8.0, OWN_POSITION_M)
    assert inside.all(), (cmd.status, P[~inside])


def test_recovery_at_a_wall_does_not_back_into_the_blind_sector():
    # The case: a 270-degree scanner, a wall 0.6 m ahead (inside d_s). Without the
    # unknown-space policy RECOVERY backs straight into the 90-degree sector no beam has seen.
    n = 1081
    angle_min, inc = -0.75 * math.pi, 1.5 * math.pi / (n - 1)
    a = angle_min + inc * np.arange(n)
    with np.errstate(divide="ignore"):
        ranges = np.where(np.cos(a) > 0.05, 0.6 / np.cos(a), np.inf)
    ranges = np.where(ranges > 10.0, np.inf, ranges)
    scan = LaserScan(ranges, angle_min_rad=angle_min, angle_increment_rad=inc, range_min_m=0.02, range_max_m=10.0)
    old = BackupController(OFF).step([0, 0, 0], [-3.0, 0.0, 0.0], scan, position_m=[0, 0, 0], stamp_s=0.0)
    assert old.velocity_mps[0] < -0.5  # today: straight back, into the blind sector
    cmd = BackupController().step([0, 0, 0], [-3.0, 0.0, 0.0], scan, position_m=[0, 0, 0], stamp_s=0.0)
    P = cmd.predicted_positions_m[:, :2]
    assert _observed(P, angle_min, inc, ranges, 10.0, OWN_POSITION_M).all(), (cmd.status, P)
    assert cmd.status in (CommandStatus.RECOVERY, CommandStatus.OPTIMAL, CommandStatus.SAFE_SUBOPTIMAL,
                          CommandStatus.FALLBACK)


def test_young_moving_points_rank_with_the_predictions_in_the_decision():
    # The split the decision uses (controller._YoungPoints): per constrained step, the
    # violation against the structure alone and against the young points alone, checked
    # against a brute-force numpy distance written here; _violations then puts the
    # structure in the static rank and the young points with the predictions.
    from pcmpc.controller import _YoungPoints
    from pcmpc.problem import FIRST_CONSTRAINED_STEP, Problem

    rng = np.random.default_rng(28)  # an instance where young points are the nearer ones in some early steps
    cfg = ControllerConfig()
    static = rng.uniform(-2.0, 2.0, (80, 2))
    mask = np.zeros(80, dtype=bool)
    mask[rng.choice(80, 12, replace=False)] = True
    problem = Problem.build(cfg, [0.5, 0.2, 0.0], [3.0, 0.0, 0.0], static)
    u = rng.uniform(-1, 1, (cfg.horizon_steps, 3))
    P, _ = problem.predict(u)
    young = _YoungPoints.split(static, mask)
    s_viol, y_viol = young.violations(P, problem.distance_m)
    d = problem.distance_m
    for pts, got in ((static[~mask], s_viol), (static[mask], y_viol)):
        gap = np.hypot(P[FIRST_CONSTRAINED_STEP:, None, 0] - pts[:, 0], P[FIRST_CONSTRAINED_STEP:, None, 1] - pts[:, 1])
        np.testing.assert_allclose(got, np.maximum(0.0, d - gap.min(axis=1)), atol=1e-12)
    ctrl = BackupController(cfg)
    unseen, st_rank, pred_rank = ctrl._violations(problem, u, None, young)
    # the first safety.moving_near_term_s (0.5 s: steps 2..5, rows 0..3) of the young
    # points rank with the structure, per step the larger violation; the rest below
    near = 5 - FIRST_CONSTRAINED_STEP + 1
    np.testing.assert_allclose(st_rank[:near], np.maximum(s_viol, y_viol)[:near], atol=1e-12)
    np.testing.assert_allclose(st_rank[near:], s_viol[near:], atol=1e-12)
    np.testing.assert_allclose(pred_rank[near:], y_viol[near:], atol=1e-12)  # no moving obstacles here
    assert not pred_rank[:near].any()
    assert y_viol[near:].any() and (y_viol[:near] > s_viol[:near]).any()  # the instance tests both parts
    # with moving_near_term_s 0 every young point ranks with the predictions
    flat = BackupController(cfg.replace(safety=dataclasses.replace(cfg.safety, moving_near_term_s=0.0)))
    _, st0, pred0 = flat._violations(problem, u, None, young)
    np.testing.assert_allclose(st0, s_viol, atol=1e-12)
    np.testing.assert_allclose(pred0, y_viol, atol=1e-12)
    # without the split every point is static
    _, st_all, pred_none = ctrl._violations(problem, u, None)
    np.testing.assert_allclose(st_all, np.maximum(s_viol, y_viol), atol=1e-9)
    assert not pred_none.any()


def test_sensor_ahead_of_the_origin_with_a_270_degree_scan_moves():
    # A Jackal's UST-10 sits 0.055 m ahead of the base centre: the origin is in the
    # scanner's blind rear wedge, and so are the first positions of any forward motion.
    # The vehicle must drive to a goal ahead in free space (it did not move at all
    # before the sensor arm counted as observed), and never back up.
    from pcmpc.perception.pipeline import mount_arm_mask

    arm = np.array([0.055, 0.0])
    pts = np.array([[0.0, 0.0], [0.03, 0.0], [0.03, 0.05], [0.055, -0.055], [-0.001, 0.0], [0.03, 0.06], [0.06, 0.0]])
    assert mount_arm_mask(pts, arm).tolist() == [True, True, True, True, False, False, False]
    ctrl = BackupController(ControllerConfig(solver={"time_budget_s": 10.0}))
    n = 1081
    inc = math.radians(270.0) / (n - 1)
    a = -math.radians(135.0) + inc * np.arange(n)
    ranges = np.where(np.abs(np.sin(a)) > 0.2, np.minimum(2.5 / np.maximum(np.abs(np.sin(a)), 1e-9), 30.0), 30.0)
    scan = LaserScan(ranges, angle_min_rad=-math.radians(135.0), angle_increment_rad=inc, range_min_m=0.05,
                     range_max_m=30.0)  # a corridor 5 m wide along +x
    pos, v = np.zeros(3), np.zeros(3)
    for k in range(20):
        cmd = ctrl.step(v, [5.0, 0.0, 0.0], scan, position_m=pos, stamp_s=k * 0.1, sensor_pose=(0.055, 0.0, 0.0))
        assert cmd.status is not CommandStatus.FALLBACK, (k, cmd.fallback_reason)
        assert cmd.velocity_mps[0] >= -1e-9
        v = cmd.predicted_velocities_mps[1]
        pos = pos + cmd.predicted_positions_m[1]
    assert pos[0] > 0.3


def test_point_cloud_with_a_partial_field_of_view_runs_and_stays_in_observed_bins():
    # A point cloud has no beams: its field of view is split into unknown_space.cloud_bin_rad
    # bins, and a bin without a point is unknown (PX4's "no data is not free"). This raised
    # ("angle_increment_rad is required") before the bins were configured.
    from pcmpc.perception import FieldOfView

    cfg = ControllerConfig(solver={"time_budget_s": 10.0})
    ctrl = BackupController(cfg)
    fov = FieldOfView(angle_min_rad=-0.76, angle_max_rad=0.76, range_max_m=8.0)
    ang = np.linspace(-0.75, 0.75, 400)  # denser than the bins: every bin has its return
    wall = np.column_stack((3.0 * np.ones(400), 3.0 * np.tan(ang)))  # a wall 3 m ahead, across the view
    pos, v = np.zeros(3), np.zeros(3)
    for k in range(15):
        cmd = ctrl.step(v, [6.0, 0.0, 0.0], wall, position_m=pos, stamp_s=0.1 * k, field_of_view=fov)
        P = cmd.predicted_positions_m[2:, :2] + pos[:2]
        # every predicted position inside the wedge (bearing within the view), before the wall
        assert np.all(np.abs(np.arctan2(P[:, 1], P[:, 0] + 1e-9)) <= 0.76 + 1e-6) or np.all(np.hypot(*P.T) < 0.3)
        assert np.all(P[:, 0] <= 3.0 - D_S + 0.02)
        v, pos = cmd.predicted_velocities_mps[1], pos + cmd.predicted_positions_m[1]
    assert pos[0] > 0.3  # it moves into the observed wedge
    with pytest.raises(ValueError, match="cloud_bin_rad"):
        ControllerConfig(perception={"unknown_space": {"cloud_bin_rad": 1.0}})



def _campaign_run(index, **unknown_space):
    # Run `index` of the safety campaign of docs/benchmarks.md (walkers 0-3, four sensors,
    # faults drawn per world), optionally with other unknown-space settings.
    from pcmpc.sim.batch.safety import FaultRanges, execute_safety_run, plan_safety_runs

    faults = FaultRanges(walkers=(0, 3), lidar_presets=("default_360", "ust10_270", "sick_180", "depth_camera_87"))
    spec = plan_safety_runs(1, faults=faults, first_index=index)[0]
    if unknown_space:
        spec.config["perception"]["unknown_space"].update(unknown_space)
    return spec, execute_safety_run(spec)


@pytest.mark.parametrize("index", [1400, 1401])
def test_a_holonomic_vehicle_does_not_slide_along_its_views_edge_into_what_lies_behind_it(index):
    # World 700 (both plants) with a 180-degree scanner facing +x and the goal along +y:
    # the flight runs along the edge of the view. With d_u = 0.15 m and 0.3 m remembered
    # self discs each step's new disc joins the union (R - d_u = 0.15 m per step) and the
    # centre slid with 2 d_u - R = 0 from space no sensor had seen: the 0.25 m body touched
    # an obstacle just behind the edge. The default d_u (0.28 m) keeps 0.26 m.
    spec, old = _campaign_run(index, clearance_m=0.15)
    assert spec.plant == ("kinematic", "quadrotor")[index % 2]
    assert old["faults"]["lidar_preset"] == "sick_180" and old["faults"]["walkers"] == 0
    assert old["outcome"] == "collision" and old["min_true_distance_m"] < spec.body_radius_m
    _, new = _campaign_run(index)
    assert new["outcome"] != "collision" and new["collisions"] == 0
    assert new["min_true_distance_m"] >= spec.body_radius_m + 0.05  # 0.35 m measured; 5 cm of margin asserted


def test_a_partly_hidden_static_object_does_not_feed_a_ghost_track():
    # Run 4205 (world 2102, quadrotor, 180 degrees, no walkers): a static object cut by the
    # view's edge was matched, as a partly hidden cluster, to a track that then coasted
    # without correction for seconds (the skipped Kalman update kept it alive): its
    # velocity stayed 2 m/s, its uncertainty radius grew to 13 m, and the decision fled
    # that zone at full speed into a wall (a collision). Corrected with the extent added
    # to the noise, no track grows a zone like that: no collision.
    spec, rec = _campaign_run(4205)
    assert rec["faults"]["walkers"] == 0 and rec["faults"]["lidar_preset"] == "sick_180"
    assert rec["outcome"] != "collision" and rec["collisions"] == 0
    assert rec["min_true_distance_m"] >= spec.body_radius_m + 0.1
