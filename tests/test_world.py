"""Tests of pcmpc.sim.worlds: loaders (hand-written files and the shared external data),
error reporting, and the exactness of distance() and raycast().

Expected numbers are derived by hand in the comments next to them. Unless said otherwise the
tolerance is 1e-9 m: the computations are closed-form in float64 on coordinates of a few
metres (rounding ~1e-15 m), so 1e-9 only absorbs rounding while any modelling error (a
wrong pose composition, a cell off by one, a half-cell bias) is >= 1e-3 m and fails.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from pcmpc.sim.worlds import (
    OccupancyGrid,
    World,
    WorldFileError,
    WorldFileWarning,
    load_map_server_yaml,
    load_primitive_yaml,
    load_world,
    read_pgm,
    world_from_barn_grid,
    world_from_obstacles,
)

DATA = Path(__file__).parent / "data" / "worlds"
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TOL = 1e-9


def shared(rel: str) -> Path:
    p = SHARED / rel
    if not p.exists():
        pytest.skip(f"external test data not available: {p} (see ../shared/data/README.md)")
    return p


def same_polygon(actual: np.ndarray, expected, tol: float = TOL) -> bool:
    """Same vertex set (any start vertex / orientation)."""
    expected = np.asarray(expected, dtype=float)
    if actual.shape != expected.shape:
        return False
    d = np.linalg.norm(actual[:, None, :] - expected[None, :, :], axis=2)
    return bool(np.all(d.min(axis=1) < tol) and np.all(d.min(axis=0) < tol))


def find_polygon(world: World, expected, tol: float = TOL) -> int:
    hits = [i for i, p in enumerate(world.polygons) if same_polygon(p, expected, tol)]
    assert len(hits) == 1, f"expected exactly one polygon {np.asarray(expected).tolist()}, found {len(hits)}"
    return hits[0]


# ---------------------------------------------------------------------------------------
# Primitive YAML
# ---------------------------------------------------------------------------------------


def test_primitive_yaml_fixture():
    w = load_world(DATA / "primitives.yaml")
    assert w.source.endswith("primitives.yaml")
    # Two round obstacles: the cylinder and the 'circle' alias.
    np.testing.assert_allclose(w.circles, [[0.0, 2.5, 0.5], [4.0, 0.0, 0.3]])
    np.testing.assert_array_equal(w.circle_z_m, [[-np.inf, np.inf], [0.0, 1.0]])
    assert len(w.polygons) == 5
    # Wall (-3,4)->(3,4), thickness 0.2: the rectangle x in [-3, 3], y in 4 ± 0.1 (no caps).
    find_polygon(w, [[-3, 3.9], [3, 3.9], [3, 4.1], [-3, 4.1]])
    # Box centre (1,1), size [0.5, 2], yaw 0: x in 1 ± 0.25, y in 1 ± 1.
    find_polygon(w, [[0.75, 0], [1.25, 0], [1.25, 2], [0.75, 2]])
    find_polygon(w, [[0, -3], [1, -3], [0, -2]])
    # sqrt(2) square turned 45°: half-diagonal = 1, corners on the axes around (-4, 0).
    find_polygon(w, [[-3, 0], [-4, 1], [-5, 0], [-4, -1]])
    # L-shape given clockwise with a repeated closing vertex: 6 distinct vertices, stored CCW.
    i = find_polygon(w, [[6, 0], [6, 2], [7, 2], [7, 1], [8, 1], [8, 0]])
    p = w.polygons[i]
    area2 = np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1))
    assert area2 == pytest.approx(2 * 3.0)  # area 2*1 + 1*1 = 3, positive = counter-clockwise
    # Everything unbounded in z except the low post.
    assert np.all(np.isinf(w.polygon_z_m))
    assert load_primitive_yaml(DATA / "primitives.yaml").circles.shape == (2, 3)


def test_primitive_distances_hand_computed():
    w = load_world(DATA / "primitives.yaml")
    pts = np.array(
        [
            [0.0, 1.8],  # below the cylinder (0, 2.5) r 0.5: 0.7 - 0.5 = 0.2 (box face x = 0.75: 0.75)
            [7.5, 1.5],  # in the notch of the L: nearest edges x = 7 and y = 1, both 0.5 away
            [7.5, 0.5],  # inside the L (solid part x in [7, 8], y in [0, 1]) -> 0
            [2.0, 3.0],  # wall bottom y = 3.9: 0.9; box corner (1.25, 2): hypot(.75, 1) = 1.25
            [-3.5, 0.5],  # diamond edge x + y = -3 ... |(-3.5) + 0.5 + 3| / sqrt2 = 0 -> on the edge
        ]
    )
    np.testing.assert_allclose(w.distance(pts), [0.2, 0.5, 0.0, 0.9, 0.0], atol=TOL)
    # Height filtering: the low post (4,0) r 0.3 z [0,1]; from (4,1): 0.7 at z 0.5. At z 2 the
    # post is gone and the nearest is the L at x = 6: hypot(2, 0) = 2 (its corner (6, 0)
    # is at hypot(2, 1) > 2 and the edge x = 6 spans y in [0, 2], so 2.0 exactly).
    assert w.distance([4.0, 1.0], height_m=0.5) == pytest.approx(0.7, abs=TOL)
    assert w.distance([4.0, 1.0], height_m=2.0) == pytest.approx(2.0, abs=TOL)
    assert w.distance([4.0, 1.0]) == pytest.approx(0.7, abs=TOL)
    assert w.is_free([4.0, 1.0], 0.69) and not w.is_free([4.0, 1.0], 0.71)
    np.testing.assert_array_equal(w.is_free(pts, 0.1), [True, True, False, True, False])


def test_world_is_immutable_and_bounds():
    w = load_world(DATA / "primitives.yaml")
    with pytest.raises(AttributeError):
        w.circles = np.zeros((0, 3))  # type: ignore[misc]
    with pytest.raises(ValueError):
        w.circles[0, 0] = 1.0
    # x: diamond corner -5 .. L corner 8; y: polygon (0,-3) .. wall top 4.1.
    assert w.bounds == pytest.approx((-5.0, -3.0, 8.0, 4.1))
    assert World().bounds == (0.0, 0.0, 0.0, 0.0)
    assert np.isinf(World().distance([0.0, 0.0]))
    assert np.all(np.isinf(World().raycast([0.0, 0.0], np.zeros(3), 5.0)))


def test_union_keeps_both():
    a = world_from_obstacles([{"type": "cylinder", "center": [0, 0], "radius": 1}], source="a")
    b = world_from_obstacles([{"type": "box", "center": [5, 0], "size": [1, 1]}], source="b")
    u = a.union(b)
    assert len(u.circles) == 1 and len(u.polygons) == 1
    # From (2.5, 0): circle 2.5 - 1 = 1.5; box face x = 4.5: 2.0.
    assert u.distance([2.5, 0.0]) == pytest.approx(1.5, abs=TOL)
    g = World(grid=OccupancyGrid(np.ones((1, 1), bool), 1.0))
    with pytest.raises(ValueError, match="both worlds"):
        g.union(g)


@pytest.mark.parametrize(
    "entry, fragment",
    [
        ({"type": "cylinder", "center": [0, 0]}, "missing key(s) ['radius']"),
        ({"type": "cylinder", "center": [0, 0], "radius": -0.5}, "'radius' must be > 0"),
        ({"type": "cylinder", "center": [0, 0], "radius": 0}, "'radius' must be > 0"),
        ({"type": "cylinder", "center": [0], "radius": 1}, "'center' must be [x, y]"),
        ({"type": "cylinder", "center": [0, 0], "radius": "big"}, "'radius' must be a number"),
        ({"type": "cylinder", "center": [0, 0], "radius": 1, "colour": "red"}, "unknown key(s) ['colour']"),
        ({"type": "wall", "start": [0, 0], "end": [1, 0], "thickness": 0}, "'thickness' must be > 0"),
        ({"type": "wall", "start": [0, 0], "end": [1, 0], "thickness": -1}, "'thickness' must be > 0"),
        ({"type": "wall", "start": [1, 1], "end": [1, 1], "thickness": 0.1}, "zero-length wall"),
        ({"type": "box", "center": [0, 0], "size": [1, 0]}, "'size' must be 2 positive numbers"),
        ({"type": "box", "center": [0, 0], "size": [1, 1], "yaw": 1, "yaw_deg": 2}, "not both"),
        ({"type": "polygon", "vertices": [[0, 0], [1, 0]]}, "at least 3 distinct vertices"),
        ({"type": "polygon", "vertices": [[0, 0], [1, 0], [1, 0], [0, 0]]}, "at least 3 distinct vertices"),
        ({"type": "polygon", "vertices": [[0, 0], [1, 0], [2, 0]]}, "zero area"),
        ({"type": "polygon", "vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]}, "self-intersecting"),
        ({"type": "polygon", "vertices": "square"}, "list of [x, y] pairs"),
        ({"type": "cylinder", "center": [0, 0], "radius": 1, "height": [2, 1]}, "z_min <= z_max"),
        ({"type": "sphere", "center": [0, 0], "radius": 1}, "unknown type 'sphere'"),
        ({"center": [0, 0], "radius": 1}, "missing key 'type'"),
        ("cylinder", "must be a mapping"),
    ],
)
def test_obstacle_errors_name_source_and_entry(entry, fragment):
    ok = {"type": "cylinder", "center": [9, 9], "radius": 1}
    with pytest.raises(WorldFileError) as exc:
        world_from_obstacles([ok, entry], source="scenario.yaml")
    msg = str(exc.value)
    assert msg.startswith("scenario.yaml: obstacles[1]"), msg
    assert fragment in msg, msg
    assert exc.value.path == "scenario.yaml"
    assert isinstance(exc.value, ValueError)


def test_obstacles_must_be_a_list():
    with pytest.raises(WorldFileError, match=r"^s: 'obstacles' must be a list"):
        world_from_obstacles({"type": "cylinder"}, source="s")
    assert len(world_from_obstacles([], source="s").circles) == 0


@pytest.mark.parametrize(
    "text, fragment",
    [
        (
            "obstacles: [{type: cylinder, center: [0, 0], radius: -1}]\n",
            "obstacles[0] (cylinder): 'radius' must be > 0",
        ),
        ("start: [0, 0]\n", "needs 'obstacles'"),
        ("obstacles: [\n", "invalid YAML"),
        ("- 1\n- 2\n", "top level must be a mapping"),
        ("obstacles: 3\n", "'obstacles' must be a list"),
    ],
)
def test_yaml_file_errors_name_the_file(tmp_path, text, fragment):
    f = tmp_path / "bad_world.yaml"
    f.write_text(text)
    with pytest.raises(WorldFileError) as exc:
        load_world(f)
    assert str(exc.value).startswith(str(f)), str(exc.value)
    assert fragment in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(WorldFileError, match="no such file"):
        load_world(tmp_path / "nope.yaml")


# ---------------------------------------------------------------------------------------
# PGM and map_server
# ---------------------------------------------------------------------------------------

# tiny_p2.pgm is 4 x 3 with the occupied pixels at (image row 0, col 0) and (row 2, col 3),
# resolution 0.5, origin (1, -2). Image row 0 is the top, so it is grid row iy = 2:
#   pixel (0, 0) -> cell x in [1.0, 1.5], y in [-2 + 2*0.5, -2 + 3*0.5] = [-1.0, -0.5]
#   pixel (2, 3) -> cell x in [2.5, 3.0], y in [-2.0, -1.5]
# and the 205 pixel at (row 1, col 2) -> grid (iy 1, ix 2) is unknown, not an obstacle.
TINY_OCC = np.zeros((3, 4), bool)
TINY_OCC[2, 0] = True
TINY_OCC[0, 3] = True


def check_tiny_map(w: World) -> None:
    g = w.grid
    assert g is not None and len(w.circles) == 0 and len(w.polygons) == 0
    np.testing.assert_array_equal(g.occupied, TINY_OCC)
    expected_unknown = np.zeros((3, 4), bool)
    expected_unknown[1, 2] = True
    np.testing.assert_array_equal(g.unknown, expected_unknown)
    assert g.resolution_m == 0.5 and g.origin_xy_m == (1.0, -2.0)
    assert w.bounds == pytest.approx((1.0, -2.0, 3.0, -0.5))
    pts = np.array(
        [
            [1.25, -0.75],  # centre of the top-left cell -> 0
            [0.0, -0.75],  # left of it: 1.0 - 0.0 = 1.0
            [2.0, -1.0],  # between: top-left cell corner (1.5, -1.0) is 0.5 away; other
            #               cell's corner (2.5, -1.5) is hypot(.5, .5) = 0.7071 -> 0.5
            [3.5, -2.5],  # below-right of (2.5..3.0, -2..-1.5): corner (3, -2) -> hypot(.5,.5)
            [2.25, -1.25],  # the unknown cell: hypot(.25, .25) to corner (2.5, -1.5) = 0.35355
        ]
    )
    np.testing.assert_allclose(w.distance(pts), [0, 1.0, 0.5, math.sqrt(0.5), math.sqrt(0.125)], atol=TOL)
    # Ray from (0, -0.75) along +x enters the top-left cell at its left face x = 1.0: 1.0.
    # Ray from (2.75, 1.0) along -y passes (iy 2, ix 3) free, (iy 1, ix 3) free and enters
    # (iy 0, ix 3) at its top face y = -1.5: 1.0 - (-1.5) = 2.5.
    assert w.raycast([0.0, -0.75], np.array([0.0]), 10.0)[0] == pytest.approx(1.0, abs=TOL)
    assert w.raycast([2.75, 1.0], np.array([-math.pi / 2]), 10.0)[0] == pytest.approx(2.5, abs=TOL)
    # The unknown cell is not an obstacle: a ray along y = -1.25 (row iy 1) from x = 0
    # towards +x crosses cells ix 0, 1, 2 (unknown), 3, all non-occupied: nothing is hit.
    assert np.isinf(w.raycast([0.0, -1.25], np.array([0.0]), 10.0)[0])


def test_map_server_p2_fixture():
    check_tiny_map(load_world(DATA / "tiny_p2.yaml"))


def test_map_server_negate_16bit_fixture():
    pix, maxval = read_pgm(DATA / "tiny_negate16.pgm")
    assert maxval == 65535 and pix.dtype == np.uint16 and pix[0, 0] == 65535
    check_tiny_map(load_map_server_yaml(DATA / "tiny_negate16.yaml"))


def p5_bytes(rows, maxval=255, comment=b"# made in a test\n") -> bytes:
    h, w = len(rows), len(rows[0])
    arr = np.array(rows, dtype=">u2" if maxval > 255 else np.uint8)
    return b"P5\n" + comment + f"{w} {h}\n{maxval}\n".encode() + arr.tobytes()


@pytest.mark.parametrize("maxval", [255, 1000])
def test_map_server_p5(tmp_path, maxval):
    # Same layout as tiny_p2.pgm, negate 0: occupied = 0, free = maxval, unknown has
    # p = (maxval - v)/maxval = 0.3 -> v = 0.7 maxval (between 0.196 and 0.65).
    u = int(round(0.7 * maxval))
    f, m = 0, maxval
    rows = [[f, m, m, m], [m, m, u, m], [m, m, m, f]]
    (tmp_path / "m.pgm").write_bytes(p5_bytes(rows, maxval))
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    pix, mv = read_pgm(tmp_path / "m.pgm")
    assert mv == maxval and pix.tolist() == rows
    check_tiny_map(load_world(tmp_path / "m.yaml"))


def test_map_server_rotated_origin_matches_polygons(tmp_path):
    # A map with origin yaw 0.4: each occupied cell must behave exactly like the square
    # polygon obtained by rotating its corners by 0.4 about the origin point.
    rng = np.random.default_rng(3)
    occ = rng.random((12, 15)) < 0.2
    res, org, yaw = 0.3, np.array([-1.0, 0.5]), 0.4
    grid_world = World(grid=OccupancyGrid(occ, res, tuple(org), yaw))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    squares = []
    for iy, ix in zip(*np.nonzero(occ)):
        local = res * np.array([[ix, iy], [ix + 1, iy], [ix + 1, iy + 1], [ix, iy + 1]], float)
        squares.append(local @ rot.T + org)
    poly_world = World(polygons=tuple(squares))
    pts = rng.uniform(-3, 6, (300, 2))
    # Identical geometry, two independent code paths (KD-tree on cells vs polygon edges).
    np.testing.assert_allclose(grid_world.distance(pts), poly_world.distance(pts), atol=TOL)
    free = pts[poly_world.distance(pts) > 0]
    for o in free[:20]:
        ang = rng.uniform(-np.pi, np.pi, 50)
        np.testing.assert_allclose(
            grid_world.raycast(o, ang, 20.0), poly_world.raycast(o, ang, 20.0), atol=1e-9
        )


@pytest.mark.parametrize(
    "content, fragment",
    [
        (b"P6\n2 2\n255\n" + bytes(12), "colour PPM"),
        (b"XX\n2 2\n255\n" + bytes(4), "not a PGM"),
        (b"P5\n2 2\n", "header is truncated"),
        (b"P5\n2 x\n255\n" + bytes(4), "height is not a positive integer"),
        (b"P5\n2 2\n70000\n" + bytes(8), "maxval must be in 1..65535"),
        (b"P5\n0 2\n255\n", "size must be positive"),
        (b"P5\n3 3\n255\n" + bytes(5), "truncated: 3 x 3 needs 9 bytes, found 5"),
        (b"P5\n2 2\n1000\n" + bytes(6), "needs 8 bytes, found 6"),
        (b"P5\n2 1\n100\n" + bytes([5, 200]), "sample 200 exceeds maxval 100"),
        (b"P2\n2 2\n255\n1 2 3\n", "needs 4 samples, found 3"),
        (b"P2\n2 2\n255\n1 2 3 x\n", "non-integer"),
        (b"P2\n2 1\n15\n1 16\n", "sample 16 exceeds maxval 15"),
    ],
)
def test_pgm_errors_name_the_image(tmp_path, content, fragment):
    img = tmp_path / "bad.pgm"
    img.write_bytes(content)
    (tmp_path / "bad.yaml").write_text(
        "image: bad.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"
    )
    with pytest.raises(WorldFileError) as exc:
        load_world(tmp_path / "bad.yaml")
    assert str(exc.value).startswith(str(img)), str(exc.value)
    assert fragment in str(exc.value), str(exc.value)


GOOD_MAP = {
    "image": "img.pgm",
    "resolution": "0.1",
    "origin": "[0, 0, 0]",
    "negate": "0",
    "occupied_thresh": "0.65",
    "free_thresh": "0.2",
}


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"resolution": None}, "missing key 'resolution'"),
        ({"origin": None}, "missing key 'origin'"),
        ({"occupied_thresh": None}, "missing key 'occupied_thresh'"),
        ({"free_thresh": None}, "missing key 'free_thresh'"),
        ({"resolution": "-0.1"}, "'resolution' must be > 0"),
        ({"resolution": "fine"}, "'resolution' must be a finite number"),
        ({"origin": "[0, 0, 0, 0]"}, "'origin' must be [x, y, yaw]"),
        ({"free_thresh": "0.9"}, "free_thresh <= occupied_thresh"),
        ({"negate": "2"}, "'negate' must be 0 or 1"),
        ({"mode": "fancy"}, "'mode' must be trinary, scale or raw"),
        ({"image": "missing.pgm"}, "image file"),
    ],
)
def test_map_yaml_errors_name_the_yaml(tmp_path, change, fragment):
    (tmp_path / "img.pgm").write_bytes(p5_bytes([[0, 255], [255, 0]]))
    keys = {**GOOD_MAP, **change}
    text = "".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None)
    f = tmp_path / "map.yaml"
    f.write_text(text)
    with pytest.raises(WorldFileError) as exc:
        load_world(f)
    assert str(exc.value).startswith(str(f)), str(exc.value)
    assert fragment in str(exc.value), str(exc.value)


def test_bare_pgm_is_refused(tmp_path):
    (tmp_path / "x.pgm").write_bytes(p5_bytes([[0]]))
    with pytest.raises(WorldFileError, match="map_server YAML"):
        load_world(tmp_path / "x.pgm")


def test_shared_map_server_maps():
    depot = load_world(shared("maps/nav2_depot/depot.yaml"))
    g = depot.grid
    # depot.pgm header: 604 x 307 pixels at 0.05 m, origin (0, 0).
    assert g.shape == (307, 604) and g.resolution_m == 0.05
    assert depot.bounds == pytest.approx((0.0, 0.0, 604 * 0.05, 307 * 0.05))
    # Independent decoding of the same file: occupied iff (255 - v)/255 > 0.65, flipped.
    pix, _ = read_pgm(shared("maps/nav2_depot/depot.pgm"))
    np.testing.assert_array_equal(g.occupied, ((255 - pix.astype(float)) / 255 > 0.65)[::-1])
    assert 0 < g.occupied.sum() < g.occupied.size
    tb3 = load_world(shared("maps/turtlebot3_world/map.yaml"))
    assert tb3.grid.shape == (384, 384) and tb3.grid.origin_xy_m == (-10.0, -10.0)
    # The arena is ≈ 5.7 m across around the origin (README): occupied cells span 5..6.5 m.
    c = tb3.grid.occupied_cell_centers_m()
    assert 5.0 < np.ptp(c[:, 0]) < 6.5 and 5.0 < np.ptp(c[:, 1]) < 6.5


# ---------------------------------------------------------------------------------------
# BARN grids
# ---------------------------------------------------------------------------------------


def test_barn_grid_hand_computed(tmp_path):
    g = np.zeros((3, 4), dtype=np.int64)
    g[0, 0] = g[2, 3] = 1
    w = world_from_barn_grid(g)
    # (r, c) -> (-4.425 + 0.15 r, 5.175 + 0.15 c): (0,0) -> (-4.425, 5.175);
    # (2,3) -> (-4.125, 5.625); radius 0.075.
    np.testing.assert_allclose(w.circles, [[-4.425, 5.175, 0.075], [-4.125, 5.625, 0.075]], atol=TOL)
    w2 = world_from_barn_grid(g, cell_size_m=1.0, radius_m=0.4, origin_xy_m=(0, 0), z_range_m=(0, 1))
    np.testing.assert_allclose(w2.circles, [[0, 0, 0.4], [2, 3, 0.4]])
    np.testing.assert_array_equal(w2.circle_z_m, [[0, 1], [0, 1]])
    np.save(tmp_path / "g.npy", g)
    np.testing.assert_allclose(load_world(tmp_path / "g.npy").circles, w.circles)


@pytest.mark.parametrize(
    "arr, fragment",
    [
        (np.zeros((2, 2, 2)), "must be 2-D"),
        (np.array([[0, 2]]), "must be 0 (free) or 1 (obstacle), found 2"),
        (np.array([[0.0, np.nan]]), "must be 0 (free) or 1"),
    ],
)
def test_barn_grid_errors(tmp_path, arr, fragment):
    f = tmp_path / "grid_bad.npy"
    np.save(f, arr)
    with pytest.raises(WorldFileError) as exc:
        load_world(f)
    assert str(exc.value).startswith(str(f)) and fragment in str(exc.value), str(exc.value)


def test_shared_barn_grids_and_maps():
    f = shared("barn/grid_files/grid_5.npy")
    grid = np.load(f)
    w = load_world(f)
    assert len(w.circles) == grid.sum()
    r, c = np.nonzero(grid)
    np.testing.assert_allclose(w.circles[:, 0], -4.425 + 0.15 * r, atol=TOL)
    np.testing.assert_allclose(w.circles[:, 1], 5.175 + 0.15 * c, atol=TOL)
    # The benchmark start (-2.25, 3.0) is in the free containment area, outside the grid.
    assert w.is_free([-2.25, 3.0], 0.3)
    # Data finding (documented, not corrected): the map_server PGM of the same world holds
    # the grid with grid row r = map column r, grid column c = map row 33 + c (bottom-up),
    # i.e. cell centres at y = 0.15 * 33 + 0.075 = 5.025 + 0.15 c, one cell (0.15 m) below
    # the README's 5.175 + 0.15 c that world_250.world also follows.
    for i in (5, 105, 295):
        grid = np.load(shared(f"barn/grid_files/grid_{i}.npy"))
        occ = load_world(shared(f"barn/map_files/yaml_{i}.yaml")).grid.occupied
        assert occ.shape == (66, 30)
        np.testing.assert_array_equal(occ[33:63, :].T, grid == 1)


# ---------------------------------------------------------------------------------------
# Gazebo SDF
# ---------------------------------------------------------------------------------------


def test_sdf_fixture_poses_and_includes():
    w = load_world(DATA / "sdf" / "small.world")
    # 'sun' is skipped, the ground plane ignored.
    # outer: pose (1, 2) yaw 90°, link at (1, 0) in it -> (1, 2) + Rz90 (1, 0) = (1, 3);
    # collision z 0.5, length 1 -> z in [0, 1].
    # pillar_a: the include pose (5, 0) replaces the model's own (100, 100); z 1 ± 1.
    order = np.argsort(w.circles[:, 0])
    np.testing.assert_allclose(w.circles[order], [[1, 3, 0.25], [5, 0, 0.1]], atol=TOL)
    np.testing.assert_allclose(w.circle_z_m[order], [[0, 1], [0, 2]], atol=TOL)
    assert len(w.polygons) == 3
    # inner: (0, 2) in outer -> (1, 2) + Rz90 (0, 2) = (-1, 2), yaw 90°: its 2 m box side
    # lies along world y, the 1 m side along x: x in [-1.5, -0.5], y in [1, 3], z [0, 0.2].
    i = find_polygon(w, [[-1.5, 1], [-0.5, 1], [-0.5, 3], [-1.5, 3]])
    np.testing.assert_allclose(w.polygon_z_m[i], [0, 0.2], atol=TOL)
    # crate (resolved through <model name="crate"> in crate_model.sdf): 0.5 m cube at
    # (0, -3) with yaw 0.5: corners (0, -3) ± 0.25 u ± 0.25 v, u = (cos .5, sin .5),
    # v = (-sin .5, cos .5); z [0, 0.5].
    u = np.array([math.cos(0.5), math.sin(0.5)])
    v = np.array([-u[1], u[0]])
    c0 = np.array([0.0, -3.0])
    i = find_polygon(w, [c0 + a * 0.25 * u + b * 0.25 * v for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    np.testing.assert_allclose(w.polygon_z_m[i], [0, 0.5], atol=TOL)
    # panel, included inside crate at (1, 0): centre (0, -3) + 1 u. Roll pi/2 stands the
    # 1 x 0.6 x 0.02 box up: box y (0.6) vertical (z [0, 0.6]), box x (1 m) along u and the
    # 0.02 m thickness along v.
    c1 = c0 + u
    i = find_polygon(w, [c1 + a * 0.5 * u + b * 0.01 * v for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    np.testing.assert_allclose(w.polygon_z_m[i], [0, 0.6], atol=TOL)


def write_world(tmp_path: Path, body: str, name: str = "w.world") -> Path:
    f = tmp_path / name
    f.write_text(f'<?xml version="1.0"?>\n<sdf version="1.6"><world name="t">{body}</world></sdf>\n')
    return f


def model(name: str, geometry: str, pose: str = "0 0 0 0 0 0", extra: str = "") -> str:
    return (
        f'<model name="{name}">{extra}<pose>{pose}</pose><link name="link">'
        f'<collision name="col"><geometry>{geometry}</geometry></collision></link></model>'
    )


BOX = "<box><size>1 1 1</size></box>"
CYL = "<cylinder><radius>1</radius><length>1</length></cylinder>"


def test_sdf_unsupported_geometry_error_and_skip(tmp_path):
    f = write_world(tmp_path, model("rock", "<mesh><uri>model://rock/rock.dae</uri></mesh>") + model("b", BOX))
    with pytest.raises(WorldFileError) as exc:
        load_world(f)
    msg = str(exc.value)
    assert msg.startswith(str(f)) and "model 'rock'" in msg and "<mesh>" in msg and "unsupported_geometry='skip'" in msg
    with pytest.warns(WorldFileWarning, match="rock.*<mesh>"):
        w = load_world(f, unsupported_geometry="skip")
    assert len(w.polygons) == 1  # the box stays


@pytest.mark.parametrize(
    "body, fragment",
    [
        (model("s", "<sphere><radius>1</radius></sphere>"), "unsupported geometry <sphere>"),
        (model("c", CYL, "0 0 0 0.3 0 0"), "cylinder axis is not vertical"),
        (model("b", BOX, "0 0 0 0.3 0.2 0"), "box is tilted"),
        (model("b", "<box><size>1 -1 1</size></box>"), "<box><size>: must be 3 positive number(s)"),
        (
            model("c", "<cylinder><radius>-1</radius><length>1</length></cylinder>"),
            "<cylinder><radius>: must be 1 positive",
        ),
        (model("c", "<cylinder><length>1</length></cylinder>"), "<cylinder><radius>: missing"),
        (model("b", BOX, "0 0 0 0 0"), "<pose> must hold x y z roll pitch yaw"),
        (model("b", BOX, "0 0 a 0 0 0"), "<pose> must hold numbers"),
        ('<model name="m"><link name="l"><collision name="c"></collision></link></model>', "missing <geometry>"),
        ('<model name="m"><pose relative_to="other">0 0 0 0 0 0</pose></model>', "relative_to='other'"),
        ("<include><uri>model://nowhere_to_be_found</uri></include>", "cannot resolve the model"),
        ("<include><pose>0 0 0 0 0 0</pose></include>", "has no <uri>"),
        ("<model name='x'><link></model>", "invalid XML"),
    ],
)
def test_sdf_errors_name_the_file(tmp_path, body, fragment):
    f = write_world(tmp_path, body)
    with pytest.raises(WorldFileError) as exc:
        load_world(f)
    assert str(exc.value).startswith(str(f)), str(exc.value)
    assert fragment in str(exc.value), str(exc.value)


def test_sdf_missing_model_skip_and_model_paths(tmp_path):
    f = write_world(tmp_path, "<include><uri>model://pillar</uri></include>")
    with pytest.raises(WorldFileError, match="model_paths"):
        load_world(f)
    with pytest.warns(WorldFileWarning, match="model://pillar"):
        assert len(load_world(f, missing_models="skip").circles) == 0
    # With the fixture folder on the model path, pillar/model.config -> pillar.sdf is found;
    # no include pose, so the model's own pose (100, 100) applies.
    w = load_world(f, model_paths=[DATA / "sdf"])
    np.testing.assert_allclose(w.circles, [[100, 100, 0.1]], atol=TOL)


def test_sdf_state_degrees_quaternion_static(tmp_path):
    body = (
        model("a", BOX, "0 0 0 0 0 0", extra="<static>1</static>")
        + model("moving", "<cylinder><radius>0.5</radius><length>1</length></cylinder>", "3 0 0.5 0 0 0")
        + '<model name="d"><pose degrees="true">0 5 0.5 0 0 90</pose><link name="l"><collision name="c">'
        + "<geometry><box><size>2 1 1</size></box></geometry></collision></link></model>"
        + '<model name="q"><pose rotation_format="quat_xyzw">0 -5 0.5 0 0 0.7071067811865476 0.7071067811865476</pose>'
        + '<link name="l"><collision name="c"><geometry><box><size>2 1 1</size></box></geometry></collision>'
        + "</link></model>"
        + "<state world_name='t'><model name='a'><pose>10 0 0.5 0 0 0</pose></model></state>"
    )
    f = write_world(tmp_path, body)
    w = load_world(f)
    # 'a' is moved by the saved state to (10, 0, 0.5): x in [9.5, 10.5], z in [0, 1].
    i = find_polygon(w, [[9.5, -0.5], [10.5, -0.5], [10.5, 0.5], [9.5, 0.5]])
    np.testing.assert_allclose(w.polygon_z_m[i], [0, 1], atol=TOL)
    # Yaw 90° (in degrees, or as the quaternion (0, 0, sin 45°, cos 45°)) turns the 2 x 1 box
    # so that its 2 m side runs along y: x in ±0.5, y in c_y ± 1.
    find_polygon(w, [[-0.5, 4], [0.5, 4], [0.5, 6], [-0.5, 6]])
    find_polygon(w, [[-0.5, -6], [0.5, -6], [0.5, -4], [-0.5, -4]])
    assert len(w.circles) == 1
    assert len(load_world(f, static_only=True).circles) == 0  # 'moving' is not static


def test_sdf_bare_model_file_and_include_cycle(tmp_path):
    m = load_world(DATA / "sdf" / "panel.sdf")
    assert len(m.polygons) == 1  # a model file loads as a world with that model at the origin
    (tmp_path / "loop.sdf").write_text(
        '<sdf version="1.6"><model name="loop"><include><uri>model://loop</uri></include></model></sdf>'
    )
    f = write_world(tmp_path, "<include><uri>model://loop</uri></include>")
    with pytest.raises(WorldFileError, match="include cycle"):
        load_world(f)


def test_shared_barn_world_file():
    w = load_world(shared("barn/world_files/world_250.world"))
    # 365 unit cylinders, radius 0.075, length 1 centred at z = 0 -> z in [-0.5, 0.5].
    assert len(w.circles) == 365 and len(w.polygons) == 0
    np.testing.assert_allclose(w.circles[:, 2], 0.075)
    np.testing.assert_allclose(w.circle_z_m, np.tile([-0.5, 0.5], (365, 1)), atol=TOL)
    # Centres on the BARN lattice (-4.425 + 0.15 r, 0.075 + 0.15 k).
    r = (w.circles[:, 0] + 4.425) / 0.15
    k = (w.circles[:, 1] - 0.075) / 0.15
    np.testing.assert_allclose(r, np.round(r), atol=1e-6)
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    # The containment walls (y < 5) are the same cells as in the map_server maps.
    occ = load_world(shared("barn/map_files/yaml_245.yaml")).grid.occupied
    cont = w.circles[w.circles[:, 1] < 5.0]
    cells = {(int(round((y - 0.075) / 0.15)), int(round(r_))) for r_, y in zip(r[w.circles[:, 1] < 5.0], cont[:, 1])}
    iy, ix = np.nonzero(occ[:33])
    assert cells == set(zip(iy.tolist(), ix.tolist()))
    assert w.is_free([-2.25, 3.0], 0.3)


def test_shared_plywood_maze():
    f = shared("worlds/plywood_maze/maze_3_6x6.world")
    with pytest.raises(WorldFileError) as exc:
        load_world(f)  # floor_parquet2, wooden_joint, maze_3_tags are not in the folder
    assert "model://floor_parquet2" in str(exc.value) and "missing_models='skip'" in str(exc.value)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        w = load_world(f, missing_models="skip")
    skipped = {str(r.message).split("'")[1] for r in rec if issubclass(r.category, WorldFileWarning)}
    assert skipped == {"model://floor_parquet2", "model://wooden_joint", "model://maze_3_tags"}
    # 48 plywood panels (maze_3_6x6_model.sdf includes plywood_panel 48 times).
    assert len(w.circles) == 0 and len(w.polygons) == 48
    # Each collision box 0.98 x 0.6 x 0.02 stood up (roll -1.571): footprint 0.98 x 0.02,
    # z from 0 (pose z 0.3 - 0.6/2) to 0.6. Tolerance 1e-3: the file's 1.571 is π/2 + 2e-4,
    # which tilts the 0.6 m side by 0.6 * 2e-4 = 1.2e-4 m.
    for p in w.polygons:
        sides = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
        np.testing.assert_allclose(np.sort(sides), [0.02, 0.02, 0.98, 0.98], atol=1e-3)
    np.testing.assert_allclose(w.polygon_z_m, np.tile([0, 0.6], (48, 1)), atol=1e-3)
    # Maze model at (-3, -2.5): panels on the 1 m lattice, so the maze spans x in [-3, 3],
    # y in [-2.5, 3.5] (plus the 0.01 m half-thickness).
    assert w.bounds == pytest.approx((-3.01, -2.51, 3.01, 3.51), abs=2e-3)
    # maze_3.pgm draws the same maze as a map with 0.05 m cells (walls a few cells thick,
    # not always centred on the panels: the east wall's cells end exactly at x = 3.0 where
    # the panels' centre line is). So: every panel centre is within the panel's
    # half-thickness 0.01 m of an occupied map cell, and most centres are inside one. A
    # pose-composition error (wrong yaw, order, offset) would move centres by >= 0.5 m.
    g = load_world(shared("worlds/plywood_maze/maze_3.yaml")).grid
    centres = np.array([p.mean(axis=0) for p in w.polygons])
    d = g.distance(centres)
    assert np.all(d <= 0.01) and np.mean(d == 0.0) > 0.8


# ---------------------------------------------------------------------------------------
# Exactness against independent brute force
# ---------------------------------------------------------------------------------------


def random_world(seed: int, yaw: float) -> World:
    rng = np.random.default_rng(seed)
    circles = np.column_stack((rng.uniform(-8, 8, (25, 2)), rng.uniform(0.1, 0.8, 25)))
    obstacles = [
        {
            "type": "box",
            "center": rng.uniform(-8, 8, 2).tolist(),
            "size": rng.uniform(0.2, 2, 2).tolist(),
            "yaw": float(rng.uniform(-3, 3)),
        }
        for _ in range(12)
    ]
    obstacles += [
        {
            "type": "wall",
            "start": rng.uniform(-8, 8, 2).tolist(),
            "end": rng.uniform(-8, 8, 2).tolist(),
            "thickness": 0.15,
        }
        for _ in range(4)
    ]
    obstacles.append({"type": "polygon", "vertices": [[2, 2], [4, 2], [4, 4], [3, 3], [2, 4]]})  # non-convex
    w = world_from_obstacles(obstacles, source="random")
    occ = rng.random((20, 30)) < 0.08
    grid = OccupancyGrid(occ, 0.25, (-9.0, -6.0), yaw)
    return World(circles=circles, polygons=w.polygons, grid=grid)


def brute_force_distance(w: World, pts: np.ndarray) -> np.ndarray:
    """Independent reference: per obstacle closed forms, matplotlib for point-in-polygon."""
    d = np.full(len(pts), np.inf)
    if len(w.circles):
        rel = pts[:, None, :] - w.circles[None, :, :2]
        dc = np.hypot(rel[..., 0], rel[..., 1]) - w.circles[None, :, 2]
        d = np.minimum(d, np.maximum(dc, 0).min(axis=1))
    for poly in w.polygons:
        a = poly
        b = np.roll(poly, -1, axis=0)
        ab = b - a
        s = np.clip(np.einsum("pvk,vk->pv", pts[:, None, :] - a[None], ab) / np.einsum("vk,vk->v", ab, ab), 0, 1)
        q = a[None] + s[..., None] * ab[None]
        de = np.linalg.norm(pts[:, None, :] - q, axis=2).min(axis=1)
        inside = MplPath(poly).contains_points(pts)
        d = np.minimum(d, np.where(inside, 0.0, de))
    g = w.grid
    if g is not None:
        c, s_ = math.cos(g.origin_yaw_rad), math.sin(g.origin_yaw_rad)
        rel = pts - np.array(g.origin_xy_m)
        local = np.column_stack((c * rel[:, 0] + s_ * rel[:, 1], -s_ * rel[:, 0] + c * rel[:, 1]))
        iy, ix = np.nonzero(g.occupied)
        lo = np.column_stack((ix, iy)) * g.resolution_m
        hi = lo + g.resolution_m
        gap = np.maximum(np.maximum(lo[None] - local[:, None], local[:, None] - hi[None]), 0.0)
        d = np.minimum(d, np.linalg.norm(gap, axis=2).min(axis=1))
    return d


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_distance_matches_brute_force(yaw):
    w = random_world(1, yaw)
    pts = np.random.default_rng(2).uniform(-11, 11, (2000, 2))
    d = w.distance(pts)
    np.testing.assert_allclose(d, brute_force_distance(w, pts), atol=TOL)
    assert np.any(d == 0) and np.any(d > 1)  # both inside and well-outside points occurred


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_raycast_hits_lie_on_boundaries_and_match_sphere_tracing(yaw):
    w = random_world(4, yaw)
    rng = np.random.default_rng(5)
    origins = rng.uniform(-10, 10, (200, 2))
    origins = origins[w.distance(origins) > 0.05][:30]
    max_range = 12.0
    n_checked = 0
    for o in origins:
        ang = rng.uniform(-np.pi, np.pi, 40)
        t = w.raycast(o, ang, max_range)
        u = np.column_stack((np.cos(ang), np.sin(ang)))
        hit = np.isfinite(t)
        assert np.all(t[hit] > 0) and np.all(t[hit] <= max_range)
        # The hit point is on an obstacle boundary: distance 0 (to rounding).
        assert np.all(w.distance(o + t[hit, None] * u[hit]) < 1e-9)
        # Points strictly before the hit are free (the hit is the first surface).
        for frac in (0.25, 0.5, 0.9, 0.999):
            tt = np.where(hit, frac * t, frac * max_range)
            assert np.all(w.distance(o + tt[:, None] * u) > 0)
        # Sphere tracing (t += distance) is an independent first-hit finder: it never
        # overshoots the first surface, and when it has converged onto a surface that
        # surface must be the raycast's.
        ts = np.zeros(len(ang))
        for _ in range(200):
            ts = ts + w.distance(o + ts[:, None] * u)
            ts = np.minimum(ts, max_range + 1.0)
        d_end = w.distance(o + ts[:, None] * u)
        assert np.all(ts <= np.where(hit, t, np.inf) + 1e-9)
        conv = (d_end < 1e-10) & (ts <= max_range)
        np.testing.assert_allclose(ts[conv], t[conv], atol=1e-6)
        assert np.all(np.isinf(t[ts > max_range]))
        n_checked += int(conv.sum())
    assert n_checked > 250  # most of the 30 x 40 rays are non-grazing and converge


def test_ray_from_inside_or_on_boundary_is_zero():
    occ = np.zeros((4, 4), bool)
    occ[1, 2] = True  # cell x in [4 + 2*0.5, 4 + 3*0.5] = [5, 5.5], y in [0.5, 1]
    w = World(
        circles=[[0.0, 0.0, 1.0]],
        polygons=([[2, 0], [3, 0], [3, 1], [2, 1]],),
        grid=OccupancyGrid(occ, 0.5, (4.0, 0.0)),
    )
    ang = np.linspace(-np.pi, np.pi, 7)
    # Exactly representable points: inside and on the boundary of each kind of obstacle.
    for p in ([0.2, 0.1], [1.0, 0.0], [2.5, 0.5], [3.0, 0.5], [5.2, 0.7], [5.5, 0.75]):
        np.testing.assert_array_equal(w.raycast(p, ang, 5.0), np.zeros(7), err_msg=str(p))
    # Just outside the circle's boundary, outward rays see nothing of the circle.
    assert w.raycast([1.0 + 1e-9, 0.0], np.array([-np.pi / 2]), 5.0)[0] == np.inf


def test_query_argument_validation():
    w = World(circles=[[0, 0, 1]])
    with pytest.raises(ValueError, match="origin_xy"):
        w.raycast([0, 0, 0], np.zeros(2), 5.0)
    with pytest.raises(ValueError, match="angles_rad must be 1-D"):
        w.raycast([5, 0], np.zeros((2, 2)), 5.0)
    with pytest.raises(ValueError, match="max_range_m"):
        w.raycast([5, 0], np.zeros(2), 0.0)
    with pytest.raises(ValueError, match="points_xy"):
        w.distance(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="radius must be > 0"):
        World(circles=[[0, 0, -1]])
    with pytest.raises(ValueError, match="self-intersecting"):
        World(polygons=([[0, 0], [1, 1], [1, 0], [0, 1]],))
