"""The perception pipeline the controller runs each step: one stamped measurement and the
body pose it was taken from in, what the OCP constrains at the command time out.

Per measurement (``update``):
  1. the returns in the body frame are segmented into clusters (``clusters``);
  2. the clusters are tracked in the odometry frame (``tracker``); clusters whose track
     is confirmed *moving* are also constrained at their predicted positions. A cluster
     that is partly hidden this scan (a nearer return beside its end, or the edge of a
     partial field of view) has a centroid that slides as the view changes: it keeps its
     track alive and corrects it as a measurement with the cluster's extent added to its
     noise;
  3. the points of the other clusters go into the short-term memory (``memory``,
     odometry frame): a walker's path is not smeared into it;
  4. the observed region of the measurement goes into the region memory (``observed``)
     when unknown space is to be avoided.

Per command (``scene``), in the body frame at the command time:
  * static points: the current measurement's returns at full resolution, but for the
    clusters of *established* moving tracks (``tracker.release_hits``), which the
    prediction alone constrains: a young moving track stays constrained where it is too,
    so a static object wrongly flagged moving for a few scans (the end of a wall seen
    through an opening: its centroid slides as the view changes) stays constrained —
    plus the remembered points the current scan does not see again: out of
    its field of view, behind its returns (occluded), or on NaN beams. A remembered point
    in front of a current return (within the current free space) is gone, and one on the
    surface the scan sees now is replaced by the scan's own returns: what the sensor sees
    now supersedes memory (no ghosts of people who walked away, and the current, not an
    averaged, view of the obstacles ahead). Remembered points are thinned by the memory's
    spacing net, so the OCP adds that spacing to its distance
    (``Scene.point_spacing_m``, always, so that the distance does not change with the
    memory's contents) and d_s holds against every original point;
  * moving obstacles: each moving track's predicted centroid at every horizon step's
    time, with distance d_s + its extent + its position uncertainty at that time;
  * unknown space: boundary points of the union of the regions observed within memory_s
    (closed around the vehicle's own disc), kept at ``unknown_space.clearance_for(fov)`` of the latest view;
  * ``observed(points)``: the side-aware test the controller checks its prediction with
    (a prediction that jumped across the boundary keeps its distance from the boundary
    points but is outside).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numba as nb
import numpy as np

from .clusters import segment_trusted
from .config import PerceptionConfig, UnknownSpace, UnknownSpaceConfig
from .memory import PointMemory
from .observed import ObservedMemory, ObservedRegion
from .tracker import Tracker
from .types import Measurement, Pose2D

__all__ = ["Perception", "Scene", "TrackedObstacle", "SEEN_AGAIN_TOLERANCE_M", "OWN_POSITION_M"]

#: how far from the vehicle's current position a predicted position counts as observed
#: without a sensor having seen it (rounding of a prediction at rest), m
OWN_POSITION_M = 1e-6

#: a remembered point counts as seen again when its beam's return is at most this (plus the
#: memory spacing) nearer than the point: it then lies on the surface the scan sees now, or
#: in front of it (free now) (m)
SEEN_AGAIN_TOLERANCE_M = 0.05

@nb.njit(cache=True, nogil=True)
def _partly_hidden(labels, beams, ranges, range_min, range_max, gap, full_circle, out):  # pragma: no cover
    """out[c] = cluster c is partly hidden in this scan, so its centroid is not the object's:
    a beam next to its first or last beam returns something nearer (an occluder; more than
    ``gap`` nearer than the cluster's end), or the cluster touches the edge of a partial
    field of view. labels (P,): cluster of each return; beams (P,): its beam index."""
    nb_beams = ranges.shape[0]
    n_clusters = out.shape[0]
    first = np.full(n_clusters, nb_beams, dtype=np.int64)
    last = np.full(n_clusters, -1, dtype=np.int64)
    for i in range(labels.shape[0]):
        c = labels[i]
        b = beams[i]
        if b < first[c]:
            first[c] = b
        if b > last[c]:
            last[c] = b
    for c in range(n_clusters):
        if last[c] < 0:
            continue
        if full_circle and first[c] == 0 and last[c] == nb_beams - 1:
            continue  # wraps across the scan's seam: its ends are not first and last
        for end, nxt in ((first[c], first[c] - 1), (last[c], last[c] + 1)):
            if nxt < 0 or nxt >= nb_beams:
                if not full_circle:
                    out[c] = True  # cut by the field of view
                    break
                nxt = nxt % nb_beams
            rn = ranges[nxt]
            if np.isfinite(rn) and range_min <= rn <= range_max and rn < ranges[end] - gap:
                out[c] = True
                break


@nb.njit(cache=True, nogil=True)
def _not_seen_again(q, angle_min, inc, ranges, range_min, range_max, tol, keep):  # pragma: no cover
    """keep[i] = the scan (sensor frame, beams angle_min + b inc) does not see point q[i]
    again: its bearing is outside the beams, its beam is NaN (no information), or it lies
    more than tol behind its beam's return (occluded). A beam with no return (+inf, or
    beyond range_max) sees out to range_max; one below range_min sees nothing behind it."""
    nb_beams = ranges.shape[0]
    two_pi = 2.0 * np.pi
    for i in range(q.shape[0]):
        r = np.sqrt(q[i, 0] * q[i, 0] + q[i, 1] * q[i, 1])
        a = np.arctan2(q[i, 1], q[i, 0]) - angle_min
        a = a - two_pi * np.floor(a / two_pi)
        b = int(np.floor(a / inc + 0.5))
        if b == int(np.floor(two_pi / inc + 0.5)) and nb_beams * inc >= two_pi - 1e-9:
            b = 0  # wraps around a full circle
        if b < 0 or b >= nb_beams:
            keep[i] = True
            continue
        rb = ranges[b]
        if np.isnan(rb):
            keep[i] = True
        elif rb < range_min:
            keep[i] = r > range_min + tol
        else:
            seen_to = range_max if (np.isinf(rb) or rb > range_max) else rb
            keep[i] = r > seen_to + tol


@nb.njit(cache=True, nogil=True)
def _seen_empty(q, radius, angle_min, inc, ranges, range_min, range_max, tol, out):  # pragma: no cover
    """out[k] = the scan (sensor frame, beams angle_min + b inc) sees the whole disc of
    centre q[k] and radius radius[k] empty: at least one beam crosses it, every beam that
    does is inside the scan, informative (not NaN, not below range_min) and sees beyond
    the disc's far side by more than tol (a beam with no return, +inf or beyond
    range_max, sees out to range_max). A disc partly outside the beams, behind a return,
    or beyond range_max is not seen empty: it may be hidden there."""
    nb_beams = ranges.shape[0]
    two_pi = 2.0 * np.pi
    full = nb_beams * inc >= two_pi - 1e-9
    for k in range(q.shape[0]):
        out[k] = False
        r = np.sqrt(q[k, 0] * q[k, 0] + q[k, 1] * q[k, 1])
        if r <= radius[k] or r + radius[k] + tol > range_max:
            continue
        half = np.arcsin(radius[k] / r)
        a = np.arctan2(q[k, 1], q[k, 0]) - angle_min
        a = a - two_pi * np.floor(a / two_pi)
        b0 = int(np.ceil((a - half) / inc))
        b1 = int(np.floor((a + half) / inc))
        if b1 < b0:  # a disc narrower than the beam spacing: the nearest beam
            b0 = b1 = int(np.floor(a / inc + 0.5))
        empty = True
        for b in range(b0, b1 + 1):
            i = b
            if full:
                i = b % nb_beams
            if i < 0 or i >= nb_beams:
                empty = False
                break
            rb = ranges[i]
            if np.isnan(rb) or rb < range_min:
                empty = False
                break
            seen_to = range_max if (np.isinf(rb) or rb > range_max) else rb
            if seen_to <= r + radius[k] + tol:
                empty = False
                break
        out[k] = empty


def mount_arm_mask(points_body: np.ndarray, arm_m: np.ndarray) -> np.ndarray:
    """Points (P, 2) of the body frame on the vehicle's sensor arm: the rectangle from the
    body origin to the sensor's position arm_m (2,), as wide on each side as the arm is
    long. With a sensor ahead of the origin (a Jackal's lidar is 0.055 m ahead), the origin
    lies behind the sensor, in the blind wedge of a 270-degree (or narrower) field of
    view, and so does every position the vehicle passes through until its origin reaches
    the sensor's place: without this, a vehicle whose first predicted positions are
    between the two never moved. The vehicle occupies that space, and nothing behind the
    origin is included, so it cannot creep backwards through it. Within the arm's length
    behind a sensor, a blind wedge up to 90 degrees wide (a 270-degree scanner's) lies
    inside the rectangle."""
    pts = np.asarray(points_body, dtype=float).reshape(-1, 2)
    length2 = float(arm_m @ arm_m)
    along = pts @ arm_m  # = t |arm|^2, t in [0, 1] on the arm
    across = np.abs(pts[:, 0] * arm_m[1] - pts[:, 1] * arm_m[0])  # = distance * |arm|
    return (along >= 0.0) & (along <= length2) & (across <= length2)


def rear_strip_length_m(rear_offset_m: float, unknown_space: UnknownSpaceConfig) -> float:
    """How far behind the body origin a predicted origin counts as observed without a
    sensor having seen it (rear_strip_mask): the distance a (m) of the rearmost covering
    circle's centre behind the origin, when the OCP gives that circle no room behind its
    place (unknown_space.remembered_self_discs off and self_radius_m <= a + clearance_m:
    the current disc shrunk by the clearance is the circle's reach about the origin, so
    the circle centre can only move back into sensor-observed space); else 0.

    Why it is safe: the strip lies inside the body (the space it occupies now is known
    free), and a diff-drive origin moves along its heading, a behind the rear circle's
    centre, so an origin up to a behind the current one means the rear circle's centre
    moved back by as much, which the OCP allows only into observed space (its unknown-space
    constraint on every covering circle). Without it, the origin is in the 270-degree
    scanner's blind wedge whenever the base stands where it arrived by turning: memory
    holds the space behind the rear but not the wedge between the sensor and the rear
    circle, which the body covers, and every reverse the OCP allows was refused
    (docs/results_ground.md, "Reverse into the blind wedge")."""
    a = max(0.0, float(rear_offset_m))
    us = unknown_space
    if a == 0.0 or us.remembered_self_discs or us.self_radius_m > a + us.clearance_m + 1e-9:
        return 0.0
    return a


def rear_strip_mask(points_body: np.ndarray, length_m: float) -> np.ndarray:
    """Points (P, 2) of the body frame on the strip behind the origin: -length_m <= x <= 0,
    |y| <= length_m (see rear_strip_length_m)."""
    pts = np.asarray(points_body, dtype=float).reshape(-1, 2)
    return (pts[:, 0] <= 0.0) & (pts[:, 0] >= -length_m) & (np.abs(pts[:, 1]) <= length_m)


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

    @classmethod
    def _trusted(cls, track_id, position_m, velocity_mps, radius_m, moving, predicted_positions_m,
                 predicted_radius_m) -> "TrackedObstacle":
        # The scene makes ~20 of these per control step from arrays it has just built; the
        # frozen dataclass __init__ (one object.__setattr__ per field) cost ~30 us of it.
        obj = object.__new__(cls)
        obj.__dict__.update(track_id=track_id, position_m=position_m, velocity_mps=velocity_mps, radius_m=radius_m,
                            moving=moving, predicted_positions_m=predicted_positions_m,
                            predicted_radius_m=predicted_radius_m)
        return obj


@dataclass(frozen=True)
class Scene:
    """What the OCP constrains, body frame at the command time.

    static_m (P, 2) m: obstacle points (the current returns but those of established moving
    tracks, and the remembered points of non-moving clusters the scan does not see again).
    point_spacing_m: spacing of the net that thinned them (every original static point is
    within it of a kept one). moving_m (N+1, K, 2), moving_distance_m (N+1, K): moving
    obstacles per horizon step (Problem.build's arguments). unknown_m (A, 2) and
    unknown_distance_m: unknown-space boundary points and their clearance (A = 0 when
    unknown space counts as free). tracks: TrackedObstacle per track (moving or not).
    avoid_unknown: whether unknown space is avoided at all. young_mask (P,) bool: the rows
    of static_m that are current returns of young moving tracks (flagged moving, not yet
    released, see TrackerConfig.release_hits): constrained where they are, like the rest,
    but ranked with the predictions when a solution is compared with braking (they are
    people who just appeared, not walls; see docs/design.md, "Fallback policy").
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
    young_mask: np.ndarray | None = None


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
        self._current = None

    def reset(self) -> None:
        """Forget tracks, points and regions (a pause, a time jump backwards)."""
        self._tracker.reset()
        self._memory.reset()
        self._regions.reset()
        self._avoid = False
        self._last_stamp = -math.inf
        self._current = None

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
        if not measurement.is_scan and pts.shape[0]:
            # A point cloud can be dense (10^5 points from a depth sensor): what is beyond
            # the memory's range is not perceived (the OCP culls by reach anyway).
            r_max = self.config.memory.max_range_m
            pts = np.ascontiguousarray(pts[np.einsum("ij,ij->i", pts, pts) <= r_max * r_max])
        # A measurement over max_points is used whole as static points (the OCP thins it),
        # tracked on an even subsample and not remembered: a bounded cost per step.
        full = pts
        oversized = pts.shape[0] > self.config.max_points
        if oversized:
            pts = np.ascontiguousarray(pts[:: -(-pts.shape[0] // self.config.max_points)])
        gap = self.config.clusters.cluster_gap_m
        clusters = segment_trusted(pts, gap)
        unreliable = None
        if measurement.is_scan and len(clusters):
            scan = measurement.data
            beams = np.flatnonzero(scan.valid_mask()).astype(np.int64)
            unreliable = np.zeros(len(clusters), dtype=np.bool_)
            _partly_hidden(clusters.labels, beams, scan.ranges_m, scan.range_min_m, scan.range_max_m, gap,
                           measurement.fov.is_full_circle, unreliable)
        upd = self._tracker.update(clusters, pose, t, unreliable)
        if measurement.is_scan and len(upd.tracks):
            # (upd keeps the dropped rows: no cluster refers to them, see below)
            self._drop_contradicted(upd.tracks, measurement, pose, t)
        moving_pts = upd.cluster_moving[clusters.labels] if pts.shape[0] else np.zeros(0, dtype=bool)
        if not oversized:
            still = ~moving_pts
            tags = upd.cluster_track[clusters.labels[still]] if pts.shape[0] else np.zeros(0, dtype=np.int64)
            self._memory.add_trusted(np.ascontiguousarray(pts[still]), pose, t, tags)
        if len(upd.tracks) and upd.tracks.moving.any():
            # What a walker left in the memory before its track was known to move.
            self._memory.forget_sources(upd.tracks.ids[upd.tracks.moving])
        # Points of established moving tracks leave the static cloud (the prediction
        # constrains them); a young moving track is kept where it is too.
        released = np.zeros(len(clusters), dtype=bool)
        tracks = upd.tracks
        if len(tracks) and upd.cluster_moving.any():
            row = np.minimum(np.searchsorted(tracks.ids, upd.cluster_track), len(tracks) - 1)
            released = upd.cluster_moving & (tracks.hits[row] >= self.config.tracker.release_hits)
        keep = ~released[clusters.labels] if pts.shape[0] else np.zeros(0, dtype=bool)
        young = None
        if not oversized and upd.cluster_moving.any():
            recent = upd.cluster_moving & ~released
            if unreliable is not None:
                recent &= ~unreliable
            young = recent[clusters.labels][keep]
            young = young if young.any() else None
        self._current = (pose, full if oversized else np.ascontiguousarray(pts[keep]), measurement, young)
        policy = self.config.unknown_space.unknown.resolve(measurement.fov)
        self._avoid = policy is UnknownSpace.AVOID
        if self._avoid:
            us = self.config.unknown_space
            self._regions.add(ObservedRegion.from_measurement(measurement, us.cloud_bin_rad,
                                                              empty_is_free=us.cloud_empty_is_free), pose, t)
        return jumped

    def _drop_contradicted(self, tracks, measurement: Measurement, pose: Pose2D, t: float) -> None:
        """Delete the moving tracks this scan missed whose predicted place it sees empty.
        A track without a match coasts on its prediction (max_coast_s) so that a walker
        hidden for a scan keeps its velocity; where the scan sees through that place, the
        walker is not there (it turned, and its next cluster started a new track): coasting
        would predict a person walking on where nobody is, for up to max_coast_s, beside
        the real one. The disc tested is the track's extent plus 2 sigma of its position."""
        cand = np.flatnonzero(tracks.moving & (tracks.last_hit_s < t))
        if cand.size == 0:
            return
        scan = measurement.data
        sensor_from_odom = pose.compose(measurement.sensor_pose).inverse()
        q = np.ascontiguousarray(sensor_from_odom.apply(tracks.positions_m[cand]))
        cov = tracks.covariances[cand]
        sigma = np.sqrt(np.maximum(cov[:, 0, 0], cov[:, 1, 1]))
        radius = np.ascontiguousarray(tracks.extent_radius_m[cand] + 2.0 * sigma)
        empty = np.empty(cand.size, dtype=np.bool_)
        _seen_empty(q, radius, scan.angle_min_rad, scan.angle_increment_rad, scan.ranges_m, scan.range_min_m,
                    measurement.fov.range_max_m, SEEN_AGAIN_TOLERANCE_M, empty)
        if empty.any():
            self._tracker.drop(tracks.ids[cand[empty]])

    def _static_points(self, pose_now: Pose2D) -> tuple[np.ndarray, float]:
        """(points (P, 2) body frame at pose_now, the spacing of the net some were thinned by)."""
        if self._current is None:
            return np.zeros((0, 2)), self.config.memory.point_spacing_m
        pose_cloud, current, meas, _ = self._current
        now_from_cloud = pose_now.inverse().compose(pose_cloud)
        cur = now_from_cloud.apply(current)
        mem = self._memory.recent(self._last_stamp)
        if mem.shape[0] and meas.is_scan:
            # Remembered points in the scan's sensor frame; drop those the scan sees again.
            sensor_from_odom = pose_cloud.compose(meas.sensor_pose).inverse()
            scan = meas.data
            q = np.ascontiguousarray(sensor_from_odom.apply(mem))
            keep = np.empty(q.shape[0], dtype=np.bool_)
            _not_seen_again(q, scan.angle_min_rad, scan.angle_increment_rad, scan.ranges_m, scan.range_min_m,
                            meas.fov.range_max_m, self.config.memory.point_spacing_m + SEEN_AGAIN_TOLERANCE_M, keep)
            mem = mem[keep]
        # The memory's net spacing enters the OCP's distance whether or not a remembered
        # point is used this step: a distance that changed with the memory's contents would
        # make the vehicle move back and forth in front of an obstacle.
        spacing = self.config.memory.point_spacing_m
        if mem.shape[0] == 0:
            return np.ascontiguousarray(cur), spacing
        return np.concatenate((cur, pose_now.inverse().apply(mem))), spacing

    def scene(self, pose_now: Pose2D, now_s: float) -> Scene:
        """The constraints at the command time ``now_s``, body pose ``pose_now``."""
        n1 = self.horizon_steps + 1
        static, spacing = self._static_points(pose_now)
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
            # Rows of arrays made for this scene (no copies: nothing else holds them).
            for k, (tid, ext, mov) in enumerate(zip(tracks.ids.tolist(), tracks.extent_radius_m.tolist(),
                                                    tracks.moving.tolist())):
                views.append(TrackedObstacle._trusted(tid, pred.positions_m[k, 0], vel[k], ext, mov, pred.positions_m[k],
                                                      radius[k]))
            sel = np.asarray(tracks.moving, dtype=bool)
            if sel.any():
                moving = np.ascontiguousarray(pred.positions_m[sel].transpose(1, 0, 2))
                mdist = np.ascontiguousarray((self.safety_distance_m + radius[sel]).T)
        unknown = np.zeros((0, 2))
        if self._avoid:
            unknown = np.ascontiguousarray(self._regions.boundary_points(pose_now))
        regions = self._regions
        avoid = self._avoid
        mount = self._current[2].sensor_pose if self._current is not None else Pose2D()
        arm = np.array([mount.x_m, mount.y_m])

        def observed(points_body: np.ndarray) -> np.ndarray:
            # The sensor-observed union alone: the self disc (which the boundary points
            # close the region around, so the vehicle does not start on the boundary) moves
            # with the vehicle; counting it here would let each step plan a little further
            # into unseen space behind the vehicle. Only the vehicle's own position (to
            # rounding) and its sensor arm are taken as observed without a sensor having
            # seen them (mount_arm_mask).
            if not avoid:
                return np.ones(np.asarray(points_body).shape[0], dtype=bool)
            inside = regions.contains(points_body, pose_now, OWN_POSITION_M)
            if arm.any():
                inside |= mount_arm_mask(points_body, arm)
            return inside

        return Scene(
            static_m=np.ascontiguousarray(static),
            point_spacing_m=spacing,
            moving_m=moving,
            moving_distance_m=mdist,
            unknown_m=unknown,
            unknown_distance_m=(self.config.unknown_space.clearance_for(self._current[2].fov)
                                if self._current is not None else self.config.unknown_space.clearance_m),
            tracks=tuple(views),
            avoid_unknown=avoid,
            observed=observed,
            young_mask=self._young_mask(static.shape[0]),
        )

    def _young_mask(self, n_static: int) -> np.ndarray | None:
        """Scene.young_mask over the n_static rows of _static_points (current rows first)."""
        young = None if self._current is None else self._current[3]
        if young is None:
            return None
        mask = np.zeros(n_static, dtype=bool)
        mask[: young.size] = young
        return mask
