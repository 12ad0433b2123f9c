"""Running a batch: one run in this process (:func:`execute_run`), many on a process pool
or a Dask cluster, resumable through the results store (:func:`run_batch`).

Parallelism (:mod:`.executors`): ``concurrent.futures.ProcessPoolExecutor`` over
``workers`` processes (default: the machine's cores); every worker builds its own world,
controller and plant from the picklable :class:`~pcmpc.sim.batch.specs.RunSpec` (numba
kernels are cached on disk, so a worker starts in about a second). ``scheduler="local"``
runs the same runs on a ``dask.distributed.LocalCluster`` of ``workers`` processes, a
``scheduler`` address on an existing Dask cluster (dask is imported only then). Results do
not depend on the executor for a configuration whose solver time budget is never reached
(``time_budget_s``).

Summary files: written after every batch over *every* record of the folder's
``results.jsonl`` (the last record of each key), grouped by set x plant x planner x
configuration x settings hash, so a second command into the same folder adds its rows
instead of overwriting the first one's (:func:`~pcmpc.sim.batch.summary.write_summary`).
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ...config import ControllerConfig
from .barn import BARN_TIME_LIMIT_S, barn_run_reference, barn_score
from .executors import run_pending
from .safety import recovery_chatter
from .specs import SCHEMA, TELEOP, BatchSpec, RunSpec, plan_runs
from .store import RESULTS_FILE, finished_records
from .summary import summarize, write_summary
from .worldsets import WorldSet, load_world_entry

__all__ = ["code_digest", "execute_run", "rerun_log", "BatchResult", "run_batch"]

# Record fields copied unchanged from pcmpc.sim.metrics.run_metrics, in record order.
_METRIC_FIELDS = (
    "duration_s",
    "steps",
    "path_length_m",
    "final_distance_to_goal_m",
    "min_true_distance_m",
    "min_lidar_distance_m",
    "max_violation_m",
    "collisions",
    "min_static_clearance_m",
    "solve_time_mean_ms",
    "solve_time_p95_ms",
    "solve_time_max_ms",
    "status_counts",
    "final_position_m",
)


def _build_and_run(spec: RunSpec):
    """(RunLog, planner or None) of one run."""
    from ...controller import BackupController
    from ..lidar import Lidar, LidarConfig
    from ..local_planner import GapSubgoalPlanner, PlannerConfig, ScanRecorder
    from ..plants import make_plant
    from ..runner import RunConfig, run_closed_loop

    cfg = ControllerConfig.from_dict(spec.config)
    world = load_world_entry(spec.world.path, spec.world.kind)
    lidar_cfg = LidarConfig(**spec.lidar)
    lidar = Lidar(lidar_cfg, np.random.default_rng([spec.seed, 1]))
    plant = make_plant(spec.plant, cfg.model)
    run_cfg = RunConfig(
        duration_s=spec.duration_s,
        goal_tolerance_m=spec.goal_tolerance_m,
        body_radius_m=spec.body_radius_m,
        stuck_window_s=spec.stuck_window_s,
        seed=spec.seed,
        footprint_m=spec.footprint_m,
        goal_region="line" if spec.controller in TELEOP else "disc",
    )
    if spec.controller == "pcmpc":
        controller = BackupController(cfg)
    elif spec.controller == "pcmpc_filter":
        from ..teleop import PcmpcTeleopFilter

        controller = PcmpcTeleopFilter(BackupController(cfg))
    elif spec.controller == "collision_monitor_teleop":
        from ..baselines import CollisionMonitorConfig
        from ..teleop import TeleopCollisionMonitor

        controller = TeleopCollisionMonitor(CollisionMonitorConfig(**(spec.baseline or {})))
    else:
        from ..baselines import make_baseline

        controller = make_baseline(spec.controller, spec.baseline or {})
    goal = np.asarray(spec.pair.goal_m, dtype=float)
    planner = None
    if spec.planner is not None:
        lidar = ScanRecorder(lidar)
        planner = GapSubgoalPlanner(goal, lidar, PlannerConfig(**spec.planner))
        waypoints = planner
    else:
        waypoints = goal
    log = run_closed_loop(
        world, controller, plant, lidar, waypoints, np.asarray(spec.pair.start_m, dtype=float), run_cfg,
        start_yaw_rad=spec.pair.start_yaw_rad, name=f"{spec.world.name} {spec.pair.label}",
    )
    return log, planner


_CODE_DIGEST: str | None = None


def code_digest() -> str:
    """Short hash of the pcmpc sources this process runs (every ``*.py`` of the package, as
    on disk when first asked): provenance for a record, not part of its key — results of a
    tree under edit can then be told apart."""
    global _CODE_DIGEST
    if _CODE_DIGEST is None:
        root = Path(__file__).resolve().parents[2]  # src/pcmpc/sim/batch/execute.py -> src/pcmpc
        h = hashlib.sha1()
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
        _CODE_DIGEST = h.hexdigest()[:10]
    return _CODE_DIGEST


def execute_run(spec: RunSpec | Mapping[str, Any]) -> dict[str, Any]:
    """Run one :class:`RunSpec` (or its dict) and return its JSON record. Never raises for a
    failing run: an exception becomes ``outcome: "error"`` with its message."""
    from ..metrics import run_metrics
    from ..runner import Termination

    if not isinstance(spec, RunSpec):
        spec = RunSpec.from_dict(spec)
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "key": spec.key,
        "schema": SCHEMA,
        "set": spec.set_name,
        "world": spec.world.name,
        "world_file": spec.world.path,
        "kind": spec.world.kind,
        "barn_index": spec.world.barn_index,
        "pair": spec.pair.label,
        "start_m": list(spec.pair.start_m),
        "goal_m": list(spec.pair.goal_m),
        "seed": spec.seed,
        "plant": spec.plant,
        "controller": spec.controller,
        "planner": "gap" if spec.planner is not None else "none",
        "config_name": spec.config_name,
        "settings_hash": spec.settings_hash,
        "safety_distance_m": spec.config["safety"]["distance_m"],
        "body_radius_m": spec.body_radius_m,
        "footprint_m": [list(v) for v in spec.footprint_m] if spec.footprint_m is not None else None,
        "code_digest": code_digest(),
    }
    try:
        log, planner = _build_and_run(spec)
    except Exception as exc:  # a bad start, a world that fails to load ...: recorded, not raised
        rec.update(outcome="error", success=False, error=f"{type(exc).__name__}: {exc}")
        rec["wall_time_s"] = time.perf_counter() - t0
        rec["spec"] = spec.to_dict()
        return rec
    m = run_metrics(log)
    term = log.termination
    collided = m["collisions"] > 0 or term is Termination.COLLISION
    reached = term is Termination.REACHED and not collided
    if reached:
        outcome = "success"
    elif collided:
        outcome = "collision"
    elif term is Termination.STUCK:
        outcome = "stuck"
    else:
        outcome = "timeout"
    rec.update(
        outcome=outcome,
        success=reached,
        termination=term.value,
        time_s=m["time_to_goal_s"] if reached else None,
    )
    rec.update({k: m[k] for k in _METRIC_FIELDS})
    # How far along start -> goal the run got (m; the teleop runs' "distance along the corridor").
    start, goal = np.asarray(spec.pair.start_m, dtype=float)[:2], np.asarray(spec.pair.goal_m, dtype=float)[:2]
    axis = (goal - start) / max(float(np.linalg.norm(goal - start)), 1e-12)
    rec["progress_m"] = float(np.max((log.trajectory_m()[:, :2] - start) @ axis, initial=0.0))
    # The chatter measure of the safety campaign, so bench-worlds can check the recovery
    # target (<= 2 sign changes per second) too; absent from records of older code.
    rec.update(recovery_chatter(log.command_mps, log.status, log.sample_time_s))
    if planner is not None:
        rec["planner_replans"] = planner.replans
        rec["planner_no_route"] = planner.no_route
    if spec.world.kind == "barn":
        ref = barn_run_reference(spec.world, spec.pair)
        rec["barn_metrics"] = ref["metrics"]
        rec["reference_path_m"] = ref["reference_path_m"]
        rec["optimal_time_s"] = ref["optimal_time_s"]
        within = reached and m["time_to_goal_s"] is not None and m["time_to_goal_s"] <= BARN_TIME_LIMIT_S
        if ref["optimal_time_s"] is not None:
            rec["score"] = barn_score(within, m["time_to_goal_s"], ref["optimal_time_s"])
    # A coarse trajectory (every 5th step, cm) for figures without a re-run.
    traj = log.trajectory_m()[::5, :2]
    rec["trajectory_xy"] = np.round(traj, 2).tolist()
    rec["wall_time_s"] = time.perf_counter() - t0
    rec["worker_pid"] = os.getpid()
    rec["spec"] = spec.to_dict()
    return rec


def rerun_log(record_or_spec: Mapping[str, Any] | RunSpec):
    """Re-run a record's run in this process and return its RunLog (for figures). Identical
    to the recorded run when the solver never reached its time budget."""
    spec = record_or_spec if isinstance(record_or_spec, RunSpec) else RunSpec.from_dict(record_or_spec["spec"])
    log, _ = _build_and_run(spec)
    return log


@dataclass
class BatchResult:
    """What :func:`run_batch` did. records: this batch's records (old and new), in run
    order. computed / skipped: counts. files: written paths by name (the summary files
    cover the whole folder). summary_rows: :func:`summarize` of this batch's records."""

    records: list[dict[str, Any]]
    computed: int
    skipped: int
    files: dict[str, Path]
    sets: list[WorldSet]
    summary_rows: list[dict[str, Any]]


def run_batch(spec: BatchSpec, *, progress: bool = True, on_record: Callable[[dict], None] | None = None) -> BatchResult:
    """Run (or resume) a batch: skips every run whose key is already in
    ``out_dir/results.jsonl``, runs the rest serially (``workers=1``), on a process pool,
    or on a Dask cluster, appends each finished record, then writes the summaries.

    Workers are *spawned* (never forked from a parent that may hold threads), so a script
    that calls this with ``workers > 1`` must do so under ``if __name__ == "__main__":``
    (the workers re-import the main module, as with any spawn-based pool)."""
    runs, sets = plan_runs(spec)
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = out / RESULTS_FILE
    done = finished_records(results, retry_errors=spec.retry_errors)
    seen: set[str] = set()
    pending = []
    for r in runs:
        if r.key in done or r.key in seen:
            continue
        seen.add(r.key)
        pending.append(r)
    new = run_pending(execute_run, pending, results, workers=spec.workers, scheduler=spec.scheduler,
                      progress=progress, desc=f"bench-worlds ({spec.plant}, {'/'.join(spec.controllers)})",
                      label=lambda rec: f"{rec['world']} {rec['outcome']}", on_record=on_record)
    by_key = {**done, **new}
    records = []
    listed: set[str] = set()
    for r in runs:
        if r.key in by_key and r.key not in listed:
            records.append(by_key[r.key])
            listed.add(r.key)
    rows = summarize(records)
    files = {"results": results}
    # Every record of the folder (other commands' too), the last one of each key.
    folder = list(finished_records(results).values())
    files.update(write_summary(folder, out))
    return BatchResult(records, computed=len(new), skipped=len(runs) - len(pending), files=files, sets=sets, summary_rows=rows)
