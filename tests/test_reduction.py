"""Cloud reduction: the spacing-net's covering guarantee, and that the controller's
solution keeps d_s from every *original* point when it solves on the reduced cloud."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from pcmpc.cloud import reduce_cloud
from pcmpc.config import CloudConfig, ControllerConfig, SolverConfig
from pcmpc.problem import FIRST_CONSTRAINED_STEP, Problem
from pcmpc.sim.instances import KINDS, make_instance
from pcmpc.sim.lidar import LidarConfig
from pcmpc.solver import PenaltySolver, SolveStatus


def _clustered_cloud(rng, n):
    centres = rng.uniform(-4, 4, size=(rng.integers(1, 6), 2))
    pts = centres[rng.integers(0, len(centres), n)] + rng.normal(0, rng.uniform(0.01, 0.5), size=(n, 2))
    return pts


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 3000), spacing=st.floats(0.001, 0.3), max_range=st.floats(0.1, 8.0))
def test_spacing_net_covers_every_point_in_range(seed, n, spacing, max_range):
    rng = np.random.default_rng(seed)
    pts = _clustered_cloud(rng, n)
    kept, ranges = reduce_cloud(pts, max_range, spacing)
    r = np.hypot(pts[:, 0], pts[:, 1])
    inside = pts[r <= max_range]
    assert np.all(np.diff(ranges) >= 0)  # sorted by range
    np.testing.assert_allclose(ranges, np.hypot(kept[:, 0], kept[:, 1]))
    if inside.shape[0] == 0:
        assert kept.shape[0] == 0
        return
    tree = cKDTree(kept)
    # Covering: every original point in range is within `spacing` of a kept point.
    d, _ = tree.query(inside)
    assert d.max() < spacing
    # Packing: kept points are mutually at least `spacing` apart (no pair closer).
    assert not tree.query_pairs(spacing * (1 - 1e-12))


def test_spacing_zero_keeps_every_point_in_range():
    pts = np.array([[1.0, 0.0], [1.0, 0.0], [5.0, 0.0], [0.5, 0.5]])
    kept, _ = reduce_cloud(pts, 2.0, 0.0)
    assert kept.shape == (3, 2)


def _feasible_problem(rng, cfg):
    """A random clustered cloud around the vehicle, kept feasible: braking keeps d_s."""
    for _ in range(100):
        cloud = _clustered_cloud(rng, int(rng.integers(50, 4000)))
        v0 = np.array([*rng.uniform(-1, 1, 2), 0.0])
        prob = Problem.build(cfg, v0, np.concatenate([rng.uniform(-4, 4, 3), np.zeros(3)]), cloud, previous_input_mps=v0)
        brake, _ = prob.predict(np.zeros((cfg.horizon_steps, 3)))
        dmin = np.sqrt(((brake[1:, None, :2] - cloud[None]) ** 2).sum(axis=2)).min()
        if dmin > cfg.safety.distance_m + cfg.cloud.reduction_spacing_m + 0.02:
            return prob, cloud
    pytest.skip("no feasible random instance")  # pragma: no cover


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), spacing=st.sampled_from([0.005, 0.01, 0.03, 0.1]))
def test_reduced_solution_keeps_d_s_from_all_original_points(seed, spacing):
    cfg = ControllerConfig(cloud=CloudConfig(reduction_spacing_m=spacing), solver=SolverConfig(time_budget_s=5.0))
    rng = np.random.default_rng(seed)
    prob, cloud = _feasible_problem(rng, cfg)
    res = PenaltySolver(cfg.solver, cfg.horizon_steps).solve(prob)
    assert res.status is SolveStatus.CONVERGED
    P, _ = prob.predict(res.inputs_mps)
    d = np.sqrt(((P[FIRST_CONSTRAINED_STEP:, None, :2] - cloud[None]) ** 2).sum(axis=2)).min()
    # The solver keeps d_s + spacing - tol from the kept points (tol = constraint
    # tolerance); the net's covering radius is < spacing: so >= d_s - tol from every point.
    assert d >= cfg.safety.distance_m - cfg.solver.constraint_tolerance_m


@pytest.mark.parametrize("kind", KINDS)
def test_reduced_optimum_is_sandwiched_between_full_problems(kind):
    """Kept points are original points and cover them within s, so the reduced problem
    (d_s + s against the kept points) is at least as constrained as the full problem at
    d_s and at most as constrained as the full problem at d_s + s:
        f*(full, d_s) <= f*(reduced) <= f*(full, d_s + s).
    Each solve is within ~1e-5 relative of its optimum at tolerance 1e-6 (checked against
    IPOPT elsewhere), so the sandwich holds to 1e-4 relative."""
    s = 0.03
    tight = SolverConfig(tolerance=1e-6, time_budget_s=5.0, max_inner_iterations=3000)
    lidar = LidarConfig(num_beams=4000, max_range_m=12.0)
    base = ControllerConfig(solver=tight)
    inst = make_instance(kind, 7, base, lidar=lidar)
    costs = {}
    for name, cloud_cfg, d_s in [
        ("full", CloudConfig(reduction_spacing_m=0.0), 0.7),
        ("reduced", CloudConfig(reduction_spacing_m=s), 0.7),
        ("full+s", CloudConfig(reduction_spacing_m=0.0), 0.7 + s),
    ]:
        cfg = base.replace(cloud=cloud_cfg, safety=type(base.safety)(distance_m=d_s))
        prob = inst.problem(cfg)
        res = PenaltySolver(cfg.solver, cfg.horizon_steps).solve(prob)
        assert res.status is SolveStatus.CONVERGED
        costs[name] = res.cost
    assert costs["full"] <= costs["reduced"] * (1 + 1e-4)
    assert costs["reduced"] <= costs["full+s"] * (1 + 1e-4)
