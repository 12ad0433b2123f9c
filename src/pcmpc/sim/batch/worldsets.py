"""World sets and start/goal pairs of a batch.

World sets (each positional argument of ``pcmpc bench-worlds`` is one set, summarised on
its own):

* ``barn:A-B`` / ``barn:i,j,k`` / ``barn:A-B@FOLDER``: BARN ``grid_{i}.npy`` files of a
  BARN folder (default ``../shared/data/barn``, or ``$PCMPC_BARN_DIR``); indices without a
  file are skipped (the shared copy holds 30 of the 300 worlds);
* a folder: its ``*.npy`` (BARN grids), ``*.yaml``/``*.yml`` worlds (map_server or
  primitive; other YAML files are ignored) and ``*.world`` files;
* a glob pattern or a single file of any format :func:`pcmpc.sim.worlds.load_world` reads
  (SDF is loaded with ``missing_models="skip"`` and ``unsupported_geometry="skip"``);
* ``car:A-B`` / ``car:KIND:A-B``: car-like scenarios (corridors, a turn, an S-bend, an
  offset gap) generated for the batch's car, each with its start/goal (:mod:`.carset`).

Start/goal pairs: BARN worlds use the benchmark's own pair (start (-2.25, 3.0) heading +y,
goal 10 m ahead along +y); ``car:`` worlds their own; other worlds take the pairs of a pairs file (YAML, see
:func:`load_pairs_file`) or pairs sampled with a seed in known free space
(:func:`sample_start_goal_pairs`: clearance, separation, connected at the controller's
d_s).
"""

from __future__ import annotations

import dataclasses
import glob as _glob
import hashlib
import json
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ..._checks import read_yaml
from .barn import barn_world, default_barn_dir

__all__ = [
    "StartGoal",
    "WorldEntry",
    "WorldSet",
    "load_world_entry",
    "resolve_world_set",
    "load_pairs_file",
    "free_space_bottleneck_m",
    "sample_start_goal_pairs",
]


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
        return load_world_entry(self.path, self.kind)

    @property
    def digest(self) -> str:
        h = hashlib.sha1()
        with open(self.path, "rb") as f:
            h.update(f.read(1 << 22))
        return h.hexdigest()[:10]


@dataclass(frozen=True)
class WorldSet:
    """The worlds of one positional argument (summarised together), with the pairs the
    set brings for its worlds, if any."""

    name: str
    worlds: tuple[WorldEntry, ...]
    skipped: tuple[str, ...] = ()
    #: start/goal pairs that come with the set (world name -> pairs; the ``car:`` set's)
    pairs: Mapping[str, tuple[StartGoal, ...]] = dataclasses.field(default_factory=dict)


_WORLD_CACHE: dict[tuple[str, str], Any] = {}


def load_world_entry(path: str, kind: str):
    """Load (and cache per process) a world: BARN grids get the containment wall."""
    key = (str(path), kind)
    if key not in _WORLD_CACHE:
        from ..worlds import WorldFileWarning, load_world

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


def parse_indices(text: str) -> list[int]:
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


def resolve_world_set(spec: str, barn_dir: str | Path | None = None, *, config=None,
                      generated_dir: str | Path | None = None) -> WorldSet:
    """Resolve one world-set argument (module docstring) to its world files. ``config``
    (a ControllerConfig) and ``generated_dir`` serve generated sets (``car:``,
    :mod:`.carset`: derived for the configuration's car, written under the folder).

    Raises ValueError when nothing matches."""
    spec = str(spec)
    from .carset import CAR_PREFIX, car_world_set

    if spec.startswith(CAR_PREFIX):
        if config is None:
            raise ValueError(f"{spec}: a car: set is derived for a controller configuration; none was given")
        return car_world_set(spec, config, generated_dir)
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
        for i in parse_indices(body):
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
