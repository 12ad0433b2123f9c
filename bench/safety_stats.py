"""Closed-loop safety statistics over seeded random worlds with faults drawn per run, for the
kinematic and the quadrotor plants, on a process pool or a Dask cluster, resumably.

    .venv/bin/python bench/safety_stats.py                          # 400 runs, process pool
    .venv/bin/python bench/safety_stats.py --runs 10000 --dask      # a Dask LocalCluster
    .venv/bin/python bench/safety_stats.py --runs 10000 --scheduler tcp://10.0.0.5:8786
    .venv/bin/python bench/safety_stats.py --walkers 0 3 --lidar-presets default_360 sick_180 --by walkers lidar_preset

Run i uses world seed i // (number of plants) and plant i % (number of plants): every world
is driven by each plant once, with the same faults (drawn from the world seed: lidar noise
σ, beam dropouts, scan latency, odometry noise and drift; optionally walkers and partial
fields of view). Every vehicle starts at rest >= 1 m from everything, so a safe stop is
always possible: any contact with the static world is the controller's fault (walkers never
yield: the contacts table tells one that walked into a stopped vehicle, or came from
outside the field of view, from the rest). Results go to OUT/results.jsonl
one line per finished run; a rerun with the same settings skips the finished runs (so an
interrupted campaign continues, and ``--runs`` can be raised later). The campaign and the
statistics are :mod:`pcmpc.sim.batch.safety`. Prints Markdown tables (also written to
OUT/summary.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from _common import command_line, machine_line  # noqa: E402  (bench/ is on sys.path)

from pcmpc.sim.batch import LOCAL_CLUSTER
from pcmpc.sim.batch.safety import (
    SAFETY_GROUPS,
    SAFETY_PLANTS,
    FaultRanges,
    plan_safety_runs,
    run_safety_campaign,
    safety_markdown,
    safety_rows,
)


def _pair(ap: argparse.ArgumentParser, flag: str, default, help_: str, metavar=("MIN", "MAX"), type_=float) -> None:
    ap.add_argument(flag, nargs=2, type=type_, default=list(default), metavar=metavar,
                    help=f"{help_} (default: {default[0]} {default[1]})")


def parse(argv=None) -> argparse.Namespace:
    d = FaultRanges()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=400, help="total runs, spread over the plants (default: 400)")
    ap.add_argument("--worlds", type=int, help="older form: this many worlds per plant (--runs = worlds x plants)")
    ap.add_argument("--plants", nargs="+", default=list(SAFETY_PLANTS), choices=SAFETY_PLANTS)
    ap.add_argument("--out", default="out/safety-stats", help="results folder (default: %(default)s)")
    ap.add_argument("--workers", "--jobs", type=int, dest="workers", help="processes (default: the machine's cores)")
    route = ap.add_mutually_exclusive_group()
    route.add_argument("--dask", action="store_true", help="run on a Dask LocalCluster of --workers processes (127.0.0.1)")
    route.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster")
    ap.add_argument("--config", default="paper", help="controller configuration: YAML, built-in name or 'paper' (default)")
    ap.add_argument("--time-budget", type=float, metavar="S", help="override the solver time budget")
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds per run (default: %(default)s)")
    ap.add_argument("--body-radius", type=float, default=0.25, help="collision disc, m (default: %(default)s)")
    _pair(ap, "--lidar-noise", d.lidar_noise_std_m, "lidar range noise σ range, m")
    _pair(ap, "--dropout", d.dropout_probability, "beam dropout probability range")
    _pair(ap, "--latency", d.scan_latency_s, "scan latency range, s")
    _pair(ap, "--position-noise", d.position_noise_std_m, "odometry position noise σ range, m")
    _pair(ap, "--velocity-noise", d.velocity_noise_std_mps, "odometry velocity noise σ range, m/s")
    _pair(ap, "--yaw-noise", d.yaw_noise_std_rad, "odometry yaw noise σ range, rad")
    _pair(ap, "--drift", d.odometry_drift_m_per_sqrt_s, "odometry position drift range, m/√s")
    _pair(ap, "--walkers", d.walkers, "random walkers per world, inclusive range", type_=int)
    _pair(ap, "--walker-speed", d.walker_speed_mps, "walker speed range, m/s")
    ap.add_argument("--lidar-presets", nargs="+", default=list(d.lidar_presets), metavar="NAME",
                    help="sensors drawn per world: default_360, ust10_270, sick_180, depth_camera_87 (partial fields of view)")
    ap.add_argument("--no-faults", action="store_true", help="no faults at all (a baseline)")
    ap.add_argument("--by", nargs="+", default=[], choices=SAFETY_GROUPS,
                    help="also print the tables per plant x these groups (walkers: with / without; lidar_preset)")
    ap.add_argument("--retry-errors", action="store_true", help="rerun the runs recorded with outcome 'error'")
    ap.add_argument("--no-progress", action="store_true")
    return ap.parse_args(argv)


def faults_of(args: argparse.Namespace) -> FaultRanges:
    if args.no_faults:
        zero = (0.0, 0.0)
        return FaultRanges(zero, zero, zero, zero, zero, zero, zero, (0, 0), lidar_presets=("default_360",))
    return FaultRanges(
        lidar_noise_std_m=tuple(args.lidar_noise), dropout_probability=tuple(args.dropout),
        scan_latency_s=tuple(args.latency), position_noise_std_m=tuple(args.position_noise),
        velocity_noise_std_mps=tuple(args.velocity_noise), yaw_noise_std_rad=tuple(args.yaw_noise),
        odometry_drift_m_per_sqrt_s=tuple(args.drift), walkers=tuple(args.walkers),
        walker_speed_mps=tuple(args.walker_speed), lidar_presets=tuple(args.lidar_presets),
    )


def main(argv=None) -> int:
    args = parse(argv)
    try:
        runs = args.worlds * len(args.plants) if args.worlds is not None else args.runs
        specs = plan_safety_runs(runs, plants=args.plants, config=args.config, faults=faults_of(args),
                                 duration_s=args.duration, body_radius_m=args.body_radius, time_budget_s=args.time_budget)
        scheduler = LOCAL_CLUSTER if args.dask else args.scheduler
        t0 = time.perf_counter()
        records, computed = run_safety_campaign(specs, args.out, workers=args.workers, scheduler=scheduler,
                                                progress=not args.no_progress, retry_errors=args.retry_errors)
    except ValueError as exc:
        print(f"safety_stats: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    new = [r for r in records if r.get("wall_time_s") is not None]
    route = "Dask LocalCluster" if args.dask else (f"Dask {args.scheduler}" if args.scheduler else "process pool")
    head = (f"# safety statistics — {machine_line()}\n\n`{command_line(argv)}`\n\n"
            f"{len(records)} runs ({computed} computed now, {len(records) - computed} resumed from "
            f"{Path(args.out) / 'results.jsonl'}) on a {route}; {wall:.0f} s wall; "
            f"mean {sum(r['wall_time_s'] for r in new) / max(len(new), 1):.1f} s of one worker per run\n\n")
    digests = {r.get("code_digest") for r in records}
    if len(digests) > 1:
        head += (f"Note: these records come from {len(digests)} versions of the code (code_digest); "
                 "use a fresh --out to measure one version.\n\n")
    text = head + safety_markdown(safety_rows(records))
    if args.by:
        text += f"\nBy plant x {' x '.join(args.by)}:\n\n" + safety_markdown(safety_rows(records, by=args.by))
    print(text)
    (Path(args.out) / "summary.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
