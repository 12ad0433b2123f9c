"""The controller API: frames, warm start, scans, boundary validation, finite commands."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pcmpc import BackupController, CommandStatus, LaserScan, Waypoint
from pcmpc.solver import SolveResult, SolveStatus


def _ring(center, radius, n=60):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(center) + radius * np.c_[np.cos(a), np.sin(a)]


@pytest.fixture(scope="module")
def ctrl():
    return BackupController()


def test_free_space_heads_to_waypoint(ctrl):
    ctrl.reset()
    cmd = ctrl.step([0, 0, 0], Waypoint([5, 0, 2]), np.zeros((0, 2)), position_m=[0, 0, 0])
    n = ctrl.config.horizon_steps
    assert cmd.status is CommandStatus.OPTIMAL
    assert cmd.predicted_positions_m.shape == (n + 1, 3) and cmd.inputs_mps.shape == (n, 3)
    assert np.all(cmd.predicted_positions_m[0] == 0.0)
    # From rest the input-rate weight (20) limits the first step; it still points at +x, +z.
    assert cmd.velocity_mps[0] > 0.1 and cmd.velocity_mps[2] > 0.05 and abs(cmd.velocity_mps[1]) < 1e-9


def test_obstacle_ahead_keeps_distance(ctrl):
    ctrl.reset()
    cloud = _ring([1.6, 0.05], 0.3)
    cmd = ctrl.step([0.8, 0, 0], [5, 0, 0], cloud, position_m=[0, 0, 0])
    assert cmd.status is CommandStatus.OPTIMAL
    p = cmd.predicted_positions_m[2:, :2]
    dmin = np.min(np.linalg.norm(p[:, None, :] - cloud[None], axis=2))
    assert dmin >= 0.7 - ctrl.config.solver.constraint_tolerance_m - 1e-9
    assert cmd.solve.max_violation_m <= ctrl.config.solver.constraint_tolerance_m


def test_relative_waypoint_equals_absolute(ctrl):
    ctrl.reset()
    a = ctrl.step([0.3, 0.1, 0], [4, 3, 1], _ring([2, 1], 0.4), position_m=[1, 2, 0.5])
    ctrl.reset()
    b = ctrl.step([0.3, 0.1, 0], [3, 1, 0.5], _ring([2, 1], 0.4))
    np.testing.assert_allclose(a.inputs_mps, b.inputs_mps, atol=1e-12)


def test_yaw_rotates_consistently(ctrl):
    # The same physical situation described with the vehicle yawed: the world-frame command
    # must be the same (the problem is rotation invariant up to the solver's tolerance).
    yaw = 0.7
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    cloud_world = _ring([1.5, 0.8], 0.3)
    v_world = np.array([0.5, 0.2, 0.0])
    ctrl.reset()
    a = ctrl.step(v_world, [4, 1, 0], cloud_world, position_m=[0, 0, 0], yaw_rad=0.0)
    ctrl.reset()
    b = ctrl.step(v_world, [4, 1, 0], cloud_world @ R, position_m=[0, 0, 0], yaw_rad=yaw)  # local = R^T world
    # Both solves stop at |r|/gamma <= 1e-3 from different rotations of the same problem;
    # a strongly convex local model (mu >= 2) bounds the input difference by ~1e-3.
    np.testing.assert_allclose(a.velocity_mps, b.velocity_mps, atol=5e-3)
    np.testing.assert_allclose(b.velocity_local_mps[:2], R.T @ b.velocity_mps[:2], atol=1e-12)
    # The holonomic body twist is the rotated velocity (body = local frame), no turn rate.
    np.testing.assert_allclose(b.body_twist[:2], R.T @ b.velocity_mps[:2], atol=1e-12)
    np.testing.assert_array_equal(b.body_twist[3:], 0.0)


def test_warm_start_is_the_shifted_previous_solution(monkeypatch):
    ctrl = BackupController()
    first = ctrl.step([0, 0, 0], [5, 1, 0], np.zeros((0, 2)))
    seen = {}
    original = ctrl._solver.solve

    def spy(problem, warm_start=None, time_budget_s=None):
        seen["warm"] = warm_start.copy()
        seen["uprev"] = problem.previous_input_mps.copy()
        return original(problem, warm_start=warm_start, time_budget_s=time_budget_s)

    monkeypatch.setattr(ctrl._solver, "solve", spy)
    ctrl.step([0.1, 0, 0], [5, 1, 0], np.zeros((0, 2)))
    expected = np.vstack([first.inputs_mps[1:], first.inputs_mps[-1:]])
    np.testing.assert_allclose(seen["warm"], expected, atol=1e-15)
    np.testing.assert_allclose(seen["uprev"], first.velocity_mps, atol=1e-15)


def test_scan_input_equals_point_input(ctrl):
    ranges = np.full(360, np.inf)
    ranges[170:190] = 1.5  # beams -10 .. +9 deg: a patch of wall 1.5 m ahead
    ranges[10] = np.nan
    ranges[20] = -3.0
    scan = LaserScan(ranges, angle_min_rad=-math.pi, angle_increment_rad=2 * math.pi / 360, range_min_m=0.1, range_max_m=10)
    ctrl.reset()
    a = ctrl.step([0.2, 0, 0], [3, 0, 0], scan)
    ctrl.reset()
    b = ctrl.step([0.2, 0, 0], [3, 0, 0], scan.to_points())
    assert a.cloud_size == 20
    np.testing.assert_allclose(a.inputs_mps, b.inputs_mps, atol=0)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(velocity_mps=[np.nan, 0, 0]), "velocity_mps"),
        (dict(velocity_mps=[0, 0]), "velocity_mps"),
        (dict(waypoint=[np.inf, 0, 0]), "waypoint"),
        (dict(waypoint=[1, 2]), "waypoint"),
        (dict(cloud=[[np.nan, 1.0]]), "cloud"),
        (dict(cloud=np.zeros((4, 5))), "cloud"),
        (dict(position_m=[0, np.nan, 0]), "position_m"),
        (dict(yaw_rad=np.inf), "yaw_rad"),
        (dict(time_budget_s=-1.0), "time_budget_s"),
    ],
)
def test_bad_input_is_refused_at_the_boundary(ctrl, kwargs, needle):
    args = dict(velocity_mps=[0, 0, 0], waypoint=[1, 0, 0], cloud=np.zeros((0, 2)))
    args.update(kwargs)
    with pytest.raises(ValueError, match=needle):
        ctrl.step(args.pop("velocity_mps"), args.pop("waypoint"), args.pop("cloud"), **args)


def test_non_finite_solve_falls_back_to_the_brake(monkeypatch):
    ctrl = BackupController()
    n = ctrl.config.horizon_steps

    def broken(problem, warm_start=None, time_budget_s=None):
        return SolveResult(np.full((n, 3), np.nan), SolveStatus.NOT_FINITE, 3, 1, 1e-4, math.nan, math.nan, math.nan, 100.0)

    monkeypatch.setattr(ctrl._solver, "solve", broken)
    cmd = ctrl.step([0.5, 0.1, 0], [5, 0, 0], np.zeros((0, 2)))
    assert cmd.status is CommandStatus.FALLBACK and "non-finite" in cmd.fallback_reason
    # Deadbeat brake of the model (alpha = T_s / tau = 0.2, K = 1): u = -(1 - alpha) v /
    # alpha = -4 v, clipped to the box: (-2, -0.4, 0) -> (-1, -0.4, 0).
    np.testing.assert_allclose(cmd.velocity_mps, [-1.0, -0.4, 0.0], atol=1e-12)
    assert np.all(np.isfinite(cmd.predicted_positions_m))


finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(
    v=hnp.arrays(float, 3, elements=st.floats(-5, 5, **finite)),
    wp=hnp.arrays(float, 3, elements=st.floats(-1e3, 1e3, **finite)),
    cloud=hnp.arrays(float, st.tuples(st.integers(0, 400), st.just(2)), elements=st.floats(-5, 5, **finite)),
    yaw=st.floats(-10, 10, **finite),
)
def test_any_valid_input_gives_a_finite_command_inside_the_box(ctrl, v, wp, cloud, yaw):
    ctrl.reset()  # each example on its own: hypothesis needs deterministic examples
    # A generous budget keeps the example deterministic (never cut by the clock).
    cmd = ctrl.step(v, wp, cloud, yaw_rad=yaw, time_budget_s=5.0)
    lo, hi = ctrl.config.limits.lower, ctrl.config.limits.upper
    assert np.all(np.isfinite(cmd.velocity_mps))
    assert np.all(cmd.velocity_local_mps >= lo - 1e-12) and np.all(cmd.velocity_local_mps <= hi + 1e-12)
    assert np.all(np.isfinite(cmd.predicted_positions_m))
