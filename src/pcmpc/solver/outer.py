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
import time
import warnings

import numba as nb
import numpy as np

from ..config import InnerDirection, InnerSolver, ModelConfig, OuterMethod, SolverConfig
from ..kernel_data import (
    NO_MULTIPLIERS,
    GroundNewtonWork,
    GroundRollout,
    LbfgsWork,
    NeighbourLists,
    NewtonWork,
    OuterSettings,
    Penalty,
    Rollout,
    SolverWork,
)
from ..problem import FIRST_CONSTRAINED_STEP, Problem
from .clock import HAVE_KERNEL_CLOCK, NEVER_NS, monotonic_ns
from .common import (
    CODE_CONVERGED,
    CODE_DEADLINE,
    CODE_INFEASIBLE,
    CODE_MAX_ITER,
    CODE_NOT_FINITE,
    INNER_PANOC,
    INNER_PROJECTED_NEWTON,
    STAT_NAMES,
    STATS_SIZE,
    STATUS,
)
from .directions import DIRECTION_GAUSS_NEWTON, DIRECTION_LBFGS, DIRECTION_NEWTON
from .dispatch import alm_update, cost_and_violation
from .panoc import WORK_ROWS, panoc_kernel
from .pnewton import pnewton_kernel
from .result import SolveResult

__all__ = ["PenaltySolver", "PanocSolver"]

_INNER = {InnerSolver.PANOC: INNER_PANOC, InnerSolver.PROJECTED_NEWTON: INNER_PROJECTED_NEWTON}
_DIRECTION = {
    InnerDirection.LBFGS: DIRECTION_LBFGS,
    InnerDirection.NEWTON: DIRECTION_NEWTON,
    InnerDirection.GAUSS_NEWTON: DIRECTION_GAUSS_NEWTON,
}


@nb.njit(cache=True, nogil=True)
def outer_kernel(u, ocp, y, use_alm, settings, deadline_ns, work, stats):  # pragma: no cover - compiled
    """Penalty / ALM loop around the inner solver; u (3N,) in place.

    ocp: OcpData; y (N+1, M): ALM multipliers (updated in place when use_alm, else the
    NO_MULTIPLIERS placeholder); settings: OuterSettings; deadline_ns: CLOCK_MONOTONIC
    deadline; work: SolverWork; stats: solver.common counters. Returns (status code,
    inner iterations, inner solves, last residual, violation (m), final c, f(u) or NaN
    when u is not finite)."""
    n = u.shape[0]
    best_u = work.best
    tol = settings.tolerance
    cons_tol = settings.constraint_tolerance_m
    margin = settings.neighbor_margin_m
    max_inner = settings.max_inner_iterations
    max_outer = settings.max_outer_iterations
    direction = settings.direction
    d = ocp.distance_m
    d2 = d * d
    gs = 0.5 / d
    c = settings.initial_penalty
    inner_tol = max(settings.initial_tolerance, tol)
    total = 0
    outer = 0
    status = CODE_MAX_ITER
    residual = np.inf
    violation = np.inf
    prev = np.inf
    # Best safe iterate seen, starting with the warm start: returned if the loop ends
    # unsafe (e.g. an early long step jumped across a thin row of points).
    has_best = False
    best_f = np.inf
    f0, viol0 = cost_and_violation(u, ocp, y, work)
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
            status = CODE_DEADLINE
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
        pen = Penalty(c, y, use_alm, r_list * r_list, margin * margin)
        if settings.inner == INNER_PROJECTED_NEWTON:
            it, residual, code = pnewton_kernel(u, ocp, pen, work.lists, inner_tol, max_inner, deadline_ns, work, stats,
                                                direction)
        else:
            it, residual, code = panoc_kernel(u, ocp, pen, work.lists, inner_tol, max_inner, deadline_ns, work, stats,
                                              direction)
        total += it
        finite = True
        for i in range(n):
            if not np.isfinite(u[i]):
                finite = False
                break
        if code == CODE_NOT_FINITE or not finite:
            status = CODE_NOT_FINITE
            break
        f_now, violation = cost_and_violation(u, ocp, y, work)
        if violation <= cons_tol and f_now < best_f:
            for i in range(n):
                best_u[i] = u[i]
            best_f = f_now
            has_best = True
        if code == CODE_DEADLINE:
            status = CODE_DEADLINE
            break
        inner_ok = code == CODE_CONVERGED
        if violation <= cons_tol:
            if inner_ok and inner_tol <= tol:
                status = CODE_CONVERGED
                break
            # Feasible but solved loosely, or the inner cap was hit: continue at the same
            # penalty to the final tolerance while solves and time remain (these polishing
            # solves count against max_outer like penalty updates).
            if polishes + updates + 1 < max_outer and monotonic_ns() < deadline_ns:
                inner_tol = tol
                polishes += 1
                continue
            status = CODE_MAX_ITER
            break
        stalled = stalled + 1 if violation > 0.9 * prev else 0
        if stalled >= 2:
            # A growing penalty no longer buys feasibility (the vehicle is already inside
            # d of a point): more outer iterations only cost time.
            status = CODE_INFEASIBLE
            break
        if polishes + updates + 1 >= max_outer:
            status = CODE_MAX_ITER
            break
        if monotonic_ns() >= deadline_ns:
            status = CODE_DEADLINE
            break
        if use_alm:
            alm_update(u, ocp, c, y, work)
            if violation > 0.5 * prev:
                c = min(c * settings.penalty_update_factor, settings.max_penalty)
        else:
            c = min(c * settings.penalty_update_factor, settings.max_penalty)
        prev = violation
        updates += 1
        inner_tol = max(tol, inner_tol * settings.tolerance_update_factor)
    if violation > cons_tol and has_best:
        for i in range(n):
            u[i] = best_u[i]
        _, violation = cost_and_violation(u, ocp, y, work)
        if status != CODE_DEADLINE:
            status = CODE_MAX_ITER
    # The cost of what is returned, here rather than in a second call from Python (a call
    # from the interpreter unboxes every bundle again: ~10 us).
    f_out = np.nan
    finite = True
    for i in range(n):
        if not np.isfinite(u[i]):
            finite = False
            break
    if finite:
        f_out, _ = cost_and_violation(u, ocp, y, work)
    return status, total, outer, residual, violation, c, f_out


class PenaltySolver:
    """The OCP solver: an inner solver (settings.inner: projected Newton, default, or PANOC,
    the paper's) inside a penalty or augmented-Lagrangian outer loop (settings.method).
    PANOC with L-BFGS, the paper's solver, is SolverConfig(inner="panoc", direction="lbfgs").

    Meets the :class:`pcmpc.solver.Solver` protocol. One instance owns the work arrays
    for a horizon of N steps and is reused across control steps (allocation-free inner
    loop). Not thread-safe: one per controller.
    """

    def __init__(self, settings: SolverConfig, horizon_steps: int, model: ModelConfig | None = None):
        """settings: the solver configuration; horizon_steps: N. model: also load (or
        compile) the kernels of this motion model now (default: omni only; any model is
        solved, a ground model's kernels then load at its first solve)."""
        if not isinstance(settings, SolverConfig):
            raise ValueError(f"settings must be a SolverConfig, got {type(settings).__name__}")
        N = int(horizon_steps)
        if N < 2:
            raise ValueError(f"horizon_steps must be >= 2, got {horizon_steps!r}")
        self.settings = settings
        n = 3 * N
        self._n = n
        self._work = SolverWork(
            W=np.zeros((WORK_ROWS, n)),
            grad=np.zeros(n),
            best=np.zeros(n),
            r2_steps=np.zeros(N + 1 - FIRST_CONSTRAINED_STEP),
            rollout=Rollout.create(N),
            lists=NeighbourLists.create(N, 1),
            newton=NewtonWork.create(N),
            lbfgs=LbfgsWork.create(settings.lbfgs_memory, n),
        )
        self._ground_work: dict[int, SolverWork] = {}
        self._box: tuple = (None, None, None)
        self._ground_box: tuple = (None, None, None)
        self._settings_key: SolverConfig | None = None
        self._settings_kernel: OuterSettings | None = None
        self._override_key: SolverConfig | None = None
        self._override_kernel: OuterSettings | None = None
        #: cumulative counters, indexed by the solver.common STAT_* constants (names:
        #: stats_by_name())
        self.stats = np.zeros(STATS_SIZE, dtype=np.int64)
        if model is not None and not isinstance(model, ModelConfig):
            raise ValueError(f"model must be a ModelConfig or None, got {type(model).__name__}")
        self._warm_up(model)

    def stats_by_name(self) -> dict[str, int]:
        """The cumulative counters by name (solver.common.STAT_NAMES)."""
        return {name: int(v) for name, v in zip(STAT_NAMES, self.stats)}

    def _warm_up(self, model: ModelConfig | None = None) -> None:
        """Load (or compile) every kernel now, so the first control step meets its deadline
        (omni's, and ``model``'s when it is a ground model)."""
        from ..config import ControllerConfig

        original = self.settings
        cfg = ControllerConfig(horizon_steps=self._n // 3, solver=original)
        probs = [Problem.build(cfg, np.zeros(3), np.ones(6), np.array([[0.5, 0.0]]))]
        if model is not None and model.is_ground:
            gcfg = ControllerConfig(horizon_steps=self._n // 3, solver=original, model=model)
            probs.append(Problem.build(gcfg, np.zeros(3), np.ones(6), np.array([[0.5, 0.0]])))
        try:
            for prob in probs:
                for method in OuterMethod:
                    self.settings = dataclasses.replace(original, method=method)
                    self.solve(prob, time_budget_s=60.0)
        finally:
            self.settings = original
        self.stats[:] = 0

    def _settings_cache(self, override: SolverConfig | None = None) -> OuterSettings:
        """OuterSettings for the current settings (rebuilt only when they change), or for
        a per-call override (cached by identity: a multi-start passes the same one)."""
        if override is not None:
            if self._override_key is not override:
                self._override_key = override
                self._override_kernel = self._kernel_settings(override)
            return self._override_kernel
        if self._settings_key is not self.settings:
            self._settings_key = self.settings
            self._settings_kernel = self._kernel_settings(self.settings)
        return self._settings_kernel

    def _kernel_settings(self, st: SolverConfig) -> OuterSettings:
        return OuterSettings(
            tolerance=st.tolerance, initial_tolerance=st.initial_tolerance,
            tolerance_update_factor=st.tolerance_update_factor, constraint_tolerance_m=st.constraint_tolerance_m,
            initial_penalty=st.initial_penalty, penalty_update_factor=st.penalty_update_factor,
            max_penalty=st.max_penalty, neighbor_margin_m=st.neighbor_margin_m,
            max_inner_iterations=int(st.max_inner_iterations), max_outer_iterations=int(st.max_outer_iterations),
            direction=_DIRECTION[st.direction], inner=_INNER[st.inner],
        )

    def _kernel_data(self, problem: Problem):
        model = problem.config.model
        if model.is_ground:
            if self._ground_box[0] is not model and self._ground_box[0] != model:
                N = self._n // 3
                lo, hi = problem.input_box()
                self._ground_box = (model, np.tile(lo, N), np.tile(hi, N))
            return problem.kernel_data(self._ground_box[1], self._ground_box[2])
        limits = problem.config.limits
        if self._box[0] is not limits and self._box[0] != limits:
            # Per flat entry (no modulo in the kernel); cached: the limits rarely change.
            N = self._n // 3
            self._box = (limits, np.tile(limits.lower, N), np.tile(limits.upper, N))
        return problem.kernel_data(self._box[1], self._box[2])

    def _work_for(self, problem: Problem) -> SolverWork:
        """The work arrays for this problem's model (omni: allocated at construction; a
        ground model: per footprint circle count, on first use), lists grown to its cloud."""
        N = self._n // 3
        m, a = problem.kernel_points
        if not problem.config.model.is_ground:
            lists = self._work.lists
            if m > lists.idx.shape[1] or a > lists.aux_idx.shape[1]:
                self._work = self._work._replace(lists=NeighbourLists.create(
                    N, max(m, lists.idx.shape[1]), max(a, lists.aux_idx.shape[1])))
            return self._work
        k = problem.covering.count
        work = self._ground_work.get(k)
        if work is None:
            work = self._work._replace(rollout=GroundRollout.create(N, k),
                                       lists=NeighbourLists.create(N, 1, 1, rows=problem.kernel_rows),
                                       newton=GroundNewtonWork.create(N))
        lists = work.lists
        if m > lists.idx.shape[1] or a > lists.aux_idx.shape[1]:
            work = work._replace(lists=NeighbourLists.create(N, max(m, lists.idx.shape[1]),
                                                             max(a, lists.aux_idx.shape[1]), rows=problem.kernel_rows))
        self._ground_work[k] = work
        return work

    def solve(
        self,
        problem: Problem,
        warm_start: np.ndarray | None = None,
        time_budget_s: float | None = None,
        *,
        settings: SolverConfig | None = None,
    ) -> SolveResult:
        """Solve the OCP from warm_start (shape (N, 3), m/s; default zeros).

        time_budget_s: wall-clock budget (default settings.time_budget_s). settings: this
        call's SolverConfig instead of self.settings (e.g. the multi-start's screening caps;
        the work arrays are shared, so its lbfgs_memory must be the solver's). Never raises for numerical trouble: the
        status says what happened.
        """
        st = self.settings if settings is None else settings
        if st.lbfgs_memory != self.settings.lbfgs_memory:
            raise ValueError(f"settings.lbfgs_memory must be the solver's ({self.settings.lbfgs_memory}): the "
                             f"L-BFGS work arrays are sized for it, got {st.lbfgs_memory!r}")
        t0 = time.perf_counter()
        budget = st.time_budget_s if time_budget_s is None else float(time_budget_s)
        deadline_ns = time.monotonic_ns() + int(budget * 1e9) if HAVE_KERNEL_CLOCK else NEVER_NS
        n = self._n
        N = n // 3
        if problem.horizon_steps != N:
            raise ValueError(f"problem horizon {problem.horizon_steps} != solver horizon {N}")
        ocp = self._kernel_data(problem)
        u = np.zeros(n) if warm_start is None else np.array(warm_start, dtype=float).reshape(n)
        if not np.all(np.isfinite(u)):
            u[:] = 0.0
        np.clip(u, ocp.lo, ocp.hi, out=u)
        m = problem.kernel_points[0]
        use_alm = st.method is OuterMethod.ALM and m > 0
        y = np.zeros((problem.kernel_rows, m)) if use_alm else NO_MULTIPLIERS
        work = self._work_for(problem)
        code, inner, outer, residual, violation, c, f = outer_kernel(
            u, ocp, y, use_alm, self._settings_cache(settings), deadline_ns, work, self.stats,
        )
        return SolveResult(
            inputs_mps=u.reshape(N, 3).copy(),
            status=STATUS[int(code)],
            inner_iterations=int(inner),
            outer_iterations=int(outer),
            solve_time_s=time.perf_counter() - t0,
            cost=float(f),
            max_violation_m=float(violation),
            fixed_point_residual=float(residual),
            penalty=float(c),
        )


class PanocSolver(PenaltySolver):
    """Deprecated alias of :class:`PenaltySolver` (the old name; it runs projected Newton by
    default). Kept for one release."""

    def __init__(self, settings: SolverConfig, horizon_steps: int):
        warnings.warn("PanocSolver is deprecated; use PenaltySolver (same arguments)", DeprecationWarning,
                      stacklevel=2)
        super().__init__(settings, horizon_steps)
