"""Closed-loop simulation: world -> lidar -> backup controller -> plant, one revolution per step.

The loop at every control period T_s (the model's sample time):

1. the plant's true state; an estimate = state + optional Gaussian noise (seeded);
2. one lidar revolution at the true pose (body frame), with the lidar's own noise;
3. the waypoint source gives the set-point [p_d, v_d] (world frame);
4. the backup controller returns the velocity reference (world-aligned);
5. the plant holds that reference for T_s.

A collision is a true contact of the vehicle body (a disc of ``body_radius_m`` in the
plane, at the vehicle's altitude) with the world geometry, checked after every step from
the world itself, never from the lidar. A start position in contact with an obstacle is
refused with ``ValueError`` rather than run.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from .._checks import positive_float, vector
from ..controller import BackupController, Waypoint
from .lidar import Lidar
from .plants import Plant
from .worlds import World

__all__ = [
    "Termination",
    "RunConfig",
    "RunLog",
    "WaypointSource",
    "FixedWaypoint",
    "WaypointList",
    "run_closed_loop",
]


class Termination(str, enum.Enum):
    """Why a run ended."""

    REACHED = "reached"  # within goal_tolerance_m of the final waypoint
    COLLISION = "collision"  # the body touched the world
    STUCK = "stuck"  # no progress for stuck_window_s (a local minimum, or an impassable obstacle)
    TIMEOUT = "timeout"  # duration_s elapsed


@dataclass(frozen=True)
class RunConfig:
    """Closed-loop settings. Units in names; validated on construction.

    duration_s: simulated time limit. goal_tolerance_m: 3D distance to the final waypoint
    that counts as reached. body_radius_m: the vehicle's collision disc. stuck_window_s /
    stuck_distance_m: STUCK when the vehicle moved less than this in the last window (0
    disables). position_noise_std_m / velocity_noise_std_mps: estimate noise. seed: for
    the estimate noise (the lidar and plant have their own generators).
    """

    duration_s: float = 30.0
    goal_tolerance_m: float = 0.1
    body_radius_m: float = 0.25
    stuck_window_s: float = 8.0
    stuck_distance_m: float = 0.05
    position_noise_std_m: float = 0.0
    velocity_noise_std_mps: float = 0.0
    stop_on_collision: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("duration_s", "goal_tolerance_m", "body_radius_m"):
            object.__setattr__(self, name, positive_float(f"run.{name}", getattr(self, name)))
        for name in ("stuck_window_s", "stuck_distance_m", "position_noise_std_m", "velocity_noise_std_mps"):
            object.__setattr__(self, name, positive_float(f"run.{name}", getattr(self, name), allow_zero=True))


class WaypointSource(Protocol):
    """The high-level planner: gives the set-point at each control step."""

    def __call__(self, time_s: float, position_m: np.ndarray) -> Waypoint: ...

    @property
    def final(self) -> Waypoint: ...


@dataclass(frozen=True)
class FixedWaypoint:
    """A constant set-point."""

    waypoint: Waypoint

    def __call__(self, time_s: float, position_m: np.ndarray) -> Waypoint:
        return self.waypoint

    @property
    def final(self) -> Waypoint:
        return self.waypoint


@dataclass
class WaypointList:
    """Waypoints in order; advances when within ``switch_radius_m`` of the current one."""

    waypoints: Sequence[Waypoint]
    switch_radius_m: float = 0.5
    _index: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if len(self.waypoints) == 0:
            raise ValueError("WaypointList needs at least one waypoint")
        self.waypoints = [Waypoint.coerce(w) for w in self.waypoints]
        self.switch_radius_m = positive_float("switch_radius_m", self.switch_radius_m)

    def __call__(self, time_s: float, position_m: np.ndarray) -> Waypoint:
        while self._index < len(self.waypoints) - 1 and np.linalg.norm(
            self.waypoints[self._index].position_m - position_m
        ) <= self.switch_radius_m:
            self._index += 1
        return self.waypoints[self._index]

    @property
    def final(self) -> Waypoint:
        return self.waypoints[-1]


@dataclass(frozen=True)
class RunLog:
    """Everything a run produced, one row per control step k = 0..K-1 (before the action).

    time_s (K,); position_m, velocity_mps (K, 3) true state, world frame; yaw_rad (K,);
    command_mps (K, 3) velocity reference sent, world-aligned; predicted_positions_m
    (K, N+1, 3) the controller's prediction placed in the world frame; cloud_size (K,);
    min_lidar_distance_m (K,) smallest valid range of the revolution (inf if none);
    min_true_distance_m (K,) distance from the vehicle centre to the world, horizontal;
    solve_time_s (K,); inner_iterations (K,); status (K,) CommandStatus values;
    clouds_world: K arrays (P_k, 2) of lidar points in the world frame.
    final_position_m (3,): state after the last action. termination: Termination.
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    yaw_rad: np.ndarray
    command_mps: np.ndarray
    predicted_positions_m: np.ndarray
    cloud_size: np.ndarray
    min_lidar_distance_m: np.ndarray
    min_true_distance_m: np.ndarray
    solve_time_s: np.ndarray
    inner_iterations: np.ndarray
    status: tuple[str, ...]
    clouds_world: tuple[np.ndarray, ...]
    final_position_m: np.ndarray
    termination: Termination
    goal_m: np.ndarray
    start_m: np.ndarray
    safety_distance_m: float
    body_radius_m: float
    sample_time_s: float
    world: World
    plant: str
    name: str = ""

    @property
    def steps(self) -> int:
        return int(self.time_s.shape[0])

    def trajectory_m(self) -> np.ndarray:
        """All visited positions including the final one, shape (K + 1, 3)."""
        return np.vstack([self.position_m, self.final_position_m[None]])

    def save_npz(self, path) -> None:
        """Store the numeric log (not the world) for regression references."""
        np.savez_compressed(
            path,
            time_s=self.time_s,
            position_m=self.position_m,
            velocity_mps=self.velocity_mps,
            command_mps=self.command_mps,
            min_lidar_distance_m=self.min_lidar_distance_m,
            final_position_m=self.final_position_m,
            termination=np.array(self.termination.value),
        )


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def run_closed_loop(
    world: World,
    controller: BackupController,
    plant: Plant,
    lidar: Lidar,
    waypoints: WaypointSource | Waypoint | Any,
    start_m: Any,
    config: RunConfig | None = None,
    *,
    start_yaw_rad: float = 0.0,
    name: str = "",
    on_step: Callable[[int, int], None] | None = None,
) -> RunLog:
    """Simulate until reached, collision, stuck or timeout; returns the RunLog.

    waypoints: a WaypointSource, or a Waypoint / (3,) / (6,) for a fixed set-point.
    start_m: start position (3,), world frame, at rest. on_step(k, total): progress hook.
    Raises ValueError if the start is in contact with an obstacle.
    """
    cfg = config or RunConfig()
    if not callable(waypoints):
        waypoints = FixedWaypoint(Waypoint.coerce(waypoints))
    start = vector("start_m", start_m, 3)
    clearance = float(world.distance(start[None, :2], height_m=start[2])[0])
    if clearance < cfg.body_radius_m:
        raise ValueError(
            f"start position {start.tolist()} is in contact with an obstacle of {world.source or 'the world'}: "
            f"clearance {clearance:.3f} m < body radius {cfg.body_radius_m} m"
        )
    rng = np.random.default_rng(cfg.seed)
    ts = controller.config.model.sample_time_s
    total = int(math.ceil(cfg.duration_s / ts - 1e-9))
    controller.reset()
    state = plant.reset(start, np.zeros(3), start_yaw_rad)
    goal = waypoints.final.position_m
    rows: dict[str, list] = {k: [] for k in (
        "t", "p", "v", "yaw", "cmd", "pred", "n", "dl", "dt", "ts", "it", "st", "cloud")}
    termination = Termination.TIMEOUT
    window = int(round(cfg.stuck_window_s / ts)) if cfg.stuck_window_s > 0 else 0
    for k in range(total):
        p, v, yaw = state.position_m, state.velocity_mps, state.yaw_rad
        p_est = p + rng.normal(0.0, cfg.position_noise_std_m, 3) if cfg.position_noise_std_m else p
        v_est = v + rng.normal(0.0, cfg.velocity_noise_std_mps, 3) if cfg.velocity_noise_std_mps else v
        scan = lidar.scan(world, p, yaw)
        wp = waypoints(state.time_s, p_est)
        cmd = controller.step(v_est, wp, scan, position_m=p_est, yaw_rad=yaw)
        pts_local = scan.to_points()
        R2 = _rot2(yaw)
        pred_world = cmd.predicted_positions_m.copy()
        pred_world[:, :2] = pred_world[:, :2] @ R2.T + p_est[:2]
        pred_world[:, 2] += p_est[2]
        ranges = scan.ranges_m[scan.valid_mask()]
        rows["t"].append(state.time_s)
        rows["p"].append(p)
        rows["v"].append(v)
        rows["yaw"].append(yaw)
        rows["cmd"].append(cmd.velocity_mps)
        rows["pred"].append(pred_world)
        rows["n"].append(cmd.cloud_size)
        rows["dl"].append(float(ranges.min()) if ranges.size else math.inf)
        rows["dt"].append(float(world.distance(p[None, :2], height_m=p[2])[0]))
        rows["ts"].append(cmd.solve.solve_time_s)
        rows["it"].append(cmd.solve.inner_iterations)
        rows["st"].append(cmd.status.value)
        rows["cloud"].append(pts_local @ R2.T + p[:2])
        state = plant.step(cmd.velocity_mps, ts)
        if on_step is not None:
            on_step(k + 1, total)
        pos = state.position_m
        if float(world.distance(pos[None, :2], height_m=pos[2])[0]) < cfg.body_radius_m:
            termination = Termination.COLLISION
            if cfg.stop_on_collision:
                break
        if np.linalg.norm(pos - goal) <= cfg.goal_tolerance_m:
            termination = Termination.REACHED if termination is not Termination.COLLISION else termination
            break
        if window and k + 1 >= window:
            past = rows["p"][k + 1 - window]
            if np.linalg.norm(pos - past) < cfg.stuck_distance_m:
                termination = Termination.STUCK if termination is not Termination.COLLISION else termination
                break
    return RunLog(
        time_s=np.array(rows["t"]),
        position_m=np.array(rows["p"]).reshape(-1, 3),
        velocity_mps=np.array(rows["v"]).reshape(-1, 3),
        yaw_rad=np.array(rows["yaw"]),
        command_mps=np.array(rows["cmd"]).reshape(-1, 3),
        predicted_positions_m=np.array(rows["pred"]),
        cloud_size=np.array(rows["n"], dtype=int),
        min_lidar_distance_m=np.array(rows["dl"]),
        min_true_distance_m=np.array(rows["dt"]),
        solve_time_s=np.array(rows["ts"]),
        inner_iterations=np.array(rows["it"], dtype=int),
        status=tuple(rows["st"]),
        clouds_world=tuple(rows["cloud"]),
        final_position_m=np.array(state.position_m),
        termination=termination,
        goal_m=np.array(goal),
        start_m=start,
        safety_distance_m=controller.config.safety.distance_m,
        body_radius_m=cfg.body_radius_m,
        sample_time_s=ts,
        world=world,
        plant=plant.name,
        name=name,
    )
