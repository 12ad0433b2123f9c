"""pcmpc.ros.messages without ROS: scans, point clouds, odometry, goals, stamps, frames,
and the messages a tick publishes.

Messages are plain namespaces with the ROS field names (tests/_ros_msgs.py): the module
reads attributes only, so these tests need no middleware.
"""

from __future__ import annotations

import array
import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from _ros_msgs import cloud, field, goal, odom, scan, yaw_quat
from pcmpc import LaserScan
from pcmpc.ros.messages import (
    InputError,
    SensorMount,
    goal_from_pose,
    odometry_from_msg,
    points_from_pointcloud2,
    quaternion_to_matrix,
    scan_from_msg,
    stamp_to_s,
)


# --- scans ----------------------------------------------------------------------------------------


def test_scan_points_and_rep117_values():
    n = 8
    r = np.full(n, np.inf, dtype=np.float32)
    r[0] = 2.0  # at -pi: (-2, 0)
    r[2] = 1.0  # at -pi/2: (0, -1)
    r[4] = -np.inf  # at 0: too close -> a return at range_min (0.1, 0)
    r[5] = np.nan  # invalid: dropped
    r[6] = 0.05  # below range_min: dropped
    r[7] = 12.0  # beyond range_max: dropped
    s = scan_from_msg(scan(ranges=array.array("f", r), n=n))
    assert isinstance(s, LaserScan)
    np.testing.assert_allclose(s.to_points(), [[-2, 0], [0, -1], [0.1, 0]], atol=1e-6)


@pytest.mark.parametrize("kwargs, words", [
    ({"ranges": np.zeros(0, dtype=np.float32)}, "no beams"),
    ({"inc": 0.0}, "angle_increment must be > 0"),
    ({"inc": -0.01}, "angle_increment must be > 0"),
    ({"angle_min": float("nan")}, "angle_min is not finite"),
    ({"angle_max": float("inf")}, "angle_max is not finite"),
    ({"ranges": np.ones(357, dtype=np.float32), "angle_max": math.pi - 2 * math.pi / 360}, "357 ranges"),
    ({"ranges": np.full(360, np.nan, dtype=np.float32)}, "360 of 360 beams NaN"),
    ({"rmin": 5.0, "rmax": 1.0}, "range limits are inconsistent"),
    ({"rmax": float("nan")}, "range_max is NaN"),
    ({"rmin": float("nan")}, "range_min is not finite"),
])
def test_garbage_scans_are_refused(kwargs, words):
    with pytest.raises(InputError, match=None) as exc:
        scan_from_msg(scan(**kwargs), max_nan_fraction=0.5)
    assert words in str(exc.value)


def test_scan_beam_count_tolerance_is_one_beam():
    # 360-degree scanners publish 360 beams with angle_max = angle_min + 360 increments
    # (361 implied) or + 359 (360 implied): both fine; 2 beams off is refused.
    inc = 2 * math.pi / 360
    scan_from_msg(scan(ranges=np.ones(360, np.float32), angle_max=-math.pi + 360 * inc))
    scan_from_msg(scan(ranges=np.ones(360, np.float32), angle_max=-math.pi + 359 * inc))
    with pytest.raises(InputError):
        scan_from_msg(scan(ranges=np.ones(360, np.float32), angle_max=-math.pi + 361.5 * inc))


def test_scan_nan_fraction_threshold():
    r = np.ones(100, dtype=np.float32)
    r[:50] = np.nan
    assert scan_from_msg(scan(ranges=r, n=100), max_nan_fraction=0.5).to_points().shape == (50, 2)
    r[50] = np.nan
    with pytest.raises(InputError, match="51 of 100"):
        scan_from_msg(scan(ranges=r, n=100), max_nan_fraction=0.5)


def test_scan_without_fields():
    with pytest.raises(InputError, match="ranges"):
        scan_from_msg(NS(angle_min=0.0))
    with pytest.raises(InputError, match="angle_increment"):
        scan_from_msg(NS(ranges=[1.0], angle_min=0.0, angle_max=0.0, range_min=0.0, range_max=1.0))


# --- point clouds -----------------------------------------------------------------------------


def test_pointcloud_float32_z_band_and_nan():
    pts = [[1, 2, 0], [3, 4, 0.5], [5, 6, -0.5], [np.nan, 1, 0], [7, 8, 0.29]]
    out = points_from_pointcloud2(cloud(pts), -0.3, 0.3)
    np.testing.assert_allclose(out, [[1, 2], [7, 8]], atol=1e-6)
    assert out.dtype == np.float64 and out.flags.c_contiguous


def test_pointcloud_float64_big_endian_padded_organised():
    pts = np.arange(24, dtype=float).reshape(8, 3) * 0.1
    pts[:, 2] = 0.0
    msg = cloud(pts, dtype=">f8", extra_pad=4, height=2, row_pad=7)
    np.testing.assert_allclose(points_from_pointcloud2(msg), pts[:, :2])


def test_pointcloud_int16_and_no_z():
    msg = cloud([[1, 2, 100], [3, 4, -100]], dtype="<i2")
    msg.fields = msg.fields[:2]  # no z: nothing to filter on
    np.testing.assert_allclose(points_from_pointcloud2(msg, -0.1, 0.1), [[1, 2], [3, 4]])


def test_pointcloud_data_as_array_and_ndarray():
    msg = cloud([[1, 2, 0]])
    msg.data = array.array("B", msg.data)
    np.testing.assert_allclose(points_from_pointcloud2(msg), [[1, 2]])
    msg.data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    np.testing.assert_allclose(points_from_pointcloud2(msg), [[1, 2]])


@pytest.mark.parametrize("mutate, words", [
    (lambda m: setattr(m, "width", 0), "no points"),
    (lambda m: setattr(m, "fields", [field("x", 0, 7), field("z", 8, 7)]), "no x / y"),
    (lambda m: setattr(m, "fields", [field("x", 0, 7), field("y", 4, 42)]), "unknown datatype 42"),
    (lambda m: setattr(m, "fields", [field("x", 0, 7), field("y", 10, 7)]), "beyond point_step"),
    (lambda m: setattr(m, "data", m.data[:-1]), "the layout needs"),
    (lambda m: setattr(m, "row_step", 5), "row_step"),
    (lambda m: setattr(m, "height", None), "layout"),
])
def test_garbage_pointclouds_are_refused(mutate, words):
    msg = cloud([[1, 2, 0], [3, 4, 0]])
    mutate(msg)
    with pytest.raises(InputError) as exc:
        points_from_pointcloud2(msg)
    assert words in str(exc.value)


# --- odometry, goal, stamps -----------------------------------------------------------------------


def test_odometry_twist_is_rotated_from_the_body_frame():
    o = odometry_from_msg(odom(pos=(1, 2, 3), quat=yaw_quat(math.pi / 2), vel=(1.0, 0.5, 0.1)))
    assert o.yaw_rad == pytest.approx(math.pi / 2)
    # body x -> world +y, body y -> world -x
    np.testing.assert_allclose(o.velocity_mps, [-0.5, 1.0, 0.1], atol=1e-12)
    np.testing.assert_array_equal(o.position_m, [1, 2, 3])
    assert (o.frame_id, o.child_frame_id, o.stamp_s) == ("odom", "base_link", 100.0)


def test_odometry_uses_the_full_attitude():
    # Pitched nose-down by 90 degrees (about body y): forward body velocity is world -z.
    q = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))
    o = odometry_from_msg(odom(quat=q, vel=(1.0, 0.0, 0.0)))
    np.testing.assert_allclose(o.velocity_mps, [0.0, 0.0, -1.0], atol=1e-12)


def test_odometry_quaternion_is_normalised_within_tolerance():
    q = np.array(yaw_quat(0.3)) * 1.05
    o = odometry_from_msg(odom(quat=tuple(q)))
    assert o.yaw_rad == pytest.approx(0.3)
    np.testing.assert_allclose(o.rotation @ o.rotation.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("kwargs, words", [
    ({"pos": (np.nan, 0, 0)}, "pose.position has NaN"),
    ({"quat": (0, 0, 0, np.nan)}, "pose.orientation has NaN"),
    ({"vel": (0, np.inf, 0)}, "twist.linear has NaN"),
    ({"quat": (0, 0, 0, 0)}, "not a unit quaternion"),
    ({"quat": (0, 0, 0, 2)}, "not a unit quaternion"),
])
def test_garbage_odometry_is_refused(kwargs, words):
    with pytest.raises(InputError) as exc:
        odometry_from_msg(odom(**kwargs))
    assert words in str(exc.value)


def test_odometry_missing_parts():
    with pytest.raises(InputError, match="lacks"):
        odometry_from_msg(NS(header=NS()))
    m = odom()
    m.header.stamp = NS(sec=float("nan"), nanosec=0)
    with pytest.raises(InputError, match="stamp"):
        odometry_from_msg(m)


def test_goal():
    g = goal_from_pose(goal((1, 2, 3), frame="map"))
    np.testing.assert_array_equal(g.position_m, [1, 2, 3])
    assert g.frame_id == "map"
    with pytest.raises(InputError, match="NaN"):
        goal_from_pose(goal((1, np.nan, 3)))


def test_stamps():
    assert stamp_to_s(NS(sec=3, nanosec=500_000_000)) == 3.5
    assert stamp_to_s(NS(secs=3, nsecs=250_000_000)) == 3.25
    assert stamp_to_s(NS(to_sec=lambda: 7.0)) == 7.0
    assert stamp_to_s(2.5) == 2.5
    for bad in (None, object(), float("inf")):
        with pytest.raises(InputError):
            stamp_to_s(bad)


def test_quaternion_matrix_is_a_rotation():
    q = np.array([0.1, -0.3, 0.5, 0.8])
    q /= np.linalg.norm(q)
    R = quaternion_to_matrix(*q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_sensor_mount():
    pts = np.array([[1.0, 0.0], [0.0, 2.0]])
    assert SensorMount().to_body(pts) is pts
    out = SensorMount(0.2, -0.1, math.pi / 2).to_body(pts)
    np.testing.assert_allclose(out, [[0.2, 0.9], [-1.8, -0.1]], atol=1e-12)


# --- what a tick publishes ----------------------------------------------------------------------------


class _Msg:
    """A message stand-in whose fields spring up on first use, like nested ROS messages."""

    def __init__(self, **fields):
        self.__dict__.update(fields)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        value = [] if name in ("poses", "status") else _Msg()
        setattr(self, name, value)
        return value


class _Pub:
    def __init__(self, sent):
        self.sent = sent

    def publish(self, msg):
        self.sent.append(msg)


def test_publish_tick_fills_command_path_and_diagnostics_in_order():
    from pcmpc.ros.loop import Diagnostic, TickResult
    from pcmpc.ros.messages import OutputTypes, publish_tick, zero_command

    res = TickResult(
        command_mps=np.array([0.5, -0.25, 0.0]), velocity_world_mps=np.zeros(3), velocity_body_mps=np.zeros(3),
        command_frame_id="odom", hover=False, reason="", status="optimal",
        path_m=np.array([[1.0, 2.0, 0.5], [1.1, 2.0, 0.5]]), path_frame_id="odom", path_yaw_rad=math.pi / 2,
        diagnostic=Diagnostic(1, "pcmpc: backup controller", "recovery", {"status": "recovery"}))
    types = OutputTypes(_Msg, _Msg, _Msg, _Msg, _Msg, _Msg, level=lambda level: bytes([level]))
    sent = []
    publish_tick(res, "STAMP", types, "/pcmpc", _Pub(sent), _Pub(sent), _Pub(sent))
    cmd, path, diag = sent
    assert (cmd.twist.linear.x, cmd.twist.linear.y, cmd.twist.linear.z) == (0.5, -0.25, 0.0)
    assert cmd.header.stamp == "STAMP" and cmd.header.frame_id == "odom"
    assert path.header.frame_id == "odom" and len(path.poses) == 2
    p = path.poses[1].pose
    assert (p.position.x, p.position.y, p.position.z) == (1.1, 2.0, 0.5)
    # yaw pi/2 about z: (0, 0, sin(pi/4), cos(pi/4))
    np.testing.assert_allclose([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w],
                               [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-15)
    (status,) = diag.status
    assert status.level == b"\x01" and status.hardware_id == "/pcmpc" and status.message == "recovery"
    assert [(kv.key, kv.value) for kv in status.values] == [("status", "recovery")]
    zero = zero_command(types, "LATER")
    assert zero.header.stamp == "LATER"
