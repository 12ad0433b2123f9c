"""The motion models (pcmpc.models) and the ground OCP kernels: analytic cases, an
independent integrator, finite-difference gradients, the Gauss-Newton direction against
a dense solve, the fallback inputs, twists, and configuration errors.

Tolerances: the arc and the held-channel ODE are exact in exact arithmetic (1e-9 covers
rounding over 20-40 steps and solve_ivp at rtol 1e-12); central differences with step h
on a cost of magnitude ~1e3 have a truncation error ~ h^2 f''' and rounding ~ eps f / h,
so h = 1e-6 gives ~1e-7 absolute on gradients of magnitude 1-100.
"""

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pcmpc.config import AckermannConfig, ControllerConfig, DiffDriveConfig, ModelConfig
from pcmpc.kernel_data import NO_MULTIPLIERS, GroundNewtonWork, GroundRollout, NeighbourLists, Penalty
from pcmpc.models import AckermannModel, DiffDriveModel, OmniModel, make_model, model_input_from_twist
from pcmpc.problem import Problem
from pcmpc.solver.directions.ground import ground_direction_kernel

from _ground_cases import ground_config, make_case

KINDS = ("diff_drive", "ackermann")


def _steady(kind, v, s, n=20):
    """A model started in the steady state (v, s) under the inputs that hold it."""
    m = ModelConfig(kind=kind)
    model = make_model(m)
    u = np.tile([v / m.velocity_gain, s, 0.0], (n, 1))
    return model, model.rollout(np.zeros(3), np.array([v, s]), u)


def test_straight_line_is_the_omni_prediction_bit_for_bit():
    # w = 0: the exact-arc step is forward Euler on the position, as the omni model's.
    rng = np.random.default_rng(1)
    uv = rng.uniform(-0.5, 1.0, 20)
    ground = make_model(ModelConfig(kind="diff_drive")).rollout(np.zeros(3), np.array([0.4, 0.0]),
                                                                 np.column_stack([uv, np.zeros(20), np.zeros(20)]))
    omni = OmniModel(ModelConfig()).rollout(np.array([0.4, 0.0, 0.0]), np.zeros(0),
                                           np.column_stack([uv, np.zeros(20), np.zeros(20)]))
    assert np.array_equal(ground.positions_m, omni.positions_m)
    assert np.array_equal(ground.velocities_mps, omni.velocities_mps)
    assert not ground.headings_rad.any()


@pytest.mark.parametrize("v, w", [(1.0, 0.5), (0.6, -1.7), (-0.4, 0.9), (0.8, 1e-7)])
def test_diff_drive_constant_arc_is_the_closed_form(v, w):
    # Steady (v, w): the circle of radius v / w, p(t) = (R sin wt, R (1 - cos wt)).
    _, tr = _steady("diff_drive", v, w)
    t = 0.1 * np.arange(21)
    R = v / w
    assert np.allclose(tr.positions_m[:, 0], R * np.sin(w * t), atol=1e-9, rtol=0)
    assert np.allclose(tr.positions_m[:, 1], R * (1 - np.cos(w * t)), atol=1e-9, rtol=0)
    assert np.allclose(tr.headings_rad, w * t, atol=1e-12)


@pytest.mark.parametrize("v, delta", [(1.0, 0.3), (0.5, -0.4), (-0.5, 0.2)])
def test_ackermann_constant_steering_arc_is_the_closed_form(v, delta):
    # Steady steering: yaw rate v tan(delta) / L, radius L / tan(delta).
    model, tr = _steady("ackermann", v, delta)
    L = model.config.ackermann.wheelbase_m
    w = v * math.tan(delta) / L
    t = 0.1 * np.arange(21)
    assert np.allclose(tr.positions_m[:, 0], v / w * np.sin(w * t), atol=1e-9, rtol=0)
    assert np.allclose(tr.positions_m[:, 1], v / w * (1 - np.cos(w * t)), atol=1e-9, rtol=0)


@pytest.mark.parametrize("kind", KINDS)
def test_rollout_matches_solve_ivp_with_the_channels_held_per_step(kind):
    # The position/heading update is exact for (v, r) held over the step (zero-order hold
    # on the lagged states): an ODE solver at tight tolerance reproduces it.
    rng = np.random.default_rng(2)
    model = make_model(ModelConfig(kind=kind))
    lo, hi = model.input_box(None)
    u = np.column_stack([rng.uniform(lo[0], hi[0], 20), rng.uniform(lo[1], hi[1], 20), np.zeros(20)])
    tr = model.rollout(np.zeros(3), np.array([0.3, 0.5 * hi[1]]), u)
    x = np.zeros(3)
    for k in range(20):
        v = tr.states[k, 3]
        r = model.yaw_rate(tr.states[k, 3:5])
        sol = solve_ivp(lambda t, z: [v * math.cos(z[2]), v * math.sin(z[2]), r], (0.0, 0.1), x,
                        rtol=1e-12, atol=1e-14)
        x = sol.y[:, -1]
        assert np.allclose(x, tr.states[k + 1, :3], atol=1e-9, rtol=0), k


@pytest.mark.parametrize("kind", KINDS)
def test_rollout_against_the_continuous_lagged_model(kind):
    # Against the continuous model (lags integrated exactly by solve_ivp, inputs held per
    # step): the only discretisation error left is the forward-Euler lag, the same as the
    # omni model's. Its velocity error per step is at most (alpha^2 / 2) |K u - v| (e^-a
    # vs 1 - a), alpha = 0.2 (0.5 for the steering lag), which over 2 s and |Ku - v| <= 2
    # stays below 0.04 m/s; the position error ~ its integral, a few cm.
    rng = np.random.default_rng(3)
    cfg = ModelConfig(kind=kind)
    model = make_model(cfg)
    lo, hi = model.input_box(None)
    u = np.column_stack([rng.uniform(lo[0], hi[0], 20), rng.uniform(lo[1], hi[1], 20), np.zeros(20)])
    s0 = np.array([0.2, 0.0])
    tr = model.rollout(np.zeros(3), s0, u)
    if kind == "ackermann":
        a = cfg.ackermann
        tau_s, k_s, L = a.steering_time_constant_s, a.steering_gain, a.wheelbase_m
        rate = lambda v, s: v * math.tan(s) / L  # noqa: E731
    else:
        d = cfg.diff_drive
        tau_s, k_s = d.yaw_rate_time_constant_s, d.yaw_rate_gain
        rate = lambda v, s: s  # noqa: E731
    x = np.array([0.0, 0.0, 0.0, *s0])
    worst = 0.0
    for k in range(20):
        def f(t, z, uv=u[k, 0], us=u[k, 1]):
            return [z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), rate(z[3], z[4]),
                    (cfg.velocity_gain * uv - z[3]) / cfg.time_constant_s, (k_s * us - z[4]) / tau_s]
        x = solve_ivp(f, (0.0, 0.1), x, rtol=1e-11, atol=1e-12).y[:, -1]
        worst = max(worst, float(np.hypot(*(x[:2] - tr.states[k + 1, :2]))))
    assert worst < 0.06, worst


def _problem(kind, footprint="circle", seed=0, movers=False, aux=False, limits=False):
    cfg = ground_config(kind, footprint)
    if limits:
        sub = {"acceleration_max_mps2": 0.5, ("yaw_acceleration_max_radps2" if kind == "diff_drive"
                                               else "steering_rate_max_radps"): 0.8}
        cfg = cfg.replace(model=ModelConfig(kind=kind, **{kind: sub}))
    prob = make_case(cfg, seed)
    if not (movers or aux):
        return prob
    n1 = cfg.horizon_steps + 1
    t = np.arange(n1)[:, None] * 0.1
    kw = {}
    if movers:
        kw["moving_m"] = np.stack([np.column_stack([1.0 + 0.0 * t[:, 0], -1.0 + 0.5 * t[:, 0]]),
                                   np.column_stack([0.6 + 0.2 * t[:, 0], 0.8 + 0.0 * t[:, 0]])], axis=1)
        kw["moving_distance_m"] = np.full((n1, 2), 0.6)
    if aux:
        a = np.linspace(-2.5, 2.5, 60)
        kw["unknown_m"] = np.column_stack([np.full(60, 1.2), a])
        kw["unknown_distance_m"] = 0.15
    return Problem.build(cfg, prob.velocity_mps, prob.reference, prob.cloud_m, prob.previous_input_mps,
                         channels=prob.channels, **kw)


def _some_inputs(prob, seed):
    rng = np.random.default_rng(seed)
    lo, hi = prob.input_box()
    n = prob.horizon_steps
    return np.column_stack([rng.uniform(0.3 * lo[0], hi[0], n), rng.uniform(0.6 * lo[1], 0.6 * hi[1], n), np.zeros(n)])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("footprint, extras", [("circle", {}), ("polygon", {}), ("polygon", {"movers": True, "aux": True}),
                                               ("circle", {"limits": True})])
def test_ground_gradient_matches_finite_differences(kind, footprint, extras):
    prob = _problem(kind, footprint, seed=3, **extras)
    u = _some_inputs(prob, 4)
    c = 300.0
    psi, g = prob.penalized(u, c)
    assert prob.max_violation_m(u) > 0.01  # the penalty terms are active
    h = 1e-6
    fd = np.zeros_like(u)
    for k in range(u.shape[0]):
        for a in range(2):
            e = np.zeros_like(u)
            e[k, a] = h
            fd[k, a] = (prob.penalized(u + e, c)[0] - prob.penalized(u - e, c)[0]) / (2 * h)
    assert np.allclose(g[:, :2], fd[:, :2], rtol=1e-5, atol=1e-4 * max(1.0, np.abs(fd).max()) * 1e-2), \
        np.abs(g - fd).max()


@pytest.mark.parametrize("kind", KINDS)
def test_ground_alm_gradient_matches_finite_differences(kind):
    prob = _problem(kind, "polygon", seed=5)
    u = _some_inputs(prob, 6)
    rng = np.random.default_rng(7)
    y = rng.uniform(0.0, 0.2, (prob.kernel_rows, prob.cloud_m.shape[0]))
    psi, g = prob.penalized(u, 200.0, y)
    h = 1e-6
    fd = np.zeros_like(u)
    for k in range(u.shape[0]):
        for a in range(2):
            e = np.zeros_like(u)
            e[k, a] = h
            fd[k, a] = (prob.penalized(u + e, 200.0, y)[0] - prob.penalized(u - e, 200.0, y)[0]) / (2 * h)
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-4)


def _residuals(prob, u, c, active):
    """The stacked residuals r(u) with psi_GN = |r|^2 about u: state cost, inputs, rates and
    the penalty's active pairs (fixed set), written from the definitions (numpy)."""
    cfg = prob.config
    w = cfg.weights
    tr = prob.trajectory(u)
    X = tr.states
    lx = np.linalg.cholesky(w.state_matrix)
    lu = np.diag(np.sqrt(np.diag(w.input_matrix)))
    ldu = np.diag(np.sqrt(np.diag(w.input_rate_matrix)))
    out = []
    for j in range(1, X.shape[0]):
        e = np.array([X[j, 0], X[j, 1], 0.0, X[j, 3] * np.cos(X[j, 2]), X[j, 3] * np.sin(X[j, 2]), 0.0]) - prob.reference
        out.append(lx.T @ e)
    prev = prob.previous_input_mps
    for k in range(u.shape[0]):
        out.append(lu @ (u[k] - prob.input_reference_mps))
        out.append(ldu @ (u[k] - prev))
        prev = u[k]
    rows = prob.circle_positions(tr.positions_m, tr.headings_rad)
    d = prob.distance_m + prob.covering.radius_m
    for (j, m, i) in active:
        o = prob.cloud_m[i]
        r2 = ((rows[m][j, :2] - o) ** 2).sum()
        out.append(np.array([np.sqrt(c / 2.0) * (d * d - r2) / (2 * d)]))
    return np.concatenate(out)


def _active_pairs(prob, u):
    """(j, circle, point) of every constrained step whose footprint circle is within the
    kernels' distance d of a cloud point at u, and that d."""
    n = prob.horizon_steps
    tr = prob.trajectory(u)
    rows = prob.circle_positions(tr.positions_m, tr.headings_rad)
    d = prob.distance_m + prob.covering.radius_m
    active = [(j, m, i) for j in range(2, n + 1) for m in range(len(rows)) for i in range(prob.cloud_m.shape[0])
              if ((rows[m][j, :2] - prob.cloud_m[i]) ** 2).sum() < d * d]
    return active, d


def _dense_gauss_newton(prob, u, residuals, free):
    """H_GN = 2 J^T J (3N, 3N), J the central finite-difference Jacobian of residuals(u)
    (an independent numpy model) in the free inputs (the other columns zero)."""
    n = prob.horizon_steps
    x = np.ascontiguousarray(u.reshape(-1))
    h = 1e-6
    J = np.zeros((residuals(u).size, 3 * n))
    for i in np.flatnonzero(free):
        e = np.zeros(3 * n)
        e[i] = h
        J[:, i] = (residuals((x + e).reshape(n, 3)) - residuals((x - e).reshape(n, 3))) / (2 * h)
    return 2.0 * J.T @ J


def _kernel_direction(prob, u, c, d, free):
    """The compiled Riccati direction (ground_direction_kernel) at u, penalty c, on the free inputs."""
    n = prob.horizon_steps
    x = np.ascontiguousarray(u.reshape(-1))
    gf = np.ascontiguousarray(prob.penalized(u, c)[1].reshape(-1))
    m, a = prob.kernel_points
    pen = Penalty(c, NO_MULTIPLIERS, False, (d * (1 + 1e-9)) ** 2, 0.0)
    nw = GroundNewtonWork.create(n)
    nw.free[:] = free.astype(float)
    out = np.zeros(3 * n)
    code = ground_direction_kernel(x, gf, np.zeros(3 * n), 0.0, 1, prob.kernel_data(), pen,
                                   NeighbourLists.create(n, m, a, rows=prob.kernel_rows),
                                   GroundRollout.create(n, prob.covering.count), nw, np.zeros(3 * n), out, True)
    return code, out


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("footprint", ["circle", "polygon"])
def test_gauss_newton_direction_solves_the_dense_system(kind, footprint):
    # The Riccati direction is -H_GN^-1 grad on the free inputs, H_GN = 2 J^T J with J the
    # Jacobian of the residuals (finite differences of an independent numpy rollout).
    prob = _problem(kind, footprint, seed=3)
    u = _some_inputs(prob, 4)
    c = 300.0
    n = prob.horizon_steps
    _, g = prob.penalized(u, c)
    active, d = _active_pairs(prob, u)
    assert active
    free = np.array([True, True, False] * n)
    H = _dense_gauss_newton(prob, u, lambda v: _residuals(prob, v, c, active), free)
    gf = g.reshape(-1)
    expected = np.zeros(3 * n)
    expected[free] = -np.linalg.solve(H[np.ix_(free, free)], gf[free])
    kind_code, out = _kernel_direction(prob, u, c, d, free)
    assert kind_code == 2
    assert np.allclose(out, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max()), np.abs(out - expected).max()


@pytest.mark.parametrize("kind", KINDS)
def test_brake_keeps_the_sign_and_stops(kind):
    rng = np.random.default_rng(8)
    model = make_model(ModelConfig(kind=kind))
    lo, hi = model.input_box(None)
    for _ in range(50):
        ch = np.array([rng.uniform(-0.5, 1.0), rng.uniform(lo[1], hi[1])])
        u = model.brake_inputs(np.array([ch[0], 0, 0]), ch, 20, None, hold=False)
        assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
        tr = model.rollout(np.zeros(3), ch, u)
        v = tr.states[:, 3]
        assert np.all(v[1:] * np.sign(ch[0]) >= -1e-12)  # never reverses (beyond rounding)
        assert np.all(np.abs(np.diff(v)) <= np.abs(v[:-1]) + 1e-12) and abs(v[-1]) <= abs(ch[0])
        if kind == "diff_drive":
            w = tr.states[:, 4]
            assert np.all(w[1:] * np.sign(ch[1]) >= -1e-12) and np.all(np.abs(w[1:]) <= np.abs(w[:-1]) + 1e-12)
        else:
            assert np.allclose(tr.states[1:, 4], np.clip(ch[1], lo[1], hi[1]) * model.config.ackermann.steering_gain)
        assert not model.brake_inputs(np.zeros(3), ch, 20, None, hold=True).any()


def test_brake_respects_an_acceleration_limit():
    cfg = ModelConfig(kind="diff_drive", diff_drive=DiffDriveConfig(acceleration_max_mps2=0.5))
    model = make_model(cfg)
    u = model.brake_inputs(np.array([1.0, 0, 0]), np.array([1.0, 0.0]), 30, None, hold=False)
    v = model.rollout(np.zeros(3), np.array([1.0, 0.0]), u).states[:, 3]
    assert np.all(np.diff(v) >= -0.5 * 0.1 - 1e-12) and np.all(v >= -1e-12)
    assert v[-1] < 1e-9  # 1 m/s at 0.5 m/s^2: stopped within 2 s + one step of the 3 s


def test_twists():
    diff = DiffDriveModel(ModelConfig(kind="diff_drive"))
    assert np.array_equal(diff.body_twist(np.array([0.7, -0.3, 0.0])), [0.7, 0, 0, 0, 0, -0.3])
    assert np.array_equal(diff.input_from_twist([0.7, 0.1, 0, 0, 0, -0.3]), [0.7, -0.3, 0.0])
    assert np.array_equal(diff.input_from_twist([0.7, -0.3]), [0.7, -0.3, 0.0])
    ack = AckermannModel(ModelConfig(kind="ackermann"))
    L = ack.config.ackermann.wheelbase_m
    tw = ack.body_twist(np.array([0.8, 0.2, 0.0]))
    assert tw[5] == pytest.approx(0.8 * math.tan(0.2) / L) and tw[0] == 0.8
    assert np.allclose(ack.input_from_twist(tw), [0.8, 0.2, 0.0])
    # Tighter than R_min is clipped to the steering box; a turn on the spot to full lock.
    assert ack.input_from_twist([0.1, 0.0, 5.0])[1] == pytest.approx(ack.max_steering_rad)
    assert ack.input_from_twist([0.0, 0.0, -1.0])[1] == pytest.approx(-ack.max_steering_rad)
    omni = OmniModel(ModelConfig())
    assert np.array_equal(omni.input_from_twist([0.3, -0.2, 0.1]), [0.3, -0.2, 0.0])
    assert np.array_equal(model_input_from_twist(ModelConfig(kind="diff_drive"), [1.0, 0.5]), [1.0, 0.5, 0.0])
    with pytest.raises(ValueError, match="twist_in"):
        diff.input_from_twist([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="twist_in"):
        diff.input_from_twist([np.nan, 0.0])


@pytest.mark.parametrize("kind", KINDS)
def test_propagate_over_one_sample_is_one_prediction_step(kind):
    model = make_model(ModelConfig(kind=kind))
    ch = np.array([0.6, 0.3])
    u = np.array([0.9, -0.2, 0.0])
    tr = model.rollout(np.zeros(3), ch, np.tile(u, (1, 1)))
    out = model.propagate(np.array([0.6, 0.0, 0.0]), 0.0, ch, u, 0.1)
    assert np.allclose(out.offset_m[:2], tr.positions_m[1, :2], atol=1e-15)
    assert out.yaw_rad == pytest.approx(tr.headings_rad[1], abs=1e-15)
    assert np.allclose(out.channels, tr.states[1, 3:5], atol=1e-15)
    # Rotated start: the offset turns with the heading.
    rot = model.propagate(np.zeros(3), 1.0, ch, u, 0.1)
    c, s = math.cos(1.0), math.sin(1.0)
    assert np.allclose(rot.offset_m[:2], [c * out.offset_m[0] - s * out.offset_m[1], s * out.offset_m[0] + c * out.offset_m[1]])


def test_model_config_errors_name_the_field():
    with pytest.raises(ValueError, match="model.kind"):
        ModelConfig(kind="tank")
    with pytest.raises(ValueError, match="model.ackermann.wheelbase_m"):
        ControllerConfig.from_dict({"model": {"kind": "ackermann", "ackermann": {"wheelbase_m": 0.0}}})
    with pytest.raises(ValueError, match="model.diff_drive.yaw_rate_time_constant_s"):
        ModelConfig(kind="diff_drive", diff_drive={"yaw_rate_time_constant_s": 0.05})
    with pytest.raises(ValueError, match="speed_min_mps"):
        DiffDriveConfig(speed_min_mps=0.2)
    with pytest.raises(ValueError, match="model.diff_drive"):
        ControllerConfig.from_dict({"model": {"diff_drive": {"yaw_rate_max": 2.0}}})  # unknown key
    with pytest.raises(ValueError, match="min_turning_radius_m"):
        AckermannConfig(min_turning_radius_m=-1.0)
    assert AckermannConfig(wheelbase_m=0.5, min_turning_radius_m=0.5).max_steering_rad == pytest.approx(math.pi / 4)
    # The steering lag's check only applies when ackermann is the chosen kind.
    ModelConfig(kind="diff_drive", ackermann={"steering_time_constant_s": 0.05})


def test_ground_model_says_the_velocity_box_is_ignored():
    with pytest.warns(UserWarning, match="limits .* ignored"):
        ControllerConfig(model=ModelConfig(kind="diff_drive"), limits={"lower_mps": [-1, -1, 0], "upper_mps": [1, 1, 0]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ControllerConfig(model=ModelConfig(kind="ackermann"))  # default limits: nothing to say
        ControllerConfig(limits={"lower_mps": [-1, -1, 0], "upper_mps": [1, 1, 0]})  # omni uses them


def test_yaml_round_trip_of_the_new_sections(tmp_path):
    from pcmpc.config import load_config, save_config

    cfg = ControllerConfig(model=ModelConfig(kind="ackermann", ackermann={"wheelbase_m": 0.33}),
                           footprint={"kind": "polygon", "vertices_m": [[0.3, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.3, -0.2]]})
    path = tmp_path / "c.yaml"
    save_config(cfg, path)
    assert load_config(path) == cfg
