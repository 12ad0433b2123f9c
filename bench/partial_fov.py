"""Issue 12, target "partial field of view": the paper's scenarios A, B, C and seeded
random worlds seen by a 360° lidar, a 270° scanner (``ust10_270``), a 180° scanner
(``sick_180``) and an 87° depth camera (``depth_camera_87``), perception on and off side
by side.

    .venv/bin/python bench/partial_fov.py                 # 20 random worlds: ~3 min on 2 cores
    .venv/bin/python bench/partial_fov.py --worlds 100 --json fov.jsonl

Paper scenarios: the built-in ``A``, ``A_270``, ``A_180``, ``A_camera87`` (and B, C):
the partial sensors face the direction of travel (+y, turned 0.25°). Random worlds
(``sim/random_worlds.py``, seed = world index): the sensor faces the goal (turned 0.25°),
no lidar noise. The runner's unseen-space check (``sim/coverage.py``: the space the
sensor truly saw in the last 3 s plus the body disc) counts every predicted position of
every command outside it: ``unseen_entries``, the target says 0 with perception on.
Clearance = vehicle centre to the static surface (``min_true_distance_m``). The paper
expects A and C to be reached and B to stop in front of its wall.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from _real_world import argmin_seed, base_record, default_jobs, header, pair, run_pool, values, write_json

SENSORS = {"360°": ("", "default_360"), "270°": ("_270", "ust10_270"), "180°": ("_180", "sick_180"),
           "87° camera": ("_camera87", "depth_camera_87")}
TURN_RAD = math.radians(0.25)  # as the built-in partial-FOV scenarios: no mirror-symmetric cloud


def one_run(task) -> dict:
    world_set, seed, sensor, plant, variant = task
    from _real_world import simulate
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.random_worlds import random_world
    from pcmpc.sim.runner import RunConfig
    from pcmpc.sim.scenario import resolve_scenario

    if world_set == "random":
        rw = random_world(seed)
        yaw = math.atan2(rw.goal_m[1] - rw.start_m[1], rw.goal_m[0] - rw.start_m[0]) + TURN_RAD
        lidar = LidarConfig.preset(SENSORS[sensor][1])
        run = RunConfig(duration_s=40.0, coverage_memory_s=3.0, seed=seed)
        log, _ = simulate(rw.world, variant, plant, lidar, rw.goal_m, rw.start_m, run, start_yaw_rad=yaw, seed=seed)
        expect = "reached"
    else:
        sc = resolve_scenario(world_set + SENSORS[sensor][0])
        run = dataclasses.replace(sc.run, coverage_memory_s=3.0)
        log, _ = simulate(sc.world, variant, plant, sc.lidar, sc.waypoint_source(), sc.start_m, run,
                          start_yaw_rad=sc.start_yaw_rad, seed=0)
        expect = resolve_scenario(world_set).expect
    return {"set": world_set, "seed": seed, "sensor": sensor, "variant": variant, "expect": expect,
            **base_record(log)}  # base_record has final_position_m: where a STUCK run stopped


def table(results: list[dict], rows: list[tuple[str, str, str]], variants=("on", "off")) -> list[str]:
    d_s = results[0]["safety_distance_m"]
    left, right = variants
    out = [
        f"Each cell: variant {left} \\| {right} (bench/_real_world.VARIANTS). Clearance: vehicle centre to the static surface, d_s = {d_s} m. "
        "unseen: runs with any predicted position outside the truly observed space / entries summed over runs.",
        "",
        "| plant | worlds | sensor | runs | reached | stuck | timeout | collisions (runs) | unseen: runs / entries | "
        "min clearance (m) | runs < d_s − 1 cm | median solve (ms) | smallest clearance, left |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for plant, world_set, sensor in rows:
        sel = [r for r in results if r["plant"].startswith(plant[:5]) and r["set"] == world_set and r["sensor"] == sensor]
        on = [r for r in sel if r["variant"] == left]
        off = [r for r in sel if r["variant"] == right]
        if not on:
            continue
        term = lambda rs, t: sum(r["termination"] == t for r in rs)  # noqa: E731
        unseen = lambda rs: f"{sum(r['unseen_entries'] > 0 for r in rs)} / {sum(r['unseen_entries'] for r in rs)}"  # noqa: E731
        cmin = lambda rs: f"{values(rs, 'min_static_clearance_m').min():.3f}" if rs else "–"  # noqa: E731
        below = lambda rs: int((values(rs, "min_static_clearance_m") < d_s - 0.01).sum())  # noqa: E731
        med = lambda rs: f"{np.median([r['solve_median_ms'] for r in rs]):.2f}" if rs else "–"  # noqa: E731
        worlds = world_set if world_set == "random" else f"{world_set} (expect {on[0]['expect']})"
        out.append(
            f"| {plant} | {worlds} | {sensor} | {len(on)} | {pair(term(on, 'reached'), term(off, 'reached'))} | "
            f"{pair(term(on, 'stuck'), term(off, 'stuck'))} | {pair(term(on, 'timeout'), term(off, 'timeout'))} | "
            f"{pair(sum(r['collisions'] > 0 for r in on), sum(r['collisions'] > 0 for r in off))} | "
            f"{pair(unseen(on), unseen(off))} | {pair(cmin(on), cmin(off))} | {pair(below(on), below(off))} | "
            f"{pair(med(on), med(off))} | {argmin_seed(on, 'min_static_clearance_m')} |"
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worlds", type=int, default=20, help="random worlds (default 20; the record uses 100)")
    ap.add_argument("--paper-plants", nargs="+", default=["kinematic", "quadrotor"])
    ap.add_argument("--random-plants", nargs="+", default=["kinematic"])
    ap.add_argument("--sensors", nargs="+", default=list(SENSORS), choices=list(SENSORS))
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run")
    ap.add_argument("--variants", nargs=2, default=["on", "off"], metavar=("LEFT", "RIGHT"),
                    help="the two controller variants compared (bench/_real_world.VARIANTS; default on off)")
    args = ap.parse_args(argv)
    tasks, rows = [], []
    for plant in args.paper_plants:
        for name in ("A", "B", "C"):
            for sensor in args.sensors:
                rows.append((plant, name, sensor))
                tasks += [(name, 0, sensor, plant, v) for v in args.variants]
    for plant in args.random_plants:
        for sensor in args.sensors:
            rows.append((plant, "random", sensor))
            tasks += [("random", s, sensor, plant, v) for s in range(args.worlds) for v in args.variants]
    t0 = time.perf_counter()
    results = run_pool(one_run, tasks, args.jobs, "partial FOV")
    wall = time.perf_counter() - t0
    write_json(args.json, results)
    print(header(f"Partial field of view: paper scenarios and {args.worlds} random worlds", argv, wall))
    print("\n".join(table(results, rows, args.variants)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
