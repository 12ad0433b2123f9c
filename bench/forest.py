"""Forest-like Gazebo worlds (issue 15): generate seeded stands of trunks as SDF files, run them
through ``pcmpc bench-worlds``' batch (the SDF loader a user's world goes through), and report
contacts, minimum clearance and chatter in recovery.

    .venv/bin/python bench/forest.py --out /tmp/forest                 # 20 mature + 20 dense stands
    .venv/bin/python bench/forest.py --out /tmp/forest --barn 295      # and BARN world 295 beside them
    .venv/bin/python bench/forest.py --out /tmp/forest --presets dense --worlds 50 --plant kinematic

Stands (``pcmpc.sim.worlds.forest``, its docstring gives the densities and where they come
from) go to OUT/worlds/PRESET/ with their pairs.yaml (start 1.5 m before the stand, goal
1.5 m past it, 30 m of forest between); results to OUT/results.jsonl (resumable, as
bench-worlds). Defaults are the issue's set-up: quadrotor plant, ground configuration
(``configs/ground_robot.yaml``: d_s = 0.35 m, box +-1 m/s), no planner, the 0.33 m body disc,
``--time-budget 10`` (outcomes independent of this machine's load).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from _common import command_line, machine_line  # noqa: E402  (bench/ is on sys.path)

from pcmpc.sim.batch import BatchSpec, run_batch
from pcmpc.sim.worlds.forest import FOREST_PRESETS, generate_forest_worlds


def parse(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output folder (worlds and results; not inside the repository)")
    ap.add_argument("--presets", nargs="+", default=sorted(FOREST_PRESETS), choices=sorted(FOREST_PRESETS))
    ap.add_argument("--worlds", type=int, default=20, help="stands per preset (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="first world seed (default: %(default)s)")
    ap.add_argument("--barn", nargs="*", default=[], metavar="I", help="also run these BARN worlds (e.g. 295)")
    ap.add_argument("--plant", default="quadrotor")
    ap.add_argument("--config", default="ground_robot")
    ap.add_argument("--planner", default="none")
    ap.add_argument("--time-budget", type=float, default=10.0, help="solver budget, s (default: %(default)s)")
    ap.add_argument("--duration", type=float, default=100.0, help="simulated s per run (default: %(default)s)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0], help="run seeds: lidar / estimate noise (default: 0)")
    ap.add_argument("--lidar-noise", type=float, default=0.0, metavar="STD_M", help="lidar range noise σ, m (default: 0)")
    ap.add_argument("--workers", "--jobs", type=int, dest="workers", default=1)
    ap.add_argument("--no-progress", action="store_true")
    return ap.parse_args(argv)


def rows(records: list[dict]) -> list[dict]:
    """One row per world set: outcomes, runs with contact, clearance (centre to trunk
    surface) min / median and runs below d_s - 1 cm, the worst chatter in recovery."""
    out = []
    for name in dict.fromkeys(r["set"] for r in records):
        rs = [r for r in records if r["set"] == name and r["outcome"] != "error"]
        seen = [r for r in rs if r["min_true_distance_m"] is not None]
        d = np.array([r["min_true_distance_m"] for r in seen])
        body = np.array([r["body_radius_m"] for r in seen])
        d_s = rs[0]["safety_distance_m"] if rs else float("nan")
        rec = [r for r in rs if (r.get("recovery_time_s") or 0) > 0]
        worst = min(rs, key=lambda r: r["min_true_distance_m"] if r["min_true_distance_m"] is not None else 1e9,
                    default=None)
        out.append({
            "set": name, "runs": len(rs), "errors": sum(1 for r in records if r["set"] == name) - len(rs),
            **{o: sum(1 for r in rs if r["outcome"] == o) for o in ("success", "stuck", "timeout", "collision")},
            "contact_runs": sum(1 for r in rs if r["collisions"] > 0),
            "clear_min": float(d.min()) if d.size else None, "clear_median": float(np.median(d)) if d.size else None,
            "below_1cm": int((d < d_s - 0.01).sum()), "below_body": int((d < body).sum()), "d_s": d_s,
            "worst": worst["world"] if worst else "–",
            "fallback": sum(r["status_counts"].get("fallback", 0) for r in rs),
            "recovery": sum(r["status_counts"].get("recovery", 0) for r in rs),
            "chatter_max": max((r["chatter_max_per_1s"] for r in rec), default=0),
            "chatter_over_2": sum(1 for r in rec if r["chatter_max_per_1s"] > 2), "recovery_runs": len(rec),
        })
    return out


def markdown(table: list[dict]) -> str:
    f = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    s = ("| set | runs | success / stuck / timeout / collision | runs with contact | min clearance min / median (m) "
         "| runs < d_s-1cm / < body | closest world | fallback / recovery steps | runs in recovery | chatter: worst "
         "sign changes in 1 s / runs > 2 per s |\n|---|---|---|---|---|---|---|---|---|---|\n")
    for r in table:
        s += (f"| {r['set']} | {r['runs']} | {r['success']} / {r['stuck']} / {r['timeout']} / {r['collision']} | "
              f"{r['contact_runs']} | {f(r['clear_min'])} / {f(r['clear_median'])} | {r['below_1cm']} / "
              f"{r['below_body']} | {r['worst']} | {r['fallback']} / {r['recovery']} | {r['recovery_runs']} | "
              f"{r['chatter_max']} / {r['chatter_over_2']} |\n")
    return s


def main(argv=None) -> int:
    args = parse(argv)
    out = Path(args.out)
    sets = []
    try:
        for name in args.presets:
            folder = out / "worlds" / name
            generate_forest_worlds(folder, args.worlds, spec=FOREST_PRESETS[name], seed=args.seed, prefix=name)
            sets.append(str(folder))
        records = []
        common = dict(out_dir=out, plant=args.plant, config=args.config, planner=args.planner,
                      time_budget_s=args.time_budget, duration_s=args.duration, workers=args.workers,
                      seeds=args.seeds, lidar={"range_noise_std_m": args.lidar_noise} if args.lidar_noise else {})
        for folder in sets:
            res = run_batch(BatchSpec(worlds=[folder], pairs_file=Path(folder) / "pairs.yaml", **common),
                            progress=not args.no_progress)
            records += res.records
        if args.barn:
            res = run_batch(BatchSpec(worlds=[f"barn:{','.join(args.barn)}"], **common), progress=not args.no_progress)
            records += res.records
    except ValueError as exc:
        print(f"forest: {exc}", file=sys.stderr)
        return 2
    text = (f"# forest worlds — {machine_line()}\n\n`{command_line(argv)}`\n\n"
            f"{len(records)} runs; code digest {sorted({r.get('code_digest') for r in records})}\n\n"
            + markdown(rows(records)))
    print(text)
    (out / "forest_summary.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
