"""The BARN benchmark protocol: its start and goal, grid geometry, containment wall,
reference path, optimal time and score (shared/data/README.md; the BARN Challenge
evaluation).

BARN protocol (:func:`barn_score`): success = within 1 m of the goal within 100 s without
collision; score = success * optimal_time / clip(actual_time, 2 optimal_time,
8 optimal_time), optimal_time = reference path length / 2 m/s, the reference path being
the start, the A* cells of ``path_files/path_i.npy`` in metres, and the goal
(:func:`barn_reference_path_m`). The robot starts inside a U-shaped containment wall that
the grid files do not hold: :func:`barn_world` adds it as the same 0.075 m cylinders as the
BARN Gazebo worlds (:func:`barn_containment_circles`, checked against ``world_250.world``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

if TYPE_CHECKING:
    from .worldsets import StartGoal, WorldEntry

__all__ = [
    "BARN_START_M",
    "BARN_START_YAW_RAD",
    "BARN_GOAL_M",
    "BARN_CELL_M",
    "BARN_GRID_ORIGIN_M",
    "BARN_CYLINDER_RADIUS_M",
    "BARN_GOAL_RADIUS_M",
    "BARN_TIME_LIMIT_S",
    "BARN_REFERENCE_SPEED_MPS",
    "BARN_METRICS",
    "default_barn_dir",
    "barn_containment_circles",
    "barn_world",
    "barn_reference_path_m",
    "path_length_m",
    "barn_optimal_time_s",
    "barn_score",
    "barn_map_offset_cells",
    "barn_run_reference",
]

#: benchmark start (x, y), m, and heading (+y)
BARN_START_M = (-2.25, 3.0)
BARN_START_YAW_RAD = math.pi / 2
#: goal: 10 m ahead of the start along +y
BARN_GOAL_M = (-2.25, 13.0)
#: grid cell size, m, and the world (x, y) of the centre of cell (0, 0): cell (r, c) is at
#: origin + cell * (r, c) (row along x, column along y)
BARN_CELL_M = 0.15
BARN_GRID_ORIGIN_M = (-4.425, 5.175)
BARN_CYLINDER_RADIUS_M = 0.075
#: success: within this of the goal within this time, without collision
BARN_GOAL_RADIUS_M = 1.0
BARN_TIME_LIMIT_S = 100.0
#: optimal time = reference path length / this speed
BARN_REFERENCE_SPEED_MPS = 2.0
#: names of the 5 difficulty metrics of metrics_files/metrics_i.npy, in file order
BARN_METRICS = (
    "distance_to_closest_obstacle",
    "average_visibility",
    "dispersion",
    "characteristic_dimension",
    "tortuosity",
)


def default_barn_dir() -> Path:
    """The BARN folder: ``$PCMPC_BARN_DIR``, else ``../shared/data/barn`` from the current
    directory, else from the repository root (next to ``src/``)."""
    env = os.environ.get("PCMPC_BARN_DIR")
    if env:
        return Path(env)
    here = Path("../shared/data/barn")
    if here.is_dir():
        return here
    root = Path(__file__).resolve().parents[4]  # src/pcmpc/sim/batch/barn.py -> the repository
    return root.parent / "shared" / "data" / "barn"


def barn_containment_circles() -> np.ndarray:
    """The U-shaped containment wall of the BARN Gazebo worlds, (96, 3) [x, y, r]: a row of
    30 cylinders at y = 0.075 (x = -4.425 ... -0.075, 0.15 apart) and two side columns of 33
    at x = -4.425 and x = -0.075 (y = 0.225 ... 5.025); radius 0.075 m. The grid's rows 0
    and 29 continue the side columns through the obstacle field (y >= 5.175), and the field
    is open at the top. Same geometry as every cylinder below y = 5.1 in
    ``world_files/world_250.world`` (tests/test_batch.py checks it)."""
    x = BARN_GRID_ORIGIN_M[0] + BARN_CELL_M * np.arange(30)
    bottom = np.column_stack((x, np.full(30, 0.075)))
    y = 0.225 + BARN_CELL_M * np.arange(33)
    left = np.column_stack((np.full(33, x[0]), y))
    right = np.column_stack((np.full(33, x[-1]), y))
    c = np.vstack((bottom, left, right))
    return np.column_stack((c, np.full(len(c), BARN_CYLINDER_RADIUS_M)))


def barn_world(grid: Any, *, containment: bool = True, source: str = "<barn grid>"):
    """A BARN world: the grid's cylinders (:func:`~pcmpc.sim.worlds.world_from_barn_grid`) plus, by default,
    the containment wall (:func:`barn_containment_circles`). ``grid``: a path to
    ``grid_i.npy`` or the array."""
    from ..worlds import World, load_barn_grid, world_from_barn_grid

    if isinstance(grid, (str, Path)):
        w = load_barn_grid(grid)
        source = str(grid)
    else:
        w = world_from_barn_grid(np.asarray(grid), source=source)
    if not containment:
        return w
    return World(circles=np.vstack((w.circles, barn_containment_circles())), source=f"{source} + containment")


def barn_reference_path_m(
    path_cells: Any,
    start_m: Sequence[float] = BARN_START_M,
    goal_m: Sequence[float] = BARN_GOAL_M,
    *,
    cell_m: float = BARN_CELL_M,
    origin_m: Sequence[float] = BARN_GRID_ORIGIN_M,
) -> np.ndarray:
    """The BARN reference path in metres, (n + 2, 2): the start, every (row, col) cell of
    ``path_cells`` (n, 2) at origin + cell * (row, col) — the same cell-centre convention as
    the grid — and the goal (the BARN Challenge scorer also prepends the start and appends
    the goal). Its scorer converts cells with origin (-4.575, 5.075), 0.15 m off the cell
    centres in x and 0.1 m in y; pass ``origin_m`` to reproduce it exactly."""
    cells = np.asarray(path_cells, dtype=float)
    if cells.ndim != 2 or cells.shape[1] != 2 or len(cells) == 0:
        raise ValueError(f"path_cells must be (n, 2) row/col cells, got shape {cells.shape}")
    pts = np.asarray(origin_m, dtype=float) + cell_m * cells
    return np.vstack((np.asarray(start_m, float)[:2], pts, np.asarray(goal_m, float)[:2]))


def path_length_m(points: Any) -> float:
    """Length of a polyline (P, 2) (or (P, 3)), metres."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def barn_optimal_time_s(path_length: float, speed_mps: float = BARN_REFERENCE_SPEED_MPS) -> float:
    """BARN optimal time: reference path length / 2 m/s."""
    if not (path_length > 0 and speed_mps > 0):
        raise ValueError(f"path length and speed must be > 0, got {path_length}, {speed_mps}")
    return float(path_length) / float(speed_mps)


def barn_score(success: bool, actual_time_s: float | None, optimal_time_s: float, clip: tuple[float, float] = (2.0, 8.0)) -> float:
    """BARN navigation score: success * T_opt / clip(T, 2 T_opt, 8 T_opt) (0.5 at most;
    ``clip=(4, 8)`` gives the older reports' variant). 0 for a failure."""
    if not success:
        return 0.0
    if actual_time_s is None or not math.isfinite(actual_time_s):
        raise ValueError("a successful run needs its actual time")
    lo, hi = clip
    return float(optimal_time_s / min(max(actual_time_s, lo * optimal_time_s), hi * optimal_time_s))


def barn_map_offset_cells(map_yaml: str | Path, grid: Any) -> dict[str, Any]:
    """Where a BARN ``map_pgm_i`` map puts the grid, in cells: the shift (dx, dy) of the
    occupied map cells against the grid + containment of the Gazebo world that matches best
    (count of cells in common), and the match at (0, 0). Used to check and document the
    map files' one-cell offset in y (tests/test_batch.py, docs/results_worlds.md)."""
    from ..worlds import load_map_server_yaml

    g = load_map_server_yaml(map_yaml).grid
    occ = g.occupied
    res = g.resolution_m
    ref = barn_world(np.asarray(grid)).circles[:, :2]
    ij = np.floor((ref - np.asarray(g.origin_xy_m)) / res).astype(int)  # (ix, iy) of each cylinder
    ref_set = {(int(a), int(b)) for a, b in ij}
    iy, ix = np.nonzero(occ)
    map_set = set(zip(ix.tolist(), iy.tolist()))
    best = None
    for dx in range(-2, 3):
        for dy in range(-2, 3):
            shifted = {(a + dx, b + dy) for a, b in ref_set}
            common = len(shifted & map_set)
            if best is None or common > best[2]:
                best = (dx, dy, common)
    field_ref = {(a, b) for a, b in ref_set if b >= 34}  # the grid: y >= 5.175 (cell 34 of the map)
    wall_ref = ref_set - field_ref
    field_hits = {s: len({(a + s[0], b + s[1]) for a, b in field_ref} & map_set) for s in ((0, 0), (0, -1))}
    return {
        "best_shift_cells": (best[0], best[1]),
        "common_at_best": best[2],
        "common_at_zero": len(ref_set & map_set),
        "reference_cells": len(ref_set),
        "map_cells": len(map_set),
        "field_cells": len(field_ref),
        "field_common_at_zero": field_hits[(0, 0)],
        "field_common_at_minus_one_y": field_hits[(0, -1)],
        "containment_cells": len(wall_ref),
        "containment_common_at_zero": len(wall_ref & map_set),
    }


def barn_run_reference(world: WorldEntry, pair: StartGoal) -> dict[str, Any]:
    """The BARN reference of one run: ``optimal_time_s`` and ``reference_path_m`` (length,
    m) from the world's ``path_files/path_i.npy``, ``metrics`` (name -> value) from its
    ``metrics_files/metrics_i.npy``; None where the file is missing or the world is not a
    BARN grid."""
    out: dict[str, Any] = {"optimal_time_s": None, "reference_path_m": None, "metrics": None}
    if world.barn_index is None or world.barn_dir is None:
        return out
    folder = Path(world.barn_dir)
    pf = folder / "path_files" / f"path_{world.barn_index}.npy"
    if pf.is_file():
        ref = barn_reference_path_m(np.load(pf), pair.start_m, pair.goal_m)
        length = path_length_m(ref)
        out["reference_path_m"] = length
        out["optimal_time_s"] = barn_optimal_time_s(length)
    mf = folder / "metrics_files" / f"metrics_{world.barn_index}.npy"
    if mf.is_file():
        m = np.load(mf).astype(float).reshape(-1)
        if m.size == len(BARN_METRICS):
            out["metrics"] = dict(zip(BARN_METRICS, (float(x) for x in m)))
    return out
