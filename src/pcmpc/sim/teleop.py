"""A teleop-like command through a safety filter: what the benchmark of issue 13's filter
target drives (``pcmpc bench-worlds --controller pcmpc_filter collision_monitor_teleop``).

The upstream command is a joystick held straight: a constant body twist (``TeleopCommand``,
default 1 m/s forward, no turn), whatever the goal. Two filters sit between it and the
base, each a :class:`~pcmpc.sim.baselines.LocalPlanner` for the runner:

* :class:`PcmpcTeleopFilter`: ``BackupController.filter`` (pcmpc's safety-filter mode: the
  command unchanged when holding it is safe, else bent minimally, or stopped), with the
  runner's estimate, the sensor-frame scan with its mount and the simulation clock as
  stamps (perception on, as in waypoint mode);
* :class:`TeleopCollisionMonitor`: Nav2 collision-monitor semantics on the same command
  (:class:`~pcmpc.sim.baselines.CollisionMonitorFilter`'s stop / slowdown polygons): it
  can only slow down or stop.

A command that never turns does not aim at any goal, so these runs count as reached when
the base has crossed the far end (``RunConfig.goal_region = "line"``: the progress along
start -> goal at least |goal - start| - goal tolerance; BARN: y >= 12 m, past the
obstacle field, whatever the x).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import finite_float
from ..cloud import LaserScan
from ..controller import BackupController, Waypoint
from .baselines.base import EstimatedState, PlannerCommand, scan_to_body, unicycle_rollout
from .baselines.collision_monitor import CollisionMonitorConfig, CollisionMonitorFilter

__all__ = ["TELEOP_CONTROLLERS", "TeleopCommand", "PcmpcTeleopFilter", "TeleopCollisionMonitor"]

#: the controllers a batch runs with the teleop command (and the "line" goal region)
TELEOP_CONTROLLERS = ("pcmpc_filter", "collision_monitor_teleop")


@dataclass(frozen=True)
class TeleopCommand:
    """The held joystick command: speed_mps (m/s, forward, body frame) and yaw_rate_radps
    (rad/s; 0: straight). Finite; |values| <= 10."""

    speed_mps: float = 1.0
    yaw_rate_radps: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed_mps", "yaw_rate_radps"):
            v = finite_float(f"teleop.{name}", getattr(self, name))
            if abs(v) > 10.0:
                raise ValueError(f"teleop.{name} must be within +-10, got {v!r}")
            object.__setattr__(self, name, v)

    @property
    def twist(self) -> np.ndarray:
        """The command as a geometry_msgs/Twist layout (6,)."""
        return np.array([self.speed_mps, 0.0, 0.0, 0.0, 0.0, self.yaw_rate_radps])


class PcmpcTeleopFilter:
    """The teleop command through ``BackupController.filter`` (a LocalPlanner; status: the
    filter state, pass / bent / stopped)."""

    name = "pcmpc_filter"

    def __init__(self, controller: BackupController, command: TeleopCommand | None = None) -> None:
        if not isinstance(controller, BackupController):
            raise ValueError(f"controller must be a BackupController, got {type(controller).__name__}")
        self.controller = controller
        self.command_in = TeleopCommand() if command is None else command
        self.sample_time_s = controller.config.model.sample_time_s
        self.safety_distance_m = controller.config.safety.distance_m

    def reset(self) -> None:
        self.controller.reset()

    def command(self, state: EstimatedState, scan: LaserScan, goal: Waypoint, *,
                sensor_pose: Any = (0.0, 0.0, 0.0)) -> PlannerCommand:
        t0 = time.perf_counter()
        cmd = self.controller.filter(state.velocity_mps, self.command_in.twist, scan, position_m=state.position_m,
                                     yaw_rad=state.yaw_rad, yaw_rate_radps=state.yaw_rate_radps,
                                     stamp_s=state.time_s, sensor_pose=sensor_pose)
        return PlannerCommand(cmd.body_twist, cmd.predicted_positions_m, str(cmd.filter_state),
                              time.perf_counter() - t0)


class TeleopCollisionMonitor:
    """The teleop command through Nav2 collision-monitor polygons (a LocalPlanner; status:
    pass / slowdown / stop)."""

    name = "collision_monitor_teleop"

    def __init__(self, config: CollisionMonitorConfig | None = None, command: TeleopCommand | None = None) -> None:
        self.monitor = CollisionMonitorFilter(config)
        self.command_in = TeleopCommand() if command is None else command
        self.sample_time_s = self.monitor.sample_time_s
        self.safety_distance_m = 0.0

    def reset(self) -> None:
        self.monitor.reset()

    def command(self, state: EstimatedState, scan: LaserScan, goal: Waypoint, *,
                sensor_pose: Any = (0.0, 0.0, 0.0)) -> PlannerCommand:
        t0 = time.perf_counter()
        c = self.command_in
        v, w, status = self.monitor.filter(c.speed_mps, c.yaw_rate_radps, scan_to_body(scan, sensor_pose))
        twist = np.array([v, 0.0, 0.0, 0.0, 0.0, w])
        return PlannerCommand(twist, unicycle_rollout(v, w, 2.0, 20), status, time.perf_counter() - t0)
