"""Field of view and unknown space: the region a scan has observed to be free, its
boundary with unknown space as points the OCP can keep a distance from, and a memory of
observed regions.

Beam semantics (ROS REP 117), beam i standing for the sector of one angle increment
centred on its bearing:

* finite range in [range_min, range_max]: a return; free up to it (what lies behind is
  unknown; the return itself is a cloud point);
* +inf, or a finite range above range_max: no return within range_max; free up to range_max;
* -inf, or a finite range below range_min: something closer than range_min; free only up
  to range_min;
* NaN: no information; the sector is unknown.

Bearings outside the field of view are unknown. The vehicle's own disc (radius
``self_radius_m`` around the body origin) is known free: the body occupies it.

The crossing guarantee (``ObservedRegion.boundary``). Let O be the observed region (sector
region united with the self disc) and B the returned boundary points together with the
returns (the cloud points). Every point of the boundary of O lies within s/2 of a point of
B, s = spacing_m: each boundary piece is sampled with consecutive samples at most s apart
along it (so any point of the piece is within s/2 of a sample), and a return's arc is
left out only when the return itself is within s/2 of all of it. Now take positions
p_0, p_1, ... with p_0 in O, |p_{k+1} - p_k| < 2 (d_u - s/2), and |p_k - b| >= d_u for all k and
all b in B. Suppose some p_{k+1} is not in O while p_k is. The segment [p_k, p_{k+1}] then
crosses the boundary of O at some c, and |p_k - c| + |c - p_{k+1}| = |p_k - p_{k+1}| <
2 (d_u - s/2), so one end, say p, has |p - c| < d_u - s/2. With b in B within s/2 of c,
|p - b| < d_u: a contradiction. So every position stays in O. (The segment is only the
argument's device: the positions are what is constrained.) The OCP keeps d_s >= d_u from
the returns anyway; with ``max_distance_m`` finite the guarantee holds for positions
within max_distance_m - d_u of the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..cloud import LaserScan
from . import _region_kernels as K
from ..hashgrid import net_mask
from ._validate import points_2d, positive_float, stamp
from .config import MemoryConfig, UnknownSpaceConfig
from .types import FULL_CIRCLE_SLACK_RAD, TWO_PI, FieldOfView, Measurement, Pose2D

__all__ = ["ObservedRegion", "Boundary", "ObservedMemory", "SectorKind"]

#: the union's members are sampled at this fraction of the spacing, and thinned by a net
#: of NET_SPACING times it: 0.4 + 0.1 = 0.5 keeps the covering radius of one region
MEMBER_SPACING = 0.4
NET_SPACING = 0.1


class SectorKind:
    """Integer codes of ``ObservedRegion.kinds``."""

    UNKNOWN = 0  # NaN beam, or outside the field of view
    FREE = 1  # no return within range_max: free up to range_max
    SHORT = 2  # something closer than range_min: free up to range_min
    RETURN = 3  # an obstacle return: free up to it


@dataclass(frozen=True)
class Boundary:
    """Samples of the observed/unknown boundary.

    points_m: (K, 2), metres, in the frame asked for (body frame). normals: (K, 2) unit
    vectors pointing out of the observed region (into unknown space). corner: (K,) bool,
    True for a sample at the end of a boundary piece (a corner: the normal is one side's).
    spacing_m: every boundary point is within spacing_m / 2 of a sample or of a return.
    """

    points_m: np.ndarray
    normals: np.ndarray
    corner: np.ndarray
    spacing_m: float

    def __len__(self) -> int:
        return int(self.points_m.shape[0])


def _empty_boundary(spacing: float) -> Boundary:
    return Boundary(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=bool), spacing)


@dataclass(frozen=True)
class ObservedRegion:
    """The known-free region of one measurement, star-shaped around the sensor.

    Sector k covers sensor-frame bearings [start_rad + edges_rad[k], start_rad +
    edges_rad[k + 1]] (edges_rad: (K + 1,), increasing from 0, last <= 2 pi) and ranges
    [0, radii_m[k]] (radii_m: (K,), metres, -1 for unknown); kinds: (K,) SectorKind codes;
    beam_rad: (K,) bearing of the sector's beam (of its return for RETURN sectors).
    closed: the sectors go all the way round. sensor_pose: T_body_sensor.
    Build with ``from_scan`` or ``from_points``.
    """

    start_rad: float
    edges_rad: np.ndarray
    radii_m: np.ndarray
    kinds: np.ndarray
    beam_rad: np.ndarray
    closed: bool
    sensor_pose: Pose2D = Pose2D()
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        e = np.ascontiguousarray(self.edges_rad, dtype=float)
        r = np.ascontiguousarray(self.radii_m, dtype=float)
        k = np.ascontiguousarray(self.kinds, dtype=np.int8)
        b = np.ascontiguousarray(self.beam_rad, dtype=float)
        n = r.shape[0]
        if e.shape != (n + 1,) or k.shape != (n,) or b.shape != (n,):
            raise ValueError(f"region: edges_rad must have shape (K + 1,) and radii_m, kinds, beam_rad (K,), "
                             f"got {e.shape}, {r.shape}, {k.shape}, {b.shape}")
        if n and (e[0] != 0.0 or np.any(np.diff(e) < 0.0) or e[-1] > TWO_PI + 1e-12):
            raise ValueError("region.edges_rad must increase from 0 to at most 2 pi")
        for a in (e, r, k, b):
            a.setflags(write=False)
        object.__setattr__(self, "edges_rad", e)
        object.__setattr__(self, "radii_m", r)
        object.__setattr__(self, "kinds", k)
        object.__setattr__(self, "beam_rad", b)
        object.__setattr__(self, "closed", bool(self.closed))
        object.__setattr__(self, "_widths", np.diff(e))
        object.__setattr__(self, "_return_mode", np.where(k == SectorKind.RETURN, 1, 0).astype(np.int8))

    @classmethod
    def _trusted(cls, start, edges, radii, kinds, beam, closed, sensor_pose) -> "ObservedRegion":
        """A region from arrays built here (the per-scan path: no re-validation)."""
        out = object.__new__(cls)
        for name, a in (("edges_rad", edges), ("radii_m", radii), ("kinds", kinds), ("beam_rad", beam)):
            a.setflags(write=False)
            object.__setattr__(out, name, a)
        object.__setattr__(out, "start_rad", start)
        object.__setattr__(out, "closed", bool(closed))
        object.__setattr__(out, "sensor_pose", sensor_pose)
        object.__setattr__(out, "_cache", {})
        object.__setattr__(out, "_widths", np.diff(edges))
        object.__setattr__(out, "_return_mode", np.where(kinds == SectorKind.RETURN, 1, 0).astype(np.int8))
        return out

    # ---- construction ----------------------------------------------------------------
    @classmethod
    def from_scan(cls, scan: LaserScan, fov: FieldOfView | None = None, sensor_pose: Pose2D = Pose2D()) -> "ObservedRegion":
        """The observed region of a scan (beam semantics in the module docstring), clipped
        to ``fov`` (default FieldOfView.from_scan: the beams' own sectors); a finite
        fov.range_max_m below the scan's caps every sector (returns beyond become free
        space up to it)."""
        if not isinstance(scan, LaserScan):
            raise ValueError(f"scan must be a LaserScan, got {type(scan).__name__}")
        if fov is None:
            fov = FieldOfView.from_scan(scan)
        r = scan.ranges_m
        radius = np.empty(r.shape)
        kinds = np.empty(r.shape, dtype=np.int8)
        K.classify_beams(r, scan.range_min_m, min(scan.range_max_m, fov.range_max_m), radius, kinds)
        inc = scan.angle_increment_rad
        beam = scan.angle_min_rad + inc * np.arange(r.size)
        return cls._build(scan.angle_min_rad - 0.5 * inc, inc, radius, kinds, beam, fov, sensor_pose)

    @classmethod
    def from_measurement(cls, measurement: Measurement, angle_increment_rad: float | None = None, *,
                         empty_is_free: bool = False) -> "ObservedRegion":
        """The observed region of a stamped Measurement: ``from_scan`` for a LaserScan,
        ``from_points`` (bins of angle_increment_rad, required) for a point cloud."""
        if not isinstance(measurement, Measurement):
            raise ValueError(f"measurement must be a Measurement, got {type(measurement).__name__}")
        if measurement.is_scan:
            return cls.from_scan(measurement.data, measurement.fov, measurement.sensor_pose)
        if angle_increment_rad is None:
            raise ValueError("angle_increment_rad is required for a point-cloud measurement")
        return cls.from_points(measurement.data, measurement.fov, angle_increment_rad,
                               empty_is_free=empty_is_free, sensor_pose=measurement.sensor_pose)

    @classmethod
    def from_points(cls, points_sensor: Any, fov: FieldOfView, angle_increment_rad: float, *,
                    empty_is_free: bool = False, sensor_pose: Pose2D = Pose2D()) -> "ObservedRegion":
        """The observed region of a point cloud (sensor frame, (P, 2|3)): the field of view
        split into bins of ``angle_increment_rad``; a bin's nearest point in range is its
        return; a bin without points is free up to range_max if ``empty_is_free`` (a sensor
        that reports every ray, e.g. a depth image projected to 2D) else unknown."""
        pts = points_2d("points_sensor", points_sensor)
        inc = positive_float("angle_increment_rad", angle_increment_rad)
        if not isinstance(fov, FieldOfView):
            raise ValueError(f"fov must be a FieldOfView, got {type(fov).__name__}")
        n = max(1, int(math.ceil(fov.span_rad / inc - 1e-9)))
        rng = np.hypot(pts[:, 0], pts[:, 1])
        bearing = np.arctan2(pts[:, 1], pts[:, 0])
        rel = (bearing - fov.angle_min_rad) % TWO_PI
        ok = (rel <= fov.span_rad) & (rng >= fov.range_min_m) & (rng <= fov.range_max_m)
        idx = np.minimum((rel[ok] / inc).astype(np.int64), n - 1)
        best = np.full(n, np.inf)
        np.minimum.at(best, idx, rng[ok])
        beam = fov.angle_min_rad + inc * (np.arange(n) + 0.5)
        hit = np.isfinite(best)
        if hit.any():
            # the bearing of each bin's nearest point (its return)
            order = np.lexsort((rng[ok], idx))
            first = np.unique(idx[order], return_index=True)[1]
            beam[idx[order][first]] = bearing[ok][order][first]
        radius = np.where(hit, best, fov.range_max_m if empty_is_free else -1.0)
        kinds = np.where(hit, SectorKind.RETURN, SectorKind.FREE if empty_is_free else SectorKind.UNKNOWN).astype(np.int8)
        return cls._build(fov.angle_min_rad, inc, radius, kinds, beam, fov, sensor_pose)

    @classmethod
    def _build(cls, lo, inc, radius, kinds, beam, fov, sensor_pose) -> "ObservedRegion":
        """Sectors [lo + i inc, lo + (i + 1) inc] (capped at 2 pi in total, earlier beams
        first), intersected with the field of view's bearings."""
        n = radius.size
        width = min(n * inc, TWO_PI)
        if n == 0:
            return cls(lo, np.zeros(1), np.zeros(0), np.zeros(0, np.int8), np.zeros(0), False, sensor_pose)
        base = np.minimum(inc * np.arange(n + 1), width)
        cuts = [base]
        own = abs(fov.angle_min_rad - lo) <= 1e-12 and fov.span_rad >= width - 1e-12
        if own:  # the scan's own field of view: the beams' sectors as they are
            r, k, b = radius.astype(float), kinds.astype(np.int8), beam
            edges = base[: n + 1]
            closed = width >= TWO_PI - FULL_CIRCLE_SLACK_RAD
            if closed:
                edges = edges.copy()
                edges[-1] = TWO_PI
            return cls._trusted(float(lo), edges, r, k, b, closed, sensor_pose)
        if not fov.is_full_circle:
            a = (fov.angle_min_rad - lo) % TWO_PI
            for start in (a - TWO_PI, a):
                cuts.append(np.clip([start, start + fov.span_rad], 0.0, width))
        edges = np.unique(np.concatenate(cuts))
        if edges.size < 2:
            edges = np.array([0.0, width])
        mid = 0.5 * (edges[:-1] + edges[1:])
        sec = np.minimum((mid / inc).astype(np.int64), n - 1)
        r, k, b = radius[sec].astype(float), kinds[sec], beam[sec]
        if not fov.is_full_circle:
            inside = fov.contains_bearing(lo + mid)
            r = np.where(inside, r, -1.0)
            k = np.where(inside, k, SectorKind.UNKNOWN).astype(np.int8)
        closed = width >= TWO_PI - FULL_CIRCLE_SLACK_RAD
        if closed:
            edges[-1] = TWO_PI
        return cls(float(lo), edges - edges[0], r, k, b, closed, sensor_pose)

    # ---- queries ---------------------------------------------------------------------
    def contains(self, points_body: Any, self_radius_m: float = 0.0) -> np.ndarray:
        """Which body-frame points (P, 2) lie in the observed region united with the self
        disc of radius self_radius_m (closed sets: the boundary counts as observed). (P,) bool."""
        pts = points_2d("points_body", points_body)
        rho = positive_float("self_radius_m", self_radius_m, allow_zero=True)
        return self._contains(pts, rho)

    def _contains(self, pts: np.ndarray, rho: float) -> np.ndarray:
        out = np.empty(pts.shape[0], dtype=np.bool_)
        p = self.sensor_pose
        K.contains_body(pts, p.x_m, p.y_m, p.yaw_rad, self.start_rad, self.edges_rad, self.radii_m,
                        self.closed, rho, out)
        return out

    def boundary(self, spacing_m: float, self_radius_m: float = 0.0,
                 max_distance_m: float = math.inf) -> Boundary:
        """Samples of the boundary between the observed region (with the self disc) and
        unknown space, body frame; obstacle arcs covered by their return are left out (see
        the module docstring for the guarantee). Samples farther than max_distance_m from
        the body origin are dropped."""
        s = positive_float("spacing_m", spacing_m)
        rho = positive_float("self_radius_m", self_radius_m, allow_zero=True)
        dmax = float(max_distance_m)
        if not dmax > 0.0:
            raise ValueError(f"max_distance_m must be > 0, got {max_distance_m!r}")
        return self._cached_boundary(s, rho, dmax)

    def _cached_boundary(self, s: float, rho: float, dmax: float, cap_m: float | None = None) -> Boundary:
        """Boundary samples within dmax of the body origin (trusted arguments). Sectors
        are first capped at ``cap_m`` from the sensor (default: just beyond dmax from the
        body): the capped region has the same boundary within dmax of the body, and far
        arcs (30 m of range_max) are never sampled."""
        if cap_m is None:
            cap_m = dmax + math.hypot(self.sensor_pose.x_m, self.sensor_pose.y_m) + s if math.isfinite(dmax) else math.inf
        key = (s, rho, dmax, cap_m)
        out = self._cache.get(key)
        if out is None:
            out = self._boundary(s, rho, cap_m, dmax)
            if len(self._cache) >= 4:  # a few (spacing, radius, distance, cap) are in use at a time
                self._cache.clear()
            self._cache[key] = out
        return out

    def boundary_points(self, spacing_m: float, self_radius_m: float = 0.0,
                        max_distance_m: float = math.inf) -> np.ndarray:
        """``boundary(...).points_m``: (K, 2), metres, body frame."""
        return self.boundary(spacing_m, self_radius_m, max_distance_m).points_m

    def _boundary(self, s: float, rho: float, cap_m: float, dmax: float) -> Boundary:
        n = self.radii_m.size
        # a first guess of the sample count (the kernel says when it is too small)
        reach = min(cap_m, float(self.radii_m.max(initial=0.0)))
        cap = int((reach * (self.edges_rad[-1] if n else 0.0) + TWO_PI * rho) / s) + 4 * n + 1024
        hits = np.empty(4 * n + 8)
        p = self.sensor_pose
        while True:
            buf_p = np.empty((cap, 2))
            buf_n = np.empty((cap, 2))
            buf_c = np.empty(cap, dtype=np.bool_)
            m = K.boundary_body(self.start_rad, self.edges_rad, self.radii_m, self._return_mode, self.beam_rad,
                                self.closed, p.x_m, p.y_m, p.yaw_rad, rho, s, cap_m, dmax, buf_p, buf_n, buf_c, hits)
            if m >= 0:
                return Boundary(buf_p[:m].copy(), buf_n[:m].copy(), buf_c[:m].copy(), s)
            cap *= 4


@dataclass
class _Member:
    """A remembered region with its boundary samples in the odometry frame and, per sample,
    which other member covers the sample's outside (-1: none, it is on the union's
    boundary as far as the stored members go)."""

    uid: int
    stamp_s: float
    pose: Pose2D  # T_odom_body at the measurement
    region: ObservedRegion
    cap_m: float = 0.0  # sectors capped at this range from the sensor when sampled
    pts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    nrm: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    cover: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


#: the probe steps off the boundary by a length far above rounding (1e-12 m at 10 m) and
#: far below any feature of a region (a beam sector is > 1 mm wide at 1 m)
PROBE_M = 1e-7
#: members are sampled out to max_distance_m plus this from where they were observed; a
#: member is sampled again (farther) once the vehicle has moved beyond it
CAP_MARGIN_M = 2.0


class ObservedMemory:
    """The union of the regions observed in the last ``memory_s`` seconds, each stored with
    the odometry pose of the body when it was observed, queried in the current body frame.

    Regions are retained at least ``region_interval_s`` apart (a new region replaces the
    newest one while that is less than the interval after its predecessor), so the
    newest region is always the latest; the current self disc always belongs to the union.

    The union's boundary is kept incrementally: coverage between stored regions does not
    depend on where the vehicle is now, so each member's samples carry the member that
    covers them, updated when a region arrives (its samples against the others, the
    others' uncovered samples against it) or leaves (the samples it covered are checked
    again). A query only transforms the uncovered samples and closes them around the
    current self disc. ``unknown_space`` gives the default spacing, self radius and
    distance of the boundary queries (a query with other values re-samples every member).
    """

    def __init__(self, config: MemoryConfig | None = None, unknown_space: UnknownSpaceConfig | None = None, *,
                 time_jump_tolerance_s: float = 0.05):
        self.config = MemoryConfig() if config is None else config
        if not isinstance(self.config, MemoryConfig):
            raise ValueError(f"config must be a MemoryConfig, got {type(config).__name__}")
        self.unknown_space = UnknownSpaceConfig() if unknown_space is None else unknown_space
        if not isinstance(self.unknown_space, UnknownSpaceConfig):
            raise ValueError(f"unknown_space must be an UnknownSpaceConfig, got {type(unknown_space).__name__}")
        self.time_jump_tolerance_s = positive_float("time_jump_tolerance_s", time_jump_tolerance_s, allow_zero=True)
        us = self.unknown_space
        # (spacing, the remembered regions' self radius, distance); the current self disc's
        # radius is us.self_radius_m (or the query's).
        self._key = (us.boundary_spacing_m, self._member_radius(us.self_radius_m), us.max_distance_m)
        self._members: list[_Member] = []  # retained, oldest first
        self._transient: _Member | None = None  # the newest region
        self._packed: dict = {}  # packed region tables per tuple of member uids
        self._next_uid = 0
        self._last_stamp = -math.inf

    def _member_radius(self, rho: float) -> float:
        """The self disc a remembered region is united with: rho, or none when
        unknown_space.remembered_self_discs is off (UnknownSpaceConfig)."""
        return rho if self.unknown_space.remembered_self_discs else 0.0

    def reset(self) -> None:
        """Forget every region."""
        self._members.clear()
        self._transient = None
        self._last_stamp = -math.inf

    def _all(self) -> list[_Member]:
        return self._members + ([self._transient] if self._transient is not None else [])

    def __len__(self) -> int:
        return len(self._all())

    @property
    def stamps_s(self) -> np.ndarray:
        """Stamps of the stored regions, (R,), seconds, oldest first."""
        return np.array([m.stamp_s for m in self._all()])

    def add(self, region: ObservedRegion, odom_pose: Pose2D, stamp_s: float) -> bool:
        """Remember ``region`` observed at ``stamp_s`` from body pose ``odom_pose``
        (T_odom_body). Returns True if the stamp jumped backwards (by more than the
        tolerance) and the memory was cleared first."""
        if not isinstance(region, ObservedRegion):
            raise ValueError(f"region must be an ObservedRegion, got {type(region).__name__}")
        if not isinstance(odom_pose, Pose2D):
            raise ValueError(f"odom_pose must be a Pose2D, got {type(odom_pose).__name__}")
        t = stamp("stamp_s", stamp_s)
        jumped = t < self._last_stamp - self.time_jump_tolerance_s
        if jumped:
            self.reset()
        t = max(t, self._last_stamp)
        self._last_stamp = t
        st = self._members
        # the newest region is transient until it is region_interval_s after the last
        # retained one: then it is retained and the new one becomes the transient
        if self._transient is not None:
            if not st or self._transient.stamp_s - st[-1].stamp_s >= self.config.region_interval_s:
                self._insert(self._transient, cover_known=True)
            self._transient = None
        horizon = t - self.config.memory_s
        while st and st[0].stamp_s < horizon:
            self._remove(st[0])
        member = _Member(self._next_uid, t, odom_pose, region)
        self._next_uid += 1
        self._sample(member, self._key, odom_pose)
        # the transient's samples against the retained regions (kept until it leaves)
        member.cover = self._cover(member.pts, member.nrm, member.uid, st)
        self._transient = member
        return jumped

    # ---- incremental coverage ------------------------------------------------------------
    def _sample(self, m: _Member, key: tuple, pose_now: Pose2D) -> None:
        """(Re)compute m's boundary samples (odometry frame) far enough for a query at pose_now."""
        s, rho, dmax = key
        sp = m.region.sensor_pose
        need = dmax + math.hypot(pose_now.x_m - m.pose.x_m, pose_now.y_m - m.pose.y_m) + math.hypot(sp.x_m, sp.y_m) + s
        m.cap_m = need + CAP_MARGIN_M if math.isfinite(need) else math.inf
        b = m.region._cached_boundary(MEMBER_SPACING * s, rho, math.inf, None if math.isinf(m.cap_m) else m.cap_m)
        m.pts = m.pose.apply(b.points_m)
        m.nrm = m.pose.rotate(b.normals)
        m.cover = np.full(m.pts.shape[0], -1, dtype=np.int64)

    def _tables(self, members: list[_Member], frame: Pose2D | None = None):
        """Packed region arrays of ``members`` for the kernels; frame_pose maps the points'
        frame (odometry, or the body at ``frame`` = T_odom_frame) into each member's body.
        The pose-independent part is cached per list of members (it is packed often)."""
        key = tuple(m.uid for m in members)
        packed = self._packed.get(key)
        if packed is None:
            n = len(members)
            fp = np.empty((n, 3))
            sp = np.empty((n, 3))
            for i, m in enumerate(members):
                rel = m.pose.inverse()
                fp[i] = (rel.x_m, rel.y_m, rel.yaw_rad)
                p = m.region.sensor_pose
                sp[i] = (p.x_m, p.y_m, p.yaw_rad)
            e0 = np.array([m.region.start_rad for m in members])
            offs = np.zeros(n + 1, dtype=np.int64)
            offs[1:] = np.cumsum([m.region.radii_m.size for m in members])
            rel_flat = np.concatenate([m.region.edges_rad for m in members]) if n else np.zeros(0)
            rad_flat = np.concatenate([m.region.radii_m for m in members]) if n else np.zeros(0)
            closed = np.array([m.region.closed for m in members], dtype=np.bool_)
            uids = np.array(key, dtype=np.int64)
            packed = (fp, sp, e0, rel_flat, rad_flat, offs, closed, uids)
            if len(self._packed) > 8:
                self._packed.clear()
            self._packed[key] = packed
        if frame is not None:
            fp = np.empty((len(members), 3))
            for i, m in enumerate(members):
                rel = m.pose.inverse().compose(frame)
                fp[i] = (rel.x_m, rel.y_m, rel.yaw_rad)
            packed = (fp,) + packed[1:]
        return packed

    def _cover(self, pts, nrm, owner: Any, members: list[_Member], frame: Pose2D | None = None) -> np.ndarray:
        """uid of a member covering each sample's outside (-1: none); owner: the uid to skip
        (an int for all samples, or an (n,) array)."""
        out = np.full(pts.shape[0], -1, dtype=np.int64)
        if members and pts.shape[0]:
            own = np.broadcast_to(np.asarray(owner, dtype=np.int64), (pts.shape[0],)).copy()
            K.cover_index(np.ascontiguousarray(pts), np.ascontiguousarray(nrm), own, *self._tables(members, frame),
                          self._key[1], PROBE_M, out)
        return out

    def _recheck(self, members: list[_Member], select, against: list[_Member]) -> None:
        """One kernel call for the selected samples of several members: cover[sel] against
        ``against``; select(m) gives the indices of m's samples to check."""
        picks = [(m, select(m)) for m in members]
        picks = [(m, i) for m, i in picks if i.size]
        if not picks:
            return
        pts = np.concatenate([m.pts[i] for m, i in picks])
        nrm = np.concatenate([m.nrm[i] for m, i in picks])
        own = np.concatenate([np.full(i.size, m.uid, dtype=np.int64) for m, i in picks])
        cov = self._cover(pts, nrm, own, against)
        at = 0
        for m, i in picks:
            m.cover[i] = cov[at:at + i.size]
            at += i.size

    def _insert(self, m: _Member, cover_known: bool = False) -> None:
        """Retain m: its samples against the retained regions (unless already done), and
        the retained regions' uncovered samples against it."""
        if not cover_known:
            m.cover = self._cover(m.pts, m.nrm, m.uid, self._members)
        others = self._members + ([self._transient] if self._transient not in (None, m) else [])
        self._recheck(others, lambda e: np.flatnonzero(e.cover < 0), [m])
        self._members.append(m)

    def _remove(self, m: _Member) -> None:
        """Drop a retained region; the samples it covered (the transient's too) are checked again."""
        self._members.remove(m)
        self._recheck(self._all(), lambda e: np.flatnonzero(e.cover == m.uid), self._members)

    @staticmethod
    def _needs_resample(m: _Member, pose_now: Pose2D, dmax: float, s: float) -> bool:
        sp = m.region.sensor_pose
        need = dmax + math.hypot(pose_now.x_m - m.pose.x_m, pose_now.y_m - m.pose.y_m) + math.hypot(sp.x_m, sp.y_m) + s
        return need > m.cap_m

    def _rebuild(self, key: tuple, pose_now: Pose2D) -> None:
        members, self._members = self._members, []
        self._key = key
        for m in members:
            self._sample(m, key, pose_now)
            self._insert(m)
        if self._transient is not None:
            self._resample_transient(pose_now)

    def _resample_transient(self, pose_now: Pose2D) -> None:
        m = self._transient
        self._sample(m, self._key, pose_now)
        m.cover = self._cover(m.pts, m.nrm, m.uid, self._members)

    # ---- queries -----------------------------------------------------------------------
    def contains(self, points_body: Any, pose_now: Pose2D, self_radius_m: float = 0.0) -> np.ndarray:
        """Which points (P, 2) of the current body frame (body at ``pose_now`` in the
        odometry frame) are in the union (each region with its self disc, unless
        unknown_space.remembered_self_discs is off, plus the current self disc). (P,) bool."""
        pts = points_2d("points_body", points_body)
        if not isinstance(pose_now, Pose2D):
            raise ValueError(f"pose_now must be a Pose2D, got {type(pose_now).__name__}")
        rho = positive_float("self_radius_m", self_radius_m, allow_zero=True)
        out = (pts[:, 0] ** 2 + pts[:, 1] ** 2) <= rho * rho
        rho_m = self._member_radius(rho)
        for m in self._all():
            out |= m.region._contains(m.pose.inverse().compose(pose_now).apply(pts), rho_m)
        return out

    def boundary(self, pose_now: Pose2D, spacing_m: float | None = None, self_radius_m: float | None = None,
                 max_distance_m: float | None = None) -> Boundary:
        """Samples of the union's boundary in the current body frame (defaults from
        ``unknown_space``): the members' samples whose outside no other member covers,
        minus those inside the current self disc, plus the current self disc's circle where
        no member covers it. The same covering guarantee as ObservedRegion.boundary at
        spacing_m (every boundary point within spacing_m / 2 of a sample or a return):
        members are sampled at 0.4 spacing_m and the union thinned by a spacing net of
        0.1 spacing_m. A point c of the union's boundary lies on a member's piece between
        two samples at most 0.4 s apart; where members cross, the sample on the uncovered
        side is kept, so c is within 0.4 s of a kept sample, which is within 0.1 s of a
        net point. The price: about 2.5 times the samples of one region of the same size.
        The returns of the remembered scans (the point memory) complete the guarantee."""
        if not isinstance(pose_now, Pose2D):
            raise ValueError(f"pose_now must be a Pose2D, got {type(pose_now).__name__}")
        s = self._key[0] if spacing_m is None else positive_float("spacing_m", spacing_m)
        rho = (self.unknown_space.self_radius_m if self_radius_m is None
               else positive_float("self_radius_m", self_radius_m, allow_zero=True))
        dmax = self._key[2] if max_distance_m is None else float(max_distance_m)
        if not dmax > 0.0:
            raise ValueError(f"max_distance_m must be > 0, got {max_distance_m!r}")
        key = (s, self._member_radius(rho), dmax)
        if key != self._key:
            self._rebuild(key, pose_now)
        for m in list(self._members):
            if self._needs_resample(m, pose_now, dmax, s):  # the vehicle moved beyond what m was sampled for
                self._remove(m)
                self._sample(m, key, pose_now)
                self._insert(m)
                self._members.sort(key=lambda e: e.uid)
        tr = self._transient
        if tr is not None and self._needs_resample(tr, pose_now, dmax, s):
            self._resample_transient(pose_now)
        ret_pts = np.concatenate([m.pts[m.cover < 0] for m in self._members] + [np.zeros((0, 2))])
        ret_nrm = np.concatenate([m.nrm[m.cover < 0] for m in self._members] + [np.zeros((0, 2))])
        if tr is not None and ret_pts.shape[0]:
            # the retained regions' boundary minus what the newest region covers
            free = self._cover(ret_pts, ret_nrm, -1, [tr]) < 0
            ret_pts, ret_nrm = ret_pts[free], ret_nrm[free]
        if tr is not None:
            ret_pts = np.concatenate((ret_pts, tr.pts[tr.cover < 0]))
            ret_nrm = np.concatenate((ret_nrm, tr.nrm[tr.cover < 0]))
        inv = pose_now.inverse()
        pts = inv.apply(ret_pts)
        nrm = inv.rotate(ret_nrm)
        probe = pts + PROBE_M * nrm
        keep = (pts[:, 0] ** 2 + pts[:, 1] ** 2 <= dmax * dmax) & (probe[:, 0] ** 2 + probe[:, 1] ** 2 > rho * rho)
        pts, nrm = pts[keep], nrm[keep]
        cor = np.zeros(pts.shape[0], dtype=bool)
        if rho > 0.0:
            n = max(8, int(math.ceil(TWO_PI * rho / (MEMBER_SPACING * s))))
            a = TWO_PI * np.arange(n) / n
            ring_n = np.column_stack((np.cos(a), np.sin(a)))
            ring = rho * ring_n
            free = self._cover(ring, ring_n, -1, self._all(), frame=pose_now) < 0
            pts = np.concatenate((pts, ring[free]))
            nrm = np.concatenate((nrm, ring_n[free]))
            cor = np.concatenate((cor, np.zeros(int(free.sum()), dtype=bool)))
        if pts.shape[0] == 0:
            return _empty_boundary(s)
        sel, _ = net_mask(np.ascontiguousarray(pts), NET_SPACING * s, 0)
        return Boundary(pts[sel], nrm[sel], cor[sel], s)

    def boundary_points(self, pose_now: Pose2D, spacing_m: float | None = None, self_radius_m: float | None = None,
                        max_distance_m: float | None = None) -> np.ndarray:
        """``boundary(...).points_m``: (K, 2), metres, current body frame."""
        return self.boundary(pose_now, spacing_m, self_radius_m, max_distance_m).points_m
