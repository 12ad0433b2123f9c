"""Seeded random worlds of cylinders and walls, for soak tests and safety statistics.

Each world is a square field with cylinders (radius 0.15-0.6 m) and thin walls (0.5-3 m
long) scattered between a start and a goal; the start and the goal keep a clearance of at
least ``clearance_m`` from every obstacle (so, starting at rest, a safe stop is always
possible and a collision is always the controller's fault).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .worlds import World, world_from_obstacles

__all__ = ["RandomWorld", "random_world"]


@dataclass(frozen=True)
class RandomWorld:
    """A world with its start and goal (world frame, metres, (3,) each) and the seed."""

    world: World
    start_m: np.ndarray
    goal_m: np.ndarray
    seed: int


def random_world(
    seed: int,
    *,
    size_m: float = 10.0,
    cylinders: tuple[int, int] = (3, 12),
    walls: tuple[int, int] = (0, 4),
    clearance_m: float = 1.0,
    altitude_m: float = 1.0,
) -> RandomWorld:
    """Draw a world from ``seed`` (deterministic). The start is near one side of the
    field, the goal near the opposite side, both at ``altitude_m``."""
    rng = np.random.default_rng(seed)
    half = size_m / 2.0
    for _ in range(1000):
        start = np.array([rng.uniform(-half + 1, half - 1), -half + 0.5, altitude_m])
        goal = np.array([rng.uniform(-half + 1, half - 1), half - 0.5, altitude_m])
        obstacles = []
        for _ in range(int(rng.integers(cylinders[0], cylinders[1] + 1))):
            obstacles.append({
                "type": "cylinder",
                "center": [float(rng.uniform(-half, half)), float(rng.uniform(-half + 1.5, half - 1.5))],
                "radius": float(rng.uniform(0.15, 0.6)),
            })
        for _ in range(int(rng.integers(walls[0], walls[1] + 1))):
            c = rng.uniform([-half, -half + 1.5], [half, half - 1.5])
            length = rng.uniform(0.5, 3.0)
            yaw = rng.uniform(0, math.pi)
            d = 0.5 * length * np.array([math.cos(yaw), math.sin(yaw)])
            obstacles.append({"type": "wall", "start": (c - d).tolist(), "end": (c + d).tolist(), "thickness": 0.1})
        world = world_from_obstacles(obstacles, source=f"random:{seed}")
        pts = np.array([start[:2], goal[:2]])
        if np.all(world.distance(pts) >= clearance_m):
            return RandomWorld(world, start, goal, seed)
    raise RuntimeError(f"could not draw a random world with clearance {clearance_m} m for seed {seed}")  # pragma: no cover
