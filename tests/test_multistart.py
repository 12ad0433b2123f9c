"""Multi-start (pcmpc.multistart): blocking clusters and detours, the saddle of a symmetric
cloud, hysteresis, never worse than the single start, configuration."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pcmpc import BackupController, ControllerConfig, SolverConfig
from pcmpc.config import MultiStartConfig
from pcmpc.controller import _ranks_better
from pcmpc.multistart import (
    SIDE_DEADBAND_M,
    MultiStart,
    blocking_clusters,
    detour_paths,
    detour_starts,
    side_of,
)
from pcmpc.problem import Problem
from pcmpc.sim.instances import KINDS, make_instance
from pcmpc.solver import PenaltySolver

# A generous budget: every solve runs to its caps, never to the clock (deterministic).
SOLVER = SolverConfig(time_budget_s=10.0)


def _half_cylinder(cx, r, shift_y=0.0, n=61):
    """The lit half of a cylinder at (cx, shift_y), mirror-symmetric about y = shift_y."""
    th = np.linspace(-np.pi / 2, np.pi / 2, n)
    return np.c_[cx - r * np.cos(th), shift_y + r * np.sin(th)]


def _rank(tol):
    # The controller's rank lists for a PenaltySolver without unknown space: only the
    # cloud's violation beyond the tolerance (see BackupController._violation_sums).
    return lambda r: [0.0, max(0.0, r.max_violation_m - tol), 0.0]


def _problem(cfg, cloud, v=0.6, goal=(5.0, 0.0, 0.0)):
    return Problem.build(cfg, [v, 0.0, 0.0], [*goal, 0.0, 0.0, 0.0], cloud, previous_input_mps=[v, 0.0, 0.0])


def test_cylinder_ahead_blocks_with_one_detour_per_side():
    cfg = ControllerConfig(horizon_steps=40)
    prob = _problem(cfg, _half_cylinder(2.0, 0.5, shift_y=0.2))
    blocking = blocking_clusters(prob)
    assert blocking.blocked
    paths = detour_paths(blocking, 4)
    assert sorted(s for s, _ in paths) == [(-1,), (1,)]
    # The cylinder's centre is 0.2 m left of the way: passing right is shorter, first.
    assert paths[0][0] == (-1,)
    d = prob.distance_m
    for sides, poly in paths:
        via = poly[1]
        # Via points keep d plus the margin from every point, on their side of the way.
        assert np.hypot(*(prob.cloud_m - via).T).min() >= d
        assert np.sign(via[1]) == sides[0]
        assert np.allclose(poly[-1], [5.0, 0.0])
    starts = detour_starts(prob, paths, np.zeros(40))
    for s in starts:
        # Inside the box, and flying toward the via point first.
        assert np.all(np.abs(s.inputs_mps) <= 1.0 + 1e-12)
        assert np.sign(s.inputs_mps[0, 1]) == s.sides[0]


def test_free_way_has_no_detours_and_no_side():
    cfg = ControllerConfig(horizon_steps=20)
    prob = _problem(cfg, _half_cylinder(2.0, 0.3, shift_y=2.5))  # well beside the way
    blocking = blocking_clusters(prob)
    assert not blocking.blocked
    assert detour_paths(blocking, 4) == []
    assert side_of(prob.predict(np.zeros((20, 3)))[0], blocking) == 0


def test_dead_end_gives_no_detour():
    # A wall 1 m ahead with side walls 1 m left and right (a dead end): the tangent
    # bearings of the one cluster are beyond a right angle on both sides.
    cfg = ControllerConfig(horizon_steps=20)
    s = np.linspace(-1.0, 1.0, 41)
    cloud = np.vstack([np.c_[np.full_like(s, 1.0), s], np.c_[s, np.full_like(s, 1.0)], np.c_[s, np.full_like(s, -1.0)]])
    prob = _problem(cfg, cloud, v=0.2)
    blocking = blocking_clusters(prob)
    assert blocking.blocked
    assert detour_paths(blocking, 4) == []


def test_two_blocking_clusters_give_chained_classes():
    # A corridor baffle left of the way, then one right of it (a slalom): the first
    # cluster is passed on the right, then the second on the left.
    cfg = ControllerConfig(horizon_steps=40)
    a = np.c_[np.full(40, 1.5), np.linspace(-0.2, 2.0, 40)]
    b = np.c_[np.full(40, 3.0), np.linspace(-2.0, 0.2, 40)]
    prob = _problem(cfg, np.vstack([a, b]), v=0.4)
    sides = [s for s, _ in detour_paths(blocking_clusters(prob), 4)]
    assert (-1, 1) in sides


@pytest.mark.parametrize("radius", [0.2, 0.5])
def test_multistart_leaves_the_saddle_of_a_symmetric_cloud_within_two_steps(radius):
    # Mirror-symmetric cloud, goal on the axis: the straight stop is a saddle, where the
    # single start stays (no lateral gradient by symmetry); the detours find the minima
    # that go around, 15-20 % cheaper (N = 40, where going around pays within the horizon;
    # the cost-to-go is off: this is the multi-start alone).
    cloud = _half_cylinder(2.0, radius)

    def run(enabled):
        cfg = ControllerConfig(horizon_steps=40, solver=SOLVER, multistart=MultiStartConfig(enabled=enabled),
                               cost_to_go={"enabled": False})
        ctrl = BackupController(cfg)
        cmds = [ctrl.step([0.6, 0, 0], [5, 0, 0], cloud, stamp_s=0.1 * k) for k in range(2)]
        return cmds

    single = run(False)
    multi = run(True)
    assert all(abs(c.velocity_mps[1]) < 1e-3 for c in single)
    assert max(abs(c.velocity_mps[1]) for c in multi) > 0.1
    assert multi[0].solve.cost < 0.9 * single[0].solve.cost
    assert all(c.predicted_violation_m <= SOLVER.constraint_tolerance_m for c in multi)


def test_hysteresis_keeps_the_side_under_a_1_mm_perturbation():
    cfg = ControllerConfig(horizon_steps=40, solver=SOLVER)
    solver = PenaltySolver(cfg.solver, 40)
    brake = np.zeros((40, 3))
    tol = cfg.solver.constraint_tolerance_m

    def solve(ms, shift):
        prob = _problem(cfg, _half_cylinder(2.0, 0.5, shift_y=shift))
        res = ms.solve(solver, prob, np.zeros((40, 3)), brake, None, _rank(tol), _ranks_better)
        return res, ms.last_report

    ms = MultiStart(MultiStartConfig())
    _, rep = solve(ms, 0.0)
    side = ms.side
    assert side != 0
    # Moving the cylinder 1 mm toward the chosen side makes the other side cheaper...
    free = MultiStart(MultiStartConfig(hysteresis_relative=0.0))
    solve(free, 0.0)
    free._side = side
    _, rep_free = solve(free, side * 1e-3)
    assert free.side == -side  # without hysteresis the choice flips
    # ...by far less than the threshold: the side is kept, and the report says why.
    for k in range(4):
        _, rep = solve(ms, side * 1e-3 * (1 if k % 2 == 0 else -1))
        assert ms.side == side
    solve(ms, side * 1e-3)
    assert ms.last_report.held_by_hysteresis


def test_hysteresis_gives_way_to_a_clear_cost_gain():
    cfg = ControllerConfig(horizon_steps=40, solver=SOLVER)
    solver = PenaltySolver(cfg.solver, 40)
    ms = MultiStart(MultiStartConfig(hysteresis_relative=0.05))
    tol = cfg.solver.constraint_tolerance_m
    prob = _problem(cfg, _half_cylinder(2.0, 0.5))
    ms.solve(solver, prob, np.zeros((40, 3)), np.zeros((40, 3)), None, _rank(tol), _ranks_better)
    side = ms.side
    # The cylinder moved 0.6 m toward the chosen side: the other side is far cheaper.
    prob = _problem(cfg, _half_cylinder(2.0, 0.5, shift_y=0.6 * side))
    ms.solve(solver, prob, np.zeros((40, 3)), np.zeros((40, 3)), None, _rank(tol), _ranks_better)
    assert ms.side == -side and not ms.last_report.held_by_hysteresis


_SOLVERS = {}


def _solver(n):
    if n not in _SOLVERS:
        _SOLVERS[n] = PenaltySolver(ControllerConfig(horizon_steps=n, solver=SOLVER).solver, n)
    return _SOLVERS[n]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(KINDS), seed=st.integers(0, 10_000), n=st.sampled_from([20, 40]),
       warm=st.sampled_from(["zero", "brake"]))
def test_multistart_is_never_worse_than_the_single_start(kind, seed, n, warm):
    cfg = ControllerConfig(horizon_steps=n, solver=SOLVER)
    inst = make_instance(kind, seed, cfg)
    prob = inst.problem(cfg)
    solver = _solver(n)
    brake = BackupController(cfg).fallback_inputs(prob.velocity_mps)
    start = np.zeros((n, 3)) if warm == "zero" else brake
    tol = cfg.solver.constraint_tolerance_m
    rank = _rank(tol)
    single = solver.solve(prob, warm_start=start)
    ms = MultiStart(MultiStartConfig())
    multi = ms.solve(solver, prob, start, brake, None, rank, _ranks_better)
    assert not _ranks_better(rank(single), rank(multi))
    if not _ranks_better(rank(multi), rank(single)):
        assert multi.cost <= single.cost * (1 + 1e-9) + 1e-9, ms.last_report


def _multistart_cost(cfg, prob, screen_iterations):
    n = cfg.horizon_steps
    ms = MultiStart(MultiStartConfig(screen_iterations=screen_iterations))
    brake = BackupController(cfg).fallback_inputs(prob.velocity_mps)
    res = ms.solve(_solver(n), prob, np.zeros((n, 3)), brake, None, _rank(cfg.solver.constraint_tolerance_m),
                   _ranks_better)
    return res, ms.last_report


@pytest.mark.parametrize("n, cases", [
    (20, [(kind, seed) for kind in KINDS for seed in range(1000, 1020)]),
    # N = 40: the two seeded mazes where a detour's minimum is 10-16 % below the warm
    # start's (bench/solver.py); the screening must not drop those detours.
    (40, [("maze", 1004), ("maze", 1008)]),
])
def test_screening_keeps_the_minimum_of_full_detour_solves(n, cases):
    cfg = ControllerConfig(horizon_steps=n, solver=SOLVER)
    dropped = 0
    for kind, seed in cases:
        prob = make_instance(kind, seed, cfg).problem(cfg)
        full, _ = _multistart_cost(cfg, prob, 0)
        screened, report = _multistart_cost(cfg, prob, MultiStartConfig().screen_iterations)
        dropped += len(report.screened_out)
        # Same minimum: the two runs differ only in where the detour's solve stops inside
        # the solver's tolerance (measured below 1e-5 relative); 1e-4 is the benchmarks'
        # "below IPOPT" threshold. Never a worse one.
        assert screened.cost <= full.cost * (1 + 1e-4), (kind, seed, report)
        assert screened.max_violation_m <= cfg.solver.constraint_tolerance_m + 1e-9
        if n == 40:
            assert not report.screened_out, (kind, seed, report)
            assert screened.cost < 0.95 * _solver(n).solve(prob).cost  # the detour's minimum
    if n == 20:
        # The saving: most detours at N = 20 slide back into the warm solution's basin
        # (every cylinder detour did; bench/solver.py), the screening drops them.
        assert dropped >= len(cases) // 2


def test_solver_settings_override_is_that_configuration():
    cfg = ControllerConfig(horizon_steps=20, solver=SOLVER)
    prob = make_instance("cylinder", 1003, cfg).problem(cfg)
    capped = SolverConfig(time_budget_s=10.0, max_outer_iterations=1, max_inner_iterations=5)
    a = _solver(20).solve(prob, settings=capped)
    b = PenaltySolver(capped, 20).solve(prob)
    np.testing.assert_array_equal(a.inputs_mps, b.inputs_mps)
    assert a.inner_iterations == b.inner_iterations <= 5
    # The next call without the override is the solver's own configuration again.
    np.testing.assert_array_equal(_solver(20).solve(prob).inputs_mps, PenaltySolver(SOLVER, 20).solve(prob).inputs_mps)
    with pytest.raises(ValueError, match="lbfgs_memory"):
        _solver(20).solve(prob, settings=SolverConfig(lbfgs_memory=3))


def test_disabled_multistart_is_the_single_solve():
    cfg = ControllerConfig(horizon_steps=20, solver=SOLVER, multistart=MultiStartConfig(enabled=False),
                           cost_to_go={"enabled": False})
    inst = make_instance("cylinder", 3, cfg)
    ctrl = BackupController(cfg)
    cmd = ctrl.step(inst.velocity_mps, inst.reference, inst.cloud_m, stamp_s=0.0)
    ref = PenaltySolver(cfg.solver, 20).solve(Problem.build(cfg, inst.velocity_mps, inst.reference, inst.cloud_m))
    np.testing.assert_allclose(cmd.inputs_mps, ref.inputs_mps, atol=1e-12)


def test_starts_share_the_time_budget():
    cfg = ControllerConfig(horizon_steps=40)
    prob = _problem(cfg, _half_cylinder(2.0, 0.5))
    ms = MultiStart(MultiStartConfig())
    solver = PenaltySolver(cfg.solver, 40)
    # A budget that the first solve uses up: no other start runs.
    ms.solve(solver, prob, np.zeros((40, 3)), np.zeros((40, 3)), 1e-7, _rank(1e-3), _ranks_better)
    assert ms.last_report.kinds == ("warm",)
    ms.solve(solver, prob, np.zeros((40, 3)), np.zeros((40, 3)), 10.0, _rank(1e-3), _ranks_better)
    assert len(ms.last_report.kinds) >= 2


def test_side_of_uses_the_nearest_blocking_cluster():
    cfg = ControllerConfig(horizon_steps=20)
    prob = _problem(cfg, _half_cylinder(2.0, 0.5))
    blocking = blocking_clusters(prob)
    P = np.zeros((21, 3))
    P[:, 0] = np.linspace(0.0, 3.0, 21)
    for lateral, side in [(1.5, 1), (-1.5, -1), (0.5 * SIDE_DEADBAND_M, 0)]:
        P[:, 1] = lateral * np.sin(np.linspace(0.0, np.pi, 21))
        if side == 0:
            P[:, 0] = np.linspace(0.0, 0.5, 21)  # stops in front
        assert side_of(P, blocking) == side


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("enabled", "yes", "multistart.enabled"),
        ("max_starts", 0, "multistart.max_starts"),
        ("hysteresis_relative", -0.1, "multistart.hysteresis_relative"),
        ("hysteresis_relative", 1.0, "multistart.hysteresis_relative"),
        ("screen_iterations", -1, "multistart.screen_iterations"),
        ("screen_iterations", 2.5, "multistart.screen_iterations"),
    ],
)
def test_config_is_validated_with_the_field_name(field, value, needle):
    with pytest.raises(ValueError, match=needle):
        MultiStartConfig(**{field: value})


def test_config_round_trips_through_yaml(tmp_path):
    from pcmpc.config import load_config, save_config

    cfg = ControllerConfig(multistart={"enabled": False, "max_starts": 3, "hysteresis_relative": 0.1})
    assert cfg.multistart == MultiStartConfig(False, 3, 0.1)
    cfg = cfg.replace(multistart={"enabled": False, "max_starts": 3, "hysteresis_relative": 0.1,
                                  "screen_iterations": 0})
    save_config(cfg, tmp_path / "c.yaml")
    assert load_config(tmp_path / "c.yaml") == cfg
    with pytest.raises(ValueError, match="multistart"):
        ControllerConfig.from_dict({"multistart": {"starts": 3}})
