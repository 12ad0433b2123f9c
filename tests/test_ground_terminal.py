"""The diff-drive OCP's terminal terms (pcmpc.ground_terminal, ground_ocp._terminal_terms):
value, gradient and Gauss-Newton terminal weight against independent computations, the
rest point they remove (a waypoint behind the base, a wall in front of it), and the
multi-start with them never worse than the single start on seeded instances."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from _ground_cases import _wall_points, closed_loop, ground_config, make_case
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_models import _active_pairs, _dense_gauss_newton, _kernel_direction, _problem, _residuals, _some_inputs

import pcmpc
from pcmpc import BackupController, load_config
from pcmpc.config import CostToGoConfig, MultiStartConfig
from pcmpc.controller import _ranks_better
from pcmpc.costtogo import excess_field, terminal_excess
from pcmpc.ground_terminal import FADE_RADIUS_M, heading_term, with_ground_terminal
from pcmpc.multistart import MultiStart
from pcmpc.problem import Problem
from pcmpc.solver import PenaltySolver

W_X = 50.0  # excess weight (cost per m^2)
W_H = 30.0  # heading weight


def _with_terms(prob: Problem, phi: float = 2.0) -> Problem:
    """prob with an excess field around its cloud (discs of d + rho, toward its goal) and a
    heading term toward phi."""
    d = prob.distance_m + prob.covering.radius_m
    field = excess_field(prob.cloud_m, prob.reference[:2], d, 3.0, 0.1, W_X)
    return dataclasses.replace(prob, terminal=field, terminal_heading=np.array([W_H, phi]))


def _terminal_residuals(prob: Problem, u: np.ndarray) -> np.ndarray:
    """[sqrt(w_X) X(p_N), sqrt(w_h) sin((theta_N - phi) / 2)] from the numpy rollout."""
    tr = prob.trajectory(u)
    x = terminal_excess(prob.terminal.excess, prob.terminal.meta, tr.positions_m[-1, 0], tr.positions_m[-1, 1])[0]
    wh, phi = prob.terminal_heading
    return np.array([math.sqrt(prob.terminal.meta[3]) * x, math.sqrt(wh) * math.sin(0.5 * (tr.headings_rad[-1] - phi))])


def _inputs_ending_in_the_field(prob: Problem, seed: int) -> np.ndarray:
    """Random inputs whose p_N sees a nonzero excess (so the term's gradient is exercised)."""
    for s in range(seed, seed + 200):
        u = _some_inputs(prob, s)
        if abs(_terminal_residuals(prob, u)[0]) > 1e-3:
            return u
    raise AssertionError("no input sequence ends where the excess is nonzero")  # pragma: no cover


@pytest.mark.parametrize("footprint", ["circle", "polygon"])
def test_terminal_terms_add_their_value_exactly(footprint):
    prob = _problem("diff_drive", footprint, seed=3)
    full = _with_terms(prob)
    u = _inputs_ending_in_the_field(full, 4)
    r = _terminal_residuals(full, u)
    # f adds w_X X^2 + w_h sin^2(e / 2) (the residuals squared), to rounding of f (~1e3).
    assert full.cost(u) == pytest.approx(prob.cost(u) + float(r @ r), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("footprint", ["circle", "polygon"])
def test_terminal_gradient_matches_finite_differences(footprint):
    prob = _with_terms(_problem("diff_drive", footprint, seed=3))
    u = _inputs_ending_in_the_field(prob, 4)
    c = 300.0
    _, g = prob.penalized(u, c)
    # Central differences, h = 1e-6: truncation ~h^2 |f'''| (< 1e-8 here) plus rounding
    # ~eps |f| / h (|f| ~ 1e3: ~2e-7); 1e-5 relative with 1e-5 absolute covers both.
    h = 1e-6
    for k in range(u.shape[0]):
        for a in range(2):
            e = np.zeros_like(u)
            e[k, a] = h
            fd = (prob.penalized(u + e, c)[0] - prob.penalized(u - e, c)[0]) / (2 * h)
            assert g[k, a] == pytest.approx(fd, rel=1e-5, abs=1e-5), (k, a)
    # The heading term alone moves the gradient of the first yaw-rate input (theta_N is
    # linear in the yaw-rate inputs before the last: the lag delays each by a step): not
    # zero, so the test above exercises it.
    base = dataclasses.replace(prob, terminal_heading=np.zeros(2))
    assert abs(g[0, 1] - base.penalized(u, c)[1][0, 1]) > 1e-3


@pytest.mark.parametrize("footprint", ["circle", "polygon"])
def test_gauss_newton_direction_with_terminal_terms_solves_the_dense_system(footprint):
    # As test_models' dense check, with the two terminal residuals stacked onto the others:
    # the Riccati recursion's terminal weight Hx[N] must carry 2 w grad r grad r^T of both.
    prob = _with_terms(_problem("diff_drive", footprint, seed=3))
    u = _inputs_ending_in_the_field(prob, 4)
    c = 300.0
    n = prob.horizon_steps
    _, g = prob.penalized(u, c)
    active, d = _active_pairs(prob, u)

    def residuals(v):
        return np.concatenate([_residuals(prob, v, c, active), _terminal_residuals(prob, v)])

    free = np.array([True, True, False] * n)
    H = _dense_gauss_newton(prob, u, residuals, free)
    gf = g.reshape(-1)
    expected = np.zeros(3 * n)
    expected[free] = -np.linalg.solve(H[np.ix_(free, free)], gf[free])
    code, out = _kernel_direction(prob, u, c, d, free)
    assert code == 2
    # The finite-difference Jacobian's error (~1e-9 relative) through a system of
    # condition ~1e4: 1e-5 relative.
    assert np.allclose(out, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max()), np.abs(out - expected).max()
    # And the terms matter for the direction (the test is not vacuous).
    _, out2 = _kernel_direction(dataclasses.replace(prob, terminal_heading=np.zeros(2)), u, c, d, free)
    assert np.abs(out - out2).max() > 1e-3


def test_heading_term_points_at_the_waypoint_and_fades_near_it():
    cfg = ground_config("diff_drive", "polygon")
    far = Problem.build(cfg, [0, 0, 0], [-1.0, 1.0, 0, 0, 0, 0], np.zeros((0, 2)), channels=[0, 0])
    wh, phi = heading_term(far, 50.0)
    assert wh == 50.0 and phi == pytest.approx(0.75 * math.pi)
    near = Problem.build(cfg, [0, 0, 0], [0.5 * FADE_RADIUS_M, 0.0, 0, 0, 0, 0], np.zeros((0, 2)), channels=[0, 0])
    assert heading_term(near, 50.0)[0] == pytest.approx(50.0 * 0.25)
    at = Problem.build(cfg, [0, 0, 0], [0.0, 0.0, 0, 0, 0, 0], np.zeros((0, 2)), channels=[0, 0])
    assert not heading_term(at, 50.0).any()
    ack = Problem.build(ground_config("ackermann", "polygon"), [0, 0, 0], [-1.0, 1.0, 0, 0, 0, 0], np.zeros((0, 2)),
                        channels=[0, 0])
    assert with_ground_terminal(ack, np.zeros((0, 2)), CostToGoConfig(heading_weight=50.0)) is ack


def test_heading_term_only_where_nothing_blocks_the_way():
    # A wall across the way to the goal ahead: the way on is a detour, the heading term
    # (which would hold the base facing the goal, in front of the wall) is left off; the
    # same goal with the wall beside the way gets it.
    cfg = ground_config("diff_drive", "polygon")
    ctg = CostToGoConfig(heading_weight=50.0)
    across = _wall_points([1.5, -0.7], [1.5, 0.7], 0.03)
    prob = Problem.build(cfg, [0, 0, 0], [5.0, 0, 0, 0, 0, 0], across, channels=[0, 0])
    assert not with_ground_terminal(prob, across, ctg).terminal_heading.any()
    beside = _wall_points([0.5, 1.0], [3.0, 1.0], 0.03)
    prob = Problem.build(cfg, [0, 0, 0], [5.0, 0, 0, 0, 0, 0], beside, channels=[0, 0])
    assert with_ground_terminal(prob, beside, ctg).terminal_heading[0] == 50.0


def test_ground_excess_uses_the_body_half_width():
    cfg = ground_config("diff_drive", "polygon")
    assert cfg.footprint.half_width_m == pytest.approx(0.215)
    wall = _wall_points([1.0, -0.8], [1.0, 0.8], 0.03)
    prob = Problem.build(cfg, [0, 0, 0], [3.0, 0, 0, 0, 0, 0], wall, channels=[0, 0])
    out = with_ground_terminal(prob, wall, CostToGoConfig(ground_excess=True))
    assert out.terminal.meta[3] == 100.0 and not out.terminal_heading.any()
    # At a node 0.3 m in front of the wall (within d + half-width = 0.315 m) the march is
    # slowed: the excess there is larger than a disc of d alone gives.
    alone = excess_field(wall, [3.0, 0.0], prob.distance_m, 3.0, 0.1, 100.0)
    x_body = terminal_excess(out.terminal.excess, out.terminal.meta, 0.7, 0.0)[0]
    x_alone = terminal_excess(alone.excess, alone.meta, 0.7, 0.0)[0]
    assert x_body > x_alone + 0.1
    assert with_ground_terminal(prob, wall, CostToGoConfig(ground_excess=True, enabled=False)) is prob


def _jackal(heading_weight: float | None = None, multistart: bool = True):
    cfg = load_config(Path(pcmpc.__file__).parent / "configs" / "jackal.yaml")
    ctg = cfg.cost_to_go if heading_weight is None else dataclasses.replace(cfg.cost_to_go, heading_weight=heading_weight)
    return dataclasses.replace(cfg, cost_to_go=ctg, multistart=MultiStartConfig(enabled=multistart),
                               solver=dataclasses.replace(cfg.solver, time_budget_s=10.0))


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_waypoint_behind_with_a_wall_ahead_turns_and_goes():
    # The BARN rest point (docs/results_ground.md): at rest, forward only, a wall 0.6 m
    # ahead, the waypoint 1.2 m behind to the left (130 degrees) with its velocity
    # reference pointing there. Without the heading term the single start and the
    # multi-start (its turn starts included) stay where they are for 30 steps; with the
    # configured term (configs/jackal.yaml) the base starts turning at once (the input-rate
    # weight ramps w up: 37 degrees after 1 s, 90 after 1.6 s on this case), then drives
    # and is within 0.5 m of the waypoint after 3 s (0.4 m on this case).
    ang = math.radians(130.0)
    goal = [1.2 * math.cos(ang), 1.2 * math.sin(ang), 0.0]
    vref = [0.8 * math.cos(ang), 0.8 * math.sin(ang), 0.0]
    wall = _wall_points([0.6, -1.0], [0.6, 1.0], 0.03)
    for ms in (False, True):
        P, _ = closed_loop(_jackal(0.0, ms), wall, goal, vref, 30)
        assert np.abs(P).max() < 1e-3
    assert _jackal().cost_to_go.heading_weight > 0.0
    P, yaw = closed_loop(_jackal(), wall, goal, vref, 30)
    assert yaw[9] > math.radians(30.0) and yaw[16] > math.radians(90.0)
    assert math.hypot(P[-1, 0] - goal[0], P[-1, 1] - goal[1]) < 0.5


_SOLVERS = {}


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), footprint=st.sampled_from(["circle", "polygon"]),
       warm=st.sampled_from(["zero", "brake"]))
def test_multistart_with_the_heading_term_is_never_worse_than_the_single_start(seed, footprint, warm):
    # The seeded ground instances (goals in every direction, most of them constrained) with
    # the heading term: the multi-start's choice is never ranked worse, nor (same rank)
    # costlier, than the single start's solve from the same warm start.
    cfg = ground_config("diff_drive", footprint, time_budget_s=10.0)
    cfg = dataclasses.replace(cfg, cost_to_go=CostToGoConfig(heading_weight=50.0))
    # The term itself (with_ground_terminal leaves it off where an obstacle blocks the way,
    # most of these instances).
    base = make_case(cfg, seed)
    prob = dataclasses.replace(base, terminal_heading=heading_term(base, cfg.cost_to_go.heading_weight))
    assert prob.terminal_heading[0] > 0.0
    if footprint not in _SOLVERS:
        _SOLVERS[footprint] = PenaltySolver(cfg.solver, cfg.horizon_steps, model=cfg.model)
    solver = _SOLVERS[footprint]
    brake = BackupController(cfg).fallback_inputs(prob.velocity_mps, prob.channels)
    start = np.zeros((cfg.horizon_steps, 3)) if warm == "zero" else brake
    tol = cfg.solver.constraint_tolerance_m
    rank = lambda r: [0.0, max(0.0, r.max_violation_m - tol), 0.0]  # noqa: E731
    single = solver.solve(prob, warm_start=start)
    multi = MultiStart(MultiStartConfig()).solve(solver, prob, start, brake, None, rank, _ranks_better)
    assert not _ranks_better(rank(single), rank(multi))
    if not _ranks_better(rank(multi), rank(single)):
        assert multi.cost <= single.cost * (1 + 1e-9) + 1e-9


@pytest.mark.parametrize("field, value", [("heading_weight", -1.0), ("heading_weight", float("nan")),
                                          ("ground_excess", "yes")])
def test_config_is_validated(field, value):
    with pytest.raises(ValueError, match=f"cost_to_go.{field}"):
        CostToGoConfig(**{field: value})
