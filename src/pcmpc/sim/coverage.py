"""The space a 2D sensor truly observed, and the test whether points lie in it.

Used by the runner as ground truth for the unseen-space check (independent of any
perception code under test). One scan observes the star-shaped region, around the
sensor's world pose (x, y, yaw) at the scan time,

    { q : bearing b(q) in [angle_min, angle_max] (any bearing for a full circle) and
          |q - sensor| <= R[j(b)] },

with ``j(b)`` the beam nearest in bearing and ``R[j]`` the beam's *true* (noise-free)
range, or the maximum range when the beam has no return (nothing within range: the whole
beam was seen free). The region between two beams is attributed to the nearer beam (an
obstacle thinner than the beam spacing can hide there: this is a model of what a sensor
sees, not a proof of free space). Noise and dropouts do not change the region. A
:class:`CoverageMemory` holds the scans of the last ``memory_s`` seconds (always at least
the latest one) and discs known to be free (the vehicle's own body); a point is observed
when it lies in any of the regions or discs. All world frame, metres, radians, seconds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["ObservedScan", "CoverageMemory", "points_observed"]

_TWO_PI = 2.0 * math.pi
# Bearings this close below angle_min count as angle_min (atan2 rounding at the FOV edge).
_EDGE_SLACK_RAD = 1e-9


@dataclass(frozen=True, eq=False)
class ObservedScan:
    """One scan's observed region (module docstring).

    time_s: measurement time. sensor_pose: (x, y, yaw) world frame. angle_min_rad,
    angle_increment_rad, num_beams, full_circle: the beam layout (sensor frame).
    reach_m: (num_beams,) true range per beam, max range where there was no return."""

    time_s: float
    sensor_pose: tuple[float, float, float]
    angle_min_rad: float
    angle_increment_rad: float
    num_beams: int
    full_circle: bool
    reach_m: np.ndarray

    @classmethod
    def from_truth(cls, time_s, sensor_pose, lidar_config, true_ranges_m) -> "ObservedScan":
        """From a LidarConfig and the beams' true ranges (inf: no return within max range)."""
        r = np.asarray(true_ranges_m, dtype=float)
        reach = np.where(np.isfinite(r), r, lidar_config.max_range_m)
        return cls(float(time_s), tuple(float(v) for v in sensor_pose), lidar_config.angle_min_rad,
                   lidar_config.angle_increment_rad, lidar_config.num_beams, lidar_config.full_circle,
                   np.ascontiguousarray(reach))


@numba.njit(cache=True)
def _observed(qx, qy, poses, amin, inc, nbeams, full, offsets, reach, discs, out):
    two_pi = 2.0 * math.pi
    for i in range(qx.size):
        ok = False
        for d in range(discs.shape[0]):
            dx = qx[i] - discs[d, 0]
            dy = qy[i] - discs[d, 1]
            if dx * dx + dy * dy <= discs[d, 2] * discs[d, 2]:
                ok = True
                break
        s = 0
        while not ok and s < poses.shape[0]:
            dx = qx[i] - poses[s, 0]
            dy = qy[i] - poses[s, 1]
            r = math.sqrt(dx * dx + dy * dy)
            if r == 0.0:
                ok = True
                break
            b = math.atan2(dy, dx) - poses[s, 2] - amin[s]
            b = b - two_pi * math.floor(b / two_pi)  # [0, 2π)
            n = nbeams[s]
            if full[s]:
                j = int(math.floor(b / inc[s] + 0.5)) % n
            else:
                if b > two_pi - _EDGE_SLACK_RAD:
                    b = 0.0
                span = inc[s] * (n - 1)
                if b > span + _EDGE_SLACK_RAD:
                    s += 1
                    continue
                j = min(int(math.floor(b / inc[s] + 0.5)), n - 1)
            if r <= reach[offsets[s] + j]:
                ok = True
            s += 1
        out[i] = ok


def points_observed(points_xy: np.ndarray, scans, discs_xyr: np.ndarray | None = None) -> np.ndarray:
    """Which points (Q, 2) lie in the union of the scans' observed regions and the discs
    (D, 3) [x, y, r]; (Q,) bool."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    scans = list(scans)
    out = np.zeros(pts.shape[0], dtype=np.bool_)
    discs = np.zeros((0, 3)) if discs_xyr is None else np.ascontiguousarray(np.asarray(discs_xyr, float).reshape(-1, 3))
    if pts.shape[0] == 0:
        return out
    poses = np.array([s.sensor_pose for s in scans], dtype=float).reshape(-1, 3)
    amin = np.array([s.angle_min_rad for s in scans], dtype=float)
    inc = np.array([s.angle_increment_rad for s in scans], dtype=float)
    nb = np.array([s.num_beams for s in scans], dtype=np.int64)
    full = np.array([s.full_circle for s in scans], dtype=np.bool_)
    offsets = np.concatenate(([0], np.cumsum(nb))).astype(np.int64)
    reach = np.concatenate([s.reach_m for s in scans]) if scans else np.zeros(0)
    _observed(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), poses, amin, inc, nb, full,
              offsets, np.ascontiguousarray(reach), discs, out)
    return out


class CoverageMemory:
    """The scans of the last ``memory_s`` seconds (>= 0; the latest scan always counts)."""

    def __init__(self, memory_s: float) -> None:
        m = float(memory_s)
        if not (math.isfinite(m) and m >= 0):
            raise ValueError(f"memory_s must be finite and >= 0, got {memory_s!r}")
        self.memory_s = m
        self._scans: deque[ObservedScan] = deque()

    def add(self, scan: ObservedScan) -> None:
        self._scans.append(scan)

    def scans(self, now_s: float) -> list[ObservedScan]:
        """The scans that count at ``now_s`` (older ones are forgotten)."""
        while len(self._scans) > 1 and self._scans[0].time_s < now_s - self.memory_s - 1e-9:
            self._scans.popleft()
        return list(self._scans)

    def observed(self, points_xy: np.ndarray, now_s: float, discs_xyr: np.ndarray | None = None) -> np.ndarray:
        """(Q,) bool: which points are in the observed space at ``now_s``."""
        return points_observed(points_xy, self.scans(now_s), discs_xyr)
