"""Issue 12, target "cost": perception + solve per control step, N = 20, a 360-point scan,
about 20 tracked clusters (a crowd of 20 random walkers around a vehicle holding its
set-point), perception on and off.

    .venv/bin/python bench/step_cost.py                   # 4 runs of 30 s: ~1 min
    .venv/bin/python bench/step_cost.py --runs 10 --jobs 1 --json cost.jsonl

``BackupController.step`` is timed from outside (perf_counter around the call, in the
closed loop of ``sim.runner``); the solve time is the command's ``solve.solve_time_s``;
step - solve is the perception layer plus building the OCP and checking the answer. Each
worker first runs a 2 s warm-up (compiled kernels loaded) that is not counted. Walkers:
``walkers.random_walkers`` in a 12 x 12 m square (all within the 10 m range of the
default 360-beam lidar at the centre), 0.5-1.5 m/s, seed = run index. Steps are also
reported restricted to those with >= ``--min-tracks`` tracks (tracked clusters, moving or
not): walkers that pass close to each other merge into one cluster, so 20 walkers give
fewer than 20 tracks at most steps. With --jobs 2 two runs share the 2 cores (and the
machine is shared with other work): the numbers are an upper bound of a quiet machine's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _real_world import default_jobs, header, run_pool, write_json

AREA = (-6.0, 6.0, -6.0, 6.0)


class _Timed:
    """A BackupController whose step is timed (s) from outside; the runner sees the
    same interface (config, reset, step with the stamps)."""

    def __init__(self, ctrl):
        self._ctrl = ctrl
        self.config = ctrl.config
        self.step_s: list[float] = []
        self.solve_s: list[float] = []
        self.tracks: list[int] = []
        self.moving: list[int] = []

    def reset(self, *a, **kw):
        return self._ctrl.reset(*a, **kw)

    def step(self, *args, **kwargs):
        t0 = time.perf_counter()
        cmd = self._ctrl.step(*args, **kwargs)
        self.step_s.append(time.perf_counter() - t0)
        self.solve_s.append(cmd.solve.solve_time_s)
        self.tracks.append(len(cmd.tracks))
        self.moving.append(sum(bool(t.moving) for t in cmd.tracks))
        return cmd


def one_run(task) -> dict:
    seed, variant, n_walkers = task
    from _real_world import controller_config, simulate
    from pcmpc import BackupController
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import RunConfig
    from pcmpc.sim.worlds import World
    from pcmpc.sim.worlds.walkers import random_walkers

    start = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng([11, seed])
    world = World(moving=random_walkers(rng, n_walkers, AREA, duration_s=30.0, keep_clear=(0.0, 0.0, 1.25)))
    lidar = LidarConfig.preset("default_360", angle_min_rad=-3.137229)
    base = dict(body_radius_m=0.25, stop_at_goal=False, stuck_window_s=0.0, stop_on_collision=False, seed=seed)
    simulate(world, variant, "kinematic", lidar, start, start, RunConfig(duration_s=2.0, **base))  # warm-up
    timed = _Timed(BackupController(controller_config(variant)))
    log, _ = simulate(world, variant, "kinematic", lidar, start, start, RunConfig(duration_s=30.0, **base),
                      controller=timed)
    return {"seed": seed, "variant": variant, "walkers": n_walkers, "horizon_steps": timed.config.horizon_steps,
            "beams": lidar.num_beams, "step_s": timed.step_s, "solve_s": timed.solve_s, "tracks": timed.tracks,
            "moving_tracks": timed.moving, "cloud_size": log.cloud_size.tolist()}


def _row(label: str, step: np.ndarray, solve: np.ndarray, tracks: np.ndarray) -> str:
    ms = lambda x: f"{np.median(x) * 1e3:.3f} / {np.percentile(x, 95) * 1e3:.3f} / {x.max() * 1e3:.3f}"  # noqa: E731
    if step.size == 0:
        return f"| {label} | 0 | – | – | – | – |"
    return (f"| {label} | {step.size} | {ms(step)} | {ms(solve)} | {ms(step - solve)} | "
            f"{np.median(tracks):.0f} ({tracks.min()}–{tracks.max()}) |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=4, help="30 s runs per variant (default 4)")
    ap.add_argument("--walkers", type=int, default=20)
    ap.add_argument("--min-tracks", type=int, default=18)
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run (per-step times)")
    args = ap.parse_args(argv)
    tasks = [(s, v, args.walkers) for s in range(args.runs) for v in ("on", "off")]
    t0 = time.perf_counter()
    results = run_pool(one_run, tasks, args.jobs, "step cost")
    wall = time.perf_counter() - t0
    write_json(args.json, results)
    r0 = results[0]
    print(header(f"Cost per control step: N = {r0['horizon_steps']}, {r0['beams']}-beam scan, "
                 f"{args.walkers} walkers ({args.runs} runs x 30 s, jobs {args.jobs})", argv, wall))
    print("Times in ms: median / p95 / max per step. step = BackupController.step, solve = cmd.solve.solve_time_s.")
    print()
    print("| perception | steps | step (ms) | solve (ms) | step − solve: perception + OCP build + checks (ms) | "
          "tracks per step, median (range) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for v in ("on", "off"):
        rs = [r for r in results if r["variant"] == v]
        step = np.concatenate([r["step_s"] for r in rs])
        solve = np.concatenate([r["solve_s"] for r in rs])
        tracks = np.concatenate([r["tracks"] for r in rs]).astype(int)
        print(_row(f"{v}, all steps", step, solve, tracks))
        if v == "on":
            sel = tracks >= args.min_tracks
            print(_row(f"on, steps with >= {args.min_tracks} tracks", step[sel], solve[sel], tracks[sel]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
