"""Generators of walking people (moving discs) for simulation scenarios.

* :func:`walker_toward` — one walker on a straight line at constant speed toward a point
  (head-on, or missing it by a lateral offset or a heading offset); deterministic.
* :func:`random_walkers` — the random-waypoint model: each walker goes from a random
  point of an area to another at a random speed, again and again.
* :func:`crowd_crossing` — ``n`` walkers crossing an area from one side to the opposite
  one and back (a loop), at speeds drawn from a range, at random phases.

Every random draw comes from the ``numpy.random.Generator`` passed in (same seed, same
crowd). The random generators keep every walker's disc clear of a keep-out disc (the
vehicle's start, ``keep_clear``) at time 0 and keep each straight leg at least the walker's
radius away from a static ``world`` (checked every ``radius / 2`` along the leg);
rejected draws are redrawn up to ``max_tries`` times (then ValueError: the area is too
crowded). Walkers do not avoid each other or the vehicle: they are scripted, like Gazebo
actors, which is the hard case for a controller.
Frames and units: world frame, metres, seconds, m/s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .moving import ConstantVelocity, Disc, MovingObstacle, WaypointPath
from .sdf import PERSON_RADIUS_M
from .types import World

__all__ = ["walker_toward", "random_walkers", "crowd_crossing"]


def _pos(name: str, value: Any, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value!r}")
    return v


def _area(area_m: Any) -> tuple[float, float, float, float]:
    a = np.asarray(area_m, dtype=float)
    if a.shape != (4,) or not np.isfinite(a).all() or a[0] >= a[1] or a[2] >= a[3]:
        raise ValueError(f"area_m must be (xmin, xmax, ymin, ymax) with xmin < xmax, ymin < ymax, got {area_m!r}")
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


def _speeds(speed_range_mps: Any) -> tuple[float, float]:
    lo, hi = (float(v) for v in speed_range_mps)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise ValueError(f"speed_range_mps must be (min, max) with 0 < min <= max, got {speed_range_mps!r}")
    return lo, hi


def _rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng).__name__}")
    return rng


def walker_toward(
    target_m: Any,
    *,
    speed_mps: float,
    start_distance_m: float,
    approach_bearing_rad: float = 0.0,
    lateral_offset_m: float = 0.0,
    heading_offset_rad: float = 0.0,
    radius_m: float = PERSON_RADIUS_M,
    start_time_s: float = 0.0,
    name: str = "walker",
) -> MovingObstacle:
    """A walker starting ``start_distance_m`` from ``target_m`` (x, y) in the direction
    ``approach_bearing_rad`` (world angle from the target to the walker), shifted sideways
    by ``lateral_offset_m`` (along the bearing turned by +90°), walking at ``speed_mps``
    parallel to the line toward the target (so it passes it at ``|lateral_offset_m|``), its
    heading turned by a further ``heading_offset_rad``; it keeps walking past. With both offsets 0 it walks head-on
    through the target, reaching it at ``start_time_s + start_distance_m / speed_mps``."""
    c = np.asarray(target_m, dtype=float)
    if c.shape != (2,) or not np.isfinite(c).all():
        raise ValueError(f"target_m must be (x, y), got {target_m!r}")
    v = _pos("speed_mps", speed_mps)
    d = _pos("start_distance_m", start_distance_m)
    b = float(approach_bearing_rad)
    e = np.array([math.cos(b), math.sin(b)])
    n = np.array([-e[1], e[0]])
    start = c + d * e + float(lateral_offset_m) * n
    h = math.atan2(-e[1], -e[0]) + float(heading_offset_rad)
    vel = v * np.array([math.cos(h), math.sin(h)])
    traj = ConstantVelocity(tuple(start), tuple(vel), float(start_time_s), h)
    return MovingObstacle(Disc(_pos("radius_m", radius_m)), traj, name=name)


class _Clearance:
    """Checks of a candidate walker leg against the keep-out disc and the static world."""

    def __init__(self, radius: float, keep_clear: Any, world: World | None, height_m: float | None) -> None:
        self.r = radius
        if keep_clear is None:
            self.keep = None
        else:
            k = np.asarray(keep_clear, dtype=float)
            if k.shape != (3,) or not np.isfinite(k).all() or k[2] < 0:
                raise ValueError(f"keep_clear must be (x, y, radius_m) with radius >= 0, got {keep_clear!r}")
            self.keep = k
        if world is not None and not isinstance(world, World):
            raise ValueError(f"world must be a World or None, got {type(world).__name__}")
        self.world = world
        self.h = height_m

    def spawn_ok(self, p: np.ndarray) -> bool:
        if self.keep is None:
            return True
        return float(np.hypot(*(p - self.keep[:2]))) > self.keep[2] + self.r

    def leg_ok(self, a: np.ndarray, b: np.ndarray) -> bool:
        if self.world is None:
            return True
        n = max(2, int(math.ceil(np.hypot(*(b - a)) / (0.5 * self.r))) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        return bool(np.all(self.world.static_distance(pts, self.h) > self.r))


def _edge_point(rng: np.random.Generator, area: tuple[float, float, float, float], side: int) -> np.ndarray:
    x0, x1, y0, y1 = area
    u = rng.random()
    if side == 0:
        return np.array([x0, y0 + u * (y1 - y0)])
    if side == 1:
        return np.array([x1, y0 + u * (y1 - y0)])
    if side == 2:
        return np.array([x0 + u * (x1 - x0), y0])
    return np.array([x0 + u * (x1 - x0), y1])


def crowd_crossing(
    rng: np.random.Generator,
    n: int,
    area_m: Any,
    *,
    speed_range_mps: Any = (0.5, 1.5),
    radius_m: float = PERSON_RADIUS_M,
    keep_clear: Any = None,
    world: World | None = None,
    height_m: float | None = None,
    max_tries: int = 1000,
    name: str = "crowd",
) -> tuple[MovingObstacle, ...]:
    """``n`` walkers crossing ``area_m`` = (xmin, xmax, ymin, ymax): each starts on a random
    side at a uniform point, walks straight to a uniform point of the opposite side and
    back, in a loop, at a speed uniform in ``speed_range_mps``, at a uniform random phase
    of its loop. keep_clear: (x, y, radius_m) that no walker's disc overlaps at t = 0
    (e.g. the vehicle's start disc plus a margin). world: legs stay ``radius_m`` clear of
    its static geometry (seen at ``height_m``). Names ``{name}_{i}``."""
    rng = _rng(rng)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    area = _area(area_m)
    lo, hi = _speeds(speed_range_mps)
    r = _pos("radius_m", radius_m)
    check = _Clearance(r, keep_clear, world, height_m)
    out = []
    for i in range(int(n)):
        for _ in range(int(max_tries)):
            side = int(rng.integers(4))
            a = _edge_point(rng, area, side)
            b = _edge_point(rng, area, side ^ 1)  # 0 <-> 1, 2 <-> 3: the opposite side
            speed = lo + (hi - lo) * rng.random()
            phase = rng.random()
            length = float(np.hypot(*(b - a)))
            half = length / speed
            t0 = -phase * 2.0 * half
            path = WaypointPath(np.array([t0, t0 + half, t0 + 2.0 * half]), np.array([a, b, a]), loop=True)
            x, y, _, _ = path.pose_at(0.0)
            if check.spawn_ok(np.array([x, y])) and check.leg_ok(a, b):
                break
        else:
            raise ValueError(f"crowd_crossing: no clear path for walker {i} in {max_tries} tries; the area is too crowded")
        out.append(MovingObstacle(Disc(r), path, name=f"{name}_{i}"))
    return tuple(out)


def random_walkers(
    rng: np.random.Generator,
    n: int,
    area_m: Any,
    *,
    duration_s: float,
    speed_range_mps: Any = (0.5, 1.5),
    radius_m: float = PERSON_RADIUS_M,
    keep_clear: Any = None,
    world: World | None = None,
    height_m: float | None = None,
    max_tries: int = 1000,
    name: str = "walker",
) -> tuple[MovingObstacle, ...]:
    """``n`` walkers of the random-waypoint model in ``area_m`` = (xmin, xmax, ymin, ymax)
    for at least ``duration_s``: start at a uniform point, then walk to uniform points one
    after another, each leg at a speed uniform in ``speed_range_mps``; after the last leg a
    walker holds its pose, and so does one that finds no clear straight leg in
    ``max_tries`` draws (a pocket of the world; it stops there rather than end the run:
    2 of 6586 safety-campaign runs raised here). keep_clear, world, height_m: as
    :func:`crowd_crossing`."""
    rng = _rng(rng)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    x0, x1, y0, y1 = _area(area_m)
    lo, hi = _speeds(speed_range_mps)
    r = _pos("radius_m", radius_m)
    horizon = _pos("duration_s", duration_s)
    check = _Clearance(r, keep_clear, world, height_m)

    def point() -> np.ndarray:
        return np.array([x0 + (x1 - x0) * rng.random(), y0 + (y1 - y0) * rng.random()])

    out = []
    for i in range(int(n)):
        for _ in range(int(max_tries)):
            p = point()
            if check.spawn_ok(p) and (world is None or check.leg_ok(p, p)):
                break
        else:
            raise ValueError(f"random_walkers: no clear start for walker {i} in {max_tries} tries")
        times, pts = [0.0], [p]
        while times[-1] < horizon:
            for _ in range(int(max_tries)):
                q = point()
                if check.leg_ok(pts[-1], q) and np.hypot(*(q - pts[-1])) > 1e-6:
                    break
            else:
                break  # boxed in (no clear straight leg found): it holds its pose from here
            speed = lo + (hi - lo) * rng.random()
            times.append(times[-1] + float(np.hypot(*(q - pts[-1]))) / speed)
            pts.append(q)
        out.append(MovingObstacle(Disc(r), WaypointPath(np.array(times), np.array(pts)), name=f"{name}_{i}"))
    return tuple(out)
