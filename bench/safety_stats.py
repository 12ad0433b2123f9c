"""Closed-loop safety statistics over seeded random worlds (cylinders and walls, lidar
noise on), for the kinematic and the quadrotor plants.

    .venv/bin/python bench/safety_stats.py                # 200 worlds x 2 plants
    .venv/bin/python bench/safety_stats.py --worlds 20 --jobs 2

Every world starts the vehicle at rest with >= 1 m clearance, so a safe stop is always
possible: any collision is the controller's fault. Reports collisions, the distribution of
the minimum true distance (vehicle centre to the world geometry) against d_s, how often
each command status occurred (fallback, recovery, ...), and the outcomes. Prints Markdown
tables; --json writes one line per run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from tqdm import tqdm

from _common import machine_line  # noqa: E402  (bench/ is on sys.path)


def one_run(args: tuple[int, str, float]) -> dict:
    seed, plant_name, noise = args
    from pcmpc import BackupController
    from pcmpc.sim.lidar import Lidar, LidarConfig
    from pcmpc.sim.metrics import run_metrics
    from pcmpc.sim.plants import KinematicPlant, QuadrotorPlant
    from pcmpc.sim.random_worlds import random_world
    from pcmpc.sim.runner import RunConfig, run_closed_loop

    rw = random_world(seed)
    plant = KinematicPlant() if plant_name == "kinematic" else QuadrotorPlant()
    lidar = Lidar(LidarConfig(range_noise_std_m=noise), np.random.default_rng(seed))
    log = run_closed_loop(rw.world, BackupController(), plant, lidar, rw.goal_m, rw.start_m,
                          RunConfig(duration_s=40.0), name=f"random-{seed}")
    m = run_metrics(log)
    m["seed"] = seed
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worlds", type=int, default=200)
    ap.add_argument("--plants", nargs="+", default=["kinematic", "quadrotor"])
    ap.add_argument("--lidar-noise", type=float, default=0.01, help="range noise std, m (default 0.01)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run")
    args = ap.parse_args(argv)
    tasks = [(s, p, args.lidar_noise) for p in args.plants for s in range(args.worlds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(tqdm(pool.map(one_run, tasks, chunksize=4), total=len(tasks), file=sys.stderr))
    wall = time.perf_counter() - t0
    if args.json:
        with open(args.json, "w") as f:
            for r in results:
                f.write(json.dumps(r) + "\n")
    d_s = results[0]["safety_distance_m"]
    print(f"# safety statistics — {machine_line()}; "
          f"{args.worlds} random worlds, lidar noise {args.lidar_noise} m; {wall:.0f} s wall")
    print()
    print("| plant | runs | collisions | reached | stuck | timeout | min true dist. min / p1 / p5 / median (m) | "
          "runs below d_s-1cm / d_s-5cm | steps: fallback / recovery / safe-subopt. | runs with a fallback |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for plant in args.plants:
        rs = [r for r in results if r["plant"].startswith(plant[:5])]
        dmin = np.array([r["min_true_distance_m"] if r["min_true_distance_m"] is not None else np.inf for r in rs])
        steps = sum(r["steps"] for r in rs)
        cnt = lambda key: sum(r["status_counts"].get(key, 0) for r in rs)  # noqa: E731
        term = lambda t: sum(r["termination"] == t for r in rs)  # noqa: E731
        print(
            f"| {plant} | {len(rs)} | {sum(r['collisions'] for r in rs)} | {term('reached')} | {term('stuck')} | "
            f"{term('timeout')} | {dmin.min():.3f} / {np.percentile(dmin, 1):.3f} / {np.percentile(dmin, 5):.3f} / "
            f"{np.median(dmin):.3f} | {int((dmin < d_s - 0.01).sum())} / {int((dmin < d_s - 0.05).sum())} | "
            f"{cnt('fallback') / steps:.2%} / {cnt('recovery') / steps:.2%} / {cnt('safe_suboptimal') / steps:.2%} | "
            f"{sum(r['status_counts'].get('fallback', 0) > 0 for r in rs)} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
