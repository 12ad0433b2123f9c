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
    obstacles: [...]              # primitive list (see pcmpc.sim.worlds.primitives), or
    world: relative/path.yaml     # any file load_world reads (map_server, BARN .npy, SDF)

Unknown top-level keys are refused by name (a typo must not silently change a run).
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

__all__ = ["Scenario", "load_scenario", "builtin_scenarios", "resolve_scenario"]

_KEYS = {
    "name", "title", "description", "expect", "start_m", "start_yaw_rad", "goal", "waypoints",
    "switch_radius_m", "duration_s", "goal_tolerance_m", "body_radius_m", "lidar", "obstacles", "world",
}
_EXPECT = ("reached", "stopped")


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


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario YAML. Errors (ValueError) name the file and the key."""
    path = Path(path)
    data = read_yaml(path, "scenario")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a scenario must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; allowed: {sorted(_KEYS)}")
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
        world_path = Path(str(data["world"]))
        if not world_path.is_absolute():
            world_path = path.parent / world_path
        world = load_world(world_path)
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
    run_kw = {k: data[k] for k in ("duration_s", "goal_tolerance_m", "body_radius_m") if k in data}
    lidar = data.get("lidar", {}) or {}
    if not isinstance(lidar, dict):
        raise ValueError(f"lidar must be a mapping of LidarConfig fields, got {lidar!r}")
    names = {f.name for f in dataclasses.fields(LidarConfig)}
    bad = sorted(set(lidar) - names)
    if bad:
        raise ValueError(f"lidar: unknown key(s) {bad}; allowed: {sorted(names)}")
    return Scenario(
        name=str(data.get("name", path.stem)),
        title=str(data.get("title", "")),
        description=str(data.get("description", "")).strip(),
        expect=expect,
        world=world,
        start_m=_vec3(data["start_m"], "start_m"),
        start_yaw_rad=float(data.get("start_yaw_rad", 0.0)),
        waypoints=waypoints,
        switch_radius_m=float(data.get("switch_radius_m", 0.5)),
        run=RunConfig(**run_kw),
        lidar=LidarConfig(**lidar),
        source=str(path),
    )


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
