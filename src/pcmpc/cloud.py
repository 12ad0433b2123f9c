"""Point clouds at the API boundary: laser scans to 2D points, validation of N x 2 clouds.

All points are in the local frame of the sensor / vehicle: x forward, y left, metres,
origin at the vehicle (the lidar is assumed at the vehicle's centre in the plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["LaserScan", "scan_to_points", "as_cloud"]


@dataclass(frozen=True)
class LaserScan:
    """One lidar revolution, in the sensor_msgs/LaserScan convention.

    ranges_m: shape (B,), metres; beam i points at angle_min_rad + i * angle_increment_rad
    (radians, counter-clockwise from x). A beam is a return only if it is finite and in
    [range_min_m, range_max_m]; inf / NaN / out-of-range mean "no return" and are dropped.
    """

    ranges_m: np.ndarray
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float = 0.0
    range_max_m: float = math.inf

    def __post_init__(self) -> None:
        try:
            ranges = np.asarray(self.ranges_m, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"scan.ranges_m must be numbers, got {type(self.ranges_m).__name__}") from None
        if ranges.ndim != 1:
            raise ValueError(f"scan.ranges_m must be 1-D, got shape {ranges.shape}")
        ranges = ranges.copy()
        ranges.setflags(write=False)
        object.__setattr__(self, "ranges_m", ranges)
        for name in ("angle_min_rad", "angle_increment_rad", "range_min_m"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"scan.{name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"scan.{name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        if self.angle_increment_rad <= 0.0:
            raise ValueError(f"scan.angle_increment_rad must be > 0, got {self.angle_increment_rad!r}")
        try:
            rmax = float(self.range_max_m)
        except (TypeError, ValueError):
            raise ValueError(f"scan.range_max_m must be a number, got {self.range_max_m!r}") from None
        if math.isnan(rmax):
            raise ValueError("scan.range_max_m must not be NaN")
        object.__setattr__(self, "range_max_m", rmax)
        if self.range_min_m < 0.0:
            raise ValueError(f"scan.range_min_m must be >= 0, got {self.range_min_m!r}")
        if rmax < self.range_min_m:
            raise ValueError(f"scan.range_max_m ({rmax}) must be >= scan.range_min_m ({self.range_min_m})")

    @property
    def angles_rad(self) -> np.ndarray:
        """Beam angles, shape (B,), radians."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.ranges_m.size)

    def valid_mask(self) -> np.ndarray:
        """Which beams are returns, shape (B,), bool."""
        r = self.ranges_m
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min_m) & (r <= self.range_max_m)

    def to_points(self) -> np.ndarray:
        """The returns as local 2D points, shape (P, 2), metres, P <= B."""
        return scan_to_points(self)


def scan_to_points(scan: LaserScan) -> np.ndarray:
    """Convert a scan to local 2D points, dropping NaN, inf and out-of-range beams.

    Returns shape (P, 2), float64, metres, C-contiguous.
    """
    mask = scan.valid_mask()
    r = scan.ranges_m[mask]
    a = scan.angles_rad[mask]
    return np.ascontiguousarray(np.column_stack((r * np.cos(a), r * np.sin(a))))


def as_cloud(points: Any, name: str = "cloud") -> np.ndarray:
    """Validate a cloud at the API boundary: shape (P, 2) (or (P, 3), z dropped), finite.

    An empty cloud (P = 0) is valid: no obstacles. Returns float64, C-contiguous (P, 2).
    Raises ValueError naming ``name`` for wrong shape, dtype or non-finite values.
    """
    if isinstance(points, LaserScan):
        return scan_to_points(points)
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of points of shape (P, 2), got {type(points).__name__}") from None
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (P, 2) or (P, 3), got shape {arr.shape}")
    arr = arr[:, :2]
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1)))
        raise ValueError(f"{name} has {bad} point(s) with NaN or inf coordinates; drop them first")
    return np.ascontiguousarray(arr, dtype=float)
