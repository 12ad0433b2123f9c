"""Obstacle-free case: PANOC against the exact box-constrained least-squares optimum.

Without obstacles the OCP is a convex QP with a box: f(u) = |A u - b|^2 with A, b built
here from the prediction matrices and square roots of the weights, solved independently
by SciPy's bounded-variable least squares (BVLS, an active-set method exact to rounding).
"""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from pcmpc.config import ControllerConfig, SolverConfig
from pcmpc.model import prediction_matrices
from pcmpc.problem import Problem
from pcmpc.solver import PenaltySolver, SolveStatus


def _sqrt_psd(q):
    w, v = np.linalg.eigh(q)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


def _least_squares(problem: Problem):
    cfg = problem.config
    n = cfg.horizon_steps
    pred = prediction_matrices(cfg.model, n)
    eye3 = np.eye(3)
    # Flat u index 3k + axis: x-part of row j is kron(G[j], I3) acting on u.
    Gp = np.kron(pred.position_from_inputs, eye3)  # (3n, 3n)
    Gv = np.kron(pred.velocity_from_inputs, eye3)
    p_free = np.kron(pred.position_from_velocity, np.ones(3)) * np.tile(problem.velocity_mps, n)
    v_free = np.kron(pred.velocity_from_velocity, np.ones(3)) * np.tile(problem.velocity_mps, n)
    lx = _sqrt_psd(cfg.weights.state_matrix)
    lu = _sqrt_psd(cfg.weights.input_matrix)
    ld = _sqrt_psd(cfg.weights.input_rate_matrix)
    rows, rhs = [], []
    for j in range(n):
        sel = slice(3 * j, 3 * j + 3)
        Aj = np.vstack([Gp[sel], Gv[sel]])  # (6, 3n)
        bj = problem.reference - np.concatenate([p_free[sel], v_free[sel]])
        rows.append(lx @ Aj)
        rhs.append(lx @ bj)
        E = np.zeros((3, 3 * n))
        E[:, sel] = eye3
        rows.append(lu @ E)
        rhs.append(lu @ problem.input_reference_mps)
        D = E.copy()
        if j > 0:
            D[:, 3 * (j - 1) : 3 * j] = -eye3
            rows.append(ld @ D)
            rhs.append(np.zeros(3))
        else:
            rows.append(ld @ D)
            rhs.append(ld @ problem.previous_input_mps)
    A = np.vstack(rows)
    b = np.concatenate(rhs)
    lo = np.tile(cfg.limits.lower, n)
    hi = np.tile(cfg.limits.upper, n)
    sol = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14)
    return sol.x.reshape(n, 3), float(np.sum((A @ sol.x - b) ** 2))


def _cases(rng, k):
    for _ in range(k):
        v0 = rng.uniform(-1.5, 1.5, size=3)
        ref = np.concatenate([rng.uniform(-6, 6, size=3), rng.uniform(-1, 1, size=3)])
        yield v0, ref, rng.uniform(-1, 1, size=3)


INNER = [("panoc", "lbfgs"), ("panoc", "newton"), ("projected_newton", "newton"), ("projected_newton", "gauss_newton")]


@pytest.mark.parametrize("inner, direction", INNER)
@pytest.mark.parametrize("horizon", [5, 20, 40])
def test_tight_tolerance_matches_bvls_solution(horizon, inner, direction):
    settings = SolverConfig(inner=inner, direction=direction, tolerance=1e-9, max_inner_iterations=5000)
    cfg = ControllerConfig(horizon_steps=horizon, solver=settings)
    solver = PenaltySolver(cfg.solver, horizon)
    rng = np.random.default_rng(horizon)
    for v0, ref, uprev in _cases(rng, 8):
        prob = Problem.build(cfg, v0, ref, np.zeros((0, 2)), previous_input_mps=uprev)
        res = solver.solve(prob, time_budget_s=10.0)
        u_ls, f_ls = _least_squares(prob)
        assert res.status is SolveStatus.CONVERGED
        # The cost is strongly convex (Hessian >= 2 Q_u = 2 I), so |u - u*| <= |r| / mu
        # with |r|_inf <= 1e-9 over 3N <= 120 entries: <= 1e-8; 1e-6 leaves margin.
        np.testing.assert_allclose(res.inputs_mps, u_ls, atol=1e-6)
        assert res.cost == pytest.approx(f_ls, rel=1e-9, abs=1e-9)
        assert np.all(res.inputs_mps <= 1.0) and np.all(res.inputs_mps >= -1.0)


@pytest.mark.parametrize("inner, direction", INNER)
def test_default_tolerance_cost_is_near_optimal(inner, direction):
    cfg = ControllerConfig(solver=SolverConfig(inner=inner, direction=direction))
    solver = PenaltySolver(cfg.solver, cfg.horizon_steps)
    rng = np.random.default_rng(11)
    for v0, ref, uprev in _cases(rng, 10):
        prob = Problem.build(cfg, v0, ref, np.zeros((0, 2)), previous_input_mps=uprev)
        res = solver.solve(prob, time_budget_s=10.0)
        _, f_ls = _least_squares(prob)
        # Strong convexity (mu = 2) bounds the suboptimality by the gradient mapping G:
        # f(u) - f* <= (1 + gamma L)^2 |G|^2 / (2 mu) <= 4 * 60 * tol^2 / 4 = 6e-3 for the
        # default tol = 1e-2 per entry over 60 entries, i.e. ~1e-5 relative.
        assert res.status is SolveStatus.CONVERGED
        assert f_ls - 1e-9 <= res.cost <= f_ls + 60 * cfg.solver.tolerance**2
