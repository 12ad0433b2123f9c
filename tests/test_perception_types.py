"""Frames, field of view, measurements and the perception config: algebra of poses,
validation at the boundary (ValueError naming the field), YAML round trip."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmpc.cloud import LaserScan
from pcmpc.perception import (
    FieldOfView,
    Measurement,
    Odometry,
    PerceptionConfig,
    Pose2D,
    UnknownSpace,
    load_perception_config,
    save_perception_config,
)

coord = st.floats(-50, 50)
angle = st.floats(-10, 10)


@settings(max_examples=100, deadline=None)
@given(a=st.tuples(coord, coord, angle), b=st.tuples(coord, coord, angle), seed=st.integers(0, 2**32 - 1))
def test_pose_compose_inverse_transform(a, b, seed):
    A, B = Pose2D(*a), Pose2D(*b)
    pts = np.random.default_rng(seed).uniform(-20, 20, (7, 2))
    # matrix form of T(p) = R p + t, an independent reference
    R = np.array([[math.cos(a[2]), -math.sin(a[2])], [math.sin(a[2]), math.cos(a[2])]])
    np.testing.assert_allclose(A.transform(pts), pts @ R.T + [a[0], a[1]], atol=1e-11)
    np.testing.assert_allclose(A.compose(B).transform(pts), A.transform(B.transform(pts)), atol=1e-10)
    np.testing.assert_allclose(A.inverse().transform(A.transform(pts)), pts, atol=1e-10)
    ident = A.compose(A.inverse())
    assert abs(ident.x_m) < 1e-10 and abs(ident.y_m) < 1e-10 and abs(math.sin(ident.yaw_rad)) < 1e-12
    assert -math.pi <= A.compose(B).yaw_rad < math.pi


@pytest.mark.parametrize("kwargs, needle", [
    (dict(x_m=math.nan), "pose.x_m"),
    (dict(yaw_rad=math.inf), "pose.yaw_rad"),
    (dict(y_m="1"), "pose.y_m"),
])
def test_pose_validation(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        Pose2D(**kwargs)


def test_pose_transform_shape_validated():
    with pytest.raises(ValueError, match="points"):
        Pose2D().transform(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="NaN or inf"):
        Pose2D().transform([[0.0, math.nan]])


@pytest.mark.parametrize("kwargs, needle", [
    (dict(angle_min_rad=1.0, angle_max_rad=0.5), "angle_max_rad"),
    (dict(angle_min_rad=0.0, angle_max_rad=7.0), "2 pi"),
    (dict(range_min_m=-0.1), "range_min_m"),
    (dict(range_min_m=2.0, range_max_m=1.0), "range_max_m"),
    (dict(range_max_m=math.inf), "range_max_m"),
    (dict(angle_min_rad=math.nan), "angle_min_rad"),
])
def test_field_of_view_validation(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        FieldOfView(**kwargs)


def test_field_of_view_from_scan_and_bearings():
    # 360 beams 1 deg apart: each beam's sector of one increment makes the full circle
    scan = LaserScan(np.ones(360), -math.pi, math.pi / 180, 0.1, 12.0)
    fov = FieldOfView.from_scan(scan)
    assert fov.is_full_circle and fov.range_max_m == 12.0 and fov.range_min_m == 0.1
    # 270 deg / 1081 beams (Hokuyo UST-10LX-like): not the full circle
    scan = LaserScan(np.ones(1081), -3 * math.pi / 4, 1.5 * math.pi / 1080, 0.02, 30.0)
    fov = FieldOfView.from_scan(scan)
    assert not fov.is_full_circle
    assert fov.span_rad == pytest.approx(1.5 * math.pi + 1.5 * math.pi / 1080)
    assert fov.contains_bearing([0.0, math.pi, 2 * math.pi, 0.75 * math.pi]).tolist() == [True, False, True, True]
    assert FieldOfView.full_circle(5.0).contains_bearing([3.0, -3.0]).all()
    with pytest.raises(ValueError, match="range_max_m must be finite"):
        FieldOfView.from_scan(LaserScan([1.0], 0.0, 0.1))


def test_measurement_and_odometry_validation():
    scan = LaserScan(np.ones(10), 0.0, 0.1, 0.0, 5.0)
    m = Measurement(1.5, scan, sensor_pose=Pose2D(0.2, 0.0, 0.0))
    assert m.fov == FieldOfView.from_scan(scan)
    np.testing.assert_allclose(m.points_body()[0], [1.2, 0.0])
    with pytest.raises(ValueError, match="measurement.stamp_s"):
        Measurement(math.nan, scan)
    with pytest.raises(ValueError, match="measurement.fov"):
        Measurement(0.0, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="measurement.data"):
        Measurement(0.0, np.zeros((3, 5)), FieldOfView())
    with pytest.raises(ValueError, match="odometry.stamp_s"):
        Odometry(math.inf)
    with pytest.raises(ValueError, match="odometry.velocity_mps"):
        Odometry(0.0, Pose2D(), (1.0, 2.0, 3.0))
    odo = Odometry(0.0, [1.0, 2.0, 0.5], (0.1, 0.2), 0.3)
    assert odo.pose == Pose2D(1.0, 2.0, 0.5)


def test_unknown_space_policy_resolves_by_field_of_view():
    assert UnknownSpace.AUTO.resolve(FieldOfView.full_circle()) is UnknownSpace.FREE
    assert UnknownSpace.AUTO.resolve(FieldOfView(-2.0, 2.0)) is UnknownSpace.AVOID
    assert UnknownSpace.FREE.resolve(FieldOfView(-2.0, 2.0)) is UnknownSpace.FREE
    assert PerceptionConfig().unknown_space.unknown is UnknownSpace.AUTO
    assert PerceptionConfig().memory.memory_s == 3.0


def test_perception_config_yaml_round_trip(tmp_path):
    cfg = PerceptionConfig.from_dict({"tracker": {"k_sigma": 3.0}, "unknown_space": {"unknown": "avoid"}})
    assert cfg.tracker.k_sigma == 3.0 and cfg.unknown_space.unknown is UnknownSpace.AVOID
    path = tmp_path / "perception.yaml"
    save_perception_config(cfg, path)
    assert load_perception_config(path) == cfg
    assert PerceptionConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("data, needle", [
    ({"tracker": {"k_sigma": -1.0}}, "tracker.k_sigma"),
    ({"tracker": {"confirm_hits": 0}}, "tracker.confirm_hits"),
    ({"tracker": {"confirm_hits": 2.5}}, "tracker.confirm_hits"),
    ({"memory": {"memory_s": math.nan}}, "memory.memory_s"),
    ({"unknown_space": {"unknown": "maybe"}}, "unknown_space.unknown"),
    ({"clusters": {"cluster_gap_m": 0.0}}, "clusters.cluster_gap_m"),
    ({"tracker": {"bogus": 1}}, "bogus"),
    ({"bogus": 1}, "bogus"),
    ({"tracker": 3}, "perception.tracker"),
])
def test_perception_config_refuses_bad_values_by_name(data, needle):
    with pytest.raises(ValueError, match=needle):
        PerceptionConfig.from_dict(data)


def test_load_perception_config_names_the_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("tracker: {k_sigma: 0}\n")
    with pytest.raises(ValueError, match="bad.yaml.*tracker.k_sigma"):
        load_perception_config(p)
