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


def _render(discs, n=360):
    """A 360-beam scan (beam 0 at -pi) of discs [(cx, cy, radius)] seen from the origin."""
    ang = -math.pi + 2 * math.pi / n * np.arange(n)
    r = np.full(n, np.inf)
    for cx, cy, rad in discs:
        b = np.cos(ang) * cx + np.sin(ang) * cy
        disc = b * b - (cx * cx + cy * cy - rad * rad)
        hit = np.where((disc >= 0) & (b > 0), b - np.sqrt(np.maximum(disc, 0)), np.inf)
        r = np.minimum(r, hit)
    return _scan(r)


def test_a_disc_is_seen_empty_only_when_every_beam_across_it_sees_beyond_it():
    from pcmpc.perception.pipeline import _seen_empty

    # Beams every 10 degrees from 0 (36 beams, a full circle), no return but beam 9 (+y,
    # a return at 1 m), beam 18 (-x, NaN) and beam 27 (-y, a return at 3.3 m).
    inc = math.radians(10.0)
    r = np.full(36, np.inf)
    r[9], r[18], r[27] = 1.0, np.nan, 3.3
    q = np.array([
        [2.0, 0.0],    # beam 0 (+ its neighbours) see out to range_max: empty
        [0.0, 2.0],    # behind beam 9's return: hidden -> not empty
        [-2.0, 0.0],   # beam 18 NaN: no information -> not empty
        [0.0, -3.0],   # beam 27 returns at 3.3, the disc's far side is at 3.2 (+ tol 0.05): empty
        [0.0, -3.1],   # far side 3.3 + tol: the return may be the disc itself -> not empty
        [9.8, 0.0],    # beyond range_max (10) with its radius and tol -> not empty
        [0.1, 0.0],    # the sensor inside the disc -> not empty
        [2.0, -0.01],  # straddles beam 0 and beam 35 (the wrap of a full circle): empty
    ])
    rad = np.full(q.shape[0], 0.2)
    out = np.zeros(q.shape[0], dtype=np.bool_)
    _seen_empty(q, rad, 0.0, inc, r, 0.05, 10.0, 0.05, out)
    assert out.tolist() == [True, False, False, True, False, False, False, True]
    # A partial field of view (beams 0..17 only, 0 to 170 degrees): a disc at -x/-y is
    # outside the beams -> not empty; one across its edge (beam 0 and "beam -1") neither.
    out = np.zeros(2, dtype=np.bool_)
    _seen_empty(np.array([[0.0, -2.0], [2.0, -0.05]]), np.array([0.2, 0.2]), 0.0, inc, r[:18], 0.05, 10.0, 0.05,
                out)
    assert out.tolist() == [False, False]


def _walk(per, centres, t0=0.0, extra=()):
    """Feed per one 360-beam scan per centre (a 0.3 m walker, plus static discs extra),
    body at the origin; returns the moving tracks' (id, position) after each scan."""
    from pcmpc.perception import Measurement

    out = []
    for k, c in enumerate(centres):
        t = t0 + k * DT
        per.update(Measurement(t, _render([(c[0], c[1], 0.3), *extra])), Pose2D())
        out.append([(tr.track_id, tr.position_m) for tr in per.scene(Pose2D(), t).tracks if tr.moving])
    return out


def test_a_walker_that_turns_back_leaves_no_coasting_ghost_where_the_scan_sees_free_space():
    # A walker 3 m away crosses at 1.5 m/s, then turns back on the spot (a random-waypoint
    # turn). If the turn breaks the association (the innovation beyond the gate), the old
    # track has no match; coasting, it would predict a person walking on for
    # max_coast_s (1 s: 1.5 m) where the scan sees nobody. It must be gone at the first
    # scan that sees its predicted place empty, here within 2 scans of the turn.
    per = Perception(PerceptionConfig(), 0.7, 20, 0.1)
    v = 1.5
    ahead = [np.array([3.0, -2.0 + v * k * DT]) for k in range(20)]
    back = [ahead[-1] - np.array([0.0, v * (k + 1) * DT]) for k in range(10)]
    moving = _walk(per, ahead + back)
    ids_before = {i for i, _ in moving[19]}
    assert ids_before, "the walker must be tracked as moving before the turn"
    for k in range(22, 30):
        ghosts = [(i, p) for i, p in moving[k] if np.hypot(*(p - back[k - 20])) > 0.6]
        assert not ghosts, (k, ghosts, back[k - 20])


def test_a_walker_hidden_behind_a_nearer_object_keeps_its_track():
    # The same walker passes behind a pillar (a 0.25 m disc at 1.5 m, on the line of
    # sight; it hides the walker's whole disc while its bearing is within 3.9 degrees,
    # 3-4 scans): its predicted place is behind a return, not seen empty, so the track
    # coasts through and the walker comes out under the same id (no new, unconfirmed
    # track).
    per = Perception(PerceptionConfig(), 0.7, 20, 0.1)
    v = 1.2
    path = [np.array([3.0, -3.5 + v * k * DT]) for k in range(58)]
    moving = _walk(per, path, extra=[(1.5, 0.0, 0.25)])
    half = math.asin(0.25 / 1.5) - math.asin(0.3 / 3.0)
    hidden = [k for k, c in enumerate(path) if abs(math.atan2(c[1], c[0])) < half]
    assert len(hidden) >= 3
    ids = [{i for i, _ in moving[k]} for k in range(hidden[0] - 3, hidden[-1] + 4)]
    assert all(x == ids[0] and len(x) == 1 for x in ids), ids
