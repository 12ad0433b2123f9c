"""Tracker on synthetic clusters: velocity convergence within a bound derived from the
filter's own steady-state covariance, static structure from a moving vehicle, identity
through a crossing, coasting and deletion, prediction against the covariance formula."""

import math

import numpy as np
import pytest

from pcmpc.perception import Pose2D, Tracker, TrackerConfig, predict, segment

DT = 0.1  # scan period (s)


def _filter_covariances(cfg, steps):
    """P after each update, from the tracker's prior: the textbook Riccati recursion with
    F, Q, H, R written out here (an independent statement of the same model)."""
    I2 = np.eye(2)
    F = np.block([[I2, DT * I2], [0 * I2, I2]])
    q = cfg.accel_noise_mps2 ** 2
    Q = q * np.block([[DT ** 3 / 3 * I2, DT ** 2 / 2 * I2], [DT ** 2 / 2 * I2, DT * I2]])
    H = np.hstack([I2, 0 * I2])
    R = cfg.measurement_noise_m ** 2 * I2
    P = np.diag([cfg.measurement_noise_m ** 2] * 2 + [cfg.initial_speed_std_mps ** 2] * 2)
    out = [P]
    for _ in range(steps):
        P = F @ P @ F.T + Q
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        P = (np.eye(4) - K @ H) @ P
        out.append(P)
    return np.array(out)


def _bounds(cfg):
    """(settling steps, steady-state velocity std per axis). Settled = the velocity
    variance within 10 % of its steady state: the initial velocity error's share of the
    estimate has decayed like the covariance has."""
    Ps = _filter_covariances(cfg, 400)
    var_ss = Ps[-1, 2, 2]
    settle = int(np.argmax(Ps[:, 2, 2] <= 1.1 * var_ss))
    return settle, math.sqrt(var_ss)


def test_velocity_estimate_converges_within_derived_bound():
    cfg = TrackerConfig()
    settle, sigma_v = _bounds(cfg)
    # With the defaults (sigma_a 0.25, sigma_m 0.05, 10 Hz): 0.6 s, 0.14 m/s.
    assert 3 <= settle <= 40 and 0.05 < sigma_v < 0.3
    # A walker is surely flagged moving once settled if even a 4 sigma error leaves its
    # speed sqrt(moving_chi2) sigma above zero (sigma within 10 % of steady state: the
    # sqrt(1.1)) and above moving_speed_mps.
    sure = max((4.0 + math.sqrt(cfg.moving_chi2) * math.sqrt(1.1)) * sigma_v, 4.0 * sigma_v + cfg.moving_speed_mps)
    rng = np.random.default_rng(1)
    starts = np.array([[4.0, 0.0], [0.0, 5.0], [-3.0, -3.0], [6.0, 6.0]])
    vel = np.array([[-1.2, 0.3], [0.5, -0.8], [0.9, 0.9], [0.0, -1.5]])  # within the 1.5 m/s prior
    tr = Tracker(cfg)
    worst = 0.0
    for k in range(80):
        t = k * DT
        z = starts + vel * t + rng.normal(0, cfg.measurement_noise_m, starts.shape)
        up = tr.update_odom(z, np.full(4, 0.2), t)
        assert len(up.tracks) == 4
        if k >= settle:
            ts = up.tracks
            est = ts.velocities_mps[[ts.index_of(i) for i in up.cluster_track]]
            # 4 sigma on the 2D error norm: P(|e| > 4 sigma) = exp(-8) for the filter's
            # own covariance, which bounds the true error (the targets have no process noise)
            worst = max(worst, float(np.hypot(*(est - vel).T).max() / sigma_v))
            assert ts.confirmed.all()
            fast = np.hypot(*vel.T) >= sure
            assert fast.sum() >= 3 and ts.moving[[ts.index_of(i) for i in up.cluster_track]][fast].all()
    assert worst <= 4.0


def _pillar_run(cfg, rng, steps=80):
    """A static pillar at (3, 1) (odometry frame) seen from a vehicle driving at 0.8 m/s
    while turning at 0.3 rad/s; centroids measured in the body frame with noise."""
    tr = Tracker(cfg)
    pillar = np.array([[3.0, 1.0]])
    pose = Pose2D()
    speeds = []
    for k in range(steps):
        t = k * DT
        body = pose.inverse().apply(pillar) + rng.normal(0, cfg.measurement_noise_m, (1, 2))
        up = tr.update_odom(pose.apply(body), [0.15], t)
        speeds.append(float(np.hypot(*up.tracks.velocities_mps[0])))
        assert not up.tracks.moving.any()
        pose = pose.compose(Pose2D(0.8 * DT, 0.0, 0.3 * DT))
    return np.array(speeds)


def test_static_pillar_from_moving_vehicle_is_static():
    cfg = TrackerConfig()
    settle, sigma_v = _bounds(cfg)
    speeds = _pillar_run(cfg, np.random.default_rng(2))
    # odometry compensation leaves only the filter's own noise (never moving: per step)
    assert speeds[settle:].max() <= 4.0 * sigma_v


def test_static_wall_with_sliding_partial_view_is_never_moving():
    # A 6 m wall at x = 3 seen by a 90 deg forward sensor from a vehicle driving along it
    # at 1 m/s: the visible part slides with the vehicle, so does the cluster's centroid.
    cfg = TrackerConfig()
    tr = Tracker(cfg)
    wall = np.column_stack((np.full(601, 3.0), np.linspace(-3.0, 3.0, 601)))
    for k in range(40):
        t = k * DT
        pose = Pose2D(0.0, -1.5 + 1.0 * t, 0.0)
        body = pose.inverse().apply(wall)
        seen = body[np.abs(np.arctan2(body[:, 1], body[:, 0])) <= math.pi / 4]
        cl = segment(seen, 0.3)
        up = tr.update(cl, pose, t)
        assert not up.tracks.moving.any()
        assert np.all(np.hypot(*up.tracks.velocities_mps.T) <= cfg.moving_speed_mps)
        assert up.tracks.static_structure.all()


def _ring(centre, radius=0.15, n=24):
    a = 2 * math.pi * np.arange(n) / n
    return centre + radius * np.column_stack((np.cos(a), np.sin(a)))


def test_crossing_walkers_keep_their_identities():
    # Perpendicular paths; closest approach of the centres 0.85 m (surfaces 0.55 m apart,
    # more than the 0.3 m cluster gap): two clusters all along, predictions disambiguate.
    tr = Tracker(TrackerConfig(), min_cluster_points=3)
    ids = None
    rng = np.random.default_rng(3)
    for k in range(60):
        t = k * DT
        a = np.array([t - 3.0, 0.6])
        b = np.array([-0.6, t - 3.0])
        pts = np.vstack([_ring(a), _ring(b)]) + rng.normal(0, 0.01, (48, 2))
        cl = segment(pts, 0.3)
        assert len(cl) == 2
        up = tr.update(cl, Pose2D(), t)
        # which cluster is walker A: the one whose centroid is nearer a
        ia = int(np.argmin(np.hypot(*(cl.centroids_m - a).T)))
        now = (up.cluster_track[ia], up.cluster_track[1 - ia])
        if ids is None:
            ids = now
        assert now == ids
    ts = up.tracks
    np.testing.assert_allclose(ts.velocities_mps[ts.index_of(ids[0])], [1.0, 0.0], atol=0.3)
    np.testing.assert_allclose(ts.velocities_mps[ts.index_of(ids[1])], [0.0, 1.0], atol=0.3)


def test_missed_detections_coast_and_long_absence_deletes():
    cfg = TrackerConfig()  # max_coast_s 1.0
    tr = Tracker(cfg)
    v = np.array([0.8, 0.0])
    first = None
    for k in range(40):
        t = k * DT
        z = np.array([[1.0, 2.0]]) + v * t
        if 20 <= k < 25:  # 0.5 s without the walker: it coasts
            up = tr.update_odom(np.zeros((0, 2)), np.zeros(0), t)
            assert len(up.tracks) == 1
            # coasting follows the constant-velocity prediction
            np.testing.assert_allclose(up.tracks.positions_m[0], z[0], atol=0.1)
            continue
        up = tr.update_odom(z, [0.2], t)
        first = up.cluster_track[0] if first is None else first
        assert up.cluster_track[0] == first
    for k in range(40, 52):  # 1.2 s absence: deleted once 1.0 s passes without a hit
        up = tr.update_odom(np.zeros((0, 2)), np.zeros(0), k * DT)
        gone = (k * DT - 39 * DT) > cfg.max_coast_s + 1e-9
        assert (len(up.tracks) == 0) == gone
    up = tr.update_odom([[9.0, 9.0]], [0.2], 52 * DT)
    assert up.cluster_track[0] != first  # a new track, a new id


def test_time_jump_backwards_resets():
    tr = Tracker()
    tr.update_odom([[1.0, 1.0]], [0.1], 5.0)
    up = tr.update_odom([[1.0, 1.0]], [0.1], 5.0 - 0.01)  # within the tolerance: not a jump
    assert not up.reset and up.tracks.hits[0] == 2
    up = tr.update_odom([[1.0, 1.0]], [0.1], 1.0)
    assert up.reset and len(up.tracks) == 1 and up.tracks.hits[0] == 1


def test_prediction_matches_propagated_covariance():
    cfg = TrackerConfig(k_sigma=2.5)
    tr = Tracker(cfg)
    rng = np.random.default_rng(4)
    for k in range(30):
        tr.update_odom([[1.0 + 0.5 * k * DT, -2.0 + rng.normal(0, 0.05)]], [0.3], k * DT)
    ts = tr.tracks
    times = ts.stamp_s + DT * np.arange(0, 21)
    pr = predict(ts, times)
    x, P = np.concatenate([ts.positions_m[0], ts.velocities_mps[0]]), ts.covariances[0]
    q = cfg.accel_noise_mps2 ** 2
    for j, t in enumerate(times):
        d = t - ts.stamp_s
        F = np.block([[np.eye(2), d * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
        Q = q * np.block([[d ** 3 / 3 * np.eye(2), d ** 2 / 2 * np.eye(2)], [d ** 2 / 2 * np.eye(2), d * np.eye(2)]])
        Pt = F @ P @ F.T + Q
        np.testing.assert_allclose(pr.positions_m[0, j], (F @ x)[:2], atol=1e-12)
        assert pr.uncertainty_m[0, j] == pytest.approx(2.5 * math.sqrt(np.linalg.eigvalsh(Pt[:2, :2]).max()), rel=1e-9)
    assert np.all(np.diff(pr.uncertainty_m[0]) > 0)
    assert pr.extent_radius_m[0] == pytest.approx(0.3)
    # the body frame: positions relative to a pose
    body = Pose2D(1.0, -1.0, 0.7)
    pb = predict(ts, times, body_pose=body)
    np.testing.assert_allclose(body.apply(pb.positions_m[0]), pr.positions_m[0], atol=1e-12)
    with pytest.raises(ValueError, match="times_s"):
        predict(ts, [ts.stamp_s - 1.0])


def test_tracker_input_validation():
    tr = Tracker()
    with pytest.raises(ValueError, match="stamp_s"):
        tr.update_odom([[0.0, 0.0]], [0.1], math.nan)
    with pytest.raises(ValueError, match="extent_radius_m"):
        tr.update_odom([[0.0, 0.0]], [0.1, 0.2], 0.0)
    with pytest.raises(ValueError, match="clusters"):
        tr.update(np.zeros((2, 2)), Pose2D(), 0.0)


def test_short_straight_window_sliding_along_a_wall_is_not_moving():
    # The case the previous test cannot catch: the visible window is short (0.3 m, extent
    # 0.15 m < max_moving_radius_m), so the cluster is not static structure, and it slides
    # along the wall with the vehicle at 1 m/s (a wall end seen past an occluder). Only
    # the position across the line is measured: the track must not be flagged moving.
    cfg = TrackerConfig()
    tr = Tracker(cfg)
    rng = np.random.default_rng(4)
    for k in range(60):
        t = k * DT
        pose = Pose2D(0.0, 1.0 * t, 0.0)
        ys = pose.y_m + np.linspace(-0.15, 0.15, 16)  # the window follows the vehicle
        world = np.column_stack((np.full(16, 0.8), ys)) + rng.normal(0, 0.005, (16, 2))
        up = tr.update(segment(pose.inverse().apply(world), 0.3), pose, t)
        assert len(up.tracks) == 1 and not up.tracks.static_structure.any()
        assert not up.tracks.moving.any(), (t, up.tracks.velocities_mps)
    # without the line-aware noise it is (so the test measures the feature):
    tr = Tracker(TrackerConfig(line_ratio=0.0))
    flagged = False
    for k in range(60):
        t = k * DT
        pose = Pose2D(0.0, 1.0 * t, 0.0)
        world = np.column_stack((np.full(16, 0.8), pose.y_m + np.linspace(-0.15, 0.15, 16)))
        flagged |= bool(tr.update(segment(pose.inverse().apply(world), 0.3), pose, t).tracks.moving.any())
    assert flagged


def test_a_straight_cluster_moving_across_its_axis_is_still_tracked_moving():
    # The noise is inflated along the line only: a bar (0.3 m long) carried sideways at
    # 1 m/s, across its axis, is measured across it and flagged moving once settled.
    cfg = TrackerConfig()
    settle, _ = _bounds(cfg)
    tr = Tracker(cfg)
    for k in range(40):
        t = k * DT
        bar = np.column_stack((np.full(16, 2.0 + 1.0 * t), np.linspace(-0.15, 0.15, 16)))
        up = tr.update(segment(bar, 0.3), Pose2D(), t)
    assert up.tracks.moving.all() and abs(up.tracks.velocities_mps[0, 0] - 1.0) < 0.2


def test_moving_flag_has_hysteresis():
    # 4 x moving_speed_mps flags the track; slowing down smoothly (no maneuver outside
    # the association gate) to 0.75 x the threshold (above the hold factor 0.5, and
    # ~2 sigma_v with these noises: above sqrt(hold^2 chi2) = 1.5) keeps it flagged; without
    # hysteresis the same run clears it. Measurement noise 1 cm: sigma_v ~ 0.09 m/s.
    thr = TrackerConfig().moving_speed_mps
    speeds = np.concatenate((np.full(30, 4 * thr), np.linspace(4 * thr, 0.75 * thr, 30), np.full(40, 0.75 * thr)))

    def flags(hold):
        tr = Tracker(TrackerConfig(measurement_noise_m=0.01, moving_hold_factor=hold))
        x, out = 0.0, []
        for k, v in enumerate(speeds):
            x += v * DT
            up = tr.update_odom([[x, 0.0]], [0.1], (k + 1) * DT)
            assert len(up.tracks) == 1 and up.tracks.ids[0] == 0  # one track all along
            out.append(bool(up.tracks.moving[0]))
        return np.array(out)

    held, plain = flags(0.5), flags(1.0)
    assert held[29] and held[-20:].all()
    assert plain[29] and not plain[-20:].any()


def test_drop_deletes_exactly_the_given_tracks():
    tr = Tracker(TrackerConfig())
    z = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    for k in range(3):
        upd = tr.update_odom(z + [0.1 * k, 0.0], [0.2, 0.2, 0.2], 0.1 * k)
    ids = upd.tracks.ids.copy()
    tr.drop([ids[1], 999])  # an unknown id is ignored
    after = tr.tracks
    assert after.ids.tolist() == [ids[0], ids[2]]
    assert np.allclose(after.positions_m, upd.tracks.positions_m[[0, 2]])
    tr.drop([])
    assert len(tr) == 2
