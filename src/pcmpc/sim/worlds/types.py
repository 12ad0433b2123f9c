"""The world types: :class:`World` (circles, polygons, at most one grid; immutable) and
:class:`OccupancyGrid`, and the errors every loader raises.

Frames and units
----------------
Everything is in the *world frame*, metres and radians: x, y horizontal, z up, angles
counter-clockwise from +x. A :class:`World` is immutable and holds

* circles (vertical cylinders): centre (x, y), radius, z-extent [z_min, z_max];
* simple polygons (boxes, thick walls, any non-self-intersecting polygon, convex or not),
  stored counter-clockwise, each with a z-extent (a vertical prism);
* at most one :class:`OccupancyGrid` (map_server maps), every occupied cell a solid square;
* moving obstacles (:mod:`.moving`: discs and oriented boxes on trajectories), queried at a
  time ``time_s``.

A z-extent is closed: an obstacle is seen at height ``h`` when ``z_min <= h <= z_max``.
The default extent is (-inf, inf). Methods taking ``height_m=None`` see every obstacle.

Queries (:meth:`World.raycast`, :meth:`World.distance`) are exact for the geometry above
(to floating point); see their docstrings. ``distance`` is 0 inside an obstacle (never
negative): a penetration depth is not computed. A world with moving obstacles must be
queried with ``time_s`` (ValueError otherwise: silently leaving the walkers out would
make a check look safer than it is); :meth:`World.static_distance` and
:meth:`World.moving.distances` query the two parts separately. A world without moving
obstacles answers exactly as before, with or without ``time_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .geometry import normalise_polygon
from .moving import MovingObstacles, as_moving_obstacles
from .raycast import distance_circles, distance_polygons, ray_circles, ray_grid, ray_polygons

__all__ = ["World", "OccupancyGrid", "WorldFileError", "WorldFileWarning"]

_INF = math.inf


class WorldFileError(ValueError):
    """A world file (or obstacle list) is malformed. ``path`` is the file or source name."""

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        super().__init__(f"{path}: {message}")


class WorldFileWarning(UserWarning):
    """Something in a world file was skipped on request (unsupported geometry, missing model)."""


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
    moving: a :class:`~pcmpc.sim.worlds.moving.MovingObstacles` (or a sequence of
        ``MovingObstacle``); default none.

    Construction validates and raises ValueError; loaders re-raise as WorldFileError.
    """

    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polygons: tuple[np.ndarray, ...] = ()
    grid: OccupancyGrid | None = None
    circle_z_m: np.ndarray | None = None
    polygon_z_m: np.ndarray | None = None
    source: str = "<memory>"
    moving: MovingObstacles = field(default_factory=MovingObstacles)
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
            _readonly(normalise_polygon(p, f"World.polygons[{i}]")) for i, p in enumerate(self.polygons)
        )
        object.__setattr__(self, "polygons", polys)
        object.__setattr__(self, "circle_z_m", _z_ranges(self.circle_z_m, len(c), "circle_z_m"))
        object.__setattr__(self, "polygon_z_m", _z_ranges(self.polygon_z_m, len(polys), "polygon_z_m"))
        if self.grid is not None and not isinstance(self.grid, OccupancyGrid):
            raise ValueError(f"World.grid must be an OccupancyGrid or None, got {type(self.grid).__name__}")
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "moving", as_moving_obstacles(self.moving))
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
    def has_moving(self) -> bool:
        """Whether the world has moving obstacles (then queries need ``time_s``)."""
        return len(self.moving) > 0

    @property
    def num_obstacles(self) -> int:
        """Number of static obstacles: circles + polygons + occupied grid cells."""
        n_cells = int(self.grid.occupied.sum()) if self.grid is not None else 0
        return len(self.circles) + len(self.polygons) + n_cells

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax), metres, of all static obstacles and the whole grid
        rectangle (free cells included). (0, 0, 0, 0) for an empty world."""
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
            moving=self.moving.union(other.moving),
        )

    def with_moving(self, moving: Any) -> World:
        """A copy with these moving obstacles added (a sequence of MovingObstacle)."""
        extra = as_moving_obstacles(moving)
        return World(
            circles=self.circles, polygons=self.polygons, grid=self.grid, circle_z_m=self.circle_z_m,
            polygon_z_m=self.polygon_z_m, source=self.source, moving=self.moving.union(extra),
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

    def _check_time(self, time_s: float | None) -> float | None:
        if time_s is None:
            if self.has_moving:
                raise ValueError(
                    f"this world has {len(self.moving)} moving obstacle(s): pass time_s (seconds), "
                    "or use static_distance for the static geometry alone"
                )
            return None
        t = float(time_s)
        if not math.isfinite(t):
            raise ValueError(f"time_s must be finite, got {time_s!r}")
        return t

    def distance(self, points_xy: Any, height_m: float | None = None, time_s: float | None = None) -> np.ndarray:
        """Euclidean distance (P,), metres, from each point (P, 2) (or one point (2,), then
        a numpy float) to the nearest obstacle seen at ``height_m``, moving obstacles at
        their pose at ``time_s`` (seconds; required when the world has any); 0 inside or on
        the boundary of an obstacle (never negative); inf when nothing is seen.

        Exact to floating point for circles, polygons, grid cells (see
        :meth:`OccupancyGrid.distance`), moving discs and boxes."""
        t = self._check_time(time_s)
        out = self.static_distance(points_xy, height_m)
        if t is None:
            return out
        single = np.ndim(out) == 0
        d = np.atleast_1d(np.array(out, dtype=float))
        pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        self.moving.lower_distance(
            np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), t, self._check_height(height_m), d
        )
        return d[0] if single else d

    def static_distance(self, points_xy: Any, height_m: float | None = None) -> np.ndarray:
        """:meth:`distance` to the static geometry only (moving obstacles left out)."""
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
            distance_circles(px, py, self.circles, self._active(self.circle_z_m, h), out)
        if len(self.polygons):
            distance_polygons(px, py, self._verts, self._offsets, self._bbox, self._active(self.polygon_z_m, h), out)
        return out[0] if single else out

    def is_free(
        self, point_xy: Any, clearance_m: float = 0.0, height_m: float | None = None, time_s: float | None = None
    ) -> Any:
        """True where the distance to every obstacle is > ``clearance_m`` (metres, >= 0).
        One point (2,) -> bool; (P, 2) -> (P,) bool."""
        c = float(clearance_m)
        if not (c >= 0 and math.isfinite(c)):
            raise ValueError(f"clearance_m must be finite and >= 0, got {clearance_m!r}")
        d = self.distance(point_xy, height_m, time_s)
        return bool(d > c) if np.ndim(d) == 0 else d > c

    def raycast(
        self,
        origin_xy: Any,
        angles_rad: Any,
        max_range_m: float,
        height_m: float | None = None,
        time_s: float | None = None,
    ) -> np.ndarray:
        """Distance (B,), metres, along each ray from ``origin_xy`` (2,) at world angles
        ``angles_rad`` (B,) to the first obstacle surface seen at ``height_m``, moving
        obstacles frozen at their pose at ``time_s`` (seconds; required when the world has
        any); inf if none within ``max_range_m`` (> 0, may be inf). A ray from inside or
        from the boundary of an obstacle returns 0.

        Circles, polygon edges, moving discs and boxes are intersected analytically; the
        grid is traversed cell by cell (Amanatides-Woo) and the hit is the exact entry into
        the first occupied square."""
        t = self._check_time(time_s)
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
        if self.distance(o, h, t) <= 0.0:
            return np.zeros(ang.size)
        ox, oy = float(o[0]), float(o[1])
        ux = np.cos(ang)
        uy = np.sin(ang)
        if len(self.circles):
            ray_circles(ox, oy, ux, uy, self.circles, self._active(self.circle_z_m, h), tmax, out)
        if len(self.polygons):
            ray_polygons(
                ox, oy, ux, uy, self._verts, self._offsets, self._bbox, self._active(self.polygon_z_m, h), tmax, out
            )
        g = self.grid
        if g is not None and g.sees(h) and g._tree is not None:
            og = g.world_to_grid(o[None, :])[0]
            ga = ang - g.origin_yaw_rad
            ray_grid(float(og[0]), float(og[1]), np.cos(ga), np.sin(ga), g.occupied, g.resolution_m, tmax, out)
        if t is not None:
            self.moving.lower_raycast(ox, oy, ux, uy, tmax, t, h, out)
        out[out > tmax] = _INF
        return out
