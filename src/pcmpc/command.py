"""What one control step returns and takes besides the arrays: the set-point
(:class:`Waypoint`), the command (:class:`Command`, :class:`CommandStatus`), and the limits
on the inputs the controller accepts (values beyond them are refused by name)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import real_array, vector
from .perception import TrackedObstacle  # noqa: F401  (a Command's tracks; re-exported by controller)
from .solver import SolveResult

__all__ = ["Waypoint", "Command", "CommandStatus", "MAX_SPEED_MPS", "MAX_COORDINATE_M", "MAX_CLOUD_COORDINATE_M",
           "MAX_YAW_RATE_RADPS", "MAX_ANGLE_RAD"]

#: largest accepted |velocity| component (estimate, set-point), m/s
MAX_SPEED_MPS = 1.0e3
#: largest accepted |coordinate| of a position or waypoint (a world frame may be far
#: from its origin, e.g. UTM), m
MAX_COORDINATE_M = 1.0e8
#: largest accepted |coordinate| of a cloud point in the local frame, m
MAX_CLOUD_COORDINATE_M = 1.0e6
#: largest accepted |yaw rate| (rad/s): 100 turns a second is an estimator or units error
MAX_YAW_RATE_RADPS = 2.0 * math.pi * 100.0
#: largest accepted |heading| (rad): an unwrapped yaw grows with every turn, but 10^6 rad
#: is 160,000 turns, and at 10^16 a double cannot hold a heading to a radian (a fuzzed
#: 1e308 overflowed the difference of two headings)
MAX_ANGLE_RAD = 1.0e6



@dataclass(frozen=True)
class Waypoint:
    """The high-level planner's set-point [p_d, v_d]: position (m) and velocity (m/s), (3,) each."""

    position_m: Any
    velocity_mps: Any = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", vector("waypoint.position_m", self.position_m, 3))
        object.__setattr__(self, "velocity_mps", vector("waypoint.velocity_mps", self.velocity_mps, 3))

    @classmethod
    def coerce(cls, value: Any) -> "Waypoint":
        """A Waypoint from a Waypoint, a (3,) position, or a (6,) [position, velocity]."""
        if isinstance(value, Waypoint):
            return value
        arr = real_array("waypoint", value).reshape(-1)
        if arr.shape == (3,):
            return cls(arr)
        if arr.shape == (6,):
            return cls(arr[:3], arr[3:])
        raise ValueError(f"waypoint must have 3 or 6 numbers, got shape {arr.shape}")


class CommandStatus(str, enum.Enum):
    """What the command is (see docs/design.md, "Fallback policy")."""

    OPTIMAL = "optimal"  # the solver converged: the first optimal input
    SAFE_SUBOPTIMAL = "safe_suboptimal"  # deadline or caps hit; the solution keeps d_s within tolerance
    RECOVERY = "recovery"  # already inside d_s (an intrusion): the solution reduces the violation more than braking
    FALLBACK = "fallback"  # the solution is unusable (non-finite, or unsafe while braking is safer): brake / hover


@dataclass(frozen=True)
class Command:
    """Output of one control step.

    velocity_mps: the velocity reference to send, world-aligned, shape (3,), m/s (a ground
    model: the speed reference along the heading).
    velocity_local_mps: the same in the local (cloud) frame, shape (3,).
    predicted_positions_m: local frame, shape (N + 1, 3), row 0 = the vehicle (origin).
    predicted_velocities_mps: local frame, shape (N + 1, 3), row 0 = current velocity.
    inputs_mps: the whole optimal input sequence, local frame, shape (N, 3), in the
    model's layout (omni: velocity references, m/s; diff_drive: (v_ref m/s, w_ref rad/s,
    0); ackermann: (v_ref m/s, delta_ref rad, 0); pcmpc.models).
    status: CommandStatus. solve: the solver's SolveResult. cloud_size: points received
    (before reduction). fallback_reason: why the fallback or recovery was chosen ("" else).
    predicted_violation_m: max(0, d - distance) of the sent prediction against the
    reduced cloud at the constraint distance d (m).
    latency_s: the cloud's age at the command time (now_s - stamp_s, s; 0 without
    stamps). odometry_age_s: the state estimate's age (now_s - odometry_stamp_s, s). The
    prediction starts from the state propagated to the command time.
    tracks: the tracked obstacles (TrackedObstacle) of this step; empty without perception.
    body_twist: the command as a body-frame twist, shape (6,) = [v_x, v_y, v_z (m/s),
    w_x, w_y, w_z (rad/s)], the layout of geometry_msgs/Twist (what a base or a
    cmd_vel topic takes). For the holonomic model it is velocity_local_mps with zero
    angular rate (the local frame is the body frame); diff_drive [v, 0, 0, 0, 0, w];
    ackermann [v, 0, 0, 0, 0, v tan(delta) / L].
    predicted_headings_rad: the body's predicted heading in the local frame, shape (N + 1,)
    (omni: zeros; the footprint turns with it).
    filter_state: None in waypoint mode (step); in filter mode (filter) "pass" (the
    command sent unchanged), "bent" or "stopped" (pcmpc.filter.FilterState).
    filter_reason: why the filter did not pass the command ("" on pass and in step).
    """

    velocity_mps: np.ndarray
    velocity_local_mps: np.ndarray
    predicted_positions_m: np.ndarray
    predicted_velocities_mps: np.ndarray
    inputs_mps: np.ndarray
    status: CommandStatus
    solve: SolveResult
    cloud_size: int
    fallback_reason: str = ""
    predicted_violation_m: float = 0.0
    latency_s: float = 0.0
    odometry_age_s: float = 0.0
    tracks: tuple = ()
    body_twist: np.ndarray | None = None
    predicted_headings_rad: np.ndarray | None = None
    filter_state: str | None = None
    filter_reason: str = ""
