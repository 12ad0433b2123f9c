"""Safety-filter mode (BackupController.filter): exact pass-through, minimal bends checked
against an independent IPOPT solve, never faster than the command, moving obstacles and
unknown space respected as in step(), boundary validation."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pcmpc import BackupController, ControllerConfig, LaserScan, Problem
from pcmpc.config import FilterConfig, WeightsConfig
from pcmpc.filter import FilterState, as_twist, model_input_from_twist
from pcmpc.perception.pipeline import OWN_POSITION_M
from _ros_msgs import circle_ranges
from test_perception_controller import _observed

CFG = ControllerConfig()
D_S = CFG.safety.distance_m
TOL = CFG.solver.constraint_tolerance_m


def _wall(x_m, angle_rad=0.0, half_length_m=4.0, spacing_m=0.05):
    """Points of a straight wall whose nearest point is x_m away along the bearing angle_rad."""
    s = np.arange(-half_length_m, half_length_m + 1e-9, spacing_m)
    c, si = math.cos(angle_rad), math.sin(angle_rad)
    return np.c_[x_m * c - s * si, x_m * si + s * c]


def _clearance(cmd, cloud):
    """Smallest horizontal distance of the predicted positions j >= 2 to the cloud (m)."""
    P = cmd.predicted_positions_m[2:, :2]
    return float(np.min(np.linalg.norm(P[:, None, :] - cloud[None], axis=2)))


# ---- pass-through -------------------------------------------------------------------
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    twist=st.lists(st.floats(-1.0, 1.0, allow_subnormal=False), min_size=6, max_size=6),
    v0=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
    yaw=st.floats(-math.pi, math.pi),
)
def test_free_space_passes_the_command_bit_for_bit(twist, v0, yaw):
    ctrl = BackupController()
    twist_in = np.array(twist)
    far = _wall(30.0)  # beyond any reach of the horizon: culled, as free as no cloud
    cmd = ctrl.filter([v0[0], v0[1], 0.0], twist_in, far, yaw_rad=yaw)
    assert cmd.filter_state == FilterState.PASS.value == "pass"
    assert cmd.body_twist.tobytes() == twist_in.astype(float).tobytes()
    assert cmd.body_twist is not twist_in
    assert cmd.solve.inner_iterations == 0 and cmd.solve.outer_iterations == 0  # nothing solved
    assert cmd.filter_reason == ""
    np.testing.assert_array_equal(cmd.velocity_local_mps, [twist[0], twist[1], 0.0])


@pytest.mark.parametrize("twist_in, full", [
    ((0.4, 0.3), (0.4, 0, 0, 0, 0, 0.3)),  # (v, w)
    ((0.4, -0.2, 0.3), (0.4, -0.2, 0, 0, 0, 0.3)),  # (vx, vy, w)
])
def test_short_twists_pass_in_the_twist_layout(twist_in, full):
    cmd = BackupController().filter([0, 0, 0], twist_in, np.zeros((0, 2)))
    assert cmd.filter_state == "pass"
    assert cmd.body_twist.tolist() == list(map(float, full))


def test_step_has_no_filter_state():
    cmd = BackupController().step([0, 0, 0], [3, 0, 0], np.zeros((0, 2)), position_m=[0, 0, 0])
    assert cmd.filter_state is None and cmd.filter_reason == ""


def test_a_safe_command_near_obstacles_still_passes():
    # A wall 1.2 m to the left, a forward command parallel to it: holding it keeps d_s.
    wall = _wall(1.2, math.pi / 2)
    cmd = BackupController().filter([0.5, 0, 0], [0.5, 0, 0, 0, 0, 0.1], wall)
    assert cmd.filter_state == "pass"
    assert _clearance(cmd, wall) >= D_S


# ---- bending ----------------------------------------------------------------------
def test_wall_ahead_bends_and_keeps_the_safety_distance():
    # 0.8 m/s toward a wall 2 m ahead: held for the 2 s horizon it would reach 1.5 m.
    wall = _wall(2.0)
    ctrl = BackupController()
    cmd = ctrl.filter([0.8, 0, 0], [0.8, 0, 0, 0, 0, 0], wall)
    assert cmd.filter_state == "bent", cmd.filter_reason
    assert "safety distance" in cmd.filter_reason
    assert 0.0 < cmd.body_twist[0] < 0.8 and abs(cmd.body_twist[1]) < 1e-6
    assert _clearance(cmd, wall) >= D_S - TOL


def _independent_filter_problem(cfg, v0_local, u_c, cloud, u_prev):
    """The filter problem written out from its definition (pcmpc.filter's docstring), not
    through the library's helper: cost on the input's deviation from u_c (W_u), the
    velocity's from K_v u_c (W_v), the input rate (W_du); no position weight."""
    f = cfg.filter
    weights = WeightsConfig(state=[0.0, 0.0, 0.0, *f.velocity_weight], input=f.input_weight,
                            input_rate=f.input_rate_weight)
    ref = np.r_[0.0, 0.0, 0.0, cfg.model.velocity_gain * np.asarray(u_c)]
    return Problem.build(cfg.replace(weights=weights), v0_local, ref, cloud, previous_input_mps=u_prev,
                         input_reference_mps=u_c)


@pytest.mark.slow
def test_command_into_a_wall_is_bent_minimally_as_ipopt_finds():
    pytest.importorskip("casadi")
    from pcmpc.solver.ipopt import IpoptSolver

    # At rest 0.75 m from a wall (4 cm of room at d_s + spacing), commanded diagonally into
    # it: the part toward the wall goes, the sideways part stays.
    wall = _wall(0.75)
    u_c = np.array([0.8, 0.5, 0.0])
    cmd = BackupController().filter([0, 0, 0], u_c, wall)
    assert cmd.filter_state == "bent"
    assert abs(cmd.body_twist[0]) < 0.1  # toward the wall: reduced from 0.8 (room: 4 cm)
    ref = IpoptSolver(tolerance=1e-10).solve(_independent_filter_problem(CFG, np.zeros(3), u_c, wall, np.zeros(3)))
    assert ref.max_violation_m < 1e-6
    # Sideways: as much as the optimum of the filter problem keeps (0.47 m/s of 0.5: the
    # input-rate weight pulls the first input toward the previous output, 0 here).
    assert abs(cmd.body_twist[1] - ref.inputs_mps[0, 1]) < 0.01
    assert cmd.body_twist[1] > 0.45
    pb = _independent_filter_problem(CFG, np.zeros(3), u_c, wall, np.zeros(3))
    assert pb.cost(cmd.inputs_mps) == pytest.approx(cmd.solve.cost, rel=1e-12)  # the same problem
    assert abs(cmd.solve.cost - ref.cost) <= 0.01 * ref.cost
    assert _clearance(cmd, wall) >= D_S - TOL


@pytest.mark.slow
def test_bends_agree_with_ipopt_on_random_walls():
    pytest.importorskip("casadi")
    from pcmpc.solver.ipopt import IpoptSolver

    rng = np.random.default_rng(7)
    bent = 0
    for _ in range(12):
        wall = _wall(rng.uniform(0.8, 2.0), rng.uniform(-0.6, 0.6))
        heading = rng.uniform(-0.8, 0.8)
        speed = rng.uniform(0.3, 1.0)
        u_c = np.array([speed * math.cos(heading), speed * math.sin(heading), 0.0])
        v0 = np.r_[rng.uniform(0.0, 0.8), rng.uniform(-0.2, 0.2), 0.0]
        cmd = BackupController().filter(v0, u_c, wall)
        if cmd.filter_state != "bent":
            continue
        bent += 1
        ref = IpoptSolver(tolerance=1e-10).solve(_independent_filter_problem(CFG, v0, u_c, wall, np.zeros(3)))
        assert ref.max_violation_m < 1e-6
        assert abs(cmd.solve.cost - ref.cost) <= 0.01 * ref.cost, (cmd.solve.cost, ref.cost)
        assert _clearance(cmd, wall) >= D_S - TOL
    assert bent >= 6  # the instances are mostly unsafe to hold


def test_a_command_into_a_wall_at_speed_stops():
    # 0.8 m/s, 1.2 m from the wall: the least bend is to brake; it is reported as a stop.
    wall = _wall(1.2)
    cmd = BackupController().filter([0.8, 0, 0], [0.8, 0, 0, 0, 0, 0.3], wall)
    assert cmd.filter_state == "stopped", cmd.filter_reason
    assert abs(cmd.body_twist[0]) <= CFG.filter.stop_speed_mps
    assert cmd.body_twist[5] == 0.0  # a stop stops the rotation too
    assert _clearance(cmd, wall) >= D_S - TOL


# ---- never faster than the command -------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    speed=st.floats(0.0, 1.0),
    heading=st.floats(-math.pi, math.pi),
    w=st.floats(-1.0, 1.0),
    v0=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
    seed=st.integers(0, 2**31 - 1),
)
def test_the_output_is_never_faster_than_the_command(speed, heading, w, v0, seed):
    # Random clutter (pillars, some already inside d_s): pass, bend or stop, the output's
    # speed never exceeds the command's, and a pass is the command itself.
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-2.5, 2.5, (rng.integers(1, 6), 2))
    a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    cloud = (centres[:, None, :] + 0.15 * np.c_[np.cos(a), np.sin(a)][None]).reshape(-1, 2)
    twist = np.array([speed * math.cos(heading), speed * math.sin(heading), 0.0, 0.0, 0.0, w])
    cmd = BackupController().filter([v0[0], v0[1], 0.0], twist, cloud)
    out = cmd.body_twist
    assert np.hypot(out[0], out[1]) <= speed * (1 + 1e-12) + 1e-12
    assert np.all(np.isfinite(out))
    if cmd.filter_state == "pass":
        assert out.tobytes() == twist.tobytes()
    elif cmd.filter_state == "bent":
        assert out[5] == w  # the rate the holonomic model does not predict passes
    else:
        assert cmd.filter_state == "stopped" and abs(out[5]) == 0.0


def test_zero_command_inside_the_safety_distance_is_not_turned_into_motion():
    # step() would back out of the intrusion (RECOVERY); the filter never adds motion.
    ring = np.c_[0.5 + 0.2 * np.cos(np.linspace(0, 6.2, 30)), 0.2 * np.sin(np.linspace(0, 6.2, 30))]
    cmd = BackupController().filter([0, 0, 0], np.zeros(6), ring)
    assert cmd.filter_state == "stopped"
    assert not np.any(cmd.body_twist)


# ---- perception: moving obstacles and unknown space -------------------------------------
def _walker(x_m):
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    return np.c_[x_m + 0.2 * np.cos(a), 0.2 * np.sin(a)]


@pytest.mark.parametrize("perception", [True, False])
def test_a_walker_coming_head_on_is_respected(perception):
    # A walker 4 m ahead at 1 m/s toward the vehicle, commanded forward at 0.5 m/s: every
    # scan alone is safe to hold (static check); its predicted zone is not. With tracking
    # the filter stops passing once the track is confirmed, and its output keeps the zone.
    cfg = CFG if perception else CFG.replace(perception={"enabled": False})
    ctrl = BackupController(cfg)
    states = []
    for k in range(7):
        t = 0.1 * k
        cmd = ctrl.filter([0, 0, 0], [0.5, 0, 0], _walker(4.0 - t), position_m=[0, 0, 0], stamp_s=t)
        states.append(cmd.filter_state)
        if cmd.filter_state != "pass":
            assert "moving obstacle" in cmd.filter_reason
            assert cmd.predicted_violation_m <= TOL
            assert np.hypot(*cmd.body_twist[:2]) <= 0.5 + 1e-12
    if perception:
        assert states[:2] == ["pass", "pass"] and "pass" not in states[4:], states
    else:
        assert set(states) == {"pass"}


@pytest.mark.parametrize("twist_in", [(0.0, 0.5, 0.0), (-0.5, 0.0, 0.0), (0.5, 0.5, 0.0)])
def test_commands_into_unseen_space_are_not_passed(twist_in):
    # A 90-degree forward scan seeing nothing within 8 m: sideways and backwards are unseen.
    n = 181
    inc = math.radians(90) / (n - 1)
    ranges = np.full(n, np.inf)
    scan = LaserScan(ranges, angle_min_rad=-math.radians(45), angle_increment_rad=inc, range_min_m=0.05,
                     range_max_m=8.0)
    cmd = BackupController().filter([0, 0, 0], twist_in, scan, position_m=[0, 0, 0], stamp_s=1.0)
    assert cmd.filter_state != "pass"
    assert "unseen space" in cmd.filter_reason
    assert _observed(cmd.predicted_positions_m[:, :2], -math.radians(45), inc, ranges, 8.0, OWN_POSITION_M).all()
    # Forward (inside the field of view) passes.
    ahead = BackupController().filter([0, 0, 0], (0.5, 0.0, 0.0), scan, position_m=[0, 0, 0], stamp_s=1.0)
    assert ahead.filter_state == "pass"


# ---- boundary ---------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.zeros(4), np.zeros((2, 3)), [0.1, np.nan], [np.inf, 0, 0], ["a", "b"],
                                 np.array([True, False]), [1e9, 0.0], 0.5])
def test_malformed_twist_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="twist_in"):
        BackupController().filter([0, 0, 0], bad, np.zeros((0, 2)))


def test_malformed_shared_arguments_are_refused_as_in_step():
    with pytest.raises(ValueError, match="velocity_mps"):
        BackupController().filter([0, 0], [0.1, 0.0], np.zeros((0, 2)))
    with pytest.raises(ValueError, match="cloud"):
        BackupController().filter([0, 0, 0], [0.1, 0.0], [[np.nan, 1.0]])


def test_twist_mapping_of_the_holonomic_model():
    twist = as_twist([0.3, -0.2, 0.1, 0.0, 0.0, 0.5])
    np.testing.assert_array_equal(model_input_from_twist(CFG.model, twist), [0.3, -0.2, 0.0])  # z held


def test_command_outside_the_limits_is_bent_into_them():
    cmd = BackupController().filter([0, 0, 0], [1.5, 0.0, 0.0], np.zeros((0, 2)))
    assert cmd.filter_state == "bent" and "limits" in cmd.filter_reason
    assert 0.5 < cmd.body_twist[0] <= 1.0


@pytest.mark.parametrize("changes, needle", [
    ({"input_weight": [1, 0, 1]}, "filter.input_weight"),
    ({"velocity_weight": [-1, 0, 0]}, "filter.velocity_weight"),
    ({"input_rate_weight": [0, 0]}, "filter.input_rate_weight"),
    ({"stop_speed_mps": -0.1}, "filter.stop_speed_mps"),
])
def test_filter_config_is_validated(changes, needle):
    with pytest.raises(ValueError, match=needle):
        FilterConfig(**changes)
    with pytest.raises(ValueError, match="unknown key"):
        ControllerConfig.from_dict({"filter": {"stop_speed": 0.1}})
    assert ControllerConfig.from_dict({"filter": {"stop_speed_mps": 0.1}}).filter.stop_speed_mps == 0.1


def test_a_bend_at_the_speed_limit_does_not_flicker_into_stops():
    # A post ahead-left, 0.8 m/s commanded at 0.5 m/s: the minimal bend (steer right)
    # comes out a few per cent faster than the command; capped in one go it cut the
    # corner by 1.6 mm (over the 1 mm tolerance) on every other tick, which fell back
    # to a stop. Re-solved with the reference scaled down it stays a bend.
    beams = -math.pi + 2 * math.pi / 360 * np.arange(360)
    post = LaserScan(circle_ranges(beams, (1.3, 0.15), 0.3).astype(float), angle_min_rad=-math.pi,
                     angle_increment_rad=2 * math.pi / 360, range_min_m=0.1, range_max_m=10.0)
    ctrl = BackupController()
    for k in range(6):
        cmd = ctrl.filter([0.5, 0, 0], [0.8, 0, 0, 0, 0, 0.1], post, position_m=[0, 0, 0], stamp_s=0.1 * k)
        assert cmd.filter_state == "bent", (k, cmd.filter_reason)
        assert cmd.body_twist[1] < -0.3 and np.hypot(*cmd.body_twist[:2]) <= 0.8 + 1e-12
        assert cmd.predicted_violation_m <= TOL


def _closed_loop(cloud_world, twist, steps, v0=(0.0, 0.0, 0.0)):
    """The filter driving the controller's own model (the plant), from the origin: the
    positions (steps + 1, 2) and the filter states."""
    ctrl = BackupController()
    m = CFG.model
    alpha = m.sample_time_s / m.time_constant_s
    p, v = np.zeros(3), np.array(v0, dtype=float)
    path, states = [p[:2].copy()], []
    for k in range(steps):
        cmd = ctrl.filter(v, twist, cloud_world - p[:2], position_m=p, stamp_s=m.sample_time_s * k)
        states.append(cmd.filter_state)
        p = p + m.sample_time_s * v
        v = v + alpha * (m.velocity_gain * cmd.velocity_mps - v)
        path.append(p[:2].copy())
    return np.array(path), states


def test_teleop_straight_at_a_post_steers_around_it():
    # Straight ahead at 0.8 m/s, a post 2 m ahead just left of the line: the filter steers
    # around (no stop), keeps d_s, and goes on at the commanded speed once past.
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    post = np.c_[2.0 + 0.2 * np.cos(a), 0.1 + 0.2 * np.sin(a)]
    path, states = _closed_loop(post, [0.8, 0.0, 0.0], 60)
    gap = np.min(np.linalg.norm(path[:, None, :] - post[None], axis=2))
    assert gap >= D_S - 0.01, gap  # the plant is the model: the prediction's guarantee, sampled
    assert path[-1, 0] > 3.5 and "bent" in states and states[-1] == "pass", (path[-1], states)


def test_teleop_straight_at_a_wall_stops_before_it():
    wall = _wall(2.5)
    path, states = _closed_loop(wall, [0.8, 0.0, 0.0], 60)
    assert float(np.min(2.5 - path[:, 0])) >= D_S - 0.01
    assert states[0] == "pass" and states[-1] == "stopped", states


def test_filter_refuses_a_ground_velocity_weight_by_name():
    # Ground models filter in their input space (tests/test_filter_ground.py); their state
    # cost has no velocity reference for a turning command, so W_v must be 0 there.
    from pcmpc import BackupController, ControllerConfig

    ctrl = BackupController(ControllerConfig(model={"kind": "diff_drive"}, filter={"velocity_weight": [1.0, 0, 0]}))
    with pytest.raises(ValueError, match="filter.velocity_weight"):
        ctrl.filter([0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0, 0.1], [[2.0, 0.0]])
