"""Tests of the ground set-up of the simulator: the footprint body (pcmpc.sim.body), the
holonomic-to-(v, w) converter, the runner with twist plants and baselines
(pcmpc.sim.drive, pcmpc.sim.runner), the DWA and collision-monitor baselines
(pcmpc.sim.baselines), and the bench-worlds options for them.

Expected numbers are derived in the comments next to them.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from pcmpc.cli import main
from pcmpc.cloud import LaserScan
from pcmpc.controller import BackupController, Waypoint
from pcmpc.sim.baselines import (
    CollisionMonitorConfig,
    CollisionMonitorFilter,
    DWAConfig,
    DWAPlanner,
    EstimatedState,
    LocalPlanner,
    PlannerCommand,
    dynamic_window,
    make_baseline,
    points_in_polygon,
    unicycle_rollout,
)
from pcmpc.sim.batch import read_results
from pcmpc.sim.body import JACKAL_FOOTPRINT_M, VehicleBody, footprint_from_text
from pcmpc.sim.converters import HeadingConverter
from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.metrics import run_metrics
from pcmpc.sim.plants import DiffDrivePlant, GroundPlant
from pcmpc.sim.runner import RunConfig, Termination, run_closed_loop
from pcmpc.sim.worlds import World, world_from_obstacles

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
JACKAL = VehicleBody(footprint_m=JACKAL_FOOTPRINT_M)


def rect_circle_distance(cx, cy, r, hl=0.254, hw=0.215):
    """Exact distance from the centred rectangle [-hl, hl] x [-hw, hw] to a circle outside it."""
    dx, dy = max(abs(cx) - hl, 0.0), max(abs(cy) - hw, 0.0)
    return math.hypot(dx, dy) - r


# --------------------------------------------------------------------------------------
# VehicleBody
# --------------------------------------------------------------------------------------


def test_footprint_clearance_faces_and_orientation():
    w = World(circles=np.array([[1.0, 0.0, 0.1]]))
    # Front face at x = 0.254 (a boundary sample sits at y = 0: 86 samples of 5 mm on the
    # 0.43 m edge): 1 - 0.1 - 0.254 = 0.646. Turned 90°, the side (0.215) faces it: 0.685.
    assert JACKAL.clearances(w, [0, 0, 0], 0.0)[0] == pytest.approx(0.646, abs=1e-12)
    assert JACKAL.clearances(w, [0, 0, 0], math.pi / 2)[0] == pytest.approx(0.685, abs=1e-12)
    # The disc keeps the old definition: centre distance - radius.
    disc = VehicleBody(radius_m=0.33)
    assert disc.clearances(w, [0, 0, 0], 0.3)[0] == pytest.approx(0.9 - 0.33, abs=1e-15)
    assert JACKAL.outer_radius_m == pytest.approx(math.hypot(0.254, 0.215))


def test_footprint_clearance_error_bound_on_random_cylinders():
    # Sampling the boundary every s = 5 mm overestimates the distance to a circle of radius
    # r by at most sqrt(D^2 + (s/2)^2) - D <= s^2 / (8 r) (D >= r: centre to the edge).
    rng = np.random.default_rng(3)
    r = 0.075
    bound = 0.005**2 / (8 * r)
    for _ in range(200):
        ang = rng.uniform(-math.pi, math.pi)
        rho = rng.uniform(0.45, 1.5)
        cx, cy = rho * math.cos(ang), rho * math.sin(ang)
        exact = rect_circle_distance(cx, cy, r)
        got = JACKAL.clearances(World(circles=np.array([[cx, cy, r]])), [0, 0, 0], 0.0)[0]
        assert -1e-12 <= got - exact <= bound + 1e-12  # 1e-12: rounding of the exact formula


def test_footprint_contact_is_negative_with_the_penetration_depth():
    # A cylinder of r 0.05 centred 0.1 m inside the front face: the deepest in-obstacle
    # samples are 0.15 m inside (grid of 2 cm: within one spacing of it).
    w = World(circles=np.array([[0.154, 0.0, 0.05]]))
    c = JACKAL.clearances(w, [0, 0, 0], 0.0)[0]
    assert -0.15 - 1e-12 <= c <= -0.15 + 0.02
    # A cylinder swallowed whole (no boundary sample touches it) is still a contact.
    c = JACKAL.clearances(World(circles=np.array([[0.0, 0.0, 0.03]])), [0, 0, 0], 0.0)[0]
    assert c < -0.15
    # Just touching the boundary: contact, reported below zero.
    c = JACKAL.clearances(World(circles=np.array([[0.354, 0.0, 0.1]])), [0, 0, 0], 0.0)[0]
    assert c < 0


def test_footprint_moving_obstacles_and_validation():
    from pcmpc.sim.worlds import ConstantVelocity, Disc, MovingObstacle

    ob = MovingObstacle(Disc(0.1), ConstantVelocity((2.0, 0.0), (-1.0, 0.0)))
    w = World(moving=[ob])
    # at t = 1 the disc is at x = 1: 1 - 0.1 - 0.254
    static, moving = JACKAL.clearances(w, [0, 0, 0], 0.0, time_s=1.0)
    assert static == math.inf and moving == pytest.approx([0.646], abs=1e-12)
    with pytest.raises(ValueError, match="convex"):
        VehicleBody(footprint_m=[[0, 0], [1, 0], [0.2, 0.2], [0, 1]])
    with pytest.raises(ValueError, match="3 vertices"):
        VehicleBody(footprint_m=[[0, 0], [1, 0]])
    assert footprint_from_text("jackal") == JACKAL_FOOTPRINT_M
    assert footprint_from_text("none") is None
    assert footprint_from_text("0.5x0.4")[0] == (0.25, 0.2)
    with pytest.raises(ValueError, match="LxW"):
        footprint_from_text("big")
    # Either winding is accepted (stored counter-clockwise).
    assert VehicleBody(footprint_m=JACKAL_FOOTPRINT_M[::-1]).footprint_m == JACKAL.footprint_m


# --------------------------------------------------------------------------------------
# HeadingConverter
# --------------------------------------------------------------------------------------


def test_heading_converter_cases():
    c = HeadingConverter()
    assert c([0.8, 0, 0, 0, 0, 0]).tolist() == [0.8, 0.0]  # along the heading: unchanged
    v, w = c([0.0, 1.0, 0, 0, 0, 0])  # sideways: turn (k pi/2 = 3.9 -> clipped to 2), no speed
    assert v == pytest.approx(0.0, abs=1e-15) and w == 2.0
    v, w = c([-1.0, 0.0, 0.0])  # backwards: no reverse, turn
    assert v == 0.0 and w == 2.0
    v, w = c([1.0, 1.0])  # 45°: |u| cos 45° = 1, w = 2.5 pi/4 = 1.963
    assert v == pytest.approx(1.0) and w == pytest.approx(2.5 * math.pi / 4)
    v, w = c([1.0, -0.2])
    assert w < 0 and v == pytest.approx(math.hypot(1.0, 0.2) * math.cos(math.atan2(-0.2, 1.0)))
    assert c([1e-4, 1e-4]).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError):
        c([1.0])


# --------------------------------------------------------------------------------------
# The runner with twist plants and baselines
# --------------------------------------------------------------------------------------


class Constant:
    """A LocalPlanner commanding a constant (v, w)."""

    name = "constant"
    sample_time_s = 0.1
    safety_distance_m = 0.0

    def __init__(self, v, w=0.0):
        self.v, self.w = v, w
        self.states = []

    def reset(self):
        self.states.clear()

    def command(self, state, scan, goal, *, sensor_pose=(0.0, 0.0, 0.0)):
        self.states.append((state, sensor_pose, scan))
        return PlannerCommand(np.array([self.v, 0, 0, 0, 0, self.w]), unicycle_rollout(self.v, self.w, 2.0, 20), "ok")


def test_runner_checks_the_oriented_footprint_not_the_disc():
    # A thin pillar (r 1 cm) at y = 0.235, 2 m ahead: the Jackal's side (0.215) passes it
    # 1 cm clear; the circumscribed disc (0.332) would hit it; turned 90° the half length
    # 0.254 > 0.235 - 0.01 hits it.
    w = World(circles=np.array([[2.0, 0.235, 0.01]]))
    lidar = Lidar(LidarConfig())
    run = RunConfig(duration_s=8.0, goal_tolerance_m=0.2, footprint_m=JACKAL_FOOTPRINT_M)
    log = run_closed_loop(w, Constant(0.8), DiffDrivePlant(), lidar, [4.0, 0, 0], [0, 0, 0], run)
    assert log.termination is Termination.REACHED
    assert log.controller == "constant" and log.has_footprint
    assert log.plant_command.shape == (log.steps, 2) and np.allclose(log.plant_command, [0.8, 0.0])
    m = run_metrics(log)
    assert m["collisions"] == 0 and m["min_static_clearance_m"] == pytest.approx(0.01, abs=2e-5)
    disc = RunConfig(duration_s=8.0, goal_tolerance_m=0.2, body_radius_m=0.332)
    assert run_closed_loop(w, Constant(0.8), DiffDrivePlant(), lidar, [4.0, 0, 0], [0, 0, 0],
                           disc).termination is Termination.COLLISION
    # Heading +y, driving along y: the pillar's row is now crossed by the front face.
    w2 = World(circles=np.array([[0.235, 2.0, 0.01]]))
    log = run_closed_loop(w2, Constant(0.8), DiffDrivePlant(), lidar, [0, 4.0, 0], [0, 0, 0], run,
                          start_yaw_rad=math.pi / 2)
    assert log.termination is Termination.REACHED
    log = run_closed_loop(World(circles=np.array([[0.235, 2.0, 0.01]])), Constant(0.8, 0.0), DiffDrivePlant(), lidar,
                          [4.0, 2.0, 0], [0, 0, 0], run, start_yaw_rad=0.0)
    assert log.termination is not Termination.COLLISION
    m = run_metrics(log)
    assert m["collisions"] == 0


def test_runner_refuses_a_footprint_start_in_contact_and_baselines_on_velocity_plants():
    w = World(circles=np.array([[0.3, 0.0, 0.1]]))
    run = RunConfig(footprint_m=JACKAL_FOOTPRINT_M)
    with pytest.raises(ValueError, match="footprint touches"):
        run_closed_loop(w, Constant(0.1), DiffDrivePlant(), Lidar(), [4, 0, 0], [0, 0, 0], run)
    with pytest.raises(ValueError, match="command_kind 'twist'"):
        run_closed_loop(World(), Constant(0.1), GroundPlant(), Lidar(), [4, 0, 0], [0, 0, 0], RunConfig())


def test_runner_gives_baselines_the_sensor_frame_scan_its_mount_and_the_estimate():
    lidar = Lidar(LidarConfig.preset("jackal_ust10"))
    c = Constant(0.5, 0.2)
    run_closed_loop(World(circles=np.array([[3.0, 0.0, 0.2]])), c, DiffDrivePlant(), lidar, [1.0, 0, 0], [0, 0, 0],
                    RunConfig(duration_s=0.3))
    state, pose, scan = c.states[-1]
    assert pose == (0.055, 0.0, 0.0)
    assert isinstance(scan, LaserScan) and len(scan.ranges_m) == 1081
    assert isinstance(state, EstimatedState) and state.time_s == pytest.approx(0.2)
    # after two periods of (0.5, 0.2) from rest the base is moving forward and turning left
    v, w = state.body_twist()
    assert 0 < v <= 0.5 and 0 < w <= 0.2
    # the cylinder's nearest return, moved into the body frame by the mount, is 2.8 m ahead
    pts = scan.to_points() + np.array([0.055, 0.0])
    assert isinstance(c, LocalPlanner)
    assert pts[:, 0].min() > 2.5


def _stub_controller(kind):
    """A controller with model.kind ``kind`` (None: no such field) returning a fixed twist."""
    model = SimpleNamespace(sample_time_s=0.1) if kind is None else SimpleNamespace(sample_time_s=0.1, kind=kind)
    cfg = SimpleNamespace(model=model, safety=SimpleNamespace(distance_m=0.3))
    solve = SimpleNamespace(solve_time_s=0.0, inner_iterations=0)

    class Stub:
        config = cfg

        def reset(self):
            pass

        def step(self, v, wp, cloud, *, position_m=None, yaw_rad=0.0):
            return SimpleNamespace(velocity_mps=np.array([0.3, 0.4, 0.0]), velocity_local_mps=np.array([0.3, 0.4, 0.0]),
                                   body_twist=np.array([0.3, 0.4, 0.0, 0.0, 0.0, 0.25]),
                                   predicted_positions_m=np.zeros((21, 3)), cloud_size=0, solve=solve,
                                   status=SimpleNamespace(value="optimal"))

    return Stub()


@pytest.mark.parametrize("kind, expected", [
    ("diff_drive", [0.3, 0.25]),  # a (v, w) model: body_twist[[0, 5]] as it is
    ("ackermann", [0.3, 0.25]),
    ("omni", list(HeadingConverter()([0.3, 0.4]))),  # holonomic: through the converter
    (None, list(HeadingConverter()([0.3, 0.4]))),  # no model.kind (today's config): holonomic
])
def test_runner_sends_body_twist_or_converts_a_holonomic_command(kind, expected):
    log = run_closed_loop(World(), _stub_controller(kind), DiffDrivePlant(), Lidar(), [5, 0, 0], [0, 0, 0],
                          RunConfig(duration_s=0.3))
    assert log.plant_command.tolist() == [expected] * 3
    # a velocity plant still gets the world-aligned velocity reference
    log = run_closed_loop(World(), _stub_controller(kind), GroundPlant(), Lidar(), [5, 0, 0], [0, 0, 0],
                          RunConfig(duration_s=0.2))
    assert log.plant_command.tolist() == [[0.3, 0.4, 0.0]] * 2


def test_pcmpc_omni_on_the_jackal_plant_passes_a_pillar():
    # Today's ground configuration (holonomic) through the converter on the diff-drive
    # plant, 270° lidar at the mount BARN uses: around a pillar to a goal 5 m ahead.
    from pcmpc.sim.batch import resolve_config

    cfg, _ = resolve_config("ground_robot")
    cfg = cfg.replace(solver=cfg.solver.__class__(**{**cfg.solver.__dict__, "time_budget_s": 10.0}))
    w = World(circles=np.array([[2.5, 0.3, 0.3]]))
    lidar = Lidar(LidarConfig.preset("jackal_ust10", mount_x_m=-0.065))
    log = run_closed_loop(w, BackupController(cfg), DiffDrivePlant(), lidar, [5.0, 0.0, 0.0], [0, 0, 0],
                          RunConfig(duration_s=15.0, goal_tolerance_m=0.5, footprint_m=JACKAL_FOOTPRINT_M))
    assert log.termination is Termination.REACHED
    assert run_metrics(log)["collisions"] == 0
    assert np.ptp(log.yaw_rad) > 0.1  # it turned: the converter steers the base around


# --------------------------------------------------------------------------------------
# DWA
# --------------------------------------------------------------------------------------


def _scan_of(world, pose=(0.0, 0.0, 0.0)):
    lid = Lidar(LidarConfig.preset("ust10_270"))
    return lid.scan(world, [pose[0], pose[1], 0.0], pose[2])


def _state(v=0.0, w=0.0, yaw=0.0, p=(0.0, 0.0)):
    return EstimatedState(0.0, np.array([p[0], p[1], 0.0]), yaw, np.array([v * math.cos(yaw), v * math.sin(yaw), 0.0]), w)


def test_dwa_never_commands_outside_the_dynamic_window():
    # Tight limits so the window is smaller than the velocity box: a_v T = 0.05 m/s,
    # a_w T = 0.1 rad/s from random (v0, w0), random clutter.
    cfg = DWAConfig(acceleration_mps2=0.5, yaw_acceleration_radps2=1.0, sample_time_s=0.1)
    dwa = DWAPlanner(cfg)
    rng = np.random.default_rng(0)
    for _ in range(40):
        v0, w0 = rng.uniform(0.0, 0.5), rng.uniform(-1.5, 1.5)
        circles = np.column_stack((rng.uniform(-3, 3, 8), rng.uniform(-3, 3, 8), np.full(8, 0.1)))
        circles = circles[np.hypot(circles[:, 0], circles[:, 1]) > 0.6]
        out = dwa.command(_state(v0, w0), _scan_of(World(circles=circles)), Waypoint([3.0, rng.uniform(-2, 2), 0.0]))
        v, w = out.body_twist[0], out.body_twist[5]
        lo_v, hi_v, lo_w, hi_w = dynamic_window(cfg, v0, w0)
        if out.status != "no_admissible_arc":
            assert lo_v - 1e-12 <= v <= hi_v + 1e-12 or v == 0.0  # 0: a sample below min_vel_x
            assert lo_w - 1e-12 <= w <= hi_w + 1e-12
            assert abs(v - v0) <= cfg.acceleration_mps2 * cfg.sample_time_s + 1e-12 or v == 0.0
        assert out.body_twist[[1, 2, 3, 4]].tolist() == [0.0] * 4
    vs, ws = dwa.samples(0.2, 0.0)
    assert (0.0 in ws) and vs.min() >= 0.15 - 1e-12 and vs.max() <= 0.25 + 1e-12


def test_dwa_window_clips_to_the_limits():
    cfg = DWAConfig(sample_time_s=0.05)  # BARN's 20 Hz: 10 m/s^2 x 0.05 s = 0.5 m/s, 20 x 0.05 = 1 rad/s
    assert dynamic_window(cfg, 0.2, 0.0) == pytest.approx((0.0, 0.5, -1.0, 1.0))
    assert dynamic_window(cfg, 0.5, 1.5) == pytest.approx((0.0, 0.5, 0.5, 1.57))
    # at the default 10 Hz the window is the whole box
    assert dynamic_window(DWAConfig(), 0.2, 0.0) == pytest.approx((0.0, 0.5, -1.57, 1.57))
    assert dynamic_window(DWAConfig(acceleration_mps2=1.0, sample_time_s=0.1), 1.0, 0.0)[:2] == pytest.approx((0.9, 0.9))


def _gap_world(gap_m, wall_x=2.0):
    """A wall (0.1 m thick) across x = wall_x with an opening of gap_m between its two ends, centred on y = 0."""
    half = gap_m / 2
    return world_from_obstacles([
        {"type": "wall", "start": [wall_x, half], "end": [wall_x, 4.0], "thickness": 0.1},
        {"type": "wall", "start": [wall_x, -half], "end": [wall_x, -4.0], "thickness": 0.1},
    ])


def test_dwa_drives_through_a_gap_it_fits():
    # Opening 0.85 m between the walls' ends: the padded footprint (0.53 m wide) fits with
    # 16 cm each side; the goal is behind it.
    lidar = Lidar(LidarConfig.preset("jackal_ust10"))
    run = RunConfig(duration_s=20.0, goal_tolerance_m=0.3, footprint_m=JACKAL_FOOTPRINT_M)
    log = run_closed_loop(_gap_world(0.85), DWAPlanner(), DiffDrivePlant(), lidar, [4.0, 0.0, 0.0], [0, 0, 0], run)
    assert log.termination is Termination.REACHED
    m = run_metrics(log)
    assert m["collisions"] == 0 and m["min_static_clearance_m"] > 0.1
    assert set(log.status) == {"ok"}
    # Opening 0.5 m: too narrow for the padded footprint (0.53 m). Forward arcs that turn
    # away stay admissible, so the escape body is never tried: the planner wanders in
    # front of the wall (as a padded DWA does at a gap it does not fit), never touching it.
    log = run_closed_loop(_gap_world(0.5), DWAPlanner(), DiffDrivePlant(), lidar, [4.0, 0.0, 0.0], [0, 0, 0], run)
    assert log.termination is not Termination.REACHED and "escape" not in log.status
    assert run_metrics(log)["collisions"] == 0


def test_dwa_stops_before_a_wall_it_cannot_pass():
    # Opening 0.4 m: narrower than the Jackal (0.43 m). DWA must never touch the wall.
    lidar = Lidar(LidarConfig.preset("jackal_ust10"))
    run = RunConfig(duration_s=12.0, goal_tolerance_m=0.3, footprint_m=JACKAL_FOOTPRINT_M, stuck_window_s=4.0)
    log = run_closed_loop(_gap_world(0.4), DWAPlanner(), DiffDrivePlant(), lidar, [4.0, 0.0, 0.0], [0, 0, 0], run)
    assert log.termination in (Termination.STUCK, Termination.TIMEOUT)
    m = run_metrics(log)
    assert m["collisions"] == 0 and m["min_static_clearance_m"] > 0.0
    assert log.final_position_m[0] < 2.0 - 0.05 - 0.254  # in front of the wall face


def test_dwa_escape_and_no_admissible_arc():
    # DWA's footprint is BARN's 0.42 x 0.33 m + 0.1 m padding (half width 0.265); the escape
    # body is + 0.05 m (half width 0.215). A corridor of points at y = +-0.25 is inside
    # the padded footprint at every pose, outside the escape body along the straight arc.
    xs = np.linspace(-1.0, 3.0, 201)
    pts = np.vstack([np.column_stack((xs, np.full_like(xs, y))) for y in (-0.25, 0.25)])
    scan = _points_scan(pts)
    out = DWAPlanner().command(_state(), scan, Waypoint([3.0, 0.0, 0.0]))
    assert out.status == "escape" and out.body_twist[0] > 0 and abs(out.body_twist[5]) < 0.2
    # A ring of radius 0.25 m, inside the escape body's corner radius (0.337 m): points
    # near the corners' bearing (40°) are inside it already, at every pose of every arc.
    ang = np.linspace(-math.pi, math.pi, 72, endpoint=False)
    ring = np.column_stack((0.25 * np.cos(ang), 0.25 * np.sin(ang)))
    out = DWAPlanner().command(_state(), _points_scan(ring), Waypoint([3.0, 0.0, 0.0]))
    assert out.status == "no_admissible_arc" and out.body_twist.tolist() == [0.0] * 6


def _points_scan(pts):
    """A 360° scan (0.5° beams) whose returns are the given body-frame points (nearest per beam)."""
    n = 720
    inc = 2 * math.pi / n
    ranges = np.full(n, np.inf)
    for x, y in pts:
        i = int(round((math.atan2(y, x) + math.pi) / inc)) % n
        ranges[i] = min(ranges[i], math.hypot(x, y))
    return LaserScan(ranges_m=ranges, angle_min_rad=-math.pi, angle_increment_rad=inc, range_min_m=0.01,
                     range_max_m=30.0)


# --------------------------------------------------------------------------------------
# Collision monitor
# --------------------------------------------------------------------------------------


def test_points_in_polygon():
    sq = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
    got = points_in_polygon(np.array([[0, 0], [0.9, -0.9], [1.1, 0], [0, -1.5]]), sq)
    assert got.tolist() == [True, True, False, False]


def test_collision_monitor_polygon_actions():
    cm = CollisionMonitorFilter()
    cfg = cm.config
    # 4 points 0.35 m ahead: inside the stop box (x <= 0.45): zero twist.
    stop_pts = np.array([[0.35, y] for y in (-0.1, -0.03, 0.03, 0.1)])
    assert cm.filter(1.0, 0.5, stop_pts) == (0.0, 0.0, "stop")
    # 3 points only: below min_points (4): no action from the stop box, but they are in the
    # slowdown box too (it contains the stop box): 3 < 4 as well -> pass.
    assert cm.filter(1.0, 0.5, stop_pts[:3]) == (1.0, 0.5, "pass")
    # 4 points 0.7 m ahead: only the slowdown box: scaled by 0.3.
    slow_pts = stop_pts + np.array([0.35, 0.0])
    v, w, s = cm.filter(1.0, 0.5, slow_pts)
    assert s == "slowdown" and v == pytest.approx(cfg.slowdown_ratio) and w == pytest.approx(0.5 * cfg.slowdown_ratio)
    # Stop wins over slowdown; points behind or beside the polygons do nothing.
    assert cm.filter(1.0, 0.5, np.vstack((stop_pts, slow_pts)))[2] == "stop"
    assert cm.filter(1.0, 0.5, -stop_pts)[2] == "pass"
    with pytest.raises(ValueError, match="slowdown_ratio"):
        CollisionMonitorConfig(slowdown_ratio=1.5)


def test_collision_monitor_turn_then_go():
    cm = CollisionMonitorFilter()
    v, w = cm.straight_command(np.array([2.0, 0.0]))
    assert (v, w) == (1.0, 0.0)
    v, w = cm.straight_command(np.array([0.0, 2.0]))  # 90° off: turn in place at most 1.57 rad/s
    assert v == 0.0 and w == pytest.approx(1.57)
    v, w = cm.straight_command(np.array([2.0, 0.5]))  # 14°: go, steering 2.5 * 0.245
    assert v == 1.0 and w == pytest.approx(2.5 * math.atan2(0.5, 2.0))


def test_collision_monitor_stops_in_front_of_a_wall_without_touching_it():
    # At 1 m/s towards a wall 3 m ahead: slowed to 0.3 m/s inside 0.85 m, stopped inside
    # 0.45 m of the centre (0.2 m before the bumper); the plant brakes within ~5 cm.
    wall = world_from_obstacles([{"type": "wall", "start": [3.0, -3.0], "end": [3.0, 3.0], "thickness": 0.1}])
    lidar = Lidar(LidarConfig.preset("jackal_ust10"))
    run = RunConfig(duration_s=10.0, goal_tolerance_m=0.3, footprint_m=JACKAL_FOOTPRINT_M, stuck_window_s=3.0)
    log = run_closed_loop(wall, CollisionMonitorFilter(), DiffDrivePlant(), lidar, [5.0, 0, 0], [0, 0, 0], run)
    assert log.termination is Termination.STUCK
    assert {"pass", "slowdown", "stop"} <= set(log.status)
    m = run_metrics(log)
    assert m["collisions"] == 0 and 0.05 < m["min_static_clearance_m"] < 0.25


def test_make_baseline_and_options():
    assert isinstance(make_baseline("dwa"), DWAPlanner)
    assert make_baseline("dwa", {"max_speed_mps": 0.8}).config.max_speed_mps == 0.8
    assert isinstance(make_baseline("collision_monitor"), CollisionMonitorFilter)
    with pytest.raises(ValueError, match="unknown option"):
        make_baseline("dwa", {"speed": 1})
    with pytest.raises(ValueError, match="baseline must be"):
        make_baseline("teb")


# --------------------------------------------------------------------------------------
# bench-worlds
# --------------------------------------------------------------------------------------


def test_cli_bench_worlds_jackal_setup_side_by_side(tmp_path, capsys):
    (tmp_path / "pillar.yaml").write_text(yaml.safe_dump(
        {"obstacles": [{"type": "cylinder", "center": [0.3, 2.0], "radius": 0.3}]}))
    (tmp_path / "pairs.yaml").write_text(yaml.safe_dump(
        {"pillar": [{"start": [0.0, 0.0], "goal": [0.0, 4.0]}]}))
    out = tmp_path / "out"
    argv = ["bench-worlds", str(tmp_path / "pillar.yaml"), "--pairs", str(tmp_path / "pairs.yaml"), "--out", str(out),
            "--plant", "diff_drive", "--lidar-fov-deg", "270", "--lidar-offset-m", "-0.065",
            "--controller", "pcmpc", "dwa", "collision_monitor", "--duration", "15", "--time-budget", "10",
            "--goal-tolerance", "0.3", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for c in ("pcmpc", "dwa", "collision_monitor"):
        assert f"| pillar | diff_drive | {c} | none |" in text
    recs = read_results(out / "results.jsonl")
    assert sorted(r["controller"] for r in recs) == ["collision_monitor", "dwa", "pcmpc"]
    for r in recs:
        lid = r["spec"]["lidar"]
        # the Jackal preset, 270° kept at its 0.25° spacing: 1081 beams, mount overridden
        assert lid["num_beams"] == 1081 and lid["fov_rad"] == pytest.approx(1.5 * math.pi)
        assert lid["mount_x_m"] == -0.065 and lid["max_range_m"] == 30.0
        assert r["footprint_m"] == [list(v) for v in VehicleBody(footprint_m=JACKAL_FOOTPRINT_M).footprint_m]
        assert r["outcome"] != "error", r.get("error")
        assert r["collisions"] == 0
    assert len({r["settings_hash"] for r in recs}) == 3
    # resuming computes nothing
    assert main(argv) == 0
    assert "0 run(s) computed" in capsys.readouterr().out


def test_cli_lidar_options_keep_old_defaults(capsys):
    from argparse import Namespace

    from pcmpc.cli.bench_worlds import lidar_fields

    def ns(**kw):
        base = dict(plant="ground", lidar="auto", lidar_fov_deg=None, lidar_beams=None, lidar_range=None,
                    lidar_offset_m=None, lidar_noise=None)
        base.update(kw)
        return Namespace(**base)

    assert lidar_fields(ns()) == {}  # the old default lidar: old keys stay valid
    assert lidar_fields(ns(lidar_noise=0.01)) == {"range_noise_std_m": 0.01}
    f = lidar_fields(ns(lidar_fov_deg=270))  # default_360's 1° spacing kept: 271 beams
    assert f["num_beams"] == 271 and f["fov_rad"] == pytest.approx(1.5 * math.pi)
    f = lidar_fields(ns(plant="diff_drive"))
    assert f["num_beams"] == 1081 and f["mount_x_m"] == 0.055
    assert lidar_fields(ns(plant="diff_drive", lidar_beams=720))["num_beams"] == 720
    with pytest.raises(ValueError, match="--lidar"):
        lidar_fields(ns(lidar="nope"))
    for plant in ("ground", "ackermann"):  # baselines need (v, w) and turns in place
        assert main(["bench-worlds", "x.yaml", "--controller", "dwa", "--plant", plant]) == 2
        assert "differential-drive planners: use --plant diff_drive" in capsys.readouterr().err


@pytest.mark.slow
def test_barn_jackal_setup_one_world_three_controllers(tmp_path):
    barn = SHARED / "barn"
    if not (barn / "grid_files" / "grid_5.npy").is_file():
        pytest.skip(f"external test data not available: {barn} (see ../shared/data/README.md)")
    from pcmpc.sim.batch import BatchSpec, run_batch

    res = run_batch(BatchSpec(worlds=["barn:5"], barn_dir=barn, out_dir=tmp_path, plant="diff_drive",
                              controllers=("pcmpc", "dwa", "collision_monitor"), planner="gap", time_budget_s=10.0,
                              lidar=dict(LidarConfig.preset("jackal_ust10", mount_x_m=-0.065).__dict__),
                              footprint_m=JACKAL_FOOTPRINT_M, workers=1), progress=False)
    by = {r["controller"]: r for r in res.records}
    assert set(by) == {"pcmpc", "dwa", "collision_monitor"}
    assert all(r["collisions"] == 0 for r in by.values())
    assert by["pcmpc"]["outcome"] == "success" and by["dwa"]["outcome"] == "success"
    assert {r["controller"] for r in res.summary_rows} == set(by)


def test_builtin_jackal_config_is_the_diff_drive_model_with_the_jackal_footprint():
    from pcmpc import BackupController
    from pcmpc.sim.batch.specs import resolve_config

    cfg, label = resolve_config("jackal")
    assert label == "jackal" and cfg.model.kind.value == "diff_drive" and cfg.footprint.kind.value == "polygon"
    # the polygon is the Jackal's rectangle, covered by 2 circles (docs/design.md)
    v = np.asarray(cfg.footprint.vertices_m)
    assert np.ptp(v[:, 0]) == pytest.approx(0.508) and np.ptp(v[:, 1]) == pytest.approx(0.430)
    assert cfg.footprint.covering.count == 2
    # in free space with a goal ahead and to the left it drives forward and turns left
    ctrl = BackupController(cfg)
    cmd = ctrl.step([0.0, 0.0, 0.0], [3.0, 1.0, 0.0], np.zeros((0, 2)), position_m=[0, 0, 0])
    assert cmd.body_twist[0] > 0.0 and cmd.body_twist[5] > 0.0 and cmd.body_twist[1] == 0.0


def test_gap_planner_inflation_is_the_distance_the_body_centre_keeps(tmp_path):
    # The planner plans for the body centre: with the Jackal footprint (d_s = 0.08 m of
    # clearance around the 0.508 x 0.430 m rectangle) it blocks cells within d_s + 0.215 m
    # (the half-width) of a point; with the point footprint d_s is the centre's distance.
    from pcmpc.sim.batch.barn import default_barn_dir
    from pcmpc.sim.batch.specs import BatchSpec, plan_runs, resolve_config

    barn = default_barn_dir()
    if not (Path(barn) / "grid_files" / "grid_5.npy").exists():
        pytest.skip("BARN data not available")
    for name in ("jackal", "ground_robot"):
        cfg, _ = resolve_config(name)
        runs, _ = plan_runs(BatchSpec(worlds=["barn:5"], barn_dir=barn, out_dir=tmp_path, planner="gap",
                                      config=name, plant="diff_drive"))
        half = 0.215 if name == "jackal" else 0.0
        assert runs[0].planner["inflation_m"] == pytest.approx(cfg.safety.distance_m + half)
