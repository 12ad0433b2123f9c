"""The OCP kernels: cost against an independent NumPy formulation, gradient against finite
differences, and the exactness of the reachable-set point culling."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmpc.config import CloudConfig, ControllerConfig, WeightsConfig
from pcmpc.model import prediction_matrices
from pcmpc.problem import FIRST_CONSTRAINED_STEP, Problem, reach_radii


# Kernel tests run without thinning so every point is compared; the reduction has its own tests.
EXACT = ControllerConfig(cloud=CloudConfig(reduction_spacing_m=0.0))


def _random_problem(rng, cfg=None, n_points=200, spread=2.0, cloud=None):
    cfg = cfg or EXACT
    if cloud is None:
        cloud = rng.uniform(-spread, spread, size=(n_points, 2))
    v0 = rng.uniform(-1, 1, size=3)
    ref = np.concatenate([rng.uniform(-5, 5, size=3), rng.uniform(-0.5, 0.5, size=3)])
    return Problem.build(cfg, v0, ref, cloud, previous_input_mps=rng.uniform(-1, 1, 3))


def _numpy_objective(problem: Problem, u: np.ndarray, c: float, y=None, cloud=None) -> float:
    """Independent formulation from the prediction matrices (no kernel code), over every
    point of ``cloud`` (default: the problem's)."""
    cfg = problem.config
    n = cfg.horizon_steps
    pred = prediction_matrices(cfg.model, n)
    u = u.reshape(n, 3)
    p = pred.positions(problem.velocity_mps, u)
    v = pred.velocities(problem.velocity_mps, u)
    e = np.hstack([p, v]) - problem.reference
    f = np.einsum("ji,ik,jk->", e, cfg.weights.state_matrix, e)
    du = u - problem.input_reference_mps
    f += np.einsum("ji,ik,jk->", du, cfg.weights.input_matrix, du)
    dr = np.diff(np.vstack([problem.previous_input_mps, u]), axis=0)
    f += np.einsum("ji,ik,jk->", dr, cfg.weights.input_rate_matrix, dr)
    cloud = problem.cloud_m if cloud is None else cloud
    pen = 0.0
    for j in range(FIRST_CONSTRAINED_STEP, n + 1):  # p_j is row j - 1
        g = (problem.distance_m**2 - ((p[j - 1, :2] - cloud) ** 2).sum(axis=1)) / (2 * problem.distance_m)
        yj = 0.0 if y is None else y[j]
        w = np.maximum(0.0, c * g + yj)
        pen += (w**2).sum() / (2 * c)
    return f, pen


def test_cost_matches_independent_numpy_formulation():
    rng = np.random.default_rng(0)
    q = np.diag([2.0, 3.0, 1.0, 8.0, 7.0, 6.0])
    q[0, 3] = q[3, 0] = 0.5  # a full (non-diagonal) PSD weight exercises the coupling terms
    cfg = EXACT.replace(weights=WeightsConfig(state=q))
    for _ in range(10):
        prob = _random_problem(rng, cfg)
        u = rng.uniform(-1, 1, size=(cfg.horizon_steps, 3))
        c = 10.0 ** rng.uniform(0, 4)
        f_ref, pen_ref = _numpy_objective(prob, u, c)
        psi, _ = prob.penalized(u, c)
        # Same quantities summed in another order: ~1e-15 relative, 1e-10 leaves margin.
        assert prob.cost(u) == pytest.approx(f_ref, rel=1e-10)
        assert psi == pytest.approx(f_ref + pen_ref, rel=1e-10)
        assert pen_ref > 0.0  # the random clouds reach the trajectory: the penalty is exercised


@pytest.mark.parametrize("use_multipliers", [False, True])
def test_gradient_matches_central_differences(use_multipliers):
    rng = np.random.default_rng(3)
    h = 1e-6
    for trial in range(6):
        prob = _random_problem(rng)
        n = prob.horizon_steps
        u = rng.uniform(-1, 1, size=3 * n)
        c = 10.0 ** rng.uniform(1, 4)
        y = rng.uniform(0, 50, size=(n + 1, prob.cloud_m.shape[0])) if use_multipliers else None
        _, g = prob.penalized(u, c, y)
        g_fd = np.empty(3 * n)
        for i in range(3 * n):
            e = np.zeros(3 * n)
            e[i] = h
            g_fd[i] = (prob.penalized(u + e, c, y)[0] - prob.penalized(u - e, c, y)[0]) / (2 * h)
        # Central differences: truncation h^2/6 |psi'''| (psi is piecewise quartic in u, with
        # |psi'''| <~ c * 1e2 -> <= 1e-6 abs) plus rounding eps |psi| / h ~ 2e-16 * 1e5 / 1e-6
        # = 2e-5 abs, against gradients of norm >= 1e2: 1e-5 relative to the norm is safe
        # yet 1000x smaller than any indexing error would produce.
        err = np.linalg.norm(g_fd - g.reshape(-1)) / np.linalg.norm(g)
        assert err < 1e-5, (trial, err)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    vx=st.floats(-3, 3),
    vy=st.floats(-3, 3),
    umax=st.floats(0.1, 3.0),
)
def test_reach_radii_bound_every_admissible_trajectory(seed, vx, vy, umax):
    rng = np.random.default_rng(seed)
    from pcmpc.config import InputLimits

    cfg = ControllerConfig(limits=InputLimits(lower_mps=(-umax,) * 3, upper_mps=(umax,) * 3))
    n = cfg.horizon_steps
    v0 = np.array([vx, vy, 0.0])
    radii = reach_radii(cfg, v0)
    prob = Problem.build(cfg, v0, np.zeros(6), np.zeros((0, 2)))
    for _ in range(20):
        # Bang-bang inputs at the box corners are the extreme cases for the bound.
        u = rng.choice([-umax, umax], size=(n, 3)) if rng.random() < 0.5 else rng.uniform(-umax, umax, (n, 3))
        p, _ = prob.predict(u)
        assert np.all(np.hypot(p[:, 0], p[:, 1]) <= radii + 1e-12)


def test_culling_is_exact():
    rng = np.random.default_rng(7)
    for _ in range(10):
        cloud = rng.uniform(-6, 6, size=(500, 2))
        prob = _random_problem(rng, EXACT, cloud=cloud)
        assert prob.cloud_m.shape[0] < cloud.shape[0]  # some points are culled
        assert prob.step_counts[2] < prob.step_counts[-1]  # and fewer for early steps
        u = rng.uniform(-1, 1, size=(EXACT.horizon_steps, 3))
        c = 1e3
        f_ref, pen_ref = _numpy_objective(prob, u, c, cloud=cloud)  # every original point
        psi, _ = prob.penalized(u, c)
        assert psi == pytest.approx(f_ref + pen_ref, rel=1e-12)
        # The violation over the culled cloud equals the one over every original point
        # (both are zero or both come from the same nearest point).
        assert prob.max_violation_m(u) == prob.max_violation_m(u, cloud_m=cloud)


def test_first_step_is_not_constrained_and_reported():
    cfg = EXACT
    # Heading at 1 m/s towards a point 0.5 m ahead: p_1 = (0.1, 0) is 0.4 m from it.
    prob = Problem.build(cfg, [1.0, 0.0, 0.0], np.zeros(6), [[0.5, 0.0]])
    assert prob.initial_step_violation_m() == pytest.approx(0.3)
