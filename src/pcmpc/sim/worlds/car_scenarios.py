"""Seeded car-like scenarios that need no parallel parking: straight corridors, a 90° turn,
an S-bend, and an offset gap in a wall, each with a start, a goal and a forward witness
path of bounded curvature that proves it passable.

Every scenario is drawn for one car (:class:`~.car_geometry.CarShape`: covering circles,
R_min, d_s) from ``numpy.random.default_rng([seed, 13, kind index])``; the widths come
from the derivations of :mod:`.car_geometry`, so a scenario is as narrow as that car
allows and no narrower:

* ``corridor``: a straight corridor along +x, 6-12 m, closed at both ends; width
  W_straight (:func:`~.car_geometry.straight_width_min_m`) plus a seed-chosen band.
* ``turn``: an L-shaped corridor, 90° left or right, legs R + 2 .. R + 5 m; width
  W_turn (:func:`~.car_geometry.turn_width_min_m`) plus a band.
* ``s_bend``: a Z/S corridor, two opposite 90° turns joined by a leg of 2R + 0.5 ..
  2R + 2.5 m; width W_turn plus a band.
* ``gap``: a room (the goal 8-11 m ahead) with a wall across it; the gap in the wall (the straight
  passage width :func:`~.car_geometry.passage_width_min_m` plus a band) is offset from
  the start-goal line by at least its half-width plus the car's lateral extent plus d_s
  plus 0.1 m, so the straight line is blocked and the car must steer twice.

Bands, by ``seed % 3``: narrow (the derived minimum + 0.05-0.12 m), medium, wide (see
:data:`_BANDS_M`). Walls are 0.1 m polygons (0.15 m for the gap wall); starts are at rest,
heading along the first leg, the rear axle on the centre line 0.8 m ahead of the end cap
(the car's rear 0.6 m); goals lie on the last leg's centre line 1.5 m before its cap.

A scenario is data: :meth:`CarScenario.to_yaml_dict` is a primitive YAML world
(:mod:`.primitives`; the ``start``, ``goal``, ``yaw`` and ``car_scenario`` keys ride along
and the loader ignores them) which :func:`write_car_scenarios` writes with its start/goal
pair for ``pcmpc bench-worlds``. The witness path keeps the circles >= d_s from every wall
(:func:`~.car_geometry.path_clearance_m`; :func:`car_scenario` raises RuntimeError
otherwise, which the derivation rules out and the tests check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from .car_geometry import (
    CarShape,
    Segment,
    best_turn_radius_m,
    passage_width_min_m,
    path_clearance_m,
    sample_path,
    straight_width_min_m,
    turn_width_min_m,
)
from .primitives import world_from_obstacles
from .types import World

__all__ = ["CAR_KINDS", "CarScenario", "car_scenario", "car_scenarios", "write_car_scenarios"]

#: the scenario kinds, in the order of the set
CAR_KINDS = ("corridor", "turn", "s_bend", "gap")
#: width above the derived minimum (m) per band (seed % 3): narrow, medium, wide
_BANDS_M = ((0.05, 0.12), (0.25, 0.45), (0.6, 1.0))
_WALL_M = 0.1
_GAP_WALL_M = 0.15
#: the end cap behind the start, from the rear-axle centre (m): 0.6 m behind a 0.2 m overhang
_BEHIND_START_M = 0.8
#: the end cap beyond the goal (m)
_BEYOND_GOAL_M = 1.5


@dataclass(frozen=True)
class CarScenario:
    """One scenario. kind: one of :data:`CAR_KINDS`; seed: its seed; obstacles: primitive
    YAML obstacle mappings (polygons); start_m, goal_m: (x, y) of the rear-axle centre (m);
    start_yaw_rad: initial heading; witness_m: (P, 3) poses [x, y, heading] of a forward
    path with |curvature| <= 1 / R_min from start to goal; width_m: the corridor (or gap)
    width; width_min_m: the derived minimum for this kind; turn_radius_m: the witness's
    arc radius (inf for none); witness_clearance_m: its circles' smallest clearance."""

    kind: str
    seed: int
    obstacles: tuple
    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    start_yaw_rad: float
    witness_m: np.ndarray
    width_m: float
    width_min_m: float
    turn_radius_m: float
    witness_clearance_m: float

    @property
    def name(self) -> str:
        return f"car_{self.kind}_{self.seed}"

    def world(self) -> World:
        return world_from_obstacles(list(self.obstacles), source=self.name)

    def to_yaml_dict(self) -> dict:
        """A primitive YAML world with the start/goal and the derivation's numbers."""
        return {
            "obstacles": [dict(o) for o in self.obstacles],
            "start": list(self.start_m),
            "goal": list(self.goal_m),
            "yaw": self.start_yaw_rad,
            "car_scenario": {
                "kind": self.kind, "seed": self.seed, "width_m": round(self.width_m, 6),
                "width_min_m": round(self.width_min_m, 6),
                "turn_radius_m": None if math.isinf(self.turn_radius_m) else round(self.turn_radius_m, 6),
                "witness_clearance_m": round(self.witness_clearance_m, 6),
            },
        }


def _polygon(points) -> dict:
    return {"type": "polygon", "vertices": [[round(float(x), 9), round(float(y), 9)] for x, y in points]}


def _offset_polyline(points: np.ndarray, offset: float) -> np.ndarray:
    """The polyline shifted ``offset`` to its left (m), mitred at the vertices."""
    d = np.diff(points, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    n = np.column_stack((-d[:, 1], d[:, 0]))
    out = [points[0] + offset * n[0]]
    for i in range(1, len(points) - 1):
        m = n[i - 1] + n[i]
        out.append(points[i] + offset * m / (1.0 + float(n[i - 1] @ n[i])))
    out.append(points[-1] + offset * n[-1])
    return np.array(out)


def _corridor_walls(centre: np.ndarray, width_m: float) -> list[dict]:
    """Wall polygons (thickness _WALL_M) on both sides of a centre line, inner faces
    width_m / 2 from it, and caps across both ends (the centre line's ends extended by
    the caps' thickness)."""
    walls = []
    h = 0.5 * width_m
    for side in (1.0, -1.0):
        face = _offset_polyline(centre, side * h)
        back = _offset_polyline(centre, side * (h + _WALL_M))
        for i in range(len(centre) - 1):
            walls.append(_polygon([face[i], face[i + 1], back[i + 1], back[i]]))
    for end, sign in ((0, -1.0), (-1, 1.0)):
        d = centre[1] - centre[0] if end == 0 else centre[-1] - centre[-2]
        d = d / np.linalg.norm(d)
        n = np.array([-d[1], d[0]])
        p = centre[end]
        a, b = p + (h + _WALL_M) * n, p - (h + _WALL_M) * n
        walls.append(_polygon([a, b, b + sign * _WALL_M * d, a + sign * _WALL_M * d]))
    return walls


def _band(rng: np.random.Generator, seed: int) -> float:
    lo, hi = _BANDS_M[seed % len(_BANDS_M)]
    return float(rng.uniform(lo, hi))


def _extended(points: list, start_back_m: float, goal_ahead_m: float) -> np.ndarray:
    """The centre line from the start to the goal, lengthened to the end caps."""
    p = np.array(points, dtype=float)
    d0 = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    d1 = (p[-1] - p[-2]) / np.linalg.norm(p[-1] - p[-2])
    p[0] = p[0] - start_back_m * d0
    p[-1] = p[-1] + goal_ahead_m * d1
    return p


def _corridor(rng, seed, shape):
    w_min = straight_width_min_m(shape)
    w = w_min + _band(rng, seed)
    length = float(rng.uniform(6.0, 12.0))
    centre = _extended([(0.0, 0.0), (length, 0.0)], _BEHIND_START_M, _BEYOND_GOAL_M)
    return _corridor_walls(centre, w), (length, 0.0), [Segment(length)], w, w_min, math.inf


def _bend(rng, seed, shape):
    """(minimum width, width, turning radius, side) of a corridor that turns (the turn and
    the S-bend): the width W_turn plus a band, the radius that width admits best, and a
    random side (+1 left), drawn in that order."""
    w_min, _ = turn_width_min_m(shape)
    w = w_min + _band(rng, seed)
    return w_min, w, best_turn_radius_m(shape, w), float(rng.choice((-1.0, 1.0)))


def _turn(rng, seed, shape):
    w_min, w, r, side = _bend(rng, seed, shape)
    a, b = (float(v) for v in rng.uniform(r + 2.0, r + 5.0, size=2))
    centre = _extended([(0.0, 0.0), (a, 0.0), (a, side * b)], _BEHIND_START_M, _BEYOND_GOAL_M)
    segs = [Segment(a - r), Segment.arc(r, side * math.pi / 2), Segment(b - r)]
    return _corridor_walls(centre, w), (a, side * b), segs, w, w_min, r


def _s_bend(rng, seed, shape):
    w_min, w, r, side = _bend(rng, seed, shape)
    a, c = (float(v) for v in rng.uniform(r + 2.0, r + 4.0, size=2))
    b = float(rng.uniform(2 * r + 0.5, 2 * r + 2.5))
    centre = _extended([(0.0, 0.0), (a, 0.0), (a, side * b), (a + c, side * b)], _BEHIND_START_M, _BEYOND_GOAL_M)
    segs = [Segment(a - r), Segment.arc(r, side * math.pi / 2), Segment(b - 2 * r),
            Segment.arc(r, -side * math.pi / 2), Segment(c - r)]
    return _corridor_walls(centre, w), (a + c, side * b), segs, w, w_min, r


def _gap(rng, seed, shape):
    g_min = passage_width_min_m(shape)
    g = g_min + _band(rng, seed)
    r = 1.5 * shape.min_turning_radius_m  # gentle S-curves: the gap, not the turn, is the test
    off_min = 0.5 * g + shape.lateral_extent_m + shape.safety_distance_m + 0.1
    e = float(rng.choice((-1.0, 1.0))) * float(rng.uniform(off_min, off_min + 0.8))
    e = math.copysign(min(abs(e), 2.0 * r), e)
    phi = math.acos(1.0 - abs(e) / (2.0 * r))  # two arcs of radius r turning by phi shift by e
    run = 2.0 * r * math.sin(phi)
    off = shape.offsets[:, 0]
    front = float(off.max()) + shape.circle_radius_m  # nose ahead of the rear axle (m)
    rear = max(0.0, shape.circle_radius_m - float(off.min()))  # tail behind it (m)
    x_wall = run + front + 0.5  # straight before the car's nose is within 0.5 m of the wall
    x_clear = x_wall + _GAP_WALL_M + rear + 0.3  # tail past the wall before curving back
    tail = float(rng.uniform(1.0, 3.0))
    length = x_clear + run + tail
    half = abs(e) + 0.5 * g + 1.5
    s = math.copysign(1.0, e)
    segs = [Segment.arc(r, s * phi), Segment.arc(r, -s * phi), Segment(x_clear - run),
            Segment.arc(r, -s * phi), Segment.arc(r, s * phi), Segment(tail)]
    centre = _extended([(0.0, 0.0), (length, 0.0)], _BEHIND_START_M, _BEYOND_GOAL_M)
    walls = _corridor_walls(centre, 2.0 * half)
    lo, hi = e - 0.5 * g, e + 0.5 * g
    x0, x1 = x_wall, x_wall + _GAP_WALL_M
    walls.append(_polygon([(x0, -half), (x1, -half), (x1, lo), (x0, lo)]))
    walls.append(_polygon([(x0, hi), (x1, hi), (x1, half), (x0, half)]))
    return walls, (length, 0.0), segs, g, g_min, r


_BUILDERS = {"corridor": _corridor, "turn": _turn, "s_bend": _s_bend, "gap": _gap}


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"seed must be an integer >= 0, got {value!r}")
    return int(value)


def car_scenario(kind: str, seed: int, shape: CarShape) -> CarScenario:
    """The scenario ``kind`` (one of :data:`CAR_KINDS`) drawn from ``seed`` (int >= 0) for
    the car ``shape``; deterministic. Raises ValueError for a bad kind, seed or shape,
    RuntimeError if the witness path comes closer than d_s (the derivation excludes it)."""
    if kind not in _BUILDERS:
        raise ValueError(f"kind must be one of {', '.join(CAR_KINDS)}, got {kind!r}")
    seed = _seed(seed)
    if not isinstance(shape, CarShape):
        raise ValueError(f"shape must be a CarShape, got {type(shape).__name__}")
    rng = np.random.default_rng([seed, 13, CAR_KINDS.index(kind)])
    walls, goal, segs, width, width_min, radius = _BUILDERS[kind](rng, seed, shape)
    witness = sample_path((0.0, 0.0, 0.0), segs)
    sc = CarScenario(kind, seed, tuple(walls), (0.0, 0.0), (float(goal[0]), float(goal[1])), 0.0, witness,
                     float(width), float(width_min), float(radius), math.nan)
    clearance = path_clearance_m(sc.world(), witness, shape)
    end_error = float(np.hypot(*(witness[-1, :2] - np.asarray(sc.goal_m))))
    if clearance < shape.safety_distance_m - 1e-9 or end_error > 1e-6:
        raise RuntimeError(f"{sc.name}: witness clearance {clearance:.4f} m < d_s {shape.safety_distance_m} m "
                           f"or ends {end_error:.2e} m from the goal")
    return CarScenario(kind, seed, sc.obstacles, sc.start_m, sc.goal_m, 0.0, witness, sc.width_m, sc.width_min_m,
                       sc.turn_radius_m, clearance)


def car_scenarios(shape: CarShape, seeds: Sequence[int], kinds: Sequence[str] = CAR_KINDS) -> list[CarScenario]:
    """Every kind of ``kinds`` for every seed of ``seeds``, kind-major."""
    kinds = list(kinds)
    if not kinds:
        raise ValueError("kinds must name at least one of " + ", ".join(CAR_KINDS))
    seeds = [_seed(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    return [car_scenario(k, s, shape) for k in kinds for s in seeds]


def write_car_scenarios(out_dir: str | Path, scenarios: Sequence[CarScenario]) -> list[Path]:
    """Write each scenario as ``{name}.yaml`` (primitive YAML world) to ``out_dir`` and
    return the paths. A file that already holds the same text is left untouched."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for sc in scenarios:
        p = out / f"{sc.name}.yaml"
        text = yaml.safe_dump(sc.to_yaml_dict(), sort_keys=False, default_flow_style=None)
        if not (p.is_file() and p.read_text(encoding="utf-8") == text):
            p.write_text(text, encoding="utf-8")
        paths.append(p)
    return paths
