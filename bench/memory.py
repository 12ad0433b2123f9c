"""Issue 12, target "memory": pass alongside a row of pillars with a forward sensor, then
get a set-point that turns back across them; memory on (the default, 3 s), memory off
(``perception.memory.memory_s = 0``), each also with unknown space taken as free
(``unknown_space.unknown = free``: the memory's effect alone, without the refusal to enter
unseen space), longer memories (8 s and 20 s, unknown space free), and perception off.

    .venv/bin/python bench/memory.py                      # 10 variants: ~2 min on 2 cores
    .venv/bin/python bench/memory.py --variants 30 --json memory.jsonl

Variant 0 is the built-in ``pillars_turn_back`` (pillars at x = 1, y = 2, 4, 6, r = 0.3 m;
waypoints (0, 7, 1) then (2, 1, 1)). Variant i > 0 (seeded): the row at x = a, a uniform
in 0.8-1.3 m, each pillar's y moved by up to +-0.3 m, radii 0.2-0.4 m, the return
set-point (2a + e, 1, 1), |e| <= 0.2 m, so that the straight way back from (0, 7) passes
within ~0.1 m of the middle pillar's centre. Sensors: the scenario's 87° depth camera and
a 270° scanner (``ust10_270``), both facing +y (turned 0.25°); a holonomic plant never
turns, so what is behind is never seen again. Clearance = vehicle centre to the pillar
surface. "passed the row": the vehicle got within 0.5 m of the first waypoint.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _real_world import argmin_seed, base_record, default_jobs, header, run_pool, values, write_json

SENSORS = {"87° camera": "depth_camera_87", "270°": "ust10_270"}
VARIANT_NAMES = ("on", "memory off", "on, unknown free", "memory off, unknown free", "memory 8 s, unknown free",
                 "memory 20 s, unknown free", "off")


def scenario(seed: int):
    """(world, waypoints, params) of variant ``seed`` (0: the built-in scenario)."""
    from pcmpc.sim.scenario import resolve_scenario
    from pcmpc.sim.worlds import world_from_obstacles

    sc = resolve_scenario("pillars_turn_back")
    if seed == 0:
        return sc, sc.world, [w.position_m for w in sc.waypoints], {"row_x_m": 1.0}
    rng = np.random.default_rng([7, seed])
    a = float(rng.uniform(0.8, 1.3))
    obstacles = [{"type": "cylinder", "center": [a, float(y + rng.uniform(-0.3, 0.3))],
                  "radius": float(rng.uniform(0.2, 0.4))} for y in (2.0, 4.0, 6.0)]
    back = [2 * a + float(rng.uniform(-0.2, 0.2)), 1.0, 1.0]
    return sc, world_from_obstacles(obstacles, source=f"pillars:{seed}"), [[0.0, 7.0, 1.0], back], \
        {"row_x_m": a, "obstacles": obstacles, "return_m": back}


def one_run(task) -> dict:
    seed, sensor, plant, variant = task
    from _real_world import simulate
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import WaypointList

    sc, world, wps, params = scenario(seed)
    lidar = LidarConfig.preset(SENSORS[sensor])
    log, _ = simulate(world, variant, plant, lidar, WaypointList(wps, sc.switch_radius_m), sc.start_m, sc.run,
                      start_yaw_rad=sc.start_yaw_rad, seed=seed)
    first = np.asarray(wps[0], dtype=float)
    passed = bool((np.linalg.norm(log.trajectory_m() - first, axis=1) <= 0.5).any())
    return {"seed": seed, "sensor": sensor, "variant": variant, "passed_row": passed, **params, **base_record(log)}


def _min_clearance(rs: list[dict]) -> str:
    xs = values(rs, "min_static_clearance_m")
    return f"{xs.min():.3f}" if xs.size else "–"


def table(results: list[dict], plants, sensors) -> list[str]:
    d_s = results[0]["safety_distance_m"]
    out = [f"Clearance: vehicle centre to the pillar surface, d_s = {d_s} m. Cells: memory on \\| memory off "
           "(memory_s = 0) \\| memory on, unknown space free \\| memory off, unknown space free "
           "\\| memory 8 s, unknown space free \\| memory 20 s, unknown space free \\| perception off.", "",
           "| plant | sensor | runs | collisions (runs) | min clearance (m) | runs < d_s − 5 cm | passed the row | "
           "reached | stuck | unseen: runs | smallest clearance, memory on |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for plant in plants:
        for sensor in sensors:
            sel = [r for r in results if r["plant"].startswith(plant[:5]) and r["sensor"] == sensor]
            by = [[r for r in sel if r["variant"] == v] for v in VARIANT_NAMES]
            if not by[0]:
                continue
            cells = lambda f: " \\| ".join(str(f(rs)) for rs in by)  # noqa: E731
            out.append(
                f"| {plant} | {sensor} | {len(by[0])} | {cells(lambda rs: sum(r['collisions'] > 0 for r in rs))} | "
                f"{cells(_min_clearance)} | "
                f"{cells(lambda rs: int((values(rs, 'min_static_clearance_m') < d_s - 0.05).sum()))} | "
                f"{cells(lambda rs: sum(r['passed_row'] for r in rs))} | "
                f"{cells(lambda rs: sum(r['termination'] == 'reached' for r in rs))} | "
                f"{cells(lambda rs: sum(r['termination'] == 'stuck' for r in rs))} | "
                f"{cells(lambda rs: sum(r['unseen_entries'] > 0 for r in rs))} | "
                f"{argmin_seed(by[0], 'min_static_clearance_m')} |"
            )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", type=int, default=10, help="scenario variants incl. the built-in (default 10)")
    ap.add_argument("--plants", nargs="+", default=["kinematic", "quadrotor"])
    ap.add_argument("--sensors", nargs="+", default=list(SENSORS), choices=list(SENSORS))
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run")
    args = ap.parse_args(argv)
    tasks = [(s, sensor, p, v) for p in args.plants for sensor in args.sensors for s in range(args.variants)
             for v in VARIANT_NAMES]
    t0 = time.perf_counter()
    results = run_pool(one_run, tasks, args.jobs, "memory")
    wall = time.perf_counter() - t0
    write_json(args.json, results)
    print(header(f"Memory: pillars passed, then crossed on the way back ({args.variants} variants)", argv, wall))
    print("\n".join(table(results, args.plants, args.sensors)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
