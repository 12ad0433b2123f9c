"""Short-term memory of obstacle points: what was observed in the last ``memory_s``
seconds, stored in the odometry frame and returned in the current body frame, so that
obstacles that left the field of view stay constraints.

Bounded size. New points that lie closer than ``point_spacing_m`` to a stored point only
refresh that point's stamp; the others are thinned with pcmpc.cloud.reduce_cloud (range
cull and spacing net) and stored. Stored points are therefore mutually >= spacing apart
(their number is bounded by the area they cover, not by the scan rate), and a stored
point is never dropped by a later thinning, only by expiry, so covering radii do not add
up over scans. Guarantee: every point observed (not masked as moving, within
``max_range_m`` of the vehicle) in the last memory_s seconds lies within point_spacing_m
of a stored point whose stamp is at least its own, up to the odometry's drift between
the two stamps. The OCP thus keeps d from the memory's points => d - point_spacing_m from
every remembered observation (the same argument as CloudConfig.reduction_spacing_m).

Aging at rest. A point ages only while the body moves (faster than
``still_speed_mps`` or ``still_yaw_rate_radps`` between two measurements): memory_s counts
time in motion. At rest odometry does not drift and static obstacles stay where they were;
a vehicle that waited in front of an obstacle outside a narrow field of view for longer
than memory_s forgot it and then slid into it along the edge of the view (a collision with
the 87° camera, docs/results_real_world.md section 10). Moving obstacles are tracked, not
remembered, so nothing that walks away is kept by this.

Source tags. Each stored point keeps the id of the track whose cluster it came from (-1
when none). A walker is not yet known to move for its first few scans (the tracker needs
hits to estimate a velocity), so its first points are remembered like a wall's; once its
track is flagged moving, ``forget_sources`` drops them. Without that, a crowd leaves trails
of ghost obstacles for memory_s seconds where the people were, and the vehicle brakes
for them while the people themselves walk into it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ..cloud import reduce_cloud
from ..hashgrid import covered_by, refresh
from ._validate import points_2d, positive_float, stamp
from .config import MemoryConfig
from .types import Pose2D

__all__ = ["PointMemory", "MemoryUpdate"]


@nb.njit(cache=True, nogil=True)
def _not_from(tags, ids, keep):  # pragma: no cover - compiled
    """keep[i] = tags[i] not in ids (ids sorted ascending); returns the count dropped.
    O(M log K), no allocation (np.isin sorts both arrays per call)."""
    n = 0
    for i in range(tags.shape[0]):
        k = np.searchsorted(ids, tags[i])
        hit = k < ids.shape[0] and ids[k] == tags[i]
        keep[i] = not hit
        n += hit
    return n


@dataclass(frozen=True)
class MemoryUpdate:
    """What one ``PointMemory.add`` did.

    reset: the stamp jumped backwards (by more than the tolerance) and the memory was
    cleared first. added: new points stored. refreshed: stored points whose stamp a new
    point renewed. expired: points dropped as older than memory_s. size: points stored after.
    """

    reset: bool
    added: int
    refreshed: int
    expired: int
    size: int


class PointMemory:
    """Obstacle points of the last ``config.memory_s`` seconds (odometry frame, stamped)."""

    def __init__(self, config: MemoryConfig | None = None, *, time_jump_tolerance_s: float = 0.05):
        self.config = MemoryConfig() if config is None else config
        if not isinstance(self.config, MemoryConfig):
            raise ValueError(f"config must be a MemoryConfig, got {type(config).__name__}")
        self.time_jump_tolerance_s = positive_float("time_jump_tolerance_s", time_jump_tolerance_s, allow_zero=True)
        self.reset()

    def reset(self) -> None:
        """Forget every point."""
        self._points_odom = np.zeros((0, 2))
        self._stamps = np.zeros(0)
        self._ages = np.zeros(0)  # the motion clock when each point was last observed (s)
        self._tags = np.zeros(0, dtype=np.int64)
        self._last_stamp = -math.inf
        self._clock = 0.0  # seconds in motion since the reset (module docstring)
        self._last_pose: Pose2D | None = None

    def __len__(self) -> int:
        return int(self._stamps.size)

    @property
    def points_odom_m(self) -> np.ndarray:
        """Stored points in the odometry frame, (M, 2), metres (a copy)."""
        return self._points_odom.copy()

    @property
    def stamps_s(self) -> np.ndarray:
        """Stamp of each stored point (its newest observation), (M,), seconds (a copy)."""
        return self._stamps.copy()

    @property
    def source_tags(self) -> np.ndarray:
        """Source track id of each stored point (-1: none), (M,), int64 (a copy)."""
        return self._tags.copy()

    def recent(self, now_s: float) -> np.ndarray:
        """Stored points at most memory_s old at ``now_s``, (M', 2), odometry frame (hot
        path: no validation; a new array, the store itself is not changed)."""
        return self._points_odom[self._ages >= self._clock_at(now_s) - self.config.memory_s]

    def _clock_at(self, now_s: float) -> float:
        """The motion clock at now_s: the time since the last measurement counts as motion
        (the pose then is not known here)."""
        return self._clock + max(0.0, now_s - self._last_stamp) if math.isfinite(self._last_stamp) else self._clock

    def forget_sources(self, track_ids: Any) -> int:
        """Drop every stored point that came from one of ``track_ids`` (tracks now known to
        move); returns how many were dropped. Called at every scan with the moving tracks:
        a track whose moving flag flickers stores points while it is not flagged."""
        ids = np.unique(np.asarray(track_ids, dtype=np.int64).reshape(-1))
        ids = ids[ids >= 0]  # -1 tags points of no track: never forgotten as a source
        if ids.size == 0 or self._tags.size == 0:
            return 0
        keep = np.empty(self._tags.size, dtype=np.bool_)
        n = _not_from(self._tags, ids, keep)
        if n:
            self._keep(keep)
        return n

    def _keep(self, mask: np.ndarray) -> None:
        self._points_odom = self._points_odom[mask]
        self._stamps = self._stamps[mask]
        self._ages = self._ages[mask]
        self._tags = self._tags[mask]

    @property
    def last_stamp_s(self) -> float:
        """The newest stamp seen (-inf after a reset)."""
        return self._last_stamp

    def add(self, points_body: Any, odom_pose: Pose2D, stamp_s: float, moving_mask: Any = None,
            source_tags: Any = None) -> MemoryUpdate:
        """Remember the obstacle points (P, 2) of the body frame observed at ``stamp_s``
        from body pose ``odom_pose`` (T_odom_body). ``moving_mask`` (P,) bool marks points
        of moving clusters, which are not remembered (they would smear a walker's path).
        ``source_tags`` (P,) int: the track id each point's cluster belongs to (-1: none;
        default all -1), for ``forget_sources``."""
        pts = points_2d("points_body", points_body)
        if not isinstance(odom_pose, Pose2D):
            raise ValueError(f"odom_pose must be a Pose2D, got {type(odom_pose).__name__}")
        t = stamp("stamp_s", stamp_s)
        tags = None
        if source_tags is not None:
            tags = np.asarray(source_tags)
            if tags.shape != (pts.shape[0],) or not np.issubdtype(tags.dtype, np.integer):
                raise ValueError(f"source_tags must be an integer array of shape ({pts.shape[0]},), "
                                 f"got dtype {tags.dtype} shape {tags.shape}")
            tags = tags.astype(np.int64)
        if moving_mask is not None:
            mm = np.asarray(moving_mask)
            if mm.dtype != np.bool_ or mm.shape != (pts.shape[0],):
                raise ValueError(f"moving_mask must be a bool array of shape ({pts.shape[0]},), "
                                 f"got dtype {mm.dtype} shape {mm.shape}")
            pts = pts[~mm]
            tags = None if tags is None else tags[~mm]
        return self.add_trusted(pts, odom_pose, t, tags)

    def add_trusted(self, pts: np.ndarray, odom_pose: Pose2D, t: float, tags: np.ndarray | None = None) -> MemoryUpdate:
        """``add`` for validated input without moving points (hot path); tags (P,) int64 or None."""
        jumped = t < self._last_stamp - self.time_jump_tolerance_s
        if jumped:
            self.reset()
        t = max(t, self._last_stamp)  # a small reordering counts as simultaneous
        self._advance(odom_pose, t)
        self._last_stamp = t
        expired = self._expire(t)
        cfg = self.config
        inside = (pts[:, 0] ** 2 + pts[:, 1] ** 2) <= cfg.max_range_m * cfg.max_range_m
        near = pts[inside]
        tags = np.full(near.shape[0], -1, dtype=np.int64) if tags is None else tags[inside]
        new_odom = odom_pose.apply(near)
        refreshed = 0
        if cfg.point_spacing_m > 0.0 and self._stamps.size and near.shape[0]:
            # A refreshed point keeps its first source: its earlier observation was real.
            cov = covered_by(self._points_odom, new_odom, cfg.point_spacing_m)
            refreshed, free = refresh(cov, self._stamps, t)
            refresh(cov, self._ages, self._clock)
            near, new_odom, tags = near[free], new_odom[free], tags[free]
        if near.shape[0] == 0:
            return MemoryUpdate(bool(jumped), 0, int(refreshed), expired, len(self))
        # The net over the body-frame points; kept points are taken from new_odom by
        # index (the same rigid transform, applied once).
        _, _, idx = reduce_cloud(near, cfg.max_range_m, cfg.point_spacing_m, return_index=True)
        self._points_odom = np.concatenate((self._points_odom, new_odom[idx]))
        self._stamps = np.concatenate((self._stamps, np.full(idx.size, t)))
        self._ages = np.concatenate((self._ages, np.full(idx.size, self._clock)))
        self._tags = np.concatenate((self._tags, tags[idx]))
        return MemoryUpdate(bool(jumped), int(idx.size), int(refreshed), expired, len(self))

    def _advance(self, pose: Pose2D, t: float) -> None:
        """Run the motion clock over the interval since the last measurement: by its
        length if the body moved faster than the still thresholds, else not at all."""
        last = self._last_pose
        self._last_pose = pose
        if last is None or not math.isfinite(self._last_stamp):
            return
        dt = t - self._last_stamp
        if dt <= 0.0:
            return
        cfg = self.config
        dist = math.hypot(pose.x_m - last.x_m, pose.y_m - last.y_m)
        turn = abs(math.remainder(pose.yaw_rad - last.yaw_rad, math.tau))
        if dist >= cfg.still_speed_mps * dt or turn >= cfg.still_yaw_rate_radps * dt:
            self._clock += dt

    def _expire(self, now: float) -> int:
        alive = self._ages >= self._clock - self.config.memory_s
        dropped = int(alive.size - np.count_nonzero(alive))
        if dropped:
            self._keep(alive)
        return dropped

    def points(self, pose_now: Pose2D, stamp_s: float | None = None) -> np.ndarray:
        """The remembered points in the current body frame (body at ``pose_now``,
        T_odom_body), (M, 2), metres. With ``stamp_s``, points older than memory_s at
        that time are left out (the store itself only expires on ``add``)."""
        if not isinstance(pose_now, Pose2D):
            raise ValueError(f"pose_now must be a Pose2D, got {type(pose_now).__name__}")
        pts = self._points_odom
        if stamp_s is not None:
            keep = self._ages >= self._clock_at(stamp("stamp_s", stamp_s)) - self.config.memory_s
            pts = pts[keep]
        return pose_now.inverse().apply(pts)
