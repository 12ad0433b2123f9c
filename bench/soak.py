"""Soak benchmark: many control steps over random worlds; memory must stay flat, no step
may raise, no command may be non-finite.

    .venv/bin/python bench/soak.py                 # 100,000 steps
    .venv/bin/python bench/soak.py --steps 20000

Each episode is a fresh random world (cylinders and walls, lidar noise on) flown by the
kinematic plant for up to 300 steps with one controller instance reused across episodes
(as on a robot that runs for hours). Memory: Python allocations traced by tracemalloc and
the process RSS, sampled every 5,000 steps; the table compares the first and the last
samples after a warm-up. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

import numpy as np
from tqdm import tqdm

from pcmpc import BackupController
from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.plants import KinematicPlant
from pcmpc.sim.random_worlds import random_world

from _common import command_line, machine_line  # noqa: E402  (bench/ is on sys.path)


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--episode-steps", type=int, default=300)
    ap.add_argument("--sample-every", type=int, default=5_000)
    args = ap.parse_args(argv)

    ctrl = BackupController()
    plant = KinematicPlant()
    rng = np.random.default_rng(12345)
    lidar = Lidar(LidarConfig(range_noise_std_m=0.01, dropout_probability=0.01), rng)
    tracemalloc.start()
    samples = []  # (step, traced MiB, rss MiB)
    errors = non_finite = 0
    statuses: dict[str, int] = {}
    solve_ms = np.zeros(args.steps)  # preallocated: the benchmark itself must not grow
    step = 0
    episode = 0
    t0 = time.perf_counter()
    with tqdm(total=args.steps, unit="step", file=sys.stderr) as bar:
        while step < args.steps:
            rw = random_world(episode)
            episode += 1
            state = plant.reset(rw.start_m)
            ctrl.reset()
            for _ in range(args.episode_steps):
                if step >= args.steps:
                    break
                scan = lidar.scan(rw.world, state.position_m, state.yaw_rad)
                try:
                    cmd = ctrl.step(state.velocity_mps, rw.goal_m, scan, position_m=state.position_m)
                except Exception:  # noqa: BLE001 - the soak counts every failure
                    errors += 1
                    step += 1
                    bar.update(1)
                    continue
                if not np.all(np.isfinite(cmd.velocity_mps)):
                    non_finite += 1
                statuses[cmd.status.value] = statuses.get(cmd.status.value, 0) + 1
                solve_ms[step] = cmd.solve.solve_time_s * 1e3
                state = plant.step(cmd.velocity_mps, 0.1)
                step += 1
                bar.update(1)
                if step % args.sample_every == 0:
                    cur, _ = tracemalloc.get_traced_memory()
                    samples.append((step, cur / 2**20, rss_mib()))
                if np.linalg.norm(state.position_m - rw.goal_m) < 0.1:
                    break
    wall = time.perf_counter() - t0
    solve = solve_ms[:step]
    print(f"# soak — {machine_line()}")
    print(f"# command: {command_line(argv)}")
    print()
    print("| steps | episodes | wall s | errors | non-finite | statuses | solve ms mean / p99 / max |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    st = ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))
    print(f"| {step} | {episode} | {wall:.0f} | {errors} | {non_finite} | {st} | "
          f"{solve.mean():.3f} / {np.percentile(solve, 99):.3f} / {solve.max():.3f} |")
    print()
    print("| at step | traced Python MiB | RSS MiB |")
    print("| --- | --- | --- |")
    for s, tr, rss in samples:
        print(f"| {s} | {tr:.2f} | {rss:.1f} |")
    if len(samples) >= 3:
        first, last = samples[1], samples[-1]  # skip the first sample (warm-up: caches fill)
        print()
        print(f"Growth from step {first[0]} to {last[0]}: traced {last[1] - first[1]:+.3f} MiB, "
              f"RSS {last[2] - first[2]:+.1f} MiB")
    return 0 if errors == 0 and non_finite == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
