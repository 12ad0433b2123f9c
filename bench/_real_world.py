"""What the issue-12 benchmarks share (``people.py``, ``partial_fov.py``, ``memory.py``,
``latency.py``, ``step_cost.py``): the controller variants compared side by side, one
closed-loop run turned into a JSON-ready record, the process pool with its progress bar,
the header every table carries (machine, command, commit, date) and small statistics.

Clearance convention. The RunLog's ``moving_clearance_m`` is the gap between the body
disc and the walker's disc (centre distance - walker radius - body radius). The safety
distance d_s = 0.7 m is about the distance from the vehicle *centre* to an obstacle's
*surface* (the lidar measures it), so the records here add the body radius back:
``clearance = moving_clearance_m + body_radius_m`` (and ``min_true_distance_m`` for static
geometry, which already is centre to surface). A contact is a clearance below the body
radius.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from _common import command_line, machine_line, progress  # noqa: E402  (bench/ is on sys.path)

ROOT = Path(__file__).resolve().parent.parent

#: controller variants: name -> ControllerConfig overrides (plain data, so tasks pickle)
VARIANTS: dict[str, dict] = {
    "on": {},  # perception on (the default): tracking, memory, unknown space
    "off": {"perception": {"enabled": False}},  # today's behaviour
    "memory off": {"perception": {"memory": {"memory_s": 0.0}}},
    # unknown space taken as free: what the memory alone does (no refusal to enter unseen space)
    "on, unknown free": {"perception": {"unknown_space": {"unknown": "free"}}},
    "memory off, unknown free": {"perception": {"memory": {"memory_s": 0.0}, "unknown_space": {"unknown": "free"}}},
    "memory 8 s, unknown free": {"perception": {"memory": {"memory_s": 8.0}, "unknown_space": {"unknown": "free"}}},
    # one solve per step (issue 14's multi-start off): the step cost of perception + one solve
    "on, single start": {"multistart": {"enabled": False}},
    # long enough for the memory benchmark's return (~14 s after the row was last in view)
    "memory 20 s, unknown free": {"perception": {"memory": {"memory_s": 20.0}, "unknown_space": {"unknown": "free"}}},
}

#: walkers counted against the target move at most 1.5 x the per-axis input limit (1 m/s)
SPEED_FACTOR = 1.5


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def controller_config(variant: str, base: dict | None = None, **solver):
    """The variant's ControllerConfig: its overrides on ``base`` (a configuration's plain
    data, ``ControllerConfig.to_dict()`` / a YAML file's; default the built-in defaults)."""
    from pcmpc import ControllerConfig

    overrides = dict(VARIANTS[variant])
    if solver:
        overrides["solver"] = solver
    if base is None:
        return ControllerConfig(**overrides)
    return ControllerConfig.from_dict(_merged(base, overrides))


def simulate(world, variant: str, plant_name: str, lidar_config, waypoints, start_m, run_config, *,
             start_yaw_rad: float = 0.0, seed: int = 0, name: str = "", controller=None, base: dict | None = None):
    """One closed-loop run; returns (RunLog, BackupController). base: see controller_config."""
    from pcmpc import BackupController
    from pcmpc.sim.lidar import Lidar
    from pcmpc.sim.plants import make_plant
    from pcmpc.sim.runner import run_closed_loop

    ctrl = controller if controller is not None else BackupController(controller_config(variant, base))
    plant = make_plant(plant_name, ctrl.config.model)
    lidar = Lidar(lidar_config, np.random.default_rng(seed))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = run_closed_loop(world, ctrl, plant, lidar, waypoints, start_m, run_config,
                              start_yaw_rad=start_yaw_rad, name=name)
    return log, ctrl


def walker_velocities(world, times_s: np.ndarray, height_m: float) -> np.ndarray:
    """(K, M, 2) velocity of every moving obstacle at every step time (m/s), central
    difference over +-0.05 s (exact for the constant-velocity and piecewise-linear paths,
    except within 0.05 s of a waypoint); nan while absent."""
    m = len(world.moving)
    out = np.full((times_s.size, m, 2), np.nan)
    h = 0.05
    for k, t in enumerate(times_s):
        a, pa = world.moving.poses_at(float(t) - h, height_m)
        b, pb = world.moving.poses_at(float(t) + h, height_m)
        out[k] = np.where((pa & pb)[:, None], (b[:, :2] - a[:, :2]) / (2 * h), np.nan)
    return out


#: a walker's velocity "changed course" between two steps when it moved by more than this
#: (m/s): far above the recorded tracks' frame-to-frame jitter at 10 Hz sampling of a
#: piecewise-linear path (0 between waypoints), below any turn or speed change that
#: matters to a 2 s prediction (0.3 m/s x 2 s = 0.6 m of prediction error)
COURSE_CHANGE_MPS = 0.3


def since_course_change(velocity: np.ndarray, k: int, sample_time_s: float) -> float:
    """Seconds from the last course change of one walker (velocity (K, 2), m/s) up to step
    k: the prediction the controller made that long before step k was the constant
    velocity it is walking at now. inf when it did not change since it appeared."""
    dv = np.hypot(*np.diff(velocity[: k + 1], axis=0).T)
    changed = np.flatnonzero(dv > COURSE_CHANGE_MPS)
    return float((k - (changed[-1] + 1)) * sample_time_s) if changed.size else math.inf


def base_record(log, **extra) -> dict[str, Any]:
    """The fields every benchmark records of a run (JSON-ready)."""
    from pcmpc.sim.metrics import run_metrics

    from pcmpc.sim.batch.safety import recovery_chatter

    m = run_metrics(log)
    steps = max(log.steps, 1)
    chatter = recovery_chatter(log.command_mps, log.status, log.sample_time_s)
    counts = m["status_counts"]
    rec = {
        **extra,
        "plant": log.plant,
        "termination": m["termination"],
        "reached": m["reached"],
        "steps": log.steps,
        "collisions": m["collisions"],
        "contacts": m["contacts"],
        "unseen_entries": m["unseen_entries"],
        "steps_with_unseen_entries": m["steps_with_unseen_entries"],
        "min_static_clearance_m": m["min_true_distance_m"],  # centre to static surface
        "fallback_rate": counts.get("fallback", 0) / steps,
        "recovery_rate": counts.get("recovery", 0) / steps,
        "solve_median_ms": float(np.median(log.solve_time_s) * 1e3) if log.steps else None,
        "final_distance_to_goal_m": m["final_distance_to_goal_m"],
        "final_position_m": [round(float(x), 3) for x in log.final_position_m],
        "max_scan_age_s": m["max_scan_age_s"],
        "safety_distance_m": log.safety_distance_m,
        # the most sign changes of one command axis within 1 s of RECOVERY (issue 15)
        "chatter_max_per_1s": chatter["chatter_max_per_1s"],
    }
    return rec


def moving_record(log, speed_limit_mps: float) -> dict[str, Any]:
    """Clearance (centre to walker surface, m) split by walker speed: ``clear_slow_m``
    over (step, walker) pairs with the walker at most ``speed_limit_mps`` fast at that
    step, ``clear_fast_m`` over the faster ones (None when there were none)."""
    if not log.steps or not log.moving_clearance_m.size:
        return {"clear_slow_m": None, "clear_fast_m": None, "max_walker_speed_mps": None}
    clear = log.moving_clearance_m + log.body_radius_m
    times = log.time_s
    final = np.asarray(log.final_moving_clearance_m, dtype=float)
    if final.shape == (clear.shape[1],):
        # The state after the last command (a collision run ends in it): without it the
        # minimum left out the state that touched (issue 15's reporting bug, here too).
        clear = np.vstack((clear, final[None] + log.body_radius_m))
        times = np.append(times, times[-1] + log.sample_time_s)
    vel = walker_velocities(log.world, times, float(np.median(log.position_m[:, 2])))
    speed = np.hypot(vel[..., 0], vel[..., 1])
    slow = np.isfinite(clear) & (speed <= speed_limit_mps + 1e-9)
    fast = np.isfinite(clear) & (speed > speed_limit_mps + 1e-9)
    pick = lambda mask: float(clear[mask].min()) if mask.any() else None  # noqa: E731
    # The closest approach of the run (a collision run ends there): who, how fast, what the
    # controller was doing; for the analysis of failures.
    k, j = np.unravel_index(int(np.argmin(np.where(np.isfinite(clear), clear, np.inf))), clear.shape)
    return {"clear_slow_m": pick(slow), "clear_fast_m": pick(fast),
            "max_walker_speed_mps": float(np.nanmax(speed)) if np.isfinite(speed).any() else None,
            "closest": {"time_s": float(times[k]), "walker": log.moving_names[j],
                        "clearance_m": float(clear[k, j]), "walker_speed_mps": float(speed[k, j]),
                        # the final state's: the last row's velocity and status (the step into it)
                        "vehicle_speed_mps": float(np.linalg.norm(log.velocity_mps[min(k, log.steps - 1), :2])),
                        "status": log.status[min(k, log.steps - 1)],
                        "walkers_within_1m": int((clear[k] < 1.0).sum()),
                        # None: it walked one constant velocity all along
                        "since_course_change_s": _finite_or_none(since_course_change(vel[:, j], int(k),
                                                                                      log.sample_time_s))}}


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def warm_up() -> None:
    """Load every compiled kernel a closed-loop run uses (perception, multi-start,
    cost-to-go, the plants) with a 2 s run among walkers, so that the first counted run of
    a process is not slower than the others. The solver's budget is wall-clock time (50 ms
    per step): a first run whose kernels load from the cache during its first steps hits
    it and takes other decisions (random-walker seed 5 ended 3 cm elsewhere in the first
    of three runs in one process)."""
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import RunConfig
    from pcmpc.sim.worlds import World
    from pcmpc.sim.worlds.walkers import random_walkers

    start = np.array([0.0, 0.0, 1.0])
    world = World(moving=random_walkers(np.random.default_rng(0), 8, (-4.0, 4.0, -4.0, 4.0), duration_s=3.0,
                                        keep_clear=(0.0, 0.0, 1.0)))
    lidar = LidarConfig.preset("default_360")
    for plant in ("kinematic", "quadrotor"):
        simulate(world, "on", plant, lidar, start + [2.0, 0.0, 0.0], start,
                 RunConfig(duration_s=2.0, body_radius_m=0.25, stop_at_goal=False, stuck_window_s=0.0))


def run_pool(fn: Callable[[Any], dict], tasks: Sequence, jobs: int, desc: str) -> list[dict]:
    """fn over tasks in a process pool of ``jobs`` workers (1: in this process), in order,
    with a progress bar on stderr; every worker first runs warm_up()."""
    bar = progress(len(tasks), desc, unit="run")
    out: list[dict] = []
    try:
        if jobs <= 1:
            warm_up()
            for t in tasks:
                out.append(fn(t))
                bar.update()
        else:
            with ProcessPoolExecutor(max_workers=jobs, initializer=warm_up) as pool:
                for r in pool.map(fn, tasks, chunksize=1):
                    out.append(r)
                    bar.update()
    finally:
        bar.close()
    return out


def write_json(path: str | None, records: Iterable[dict]) -> None:
    if path:
        with open(path, "w") as fh:
            for r in records:
                fh.write(json.dumps(r) + "\n")


def commit() -> str:
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def header(title: str, argv, wall_s: float | None = None) -> str:
    wall = f"; {wall_s:.0f} s wall" if wall_s is not None else ""
    load = "load average %.2f %.2f %.2f (1, 5, 15 min, other work included)" % os.getloadavg()
    return (f"# {title}\n\nmachine: {machine_line()}; {load}  \ncommand: `{command_line(argv)}`  \n"
            f"commit: {commit()}{wall}\n")


def default_jobs() -> int:
    return min(2, os.cpu_count() or 1)


def fmt(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}f}"


def values(rs: Sequence[dict], key: str) -> np.ndarray:
    """The non-None values of ``key`` over the records, as floats."""
    return np.array([r[key] for r in rs if r.get(key) is not None], dtype=float)


def dist(xs: np.ndarray) -> str:
    """'min / p1 / median' of per-run values (m)."""
    if xs.size == 0:
        return "–"
    return f"{xs.min():.3f} / {np.percentile(xs, 1):.3f} / {np.median(xs):.3f}"


def pair(on: str, off: str) -> str:
    return f"{on} \\| {off}"


def argmin_seed(rs: Sequence[dict], key: str) -> str:
    """'value (seed s)' of the run with the smallest ``key``."""
    rs = [r for r in rs if r.get(key) is not None]
    if not rs:
        return "–"
    r = min(rs, key=lambda r: r[key])
    return f"{r[key]:.3f} (seed {r['seed']})"


def eprint(*a) -> None:
    print(*a, file=sys.stderr)
