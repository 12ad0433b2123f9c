"""Measurement times and latency compensation (pcmpc.timing, BackupController.step stamps)."""

import math
import warnings

import numpy as np
import pytest

from pcmpc import BackupController, ControllerConfig
from pcmpc.command import MAX_ANGLE_RAD
from pcmpc.controller import UnstampedWarning
from pcmpc.model import propagate, simulate
from pcmpc.timing import FUTURE_TOLERANCE_S, PoseHistory, step_times

# Latency compensation alone: the perception layer (tracks, memory, unknown space) is off,
# so the static cloud reaches the OCP as given (tests/test_perception_controller.py has it on).
CFG = ControllerConfig(horizon_steps=12, perception={"enabled": False})
CLOUD = np.array([[1.3, 0.2], [1.35, -0.1], [1.5, 0.6], [-0.9, 0.9]])
NEAR = np.array([[0.8, 0.1], [0.85, -0.25], [0.75, 0.4]])


def test_step_times_defaults_and_refusals():
    t = step_times(10.0)
    assert (t.cloud_s, t.odometry_s, t.command_s, t.latency_s) == (10.0, 10.0, 10.0, 0.0)
    t = step_times(10.0, 10.05, 10.12)
    assert t.latency_s == pytest.approx(0.12) and t.odometry_age_s == pytest.approx(0.07)
    with pytest.raises(ValueError, match="stamp_s = 10.1 is after now_s"):
        step_times(10.1, now_s=10.0)
    with pytest.raises(ValueError, match="odometry_stamp_s"):
        step_times(10.0, float("nan"))
    # Clock skew up to the tolerance is accepted (and clamped).
    assert step_times(10.0 + 0.5 * FUTURE_TOLERANCE_S, now_s=10.0).latency_s == 0.0


def test_propagate_matches_the_discrete_model_on_whole_steps():
    m = CFG.model
    v0, u = np.array([0.3, -0.2, 0.0]), np.array([1.0, 0.5, 0.0])
    p, v = propagate(m, np.zeros(3), v0, u, 3 * m.sample_time_s)
    P, V = simulate(m, v0, np.tile(u, (3, 1)))
    np.testing.assert_allclose(p, P[-1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(v, V[-1], rtol=0, atol=1e-15)
    # A fraction of a step: one Euler step of that length (as the kinematic plant takes it).
    h = 0.04
    p, v = propagate(m, np.zeros(3), v0, u, h)
    np.testing.assert_allclose(p, h * v0)
    np.testing.assert_allclose(v, v0 + h / m.time_constant_s * (m.velocity_gain * u - v0))


def test_pose_history_interpolates_and_resets_on_a_backward_jump():
    h = PoseHistory(span_s=1.0)
    h.add(0.0, 0.0, 0.0, math.pi - 0.1)
    h.add(0.1, 1.0, 2.0, -math.pi + 0.1)  # across +-pi: the shorter arc is +0.2 rad
    x, y, yaw = h.at(0.05)
    assert (x, y) == pytest.approx((0.5, 1.0)) and math.remainder(yaw - math.pi, 2 * math.pi) == pytest.approx(0.0)
    assert h.at(0.2) is None and h.at(-0.1) is None
    assert h.add(0.05, 0.0, 0.0, 0.0) is True  # backwards: reset
    assert h.at(0.0) is None and h.newest_s == 0.05


def _steady_pair(latency):
    """Two controllers in the same steady state (v = K u, last command = v)."""
    v = np.array([0.8, 0.1, 0.0])
    a, b = BackupController(CFG), BackupController(CFG)
    for c in (a, b):
        c._last_command_world = v / CFG.model.velocity_gain
        c._warm_world = np.tile(c._last_command_world, (CFG.horizon_steps, 1))
    return a, b, v


@pytest.mark.parametrize("latency", [0.05, 0.1, 0.15])
def test_latency_compensation_equals_planning_from_the_true_state(latency):
    # The cloud was taken `latency` ago at the origin; in steady state the vehicle has since
    # moved by latency * v (model.propagate: v stays v). Planning with the stamps must give
    # exactly the command of a controller handed the cloud and waypoint as seen from the
    # vehicle's position now.
    a, b, v = _steady_pair(latency)
    wp = np.array([5.0, 0.5, 0.0])
    cmd_a = a.step(v, wp, CLOUD, position_m=np.zeros(3), stamp_s=100.0 - latency, odometry_stamp_s=100.0 - latency,
                   now_s=100.0)
    shift, v_now = propagate(CFG.model, np.zeros(3), v, v / CFG.model.velocity_gain, latency)
    np.testing.assert_allclose(v_now, v, atol=1e-15)
    cmd_b = b.step(v, wp - shift, CLOUD - shift[:2], stamp_s=100.0)
    np.testing.assert_allclose(cmd_a.velocity_mps, cmd_b.velocity_mps, atol=1e-9)
    assert cmd_a.latency_s == pytest.approx(latency) and cmd_b.latency_s == 0.0
    # Not vacuous: the cloud shapes the command, and ignoring the latency gives another one.
    _, c, _ = _steady_pair(latency)
    uncompensated = c.step(v, wp, CLOUD, stamp_s=100.0)
    assert np.abs(uncompensated.velocity_mps - cmd_a.velocity_mps).max() > 1e-3
    assert cmd_a.solve.penalty > 0 and cmd_b.cloud_size == len(CLOUD)


def test_old_cloud_is_placed_with_the_pose_history_including_yaw():
    # Poses at t = 0 (origin, yaw 0) and t = 0.2 (moved and turned); the cloud is from t = 0,
    # the estimate from t = 0.2. The controller must see the cloud as the vehicle sees it
    # at t = 0.2: q' = R(yaw_now)^T (q - p_now).
    a, b = BackupController(CFG), BackupController(CFG)
    # Points within reach of the first steps from rest, so that they shape the command.
    v = np.zeros(3)
    a.step(v, [5, 0, 0], NEAR, position_m=[0, 0, 0], yaw_rad=0.0, stamp_s=0.0)
    b.step(v, [5, 0, 0], NEAR, position_m=[0, 0, 0], yaw_rad=0.0, stamp_s=0.0)
    p_now, yaw_now = np.array([0.15, 0.05, 0.0]), 0.3
    cmd_a = a.step(v, [5, 0, 0], NEAR, position_m=p_now, yaw_rad=yaw_now, stamp_s=0.0, odometry_stamp_s=0.2)
    c, s = math.cos(yaw_now), math.sin(yaw_now)
    R = np.array([[c, -s], [s, c]])
    seen_now = (NEAR - p_now[:2]) @ R
    cmd_b = b.step(v, [5, 0, 0], seen_now, position_m=p_now, yaw_rad=yaw_now, stamp_s=0.2)
    # b gets the cloud as seen now: identical problems.
    np.testing.assert_allclose(cmd_a.velocity_mps, cmd_b.velocity_mps, atol=1e-9)
    # Not vacuous: taking the old cloud as current gives another command.
    c = BackupController(CFG)
    c.step(v, [5, 0, 0], NEAR, position_m=[0, 0, 0], yaw_rad=0.0, stamp_s=0.0)
    stale = c.step(v, [5, 0, 0], NEAR, position_m=p_now, yaw_rad=yaw_now, stamp_s=0.2)
    assert np.abs(stale.velocity_mps - cmd_a.velocity_mps).max() > 1e-3


def test_unstamped_calls_warn_once_and_refuse_half_stamps():
    ctrl = BackupController(CFG)
    with pytest.warns(UnstampedWarning):
        ctrl.step([0, 0, 0], [3, 0, 0], CLOUD)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctrl.step([0, 0, 0], [3, 0, 0], CLOUD)  # no second warning
    with pytest.raises(ValueError, match="need stamp_s"):
        ctrl.step([0, 0, 0], [3, 0, 0], CLOUD, now_s=1.0)


def test_a_backward_clock_jump_resets_the_history():
    ctrl = BackupController(CFG)
    ctrl.step([0.5, 0, 0], [3, 0, 0], CLOUD, position_m=[0, 0, 0], stamp_s=50.0)
    assert np.any(ctrl.last_command_mps != 0.0)
    cmd = ctrl.step([0.0, 0, 0], [3, 0, 0], CLOUD, position_m=[0, 0, 0], stamp_s=1.0)
    # After the reset the smoothness cost starts from u_{-1} = 0 again, like a fresh controller.
    fresh = BackupController(CFG).step([0.0, 0, 0], [3, 0, 0], CLOUD, position_m=[0, 0, 0], stamp_s=1.0)
    np.testing.assert_allclose(cmd.velocity_mps, fresh.velocity_mps, atol=1e-12)


def test_absurd_stamps_and_ages_are_refused_by_name():
    with pytest.raises(ValueError, match="stamp_s = 1e\\+300 s is beyond"):
        step_times(1e300)
    with pytest.raises(ValueError, match="odometry_stamp_s .* older than 60"):
        step_times(100.0, odometry_stamp_s=10.0, now_s=100.0)
    ctrl = BackupController(CFG)
    with pytest.raises(ValueError, match="sensor_pose"):
        ctrl.step([0, 0, 0], [3, 0, 0], CLOUD, stamp_s=0.0, sensor_pose=[0.1, math.inf, 0.0])
    with pytest.raises(ValueError, match="time_budget_s"):
        ctrl.step([0, 0, 0], [3, 0, 0], CLOUD, stamp_s=0.0, time_budget_s=1e300)


def test_huge_opposite_yaws_interpolate_without_overflow():
    # Fuzzed-call defect (bench/fuzz.py, 10^6 calls, calls 771311 and 859478 of seed 0):
    # yaw_rad = 1e308 then -1e308 made a1 - a0 overflow to inf in PoseHistory.at and
    # math.remainder(inf, 2 pi) raised "math domain error" (a ValueError naming nothing).
    h = PoseHistory()
    h.add(0.0, 0.0, 0.0, 1e308)
    h.add(1.0, 1.0, 0.0, -1e308)
    x, y, yaw = h.at(0.5)
    two_pi = 2.0 * math.pi
    arc = math.remainder(math.remainder(-1e308, two_pi) - math.remainder(1e308, two_pi), two_pi)
    assert (x, y) == (0.5, 0.0) and yaw == 1e308 + 0.5 * arc and math.isfinite(yaw)
    # Ordinary yaws interpolate exactly as before (the plain difference, wrapped once).
    h2 = PoseHistory()
    h2.add(0.0, 0.0, 0.0, 3.0)
    h2.add(1.0, 0.0, 0.0, -3.0)
    assert h2.at(0.25)[2] == 3.0 + 0.25 * math.remainder(-6.0, two_pi)


def test_controller_with_huge_opposite_yaws_gives_a_finite_in_box_command():
    # The same defect through BackupController.step: the older cloud (stamp_s before
    # odometry_stamp_s) is placed with the pose history between two large yaws of opposite
    # sign (within the accepted |yaw| <= MAX_ANGLE_RAD); beyond it the yaw is refused by name.
    cfg = ControllerConfig()
    ctrl = BackupController(cfg)
    cloud = np.array([[3.0, 0.5], [3.0, -0.5]])
    ctrl.step([0.0, 0.0, 0.0], [5.0, 0.0, 1.0], cloud, position_m=[0.0, 0.0, 1.0], yaw_rad=MAX_ANGLE_RAD,
              stamp_s=1.0, odometry_stamp_s=1.0)
    cmd = ctrl.step([0.0, 0.0, 0.0], [5.0, 0.0, 1.0], cloud, position_m=[0.0, 0.0, 1.0], yaw_rad=-MAX_ANGLE_RAD,
                    stamp_s=1.95, odometry_stamp_s=2.0)
    v = cmd.velocity_local_mps
    assert np.all(np.isfinite(cmd.velocity_mps)) and np.all(np.isfinite(v))
    assert np.all(v >= cfg.limits.lower - 1e-9) and np.all(v <= cfg.limits.upper + 1e-9)
    with pytest.raises(ValueError, match="yaw_rad"):
        ctrl.step([0.0, 0.0, 0.0], [5.0, 0.0, 1.0], cloud, position_m=[0.0, 0.0, 1.0], yaw_rad=-1e308,
                  stamp_s=2.95, odometry_stamp_s=3.0)