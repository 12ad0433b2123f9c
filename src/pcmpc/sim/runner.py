"""Closed-loop simulation: world -> lidar -> backup controller -> plant.

The loop at every control period T_s (the model's sample time), at t_k = k T_s:

1. the plant's true state; the estimate = state + white noise + odometry drift
   (:mod:`.odometry`, seeded);
2. the latest delivered lidar scan (:mod:`.timing`: scans are taken every
   ``scan_period_s`` at the true pose, delivered ``scan_latency_s`` later, stamped with
   their measurement time; by default a fresh scan at every step, as before);
3. the waypoint source gives the set-point [p_d, v_d] (world frame);
4. the backup controller returns the velocity reference (world-aligned); it gets the scan
   (a body-frame LaserScan, or body-frame points for an off-centre sensor), the estimate,
   and — when it accepts them — the stamps ``stamp_s`` (scan time), ``odometry_stamp_s``
   (estimate time) and ``now_s`` (command time), all on the simulation clock;
5. the plant holds that reference for T_s.

What the plant gets depends on what it takes (``plant.command_kind``,
:func:`pcmpc.sim.plants.command_kind`): a velocity plant the world-aligned velocity
reference (as always); a twist plant (``diff_drive``, ``ackermann``) the body command
``(v, w) = Command.body_twist[[0, 5]]`` — except from a holonomic controller
(``config.model.kind`` ``omni``, or a configuration without ``model.kind``), whose body
velocity goes through :class:`~pcmpc.sim.converters.HeadingConverter` first ("today's
pcmpc on a Jackal"). The controller may also be a baseline
(:class:`~pcmpc.sim.baselines.LocalPlanner`: DWA, the collision-monitor filter), which
gets the same estimate, the sensor-frame scan with the mount pose and the same waypoint,
and answers with a body twist; baselines drive twist plants only.

A collision is a true contact of the vehicle body with the static geometry or a moving
obstacle, checked after every step from the world itself, never from the lidar. The body
is a disc of ``body_radius_m`` in the plane, at the vehicle's altitude, or the convex
footprint polygon ``RunConfig.footprint_m`` oriented with the plant's yaw
(:class:`~pcmpc.sim.body.VehicleBody`). A start pose in contact with an obstacle (moving
ones at t = 0) is refused with ``ValueError``.

Truth per step (the RunLog): clearances to the static geometry and to each moving
obstacle, contact, and the unseen-space check (:mod:`.coverage`): how many predicted
positions of the command lie outside the space the sensor truly observed in the last
``coverage_memory_s`` seconds plus the vehicle's own disc.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from .._checks import finite_float, positive_float, vector
from ..controller import BackupController, Waypoint
from ..timing import rotation2
from .baselines.base import LocalPlanner
from .body import VehicleBody
from .coverage import CoverageMemory
from .drive import make_driver
from .lidar import Lidar
from .odometry import OdometryModel
from .plants import Plant, command_kind
from .timing import ScanSchedule, SensorPipeline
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


_CHECK_FRAMES = ("estimate", "physical")
_GOAL_REGIONS = ("disc", "line")


def _reached_test(cfg: "RunConfig", start: np.ndarray, goal: np.ndarray) -> Callable[[np.ndarray], bool]:
    """pos (3,) -> reached, for cfg.goal_region (see RunConfig)."""
    if cfg.goal_region == "disc":
        return lambda pos: bool(np.linalg.norm(pos - goal) <= cfg.goal_tolerance_m)
    d = np.asarray(goal[:2], dtype=float) - start[:2]
    length = float(np.hypot(d[0], d[1]))
    if length == 0.0:
        raise ValueError("run.goal_region 'line' needs a goal away from the start")
    axis = d / length
    target = length - cfg.goal_tolerance_m
    return lambda pos: bool(float(np.dot(pos[:2] - start[:2], axis)) >= target)


class Termination(str, enum.Enum):
    """Why a run ended."""

    REACHED = "reached"  # within goal_tolerance_m of the final waypoint (or past the line: RunConfig.goal_region)
    COLLISION = "collision"  # the body touched the world
    STUCK = "stuck"  # no progress for stuck_window_s (a local minimum, or an impassable obstacle)
    TIMEOUT = "timeout"  # duration_s elapsed


@dataclass(frozen=True)
class RunConfig:
    """Closed-loop settings. Units in names; validated on construction.

    duration_s: simulated time limit. goal_tolerance_m: 3D distance to the final waypoint
    that counts as reached. body_radius_m: the vehicle's collision disc. stuck_window_s /
    stuck_distance_m: STUCK when the vehicle moved less than this in the last window (0
    disables). position_noise_std_m / velocity_noise_std_mps / yaw_noise_std_rad: white
    estimate noise; odometry_position_random_walk_m_per_sqrt_s /
    odometry_yaw_random_walk_rad_per_sqrt_s: odometry drift (:mod:`.odometry`). seed: for
    the estimate noise and drift (the lidar and plant have their own generators).
    stop_on_collision: end the run at the first contact. stop_at_goal: end the run when
    within goal_tolerance_m of the final waypoint (False: hold the set-point until
    duration_s, e.g. while walkers come at the vehicle).

    Timing (:mod:`.timing`): scan_period_s (None: the control period), scan_latency_s
    (>= 0), scan_phase_s (time of a scan; None: -scan_latency_s).
    coverage_memory_s (>= 0): how long a scan counts as observed space in the unseen-space
    check. unseen_check_frame: how the command's predicted positions (local frame) are
    placed in the world for that check: "estimate" (by the estimated pose, what the
    controller believes) or "physical" (from the true position, turned by the estimated
    yaw: where the vehicle goes if it follows the prediction; no spurious entries from
    estimate noise). stamped: pass the stamps to ``controller.step`` (None: when its
    signature accepts ``stamp_s``, ``odometry_stamp_s`` and ``now_s``).
    stamp_on_arrival: pass the scan's arrival time (its measurement time plus
    scan_latency_s) as ``stamp_s`` instead of its measurement time, as a driver that stamps
    on receipt would: the controller then takes a late scan as current (no latency
    compensation). Default False; for benchmarks of what the compensation buys.
    footprint_m: None (the body is the disc of body_radius_m) or a convex polygon (V, 2),
    body frame, m, checked for collisions instead of the disc, oriented with the plant's
    yaw (:class:`~pcmpc.sim.body.VehicleBody`; e.g. the Jackal's
    :data:`~pcmpc.sim.body.JACKAL_FOOTPRINT_M`). body_radius_m then only sizes the
    vehicle's own disc in the unseen-space check (at least the footprint's outer radius).
    goal_region: what counts as reached: "disc" (within goal_tolerance_m of the final
    waypoint, as always) or "line" (the far end: the progress along the horizontal
    start -> goal direction is at least |goal - start| - goal_tolerance_m, wherever across
    it; for commands that do not aim at the goal, e.g. a teleop's straight command).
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
    yaw_noise_std_rad: float = 0.0
    odometry_position_random_walk_m_per_sqrt_s: float = 0.0
    odometry_yaw_random_walk_rad_per_sqrt_s: float = 0.0
    scan_period_s: float | None = None
    scan_latency_s: float = 0.0
    scan_phase_s: float | None = None
    coverage_memory_s: float = 0.0
    unseen_check_frame: str = "estimate"
    stamped: bool | None = None
    stop_at_goal: bool = True
    stamp_on_arrival: bool = False
    footprint_m: Any = None
    goal_region: str = "disc"

    def __post_init__(self) -> None:
        for name in ("duration_s", "goal_tolerance_m", "body_radius_m"):
            object.__setattr__(self, name, positive_float(f"run.{name}", getattr(self, name)))
        for name in (
            "stuck_window_s", "stuck_distance_m", "position_noise_std_m", "velocity_noise_std_mps",
            "yaw_noise_std_rad", "odometry_position_random_walk_m_per_sqrt_s",
            "odometry_yaw_random_walk_rad_per_sqrt_s", "scan_latency_s", "coverage_memory_s",
        ):
            object.__setattr__(self, name, positive_float(f"run.{name}", getattr(self, name), allow_zero=True))
        if self.scan_period_s is not None:
            object.__setattr__(self, "scan_period_s", positive_float("run.scan_period_s", self.scan_period_s))
        if self.scan_phase_s is not None:
            object.__setattr__(self, "scan_phase_s", finite_float("run.scan_phase_s", self.scan_phase_s))
        if self.unseen_check_frame not in _CHECK_FRAMES:
            raise ValueError(f"run.unseen_check_frame must be one of {_CHECK_FRAMES}, got {self.unseen_check_frame!r}")
        if self.stamped is not None and not isinstance(self.stamped, (bool, np.bool_)):
            raise ValueError(f"run.stamped must be true, false or None, got {self.stamped!r}")
        if self.footprint_m is not None:
            object.__setattr__(self, "footprint_m", VehicleBody(footprint_m=self.footprint_m).footprint_m)
        if self.goal_region not in _GOAL_REGIONS:
            raise ValueError(f"run.goal_region must be one of {_GOAL_REGIONS}, got {self.goal_region!r}")

    @property
    def body(self) -> VehicleBody:
        """The collision shape: the footprint polygon, or the disc of body_radius_m."""
        return VehicleBody(radius_m=self.body_radius_m, footprint_m=self.footprint_m)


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
    min_lidar_distance_m (K,) smallest valid range of the scan used (inf if none);
    min_true_distance_m (K,) distance from the vehicle centre to the *static* world,
    horizontal (as before moving obstacles existed);
    solve_time_s (K,); inner_iterations (K,); status (K,) CommandStatus values;
    clouds_world: K arrays (P_k, 2) of the used scan's points in the world frame (placed
    by the true pose at the scan time).
    final_position_m (3,): state after the last action. termination: Termination.

    Truth and timing (all metres / seconds):
    static_clearance_m (K,): min_true_distance_m - body_radius_m, the gap between the
      body disc and the static geometry (< 0: contact; >= -body_radius_m because the
      distance is 0 inside an obstacle);
    moving_clearance_m (K, M): the same per moving obstacle (centre distance minus body
      radius; inf while an obstacle is not in the world), M = len(moving_names);
    contact (K,) bool: any clearance < 0 at step k;
    unseen_entries (K,) int: predicted positions of the command (of N + 1) outside the
      truly observed space (module docstring; RunConfig.unseen_check_frame);
    scan_stamp_s (K,): measurement time of the scan used; estimate_position_m (K, 3),
      estimate_yaw_rad (K,): what the controller was given.
    final_true_distance_m: the same distance as min_true_distance_m for the final state
      (after the last action; the colliding state of a run that ended in COLLISION);
      NaN when not recorded (a log built by hand). final_moving_clearance_m (M,): the
      moving clearances of that state. :meth:`true_distances_m` joins rows and final state.

    Wheeled plants, footprints and baselines:
    plant_command (K, C): what the plant was given each step — the velocity reference
      (C = 3, world-aligned, = command_mps) or the body command (v_mps, w_radps) (C = 2)
      of a twist plant;
    footprint_m (V, 2): the footprint polygon checked for collisions (body frame; (0, 2)
      for the disc); with a footprint, static_clearance_m / moving_clearance_m are the
      footprint's clearances (:class:`~pcmpc.sim.body.VehicleBody`), and
      final_static_clearance_m that of the final state (NaN when not recorded);
    controller: "pcmpc", or the baseline's name.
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
    static_clearance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    moving_clearance_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    moving_names: tuple[str, ...] = ()
    contact: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    unseen_entries: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    scan_stamp_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimate_position_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    estimate_yaw_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    final_true_distance_m: float = math.nan
    final_moving_clearance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    plant_command: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    footprint_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    final_static_clearance_m: float = math.nan
    controller: str = "pcmpc"

    @property
    def has_footprint(self) -> bool:
        return bool(np.asarray(self.footprint_m).size)

    def static_clearances_m(self) -> np.ndarray:
        """Static clearance of every visited state, the final one included (K + 1,)
        (K when it was not recorded): the footprint's or centre distance minus radius."""
        if self.has_footprint:
            c = np.asarray(self.static_clearance_m, dtype=float)
            return c if math.isnan(self.final_static_clearance_m) else np.append(c, self.final_static_clearance_m)
        return self.true_distances_m() - self.body_radius_m

    @property
    def steps(self) -> int:
        return int(self.time_s.shape[0])

    def trajectory_m(self) -> np.ndarray:
        """All visited positions including the final one, shape (K + 1, 3)."""
        return np.vstack([self.position_m, self.final_position_m[None]])

    def true_distances_m(self) -> np.ndarray:
        """Distance to the static world of every visited state, the final one included
        (K + 1,) (K, as min_true_distance_m, when the final one was not recorded)."""
        if math.isnan(self.final_true_distance_m):
            return np.asarray(self.min_true_distance_m, dtype=float)
        return np.append(self.min_true_distance_m, self.final_true_distance_m)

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


def _moving_gap(world: World, p: np.ndarray, time_s: float) -> np.ndarray:
    """Centre distance (M,) from p to each moving obstacle at time_s (inf when absent)."""
    if not world.has_moving:
        return np.zeros(0)
    return world.moving.distances(p[None, :2], time_s, height_m=p[2])[0]


def _body_truth(world: World, body: VehicleBody, p: np.ndarray, yaw: float, time_s: float):
    """(centre distance to the static world, static clearance, moving clearances (M,),
    moving centre distances (M,)) of the body at (p, yaw). The disc keeps the old
    arithmetic (clearance = centre distance - radius; contact decided on the centre
    distances); a footprint has no centre distances to moving obstacles (empty)."""
    d = float(world.static_distance(p[None, :2], height_m=p[2])[0])
    if body.is_disc:
        mg = _moving_gap(world, p, time_s)
        return d, d - body.radius_m, mg - body.radius_m, mg
    static, moving = body.clearances(world, p, yaw, time_s if world.has_moving else None)
    return d, static, moving, np.zeros(0)


def run_closed_loop(
    world: World,
    controller: BackupController | LocalPlanner,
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

    controller: a BackupController, or a baseline LocalPlanner (twist plants only).
    waypoints: a WaypointSource, or a Waypoint / (3,) / (6,) for a fixed set-point.
    start_m: start position (3,), world frame, at rest. on_step(k, total): progress hook.
    Raises ValueError if the start is in contact with an obstacle, if
    ``config.stamped`` is True for a controller whose ``step`` takes no stamps, or for a
    baseline on a velocity plant.
    """
    cfg = config or RunConfig()
    if not callable(waypoints):
        waypoints = FixedWaypoint(Waypoint.coerce(waypoints))
    start = vector("start_m", start_m, 3)
    body = cfg.body
    twist = command_kind(plant) == "twist"
    if body.is_disc:
        clearance = float(world.static_distance(start[None, :2], height_m=start[2])[0])
        moving0 = _moving_gap(world, start, 0.0)
        if moving0.size and moving0.min() < clearance:
            clearance = float(moving0.min())
        if clearance < cfg.body_radius_m:
            raise ValueError(
                f"start position {start.tolist()} is in contact with an obstacle of {world.source or 'the world'}: "
                f"clearance {clearance:.3f} m < body radius {cfg.body_radius_m} m"
            )
    else:
        _, c0, m0, _ = _body_truth(world, body, start, start_yaw_rad, 0.0)
        c0 = min(c0, float(m0.min())) if m0.size else c0
        if c0 < 0:
            raise ValueError(f"start pose {start.tolist()}, yaw {start_yaw_rad:.3f} rad: the footprint touches an obstacle "
                             f"of {world.source or 'the world'} (clearance {c0:.3f} m)")
    drive = make_driver(controller, lidar, twist, cfg)
    rng = np.random.default_rng(cfg.seed)
    odometry = OdometryModel(cfg, rng)
    ts = drive.sample_time_s
    total = int(math.ceil(cfg.duration_s / ts - 1e-9))
    drive.reset()
    state = plant.reset(start, np.zeros(3), start_yaw_rad)
    goal = waypoints.final.position_m
    reached = _reached_test(cfg, start, np.asarray(goal, dtype=float))
    latency = cfg.scan_latency_s
    schedule = ScanSchedule(
        cfg.scan_period_s if cfg.scan_period_s is not None else ts,
        latency,
        -latency if cfg.scan_phase_s is None else cfg.scan_phase_s,
    )
    sensors = SensorPipeline(world, lidar, schedule)
    coverage = CoverageMemory(cfg.coverage_memory_s)
    body_r = cfg.body_radius_m
    own_r = body_r if body.is_disc else max(body_r, body.outer_radius_m)
    rows: dict[str, list] = {k: [] for k in (
        "t", "p", "v", "yaw", "cmd", "pred", "n", "dl", "dt", "ts", "it", "st", "cloud",
        "sc", "mc", "unseen", "stamp", "pe", "ye", "ref")}
    termination = Termination.TIMEOUT
    # Truth of the state after the last action (the colliding one when the run ends in
    # contact); the per-step rows only hold states before an action.
    final_gap, final_sc, final_mc, _ = _body_truth(world, body, start, start_yaw_rad, 0.0)
    window = int(round(cfg.stuck_window_s / ts)) if cfg.stuck_window_s > 0 else 0
    for k in range(total):
        t = state.time_s
        p, v, yaw = state.position_m, state.velocity_mps, state.yaw_rad
        p_est, v_est, yaw_est = odometry.estimate(p, v, yaw)
        sensors.take_due(t, p, yaw)
        for taken in sensors.deliver(t):
            coverage.add(taken.observed)
        used = sensors.latest
        scan = used.scan
        wp = waypoints(t, p_est)
        act = drive.act(t, used, wp, p_est, v_est, yaw_est, state.yaw_rate_radps)
        R2 = rotation2(yaw_est)
        pred_world = act.predicted_local.copy()
        pred_world[:, :2] = pred_world[:, :2] @ R2.T + p_est[:2]
        pred_world[:, 2] += p_est[2]
        if cfg.unseen_check_frame == "estimate":
            check_xy = pred_world[:, :2]
        else:
            check_xy = act.predicted_local[:, :2] @ R2.T + p[:2]
        own_disc = np.array([[p[0], p[1], own_r]])
        unseen = int(np.count_nonzero(~coverage.observed(check_xy, t, own_disc)))
        ranges = scan.ranges_m[scan.valid_mask()]
        gap_now, sc_now, mc_now, _ = _body_truth(world, body, p, yaw, t)
        rows["t"].append(t)
        rows["p"].append(p)
        rows["v"].append(v)
        rows["yaw"].append(yaw)
        rows["cmd"].append(act.command_mps)
        rows["pred"].append(pred_world)
        rows["n"].append(act.cloud_size)
        rows["dl"].append(float(ranges.min()) if ranges.size else math.inf)
        rows["dt"].append(gap_now)
        rows["sc"].append(sc_now)
        rows["ts"].append(act.solve_time_s)
        rows["it"].append(act.iterations)
        rows["st"].append(act.status)
        rows["cloud"].append(used.points_world_m())
        rows["mc"].append(mc_now)
        rows["unseen"].append(unseen)
        rows["stamp"].append(used.time_s)
        rows["pe"].append(p_est)
        rows["ye"].append(yaw_est)
        rows["ref"].append(np.array(act.reference, dtype=float))
        sensors.take_within(t, ts, plant, act.reference)
        state = plant.step(act.reference, ts)
        odometry.advance(ts)
        if on_step is not None:
            on_step(k + 1, total)
        pos = state.position_m
        final_gap, final_sc, final_mc, mg = _body_truth(world, body, pos, state.yaw_rad, state.time_s)
        if body.is_disc:
            gap = final_gap
            if mg.size:
                gap = min(gap, float(mg.min()))
            touching = gap < body_r
        else:
            touching = final_sc < 0 or bool(final_mc.size and final_mc.min() < 0)
        if touching:
            termination = Termination.COLLISION
            if cfg.stop_on_collision:
                break
        if cfg.stop_at_goal and reached(pos):
            termination = Termination.REACHED if termination is not Termination.COLLISION else termination
            break
        if window and k + 1 >= window:
            past = rows["p"][k + 1 - window]
            if np.linalg.norm(pos - past) < cfg.stuck_distance_m:
                termination = Termination.STUCK if termination is not Termination.COLLISION else termination
                break
    return _log(rows, world, body, cfg, drive, plant, state, termination, goal, start, ts, name,
                final_gap, final_sc, final_mc)


def _log(rows, world, body, cfg, drive, plant, state, termination, goal, start, ts, name,
         final_gap, final_sc, final_mc) -> RunLog:
    """The RunLog of a finished loop (rows: one list per field, see run_closed_loop)."""
    dt = np.array(rows["dt"])
    n_moving = len(world.moving)
    body_r = cfg.body_radius_m
    moving_clear = np.array(rows["mc"], dtype=float).reshape(len(rows["mc"]), n_moving)
    static_clear = dt - body_r if body.is_disc else np.array(rows["sc"], dtype=float)
    contact = static_clear < 0
    if n_moving:
        contact = contact | (moving_clear.min(axis=1) < 0)
    ref = np.array(rows["ref"], dtype=float)
    return RunLog(
        time_s=np.array(rows["t"]),
        position_m=np.array(rows["p"]).reshape(-1, 3),
        velocity_mps=np.array(rows["v"]).reshape(-1, 3),
        yaw_rad=np.array(rows["yaw"]),
        command_mps=np.array(rows["cmd"]).reshape(-1, 3),
        predicted_positions_m=np.array(rows["pred"]),
        cloud_size=np.array(rows["n"], dtype=int),
        min_lidar_distance_m=np.array(rows["dl"]),
        min_true_distance_m=dt,
        solve_time_s=np.array(rows["ts"]),
        inner_iterations=np.array(rows["it"], dtype=int),
        status=tuple(rows["st"]),
        clouds_world=tuple(rows["cloud"]),
        final_position_m=np.array(state.position_m),
        termination=termination,
        goal_m=np.array(goal),
        start_m=start,
        safety_distance_m=drive.safety_distance_m,
        body_radius_m=body_r,
        sample_time_s=ts,
        world=world,
        plant=plant.name,
        name=name,
        static_clearance_m=static_clear,
        moving_clearance_m=moving_clear,
        moving_names=world.moving.names,
        contact=np.asarray(contact, dtype=bool),
        unseen_entries=np.array(rows["unseen"], dtype=int),
        scan_stamp_s=np.array(rows["stamp"]),
        estimate_position_m=np.array(rows["pe"]).reshape(-1, 3),
        estimate_yaw_rad=np.array(rows["ye"]),
        final_true_distance_m=final_gap,
        final_moving_clearance_m=np.asarray(final_mc, dtype=float),
        plant_command=ref.reshape(len(rows["ref"]), -1) if len(rows["ref"]) else np.zeros((0, 3)),
        footprint_m=np.zeros((0, 2)) if body.is_disc else np.array(body.footprint_m),
        final_static_clearance_m=math.nan if body.is_disc else float(final_sc),
        controller=drive.name,
    )
