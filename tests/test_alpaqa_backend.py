"""The alpaqa backend (ALM + PANOC, optional) against IPOPT on the same problems.

Six seeded instances (two each of a cylinder, a wall and a corridor with baffles, 360
lidar points, pcmpc's default reduced problem at problem.distance_m), solved from zero
inputs by alpaqa and by IPOPT (tol 1e-8): alpaqa must converge, keep the constraint
distance to within 5 mm and reach IPOPT's cost to within 1 %, so that the timings in
bench/compare.py compare solvers that solve the same problem to a comparable answer.

The first run compiles one C problem per instance (a few seconds each, cached by alpaqa
on disk afterwards). The CasADi construction shared by the reference backends is checked
against the compiled kernels without alpaqa.
"""

import shutil

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # reference NLP solvers: builds and solves take seconds

ca = pytest.importorskip("casadi", reason="the reference backends need casadi ([dev])")

from pcmpc.config import ControllerConfig  # noqa: E402
from pcmpc.problem import Problem  # noqa: E402
from pcmpc.sim.instances import make_instances  # noqa: E402
from pcmpc.solver import SolveStatus  # noqa: E402
from pcmpc.solver._casadi_ocp import build_ocp, build_parametric_ocp, parameter_value  # noqa: E402

CFG = ControllerConfig(horizon_steps=20)
INSTANCES = make_instances(2, seed=100, config=CFG)


def _alpaqa():
    try:
        import alpaqa  # noqa: F401
    except ImportError:
        pytest.skip("alpaqa is not installed (pip install alpaqa==1.1.0a2)")
    missing = [tool for tool in ("cmake", "ninja", "cc") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"alpaqa compiles its problems and needs {', '.join(missing)} on PATH")
    from pcmpc.solver.alpaqa_backend import AlpaqaSolver

    return AlpaqaSolver


@pytest.fixture(scope="module")
def problems():
    return [inst.problem(CFG) for inst in INSTANCES]


@pytest.fixture(scope="module")
def ipopt_results(problems):
    from pcmpc.solver.ipopt import IpoptSolver

    ip = IpoptSolver(tolerance=1e-8)
    return [ip.solve(p) for p in problems]


def test_casadi_ocp_matches_kernels(problems):
    """Cost and constraint values of the shared CasADi forms equal the kernels'."""
    rng = np.random.default_rng(3)
    for prob in problems[:3]:
        u = rng.uniform(-1.0, 1.0, (CFG.horizon_steps, 3))
        P, _ = prob.predict(u)
        d2 = ((P[2:, None, :2] - prob.cloud_m[None]) ** 2).sum(axis=2)  # (N - 1, M)
        for sym in (ca.SX.sym, ca.MX.sym):
            full = build_ocp(prob, sym=sym)
            f, g = ca.Function("fg", [full.x], [full.f, full.g])(u.reshape(-1))
            assert float(f) == pytest.approx(prob.cost(u), rel=1e-12)
            np.testing.assert_allclose(np.asarray(g).ravel(), d2.ravel(), rtol=1e-12, atol=1e-12)
            culled = build_ocp(prob, cull=True, sym=sym)
            g = np.asarray(ca.Function("g", [culled.x], [culled.g])(u.reshape(-1))).ravel()
            assert culled.num_constraints == int(prob.step_counts[2:].sum())
            # Culling keeps the pairs within reach: the smallest distance is unchanged.
            assert np.sqrt(g.min()) == pytest.approx(np.sqrt(d2.min()), rel=1e-12)
        cap = 256
        par = build_parametric_ocp(CFG, cap)
        f, g = ca.Function("fg", [par.x, par.param], [par.f, par.g])(u.reshape(-1), parameter_value(prob, cap))
        g = np.asarray(g).reshape(cap, CFG.horizon_steps - 1).T  # point-major
        m = prob.cloud_m.shape[0]
        assert float(f) == pytest.approx(prob.cost(u), rel=1e-12)
        np.testing.assert_allclose(g[:, :m], d2, rtol=1e-12, atol=1e-12)
        assert g[:, m:].min() > 1e5  # padding is never active
        assert par.d2 == pytest.approx(prob.distance_m**2)


def test_alpaqa_feasible_and_matches_ipopt(problems, ipopt_results):
    AlpaqaSolver = _alpaqa()
    # One compiled problem (parametric, 256 point slots) for the six instances keeps a
    # first run, with alpaqa's cache empty, short; the per-instance structure the
    # benchmark times is checked against it below (same algorithm, same feasible set).
    solver = AlpaqaSolver(structure="parametric", capacity=256)
    for inst, prob, ref in zip(INSTANCES, problems, ipopt_results):
        res = solver.solve(prob)
        where = (inst.kind, inst.seed)
        assert res.status is SolveStatus.CONVERGED, (where, res)
        assert res.inputs_mps.shape == (CFG.horizon_steps, 3)
        assert np.all(res.inputs_mps >= CFG.limits.lower - 1e-12) and np.all(res.inputs_mps <= CFG.limits.upper + 1e-12)
        assert res.max_violation_m < 5e-3, (where, res.max_violation_m)
        assert res.max_violation_m == pytest.approx(prob.max_violation_m(res.inputs_mps))
        assert ref.status is SolveStatus.CONVERGED and ref.max_violation_m < 1e-6, (where, ref)
        assert abs(res.cost / ref.cost - 1.0) <= 0.01, (where, res.cost, ref.cost)
        assert res.solve_time_s > 0.0 and solver.build_time_s >= 0.0
        assert res.inner_iterations > 0 and res.outer_iterations >= 1


def test_alpaqa_instance_structure_and_edge_cases(problems):
    AlpaqaSolver = _alpaqa()
    inst_solver = AlpaqaSolver()  # structure="instance": compiled per instance, culled pairs
    par = AlpaqaSolver(structure="parametric", capacity=256)
    for prob in problems[3:5]:  # a wall and a corridor instance
        a = inst_solver.solve(prob)
        b = par.solve(prob)
        assert a.status is SolveStatus.CONVERGED and a.max_violation_m < 5e-3
        assert a.cost == pytest.approx(b.cost, rel=1e-3)
    # No point in reach: no constraint at all.
    empty = Problem.build(CFG, [0.5, 0.0, 0.0], [5.0, 0.0, 0.0], np.zeros((0, 2)))
    res = inst_solver.solve(empty)
    assert res.status is SolveStatus.CONVERGED and res.max_violation_m == 0.0
    # A time budget too small to converge ends as DEADLINE, still inside the box.
    res = par.solve(problems[0], warm_start=np.full((CFG.horizon_steps, 3), 5.0), time_budget_s=1e-6)
    assert res.status is SolveStatus.DEADLINE
    assert np.all(np.abs(res.inputs_mps) <= 1.0)
    with pytest.raises(ValueError, match="structure"):
        AlpaqaSolver(structure="nope")
