"""Reference backend: the same OCP solved by IPOPT through CasADi (optional, ``[dev]``).

An independent formulation for tests and benchmarks: the cost is rebuilt from the
prediction matrices (not from the compiled kernels) and the safety constraints are plain
inequalities |p_j - o_i|^2 >= d_s^2 (no penalty), for the same steps j = 2..N.
CasADi is imported lazily so the core does not depend on it.
"""

from __future__ import annotations

import time

import numpy as np

from ..model import prediction_matrices
from ..problem import FIRST_CONSTRAINED_STEP, Problem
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

        t_build = time.perf_counter()
        cfg = problem.config
        N = cfg.horizon_steps
        pred = prediction_matrices(cfg.model, N)
        u = ca.SX.sym("u", N, 3)
        v0 = problem.velocity_mps
        P = ca.DM(pred.position_from_velocity) @ ca.DM(v0.reshape(1, 3)) + ca.DM(pred.position_from_inputs) @ u
        V = ca.DM(pred.velocity_from_velocity) @ ca.DM(v0.reshape(1, 3)) + ca.DM(pred.velocity_from_inputs) @ u
        qx = ca.DM(cfg.weights.state_matrix)
        qu = ca.DM(cfg.weights.input_matrix)
        qdu = ca.DM(cfg.weights.input_rate_matrix)
        xref = ca.DM(problem.reference.reshape(1, 6))
        uref = ca.DM(problem.input_reference_mps.reshape(1, 3))
        uprev = ca.DM(problem.previous_input_mps.reshape(1, 3))
        f = 0
        for j in range(N):
            e = ca.horzcat(P[j, :], V[j, :]) - xref
            f += e @ qx @ e.T
            du = u[j, :] - uref
            f += du @ qu @ du.T
            dr = u[j, :] - (uprev if j == 0 else u[j - 1, :])
            f += dr @ qdu @ dr.T
        cloud = problem.cloud_m
        g = []
        if cloud.shape[0]:
            ox = ca.DM(cloud[:, 0])
            oy = ca.DM(cloud[:, 1])
            for j in range(FIRST_CONSTRAINED_STEP - 1, N):
                g.append((P[j, 0] - ox) ** 2 + (P[j, 1] - oy) ** 2)
        gvec = ca.vertcat(*g) if g else ca.SX(0, 1)
        x = ca.reshape(u.T, 3 * N, 1)  # flat row-major (u_0x, u_0y, u_0z, u_1x, ...)
        nlp = {"x": x, "f": f, "g": gvec}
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
        lo = np.tile(cfg.limits.lower, N)
        hi = np.tile(cfg.limits.upper, N)
        x0 = np.zeros(3 * N) if warm_start is None else np.clip(np.asarray(warm_start, float).reshape(-1), lo, hi)
        d2 = problem.distance_m**2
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
