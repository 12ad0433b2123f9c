"""The per-step pipeline's own pieces: partly hidden clusters, the tracker's treatment of
unreliable centroids, remembered points the scan sees again, and the scene's contents."""

import math

import numpy as np

from pcmpc import LaserScan
from pcmpc.perception import Perception, PerceptionConfig, Pose2D, Tracker, TrackerConfig
from pcmpc.perception.pipeline import _not_seen_again, _partly_hidden

DT = 0.1


def _scan(ranges, angle_min=-math.pi, inc=None, rmax=10.0):
    ranges = np.asarray(ranges, dtype=float)
    inc = inc if inc is not None else 2 * math.pi / ranges.size
    return LaserScan(ranges, angle_min_rad=angle_min, angle_increment_rad=inc, range_min_m=0.05, range_max_m=rmax)


def test_partly_hidden_clusters_are_those_beside_a_nearer_return_or_at_a_fov_edge():
    # Beams 0..9: a far cluster on beams 3-5 (range 4) beside a near return on beam 2
    # (range 1: an occluder), a free-standing cluster on beams 7-8 (neighbours: no return).
    r = np.full(10, np.inf)
    r[2], r[3:6], r[7:9] = 1.0, 4.0, 2.0
    labels = np.array([0, 1, 1, 1, 2, 2])  # returns in beam order: 2 | 3 4 5 | 7 8
    beams = np.array([2, 3, 4, 5, 7, 8])
    out = np.zeros(3, dtype=np.bool_)
    _partly_hidden(labels, beams, r, 0.05, 10.0, 0.3, True, out)
    assert out.tolist() == [False, True, False]
    # A partial field of view: a cluster on the last beam is cut by its edge.
    r2 = np.full(10, np.inf)
    r2[8:10] = 3.0
    out = np.zeros(1, dtype=np.bool_)
    _partly_hidden(np.array([0, 0]), np.array([8, 9]), r2, 0.05, 10.0, 0.3, False, out)
    assert out[0]
    out = np.zeros(1, dtype=np.bool_)
    _partly_hidden(np.array([0, 0]), np.array([8, 9]), r2, 0.05, 10.0, 0.3, True, out)
    assert not out[0]  # full circle: beam 9's neighbour is beam 0 (no return): a true edge


def test_unreliable_centroids_do_not_corrupt_a_track():
    # A walker at 1 m/s along x; every third scan its centroid is reported 0.15 m off,
    # alternately ahead and behind (the visible part of a partly hidden body; within the
    # association gate). Flagged unreliable, those scans keep the track
    # alive without correcting it: the velocity stays within 0.2 m/s of the truth (the
    # filter's steady-state std is 0.14 m/s; the unflagged run is pulled off by the jumps).
    def run(flag):
        tr = Tracker(TrackerConfig())
        rng = np.random.default_rng(0)
        for k in range(60):
            t = k * DT
            z = np.array([[1.0 * t, 2.0]]) + rng.normal(0, 0.02, (1, 2))
            bad = k % 3 == 2
            if bad:
                z = z + np.array([[0.15, 0.0]]) * (1 if k % 2 else -1)
            unrel = np.array([bad and flag])
            upd = tr.update_odom(z, [0.2], t) if not flag else tr._update(z, np.array([0.2]), np.array([5]), t, unrel)
        return upd.tracks

    good, bad = run(True), run(False)
    assert len(good) == 1 and len(bad) == 1 and good.moving[0]
    err_good = np.abs(good.velocities_mps[0] - [1.0, 0.0]).max()
    err_bad = np.abs(bad.velocities_mps[0] - [1.0, 0.0]).max()
    assert err_good < 0.2 and err_good < err_bad, (err_good, err_bad)


def test_remembered_points_seen_again_are_dropped():
    # Beams every 90 degrees starting at 0: beam 0 (+x) returns at 2 m, beam 1 (+y) no
    # return, beam 2 (-x) NaN, beam 3 (-y) returns at 1 m.
    r = np.array([2.0, np.inf, np.nan, 1.0])
    q = np.array([
        [1.0, 0.0],    # in front of beam 0's return: free now -> dropped
        [2.02, 0.0],   # on beam 0's surface (within tol) -> dropped (the scan has it)
        [3.0, 0.0],    # behind beam 0's return: occluded -> kept
        [0.0, 5.0],    # beam 1 saw nothing out to range_max (10): free now -> dropped
        [-3.0, 0.0],   # beam 2 NaN: no information -> kept
        [0.0, -2.0],   # behind beam 3's return -> kept
    ])
    keep = np.zeros(q.shape[0], dtype=np.bool_)
    _not_seen_again(q, 0.0, math.pi / 2, r, 0.05, 10.0, 0.06, keep)
    assert keep.tolist() == [False, False, True, False, True, True]


def test_scene_keeps_out_of_view_memory_and_drops_what_is_seen_free():
    # A pillar seen ahead at t = 0; the vehicle turns 180 degrees (now facing away, a
    # 180-degree sensor): the pillar is out of view and must stay in the scene. Then the
    # vehicle turns back and the pillar is gone (beams return nothing): it is dropped.
    cfg = PerceptionConfig()
    per = Perception(cfg, 0.7, 20, 0.1)
    n = 181
    half = _scan(np.full(n, np.inf), angle_min=-math.pi / 2, inc=math.pi / (n - 1))
    a = -math.pi / 2 + math.pi / (n - 1) * np.arange(n)
    pillar = np.where(np.abs(a) < 0.05, 2.0, np.inf)
    from pcmpc.perception import Measurement

    per.update(Measurement(0.0, _scan(pillar, angle_min=-math.pi / 2, inc=math.pi / (n - 1))), Pose2D(0, 0, 0))
    per.update(Measurement(0.5, half), Pose2D(0, 0, math.pi))
    s = per.scene(Pose2D(0, 0, math.pi), 0.5)
    # The pillar at world (2, 0) is behind the vehicle now: body frame (-2, 0).
    assert s.static_m.shape[0] >= 1 and np.min(np.hypot(s.static_m[:, 0] + 2.0, s.static_m[:, 1])) < 0.05
    per.update(Measurement(1.0, half), Pose2D(0, 0, 0))
    s = per.scene(Pose2D(0, 0, 0), 1.0)
    assert s.static_m.shape[0] == 0  # seen free again: no ghost
    # The memory's spacing is always part of the distance.
    assert s.point_spacing_m == cfg.memory.point_spacing_m


def test_a_walker_leaves_no_trail_in_the_memory_once_its_track_moves():
    # A 0.3 m disc walking at 1.2 m/s across a 360-beam scan: its first scans, before the
    # tracker knows it moves, are remembered like a wall's; once its track is flagged
    # moving those points are forgotten (source tags), so no ghost trail stays behind it.
    from pcmpc.perception import Measurement

    cfg = PerceptionConfig()
    per = Perception(cfg, 0.7, 20, 0.1)
    n = 360
    ang = -math.pi + 2 * math.pi / n * np.arange(n)
    moved = False
    for k in range(25):
        c = np.array([3.0, -1.5 + 1.2 * k * DT])
        b = np.cos(ang) * c[0] + np.sin(ang) * c[1]
        disc = b * b - (c @ c - 0.15 ** 2)
        r = np.where((disc >= 0) & (b > 0), b - np.sqrt(np.maximum(disc, 0)), np.inf)
        per.update(Measurement(k * DT, _scan(r)), Pose2D())
        s = per.scene(Pose2D(), k * DT)
        if any(t.moving for t in s.tracks):
            moved = True
            assert len(per._memory) == 0, (k, per._memory.points_odom_m)
    assert moved
