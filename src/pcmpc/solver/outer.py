"""Outer loops for the safety constraints: penalty method and ALM, compiled, around an
inner solver of the penalised subproblem (SolverConfig.inner): projected Newton
(solver.pnewton, default) or PANOC (solver.panoc, the paper's).

Penalty (OpEn's penalty method, the paper's solver): minimise f + penalty term with the
inner solver, then, while some predicted position is closer than d - constraint_tolerance_m to a point,
multiply c by penalty_update_factor and solve again from the last solution. The inner
tolerance starts at initial_tolerance and shrinks by tolerance_update_factor per outer
iteration; once feasible, further solves at the same penalty polish to the target
tolerance (also after an inner solve stopped at its iteration cap), within
max_outer_iterations solves in all and the deadline.

ALM: the same inner problem with per-pair multipliers y >= 0 on g <= 0,
y <- max(0, y + c g) after each inner solve; c grows only when the violation did not
shrink by half, so c stays moderate and the inner problems better conditioned.

The whole loop runs in one compiled call (no interpreter between inner solves); the
deadline is read from CLOCK_MONOTONIC inside it (see solver.clock). The Python class
owns the work arrays and turns the result into a SolveResult.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numba as nb
import numpy as np

from ..config import InnerDirection, InnerSolver, OuterMethod, SolverConfig
from ..problem import (
    FIRST_CONSTRAINED_STEP,
    Problem,
    alm_update_kernel,
    cost_grad_kernel,
    neighbour_lists,
    rollout_kernel,
    step_min_r2_kernel,
)
from .clock import HAVE_KERNEL_CLOCK, NEVER_NS, monotonic_ns
from .newton import DIRECTION_GAUSS_NEWTON, DIRECTION_LBFGS, DIRECTION_NEWTON, NewtonWork
from .panoc import STATS_SIZE, STATUS_CONVERGED, STATUS_DEADLINE, STATUS_NOT_FINITE, WORK_ROWS, panoc_kernel
from .pnewton import pnewton_kernel
from .result import SolveResult, SolveStatus

__all__ = ["PanocSolver"]

# Outer status codes (kernel) -> SolveStatus
_OUT_CONVERGED, _OUT_MAX_ITER, _OUT_NOT_FINITE, _OUT_DEADLINE, _OUT_INFEASIBLE = 0, 1, 2, 3, 4
_STATUS = {
    _OUT_CONVERGED: SolveStatus.CONVERGED,
    _OUT_MAX_ITER: SolveStatus.MAX_ITERATIONS,
    _OUT_NOT_FINITE: SolveStatus.NOT_FINITE,
    _OUT_DEADLINE: SolveStatus.DEADLINE,
    _OUT_INFEASIBLE: SolveStatus.INFEASIBLE,
}
INNER_PANOC, INNER_PROJECTED_NEWTON = 0, 1
_INNER = {InnerSolver.PANOC: INNER_PANOC, InnerSolver.PROJECTED_NEWTON: INNER_PROJECTED_NEWTON}
_DIRECTION = {
    InnerDirection.LBFGS: DIRECTION_LBFGS,
    InnerDirection.NEWTON: DIRECTION_NEWTON,
    InnerDirection.GAUSS_NEWTON: DIRECTION_GAUSS_NEWTON,
}
# Indices into the settings vector of outer_kernel.
_TOL, _TOL0, _TOL_FACTOR, _CONS_TOL, _C0, _RHO, _CMAX, _DIST, _MARGIN = range(9)


@nb.njit(cache=True, nogil=True)
def _cost_and_violation(u, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, no_counts, d2, gs,
                        nb_idx, nb_meta, no_y, grad, P, V, LP, LV, r2_steps, dist):  # pragma: no cover
    """f(u) (no safety term: zero counts, so the lists stay empty) and the max violation of
    ``dist`` over steps j >= 2 (m)."""
    f, _, _ = cost_grad_kernel(u, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, no_counts, d2, gs,
                               1.0, no_y, False, nb_idx, nb_meta, 0.0, 0.0, grad, P, V, LP, LV)
    if cloud.shape[0] == 0:
        return f, 0.0
    r2 = step_min_r2_kernel(P, cloud, counts, FIRST_CONSTRAINED_STEP, r2_steps)
    v = dist - np.sqrt(r2)
    return f, (v if v > 0.0 else 0.0)


@nb.njit(cache=True, nogil=True)
def outer_kernel(
    u, lo, hi, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, no_counts, d2, gs,
    y, use_alm, no_y, nb_idx, nb_meta, settings, max_inner, max_outer, deadline_ns,
    W, S, Yb, rho_buf, alpha_buf, P, V, LP, LV, stats, r2_steps, grad, best_u,
    direction, H2, gain, feed, Pm, pv, scratch, free, svec, inner_kind,
):  # pragma: no cover - compiled
    """Penalty / ALM loop around panoc_kernel; u (3N,) in place. Returns
    (status code, inner iterations, inner solves, last residual, violation (m), final c)."""
    n = u.shape[0]
    tol = settings[_TOL]
    cons_tol = settings[_CONS_TOL]
    dist = settings[_DIST]
    margin = settings[_MARGIN]
    c = settings[_C0]
    inner_tol = max(settings[_TOL0], tol)
    total = 0
    outer = 0
    status = _OUT_MAX_ITER
    residual = np.inf
    violation = np.inf
    prev = np.inf
    # Best safe iterate seen, starting with the warm start: returned if the loop ends
    # unsafe (e.g. an early long step jumped across a thin row of points).
    has_best = False
    best_f = np.inf
    f0, viol0 = _cost_and_violation(u, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, no_counts, d2, gs,
                                    nb_idx, nb_meta, no_y, grad, P, V, LP, LV, r2_steps, dist)
    if viol0 <= cons_tol:
        for i in range(n):
            best_u[i] = u[i]
        best_f = f0
        has_best = True
    polishes = 0
    stalled = 0
    updates = 0
    while True:
        outer += 1
        if outer > 1 and monotonic_ns() >= deadline_ns:
            status = _OUT_DEADLINE
            break
        r_active2 = d2
        if use_alm:
            ymax = 0.0
            for j in range(y.shape[0]):
                for i in range(y.shape[1]):
                    if y[j, i] > ymax:
                        ymax = y[j, i]
            r_active2 += ymax / (c * gs)
        r_list = np.sqrt(r_active2) * (1.0 + 1e-12) + margin
        if inner_kind == INNER_PROJECTED_NEWTON:
            it, residual, code = pnewton_kernel(
                u, lo, hi, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_alm,
                nb_idx, nb_meta, r_list * r_list, margin * margin, inner_tol, max_inner, deadline_ns,
                W, P, V, LP, LV, stats, direction, H2, gain, feed, Pm, pv, scratch, free, svec,
            )
        else:
            it, residual, code = panoc_kernel(
                u, lo, hi, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_alm,
                nb_idx, nb_meta, r_list * r_list, margin * margin, inner_tol, max_inner, deadline_ns,
                W, S, Yb, rho_buf, alpha_buf, P, V, LP, LV, stats,
                direction, H2, gain, feed, Pm, pv, scratch, free, svec,
            )
        total += it
        finite = True
        for i in range(n):
            if not np.isfinite(u[i]):
                finite = False
                break
        if code == STATUS_NOT_FINITE or not finite:
            status = _OUT_NOT_FINITE
            break
        f_now, violation = _cost_and_violation(u, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, no_counts,
                                               d2, gs, nb_idx, nb_meta, no_y, grad, P, V, LP, LV, r2_steps, dist)
        if violation <= cons_tol and f_now < best_f:
            for i in range(n):
                best_u[i] = u[i]
            best_f = f_now
            has_best = True
        if code == STATUS_DEADLINE:
            status = _OUT_DEADLINE
            break
        inner_ok = code == STATUS_CONVERGED
        if violation <= cons_tol:
            if inner_ok and inner_tol <= tol:
                status = _OUT_CONVERGED
                break
            # Feasible but solved loosely, or the inner cap was hit: continue at the same
            # penalty to the final tolerance while solves and time remain (these polishing
            # solves count against max_outer like penalty updates).
            if polishes + updates + 1 < max_outer and monotonic_ns() < deadline_ns:
                inner_tol = tol
                polishes += 1
                continue
            status = _OUT_MAX_ITER
            break
        stalled = stalled + 1 if violation > 0.9 * prev else 0
        if stalled >= 2:
            # A growing penalty no longer buys feasibility (the vehicle is already inside
            # d of a point): more outer iterations only cost time.
            status = _OUT_INFEASIBLE
            break
        if polishes + updates + 1 >= max_outer:
            status = _OUT_MAX_ITER
            break
        if monotonic_ns() >= deadline_ns:
            status = _OUT_DEADLINE
            break
        if use_alm:
            rollout_kernel(u, v0, dyn, P, V)
            alm_update_kernel(P, cloud, counts, d2, gs, c, y, FIRST_CONSTRAINED_STEP)
            if violation > 0.5 * prev:
                c = min(c * settings[_RHO], settings[_CMAX])
        else:
            c = min(c * settings[_RHO], settings[_CMAX])
        prev = violation
        updates += 1
        inner_tol = max(tol, inner_tol * settings[_TOL_FACTOR])
    if violation > cons_tol and has_best:
        for i in range(n):
            u[i] = best_u[i]
        _, violation = _cost_and_violation(u, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, no_counts,
                                           d2, gs, nb_idx, nb_meta, no_y, grad, P, V, LP, LV, r2_steps, dist)
        if status != _OUT_DEADLINE:
            status = _OUT_MAX_ITER
    return status, total, outer, residual, violation, c


class PanocSolver:
    """The OCP solver: projected Newton or PANOC (settings.inner) inside a penalty or
    augmented-Lagrangian outer loop (settings.method). The name is historical: it ran PANOC
    only; PANOC with L-BFGS, the paper's solver, is SolverConfig(inner="panoc",
    direction="lbfgs").

    One instance owns the work arrays for a horizon of N steps and is reused across
    control steps (allocation-free inner loop). Not thread-safe: one per controller.
    """

    def __init__(self, settings: SolverConfig, horizon_steps: int):
        self.settings = settings
        N = int(horizon_steps)
        n = 3 * N
        self._n = n
        mem = max(1, settings.lbfgs_memory)
        rows = mem if settings.lbfgs_memory > 0 else 0
        self._W = np.zeros((WORK_ROWS, n))
        self._S = np.zeros((mem, n))[:rows]
        self._Y = np.zeros((mem, n))[:rows]
        self._rho = np.zeros(mem)
        self._alpha = np.zeros(mem)
        self._P, self._V, self._LP, self._LV = (np.zeros((N + 1, 3)) for _ in range(4))
        self._grad = np.zeros(n)
        self._best = np.zeros(n)
        self._r2_steps = np.zeros(N + 1 - FIRST_CONSTRAINED_STEP)
        self._no_counts = np.zeros(N + 1, dtype=np.int64)
        self._no_y = np.zeros((1, 1))
        self._nb_idx, self._nb_meta = neighbour_lists(N, 1)
        self._newton = NewtonWork(N)
        self._box: tuple = (None, None, None)
        #: cumulative PANOC counters: gamma halvings, tau = 0 steps, tau = 1 steps, rejected
        #: L-BFGS pairs, exact-Hessian Newton directions, Gauss-Newton directions, evaluations
        self.stats = np.zeros(STATS_SIZE, dtype=np.int64)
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
        deadline_ns = time.monotonic_ns() + int(budget * 1e9) if HAVE_KERNEL_CLOCK else NEVER_NS
        n = self._n
        N = n // 3
        if problem.horizon_steps != N:
            raise ValueError(f"problem horizon {problem.horizon_steps} != solver horizon {N}")
        limits = problem.config.limits
        if self._box[0] != limits:
            # Per flat entry (no modulo in the kernel); cached: the limits rarely change.
            self._box = (limits, np.tile(limits.lower, N), np.tile(limits.upper, N))
        _, lo, hi = self._box
        u = np.zeros(n) if warm_start is None else np.array(warm_start, dtype=float).reshape(n)
        if not np.all(np.isfinite(u)):
            u[:] = 0.0
        np.clip(u, lo, hi, out=u)
        cloud = problem.cloud_m
        use_alm = st.method is OuterMethod.ALM and cloud.shape[0] > 0
        y = np.zeros((N + 1, cloud.shape[0])) if use_alm else self._no_y
        if cloud.shape[0] > self._nb_idx.shape[1]:
            self._nb_idx, self._nb_meta = neighbour_lists(N, cloud.shape[0])
        settings = np.array([
            st.tolerance, st.initial_tolerance, st.tolerance_update_factor, st.constraint_tolerance_m,
            st.initial_penalty, st.penalty_update_factor, st.max_penalty, problem.distance_m, st.neighbor_margin_m,
        ])
        (v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs) = problem.kernel_args()
        code, inner, outer, residual, violation, c = outer_kernel(
            u, lo, hi, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, self._no_counts, d2, gs,
            y, use_alm, self._no_y, self._nb_idx, self._nb_meta, settings, st.max_inner_iterations,
            st.max_outer_iterations, deadline_ns,
            self._W, self._S, self._Y, self._rho, self._alpha, self._P, self._V, self._LP, self._LV,
            self.stats, self._r2_steps, self._grad, self._best,
            _DIRECTION[st.direction], *self._newton.arrays(), _INNER[st.inner],
        )
        if np.all(np.isfinite(u)):
            f, _ = _cost_and_violation(
                u, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, self._no_counts, d2, gs,
                self._nb_idx, self._nb_meta, self._no_y, self._grad, self._P, self._V, self._LP, self._LV,
                self._r2_steps, problem.distance_m,
            )
        else:
            f = math.nan
        return SolveResult(
            inputs_mps=u.reshape(N, 3).copy(),
            status=_STATUS[int(code)],
            inner_iterations=int(inner),
            outer_iterations=int(outer),
            solve_time_s=time.perf_counter() - t0,
            cost=float(f),
            max_violation_m=float(violation),
            fixed_point_residual=float(residual),
            penalty=float(c),
        )
