"""Outer loops for the safety constraints around PANOC: penalty method and ALM.

Penalty (OpEn's penalty method, the paper's solver): minimise f + (c/2) sum h^2 with PANOC,
then, while some predicted position is closer than d_s - constraint_tolerance_m to a
point, multiply c by penalty_update_factor and solve again from the last solution.

ALM: the same inner problem with per-pair multipliers y >= 0 on g = d_s^2 - |p - o|^2 <= 0,
y <- max(0, y + c g) after each inner solve; c grows only when the violation did not
shrink by half, so c stays moderate and the inner problems better conditioned.

The deadline is checked between inner solves, and bounds each inner solve's iteration
count through a running estimate of the time per iteration.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..config import OuterMethod, SolverConfig
from ..problem import (
    FIRST_CONSTRAINED_STEP,
    Problem,
    alm_update_kernel,
    cost_grad_kernel,
    step_min_r2_kernel,
    neighbour_lists,
    rollout_kernel,
)
from .clock import HAVE_KERNEL_CLOCK, NEVER_NS
from .panoc import STATUS_CONVERGED, STATUS_DEADLINE, STATUS_NOT_FINITE, WORK_ROWS, panoc_kernel
from .result import SolveResult, SolveStatus

__all__ = ["PanocSolver"]


class PanocSolver:
    """PANOC inside a penalty or augmented-Lagrangian outer loop.

    One instance owns the work arrays for a horizon of N steps and is reused across
    control steps (allocation-free inner loop). Not thread-safe: one per controller.
    """

    def __init__(self, settings: SolverConfig, horizon_steps: int):
        self.settings = settings
        n = 3 * int(horizon_steps)
        self._n = n
        mem = max(1, settings.lbfgs_memory)
        self._lbfgs_on = settings.lbfgs_memory > 0
        self._W = np.zeros((WORK_ROWS, n))
        self._S = np.zeros((mem, n))
        self._Y = np.zeros((mem, n))
        self._rho = np.zeros(mem)
        self._alpha = np.zeros(mem)
        self._P = np.zeros((n // 3 + 1, 3))
        self._V = np.zeros((n // 3 + 1, 3))
        self._LP = np.zeros((n // 3 + 1, 3))
        self._LV = np.zeros((n // 3 + 1, 3))
        self._grad = np.zeros(n)
        self._r2_steps = np.zeros(n // 3 + 1 - FIRST_CONSTRAINED_STEP)
        self._no_y = np.zeros((1, 1))
        self._nb_idx, self._nb_meta = neighbour_lists(n // 3, 1)
        #: cumulative PANOC counters: gamma halvings, tau = 0 steps, tau = 1 steps, rejected pairs
        self.stats = np.zeros(4, dtype=np.int64)
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) every kernel now, so the first control step meets its deadline."""
        from ..config import ControllerConfig

        original = self.settings
        cfg = ControllerConfig(horizon_steps=self._n // 3, solver=original)
        prob = Problem.build(cfg, np.zeros(3), np.ones(6), np.array([[0.5, 0.0]]))
        try:
            for method in OuterMethod:
                self.settings = dataclasses.replace(original, method=method)
                self.solve(prob, time_budget_s=60.0)
        finally:
            self.settings = original
        self.stats[:] = 0

    def _cost_and_violation(self, problem: Problem, u: np.ndarray, args: tuple) -> tuple[float, float]:
        """f(u) and the max violation of the constraint distance (m) over steps j >= 2."""
        f, _, _ = cost_grad_kernel(
            u, *args, 1.0, self._no_y, False, self._nb_idx, self._nb_meta, 0.0, 0.0, self._grad,
            self._P, self._V, self._LP, self._LV,
        )
        if problem.cloud_m.shape[0] == 0:
            return f, 0.0
        r2 = step_min_r2_kernel(self._P, problem.cloud_m, problem.step_counts, FIRST_CONSTRAINED_STEP, self._r2_steps)
        return f, max(0.0, problem.distance_m - math.sqrt(r2))

    def solve(
        self,
        problem: Problem,
        warm_start: np.ndarray | None = None,
        time_budget_s: float | None = None,
    ) -> SolveResult:
        """Solve the OCP from warm_start (shape (N, 3), m/s; default zeros).

        time_budget_s: wall-clock budget (default settings.time_budget_s). Never raises
        for numerical trouble: the status says what happened.
        """
        st = self.settings
        t0 = time.perf_counter()
        budget = st.time_budget_s if time_budget_s is None else float(time_budget_s)
        deadline = t0 + budget
        deadline_ns = time.monotonic_ns() + int(budget * 1e9) if HAVE_KERNEL_CLOCK else NEVER_NS
        n = self._n
        N = n // 3
        if problem.horizon_steps != N:
            raise ValueError(f"problem horizon {problem.horizon_steps} != solver horizon {N}")
        lo = np.tile(problem.config.limits.lower, N)  # per flat entry: no modulo in the kernel
        hi = np.tile(problem.config.limits.upper, N)
        u = np.zeros(n) if warm_start is None else np.array(warm_start, dtype=float).reshape(n)
        if not np.all(np.isfinite(u)):
            u[:] = 0.0
        args = problem.kernel_args()
        cloud = problem.cloud_m
        counts = problem.step_counts
        d_s = problem.distance_m  # the constraint distance (d_s + reduction spacing)
        use_alm = st.method is OuterMethod.ALM and cloud.shape[0] > 0
        y = np.zeros((N + 1, cloud.shape[0])) if use_alm else self._no_y
        if cloud.shape[0] > self._nb_idx.shape[1]:
            self._nb_idx, self._nb_meta = neighbour_lists(N, cloud.shape[0])
        margin = st.neighbor_margin_m
        c = st.initial_penalty
        inner_tol = max(st.initial_tolerance, st.tolerance)
        total_inner = 0
        outer = 0
        status = SolveStatus.MAX_ITERATIONS
        residual = math.inf
        violation = math.inf
        prev_violation = math.inf
        mem_rows = self._S.shape[0] if self._lbfgs_on else 0
        S = self._S[:mem_rows] if mem_rows else self._S[:0]
        Yb = self._Y[:mem_rows] if mem_rows else self._Y[:0]
        # Best safe iterate seen (starting with the warm start): returned if the outer loop
        # ends unsafe, e.g. after a too-long early step jumped across a thin row of points.
        best_u, best_f = None, math.inf
        f0, viol0 = self._cost_and_violation(problem, u, args)
        if viol0 <= st.constraint_tolerance_m:
            best_u, best_f = u.copy(), f0
        polished = False
        stalled = 0  # consecutive outer iterations that cut the violation by less than 10 %
        updates = 0  # penalty / multiplier updates, capped by max_outer_iterations - 1
        while True:
            outer += 1
            if outer > 1 and time.perf_counter() >= deadline:
                status = SolveStatus.DEADLINE
                break
            r_active2 = problem.d2
            if use_alm:
                r_active2 += float(y.max()) / (c * problem.gscale)
            r_list2 = (math.sqrt(r_active2) * (1 + 1e-12) + margin) ** 2
            it, residual, code = panoc_kernel(
                u, lo, hi, *args, c, y, use_alm, self._nb_idx, self._nb_meta, r_list2, margin * margin,
                inner_tol, st.max_inner_iterations, deadline_ns,
                self._W, S, Yb, self._rho, self._alpha, self._P, self._V, self._LP, self._LV, self.stats,
            )
            total_inner += it
            if code == STATUS_NOT_FINITE or not np.all(np.isfinite(u)):
                status = SolveStatus.NOT_FINITE
                break
            rollout_kernel(u, problem.velocity_mps, args[7], self._P, self._V)
            if cloud.shape[0]:
                r2 = step_min_r2_kernel(self._P, cloud, counts, FIRST_CONSTRAINED_STEP, self._r2_steps)
                violation = max(0.0, d_s - math.sqrt(r2))
            else:
                violation = 0.0
            inner_ok = code == STATUS_CONVERGED
            if violation <= st.constraint_tolerance_m:
                f_now, _ = self._cost_and_violation(problem, u, args)
                if f_now < best_f:
                    best_u, best_f = u.copy(), f_now
            if code == STATUS_DEADLINE:
                status = SolveStatus.DEADLINE
                break
            if violation <= st.constraint_tolerance_m:
                if inner_ok and inner_tol > st.tolerance and not polished and time.perf_counter() < deadline:
                    # Feasible, but solved loosely: one more solve, at the same penalty, to
                    # the final tolerance (not counted against max_outer_iterations).
                    inner_tol = st.tolerance
                    polished = True
                    continue
                status = SolveStatus.CONVERGED if inner_ok and inner_tol <= st.tolerance else SolveStatus.MAX_ITERATIONS
                break
            stalled = stalled + 1 if violation > 0.9 * prev_violation else 0
            if stalled >= 2:
                # A growing penalty no longer buys feasibility (e.g. the vehicle is already
                # inside d_s of a point): more outer iterations only cost time.
                status = SolveStatus.INFEASIBLE
                break
            if updates + 1 >= st.max_outer_iterations:
                status = SolveStatus.MAX_ITERATIONS
                break
            if time.perf_counter() >= deadline:
                status = SolveStatus.DEADLINE
                break
            if use_alm:
                alm_update_kernel(self._P, cloud, counts, problem.d2, problem.gscale, c, y, FIRST_CONSTRAINED_STEP)
                if violation > 0.5 * prev_violation:
                    c = min(c * st.penalty_update_factor, st.max_penalty)
            else:
                c = min(c * st.penalty_update_factor, st.max_penalty)
            prev_violation = violation
            updates += 1
            inner_tol = max(st.tolerance, inner_tol * st.tolerance_update_factor)
        if violation > st.constraint_tolerance_m and best_u is not None:
            u = best_u
            violation = self._cost_and_violation(problem, u, args)[1]
            if status is not SolveStatus.DEADLINE:
                status = SolveStatus.MAX_ITERATIONS
        f = self._cost_and_violation(problem, u, args)[0] if np.all(np.isfinite(u)) else math.nan
        return SolveResult(
            inputs_mps=u.reshape(N, 3).copy(),
            status=status,
            inner_iterations=int(total_inner),
            outer_iterations=int(outer),
            solve_time_s=time.perf_counter() - t0,
            cost=float(f),
            max_violation_m=float(violation),
            fixed_point_residual=float(residual),
            penalty=float(c),
        )
