"""Scan conversion and cloud validation at the API boundary."""

import math

import numpy as np
import pytest

from pcmpc.cloud import LaserScan, as_cloud, scan_to_points


def test_scan_drops_nan_inf_negative_and_out_of_range():
    ranges = [1.0, math.nan, math.inf, -1.0, 0.05, 2.0, 30.0, 3.0]
    scan = LaserScan(ranges, angle_min_rad=0.0, angle_increment_rad=math.pi / 4, range_min_m=0.1, range_max_m=25.0)
    pts = scan_to_points(scan)
    # Kept: beam 0 (1 m at 0), beam 5 (2 m at 225 deg), beam 7 (3 m at 315 deg).
    expected = np.array(
        [
            [1.0, 0.0],
            [2.0 * math.cos(5 * math.pi / 4), 2.0 * math.sin(5 * math.pi / 4)],
            [3.0 * math.cos(7 * math.pi / 4), 3.0 * math.sin(7 * math.pi / 4)],
        ]
    )
    np.testing.assert_allclose(pts, expected, atol=1e-12)
    assert scan.valid_mask().tolist() == [True, False, False, False, False, True, False, True]


def test_empty_scan_gives_empty_cloud():
    scan = LaserScan([], angle_min_rad=-math.pi, angle_increment_rad=0.1)
    assert scan_to_points(scan).shape == (0, 2)
    assert as_cloud([]).shape == (0, 2)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(ranges_m=[1.0], angle_min_rad=0.0, angle_increment_rad=0.0), "angle_increment_rad"),
        (dict(ranges_m=[1.0], angle_min_rad=0.0, angle_increment_rad=-0.1), "angle_increment_rad"),
        (dict(ranges_m=[1.0], angle_min_rad=math.nan, angle_increment_rad=0.1), "angle_min_rad"),
        (dict(ranges_m=[[1.0, 2.0]], angle_min_rad=0.0, angle_increment_rad=0.1), "1-D"),
        (dict(ranges_m=[1.0], angle_min_rad=0.0, angle_increment_rad=0.1, range_min_m=2.0, range_max_m=1.0), "range_max_m"),
        (dict(ranges_m=["a"], angle_min_rad=0.0, angle_increment_rad=0.1), "ranges_m"),
    ],
)
def test_bad_scans_are_refused_by_name(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        LaserScan(**kwargs)


@pytest.mark.parametrize(
    "cloud, needle",
    [
        (np.array([[0.0, np.nan]]), "NaN or inf"),
        (np.array([[np.inf, 0.0], [1.0, 1.0]]), "1 point"),
        (np.zeros((3, 4)), "shape"),
        (np.zeros(5), "shape"),
        ("abc", "cloud"),
    ],
)
def test_bad_clouds_are_refused(cloud, needle):
    with pytest.raises(ValueError, match=needle):
        as_cloud(cloud)


def test_3d_cloud_is_projected():
    pts = as_cloud([[1.0, 2.0, 5.0], [3.0, 4.0, -1.0]])
    np.testing.assert_array_equal(pts, [[1.0, 2.0], [3.0, 4.0]])
