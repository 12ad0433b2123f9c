"""Observed region and unknown space: contains against a brute-force polar check of the
REP 117 beam semantics, boundary points on the boundary, and the crossing guarantee
(random paths that keep d_u from the boundary points and the returns stay observed)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from pcmpc.cloud import LaserScan
from pcmpc.perception import (
    FieldOfView,
    Measurement,
    MemoryConfig,
    ObservedMemory,
    ObservedRegion,
    Pose2D,
    SectorKind,
)

# Probe length off the boundary: far above rounding of coordinates of a few metres
# (~1e-15 relative) and far below the smallest feature a random scan makes (a beam sector
# is >= 1.5e-3 rad wide, i.e. >= 1.5e-6 m at 1 mm from the sensor).
EPS = 1e-7


def _random_scan(rng, *, allow_full=True):
    """A scan with partial coverage: random field of view, NaN / +-inf / short / long beams."""
    n = int(rng.integers(3, 200))
    span = 2 * math.pi if (allow_full and rng.random() < 0.25) else rng.uniform(0.3, 2 * math.pi)
    inc = span / n
    rmin = rng.choice([0.0, 0.05, 0.2])
    rmax = rng.uniform(2.0, 8.0)
    # piecewise-constant runs of beams, like walls and gaps
    ranges = np.empty(n)
    i = 0
    while i < n:
        run = int(rng.integers(1, 30))
        kind = rng.choice(["ret", "ret", "inf", "nan", "-inf", "short", "long"])
        base = rng.uniform(max(rmin, 0.3), rmax)
        vals = {
            "ret": np.maximum(base + rng.normal(0, 0.05, run), rmin + 1e-3),
            "inf": np.full(run, np.inf),
            "nan": np.full(run, np.nan),
            "-inf": np.full(run, -np.inf),
            "short": np.full(run, 0.5 * rmin),
            "long": np.full(run, rmax + 1.0),
        }[kind]
        ranges[i:i + run] = vals[: n - i]
        i += run
    return LaserScan(ranges, rng.uniform(-math.pi, math.pi), inc, rmin, rmax)


def _polar_truth(scan, fov, sensor_pose, rho, q_body):
    """Brute force: is each body point in the observed region (REP 117 per beam sector,
    clipped to fov) or the self disc? Independent of the implementation's sector table."""
    q = sensor_pose.inverse().apply(q_body)
    r = np.hypot(q[:, 0], q[:, 1])
    phi = np.arctan2(q[:, 1], q[:, 0])
    inc = scan.angle_increment_rad
    out = np.hypot(q_body[:, 0], q_body[:, 1]) <= rho
    total = 0.0
    in_fov = fov.contains_bearing(phi)
    for i, rng_i in enumerate(scan.ranges_m):
        lo = scan.angle_min_rad + (i - 0.5) * inc
        if total + inc > 2 * math.pi + 1e-12:
            break  # beyond a full turn: the earlier beams own the bearing
        total += inc
        in_sector = ((phi - lo) % (2 * math.pi)) <= inc
        if math.isnan(rng_i):
            continue
        if rng_i < scan.range_min_m:
            R = scan.range_min_m
        elif rng_i > min(scan.range_max_m, fov.range_max_m):
            R = min(scan.range_max_m, fov.range_max_m)
        else:
            R = rng_i
        out |= in_sector & in_fov & (r <= R)
    return out


def _returns_body(scan, fov, sensor_pose):
    m = scan.valid_mask()
    a = scan.angles_rad[m]
    r = scan.ranges_m[m]
    return sensor_pose.apply(np.column_stack((r * np.cos(a), r * np.sin(a))))


def _setup(seed):
    rng = np.random.default_rng(seed)
    scan = _random_scan(rng)
    fov = None
    if rng.random() < 0.3:
        full = FieldOfView.from_scan(scan)
        a = rng.uniform(full.angle_min_rad, full.angle_max_rad)
        fov = FieldOfView(a, a + rng.uniform(0.2, 2 * math.pi), 0.0, rng.uniform(1.0, 9.0))
    pose = Pose2D() if rng.random() < 0.5 else Pose2D(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-math.pi, math.pi))
    region = ObservedRegion.from_scan(scan, fov, pose)
    rho = float(rng.choice([0.0, rng.uniform(0.05, 0.5)]))
    spacing = float(rng.uniform(0.05, 0.4))
    return rng, scan, region.sensor_pose, fov or FieldOfView.from_scan(scan), region, rho, spacing


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_contains_agrees_with_brute_force_polar_check(seed):
    rng, scan, pose, fov, region, rho, _ = _setup(seed)
    q = rng.uniform(-10, 10, (4000, 2))
    q[:1000] *= 0.1  # many near the sensor and the self disc
    np.testing.assert_array_equal(region.contains(q, rho), _polar_truth(scan, fov, pose, rho, q))


def _ball_sides(contains, pts, eps, n_dirs=16):
    """For each point: (some probe at distance eps observed, some probe unknown). Points
    that fail with 16 directions are probed again with 8192 (a corner where a ray from an
    offset sensor grazes the self disc makes a wedge only a fraction of a degree wide)."""
    a = 2 * math.pi * np.arange(n_dirs) / n_dirs
    dirs = np.column_stack((np.cos(a), np.sin(a)))
    probes = (pts[:, None, :] + eps * dirs[None]).reshape(-1, 2)
    inside = contains(probes).reshape(pts.shape[0], n_dirs)
    some_in, some_out = inside.any(axis=1), (~inside).any(axis=1)
    retry = ~(some_in & some_out)
    if n_dirs < 8192 and retry.any():
        some_in[retry], some_out[retry] = _ball_sides(contains, pts[retry], eps, 8192)
    return some_in, some_out


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_boundary_points_lie_on_the_observed_unknown_boundary(seed):
    _, scan, pose, fov, region, rho, spacing = _setup(seed)
    b = region.boundary(spacing, rho)
    if len(b) == 0:
        return
    np.testing.assert_allclose(np.hypot(*b.normals.T), 1.0, atol=1e-12)
    smooth = ~b.corner
    inner = region.contains(b.points_m[smooth] - EPS * b.normals[smooth], rho)
    outer = region.contains(b.points_m[smooth] + EPS * b.normals[smooth], rho)
    assert inner.all(), b.points_m[smooth][~inner][:5]
    assert not outer.any(), b.points_m[smooth][outer][:5]
    # every sample, corners too, has both sides within EPS; except the sensor's apex, where
    # an unknown wedge can be thinner than the 16 probe directions resolve
    apex = np.hypot(*pose.inverse().apply(b.points_m).T) < 1e-9
    some_in, some_out = _ball_sides(lambda p: region.contains(p, rho), b.points_m[~apex], EPS)
    assert some_in.all() and some_out.all()
    # never on the self disc's inside
    assert np.all(np.hypot(*b.points_m.T) >= rho - 1e-9)


def _check_crossing(rng, contains, blockers, spacing, n_paths=300):
    """Random straight paths of positions from observed points, steps < 2 (d_u - s / 2):
    every position before the first one within d_u of a blocker is observed."""
    tree = cKDTree(blockers)
    d_u = float(rng.uniform(0.5 * spacing + 0.02, 0.8))
    step = 0.99 * 2 * (d_u - 0.5 * spacing)
    starts = rng.uniform(-9, 9, (20 * n_paths, 2))
    starts[: 10 * n_paths] *= 0.2
    ok = contains(starts) & (tree.query(starts)[0] >= d_u)
    starts = starts[ok][:n_paths]
    for p0 in starts:
        ang = rng.uniform(0, 2 * math.pi)
        n = int(rng.integers(2, 40))
        # steps of random lengths below the bound, not all equal
        lengths = step * rng.uniform(0.3, 1.0, n)
        path = p0 + np.cumsum(lengths)[:, None] * np.array([math.cos(ang), math.sin(ang)])
        clear = tree.query(path)[0] >= d_u
        first_bad = int(np.argmin(clear)) if not clear.all() else n
        inside = contains(path[:first_bad])
        assert inside.all(), (p0, ang, path[:first_bad][~inside][:3], d_u)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_paths_keeping_d_u_from_boundary_points_stay_observed(seed):
    rng, scan, pose, fov, region, rho, spacing = _setup(seed)
    b = region.boundary(spacing, rho)
    blockers = np.vstack([b.points_m, _returns_body(scan, fov, pose), [[1e6, 1e6]]])
    _check_crossing(rng, lambda p: region.contains(p, rho), blockers, spacing)


def test_self_disc_closes_a_partial_view_around_the_vehicle():
    # 180 deg forward scan, everything free to 5 m: behind the vehicle is unknown, the
    # vehicle's own disc is observed, and the boundary runs around the disc's back half.
    n = 181
    scan = LaserScan(np.full(n, np.inf), -math.pi / 2, math.pi / (n - 1), 0.0, 5.0)
    region = ObservedRegion.from_scan(scan)
    assert region.contains([[0.0, 0.0], [-0.2, 0.0], [1.0, 0.0]], 0.3).tolist() == [True, True, True]
    assert region.contains([[-0.4, 0.0], [-1.0, 0.0]], 0.3).tolist() == [False, False]
    b = region.boundary(0.05, 0.3)
    r = np.hypot(*b.points_m.T)
    assert r.min() >= 0.3 - 1e-12
    # the disc's samples cover the unseen back: bearings from 90 deg + half a beam to
    # 270 deg - half a beam, consecutive ones at most 0.05 m apart along the circle
    on_disc = np.abs(r - 0.3) < 1e-12
    ang = np.sort(np.arctan2(b.points_m[on_disc, 1], b.points_m[on_disc, 0]) % (2 * math.pi))
    half = 0.5 * math.pi / (n - 1)
    assert ang[0] == pytest.approx(math.pi / 2 + half, abs=1e-9)
    assert ang[-1] == pytest.approx(3 * math.pi / 2 - half, abs=1e-9)
    assert np.diff(ang).max() * 0.3 <= 0.05 + 1e-12
    # the far arc at range_max (no returns) is boundary, sampled all along
    far = b.points_m[np.abs(r - 5.0) < 1e-9]
    assert far.shape[0] >= math.ceil(math.pi * 5.0 / 0.05)


def test_beam_semantics_rep117():
    # beams at 0, 90, 180, 270 deg: a return at 2 m, +inf, NaN, -inf; range [0.5, 4]
    scan = LaserScan([2.0, math.inf, math.nan, -math.inf], 0.0, math.pi / 2, 0.5, 4.0)
    region = ObservedRegion.from_scan(scan)
    assert region.kinds.tolist() == [SectorKind.RETURN, SectorKind.FREE, SectorKind.UNKNOWN, SectorKind.SHORT]
    q = [[1.9, 0.0], [2.1, 0.0], [0.0, 3.9], [0.0, 4.1], [-0.1, 0.0], [0.0, -0.4], [0.0, -0.6]]
    assert region.contains(q).tolist() == [True, False, True, False, False, True, False]


def test_max_distance_and_return_arcs():
    # a full-circle wall at 3 m, 1440 beams: each return's arc is 3 * 2 pi / 1440 = 1.3 cm
    # wide, its far end 0.65 cm from the return: covered for spacing >= 1.3 cm, so there
    # is no boundary sample at all (the returns are the boundary)
    n = 1440
    scan = LaserScan(np.full(n, 3.0), -math.pi, 2 * math.pi / n, 0.0, 10.0)
    region = ObservedRegion.from_scan(scan)
    assert region.closed
    assert len(region.boundary(0.1, 0.3)) == 0
    # a tiny spacing samples the arcs themselves
    assert len(region.boundary(0.005, 0.3)) > 0
    scan = LaserScan(np.full(n, np.inf), -math.pi, 2 * math.pi / n, 0.0, 10.0)
    b = ObservedRegion.from_scan(scan).boundary(0.1, 0.3, max_distance_m=6.0)
    assert len(b) == 0  # everything within 6 m is observed


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_region_memory_union(seed):
    rng = np.random.default_rng(seed)
    mem = ObservedMemory(MemoryConfig(region_interval_s=0.0))  # keep every region
    rho = float(rng.uniform(0.0, 0.4))
    spacing = float(rng.uniform(0.08, 0.4))
    regions, poses, returns = [], [], []
    pose = Pose2D(*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi))
    for k in range(int(rng.integers(1, 5))):
        scan = _random_scan(rng)
        region = ObservedRegion.from_scan(scan)
        mem.add(region, pose, 0.3 * k)
        regions.append(region)
        poses.append(pose)
        returns.append(pose.apply(_returns_body(scan, FieldOfView.from_scan(scan), Pose2D())))
        pose = pose.compose(Pose2D(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.5, 0.5)))
    now = pose
    q = rng.uniform(-8, 8, (3000, 2))
    expect = np.hypot(*q.T) <= rho
    for reg, p in zip(regions, poses):
        expect |= reg.contains(p.inverse().compose(now).apply(q), rho)
    np.testing.assert_array_equal(mem.contains(q, now, rho), expect)
    b = mem.boundary(now, spacing, rho, math.inf)
    contains = lambda p: mem.contains(p, now, rho)  # noqa: E731
    if len(b):
        some_in, some_out = _ball_sides(contains, b.points_m, EPS)
        assert some_in.all() and some_out.all()
    ret_now = now.inverse().apply(np.vstack(returns))
    blockers = np.vstack([b.points_m, ret_now, [[1e6, 1e6]]])
    _check_crossing(rng, contains, blockers, spacing, n_paths=150)


def test_region_memory_expiry_interval_and_time_jump():
    scan = LaserScan(np.full(90, np.inf), -math.pi / 4, math.pi / 180, 0.0, 5.0)
    region = ObservedRegion.from_scan(scan)
    cfg = MemoryConfig(memory_s=3.0, region_interval_s=0.25)
    mem = ObservedMemory(cfg)
    for k in range(40):
        assert mem.add(region, Pose2D(0.1 * k, 0, 0), 0.1 * k) is False
    st_ = mem.stamps_s
    assert st_[-1] == pytest.approx(3.9)
    assert st_[0] >= 3.9 - 3.0
    assert np.all(np.diff(st_[:-1]) >= 0.25 - 1e-9)
    assert mem.add(region, Pose2D(), 1.0) is True
    assert len(mem) == 1


@pytest.mark.parametrize("bad, needle", [
    (dict(spacing_m=0.0), "spacing_m"),
    (dict(spacing_m=0.1, self_radius_m=-1.0), "self_radius_m"),
    (dict(spacing_m=0.1, max_distance_m=0.0), "max_distance_m"),
])
def test_boundary_arguments_are_validated(bad, needle):
    region = ObservedRegion.from_scan(LaserScan([1.0, 2.0], 0.0, 0.1, 0.0, 5.0))
    with pytest.raises(ValueError, match=needle):
        region.boundary(**bad)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_region_memory_incremental_union_through_expiry_and_replacement(seed):
    # Many scans with retention every 0.25 s and a 1 s memory: regions are replaced,
    # promoted and expire; the incrementally kept boundary must still be the union's.
    rng = np.random.default_rng(seed)
    rho, spacing = 0.3, float(rng.uniform(0.1, 0.3))
    mem = ObservedMemory(MemoryConfig(memory_s=1.0, region_interval_s=0.25))
    pose = Pose2D()
    returns = []
    for k in range(int(rng.integers(8, 25))):
        scan = _random_scan(rng)
        mem.add(ObservedRegion.from_scan(scan), pose, 0.1 * k)
        returns.append(pose.apply(_returns_body(scan, FieldOfView.from_scan(scan), Pose2D())))
        pose = pose.compose(Pose2D(*rng.uniform(-0.15, 0.3, 2), rng.uniform(-0.3, 0.3)))
        if rng.random() < 0.3:
            mem.boundary(pose, spacing, rho, math.inf)  # queries in between must not matter
    now = pose
    contains = lambda p: mem.contains(p, now, rho)  # noqa: E731
    b = mem.boundary(now, spacing, rho, math.inf)
    if len(b):
        some_in, some_out = _ball_sides(contains, b.points_m, EPS)
        assert some_in.all() and some_out.all()
    # returns of every scan (a superset of the remembered ones: only more blockers)
    blockers = np.vstack([b.points_m, now.inverse().apply(np.vstack(returns)), [[1e6, 1e6]]])
    _check_crossing(rng, contains, blockers, spacing, n_paths=150)
    # exactly the result of a memory given only the surviving regions, in one go: which
    # samples are uncovered does not depend on the order of arrivals and departures
    fresh = ObservedMemory(MemoryConfig(memory_s=1.0, region_interval_s=0.0))
    for stamp_s, region, p in [(m.stamp_s, m.region, m.pose) for m in mem._all()]:
        fresh.add(region, p, stamp_s)
    assert len(fresh) == len(mem)
    np.testing.assert_array_equal(fresh.boundary(now, spacing, rho, math.inf).points_m, b.points_m)


@pytest.mark.parametrize("empty_is_free", [False, True])
def test_region_from_points_bins_the_field_of_view(empty_is_free):
    # An 87 deg depth camera projected to 2D, 1 deg bins, range 0.2-8 m; points in some bins.
    fov = FieldOfView(-math.radians(43.5), math.radians(43.5), 0.2, 8.0)
    inc = math.radians(1.0)
    rng = np.random.default_rng(5)
    bearings = rng.uniform(-0.7, 0.2, 300)
    ranges = rng.uniform(1.0, 6.0, 300)
    pts = np.column_stack((ranges * np.cos(bearings), ranges * np.sin(bearings)))
    region = ObservedRegion.from_points(pts, fov, inc, empty_is_free=empty_is_free)
    assert region.radii_m.size == 87
    # brute force: per 1 deg bin from fov.angle_min, the nearest point's range, else
    # range_max (free) or nothing (unknown)
    q = rng.uniform(-9, 9, (5000, 2))
    phi, r = np.arctan2(q[:, 1], q[:, 0]), np.hypot(q[:, 0], q[:, 1])
    bin_q = np.floor((phi - fov.angle_min_rad) / inc).astype(int)
    bin_p = np.floor((bearings - fov.angle_min_rad) / inc).astype(int)
    expect = np.zeros(q.shape[0], dtype=bool)
    for b in range(87):
        near = ranges[bin_p == b]
        R = near.min() if near.size else (8.0 if empty_is_free else -1.0)
        expect |= (bin_q == b) & (r <= R)
    # bins are closed on both sides in the region; the brute force's floor puts a bearing
    # exactly on an edge in one bin: random bearings never land exactly on one
    np.testing.assert_array_equal(region.contains(q), expect)
    kinds = region.kinds
    assert (kinds == SectorKind.RETURN).sum() == len(np.unique(bin_p))
    assert np.all(kinds[kinds != SectorKind.RETURN] == (SectorKind.FREE if empty_is_free else SectorKind.UNKNOWN))


def test_region_from_measurement():
    scan = LaserScan(np.full(90, 2.0), -math.pi / 4, math.pi / 180, 0.0, 5.0)
    pose = Pose2D(0.2, 0.0, 0.1)
    m = Measurement(3.0, scan, sensor_pose=pose)
    a = ObservedRegion.from_measurement(m)
    b = ObservedRegion.from_scan(scan, None, pose)
    q = np.random.default_rng(0).uniform(-3, 3, (500, 2))
    np.testing.assert_array_equal(a.contains(q), b.contains(q))
    cloud = Measurement(3.0, scan.to_points(), FieldOfView.from_scan(scan), pose)
    with pytest.raises(ValueError, match="angle_increment_rad"):
        ObservedRegion.from_measurement(cloud)
    c = ObservedRegion.from_measurement(cloud, math.pi / 180)
    # the same 90 sectors binned from the points: the same region up to the bins' edges
    assert (c.kinds == SectorKind.RETURN).sum() == 90
    inner = np.hypot(*pose.inverse().apply(q).T) < 1.9
    np.testing.assert_array_equal(c.contains(q)[inner], b.contains(q)[inner])


def test_region_memory_resamples_members_when_the_vehicle_moves_on():
    # Members are sampled out to max_distance + 2 m from where they were seen; after the
    # vehicle moves 4 m without new scans, a query must sample them farther.
    rng = np.random.default_rng(7)
    mem = ObservedMemory(MemoryConfig(memory_s=3.0, region_interval_s=0.25))
    regions = []
    pose = Pose2D()
    for k in range(12):
        scan = _random_scan(rng, allow_full=False)
        region = ObservedRegion.from_scan(scan)
        mem.add(region, pose, 0.1 * k)
        regions.append((region, pose, 0.1 * k))
        pose = pose.compose(Pose2D(0.1, 0.0, 0.02))
    near = mem.boundary(pose, 0.1, 0.3, 6.0)
    far_pose = pose.compose(Pose2D(4.0, 0.0, 0.3))
    b = mem.boundary(far_pose, 0.1, 0.3, 6.0)
    assert np.hypot(*b.points_m.T).max() <= 6.0 + 1e-9
    contains = lambda p: mem.contains(p, far_pose, 0.3)  # noqa: E731
    some_in, some_out = _ball_sides(contains, b.points_m, EPS)
    assert some_in.all() and some_out.all()
    # within max_distance the samples equal those of an unbounded query (same spacing),
    # i.e. nothing within 6 m was lost to the members' first cap
    full = mem.boundary(far_pose, 0.1, 0.3, math.inf).points_m
    full = full[np.hypot(*full.T) <= 6.0]
    assert b.points_m.shape[0] > 0 and len(near) > 0
    dist = cKDTree(full).query(b.points_m)[0]
    assert dist.max() < 0.1  # same boundary, sampled the same way up to the net's choice
    dist = cKDTree(b.points_m).query(full)[0]
    assert dist.max() < 0.1
