"""Solver outcome: an explicit status and the numbers a user needs to trust a solution."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["SolveStatus", "SolveResult"]


class SolveStatus(str, enum.Enum):
    """How a solve ended."""

    CONVERGED = "converged"  # inner residual and constraint violation under tolerance
    MAX_ITERATIONS = "max_iterations"  # iteration caps reached first
    DEADLINE = "deadline"  # the time budget ran out
    NOT_FINITE = "not_finite"  # the iterate or the cost became NaN / inf
    INFEASIBLE = "infeasible"  # the violation stopped shrinking as the penalty grew: no input keeps d_s

    @property
    def ok(self) -> bool:
        return self is SolveStatus.CONVERGED


@dataclass(frozen=True)
class SolveResult:
    """Result of one solve.

    inputs_mps: the input sequence u_0..u_{N-1}, shape (N, 3), m/s, inside the input box.
    status: SolveStatus. inner_iterations: inner-solver iterations summed over outer iterations.
    outer_iterations: inner solves run (penalty / ALM updates + 1, plus a final polish
    at the target tolerance when the looser early solves were already feasible). solve_time_s: wall clock, s.
    cost: f(u), the cost without safety terms. max_violation_m: max(0, d_s - distance)
    over constrained steps and points, m. fixed_point_residual: |u - T_gamma(u)|_inf / gamma
    at the last inner iterate. penalty: final penalty weight c.
    """

    inputs_mps: np.ndarray
    status: SolveStatus
    inner_iterations: int
    outer_iterations: int
    solve_time_s: float
    cost: float
    max_violation_m: float
    fixed_point_residual: float
    penalty: float
