"""Seeded forest-like worlds of tree trunks, written as Gazebo SDF files.

A stand is a rectangle ``x in [-width/2, width/2]``, ``y in [0, depth]`` (metres, world
frame) of vertical cylinders (trunks) at a stated density (trees per hectare), placed by
complete spatial randomness (a Poisson forest, the usual model of a natural stand) on
condition that no two trunks overlap; trunk diameters (at breast height, DBH) are drawn
uniformly from a range. The number of trees of a stand is exactly ``round(density x area)``
so every world has the stated density, not a Poisson count around it.

Two presets (:data:`FOREST_PRESETS`), their numbers and where they come from:

* ``mature``: 500 trees/ha (5 per 100 m^2), DBH 7-59 cm. Forest plots of the German
  Biodiversity Exploratories (beech and conifer stands) have a mean stem density of
  488 +- 81 (SE) trees/ha for trees of DBH >= 7 cm, mean DBH 33 cm; 500 rounds the density,
  the DBH range is the inventory threshold (7 cm) to the same distance above the mean
  (59 cm), so its mean is 33 cm.
* ``dense``: 2000 trees/ha (20 per 100 m^2), DBH 7-25 cm: a young stand planted at
  2 m x 2.5 m spacing (10^4 m^2 / 5 m^2 = 2000 stems/ha, a common planting density) before
  its first thinning, with trunks of a thicket / pole stage; positions random, not on the
  planting grid, because a grid leaves straight lanes a random stand does not.

A world file holds one ``<model>`` per trunk (a static link with a ``<cylinder>`` collision
of the trunk's radius and ``trunk_height_m``, standing on z = 0), so it loads through
:func:`~pcmpc.sim.worlds.load_world` like any user's Gazebo world, and opens in Gazebo.
:func:`generate_forest_worlds` writes a folder of such worlds plus ``pairs.yaml`` (a start
1.5 m before the stand's near edge and a goal 1.5 m past its far edge, for ``pcmpc
bench-worlds --pairs``); both are outside every trunk by at least
``start_clearance_m``, so a vehicle starting at rest can always stop safely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

__all__ = [
    "ForestSpec",
    "FOREST_PRESETS",
    "ForestWorld",
    "forest_trunks",
    "forest_sdf",
    "write_forest_world",
    "generate_forest_worlds",
]

#: a run starts / ends this far before / past the stand (m along y)
_APPROACH_M = 1.5


@dataclass(frozen=True)
class ForestSpec:
    """A forest stand (module docstring).

    density_trees_per_ha: trees per hectare (> 0). trunk_diameter_range_m: (min, max) DBH,
    metres, 0 < min <= max. width_m, depth_m: the stand's extent across and along the
    direction of travel (m). trunk_height_m: cylinder length (m, the trunk stands on z = 0).
    start_clearance_m: the smallest distance from the start and the goal to any trunk
    surface (m). Raises ValueError naming the field."""

    density_trees_per_ha: float = 500.0
    trunk_diameter_range_m: tuple[float, float] = (0.07, 0.59)
    width_m: float = 20.0
    depth_m: float = 30.0
    trunk_height_m: float = 8.0
    start_clearance_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("density_trees_per_ha", "width_m", "depth_m", "trunk_height_m", "start_clearance_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"ForestSpec.{name} must be finite and > 0, got {v!r}")
        try:
            lo, hi = (float(v) for v in self.trunk_diameter_range_m)
        except (TypeError, ValueError):
            raise ValueError(
                f"ForestSpec.trunk_diameter_range_m must be (min, max), got {self.trunk_diameter_range_m!r}"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(
                f"ForestSpec.trunk_diameter_range_m must hold 0 < min <= max, got {self.trunk_diameter_range_m!r}"
            )
        object.__setattr__(self, "trunk_diameter_range_m", (lo, hi))
        # Rejection sampling of non-overlapping discs stalls long before the packing limit;
        # half the area covered by trunks is far beyond any forest (basal area ~0.5 %).
        if self.tree_count * math.pi * (hi / 2) ** 2 > 0.5 * self.width_m * self.depth_m:
            raise ValueError(
                f"ForestSpec.density_trees_per_ha = {self.density_trees_per_ha} with trunks up to {hi} m "
                "would cover more than half the stand"
            )
        if _APPROACH_M - hi / 2 < self.start_clearance_m:
            raise ValueError(
                f"ForestSpec.start_clearance_m must be <= {_APPROACH_M - hi / 2:.3f} m (start {_APPROACH_M} m "
                f"before the stand, trunks up to {hi / 2} m in radius), got {self.start_clearance_m!r}"
            )

    @property
    def tree_count(self) -> int:
        """round(density x area): the trees of one stand."""
        return int(round(self.density_trees_per_ha * self.width_m * self.depth_m / 1e4))


#: the stands of the module docstring
FOREST_PRESETS = {
    "mature": ForestSpec(500.0, (0.07, 0.59)),
    "dense": ForestSpec(2000.0, (0.07, 0.25)),
}


@dataclass(frozen=True)
class ForestWorld:
    """One generated stand. trunks_m: (T, 3) [x, y, radius] (m); start_m / goal_m: (x, y);
    path: the SDF file; seed: the generator's seed."""

    trunks_m: np.ndarray
    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    path: Path
    seed: int


def forest_trunks(spec: ForestSpec, rng: np.random.Generator, max_tries_per_tree: int = 1000) -> np.ndarray:
    """Trunks of one stand: (T, 3) [x, y, radius] in metres, T = spec.tree_count, no two
    overlapping (module docstring). Raises RuntimeError when the stand cannot be filled."""
    lo, hi = spec.trunk_diameter_range_m
    half = spec.width_m / 2
    out = np.zeros((spec.tree_count, 3))
    for i in range(spec.tree_count):
        r = 0.5 * float(rng.uniform(lo, hi))
        for _ in range(max_tries_per_tree):
            x, y = float(rng.uniform(-half, half)), float(rng.uniform(0.0, spec.depth_m))
            if i == 0 or np.all(np.hypot(out[:i, 0] - x, out[:i, 1] - y) >= out[:i, 2] + r):
                out[i] = (x, y, r)
                break
        else:
            raise RuntimeError(f"could not place tree {i + 1} of {spec.tree_count} without overlap")
    return out


def forest_sdf(trunks_m: np.ndarray, trunk_height_m: float, name: str = "forest") -> str:
    """A Gazebo SDF 1.6 world of static trunks (one model each), coordinates in full float
    precision (``repr``) so a loader reads back exactly the written values."""
    h = repr(float(trunk_height_m))
    lines = ['<?xml version="1.0"?>', '<sdf version="1.6">', f'  <world name="{name}">',
             "    <include><uri>model://ground_plane</uri></include>",
             "    <include><uri>model://sun</uri></include>"]
    for i, (x, y, r) in enumerate(np.asarray(trunks_m, dtype=float)):
        lines += [
            f'    <model name="tree_{i}">',
            "      <static>true</static>",
            f"      <pose>{float(x)!r} {float(y)!r} {float(trunk_height_m) / 2!r} 0 0 0</pose>",
            '      <link name="trunk">',
            '        <collision name="collision"><geometry><cylinder>'
            f"<radius>{float(r)!r}</radius><length>{h}</length></cylinder></geometry></collision>",
            '        <visual name="visual"><geometry><cylinder>'
            f"<radius>{float(r)!r}</radius><length>{h}</length></cylinder></geometry></visual>",
            "      </link>",
            "    </model>",
        ]
    lines += ["  </world>", "</sdf>", ""]
    return "\n".join(lines)


def _endpoints(spec: ForestSpec, trunks: np.ndarray, rng: np.random.Generator) -> tuple[tuple, tuple] | None:
    """A start before the stand and a goal past it (x in the middle half of the width), or
    None when one of them is within start_clearance_m of a trunk surface."""
    q = spec.width_m / 4
    start = (float(rng.uniform(-q, q)), -_APPROACH_M)
    goal = (float(rng.uniform(-q, q)), spec.depth_m + _APPROACH_M)
    for p in (start, goal):
        if trunks.size and np.min(np.hypot(trunks[:, 0] - p[0], trunks[:, 1] - p[1]) - trunks[:, 2]) < spec.start_clearance_m:
            return None
    return start, goal


def write_forest_world(path: str | Path, spec: ForestSpec, seed: int) -> ForestWorld:
    """Draw a stand from ``default_rng([seed, 15])`` and write it to ``path`` (SDF)."""
    rng = np.random.default_rng([int(seed), 15])
    trunks = forest_trunks(spec, rng)
    ends = None
    for _ in range(100):
        ends = _endpoints(spec, trunks, rng)
        if ends is not None:
            break
    if ends is None:  # pragma: no cover - the presets leave >= 1.2 m before the stand
        raise RuntimeError(f"no start/goal {spec.start_clearance_m} m clear of the trunks for seed {seed}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(forest_sdf(trunks, spec.trunk_height_m, name=p.stem), encoding="utf-8")
    return ForestWorld(trunks, ends[0], ends[1], p, int(seed))


def generate_forest_worlds(
    out_dir: str | Path, count: int, *, spec: ForestSpec | None = None, seed: int = 0, prefix: str = "forest",
) -> list[ForestWorld]:
    """Write ``count`` stands ``{prefix}_{seed + i}.world`` (seeds seed .. seed + count - 1)
    and ``pairs.yaml`` (one start/goal pair per world, merged into an existing file) to
    ``out_dir``. Raises ValueError for count < 1."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be an integer >= 1, got {count!r}")
    spec = spec or FOREST_PRESETS["mature"]
    out = Path(out_dir)
    worlds = [write_forest_world(out / f"{prefix}_{seed + i}.world", spec, seed + i) for i in range(int(count))]
    pairs_file = out / "pairs.yaml"
    pairs = yaml.safe_load(pairs_file.read_text()) if pairs_file.is_file() else {}
    for w in worlds:
        pairs[w.path.stem] = [{"start": list(w.start_m), "goal": list(w.goal_m)}]
    pairs_file.write_text(yaml.safe_dump(pairs, sort_keys=True), encoding="utf-8")
    return worlds

