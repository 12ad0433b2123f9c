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

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import bounded, finite_float, positive_float, vector
from .cloud import LaserScan, as_cloud
from .config import ControllerConfig, Fallback, ModelKind
from .filter import (FilterState, as_twist, capped_config, filter_problem_config, filter_reference, hold_reason,
                     model_input_from_twist, output_speed, solve_capped, stop_twist, twist_from_model_input)
from .models import MotionModel, Trajectory, make_model
from .ground_terminal import with_ground_terminal
from .multistart import MultiStart, blocking_clusters, with_cost_to_go
from .perception import FieldOfView, Measurement, Perception, Pose2D, TrackedObstacle
from .perception.pipeline import rear_strip_length_m, rear_strip_mask
from .problem import FIRST_CONSTRAINED_STEP, Problem
from .solver import PenaltySolver, SolveResult, SolveStatus, Solver
from .command import (MAX_ANGLE_RAD, MAX_CLOUD_COORDINATE_M, MAX_COORDINATE_M, MAX_SPEED_MPS, MAX_YAW_RATE_RADPS,
                      Command, CommandStatus, Waypoint)
from .decision import YoungPoints as _YoungPoints
from .decision import ReversalDwell, clearly_better, excess_sums, reverses
from .decision import ranks_better as _ranks_better
from .timing import PoseHistory, StepTimes, rotation2, step_times

__all__ = ["Waypoint", "Command", "CommandStatus", "BackupController", "TrackedObstacle", "UnstampedWarning"]


class UnstampedWarning(UserWarning):
    """step() was called without stamp_s: latency compensation, tracking and memory are off."""


@dataclass(frozen=True)
class _Motion:
    """The vehicle's motion over one step's measurement times (see BackupController._motion).

    velocity_mps (3,): the velocity at the command time. offset_now_m, offset_cloud_m (3,):
    the position at the command time and at the cloud's time, relative to the estimate's
    position (world-aligned). yaw_cloud_rad: the heading when the cloud was taken;
    yaw_now_rad: at the command time (a ground model turns during the latency).
    channels: a ground model's lagged (v, s) at the command time (omni: empty)."""

    velocity_mps: np.ndarray
    offset_now_m: np.ndarray
    offset_cloud_m: np.ndarray
    yaw_cloud_rad: float
    yaw_now_rad: float
    channels: np.ndarray

    def cloud_to_now(self, points: np.ndarray, yaw_now: float) -> np.ndarray:
        """Body-frame points at the cloud's time -> body frame at the command time:
        q' = R(yaw_now)^T (R(yaw_cloud) q + p_cloud - p_now), horizontally."""
        if points.shape[0] == 0:
            return points
        shift = self.offset_cloud_m[:2] - self.offset_now_m[:2]
        if not shift.any() and self.yaw_cloud_rad == yaw_now:
            return points
        return np.ascontiguousarray((points @ rotation2(self.yaw_cloud_rad).T + shift) @ rotation2(yaw_now))


@dataclass(frozen=True)
class _Observation:
    """What step() and filter() share of one call (BackupController._observe): the
    velocity (3,) at the command time, world-aligned, m/s; the heading yaw_rad; the
    position estimate (3,) or None; offset_now_m (3,): the position at the command time
    relative to the estimate's; points (P, 2): the static cloud in the body frame at the
    command time; scene: the perception layer's Scene or None; times: StepTimes or None;
    cloud_size: points received; time_budget_s: the validated override or None."""

    velocity_mps: np.ndarray
    yaw_rad: float
    position_m: np.ndarray | None
    offset_now_m: np.ndarray
    points: np.ndarray
    scene: Any
    times: StepTimes | None
    cloud_size: int
    time_budget_s: float | None
    channels: np.ndarray

    @property
    def young(self) -> "_YoungPoints | None":
        """The static cloud split for the decision (young moving tracks' returns apart), or None."""
        scene = self.scene
        if scene is None or scene.young_mask is None:
            return None
        return _YoungPoints.split(scene.static_m, scene.young_mask)


def _sensor_pose(value: Any) -> Pose2D | None:
    """The sensor mount as a Pose2D (None for the body origin)."""
    if value is None:
        return None
    if isinstance(value, Pose2D):
        return None if value == Pose2D() else value
    arr = bounded("sensor_pose", vector("sensor_pose", value, 3), MAX_CLOUD_COORDINATE_M, "m or rad")
    pose = Pose2D(float(arr[0]), float(arr[1]), float(arr[2]))
    return None if pose == Pose2D() else pose


def _build_problem(config: ControllerConfig, v0, reference, points, u_prev, scene, input_reference_mps=None,
                   channels=None) -> Problem:
    """The OCP of one step, with the perception layer's constraints when there is a scene
    (channels: a ground model's lagged (v, s); ignored by omni)."""
    ground = {"channels": channels} if config.model.is_ground and channels is not None else {}
    if scene is None:
        return Problem.build(config, v0, reference, points, previous_input_mps=u_prev,
                             input_reference_mps=input_reference_mps, **ground)
    return Problem.build(
        config, v0, reference, points, previous_input_mps=u_prev, input_reference_mps=input_reference_mps,
        moving_m=scene.moving_m, moving_distance_m=scene.moving_distance_m,
        unknown_m=scene.unknown_m, unknown_distance_m=scene.unknown_distance_m,
        point_spacing_m=scene.point_spacing_m, **ground,
    )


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

    def __init__(self, config: ControllerConfig | None = None, solver: Solver | None = None):
        """config: the controller's configuration (default: the paper's parameters).
        solver: any object meeting the :class:`pcmpc.solver.Solver` protocol for
        config.horizon_steps (e.g. ``IpoptSolver()``); default a PenaltySolver built from
        config.solver."""
        self.config = ControllerConfig() if config is None else config
        if not isinstance(self.config, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {type(config).__name__}")
        self._model = make_model(self.config.model)
        if solver is None:
            solver = PenaltySolver(self.config.solver, self.config.horizon_steps, model=self.config.model)
        elif not isinstance(solver, Solver):
            raise ValueError(
                f"solver must have a solve(problem, warm_start, time_budget_s) method (pcmpc.solver.Solver), "
                f"got {type(solver).__name__}"
            )
        self._solver = solver
        self._warned_unstamped = False
        self._extras: dict = {}
        # _violations of this step's solutions, by id of the inputs (emptied every step)
        self._violation_memo: dict = {}
        self._filter_cfg: tuple | None = None  # (config, its filter-mode config), see _filter_config
        pc = self.config.perception
        self._perception = (
            Perception(pc, self.config.safety.distance_m, self.config.horizon_steps, self.config.model.sample_time_s)
            if pc.enabled else None
        )
        self._default_fov = FieldOfView.full_circle(pc.memory.max_range_m)
        # Several starts: omni and diff_drive have starts of their own (pcmpc.multistart,
        # pcmpc.ground_starts); ackermann runs the single start. The cost-to-go (and
        # diff_drive's terminal terms) are in the compiled kernels only (not in the CasADi /
        # alpaqa backends, so a reference backend solves the OCP without them).
        omni = not self.config.model.is_ground
        starts = omni or self.config.model.kind is ModelKind.DIFF_DRIVE
        self._multistart = MultiStart(self.config.multistart) if self.config.multistart.enabled and starts else None
        self._cost_to_go = (self.config.cost_to_go if self.config.cost_to_go.enabled and omni
                            and isinstance(self._solver, PenaltySolver) else None)
        # diff_drive's terminal terms (pcmpc.ground_terminal): also compiled kernels only.
        ctg = self.config.cost_to_go
        self._ground_terminal = (ctg if self.config.model.kind is ModelKind.DIFF_DRIVE
                                 and isinstance(self._solver, PenaltySolver)
                                 and (ctg.heading_weight > 0.0 or (ctg.enabled and ctg.ground_excess)) else None)
        self.reset()

    @property
    def solver(self) -> Solver:
        """The solver this controller calls every step."""
        return self._solver

    @property
    def model(self) -> MotionModel:
        """The motion model of the prediction (pcmpc.models; config.model.kind): its input
        layout, body twist and ``input_from_twist``."""
        return self._model

    def reset(self, perception: bool = True) -> None:
        """Forget the warm start, the last applied input, the pose history and (with
        ``perception``) the tracks and memories (e.g. after a pause, or when the clock
        jumped backwards)."""
        n = self.config.horizon_steps
        # Previous solution and last input, world-aligned for vector inputs (omni), as they
        # are for body-fixed ones (the ground models' speed and yaw rate / steering).
        self._warm_world = np.zeros((n, 3))
        self._last_command_world = np.zeros(3)
        self._channels_estimate: np.ndarray | None = None  # a ground model's predicted (v, s)
        self._poses = PoseHistory()
        self._times: StepTimes | None = None
        self._last_status: CommandStatus | None = None  # of the last command (the recovery hysteresis)
        dwell = self.config.safety.recovery_reversal_dwell_s
        self._dwell = (ReversalDwell(math.ceil(dwell / self.config.model.sample_time_s - 1e-9)) if dwell > 0.0
                       else None)
        # rows of the per-step violations (steps FIRST_CONSTRAINED_STEP..N) within
        # safety.moving_near_term_s of now
        near_steps = math.floor(self.config.safety.moving_near_term_s / self.config.model.sample_time_s + 1e-9)
        self._near_term_rows = max(0, near_steps - FIRST_CONSTRAINED_STEP + 1)
        if getattr(self, "_multistart", None) is not None:
            self._multistart.reset()
        if perception and self._perception is not None:
            self._perception.reset()

    @property
    def last_command_mps(self) -> np.ndarray:
        """The last velocity reference returned (world-aligned), used in the smoothness cost
        (a ground model: its last input, body-fixed, in the model's layout)."""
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
        stamp_s: float | None = None,
        odometry_stamp_s: float | None = None,
        now_s: float | None = None,
        field_of_view: FieldOfView | None = None,
        sensor_pose: Any = None,
        yaw_rate_radps: float | None = None,
    ) -> Command:
        """Run one control step.

        velocity_mps: current velocity estimate, world-aligned, (3,), m/s.
        waypoint: Waypoint, or (3,) position / (6,) [position, velocity], world frame.
        cloud: points (P, 2) or (P, 3) in metres, or a LaserScan (invalid beams dropped),
          in the local (body) frame, or in the sensor frame when sensor_pose is given.
        position_m: current position estimate (3,), world frame. If None, the waypoint's
          position is taken as already relative to the vehicle (world-aligned axes).
        yaw_rad: heading of the local (cloud) frame in the world frame.
        time_budget_s: overrides the configured solver time budget for this call.
        stamp_s: the cloud's measurement time (s, monotonic clock). odometry_stamp_s: the
          time of velocity_mps / position_m / yaw_rad (default stamp_s). now_s: the time
          the command will be applied (default the later stamp). With stamps, the state is
          propagated to now_s and the cloud moved into the body frame at now_s
          (pcmpc.timing); with stamps and position_m, the perception layer also runs
          (tracking of moving obstacles, short-term memory, unknown space; see
          config.perception). Without stamps the data are taken as current (a one-time
          warning says so). A clock that runs backwards resets the history.
        field_of_view: the sensor's FieldOfView for a point cloud (default the full circle
          out to perception.memory.max_range_m); a LaserScan carries its own.
        sensor_pose: the sensor's pose in the body frame, Pose2D or (3,) [x_m, y_m, yaw_rad]
          (default: at the body origin, aligned).
        yaw_rate_radps: the measured yaw rate (rad/s, e.g. Odometry twist.angular.z), the
          ground models' second state (diff_drive: w; ackermann: delta = atan(w L / v));
          default: the controller's own prediction from its last command (ignored by omni).
          With a ground model, yaw_rad is the heading of the base (the body x axis) and
          only the forward component of the velocity is used.
        Raises ValueError for malformed input (names the argument); never for a bad solve.
        """
        self._violation_memo = {}
        wp = Waypoint.coerce(waypoint)
        bounded("waypoint.position_m", wp.position_m, MAX_COORDINATE_M, "m")
        bounded("waypoint.velocity_mps", wp.velocity_mps, MAX_SPEED_MPS, "m/s")
        obs = self._observe(velocity_mps, cloud, position_m, yaw_rad, time_budget_s, stamp_s, odometry_stamp_s,
                            now_s, field_of_view, sensor_pose, yaw_rate_radps)
        v_world, yaw, points, scene, time_budget_s = obs.velocity_mps, obs.yaw_rad, obs.points, obs.scene, obs.time_budget_s
        cloud_size, times = obs.cloud_size, obs.times
        rel = (wp.position_m if obs.position_m is None else wp.position_m - obs.position_m) - obs.offset_now_m
        R = _rot(yaw)
        to_local = R.T
        v0 = to_local @ v_world
        reference = np.concatenate([to_local @ rel, to_local @ wp.velocity_mps])
        u_prev, warm = self._warm_start(to_local)
        problem = _build_problem(self.config, v0, reference, points, u_prev, scene, channels=obs.channels)
        # The blocking cluster, once per step: the cost-to-go, the ground terminal terms and
        # the multi-start all ask (the terminal terms they add do not change it).
        blocking = (blocking_clusters(problem) if self._cost_to_go is not None or self._ground_terminal is not None
                    or self._multistart is not None else None)
        if self._cost_to_go is not None:
            problem = with_cost_to_go(problem, points, self._cost_to_go, blocking)
        elif self._ground_terminal is not None:
            problem = with_ground_terminal(problem, points, self._ground_terminal, blocking)
        observed = scene.observed if scene is not None and scene.avoid_unknown else None
        young = obs.young
        if self._multistart is None:
            result = self._solver.solve(problem, warm_start=warm, time_budget_s=time_budget_s)
        else:
            result = self._multistart.solve(
                self._solver, problem, warm, lambda: self.fallback_inputs(problem.velocity_mps, problem.channels),
                time_budget_s, lambda r: self._violation_sums(problem, r, observed, young), _ranks_better,
                blocking=blocking)
        self._extras = {} if times is None else {
            "latency_s": times.latency_s, "odometry_age_s": times.odometry_age_s,
            "tracks": () if scene is None else scene.tracks,
        }
        return self._decide(problem, result, R, cloud_size, observed, young, continuation=warm)

    def filter(
        self,
        velocity_mps: Any,
        twist_in: Any,
        cloud: Any,
        *,
        position_m: Any = None,
        yaw_rad: float = 0.0,
        time_budget_s: float | None = None,
        stamp_s: float | None = None,
        odometry_stamp_s: float | None = None,
        now_s: float | None = None,
        field_of_view: FieldOfView | None = None,
        sensor_pose: Any = None,
        yaw_rate_radps: float | None = None,
    ) -> Command:
        """Safety-filter mode: the upstream command, unchanged when holding it is safe,
        else bent minimally (see pcmpc.filter and docs/ros.md, "Safety filter").

        twist_in: the upstream command as a body-frame twist: (6,) geometry_msgs/Twist
          layout [v_x, v_y, v_z (m/s), w_x, w_y, w_z (rad/s)], or (3,) = (v_x, v_y, w_z),
          or (2,) = (v_x, w_z). It is mapped into the model's input space with
          pcmpc.filter.model_input_from_twist (omni: (v_x, v_y); diff_drive: (v_x, w_z);
          ackermann: (v_x, atan(w_z L / v_x))).
        velocity_mps, cloud and the keywords: as for step() (a ground model: yaw_rad is the
          base's heading, yaw_rate_radps its measured yaw rate).
        Returns a Command with filter_state "pass" (body_twist is twist_in in the (6,)
        layout, bit for bit; nothing solved: solve has zero iterations), "bent" (the
        minimal bend, never faster than the command) or "stopped" (the zero command when
        no bend is usable, or a bend slower than filter.stop_speed_mps from a faster
        command); filter_reason says why it was not passed. Raises ValueError for
        malformed input (names the argument), or for a ground model with a nonzero
        filter.velocity_weight; never for a bad solve.
        """
        twist = as_twist(twist_in)
        model = self.config.model
        u_c = model_input_from_twist(model, twist)
        cfg = self._filter_config()
        self._violation_memo = {}
        obs = self._observe(velocity_mps, cloud, position_m, yaw_rad, time_budget_s, stamp_s, odometry_stamp_s,
                            now_s, field_of_view, sensor_pose, yaw_rate_radps)
        R = _rot(obs.yaw_rad)
        to_local = R.T
        u_prev, warm = self._warm_start(to_local)
        cfg = capped_config(cfg, u_c)  # a ground model: the speed cap as its box (omni: cfg)
        problem = _build_problem(cfg, to_local @ obs.velocity_mps, filter_reference(model, u_c), obs.points,
                                 u_prev, obs.scene, input_reference_mps=u_c, channels=obs.channels)
        scene, times = obs.scene, obs.times
        observed = scene.observed if scene is not None and scene.avoid_unknown else None
        self._extras = {} if times is None else {
            "latency_s": times.latency_s, "odometry_age_s": times.odometry_age_s,
            "tracks": () if scene is None else scene.tracks,
        }
        n = cfg.horizon_steps
        young = obs.young
        hold = np.tile(u_c, (n, 1))
        tol = cfg.solver.constraint_tolerance_m
        lo, hi = problem.input_box()
        if bool(np.all(lo <= u_c) and np.all(u_c <= hi)):
            viol = self._violations(problem, hold, observed, young)
            worst = float(max(v.max(initial=0.0) for v in viol))
            if worst <= tol:
                result = SolveResult(hold, SolveStatus.CONVERGED, 0, 0, 0.0, problem.cost(hold), worst,
                                     math.nan, 0.0)
                cmd = self._command(problem, result, hold, CommandStatus.OPTIMAL, R, obs.cloud_size, "", worst)
                return dataclasses.replace(cmd, body_twist=twist, filter_state=FilterState.PASS.value)
            why = hold_reason(viol, tol, model.sample_time_s)
        else:
            why = "the command is outside the input limits"
        rebuild = lambda u_ref: _build_problem(  # noqa: E731 - the same problem, another reference
            cfg, problem.velocity_mps, filter_reference(model, u_ref), obs.points, problem.previous_input_mps,
            obs.scene, input_reference_mps=u_ref, channels=obs.channels)
        budget = self.config.solver.time_budget_s if obs.time_budget_s is None else obs.time_budget_s
        result = solve_capped(self._solver, problem, rebuild, u_c, warm, budget, tol)
        cmd = self._decide(problem, result, R, obs.cloud_size, observed, young, fallback=Fallback.HOVER)
        u0 = cmd.inputs_mps[0]  # omni: velocity_local_mps itself; ground: (v, w / delta, 0)
        if cmd.status is CommandStatus.FALLBACK:
            state, reason = FilterState.STOPPED, f"{why}; {cmd.fallback_reason}: zero command"
            out = np.zeros(6)
        elif (output_speed(model, u0) <= cfg.filter.stop_speed_mps
              and output_speed(model, u_c) > cfg.filter.stop_speed_mps):
            state, reason = FilterState.STOPPED, f"{why}; the least bend is a stop"
            out = stop_twist(model, u0)
        else:
            state, reason = FilterState.BENT, why
            out = twist_from_model_input(model, u0, twist)
        return dataclasses.replace(cmd, body_twist=out, filter_state=state.value, filter_reason=reason)

    def _warm_start(self, to_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u_prev, warm start): the last input and the previous solution shifted by one
        step (last input repeated), in the local frame for vector inputs (omni); a ground
        model's (v, w / delta) references are frame-free."""
        shifted = np.vstack([self._warm_world[1:], self._warm_world[-1:]])
        if self._model.inputs_are_vectors:
            return to_local @ self._last_command_world, shifted @ to_local.T
        return self._last_command_world.copy(), shifted

    def _filter_config(self) -> ControllerConfig:
        """The configuration filter() solves with (pcmpc.filter.filter_problem_config), built once."""
        if self._filter_cfg is None or self._filter_cfg[0] is not self.config:
            self._filter_cfg = (self.config, filter_problem_config(self.config))
        return self._filter_cfg[1]

    def _observe(self, velocity_mps, cloud, position_m, yaw_rad, time_budget_s, stamp_s, odometry_stamp_s, now_s,
                 field_of_view, sensor_pose, yaw_rate_radps=None) -> "_Observation":
        """The arguments step() and filter() share, validated (ValueError naming the
        argument), then the state at the command time and what the OCP constrains: the
        motion over the measurement times and the perception layer (see step())."""
        v_world = bounded("velocity_mps", vector("velocity_mps", velocity_mps, 3), MAX_SPEED_MPS, "m/s")
        if isinstance(yaw_rad, str):
            raise ValueError(f"yaw_rad must be a number, got {yaw_rad!r}")
        yaw = float(bounded("yaw_rad", np.array([finite_float("yaw_rad", yaw_rad)]), MAX_ANGLE_RAD, "rad")[0])
        yaw_rate = None
        if yaw_rate_radps is not None:
            if isinstance(yaw_rate_radps, str):
                raise ValueError(f"yaw_rate_radps must be a number, got {yaw_rate_radps!r}")
            yaw_rate = float(bounded("yaw_rate_radps", np.array([finite_float("yaw_rate_radps", yaw_rate_radps)]),
                                     MAX_YAW_RATE_RADPS, "rad/s")[0])
        mount = _sensor_pose(sensor_pose)
        if field_of_view is not None and not isinstance(field_of_view, FieldOfView):
            raise ValueError(f"field_of_view must be a pcmpc.perception.FieldOfView, got {type(field_of_view).__name__}")
        scan = cloud if isinstance(cloud, LaserScan) else None
        points = cloud.to_points() if scan is not None else as_cloud(cloud, "cloud")
        cloud_size = points.shape[0]
        bounded("cloud", points, MAX_CLOUD_COORDINATE_M, "m")
        if points.shape[0] > self.config.cloud.max_points:
            raise ValueError(
                f"cloud has {points.shape[0]} points, more than cloud.max_points = "
                f"{self.config.cloud.max_points}; thin it first or raise the limit"
            )
        sensor_points = points
        if mount is not None:
            points = np.ascontiguousarray(mount.apply(points))
        pos = None if position_m is None else bounded("position_m", vector("position_m", position_m, 3),
                                                      MAX_COORDINATE_M, "m")
        if time_budget_s is not None:
            time_budget_s = float(bounded("time_budget_s", np.array([positive_float("time_budget_s", time_budget_s)]),
                                          3600.0, "s")[0])
        times = None
        scene = None
        offset_now = np.zeros(3)
        model = self._model
        # A ground model's lagged (v, s) at the estimate's time (omni: none).
        channels = (model.channels(_rot(yaw).T @ v_world, yaw_rate, self._channels_estimate) if model.is_ground
                    else np.zeros(0))
        if stamp_s is None:
            if odometry_stamp_s is not None or now_s is not None:
                raise ValueError("odometry_stamp_s and now_s need stamp_s (the cloud's measurement time)")
            self._warn_unstamped()
        else:
            times = step_times(stamp_s, odometry_stamp_s, now_s)
            motion = self._motion(times, v_world, pos, yaw, channels)
            v_world, offset_now = motion.velocity_mps, motion.offset_now_m
            yaw, channels = motion.yaw_now_rad, motion.channels  # a ground model turned meanwhile
            if pos is not None and self._perception is not None:
                measurement = Measurement(times.cloud_s, scan if scan is not None else sensor_points,
                                          fov=None if scan is not None else (field_of_view or self._default_fov),
                                          sensor_pose=mount or Pose2D())
                scene = self._perceive(measurement, motion, pos, yaw, times)
                points = scene.static_m
            else:
                points = motion.cloud_to_now(points, yaw)
        return _Observation(v_world, yaw, pos, offset_now, points, scene, times, cloud_size, time_budget_s,
                            channels)

    # ---- time and perception -----------------------------------------------------------
    def _warn_unstamped(self) -> None:
        if not self._warned_unstamped:
            self._warned_unstamped = True
            warnings.warn(
                "BackupController.step without stamp_s: the cloud and state are taken as current "
                "(no latency compensation, tracking or memory); pass stamp_s (and now_s) to enable them",
                UnstampedWarning, stacklevel=4,
            )

    def _motion(self, times: StepTimes, v_world: np.ndarray, pos: np.ndarray | None, yaw: float,
                channels: np.ndarray) -> "_Motion":
        """The vehicle's motion between the measurement times and the command time.

        Offsets are relative to the estimate's position at odometry_s: at now_s by the
        model under the held command (MotionModel.propagate; a ground model also turns); at
        the cloud's time from the pose history when the cloud is older than the estimate,
        else by the same propagation."""
        model = self._model
        last = self._times
        if last is not None and times.odometry_s < last.odometry_s:
            self.reset()  # the clock ran backwards (a looped bag, a restarted simulation)
        self._times = times
        u_hold = self._last_command_world
        now = model.propagate(v_world, yaw, channels, u_hold, times.command_s - times.odometry_s)
        yaw_cloud = yaw
        if times.cloud_s >= times.odometry_s:
            then = model.propagate(v_world, yaw, channels, u_hold, times.cloud_s - times.odometry_s)
            p_cloud, yaw_cloud = then.offset_m, then.yaw_rad
        else:
            p_cloud = -v_world * (times.odometry_s - times.cloud_s)  # extrapolated back
            yaw_cloud = yaw - model.yaw_rate(channels) * (times.odometry_s - times.cloud_s)
        if pos is not None:
            self._poses.add(times.odometry_s, float(pos[0]), float(pos[1]), yaw)
            past = self._poses.at(times.cloud_s) if times.cloud_s < times.odometry_s else None
            if past is not None:
                p_cloud = np.array([past[0] - pos[0], past[1] - pos[1], 0.0])
                yaw_cloud = past[2]
        return _Motion(now.velocity_mps, now.offset_m, p_cloud, yaw_cloud, now.yaw_rad, now.channels)

    def _perceive(self, measurement: Measurement, motion: "_Motion", pos: np.ndarray, yaw: float,
                  times: StepTimes):
        """Run the perception layer on this measurement; the scene at the command time."""
        pose_cloud = Pose2D(pos[0] + motion.offset_cloud_m[0], pos[1] + motion.offset_cloud_m[1], motion.yaw_cloud_rad)
        pose_now = Pose2D(pos[0] + motion.offset_now_m[0], pos[1] + motion.offset_now_m[1], yaw)
        if self._perception.update(measurement, pose_cloud):
            self.reset(perception=False)  # the perception layer saw the clock jump back
        return self._perception.scene(pose_now, times.command_s)

    # ---- fallback policy -------------------------------------------------------------
    def fallback_inputs(self, velocity_local_mps: np.ndarray, channels: np.ndarray | None = None,
                        fallback: Fallback | None = None) -> np.ndarray:
        """The fallback input sequence (N, 3), local frame, from the current velocity (and a
        ground model's lagged (v, s), default (v_x, 0)); MotionModel.brake_inputs.

        brake: at each step the input that brings the model's velocity closest to zero in
        one step within the box: u = clip(-(1 - alpha) v / (alpha K_v), lo, hi). The
        velocity then keeps its sign and shrinks at least as fast as with u = 0 (it never
        reverses), so the braking path is a prefix of the straight coasting path (the
        ground models: per lagged channel, the steering of ackermann held).
        hover: u = 0 (every reference 0). fallback: overrides config.safety.fallback
        (filter mode stops with the zero command).
        """
        cfg = self.config
        if channels is None:
            channels = self._model.channels(np.asarray(velocity_local_mps, dtype=float), None, None)
        hover = (cfg.safety.fallback if fallback is None else fallback) is Fallback.HOVER
        return self._model.brake_inputs(velocity_local_mps, channels, cfg.horizon_steps, cfg.limits, hover)

    def _violations(self, problem: Problem, u: np.ndarray, observed, young: "_YoungPoints | None" = None,
                    tr: Trajectory | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per constrained step, (unseen, static, predicted) violations (m) of the prediction
        of u (tr, if already computed), in the order they rank (see _decide): unseen =
        against the unknown-space boundary points, and the clearance for every predicted
        position outside the observed region (a step that jumped across the boundary keeps
        its distance from the boundary points but is on the wrong side); static = against
        the cloud; predicted = against the moving obstacles' predicted positions (every
        footprint circle). With ``young``, the cloud's points of young moving tracks rank
        with the predictions (see _YoungPoints; a circle footprint about the origin only:
        with several covering circles every point stays static)."""
        key = (problem, observed, young)
        memo = self._violation_memo.get(id(u))
        if memo is not None and all(a is b for a, b in zip(memo[0], key)) and np.array_equal(memo[1], u):
            return memo[2]  # the multi-start ranked this solution already (same step, same problem)
        out = self._violations_of(problem, u, observed, young, tr)
        self._violation_memo[id(u)] = (key, u, out)  # holds u: its id is not reused this step
        return out

    def _violations_of(self, problem: Problem, u: np.ndarray, observed, young, tr) -> tuple:
        if tr is None:
            tr = problem.trajectory(u)
        P = tr.positions_m
        static, unseen, predicted = problem.violations_at(P, tr.headings_rad)
        cover = self.config.footprint.covering
        if young is not None and static.any() and cover.count == 1 and not cover.offsets_m.any():
            structure, recent = young.violations(P, problem.distance_m + cover.radius_m)
            static, predicted = structure, np.maximum(predicted, recent)
        if observed is not None:
            Q = np.ascontiguousarray(P[FIRST_CONSTRAINED_STEP:, :2])
            outside = ~observed(Q)
            strip = self._rear_strip_m() if outside.any() else 0.0
            if strip > 0.0:  # inside the body, behind the origin (perception.pipeline.rear_strip_length_m)
                outside &= ~rear_strip_mask(Q, strip)
            if outside.any():
                clearance = problem.unknown_distance_m or self.config.perception.unknown_space.clearance_m
                unseen = np.where(outside, np.maximum(unseen, clearance), unseen)
        near = self._near_term_rows
        if near and predicted.size and predicted[:near].any():
            # The next safety.moving_near_term_s of the predictions rank with the observed
            # obstacles (docs/design.md, "Fallback policy"); the max keeps every step's worst.
            static, predicted = static.copy(), predicted.copy()
            static[:near] = np.maximum(static[:near], predicted[:near])
            predicted[:near] = 0.0
        return unseen, static, predicted

    def _rear_strip_m(self) -> float:
        """perception.pipeline.rear_strip_length_m for this configuration (0 but for
        diff_drive: the argument needs an origin that moves along its heading)."""
        if self.config.model.kind is not ModelKind.DIFF_DRIVE:
            return 0.0
        rear = -float(self.config.footprint.covering.offsets_m[:, 0].min(initial=0.0))
        return rear_strip_length_m(rear, self.config.perception.unknown_space)

    def _violation_sums(self, problem: Problem, result: SolveResult, observed,
                        young: "_YoungPoints | None" = None) -> list[float]:
        """The violations beyond the tolerance summed over the horizon, in rank order (the
        lists _decide compares with _ranks_better), of a solution; inf when not finite."""
        u = result.inputs_mps
        if not bool(np.all(np.isfinite(u))) or result.status is SolveStatus.NOT_FINITE:
            return [math.inf] * 3
        tol = self.config.solver.constraint_tolerance_m
        if observed is None and isinstance(self._solver, PenaltySolver) and result.max_violation_m <= tol:
            # The compiled solver measured every constraint of the problem (see _decide).
            return [0.0] * 3
        return excess_sums(self._violations(problem, u, observed, young), tol)

    def _decide(self, problem: Problem, result: SolveResult, R: np.ndarray, cloud_size: int,
                observed=None, young: "_YoungPoints | None" = None, fallback: Fallback | None = None,
                continuation: np.ndarray | None = None) -> Command:
        """The command from the solution (see docs/design.md, "Fallback policy").

        A solution whose prediction keeps every constraint is sent. Otherwise it is
        compared with braking on the violations beyond the tolerance, summed over the
        horizon, in rank order: unseen space first (no motion into space no sensor has
        seen, whatever it would gain), then the observed obstacles, then the moving
        obstacles' predicted positions (a prediction never justifies coming closer to what
        is there now). The solution is sent as RECOVERY only if it is better in that order,
        else the brake (FALLBACK). After a RECOVERY step, ``continuation`` (the plan sent
        then, shifted by one step) is kept instead unless the solution is clearly better
        (_kept_plan)."""
        tol = self.config.solver.constraint_tolerance_m
        u = result.inputs_mps
        brake = None
        tr = None
        if bool(np.all(np.isfinite(u))) and result.status is not SolveStatus.NOT_FINITE:
            if isinstance(self._solver, PenaltySolver) and result.max_violation_m <= tol:
                # The compiled solver measured every constraint of this problem at its
                # solution (cloud, moving obstacles, unknown-space points; steps >= 2):
                # nothing to recompute but the side-aware check (other backends are checked
                # in full below).
                tr = problem.trajectory(u)
                if observed is None or observed(np.ascontiguousarray(tr.positions_m[FIRST_CONSTRAINED_STEP:, :2])).all():
                    status = (CommandStatus.OPTIMAL if result.status is SolveStatus.CONVERGED
                              else CommandStatus.SAFE_SUBOPTIMAL)
                    return self._command(problem, result, u, status, R, cloud_size, "",
                                         float(result.max_violation_m), tr)
            viol = self._violations(problem, u, observed, young, tr)
            worst = float(max(v.max(initial=0.0) for v in viol))
            if worst <= tol:
                status = CommandStatus.OPTIMAL if result.status is SolveStatus.CONVERGED else CommandStatus.SAFE_SUBOPTIMAL
                return self._command(problem, result, u, status, R, cloud_size, "", worst)
            brake = self.fallback_inputs(problem.velocity_mps, problem.channels, fallback)
            vb = self._violations(problem, brake, observed, young)
            ours, theirs = excess_sums(viol, tol), excess_sums(vb, tol)
            kept = self._kept_plan(problem, u, continuation, ours, observed, young)
            if kept is not None and _ranks_better(kept[1], theirs):
                u_kept, _, v_kept = kept
                worst_kept = float(max(v.max(initial=0.0) for v in v_kept))
                if worst_kept <= tol:
                    return self._command(problem, result, u_kept, CommandStatus.SAFE_SUBOPTIMAL, R, cloud_size,
                                         "", worst_kept)
                reason = (f"kept the last recovery plan (violates by {worst_kept:.3f} m; the new solution by "
                          f"{worst:.3f} m is not clearly better; {result.status.value})")
                return self._recovery(problem, result, u_kept, R, cloud_size, reason, worst_kept, observed, young,
                                      theirs, brake, vb)
            if _ranks_better(ours, theirs):
                what = ("unseen space", "the safety distance", "a moving obstacle's predicted zone")
                k = next(i for i in range(3) if abs(ours[i] - theirs[i]) > 1e-9)
                reason = (f"inside {what[k]}: best solution violates by {viol[k].max():.3f} m, "
                          f"braking by {vb[k].max():.3f} m ({result.status.value})")
                return self._recovery(problem, result, u, R, cloud_size, reason, worst, observed, young, theirs,
                                      brake, vb)
            reason = f"solution unsafe by {worst:.3f} m ({result.status.value}); braking is no worse"
        else:
            reason = f"solver returned non-finite values ({result.status.value})"
        if brake is None:
            brake = self.fallback_inputs(problem.velocity_mps, problem.channels, fallback)
            vb = self._violations(problem, brake, observed, young)
        return self._command(problem, result, brake, CommandStatus.FALLBACK, R, cloud_size, reason,
                             float(max(v.max(initial=0.0) for v in vb)))

    def _recovery(self, problem: Problem, result: SolveResult, u: np.ndarray, R: np.ndarray, cloud_size: int,
                  reason: str, worst: float, observed, young, theirs: list[float], brake: np.ndarray,
                  vb: tuple) -> Command:
        """Send u as RECOVERY, unless the reversal dwell (decision.ReversalDwell) holds an
        axis: then u with that axis of its first input at 0, if that still ranks better
        than braking (violation sums ``theirs``), else the brake."""
        held = None if self._dwell is None else self._dwell.held(self._dwell_frame(u[0], R))
        if held is None or not held.any():
            return self._command(problem, result, u, CommandStatus.RECOVERY, R, cloud_size, reason, worst)
        u_h = u.copy()
        if self._model.inputs_are_vectors:
            w = R @ u_h[0]
            w[held] = 0.0
            u_h[0] = R.T @ w
        else:
            u_h[0, held] = 0.0
        lo, hi = problem.input_box()
        np.clip(u_h[0], lo, hi, out=u_h[0])
        v_h = self._violations(problem, u_h, observed, young)
        tol = self.config.solver.constraint_tolerance_m
        names = ("x", "y", "z") if self._model.inputs_are_vectors else ("v", "w", "third input")
        axes = ", ".join(names[i] for i in np.flatnonzero(held))
        if _ranks_better(excess_sums(v_h, tol), theirs):
            return self._command(problem, result, u_h, CommandStatus.RECOVERY, R, cloud_size,
                                 f"{reason}; a reversal on {axes} held (recovery_reversal_dwell_s)",
                                 float(max(v.max(initial=0.0) for v in v_h)))
        return self._command(problem, result, brake, CommandStatus.FALLBACK, R, cloud_size,
                             f"{reason}; a reversal on {axes} held, and holding is no better than braking",
                             float(max(v.max(initial=0.0) for v in vb)))

    def _dwell_frame(self, u0: np.ndarray, R: np.ndarray) -> np.ndarray:
        """A first input in the frame reversals are counted in: world-aligned for vector
        inputs (as the commands are logged and applied), the ground models' own (v, w)."""
        return R @ u0 if self._model.inputs_are_vectors else np.asarray(u0, dtype=float)

    def _kept_plan(self, problem: Problem, u: np.ndarray, continuation: np.ndarray | None, ours: list[float],
                   observed, young: "_YoungPoints | None") -> tuple[np.ndarray, list[float], tuple] | None:
        """The recovery hysteresis: (inputs, violation sums, violations) of the last step's
        RECOVERY plan shifted by one step, when the new solution u (violation sums
        ``ours``) would reverse a component of the command (decision.reverses) and is not
        clearly better than the plan (decision.clearly_better with
        safety.recovery_hysteresis_relative / _m); None otherwise or when the last step was
        not RECOVERY. Without it the least-violation solution of an infeasible problem
        jumps between minima from one step to the next (commands flipping between opposite
        corners of the box, which a lagged vehicle cannot follow: it stays where it is).
        A new solution that does not reverse the command is always taken: keeping a worse
        plan then buys no smoothness and costs clearance."""
        if continuation is None or self._last_status is not CommandStatus.RECOVERY:
            return None
        # The plan was sent in the last step's frame: turned into this one (a yawed body),
        # a corner of the box leaves it (|u| up to sqrt(2) on one axis). Sent as it is, that
        # was an out-of-box command (the 10^6 fuzzed calls, bench/fuzz.py).
        lo, hi = problem.input_box()
        continuation = np.clip(continuation, lo, hi)
        if not reverses(u[0], continuation[0]):
            return None
        safety = self.config.safety
        v_kept = self._violations(problem, continuation, observed, young)
        sums = excess_sums(v_kept, self.config.solver.constraint_tolerance_m)
        if clearly_better(ours, sums, safety.recovery_hysteresis_relative, safety.recovery_hysteresis_m):
            return None
        return continuation, sums, v_kept

    def _command(self, problem, result, u, status, R, cloud_size, reason, violation, tr=None) -> Command:
        self._last_status = status
        if self._dwell is not None:
            self._dwell.record(self._dwell_frame(u[0], R), status is CommandStatus.RECOVERY)
        if tr is None:
            tr = problem.trajectory(u)
        model = self._model
        # The next warm start is what was sent: after a fallback the (safe) braking
        # sequence, never the rejected answer, which would drag the next solve back into
        # the same unsafe basin.
        if model.inputs_are_vectors:
            self._warm_world = u @ R.T
            self._last_command_world = R @ u[0]
        else:
            self._warm_world = u.copy()
            self._last_command_world = u[0].copy()
            # Where the lagged channels will be one sample later (the yaw rate's estimate
            # when the next step gets none).
            self._channels_estimate = tr.states[1, 3:5].copy()
        local = model.velocity_command(u[0])
        return Command(
            velocity_mps=R @ local,
            velocity_local_mps=local,
            predicted_positions_m=tr.positions_m,
            predicted_velocities_mps=tr.velocities_mps,
            inputs_mps=u.copy(),
            status=status,
            solve=result,
            cloud_size=int(cloud_size),
            fallback_reason=reason,
            predicted_violation_m=violation,
            body_twist=model.body_twist(u[0]),
            predicted_headings_rad=tr.headings_rad,
            **self._extras,
        )
