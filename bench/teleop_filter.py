"""Issue 13's safety-filter target: a teleop-like straight command (1 m/s forward, body
frame, never turning) through the 30 shared BARN worlds and the shared maps, on the
diff-drive Jackal plant with its 270-degree UST-10 (preset jackal_ust10) and footprint,
pcmpc's filter (``BackupController.filter``, config jackal) beside the collision-monitor
filter (stop / slowdown polygons; it can only slow down and stop).

Both run through ``pcmpc bench-worlds --controller pcmpc_filter collision_monitor_teleop``
(pcmpc.sim.teleop; resumable: folders with results are not recomputed). Success = past
the far end (RunConfig.goal_region "line"): the progress along start -> goal at least
|goal - start| - tolerance (BARN: y >= 12 m, 2.5 m past the obstacle field, whatever the
x; maps: the sampled pair's goal line, 0.5 m before it, start yaw toward the goal), no
contact, within 100 s. Progress = the largest distance made along start -> goal (m), as
a fraction of |goal - start|. Prints one markdown table (docs/results_ground.md).

    PYTHONPATH=src .venv/bin/python bench/teleop_filter.py [--workers 2] [--out out/teleop] [--num-pairs 10]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from _common import command_line, machine_line

MAPS = ("maps/turtlebot3_world/map.yaml", "maps/nav2_depot/depot.yaml", "worlds/plywood_maze/maze_3.yaml")
CONTROLLERS = ("pcmpc_filter", "collision_monitor_teleop")


def _row(label: str, controller: str, recs: list[dict]) -> str:
    n = len(recs)
    ok = [r for r in recs if r["outcome"] == "success"]
    coll = sum(1 for r in recs if r["outcome"] == "collision" or (r.get("collisions") or 0) > 0)
    stuck = sum(1 for r in recs if r["outcome"] == "stuck")
    errors = sum(1 for r in recs if r["outcome"] == "error")
    t = np.mean([r["time_s"] for r in ok]) if ok else math.nan
    clear = min((r["min_static_clearance_m"] for r in recs if r.get("min_static_clearance_m") is not None),
                default=math.nan)
    frac = [min(1.0, r["progress_m"] / max(1e-9, math.dist(r["start_m"][:2], r["goal_m"][:2])))
            for r in recs if r.get("progress_m") is not None]
    return (f"| {label} | {controller} | {n} | {len(ok)}/{n} ({100 * len(ok) / max(n, 1):.0f} %) | "
            f"{t:.1f} | {coll} | {clear:.3f} | {100 * np.mean(frac):.0f} % | {stuck} | {errors} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent / "shared" / "data"),
                   help="the shared data folder (default: ../shared/data)")
    p.add_argument("--out", default="out/teleop", help="results folder; barn/ and maps/ below it")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--num-pairs", type=int, default=10, help="start/goal pairs per map")
    p.add_argument("--time-budget", type=float, default=10.0,
                   help="pcmpc's solver time budget, s (default 10: results independent of the machine's load)")
    args = p.parse_args(argv)
    from pcmpc.sim.batch import BatchSpec, read_results, run_batch
    from pcmpc.sim.body import JACKAL_FOOTPRINT_M
    from pcmpc.sim.lidar import LIDAR_PRESETS

    data = Path(args.data)
    common = dict(plant="diff_drive", config="jackal", time_budget_s=args.time_budget, controllers=CONTROLLERS,
                  workers=args.workers,
                  lidar=dict(LIDAR_PRESETS["jackal_ust10"]), footprint_m=JACKAL_FOOTPRINT_M)
    batches = {
        "BARN (30 worlds)": BatchSpec(worlds=["barn:0-299"], barn_dir=data / "barn", out_dir=Path(args.out) / "barn",
                                      **common),
        # Starts 0.45 m clear: the Jackal's rectangle reaches 0.33 m from its centre.
        "maps (3 maps x pairs)": BatchSpec(worlds=[str(data / m) for m in MAPS], num_pairs=args.num_pairs,
                                           min_clearance_m=0.45, out_dir=Path(args.out) / "maps", **common),
    }
    print(f"machine: {machine_line()}\ncommand: {command_line(argv)}\n")
    print("| worlds | filter | runs | success (past the far end) | mean time (s) | collisions | "
          "min body clearance (m) | mean progress | stuck | errors |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, spec in batches.items():
        run_batch(spec, progress=False)
        recs = read_results(Path(spec.out_dir) / "results.jsonl")
        for c in CONTROLLERS:
            print(_row(label, c, [r for r in recs if r.get("controller") == c]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
