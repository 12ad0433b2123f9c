"""Structured Newton directions (pcmpc.solver.directions) against independent references.

* The Riccati solve is checked against a dense solve with the Hessian built by central
  finite differences of the gradient (exact-curvature mode) and against a Gauss-Newton
  Hessian assembled from the prediction matrices of pcmpc.model (Gauss-Newton mode).
* The masked 3 x 3 inverse against numpy.linalg.inv.
* The step cap against the analytic entry point of a single obstacle.
"""

import numpy as np
import pytest

from pcmpc.config import ControllerConfig, SolverConfig
from pcmpc.model import prediction_matrices
from pcmpc.kernel_data import NO_MULTIPLIERS, NeighbourLists, NewtonWork, Penalty, Rollout
from pcmpc.problem import Problem
from pcmpc.sim.instances import make_instances
from pcmpc.solver import PenaltySolver, SolveStatus
from pcmpc.solver.common import STAT_CURVATURE_DIRECTIONS, STAT_FALLBACK_STEPS, STAT_GAUSS_NEWTON_DIRECTIONS
from pcmpc.solver.directions import position_hessians_kernel, riccati_direction_kernel, step_cap_kernel
from pcmpc.solver.directions.riccati import _masked_inverse

N = 12
CFG = ControllerConfig(horizon_steps=N)


def _setup(c, seed=0):
    inst = make_instances(1, seed=300 + seed, config=CFG)[seed % 2]  # cylinder or wall ahead
    prob = inst.problem(CFG)
    rng = np.random.default_rng(seed)
    # A sequence heading forward, so that several steps come within d of the cloud.
    u = np.tile([1.3, 0.0, 0.0], (N, 1)) + 0.2 * rng.standard_normal((N, 3))
    work = NewtonWork.create(N)
    lists = NeighbourLists.create(N, prob.cloud_m.shape[0])
    pen = Penalty(c, NO_MULTIPLIERS, False, (prob.distance_m + 0.3) ** 2, 0.09)
    active = position_hessians_kernel(u.reshape(-1), prob.kernel_data(), pen, lists, Rollout.create(N), work.H2)
    return prob, u, work, active, rng


def _fd_hessian(prob, u, c):
    n = u.size

    def grad(x):
        return prob.penalized(x.reshape(N, 3), c)[1].reshape(-1)

    h = 1e-6
    H = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        H[:, i] = (grad(u.reshape(-1) + e) - grad(u.reshape(-1) - e)) / (2 * h)
    return 0.5 * (H + H.T)


def _reference_direction(H, g, fixed, free):
    J = free > 0
    K = ~J
    d = np.zeros_like(g)
    d[K] = fixed[K]
    d[J] = np.linalg.solve(H[np.ix_(J, J)], -(g[J] + H[np.ix_(J, K)] @ fixed[K]))
    return d


def _riccati(prob, work, g, fixed, free, curvature):
    work.free[:] = free
    d = np.zeros_like(g)
    ok = riccati_direction_kernel(g, fixed, prob.kernel_data(), work, curvature, d)
    return ok, d


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_direction_matches_dense_newton(seed):
    # c = 1: the curvature term is small enough that the Hessian stays positive definite.
    c = 1.0
    prob, u, work, active, rng = _setup(c, seed)
    assert active > 0, "the test point must have active pairs"
    H = _fd_hessian(prob, u, c)
    assert np.linalg.eigvalsh(H).min() > 0
    g = prob.penalized(u, c)[1].reshape(-1)
    free = (rng.random(3 * N) > 0.3).astype(float)
    fixed = rng.standard_normal(3 * N)
    ok, d = _riccati(prob, work, g, fixed, free, 1.0)
    assert ok
    ref = _reference_direction(H, g, fixed, free)
    # FD Hessian: step 1e-6 on a gradient of size ~1e2 gives ~1e-8 absolute error per
    # entry (rounding) and no truncation error (psi is piecewise quadratic in p and the
    # point is away from kinks at this c); the solve amplifies by cond(H_JJ) < 1e4.
    assert np.abs(d - ref).max() <= 1e-5 * max(1.0, np.abs(ref).max())
    assert np.all(d[free == 0] == fixed[free == 0])


def test_gauss_newton_direction_matches_assembled_hessian():
    c = 1e4
    prob, u, work, active, rng = _setup(c, 1)
    assert active > 0
    # Independent assembly: cost Hessian by FD of the obstacle-free gradient (exact: the
    # cost is quadratic), plus c (dg~/du)(dg~/du)^T over active pairs from the prediction
    # matrices, dg~/du = -2 gs (p_j - o)^T dp_j/du.
    free_prob = Problem.build(CFG, prob.velocity_mps, prob.reference, np.zeros((0, 2)), prob.previous_input_mps)
    H = _fd_hessian(free_prob, u, c)
    pred = prediction_matrices(CFG.model, N)
    P, _ = prob.predict(u)
    gs, d2 = 0.5 / prob.distance_m, prob.distance_m**2  # the constraint scale 1 / (2 d) and d^2
    for j in range(2, N + 1):
        for o in prob.cloud_m[: prob.step_counts[j]]:
            diff = P[j, :2] - o
            if c * gs * (d2 - diff @ diff) > 0.0:
                jac = np.zeros(3 * N)
                for ax in range(2):
                    jac[ax::3] = -2.0 * gs * diff[ax] * pred.position_from_inputs[j - 1]
                H += c * np.outer(jac, jac)
    g = prob.penalized(u, c)[1].reshape(-1)
    free = np.ones(3 * N)
    free[[0, 4, 17]] = 0.0
    fixed = rng.standard_normal(3 * N)
    ok, d = _riccati(prob, work, g, fixed, free, 0.0)
    assert ok
    ref = _reference_direction(H, g, fixed, free)
    # Rounding only (FD of a quadratic is exact up to ~1e-8 per entry); c = 1e4 makes
    # cond(H) ~1e6, hence the looser 1e-4 relative bound.
    assert np.abs(d - ref).max() <= 1e-4 * max(1.0, np.abs(ref).max())


def test_indefinite_hessian_is_reported():
    # A large penalty at a point deep inside the cloud: the curvature term dominates.
    c = 1e3
    prob, u, work, active, rng = _setup(c, 0)
    H = _fd_hessian(prob, u, c)
    assert np.linalg.eigvalsh(H).min() < 0
    g = prob.penalized(u, c)[1].reshape(-1)
    ok, _ = _riccati(prob, work, g, np.zeros(3 * N), np.ones(3 * N), 1.0)
    assert not ok
    ok, d = _riccati(prob, work, g, np.zeros(3 * N), np.ones(3 * N), 0.0)
    assert ok and np.all(np.isfinite(d))
    # Gauss-Newton direction is a descent direction of psi.
    assert g @ d < 0


@pytest.mark.parametrize("mask", [(1, 1, 1), (1, 0, 1), (0, 1, 0), (0, 0, 0), (1, 1, 0)])
def test_masked_inverse(mask):
    rng = np.random.default_rng(sum(m << i for i, m in enumerate(mask)))
    a = rng.standard_normal((3, 3))
    m = a @ a.T + 0.1 * np.eye(3)
    HU = np.zeros((9, 3))
    HU[:3] = m
    assert _masked_inverse(HU, bool(mask[0]), bool(mask[1]), bool(mask[2]))
    idx = [i for i in range(3) if mask[i]]
    ref = np.zeros((3, 3))
    if idx:
        ref[np.ix_(idx, idx)] = np.linalg.inv(m[np.ix_(idx, idx)])
    np.testing.assert_allclose(HU[3:6], ref, rtol=1e-10, atol=1e-12)
    HU[:3] = -m
    assert _masked_inverse(HU, bool(mask[0]), bool(mask[1]), bool(mask[2])) is (not idx)


def test_step_cap_stops_at_entry_depth():
    # One point 1.2 m ahead; the direction accelerates straight at it from rest, at the
    # input bound (1 m/s), so the point is within reach of the later steps.
    ox = 1.2
    prob = Problem.build(CFG, np.zeros(3), np.array([5.0, 0, 0]), np.array([[ox, 0.0]]))
    assert prob.step_counts[-1] == 1
    ocp = prob.kernel_data()
    lists = NeighbourLists.create(N, 1)
    pen = Penalty(1e4, NO_MULTIPLIERS, False, (prob.distance_m + 0.3) ** 2, 0.09)
    ro = Rollout.create(N)
    work = NewtonWork.create(N)
    x = np.zeros(3 * N)
    position_hessians_kernel(x, ocp, pen, lists, ro, work.H2)
    d = np.tile([1.0, 0.0, 0.0], N)
    depth = 0.02
    tau = step_cap_kernel(d, ocp, pen, lists, 0.3, depth, ro)
    assert 0.0 < tau < 1.0
    Pt, _ = prob.predict((x + tau * d).reshape(N, 3))
    dist = np.hypot(Pt[2:, 0] - ox, Pt[2:, 1])
    # The deepest position sits exactly at d - depth (root of a quadratic: rounding only).
    assert dist.min() == pytest.approx(prob.distance_m - depth, abs=1e-9)
    # Moving away from the point is not capped.
    tau_away = step_cap_kernel(-d, ocp, pen, lists, 0.3, depth, ro)
    assert tau_away == 1.0


@pytest.mark.parametrize("direction", ["newton", "gauss_newton"])
def test_newton_panoc_needs_fewer_iterations(direction):
    # Same instances, same settings but the direction: the solutions agree (cost to 1e-4
    # relative: both stop at tolerance 1e-2 on the same local minimum) and the Newton
    # direction needs several times fewer inner iterations (the reason it exists).
    cfg = ControllerConfig(horizon_steps=20)
    lbfgs = PenaltySolver(SolverConfig(inner="panoc", direction="lbfgs"), 20)
    newton = PenaltySolver(SolverConfig(inner="panoc", direction=direction), 20)
    it_l = it_n = 0
    for inst in make_instances(3, seed=400, config=cfg):
        prob = inst.problem(cfg)
        a = lbfgs.solve(prob, time_budget_s=1.0)
        b = newton.solve(prob, time_budget_s=1.0)
        assert a.status is SolveStatus.CONVERGED and b.status is SolveStatus.CONVERGED
        assert b.cost == pytest.approx(a.cost, rel=1e-4)
        assert b.max_violation_m < 5e-3
        it_l += a.inner_iterations
        it_n += b.inner_iterations
    assert it_n * 2 < it_l, (it_n, it_l)
    assert newton.stats[STAT_CURVATURE_DIRECTIONS] + newton.stats[STAT_GAUSS_NEWTON_DIRECTIONS] > 0  # Newton directions were used


def _projected_gradient(prob, u, c):
    g = prob.penalized(u, c)[1].reshape(-1)
    x = u.reshape(-1)
    lo = np.tile(prob.config.limits.lower, prob.horizon_steps)
    hi = np.tile(prob.config.limits.upper, prob.horizon_steps)
    return np.abs(x - np.clip(x - g, lo, hi)).max()


def test_projected_newton_falls_back_to_gradient_steps_on_a_singular_hessian():
    # No input weights and no velocity weight: the last input moves only v_N, which costs
    # nothing, so the Hessian is singular, every Riccati factorisation fails and the
    # solver must make progress with its projected-gradient fallback alone.
    from pcmpc.config import WeightsConfig

    cfg = ControllerConfig(
        horizon_steps=N,
        weights=WeightsConfig(state=(1, 1, 1, 0, 0, 0), input=(0, 0, 0), input_rate=(0, 0, 0)),
        solver=SolverConfig(inner="projected_newton", max_inner_iterations=2000),
    )
    solver = PenaltySolver(cfg.solver, N)
    inst = make_instances(1, seed=500, config=cfg)[0]
    prob = inst.problem(cfg)
    res = solver.solve(prob, time_budget_s=5.0)
    assert res.status is SolveStatus.CONVERGED, res
    assert solver.stats[STAT_FALLBACK_STEPS] > 0  # gradient-fallback steps were taken
    assert res.max_violation_m < 5e-3
    # Stationary for the final penalised subproblem, to the solver's tolerance.
    assert _projected_gradient(prob, res.inputs_mps, res.penalty) <= cfg.solver.tolerance


@pytest.mark.parametrize("method", ["penalty", "alm"])
def test_projected_newton_is_stationary_and_needs_few_iterations(method):
    cfg = ControllerConfig(horizon_steps=40)
    pn = PenaltySolver(SolverConfig(inner="projected_newton", method=method), 40)
    lbfgs = PenaltySolver(SolverConfig(inner="panoc", direction="lbfgs", method=method), 40)
    it_pn = it_l = 0
    for inst in make_instances(3, seed=600, config=cfg):
        prob = inst.problem(cfg)
        a = pn.solve(prob, time_budget_s=2.0)
        b = lbfgs.solve(prob, time_budget_s=2.0)
        assert a.status is SolveStatus.CONVERGED, a
        assert a.max_violation_m < 5e-3
        # Same local minimum (both from zero): costs agree to the tolerance's effect.
        assert a.cost == pytest.approx(b.cost, rel=1e-3)
        if method == "penalty":
            assert _projected_gradient(prob, a.inputs_mps, a.penalty) <= pn.settings.tolerance
        it_pn += a.inner_iterations
        it_l += b.inner_iterations
    assert it_pn * 4 < it_l, (it_pn, it_l)


def test_projected_newton_on_the_ground_configuration_uses_newton_steps():
    # The ground robot locks z (lo = hi = 0) with zero z weights: its gradient is exactly 0
    # at the bound. Such components must count as active, or H_FF is singular and every
    # iteration falls back to a gradient step (a regression seen on BARN: 300-iteration
    # caps instead of ~10 iterations).
    from pcmpc.config import load_config
    from pcmpc.sim.batch import builtin_config_path

    cfg = load_config(builtin_config_path("ground_robot"))
    assert cfg.limits.lower[2] == cfg.limits.upper[2] == 0.0
    solver = PenaltySolver(cfg.solver, cfg.horizon_steps)
    for inst in make_instances(3, seed=700, config=cfg):
        prob = inst.problem(cfg)
        before = solver.stats.copy()
        res = solver.solve(prob, time_budget_s=5.0)
        used = solver.stats - before
        assert res.status is SolveStatus.CONVERGED, res
        assert np.all(res.inputs_mps[:, 2] == 0.0)
        assert used[1] == 0, "no gradient fallback steps expected"
        assert used[4] + used[5] >= res.inner_iterations  # a Newton direction every iteration


def test_active_components_with_zero_gradient_stay_at_their_own_bound():
    # z unweighted and unconstrained (the safety constraint is horizontal), box [-1, 1],
    # warm start z = -1: the z gradient is exactly 0, so every z component is active at
    # its lower bound and must stay there (not be sent to the opposite bound).
    from pcmpc.config import WeightsConfig

    cfg = ControllerConfig(
        horizon_steps=N,
        weights=WeightsConfig(state=(2, 2, 0, 8, 8, 0), input=(1, 1, 0), input_rate=(20, 20, 0)),
        solver=SolverConfig(inner="projected_newton"),
    )
    solver = PenaltySolver(cfg.solver, N)
    for inst in make_instances(2, seed=800, config=cfg):
        prob = inst.problem(cfg)
        warm = np.zeros((N, 3))
        warm[:, 2] = -1.0
        res = solver.solve(prob, warm_start=warm, time_budget_s=5.0)
        assert res.status is SolveStatus.CONVERGED, res
        assert np.all(res.inputs_mps[:, 2] == -1.0)


def test_projected_newton_converges_where_a_full_snap_to_the_bounds_fails():
    # N = 60 corridor (seed 1000): at c = 2.5e5 a point appears where sending the active
    # components all the way to their bounds (up to 1 mm) raises psi by more than any
    # step gains, for every tau; before the arc shrank that move with tau, both the Newton
    # and the gradient search failed there and the solve ended at the outer cap.
    from pcmpc.sim.instances import make_instance
    from pcmpc.sim.lidar import LidarConfig

    cfg = ControllerConfig(horizon_steps=60)
    inst = make_instance("maze", 1000, cfg, lidar=LidarConfig(num_beams=360, max_range_m=12.0))
    res = PenaltySolver(cfg.solver, 60).solve(inst.problem(cfg), time_budget_s=10.0)
    assert res.status is SolveStatus.CONVERGED, res
    assert res.max_violation_m < 5e-3
