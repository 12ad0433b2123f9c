"""Escape starts (pcmpc.multistart.escape_starts): with moving obstacles and an unsafe
warm solution, the multi-start also solves from full-speed flights toward the input box's
corners. Found in the people benchmark with the walkers' true future positions
(bench/people_oracle.py): the vehicle fled straight back from two people walking abreast
faster than it can fly, the warm start's basin, until they caught up."""

import math

import numpy as np
import pytest

from pcmpc import BackupController, ControllerConfig
from pcmpc.config import MultiStartConfig
from pcmpc.controller import _ranks_better
from pcmpc.multistart import MultiStart, escape_starts
from pcmpc.problem import Problem
from pcmpc.solver import PenaltySolver

# A deterministic solve (no deadline): the comparison is between minima, not budgets.
CFG = ControllerConfig(solver={"time_budget_s": 10.0})
N, T = CFG.horizon_steps, CFG.model.sample_time_s
D_WALKER = CFG.safety.distance_m + 0.3  # d_s + a 0.3 m person's radius
FLEE = np.tile([-1.0, 0.0, 0.0], (N, 1))  # the warm start: straight back at full speed
_SOLVER = PenaltySolver(CFG.solver, N, model=CFG.model)


def _walkers(centres, velocity, unknown_m=None):
    """Problem of a vehicle flying back at 0.8 m/s from people walking at `velocity`,
    and an independent violation sum: the predicted positions' depth inside d_s + radius
    of each person's true (constant-velocity) position, summed over steps 1..N (m)."""
    c0 = np.asarray(centres, dtype=float)
    t = T * np.arange(N + 1)
    M = c0[None] + t[:, None, None] * np.asarray(velocity, dtype=float)[None, None]
    D = np.full((N + 1, c0.shape[0]), D_WALKER)
    unknown = {} if unknown_m is None else {"unknown_m": unknown_m, "unknown_distance_m": 0.15}
    prob = Problem.build(CFG, [-0.8, 0.0, 0.0], [0, 0, 0], np.zeros((0, 2)), moving_m=M, moving_distance_m=D,
                         **unknown)

    def depth(result):
        P = prob.predict(result.inputs_mps)[0][:, :2]
        gap = np.hypot(P[:, None, 0] - M[:, :, 0], P[:, None, 1] - M[:, :, 1]) - D
        return float(np.maximum(-gap[1:], 0.0).sum())

    return prob, depth


def _solve(prob, depth, escapes):
    ms = MultiStart(MultiStartConfig(escape_starts=escapes))
    brake = BackupController(CFG).fallback_inputs(prob.velocity_mps)
    res = ms.solve(_SOLVER, prob, FLEE, brake, None, lambda r: [0.0, 0.0, depth(r)], _ranks_better)
    return res, ms.last_report


def test_escape_starts_are_full_speed_flights_toward_the_corners_of_the_box():
    prob, _ = _walkers([[2.0, 0.0]], [-1.0, 0.0])
    lo, hi = prob.input_box()
    z = np.linspace(-0.1, 0.1, N)
    four = escape_starts(prob, 4, z)
    corners = {(float(np.sign(s.inputs_mps[0, 0])), float(np.sign(s.inputs_mps[0, 1]))) for s in four}
    assert corners == {(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)}
    for s in four:
        u = s.inputs_mps
        assert s.kind == "escape" and u.shape == (N, 3)
        assert np.all(u[:, :2] == u[0, :2])  # constant over the horizon
        assert np.allclose(np.abs(u[0, :2]), [hi[0], hi[1]])  # the box's corners (symmetric box)
        assert np.array_equal(u[:, 2], z)
    # Ordered by alignment with the direction the warm solution flies: fleeing straight
    # back (-x), the two corners on that side come first.
    two = escape_starts(prob, 2, z, np.array([-0.9, 0.05]))
    assert [tuple(np.sign(s.inputs_mps[0, :2])) for s in two] == [(-1.0, 1.0), (-1.0, -1.0)]
    eight = escape_starts(prob, 8, z)
    on_axis = [s for s in eight if np.isclose(np.min(np.abs(s.inputs_mps[0, :2])), 0.0, atol=1e-12)]
    assert len(on_axis) == 4  # and the four axes at full speed
    for s in eight:
        assert np.all(s.inputs_mps[:, :2] >= lo[:2] - 1e-12) and np.all(s.inputs_mps[:, :2] <= hi[:2] + 1e-12)
        assert math.isclose(np.max(np.abs(s.inputs_mps[0, :2] / hi[:2])), 1.0)


@pytest.mark.parametrize("centres, speed", [
    # people abreast, walking at the vehicle faster than its 1 m/s per axis (found by a
    # seeded search over such instances; the violation drops by at least 0.5 m in both)
    ([[1.54, -0.61], [1.55, 0.09], [1.47, 0.99]], 1.42),
    ([[1.11, -0.91], [1.18, -0.86], [1.31, 0.28]], 1.25),
])
@pytest.mark.parametrize("escapes", [2, 4])
def test_escape_starts_get_out_of_the_way_of_people_faster_than_the_vehicle(centres, speed, escapes):
    prob, depth = _walkers(centres, [-speed, 0.0])
    without, rep0 = _solve(prob, depth, 0)
    with_, rep = _solve(prob, depth, escapes)
    assert "escape" not in rep0.kinds and "escape" in rep.kinds
    assert rep.kinds[rep.chosen] == "escape"
    # The warm start's minimum flees straight back and is caught; the escape's goes aside.
    assert depth(without) > 1.0 and depth(with_) < depth(without) - 0.5, (depth(without), depth(with_))
    assert abs(with_.inputs_mps[0, 1]) > 0.5  # sideways, at once


def test_escape_starts_run_only_with_people_about_and_an_unsafe_warm_solution():
    # Safe warm solution (people far, walking away): no escape start.
    prob, depth = _walkers([[4.0, 0.0]], [1.0, 0.0])
    _, rep = _solve(prob, depth, 4)
    assert "escape" not in rep.kinds
    # No moving obstacle: a static cloud inside d (unsafe) does not trigger them either.
    prob_s = Problem.build(CFG, [-0.8, 0.0, 0.0], [0, 0, 0], np.array([[0.5, 0.0], [0.5, 0.1]]))
    ms = MultiStart(MultiStartConfig(escape_starts=4))
    brake = BackupController(CFG).fallback_inputs(prob_s.velocity_mps)
    ms.solve(_SOLVER, prob_s, FLEE, brake, None, lambda r: [0.0, r.max_violation_m, 0.0], _ranks_better)
    assert "escape" not in ms.last_report.kinds
    # Unseen space within reach (a partial field of view: the boundary of what was
    # observed, 1.5 m behind the vehicle): the same unsafe instance runs no escape start.
    behind = np.column_stack((np.full(9, -1.5), np.linspace(-1.0, 1.0, 9)))
    prob_u, depth_u = _walkers([[1.54, -0.61], [1.55, 0.09], [1.47, 0.99]], [-1.42, 0.0], unknown_m=behind)
    assert prob_u.unknown_m.shape[0] > 0
    _, rep = _solve(prob_u, depth_u, 4)
    assert "escape" not in rep.kinds and len(rep.kinds) >= 2  # the warm and the brake start ran


@pytest.mark.parametrize("value", [-1, 1.5, "four", None])
def test_escape_starts_must_be_a_non_negative_integer(value):
    with pytest.raises(ValueError, match="escape_starts"):
        MultiStartConfig(escape_starts=value)
