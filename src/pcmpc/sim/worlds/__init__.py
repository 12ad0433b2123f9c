"""Simulation worlds: static obstacles in the horizontal plane, loaded from data files.

:class:`World` (circles, polygons, at most one :class:`OccupancyGrid`; world frame,
metres) and its queries ``distance`` and ``raycast`` are in :mod:`.types` (frames, units
and exactness there) on the compiled kernels of :mod:`.raycast`. One loader per file
format, each module documenting its format:

* :mod:`.primitives` — primitive YAML (``obstacles:`` list of cylinders, walls, boxes,
  polygons), also embedded in scenario files (:func:`world_from_obstacles`);
* :mod:`.map_server` — ROS map_server YAML + PGM image (:func:`load_map_server_yaml`);
* :mod:`.barn` — BARN ``grid_i.npy`` occupancy grids (:func:`load_barn_grid`);
* :mod:`.sdf` — Gazebo SDF worlds and models (:func:`load_sdf_world`), actors as moving
  obstacles;
* :mod:`.pedestrians` — recorded pedestrian tracks ``frame_id ped_id x y``
  (:func:`load_pedestrian_tracks`).

Moving obstacles (discs and oriented boxes on trajectories) are in :mod:`.moving`;
seeded generators of walkers and crowds in :mod:`.walkers`; seeded forest stands written
as Gazebo SDF files (read back through :mod:`.sdf`) in :mod:`.forest`.

:func:`load_world` dispatches on extension and content. Every loader raises
:class:`WorldFileError` (a ``ValueError``) whose message starts with the file and says
what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ._files import existing_file, read_yaml_mapping
from .barn import load_barn_grid, world_from_barn_grid
from .map_server import load_map_server_yaml, read_pgm
from .moving import Box, ConstantVelocity, Disc, MovingObstacle, MovingObstacles, WaypointPath
from .pedestrians import load_pedestrian_tracks, pedestrian_obstacles
from .primitives import load_primitive_yaml, world_from_obstacles
from .sdf import load_sdf_world
from .types import OccupancyGrid, World, WorldFileError, WorldFileWarning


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
    "load_pedestrian_tracks",
    "pedestrian_obstacles",
    "MovingObstacle",
    "MovingObstacles",
    "Disc",
    "Box",
    "ConstantVelocity",
    "WaypointPath",
]


def load_world(path: str | Path, **options: Any) -> World:
    """Load a world file, choosing the loader from the extension and content:
    ``.npy`` → BARN grid, ``.world``/``.sdf`` (or XML content) → Gazebo SDF, ``.txt`` →
    pedestrian tracks (``frame_id ped_id x y``), YAML with
    ``image`` → map_server map, YAML with ``obstacles`` → primitive world.

    ``options`` are passed to the chosen loader (e.g. ``model_paths`` for SDF,
    ``cell_size_m`` for BARN, ``z_range_m`` for map_server); see each loader.
    Raises WorldFileError."""
    p = existing_file(path)
    ext = p.suffix.lower()
    if ext == ".npy":
        return load_barn_grid(p, **options)
    if ext in (".world", ".sdf", ".xml"):
        return load_sdf_world(p, **options)
    if ext == ".txt":
        return load_pedestrian_tracks(p, **options)
    if ext == ".pgm":
        raise WorldFileError(p, "a bare PGM image has no resolution/origin; load its map_server YAML instead")
    head = p.read_bytes()[:512].lstrip()
    if head.startswith(b"<"):
        return load_sdf_world(p, **options)
    if head.startswith(b"\x93NUMPY"):
        return load_barn_grid(p, **options)
    data = read_yaml_mapping(p)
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
