"""Scenarios as data: a world, a start, a goal (or waypoints), lidar and run settings.

Scenario YAML (the built-in ones are in ``pcmpc/scenarios/``)::

    name: A                       # short name (default: file stem)
    title: One cylinder ahead     # optional
    description: ...              # optional
    expect: reached               # reached | stopped: what the paper shows (for tests, docs)
    start_m: [0, 0, 0]            # world frame, at rest
    start_yaw_rad: 0.0            # optional
    goal: {position_m: [0, 5, 2], velocity_mps: [0, 0, 0]}
    # or: waypoints: [[x, y, z], ...] with optional switch_radius_m (high-level planner)
    duration_s: 40
    goal_tolerance_m: 0.1
    body_radius_m: 0.25
    lidar: {num_beams: 360, max_range_m: 10, range_noise_std_m: 0.0, ...}   # LidarConfig fields
    # or lidar: {preset: ust10_270, mount_x_m: -0.065}  (a preset of pcmpc.sim.lidar, then overrides)
    obstacles: [...]              # primitive list (see pcmpc.sim.worlds.primitives; moving
                                  # discs/boxes included), or
    world: relative/path.yaml     # any file load_world reads (map_server, BARN .npy, SDF)
    # optional, added to the world:
    walkers:                      # generated walkers (pcmpc.sim.worlds.walkers)
      - {generator: toward, target: [0, 0], speed_mps: 1.2, start_distance_m: 7,
         approach_bearing_rad: 0.0, lateral_offset_m: 0.0, heading_offset_rad: 0.0,
         radius_m: 0.25, start_time_s: 0}
      - {generator: crowd, n: 10, seed: 3, area_m: [-5, 5, -5, 5], speed_range_mps: [0.5, 1.5],
         radius_m: 0.25, keep_clear_m: 1.0}      # no walker within body + 1 m of the start at t = 0
      - {generator: random, n: 5, seed: 4, area_m: [...], speed_range_mps: [...]}  # duration_s: the run's
    pedestrians: {file: tracks.txt, frame_period_s: 0.4, radius_m: 0.25, time_shift_s: 0}
    # any RunConfig field (pcmpc.sim.runner), e.g. the sensor timing and odometry errors:
    scan_period_s: 0.1
    scan_latency_s: 0.05
    coverage_memory_s: 3.0
    odometry_yaw_random_walk_rad_per_sqrt_s: 0.01
    base: A                       # inherit every key of another scenario (built-in name or a
                                  # path relative to this file); keys given here replace its keys

Unknown top-level keys are refused by name (a typo must not silently change a run).
``expect: safe`` claims no contact without claiming where the run ends.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import read_yaml, vector
from ..controller import Waypoint
from .lidar import LidarConfig
from .runner import FixedWaypoint, RunConfig, WaypointList
from .worlds import World, WorldFileError, load_world, world_from_obstacles
from .worlds.pedestrians import pedestrian_obstacles
from .worlds.walkers import crowd_crossing, random_walkers, walker_toward

__all__ = ["Scenario", "load_scenario", "builtin_scenarios", "resolve_scenario"]

_RUN_KEYS = frozenset(f.name for f in dataclasses.fields(RunConfig))
_KEYS = {
    "name", "title", "description", "expect", "start_m", "start_yaw_rad", "goal", "waypoints",
    "switch_radius_m", "lidar", "obstacles", "world", "walkers", "pedestrians", "base",
} | _RUN_KEYS
_EXPECT = ("reached", "stopped", "safe")
_GENERATOR_KEYS = {
    "toward": ({"target", "speed_mps", "start_distance_m"},
               {"approach_bearing_rad", "lateral_offset_m", "heading_offset_rad", "radius_m", "start_time_s", "name"}),
    "crowd": ({"n", "seed", "area_m"}, {"speed_range_mps", "radius_m", "keep_clear_m", "name"}),
    "random": ({"n", "seed", "area_m"}, {"speed_range_mps", "radius_m", "keep_clear_m", "duration_s", "name"}),
}
_PEDESTRIAN_KEYS = {"file", "frame_period_s", "frame_id_step", "radius_m", "time_shift_s"}


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario. waypoints: the final one is the goal; run: RunConfig."""

    name: str
    title: str
    description: str
    expect: str
    world: World
    start_m: np.ndarray
    start_yaw_rad: float
    waypoints: tuple[Waypoint, ...]
    switch_radius_m: float
    run: RunConfig
    lidar: LidarConfig
    source: str
    world_only: bool = False  # loaded from a bare world file: start and goal are placeholders

    @property
    def goal(self) -> Waypoint:
        return self.waypoints[-1]

    def waypoint_source(self):
        """A fresh waypoint source for one run (WaypointList keeps its own progress)."""
        if len(self.waypoints) == 1:
            return FixedWaypoint(self.waypoints[0])
        return WaypointList(list(self.waypoints), self.switch_radius_m)

    def with_overrides(self, *, start_m=None, goal_m=None, duration_s=None, **lidar_changes) -> "Scenario":
        """A copy with the start, the goal (position, (3,)), the duration or lidar fields replaced."""
        out = self
        if start_m is not None:
            out = dataclasses.replace(out, start_m=_vec3(start_m, "start"))
        if goal_m is not None:
            out = dataclasses.replace(out, waypoints=(Waypoint(_vec3(goal_m, "goal")),))
        if duration_s is not None:
            out = dataclasses.replace(out, run=dataclasses.replace(out.run, duration_s=duration_s))
        if lidar_changes:
            out = dataclasses.replace(out, lidar=dataclasses.replace(out.lidar, **lidar_changes))
        return out


def _vec3(value: Any, what: str) -> np.ndarray:
    return vector(f"{what} (x y z)", value, 3)


def _scenario_dir():
    return resources.files("pcmpc") / "scenarios"


def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario names -> files."""
    out = {}
    for entry in sorted(_scenario_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".yaml"):
            out[entry.name[: -len(".yaml")]] = Path(str(entry))
    return out


def _read_with_base(path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """The scenario mapping of ``path`` merged over its ``base`` (paths made absolute)."""
    data = read_yaml(path, "scenario")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a scenario must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
    data = dict(data)
    if isinstance(data.get("world"), str) and not Path(data["world"]).is_absolute():
        data["world"] = str(path.parent / data["world"])
    ped = data.get("pedestrians")
    if isinstance(ped, dict) and isinstance(ped.get("file"), str) and not Path(ped["file"]).is_absolute():
        data["pedestrians"] = {**ped, "file": str(path.parent / ped["file"])}
    if "base" not in data:
        return data
    base = data.pop("base")
    if not isinstance(base, str):
        raise ValueError(f"{path}: base must be a scenario name or file, got {base!r}")
    builtins = builtin_scenarios()
    base_path = builtins[base] if base in builtins else path.parent / base
    if not base_path.is_file():
        raise ValueError(f"{path}: base {base!r} is neither a built-in scenario nor a file")
    if base_path.resolve() in chain:
        raise ValueError(f"{path}: base cycle through {base_path}")
    merged = _read_with_base(base_path, chain + (path.resolve(),))
    merged.pop("name", None)
    # A derived scenario that gives its own world replaces the base's obstacles too.
    if "world" in data or "obstacles" in data:
        merged.pop("world", None)
        merged.pop("obstacles", None)
    merged.update(data)
    return merged


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario YAML. Errors (ValueError) name the file and the key."""
    path = Path(path)
    data = _read_with_base(path)
    try:
        return _parse(path, data)
    except WorldFileError:
        raise
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def _parse(path: Path, data: dict) -> Scenario:
    has_obs, has_world = "obstacles" in data, "world" in data
    if has_obs == has_world:
        raise ValueError("give exactly one of 'obstacles' (a list) or 'world' (a file)")
    if has_obs:
        world = world_from_obstacles(data["obstacles"], source=str(path))
    else:
        world = load_world(Path(str(data["world"])))
    if "goal" in data and "waypoints" in data:
        raise ValueError("give 'goal' or 'waypoints', not both")
    if "goal" in data:
        goal = data["goal"]
        if isinstance(goal, dict):
            extra = sorted(set(goal) - {"position_m", "velocity_mps"})
            if extra:
                raise ValueError(f"goal: unknown key(s) {extra}; allowed: position_m, velocity_mps")
            if "position_m" not in goal:
                raise ValueError("goal: missing key 'position_m'")
            waypoints = (Waypoint(goal["position_m"], goal.get("velocity_mps", (0.0, 0.0, 0.0))),)
        else:
            waypoints = (Waypoint.coerce(goal),)
    elif "waypoints" in data:
        wps = data["waypoints"]
        if not isinstance(wps, list) or not wps:
            raise ValueError("waypoints must be a non-empty list of [x, y, z]")
        waypoints = tuple(Waypoint.coerce(w) for w in wps)
    else:
        raise ValueError("missing key 'goal' (or 'waypoints')")
    if "start_m" not in data:
        raise ValueError("missing key 'start_m'")
    expect = str(data.get("expect", "reached"))
    if expect not in _EXPECT:
        raise ValueError(f"expect must be one of {_EXPECT}, got {expect!r}")
    run_kw = {k: data[k] for k in _RUN_KEYS if k in data}
    run = RunConfig(**run_kw)
    start = _vec3(data["start_m"], "start_m")
    world = _add_moving(world, data, start, run)
    lidar = dict(data.get("lidar", {}) or {})
    if not isinstance(data.get("lidar", {}) or {}, dict):
        raise ValueError(f"lidar must be a mapping of LidarConfig fields, got {data['lidar']!r}")
    names = {f.name for f in dataclasses.fields(LidarConfig)}
    bad = sorted(set(lidar) - names - {"preset"})
    if bad:
        raise ValueError(f"lidar: unknown key(s) {bad}; allowed: preset, {sorted(names)}")
    preset = lidar.pop("preset", None)
    try:
        lidar_cfg = LidarConfig.preset(str(preset), **lidar) if preset is not None else LidarConfig(**lidar)
    except ValueError as exc:
        raise ValueError(f"lidar: {exc}") from None
    return Scenario(
        name=str(data.get("name", path.stem)),
        title=str(data.get("title", "")),
        description=str(data.get("description", "")).strip(),
        expect=expect,
        world=world,
        start_m=start,
        start_yaw_rad=float(data.get("start_yaw_rad", 0.0)),
        waypoints=waypoints,
        switch_radius_m=float(data.get("switch_radius_m", 0.5)),
        run=run,
        lidar=lidar_cfg,
        source=str(path),
    )


def _add_moving(world: World, data: dict, start: np.ndarray, run: RunConfig) -> World:
    """The world with the scenario's ``walkers`` and ``pedestrians`` added."""
    extra: list = []
    walkers = data.get("walkers", []) or []
    if not isinstance(walkers, list):
        raise ValueError(f"walkers must be a list of generator mappings, got {walkers!r}")
    for i, spec in enumerate(walkers):
        where = f"walkers[{i}]"
        if not isinstance(spec, dict) or spec.get("generator") not in _GENERATOR_KEYS:
            raise ValueError(f"{where}: needs 'generator', one of {sorted(_GENERATOR_KEYS)}, got {spec!r}")
        gen = spec["generator"]
        required, optional = _GENERATOR_KEYS[gen]
        keys = set(spec) - {"generator"}
        if required - keys:
            raise ValueError(f"{where} ({gen}): missing key(s) {sorted(required - keys)}")
        if keys - required - optional:
            raise ValueError(
                f"{where} ({gen}): unknown key(s) {sorted(keys - required - optional)}; "
                f"allowed: {sorted(required | optional)}"
            )
        kw = {k: spec[k] for k in keys}
        try:
            if gen == "toward":
                kw.setdefault("name", f"walker_{i}")
                extra.append(walker_toward(kw.pop("target"), **kw))
                continue
            margin = float(kw.pop("keep_clear_m", 1.0))
            if not margin >= 0:
                raise ValueError(f"keep_clear_m must be >= 0, got {margin!r}")
            rng = np.random.default_rng(int(kw.pop("seed")))
            kw.setdefault("name", f"{gen}_{i}")
            common = dict(keep_clear=(start[0], start[1], run.body_radius_m + margin), world=world, height_m=start[2])
            if gen == "crowd":
                extra.extend(crowd_crossing(rng, int(kw.pop("n")), kw.pop("area_m"), **common, **kw))
            else:
                kw.setdefault("duration_s", run.duration_s)
                extra.extend(random_walkers(rng, int(kw.pop("n")), kw.pop("area_m"), **common, **kw))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where} ({gen}): {exc}") from None
    ped = data.get("pedestrians")
    if ped is not None:
        if not isinstance(ped, dict) or "file" not in ped or set(ped) - _PEDESTRIAN_KEYS:
            raise ValueError(f"pedestrians must be a mapping with 'file' and optional keys of {sorted(_PEDESTRIAN_KEYS)}")
        kw = {k: v for k, v in ped.items() if k != "file"}
        extra.extend(pedestrian_obstacles(ped["file"], **kw))
    return world.with_moving(extra) if extra else world


def resolve_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, a scenario YAML, or a bare world file (then
    ``world_only`` is set: start and goal are placeholders the caller must override)."""
    builtins = builtin_scenarios()
    if name_or_path in builtins:
        return load_scenario(builtins[name_or_path])
    path = Path(name_or_path)
    if not path.exists():
        raise ValueError(
            f"{name_or_path}: no such file and not a built-in scenario (built-in: {', '.join(builtins)})"
        )
    if path.suffix in (".yaml", ".yml"):
        head = read_yaml(path, "scenario or world")
        if isinstance(head, dict) and ("start_m" in head or "goal" in head or "waypoints" in head):
            return load_scenario(path)
    world = load_world(path)
    return Scenario(
        name=path.stem, title=f"World {path.name}", description="", expect="reached", world=world,
        start_m=np.zeros(3), start_yaw_rad=0.0, waypoints=(Waypoint(np.zeros(3)),), switch_radius_m=0.5,
        run=RunConfig(), lidar=LidarConfig(), source=str(path), world_only=True,
    )
