"""Reference backend: the same OCP solved by IPOPT through CasADi (optional, ``[dev]``).

An independent formulation for tests and benchmarks: the cost is rebuilt from the
prediction matrices (pcmpc.solver._casadi_ocp, shared with the alpaqa backend; not from
the compiled kernels) and the safety constraints are plain
inequalities |p_j - o_i|^2 >= d_s^2 (no penalty), for the same steps j = 2..N.
CasADi is imported lazily so the core does not depend on it.
"""

from __future__ import annotations

import time

import numpy as np

from ..problem import Problem
from .result import SolveResult, SolveStatus

__all__ = ["IpoptSolver"]


class IpoptSolver:
    """Solve a Problem with IPOPT (interior point, exact Hessian from CasADi).

    tolerance: IPOPT's ``tol``. The result's ``solve_time_s`` counts IPOPT's solve only,
    not building the CasADi graph (reported separately as ``build_time_s``).
    """

    def __init__(self, tolerance: float = 1e-8, max_iterations: int = 3000):
        try:
            import casadi  # noqa: F401
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("IpoptSolver needs casadi: pip install 'pcmpc[dev]'") from exc
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.build_time_s = 0.0

    def solve(self, problem: Problem, warm_start: np.ndarray | None = None, time_budget_s: float | None = None) -> SolveResult:
        import casadi as ca

        from ._casadi_ocp import build_ocp

        t_build = time.perf_counter()
        cfg = problem.config
        N = cfg.horizon_steps
        # Every point at every constrained step (no culling), expanded (SX) graph.
        ocp = build_ocp(problem, cull=False)
        nlp = {"x": ocp.x, "f": ocp.f, "g": ocp.g}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.tol": self.tolerance,
            "ipopt.max_iter": self.max_iterations,
            "ipopt.sb": "yes",
        }
        if time_budget_s is not None:
            opts["ipopt.max_wall_time"] = float(time_budget_s)
        solver = ca.nlpsol("ref", "ipopt", nlp, opts)
        lo, hi, d2 = ocp.lower, ocp.upper, ocp.lower_bounds
        x0 = np.zeros(3 * N) if warm_start is None else np.clip(np.asarray(warm_start, float).reshape(-1), lo, hi)
        self.build_time_s = time.perf_counter() - t_build
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbx=lo, ubx=hi, lbg=d2, ubg=np.inf)
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        u_opt = np.array(sol["x"]).reshape(N, 3)
        ret = stats.get("return_status", "")
        if stats.get("success", False):
            status = SolveStatus.CONVERGED
        elif "Time" in ret or "CPUtime" in ret or "WallTime" in ret:
            status = SolveStatus.DEADLINE
        elif np.all(np.isfinite(u_opt)):
            status = SolveStatus.MAX_ITERATIONS
        else:
            status = SolveStatus.NOT_FINITE
        return SolveResult(
            inputs_mps=u_opt,
            status=status,
            inner_iterations=int(stats.get("iter_count", 0)),
            outer_iterations=1,
            solve_time_s=elapsed,
            cost=float(problem.cost(u_opt)),
            max_violation_m=float(problem.max_violation_m(u_opt)),
            fixed_point_residual=float("nan"),
            penalty=float("nan"),
        )
