"""Short-term point memory: the transform against exact odometry, expiry, the bound on
its size with the covering guarantee, moving points left out, time jumps."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pcmpc.perception import MemoryConfig, PointMemory, Pose2D


def _analytic(points_a, pose_a, pose_b):
    """Points of body frame A expressed in body frame B, written out with cos / sin:
    p_odom = R(a) p + t_a;  p_b = R(-b) (p_odom - t_b)."""
    ca, sa = math.cos(pose_a.yaw_rad), math.sin(pose_a.yaw_rad)
    ox = ca * points_a[:, 0] - sa * points_a[:, 1] + pose_a.x_m
    oy = sa * points_a[:, 0] + ca * points_a[:, 1] + pose_a.y_m
    cb, sb = math.cos(pose_b.yaw_rad), math.sin(pose_b.yaw_rad)
    dx, dy = ox - pose_b.x_m, oy - pose_b.y_m
    return np.column_stack((cb * dx + sb * dy, -sb * dx + cb * dy))


def _sorted(p):
    return p[np.lexsort((p[:, 1], p[:, 0]))]


def test_points_seen_from_a_queried_from_b_match_the_analytic_transform():
    rng = np.random.default_rng(0)
    mem = PointMemory(MemoryConfig(point_spacing_m=0.0, max_range_m=20.0))
    pts = rng.uniform(-8, 8, (500, 2))
    A = Pose2D(3.0, -2.0, 0.7)
    B = Pose2D(-1.5, 4.0, -2.4)
    mem.add(pts, A, 1.0)
    got = mem.points(B)
    # spacing 0 keeps every point, so the sets must match to rounding (1e-12 m at 10 m)
    np.testing.assert_allclose(_sorted(got), _sorted(_analytic(pts, A, B)), atol=1e-12, rtol=0)


def test_expiry_after_memory_s():
    # The body moves at 0.5 m/s (above still_speed_mps): points age with time. The points
    # are given in the body frame of each pose, so the stored ones sit at odometry x = 1
    # (first) and x = 3 (second, seen from x = 1).
    mem = PointMemory(MemoryConfig(memory_s=3.0, point_spacing_m=0.0))
    mem.add([[1.0, 0.0]], Pose2D(), 0.0)
    mem.add([[2.0, 0.0]], Pose2D(1.0, 0.0, 0.0), 2.0)
    assert len(mem) == 2
    assert mem.points(Pose2D(1.0, 0.0, 0.0), stamp_s=3.5).shape == (1, 2)  # query-time expiry
    up = mem.add(np.zeros((0, 2)), Pose2D(1.5, 0.0, 0.0), 3.0 + 1e-9)
    assert up.expired == 1 and len(mem) == 1
    np.testing.assert_allclose(mem.points(Pose2D(1.5, 0.0, 0.0)), [[1.5, 0.0]])


def test_points_do_not_age_at_rest():
    # The same stamps with the body at rest (odometry noise below still_speed_mps): nothing
    # expires, however long it waits; once it moves, the time in motion counts from there;
    # with the still thresholds at 0 (points always age), the first point expires at 3 s.
    cfg = MemoryConfig(memory_s=3.0, point_spacing_m=0.0)
    mem = PointMemory(cfg)
    mem.add([[1.0, 0.0]], Pose2D(), 0.0)
    for k in range(1, 101):  # 10 s at rest, 1 mm of jitter per 0.1 s (0.01 m/s < 0.05 m/s)
        mem.add(np.zeros((0, 2)), Pose2D(0.001 * (k % 2), 0.0, 0.0), 0.1 * k)
    assert len(mem) == 1
    for k in range(1, 32):  # then 3.1 s at 0.5 m/s: it expires once 3 s in motion have passed
        mem.add(np.zeros((0, 2)), Pose2D(0.05 * k, 0.0, 0.0), 10.0 + 0.1 * k)
        if k < 30:  # (k = 30: 3 s to rounding, either way)
            assert len(mem) == 1, k
    assert len(mem) == 0
    always = PointMemory(MemoryConfig(memory_s=3.0, point_spacing_m=0.0, still_speed_mps=0.0,
                                      still_yaw_rate_radps=0.0))
    always.add([[1.0, 0.0]], Pose2D(), 0.0)
    assert always.add(np.zeros((0, 2)), Pose2D(), 3.0 + 1e-9).expired == 1


def test_size_is_bounded_and_every_observation_is_covered():
    # 60 noisy scans (3 s at 20 Hz) of the same room, 2000 points each, from a moving
    # vehicle: the memory stays a spacing net of the room, every observation is covered.
    s = 0.05
    cfg = MemoryConfig(memory_s=10.0, point_spacing_m=s, max_range_m=6.0)
    mem = PointMemory(cfg)
    rng = np.random.default_rng(1)
    t = np.linspace(0, 2 * math.pi, 2000, endpoint=False)
    room = np.column_stack((4 * np.cos(t), 2.5 * np.sin(t)))
    seen = []
    for k in range(60):
        pose = Pose2D(0.02 * k, 0.01 * k, 0.01 * k)
        obs = room + rng.normal(0, 0.02, room.shape)
        mem.add(pose.inverse().apply(obs), pose, 0.05 * k)
        seen.append(obs)
    stored = mem.points_odom_m
    tree = cKDTree(stored)
    seen = np.vstack(seen)
    # covering: every observation within the spacing of a stored point
    assert tree.query(seen)[0].max() < s
    # packing: stored points mutually >= spacing apart
    assert not tree.query_pairs(s * (1 - 1e-12))
    # so their number is bounded by the area of the s/2-thickened observed band:
    # discs of radius s/2 around them are disjoint and lie in the band (the ellipse's
    # perimeter ~20.4 m, thickness 2 * (3 * 0.02 noise + s / 2)), area / (pi s^2 / 4)
    band = 20.4 * 2 * (3 * 0.02 + s / 2)
    assert len(mem) <= band / (math.pi * s * s / 4)
    assert len(mem) < 0.02 * seen.shape[0]


def test_refreshed_points_outlive_their_first_stamp():
    cfg = MemoryConfig(memory_s=1.0, point_spacing_m=0.1)
    mem = PointMemory(cfg)
    mem.add([[1.0, 0.0]], Pose2D(), 0.0)
    up = mem.add([[1.05, 0.0]], Pose2D(), 0.9)  # covered: refreshes the stored point
    assert up.refreshed == 1 and up.added == 0
    mem.add(np.zeros((0, 2)), Pose2D(), 1.5)
    assert len(mem) == 1 and mem.stamps_s[0] == 0.9


def test_moving_points_are_not_remembered():
    mem = PointMemory(MemoryConfig(point_spacing_m=0.0))
    pts = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    mem.add(pts, Pose2D(), 0.0, moving_mask=np.array([False, True, False]))
    np.testing.assert_allclose(_sorted(mem.points(Pose2D())), [[1.0, 0.0], [3.0, 0.0]])
    with pytest.raises(ValueError, match="moving_mask"):
        mem.add(pts, Pose2D(), 0.1, moving_mask=np.array([1, 0, 0]))


def test_far_points_are_not_remembered():
    mem = PointMemory(MemoryConfig(max_range_m=5.0, point_spacing_m=0.0))
    mem.add([[4.9, 0.0], [0.0, 5.1]], Pose2D(10.0, 0.0, 0.0), 0.0)
    np.testing.assert_allclose(mem.points_odom_m, [[14.9, 0.0]])


def test_time_jump_backwards_clears_and_says_so():
    mem = PointMemory(MemoryConfig(point_spacing_m=0.0))
    mem.add([[1.0, 0.0]], Pose2D(), 10.0)
    up = mem.add([[2.0, 0.0]], Pose2D(), 10.0 - 0.01)  # within the 0.05 s tolerance
    assert not up.reset and len(mem) == 2
    up = mem.add([[3.0, 0.0]], Pose2D(), 2.0)
    assert up.reset and len(mem) == 1
    np.testing.assert_allclose(mem.points(Pose2D()), [[3.0, 0.0]])
    mem.reset()
    assert len(mem) == 0 and mem.last_stamp_s == -math.inf


def test_memory_input_validation():
    mem = PointMemory()
    with pytest.raises(ValueError, match="stamp_s"):
        mem.add([[1.0, 0.0]], Pose2D(), math.nan)
    with pytest.raises(ValueError, match="odom_pose"):
        mem.add([[1.0, 0.0]], (0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="points_body"):
        mem.add([[1.0, 0.0, 0.0, 0.0]], Pose2D(), 0.0)
    with pytest.raises(ValueError, match="memory.point_spacing_m"):
        MemoryConfig(point_spacing_m=-0.1)


def test_forget_sources_drops_exactly_the_points_of_those_tracks():
    mem = PointMemory(MemoryConfig(point_spacing_m=0.0))
    rng = np.random.default_rng(3)
    pts = rng.uniform(-4, 4, (60, 2))
    tags = np.repeat([7, -1, 9], 20)
    mem.add(pts, Pose2D(), 0.0, source_tags=tags)
    assert sorted(mem.source_tags.tolist()) == sorted(tags.tolist())  # stored sorted by range
    assert mem.forget_sources([9, 42]) == 20
    assert sorted(set(mem.source_tags.tolist())) == [-1, 7]
    np.testing.assert_array_equal(_sorted(mem.points_odom_m), _sorted(pts[tags != 9]))
    assert mem.forget_sources([-1]) == 0  # -1 is "no track", never a source to forget
    # a moving-masked point is neither stored nor tagged
    mem.add(pts[:2], Pose2D(), 0.1, moving_mask=np.array([True, False]), source_tags=np.array([3, 4]))
    assert 3 not in mem.source_tags.tolist() and 4 in mem.source_tags.tolist()
    with pytest.raises(ValueError, match="source_tags"):
        mem.add(pts[:3], Pose2D(), 0.2, source_tags=[1, 2])
    with pytest.raises(ValueError, match="source_tags"):
        mem.add(pts[:2], Pose2D(), 0.2, source_tags=[0.5, 1.0])
