"""Safety-filter mode with the ground models (diff_drive, ackermann): the command in the
model's input space (v, w) / (v, delta), passed bit for bit when holding it is safe, the
minimal bend otherwise (checked against IPOPT on an independently written problem), never
faster than the command, stopped before a wall; the cost's input-reference term against
finite differences."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmpc import BackupController, Problem
from pcmpc.config import ControllerConfig, ModelConfig, WeightsConfig, load_config
from pcmpc.filter import FilterState, as_twist, cap_speed, model_input_from_twist, twist_from_model_input
from pcmpc.footprint import distance_to_polygon
from pcmpc.models import make_model
from pcmpc.sim.batch.specs import builtin_config_path

from _ground_cases import ground_config, make_case

KINDS = ("diff_drive", "ackermann")
JACKAL = load_config(builtin_config_path("jackal"))


def _cfg(kind: str) -> ControllerConfig:
    return ground_config(kind, "polygon")


def _wall(x_m, half_length_m=3.0, spacing_m=0.05):
    s = np.arange(-half_length_m, half_length_m + 1e-9, spacing_m)
    return np.c_[np.full(s.shape, x_m), s]


def _post(x_m, y_m, r_m=0.2):
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    return np.c_[x_m + r_m * np.cos(a), y_m + r_m * np.sin(a)]


def _clearance(cfg, cmd, cloud):
    """The footprint polygon's smallest distance to the cloud over the predicted poses j >= 2 (m)."""
    verts = np.array(cfg.footprint.vertices_m)
    best = np.inf
    for p, th in zip(cmd.predicted_positions_m[2:], cmd.predicted_headings_rad[2:]):
        c, s = math.cos(th), math.sin(th)
        body = (cloud - p[:2]) @ np.array([[c, -s], [s, c]])
        best = min(best, float(distance_to_polygon(body, verts).min()))
    return best


# ---- the mapping ------------------------------------------------------------------------
def test_twist_mapping_of_the_ground_models():
    twist = as_twist([0.6, 0.2, 0.0, 0.0, 0.0, 0.4])
    dd = ModelConfig(kind="diff_drive")
    np.testing.assert_array_equal(model_input_from_twist(dd, twist), [0.6, 0.4, 0.0])  # v_y dropped
    ack = ModelConfig(kind="ackermann")
    u = model_input_from_twist(ack, twist)
    assert u[0] == 0.6 and u[1] == pytest.approx(math.atan(0.4 * ack.ackermann.wheelbase_m / 0.6))
    # Back: the model's speed and yaw rate, the components it does not predict as commanded.
    out = twist_from_model_input(ack, u, twist)
    assert out[0] == 0.6 and out[1] == 0.2 and out[5] == pytest.approx(0.4)
    # The cap: |v| <= |v_c| per step, the yaw rate / steering free.
    capped = cap_speed(dd, np.array([[0.9, 1.5, 0.0], [-0.8, -1.5, 0.0], [0.3, 0.0, 0.0]]), np.array([0.5, 0.0, 0.0]))
    np.testing.assert_array_equal(capped, [[0.5, 1.5, 0.0], [-0.5, -1.5, 0.0], [0.3, 0.0, 0.0]])


# ---- pass-through -----------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=25, deadline=None)
@given(v=st.floats(-0.5, 1.0), w=st.floats(-1.0, 1.0), vy=st.floats(-0.3, 0.3), v0=st.floats(0.0, 1.0),
       yaw=st.floats(-math.pi, math.pi))
def test_free_space_passes_the_command_bit_for_bit(kind, v, w, vy, v0, yaw):
    ctrl = BackupController(_cfg(kind))
    twist = np.array([v, vy, 0.0, 0.0, 0.0, w])
    cmd = ctrl.filter([v0 * math.cos(yaw), v0 * math.sin(yaw), 0.0], twist, _wall(30.0), yaw_rad=yaw)
    assert cmd.filter_state == FilterState.PASS.value, cmd.filter_reason
    assert cmd.body_twist.tobytes() == twist.tobytes()
    assert cmd.solve.inner_iterations == 0


@pytest.mark.parametrize("kind", KINDS)
def test_a_safe_turn_near_a_wall_passes(kind):
    # A wall 1.5 m to the left, forward at 0.5 m/s turning gently right: safe to hold.
    wall = np.c_[np.linspace(-3, 3, 121), np.full(121, 1.5)]
    cmd = BackupController(_cfg(kind)).filter([0.5, 0, 0], [0.5, 0, 0, 0, 0, -0.1], wall, yaw_rate_radps=-0.1)
    assert cmd.filter_state == "pass", cmd.filter_reason
    assert cmd.body_twist.tolist() == [0.5, 0, 0, 0, 0, -0.1]


# ---- the cost's input-reference term --------------------------------------------------------
def _filter_problem(cfg, base: Problem, u_c, u_prev=None):
    """The filter's OCP written from its definition (pcmpc.filter's docstring), not through
    the library's helpers: no state term, W_u on u_j - u_c, W_du on the rate."""
    f = cfg.filter
    w = WeightsConfig(state=[0.0] * 6, input=f.input_weight, input_rate=f.input_rate_weight)
    return Problem.build(cfg.replace(weights=w), base.velocity_mps, np.zeros(6), base.cloud_m,
                         previous_input_mps=np.zeros(3) if u_prev is None else u_prev, input_reference_mps=u_c,
                         channels=base.channels)


@pytest.mark.parametrize("kind", KINDS)
def test_filter_cost_gradient_matches_finite_differences(kind):
    cfg = _cfg(kind)
    prob = _filter_problem(cfg, make_case(cfg, 3), np.array([0.7, -0.3, 0.0]), np.array([0.2, 0.1, 0.0]))
    rng = np.random.default_rng(4)
    lo, hi = prob.input_box()
    n = prob.horizon_steps
    u = np.column_stack([rng.uniform(0.3 * lo[0], hi[0], n), rng.uniform(0.6 * lo[1], 0.6 * hi[1], n), np.zeros(n)])
    c = 300.0
    _, g = prob.penalized(u, c)
    # f alone: sum_k |u_k - u_c|^2 + 0.1 |u_k - u_{k-1}|^2 (unit W_u, W_du 0.1): d/du_k0 by hand.
    f_only = prob.cost(u)
    ref = np.array([0.7, -0.3, 0.0])
    diffs = np.diff(np.vstack([prob.previous_input_mps, u]), axis=0)
    assert f_only == pytest.approx(float(((u - ref) ** 2).sum() + 0.1 * (diffs**2).sum()), rel=1e-12)
    h = 1e-6
    fd = np.zeros_like(u)
    for k in range(n):
        for a in range(2):
            e = np.zeros_like(u)
            e[k, a] = h
            fd[k, a] = (prob.penalized(u + e, c)[0] - prob.penalized(u - e, c)[0]) / (2 * h)
    assert prob.max_violation_m(u) > 0.01  # the penalty terms are active too
    assert np.allclose(g[:, :2], fd[:, :2], rtol=1e-5, atol=1e-6 * max(1.0, np.abs(fd).max())), np.abs(g - fd).max()


# ---- bending, against IPOPT -------------------------------------------------------------------
def _capped_config(cfg, v_c):
    """cfg with the speed box narrowed to |v| <= |v_c|: the filter's cap as a constraint."""
    data = cfg.to_dict()
    box = data["model"][cfg.model.kind.value]
    box["speed_min_mps"] = max(box["speed_min_mps"], -abs(v_c))
    box["speed_max_mps"] = min(box["speed_max_mps"], abs(v_c))
    return ControllerConfig.from_dict(data)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_bends_agree_with_ipopt(kind):
    pytest.importorskip("casadi")
    from pcmpc.solver.ipopt import IpoptSolver

    cfg = _cfg(kind)
    model = make_model(cfg.model)
    ip = IpoptSolver(tolerance=1e-9)
    bent = 0
    for seed in range(40):
        base = make_case(cfg, seed)
        rng = np.random.default_rng([seed, 11])
        v_c = rng.uniform(0.3, 1.0)
        w_c = rng.uniform(-0.4, 0.4)
        v0, s0 = base.channels
        ctrl = BackupController(cfg)
        cmd = ctrl.filter([v0, 0.0, 0.0], [v_c, 0, 0, 0, 0, w_c], base.cloud_m, yaw_rate_radps=model.yaw_rate([v0, s0]),
                           time_budget_s=2.0)  # converged whatever the load
        if cmd.filter_state != "bent":
            continue
        bent += 1
        u_c = model_input_from_twist(cfg.model, as_twist([v_c, w_c]))
        ref_prob = _filter_problem(_capped_config(cfg, v_c), base, u_c)
        ours = _filter_problem(cfg, base, u_c)
        assert ours.cost(cmd.inputs_mps) == pytest.approx(cmd.solve.cost, rel=1e-9)  # the same problem
        assert np.all(np.abs(cmd.inputs_mps[:, 0]) <= abs(v_c) + 1e-12)
        assert cmd.predicted_violation_m <= cfg.solver.constraint_tolerance_m
        assert _clearance(cfg, cmd, base.cloud_m) > cfg.safety.distance_m - 5e-3
        refs = [r for r in (ip.solve(ref_prob), ip.solve(ref_prob, warm_start=cmd.inputs_mps))
                if r.max_violation_m < 1e-6]
        assert refs, seed
        best = min(r.cost for r in refs)
        assert cmd.solve.cost <= 1.01 * best + 1e-9, (seed, cmd.solve.cost, best)
        if bent >= 12:
            break
    assert bent >= 12, bent


# ---- never faster; stops -------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=25, deadline=None)
@given(v=st.floats(-0.5, 1.0), w=st.floats(-1.0, 1.0), v0=st.floats(0.0, 1.0), seed=st.integers(0, 2**31 - 1))
def test_the_output_is_never_faster_than_the_command(kind, v, w, v0, seed):
    rng = np.random.default_rng(seed)
    cloud = np.concatenate([_post(*rng.uniform(-2.5, 2.5, 2), 0.15) for _ in range(rng.integers(1, 6))])
    twist = np.array([v, 0.0, 0.0, 0.0, 0.0, w])
    cmd = BackupController(_cfg(kind)).filter([v0, 0.0, 0.0], twist, cloud)
    out = cmd.body_twist
    assert np.all(np.isfinite(out))
    assert abs(out[0]) <= abs(v) * (1 + 1e-12) + 1e-12
    if cmd.filter_state == "pass":
        assert out.tobytes() == twist.tobytes()
    elif cmd.filter_state == "stopped":
        assert out[5] == 0.0 and abs(out[0]) <= _cfg(kind).filter.stop_speed_mps


def _closed_loop(cfg, cloud_world, twist, steps):
    """The filter driving its own model as the plant from the origin, heading +x: the poses
    (steps + 1, 3), the filter states and the smallest footprint clearance seen (m)."""
    ctrl = BackupController(cfg)
    model = ctrl.model
    verts = np.array(cfg.footprint.vertices_m)
    pose, ch = np.zeros(3), np.zeros(2)
    poses, states, clear = [pose.copy()], [], np.inf
    for k in range(steps):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        body = (cloud_world - pose[:2]) @ np.array([[c, -s], [s, c]])
        v_world = np.array([ch[0] * c, ch[0] * s, 0.0])
        cmd = ctrl.filter(v_world, twist, body, position_m=[pose[0], pose[1], 0.0], yaw_rad=pose[2],
                          yaw_rate_radps=model.yaw_rate(ch), stamp_s=0.1 * k)
        states.append(cmd.filter_state)
        u = model.input_from_twist(cmd.body_twist)
        out = model.propagate(v_world, pose[2], ch, u, cfg.model.sample_time_s)
        pose = np.array([pose[0] + out.offset_m[0], pose[1] + out.offset_m[1], out.yaw_rad])
        ch = out.channels
        poses.append(pose.copy())
        c, s = math.cos(pose[2]), math.sin(pose[2])
        clear = min(clear, float(distance_to_polygon((cloud_world - pose[:2]) @ np.array([[c, -s], [s, c]]), verts).min()))
    return np.array(poses), states, clear


def test_teleop_straight_at_a_post_steers_around_it_with_the_jackal():
    # Straight ahead at 0.8 m/s on the Jackal (diff drive, its rectangle), a post 2.5 m
    # ahead just left of the line: the filter turns the base around it (no stop), keeps
    # d_s from the footprint, and passes the command again once clear.
    post = _post(2.5, 0.1)
    poses, states, clear = _closed_loop(JACKAL, post, [0.8, 0.0, 0.0, 0.0, 0.0, 0.0], 60)
    assert clear >= JACKAL.safety.distance_m - 0.01, clear
    assert "bent" in states and "stopped" not in states, states
    assert poses[-1, 0] > 3.5 and states[-1] == "pass", (poses[-1], states)


@pytest.mark.parametrize("kind", KINDS)
def test_teleop_straight_at_a_wall_stops_before_it(kind):
    cfg = _cfg(kind)
    _, states, clear = _closed_loop(cfg, _wall(2.5, half_length_m=6.0), [0.8, 0.0, 0.0, 0.0, 0.0, 0.0], 60)
    assert clear >= cfg.safety.distance_m - 0.01, clear
    assert states[0] == "pass" and states[-1] == "stopped", states
