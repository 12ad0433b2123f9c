"""Closed-loop timing on the paper's three scenarios, kinematic and quadrotor plants.

Each run is pcmpc.sim.runner.run_closed_loop(scenario.world, BackupController(cfg),
plant, Lidar(scenario.lidar, np.random.default_rng(0)), scenario.waypoint_source(),
scenario.start_m, scenario.run) with the built-in scenarios A (cylinder ahead), B
(impassable wall: must stop) and C, the default ControllerConfig (or --horizon N), and
KinematicPlant / QuadrotorPlant (numba backend, 5 ms inner step). Every step solves from
the controller's warm start, as in operation.

Reported per scenario and plant: steps, termination, the smallest true distance from the
vehicle centre to the world (the safety distance d_s is 0.7 m; contact is at the body
radius), solve time mean / p95 / max over all steps of all repeats, the wall time of one
whole closed-loop step (lidar + controller + plant + logging) p95 / max, steps whose
command was not OPTIMAL, and the real-time factor = simulated seconds / wall seconds of
the whole run (median over repeats; the slowest repeat's too). Target for the quadrotor
loop: >= 3x real time. Kernels are compiled / loaded by one short warm-up run per plant
before anything is timed.

    .venv/bin/python bench/closed_loop.py                 # A, B, C; both plants; 3 repeats
    .venv/bin/python bench/closed_loop.py --scenarios A --plants quadrotor --repeats 1
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections import Counter

import numpy as np

from pcmpc.config import ControllerConfig
from pcmpc.controller import BackupController
from pcmpc.sim.lidar import Lidar
from pcmpc.sim.plants import KinematicPlant, QuadrotorPlant
from pcmpc.sim.runner import run_closed_loop
from pcmpc.sim.scenario import builtin_scenarios, load_scenario
from _common import SOLVER_KEYS, SOLVERS, command_line, describe, machine_line, progress  # noqa: E402  (bench/ is on sys.path)

TARGET_RTF_QUADROTOR = 3.0
PLANTS = {"kinematic": KinematicPlant, "quadrotor": QuadrotorPlant}


def run_once(scenario, cfg: ControllerConfig, plant_name: str, bar=None):
    """One closed-loop run; returns (log, wall seconds, per-step wall seconds)."""
    plant = PLANTS[plant_name](model=cfg.model)
    lidar = Lidar(scenario.lidar, np.random.default_rng(0))
    stamps = []

    def on_step(k, total):
        stamps.append(time.perf_counter())
        if bar is not None:
            bar.update()

    controller = BackupController(cfg)
    t0 = time.perf_counter()
    log = run_closed_loop(
        scenario.world, controller, plant, lidar, scenario.waypoint_source(), scenario.start_m, scenario.run,
        start_yaw_rad=scenario.start_yaw_rad, name=scenario.name, on_step=on_step,
    )
    wall = time.perf_counter() - t0
    steps = np.diff(np.concatenate([[t0], stamps]))
    return log, wall, steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["A", "B", "C"])
    ap.add_argument("--plants", nargs="+", choices=list(PLANTS), default=list(PLANTS))
    ap.add_argument("--repeats", type=int, default=3, help="runs per scenario and plant (default 3)")
    ap.add_argument("--horizon", type=int, default=None, help="N (default: ControllerConfig's)")
    ap.add_argument("--solver", choices=list(SOLVER_KEYS), default="default",
                    help="solver configuration (bench/_common.py SOLVERS; default: SolverConfig())")
    ap.add_argument("--duration", type=float, default=None, help="override the scenarios' duration_s")
    ap.add_argument("--check", action="store_true", help=f"exit 1 if a quadrotor run is below {TARGET_RTF_QUADROTOR:g}x")
    args = ap.parse_args(argv)

    cfg = ControllerConfig(solver=SOLVERS[SOLVER_KEYS[args.solver]])
    if args.horizon is not None:
        cfg = dataclasses.replace(cfg, horizon_steps=args.horizon)
    available = builtin_scenarios()
    scenarios = []
    for name in args.scenarios:
        if name not in available:
            ap.error(f"unknown scenario {name!r}; built-in: {', '.join(available)}")
        scen = load_scenario(available[name])
        if args.duration is not None:
            scen = scen.with_overrides(duration_s=args.duration)
        scenarios.append(scen)

    print(f"# pcmpc closed loop — {machine_line()}")
    print(f"# command: {command_line(argv)}")
    print(f"# N = {cfg.horizon_steps}, T_s = {cfg.model.sample_time_s} s, d_s = {cfg.safety.distance_m} m, "
          f"solver {describe(cfg.solver)}, {args.repeats} repeats, warm-started steps")
    print()
    # Warm-up: compile / load every kernel (controller, lidar, plants) once.
    warm = scenarios[0].with_overrides(duration_s=1.0)
    for plant_name in args.plants:
        run_once(warm, cfg, plant_name)

    print("| scenario | plant | steps | termination | min distance m | solve ms mean | solve ms p95 | solve ms max "
          "| step wall ms p95 | step wall ms max | not optimal | real-time factor (median) | RTF (slowest run) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    sys.stdout.flush()
    failures = []
    total = int(sum(round(s.run.duration_s / cfg.model.sample_time_s) for s in scenarios)) * len(args.plants) * args.repeats
    bar = progress(total, "closed loop")
    for scen in scenarios:
        for plant_name in args.plants:
            logs, rtfs, steps_wall = [], [], []
            for _ in range(args.repeats):
                log, wall, steps = run_once(scen, cfg, plant_name, bar)
                logs.append(log)
                rtfs.append(log.steps * cfg.model.sample_time_s / wall)
                steps_wall.append(steps)
            solve = np.concatenate([lg.solve_time_s for lg in logs]) * 1e3
            step_ms = np.concatenate(steps_wall) * 1e3
            log = logs[0]
            terms = Counter(lg.termination.value for lg in logs)
            term = log.termination.value if len(terms) == 1 else ", ".join(f"{k} x{v}" for k, v in terms.items())
            not_opt = Counter(s for s in log.status if s != "optimal")
            not_opt_s = ", ".join(f"{k} {v}" for k, v in sorted(not_opt.items())) or "0"
            rtf_med, rtf_min = float(np.median(rtfs)), float(min(rtfs))
            if plant_name == "quadrotor" and rtf_min < TARGET_RTF_QUADROTOR:
                failures.append((scen.name, rtf_min))
            print(f"| {scen.name} | {plant_name} | {log.steps} | {term} | {float(np.min(log.true_distances_m())):.3f} | "
                  f"{solve.mean():.3f} | {np.percentile(solve, 95):.3f} | {solve.max():.3f} | "
                  f"{np.percentile(step_ms, 95):.2f} | {step_ms.max():.2f} | {not_opt_s} | {rtf_med:.1f}x | {rtf_min:.1f}x |")
            sys.stdout.flush()
    bar.close()
    print()
    verdict = "met" if not failures else "NOT met: " + ", ".join(f"{n} {r:.1f}x" for n, r in failures)
    print(f"Quadrotor closed loop target >= {TARGET_RTF_QUADROTOR:g}x real time (every run): {verdict}.")
    return 1 if (args.check and failures) else 0


if __name__ == "__main__":
    raise SystemExit(main())
