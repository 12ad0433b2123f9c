"""Issue 12, "people": where the contacts come from. The people benchmark's runs again
(the same seeded walkers as ``people.py``, perception on), with parts of the perception
replaced by the simulated world's truth (``_oracle``), side by side:

* ``tracker``: the shipped perception (``people.py``'s "on" column);
* ``velocity``: the tracker's moving tracks at the walkers' true velocities;
* ``cv``: every walker at its true position and velocity, constant-velocity prediction;
* ``future``: every walker's true future positions (a perfect prediction).

A contact left in ``future`` is the controller's (with perfect knowledge); the difference
``cv`` − ``future`` is the constant-velocity assumption's; ``tracker`` − ``cv`` is the
perception's (velocity error, detection and confirmation delay, lost tracks), of which
``tracker`` − ``velocity`` is the velocity error on tracks it has.

    .venv/bin/python bench/people_oracle.py --runs 150 --sets random crowd zara01 --jobs 2
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import people  # noqa: E402
from _oracle import MODES, install  # noqa: E402
from _real_world import (base_record, controller_config, default_jobs, dist, eprint, header, moving_record,  # noqa: E402
                         run_pool, simulate, values, write_json)


def one_run(task) -> dict:
    set_name, seed, plant, mode, pedestrians = task
    from pcmpc import BackupController
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import RunConfig

    world, start, duration, params = people.build(set_name, seed, pedestrians)
    ctrl = install(BackupController(controller_config("on")), world, mode)
    run = RunConfig(duration_s=duration, body_radius_m=people.BODY_M, stop_at_goal=False, stuck_window_s=0.0,
                    seed=seed)
    lidar = LidarConfig.preset(people.LIDAR["preset"], angle_min_rad=people.LIDAR["angle_min_rad"])
    log, _ = simulate(world, "on", plant, lidar, start, start, run, seed=seed, name=f"{set_name}-{seed}",
                      controller=ctrl)
    limit = people.SPEED_FACTOR * float(np.max(ctrl.config.limits.upper))
    return {"set": set_name, "seed": seed, "mode": mode, **params, **base_record(log), **moving_record(log, limit)}


def table(results: list[dict], plants, sets, modes) -> list[str]:
    cols = " | ".join(f"{m}: contact / < d_s − 5 cm / clearance min / p1 / median (m)" for m in modes)
    out = [f"| plant | set | runs | {cols} |", "| --- | --- | --- |" + " --- |" * len(modes)]
    d_s = results[0]["safety_distance_m"]
    for plant in plants:
        for s in list(sets) + ["**all**"]:
            cells, n = [], 0
            for m in modes:
                rs = [r for r in results if r["plant"].startswith(plant[:5]) and r["mode"] == m
                      and (s == "**all**" or r["set"] == s)]
                n = len(rs)
                c = values(rs, "clear_slow_m")
                cells.append(f"{sum(r['collisions'] > 0 for r in rs)} / {int((c < d_s - 0.05).sum())} / {dist(c)}")
            out.append(f"| {plant} | {s} | {n} | " + " | ".join(cells) + " |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=50, help="runs per set (default 50)")
    ap.add_argument("--sets", nargs="+", default=["crowd", "random", "zara01"], choices=people.SETS)
    ap.add_argument("--plants", nargs="+", default=["kinematic"])
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--pedestrians", default=str(people.ZARA), help="the zara01 file (default ../shared/data/...)")
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run")
    args = ap.parse_args(argv)
    sets = list(args.sets)
    if "zara01" in sets and not Path(args.pedestrians).is_file():
        eprint(f"people_oracle: skipping the zara01 set: {args.pedestrians} not found")
        sets.remove("zara01")
    tasks = [(s, i, p, m, args.pedestrians) for p in args.plants for s in sets for i in range(args.runs)
             for m in args.modes]
    t0 = time.perf_counter()
    results = run_pool(one_run, tasks, args.jobs, "people-oracle")
    write_json(args.json, results)
    print(header(f"People with ground-truth substitutes for the perception ({args.runs} runs per set)", argv,
                 time.perf_counter() - t0))
    print("Each cell: runs with contact / runs below d_s − 5 cm / per-run minimum clearance (vehicle centre to "
          "walker surface, walkers at most 1.5 m/s; the colliding state included). Modes: see the script's "
          "docstring.\n")
    print("\n".join(table(results, args.plants, sets, args.modes)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
