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
from ._grid import net_mask
from ._validate import points_2d, positive_float, stamp
from .config import MemoryConfig
from .types import FULL_CIRCLE_SLACK_RAD, TWO_PI, FieldOfView, Pose2D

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
        rmin = scan.range_min_m
        rmax = min(scan.range_max_m, fov.range_max_m)
        radius = np.full(r.shape, -1.0)
        kinds = np.zeros(r.shape, dtype=np.int8)
        with np.errstate(invalid="ignore"):
            nan = np.isnan(r)
            short = ~nan & (r < rmin)
            free = ~nan & ~short & (r > rmax)
            ret = ~nan & ~short & ~free
        radius[short], kinds[short] = rmin, SectorKind.SHORT
        radius[free], kinds[free] = rmax, SectorKind.FREE
        radius[ret], kinds[ret] = r[ret], SectorKind.RETURN
        inc = scan.angle_increment_rad
        beam = scan.angle_min_rad + inc * np.arange(r.size)
        return cls._build(scan.angle_min_rad - 0.5 * inc, inc, radius, kinds, beam, fov, sensor_pose)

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
            return cls(float(lo), edges, r, k, b, closed, sensor_pose)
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
        if cap_m is None and math.isfinite(dmax):
            cap_m = dmax + math.hypot(self.sensor_pose.x_m, self.sensor_pose.y_m) + s
        key = (s, rho, cap_m)
        full = self._cache.get(key)
        if full is None:
            full = self._boundary(s, rho, math.inf if cap_m is None else cap_m)
            if len(self._cache) >= 4:  # a few (spacing, radius, cap) triples are in use at a time
                self._cache.clear()
            self._cache[key] = full
        if math.isinf(dmax) or len(full) == 0:
            return full
        near = (full.points_m[:, 0] ** 2 + full.points_m[:, 1] ** 2) <= dmax * dmax
        return Boundary(full.points_m[near], full.normals[near], full.corner[near], s)

    def boundary_points(self, spacing_m: float, self_radius_m: float = 0.0,
                        max_distance_m: float = math.inf) -> np.ndarray:
        """``boundary(...).points_m``: (K, 2), metres, body frame."""
        return self.boundary(spacing_m, self_radius_m, max_distance_m).points_m

    def _boundary(self, s: float, rho: float, cap_m: float) -> Boundary:
        r = np.minimum(self.radii_m, cap_m)
        arc_mode = np.where(self.kinds == SectorKind.RETURN, 1, 0).astype(np.int8)
        arc_mode[self.radii_m >= cap_m] = 2  # capped arcs lie beyond the distance asked for
        n = r.size
        widths = np.diff(self.edges_rad)
        rr = np.maximum(r, 0.0)
        steps = np.abs(np.diff(np.concatenate(([rr[-1] if (self.closed and n) else 0.0], rr, [0.0]))))
        total = float(np.sum(rr * widths) + steps.sum() + TWO_PI * rho)
        pieces = 2 * n + 2
        cap = int(total / s) + 8 * pieces + 16
        buf_p = np.empty((cap, 2))
        buf_n = np.empty((cap, 2))
        buf_c = np.empty(cap, dtype=np.bool_)
        hits = np.empty(2 * pieces + 4)
        o = self.sensor_pose.inverse()  # the body origin in the sensor frame
        m = K.boundary_sensor(self.start_rad, self.edges_rad, r, arc_mode, self.beam_rad,
                              self.closed, o.x_m, o.y_m, rho, s, buf_p, buf_n, buf_c, hits)
        pts = self.sensor_pose.apply(buf_p[:m])
        nrm = self.sensor_pose.rotate(buf_n[:m])
        return Boundary(pts, nrm, buf_c[:m].copy(), s)


@dataclass
class _Stored:
    stamp_s: float
    pose: Pose2D  # T_odom_body at the measurement
    region: ObservedRegion


class ObservedMemory:
    """The union of the regions observed in the last ``memory_s`` seconds, each stored with
    the odometry pose of the body when it was observed, queried in the current body frame.

    Regions are retained at least ``region_interval_s`` apart (a new region replaces the
    newest one while that is less than the interval after its predecessor), so the
    newest region is always the latest; the current self disc always belongs to the union.
    """

    def __init__(self, config: MemoryConfig | None = None, *, time_jump_tolerance_s: float = 0.05):
        self.config = MemoryConfig() if config is None else config
        if not isinstance(self.config, MemoryConfig):
            raise ValueError(f"config must be a MemoryConfig, got {type(config).__name__}")
        self.time_jump_tolerance_s = positive_float("time_jump_tolerance_s", time_jump_tolerance_s, allow_zero=True)
        self._stored: list[_Stored] = []
        self._last_stamp = -math.inf

    def reset(self) -> None:
        """Forget every region."""
        self._stored.clear()
        self._last_stamp = -math.inf

    def __len__(self) -> int:
        return len(self._stored)

    @property
    def stamps_s(self) -> np.ndarray:
        """Stamps of the stored regions, (R,), seconds, oldest first."""
        return np.array([e.stamp_s for e in self._stored])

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
        entry = _Stored(t, odom_pose, region)
        st = self._stored
        # the newest entry is provisional until it is region_interval_s after the one
        # before it: retained regions are >= the interval apart, the newest is current
        if len(st) >= 2 and st[-1].stamp_s - st[-2].stamp_s < self.config.region_interval_s:
            st[-1] = entry
        else:
            st.append(entry)
        horizon = t - self.config.memory_s
        while st and st[0].stamp_s < horizon:
            st.pop(0)
        return jumped

    def _relative(self, pose_now: Pose2D) -> list[Pose2D]:
        """T_bodyk_bodynow for every stored region k."""
        return [e.pose.inverse().compose(pose_now) for e in self._stored]

    def contains(self, points_body: Any, pose_now: Pose2D, self_radius_m: float = 0.0) -> np.ndarray:
        """Which points (P, 2) of the current body frame (body at ``pose_now`` in the
        odometry frame) are in the union (each region with its self disc, plus the current
        self disc). (P,) bool."""
        pts = points_2d("points_body", points_body)
        rho = positive_float("self_radius_m", self_radius_m, allow_zero=True)
        out = (pts[:, 0] ** 2 + pts[:, 1] ** 2) <= rho * rho
        for rel, e in zip(self._relative(pose_now), self._stored):
            out |= e.region._contains(rel.apply(pts), rho)
        return out

    def boundary(self, pose_now: Pose2D, spacing_m: float, self_radius_m: float = 0.0,
                 max_distance_m: float = math.inf) -> Boundary:
        """Samples of the union's boundary, current body frame: each region's boundary
        samples (and the current self disc's) whose outside is covered by no other member
        of the union. The same covering guarantee as ObservedRegion.boundary at spacing_m
        (every boundary point within spacing_m / 2 of a sample or a return): members are
        sampled at 0.4 spacing_m and the union thinned by a spacing net of 0.1 spacing_m.
        A point c of the union's boundary lies on a member's piece between two samples at
        most 0.4 s apart; where members cross, the sample on the uncovered side is kept,
        so c is within 0.4 s of a kept sample, which is within 0.1 s of a net point. The
        price: about 2.5 times the samples of one region of the same size."""
        if not isinstance(pose_now, Pose2D):
            raise ValueError(f"pose_now must be a Pose2D, got {type(pose_now).__name__}")
        s = positive_float("spacing_m", spacing_m)
        rho = positive_float("self_radius_m", self_radius_m, allow_zero=True)
        dmax = float(max_distance_m)
        if not dmax > 0.0:
            raise ValueError(f"max_distance_m must be > 0, got {max_distance_m!r}")
        rels = self._relative(pose_now)
        pts_l, nrm_l, cor_l, own_l = [], [], [], []
        for k, (rel, e) in enumerate(zip(rels, self._stored)):
            back = rel.inverse()  # T_bodynow_bodyk
            cap = math.inf
            if math.isfinite(dmax):
                # whole metres, so that the member's cached samples serve many queries
                sp = e.region.sensor_pose
                cap = float(math.ceil(dmax + math.hypot(rel.x_m, rel.y_m) + math.hypot(sp.x_m, sp.y_m) + s))
            b = e.region._cached_boundary(MEMBER_SPACING * s, rho, math.inf, cap)
            p = back.apply(b.points_m)
            near = (p[:, 0] ** 2 + p[:, 1] ** 2) <= dmax * dmax
            pts_l.append(p[near])
            nrm_l.append(back.rotate(b.normals[near]))
            cor_l.append(b.corner[near])
            own_l.append(np.full(int(near.sum()), k, dtype=np.int64))
        if rho > 0.0:
            n = max(8, int(math.ceil(TWO_PI * rho / (MEMBER_SPACING * s))))
            a = TWO_PI * np.arange(n) / n
            ring = np.column_stack((np.cos(a), np.sin(a)))
            pts_l.append(rho * ring)
            nrm_l.append(ring)
            cor_l.append(np.zeros(n, dtype=bool))
            own_l.append(np.full(n, -1, dtype=np.int64))
        if not pts_l:
            return _empty_boundary(s)
        pts = np.ascontiguousarray(np.concatenate(pts_l))
        nrm = np.ascontiguousarray(np.concatenate(nrm_l))
        cor = np.concatenate(cor_l)
        own = np.concatenate(own_l)
        n_reg = len(self._stored)
        rel_pose = np.array([[r.x_m, r.y_m, r.yaw_rad] for r in rels]).reshape(n_reg, 3)
        sen_pose = np.array([[e.region.sensor_pose.x_m, e.region.sensor_pose.y_m, e.region.sensor_pose.yaw_rad]
                             for e in self._stored]).reshape(n_reg, 3)
        e0 = np.array([e.region.start_rad for e in self._stored])
        sizes = [e.region.radii_m.size for e in self._stored]
        offs = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
        rel_flat = np.concatenate([e.region.edges_rad for e in self._stored]) if n_reg else np.zeros(0)
        rad_flat = np.concatenate([e.region.radii_m for e in self._stored]) if n_reg else np.zeros(0)
        closed = np.array([e.region.closed for e in self._stored], dtype=np.bool_)
        keep = np.empty(pts.shape[0], dtype=np.bool_)
        # the probe steps off the boundary by a length far above rounding (1e-12 m at
        # 10 m) and far below any feature of a region (a beam sector is > 1 mm wide at 1 m)
        eps = 1e-7
        K.union_uncovered(pts, nrm, own, rel_pose, sen_pose, e0, rel_flat, rad_flat, offs, closed, rho, eps, keep)
        pts, nrm, cor = pts[keep], nrm[keep], cor[keep]
        sel, _ = net_mask(np.ascontiguousarray(pts), NET_SPACING * s, 0)
        return Boundary(pts[sel], nrm[sel], cor[sel], s)

    def boundary_points(self, pose_now: Pose2D, spacing_m: float, self_radius_m: float = 0.0,
                        max_distance_m: float = math.inf) -> np.ndarray:
        """``boundary(...).points_m``: (K, 2), metres, current body frame."""
        return self.boundary(pose_now, spacing_m, self_radius_m, max_distance_m).points_m

