"""Simulation worlds: static obstacles in the horizontal plane, loaded from data files.

Frames and units
----------------
Everything is in the *world frame*, metres and radians: x, y horizontal, z up, angles
counter-clockwise from +x. A :class:`World` is immutable and holds

* circles (vertical cylinders): centre (x, y), radius, z-extent [z_min, z_max];
* simple polygons (boxes, thick walls, any non-self-intersecting polygon, convex or not),
  stored counter-clockwise, each with a z-extent (a vertical prism);
* at most one :class:`OccupancyGrid` (map_server maps), every occupied cell a solid square.

A z-extent is closed: an obstacle is seen at height ``h`` when ``z_min <= h <= z_max``.
The default extent is (-inf, inf). Methods taking ``height_m=None`` see every obstacle.

Queries (:meth:`World.raycast`, :meth:`World.distance`) are exact for the geometry above
(to floating point); see their docstrings. ``distance`` is 0 inside an obstacle (never
negative): a penetration depth is not computed.

File formats (:func:`load_world` dispatches on extension and content)
--------------------------------------------------------------------
1. Primitive YAML (``.yaml``/``.yml`` with a top-level ``obstacles`` list; other top-level
   keys, e.g. a scenario's ``start``/``goal``, are ignored)::

       obstacles:
         - {type: cylinder, center: [0.0, 2.5], radius: 0.5}           # alias: circle
         - {type: wall, start: [-3, 4], end: [3, 4], thickness: 0.2}
         - {type: box, center: [1, 1], size: [0.5, 2.0], yaw: 0.3}
         - {type: polygon, vertices: [[0, 0], [1, 0], [0, 1]]}
         - {type: cylinder, center: [4, 0], radius: 0.3, height: [0.0, 1.2]}

   Every obstacle may carry ``height: [z_min, z_max]`` (metres, ``.inf`` allowed) and a
   ``name`` (a string, ignored). ``yaw`` is radians (or give ``yaw_deg`` instead; default 0).
   A ``wall`` is the rectangle of total width ``thickness`` centred on the segment
   start→end, flush with its ends (no end caps). A ``box`` is a rectangle of side lengths
   ``size`` = [along its x, along its y] rotated by ``yaw`` about ``center``. A ``polygon``
   lists its vertices in either order, at least 3 distinct ones, without self-intersections;
   a repeated closing vertex is dropped. Unknown keys inside an obstacle are refused.
   :func:`world_from_obstacles` parses such a list (e.g. embedded in a scenario file).

2. ROS map_server map: a YAML with ``image``, ``resolution``, ``origin`` [x, y, yaw],
   ``occupied_thresh``, ``free_thresh``, optional ``negate`` (0) and ``mode`` (trinary);
   the image (PGM, P5 binary or P2 ascii, maxval up to 65535) path is relative to the
   YAML's folder. Image row 0 is the top of the map; ``origin`` is the pose of the
   lower-left corner of the lower-left pixel (a nonzero yaw rotates the grid about that
   corner, counter-clockwise; many ROS tools ignore it, we do not). Occupancy
   p = (maxval − v)/maxval (``negate: 0``) or v/maxval (``negate: 1``); occupied when p >
   occupied_thresh, free when p < free_thresh, unknown otherwise (trinary). In ``raw``
   mode p = v/100 and v > 100 is unknown. Unknown cells are *not* obstacles; they are kept
   in :attr:`OccupancyGrid.unknown` for plotting.

3. BARN grids (``.npy``, 2-D, 1 = obstacle, 0 = free): grid cell (r, c) becomes a cylinder
   of radius 0.075 m at (x, y) = (−4.425 + 0.15 r, 5.175 + 0.15 c)
   (:func:`world_from_barn_grid`; all three numbers are parameters). Note: the BARN
   map_server files place the same grid one cell (0.15 m) lower in y than this formula
   and the BARN Gazebo worlds; each loader follows its own file, nothing is corrected.

4. Gazebo SDF (``.world``/``.sdf``): the ``<collision>`` geometry of every ``<model>`` of
   the ``<world>`` (or of a bare ``<model>`` file), nested models and included
   (``<include>``) models too, poses composed model ∘ link ∘ collision in full 3D. A ``box`` whose
   rotated axes keep one axis vertical (within ``tilt_tolerance_rad``; e.g. a panel stood
   up by roll = π/2) becomes a rectangle, a ``cylinder`` with a vertical axis a circle; the
   z-extent comes from the pose and size. An ``<include>``'s ``<pose>`` replaces the
   included model's own pose. ``plane`` and ``empty`` geometry are ignored. Other
   geometry (mesh, sphere, capsule, polyline, heightmap...) and tilted boxes/cylinders raise
   :class:`WorldFileError` naming the file, model and geometry, or with
   ``unsupported_geometry="skip"`` are skipped with a :class:`WorldFileWarning`. A
   ``<state>`` block's model poses override the models' own poses (saved worlds).
   ``<include><uri>model://NAME</uri>`` is looked up, in the folder of the including file,
   the world file's folder, then each of ``model_paths``, as ``NAME/model.config`` (its
   ``<sdf>`` entry), ``NAME/model.sdf``, ``NAME.sdf``, and finally any ``*.sdf`` file of that
   folder whose top-level ``<model name="NAME">`` matches. ``sun`` and ``ground_plane`` (the
   stock Gazebo light and floor, no obstacle geometry) are skipped when not found; any other
   unresolved include raises, or warns with ``missing_models="skip"``. Pose attributes
   ``frame``/``relative_to`` other than empty (or ``__model__`` on a link) are refused
   (frame graphs are not supported); ``degrees="true"`` and ``rotation_format="quat_xyzw"``
   are honoured. Every model is kept at its pose, static or not (``static_only=True`` keeps
   only ``<static>`` ones); actors (``<actor>``) are ignored with a warning; joints are ignored.

Every loader raises :class:`WorldFileError` (a ``ValueError``) whose message starts with
the file and says what is wrong.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numba
import numpy as np
import yaml
from scipy.spatial import cKDTree

__all__ = [
    "World",
    "OccupancyGrid",
    "WorldFileError",
    "WorldFileWarning",
    "load_world",
    "world_from_obstacles",
    "load_primitive_yaml",
    "load_map_server_yaml",
    "read_pgm",
    "load_barn_grid",
    "world_from_barn_grid",
    "load_sdf_world",
]

_INF = math.inf
# Relative slack on the segment parameter of a ray/edge hit: a ray through a shared polygon
# vertex must not slip between the two edges because of rounding.
_EDGE_PARAM_SLACK = 1e-12
# SDF includes of these stock Gazebo models carry no obstacle geometry (a light, a plane).
_GEOMETRY_FREE_MODELS = frozenset({"sun", "ground_plane"})


class WorldFileError(ValueError):
    """A world file (or obstacle list) is malformed. ``path`` is the file or source name."""

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        super().__init__(f"{path}: {message}")


class WorldFileWarning(UserWarning):
    """Something in a world file was skipped on request (unsupported geometry, missing model)."""


# ---------------------------------------------------------------------------------------
# numba kernels. Rays are o + t * (ux, uy), t >= 0, (ux, uy) unit vectors; `out` holds the
# nearest t so far (inf = nothing) and is lowered in place, so kernels compose by min.
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _ray_circles(ox, oy, ux, uy, circles, active, tmax, out):
    for k in range(circles.shape[0]):
        if not active[k]:
            continue
        cx = circles[k, 0] - ox
        cy = circles[k, 1] - oy
        r = circles[k, 2]
        d2 = cx * cx + cy * cy
        if math.sqrt(d2) - r > tmax:
            continue
        c2 = d2 - r * r
        for i in range(ux.size):
            b = ux[i] * cx + uy[i] * cy
            if b <= 0.0:
                continue
            disc = b * b - c2
            if disc < 0.0:
                continue
            # Stable near root (no cancellation of b - sqrt(disc) when c2 is small).
            t = c2 / (b + math.sqrt(disc))
            if t < 0.0:
                t = 0.0
            if t <= tmax and t < out[i]:
                out[i] = t


@numba.njit(cache=True)
def _ray_polygons(ox, oy, ux, uy, verts, offsets, bbox, active, tmax, out):
    for m in range(offsets.size - 1):
        if not active[m]:
            continue
        # Cull polygons whose bounding box is beyond range.
        dx = max(bbox[m, 0] - ox, 0.0, ox - bbox[m, 2])
        dy = max(bbox[m, 1] - oy, 0.0, oy - bbox[m, 3])
        if math.sqrt(dx * dx + dy * dy) > tmax:
            continue
        start = offsets[m]
        stop = offsets[m + 1]
        for j in range(start, stop):
            jn = j + 1 if j + 1 < stop else start
            px = verts[j, 0] - ox
            py = verts[j, 1] - oy
            ex = verts[jn, 0] - verts[j, 0]
            ey = verts[jn, 1] - verts[j, 1]
            for i in range(ux.size):
                den = ux[i] * ey - uy[i] * ex
                if den == 0.0:
                    continue  # parallel: the neighbouring edges report the hit
                t = (px * ey - py * ex) / den
                if t < 0.0 or t > tmax or t >= out[i]:
                    continue
                s = (px * uy[i] - py * ux[i]) / den
                if s < -_EDGE_PARAM_SLACK or s > 1.0 + _EDGE_PARAM_SLACK:
                    continue
                out[i] = t


@numba.njit(cache=True)
def _ray_grid(ox, oy, ux, uy, occ, res, tmax, out):
    """Amanatides-Woo traversal; (ox, oy), (ux, uy) already in the grid frame (cell (0, 0)
    has its lower-left corner at the frame origin). Records the entry distance of the first
    occupied cell."""
    ny, nx = occ.shape
    lx = nx * res
    ly = ny * res
    for i in range(ux.size):
        dxu = ux[i]
        dyu = uy[i]
        t0 = 0.0
        t1 = min(tmax, out[i])
        # Clip the ray to the grid rectangle (slab method).
        if dxu == 0.0:
            if ox < 0.0 or ox > lx:
                continue
        else:
            ta = (0.0 - ox) / dxu
            tb = (lx - ox) / dxu
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        if dyu == 0.0:
            if oy < 0.0 or oy > ly:
                continue
        else:
            ta = (0.0 - oy) / dyu
            tb = (ly - oy) / dyu
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        if t0 > t1:
            continue
        x = ox + t0 * dxu
        y = oy + t0 * dyu
        ix = min(max(int(math.floor(x / res)), 0), nx - 1)
        iy = min(max(int(math.floor(y / res)), 0), ny - 1)
        stepx = 1 if dxu > 0.0 else -1
        stepy = 1 if dyu > 0.0 else -1
        t = t0
        while True:
            if occ[iy, ix]:
                if t < out[i]:
                    out[i] = t
                break
            # Next boundary distances recomputed from integer indices, so no drift.
            if dxu != 0.0:
                bx = (ix + 1) * res if stepx > 0 else ix * res
                tx = (bx - ox) / dxu
            else:
                tx = math.inf
            if dyu != 0.0:
                by = (iy + 1) * res if stepy > 0 else iy * res
                ty = (by - oy) / dyu
            else:
                ty = math.inf
            if tx < ty:
                t = tx
                ix += stepx
            else:
                t = ty
                iy += stepy
            if t > t1 or ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                break


@numba.njit(cache=True)
def _dist_circles(px, py, circles, active, out):
    for i in range(px.size):
        best = out[i]
        for k in range(circles.shape[0]):
            if not active[k]:
                continue
            dx = px[i] - circles[k, 0]
            dy = py[i] - circles[k, 1]
            d = math.sqrt(dx * dx + dy * dy) - circles[k, 2]
            if d < best:
                best = d
        out[i] = max(best, 0.0)


@numba.njit(cache=True)
def _dist_polygons(px, py, verts, offsets, bbox, active, out):
    for i in range(px.size):
        x = px[i]
        y = py[i]
        best = out[i]
        for m in range(offsets.size - 1):
            if best <= 0.0:
                break
            if not active[m]:
                continue
            dx = max(bbox[m, 0] - x, 0.0, x - bbox[m, 2])
            dy = max(bbox[m, 1] - y, 0.0, y - bbox[m, 3])
            if dx * dx + dy * dy >= best * best:
                continue  # the box is a lower bound on the distance
            start = offsets[m]
            stop = offsets[m + 1]
            inside = False
            dmin2 = math.inf
            for j in range(start, stop):
                jn = j + 1 if j + 1 < stop else start
                ax = verts[j, 0]
                ay = verts[j, 1]
                bx = verts[jn, 0]
                by = verts[jn, 1]
                # Crossing number with the horizontal half-line to +x.
                if (ay > y) != (by > y):
                    xc = ax + (y - ay) * (bx - ax) / (by - ay)
                    if x < xc:
                        inside = not inside
                ex = bx - ax
                ey = by - ay
                s = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
                s = min(max(s, 0.0), 1.0)
                qx = ax + s * ex - x
                qy = ay + s * ey - y
                d2 = qx * qx + qy * qy
                if d2 < dmin2:
                    dmin2 = d2
            if inside:
                best = 0.0
            else:
                best = min(best, math.sqrt(dmin2))
        out[i] = max(best, 0.0)


# ---------------------------------------------------------------------------------------
# Geometry containers
# ---------------------------------------------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _z_ranges(z: Any, count: int, name: str) -> np.ndarray:
    if z is None:
        out = np.tile(np.array([-_INF, _INF]), (count, 1))
    else:
        out = np.array(z, dtype=float, copy=True).reshape(-1, 2) if np.size(z) else np.zeros((0, 2))
        if out.shape != (count, 2):
            raise ValueError(f"World.{name} must have shape ({count}, 2), got {np.shape(z)}")
        if np.isnan(out).any() or np.any(out[:, 0] > out[:, 1]):
            raise ValueError(f"World.{name} must hold [z_min, z_max] rows with z_min <= z_max")
    return _readonly(out.astype(float))


def _segments_intersect(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Closed segments a-b and c-d intersect (arrays of shape (N, 2)), including touching."""

    def orient(p, q, r):
        return np.sign((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))

    def on_seg(p, q, r):  # r collinear with p-q lies within its box
        return (
            (np.minimum(p[:, 0], q[:, 0]) <= r[:, 0])
            & (r[:, 0] <= np.maximum(p[:, 0], q[:, 0]))
            & (np.minimum(p[:, 1], q[:, 1]) <= r[:, 1])
            & (r[:, 1] <= np.maximum(p[:, 1], q[:, 1]))
        )

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & on_seg(a, b, c))
        | ((o2 == 0) & on_seg(a, b, d))
        | ((o3 == 0) & on_seg(c, d, a))
        | ((o4 == 0) & on_seg(c, d, b))
    )
    return proper | touch


def _normalise_polygon(vertices: Any, what: str) -> np.ndarray:
    """Validate a simple polygon; return it counter-clockwise as a (V, 2) float array.

    Raises ValueError (message starts with ``what``) for fewer than 3 distinct vertices,
    zero area, non-finite values or self-intersections."""
    try:
        v = np.array(vertices, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: vertices must be a list of [x, y] pairs") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"{what}: vertices must be a list of [x, y] pairs, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{what}: vertices must be finite")
    # Drop consecutive duplicates, including a closing vertex equal to the first.
    if len(v) > 1:
        keep = np.any(v != np.roll(v, 1, axis=0), axis=1)
        v = v[keep] if keep.any() else v[:1]
    if len(v) < 3:
        raise ValueError(f"{what}: a polygon needs at least 3 distinct vertices, got {len(v)}")
    n = len(v)
    if n > 3:
        i, j = np.triu_indices(n, k=2)
        # Adjacent edges share a vertex; the first and last edges too.
        keep = ~((i == 0) & (j == n - 1))
        i, j = i[keep], j[keep]
        hit = _segments_intersect(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n])
        if hit.any():
            k = int(np.argmax(hit))
            raise ValueError(
                f"{what}: polygon is self-intersecting (edge {i[k]} crosses edge {j[k]}); "
                "give a simple polygon"
            )
    x, y = v[:, 0], v[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    scale = float(np.max(np.abs(v - v.mean(axis=0)))) or 1.0
    if abs(area2) <= 1e-12 * scale * scale:
        raise ValueError(f"{what}: polygon has zero area (collinear vertices)")
    if area2 < 0:
        v = v[::-1]
    return v.copy()


def _rect(center: np.ndarray, half_u: np.ndarray, half_v: np.ndarray) -> np.ndarray:
    """Rectangle centre ± half_u ± half_v, counter-clockwise when u × v > 0."""
    c = np.asarray(center, dtype=float)
    return np.array([c - half_u - half_v, c + half_u - half_v, c + half_u + half_v, c - half_u + half_v])


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """An occupancy grid; every occupied cell is a solid square obstacle.

    occupied: (H, W) bool, indexed ``[iy, ix]`` with ``iy = 0`` the *bottom* row (lowest y;
        note map_server images store the top row first, the loader flips them).
    resolution_m: cell side, metres.
    origin_xy_m: world (x, y) of the lower-left corner of cell (0, 0), metres.
    origin_yaw_rad: rotation of the grid about that corner (map_server origin yaw).
    z_range_m: (z_min, z_max) in which the whole grid is seen.
    unknown: optional (H, W) bool, same indexing, cells neither free nor occupied in the
        source map (informational, not obstacles).

    Cell (iy, ix) spans, in the grid frame, x in [ix, ix + 1] * res, y in [iy, iy + 1] * res.
    """

    occupied: np.ndarray
    resolution_m: float
    origin_xy_m: tuple[float, float] = (0.0, 0.0)
    origin_yaw_rad: float = 0.0
    z_range_m: tuple[float, float] = (-_INF, _INF)
    unknown: np.ndarray | None = None
    _tree: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise ValueError(f"OccupancyGrid.occupied must be a non-empty 2-D array, got shape {occ.shape}")
        if occ.dtype != bool:
            if not np.isin(occ, (0, 1)).all():
                raise ValueError("OccupancyGrid.occupied must be bool (or 0/1)")
            occ = occ.astype(bool)
        object.__setattr__(self, "occupied", _readonly(occ.copy()))
        try:
            res = float(self.resolution_m)
        except (TypeError, ValueError):
            raise ValueError(f"OccupancyGrid.resolution_m must be a number, got {self.resolution_m!r}") from None
        if not (math.isfinite(res) and res > 0):
            raise ValueError(f"OccupancyGrid.resolution_m must be finite and > 0, got {self.resolution_m!r}")
        object.__setattr__(self, "resolution_m", res)
        org = np.asarray(self.origin_xy_m, dtype=float)
        if org.shape != (2,) or not np.isfinite(org).all():
            raise ValueError(f"OccupancyGrid.origin_xy_m must be 2 finite numbers, got {self.origin_xy_m!r}")
        object.__setattr__(self, "origin_xy_m", (float(org[0]), float(org[1])))
        yaw = float(self.origin_yaw_rad)
        if not math.isfinite(yaw):
            raise ValueError(f"OccupancyGrid.origin_yaw_rad must be finite, got {self.origin_yaw_rad!r}")
        object.__setattr__(self, "origin_yaw_rad", yaw)
        z = tuple(float(v) for v in self.z_range_m)
        if len(z) != 2 or math.isnan(z[0]) or math.isnan(z[1]) or z[0] > z[1]:
            raise ValueError(
                f"OccupancyGrid.z_range_m must be (z_min, z_max) with z_min <= z_max, got {self.z_range_m!r}"
            )
        object.__setattr__(self, "z_range_m", z)
        if self.unknown is not None:
            unk = np.asarray(self.unknown, dtype=bool)
            if unk.shape != occ.shape:
                raise ValueError(f"OccupancyGrid.unknown must have shape {occ.shape}, got {unk.shape}")
            object.__setattr__(self, "unknown", _readonly(unk.copy()))
        iy, ix = np.nonzero(occ)
        centres = np.column_stack(((ix + 0.5) * res, (iy + 0.5) * res))
        object.__setattr__(self, "_tree", cKDTree(centres) if len(centres) else None)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) = (rows along y, columns along x)."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the grid rectangle, world frame, for yaw = 0
        (matplotlib ``imshow(occupied, origin="lower", extent=...)``); with a nonzero yaw
        it is the axis-aligned box of the rotated rectangle."""
        c = self.corners_m()
        return (float(c[:, 0].min()), float(c[:, 0].max()), float(c[:, 1].min()), float(c[:, 1].max()))

    def corners_m(self) -> np.ndarray:
        """The grid rectangle's 4 corners in the world frame, (4, 2), counter-clockwise."""
        h, w = self.shape
        r = self.resolution_m
        local = np.array([[0.0, 0.0], [w * r, 0.0], [w * r, h * r], [0.0, h * r]])
        return self.grid_to_world(local)

    def _rot(self) -> tuple[float, float]:
        return math.cos(self.origin_yaw_rad), math.sin(self.origin_yaw_rad)

    def world_to_grid(self, points_xy: np.ndarray) -> np.ndarray:
        """World (P, 2) -> grid frame (P, 2), metres (cell (0,0) lower-left corner at 0)."""
        p = np.asarray(points_xy, dtype=float) - np.asarray(self.origin_xy_m)
        c, s = self._rot()
        return np.column_stack((c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]))

    def grid_to_world(self, points_g: np.ndarray) -> np.ndarray:
        """Grid frame (P, 2) -> world (P, 2), metres."""
        p = np.asarray(points_g, dtype=float)
        c, s = self._rot()
        return np.column_stack((c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1])) + np.asarray(self.origin_xy_m)

    def occupied_cell_centers_m(self) -> np.ndarray:
        """World (x, y) of every occupied cell centre, (N, 2)."""
        iy, ix = np.nonzero(self.occupied)
        r = self.resolution_m
        return self.grid_to_world(np.column_stack(((ix + 0.5) * r, (iy + 0.5) * r)))

    def distance(self, points_xy: np.ndarray) -> np.ndarray:
        """Exact Euclidean distance (P,) from each world point (P, 2) to the union of the
        occupied squares; 0 inside or on one; inf if no cell is occupied.

        Nearest cell centre c* at distance dc bounds the answer by dc - h (h = half cell);
        any square with centre farther than dc + (sqrt(2) - 1) h is at least
        dc + (sqrt(2) - 1) h - sqrt(2) h = dc - h away, so checking the squares whose centres
        lie in that ball gives the exact minimum."""
        p = self.world_to_grid(np.asarray(points_xy, dtype=float).reshape(-1, 2))
        out = np.full(len(p), _INF)
        if self._tree is None or len(p) == 0:
            return out
        h = 0.5 * self.resolution_m
        dc, _ = self._tree.query(p, k=1)
        radius = dc + (math.sqrt(2.0) - 1.0) * h + 1e-9 * (1.0 + dc)
        cands = self._tree.query_ball_point(p, radius, return_sorted=False)
        lengths = np.fromiter((len(c) for c in cands), dtype=np.intp, count=len(p))
        idx = np.fromiter((j for c in cands for j in c), dtype=np.intp, count=int(lengths.sum()))
        owner = np.repeat(np.arange(len(p)), lengths)
        centres = self._tree.data[idx]
        g = np.maximum(np.abs(p[owner] - centres) - h, 0.0)
        d = np.hypot(g[:, 0], g[:, 1])
        np.minimum.at(out, owner, d)
        return out

    def sees(self, height_m: float | None) -> bool:
        """Whether the grid is an obstacle at this height (None: always)."""
        return height_m is None or (self.z_range_m[0] <= height_m <= self.z_range_m[1])


@dataclass(frozen=True, eq=False)
class World:
    """Immutable set of static obstacles in the horizontal plane (world frame, metres).

    circles: (K, 3) [cx, cy, r], r > 0.
    polygons: tuple of (V_i, 2) simple polygons (stored counter-clockwise after validation).
    grid: an :class:`OccupancyGrid` or None.
    circle_z_m: (K, 2) [z_min, z_max] per circle (None: all (-inf, inf)).
    polygon_z_m: (M, 2) per polygon (None: all (-inf, inf)).
    source: where it came from (file name), for messages.

    Construction validates and raises ValueError; loaders re-raise as WorldFileError.
    """

    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polygons: tuple[np.ndarray, ...] = ()
    grid: OccupancyGrid | None = None
    circle_z_m: np.ndarray | None = None
    polygon_z_m: np.ndarray | None = None
    source: str = "<memory>"
    _verts: np.ndarray = field(init=False, repr=False, compare=False)
    _offsets: np.ndarray = field(init=False, repr=False, compare=False)
    _bbox: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            c = np.array(self.circles, dtype=float, copy=True)
        except (TypeError, ValueError):
            raise ValueError("World.circles must be a (K, 3) array of [cx, cy, r]") from None
        if c.size == 0:
            c = np.zeros((0, 3))
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"World.circles must have shape (K, 3), got {c.shape}")
        if not np.isfinite(c).all():
            raise ValueError("World.circles must be finite")
        if np.any(c[:, 2] <= 0):
            k = int(np.argmax(c[:, 2] <= 0))
            raise ValueError(f"World.circles[{k}] radius must be > 0, got {c[k, 2]!r}")
        object.__setattr__(self, "circles", _readonly(c))
        polys = tuple(
            _readonly(_normalise_polygon(p, f"World.polygons[{i}]")) for i, p in enumerate(self.polygons)
        )
        object.__setattr__(self, "polygons", polys)
        object.__setattr__(self, "circle_z_m", _z_ranges(self.circle_z_m, len(c), "circle_z_m"))
        object.__setattr__(self, "polygon_z_m", _z_ranges(self.polygon_z_m, len(polys), "polygon_z_m"))
        if self.grid is not None and not isinstance(self.grid, OccupancyGrid):
            raise ValueError(f"World.grid must be an OccupancyGrid or None, got {type(self.grid).__name__}")
        object.__setattr__(self, "source", str(self.source))
        if polys:
            verts = np.concatenate(polys)
            offsets = np.concatenate(([0], np.cumsum([len(p) for p in polys]))).astype(np.int64)
            bbox = np.array([[p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()] for p in polys])
        else:
            verts = np.zeros((0, 2))
            offsets = np.zeros(1, dtype=np.int64)
            bbox = np.zeros((0, 4))
        object.__setattr__(self, "_verts", _readonly(verts))
        object.__setattr__(self, "_offsets", _readonly(offsets))
        object.__setattr__(self, "_bbox", _readonly(bbox))

    # -- accessors ---------------------------------------------------------------------

    @property
    def num_obstacles(self) -> int:
        """Number of circles + polygons + occupied grid cells."""
        n_cells = int(self.grid.occupied.sum()) if self.grid is not None else 0
        return len(self.circles) + len(self.polygons) + n_cells

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax), metres, of all obstacles and the whole grid rectangle
        (free cells included). (0, 0, 0, 0) for an empty world."""
        lo = [np.full(2, _INF)]
        hi = [np.full(2, -_INF)]
        if len(self.circles):
            lo.append((self.circles[:, :2] - self.circles[:, 2:]).min(axis=0))
            hi.append((self.circles[:, :2] + self.circles[:, 2:]).max(axis=0))
        if len(self._verts):
            lo.append(self._verts.min(axis=0))
            hi.append(self._verts.max(axis=0))
        if self.grid is not None:
            corners = self.grid.corners_m()
            lo.append(corners.min(axis=0))
            hi.append(corners.max(axis=0))
        a = np.min(lo, axis=0)
        b = np.max(hi, axis=0)
        if not np.isfinite(a).all():
            return (0.0, 0.0, 0.0, 0.0)
        return (float(a[0]), float(a[1]), float(b[0]), float(b[1]))

    def union(self, other: World, source: str | None = None) -> World:
        """A world with the obstacles of both (at most one of them may have a grid)."""
        if self.grid is not None and other.grid is not None:
            raise ValueError("World.union: both worlds have an occupancy grid; only one is supported")
        return World(
            circles=np.concatenate((self.circles, other.circles)),
            polygons=self.polygons + other.polygons,
            grid=self.grid if self.grid is not None else other.grid,
            circle_z_m=np.concatenate((self.circle_z_m, other.circle_z_m)),
            polygon_z_m=np.concatenate((self.polygon_z_m, other.polygon_z_m)),
            source=source if source is not None else f"{self.source} + {other.source}",
        )

    # -- queries -----------------------------------------------------------------------

    @staticmethod
    def _check_height(height_m: float | None) -> float | None:
        if height_m is None:
            return None
        h = float(height_m)
        if math.isnan(h):
            raise ValueError("height_m must not be NaN")
        return h

    def _active(self, z: np.ndarray, h: float | None) -> np.ndarray:
        if h is None:
            return np.ones(len(z), dtype=np.bool_)
        return (z[:, 0] <= h) & (h <= z[:, 1])

    def distance(self, points_xy: Any, height_m: float | None = None) -> np.ndarray:
        """Euclidean distance (P,), metres, from each point (P, 2) (or one point (2,), then
        a numpy float) to the nearest obstacle seen at ``height_m``; 0 inside or on the
        boundary of an obstacle (never negative); inf when nothing is seen.

        Exact to floating point for circles, polygons and grid cells (see
        :meth:`OccupancyGrid.distance`)."""
        pts = np.asarray(points_xy, dtype=float)
        single = pts.shape == (2,)
        pts = pts.reshape(-1, 2) if (single or pts.size == 0) else pts
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points_xy must have shape (P, 2) or (2,), got {np.shape(points_xy)}")
        if not np.isfinite(pts).all():
            raise ValueError("points_xy must be finite")
        h = self._check_height(height_m)
        px = np.ascontiguousarray(pts[:, 0])
        py = np.ascontiguousarray(pts[:, 1])
        out = np.full(len(pts), _INF)
        if self.grid is not None and self.grid.sees(h):
            out = np.minimum(out, self.grid.distance(pts))
        if len(self.circles):
            _dist_circles(px, py, self.circles, self._active(self.circle_z_m, h), out)
        if len(self.polygons):
            _dist_polygons(px, py, self._verts, self._offsets, self._bbox, self._active(self.polygon_z_m, h), out)
        return out[0] if single else out

    def is_free(self, point_xy: Any, clearance_m: float = 0.0, height_m: float | None = None) -> Any:
        """True where the distance to every obstacle is > ``clearance_m`` (metres, >= 0).
        One point (2,) -> bool; (P, 2) -> (P,) bool."""
        c = float(clearance_m)
        if not (c >= 0 and math.isfinite(c)):
            raise ValueError(f"clearance_m must be finite and >= 0, got {clearance_m!r}")
        d = self.distance(point_xy, height_m)
        return bool(d > c) if np.ndim(d) == 0 else d > c

    def raycast(
        self,
        origin_xy: Any,
        angles_rad: Any,
        max_range_m: float,
        height_m: float | None = None,
    ) -> np.ndarray:
        """Distance (B,), metres, along each ray from ``origin_xy`` (2,) at world angles
        ``angles_rad`` (B,) to the first obstacle surface seen at ``height_m``; inf if none
        within ``max_range_m`` (> 0, may be inf). A ray from inside or from the boundary of
        an obstacle returns 0.

        Circles and polygon edges are intersected analytically; the grid is traversed cell
        by cell (Amanatides-Woo) and the hit is the exact entry into the first occupied
        square."""
        o = np.asarray(origin_xy, dtype=float)
        if o.shape != (2,) or not np.isfinite(o).all():
            raise ValueError(f"origin_xy must be 2 finite numbers, got {origin_xy!r}")
        ang = np.asarray(angles_rad, dtype=float)
        if ang.ndim != 1:
            raise ValueError(f"angles_rad must be 1-D, got shape {ang.shape}")
        if not np.isfinite(ang).all():
            raise ValueError("angles_rad must be finite")
        tmax = float(max_range_m)
        if not tmax > 0:
            raise ValueError(f"max_range_m must be > 0, got {max_range_m!r}")
        h = self._check_height(height_m)
        out = np.full(ang.size, _INF)
        if ang.size == 0:
            return out
        if self.distance(o, h) <= 0.0:
            return np.zeros(ang.size)
        ox, oy = float(o[0]), float(o[1])
        ux = np.cos(ang)
        uy = np.sin(ang)
        if len(self.circles):
            _ray_circles(ox, oy, ux, uy, self.circles, self._active(self.circle_z_m, h), tmax, out)
        if len(self.polygons):
            _ray_polygons(
                ox, oy, ux, uy, self._verts, self._offsets, self._bbox, self._active(self.polygon_z_m, h), tmax, out
            )
        g = self.grid
        if g is not None and g.sees(h) and g._tree is not None:
            og = g.world_to_grid(o[None, :])[0]
            ga = ang - g.origin_yaw_rad
            _ray_grid(float(og[0]), float(og[1]), np.cos(ga), np.sin(ga), g.occupied, g.resolution_m, tmax, out)
        out[out > tmax] = _INF
        return out


# ---------------------------------------------------------------------------------------
# Loaders
# ---------------------------------------------------------------------------------------


def load_world(path: str | Path, **options: Any) -> World:
    """Load a world file, choosing the loader from the extension and content:
    ``.npy`` → BARN grid, ``.world``/``.sdf`` (or XML content) → Gazebo SDF, YAML with
    ``image`` → map_server map, YAML with ``obstacles`` → primitive world.

    ``options`` are passed to the chosen loader (e.g. ``model_paths`` for SDF,
    ``cell_size_m`` for BARN, ``z_range_m`` for map_server); see each loader.
    Raises WorldFileError."""
    p = Path(path)
    if not p.is_file():
        raise WorldFileError(p, "no such file")
    ext = p.suffix.lower()
    if ext == ".npy":
        return load_barn_grid(p, **options)
    if ext in (".world", ".sdf", ".xml"):
        return load_sdf_world(p, **options)
    if ext == ".pgm":
        raise WorldFileError(p, "a bare PGM image has no resolution/origin; load its map_server YAML instead")
    head = p.read_bytes()[:512].lstrip()
    if head.startswith(b"<"):
        return load_sdf_world(p, **options)
    if head.startswith(b"\x93NUMPY"):
        return load_barn_grid(p, **options)
    data = _read_yaml(p)
    if "image" in data and "obstacles" in data:
        raise WorldFileError(p, "has both 'image' (map_server map) and 'obstacles' (primitive world); give one")
    if "image" in data:
        return load_map_server_yaml(p, **options)
    if "obstacles" in data:
        if options:
            raise TypeError(f"primitive YAML worlds take no options, got {sorted(options)}")
        return world_from_obstacles(data["obstacles"], source=str(p))
    raise WorldFileError(
        p, "not a recognised world: a YAML world needs 'obstacles' (primitive world) or 'image' (map_server map)"
    )


def _read_yaml(p: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldFileError(p, f"cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise WorldFileError(p, f"invalid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise WorldFileError(p, f"top level must be a mapping, got {type(data).__name__}")
    return data


# -- primitive YAML ---------------------------------------------------------------------

_OBSTACLE_KEYS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    # type: (required keys, optional keys); every type also allows 'type', 'height', 'name'
    "cylinder": (frozenset({"center", "radius"}), frozenset()),
    "wall": (frozenset({"start", "end", "thickness"}), frozenset()),
    "box": (frozenset({"center", "size"}), frozenset({"yaw", "yaw_deg"})),
    "polygon": (frozenset({"vertices"}), frozenset()),
}
_OBSTACLE_ALIASES = {"circle": "cylinder"}


class _EntryError(ValueError):
    pass


def _num(entry: Mapping[str, Any], key: str) -> float:
    v = entry[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _EntryError(f"'{key}' must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _EntryError(f"'{key}' must be finite, got {v!r}")
    return v


def _vec2(entry: Mapping[str, Any], key: str) -> np.ndarray:
    v = entry[key]
    if (
        not isinstance(v, (list, tuple))
        or len(v) != 2
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)
    ):
        raise _EntryError(f"'{key}' must be [x, y] (2 numbers), got {v!r}")
    out = np.array(v, dtype=float)
    if not np.isfinite(out).all():
        raise _EntryError(f"'{key}' must be finite, got {v!r}")
    return out


def _height(entry: Mapping[str, Any]) -> tuple[float, float]:
    if "height" not in entry:
        return (-_INF, _INF)
    v = entry["height"]
    if (
        not isinstance(v, (list, tuple))
        or len(v) != 2
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)
    ):
        raise _EntryError(f"'height' must be [z_min, z_max], got {v!r}")
    lo, hi = float(v[0]), float(v[1])
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        raise _EntryError(f"'height' must be [z_min, z_max] with z_min <= z_max, got {v!r}")
    return (lo, hi)


def _parse_obstacle(entry: Any) -> tuple[str, np.ndarray, tuple[float, float]]:
    """-> ('circle', [cx, cy, r], z) or ('polygon', (V, 2), z); raises _EntryError."""
    if not isinstance(entry, Mapping):
        raise _EntryError(f"must be a mapping with a 'type', got {entry!r}")
    if "type" not in entry:
        raise _EntryError("missing key 'type' (one of cylinder, wall, box, polygon)")
    kind = entry["type"]
    kind = _OBSTACLE_ALIASES.get(kind, kind) if isinstance(kind, str) else kind
    if kind not in _OBSTACLE_KEYS:
        raise _EntryError(f"unknown type {entry['type']!r}; expected one of cylinder, wall, box, polygon")
    required, optional = _OBSTACLE_KEYS[kind]
    allowed = required | optional | {"type", "height", "name"}
    unknown = sorted(str(k) for k in entry if k not in allowed)
    if unknown:
        raise _EntryError(f"unknown key(s) {unknown} for a {kind}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(entry))
    if missing:
        raise _EntryError(f"missing key(s) {missing} for a {kind}")
    if "name" in entry and not isinstance(entry["name"], str):
        raise _EntryError(f"'name' must be a string, got {entry['name']!r}")
    z = _height(entry)
    if kind == "cylinder":
        c = _vec2(entry, "center")
        r = _num(entry, "radius")
        if r <= 0:
            raise _EntryError(f"'radius' must be > 0, got {r!r}")
        return "circle", np.array([c[0], c[1], r]), z
    if kind == "wall":
        a = _vec2(entry, "start")
        b = _vec2(entry, "end")
        t = _num(entry, "thickness")
        if t <= 0:
            raise _EntryError(f"'thickness' must be > 0, got {t!r}")
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        if length == 0:
            raise _EntryError("'start' and 'end' coincide (zero-length wall)")
        u = d / length
        n = np.array([-u[1], u[0]])
        return "polygon", _rect((a + b) / 2, u * length / 2, n * t / 2), z
    if kind == "box":
        c = _vec2(entry, "center")
        size = _vec2(entry, "size")
        if np.any(size <= 0):
            raise _EntryError(f"'size' must be 2 positive numbers, got {entry['size']!r}")
        if "yaw" in entry and "yaw_deg" in entry:
            raise _EntryError("give 'yaw' (radians) or 'yaw_deg', not both")
        if "yaw" in entry:
            yaw = _num(entry, "yaw")
        elif "yaw_deg" in entry:
            yaw = math.radians(_num(entry, "yaw_deg"))
        else:
            yaw = 0.0
        u = np.array([math.cos(yaw), math.sin(yaw)])
        v = np.array([-u[1], u[0]])
        return "polygon", _rect(c, u * size[0] / 2, v * size[1] / 2), z
    # polygon
    verts = entry["vertices"]
    if not isinstance(verts, (list, tuple)) or any(
        not isinstance(p, (list, tuple))
        or len(p) != 2
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in p)
        for p in verts
    ):
        raise _EntryError(f"'vertices' must be a list of [x, y] pairs, got {verts!r}")
    try:
        return "polygon", _normalise_polygon(verts, "'vertices'"), z
    except ValueError as exc:
        raise _EntryError(str(exc)) from None


def world_from_obstacles(obstacles: Any, source: str = "<obstacles>") -> World:
    """Build a World from a primitive obstacle list (the ``obstacles:`` list of the
    primitive YAML format, already parsed, e.g. from a scenario file).

    ``source`` names the origin in error messages. Raises WorldFileError naming the source,
    the entry index and its type."""
    if not isinstance(obstacles, (list, tuple)):
        raise WorldFileError(source, f"'obstacles' must be a list, got {type(obstacles).__name__}")
    circles, cz, polys, pz = [], [], [], []
    for i, entry in enumerate(obstacles):
        try:
            kind, geom, z = _parse_obstacle(entry)
        except _EntryError as exc:
            what = entry.get("type") if isinstance(entry, Mapping) else None
            label = f"obstacles[{i}]" + (f" ({what})" if isinstance(what, str) else "")
            raise WorldFileError(source, f"{label}: {exc}") from None
        if kind == "circle":
            circles.append(geom)
            cz.append(z)
        else:
            polys.append(geom)
            pz.append(z)
    return World(
        circles=np.array(circles).reshape(-1, 3),
        polygons=tuple(polys),
        circle_z_m=np.array(cz).reshape(-1, 2),
        polygon_z_m=np.array(pz).reshape(-1, 2),
        source=str(source),
    )


def load_primitive_yaml(path: str | Path) -> World:
    """Load a primitive YAML world (module docstring, format 1). Raises WorldFileError."""
    p = Path(path)
    if not p.is_file():
        raise WorldFileError(p, "no such file")
    data = _read_yaml(p)
    if "obstacles" not in data:
        raise WorldFileError(p, "missing key 'obstacles'")
    return world_from_obstacles(data["obstacles"], source=str(p))


# -- PGM + map_server -------------------------------------------------------------------


def read_pgm(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a PGM image (P5 binary or P2 ascii; maxval 1..65535, 16-bit samples big-endian).

    Returns (pixels, maxval): pixels (H, W) uint8 (maxval < 256) or uint16, row 0 = the
    *top* image row, as stored. Raises WorldFileError for a wrong header, truncated data or
    samples above maxval."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise WorldFileError(p, f"cannot read PGM image: {exc}") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        kind = {b"P6": "a colour PPM", b"P3": "a colour PPM", b"P4": "a bitmap PBM", b"P1": "a bitmap PBM"}.get(
            magic, "not a PGM"
        )
        raise WorldFileError(p, f"image is {kind} (magic {magic!r}); only grayscale PGM (P5 or P2) is supported")
    pos = 2
    tokens: list[int] = []
    n = len(data)
    while len(tokens) < 3:
        # Whitespace and '#' comments separate header tokens.
        while pos < n and (data[pos : pos + 1].isspace() or data[pos : pos + 1] == b"#"):
            if data[pos : pos + 1] == b"#":
                while pos < n and data[pos : pos + 1] not in (b"\n", b"\r"):
                    pos += 1
            else:
                pos += 1
        start = pos
        while pos < n and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        tok = data[start:pos]
        if not tok:
            raise WorldFileError(p, "PGM header is truncated (need width, height, maxval)")
        if not tok.isdigit():
            field_name = ("width", "height", "maxval")[len(tokens)]
            raise WorldFileError(p, f"PGM header field {field_name} is not a positive integer: {tok[:20]!r}")
        tokens.append(int(tok))
    width, height, maxval = tokens
    if width < 1 or height < 1:
        raise WorldFileError(p, f"PGM size must be positive, got {width} x {height}")
    if not 1 <= maxval <= 65535:
        raise WorldFileError(p, f"PGM maxval must be in 1..65535, got {maxval}")
    count = width * height
    if magic == b"P5":
        if pos >= n or not data[pos : pos + 1].isspace():
            raise WorldFileError(p, "PGM header must end with one whitespace byte before the pixel data")
        pos += 1
        bps = 1 if maxval < 256 else 2
        need = count * bps
        if n - pos < need:
            raise WorldFileError(p, f"PGM data truncated: {width} x {height} needs {need} bytes, found {n - pos}")
        dtype = np.uint8 if bps == 1 else np.dtype(">u2")
        pix = np.frombuffer(data, dtype=dtype, count=count, offset=pos).astype(np.uint8 if bps == 1 else np.uint16)
    else:
        lines = data[pos:].split(b"\n")
        body = b" ".join(line.split(b"#", 1)[0] for line in lines).split()
        if len(body) < count:
            raise WorldFileError(p, f"PGM data truncated: {width} x {height} needs {count} samples, found {len(body)}")
        try:
            vals = np.array([int(t) for t in body[:count]], dtype=np.int64)
        except ValueError:
            raise WorldFileError(p, "PGM (P2) pixel data contains a non-integer") from None
        if vals.min() < 0:
            raise WorldFileError(p, "PGM (P2) pixel data contains a negative sample")
        pix = vals.astype(np.uint16 if maxval > 255 else np.uint8) if vals.max() <= maxval else vals
    if int(pix.max()) > maxval:
        raise WorldFileError(p, f"PGM sample {int(pix.max())} exceeds maxval {maxval}")
    return pix.reshape(height, width), maxval


def _yaml_float(p: Path, data: Mapping[str, Any], key: str) -> float:
    if key not in data:
        raise WorldFileError(p, f"missing key '{key}'")
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise WorldFileError(p, f"'{key}' must be a finite number, got {v!r}")
    return float(v)


def load_map_server_yaml(path: str | Path, *, z_range_m: tuple[float, float] = (-_INF, _INF)) -> World:
    """Load a ROS map_server map (YAML + PGM; module docstring, format 2) as a grid World.

    z_range_m: z-extent given to the whole grid (map_server maps have none).
    Raises WorldFileError naming the YAML (or the image) for missing keys, bad values, a
    missing or malformed image."""
    p = Path(path)
    if not p.is_file():
        raise WorldFileError(p, "no such file")
    data = _read_yaml(p)
    if "image" not in data:
        raise WorldFileError(p, "missing key 'image'")
    if not isinstance(data["image"], str) or not data["image"]:
        raise WorldFileError(p, f"'image' must be a file name, got {data['image']!r}")
    res = _yaml_float(p, data, "resolution")
    if res <= 0:
        raise WorldFileError(p, f"'resolution' must be > 0, got {res!r}")
    if "origin" not in data:
        raise WorldFileError(p, "missing key 'origin'")
    origin = data["origin"]
    if (
        not isinstance(origin, (list, tuple))
        or len(origin) not in (2, 3)
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) for a in origin)
    ):
        raise WorldFileError(p, f"'origin' must be [x, y, yaw] (finite numbers), got {origin!r}")
    occ_t = _yaml_float(p, data, "occupied_thresh")
    free_t = _yaml_float(p, data, "free_thresh")
    if not (0.0 <= free_t <= occ_t <= 1.0):
        raise WorldFileError(
            p, f"need 0 <= free_thresh <= occupied_thresh <= 1, got free_thresh={free_t}, occupied_thresh={occ_t}"
        )
    negate = data.get("negate", 0)
    if isinstance(negate, str) or negate not in (0, 1):
        raise WorldFileError(p, f"'negate' must be 0 or 1, got {negate!r}")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise WorldFileError(p, f"'mode' must be trinary, scale or raw, got {mode!r}")
    img_path = Path(data["image"])
    if not img_path.is_absolute():
        img_path = p.parent / img_path
    if not img_path.is_file():
        raise WorldFileError(p, f"image file {str(img_path)!r} not found (relative paths are from the YAML's folder)")
    pix, maxval = read_pgm(img_path)
    v = pix.astype(float)
    if mode == "raw":
        unknown = v > 100
        occ_p = np.where(unknown, 0.0, v / 100.0)
        occupied = (occ_p > occ_t) & ~unknown
    else:
        occ_p = v / maxval if negate else (maxval - v) / maxval
        occupied = occ_p > occ_t
        unknown = ~occupied & ~(occ_p < free_t) if mode == "trinary" else np.zeros_like(occupied)
    try:
        grid = OccupancyGrid(
            occupied=occupied[::-1],  # image row 0 is the top; grid row 0 the bottom
            resolution_m=res,
            origin_xy_m=(float(origin[0]), float(origin[1])),
            origin_yaw_rad=float(origin[2]) if len(origin) == 3 else 0.0,
            z_range_m=z_range_m,
            unknown=unknown[::-1],
        )
    except ValueError as exc:
        raise WorldFileError(p, str(exc)) from None
    return World(grid=grid, source=str(p))


# -- BARN grids -------------------------------------------------------------------------


def world_from_barn_grid(
    grid: Any,
    *,
    cell_size_m: float = 0.15,
    radius_m: float = 0.075,
    origin_xy_m: tuple[float, float] = (-4.425, 5.175),
    z_range_m: tuple[float, float] = (-_INF, _INF),
    source: str = "<barn grid>",
) -> World:
    """BARN occupancy grid (2-D, 1 = obstacle) -> World of cylinders: cell (r, c) is a circle
    of ``radius_m`` at (x, y) = origin_xy_m + cell_size_m * (r, c) (row along x, column
    along y, as in the BARN Gazebo worlds). Raises WorldFileError naming ``source``."""
    g = np.asarray(grid)
    if g.ndim != 2:
        raise WorldFileError(source, f"BARN grid must be 2-D, got shape {g.shape}")
    if g.dtype == object or not (np.issubdtype(g.dtype, np.number) or g.dtype == bool):
        raise WorldFileError(source, f"BARN grid must be numeric, got dtype {g.dtype}")
    if not np.isin(g, (0, 1)).all():
        bad = g[~np.isin(g, (0, 1))].ravel()[0].item()
        raise WorldFileError(source, f"BARN grid values must be 0 (free) or 1 (obstacle), found {bad!r}")
    for name, val in (("cell_size_m", cell_size_m), ("radius_m", radius_m)):
        if not (math.isfinite(float(val)) and float(val) > 0):
            raise WorldFileError(source, f"{name} must be finite and > 0, got {val!r}")
    org = np.asarray(origin_xy_m, dtype=float)
    r, c = np.nonzero(g == 1)
    circles = np.column_stack(
        (org[0] + cell_size_m * r, org[1] + cell_size_m * c, np.full(len(r), float(radius_m)))
    )
    try:
        return World(
            circles=circles,
            circle_z_m=np.tile(np.asarray(z_range_m, dtype=float), (len(r), 1)),
            source=str(source),
        )
    except ValueError as exc:
        raise WorldFileError(source, str(exc)) from None


def load_barn_grid(path: str | Path, **options: Any) -> World:
    """Load a BARN ``grid_i.npy`` (options as :func:`world_from_barn_grid`)."""
    p = Path(path)
    try:
        g = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise WorldFileError(p, "no such file") from None
    except (OSError, ValueError) as exc:
        raise WorldFileError(p, f"not a readable .npy array: {exc}") from None
    return world_from_barn_grid(g, source=str(p), **options)


# -- Gazebo SDF -------------------------------------------------------------------------


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """SDF/URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _quat_rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass
class _SdfContext:
    """Mutable state of one load_sdf_world call (never shared between calls)."""

    world_file: Path
    model_paths: tuple[Path, ...]
    missing_models: str
    unsupported: str
    static_only: bool
    cos_tilt: float
    circles: list = field(default_factory=list)
    circle_z: list = field(default_factory=list)
    polygons: list = field(default_factory=list)
    polygon_z: list = field(default_factory=list)
    name_index: dict = field(default_factory=dict)
    stack: list = field(default_factory=list)
    warned: set = field(default_factory=set)

    def skip(self, file: Path, message: str, option: str) -> None:
        setting = self.unsupported if option == "unsupported_geometry" else self.missing_models
        if setting == "skip":
            # One warning per distinct problem: a model included 40 times is one issue.
            if (file, message) not in self.warned:
                self.warned.add((file, message))
                warnings.warn(f"{file}: skipped: {message}", WorldFileWarning, stacklevel=4)
        else:
            raise WorldFileError(file, f"{message} (pass {option}='skip' to skip it with a warning)")


def _parse_xml(file: Path) -> ET.Element:
    try:
        return ET.parse(file).getroot()
    except ET.ParseError as exc:
        raise WorldFileError(file, f"invalid XML: {exc}") from None
    except OSError as exc:
        raise WorldFileError(file, f"cannot read: {exc}") from None


def _pose(elem: ET.Element, file: Path, where: str, parent_frame: str = "") -> np.ndarray | None:
    """The 4x4 transform of ``elem``'s ``<pose>`` child (None when absent), relative to the
    parent frame; ``parent_frame`` is an explicit name of that frame that is also accepted
    (``__model__`` for a link)."""
    pe = elem.find("pose")
    if pe is None:
        return None
    for attr in ("frame", "relative_to"):
        ref = pe.get(attr)
        if ref not in (None, "", parent_frame or ""):
            raise WorldFileError(
                file, f"{where}: <pose {attr}='{ref}'> is not supported (only poses relative to the parent)"
            )
    try:
        vals = [float(v) for v in (pe.text or "").split()]
    except ValueError:
        raise WorldFileError(file, f"{where}: <pose> must hold numbers, got {pe.text!r}") from None
    quat = pe.get("rotation_format", "euler_rpy") == "quat_xyzw"
    if not vals:
        vals = [0.0] * (7 if quat else 6)
    if len(vals) != (7 if quat else 6) or not all(math.isfinite(v) for v in vals):
        layout = "x y z qx qy qz qw" if quat else "x y z roll pitch yaw"
        raise WorldFileError(file, f"{where}: <pose> must hold {layout} (finite), got {pe.text!r}")
    t = np.eye(4)
    t[:3, 3] = vals[:3]
    if quat:
        t[:3, :3] = _quat_rotation(*vals[3:])
    else:
        ang = vals[3:]
        if pe.get("degrees", "false").strip().lower() in ("true", "1"):
            ang = [math.radians(a) for a in ang]
        t[:3, :3] = _rotation(*ang)
    return t


def _positive_floats(elem: ET.Element | None, count: int, file: Path, where: str) -> list[float]:
    if elem is None:
        raise WorldFileError(file, f"{where}: missing")
    try:
        vals = [float(v) for v in (elem.text or "").split()]
    except ValueError:
        vals = []
    if len(vals) != count or not all(math.isfinite(v) and v > 0 for v in vals):
        raise WorldFileError(file, f"{where}: must be {count} positive number(s), got {elem.text!r}")
    return vals


def _bool_text(elem: ET.Element | None) -> bool:
    return elem is not None and (elem.text or "").strip().lower() in ("1", "true")


def _add_geometry(ctx: _SdfContext, geom: ET.Element, t: np.ndarray, file: Path, where: str) -> None:
    shapes = [c for c in geom if isinstance(c.tag, str)]
    if not shapes:
        return
    shape = shapes[0]
    kind = shape.tag
    if kind in ("plane", "empty"):
        return
    rot = t[:3, :3]
    c = t[:3, 3]
    vertical = np.abs(rot[2, :])  # |cos| of each local axis with world z
    if kind == "box":
        size = np.array(_positive_floats(shape.find("size"), 3, file, f"{where}: <box><size>"))
        k = int(np.argmax(vertical))
        if vertical[k] < ctx.cos_tilt:
            msg = f"{where}: box is tilted (no axis vertical), its footprint is not a rectangle"
            ctx.skip(file, msg, "unsupported_geometry")
            return
        i, j = [a for a in range(3) if a != k]
        half_i = rot[:2, i] * size[i] / 2
        half_j = rot[:2, j] * size[j] / 2
        rect = _rect(c[:2], half_i, half_j)
        half_z = 0.5 * float(np.dot(vertical, size))
        ctx.polygons.append(rect)
        ctx.polygon_z.append((c[2] - half_z, c[2] + half_z))
        return
    if kind == "cylinder":
        radius = _positive_floats(shape.find("radius"), 1, file, f"{where}: <cylinder><radius>")[0]
        length = _positive_floats(shape.find("length"), 1, file, f"{where}: <cylinder><length>")[0]
        if vertical[2] < ctx.cos_tilt:
            ctx.skip(
                file, f"{where}: cylinder axis is not vertical, its footprint is not a circle", "unsupported_geometry"
            )
            return
        half_z = 0.5 * length * vertical[2] + radius * math.sqrt(max(0.0, 1.0 - vertical[2] ** 2))
        ctx.circles.append((c[0], c[1], radius))
        ctx.circle_z.append((c[2] - half_z, c[2] + half_z))
        return
    ctx.skip(file, f"{where}: unsupported geometry <{kind}> (only box, cylinder and plane are)", "unsupported_geometry")


def _walk_model(
    ctx: _SdfContext,
    model: ET.Element,
    parent: np.ndarray,
    file: Path,
    scope: str,
    static: bool,
    pose_override: np.ndarray | None = None,
    name_override: str | None = None,
) -> None:
    name = name_override or model.get("name") or "<unnamed>"
    where = f"model '{scope}{name}'"
    own = pose_override if pose_override is not None else _pose(model, file, where)
    t_model = parent @ own if own is not None else parent
    static = static or _bool_text(model.find("static"))
    for child in model:
        if child.tag == "link":
            lname = child.get("name", "<unnamed>")
            lwhere = f"{where} link '{lname}'"
            lp = _pose(child, file, lwhere, parent_frame="__model__")
            t_link = t_model @ lp if lp is not None else t_model
            if ctx.static_only and not static:
                continue
            for col in child.findall("collision"):
                cwhere = f"{lwhere} collision '{col.get('name', '<unnamed>')}'"
                cp = _pose(col, file, cwhere)
                t_col = t_link @ cp if cp is not None else t_link
                geom = col.find("geometry")
                if geom is None:
                    raise WorldFileError(file, f"{cwhere}: missing <geometry>")
                _add_geometry(ctx, geom, t_col, file, cwhere)
        elif child.tag == "model":
            _walk_model(ctx, child, t_model, file, f"{scope}{name}::", static)
        elif child.tag == "include":
            _walk_include(ctx, child, t_model, file, f"{scope}{name}::", static)


def _sdf_models_by_name(ctx: _SdfContext, folder: Path) -> dict[str, Path]:
    """Top-level model name -> file, for the *.sdf files of ``folder`` (cached per load)."""
    if folder not in ctx.name_index:
        index: dict[str, Path] = {}
        for f in sorted(folder.glob("*.sdf")):
            try:
                root = ET.parse(f).getroot()
            except (ET.ParseError, OSError):
                continue
            m = root.find("model")
            if m is not None and m.get("name"):
                index.setdefault(m.get("name"), f)
        ctx.name_index[folder] = index
    return ctx.name_index[folder]


def _model_file_in(ctx: _SdfContext, folder: Path, name: str, subpath: str) -> Path | None:
    mdir = folder / name
    if mdir.is_dir():
        if subpath:
            f = mdir / subpath
            return f if f.is_file() else None
        config = mdir / "model.config"
        if config.is_file():
            try:
                entries = [e.text.strip() for e in ET.parse(config).getroot().findall("sdf") if e.text]
            except (ET.ParseError, OSError):
                entries = []
            for e in entries:
                if (mdir / e).is_file():
                    return mdir / e
        if (mdir / "model.sdf").is_file():
            return mdir / "model.sdf"
    if not subpath:
        if (folder / f"{name}.sdf").is_file():
            return folder / f"{name}.sdf"
        return _sdf_models_by_name(ctx, folder).get(name)
    return None


def _walk_include(
    ctx: _SdfContext, inc: ET.Element, parent: np.ndarray, file: Path, scope: str, static: bool
) -> None:
    uri_el = inc.find("uri")
    uri = (uri_el.text or "").strip() if uri_el is not None else ""
    if not uri:
        raise WorldFileError(file, f"<include> in '{scope or 'world'}' has no <uri>")
    where = f"<include> of '{uri}'"
    target: Path | None = None
    searched: list[str] = []
    if uri.startswith("model://") or "://" in uri and not uri.startswith("file://"):
        rest = uri.split("://", 1)[1].strip("/")
        if uri.startswith("model://"):
            name, _, subpath = rest.partition("/")
        else:  # e.g. a Fuel URL: try its last path segment as a local model name
            name, subpath = rest.rsplit("/", 1)[-1], ""
        folders = [file.parent, ctx.world_file.parent, *ctx.model_paths]
        seen = set()
        for folder in folders:
            folder = folder.resolve()
            if folder in seen:
                continue
            seen.add(folder)
            searched.append(str(folder))
            target = _model_file_in(ctx, folder, name, subpath)
            if target is not None:
                break
        if target is None and name in _GEOMETRY_FREE_MODELS and not subpath:
            return
    else:
        rel = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        cand = rel if rel.is_absolute() else file.parent / rel
        searched.append(str(cand))
        if cand.is_dir():
            target = _model_file_in(ctx, cand.parent, cand.name, "")
        elif cand.is_file():
            target = cand
    if target is None:
        ctx.skip(
            file,
            f"{where}: cannot resolve the model; looked for NAME/model.config, NAME/model.sdf, NAME.sdf and "
            f"*.sdf files declaring <model name='NAME'> in {searched}; add its folder to model_paths",
            "missing_models",
        )
        return
    target = target.resolve()
    if target in ctx.stack:
        raise WorldFileError(file, f"{where}: include cycle through {target}")
    root = _parse_xml(target)
    model = root if root.tag == "model" else root.find("model")
    if model is None:
        raise WorldFileError(target, f"included by {file} as '{uri}' but contains no <model>")
    name_el = inc.find("name")
    static_el = inc.find("static")
    inc_static = static or (_bool_text(static_el) if static_el is not None else False)
    override = _pose(inc, file, where)
    ctx.stack.append(target)
    try:
        _walk_model(
            ctx,
            model,
            parent,
            target,
            scope,
            inc_static,
            pose_override=override,
            name_override=(name_el.text or "").strip() if name_el is not None else None,
        )
    finally:
        ctx.stack.pop()


def load_sdf_world(
    path: str | Path,
    *,
    model_paths: Iterable[str | Path] = (),
    missing_models: str = "error",
    unsupported_geometry: str = "error",
    static_only: bool = False,
    tilt_tolerance_rad: float = 2e-3,
) -> World:
    """Load the collision geometry of a Gazebo SDF world (or model) file (module docstring,
    format 4).

    model_paths: extra folders to resolve ``model://NAME`` includes (like GAZEBO_MODEL_PATH).
    missing_models: "error" (default) or "skip" (warn) for includes that cannot be resolved.
    unsupported_geometry: "error" (default) or "skip" (warn) for mesh/sphere/... and tilted
        boxes/cylinders.
    static_only: keep only models marked ``<static>`` (default: every model, at its pose).
    tilt_tolerance_rad: how far a box/cylinder axis may lean from vertical and still be
        extruded as upright; the footprint error is at most (extent along that axis) *
        sin(tolerance), e.g. 2 mm for a 1 m tall box at the default.
    Raises WorldFileError."""
    p = Path(path)
    if not p.is_file():
        raise WorldFileError(p, "no such file")
    for name, val in (("missing_models", missing_models), ("unsupported_geometry", unsupported_geometry)):
        if val not in ("error", "skip"):
            raise ValueError(f"{name} must be 'error' or 'skip', got {val!r}")
    tol = float(tilt_tolerance_rad)
    if not 0 <= tol < math.pi / 4:
        raise ValueError(f"tilt_tolerance_rad must be in [0, pi/4), got {tilt_tolerance_rad!r}")
    ctx = _SdfContext(
        world_file=p,
        model_paths=tuple(Path(m) for m in model_paths),
        missing_models=missing_models,
        unsupported=unsupported_geometry,
        static_only=bool(static_only),
        cos_tilt=math.cos(tol),
    )
    root = _parse_xml(p)
    if root.tag != "sdf":
        raise WorldFileError(p, f"root element must be <sdf>, got <{root.tag}>")
    worlds = root.findall("world")
    ctx.stack.append(p.resolve())
    if len(worlds) > 1:
        raise WorldFileError(p, f"contains {len(worlds)} <world> elements; only one is supported")
    if worlds:
        world = worlds[0]
        state_pose: dict[str, np.ndarray] = {}
        for state in world.findall("state"):
            for m in state.findall("model"):
                tp = _pose(m, p, f"<state> model '{m.get('name')}'")
                if tp is not None and m.get("name"):
                    state_pose[m.get("name")] = tp
        for child in world:
            if child.tag == "model":
                _walk_model(ctx, child, np.eye(4), p, "", False, pose_override=state_pose.get(child.get("name", "")))
            elif child.tag == "include":
                _walk_include(ctx, child, np.eye(4), p, "", False)
            elif child.tag == "actor":
                warnings.warn(
                    f"{p}: <actor '{child.get('name')}'> ignored (moving obstacles are not supported)",
                    WorldFileWarning,
                    stacklevel=2,
                )
    else:
        models = root.findall("model")
        if not models:
            raise WorldFileError(p, "contains neither a <world> nor a <model>")
        for m in models:
            _walk_model(ctx, m, np.eye(4), p, "", False)
    try:
        return World(
            circles=np.array(ctx.circles, dtype=float).reshape(-1, 3),
            polygons=tuple(ctx.polygons),
            circle_z_m=np.array(ctx.circle_z, dtype=float).reshape(-1, 2),
            polygon_z_m=np.array(ctx.polygon_z, dtype=float).reshape(-1, 2),
            source=str(p),
        )
    except ValueError as exc:
        raise WorldFileError(p, str(exc)) from None
