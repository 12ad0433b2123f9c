"""The cost-to-go beyond the horizon (pcmpc.costtogo and its terminal term in the kernels):
the field's accuracy, the interpolation's gradient, the cost and gradient in
Problem.penalized, rotation invariance, and when the controller adds it."""

import math

import numpy as np
import pytest

from pcmpc import ControllerConfig
from pcmpc.config import CostToGoConfig
from pcmpc.costtogo import excess_field, terminal_excess
from pcmpc.multistart import with_cost_to_go
from pcmpc.problem import Problem

D = 0.71


def _ring(c, r, n=200):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(c) + r * np.c_[np.cos(th), np.sin(th)]


def _detour_excess(p, g, c, radius):
    """Shortest way from p to g around a disc (tangent, arc, tangent) minus |g - p|."""
    a, b = np.linalg.norm(p - c), np.linalg.norm(g - c)
    ang = math.acos(np.dot(p - c, g - c) / (a * b)) - math.acos(radius / a) - math.acos(radius / b)
    way = math.sqrt(a * a - radius * radius) + math.sqrt(b * b - radius * radius) + radius * max(ang, 0.0)
    return way - float(np.linalg.norm(g - p))


def test_excess_is_near_zero_in_free_space():
    # First-order fast marching from the grid's border: a few cm at 0.1 m cells.
    f = excess_field(np.zeros((0, 2)), [5.0, 1.0], D, 3.0, 0.1, 1.0)
    assert f.excess.max() < 0.04


def test_excess_around_a_disc_follows_the_detour():
    g = np.array([5.0, 0.0])
    c = np.array([2.0, 0.0])
    f = excess_field(_ring(c, 0.5), g, D, 3.5, 0.1, 1.0)
    probes = [np.array(p) for p in [(0.0, 0.0), (0.0, 0.5), (-1.0, 0.3), (0.0, 1.5)]]
    got = [terminal_excess(f.excess, f.meta, *p)[0] for p in probes]
    want = [_detour_excess(p, g, c, 0.5 + D) for p in probes[:3]] + [0.0]
    # First order in the cell (0.1 m): within 0.35 m of the exact detour, and ordered
    # like it (moving off the axis shortens the way around).
    for a, b in zip(got, want):
        assert abs(a - b) < 0.35, (got, want)
    assert got[0] > got[1] > got[3] and got[0] > got[2]


def test_interpolated_gradient_matches_finite_differences():
    f = excess_field(_ring([2.0, 0.3], 0.5), [5.0, 0.0], D, 3.0, 0.1, 1.0)
    rng = np.random.default_rng(1)
    for p in rng.uniform(-2.0, 2.0, size=(20, 2)):
        x, gx, gy = terminal_excess(f.excess, f.meta, *p)
        h = 1e-6
        fx = (terminal_excess(f.excess, f.meta, p[0] + h, p[1])[0] - terminal_excess(f.excess, f.meta, p[0] - h, p[1])[0]) / (2 * h)
        fy = (terminal_excess(f.excess, f.meta, p[0], p[1] + h)[0] - terminal_excess(f.excess, f.meta, p[0], p[1] - h)[0]) / (2 * h)
        assert gx == pytest.approx(fx, abs=1e-5) and gy == pytest.approx(fy, abs=1e-5)


def test_terminal_term_enters_cost_and_gradient():
    cfg = ControllerConfig()
    cloud = _ring([2.0, 0.0], 0.5)
    prob = Problem.build(cfg, [0.5, 0, 0], [5, 0, 0, 0, 0, 0], cloud)
    with_ctg = with_cost_to_go(prob, cloud, CostToGoConfig(weight=100.0))
    assert with_ctg.terminal.meta[3] == 100.0
    rng = np.random.default_rng(2)
    u = rng.uniform(-0.5, 0.5, size=(20, 3))
    P, _ = prob.predict(u)
    x = terminal_excess(with_ctg.terminal.excess, with_ctg.terminal.meta, P[-1, 0], P[-1, 1])[0]
    assert with_ctg.cost(u) == pytest.approx(prob.cost(u) + 100.0 * x * x, rel=1e-12)
    # Gradient of psi (cost + penalty) against central differences.
    f0, g = with_ctg.penalized(u, 1e3)
    h = 1e-6
    for k, ax in [(0, 0), (5, 1), (19, 0), (19, 1), (10, 2)]:
        e = np.zeros_like(u)
        e[k, ax] = h
        fd = (with_ctg.penalized(u + e, 1e3)[0] - with_ctg.penalized(u - e, 1e3)[0]) / (2 * h)
        assert g[k, ax] == pytest.approx(fd, rel=1e-5, abs=1e-5)


def test_field_is_the_same_for_any_yaw():
    cloud = _ring([2.0, 0.4], 0.5)
    a = excess_field(cloud, [5.0, 0.5], D, 3.0, 0.1, 1.0)
    yaw = 0.9
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    b = excess_field(cloud @ R.T, R @ [5.0, 0.5], D, 3.0, 0.1, 1.0)
    np.testing.assert_allclose(a.excess, b.excess, atol=1e-9)
    p = np.array([0.4, -0.3])
    xa = terminal_excess(a.excess, a.meta, *p)
    xb = terminal_excess(b.excess, b.meta, *(R @ p))
    assert xa[0] == pytest.approx(xb[0], abs=1e-9)
    np.testing.assert_allclose(R @ xa[1:], xb[1:], atol=1e-7)


def test_controller_adds_it_only_where_a_detour_is_in_reach():
    cfg = ControllerConfig()
    ctg = CostToGoConfig()
    # Free way: unchanged problem.
    free = _ring([2.0, 3.0], 0.3)
    prob = Problem.build(cfg, [0.5, 0, 0], [5, 0, 0, 0, 0, 0], free)
    assert with_cost_to_go(prob, free, ctg) is prob
    # A cylinder ahead: added.
    cyl = _ring([2.0, 0.0], 0.5)
    prob = Problem.build(cfg, [0.5, 0, 0], [5, 0, 0, 0, 0, 0], cyl)
    assert with_cost_to_go(prob, cyl, ctg).terminal.meta[3] > 0.0
    # A 20 m wall 0.8 m ahead (paper scenario B): the way around is longer than the
    # horizon can fly: not added (the vehicle must stop, not slide along the wall).
    y = np.linspace(-10.0, 10.0, 2001)
    wall = np.c_[np.full_like(y, 1.5), y]
    prob = Problem.build(cfg, [0.0, 0, 0], [3, 0, 0, 0, 0, 0], wall)
    assert with_cost_to_go(prob, wall, ctg) is prob


def test_long_detour_around_a_cluster_seen_whole_is_added():
    # The vehicle inside a U-shaped pocket (bottom 1.2 m ahead, arms 1.6 m to the sides
    # from 0.3 m behind it), the goal 5 m ahead: the way out and around is ~4 m longer
    # than the straight line, beyond the horizon's reach (~2.1 m from rest), but the whole
    # pocket lies inside the field's grid (half-width ~3.3 m): long_detours adds the term,
    # the previous rule did not. The 20 m wall of the test above still gets none.
    cfg = ControllerConfig()
    s = np.arange(-1.6, 1.6 + 1e-9, 0.02)
    a = np.arange(-0.3, 1.2, 0.02)
    pocket = np.r_[np.c_[np.full_like(s, 1.2), s], np.c_[a, np.full_like(a, 1.6)], np.c_[a, np.full_like(a, -1.6)]]
    prob = Problem.build(cfg, [0.0, 0, 0], [5, 0, 0, 0, 0, 0], pocket)
    added = with_cost_to_go(prob, pocket, CostToGoConfig())
    assert added is not prob
    field = added.terminal
    from pcmpc.multistart import _reach_m

    assert terminal_excess(field.excess, field.meta, 0.0, 0.0)[0] > _reach_m(prob)
    assert with_cost_to_go(prob, pocket, CostToGoConfig(long_detours=False)) is prob
    y = np.linspace(-10.0, 10.0, 2001)
    wall = np.c_[np.full_like(y, 1.5), y]
    prob = Problem.build(cfg, [0.0, 0, 0], [3, 0, 0, 0, 0, 0], wall)
    assert with_cost_to_go(prob, wall, CostToGoConfig(long_detours=True)) is prob


@pytest.mark.parametrize(
    "field, value",
    [("enabled", 1), ("weight", -1.0), ("cell_m", 0.0), ("margin_m", -0.1), ("long_detours", "yes")],
)
def test_config_is_validated(field, value):
    with pytest.raises(ValueError, match=f"cost_to_go.{field}"):
        CostToGoConfig(**{field: value})
