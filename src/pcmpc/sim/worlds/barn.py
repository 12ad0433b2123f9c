"""BARN benchmark grids (``grid_i.npy``) as worlds of cylinders.

A BARN grid (``.npy``, 2-D, 1 = obstacle, 0 = free): grid cell (r, c) becomes a cylinder
of radius 0.075 m at (x, y) = (−4.425 + 0.15 r, 5.175 + 0.15 c)
(:func:`world_from_barn_grid`; all three numbers are parameters). Note: the BARN
map_server files place the same grid one cell (0.15 m) lower in y than this formula
and the BARN Gazebo worlds; each loader follows its own file, nothing is corrected.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .types import World, WorldFileError

__all__ = ["world_from_barn_grid", "load_barn_grid"]

_INF = math.inf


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
