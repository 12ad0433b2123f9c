"""The vehicle's footprint: a circle, or a polygon covered by a few circles along the
body axis, so that the safety constraint stays a distance between points.

With a footprint, the safety distance d_s is the clearance of the *footprint*: each
covering circle (centre c_m, radius rho, in the body frame) must keep rho + d from every
cloud point, where d is the constraint distance (d_s plus the reduction spacing). The
union of the circles contains the polygon, so by the triangle inequality

    dist(polygon, o) >= min_m dist(disc_m, o) = min_m (|c_m - o| - rho) >= d

for every point o the constraint holds against. A circle footprint of radius 0 (the
default) is the paper's point vehicle: d_s is the clearance of the centre.

Covering (docs/design.md, "Footprints"): the polygon's extent along the body x axis is cut
into K slabs of equal width; circle m sits on the line y = y_c (the middle of the lateral
extent) at the middle of slab m, with the radius that reaches every point of the polygon
inside its slab (the largest distance to the polygon clipped to the slab, attained at a
vertex of the clipped polygon: a polygon vertex in the slab or an edge's crossing of the
slab's sides). One radius for all circles (the largest). K is the count among 1..4 ("a few") whose
union adds the least area to the polygon (the over-approximation), unless ``circles``
fixes it.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import choice, int_at_least, positive_float, real_array

__all__ = [
    "FootprintKind",
    "FootprintConfig",
    "Covering",
    "JACKAL_VERTICES_M",
    "polygon_area",
    "is_simple_polygon",
    "points_in_polygon",
    "distance_to_polygon",
]

#: the Clearpath Jackal's 0.508 x 0.430 m rectangle, centred on the base, counter-clockwise
JACKAL_VERTICES_M = ((0.254, 0.215), (-0.254, 0.215), (-0.254, -0.215), (0.254, -0.215))
#: the largest number of covering circles tried when deriving the count
MAX_CIRCLES = 4
#: largest accepted |vertex coordinate| (m): a footprint, not a map
_MAX_EXTENT_M = 100.0


class FootprintKind(str, enum.Enum):
    """The vehicle's shape in the horizontal plane."""

    CIRCLE = "circle"  # a disc of radius_m about the body origin (0: a point, the paper's)
    POLYGON = "polygon"  # vertices_m, covered by circles along the body x axis


def polygon_area(vertices: np.ndarray) -> float:
    """Signed area (m^2, > 0 counter-clockwise) of a polygon (V, 2) by the shoelace formula."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(a, b, p, eps: float) -> bool:
    return (min(a[0], b[0]) - eps <= p[0] <= max(a[0], b[0]) + eps
            and min(a[1], b[1]) - eps <= p[1] <= max(a[1], b[1]) + eps)


def _segments_touch(a, b, c, d, eps: float) -> bool:
    """Whether the closed segments ab and cd share a point (collinear overlaps included)."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if ((o1 > eps and o2 < -eps) or (o1 < -eps and o2 > eps)) and ((o3 > eps and o4 < -eps) or (o3 < -eps and o4 > eps)):
        return True
    return ((abs(o1) <= eps and _on_segment(a, b, c, eps)) or (abs(o2) <= eps and _on_segment(a, b, d, eps))
            or (abs(o3) <= eps and _on_segment(c, d, a, eps)) or (abs(o4) <= eps and _on_segment(c, d, b, eps)))


def is_simple_polygon(vertices: np.ndarray) -> bool:
    """True when no two edges of the closed polygon (V, 2) meet except adjacent edges at
    their shared vertex (and adjacent edges do not fold back onto each other)."""
    v = np.asarray(vertices, dtype=float)
    n = v.shape[0]
    if n < 3:
        return False
    scale = float(np.abs(v).max()) or 1.0
    eps = 1e-12 * scale * scale
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        if np.hypot(*(b - a)) <= 1e-9 * scale:
            return False  # repeated vertex
        for j in range(i + 1, n):
            c, d = v[j], v[(j + 1) % n]
            if j == i + 1 or (i == 0 and j == n - 1):
                # Adjacent: they share one vertex; they must not overlap beyond it.
                shared, p, q = (b, a, d) if j == i + 1 else (a, b, c)
                if abs(_orient(p, shared, q)) <= eps and np.dot(p - shared, q - shared) > 0.0:
                    return False
                continue
            if _segments_touch(a, b, c, d, eps):
                return False
    return True


def points_in_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Even-odd rule: (P,) bool, True for points (P, 2) inside the polygon (V, 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    v = np.asarray(vertices, dtype=float)
    inside = np.zeros(p.shape[0], dtype=bool)
    x, y = p[:, 0], p[:, 1]
    for i in range(v.shape[0]):
        (x1, y1), (x2, y2) = v[i], v[(i + 1) % v.shape[0]]
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < xc)
    return inside


def distance_to_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Euclidean distance (P,) from points (P, 2) to the closed polygon region (0 inside)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    v = np.asarray(vertices, dtype=float)
    best = np.full(p.shape[0], np.inf)
    for i in range(v.shape[0]):
        a, b = v[i], v[(i + 1) % v.shape[0]]
        ab = b - a
        t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(p - (a + t[:, None] * ab)).T))
    best[points_in_polygon(p, v)] = 0.0
    return best


def _slab_radius(vertices: np.ndarray, x0: float, x1: float, centre: np.ndarray) -> float:
    """The largest distance from centre to the part of the polygon with x in [x0, x1]:
    over the polygon's vertices in the slab and its edges' crossings of x = x0, x = x1."""
    best = 0.0
    n = vertices.shape[0]
    for i in range(n):
        a, b = vertices[i], vertices[(i + 1) % n]
        # The edge clipped to the slab (parametric), its end points are the candidates.
        lo, hi = 0.0, 1.0
        dx = b[0] - a[0]
        if dx == 0.0:
            if not (x0 <= a[0] <= x1):
                continue
        else:
            t0, t1 = (x0 - a[0]) / dx, (x1 - a[0]) / dx
            lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
            if lo > hi:
                continue
        for t in (lo, hi):
            q = a + t * (b - a)
            best = max(best, math.hypot(q[0] - centre[0], q[1] - centre[1]))
    return best


@dataclass(frozen=True)
class Covering:
    """Circles whose union contains the footprint: centres offsets_m (K, 2) in the body
    frame (x forward, y left, about the body origin the model predicts), one radius
    radius_m. For a circle footprint K = 1 and the offset is the origin."""

    offsets_m: np.ndarray
    radius_m: float

    @property
    def count(self) -> int:
        return int(self.offsets_m.shape[0])

    @property
    def reach_m(self) -> float:
        """The largest distance of a covered point from the body origin: max |c_m| + rho (m)."""
        return float(np.hypot(self.offsets_m[:, 0], self.offsets_m[:, 1]).max()) + self.radius_m

    @property
    def is_point(self) -> bool:
        """One circle of radius 0 at the origin: the paper's point vehicle."""
        return self.count == 1 and self.radius_m == 0.0 and not self.offsets_m.any()

    def centres(self, positions: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """Circle centres (S, K, 2) for body positions (S, >=2) and headings (S,) (rad)."""
        c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
        ox, oy = self.offsets_m[None, :, 0], self.offsets_m[None, :, 1]
        return np.stack([positions[:, None, 0] + c * ox - s * oy, positions[:, None, 1] + s * ox + c * oy], axis=-1)


def _cover(vertices: np.ndarray, count: int) -> Covering:
    """K = count circles along the body axis (module docstring)."""
    xmin, xmax = float(vertices[:, 0].min()), float(vertices[:, 0].max())
    yc = 0.5 * float(vertices[:, 1].min() + vertices[:, 1].max())
    width = (xmax - xmin) / count
    offsets = np.array([[xmin + (m + 0.5) * width, yc] for m in range(count)])
    radius = max(_slab_radius(vertices, xmin + m * width, xmin + (m + 1) * width, offsets[m]) for m in range(count))
    # A relative margin absorbs the rounding of the clipping (the cover must hold exactly).
    return Covering(offsets, radius * (1.0 + 1e-12) + 1e-12)


def _excess_area(vertices: np.ndarray, cover: Covering, samples: int = 200) -> float:
    """Area (m^2) of the union of the circles outside the polygon, on a regular grid."""
    r = cover.radius_m
    lo = cover.offsets_m.min(axis=0) - r
    hi = cover.offsets_m.max(axis=0) + r
    xs = np.linspace(lo[0], hi[0], samples)
    ys = np.linspace(lo[1], hi[1], samples)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    d2 = ((pts[:, None, :] - cover.offsets_m[None]) ** 2).sum(axis=2).min(axis=1)
    outside = (d2 <= r * r) & ~points_in_polygon(pts, vertices)
    cell = (xs[1] - xs[0]) * (ys[1] - ys[0])
    return float(outside.sum()) * cell


def _vertices(value: Any) -> tuple[tuple[float, float], ...]:
    arr = real_array("footprint.vertices_m", value)
    if arr.ndim == 1 and arr.size % 2 == 0:
        arr = arr.reshape(-1, 2)  # the flat row-major form (ROS parameters)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"footprint.vertices_m must have shape (V, 2) (or be a flat list of 2V numbers), "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"footprint.vertices_m must be finite, got {arr.tolist()}")
    if arr.size and float(np.abs(arr).max()) > _MAX_EXTENT_M:
        raise ValueError(f"footprint.vertices_m has a coordinate of {float(np.abs(arr).max()):.3g} m, more than "
                         f"{_MAX_EXTENT_M:g} m: a units error?")
    return tuple((float(x), float(y)) for x, y in arr)


@dataclass(frozen=True)
class FootprintConfig:
    """The vehicle's footprint (module docstring): ``kind`` circle (radius_m about the body
    origin; 0 = a point, the paper's and the default) or polygon (vertices_m, (V, 2) in the
    body frame, m, a simple polygon in either orientation; default the Jackal's
    0.508 x 0.430 m rectangle). circles: number of covering circles for a polygon (0 =
    derived: the least over-approximated area among 1..4). ``covering`` gives the circles.
    """

    kind: FootprintKind = FootprintKind.CIRCLE
    radius_m: float = 0.0
    vertices_m: Any = JACKAL_VERTICES_M
    circles: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", choice("footprint.kind", self.kind, FootprintKind))
        object.__setattr__(self, "radius_m", positive_float("footprint.radius_m", self.radius_m, allow_zero=True))
        if self.radius_m > _MAX_EXTENT_M:
            raise ValueError(f"footprint.radius_m must be <= {_MAX_EXTENT_M:g} m, got {self.radius_m!r}")
        verts = _vertices(self.vertices_m)
        object.__setattr__(self, "vertices_m", verts)
        count = int_at_least("footprint.circles", self.circles, 0)
        if count > 16:
            raise ValueError(f"footprint.circles must be <= 16 (0: derived), got {self.circles!r}")
        object.__setattr__(self, "circles", count)
        v = np.array(verts)
        if len(verts) < 3:
            raise ValueError(f"footprint.vertices_m needs at least 3 vertices, got {len(verts)}: {list(verts)}")
        if not is_simple_polygon(v):
            raise ValueError(f"footprint.vertices_m must be a simple polygon (no crossing or touching edges, "
                             f"no repeated vertex), got {[list(p) for p in verts]}")
        if abs(polygon_area(v)) < 1e-6:
            raise ValueError(f"footprint.vertices_m encloses no area, got {[list(p) for p in verts]}")

    @functools.cached_property
    def half_width_m(self) -> float:
        """The distance (m) from the body origin to the footprint's boundary at its nearest:
        the circle's radius, or the polygon's nearest edge (0.215 m for the Jackal)."""
        if self.kind is FootprintKind.CIRCLE:
            return float(self.radius_m)
        v = np.asarray(self.vertices_m, dtype=float)
        a, b = v, np.roll(v, -1, axis=0)
        ab = b - a
        t = np.clip(-(a * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0.0, 1.0)
        return float(np.hypot(*(a + t[:, None] * ab).T).min())

    @functools.cached_property
    def covering(self) -> Covering:
        """The covering circles (built once per config; do not modify the arrays)."""
        if self.kind is FootprintKind.CIRCLE:
            return Covering(np.zeros((1, 2)), self.radius_m)
        v = np.array(self.vertices_m)
        if self.circles:
            return _cover(v, self.circles)
        best, best_excess = None, np.inf
        for k in range(1, MAX_CIRCLES + 1):
            cover = _cover(v, k)
            excess = _excess_area(v, cover)
            if excess < best_excess * (1.0 - 1e-3):  # ties go to fewer circles
                best, best_excess = cover, excess
        return best
