"""Benchmark many worlds (BARN grids, map_server maps, Gazebo SDF) in parallel, resumably.

    pcmpc bench-worlds barn:0-299 --plant ground --out out/barn
    pcmpc bench-worlds ../shared/data/maps/*/*.yaml --num-pairs 20 --pair-seed 1
    pcmpc bench-worlds barn:5,15,25 --planner gap --scheduler tcp://10.0.0.5:8786

What one run is: a world, a start/goal pair, a seed (lidar noise and estimate noise),
a plant (``kinematic``: the NMPC's own model; ``quadrotor``: rotorpy rigid body at a fixed
altitude; ``ground``: the kinematic model with z locked, see :class:`GroundPlant`), a
controller configuration (default: the shipped ``configs/ground_robot.yaml``) and an
optional high-level waypoint source (``--planner gap``: :mod:`pcmpc.sim.local_planner`).

World sets (each positional argument is one set, summarised on its own):

* ``barn:A-B`` / ``barn:i,j,k`` / ``barn:A-B@FOLDER``: BARN ``grid_{i}.npy`` files of a
  BARN folder (default ``../shared/data/barn``, or ``$PCMPC_BARN_DIR``); indices without a
  file are skipped (the shared copy holds 30 of the 300 worlds);
* a folder: its ``*.npy`` (BARN grids), ``*.yaml``/``*.yml`` worlds (map_server or
  primitive; other YAML files are ignored) and ``*.world`` files;
* a glob pattern or a single file of any format :func:`pcmpc.sim.worlds.load_world` reads
  (SDF is loaded with ``missing_models="skip"`` and ``unsupported_geometry="skip"``).

Start/goal pairs: BARN worlds use the benchmark's own pair (start (-2.25, 3.0) heading +y,
goal 10 m ahead along +y); other worlds take the pairs of ``--pairs FILE`` (YAML, see
:func:`load_pairs_file`) or ``--num-pairs`` pairs sampled with ``--pair-seed`` in known free
space (:func:`sample_start_goal_pairs`: clearance, separation, connected at the controller's
d_s).

BARN protocol (:func:`barn_score`): success = within 1 m of the goal within 100 s without
collision; score = success * optimal_time / clip(actual_time, 2 optimal_time,
8 optimal_time), optimal_time = reference path length / 2 m/s, the reference path being
the start, the A* cells of ``path_files/path_i.npy`` in metres, and the goal
(:func:`barn_reference_path_m`). The robot starts inside a U-shaped containment wall that
the grid files do not hold: :func:`barn_world` adds it as the same 0.075 m cylinders as the
BARN Gazebo worlds (:func:`barn_containment_circles`, checked against ``world_250.world``).

Outcomes: ``success`` (reached, no collision), ``collision``, ``stuck`` (the runner's
no-progress window: a local minimum or an impassable gap), ``timeout``, ``error`` (the run
raised; the message is kept).

Output folder: ``results.jsonl`` (one JSON line appended and fsync'ed per finished run,
keyed by world + pair + seed + plant + configuration hash; a rerun skips every key already
there, and a line cut by a kill is dropped and recomputed), ``summary.csv`` /
``summary.md`` (per set: rates, mean score, times, solve-time statistics),
``worlds.csv`` (one row per world), and for BARN sets the difficulty-metric analysis in
``summary.md``.

Parallelism: ``concurrent.futures.ProcessPoolExecutor`` over ``--workers`` processes
(default: the machine's cores); every worker builds its own world, controller and plant
from the picklable :class:`RunSpec` (numba kernels are cached on disk, so a worker starts in
about a second). ``--scheduler ADDRESS`` sends the same runs to an existing Dask cluster
through ``dask.distributed.Client(ADDRESS)`` (same futures interface; dask is imported only
then). Results do not depend on the executor for a configuration whose solver time budget
is never reached (see ``--time-budget``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import glob as _glob
import hashlib
import io
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .._checks import read_yaml

__all__ = [
    "BARN_START_M",
    "BARN_START_YAW_RAD",
    "BARN_GOAL_M",
    "BARN_CELL_M",
    "BARN_GRID_ORIGIN_M",
    "BARN_TIME_LIMIT_S",
    "BARN_GOAL_RADIUS_M",
    "BARN_REFERENCE_SPEED_MPS",
    "PLANTS",
    "OUTCOMES",
    "GroundPlant",
    "StartGoal",
    "WorldEntry",
    "WorldSet",
    "RunSpec",
    "BatchSpec",
    "BatchResult",
    "default_barn_dir",
    "builtin_config_path",
    "resolve_config",
    "barn_containment_circles",
    "barn_world",
    "barn_reference_path_m",
    "path_length_m",
    "barn_optimal_time_s",
    "barn_score",
    "barn_map_offset_cells",
    "resolve_world_set",
    "load_pairs_file",
    "sample_start_goal_pairs",
    "free_space_bottleneck_m",
    "code_digest",
    "execute_run",
    "rerun_log",
    "read_results",
    "plan_runs",
    "run_batch",
    "summarize",
    "summary_markdown",
    "barn_metric_analysis",
    "write_summary",
    "plot_success_vs_metrics",
    "plot_record_trajectory",
    "add_arguments",
    "run",
]

# --------------------------------------------------------------------------------------
# BARN constants (shared/data/README.md; the BARN Challenge evaluation)
# --------------------------------------------------------------------------------------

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

PLANTS = ("kinematic", "quadrotor", "ground")
OUTCOMES = ("success", "collision", "stuck", "timeout", "error")
PLANNERS = ("none", "gap")
_WORLD_SUFFIXES = (".npy", ".yaml", ".yml", ".world", ".sdf", ".xml")
_RESULTS = "results.jsonl"
_SCHEMA = 1

# --------------------------------------------------------------------------------------
# Ground plant
# --------------------------------------------------------------------------------------


class GroundPlant:
    """A planar vehicle: the paper's first-order model (:class:`KinematicPlant`) with z
    locked at the start height — the velocity reference's z component is ignored and the
    vertical velocity is held at 0, so the vehicle never leaves its plane whatever the
    controller sends. Yaw is constant (a holonomic base; see docs/results_worlds.md for
    what a differential-drive model would need). ``name`` is ``"ground"``."""

    def __init__(self, model=None, **kinematic_options: Any) -> None:
        from ..config import ModelConfig
        from .plants import KinematicPlant

        self._inner = KinematicPlant(model=model if model is not None else ModelConfig(), **kinematic_options)

    @property
    def name(self) -> str:
        return "ground"

    @property
    def model(self):
        return self._inner.model

    @property
    def state(self):
        return self._inner.state

    def reset(self, position_m: Any, velocity_mps: Any = (0.0, 0.0, 0.0), yaw_rad: float = 0.0):
        v = np.array(velocity_mps, dtype=float).reshape(-1)
        if v.shape == (3,):
            v[2] = 0.0
        return self._inner.reset(position_m, v, yaw_rad)

    def step(self, velocity_reference_mps: Any, duration_s: float):
        u = np.array(velocity_reference_mps, dtype=float).reshape(-1)
        if u.shape == (3,):
            u[2] = 0.0  # with v_z = 0 at reset and u_z = 0, the Euler steps keep z exactly
        return self._inner.step(u, duration_s)


def _make_plant(name: str, model, seed: int):
    from .plants import KinematicPlant, QuadrotorPlant

    if name == "kinematic":
        return KinematicPlant(model=model)
    if name == "ground":
        return GroundPlant(model=model)
    if name == "quadrotor":
        return QuadrotorPlant(model=model)
    raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {name!r}")


# --------------------------------------------------------------------------------------
# Configurations
# --------------------------------------------------------------------------------------


def builtin_config_path(name: str) -> Path:
    """Path of a configuration shipped in ``pcmpc/configs/`` (``ground_robot`` ...)."""
    from importlib import resources

    stem = name[:-5] if name.endswith(".yaml") else name
    p = Path(str(resources.files("pcmpc") / "configs" / f"{stem}.yaml"))
    if not p.is_file():
        raise ValueError(f"no built-in configuration {name!r} (looked for {p})")
    return p


def resolve_config(config: Any):
    """(ControllerConfig, label) from a ControllerConfig, a mapping, a YAML path, a built-in
    name (``ground_robot``), ``"paper"`` (the defaults) or None (``ground_robot``)."""
    from ..config import ControllerConfig, load_config

    if isinstance(config, ControllerConfig):
        return config, "custom"
    if isinstance(config, Mapping):
        return ControllerConfig.from_dict(dict(config)), "custom"
    if config is None:
        config = "ground_robot"
    text = str(config)
    if text == "paper":
        return ControllerConfig(), "paper"
    p = Path(text)
    if p.is_file():
        return load_config(p), p.stem
    if p.suffix in (".yaml", ".yml") or os.sep in text:
        raise ValueError(f"config file {text!r} not found")
    return load_config(builtin_config_path(text)), Path(text).stem


# --------------------------------------------------------------------------------------
# BARN worlds and scoring
# --------------------------------------------------------------------------------------


def default_barn_dir() -> Path:
    """The BARN folder: ``$PCMPC_BARN_DIR``, else ``../shared/data/barn`` from the current
    directory, else from the repository root (next to ``src/``)."""
    env = os.environ.get("PCMPC_BARN_DIR")
    if env:
        return Path(env)
    here = Path("../shared/data/barn")
    if here.is_dir():
        return here
    root = Path(__file__).resolve().parents[3]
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
    """A BARN world: the grid's cylinders (:func:`world_from_barn_grid`) plus, by default,
    the containment wall (:func:`barn_containment_circles`). ``grid``: a path to
    ``grid_i.npy`` or the array."""
    from .worlds import World, load_barn_grid, world_from_barn_grid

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
    from .worlds import load_map_server_yaml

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


# --------------------------------------------------------------------------------------
# World sets and start/goal pairs
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StartGoal:
    """One start/goal pair, world frame. start_m/goal_m: (x, y) or (x, y, z); the z of a
    2-element pair is the batch's altitude. label: its id within the world."""

    start_m: tuple[float, ...]
    goal_m: tuple[float, ...]
    start_yaw_rad: float = 0.0
    label: str = "p0"

    def with_altitude(self, z: float) -> "StartGoal":
        s = tuple(self.start_m[:2]) + ((self.start_m[2],) if len(self.start_m) == 3 else (z,))
        g = tuple(self.goal_m[:2]) + ((self.goal_m[2],) if len(self.goal_m) == 3 else (z,))
        return dataclasses.replace(self, start_m=tuple(map(float, s)), goal_m=tuple(map(float, g)))

    @property
    def digest(self) -> str:
        text = json.dumps([round(v, 6) for v in (*self.start_m, *self.goal_m, self.start_yaw_rad)])
        return hashlib.sha1(text.encode()).hexdigest()[:8]


@dataclass(frozen=True)
class WorldEntry:
    """One world file. kind: barn | map | sdf | yaml. barn_index / barn_dir: BARN only."""

    name: str
    path: str
    kind: str
    barn_index: int | None = None
    barn_dir: str | None = None

    def load(self):
        return _load_world_entry(self.path, self.kind)

    @property
    def digest(self) -> str:
        h = hashlib.sha1()
        with open(self.path, "rb") as f:
            h.update(f.read(1 << 22))
        return h.hexdigest()[:10]


@dataclass(frozen=True)
class WorldSet:
    """The worlds of one positional argument (summarised together)."""

    name: str
    worlds: tuple[WorldEntry, ...]
    skipped: tuple[str, ...] = ()


_WORLD_CACHE: dict[tuple[str, str], Any] = {}


def _load_world_entry(path: str, kind: str):
    """Load (and cache per process) a world: BARN grids get the containment wall."""
    key = (str(path), kind)
    if key not in _WORLD_CACHE:
        import warnings

        from .worlds import WorldFileWarning, load_world

        if kind == "barn":
            w = barn_world(path)
        elif kind == "sdf":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", WorldFileWarning)
                w = load_world(path, missing_models="skip", unsupported_geometry="skip")
        else:
            w = load_world(path)
        if len(_WORLD_CACHE) > 64:
            _WORLD_CACHE.clear()
        _WORLD_CACHE[key] = w
    return _WORLD_CACHE[key]


def _kind_of(p: Path) -> str | None:
    ext = p.suffix.lower()
    if ext == ".npy":
        return "barn"
    if ext in (".world", ".sdf", ".xml"):
        return "sdf"
    if ext in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(p.read_text())
        except (OSError, yaml.YAMLError, UnicodeDecodeError):
            return None
        if isinstance(data, dict) and "image" in data:
            return "map"
        if isinstance(data, dict) and "obstacles" in data:
            return "yaml"
        return None
    return None


def _barn_index_of(p: Path) -> int | None:
    m = re.fullmatch(r"grid_(\d+)\.npy", p.name)
    return int(m.group(1)) if m else None


def _entry(p: Path, kind: str) -> WorldEntry:
    idx = _barn_index_of(p) if kind == "barn" else None
    barn_dir = str(p.resolve().parent.parent) if idx is not None else None
    name = f"barn_{idx}" if idx is not None else (p.parent.name if p.stem in ("map",) else p.stem)
    return WorldEntry(name=name, path=str(p.resolve()), kind=kind, barn_index=idx, barn_dir=barn_dir)


def _parse_indices(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b < a:
                raise ValueError(f"BARN index range {part!r} is empty (end < start)")
            out.extend(range(a, b + 1))
        elif part.isdigit():
            out.append(int(part))
        else:
            raise ValueError(f"bad BARN index {part!r}: use A-B, or indices separated by commas")
    return sorted(set(out))


def resolve_world_set(spec: str, barn_dir: str | Path | None = None) -> WorldSet:
    """Resolve one world-set argument (module docstring) to its world files.

    Raises ValueError when nothing matches."""
    spec = str(spec)
    if spec.startswith("barn:"):
        body = spec[len("barn:") :]
        folder = Path(barn_dir) if barn_dir is not None else default_barn_dir()
        if "@" in body:
            body, folder_text = body.split("@", 1)
            folder = Path(folder_text)
        grid_dir = folder / "grid_files" if (folder / "grid_files").is_dir() else folder
        if not grid_dir.is_dir():
            raise ValueError(f"{spec}: BARN folder {folder} not found (give barn:A-B@FOLDER or set PCMPC_BARN_DIR)")
        worlds, skipped = [], []
        for i in _parse_indices(body):
            f = grid_dir / f"grid_{i}.npy"
            if f.is_file():
                worlds.append(WorldEntry(f"barn_{i}", str(f.resolve()), "barn", i, str(folder.resolve())))
            else:
                skipped.append(f"grid_{i}.npy")
        if not worlds:
            raise ValueError(f"{spec}: no grid_i.npy file of these indices in {grid_dir}")
        return WorldSet("barn", tuple(worlds), tuple(skipped))
    p = Path(spec)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in (".npy", ".yaml", ".yml", ".world"))
        entries = [_entry(f, k) for f in files if (k := _kind_of(f)) is not None]
        if not entries:
            raise ValueError(f"{spec}: no world files (.npy, map/primitive .yaml, .world) in this folder")
        return WorldSet(p.name or spec, tuple(_sorted_entries(entries)))
    if any(ch in spec for ch in "*?["):
        files = sorted(Path(f) for f in _glob.glob(spec, recursive=True))
        entries = [_entry(f, k) for f in files if f.is_file() and (k := _kind_of(f)) is not None]
        if not entries:
            raise ValueError(f"{spec}: the pattern matches no world file")
        return WorldSet(spec, tuple(_sorted_entries(entries)))
    if p.is_file():
        kind = _kind_of(p)
        if kind is None:
            raise ValueError(f"{spec}: not a world file (BARN .npy, map_server/primitive YAML, SDF .world/.sdf)")
        e = _entry(p, kind)
        return WorldSet(e.name, (e,))
    raise ValueError(f"{spec}: no such file, folder or pattern (BARN sets are written barn:A-B)")


def _sorted_entries(entries: list[WorldEntry]) -> list[WorldEntry]:
    return sorted(entries, key=lambda e: (e.barn_index if e.barn_index is not None else -1, e.name, e.path))


def load_pairs_file(path: str | Path) -> dict[str, list[StartGoal]]:
    """Start/goal pairs per world from YAML::

        turtlebot3_world:                 # a world's name (file stem; "map" files: folder)
          - {start: [-2.0, -0.5], goal: [1.8, 0.5]}           # z = the batch's altitude
          - {start: [0, -1.8, 0.3], goal: [0, 1.8, 0.3], yaw: 1.57}
        maze_3_6x6.world:                 # or its file name
          - ...

    ``yaw`` (rad) defaults to the direction from start to goal. Raises ValueError."""
    p = Path(path)
    data = read_yaml(p, "pairs file")
    if not isinstance(data, dict):
        raise ValueError(f"{p}: must map world names to lists of {{start, goal}}")
    out: dict[str, list[StartGoal]] = {}
    for world, items in data.items():
        if not isinstance(items, list) or not items:
            raise ValueError(f"{p}: {world}: must be a non-empty list of {{start, goal}}")
        pairs = []
        for i, it in enumerate(items):
            if not isinstance(it, dict) or "start" not in it or "goal" not in it:
                raise ValueError(f"{p}: {world}[{i}]: needs 'start' and 'goal'")
            unknown = sorted(set(it) - {"start", "goal", "yaw"})
            if unknown:
                raise ValueError(f"{p}: {world}[{i}]: unknown key(s) {unknown}")
            s, g = _xy(it["start"], f"{p}: {world}[{i}].start"), _xy(it["goal"], f"{p}: {world}[{i}].goal")
            yaw = float(it["yaw"]) if "yaw" in it else math.atan2(g[1] - s[1], g[0] - s[0])
            pairs.append(StartGoal(s, g, yaw, f"y{i:02d}"))
        out[str(world)] = pairs
    return out


def _xy(v: Any, what: str) -> tuple[float, ...]:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be [x, y] or [x, y, z]") from None
    if a.shape not in ((2,), (3,)) or not np.isfinite(a).all():
        raise ValueError(f"{what} must be [x, y] or [x, y, z] (finite), got {v!r}")
    return tuple(float(x) for x in a)


def _free_raster(world, bounds: tuple[float, float, float, float], resolution_m: float, height_m: float | None):
    """(xs, ys, distance (nx, ny), known-free mask) over ``bounds`` (xmin, ymin, xmax, ymax)."""
    xmin, ymin, xmax, ymax = bounds
    xs = np.arange(xmin + resolution_m / 2, xmax, resolution_m)
    ys = np.arange(ymin + resolution_m / 2, ymax, resolution_m)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack((X.ravel(), Y.ravel()))
    d = world.distance(pts, height_m=height_m).reshape(X.shape)
    known = np.ones(X.shape, dtype=bool)
    g = world.grid
    if g is not None and g.unknown is not None:
        # Unknown map cells are not obstacles in the simulation, but no pair goes there.
        gp = g.world_to_grid(pts) / g.resolution_m
        ix = np.floor(gp[:, 0]).astype(int)
        iy = np.floor(gp[:, 1]).astype(int)
        h, w = g.shape
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        unk = np.ones(len(pts), dtype=bool)
        unk[inside] = g.unknown[iy[inside], ix[inside]]
        known = ~unk.reshape(X.shape)
    return xs, ys, d, known


def free_space_bottleneck_m(
    world,
    start_m: Sequence[float],
    goal_m: Sequence[float],
    *,
    bounds: tuple[float, float, float, float] | None = None,
    resolution_m: float = 0.02,
    height_m: float | None = None,
    iterations: int = 18,
) -> float:
    """The largest clearance r such that start and goal are connected (4-connected raster
    of ``resolution_m``) through points at least r from every obstacle: the widest
    'disc robot' that could make the trip; 0 if none. Accurate to about the resolution."""
    from scipy import ndimage

    s = np.asarray(start_m, float)[:2]
    g = np.asarray(goal_m, float)[:2]
    if bounds is None:
        b = world.bounds
        pad = 1.0
        bounds = (min(b[0], s[0], g[0]) - pad, min(b[1], s[1], g[1]) - pad, max(b[2], s[0], g[0]) + pad, max(b[3], s[1], g[1]) + pad)
    xs, ys, d, _ = _free_raster(world, bounds, resolution_m, height_m)
    si = (int(np.argmin(np.abs(xs - s[0]))), int(np.argmin(np.abs(ys - s[1]))))
    gi = (int(np.argmin(np.abs(xs - g[0]))), int(np.argmin(np.abs(ys - g[1]))))
    lo, hi = 0.0, float(min(d[si], d[gi]))
    if hi <= 0:
        return 0.0
    lab, _ = ndimage.label(d >= hi)
    if lab[si] and lab[si] == lab[gi]:
        return hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lab, _ = ndimage.label(d >= mid)
        if lab[si] and lab[si] == lab[gi]:
            lo = mid
        else:
            hi = mid
    return lo


def sample_start_goal_pairs(
    world,
    count: int,
    *,
    seed: int = 0,
    min_clearance_m: float = 0.6,
    min_separation_m: float = 3.0,
    connect_clearance_m: float | None = None,
    resolution_m: float = 0.05,
    height_m: float | None = None,
    bounds: tuple[float, float, float, float] | None = None,
    max_tries: int = 20000,
) -> list[StartGoal]:
    """``count`` start/goal pairs drawn with ``numpy.random.default_rng(seed)``:

    * both ends on a raster of ``resolution_m`` over the world's bounds (or ``bounds``),
      in *known* free space (unknown map_server cells are excluded), at least
      ``min_clearance_m`` from every obstacle seen at ``height_m`` (exact distances);
    * at least ``min_separation_m`` apart (straight line);
    * when ``connect_clearance_m`` is given, connected through cells at least that far
      from every obstacle (so a disc of that radius can make the trip): unreachable pairs
      measure nothing about the controller.

    The start yaw points at the goal. Raises ValueError when the constraints cannot be met
    within ``max_tries`` draws."""
    from scipy import ndimage

    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if bounds is None:
        bounds = world.bounds
    xs, ys, d, known = _free_raster(world, bounds, resolution_m, height_m)
    ok = known & (d >= min_clearance_m)
    cand = np.argwhere(ok)
    if len(cand) < 2:
        raise ValueError(
            f"{world.source}: no free cell with clearance >= {min_clearance_m} m (resolution {resolution_m} m)"
        )
    labels = None
    if connect_clearance_m is not None:
        labels, _ = ndimage.label(known & (d >= connect_clearance_m))
    rng = np.random.default_rng(seed)
    pairs: list[StartGoal] = []
    tries = 0
    while len(pairs) < count:
        tries += 1
        if tries > max_tries:
            raise ValueError(
                f"{world.source}: found only {len(pairs)} of {count} pairs with clearance >= {min_clearance_m} m, "
                f"separation >= {min_separation_m} m" + (f", connected at {connect_clearance_m} m" if labels is not None else "")
            )
        a, b = cand[rng.integers(len(cand))], cand[rng.integers(len(cand))]
        s = np.array([xs[a[0]], ys[a[1]]])
        g = np.array([xs[b[0]], ys[b[1]]])
        if np.linalg.norm(g - s) < min_separation_m:
            continue
        if labels is not None and (labels[a[0], a[1]] == 0 or labels[a[0], a[1]] != labels[b[0], b[1]]):
            continue
        yaw = math.atan2(g[1] - s[1], g[0] - s[0])
        pairs.append(StartGoal((float(s[0]), float(s[1])), (float(g[0]), float(g[1])), yaw, f"s{seed}-{len(pairs):02d}"))
    return pairs


# --------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs, picklable and JSON-able (``asdict``). ``key`` identifies it
    in ``results.jsonl``."""

    set_name: str
    world: WorldEntry
    pair: StartGoal
    seed: int
    plant: str
    config: dict  # ControllerConfig.to_dict()
    config_name: str
    duration_s: float
    goal_tolerance_m: float
    body_radius_m: float
    lidar: dict  # LidarConfig fields
    planner: dict | None  # PlannerConfig fields, or None for the plain goal
    stuck_window_s: float = 8.0
    world_digest: str = ""

    @property
    def settings_hash(self) -> str:
        """Hash of everything but the world, pair and seed: the controller configuration,
        the run settings, the lidar, the plant and the planner."""
        payload = {
            "config": self.config,
            "duration_s": self.duration_s,
            "goal_tolerance_m": self.goal_tolerance_m,
            "body_radius_m": self.body_radius_m,
            "lidar": self.lidar,
            "planner": self.planner,
            "stuck_window_s": self.stuck_window_s,
            "schema": _SCHEMA,
        }
        return hashlib.sha1(_canonical(payload).encode()).hexdigest()[:12]

    @property
    def key(self) -> str:
        return (
            f"{self.world.name}@{self.world_digest}|{self.pair.label}~{self.pair.digest}|seed={self.seed}"
            f"|{self.plant}|{self.settings_hash}"
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "RunSpec":
        d = dict(d)
        d["world"] = WorldEntry(**d["world"])
        pair = dict(d["pair"])
        pair["start_m"] = tuple(pair["start_m"])
        pair["goal_m"] = tuple(pair["goal_m"])
        d["pair"] = StartGoal(**pair)
        return cls(**d)


def _build_and_run(spec: RunSpec):
    """(RunLog, planner or None) of one run."""
    from ..config import ControllerConfig
    from ..controller import BackupController
    from .lidar import Lidar, LidarConfig
    from .local_planner import GapSubgoalPlanner, PlannerConfig, ScanRecorder
    from .runner import RunConfig, run_closed_loop

    cfg = ControllerConfig.from_dict(spec.config)
    world = _load_world_entry(spec.world.path, spec.world.kind)
    lidar_cfg = LidarConfig(**spec.lidar)
    lidar = Lidar(lidar_cfg, np.random.default_rng([spec.seed, 1]))
    plant = _make_plant(spec.plant, cfg.model, spec.seed)
    run_cfg = RunConfig(
        duration_s=spec.duration_s,
        goal_tolerance_m=spec.goal_tolerance_m,
        body_radius_m=spec.body_radius_m,
        stuck_window_s=spec.stuck_window_s,
        seed=spec.seed,
    )
    goal = np.asarray(spec.pair.goal_m, dtype=float)
    planner = None
    if spec.planner is not None:
        lidar = ScanRecorder(lidar)
        planner = GapSubgoalPlanner(goal, lidar, PlannerConfig(**spec.planner))
        waypoints = planner
    else:
        waypoints = goal
    log = run_closed_loop(
        world, BackupController(cfg), plant, lidar, waypoints, np.asarray(spec.pair.start_m, dtype=float), run_cfg,
        start_yaw_rad=spec.pair.start_yaw_rad, name=f"{spec.world.name} {spec.pair.label}",
    )
    return log, planner


def _barn_reference(world: WorldEntry, pair: StartGoal) -> dict[str, Any]:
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


_CODE_DIGEST: str | None = None


def code_digest() -> str:
    """Short hash of the pcmpc sources this process runs (every ``*.py`` of the package, as
    on disk when first asked): provenance for a record, not part of its key — results of a
    tree under edit can then be told apart."""
    global _CODE_DIGEST
    if _CODE_DIGEST is None:
        root = Path(__file__).resolve().parents[1]
        h = hashlib.sha1()
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
        _CODE_DIGEST = h.hexdigest()[:10]
    return _CODE_DIGEST


def execute_run(spec: RunSpec | Mapping[str, Any]) -> dict[str, Any]:
    """Run one :class:`RunSpec` (or its dict) and return its JSON record. Never raises for a
    failing run: an exception becomes ``outcome: "error"`` with its message."""
    from .metrics import run_metrics
    from .runner import Termination

    if not isinstance(spec, RunSpec):
        spec = RunSpec.from_dict(spec)
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "key": spec.key,
        "schema": _SCHEMA,
        "set": spec.set_name,
        "world": spec.world.name,
        "world_file": spec.world.path,
        "kind": spec.world.kind,
        "barn_index": spec.world.barn_index,
        "pair": spec.pair.label,
        "start_m": list(spec.pair.start_m),
        "goal_m": list(spec.pair.goal_m),
        "seed": spec.seed,
        "plant": spec.plant,
        "planner": "gap" if spec.planner is not None else "none",
        "config_name": spec.config_name,
        "settings_hash": spec.settings_hash,
        "safety_distance_m": spec.config["safety"]["distance_m"],
        "body_radius_m": spec.body_radius_m,
        "code_digest": code_digest(),
    }
    try:
        log, planner = _build_and_run(spec)
    except Exception as exc:  # a bad start, a world that fails to load ...: recorded, not raised
        rec.update(outcome="error", success=False, error=f"{type(exc).__name__}: {exc}")
        rec["wall_time_s"] = time.perf_counter() - t0
        rec["spec"] = spec.to_dict()
        return rec
    m = run_metrics(log)
    term = log.termination
    collided = m["collisions"] > 0 or term is Termination.COLLISION
    reached = term is Termination.REACHED and not collided
    if reached:
        outcome = "success"
    elif collided:
        outcome = "collision"
    elif term is Termination.STUCK:
        outcome = "stuck"
    else:
        outcome = "timeout"
    rec.update(
        outcome=outcome,
        success=reached,
        termination=term.value,
        time_s=m["time_to_goal_s"] if reached else None,
        duration_s=m["duration_s"],
        steps=m["steps"],
        path_length_m=m["path_length_m"],
        final_distance_to_goal_m=m["final_distance_to_goal_m"],
        min_true_distance_m=m["min_true_distance_m"],
        min_lidar_distance_m=m["min_lidar_distance_m"],
        max_violation_m=m["max_violation_m"],
        collisions=m["collisions"],
        solve_time_mean_ms=m["solve_time_mean_ms"],
        solve_time_p95_ms=m["solve_time_p95_ms"],
        solve_time_max_ms=m["solve_time_max_ms"],
        status_counts=m["status_counts"],
        final_position_m=m["final_position_m"],
    )
    if planner is not None:
        rec["planner_replans"] = planner.replans
        rec["planner_no_route"] = planner.no_route
    if spec.world.kind == "barn":
        ref = _barn_reference(spec.world, spec.pair)
        rec["barn_metrics"] = ref["metrics"]
        rec["reference_path_m"] = ref["reference_path_m"]
        rec["optimal_time_s"] = ref["optimal_time_s"]
        within = reached and m["time_to_goal_s"] is not None and m["time_to_goal_s"] <= BARN_TIME_LIMIT_S
        if ref["optimal_time_s"] is not None:
            rec["score"] = barn_score(within, m["time_to_goal_s"], ref["optimal_time_s"])
    # A coarse trajectory (every 5th step, cm) for figures without a re-run.
    traj = log.trajectory_m()[::5, :2]
    rec["trajectory_xy"] = np.round(traj, 2).tolist()
    rec["wall_time_s"] = time.perf_counter() - t0
    rec["worker_pid"] = os.getpid()
    rec["spec"] = spec.to_dict()
    return rec


def rerun_log(record_or_spec: Mapping[str, Any] | RunSpec):
    """Re-run a record's run in this process and return its RunLog (for figures). Identical
    to the recorded run when the solver never reached its time budget."""
    spec = record_or_spec if isinstance(record_or_spec, RunSpec) else RunSpec.from_dict(record_or_spec["spec"])
    log, _ = _build_and_run(spec)
    return log


# --------------------------------------------------------------------------------------
# Results file (append-only JSON lines)
# --------------------------------------------------------------------------------------


def read_results(path: str | Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """Records of a ``results.jsonl``. A last line without its newline (a run killed while
    writing) is ignored, and with ``repair=True`` cut off the file, so the next append
    starts on a fresh line; any other undecodable line raises ValueError."""
    p = Path(path)
    if not p.is_file():
        return []
    data = p.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        if repair:
            with open(p, "r+b") as f:
                f.truncate(cut)
        data = data[:cut]
    out = []
    for n, line in enumerate(data.decode("utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p}:{n}: not a JSON record ({exc}); fix or delete the line") from None
    return out


def _append(path: Path, record: dict[str, Any]) -> None:
    line = json.dumps(record, separators=(",", ":"), allow_nan=False, default=_json_default) + "\n"
    with open(path, "a", encoding="utf-8") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# --------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------


@dataclass
class BatchSpec:
    """A batch: world sets x pairs x seeds, on one plant with one configuration.

    worlds: world-set arguments (module docstring). barn_dir: folder for ``barn:``
    (default :func:`default_barn_dir`). pairs_file: YAML pairs (:func:`load_pairs_file`)
    for non-BARN worlds; otherwise ``num_pairs`` are sampled with ``pair_seed``,
    ``min_clearance_m`` (default d_s + 0.1 m), ``min_separation_m`` and connected at
    d_s + 0.02 m (just above the distance the solver imposes). seeds: lidar / estimate
    noise seeds. plant: kinematic | quadrotor | ground.
    config: path, built-in name, mapping or ControllerConfig (default ``ground_robot``).
    time_budget_s: overrides the solver's time budget (e.g. 10 for runs that never depend
    on the machine's speed). planner: "none" | "gap" (+ planner_options, PlannerConfig
    fields; inflation defaults to d_s). duration_s: default 100 (BARN's limit).
    goal_tolerance_m: default 1.0 for BARN worlds, 0.5 otherwise. body_radius_m: the
    collision disc (default 0.33, the Jackal's circumscribed radius). altitude_m: z of
    every start and goal. lidar: LidarConfig fields (default 360 beams, 10 m).
    out_dir: results folder. workers: processes (default os.cpu_count()). scheduler: a Dask
    scheduler address or a ``dask.distributed.Client``. retry_errors: rerun records whose
    outcome is "error".
    """

    worlds: Sequence[str]
    out_dir: str | Path = "out/bench-worlds"
    barn_dir: str | Path | None = None
    pairs_file: str | Path | None = None
    num_pairs: int = 20
    pair_seed: int = 0
    min_clearance_m: float | None = None
    min_separation_m: float = 3.0
    seeds: Sequence[int] = (0,)
    plant: str = "ground"
    config: Any = None
    time_budget_s: float | None = None
    planner: str = "none"
    planner_options: Mapping[str, Any] = field(default_factory=dict)
    duration_s: float = BARN_TIME_LIMIT_S
    goal_tolerance_m: float | None = None
    body_radius_m: float = 0.33
    altitude_m: float = 0.3
    stuck_window_s: float = 8.0
    lidar: Mapping[str, Any] = field(default_factory=dict)
    workers: int | None = None
    scheduler: Any = None
    retry_errors: bool = False

    def validate(self) -> None:
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {self.planner!r}")
        if not list(self.worlds):
            raise ValueError("give at least one world set")
        if not list(self.seeds):
            raise ValueError("give at least one seed")
        for name in ("duration_s", "body_radius_m", "min_separation_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if self.num_pairs < 1:
            raise ValueError(f"num_pairs must be >= 1, got {self.num_pairs}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            raise ValueError(f"time_budget_s must be > 0, got {self.time_budget_s}")


@dataclass
class BatchResult:
    """What :func:`run_batch` did. records: this batch's records (old and new), in run
    order. computed / skipped: counts. files: written paths by name."""

    records: list[dict[str, Any]]
    computed: int
    skipped: int
    files: dict[str, Path]
    sets: list[WorldSet]
    summary_rows: list[dict[str, Any]]


def _controller_config(spec: BatchSpec):
    cfg, label = resolve_config(spec.config)
    if spec.time_budget_s is not None:
        cfg = cfg.replace(solver=dataclasses.replace(cfg.solver, time_budget_s=float(spec.time_budget_s)))
        label = f"{label}+budget{spec.time_budget_s:g}"
    return cfg, label


def plan_runs(spec: BatchSpec) -> tuple[list[RunSpec], list[WorldSet]]:
    """Resolve the world sets and pairs into the ordered list of RunSpecs (the parent's work,
    no simulation)."""
    from .lidar import LidarConfig
    from .local_planner import PlannerConfig

    spec.validate()
    cfg, label = _controller_config(spec)
    cfg_dict = cfg.to_dict()
    d_s = cfg.safety.distance_m
    lidar_dict = dataclasses.asdict(LidarConfig(**dict(spec.lidar)))
    planner_dict = None
    if spec.planner == "gap":
        opts = {"inflation_m": d_s, "cruise_speed_mps": 0.8, "goal_radius_m": 1.0}
        opts.update(dict(spec.planner_options))
        planner_dict = dataclasses.asdict(PlannerConfig(**opts))
    pairs_by_world = load_pairs_file(spec.pairs_file) if spec.pairs_file else {}
    min_clear = spec.min_clearance_m if spec.min_clearance_m is not None else d_s + 0.10
    sets = [resolve_world_set(w, spec.barn_dir) for w in spec.worlds]
    runs: list[RunSpec] = []
    for ws in sets:
        for entry in ws.worlds:
            if entry.kind == "barn":
                pairs = [StartGoal(BARN_START_M, BARN_GOAL_M, BARN_START_YAW_RAD, "barn")]
                tol = spec.goal_tolerance_m if spec.goal_tolerance_m is not None else BARN_GOAL_RADIUS_M
            else:
                tol = spec.goal_tolerance_m if spec.goal_tolerance_m is not None else 0.5
                named = pairs_by_world.get(entry.name) or pairs_by_world.get(Path(entry.path).name)
                if named is not None:
                    pairs = named
                else:
                    world = entry.load()
                    pairs = sample_start_goal_pairs(
                        world, spec.num_pairs, seed=spec.pair_seed, min_clearance_m=min_clear,
                        min_separation_m=spec.min_separation_m, connect_clearance_m=d_s + 0.02,
                        height_m=spec.altitude_m,
                    )
            digest = entry.digest
            for pair in pairs:
                pair = pair.with_altitude(spec.altitude_m)
                for seed in spec.seeds:
                    runs.append(
                        RunSpec(
                            set_name=ws.name, world=entry, pair=pair, seed=int(seed), plant=spec.plant,
                            config=cfg_dict, config_name=label, duration_s=float(spec.duration_s),
                            goal_tolerance_m=float(tol), body_radius_m=float(spec.body_radius_m),
                            lidar=lidar_dict, planner=planner_dict, stuck_window_s=float(spec.stuck_window_s),
                            world_digest=digest,
                        )
                    )
    return runs, sets


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the sim extra
        return None
    return tqdm(total=total, desc=desc, unit="run", disable=None, leave=True)


def _iter_process_pool(pending: list[RunSpec], workers: int):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: no fork of a parent that may hold threads (tqdm's monitor, dask, BLAS pools).
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(execute_run, r.to_dict()) for r in pending]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _iter_dask(pending: list[RunSpec], scheduler: Any):
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ValueError(
            "--scheduler needs dask.distributed: pip install 'dask[distributed]' (or the pcmpc[dask] extra)"
        ) from None
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = [client.submit(execute_run, r.to_dict(), pure=False, key=f"pcmpc-run-{i}-{time.time_ns()}") for i, r in enumerate(pending)]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()


def run_batch(spec: BatchSpec, *, progress: bool = True, on_record: Callable[[dict], None] | None = None) -> BatchResult:
    """Run (or resume) a batch: skips every run whose key is already in
    ``out_dir/results.jsonl``, runs the rest serially (``workers=1``), on a process pool,
    or on a Dask cluster, appends each finished record, then writes the summaries.

    Workers are *spawned* (never forked from a parent that may hold threads), so a script
    that calls this with ``workers > 1`` must do so under ``if __name__ == "__main__":``
    (the workers re-import the main module, as with any spawn-based pool)."""
    runs, sets = plan_runs(spec)
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = out / _RESULTS
    old = read_results(results, repair=True)
    done = {}
    for r in old:
        if spec.retry_errors and r.get("outcome") == "error":
            continue
        done[r["key"]] = r
    seen: set[str] = set()
    pending = []
    for r in runs:
        if r.key in done or r.key in seen:
            continue
        seen.add(r.key)
        pending.append(r)
    workers = spec.workers or os.cpu_count() or 1
    workers = max(1, min(workers, len(pending))) if pending else 1
    bar = _progress(len(pending), f"bench-worlds ({spec.plant})", progress)
    new: dict[str, dict] = {}
    try:
        if not pending:
            it: Iterable[dict] = iter(())
        elif spec.scheduler is not None:
            it = _iter_dask(pending, spec.scheduler)
        elif workers == 1:
            it = (execute_run(r) for r in pending)
        else:
            it = _iter_process_pool(pending, workers)
        for rec in it:
            _append(results, rec)
            new[rec["key"]] = rec
            if on_record is not None:
                on_record(rec)
            if bar is not None:
                bar.set_postfix_str(f"{rec['world']} {rec['outcome']}", refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    by_key = {**done, **new}
    records = []
    listed: set[str] = set()
    for r in runs:
        if r.key in by_key and r.key not in listed:
            records.append(by_key[r.key])
            listed.add(r.key)
    rows = summarize(records)
    files = {"results": results}
    files.update(write_summary(records, out, rows=rows))
    return BatchResult(records, computed=len(new), skipped=len(runs) - len(pending), files=files, sets=sets, summary_rows=rows)


# --------------------------------------------------------------------------------------
# Summaries
# --------------------------------------------------------------------------------------


def _mean(xs: Iterable[float | None]) -> float | None:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def summarize(records: Sequence[Mapping[str, Any]], by: Sequence[str] = ("set", "plant", "planner", "config_name")) -> list[dict[str, Any]]:
    """One row per group (default: set x plant x planner x config): counts and rates of
    each outcome, mean BARN score (BARN sets), mean time of successful runs, closest true
    approach, solve time (step-weighted mean, median of the runs' p95, max), and the
    number of non-optimal commands by status."""
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault(tuple(r.get(k) for k in by), []).append(r)
    rows = []
    for key, rs in groups.items():
        n = len(rs)
        row: dict[str, Any] = dict(zip(by, key))
        row["worlds"] = len({r["world"] for r in rs})
        row["runs"] = n
        for o in OUTCOMES:
            c = sum(1 for r in rs if r.get("outcome") == o)
            row[o] = c
            row[f"{o}_rate"] = c / n if n else 0.0
        scores = [r["score"] for r in rs if r.get("score") is not None]
        row["mean_score"] = float(np.mean(scores)) if scores else None
        row["mean_time_s"] = _mean(r.get("time_s") for r in rs if r.get("success"))
        ok = [r for r in rs if r.get("outcome") != "error"]
        dists = [r["min_true_distance_m"] for r in ok if r.get("min_true_distance_m") is not None]
        row["min_true_distance_m"] = float(min(dists)) if dists else None
        steps = np.array([r.get("steps", 0) for r in ok], dtype=float)
        means = np.array([r.get("solve_time_mean_ms") or 0.0 for r in ok], dtype=float)
        row["solve_mean_ms"] = float((steps * means).sum() / steps.sum()) if steps.sum() else None
        p95 = [r["solve_time_p95_ms"] for r in ok if r.get("solve_time_p95_ms") is not None]
        row["solve_p95_ms"] = float(np.median(p95)) if p95 else None
        mx = [r["solve_time_max_ms"] for r in ok if r.get("solve_time_max_ms") is not None]
        row["solve_max_ms"] = float(max(mx)) if mx else None
        counts: dict[str, int] = {}
        for r in ok:
            for s, c in (r.get("status_counts") or {}).items():
                counts[s] = counts.get(s, 0) + int(c)
        row["steps"] = int(steps.sum())
        for s in ("safe_suboptimal", "recovery", "fallback"):
            row[f"{s}_steps"] = counts.get(s, 0)
        rows.append(row)
    return rows


def barn_metric_analysis(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Which BARN difficulty metric predicts failure: per metric, over the BARN worlds of
    ``records`` (failure rate per world over its runs), the point-biserial correlation of
    the metric with failure (r, two-sided p) and the AUC of the metric as a failure
    predictor (Mann-Whitney U / (n_fail n_ok); 0.5 = no information, > 0.5 = larger values
    fail more). Empty when no world failed or none succeeded. With 30 worlds and a handful
    of failures these are indications, not findings."""
    from scipy import stats

    per_world: dict[str, dict[str, Any]] = {}
    for r in records:
        if r.get("kind") != "barn" or not r.get("barn_metrics") or r.get("outcome") == "error":
            continue
        w = per_world.setdefault(r["world"], {"metrics": r["barn_metrics"], "n": 0, "fail": 0})
        w["n"] += 1
        w["fail"] += 0 if r.get("success") else 1
    if not per_world:
        return []
    fail = np.array([w["fail"] / w["n"] for w in per_world.values()])
    failed = fail > 0.5
    if failed.all() or not failed.any():
        return []
    out = []
    for name in BARN_METRICS:
        x = np.array([w["metrics"][name] for w in per_world.values()], dtype=float)
        r, p = stats.pointbiserialr(failed.astype(float), x)
        u = stats.mannwhitneyu(x[failed], x[~failed], alternative="two-sided").statistic
        auc = float(u) / (failed.sum() * (~failed).sum())
        out.append({
            "metric": name, "r": float(r), "p": float(p), "auc": auc,
            "mean_failed": float(x[failed].mean()), "mean_succeeded": float(x[~failed].mean()),
            "worlds": int(len(x)), "failed_worlds": int(failed.sum()),
        })
    return out


_CSV_COLUMNS = (
    "set", "plant", "planner", "config_name", "worlds", "runs", "success", "collision", "stuck", "timeout", "error",
    "success_rate", "collision_rate", "stuck_rate", "timeout_rate", "mean_score", "mean_time_s",
    "min_true_distance_m", "solve_mean_ms", "solve_p95_ms", "solve_max_ms", "steps",
    "safe_suboptimal_steps", "recovery_steps", "fallback_steps",
)


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _pct(c: int, n: int) -> str:
    return f"{c}/{n} ({100.0 * c / n:.0f} %)" if n else "–"


def summary_markdown(rows: Sequence[Mapping[str, Any]], analysis: Sequence[Mapping[str, Any]] = ()) -> str:
    """The summary rows (and the BARN metric analysis) as Markdown tables."""
    buf = io.StringIO()
    buf.write("| set | plant | planner | config | runs | success | collision | stuck | timeout | error "
              "| mean score | mean time (s) | min clearance (m) | solve mean / p95 / max (ms) | recovery / fallback steps |\n")
    buf.write("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        n = r["runs"]
        buf.write(
            f"| {r['set']} | {r['plant']} | {r['planner']} | {r['config_name']} | {n} | {_pct(r['success'], n)} "
            f"| {_pct(r['collision'], n)} | {_pct(r['stuck'], n)} | {_pct(r['timeout'], n)} | {r['error']} "
            f"| {_fmt(r['mean_score'])} | {_fmt(r['mean_time_s'], 1)} | {_fmt(r['min_true_distance_m'])} "
            f"| {_fmt(r['solve_mean_ms'], 2)} / {_fmt(r['solve_p95_ms'], 2)} / {_fmt(r['solve_max_ms'], 1)} "
            f"| {r['recovery_steps']} / {r['fallback_steps']} |\n"
        )
    if analysis:
        buf.write("\nBARN difficulty metrics vs failure (per world; point-biserial r, two-sided p; AUC of the "
                  f"metric as a failure predictor; {analysis[0]['failed_worlds']} of {analysis[0]['worlds']} worlds failed "
                  "— few failures, read as indications):\n\n")
        buf.write("| metric | r | p | AUC | mean (failed) | mean (succeeded) |\n|---|---|---|---|---|---|\n")
        for a in analysis:
            buf.write(f"| {a['metric']} | {a['r']:+.2f} | {a['p']:.3f} | {a['auc']:.2f} | {a['mean_failed']:.3f} "
                      f"| {a['mean_succeeded']:.3f} |\n")
    return buf.getvalue()


def write_summary(records: Sequence[Mapping[str, Any]], out_dir: str | Path, *, rows=None) -> dict[str, Path]:
    """summary.csv, summary.md (with the BARN analysis when BARN worlds are present) and
    worlds.csv (one row per world x plant x planner x config) in ``out_dir``."""
    out = Path(out_dir)
    rows = summarize(records) if rows is None else rows
    files = {}
    p = out / "summary.csv"
    with open(p, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(_CSV_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in _CSV_COLUMNS})
    files["summary_csv"] = p
    analysis = []
    for key in {(r.get("plant"), r.get("planner"), r.get("config_name")) for r in records if r.get("kind") == "barn"}:
        sub = [r for r in records if r.get("kind") == "barn" and (r.get("plant"), r.get("planner"), r.get("config_name")) == key]
        a = barn_metric_analysis(sub)
        if a:
            analysis.append((key, a))
    md = "# bench-worlds summary\n\n" + summary_markdown(rows)
    for key, a in sorted(analysis, key=lambda t: tuple(map(str, t[0]))):
        md += f"\n## BARN metrics — plant {key[0]}, planner {key[1]}, config {key[2]}\n\n"
        md += _analysis_md(a)
    p = out / "summary.md"
    p.write_text(md)
    files["summary_md"] = p
    wrows = summarize(records, by=("set", "world", "plant", "planner", "config_name"))
    p = out / "worlds.csv"
    cols = ["set", "world", "plant", "planner", "config_name", "runs", "success", "collision", "stuck", "timeout",
            "error", "mean_score", "mean_time_s", "min_true_distance_m", "solve_mean_ms", "solve_max_ms"]
    with open(p, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in wrows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    files["worlds_csv"] = p
    return files


def _analysis_md(analysis: Sequence[Mapping[str, Any]]) -> str:
    a0 = analysis[0]
    s = (f"{a0['failed_worlds']} of {a0['worlds']} worlds failed (majority of runs). Point-biserial r and two-sided p "
         "of metric vs failure; AUC of the metric as a failure predictor (0.5: none). Few failures: indications only.\n\n")
    s += "| metric | r | p | AUC | mean (failed) | mean (succeeded) |\n|---|---|---|---|---|---|\n"
    for a in analysis:
        s += (f"| {a['metric']} | {a['r']:+.2f} | {a['p']:.3f} | {a['auc']:.2f} | {a['mean_failed']:.3f} "
              f"| {a['mean_succeeded']:.3f} |\n")
    return s


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------


def plot_success_vs_metrics(records: Sequence[Mapping[str, Any]], path: str | Path, *, title: str = "") -> Path:
    """Per BARN world, the 5 difficulty metrics against the outcome (success rate over its
    runs; markers by majority outcome). PNG at ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    per: dict[str, dict[str, Any]] = {}
    for r in records:
        if r.get("kind") != "barn" or not r.get("barn_metrics"):
            continue
        w = per.setdefault(r["world"], {"m": r["barn_metrics"], "runs": []})
        w["runs"].append(r.get("outcome"))
    fig = Figure(figsize=(14, 3.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(BARN_METRICS), sharey=True)
    style = {"success": ("o", "tab:green"), "stuck": ("s", "tab:orange"), "timeout": ("D", "tab:purple"),
             "collision": ("X", "tab:red"), "error": ("x", "black")}
    rng = np.random.default_rng(0)
    for ax, name in zip(axes, BARN_METRICS):
        for wname, w in per.items():
            rate = sum(o == "success" for o in w["runs"]) / len(w["runs"])
            maj = max(set(w["runs"]), key=w["runs"].count)
            mk, col = style.get(maj, ("o", "grey"))
            ax.scatter(w["m"][name], rate + rng.uniform(-0.03, 0.03), marker=mk, color=col, s=28)
        ax.set_xlabel(name.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate (jittered)")
    for o, (mk, col) in style.items():
        axes[-1].scatter([], [], marker=mk, color=col, label=o)
    axes[-1].legend(loc="center right", fontsize=8)
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def plot_record_trajectory(record: Mapping[str, Any], path: str | Path) -> Path:
    """The run of ``record``: with :func:`pcmpc.plots.plot_trajectory` when that module is
    available (re-runs the record), else a small figure from the stored coarse
    trajectory."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        from ..plots import plot_trajectory
    except ImportError:
        plot_trajectory = None
    if plot_trajectory is not None:
        log = rerun_log(record)
        plot_trajectory(log, path)
        return path
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    world = _load_world_entry(record["world_file"], record["kind"])
    fig = Figure(figsize=(5, 6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for cx, cy, r in world.circles:
        ax.add_patch(Circle((cx, cy), r, color="0.5"))
    for poly in world.polygons:
        ax.fill(poly[:, 0], poly[:, 1], color="0.5")
    t = np.asarray(record["trajectory_xy"])
    ax.plot(t[:, 0], t[:, 1], "-", color="tab:blue")
    ax.plot(*record["start_m"][:2], "go")
    ax.plot(*record["goal_m"][:2], "y*", ms=14)
    ax.set_aspect("equal")
    ax.set_title(f"{record['world']} {record['pair']}: {record['outcome']}")
    fig.savefig(path)
    return path


# --------------------------------------------------------------------------------------
# Command line (registered in pcmpc.cli._PLUGIN_COMMANDS)
# --------------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``pcmpc bench-worlds`` (no heavy imports here)."""
    p.add_argument("worlds", nargs="+", metavar="WORLDS",
                   help="world sets: barn:A-B[@FOLDER], barn:i,j,..., a folder, a glob pattern or a file")
    p.add_argument("--barn-dir", metavar="DIR", help="BARN folder for barn: sets (default: $PCMPC_BARN_DIR or ../shared/data/barn)")
    p.add_argument("--pairs", metavar="FILE", help="YAML of start/goal pairs per world (non-BARN worlds)")
    p.add_argument("--num-pairs", type=int, default=20, metavar="N", help="pairs sampled per non-BARN world without --pairs (default: %(default)s)")
    p.add_argument("--pair-seed", type=int, default=0, metavar="S", help="seed of the pair sampling (default: %(default)s)")
    p.add_argument("--min-clearance", type=float, metavar="M", help="clearance of sampled starts and goals (default: d_s + 0.1 m)")
    p.add_argument("--min-separation", type=float, default=3.0, metavar="M", help="start-goal distance of sampled pairs (default: %(default)s)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], metavar="S", help="run seeds: lidar / estimate noise (default: 0)")
    p.add_argument("--plant", choices=PLANTS, default="ground",
                   help="ground: planar kinematic model, z locked; kinematic: the NMPC's model; quadrotor: rotorpy "
                        "rigid body at --altitude (default: %(default)s)")
    p.add_argument("--config", metavar="FILE|NAME", default="ground_robot",
                   help="controller configuration: a YAML file, a built-in name (ground_robot) or 'paper' (default: %(default)s)")
    p.add_argument("--time-budget", type=float, metavar="S", help="override the solver time budget (e.g. 10: results independent of machine load)")
    p.add_argument("--planner", choices=PLANNERS, default="none",
                   help="high-level waypoint source: none (the goal itself) or gap (sub-goals over the current scan)")
    p.add_argument("--duration", type=float, default=BARN_TIME_LIMIT_S, metavar="S", help="simulated time limit per run (default: %(default)s)")
    p.add_argument("--goal-tolerance", type=float, metavar="M", help="reached radius (default: 1.0 on BARN worlds, 0.5 elsewhere)")
    p.add_argument("--body-radius", type=float, default=0.33, metavar="M", help="collision disc radius (default: %(default)s, Jackal circumscribed)")
    p.add_argument("--altitude", type=float, default=0.3, metavar="M", help="z of starts and goals (default: %(default)s)")
    p.add_argument("--lidar-noise", type=float, metavar="STD_M", help="lidar range noise, standard deviation (m)")
    p.add_argument("--out", metavar="DIR", default="out/bench-worlds", help="output folder (default: %(default)s)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (needs dask[distributed])")
    p.add_argument("--retry-errors", action="store_true", help="rerun the runs recorded with outcome 'error'")
    p.add_argument("--figures", action="store_true", help="also write figures (BARN: success vs metrics) to OUT/figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """``pcmpc bench-worlds``: run the batch, print the summary table and the files."""
    lidar = {}
    if args.lidar_noise is not None:
        if not args.lidar_noise >= 0:
            raise ValueError(f"--lidar-noise must be >= 0, got {args.lidar_noise}")
        lidar["range_noise_std_m"] = args.lidar_noise
    spec = BatchSpec(
        worlds=args.worlds, out_dir=args.out, barn_dir=args.barn_dir, pairs_file=args.pairs, num_pairs=args.num_pairs,
        pair_seed=args.pair_seed, min_clearance_m=args.min_clearance, min_separation_m=args.min_separation,
        seeds=args.seeds, plant=args.plant, config=args.config, time_budget_s=args.time_budget, planner=args.planner,
        duration_s=args.duration, goal_tolerance_m=args.goal_tolerance, body_radius_m=args.body_radius,
        altitude_m=args.altitude, lidar=lidar, workers=args.workers, scheduler=args.scheduler,
        retry_errors=args.retry_errors,
    )
    res = run_batch(spec, progress=not args.no_progress)
    for ws in res.sets:
        if ws.skipped:
            print(f"{ws.name}: {len(ws.skipped)} index(es) without a grid file skipped", file=sys.stderr)
    print(f"{res.computed} run(s) computed, {res.skipped} already in {res.files['results']}")
    print(summary_markdown(res.summary_rows))
    if args.figures and any(r.get("kind") == "barn" for r in res.records):
        f = plot_success_vs_metrics(res.records, Path(args.out) / "figures" / "barn_success_vs_metrics.png")
        res.files["figure"] = f
    for name, f in res.files.items():
        print(f"  wrote {f}" if name != "results" else f"  results in {f}")
    return 0
