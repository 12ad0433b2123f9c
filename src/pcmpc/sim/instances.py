"""Seeded OCP snapshots for tests and benchmarks: a cylinder ahead, a wall, a corridor/maze.

Each instance is one control step: the vehicle at the origin of a world, moving forward
(+x) at some speed, a waypoint ahead, and the cloud of one 360-beam lidar revolution. The
world is enclosed in a room so that every beam returns: each instance has exactly
``num_beams`` points (360 by default), the dense case the paper measured.

Only *feasible* instances are kept: the braking input sequence (u = 0) from the initial
velocity must keep every constrained predicted position at least d_s from the cloud, so a
solution with zero violation exists and a solver can be held to the 5 mm target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import ControllerConfig
from ..problem import Problem
from .lidar import Lidar, LidarConfig
from .worlds import World, world_from_obstacles

__all__ = ["Instance", "KINDS", "make_instance", "make_instances"]

KINDS = ("cylinder", "wall", "maze")


@dataclass(frozen=True)
class Instance:
    """One OCP snapshot. velocity_mps (3,), reference (6,) = [p, v] local, cloud_m (P, 2)."""

    kind: str
    seed: int
    world: World
    velocity_mps: np.ndarray
    reference: np.ndarray
    cloud_m: np.ndarray

    def problem(self, config: ControllerConfig) -> Problem:
        # The previous input equals the current velocity: a vehicle in steady flight.
        return Problem.build(config, self.velocity_mps, self.reference, self.cloud_m, previous_input_mps=self.velocity_mps)


def _room(rng: np.random.Generator) -> list[dict]:
    x0, x1 = -rng.uniform(3.0, 4.0), rng.uniform(6.5, 7.5)
    y0, y1 = -rng.uniform(3.5, 5.0), rng.uniform(3.5, 5.0)
    t = 0.2
    return [
        {"type": "wall", "start": [x0, y0], "end": [x1, y0], "thickness": t},
        {"type": "wall", "start": [x1, y0], "end": [x1, y1], "thickness": t},
        {"type": "wall", "start": [x1, y1], "end": [x0, y1], "thickness": t},
        {"type": "wall", "start": [x0, y1], "end": [x0, y0], "thickness": t},
    ]


def _obstacles(kind: str, rng: np.random.Generator) -> tuple[list[dict], np.ndarray]:
    """Obstacles (primitive-YAML entries) and the waypoint position (3,)."""
    if kind == "cylinder":
        cx, cy, r = rng.uniform(1.4, 2.6), rng.uniform(-0.3, 0.3), rng.uniform(0.2, 0.6)
        obs = [{"type": "cylinder", "center": [cx, cy], "radius": r}]
        goal = np.array([5.0, rng.uniform(-0.5, 0.5), rng.uniform(0.0, 1.0)])
    elif kind == "wall":
        wx = rng.uniform(1.3, 2.3)
        half = rng.uniform(1.5, 3.0)
        yaw = rng.uniform(-0.3, 0.3)
        c, s = math.cos(yaw), math.sin(yaw)
        a = [wx - half * s, -half * c]
        b = [wx + half * s, half * c]
        obs = [{"type": "wall", "start": a, "end": b, "thickness": 0.2}]
        goal = np.array([4.5, rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0)])
    elif kind == "maze":
        # A corridor with two staggered baffles: the gap (w + b, 1.3 .. 2.3 m) is sometimes
        # narrower than 2 d_s = 1.4 m, so some instances must stop instead of passing.
        w = rng.uniform(1.5, 2.0)  # half-width of the corridor
        gx = rng.uniform(1.5, 2.4)  # first baffle from one side, the gap on the other
        side = rng.choice([-1.0, 1.0])
        obs = [
            {"type": "wall", "start": [-1.0, -w], "end": [6.0, -w], "thickness": 0.15},
            {"type": "wall", "start": [-1.0, w], "end": [6.0, w], "thickness": 0.15},
            {"type": "wall", "start": [gx, side * w], "end": [gx, side * rng.uniform(-0.2, 0.3)], "thickness": 0.15},
            {"type": "wall", "start": [gx + 1.5, -side * w], "end": [gx + 1.5, -side * rng.uniform(-0.2, 0.3)], "thickness": 0.15},
        ]
        goal = np.array([5.0, 0.0, rng.uniform(0.0, 1.0)])
    else:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return obs, goal


def _feasible(config: ControllerConfig, velocity: np.ndarray, cloud: np.ndarray, margin_m: float) -> bool:
    prob = Problem.build(config, velocity, np.zeros(6), cloud)
    brake = np.zeros((config.horizon_steps, 3))
    if prob.initial_step_violation_m() > 0.0:
        return False
    P, _ = prob.predict(brake)
    d = np.sqrt(((P[1:, None, :2] - cloud[None]) ** 2).sum(axis=2)).min()
    return bool(d >= config.safety.distance_m + margin_m)


def make_instance(
    kind: str,
    seed: int,
    config: ControllerConfig | None = None,
    lidar: LidarConfig | None = None,
    margin_m: float = 0.02,
) -> Instance:
    """A feasible instance of ``kind`` drawn from ``seed`` (resampled until feasible)."""
    config = config or ControllerConfig()
    lidar_cfg = lidar or LidarConfig(num_beams=360, max_range_m=12.0)
    rng = np.random.default_rng([seed, KINDS.index(kind) if kind in KINDS else 99])
    for _ in range(200):
        obs, goal = _obstacles(kind, rng)
        world = world_from_obstacles(obs + _room(rng), source=f"instance:{kind}:{seed}")
        speed = rng.uniform(0.2, 1.0)
        heading = rng.uniform(-0.25, 0.25)
        velocity = np.array([speed * math.cos(heading), speed * math.sin(heading), rng.uniform(-0.1, 0.1)])
        cloud = Lidar(lidar_cfg).scan(world, np.zeros(3), 0.0).to_points()
        if _feasible(config, velocity, cloud, margin_m):
            return Instance(kind, seed, world, velocity, np.concatenate([goal, np.zeros(3)]), cloud)
    raise RuntimeError(f"no feasible {kind} instance for seed {seed}")  # pragma: no cover


def make_instances(count_per_kind: int, seed: int = 0, config: ControllerConfig | None = None) -> list[Instance]:
    """``count_per_kind`` instances of each kind, seeds seed .. seed + count - 1."""
    return [make_instance(k, seed + i, config) for k in KINDS for i in range(count_per_kind)]
