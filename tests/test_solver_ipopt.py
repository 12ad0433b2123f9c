"""Obstacle cases against an independent general NLP solver (CasADi + IPOPT).

IPOPT solves the same OCP with the safety constraints as plain inequalities
|p_j - o_i|^2 >= d_s^2 (interior point, exact Hessian, tol 1e-8), built from the
prediction matrices rather than from our kernels. Instances: 10 seeded each of a cylinder
ahead, a wall, and a corridor with baffles, every one with all 360 lidar points, from
pcmpc.sim.instances (feasible by construction: braking keeps d_s).

Targets with the default settings: cost within 1 % of IPOPT's or lower, and max violation
of d_s under 5 mm. pcmpc runs with its defaults (cloud thinned to a 1 cm net, constraint
at d_s + 1 cm, see pcmpc.cloud.reduce_cloud); IPOPT gets every point at d_s, so the
comparison also covers what the reduction costs. Both start from the same point (zero inputs), so both meet the same
local minimum of this nonconvex problem unless one of them is not converged.
"""

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # reference NLP solvers: builds and solves take seconds

pytest.importorskip("casadi")

from pcmpc.config import CloudConfig, ControllerConfig, SolverConfig  # noqa: E402
from pcmpc.sim.instances import make_instances  # noqa: E402
from pcmpc.solver import PenaltySolver, SolveStatus  # noqa: E402
from pcmpc.solver.ipopt import IpoptSolver  # noqa: E402

INSTANCES = make_instances(10, seed=100)


@pytest.fixture(scope="module")
def ipopt_results():
    # IPOPT solves the unreduced problem: every point in reach, at d_s exactly.
    cfg = ControllerConfig(cloud=CloudConfig(reduction_spacing_m=0.0))
    ip = IpoptSolver(tolerance=1e-8)
    return [ip.solve(inst.problem(cfg)) for inst in INSTANCES]


@pytest.mark.parametrize(
    "inner, direction",
    [("panoc", "lbfgs"), ("panoc", "newton"), ("panoc", "gauss_newton"), ("projected_newton", "newton"),
     ("projected_newton", "gauss_newton")],
)
@pytest.mark.parametrize("method", ["penalty", "alm"])
def test_against_ipopt(ipopt_results, method, inner, direction):
    cfg = ControllerConfig(solver=SolverConfig(method=method, inner=inner, direction=direction))
    solver = PenaltySolver(cfg.solver, cfg.horizon_steps)
    constrained = 0
    for inst, ref in zip(INSTANCES, ipopt_results):
        assert inst.cloud_m.shape == (360, 2)
        prob = inst.problem(cfg)
        # Generous budget: this test is about the solution, the benchmark about time.
        res = solver.solve(prob, time_budget_s=1.0)
        assert res.status is SolveStatus.CONVERGED, (inst.kind, inst.seed, res)
        assert res.max_violation_m < 5e-3, (inst.kind, inst.seed, res.max_violation_m)
        # Re-check the violation independently over every original point (no culling),
        # against d_s itself.
        P, _ = prob.predict(res.inputs_mps)
        d = np.sqrt(((P[2:, None, :2] - inst.cloud_m[None]) ** 2).sum(axis=2)).min()
        assert d > cfg.safety.distance_m - 5e-3
        assert ref.status is SolveStatus.CONVERGED and ref.max_violation_m < 1e-6
        assert res.cost <= 1.01 * ref.cost, (inst.kind, inst.seed, res.cost, ref.cost)
        # Is the instance really constrained? The obstacle-free optimum must violate d_s.
        free = solver.solve(type(prob).build(cfg, prob.velocity_mps, prob.reference, np.zeros((0, 2)), prob.previous_input_mps))
        constrained += prob.max_violation_m(free.inputs_mps) > 0.05
    # Most instances have active constraints, so the comparison is not vacuous.
    assert constrained >= 15, constrained
