"""Per-run metrics: what a user compares between runs (and with the paper's table)."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from .runner import RunLog, Termination

__all__ = ["run_metrics", "write_metrics"]


def run_metrics(log: RunLog) -> dict[str, Any]:
    """Metrics of one run, JSON-ready (floats, ints, strings, None).

    reached / termination; time_to_goal_s (None unless reached); path_length_m (3D);
    min_lidar_distance_m over all revolutions; min_true_distance_m (vehicle centre to the
    world geometry, horizontal); max_violation_m = max(0, d_s - min lidar distance);
    solve time mean / p95 / max in ms; collisions: steps whose true distance is below
    the body radius (plus the final state); status counts per CommandStatus.
    Truth: min_static_clearance_m, min_moving_clearance_m (None without moving obstacles),
    contacts (steps in contact with anything), unseen_entries (predicted positions outside
    the truly observed space, summed over steps), steps_with_unseen_entries,
    max_scan_age_s (now - stamp of the scan used).
    """
    traj = log.trajectory_m()
    path_len = float(np.linalg.norm(np.diff(traj, axis=0), axis=1).sum()) if traj.shape[0] > 1 else 0.0
    dl = log.min_lidar_distance_m
    min_lidar = float(dl.min()) if dl.size else math.inf
    dt = log.min_true_distance_m
    solve_ms = log.solve_time_s * 1e3
    moving_contact = (
        log.moving_clearance_m.min(axis=1) < 0
        if log.moving_clearance_m.ndim == 2 and log.moving_clearance_m.shape[1] and log.steps
        else np.zeros(log.steps, dtype=bool)
    )
    collisions = int(np.count_nonzero((dt < log.body_radius_m) | moving_contact)) + int(
        log.termination is Termination.COLLISION
    )
    reached = log.termination is Termination.REACHED
    final_dist = float(np.linalg.norm(log.final_position_m - log.goal_m))
    out = {
        "name": log.name,
        "plant": log.plant,
        "termination": log.termination.value,
        "reached": reached,
        "time_to_goal_s": float(log.time_s[-1] + log.sample_time_s) if reached and log.steps else None,
        "duration_s": float(log.steps * log.sample_time_s),
        "steps": log.steps,
        "final_distance_to_goal_m": final_dist,
        "path_length_m": path_len,
        "safety_distance_m": log.safety_distance_m,
        "min_lidar_distance_m": _finite_or_none(min_lidar),
        "min_true_distance_m": _finite_or_none(float(dt.min()) if dt.size else math.inf),
        "max_violation_m": max(0.0, log.safety_distance_m - min_lidar) if math.isfinite(min_lidar) else 0.0,
        "solve_time_mean_ms": float(solve_ms.mean()) if solve_ms.size else None,
        "solve_time_p95_ms": float(np.percentile(solve_ms, 95)) if solve_ms.size else None,
        "solve_time_max_ms": float(solve_ms.max()) if solve_ms.size else None,
        "collisions": collisions,
        "status_counts": dict(Counter(log.status)),
        "min_static_clearance_m": _finite_or_none(float(dt.min()) - log.body_radius_m if dt.size else math.inf),
        "min_moving_clearance_m": _finite_or_none(
            float(log.moving_clearance_m.min()) if log.moving_clearance_m.size else math.inf
        ),
        "contacts": int(np.count_nonzero(log.contact)),
        "unseen_entries": int(log.unseen_entries.sum()),
        "steps_with_unseen_entries": int(np.count_nonzero(log.unseen_entries)),
        "max_scan_age_s": float((log.time_s - log.scan_stamp_s).max()) if log.scan_stamp_s.size else 0.0,
        "final_position_m": [float(x) for x in log.final_position_m],
        "goal_m": [float(x) for x in log.goal_m],
    }
    return out


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def write_metrics(metrics: dict[str, Any], path: str | Path) -> Path:
    """Write metrics as indented JSON; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(metrics, indent=2) + "\n")
    return path
