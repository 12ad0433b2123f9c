"""pcmpc.ros.messages.TrackMarkers without ROS: the tracks' MarkerArray (stand-in message
classes with the visualization_msgs field names, tests/_ros_msgs.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _ros_msgs import Marker, MarkerArray, Point
from pcmpc.controller import TrackedObstacle
from pcmpc.ros.messages import MarkerTypes, TrackMarkers


def track(track_id, pos, vel, radius=0.3, moving=True, n=3):
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    pred = pos + 0.1 * np.arange(n + 1)[:, None] * vel
    return TrackedObstacle(track_id=track_id, position_m=pos, velocity_mps=vel, radius_m=radius, moving=moving,
                           predicted_positions_m=pred, predicted_radius_m=np.full(n + 1, radius))


def markers():
    return TrackMarkers(MarkerTypes(MarkerArray, Marker, Point))


def by_key(arr):
    return {(m.ns, m.id): m for m in arr.markers}


def test_one_moving_track_in_the_world_frame():
    # Vehicle at (1, 2, 0.5) facing +y (yaw 90 degrees): local (2, 0) is world (1, 4).
    arr = markers().build([track(7, (2.0, 0.0), (0.0, -1.0))], (1.0, 2.0, 0.5), math.pi / 2, "odom", "T")
    m = by_key(arr)
    assert set(m) == {("pcmpc/track", 7), ("pcmpc/track_velocity", 7), ("pcmpc/track_prediction", 7)}
    body = m["pcmpc/track", 7]
    assert body.type == Marker.CYLINDER and body.action == Marker.ADD
    assert body.header.frame_id == "odom" and body.header.stamp == "T"
    assert (body.pose.position.x, body.pose.position.y, body.pose.position.z) == pytest.approx((1.0, 4.0, 0.5))
    assert body.pose.orientation.w == 1.0  # a valid quaternion also where the default is all zeros
    assert (body.scale.x, body.scale.y) == (0.6, 0.6)  # diameter = 2 radius_m
    arrow = m["pcmpc/track_velocity", 7]
    # local velocity (0, -1) is world (+1, 0) at yaw 90 degrees; 1 s of motion.
    (x0, y0), (x1, y1) = [(p.x, p.y) for p in arrow.points]
    assert (x0, y0, x1, y1) == pytest.approx((1.0, 4.0, 2.0, 4.0))
    strip = m["pcmpc/track_prediction", 7]
    assert strip.type == Marker.LINE_STRIP and len(strip.points) == 4
    # row j = position + j * 0.1 s * velocity, moved into the world frame
    np.testing.assert_allclose([(p.x, p.y) for p in strip.points], [(1.0 + 0.1 * j, 4.0) for j in range(4)],
                               atol=1e-12)


def test_static_track_has_no_arrow_and_vanished_tracks_are_deleted():
    tm = markers()
    tm.build([track(1, (2, 0), (0.5, 0)), track(2, (0, 3), (0, 0), moving=False)], (0, 0, 0), 0.0, "odom", 1)
    arr = tm.build([track(2, (0, 3), (0, 0), moving=False)], (0, 0, 0), 0.0, "odom", 2)
    m = by_key(arr)
    adds = {k for k, v in m.items() if v.action == Marker.ADD}
    deletes = {k for k, v in m.items() if v.action == Marker.DELETE}
    assert adds == {("pcmpc/track", 2), ("pcmpc/track_prediction", 2)}  # static: no velocity arrow
    assert deletes == {("pcmpc/track", 1), ("pcmpc/track_velocity", 1), ("pcmpc/track_prediction", 1)}
    # Nothing tracked any more (e.g. a hover tick): everything shown is deleted, then nothing.
    arr = tm.build((), (0, 0, 0), 0.0, "odom", 3)
    assert {(x.ns, x.id) for x in arr.markers if x.action == Marker.DELETE} == {("pcmpc/track", 2),
                                                                               ("pcmpc/track_prediction", 2)}
    assert tm.build((), (0, 0, 0), 0.0, "odom", 4).markers == []


def test_a_track_that_stops_loses_its_arrow():
    tm = markers()
    tm.build([track(3, (2, 0), (0.5, 0))], (0, 0, 0), 0.0, "odom", 1)
    m = by_key(tm.build([track(3, (2, 0), (0.0, 0), moving=False)], (0, 0, 0), 0.0, "odom", 2))
    assert m["pcmpc/track_velocity", 3].action == Marker.DELETE and m["pcmpc/track", 3].action == Marker.ADD


def test_large_track_ids_fit_int32():
    m = by_key(markers().build([track(2**40 + 5, (1, 0), (0, 0), moving=False)], (0, 0, 0), 0.0, "o", 0))
    assert all(0 <= k[1] < 2**31 for k in m)
