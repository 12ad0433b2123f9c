"""Time-varying (moving-obstacle) and auxiliary (unknown-space) constraints in the OCP.

Checked against independent references: the penalised objective against a NumPy
formulation from the prediction matrices, the gradient against central differences,
the Newton direction against a dense solve with a finite-difference Hessian, the step cap
against the analytic entry time, and the solutions against CasADi + IPOPT with the same
constraints as plain inequalities on 24 seeded instances.
"""

import numpy as np
import pytest

from pcmpc.config import CloudConfig, ControllerConfig
from pcmpc.kernel_data import NO_MULTIPLIERS, NeighbourLists, NewtonWork, Penalty, Rollout
from pcmpc.model import prediction_matrices
from pcmpc.problem import FIRST_CONSTRAINED_STEP, Problem
from pcmpc.solver import PenaltySolver, SolveStatus
from pcmpc.solver.directions import position_hessians_kernel, riccati_direction_kernel, step_cap_kernel

EXACT = ControllerConfig(cloud=CloudConfig(reduction_spacing_m=0.0))
N = EXACT.horizon_steps
T = EXACT.model.sample_time_s


def _movers(rng, k, n=N):
    """k constant-velocity discs crossing ahead: positions (N+1, k, 2) at t_j = j T_s and
    distances (N+1, k) growing with time (an uncertainty radius that grows linearly)."""
    start = np.column_stack([rng.uniform(1.5, 4.0, k), rng.uniform(-3.0, 3.0, k)])
    vel = np.column_stack([rng.uniform(-1.2, 0.3, k), -np.sign(start[:, 1]) * rng.uniform(0.3, 1.2, k)])
    t = T * np.arange(n + 1)
    pos = start[None] + t[:, None, None] * vel[None]
    dist = 0.7 + rng.uniform(0.1, 0.3, k)[None] + 0.05 * t[:, None]
    return pos, dist


def _problem(rng, k=2, aux=True, cloud=True, cfg=EXACT):
    pos, dist = _movers(rng, k)
    pts = rng.uniform(-2.5, 2.5, size=(60, 2)) if cloud else np.zeros((0, 2))
    # Unknown-space boundary: a row of points behind the vehicle (a 270-degree sensor's
    # blind wedge closed at 0.4 m), kept at 0.1 m.
    a = np.linspace(-0.8, 0.8, 33)
    unknown = np.column_stack([np.full_like(a, -0.4), a]) if aux else None
    v0 = np.array([rng.uniform(0.0, 1.0), rng.uniform(-0.3, 0.3), 0.0])
    ref = np.array([rng.uniform(3.0, 6.0), rng.uniform(-1.0, 1.0), 0.0, 0.0, 0.0, 0.0])
    return Problem.build(cfg, v0, ref, pts, previous_input_mps=v0, moving_m=pos, moving_distance_m=dist,
                         unknown_m=unknown, unknown_distance_m=0.1)


def _numpy_penalty(problem, u, c):
    """sum over constrained steps of (c / 2) max(0, (D^2 - r^2) / (2 D))^2 for every cloud
    point (D = d), mover (its D_jk) and unknown point (its distance), from the prediction
    matrices (no kernel code)."""
    pred = prediction_matrices(problem.config.model, N)
    p = pred.positions(problem.velocity_mps, u.reshape(N, 3))
    pen = 0.0
    sets = [(problem.cloud_m, lambda j: problem.distance_m),
            (None, None),
            (problem.unknown_m, lambda j: problem.unknown_distance_m)]
    for j in range(FIRST_CONSTRAINED_STEP, N + 1):
        pj = p[j - 1, :2]
        for pts, dist in sets:
            if pts is None:
                pts, D = problem.moving_m[j], problem.moving_distance_m[j]
            else:
                D = dist(j)
            if len(pts) == 0:
                continue
            g = (D**2 - ((pj - pts) ** 2).sum(axis=1)) / (2 * D)
            pen += (np.maximum(0.0, c * g) ** 2).sum() / (2 * c)
    return pen


def test_penalty_matches_independent_numpy_formulation():
    rng = np.random.default_rng(1)
    active = 0
    for _ in range(10):
        prob = _problem(rng)
        u = rng.uniform(-1, 1, size=(N, 3))
        c = 10.0 ** rng.uniform(0, 4)
        psi, _ = prob.penalized(u, c)
        ref = prob.cost(u) + _numpy_penalty(prob, u, c)
        # Same sums in another order: ~1e-15 relative; 1e-10 leaves margin.
        assert psi == pytest.approx(ref, rel=1e-10)
        active += _numpy_penalty(prob, u, c) > 0
    assert active >= 8  # the random instances exercise the penalty


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(2)
    h = 1e-6
    for trial in range(5):
        prob = _problem(rng, k=3)
        u = rng.uniform(-1, 1, size=3 * N)
        c = 10.0 ** rng.uniform(1, 4)
        _, g = prob.penalized(u, c)
        g_fd = np.array([(prob.penalized(u + h * e, c)[0] - prob.penalized(u - h * e, c)[0]) / (2 * h)
                         for e in np.eye(3 * N)])
        # As in test_problem: truncation <= 1e-6 abs, rounding ~2e-5 abs against gradients
        # of norm >= 1e2, so 1e-5 relative to the norm.
        err = np.linalg.norm(g_fd - g.reshape(-1)) / np.linalg.norm(g)
        assert err < 1e-5, (trial, err)


def test_newton_direction_with_movers_matches_dense_newton():
    # c = 1: curvature small enough that the Hessian stays positive definite; the Riccati
    # direction must equal a dense solve with the central-difference Hessian.
    rng = np.random.default_rng(3)
    c = 1.0
    checked = 0
    for _ in range(6):
        prob = _problem(rng, k=2, aux=True, cloud=False)
        u = (np.tile([1.2, 0.0, 0.0], (N, 1)) + 0.2 * rng.standard_normal((N, 3))).reshape(-1)
        nw = NewtonWork.create(N)
        lists = NeighbourLists.create(N, 1, prob.unknown_m.shape[0])
        pen = Penalty(c, NO_MULTIPLIERS, False, 1.0, 0.0)
        active = position_hessians_kernel(u, prob.kernel_data(), pen, lists, Rollout.create(N), nw.H2)
        if active == 0:
            continue
        h = 1e-6
        grad = lambda x: prob.penalized(x.reshape(N, 3), c)[1].reshape(-1)  # noqa: E731
        H = np.array([(grad(u + h * e) - grad(u - h * e)) / (2 * h) for e in np.eye(3 * N)])
        H = 0.5 * (H + H.T)
        g = grad(u)
        nw.free[:] = 1.0
        d = np.zeros(3 * N)
        assert riccati_direction_kernel(g, np.zeros(3 * N), prob.kernel_data(), nw, 1.0, d)
        ref = np.linalg.solve(H, -g)
        # FD Hessian error ~1e-8 abs per entry, amplified by cond(H) < 1e4 (as in test_newton).
        assert np.abs(d - ref).max() <= 1e-5 * max(1.0, np.abs(ref).max())
        checked += 1
    assert checked >= 3


def test_step_cap_stops_at_entry_of_a_moving_disc():
    # A mover that sits 1.2 m ahead at every step; the direction drives straight at it.
    pos = np.zeros((N + 1, 1, 2))
    pos[:, 0, 0] = 1.2
    dist = np.full((N + 1, 1), 0.7)
    prob = Problem.build(EXACT, np.zeros(3), np.array([5.0, 0, 0]), np.zeros((0, 2)), moving_m=pos,
                         moving_distance_m=dist)
    ocp = prob.kernel_data()
    ro = Rollout.create(N)
    lists = NeighbourLists.create(N, 1)
    pen = Penalty(1e4, NO_MULTIPLIERS, False, 1.0, 0.09)
    x = np.zeros(3 * N)
    position_hessians_kernel(x, ocp, pen, lists, ro, NewtonWork.create(N).H2)
    d = np.tile([1.0, 0.0, 0.0], N)
    tau = step_cap_kernel(d, ocp, pen, lists, 0.3, 0.02, ro)
    assert 0.0 < tau < 1.0
    P, _ = prob.predict((x + tau * d).reshape(N, 3))
    # The deepest position sits exactly at D - depth (root of a quadratic: rounding only).
    assert np.hypot(P[2:, 0] - 1.2, P[2:, 1]).min() == pytest.approx(0.7 - 0.02, abs=1e-9)


def test_build_refuses_bad_perception_arrays_by_name():
    pos = np.zeros((N + 1, 1, 2))
    with pytest.raises(ValueError, match="moving_distance_m"):
        Problem.build(EXACT, np.zeros(3), np.ones(3), np.zeros((0, 2)), moving_m=pos)
    with pytest.raises(ValueError, match="moving_m must have shape"):
        Problem.build(EXACT, np.zeros(3), np.ones(3), np.zeros((0, 2)), moving_m=np.zeros((N, 1, 2)),
                      moving_distance_m=np.ones((N, 1)))
    with pytest.raises(ValueError, match="moving_distance_m must be > 0"):
        Problem.build(EXACT, np.zeros(3), np.ones(3), np.zeros((0, 2)), moving_m=pos,
                      moving_distance_m=np.zeros((N + 1, 1)))
    with pytest.raises(ValueError, match="unknown_distance_m"):
        Problem.build(EXACT, np.zeros(3), np.ones(3), np.zeros((0, 2)), unknown_m=np.ones((3, 2)))


@pytest.fixture(scope="module")
def instances():
    """24 seeded instances with 1-3 movers, static points and an unknown-space row, all
    feasible from rest: the vehicle starts still with a clear disc around it."""
    rng = np.random.default_rng(42)
    out = []
    while len(out) < 24:
        k = int(rng.integers(1, 4))
        pos, dist = _movers(rng, k)
        pts = rng.uniform(-3, 3, size=(80, 2))
        pts = pts[np.hypot(*pts.T) > 1.2]
        a = np.linspace(-0.8, 0.8, 33)
        unknown = np.column_stack([np.full_like(a, -0.4), a])
        ref = np.array([rng.uniform(3.0, 6.0), rng.uniform(-1.0, 1.0), 0.0, 0.0, 0.0, 0.0])
        prob = Problem.build(EXACT, np.zeros(3), ref, pts, moving_m=pos, moving_distance_m=dist,
                             unknown_m=unknown, unknown_distance_m=0.1)
        zero = np.zeros((N, 3))
        if prob.max_violation_m(zero) > 0.0:
            continue  # staying still would already be unsafe: not a fair instance
        out.append(prob)
    return out


@pytest.mark.slow
def test_solutions_agree_with_ipopt(instances):
    pytest.importorskip("casadi")
    from pcmpc.solver.ipopt import IpoptSolver

    ip = IpoptSolver(tolerance=1e-8)
    ours = PenaltySolver(EXACT.solver, N)
    constrained = 0
    for i, prob in enumerate(instances):
        ref = ip.solve(prob)
        res = ours.solve(prob, time_budget_s=1.0)
        assert ref.status is SolveStatus.CONVERGED and ref.max_violation_m < 1e-6, i
        assert res.status is SolveStatus.CONVERGED, (i, res.status)
        # The targets of the issue: violation < 5 mm (the solver's tolerance is 1 mm) and
        # cost within 1 % of IPOPT's (same start, zero inputs: the same local minimum).
        assert res.max_violation_m < 5e-3, (i, res.max_violation_m)
        assert res.cost <= 1.01 * ref.cost, (i, res.cost, ref.cost)
        # Independent violation check of the moving obstacles from the prediction.
        P, _ = prob.predict(res.inputs_mps)
        r = np.hypot(P[2:, None, 0] - prob.moving_m[2:, :, 0], P[2:, None, 1] - prob.moving_m[2:, :, 1])
        assert (prob.moving_distance_m[2:] - r).max() < 5e-3
        unconstrained = Problem.build(EXACT, prob.velocity_mps, prob.reference, np.zeros((0, 2)))
        free = ours.solve(unconstrained)
        constrained += prob.max_violation_m(free.inputs_mps) > 0.05
    assert constrained >= 12  # most instances are shaped by the constraints
