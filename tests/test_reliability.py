"""Reliability of the backup layer: deadline, fallback policy, infeasible starts, and
adversarial input at the API boundary."""

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pcmpc import BackupController, CommandStatus, ControllerConfig, LaserScan, SafetyConfig, SolverConfig
from pcmpc.config import CloudConfig, Fallback, InputLimits
from pcmpc.sim.instances import make_instance
from pcmpc.solver import SolveResult, SolveStatus


def _wall(y, x0=-3.0, x1=3.0, spacing=0.02):
    """Points of a wall along x at height y (local frame), `spacing` apart."""
    xs = np.arange(x0, x1 + 1e-9, spacing)
    return np.column_stack([xs, np.full_like(xs, y)])


# ---- deadline --------------------------------------------------------------------------


def test_exhausted_budget_returns_the_safe_warm_start_or_the_brake():
    ctrl = BackupController()
    inst = make_instance("cylinder", 5)
    first = ctrl.step(inst.velocity_mps, inst.reference[:3], inst.cloud_m)
    assert first.status is CommandStatus.OPTIMAL
    # 1 ns: the kernel sees the deadline at its first check. The shifted previous solution
    # (the warm start) is returned if it is still safe, otherwise the brake.
    cmd = ctrl.step(first.predicted_velocities_mps[1], inst.reference[:3] - first.predicted_positions_m[1],
                    inst.cloud_m - first.predicted_positions_m[1, :2], time_budget_s=1e-9)
    assert cmd.solve.status is SolveStatus.DEADLINE
    assert cmd.status in (CommandStatus.SAFE_SUBOPTIMAL, CommandStatus.FALLBACK)
    if cmd.status is CommandStatus.SAFE_SUBOPTIMAL:
        np.testing.assert_allclose(cmd.inputs_mps[:-1], first.inputs_mps[1:], atol=1e-12)
    assert np.all(np.isfinite(cmd.velocity_mps))


@pytest.mark.parametrize("budget", [1e-9, 1e-6, 1e-5, 1e-4, 1e-3])
def test_any_budget_gives_a_finite_command_in_the_box(budget):
    ctrl = BackupController()
    inst = make_instance("maze", 3)
    cmd = ctrl.step(inst.velocity_mps, inst.reference[:3], inst.cloud_m, time_budget_s=budget)
    lo, hi = ctrl.config.limits.lower, ctrl.config.limits.upper
    assert np.all(np.isfinite(cmd.velocity_local_mps))
    assert np.all(cmd.velocity_local_mps >= lo) and np.all(cmd.velocity_local_mps <= hi)
    # Whatever was sent is safe, or is the fallback / a recovery (never an unsafe optimum).
    assert cmd.status is not CommandStatus.OPTIMAL or cmd.predicted_violation_m <= 1e-3


# ---- fallback policy ---------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    v=hnp.arrays(float, 3, elements=st.floats(-3, 3, allow_nan=False)),
    umax=st.floats(0.05, 3.0),
)
def test_brake_never_reverses_and_stops_at_least_as_fast_as_hover(v, umax):
    cfg = ControllerConfig(limits=InputLimits(lower_mps=(-umax,) * 3, upper_mps=(umax,) * 3))
    ctrl = BackupController(cfg)
    u = ctrl.fallback_inputs(v)
    alpha = 0.2
    vb, vh = v.copy(), v.copy()
    for k in range(cfg.horizon_steps):
        assert np.all(u[k] >= -umax) and np.all(u[k] <= umax)
        vb_next = vb + alpha * (u[k] - vb)
        vh = vh + alpha * (0.0 - vh)
        # Same sign (or zero) per axis: the brake never reverses the motion ...
        assert np.all(vb_next * vb >= -1e-15)
        # ... and is never slower to stop than u = 0.
        assert np.all(np.abs(vb_next) <= np.abs(vh) + 1e-12)
        vb = vb_next


def test_hover_fallback_is_zero():
    ctrl = BackupController(ControllerConfig(safety=SafetyConfig(fallback=Fallback.HOVER)))
    assert np.array_equal(ctrl.fallback_inputs([0.5, -0.3, 0.2]), np.zeros((20, 3)))


def test_unsafe_solution_is_replaced_by_the_brake(monkeypatch):
    ctrl = BackupController()
    n = ctrl.config.horizon_steps
    wall = _wall(2.0)

    def reckless(problem, warm_start=None, time_budget_s=None):
        # Full speed at the wall, as a diverged solver might answer.
        return SolveResult(np.tile([0.0, 1.0, 0.0], (n, 1)), SolveStatus.MAX_ITERATIONS, 300, 8, 1e-3, 1.0, 0.9, 1.0, 1e9)

    monkeypatch.setattr(ctrl._solver, "solve", reckless)
    cmd = ctrl.step([0.0, 0.5, 0.0], [0, 5, 0], wall)
    assert cmd.status is CommandStatus.FALLBACK and "unsafe" in cmd.fallback_reason
    # Brake from 0.5 m/s along y: u_y = clip(-4 * 0.5) = -1.
    np.testing.assert_allclose(cmd.velocity_mps, [0.0, -1.0, 0.0], atol=1e-12)
    assert cmd.predicted_violation_m == 0.0  # the braking path keeps d_s from the wall


# ---- infeasible start ------------------------------------------------------------------


@pytest.mark.parametrize("gap", [0.2, 0.4, 0.6])
def test_inside_the_safety_distance_it_moves_away(gap):
    """A wall `gap` m ahead (< d_s = 0.7): the command must back off, not freeze."""
    cfg = ControllerConfig(solver=SolverConfig(time_budget_s=1.0))
    ctrl = BackupController(cfg)
    wall = _wall(gap)
    cmd = ctrl.step([0, 0, 0], [0, 5, 0], wall)  # goal behind the wall
    assert cmd.status in (CommandStatus.RECOVERY, CommandStatus.SAFE_SUBOPTIMAL, CommandStatus.OPTIMAL)
    assert cmd.velocity_mps[1] < -0.05  # away from the wall
    # Distance to the wall grows along the prediction.
    d = gap - cmd.predicted_positions_m[:, 1]
    assert d[-1] > d[2] >= gap - 1e-9


def test_recovers_from_an_intrusion_in_closed_loop():
    """A person steps in 0.3 m in front: the vehicle backs off to d_s within a few seconds."""
    cfg = ControllerConfig(solver=SolverConfig(time_budget_s=1.0))
    ctrl = BackupController(cfg)
    person = 0.3 + 0.15 * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 40)), np.sin(np.linspace(0, 2 * np.pi, 40))])
    person[:, 0] -= 0.3  # centred at (0, 0.45): nearest surface 0.3 m ahead
    p, v = np.zeros(3), np.array([0.0, 0.3, 0.0])
    statuses = []
    for _ in range(40):  # 4 s
        cmd = ctrl.step(v, [0, 5, 0], person - p[:2], position_m=p)
        statuses.append(cmd.status)
        p, v = p + 0.1 * v, v + 0.2 * (cmd.velocity_mps - v)
    dist = np.linalg.norm(person - p[:2], axis=1).min()
    assert CommandStatus.RECOVERY in statuses
    assert dist >= 0.7 - 0.01  # back at d_s (the goal is behind the person: it stays there)


# ---- adversarial input -------------------------------------------------------------------

_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    v=st.one_of(hnp.arrays(float, st.integers(0, 4), elements=_any_float), st.lists(_any_float, max_size=4),
                st.just("fast"), st.none(), hnp.arrays(complex, 3), hnp.arrays(bool, 3)),
    wp=st.one_of(hnp.arrays(float, st.sampled_from([3, 6, 2]), elements=_any_float), st.just({"x": 1})),
    cloud=st.one_of(
        hnp.arrays(float, st.tuples(st.integers(0, 50), st.sampled_from([2, 3, 1])), elements=_any_float),
        hnp.arrays(np.int32, st.tuples(st.integers(0, 50), st.just(2))),
        st.just("points"), st.just([[1.0, 2.0], [3.0]]),
    ),
    yaw=st.one_of(_any_float, st.just("north"), st.just(True)),
)
def test_adversarial_input_raises_value_error_or_gives_a_safe_command(v, wp, cloud, yaw):
    ctrl = BackupController()
    try:
        cmd = ctrl.step(v, wp, cloud, yaw_rad=yaw, time_budget_s=0.05)
    except ValueError:
        return
    lo, hi = ctrl.config.limits.lower, ctrl.config.limits.upper
    assert np.all(np.isfinite(cmd.velocity_mps)) and np.all(np.isfinite(cmd.velocity_local_mps))
    assert np.all(cmd.velocity_local_mps >= lo) and np.all(cmd.velocity_local_mps <= hi)


@settings(max_examples=60, deadline=None)
@given(
    ranges=hnp.arrays(float, st.integers(0, 400), elements=_any_float),
    angle_min=_any_float,
    inc=_any_float,
    rmin=st.floats(-1, 1),
    rmax=_any_float,
)
def test_adversarial_scans_raise_value_error_or_work(ranges, angle_min, inc, rmin, rmax):
    try:
        scan = LaserScan(ranges, angle_min_rad=angle_min, angle_increment_rad=inc, range_min_m=rmin, range_max_m=rmax)
    except ValueError:
        return
    pts = scan.to_points()
    assert pts.ndim == 2 and pts.shape[1] == 2 and np.all(np.isfinite(pts))


def test_a_million_points_are_handled_by_the_reduction():
    rng = np.random.default_rng(0)
    angles = rng.uniform(-math.pi, math.pi, 1_000_000)
    r = rng.uniform(1.0, 20.0, angles.size)
    cloud = np.column_stack([r * np.cos(angles), r * np.sin(angles)])
    cmd = BackupController().step([0.5, 0, 0], [5, 0, 0], cloud, time_budget_s=0.05)
    assert cmd.cloud_size == 1_000_000
    assert np.all(np.isfinite(cmd.velocity_mps))


def test_too_many_points_are_refused_clearly():
    ctrl = BackupController(ControllerConfig(cloud=CloudConfig(max_points=100)))
    with pytest.raises(ValueError, match="101 points, more than cloud.max_points = 100"):
        ctrl.step([0, 0, 0], [1, 0, 0], np.ones((101, 2)))


@pytest.mark.parametrize("arg, value, name", [
    ("velocity_mps", [1e308, 0.0, 0.0], "velocity_mps"),
    ("waypoint", [0.0, 1e300, 0.0], "waypoint.position_m"),
    ("cloud", [[1e200, 0.0]], "cloud"),
    ("position_m", [0.0, 0.0, -1e150], "position_m"),
    ("yaw_rad", 1e308, "yaw_rad"),
])
def test_huge_finite_inputs_are_refused_by_name(arg, value, name):
    # Finite but absurd magnitudes are units or estimator errors; computing with them would
    # overflow inside (inf in the state, warnings from numpy) instead of saying so.
    kwargs = {"velocity_mps": [0.0, 0.0, 0.0], "waypoint": [1.0, 0.0, 0.0], "cloud": [[2.0, 0.0]],
              "position_m": [0.0, 0.0, 0.0]}
    kwargs[arg] = value
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning on the way to the refusal
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            BackupController().step(kwargs.pop("velocity_mps"), kwargs.pop("waypoint"), kwargs.pop("cloud"),
                                    position_m=kwargs["position_m"], yaw_rad=kwargs.get("yaw_rad", 0.0), stamp_s=0.0)


# ---- recovery hysteresis (no chattering recovery) ----------------------------------------


def test_clearly_better_needs_the_margin_at_the_first_differing_rank():
    from pcmpc.decision import clearly_better

    assert clearly_better([0.0, 0.5], [0.0, 1.0], 0.25, 0.01)  # 0.5 lower > max(0.25, 0.01)
    assert not clearly_better([0.0, 0.8], [0.0, 1.0], 0.25, 0.01)  # 0.2 lower < 0.25 of 1.0
    assert not clearly_better([0.0, 0.0], [0.0, 0.005], 0.0, 0.01)  # below the absolute margin
    assert not clearly_better([0.1, 0.0], [0.0, 5.0], 0.25, 0.01)  # worse at the higher rank
    assert not clearly_better([1.0, 2.0], [1.0, 2.0], 0.25, 0.01)  # equal: keep


def _mirrored_second_step(config, monkeypatch, gain: float):
    """A person 0.45 m straight ahead (inside d_s): the first step backs off along one
    diagonal (RECOVERY). At the second step (the cloud moved by that step) the solver is
    made to answer the mirror image of the plan, x -> -x: the other diagonal, whose
    violations equal the plan's by symmetry, with the person shifted by ``gain`` m
    toward the plan's side (a gain > 0 makes the mirrored answer better). Returns
    (first, second) commands."""
    ctrl = BackupController(config)
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    person = np.column_stack([0.15 * np.cos(ang), 0.6 + 0.15 * np.sin(ang)])
    first = ctrl.step([0, 0, 0], [0, 0, 0], person)
    p1, v1 = first.predicted_positions_m[1], first.predicted_velocities_mps[1]
    side = np.sign(first.inputs_mps[0, 0])
    mirrored = np.vstack([first.inputs_mps[1:], first.inputs_mps[-1:]]) * np.array([-1.0, 1.0, 1.0])
    real = ctrl._solver.solve

    def answer_mirrored(problem, warm_start=None, time_budget_s=None):
        res = real(problem, warm_start=warm_start, time_budget_s=time_budget_s)
        return dataclasses.replace(res, inputs_mps=mirrored.copy(), status=SolveStatus.INFEASIBLE)

    monkeypatch.setattr(ctrl._solver, "solve", answer_mirrored)
    moved = person - p1[:2] + np.array([side * gain, 0.0])
    return first, ctrl.step(v1, -p1, moved)


def test_recovery_does_not_reverse_for_an_equal_plan(monkeypatch):
    """In RECOVERY, a new solution that reverses the command (the mirror-image minimum,
    as good as the plan being flown) does not replace the plan: the command continues it
    (shifted by one step) instead of jumping to the opposite corner of the box."""
    cfg = ControllerConfig(solver=SolverConfig(time_budget_s=1.0), multistart={"enabled": False})
    first, second = _mirrored_second_step(cfg, monkeypatch, 0.0)
    assert first.status is CommandStatus.RECOVERY and abs(first.inputs_mps[0, 0]) > 0.5
    assert second.status is CommandStatus.RECOVERY and second.fallback_reason.startswith("kept the last recovery plan")
    np.testing.assert_array_equal(second.inputs_mps[:-1], first.inputs_mps[1:])


def test_recovery_reverses_for_a_clearly_better_plan(monkeypatch):
    """The person moved 0.3 m toward the side being flown to (0.15 m gave a 4 % gain:
    kept): the mirrored plan, away from the person, now violates far less than the 25 %
    margin asks, so it is sent."""
    cfg = ControllerConfig(solver=SolverConfig(time_budget_s=1.0), multistart={"enabled": False})
    first, second = _mirrored_second_step(cfg, monkeypatch, 0.3)
    assert second.status is CommandStatus.RECOVERY and not second.fallback_reason.startswith("kept")
    assert np.sign(second.inputs_mps[0, 0]) == -np.sign(first.inputs_mps[0, 0])


def test_recovery_hysteresis_is_validated():
    with pytest.raises(ValueError, match="recovery_hysteresis_relative"):
        SafetyConfig(recovery_hysteresis_relative=1.0)
    with pytest.raises(ValueError, match="recovery_hysteresis_m"):
        SafetyConfig(recovery_hysteresis_m=-0.1)


# ---- recovery reversal dwell (issue 15: no chattering recovery) ------------------------


@settings(max_examples=300, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 80), st.just(3)),
                  elements=st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False)),
       st.lists(st.booleans(), min_size=80, max_size=80))
def test_reversal_dwell_bounds_the_chatter_measure(commands, recovery):
    """Whatever RECOVERY would send, with other commands (not held) between RECOVERY
    stretches, the commands after the dwell (held axes sent as 0) change sign on any axis
    at most twice in any 1-s window, counted by the campaign's own chatter measure
    (sim.batch.safety.recovery_chatter, written independently of the dwell); and an axis
    is held only when, within a RECOVERY stretch, it would reverse fewer than `steps`
    steps after the last reversal of that axis in any stretch."""
    from pcmpc.decision import REVERSAL_DEADBAND, ReversalDwell
    from pcmpc.sim.batch.safety import recovery_chatter

    T_s, steps = 0.1, math.ceil(0.6 / 0.1 - 1e-9)
    dwell = ReversalDwell(steps)
    sent, status = [], []
    last_sign = np.zeros(3)  # within the current RECOVERY stretch
    last_rev = np.full(3, -10 ** 6)
    for k, u in enumerate(commands):
        rec = recovery[k]
        if not rec:
            dwell.record(u, False)
            last_sign = np.zeros(3)
            sent.append(u)
            status.append("optimal")
            continue
        held = dwell.held(u)
        sign = np.where(np.abs(u) >= REVERSAL_DEADBAND, np.sign(u), 0.0)
        reversal = sign * last_sign < 0
        np.testing.assert_array_equal(held, reversal & (k - last_rev < steps))
        out = np.where(held, 0.0, u)
        dwell.record(out, True)
        sent.append(out)
        status.append("recovery")
        s_out = np.where(np.abs(out) >= REVERSAL_DEADBAND, np.sign(out), 0.0)
        last_rev = np.where(s_out * last_sign < 0, k, last_rev)
        last_sign = np.where(s_out != 0, s_out, last_sign)
    measure = recovery_chatter(np.array(sent), status, T_s)
    assert measure["chatter_max_per_1s"] <= 2


def test_recovery_reverses_once_then_holds_the_second_reversal(monkeypatch):
    """The mirrored plan made better at every step (the person moved 0.3 m toward the
    side being flown; the recovery hysteresis off, so that only the dwell acts): the first
    reversal is sent, the next one, a step later, is held (x sent as 0 with the reason
    saying so), and with the dwell off it is sent."""
    def run(dwell_s):
        cfg = ControllerConfig(solver=SolverConfig(time_budget_s=1.0), multistart={"enabled": False},
                               safety=SafetyConfig(recovery_reversal_dwell_s=dwell_s, recovery_hysteresis_relative=0.0,
                                                   recovery_hysteresis_m=0.0))
        ctrl = BackupController(cfg)
        ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        person = np.column_stack([0.15 * np.cos(ang), 0.6 + 0.15 * np.sin(ang)])
        cmds = [ctrl.step([0, 0, 0], [0, 0, 0], person)]
        real = ctrl._solver.solve
        pos = np.zeros(3)
        for _ in range(2):
            last = cmds[-1]
            mirrored = np.vstack([last.inputs_mps[1:], last.inputs_mps[-1:]]) * np.array([-1.0, 1.0, 1.0])
            side = np.sign(last.inputs_mps[0, 0])

            def answer(problem, warm_start=None, time_budget_s=None, mirrored=mirrored):
                res = real(problem, warm_start=warm_start, time_budget_s=time_budget_s)
                return dataclasses.replace(res, inputs_mps=mirrored.copy(), status=SolveStatus.INFEASIBLE)

            monkeypatch.setattr(ctrl._solver, "solve", answer)
            pos = pos + last.predicted_positions_m[1]
            person = person + np.array([side * 0.3, 0.0]) - last.predicted_positions_m[1, :2]
            cmds.append(ctrl.step(last.predicted_velocities_mps[1], [0, 0, 0] - pos, person))
        return cmds

    first, second, third = run(0.6)
    assert all(c.status is CommandStatus.RECOVERY for c in (first, second, third))
    assert np.sign(second.inputs_mps[0, 0]) == -np.sign(first.inputs_mps[0, 0])  # the first reversal is sent
    assert third.inputs_mps[0, 0] == 0.0 and "held" in third.fallback_reason
    free = run(0.0)[2]
    assert np.sign(free.inputs_mps[0, 0]) == -np.sign(second.inputs_mps[0, 0])


def test_reversal_dwell_is_validated():
    with pytest.raises(ValueError, match="recovery_reversal_dwell_s"):
        SafetyConfig(recovery_reversal_dwell_s=-0.1)


def test_kept_recovery_plan_stays_in_the_box_when_the_body_yaws(monkeypatch):
    """The kept plan was sent in the last step's frame; with the body yawed by 45 degrees
    since, the box corner it flew ((-1, -1) or the like) is (-1.41, 0) in the new frame.
    The command must still be inside the input box (the 10^6 fuzzed calls found ~0.4 %
    out-of-box commands of exactly this kind before the plan was clipped)."""
    cfg = ControllerConfig(solver=SolverConfig(time_budget_s=1.0), multistart={"enabled": False})
    ctrl = BackupController(cfg)
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    person = np.column_stack([0.15 * np.cos(ang), 0.6 + 0.15 * np.sin(ang)])
    first = ctrl.step([0, 0, 0], [0, 0, 0], person)
    assert first.status is CommandStatus.RECOVERY and np.abs(first.inputs_mps[0, :2]).min() > 0.9  # a corner
    yaw = math.pi / 4
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    real = ctrl._solver.solve
    warm_local = np.vstack([first.inputs_mps[1:], first.inputs_mps[-1:]])
    warm_local[:, :2] = warm_local[:, :2] @ R  # the shifted plan in the yawed frame (R^T u per row)
    reversed_plan = -warm_local  # opposite on every axis: a reversal, no better by symmetry

    def answer(problem, warm_start=None, time_budget_s=None):
        res = real(problem, warm_start=warm_start, time_budget_s=time_budget_s)
        return dataclasses.replace(res, inputs_mps=np.clip(reversed_plan, -1.0, 1.0), status=SolveStatus.INFEASIBLE)

    monkeypatch.setattr(ctrl._solver, "solve", answer)
    p1 = first.predicted_positions_m[1]
    second = ctrl.step(first.predicted_velocities_mps[1], -p1, person - p1[:2], yaw_rad=yaw)
    lo, hi = cfg.limits.lower, cfg.limits.upper
    assert np.all(second.velocity_local_mps >= lo - 1e-9) and np.all(second.velocity_local_mps <= hi + 1e-9)
    assert np.all(second.inputs_mps >= lo - 1e-9) and np.all(second.inputs_mps <= hi + 1e-9)
