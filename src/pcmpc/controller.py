"""The backup controller: (velocity estimate, waypoint, local cloud) -> velocity reference.

Frames. The cloud is in the vehicle's local frame (x forward, y left, origin at the
vehicle, rotated by the vehicle's yaw from the world frame). Velocities, positions and
waypoints given to :meth:`BackupController.step` are in the world frame (world-aligned
axes); ``yaw_rad`` rotates them into the local frame, where the problem is solved. The
command is returned in both frames.

Each call builds the OCP with the prediction starting at the local origin (no map, no
global localisation is needed for avoidance), warm-starts the solver with the previous
solution shifted by one step, solves, and returns the first input as the velocity
reference. A non-finite solution is never returned: the controller then commands the
stop / hover reference u = 0 and says so in the status.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .cloud import LaserScan, as_cloud
from .config import ControllerConfig
from .problem import Problem
from .solver import PanocSolver, SolveResult, SolveStatus

__all__ = ["Waypoint", "Command", "CommandStatus", "BackupController"]


def _vec(value: Any, size: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from None
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Waypoint:
    """The high-level planner's set-point [p_d, v_d]: position (m) and velocity (m/s), (3,) each."""

    position_m: Any
    velocity_mps: Any = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", _vec(self.position_m, 3, "waypoint.position_m"))
        object.__setattr__(self, "velocity_mps", _vec(self.velocity_mps, 3, "waypoint.velocity_mps"))

    @classmethod
    def coerce(cls, value: Any) -> "Waypoint":
        """A Waypoint from a Waypoint, a (3,) position, or a (6,) [position, velocity]."""
        if isinstance(value, Waypoint):
            return value
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"waypoint must be a Waypoint or 3 or 6 numbers, got {value!r}") from None
        if arr.shape == (3,):
            return cls(arr)
        if arr.shape == (6,):
            return cls(arr[:3], arr[3:])
        raise ValueError(f"waypoint must have 3 or 6 numbers, got shape {arr.shape}")


class CommandStatus(str, enum.Enum):
    """What the command is."""

    OPTIMAL = "optimal"  # the solver converged: the first optimal input
    SAFE_SUBOPTIMAL = "safe_suboptimal"  # caps / deadline hit, solution keeps d_s within tolerance
    UNSAFE = "unsafe"  # best found solution still violates d_s beyond tolerance (sent anyway, see notes)
    FALLBACK = "fallback"  # the solve failed (non-finite): stop / hover reference u = 0


@dataclass(frozen=True)
class Command:
    """Output of one control step.

    velocity_mps: the velocity reference to send, world-aligned, shape (3,), m/s.
    velocity_local_mps: the same in the local (cloud) frame, shape (3,).
    predicted_positions_m: local frame, shape (N + 1, 3), row 0 = the vehicle (origin).
    predicted_velocities_mps: local frame, shape (N + 1, 3), row 0 = current velocity.
    inputs_mps: the whole optimal input sequence, local frame, shape (N, 3).
    status: CommandStatus. solve: the solver's SolveResult. cloud_size: points used.
    """

    velocity_mps: np.ndarray
    velocity_local_mps: np.ndarray
    predicted_positions_m: np.ndarray
    predicted_velocities_mps: np.ndarray
    inputs_mps: np.ndarray
    status: CommandStatus
    solve: SolveResult
    cloud_size: int


def _rot(yaw: float) -> np.ndarray:
    """World-from-local rotation about z, shape (3, 3)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class BackupController:
    """Point-cloud NMPC backup controller (one instance per vehicle; keeps the warm start).

    >>> ctrl = BackupController()
    >>> cmd = ctrl.step(velocity_mps=[0, 0, 0], waypoint=[5, 0, 2], cloud=[[2.5, 0.0]], position_m=[0, 0, 2])
    >>> cmd.velocity_mps.shape
    (3,)
    """

    def __init__(self, config: ControllerConfig | None = None):
        self.config = ControllerConfig() if config is None else config
        if not isinstance(self.config, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {type(config).__name__}")
        self._solver = PanocSolver(self.config.solver, self.config.horizon_steps)
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the last applied input (e.g. after a pause)."""
        n = self.config.horizon_steps
        self._warm_world = np.zeros((n, 3))  # previous solution, world-aligned
        self._last_command_world = np.zeros(3)

    @property
    def last_command_mps(self) -> np.ndarray:
        """The last velocity reference returned (world-aligned), used in the smoothness cost."""
        return self._last_command_world.copy()

    def step(
        self,
        velocity_mps: Any,
        waypoint: Any,
        cloud: Any,
        *,
        position_m: Any = None,
        yaw_rad: float = 0.0,
        time_budget_s: float | None = None,
    ) -> Command:
        """Run one control step.

        velocity_mps: current velocity estimate, world-aligned, (3,), m/s.
        waypoint: Waypoint, or (3,) position / (6,) [position, velocity], world frame.
        cloud: local points (P, 2) or (P, 3) in metres, or a LaserScan (invalid beams dropped).
        position_m: current position estimate (3,), world frame. If None, the waypoint's
          position is taken as already relative to the vehicle (world-aligned axes).
        yaw_rad: heading of the local (cloud) frame in the world frame.
        time_budget_s: overrides the configured solver time budget for this call.
        Raises ValueError for malformed input (names the argument); never for a bad solve.
        """
        v_world = _vec(velocity_mps, 3, "velocity_mps")
        wp = Waypoint.coerce(waypoint)
        try:
            yaw = float(yaw_rad)
        except (TypeError, ValueError):
            raise ValueError(f"yaw_rad must be a number, got {yaw_rad!r}") from None
        if not math.isfinite(yaw):
            raise ValueError(f"yaw_rad must be finite, got {yaw_rad!r}")
        if isinstance(cloud, LaserScan):
            points = cloud.to_points()
        else:
            points = as_cloud(cloud, "cloud")
        if points.shape[0] > self.config.cloud.max_points:
            raise ValueError(
                f"cloud has {points.shape[0]} points, more than cloud.max_points = "
                f"{self.config.cloud.max_points}; thin it first or raise the limit"
            )
        rel = wp.position_m if position_m is None else wp.position_m - _vec(position_m, 3, "position_m")
        if time_budget_s is not None:
            time_budget_s = float(time_budget_s)
            if not (time_budget_s > 0 and math.isfinite(time_budget_s)):
                raise ValueError(f"time_budget_s must be > 0 and finite, got {time_budget_s!r}")
        R = _rot(yaw)
        to_local = R.T
        v0 = to_local @ v_world
        reference = np.concatenate([to_local @ rel, to_local @ wp.velocity_mps])
        u_prev = to_local @ self._last_command_world
        # Warm start: previous solution shifted by one step, last input repeated.
        warm = np.vstack([self._warm_world[1:], self._warm_world[-1:]]) @ to_local.T
        problem = Problem.build(self.config, v0, reference, points, previous_input_mps=u_prev)
        result = self._solver.solve(problem, warm_start=warm, time_budget_s=time_budget_s)
        if result.status is SolveStatus.NOT_FINITE or not np.all(np.isfinite(result.inputs_mps)):
            return self._fallback(problem, result, R, points.shape[0])
        u = result.inputs_mps
        if result.status is SolveStatus.CONVERGED:
            status = CommandStatus.OPTIMAL
        elif result.max_violation_m <= self.config.solver.constraint_tolerance_m:
            status = CommandStatus.SAFE_SUBOPTIMAL
        else:
            status = CommandStatus.UNSAFE
        P, V = problem.predict(u)
        self._warm_world = u @ R.T
        self._last_command_world = R @ u[0]
        return Command(
            velocity_mps=R @ u[0],
            velocity_local_mps=u[0].copy(),
            predicted_positions_m=P,
            predicted_velocities_mps=V,
            inputs_mps=u.copy(),
            status=status,
            solve=result,
            cloud_size=int(points.shape[0]),
        )

    def _fallback(self, problem: Problem, result: SolveResult, R: np.ndarray, cloud_size: int) -> Command:
        n = self.config.horizon_steps
        u = np.zeros((n, 3))
        P, V = problem.predict(u)
        self._warm_world = np.zeros((n, 3))
        self._last_command_world = np.zeros(3)
        return Command(
            velocity_mps=np.zeros(3),
            velocity_local_mps=np.zeros(3),
            predicted_positions_m=P,
            predicted_velocities_mps=V,
            inputs_mps=u,
            status=CommandStatus.FALLBACK,
            solve=result,
            cloud_size=cloud_size,
        )
