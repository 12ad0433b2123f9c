"""The world map: obstacles and occupancy grid drawn on an axes."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Polygon
from matplotlib.transforms import Affine2D

from ._common import _GRID_OCCUPIED, _GRID_UNKNOWN, _OBSTACLE_EDGE, _OBSTACLE_FACE, _in_z

if TYPE_CHECKING:
    from ..sim.worlds import World

__all__ = ["plot_world"]


def plot_world(
    ax: Axes,
    world: World,
    *,
    bounds: tuple[float, float, float, float] | None = None,
    height_m: float | None = None,
) -> list[Any]:
    """Draw the world's obstacles on ``ax`` (world frame, metres, equal aspect).

    Circles and polygons become one filled grey patch each (``ax.patches``); the occupancy
    grid, if any, one image (``ax.images``): occupied cells dark grey, unknown cells faint,
    free cells transparent, placed with the grid's origin, resolution and yaw.

    bounds: (xmin, ymin, xmax, ymax) view limits, metres (the order of ``World.bounds``);
        None shows the whole world with a small margin (nothing is changed for an empty
        world, so the caller's limits survive).
    height_m: flight altitude, metres; obstacles whose z-extent excludes it (the vehicle
        flies over or under them) are drawn as dashed outlines only. None: all solid.
    Returns the artists added.
    """
    artists: list[Any] = []
    for i, (cx, cy, r) in enumerate(np.asarray(world.circles, dtype=float)):
        seen = _in_z(world.circle_z_m[i], height_m)
        patch = Circle(
            (cx, cy), r, facecolor=_OBSTACLE_FACE if seen else "none", edgecolor=_OBSTACLE_EDGE,
            linewidth=0.8, linestyle="-" if seen else "--", zorder=1,
        )
        artists.append(ax.add_patch(patch))
    for i, verts in enumerate(world.polygons):
        seen = _in_z(world.polygon_z_m[i], height_m)
        patch = Polygon(
            np.asarray(verts, dtype=float), closed=True, facecolor=_OBSTACLE_FACE if seen else "none",
            edgecolor=_OBSTACLE_EDGE, linewidth=0.8, linestyle="-" if seen else "--", zorder=1,
        )
        artists.append(ax.add_patch(patch))
    grid = world.grid
    if grid is not None:
        occ = np.asarray(grid.occupied, dtype=bool)
        rgba = np.zeros(occ.shape + (4,))
        if grid.unknown is not None:
            rgba[np.asarray(grid.unknown, dtype=bool)] = _GRID_UNKNOWN
        seen = grid.sees(height_m)
        rgba[occ] = _GRID_OCCUPIED if seen else (0.30, 0.30, 0.30, 0.35)
        h, w = occ.shape
        res = grid.resolution_m
        ox, oy = grid.origin_xy_m
        # occupied[iy, ix] has iy = 0 at the *bottom* (lowest y), see OccupancyGrid, hence
        # origin="lower". The extent is the unrotated grid rectangle; a map yaw rotates it
        # about the lower-left corner (the map_server origin pose).
        im = ax.imshow(
            rgba, origin="lower", extent=(ox, ox + w * res, oy, oy + h * res),
            interpolation="nearest", zorder=0.5,
        )
        if grid.origin_yaw_rad != 0.0:
            im.set_transform(Affine2D().rotate_around(ox, oy, grid.origin_yaw_rad) + ax.transData)
        artists.append(im)
    ax.set_aspect("equal", adjustable="box")
    if bounds is None:
        b = np.asarray(world.bounds, dtype=float)
        if np.any(b[2:] > b[:2]):
            pad = 0.05 * float(np.max(b[2:] - b[:2]))
            bounds = (b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad)
    if bounds is not None:
        ax.set_xlim(bounds[0], bounds[2])
        ax.set_ylim(bounds[1], bounds[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return artists
