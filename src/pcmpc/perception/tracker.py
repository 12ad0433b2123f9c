"""Multi-target tracking of clusters in the odometry frame: a constant-velocity Kalman
filter per track, gated nearest-neighbour association, birth / confirmation / death, the
static-or-moving decision, and the prediction the time-varying OCP constraints need.

Model (per axis, state p, v; odometry frame, world-aligned):
    p' = p + dt v,  v' = v + w,  w: white acceleration of spectral density q = sigma_a^2 (1 s)
    F = [[I, dt I], [0, I]],  Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]
    z = p + n,  n ~ N(0, sigma_m^2 I)   (the cluster centroid)
Association: innovation nu = z - p, S = P_pp + sigma_m^2 I, d^2 = nu^T S^-1 nu; pairs with
d^2 <= gate_chi2 are taken greedily by increasing d^2, one-to-one.
Static structure: a cluster whose extent exceeds max_moving_radius_m (a wall, a large
object) is static by definition (its centroid slides as the view changes, which would read
as motion): its track's velocity is held at zero. A track is moving only if it is
confirmed, small, and its speed is significant: |v| > moving_speed_mps and
v^T Sigma_v^-1 v > moving_chi2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ._validate import points_2d, positive_float, real_array, stamp
from .clusters import Clusters
from .config import TrackerConfig
from .types import Pose2D

__all__ = ["Tracker", "TrackSet", "TrackerUpdate", "TrackPrediction", "predict"]


@nb.njit(cache=True, nogil=True)
def _predict(x, P, dt, q):  # pragma: no cover - compiled
    """Propagate every track (x (K, 4), P (K, 4, 4)) by dt seconds, in place."""
    dt2 = dt * dt
    q11 = q * dt2 * dt / 3.0
    q12 = q * dt2 / 2.0
    q22 = q * dt
    for k in range(x.shape[0]):
        x[k, 0] += dt * x[k, 2]
        x[k, 1] += dt * x[k, 3]
        # P <- F P F^T: rows then columns (F adds dt * velocity row/column to position)
        for j in range(4):
            P[k, 0, j] += dt * P[k, 2, j]
            P[k, 1, j] += dt * P[k, 3, j]
        for i in range(4):
            P[k, i, 0] += dt * P[k, i, 2]
            P[k, i, 1] += dt * P[k, i, 3]
        for a in range(2):
            P[k, a, a] += q11
            P[k, a, a + 2] += q12
            P[k, a + 2, a] += q12
            P[k, a + 2, a + 2] += q22


@nb.njit(cache=True, nogil=True)
def _associate(x, P, z, R, gate):  # pragma: no cover - compiled
    """Greedy one-to-one gated nearest-neighbour association; R (C, 3): each cluster's
    measurement covariance [r_xx, r_xy, r_yy]. Returns (K,) cluster index per track (-1: none)."""
    nk = x.shape[0]
    nc = z.shape[0]
    pair_d = np.empty(nk * nc)
    pair_k = np.empty(nk * nc, dtype=np.int64)
    pair_c = np.empty(nk * nc, dtype=np.int64)
    m = 0
    for k in range(nk):
        for c in range(nc):
            a = P[k, 0, 0] + R[c, 0]
            b = P[k, 0, 1] + R[c, 1]
            d = P[k, 1, 1] + R[c, 2]
            det = a * d - b * b
            nx = z[c, 0] - x[k, 0]
            ny = z[c, 1] - x[k, 1]
            d2 = (d * nx * nx - 2.0 * b * nx * ny + a * ny * ny) / det
            if d2 <= gate:
                pair_d[m] = d2
                pair_k[m] = k
                pair_c[m] = c
                m += 1
    order = np.argsort(pair_d[:m])
    track_of = np.full(nk, -1, dtype=np.int64)
    taken = np.zeros(nc, dtype=np.bool_)
    for i in order:
        k = pair_k[i]
        c = pair_c[i]
        if track_of[k] < 0 and not taken[c]:
            track_of[k] = c
            taken[c] = True
    return track_of


@nb.njit(cache=True, nogil=True)
def _update(x, P, z, track_of, R):  # pragma: no cover - compiled
    """Kalman update of each matched track with its centroid, Joseph form, in place; R
    (C, 3): each cluster's measurement covariance [r_xx, r_xy, r_yy]."""
    for k in range(x.shape[0]):
        c = track_of[k]
        if c < 0:
            continue
        rxx = R[c, 0]
        rxy = R[c, 1]
        ryy = R[c, 2]
        a = P[k, 0, 0] + rxx
        b = P[k, 0, 1] + rxy
        d = P[k, 1, 1] + ryy
        det = a * d - b * b
        s00 = d / det
        s01 = -b / det
        s11 = a / det
        gain = np.empty((4, 2))
        for i in range(4):
            gain[i, 0] = P[k, i, 0] * s00 + P[k, i, 1] * s01
            gain[i, 1] = P[k, i, 0] * s01 + P[k, i, 1] * s11
        nx = z[c, 0] - x[k, 0]
        ny = z[c, 1] - x[k, 1]
        for i in range(4):
            x[k, i] += gain[i, 0] * nx + gain[i, 1] * ny
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T keeps P symmetric positive.
        # Written out (4 x 4): a matrix product here would call BLAS through SciPy, which
        # is not a dependency of the core (a ROS 1 interpreter without SciPy crashed in it).
        A = np.eye(4)
        for i in range(4):
            A[i, 0] -= gain[i, 0]
            A[i, 1] -= gain[i, 1]
        AP = np.zeros((4, 4))
        for i in range(4):
            for j in range(4):
                acc = 0.0
                for m in range(4):
                    acc += A[i, m] * P[k, m, j]
                AP[i, j] = acc
        newP = np.zeros((4, 4))
        for i in range(4):
            for j in range(4):
                acc = (rxx * gain[i, 0] * gain[j, 0] + rxy * (gain[i, 0] * gain[j, 1] + gain[i, 1] * gain[j, 0])
                       + ryy * gain[i, 1] * gain[j, 1])
                for m in range(4):
                    acc += AP[i, m] * A[j, m]
                newP[i, j] = acc
        for i in range(4):
            for j in range(4):
                P[k, i, j] = 0.5 * (newP[i, j] + newP[j, i])


#: measurement std along a straight cluster's axis (m): far beyond any motion between
#: scans, i.e. that coordinate is unobserved (a finite value keeps the 2 x 2 innovation
#: covariance invertible)
LINE_ALONG_STD_M = 10.0


@nb.njit(cache=True, nogil=True)
def _measurement_noise(shape, ext, counts, c, s, r2, line_ratio, out):  # pragma: no cover - compiled
    """Per cluster, the centroid's measurement covariance in the odometry frame (rotation
    (c, s) from the body frame): r2 I, plus LINE_ALONG_STD_M^2 t t^T along the direction t
    of a straight cluster (at least 3 points whose spread across is below line_ratio times
    the spread along). A straight cluster is usually a window onto a longer surface (a
    wall end, a wall seen past an occluder) that slides along the surface as the vehicle
    moves: its centroid measures the position across the line, not along it, so the
    position along it is taken as unobserved."""
    for k in range(ext.shape[0]):
        out[k, 0] = r2
        out[k, 1] = 0.0
        out[k, 2] = r2
        if counts[k] < 3:
            continue
        cxx = shape[k, 0]
        cxy = shape[k, 1]
        cyy = shape[k, 2]
        half = 0.5 * (cxx + cyy)
        root = math.sqrt(max(0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy, 0.0))
        lam1 = half + root
        lam2 = half - root
        if not (lam1 > 0.0) or lam2 >= line_ratio * line_ratio * lam1:
            continue
        # principal direction in the body frame, then rotated into the odometry frame
        if abs(cxy) > 1e-15:
            tx = lam1 - cyy
            ty = cxy
        elif cxx >= cyy:
            tx = 1.0
            ty = 0.0
        else:
            tx = 0.0
            ty = 1.0
        n = math.hypot(tx, ty)
        tx /= n
        ty /= n
        ox = c * tx - s * ty
        oy = s * tx + c * ty
        e2 = LINE_ALONG_STD_M * LINE_ALONG_STD_M
        out[k, 0] += e2 * ox * ox
        out[k, 1] += e2 * ox * oy
        out[k, 2] += e2 * oy * oy


@nb.njit(cache=True, nogil=True)
def _book(x, P, track_of, ext, unreliable, hits, last_hit, extent, static, t, max_radius, v0):  # pragma: no cover
    """Hits, stamps and extents of the matched tracks; static structure (extent above
    max_radius) gets its velocity held at zero with the prior's variance, so a track that
    becomes small again re-estimates it from scratch. A cluster whose centroid is
    unreliable this scan (partly hidden) keeps its track alive but changes neither its
    extent nor its static flag (its Kalman update had the extent added to its noise)."""
    for k in range(x.shape[0]):
        c = track_of[k]
        if c < 0:
            continue
        hits[k] += 1
        last_hit[k] = t
        if unreliable[c]:
            continue
        extent[k] = ext[c]
        static[k] = ext[c] > max_radius
        if static[k]:
            x[k, 2] = 0.0
            x[k, 3] = 0.0
            for i in range(4):
                for j in range(2, 4):
                    P[k, i, j] = 0.0
                    P[k, j, i] = 0.0
            P[k, 2, 2] = v0
            P[k, 3, 3] = v0


@nb.njit(cache=True, nogil=True)
def _status(x, P, hits, static, confirm_hits, speed_min, chi2, hold, was_moving, confirmed, moving):  # pragma: no cover
    """confirmed = hits >= confirm_hits; moving = confirmed, not static, |v| > speed_min and
    v^T Sigma_v^-1 v > chi2; a track that was moving keeps moving while both tests pass
    at ``hold`` times their thresholds (hysteresis: no flicker at the threshold)."""
    for k in range(x.shape[0]):
        confirmed[k] = hits[k] >= confirm_hits
        vx = x[k, 2]
        vy = x[k, 3]
        a = P[k, 2, 2]
        b = P[k, 2, 3]
        d = P[k, 3, 3]
        det = a * d - b * b
        maha = (d * vx * vx - 2.0 * b * vx * vy + a * vy * vy) / det if det > 0.0 else 0.0
        f = hold if was_moving[k] else 1.0
        moving[k] = confirmed[k] and not static[k] and math.hypot(vx, vy) > f * speed_min and maha > f * f * chi2


@nb.njit(cache=True, nogil=True)
def _propagate(pos0, vel, C, dt, q, k_sigma, pos, unc):  # pragma: no cover - compiled
    """pos[k, j] = pos0[k] + dt[j] vel[k]; unc[k, j] = k_sigma sqrt(lambda_max) of the
    position block of F(dt) C F(dt)^T + Q(dt)."""
    for k in range(pos0.shape[0]):
        for j in range(dt.shape[0]):
            d = dt[j]
            pos[k, j, 0] = pos0[k, 0] + d * vel[k, 0]
            pos[k, j, 1] = pos0[k, 1] + d * vel[k, 1]
            grow = q * d * d * d / 3.0
            a = C[k, 0, 0] + 2.0 * d * C[k, 0, 2] + d * d * C[k, 2, 2] + grow
            c = C[k, 1, 1] + 2.0 * d * C[k, 1, 3] + d * d * C[k, 3, 3] + grow
            b = C[k, 0, 1] + d * (C[k, 0, 3] + C[k, 2, 1]) + d * d * C[k, 2, 3]
            lam = 0.5 * (a + c) + math.sqrt(0.25 * (a - c) * (a - c) + b * b)
            unc[k, j] = k_sigma * math.sqrt(max(lam, 0.0))


@dataclass(frozen=True)
class TrackSet:
    """The tracks after an update, odometry frame (world-aligned axes).

    stamp_s: the time every track is propagated to. ids: (K,) int64, unique, never reused.
    positions_m: (K, 2). velocities_mps: (K, 2). covariances: (K, 4, 4) over [p (m), v (m/s)].
    extent_radius_m: (K,) the last matched cluster's extent. hits: (K,) matched scans.
    last_hit_s: (K,) stamp of the last match. confirmed, moving, static_structure: (K,) bool.
    accel_noise_mps2, k_sigma: the model the prediction uses (from TrackerConfig).
    """

    stamp_s: float
    ids: np.ndarray
    positions_m: np.ndarray
    velocities_mps: np.ndarray
    covariances: np.ndarray
    extent_radius_m: np.ndarray
    hits: np.ndarray
    last_hit_s: np.ndarray
    confirmed: np.ndarray
    moving: np.ndarray
    static_structure: np.ndarray
    accel_noise_mps2: float
    k_sigma: float

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def select(self, mask: Any) -> "TrackSet":
        """The tracks where ``mask`` (K,) bool is True."""
        m = np.asarray(mask, dtype=bool)
        return TrackSet(self.stamp_s, self.ids[m], self.positions_m[m], self.velocities_mps[m],
                        self.covariances[m], self.extent_radius_m[m], self.hits[m], self.last_hit_s[m],
                        self.confirmed[m], self.moving[m], self.static_structure[m],
                        self.accel_noise_mps2, self.k_sigma)

    def index_of(self, track_id: int) -> int:
        """Row of the track with id ``track_id``; ValueError if absent."""
        hit = np.flatnonzero(self.ids == track_id)
        if hit.size == 0:
            raise ValueError(f"no track with id {track_id}")
        return int(hit[0])


@dataclass(frozen=True)
class TrackerUpdate:
    """Result of one ``Tracker.update``.

    reset: the stamp jumped backwards and every track was dropped first. tracks: TrackSet.
    cluster_track: (C,) id of the track each cluster was assigned to or started (-1 for a
    cluster too small to track). cluster_moving: (C,) bool, the cluster belongs to a
    moving track (mask points with ``cluster_moving[clusters.labels]`` before memory).
    """

    reset: bool
    tracks: TrackSet
    cluster_track: np.ndarray
    cluster_moving: np.ndarray


@dataclass(frozen=True)
class TrackPrediction:
    """Predicted centroids of K tracks at T times.

    ids: (K,). times_s: (T,) the absolute stamps predicted for. positions_m: (K, T, 2),
    metres (odometry frame, or the body frame asked for). uncertainty_m: (K, T), k_sigma *
    sqrt(largest eigenvalue of the propagated position covariance), grows with time.
    extent_radius_m: (K,). A predicted vehicle position p_j at t_j keeps clear of track k if
    |p_j - positions_m[k, j]| >= d_s + extent_radius_m[k] + uncertainty_m[k, j].
    """

    ids: np.ndarray
    times_s: np.ndarray
    positions_m: np.ndarray
    uncertainty_m: np.ndarray
    extent_radius_m: np.ndarray


def predict(tracks: TrackSet, times_s: Any, body_pose: Pose2D | None = None) -> TrackPrediction:
    """Constant-velocity prediction of every track in ``tracks`` at ``times_s`` (T,)
    (absolute stamps, >= tracks.stamp_s). Positions in the odometry frame, or in the body
    frame of ``body_pose`` (T_odom_body) when given. Position covariance at dt:
    P_pp + dt (P_pv + P_vp) + dt^2 P_vv + q dt^3 / 3 I (the filter's own model)."""
    if not isinstance(tracks, TrackSet):
        raise ValueError(f"tracks must be a TrackSet, got {type(tracks).__name__}")
    t = real_array("times_s", times_s).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise ValueError("times_s must be finite")
    dt = t - tracks.stamp_s
    if t.size and dt.min() < -1e-9:
        raise ValueError(f"times_s must be >= the tracks' stamp {tracks.stamp_s}, got {t.min()}")
    dt = np.maximum(dt, 0.0)
    k = len(tracks)
    pos = np.empty((k, t.size, 2))
    unc = np.empty((k, t.size))
    _propagate(tracks.positions_m, tracks.velocities_mps, tracks.covariances, dt,
               tracks.accel_noise_mps2 ** 2, tracks.k_sigma, pos, unc)
    if body_pose is not None:
        if not isinstance(body_pose, Pose2D):
            raise ValueError(f"body_pose must be a Pose2D, got {type(body_pose).__name__}")
        pos = body_pose.inverse().apply(pos.reshape(-1, 2)).reshape(k, t.size, 2)
    return TrackPrediction(tracks.ids.copy(), t, pos, unc, tracks.extent_radius_m.copy())


class Tracker:
    """Tracks of cluster centroids in the odometry frame (see the module docstring)."""

    def __init__(self, config: TrackerConfig | None = None, *, min_cluster_points: int = 1,
                 time_jump_tolerance_s: float = 0.05):
        self.config = TrackerConfig() if config is None else config
        if not isinstance(self.config, TrackerConfig):
            raise ValueError(f"config must be a TrackerConfig, got {type(config).__name__}")
        if isinstance(min_cluster_points, bool) or int(min_cluster_points) != min_cluster_points or min_cluster_points < 1:
            raise ValueError(f"min_cluster_points must be an integer >= 1, got {min_cluster_points!r}")
        self.min_cluster_points = int(min_cluster_points)
        self.time_jump_tolerance_s = positive_float("time_jump_tolerance_s", time_jump_tolerance_s, allow_zero=True)
        self._next_id = 0
        self.reset()

    def reset(self) -> None:
        """Drop every track (ids keep counting up, so an old id never comes back)."""
        self._x = np.zeros((0, 4))
        self._P = np.zeros((0, 4, 4))
        self._ids = np.zeros(0, dtype=np.int64)
        self._hits = np.zeros(0, dtype=np.int64)
        self._last_hit = np.zeros(0)
        self._extent = np.zeros(0)
        self._static = np.zeros(0, dtype=bool)
        self._moving = np.zeros(0, dtype=bool)
        self._stamp = -math.inf
        self._snapshot: TrackSet | None = None

    def __len__(self) -> int:
        return int(self._ids.size)

    def update(self, clusters: Clusters, odom_pose: Pose2D, stamp_s: float, unreliable: Any = None) -> TrackerUpdate:
        """One scan's clusters (body frame) observed at ``stamp_s`` from body pose
        ``odom_pose`` (T_odom_body): predict, associate, update, birth, death.
        unreliable: (C,) bool, clusters whose centroid does not follow the object this
        scan (partly hidden: occluded, or cut by the field of view); they keep their track
        alive and correct it as measurements with the cluster's extent added to their
        noise (see _update)."""
        if not isinstance(clusters, Clusters):
            raise ValueError(f"clusters must be a Clusters, got {type(clusters).__name__}")
        if not isinstance(odom_pose, Pose2D):
            raise ValueError(f"odom_pose must be a Pose2D, got {type(odom_pose).__name__}")
        t = stamp("stamp_s", stamp_s)
        flags = None
        if unreliable is not None:
            flags = np.asarray(unreliable)
            if flags.dtype != np.bool_ or flags.shape != (len(clusters),):
                raise ValueError(f"unreliable must be a bool array of shape ({len(clusters)},), "
                                 f"got dtype {flags.dtype} shape {flags.shape}")
        R = None
        if clusters.shape_m2 is not None and len(clusters):
            cfg = self.config
            R = np.empty((len(clusters), 3))
            _measurement_noise(clusters.shape_m2, clusters.extent_radius_m, clusters.counts,
                               math.cos(odom_pose.yaw_rad), math.sin(odom_pose.yaw_rad), cfg.measurement_noise_m ** 2,
                               cfg.line_ratio, R)
        return self._update(odom_pose.apply(clusters.centroids_m), clusters.extent_radius_m, clusters.counts, t,
                            flags, R)

    def update_odom(self, centroids_odom_m: Any, extent_radius_m: Any, stamp_s: float,
                    counts: Any = None) -> TrackerUpdate:
        """``update`` with centroids already in the odometry frame: (C, 2), extents (C,)
        metres, optional point counts (C,) (default: all large enough to track)."""
        z = points_2d("centroids_odom_m", centroids_odom_m)
        ext = real_array("extent_radius_m", extent_radius_m).reshape(-1)
        if ext.shape != (z.shape[0],) or not np.all(np.isfinite(ext)) or np.any(ext < 0):
            raise ValueError(f"extent_radius_m must be (C,) = ({z.shape[0]},) finite and >= 0")
        n = np.full(z.shape[0], self.min_cluster_points) if counts is None else np.asarray(counts).reshape(-1)
        if n.shape != (z.shape[0],):
            raise ValueError(f"counts must have shape ({z.shape[0]},), got {n.shape}")
        return self._update(z, ext, n, stamp("stamp_s", stamp_s))

    def _update(self, z_all: np.ndarray, ext_all: np.ndarray, counts: np.ndarray, t: float,
                unreliable_all: np.ndarray | None = None, R_all: np.ndarray | None = None) -> TrackerUpdate:
        cfg = self.config
        jumped = t < self._stamp - self.time_jump_tolerance_s
        if jumped:
            self.reset()
        if self._ids.size:
            _predict(self._x, self._P, max(0.0, t - self._stamp), cfg.accel_noise_mps2 ** 2)
        self._stamp = max(t, self._stamp)
        t = self._stamp
        usable = np.flatnonzero(counts >= self.min_cluster_points)
        z = np.ascontiguousarray(z_all[usable])
        ext = ext_all[usable]
        unrel = (np.zeros(usable.size, dtype=np.bool_) if unreliable_all is None
                 else np.ascontiguousarray(unreliable_all[usable]))
        r2 = cfg.measurement_noise_m ** 2
        if R_all is None:
            R = np.zeros((usable.size, 3))
            R[:, 0] = R[:, 2] = r2
        else:
            R = np.ascontiguousarray(R_all[usable])
        track_of = _associate(self._x, self._P, z, R, cfg.gate_chi2)
        # A partly hidden cluster's centroid is not the object's, but it lies within the
        # cluster's extent of it: it keeps the track alive (identity) and corrects it as a
        # measurement that much noisier (R + extent^2 per axis), so the track neither
        # follows the centroid's slide nor coasts with a covariance that grows without
        # bound. Skipped updates did that: a static object cut by a 180-degree view's edge
        # stayed matched for seconds, within a gate that grew with the covariance, to a
        # track whose last velocity (2 m/s) kept moving its prediction away, the
        # uncertainty radius growing by 0.3 m per step to 13 m (safety campaign run 4205).
        if unrel.any():
            R = R.copy()
            e2 = ext[unrel] ** 2
            R[unrel, 0] += e2
            R[unrel, 2] += e2
        _update(self._x, self._P, z, track_of, R)
        matched = track_of >= 0
        v0 = cfg.initial_speed_std_mps ** 2
        _book(self._x, self._P, track_of, ext, unrel, self._hits, self._last_hit, self._extent, self._static, t,
              cfg.max_moving_radius_m, v0)
        # births
        taken = np.zeros(z.shape[0], dtype=bool)
        taken[track_of[matched]] = True
        new = np.flatnonzero(~taken)
        cluster_track = np.full(z_all.shape[0], -1, dtype=np.int64)
        cluster_track[usable[track_of[matched]]] = self._ids[matched]
        if new.size:
            nn = new.size
            x_new = np.zeros((nn, 4))
            x_new[:, :2] = z[new]
            P_new = np.zeros((nn, 4, 4))
            P_new[:, 0, 0] = P_new[:, 1, 1] = r2
            P_new[:, 2, 2] = P_new[:, 3, 3] = v0
            ids_new = np.arange(self._next_id, self._next_id + nn, dtype=np.int64)
            self._next_id += nn
            self._x = np.concatenate((self._x, x_new))
            self._P = np.concatenate((self._P, P_new))
            self._ids = np.concatenate((self._ids, ids_new))
            self._hits = np.concatenate((self._hits, np.ones(nn, dtype=np.int64)))
            self._last_hit = np.concatenate((self._last_hit, np.full(nn, t)))
            self._extent = np.concatenate((self._extent, ext[new]))
            self._static = np.concatenate((self._static, ext[new] > cfg.max_moving_radius_m))
            self._moving = np.concatenate((self._moving, np.zeros(nn, dtype=bool)))
            cluster_track[usable[new]] = ids_new
        # deaths
        self._keep((t - self._last_hit) <= cfg.max_coast_s)
        self._snapshot = None
        tracks = self.tracks
        # ids increase along the rows (births are appended), so a sorted lookup finds them
        row = np.searchsorted(tracks.ids, cluster_track)
        row = np.minimum(row, max(len(tracks) - 1, 0))
        cluster_moving = (cluster_track >= 0) & (len(tracks) > 0)
        if len(tracks):
            cluster_moving &= (tracks.ids[row] == cluster_track) & tracks.moving[row]
        return TrackerUpdate(bool(jumped), tracks, cluster_track, cluster_moving)

    def _keep(self, alive: np.ndarray) -> None:
        if not alive.all():
            self._x, self._P, self._ids = self._x[alive], self._P[alive], self._ids[alive]
            self._hits, self._last_hit = self._hits[alive], self._last_hit[alive]
            self._extent, self._static = self._extent[alive], self._static[alive]
            self._moving = self._moving[alive]
            self._snapshot = None

    def drop(self, track_ids: Any) -> None:
        """Delete the tracks with these ids (unknown ids are ignored): a track the
        measurement contradicts (pcmpc.perception.pipeline: its predicted place is seen
        empty) should not coast on."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        if ids.size and self._ids.size:
            self._keep(~np.isin(self._ids, ids))

    @property
    def tracks(self) -> TrackSet:
        """The current tracks (copies, made once per update), odometry frame."""
        if self._snapshot is None:
            self._snapshot = self._make_snapshot()
        return self._snapshot

    def _make_snapshot(self) -> TrackSet:
        cfg = self.config
        n = self._ids.size
        confirmed = np.empty(n, dtype=np.bool_)
        moving = np.empty(n, dtype=np.bool_)
        _status(self._x, self._P, self._hits, self._static, cfg.confirm_hits, cfg.moving_speed_mps, cfg.moving_chi2,
                cfg.moving_hold_factor, self._moving, confirmed, moving)
        self._moving = moving.copy()  # the hysteresis state: the flags of the last update
        v = self._x[:, 2:].copy()
        out = TrackSet(
            stamp_s=self._stamp,
            ids=self._ids.copy(),
            positions_m=self._x[:, :2].copy(),
            velocities_mps=v,
            covariances=self._P.copy(),
            extent_radius_m=self._extent.copy(),
            hits=self._hits.copy(),
            last_hit_s=self._last_hit.copy(),
            confirmed=confirmed,
            moving=moving,
            static_structure=self._static.copy(),
            accel_noise_mps2=cfg.accel_noise_mps2,
            k_sigma=cfg.k_sigma,
        )
        for f in ("ids", "positions_m", "velocities_mps", "covariances", "extent_radius_m", "hits",
                  "last_hit_s", "confirmed", "moving", "static_structure"):
            getattr(out, f).setflags(write=False)  # the snapshot is shared until the next update
        return out

    def predict(self, times_s: Any, body_pose: Pose2D | None = None, moving_only: bool = True) -> TrackPrediction:
        """``predict(self.tracks, ...)``, by default of the moving tracks only (the
        static ones stay in the cloud as points)."""
        tracks = self.tracks
        if moving_only:
            tracks = tracks.select(tracks.moving)
        return predict(tracks, times_s, body_pose)
