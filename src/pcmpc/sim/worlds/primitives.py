"""Primitive YAML worlds: a list of cylinders, walls, boxes and polygons.

A primitive YAML world (``.yaml``/``.yml`` with a top-level ``obstacles`` list; other top-level
keys, e.g. a scenario's ``start``/``goal``, are ignored)::

    obstacles:
      - {type: cylinder, center: [0.0, 2.5], radius: 0.5}           # alias: circle
      - {type: wall, start: [-3, 4], end: [3, 4], thickness: 0.2}
      - {type: box, center: [1, 1], size: [0.5, 2.0], yaw: 0.3}
      - {type: polygon, vertices: [[0, 0], [1, 0], [0, 1]]}
      - {type: cylinder, center: [4, 0], radius: 0.3, height: [0.0, 1.2]}
      # moving obstacles (pcmpc.sim.worlds.moving):
      - {type: disc, radius: 0.25, start: [5, 0], velocity: [-1.0, 0.0]}          # constant velocity
      - {type: disc, radius: 0.25, start: [5, 0], velocity: [-1, 0], start_time: 2.0}  # at start at t = 2 s
      - {type: disc, radius: 0.3, path: [{time: 0, position: [0, 3]}, {time: 4, position: [4, 3]},
                                         {time: 8, position: [0, 3]}], loop: true}
      - {type: box, size: [1.0, 0.5], path: [{time: 0, position: [2, 2], yaw: 0.0},
                                             {time: 5, position: [2, 6], yaw: 1.57}], outside: absent}
      - {type: box, size: [1.0, 0.5], start: [0, 0], velocity: [0.5, 0], yaw: 0.3}

Every obstacle may carry ``height: [z_min, z_max]`` (metres, ``.inf`` allowed) and a
``name`` (a string, ignored). ``yaw`` is radians (or give ``yaw_deg`` instead; default 0).
A ``wall`` is the rectangle of total width ``thickness`` centred on the segment
start→end, flush with its ends (no end caps). A ``box`` is a rectangle of side lengths
``size`` = [along its x, along its y] rotated by ``yaw`` about ``center``. A ``polygon``
lists its vertices in either order, at least 3 distinct ones, without self-intersections;
a repeated closing vertex is dropped. Unknown keys inside an obstacle are refused.

A ``disc`` always moves; a ``box`` moves when it has ``velocity`` (with ``start``, the
centre at ``start_time``, default 0 s) or a ``path`` (waypoints ``{time, position,
[yaw]}`` with strictly increasing times, piecewise linear; ``loop: true`` repeats it;
``outside: hold | absent`` says whether the obstacle holds its end pose or leaves the
world outside the path's time span, default ``hold``). Times are seconds on the
simulation clock, velocities m/s, world frame.
:func:`world_from_obstacles` parses such a list (e.g. embedded in a scenario file).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ._files import existing_file, read_yaml_mapping
from .geometry import normalise_polygon, rectangle
from .moving import Box, ConstantVelocity, Disc, MovingObstacle, WaypointPath
from .types import World, WorldFileError

__all__ = ["world_from_obstacles", "load_primitive_yaml"]

_INF = math.inf

_OBSTACLE_KEYS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    # type: (required keys, optional keys); every type also allows 'type', 'height', 'name'
    "cylinder": (frozenset({"center", "radius"}), frozenset()),
    "wall": (frozenset({"start", "end", "thickness"}), frozenset()),
    "box": (frozenset({"center", "size"}), frozenset({"yaw", "yaw_deg"})),
    "polygon": (frozenset({"vertices"}), frozenset()),
    "disc": (frozenset({"radius"}), frozenset({"start", "velocity", "start_time", "path", "loop", "outside", "yaw"})),
}
_MOVING_KEYS = frozenset({"velocity", "start", "start_time", "path", "loop", "outside"})
_OBSTACLE_ALIASES = {"circle": "cylinder"}


class _EntryError(ValueError):
    pass


def _num(entry: Mapping[str, Any], key: str) -> float:
    v = entry[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _EntryError(f"'{key}' must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _EntryError(f"'{key}' must be finite, got {v!r}")
    return v


def _vec2(entry: Mapping[str, Any], key: str) -> np.ndarray:
    v = entry[key]
    if (
        not isinstance(v, (list, tuple))
        or len(v) != 2
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)
    ):
        raise _EntryError(f"'{key}' must be [x, y] (2 numbers), got {v!r}")
    out = np.array(v, dtype=float)
    if not np.isfinite(out).all():
        raise _EntryError(f"'{key}' must be finite, got {v!r}")
    return out


def _height(entry: Mapping[str, Any]) -> tuple[float, float]:
    if "height" not in entry:
        return (-_INF, _INF)
    v = entry["height"]
    if (
        not isinstance(v, (list, tuple))
        or len(v) != 2
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)
    ):
        raise _EntryError(f"'height' must be [z_min, z_max], got {v!r}")
    lo, hi = float(v[0]), float(v[1])
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        raise _EntryError(f"'height' must be [z_min, z_max] with z_min <= z_max, got {v!r}")
    return (lo, hi)


def _parse_obstacle(entry: Any) -> tuple[str, np.ndarray, tuple[float, float]]:
    """-> ('circle', [cx, cy, r], z), ('polygon', (V, 2), z) or ('moving', MovingObstacle, z);
    raises _EntryError."""
    if not isinstance(entry, Mapping):
        raise _EntryError(f"must be a mapping with a 'type', got {entry!r}")
    if "type" not in entry:
        raise _EntryError("missing key 'type' (one of cylinder, wall, box, polygon)")
    kind = entry["type"]
    kind = _OBSTACLE_ALIASES.get(kind, kind) if isinstance(kind, str) else kind
    if kind not in _OBSTACLE_KEYS:
        raise _EntryError(f"unknown type {entry['type']!r}; expected one of cylinder, wall, box, polygon, disc")
    if kind == "box" and ("path" in entry or "velocity" in entry):
        return _parse_moving(entry, "box")
    required, optional = _OBSTACLE_KEYS[kind]
    allowed = required | optional | {"type", "height", "name"}
    unknown = sorted(str(k) for k in entry if k not in allowed)
    if unknown:
        raise _EntryError(f"unknown key(s) {unknown} for a {kind}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(entry))
    if missing:
        raise _EntryError(f"missing key(s) {missing} for a {kind}")
    if "name" in entry and not isinstance(entry["name"], str):
        raise _EntryError(f"'name' must be a string, got {entry['name']!r}")
    if kind == "disc":
        return _parse_moving(entry, "disc")
    z = _height(entry)
    if kind == "cylinder":
        c = _vec2(entry, "center")
        r = _num(entry, "radius")
        if r <= 0:
            raise _EntryError(f"'radius' must be > 0, got {r!r}")
        return "circle", np.array([c[0], c[1], r]), z
    if kind == "wall":
        a = _vec2(entry, "start")
        b = _vec2(entry, "end")
        t = _num(entry, "thickness")
        if t <= 0:
            raise _EntryError(f"'thickness' must be > 0, got {t!r}")
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        if length == 0:
            raise _EntryError("'start' and 'end' coincide (zero-length wall)")
        u = d / length
        n = np.array([-u[1], u[0]])
        return "polygon", rectangle((a + b) / 2, u * length / 2, n * t / 2), z
    if kind == "box":
        c = _vec2(entry, "center")
        size = _vec2(entry, "size")
        if np.any(size <= 0):
            raise _EntryError(f"'size' must be 2 positive numbers, got {entry['size']!r}")
        if "yaw" in entry and "yaw_deg" in entry:
            raise _EntryError("give 'yaw' (radians) or 'yaw_deg', not both")
        if "yaw" in entry:
            yaw = _num(entry, "yaw")
        elif "yaw_deg" in entry:
            yaw = math.radians(_num(entry, "yaw_deg"))
        else:
            yaw = 0.0
        u = np.array([math.cos(yaw), math.sin(yaw)])
        v = np.array([-u[1], u[0]])
        return "polygon", rectangle(c, u * size[0] / 2, v * size[1] / 2), z
    # polygon
    verts = entry["vertices"]
    if not isinstance(verts, (list, tuple)) or any(
        not isinstance(p, (list, tuple))
        or len(p) != 2
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in p)
        for p in verts
    ):
        raise _EntryError(f"'vertices' must be a list of [x, y] pairs, got {verts!r}")
    try:
        return "polygon", normalise_polygon(verts, "'vertices'"), z
    except ValueError as exc:
        raise _EntryError(str(exc)) from None


def _yaw(entry: Mapping[str, Any]) -> float:
    if "yaw" in entry and "yaw_deg" in entry:
        raise _EntryError("give 'yaw' (radians) or 'yaw_deg', not both")
    if "yaw" in entry:
        return _num(entry, "yaw")
    if "yaw_deg" in entry:
        return math.radians(_num(entry, "yaw_deg"))
    return 0.0


def _parse_moving(entry: Mapping[str, Any], kind: str) -> tuple[str, MovingObstacle, tuple[float, float]]:
    """A moving disc or box entry -> ('moving', MovingObstacle, z); raises _EntryError."""
    shape_keys = {"radius"} if kind == "disc" else {"size"}
    allowed = shape_keys | _MOVING_KEYS | {"type", "height", "name", "yaw", "yaw_deg"}
    unknown = sorted(str(k) for k in entry if k not in allowed)
    if unknown:
        raise _EntryError(f"unknown key(s) {unknown} for a moving {kind}; allowed: {sorted(allowed)}")
    missing = sorted(shape_keys - set(entry))
    if missing:
        raise _EntryError(f"missing key(s) {missing} for a moving {kind}")
    if "name" in entry and not isinstance(entry["name"], str):
        raise _EntryError(f"'name' must be a string, got {entry['name']!r}")
    z = _height(entry)
    if kind == "disc":
        r = _num(entry, "radius")
        if r <= 0:
            raise _EntryError(f"'radius' must be > 0, got {r!r}")
        shape: Any = Disc(r)
    else:
        size = _vec2(entry, "size")
        if np.any(size <= 0):
            raise _EntryError(f"'size' must be 2 positive numbers, got {entry['size']!r}")
        shape = Box((float(size[0]), float(size[1])))
    has_path, has_vel = "path" in entry, "velocity" in entry
    if has_path == has_vel:
        raise _EntryError(f"a moving {kind} needs exactly one of 'velocity' (with 'start') or 'path'")
    if has_vel:
        bad = sorted(k for k in ("loop", "outside") if k in entry)
        if bad:
            raise _EntryError(f"{bad} only apply to a 'path'")
        if "start" not in entry:
            raise _EntryError("missing key 'start' (position at 'start_time') for a constant velocity")
        t0 = _num(entry, "start_time") if "start_time" in entry else 0.0
        traj: Any = ConstantVelocity(tuple(_vec2(entry, "start")), tuple(_vec2(entry, "velocity")), t0, _yaw(entry))
    else:
        bad = sorted(k for k in ("start", "start_time", "yaw", "yaw_deg") if k in entry)
        if bad:
            raise _EntryError(f"{bad} do not apply to a 'path' (give yaw per waypoint)")
        path = entry["path"]
        if not isinstance(path, (list, tuple)) or not path:
            raise _EntryError("'path' must be a non-empty list of {time, position, [yaw]}")
        times, pos, yaws = [], [], []
        for j, wp in enumerate(path):
            if not isinstance(wp, Mapping):
                raise _EntryError(f"path[{j}] must be a mapping {{time, position, [yaw]}}, got {wp!r}")
            extra = sorted(str(k) for k in wp if k not in ("time", "position", "yaw"))
            if extra or "time" not in wp or "position" not in wp:
                raise _EntryError(f"path[{j}] needs 'time' and 'position' (and optional 'yaw'), got keys {sorted(wp)}")
            try:
                times.append(_num(wp, "time"))
                pos.append(_vec2(wp, "position"))
                yaws.append(_num(wp, "yaw") if "yaw" in wp else 0.0)
            except _EntryError as exc:
                raise _EntryError(f"path[{j}]: {exc}") from None
        loop = entry.get("loop", False)
        if not isinstance(loop, bool):
            raise _EntryError(f"'loop' must be true or false, got {loop!r}")
        outside = entry.get("outside", "hold")
        try:
            traj = WaypointPath(np.array(times), np.array(pos), np.array(yaws), loop=loop, outside=outside)
        except ValueError as exc:
            raise _EntryError(str(exc)) from None
    name = entry.get("name", "")
    return "moving", MovingObstacle(shape, traj, z, name), z


def world_from_obstacles(obstacles: Any, source: str = "<obstacles>") -> World:
    """Build a World from a primitive obstacle list (the ``obstacles:`` list of the
    primitive YAML format, already parsed, e.g. from a scenario file).

    ``source`` names the origin in error messages. Raises WorldFileError naming the source,
    the entry index and its type."""
    if not isinstance(obstacles, (list, tuple)):
        raise WorldFileError(source, f"'obstacles' must be a list, got {type(obstacles).__name__}")
    circles, cz, polys, pz, moving = [], [], [], [], []
    for i, entry in enumerate(obstacles):
        try:
            kind, geom, z = _parse_obstacle(entry)
        except _EntryError as exc:
            what = entry.get("type") if isinstance(entry, Mapping) else None
            label = f"obstacles[{i}]" + (f" ({what})" if isinstance(what, str) else "")
            raise WorldFileError(source, f"{label}: {exc}") from None
        if kind == "circle":
            circles.append(geom)
            cz.append(z)
        elif kind == "moving":
            moving.append(geom)
        else:
            polys.append(geom)
            pz.append(z)
    return World(
        circles=np.array(circles).reshape(-1, 3),
        polygons=tuple(polys),
        circle_z_m=np.array(cz).reshape(-1, 2),
        polygon_z_m=np.array(pz).reshape(-1, 2),
        source=str(source),
        moving=tuple(moving),
    )


def load_primitive_yaml(path: str | Path) -> World:
    """Load a primitive YAML world (module docstring). Raises WorldFileError."""
    p = existing_file(path)
    data = read_yaml_mapping(p)
    if "obstacles" not in data:
        raise WorldFileError(p, "missing key 'obstacles'")
    return world_from_obstacles(data["obstacles"], source=str(p))
