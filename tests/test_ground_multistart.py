"""Multi-start for the diff-drive model (pcmpc.ground_starts through pcmpc.multistart): the
pursuit starts follow the detour polylines, the turn starts leave the unicycle's rest
point, a symmetric wall no longer holds the base in front of it, the multi-start is never
worse than the single start on seeded ground instances, and the forward-only Jackal
configuration does not back up toward a waypoint behind."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from _ground_cases import _wall_points, closed_loop, ground_config, make_case
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pcmpc
from pcmpc import BackupController, Waypoint, load_config
from pcmpc.config import MultiStartConfig
from pcmpc.controller import _ranks_better
from pcmpc.ground_starts import TURN_BEARING_RAD, VERTEX_RADIUS_M, turn_starts
from pcmpc.multistart import MultiStart, blocking_clusters, model_starts
from pcmpc.problem import Problem
from pcmpc.solver import PenaltySolver


def _jackal(enabled: bool = True, speed_min_mps: float | None = None):
    cfg = load_config(Path(pcmpc.__file__).parent / "configs" / "jackal.yaml")
    if speed_min_mps is not None:
        m = cfg.model
        cfg = dataclasses.replace(cfg, model=dataclasses.replace(
            m, diff_drive=dataclasses.replace(m.diff_drive, speed_min_mps=speed_min_mps)))
    # A generous budget: every solve runs to its caps, never to the clock (deterministic).
    return dataclasses.replace(cfg, multistart=MultiStartConfig(enabled=enabled),
                               solver=dataclasses.replace(cfg.solver, time_budget_s=10.0))


def _rank(tol):
    # The controller's rank lists for a PenaltySolver without unknown space: only the
    # cloud's violation beyond the tolerance (see BackupController._violation_sums).
    return lambda r: [0.0, max(0.0, r.max_violation_m - tol), 0.0]


def test_pursuit_starts_follow_each_side_of_a_wall():
    cfg = _jackal()
    wall = _wall_points([1.5, -0.7], [1.5, 0.7], 0.03)
    prob = Problem.build(cfg, [0.5, 0, 0], [4.0, 0, 0, 0.8, 0, 0], wall, channels=[0.5, 0.0])
    blocking = blocking_clusters(prob)
    assert blocking.blocked
    starts = model_starts(prob, blocking, 4, np.zeros((20, 3)))
    detours = [s for s in starts if s.kind == "detour"]
    assert sorted(s.sides for s in detours) == [(-1,), (1,)]
    lo, hi = prob.input_box()
    for s in detours:
        u = s.inputs_mps
        assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
        tr = prob.trajectory(u)
        # It drives forward and turns toward its side of the wall: the predicted positions
        # end on that side, past the wall's end (|y| > 0.7 m at x beyond the wall's face
        # is not required: within 2 s at <= 1 m/s it reaches the wall's end at the latest).
        assert np.all(u[:, 0] >= 0.0)
        assert np.sign(tr.positions_m[-1, 1]) == s.sides[0]
        assert abs(tr.positions_m[-1, 1]) > 0.7


def test_turn_starts_only_for_a_goal_off_the_heading():
    cfg = _jackal()
    ahead = Problem.build(cfg, [0, 0, 0], [2.0, 2.0 * math.tan(0.9 * TURN_BEARING_RAD), 0, 0, 0, 0], np.zeros((0, 2)),
                          channels=[0, 0])
    assert turn_starts(ahead) == []
    beside = Problem.build(cfg, [0, 0, 0], [0.0, 2.0, 0, 0, 0.8, 0], np.zeros((0, 2)), channels=[0, 0])
    (u,) = turn_starts(beside)
    tr = beside.trajectory(u)
    # It turns left on the spot first (the goal is at +90 deg, beyond TURN_IN_PLACE_RAD).
    assert u[0, 0] == 0.0 and u[0, 1] > 0.0
    assert tr.headings_rad[-1] > 1.0
    behind = Problem.build(cfg, [0, 0, 0], [-2.0, 0.3, 0, 0, 0, 0], np.zeros((0, 2)), channels=[0, 0])
    short, long = turn_starts(behind)
    # The goal is behind, slightly left: the short way turns left, the long way right.
    assert short[0, 1] > 0.0 and long[0, 1] < 0.0
    home = Problem.build(cfg, [0, 0, 0], [0.5 * VERTEX_RADIUS_M, 0, 0, 0, 0, 0], np.zeros((0, 2)), channels=[0, 0])
    assert turn_starts(home) == []


def test_turn_start_leaves_the_rest_point_of_a_goal_beside():
    # At rest with the goal (and its velocity reference) to the left, u = 0 is a
    # stationary point of the unicycle's cost (turning on the spot moves no position to
    # first order): the single start stays; the turn start finds the minimum that turns,
    # about 11 % cheaper (262.4 -> 234.0 on this instance).
    cfg = _jackal()
    prob = Problem.build(cfg, [0, 0, 0], [0.0, 2.0, 0, 0, 0.8, 0], np.zeros((0, 2)), channels=[0, 0])
    solver = PenaltySolver(cfg.solver, 20, model=cfg.model)
    single = solver.solve(prob, warm_start=np.zeros((20, 3)))
    assert np.abs(single.inputs_mps).max() < 1e-9
    ms = MultiStart(cfg.multistart)
    multi = ms.solve(solver, prob, np.zeros((20, 3)), np.zeros((20, 3)), None, _rank(1e-3), _ranks_better)
    assert "turn" in ms.last_report.kinds
    assert multi.cost < 0.95 * single.cost
    assert multi.inputs_mps[0, 1] > 0.3  # it turns toward the goal from the first input


def test_multistart_turns_away_from_a_symmetric_wall_where_the_single_start_stops():
    # A 1.4 m wall across the way, mirror-symmetric about the line to the goal: the
    # single start brakes to a stop in front of it and stays on the axis (no lateral
    # gradient, no yaw-rate gradient by symmetry); the multi-start leaves the axis within
    # a few steps of reaching the wall. Without a cost-to-go the 2 s horizon does not
    # see the goal around the wall, so "passes" here means: it leaves the saddle (it
    # turns and moves sideways), not that it reaches the goal. Reverse allowed (the box
    # symmetric about v = 0, as before configs/jackal.yaml went forward only): forward
    # only, the single start leaves the axis here too once the speed's lower bound is
    # active, so the symmetric saddle is shown with the symmetric box.
    wall = _wall_points([1.5, -0.7], [1.5, 0.7], 0.03)
    single, _ = closed_loop(_jackal(False, -0.5), wall, [5, 0, 0], [0.8, 0, 0], 40)
    multi, _ = closed_loop(_jackal(True, -0.5), wall, [5, 0, 0], [0.8, 0, 0], 40)
    assert np.abs(single[:, 1]).max() < 1e-6
    assert single[-1, 0] == pytest.approx(single[-10, 0], abs=1e-3)  # stopped
    # Same approach until the wall blocks the warm start's way (the first ~12 steps),
    # then off the axis by more than the side deadband (5 cm) within 20 steps.
    assert np.abs(multi[:20, 1]).max() > 0.05
    assert np.abs(multi[:, 1]).max() > 0.25


def test_jackal_never_backs_up_toward_a_waypoint_behind():
    # configs/jackal.yaml is forward only (its 270-degree lidar does not see behind): at
    # rest with a waypoint behind (and its velocity reference pointing there) no predicted
    # input reverses; with reverse allowed the same controller backs up toward it, into
    # the space the sensor cannot see (which the side-aware check then refuses).
    goal = Waypoint(np.array([-1.4, 0.4, 0.0]), np.array([-0.7, 0.2, 0.0]))
    fwd = BackupController(_jackal()).step([0, 0, 0], goal, np.zeros((0, 2)), position_m=[0, 0, 0])
    assert fwd.inputs_mps[:, 0].min() >= 0.0
    rev = BackupController(_jackal(speed_min_mps=-0.5)).step([0, 0, 0], goal, np.zeros((0, 2)), position_m=[0, 0, 0])
    assert rev.inputs_mps[0, 0] < -0.1


_SOLVER = {}


def _solver(cfg):
    key = (cfg.footprint.kind, cfg.horizon_steps)
    if key not in _SOLVER:
        _SOLVER[key] = PenaltySolver(cfg.solver, cfg.horizon_steps, model=cfg.model)
    return _SOLVER[key]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), footprint=st.sampled_from(["circle", "polygon"]),
       warm=st.sampled_from(["zero", "brake"]))
def test_ground_multistart_is_never_worse_than_the_single_start(seed, footprint, warm):
    cfg = ground_config("diff_drive", footprint, time_budget_s=10.0)
    prob = make_case(cfg, seed)
    solver = _solver(cfg)
    brake = BackupController(cfg).fallback_inputs(prob.velocity_mps, prob.channels)
    start = np.zeros((cfg.horizon_steps, 3)) if warm == "zero" else brake
    tol = cfg.solver.constraint_tolerance_m
    rank = _rank(tol)
    single = solver.solve(prob, warm_start=start)
    ms = MultiStart(MultiStartConfig())
    multi = ms.solve(solver, prob, start, brake, None, rank, _ranks_better)
    assert not _ranks_better(rank(single), rank(multi))
    if not _ranks_better(rank(multi), rank(single)):
        # The warm start's own solve is one of the candidates: the chosen one can only
        # be cheaper (same problem, same solver, deterministic); 1e-9 for the sums.
        assert multi.cost <= single.cost * (1 + 1e-9) + 1e-9, ms.last_report


def test_ackermann_keeps_the_single_start():
    cfg = ground_config("ackermann", "circle")
    assert BackupController(cfg)._multistart is None
    assert BackupController(ground_config("diff_drive", "circle"))._multistart is not None
