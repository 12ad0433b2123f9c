"""Sensor-model speed: one 360-beam lidar revolution and one distance() query per world.

    .venv/bin/python bench/sensors.py

Worlds: 1000 random primitives, a 600 x 300 random grid, and the shared BARN / depot /
maze worlds when ../shared/data is present. Prints a Markdown table of medians.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.worlds import OccupancyGrid, World, load_world, world_from_obstacles

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def median_time(fn, n=50) -> float:
    fn()  # compile / warm up
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def worlds():
    rng = np.random.default_rng(0)
    c = np.column_stack((rng.uniform(-8, 8, (600, 2)), rng.uniform(0.05, 0.2, 600)))
    boxes = [{"type": "box", "center": rng.uniform(-8, 8, 2).tolist(), "size": [0.3, 0.3], "yaw": float(rng.uniform(0, 3))}
             for _ in range(400)]
    yield "1000 random primitives", World(circles=c, polygons=world_from_obstacles(boxes).polygons), (0.0, 0.0, 0.0)
    yield "random grid 600 x 300", World(grid=OccupancyGrid(rng.random((300, 600)) < 0.05, 0.05)), (7.5, 7.5, 0.0)
    for rel, pos, opts in [
        ("barn/grid_files/grid_5.npy", (-2.25, 3.0, 0.0), {}),
        ("maps/nav2_depot/depot.yaml", (5.0, 5.0, 0.0), {}),
        ("worlds/plywood_maze/maze_3_6x6.world", (-2.5, -2.0, 0.1), {"missing_models": "skip"}),
    ]:
        f = SHARED / rel
        if f.exists():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                yield rel, load_world(f, **opts), pos


def main() -> int:
    lidar = Lidar(LidarConfig())
    print("| world | 360-beam scan ms (median) | distance() of 1 point ms (median) |")
    print("| --- | --- | --- |")
    for name, w, pos in worlds():
        scan = median_time(lambda: lidar.scan(w, pos, 0.1))
        dist = median_time(lambda: w.distance(np.array([pos[:2]])))
        print(f"| {name} | {scan * 1e3:.3f} | {dist * 1e3:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
