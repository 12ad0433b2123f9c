"""Footprints (pcmpc.footprint): the covering circles contain the polygon, so the circle
constraint implies the polygon's clearance; the Jackal's numbers; validation; the omni
model's footprint through shifted copies of the points."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmpc.config import ControllerConfig, SafetyConfig
from pcmpc.footprint import (
    JACKAL_VERTICES_M,
    FootprintConfig,
    distance_to_polygon,
    is_simple_polygon,
    points_in_polygon,
    polygon_area,
)
from pcmpc.sim.instances import make_instances
from pcmpc.solver import PenaltySolver


@st.composite
def star_polygons(draw):
    """Simple polygons: sorted angles about an offset centre, random radii (star-shaped)."""
    n = draw(st.integers(3, 9))
    angles = np.sort(np.array(draw(st.lists(st.floats(0.0, 2 * math.pi, exclude_max=True), min_size=n, max_size=n,
                                               unique=True))))
    if np.min(np.diff(np.concatenate([angles, [angles[0] + 2 * math.pi]]))) < 0.05:
        angles = np.linspace(0, 2 * math.pi, n, endpoint=False) + angles[0]
    radii = np.array(draw(st.lists(st.floats(0.1, 1.5), min_size=n, max_size=n)))
    cx, cy = draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3))
    v = np.column_stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)])
    return v


@settings(max_examples=150, deadline=None)
@given(star_polygons(), st.integers(0, 4), st.floats(0.0, 0.5), st.integers(0, 2**31 - 1))
def test_circle_constraint_implies_the_polygon_clearance(vertices, circles, d_s, seed):
    if not is_simple_polygon(vertices) or abs(polygon_area(vertices)) < 1e-4:
        return
    cover = FootprintConfig(kind="polygon", vertices_m=vertices, circles=circles).covering
    rng = np.random.default_rng(seed)
    lo, hi = vertices.min(axis=0) - 2.0, vertices.max(axis=0) + 2.0
    pts = rng.uniform(lo, hi, (400, 2))
    gap = np.sqrt(((pts[:, None, :] - cover.offsets_m[None]) ** 2).sum(axis=2)).min(axis=1) - cover.radius_m
    ok = gap >= d_s
    # Wherever every circle keeps d_s + rho, the true polygon keeps d_s.
    assert np.all(distance_to_polygon(pts[ok], vertices) >= d_s - 1e-9)
    # The union covers the polygon: sample inside it.
    inner = rng.uniform(vertices.min(axis=0), vertices.max(axis=0), (2000, 2))
    inner = inner[points_in_polygon(inner, vertices)]
    d_in = np.sqrt(((inner[:, None, :] - cover.offsets_m[None]) ** 2).sum(axis=2)).min(axis=1)
    assert np.all(d_in <= cover.radius_m + 1e-9)


def test_the_jackal_covering():
    # 0.508 x 0.430 m: two circles on the axis at x = -/+0.127 (slab centres), radius to
    # the slab's corners sqrt(0.127^2 + 0.215^2) = 0.2497 m: the least added area of 1..4
    # circles (one circle: the circumscribed 0.333 m, 0.130 m^2 more than the body; two:
    # 0.098 m^2; three: 0.101 m^2).
    cover = FootprintConfig(kind="polygon").covering
    assert cover.count == 2
    assert np.allclose(cover.offsets_m, [[-0.127, 0.0], [0.127, 0.0]])
    assert cover.radius_m == pytest.approx(math.hypot(0.127, 0.215), abs=1e-9)
    assert cover.radius_m - 0.215 == pytest.approx(0.0347, abs=1e-4)  # lateral over-approximation
    one = FootprintConfig(kind="polygon", circles=1).covering
    assert one.radius_m == pytest.approx(math.hypot(0.254, 0.215), abs=1e-9)
    assert FootprintConfig().covering.is_point
    assert FootprintConfig(kind="circle", radius_m=0.3).covering.radius_m == 0.3


@pytest.mark.parametrize("vertices, words", [
    ([[0, 0], [1, 1], [1, 0], [0, 1]], "simple polygon"),  # a bow tie
    ([[0, 0], [1, 0]], "at least 3"),
    ([[0, 0], [1, 0], [2, 0]], "simple polygon"),  # collinear: folds back
    ([[0, 0], [1, 0], [1, 1], [1, 1]], "simple polygon"),  # repeated vertex
    ([[0, 0], [1, 0], [np.nan, 1]], "finite"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "shape"),
    ([[0, 0], [1e3, 0], [0, 1]], "units"),
])
def test_bad_polygons_are_refused_by_name(vertices, words):
    with pytest.raises(ValueError, match="footprint.vertices_m") as err:
        FootprintConfig(kind="polygon", vertices_m=vertices)
    assert words in str(err.value)


def test_footprint_field_errors():
    with pytest.raises(ValueError, match="footprint.kind"):
        FootprintConfig(kind="ellipse")
    with pytest.raises(ValueError, match="footprint.radius_m"):
        FootprintConfig(radius_m=-0.1)
    with pytest.raises(ValueError, match="footprint.circles"):
        FootprintConfig(kind="polygon", circles=40)
    with pytest.raises(ValueError, match="footprint"):
        ControllerConfig.from_dict({"footprint": {"vertex": []}})
    # The flat row-major form (ROS parameters) is the same polygon.
    flat = FootprintConfig(kind="polygon", vertices_m=np.array(JACKAL_VERTICES_M).reshape(-1).tolist())
    assert flat == FootprintConfig(kind="polygon")


def test_omni_with_the_point_footprint_is_the_default_problem_bit_for_bit():
    inst = make_instances(1, seed=3)[0]
    cfg = ControllerConfig(footprint=FootprintConfig(kind="circle", radius_m=0.0))
    a, b = inst.problem(ControllerConfig()), inst.problem(cfg)
    ka, kb = a.kernel_data(), b.kernel_data()
    for name in ka._fields:
        va, vb = getattr(ka, name), getattr(kb, name)
        assert np.array_equal(va, vb), name


def test_omni_polygon_copies_match_the_circles():
    # The kernels constrain p_j against the points shifted by -o_m at d + rho; the Python
    # checks compute the circle centres p_j + o_m: both must agree on every violation.
    cfg = ControllerConfig(footprint=FootprintConfig(kind="polygon", vertices_m=[[0.5, 0.3], [-0.4, 0.3], [-0.4, -0.3],
                                                                               [0.5, -0.3]], circles=3),
                           safety=SafetyConfig(distance_m=0.2))
    inst = make_instances(1, seed=5)[0]
    prob = inst.problem(cfg)
    solver = PenaltySolver(cfg.solver, cfg.horizon_steps)
    res = solver.solve(prob, time_budget_s=1.0)
    assert res.max_violation_m == pytest.approx(prob.max_violation_m(res.inputs_mps), abs=1e-12)
    # The heading is that of the body frame (omni does not turn): the true polygon at each
    # predicted position keeps d_s from every point (within the solver's tolerance).
    P, _ = prob.predict(res.inputs_mps)
    verts = np.array(cfg.footprint.vertices_m)
    for j in range(2, P.shape[0]):
        assert distance_to_polygon(inst.cloud_m - P[j, :2], verts).min() >= 0.2 - 2e-3
    # A zero input sequence that runs into the wall is seen as violating by both.
    u = np.tile([1.0, 0.0, 0.0], (cfg.horizon_steps, 1))
    ocp = prob.kernel_data()
    assert ocp.cloud.shape[0] == 3 * prob.cloud_m.shape[0] and ocp.distance_m == pytest.approx(prob.distance_m + prob.covering.radius_m)
    s1 = prob.step_violations_m(u)
    rows = prob.circle_positions(prob.predict(u)[0])
    d = prob.distance_m + prob.covering.radius_m
    direct = np.max([np.maximum(0, d - np.sqrt(((r[2:, None, :2] - prob.cloud_m[None]) ** 2).sum(axis=2)).min(axis=1))
                     for r in rows], axis=0)
    assert np.allclose(s1, direct, atol=1e-12)
