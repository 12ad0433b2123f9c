"""How pcmpc's solve time grows with the cloud size and the horizon, reduction on and off.

Instances: pcmpc.sim.instances.make_instance(kind, seed, config,
lidar=LidarConfig(num_beams=M, max_range_m=12.0)) for M in 90, 360, 1440, 5000, 20000
(the room encloses the world, so every beam returns: M points), kinds cylinder, wall,
maze, horizons N in 10, 20, 40, 60. The same seed gives the same world at every M (checked:
only the lidar's resolution changes). Two cloud configurations:

  reduction on   ControllerConfig(horizon_steps=N)   (default: 1 cm point net, d + 1 cm)
  reduction off  ControllerConfig(horizon_steps=N, cloud=CloudConfig(reduction_spacing_m=0.0))

Both keep the exact culling (points no admissible input can bring within d are dropped).
Solver: PenaltySolver(config.solver, N) with SolverConfig() (--solver: another of
bench/_common.py SOLVERS, e.g. panoc-lbfgs, the paper's PANOC), cold
start, time budget --time-budget (default 10 s, so that the growth is measured rather than
the 50 ms default deadline). For each instance and repeat, every (M, reduction) pair runs
in turn (interleaved, so that machine noise hits all alike).

Reported per (N, reduction, M): Problem.build time (includes the cloud reduction), reduced
cloud size problem.cloud_m.shape[0] (median over instances), solve time median / p95 /
max over instances x repeats, median PANOC iterations, converged count. Then per (N,
reduction) the growth exponents: least-squares slopes of log(median time) against
log(points) over the cloud sizes, for the solve, the build, and build + solve. An
exponent <= 1 means at most linear growth.

    .venv/bin/python bench/scaling.py                         # 3 instances per kind, 5 repeats
    .venv/bin/python bench/scaling.py --instances 1 --repeats 3 --points 90 360 1440 --horizons 20
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from pcmpc.config import CloudConfig, ControllerConfig, SolverConfig
from pcmpc.problem import Problem
from pcmpc.sim.instances import KINDS, make_instance
from pcmpc.sim.lidar import LidarConfig
from pcmpc.solver import PenaltySolver
from _common import SOLVER_KEYS, SOLVERS, command_line, describe, machine_line, progress  # noqa: E402  (bench/ is on sys.path)

REDUCTIONS = ("on", "off")


def config_for(n: int, reduction: str, solver: SolverConfig) -> ControllerConfig:
    kw = {"solver": solver}
    if reduction == "off":
        kw["cloud"] = CloudConfig(reduction_spacing_m=0.0)
    return ControllerConfig(horizon_steps=n, **kw)


def slope(points, values) -> float:
    x, y = np.log(np.asarray(points, float)), np.log(np.asarray(values, float))
    if len(x) < 2 or not np.all(np.isfinite(y)):
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


def run_horizon(n: int, args, bar) -> dict:
    """{(reduction, M): dict(build=[s], solve=[s], iters=[], reduced=[], converged=[bool])}."""
    cfgs = {red: config_for(n, red, SOLVERS[SOLVER_KEYS[args.solver]]) for red in REDUCTIONS}
    solvers = {red: PenaltySolver(cfg.solver, n) for red, cfg in cfgs.items()}
    out = {(red, m): dict(build=[], solve=[], iters=[], reduced=[], converged=[]) for red in REDUCTIONS for m in args.points}
    for kind in KINDS:
        for seed in range(args.seed, args.seed + args.instances):
            insts = {m: make_instance(kind, seed, cfgs["on"], lidar=LidarConfig(num_beams=m, max_range_m=12.0))
                     for m in args.points}
            ref = insts[args.points[0]]
            for m, inst in insts.items():
                if not np.array_equal(inst.velocity_mps, ref.velocity_mps):
                    print(f"# note: {kind} seed {seed}: the world differs at {m} points", file=sys.stderr)
            for rep in range(args.repeats):
                for m, inst in insts.items():
                    for red in REDUCTIONS:
                        cfg = cfgs[red]
                        t0 = time.perf_counter()
                        prob = Problem.build(cfg, inst.velocity_mps, inst.reference, inst.cloud_m,
                                             previous_input_mps=inst.velocity_mps)
                        build = time.perf_counter() - t0
                        res = solvers[red].solve(prob, time_budget_s=args.time_budget)
                        rec = out[(red, m)]
                        rec["build"].append(build)
                        rec["solve"].append(res.solve_time_s)
                        if rep == 0:
                            rec["iters"].append(res.inner_iterations)
                            rec["reduced"].append(prob.cloud_m.shape[0])
                            rec["converged"].append(res.status.value == "converged")
                        bar.update()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=3, help="instances per kind (default 3)")
    ap.add_argument("--repeats", type=int, default=5, help="solves per instance and configuration (default 5)")
    ap.add_argument("--points", type=int, nargs="+", default=[90, 360, 1440, 5000, 20000])
    ap.add_argument("--horizons", type=int, nargs="+", default=[10, 20, 40, 60])
    ap.add_argument("--solver", choices=list(SOLVER_KEYS), default="default",
                    help="solver configuration (bench/_common.py SOLVERS; default: SolverConfig())")
    ap.add_argument("--time-budget", type=float, default=10.0, help="solver time budget, s (default 10)")
    ap.add_argument("--seed", type=int, default=1000)
    args = ap.parse_args(argv)

    print(f"# pcmpc scaling — {machine_line()}")
    print(f"# command: {command_line(argv)}")
    print(f"# {args.instances} instances per kind x {len(KINDS)} kinds (seeds {args.seed}..), {args.repeats} repeats, "
          f"solver {describe(SOLVERS[SOLVER_KEYS[args.solver]])}, cold start, time budget {args.time_budget:g} s")
    print()
    print("| N | reduction | points | reduced points (median) | build ms median | build ms max | solve ms median "
          "| solve ms p95 | solve ms max | median iters | converged |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    sys.stdout.flush()
    per_config = {}
    total = len(args.horizons) * len(KINDS) * args.instances * args.repeats * len(args.points) * len(REDUCTIONS)
    bar = progress(total, "scaling")
    for n in args.horizons:
        res = run_horizon(n, args, bar)
        for red in REDUCTIONS:
            med_solve, med_build, med_total = [], [], []
            for m in args.points:
                r = res[(red, m)]
                solve = np.array(r["solve"]) * 1e3
                build = np.array(r["build"]) * 1e3
                med_solve.append(np.median(solve))
                med_build.append(np.median(build))
                med_total.append(np.median(solve + build))
                print(f"| {n} | {red} | {m} | {np.median(r['reduced']):.0f} | {np.median(build):.3f} | {build.max():.3f} | "
                      f"{np.median(solve):.3f} | {np.percentile(solve, 95):.3f} | {solve.max():.3f} | "
                      f"{np.median(r['iters']):.0f} | {sum(r['converged'])}/{len(r['converged'])} |")
            per_config[(n, red)] = (slope(args.points, med_solve), slope(args.points, med_build),
                                    slope(args.points, med_total),
                                    slope(args.points, [np.median(res[(red, m)]["reduced"]) for m in args.points]))
        sys.stdout.flush()
    bar.close()
    print()
    print(f"Growth exponents: slope of log(median) vs log(points) over {args.points} points (1 = linear).")
    print()
    print("| N | reduction | solve time | build time | build + solve | reduced cloud size |")
    print("| --- | --- | --- | --- | --- | --- |")
    for (n, red), (s_solve, s_build, s_total, s_size) in per_config.items():
        print(f"| {n} | {red} | {s_solve:.2f} | {s_build:.2f} | {s_total:.2f} | {s_size:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
