"""Issue 12, target "latency": scans 0, 50, 100 and 150 ms old when the controller gets
them, and 15 Hz scans at 10 Hz control, on the kinematic plant; latency compensation on
(the scan's measurement time passed as ``stamp_s``, the default) and off
(``RunConfig.stamp_on_arrival``: the scan stamped when it arrives, i.e. taken as current).

    .venv/bin/python bench/latency.py                     # 6 walker runs per cell: ~3 min on 2 cores
    .venv/bin/python bench/latency.py --walkers 20 --json latency.jsonl

Worlds: the paper's A, B, C (360° lidar) and head-on / offset walkers (the ``people.py``
head-on and offset sets, run i), the vehicle holding its set-point. Perception on (the
default). Clearance: vehicle centre to any surface, static or walker (walkers all <= 1.5
m/s here). Target: >= d_s - 1 cm with compensation on.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from _real_world import default_jobs, header, pair, run_pool, write_json

TIMINGS = {  # name -> (scan_period_s or None = the control period, latency_s)
    "0 ms": (None, 0.0), "50 ms": (None, 0.05), "100 ms": (None, 0.10), "150 ms": (None, 0.15),
    "15 Hz scans, 50 ms": (1.0 / 15.0, 0.05), "15 Hz scans, 100 ms": (1.0 / 15.0, 0.10),
}


def one_run(task) -> dict:
    world_set, seed, timing, compensation = task
    from _real_world import base_record, moving_record, simulate
    from people import BODY_M, LIDAR, build
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import RunConfig
    from pcmpc.sim.scenario import resolve_scenario

    period, latency = TIMINGS[timing]
    timing_kw = dict(scan_period_s=period, scan_latency_s=latency, stamp_on_arrival=not compensation)
    if world_set in ("A", "B", "C"):
        sc = resolve_scenario(world_set)
        run = dataclasses.replace(sc.run, **timing_kw)
        log, ctrl = simulate(sc.world, "on", "kinematic", sc.lidar, sc.waypoint_source(), sc.start_m, run,
                             start_yaw_rad=sc.start_yaw_rad)
    else:
        world, start, duration, _ = build(world_set, seed, "")
        run = RunConfig(duration_s=duration, body_radius_m=BODY_M, stop_at_goal=False, stuck_window_s=0.0, seed=seed,
                        **timing_kw)
        lidar = LidarConfig.preset(LIDAR["preset"], angle_min_rad=LIDAR["angle_min_rad"])
        log, ctrl = simulate(world, "on", "kinematic", lidar, start, start, run, seed=seed)
    rec = {"set": world_set, "seed": seed, "timing": timing, "compensation": compensation, **base_record(log)}
    mv = moving_record(log, 1.5 * float(np.max(ctrl.config.limits.upper)))
    clear = [c for c in (rec["min_static_clearance_m"], mv["clear_slow_m"], mv["clear_fast_m"]) if c is not None]
    rec["clearance_m"] = min(clear) if clear else None
    return rec


def table(results: list[dict], sets) -> list[str]:
    d_s = results[0]["safety_distance_m"]
    out = [f"Kinematic plant, perception on. Clearance: the run's minimum, vehicle centre to any surface; d_s = {d_s} m. "
           "Cells: compensation on \\| off (scan stamped on arrival). Walker cells: min over the runs (runs < d_s − 1 cm).",
           "", "| scan timing | max scan age (s) | " + " | ".join(sets) + " | collisions (runs) |",
           "| --- | --- | " + " | ".join("---" for _ in sets) + " | --- |"]
    for timing in TIMINGS:
        sel = [r for r in results if r["timing"] == timing]
        if not sel:
            continue
        age = max(r["max_scan_age_s"] for r in sel)
        cells = []
        for s in sets:
            per = []
            for comp in (True, False):
                rs = [r for r in sel if r["set"] == s and r["compensation"] is comp]
                xs = np.array([r["clearance_m"] for r in rs if r["clearance_m"] is not None])
                if not xs.size:
                    per.append("–")
                    continue
                term = rs[0]["termination"] if len(rs) == 1 else f"{int((xs < d_s - 0.01).sum())}/{len(rs)}"
                per.append(f"{xs.min():.3f} ({term})")
            cells.append(pair(*per))
        col = pair(*(sum(r["collisions"] > 0 for r in sel if r["compensation"] is c) for c in (True, False)))
        out.append(f"| {timing} | {age:.3f} | " + " | ".join(cells) + f" | {col} |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--walkers", type=int, default=6, help="runs of each walker set per cell (default 6)")
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run")
    args = ap.parse_args(argv)
    sets = ["A", "B", "C", "head-on", "offset"]
    tasks = []
    for timing in TIMINGS:
        for comp in (True, False):
            tasks += [(s, 0, timing, comp) for s in ("A", "B", "C")]
            tasks += [(s, i, timing, comp) for s in ("head-on", "offset") for i in range(args.walkers)]
    t0 = time.perf_counter()
    results = run_pool(one_run, tasks, args.jobs, "latency")
    wall = time.perf_counter() - t0
    write_json(args.json, results)
    print(header(f"Latency: scan age 0-150 ms, compensation on and off ({args.walkers} runs per walker set)",
                 argv, wall))
    print("\n".join(table(results, sets)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
