"""Reproduce the paper's section VI: scenarios A, B, C on both plants, with figures.

    .venv/bin/python bench/paper_scenarios.py --out docs/figures/paper

Writes, per scenario and plant, trajectory / min-distance / solve-time PNGs (and a GIF
for scenario A) and metrics.json into OUT/<scenario>_<plant>/, and prints the paper's
table beside ours in Markdown.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from pcmpc import BackupController, ControllerConfig
from pcmpc.plots import plot_run
from pcmpc.sim.lidar import Lidar
from pcmpc.sim.metrics import run_metrics, write_metrics
from pcmpc.sim.plants import KinematicPlant, QuadrotorPlant
from pcmpc.sim.runner import run_closed_loop
from pcmpc.sim.scenario import builtin_scenarios, load_scenario

from _common import machine_line  # noqa: E402  (bench/ is on sys.path)

# SPEC.md, "Evaluation in the paper": max violation of d_s (m), solve time avg / peak (ms).
PAPER = {"A": (0.07, 34, 88), "B": (0.03, 53, 155), "C": (0.03, 55, 155)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/figures/paper")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    cfg = ControllerConfig()
    rows = []
    for name in ("A", "B", "C"):
        scen = load_scenario(builtin_scenarios()[name])
        for plant_name, plant in (("kinematic", KinematicPlant(model=cfg.model)), ("quadrotor", QuadrotorPlant(model=cfg.model))):
            t0 = time.perf_counter()
            log = run_closed_loop(scen.world, BackupController(cfg), plant, Lidar(scen.lidar, np.random.default_rng(0)),
                                  scen.waypoint_source(), scen.start_m, scen.run, name=name)
            wall = time.perf_counter() - t0
            m = run_metrics(log)
            m["real_time_factor"] = log.steps * log.sample_time_s / wall
            out = Path(args.out) / f"{name}_{plant_name}"
            out.mkdir(parents=True, exist_ok=True)
            write_metrics(m, out / "metrics.json")
            if not args.no_figures:
                plot_run(log, out, gif=(name == "A"))
            rows.append((name, plant_name, scen.expect, m))
    print(f"# paper scenarios — {machine_line()}")
    print()
    print("| scenario | source | outcome | max violation of d_s (m) | min distance (m) | solve time mean / p95 / max (ms) | time (s) | real-time factor |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in ("A", "B", "C"):
        v, avg, peak = PAPER[name]
        print(f"| {name} | paper (NMPC follower + flight controller, physics sim.) | "
              f"{'reached' if name != 'B' else 'stopped'} | {v:.2f} | — | {avg} / — / {peak} | — | — |")
        for n, plant_name, expect, m in rows:
            if n != name:
                continue
            outcome = m["termination"] if m["termination"] != "stuck" else "stopped (stuck)"
            print(f"| {name} | pcmpc, {plant_name} plant | {outcome} | {m['max_violation_m']:.3f} | "
                  f"{m['min_lidar_distance_m']:.3f} | {m['solve_time_mean_ms']:.2f} / {m['solve_time_p95_ms']:.2f} / "
                  f"{m['solve_time_max_ms']:.2f} | {m['duration_s']:.1f} | {m['real_time_factor']:.0f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
