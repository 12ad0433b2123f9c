"""Per-scan cost of the perception layer on a 270 deg / 1081-beam scan (Hokuyo-like, 30 m)
with 20 walkers (discs of 0.25 m radius at 0.5-1.5 m/s, bouncing in a 16 m x 16 m area) and
a static 12 m wall, seen from a vehicle driving a slow circle (0.5 m/s, 0.1 rad/s).

    .venv/bin/python bench/perception.py                 # 400 scans at 10 Hz
    .venv/bin/python bench/perception.py --scans 100 --seed 3

Stages per scan, each timed separately (perf_counter), then their sum:
  segment       pcmpc.perception.segment on the scan's returns (cluster gap 0.3 m)
  track         Tracker.update (defaults) + the tracks' prediction at N = 20 steps of 0.1 s
  memory        PointMemory.add (moving clusters masked out) + points() in the body frame
  observed      ObservedRegion.from_scan + its boundary points (0.1 m, self disc 0.3 m, 6 m)
  region union  ObservedMemory.add + the union's boundary points (3 s memory, a region
                every 0.5 s: up to 7 regions; kept incrementally) - add + query
The first 20 scans (compilation, filling the memories) are not counted. Prints a Markdown
table of median / p95 / max in milliseconds, and the mean sizes.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from _common import command_line, machine_line, progress
from pcmpc.cloud import LaserScan
from pcmpc.perception import (
    ObservedMemory,
    ObservedRegion,
    PerceptionConfig,
    PointMemory,
    Pose2D,
    Tracker,
    segment,
)

BEAMS = 1081
SPAN = 1.5 * math.pi
RANGE_MAX = 30.0
WALKER_RADIUS = 0.25
WALL = (np.array([-6.0, 7.0]), np.array([6.0, 7.0]))  # a segment in the odometry frame
STAGES = ("segment", "track", "memory", "observed", "region union")


def raycast(pose: Pose2D, walkers: np.ndarray) -> LaserScan:
    """Ranges of the 1081 beams against the walkers' discs and the wall (odometry frame
    geometry, beams from the vehicle at ``pose``); +inf where nothing is within range."""
    ang = -0.5 * SPAN + SPAN * np.arange(BEAMS) / (BEAMS - 1)
    world = pose.yaw_rad + ang
    d = np.column_stack((np.cos(world), np.sin(world)))  # (B, 2) unit directions
    o = np.array([pose.x_m, pose.y_m])
    best = np.full(BEAMS, np.inf)
    # discs: |o + t d - c| = r, smallest t > 0
    rel = walkers - o  # (W, 2)
    b = d @ rel.T  # (B, W)
    disc = b * b - (rel * rel).sum(axis=1)[None, :] + WALKER_RADIUS ** 2
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    best = np.minimum(best, t.min(axis=1))
    # the wall segment a + s (b - a), s in [0, 1]
    a, e = WALL
    w = e - a
    den = d[:, 0] * w[1] - d[:, 1] * w[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        tw = ((a[0] - o[0]) * w[1] - (a[1] - o[1]) * w[0]) / den
        sw = ((a[0] - o[0]) * d[:, 1] - (a[1] - o[1]) * d[:, 0]) / den
    hit = np.isfinite(tw) & (tw > 0) & (sw >= 0) & (sw <= 1)
    best = np.where(hit, np.minimum(best, tw), best)
    best[best > RANGE_MAX] = np.inf
    return LaserScan(best, -0.5 * SPAN, SPAN / (BEAMS - 1), 0.05, RANGE_MAX)


def run(scans: int, seed: int, dt: float = 0.1):
    cfg = PerceptionConfig()
    rng = np.random.default_rng(seed)
    walkers = rng.uniform(-8, 8, (20, 2))
    walkers[:, 1] = np.clip(walkers[:, 1], -8, 6)
    speed = rng.uniform(0.5, 1.5, 20)
    heading = rng.uniform(-math.pi, math.pi, 20)
    vel = speed[:, None] * np.column_stack((np.cos(heading), np.sin(heading)))
    tracker = Tracker(cfg.tracker, min_cluster_points=cfg.clusters.min_points)
    memory = PointMemory(cfg.memory)
    regions = ObservedMemory(cfg.memory, cfg.unknown_space)
    us = cfg.unknown_space
    pose = Pose2D(0.0, -2.0, 0.0)
    times = {s: [] for s in STAGES}
    sizes = {"returns": [], "clusters": [], "tracks": [], "moving": [], "memory": [], "boundary": [], "union": []}
    bar = progress(scans, "perception", "scan")
    for k in range(scans):
        t = k * dt
        scan = raycast(pose, walkers)
        pts = scan.to_points()
        t0 = time.perf_counter()
        cl = segment(pts, cfg.clusters.cluster_gap_m)
        t1 = time.perf_counter()
        up = tracker.update(cl, pose, t)
        pred = tracker.predict(t + dt * np.arange(1, 21), body_pose=pose)
        t2 = time.perf_counter()
        memory.add(pts, pose, t, moving_mask=up.cluster_moving[cl.labels])
        mem_pts = memory.points(pose)
        t3 = time.perf_counter()
        region = ObservedRegion.from_scan(scan)
        bnd = region.boundary_points(us.boundary_spacing_m, us.self_radius_m, us.max_distance_m)
        t4 = time.perf_counter()
        regions.add(region, pose, t)
        ub = regions.boundary_points(pose)
        t5 = time.perf_counter()
        if k >= 20:
            for name, a, b in zip(STAGES, (t0, t1, t2, t3, t4), (t1, t2, t3, t4, t5)):
                times[name].append(b - a)
            for name, v in (("returns", pts.shape[0]), ("clusters", len(cl)), ("tracks", len(up.tracks)),
                            ("moving", pred.ids.size), ("memory", mem_pts.shape[0]), ("boundary", bnd.shape[0]),
                            ("union", ub.shape[0])):
                sizes[name].append(v)
        # the world moves on: walkers bounce off the area's edges, the vehicle circles
        walkers = walkers + dt * vel
        out = (np.abs(walkers) > 8) | (walkers[:, 1:2] > 6.5) & np.array([False, True])
        vel = np.where(out, -vel, vel)
        pose = pose.compose(Pose2D(0.5 * dt, 0.0, 0.1 * dt))
        bar.update()
    bar.close()
    return times, sizes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.scans <= 20:
        ap.error("--scans must be > 20 (the first 20 are warm-up)")
    times, sizes = run(args.scans, args.seed)
    print(f"<!-- {machine_line()} -->")
    print(f"<!-- {command_line(argv)} -->")
    print()
    print("| stage | median ms | p95 ms | max ms |")
    print("| --- | --- | --- | --- |")
    per_scan = np.zeros(len(times[STAGES[0]]))
    for name in STAGES:
        a = np.array(times[name]) * 1e3
        if name != "region union":
            per_scan += a
        print(f"| {name} | {np.median(a):.3f} | {np.percentile(a, 95):.3f} | {a.max():.3f} |")
    print(f"| **per scan (segment + track + memory + observed)** | {np.median(per_scan):.3f} | "
          f"{np.percentile(per_scan, 95):.3f} | {per_scan.max():.3f} |")
    total = per_scan + np.array(times["region union"]) * 1e3
    print(f"| **all, with the region union** | {np.median(total):.3f} | {np.percentile(total, 95):.3f} | "
          f"{total.max():.3f} |")
    print()
    print("mean sizes: " + ", ".join(f"{k} {np.mean(v):.0f}" for k, v in sizes.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
