"""Issue 12, target "cost": perception + solve per control step, N = 20, a 360-point scan,
about 20 tracked clusters (a crowd of 20 random walkers around a vehicle holding its
set-point), perception on (multi-start on, the default, and off: one solve per step) and off.

    .venv/bin/python bench/step_cost.py                   # 4 runs of 30 s: ~1 min
    .venv/bin/python bench/step_cost.py --runs 10 --jobs 1 --json cost.jsonl

``BackupController.step`` is timed from outside (perf_counter around the call, in the
closed loop of ``sim.runner``); the solve time is the command's ``solve.solve_time_s``;
step - solve is the perception layer plus building the OCP and checking the answer. Each
worker first runs a 2 s warm-up (``_real_world.warm_up``: compiled kernels loaded) that is not
counted. Walkers:
``walkers.random_walkers`` in a 12 x 12 m square (all within the 10 m range of the
default 360-beam lidar at the centre), 0.5-1.5 m/s, seed = run index. Steps are also
reported restricted to those with >= ``--min-tracks`` tracks (tracked clusters, moving or
not): walkers that pass close to each other merge into one cluster, so 20 walkers give
fewer than 20 tracks at most steps. With --jobs 2 two runs share the 2 cores (and the
machine is shared with other work): the numbers are an upper bound of a quiet machine's.

``--baseline REV`` measures this checkout against revision REV side by side in one
process (``_common.load_baseline``): each run's closed loop is recorded once (the inputs
of every ``step`` call, with this checkout's controller), then both controllers are fed the
same recorded inputs, step by step, alternating which goes first; their step times are
compared as medians and as the median of the per-step ratios (a noisy machine slows both
alike within one step pair).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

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
    timed = _Timed(BackupController(controller_config(variant)))
    log, _ = simulate(world, variant, "kinematic", lidar, start, start, RunConfig(duration_s=30.0, **base),
                      controller=timed)
    return {"seed": seed, "variant": variant, "walkers": n_walkers, "horizon_steps": timed.config.horizon_steps,
            "beams": lidar.num_beams, "step_s": timed.step_s, "solve_s": timed.solve_s, "tracks": timed.tracks,
            "moving_tracks": timed.moving, "cloud_size": log.cloud_size.tolist()}


class _Recorder(_Timed):
    """A timed controller that also keeps the inputs of every step call."""

    def __init__(self, ctrl):
        super().__init__(ctrl)
        self.calls: list[tuple] = []

    def step(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return super().step(*args, **kwargs)


#: the argument types of BackupController.step that are pcmpc classes: (module, name)
_CLASSES = (("cloud", "LaserScan"), ("command", "Waypoint"), ("perception.types", "FieldOfView"),
            ("perception.types", "Pose2D"))


def _plain(x):
    """A recorded argument as plain data (a pcmpc object becomes (tag, its fields))."""
    import dataclasses

    for module, name in _CLASSES:
        if type(x).__name__ == name and type(x).__module__.endswith(module):
            return ("__pcmpc__", module, name, {f.name: getattr(x, f.name) for f in dataclasses.fields(x)})
    return x


def replay_worker(pkg: str, path: str, repeats: int) -> list[list[float]]:
    """In a fresh process: replay the recorded calls in ``path`` through ``pkg``'s
    controller ``repeats`` times; the per-step times (s) of each pass."""
    import importlib
    import pickle

    mod = importlib.import_module(pkg)
    with open(path, "rb") as fh:
        rec = pickle.load(fh)

    def build(x):
        if isinstance(x, tuple) and len(x) == 4 and x[0] == "__pcmpc__":
            return getattr(importlib.import_module(f"{pkg}.{x[1]}"), x[2])(**x[3])
        return x

    out = []
    for r in range(repeats + 1):  # pass 0 loads the compiled kernels: not counted
        ctrl = mod.BackupController(mod.ControllerConfig(**rec["overrides"]))
        times = []
        for args, kwargs in rec["calls"]:
            a = [build(x) for x in args]  # a fresh LaserScan per step, as in the loop
            k = {key: build(v) for key, v in kwargs.items()}
            t0 = time.perf_counter()
            ctrl.step(*a, **k)
            times.append(time.perf_counter() - t0)
        if r:
            out.append(times)
    return out


def one_paired_run(task) -> dict:
    """Record one run with this checkout, then replay it alternately through this
    checkout's and the baseline's controller, each in its own fresh process (two
    versions of the package in one process slow numba's argument typing of the second:
    their kernel-data NamedTuples look alike)."""
    seed, n_walkers, rev, repeats, rounds = task
    import json as _json
    import os
    import pickle
    import subprocess
    import sys
    import tempfile

    from _common import load_baseline
    from _real_world import VARIANTS, controller_config, simulate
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
    cfg = controller_config("on")
    rec = _Recorder(BackupController(cfg))
    simulate(world, "on", "kinematic", lidar, start, start, RunConfig(duration_s=30.0, **base), controller=rec)
    calls = [([_plain(a) for a in args], {k: _plain(v) for k, v in kwargs.items()}) for args, kwargs in rec.calls]
    old_root = str(load_baseline(rev).__file__).rsplit("/pcmpc_baseline/", 1)[0]
    new_root = str(Path(__file__).resolve().parent.parent / "src")
    here = str(Path(__file__).resolve().parent)
    times = {"new": [], "old": []}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "calls.pkl")
        with open(path, "wb") as fh:
            # the variant's overrides, not the whole config: an older revision does not know
            # the sections added since (its defaults stand for them)
            pickle.dump({"overrides": VARIANTS["on"], "calls": calls}, fh)
        for r in range(rounds):
            for name in (("new", "old") if r % 2 == 0 else ("old", "new")):
                pkg, root = ("pcmpc", new_root) if name == "new" else ("pcmpc_baseline", old_root)
                code = (f"import json, sys; sys.path[:0] = [{root!r}, {here!r}]; import step_cost; "
                        f"print(json.dumps(step_cost.replay_worker({pkg!r}, {path!r}, {repeats})))")
                env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
                res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
                if res.returncode:
                    raise RuntimeError(f"replay with {pkg} failed:\n{res.stderr[-2000:]}")
                times[name].extend(_json.loads(res.stdout.strip().splitlines()[-1]))
    # per step: the fastest of its passes (the algorithmic cost, free of preemptions)
    new = np.min(np.array(times["new"]), axis=0)
    old = np.min(np.array(times["old"]), axis=0)
    return {"seed": seed, "walkers": n_walkers, "baseline": rev, "new_s": new.tolist(), "old_s": old.tolist(),
            "tracks": rec.tracks}


def paired_main(args, argv) -> int:
    from _common import load_baseline

    load_baseline(args.baseline)  # extract once, before the workers
    tasks = [(s, args.walkers, args.baseline, 2, 4) for s in range(args.runs)]
    t0 = time.perf_counter()
    results = run_pool(one_paired_run, tasks, args.jobs, "paired step cost")
    wall = time.perf_counter() - t0
    write_json(args.json, results)
    print(header(f"Cost per control step, this checkout against {args.baseline}: {args.walkers} walkers "
                 f"({args.runs} runs x 30 s, jobs {args.jobs}; the same recorded inputs replayed 8 times per "
                 "version in alternating fresh processes)", argv, wall))
    print("Times in ms per step, each step's fastest of its 8 replays: median / p95; ratio = median over steps "
          "of new / old.")
    print()
    print("| steps | tracks per step, median | new (ms) | old (ms) | ratio new / old |")
    print("| --- | --- | --- | --- | --- |")
    new = np.concatenate([r["new_s"] for r in results])
    old = np.concatenate([r["old_s"] for r in results])
    tracks = np.concatenate([r["tracks"] for r in results]).astype(int)
    for label, sel in (("all", np.ones(new.size, dtype=bool)), (f">= {args.min_tracks} tracks", tracks >= args.min_tracks)):
        n, o = new[sel], old[sel]
        print(f"| {label} ({sel.sum()}) | {np.median(tracks[sel]):.0f} | {np.median(n) * 1e3:.3f} / "
              f"{np.percentile(n, 95) * 1e3:.3f} | {np.median(o) * 1e3:.3f} / {np.percentile(o, 95) * 1e3:.3f} | "
              f"{np.median(n / o):.3f} |")
    return 0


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
    ap.add_argument("--baseline", metavar="REV", help="compare with git revision REV, interleaved in one process")
    args = ap.parse_args(argv)
    if args.baseline:
        return paired_main(args, argv)
    variants = ("on", "on, single start", "off")
    tasks = [(s, v, args.walkers) for s in range(args.runs) for v in variants]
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
    for v in variants:
        rs = [r for r in results if r["variant"] == v]
        step = np.concatenate([r["step_s"] for r in rs])
        solve = np.concatenate([r["solve_s"] for r in rs])
        tracks = np.concatenate([r["tracks"] for r in rs]).astype(int)
        print(_row(f"{v}, all steps", step, solve, tracks))
        if v != "off":
            sel = tracks >= args.min_tracks
            print(_row(f"{v}, steps with >= {args.min_tracks} tracks", step[sel], solve[sel], tracks[sel]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
