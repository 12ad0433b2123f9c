"""The perception pipeline the controller runs each step: one stamped measurement and the
body pose it was taken from in, what the OCP constrains at the command time out.

Per measurement (``update``):
  1. the returns in the body frame are segmented into clusters (``clusters``);
  2. the clusters are tracked in the odometry frame (``tracker``); the points of clusters
     whose track is confirmed *moving* are taken out of the static cloud;
  3. the other points go into the short-term memory (``memory``, odometry frame);
  4. the observed region of the measurement goes into the region memory (``observed``)
     when unknown space is to be avoided.

Per command (``scene``), in the body frame at the command time:
  * static points: the remembered points (the current measurement's included), already
    thinned by the memory's spacing net (``Scene.point_spacing_m``: the OCP adds it to
    its distance so that d_s holds against every original point);
  * moving obstacles: each moving track's predicted centroid at every horizon step's
    time, with distance d_s + its extent + its position uncertainty at that time;
  * unknown space: boundary points of the union of the regions observed within memory_s
    (closed around the vehicle's own disc), kept at ``unknown_space.clearance_m``;
  * ``observed(points)``: the side-aware test the controller checks its prediction with
    (a prediction that jumped across the boundary keeps its distance from the boundary
    points but is outside).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .clusters import segment_trusted
from .config import PerceptionConfig, UnknownSpace
from .memory import PointMemory
from .observed import ObservedMemory, ObservedRegion
from .tracker import Tracker
from .types import Measurement, Pose2D

__all__ = ["Perception", "Scene", "TrackedObstacle"]


@dataclass(frozen=True)
class TrackedObstacle:
    """A tracked obstacle as the controller used it, local (body) frame at the command time.

    track_id: stable across steps while the track lives. position_m (2,), velocity_mps
    (2,): centroid and velocity (m, m/s). radius_m: the cluster's extent (m). moving:
    whether it is constrained as a moving obstacle (else its points stay static).
    predicted_positions_m (N+1, 2): predicted centroid at each step's time (row j: now +
    j T_s); predicted_radius_m (N+1,): extent plus position uncertainty at that time (m).
    """

    track_id: int
    position_m: np.ndarray
    velocity_mps: np.ndarray
    radius_m: float
    moving: bool
    predicted_positions_m: np.ndarray
    predicted_radius_m: np.ndarray


@dataclass(frozen=True)
class Scene:
    """What the OCP constrains, body frame at the command time.

    static_m (P, 2) m: obstacle points (current and remembered, moving clusters out).
    point_spacing_m: spacing of the net that thinned them (every original static point is
    within it of a kept one). moving_m (N+1, K, 2), moving_distance_m (N+1, K): moving
    obstacles per horizon step (Problem.build's arguments). unknown_m (A, 2) and
    unknown_distance_m: unknown-space boundary points and their clearance (A = 0 when
    unknown space counts as free). tracks: TrackedObstacle per track (moving or not).
    avoid_unknown: whether unknown space is avoided at all.
    """

    static_m: np.ndarray
    point_spacing_m: float
    moving_m: np.ndarray
    moving_distance_m: np.ndarray
    unknown_m: np.ndarray
    unknown_distance_m: float
    tracks: tuple
    avoid_unknown: bool
    observed: Callable[[np.ndarray], np.ndarray]


class Perception:
    """Tracks, memories and the unknown-space policy of one vehicle (one per controller).

    safety_distance_m: d_s. horizon_steps, sample_time_s: the OCP's step times
    (t_now + j T_s, j = 0..N) the moving obstacles are predicted at.
    """

    def __init__(self, config: PerceptionConfig, safety_distance_m: float, horizon_steps: int, sample_time_s: float):
        if not isinstance(config, PerceptionConfig):
            raise ValueError(f"config must be a PerceptionConfig, got {type(config).__name__}")
        self.config = config
        self.safety_distance_m = float(safety_distance_m)
        self.horizon_steps = int(horizon_steps)
        self.sample_time_s = float(sample_time_s)
        tol = config.time_jump_tolerance_s
        self._tracker = Tracker(config.tracker, min_cluster_points=config.clusters.min_points, time_jump_tolerance_s=tol)
        self._memory = PointMemory(config.memory, time_jump_tolerance_s=tol)
        self._regions = ObservedMemory(config.memory, config.unknown_space, time_jump_tolerance_s=tol)
        self._avoid = False
        self._last_stamp = -math.inf

    def reset(self) -> None:
        """Forget tracks, points and regions (a pause, a time jump backwards)."""
        self._tracker.reset()
        self._memory.reset()
        self._regions.reset()
        self._avoid = False
        self._last_stamp = -math.inf

    @property
    def avoid_unknown(self) -> bool:
        """Whether the last measurement's field of view makes unknown space avoided."""
        return self._avoid

    def update(self, measurement: Measurement, pose: Pose2D) -> bool:
        """Take one measurement taken with the body at ``pose`` (T_odom_body) at
        measurement.stamp_s. Returns True when the stamp jumped backwards (beyond the
        tolerance) and everything was reset first."""
        t = measurement.stamp_s
        jumped = t < self._last_stamp - self.config.time_jump_tolerance_s
        if jumped:
            self.reset()
        self._last_stamp = max(t, self._last_stamp)
        pts = np.ascontiguousarray(measurement.points_body())
        clusters = segment_trusted(pts, self.config.clusters.cluster_gap_m)
        upd = self._tracker.update(clusters, pose, t)
        moving_pts = upd.cluster_moving[clusters.labels] if pts.shape[0] else np.zeros(0, dtype=bool)
        self._memory.add_trusted(pts[~moving_pts], pose, t)
        policy = self.config.unknown_space.unknown.resolve(measurement.fov)
        self._avoid = policy is UnknownSpace.AVOID
        if self._avoid:
            self._regions.add(ObservedRegion.from_measurement(measurement), pose, t)
        return jumped

    def scene(self, pose_now: Pose2D, now_s: float) -> Scene:
        """The constraints at the command time ``now_s``, body pose ``pose_now``."""
        n1 = self.horizon_steps + 1
        static = self._memory.points(pose_now, stamp_s=self._last_stamp)
        times = now_s + self.sample_time_s * np.arange(n1)
        tracks = self._tracker.tracks
        views = []
        moving = np.zeros((n1, 0, 2))
        mdist = np.zeros((n1, 0))
        if len(tracks):
            pred = self._tracker.predict(np.maximum(times, tracks.stamp_s), body_pose=pose_now, moving_only=False)
            radius = pred.extent_radius_m[:, None] + pred.uncertainty_m  # (K, N+1)
            inv = pose_now.inverse()
            vel = inv.rotate(tracks.velocities_mps)
            for k in range(len(tracks)):
                views.append(TrackedObstacle(
                    track_id=int(tracks.ids[k]),
                    position_m=pred.positions_m[k, 0].copy(),
                    velocity_mps=vel[k].copy(),
                    radius_m=float(tracks.extent_radius_m[k]),
                    moving=bool(tracks.moving[k]),
                    predicted_positions_m=pred.positions_m[k].copy(),
                    predicted_radius_m=radius[k].copy(),
                ))
            sel = np.asarray(tracks.moving, dtype=bool)
            if sel.any():
                moving = np.ascontiguousarray(pred.positions_m[sel].transpose(1, 0, 2))
                mdist = np.ascontiguousarray((self.safety_distance_m + radius[sel]).T)
        us = self.config.unknown_space
        unknown = np.zeros((0, 2))
        if self._avoid:
            unknown = np.ascontiguousarray(self._regions.boundary_points(pose_now))
        regions = self._regions
        rho = us.self_radius_m
        avoid = self._avoid

        def observed(points_body: np.ndarray) -> np.ndarray:
            if not avoid:
                return np.ones(np.asarray(points_body).shape[0], dtype=bool)
            return regions.contains(points_body, pose_now, rho)

        return Scene(
            static_m=np.ascontiguousarray(static),
            point_spacing_m=self.config.memory.point_spacing_m,
            moving_m=moving,
            moving_distance_m=mdist,
            unknown_m=unknown,
            unknown_distance_m=us.clearance_m,
            tracks=tuple(views),
            avoid_unknown=avoid,
            observed=observed,
        )
