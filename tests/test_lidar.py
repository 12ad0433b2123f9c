"""Tests of pcmpc.sim.lidar against hand-derived ranges (each derivation next to its test).

Geometric ranges are closed-form in float64 on metre-sized numbers, so they are compared
at 1e-9 m: rounding is ~1e-15 m, any real error (a wrong root, frame or cell) is >= 1e-3.
Statistical checks use 5 standard errors (false alarm < 1e-6 for a Gaussian estimate;
the seed is fixed anyway, so the tolerance documents what a correct model guarantees).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from pcmpc.cloud import LaserScan
from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.worlds import OccupancyGrid, World, load_world, world_from_obstacles

TOL = 1e-9
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def ray(world: World, origin, angle: float, max_range: float = 50.0, height=None) -> float:
    return float(world.raycast(np.asarray(origin, float), np.array([angle]), max_range, height)[0])


# ---------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------


def test_default_beam_layout():
    cfg = LidarConfig()
    a = cfg.angles_rad
    # 360 beams over the full circle: increment 2π/360, from -π to π - increment.
    assert a.shape == (360,)
    assert cfg.angle_increment_rad == pytest.approx(2 * math.pi / 360)
    assert a[0] == pytest.approx(-math.pi) and a[-1] == pytest.approx(math.pi - 2 * math.pi / 360)
    assert cfg.angle_min_rad == -math.pi


def test_partial_fov_includes_both_ends():
    # 181 beams over 180°: 1° apart from -90° to +90° inclusive.
    cfg = LidarConfig(num_beams=181, fov_rad=math.pi)
    assert cfg.angle_increment_rad == pytest.approx(math.radians(1.0))
    assert cfg.angles_rad[0] == pytest.approx(-math.pi / 2) and cfg.angles_rad[-1] == pytest.approx(math.pi / 2)
    cfg2 = LidarConfig(num_beams=3, fov_rad=1.0, angle_min_rad=0.25)
    np.testing.assert_allclose(cfg2.angles_rad, [0.25, 0.75, 1.25])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"num_beams": 0}, "num_beams"),
        ({"num_beams": 2.5}, "num_beams"),
        ({"num_beams": True}, "num_beams"),
        ({"num_beams": 1, "fov_rad": 1.0}, "num_beams"),
        ({"fov_rad": 0.0}, "fov_rad"),
        ({"fov_rad": 7.0}, "fov_rad"),
        ({"fov_rad": float("nan")}, "fov_rad"),
        ({"angle_min_rad": float("inf")}, "angle_min_rad"),
        ({"max_range_m": 0.01}, "max_range_m"),
        ({"max_range_m": float("inf")}, "max_range_m"),
        ({"min_range_m": -0.1}, "min_range_m"),
        ({"range_noise_std_m": -0.01}, "range_noise_std_m"),
        ({"dropout_probability": 1.5}, "dropout_probability"),
        ({"dropout_probability": -0.1}, "dropout_probability"),
        ({"mounting_height_m": float("nan")}, "mounting_height_m"),
        ({"mounting_height_m": "high"}, "mounting_height_m"),
    ],
)
def test_config_validation_names_field(kwargs, field):
    with pytest.raises(ValueError, match=f"LidarConfig.{field}"):
        LidarConfig(**kwargs)


def test_rng_is_required_for_randomness_and_must_be_a_generator():
    with pytest.raises(ValueError, match="seeded rng"):
        Lidar(LidarConfig(range_noise_std_m=0.01))
    with pytest.raises(ValueError, match="seeded rng"):
        Lidar(LidarConfig(dropout_probability=0.1))
    with pytest.raises(ValueError, match="numpy.random.Generator"):
        Lidar(LidarConfig(), rng=np.random.RandomState(0))  # type: ignore[arg-type]
    Lidar(LidarConfig())  # noise-free: no rng needed


# ---------------------------------------------------------------------------------------
# Hand-computed geometry
# ---------------------------------------------------------------------------------------


def test_circle_head_on_and_vehicle_yaw():
    w = World(circles=[[5.0, 0.0, 1.0]])
    lidar = Lidar(LidarConfig(num_beams=4, min_range_m=0.0))  # beams at -π, -π/2, 0, π/2
    s = lidar.scan(w, [0.0, 0.0, 0.0])
    assert isinstance(s, LaserScan)
    # Beam 2 (body angle -π + 2·π/2 = 0) hits the circle head-on: d - r = 5 - 1 = 4.
    assert s.ranges_m[2] == pytest.approx(4.0, abs=TOL)
    assert np.all(np.isinf(s.ranges_m[[0, 1, 3]]))
    # Vehicle at (1, 2) heading +y (yaw π/2), circle 5 m ahead at (1, 7): the body-frame
    # beam 0 rad sees it at 4 m, i.e. the body-frame point (4, 0).
    w2 = World(circles=[[1.0, 7.0, 1.0]])
    s2 = lidar.scan(w2, [1.0, 2.0, 0.0], yaw_rad=math.pi / 2)
    assert s2.ranges_m[2] == pytest.approx(4.0, abs=TOL)
    np.testing.assert_allclose(s2.to_points(), [[4.0, 0.0]], atol=TOL)
    assert s2.angle_min_rad == -math.pi and s2.angle_increment_rad == pytest.approx(math.pi / 2)


def test_circle_tangent_and_grazing():
    # Circle (d, 0) = (5, 0), r = 1. A ray at angle θ passes the centre at perpendicular
    # offset p = d sin θ and, for p <= r, enters at t = sqrt(d² - p²) - sqrt(r² - p²).
    d, r = 5.0, 1.0
    w = World(circles=[[d, 0.0, r]])
    for eps in (1e-3, 1e-6):
        theta = math.asin((r - eps) / d)
        p = d * math.sin(theta)
        expected = math.sqrt(d * d - p * p) - math.sqrt((r - p) * (r + p))
        assert ray(w, [0, 0], theta) == pytest.approx(expected, abs=TOL)
        # Just outside the tangent: a miss.
        assert math.isinf(ray(w, [0, 0], math.asin((r + eps) / d)))
    # Exactly tangent (θ = asin(r/d)): the touching point is at sqrt(d² - r²) = sqrt(24);
    # rounding may decide hit or miss, but a hit must be there (to ~sqrt(rounding) = 1e-7).
    t = ray(w, [0, 0], math.asin(r / d))
    assert math.isinf(t) or abs(t - math.sqrt(24.0)) < 1e-6


def test_wall_at_an_angle():
    # Wall centre line at perpendicular distance D = 4 from the origin with unit normal
    # n = (cos φ, sin φ), φ = 0.3; thickness 0.2, so the near face is at D - 0.1 = 3.9.
    # A beam at angle β from n reaches that face at 3.9 / cos β.
    phi, dist, th = 0.3, 4.0, 0.2
    n = np.array([math.cos(phi), math.sin(phi)])
    tangent = np.array([-n[1], n[0]])
    centre = dist * n
    w = world_from_obstacles(
        [
            {
                "type": "wall",
                "start": (centre - 20 * tangent).tolist(),
                "end": (centre + 20 * tangent).tolist(),
                "thickness": th,
            }
        ]
    )
    for beta in (-0.6, 0.0, 0.4, 1.2):
        assert ray(w, [0, 0], phi + beta) == pytest.approx((dist - th / 2) / math.cos(beta), abs=TOL)
    # Axis-aligned version: face x = 2.9 of a wall on x = 3; beam 0.5 rad: 2.9 / cos 0.5.
    w2 = world_from_obstacles([{"type": "wall", "start": [3, -10], "end": [3, 10], "thickness": 0.2}])
    assert ray(w2, [0, 0], 0.5) == pytest.approx(2.9 / math.cos(0.5), abs=TOL)
    # Looking away from the wall: nothing.
    assert math.isinf(ray(w2, [0, 0], math.pi))


def test_beam_from_inside_is_zero_and_not_a_return():
    w = World(circles=[[0.0, 0.0, 1.0]])
    s = Lidar(LidarConfig(num_beams=36)).scan(w, [0.3, 0.2, 0.0])
    np.testing.assert_array_equal(s.ranges_m, np.zeros(36))
    # 0 < min_range 0.05: LaserScan drops them (the blind zone of a real sensor).
    assert s.to_points().shape == (0, 2)


def test_polygon_corners():
    # Square x in [2, 3], y in [-0.5, 0.5]; a ray aimed exactly at the corner (2, 0.5)
    # touches it at hypot(2, 0.5).
    sq = World(polygons=([[2, -0.5], [3, -0.5], [3, 0.5], [2, 0.5]],))
    assert ray(sq, [0, 0], math.atan2(0.5, 2.0)) == pytest.approx(math.hypot(2.0, 0.5), abs=TOL)
    # Diamond with a vertex (2, 0) pointing at the sensor: the beam along +x meets the two
    # edges exactly at their shared end (segment parameters 1 and 0) at t = 2; it must not
    # slip between them.
    diamond = World(polygons=([[2, 0], [3, 1], [4, 0], [3, -1]],))
    assert ray(diamond, [0, 0], 0.0) == pytest.approx(2.0, abs=TOL)
    # Slightly off the vertex: the edge from (2, 0) to (3, 1) is the line y = x - 2, the ray
    # y = x tan a meets it at x = 2 / (1 - tan a), t = x / cos a.
    a = 0.01
    x = 2.0 / (1.0 - math.tan(a))
    assert ray(diamond, [0, 0], a) == pytest.approx(x / math.cos(a), abs=TOL)


def test_grid_dda_matches_analytic_square_block():
    # Cells ix 10..19, iy 15..24 of a 0.1 m grid at origin (0, 0) form the square
    # x in [1.0, 2.0], y in [1.5, 2.5]: the DDA hits must equal the polygon's analytic hits.
    occ = np.zeros((40, 40), bool)
    occ[15:25, 10:20] = True
    grid_w = World(grid=OccupancyGrid(occ, 0.1))
    poly_w = World(polygons=([[1.0, 1.5], [2.0, 1.5], [2.0, 2.5], [1.0, 2.5]],))
    # Hand values: from (0.5, 2.0) along +x: 1.0 - 0.5 = 0.5; from (1.5, 0.0) along +y:
    # 1.5; from (3, 3.5) along (-1.5, -1): the points (3 - 1.5 s, 3.5 - s) reach the right
    # face x = 2 at s = 2/3 with y = 2.83 (above the block, no hit) and the top face
    # y = 2.5 at s = 1 with x = 1.5 (on it): t = hypot(1.5, 1).
    assert ray(grid_w, [0.5, 2.0], 0.0) == pytest.approx(0.5, abs=TOL)
    assert ray(grid_w, [1.5, 0.0], math.pi / 2) == pytest.approx(1.5, abs=TOL)
    assert ray(grid_w, [3.0, 3.5], math.atan2(-1.0, -1.5)) == pytest.approx(math.hypot(1.5, 1.0), abs=TOL)
    # From outside the grid rectangle too (the grid spans [0, 4]²).
    assert ray(grid_w, [-3.0, 2.0], 0.0) == pytest.approx(4.0, abs=TOL)
    rng = np.random.default_rng(7)
    origins = rng.uniform(-1, 5, (300, 2))
    origins = origins[poly_w.distance(origins) > 0][:100]
    for o in origins:
        ang = rng.uniform(-np.pi, np.pi, 64)
        np.testing.assert_allclose(grid_w.raycast(o, ang, 8.0), poly_w.raycast(o, ang, 8.0), atol=TOL)


def test_height_filtering_with_mounting_height():
    # Post (3, 0) r 0.5, z in [0, 1]: seen iff vehicle z + mounting height is in [0, 1].
    w = world_from_obstacles([{"type": "cylinder", "center": [3, 0], "radius": 0.5, "height": [0.0, 1.0]}])
    def beam0(z: float, mount: float) -> float:
        s = Lidar(LidarConfig(num_beams=4, mounting_height_m=mount)).scan(w, [0.0, 0.0, z])
        return float(s.ranges_m[2])  # body angle 0
    assert beam0(0.5, 0.0) == pytest.approx(2.5, abs=TOL)  # 3 - 0.5
    assert math.isinf(beam0(1.5, 0.0))
    assert math.isinf(beam0(0.5, 0.7))  # 1.2 m: above it
    assert beam0(0.2, 0.7) == pytest.approx(2.5, abs=TOL)  # 0.9 m
    assert beam0(0.25, 0.75) == pytest.approx(2.5, abs=TOL)  # exactly 1.0: closed interval
    # World.raycast with height None sees everything.
    assert ray(w, [0, 0], 0.0, height=None) == pytest.approx(2.5, abs=TOL)
    # (2,) positions mean z = 0.
    s = Lidar(LidarConfig(num_beams=4)).scan(w, [0.0, 0.0])
    assert s.ranges_m[2] == pytest.approx(2.5, abs=TOL)


def test_max_range():
    w = World(circles=[[20.0, 0.0, 1.0], [0.0, 9.5, 0.5]])
    s = Lidar(LidarConfig(num_beams=4, max_range_m=10.0)).scan(w, [0, 0, 0])
    # Beam 2 (+x): the circle surface is at 19 m > 10 -> inf. Beam 3 (+y): 9.0 m.
    assert math.isinf(s.ranges_m[2])
    assert s.ranges_m[3] == pytest.approx(9.0, abs=TOL)
    assert s.range_max_m == 10.0 and s.range_min_m == 0.05


# ---------------------------------------------------------------------------------------
# Noise and dropouts
# ---------------------------------------------------------------------------------------


def room() -> World:
    # Four walls around the origin, faces at |x| = 2.9 and |y| = 2.9: every beam returns,
    # between 2.9 and 2.9·sqrt2 = 4.1 m, far below the 10 m max range.
    walls = [
        {"type": "wall", "start": [-3.1, 3], "end": [3.1, 3], "thickness": 0.2},
        {"type": "wall", "start": [-3.1, -3], "end": [3.1, -3], "thickness": 0.2},
        {"type": "wall", "start": [3, -2.9], "end": [3, 2.9], "thickness": 0.2},
        {"type": "wall", "start": [-3, -2.9], "end": [-3, 2.9], "thickness": 0.2},
    ]
    return world_from_obstacles(walls, source="room")


def test_noise_statistics():
    w = room()
    sigma = 0.02
    exact = Lidar(LidarConfig()).scan(w, [0.1, -0.2, 0.0], 0.3).ranges_m
    assert np.all(np.isfinite(exact))
    lidar = Lidar(LidarConfig(range_noise_std_m=sigma), rng=np.random.default_rng(123))
    res = np.concatenate([lidar.scan(w, [0.1, -0.2, 0.0], 0.3).ranges_m - exact for _ in range(50)])
    n = res.size  # 360 x 50 = 18000 residuals, N(0, σ²) if the model is right
    assert n == 18000 and np.all(np.isfinite(res))
    # Mean: standard error σ/sqrt(n) = 1.5e-4; 5 SE = 7.5e-4.
    assert abs(res.mean()) < 5 * sigma / math.sqrt(n)
    # Std: standard error of a sample std ≈ σ/sqrt(2n) = 1.05e-4; 5 SE = 5.3e-4.
    assert abs(res.std(ddof=1) - sigma) < 5 * sigma / math.sqrt(2 * n)
    # Reproducible from the seed, different for another seed.
    a = Lidar(LidarConfig(range_noise_std_m=sigma), rng=np.random.default_rng(9)).scan(w, [0, 0, 0]).ranges_m
    b = Lidar(LidarConfig(range_noise_std_m=sigma), rng=np.random.default_rng(9)).scan(w, [0, 0, 0]).ranges_m
    c = Lidar(LidarConfig(range_noise_std_m=sigma), rng=np.random.default_rng(10)).scan(w, [0, 0, 0]).ranges_m
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_noise_never_returns_beyond_max_range():
    # A wall face at 9.999 m with σ = 0.01 m and max 10: about half the noisy returns would
    # exceed 10 m (P(noise > 1e-3) = 0.46); those must be inf, the rest <= 10.
    w = world_from_obstacles([{"type": "wall", "start": [10.099, -50], "end": [10.099, 50], "thickness": 0.2}])
    lidar = Lidar(LidarConfig(num_beams=181, fov_rad=0.001, range_noise_std_m=0.01), rng=np.random.default_rng(1))
    r = np.concatenate([lidar.scan(w, [0, 0, 0]).ranges_m for _ in range(20)])
    finite = np.isfinite(r)
    assert np.all(r[finite] <= 10.0)
    # Fraction lost: 0.46 ± 5·sqrt(0.25/3620) = ± 0.042.
    assert abs((~finite).mean() - 0.46) < 0.042


def test_dropout_fraction():
    w = room()
    p = 0.3
    lidar = Lidar(LidarConfig(dropout_probability=p), rng=np.random.default_rng(5))
    r = np.concatenate([lidar.scan(w, [0, 0, 0]).ranges_m for _ in range(50)])
    # Every beam hits the room, so inf beams are exactly the dropouts. n = 18000:
    # standard error sqrt(p(1-p)/n) = 3.4e-3, 5 SE = 0.017.
    frac = np.isinf(r).mean()
    assert abs(frac - p) < 5 * math.sqrt(p * (1 - p) / r.size)
    # Dropped beams are inf, the others exact.
    exact = np.tile(Lidar(LidarConfig()).scan(w, [0, 0, 0]).ranges_m, 50)
    np.testing.assert_array_equal(r[np.isfinite(r)], exact[np.isfinite(r)])


def test_scan_argument_validation():
    lidar = Lidar(LidarConfig())
    with pytest.raises(ValueError, match="position_m"):
        lidar.scan(room(), [0, 0, 0, 0])
    with pytest.raises(ValueError, match="position_m"):
        lidar.scan(room(), [0, np.nan, 0])
    with pytest.raises(ValueError, match="yaw_rad"):
        lidar.scan(room(), [0, 0, 0], float("inf"))
    with pytest.raises(ValueError, match="world must be a World"):
        lidar.scan("room", [0, 0, 0])  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------
# Shared worlds (scan speed is measured in bench/sensors.py, not here)
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "rel, pos, options",
    [
        ("barn/grid_files/grid_5.npy", (-2.25, 3.0, 0.0), {}),
        ("maps/nav2_depot/depot.yaml", (5.0, 5.0, 0.0), {}),
        ("worlds/plywood_maze/maze_3_6x6.world", (-2.5, -2.0, 0.1), {"missing_models": "skip"}),
    ],
)
def test_scan_sees_shared_worlds(rel, pos, options):
    f = SHARED / rel
    if not f.exists():
        pytest.skip(f"external test data not available: {f} (see ../shared/data/README.md)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w = load_world(f, **options)
    lidar = Lidar(LidarConfig())
    s = lidar.scan(w, pos)
    assert s.valid_mask().sum() > 30  # it does see the world


# ---------------------------------------------------------------------------------------
# Presets, mount pose, REP 117 dropouts, scans at a time (moving obstacles)
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, beams, fov_deg, rmin, rmax",
    [
        ("default_360", 360, 360.0, 0.05, 10.0),
        ("ust10_270", 1081, 270.0, 0.02, 30.0),
        ("sick_180", 361, 180.0, 0.05, 30.0),
        ("depth_camera_87", 424, 87.0, 0.2, 10.0),
    ],
)
def test_presets_beams_and_angle_limits(name, beams, fov_deg, rmin, rmax):
    cfg = LidarConfig.preset(name)
    assert cfg.num_beams == beams
    assert (cfg.min_range_m, cfg.max_range_m) == (rmin, rmax)
    scan = Lidar(cfg).scan(World(), [0.0, 0.0, 0.0])
    assert scan.ranges_m.size == beams and scan.range_max_m == rmax
    half = math.radians(fov_deg) / 2
    if fov_deg == 360.0:
        assert scan.angle_min_rad == pytest.approx(-math.pi)
        assert scan.angle_increment_rad == pytest.approx(2 * math.pi / beams)
    else:
        # Both ends included: angle_max = -angle_min = fov / 2 (1081 beams over 270° = 0.25°).
        assert scan.angle_min_rad == pytest.approx(-half)
        assert scan.angles_rad[-1] == pytest.approx(half)
        assert cfg.angle_max_rad == pytest.approx(half)
    assert np.all(np.isposinf(scan.ranges_m))  # nothing in range: +inf (REP 117)


def test_preset_overrides_and_unknown_name():
    cfg = LidarConfig.preset("ust10_270", mount_x_m=-0.065, range_noise_std_m=0.01)
    assert cfg.num_beams == 1081 and cfg.mount_x_m == -0.065 and cfg.range_noise_std_m == 0.01
    with pytest.raises(ValueError, match="unknown lidar preset"):
        LidarConfig.preset("velodyne")


def test_mount_pose_offsets_the_sensor_and_body_points_undo_it():
    # Wall face at x = 2. A sensor 0.5 m ahead of the centre, turned 90° (looking +y from
    # the body's view, i.e. along world +x for a vehicle at yaw -90°).
    w = world_from_obstacles([{"type": "wall", "start": [2.1, -5], "end": [2.1, 5], "thickness": 0.2}])
    cfg = LidarConfig(num_beams=4, mount_x_m=0.0, mount_y_m=0.5, mount_yaw_rad=math.pi / 2)
    lidar = Lidar(cfg)
    # Vehicle at the origin with yaw -90°: body +y is world +x, so the sensor sits at
    # world (0.5, 0) and its beam 2 (sensor angle 0) points along world +x: range 1.5.
    s = lidar.scan(w, [0.0, 0.0, 0.0], -math.pi / 2)
    assert lidar.sensor_pose([0.0, 0.0], -math.pi / 2) == pytest.approx((0.5, 0.0, 0.0))
    assert s.ranges_m[2] == pytest.approx(1.5)
    # In the body frame the hit is at (0, 2): body +y (0.5 mount + 1.5 range).
    pts = lidar.body_points(s)
    assert any(np.allclose(p, [0.0, 2.0]) for p in pts)
    with pytest.raises(ValueError, match="off-centre"):
        lidar.body_scan(s)
    turned = Lidar(LidarConfig(num_beams=4, mount_yaw_rad=0.3))
    bs = turned.body_scan(turned.scan(w, [0.0, 0.0, 0.0]))
    assert bs.angle_min_rad == pytest.approx(-math.pi + 0.3)


def test_dropouts_as_nan_follow_rep_117():
    inside = world_from_obstacles([
        {"type": "wall", "start": [-3, -3], "end": [3, -3], "thickness": 0.2},
        {"type": "wall", "start": [3, -3], "end": [3, 3], "thickness": 0.2},
        {"type": "wall", "start": [3, 3], "end": [-3, 3], "thickness": 0.2},
        {"type": "wall", "start": [-3, 3], "end": [-3, -3], "thickness": 0.2},
    ])
    lidar = Lidar(LidarConfig(num_beams=720, dropout_probability=0.3, dropout_as_nan=True),
                  rng=np.random.default_rng(2))
    scan, truth = lidar.measure(inside, [0.0, 0.0, 0.0])
    r = scan.ranges_m
    # Every beam hits the room: NaN beams are exactly the dropouts, the rest exact.
    assert np.isnan(r).any() and not np.isinf(r).any()
    np.testing.assert_array_equal(r[~np.isnan(r)], truth[~np.isnan(r)])
    assert np.isfinite(truth).all()
    assert scan.to_points().shape[0] == int(np.count_nonzero(~np.isnan(r)))


def test_scan_at_a_time_sees_the_moving_disc_there():
    from pcmpc.sim.worlds import ConstantVelocity, Disc, MovingObstacle

    w = World(moving=(MovingObstacle(Disc(0.5), ConstantVelocity((10.0, 0.0), (-2.0, 0.0))),))
    lidar = Lidar(LidarConfig(num_beams=4))
    # Beam 2 points along +x; at t = 3 the disc centre is at x = 4: range 3.5.
    assert lidar.scan(w, [0.0, 0.0, 0.0], time_s=3.0).ranges_m[2] == pytest.approx(3.5)
    with pytest.raises(ValueError, match="time_s"):
        lidar.scan(w, [0.0, 0.0, 0.0])
