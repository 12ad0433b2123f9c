"""Moving obstacles: a disc or an oriented box that follows a trajectory in the plane.

Model
-----
A :class:`MovingObstacle` is a rigid shape (:class:`Disc` or :class:`Box`, world frame,
metres) whose centre and heading follow a trajectory in time (seconds on the simulation
clock):

* :class:`ConstantVelocity`: ``p(t) = start + velocity * (t - start_time_s)`` for every
  ``t`` (before ``start_time_s`` too), constant heading;
* :class:`WaypointPath`: waypoints ``(time, position, [yaw])`` with strictly increasing
  times, piecewise linear in position and in heading (the shorter way round), like a
  Gazebo ``<actor><script><trajectory>``. With ``loop`` the path repeats with period
  ``times[-1] - times[0]`` (it jumps back to the first waypoint, as Gazebo does; repeat
  the first waypoint at the end for a closed path). Outside ``[times[0], times[-1]]``
  (before the start, or after the end without ``loop``) the obstacle either holds the
  nearest end pose (``outside="hold"``) or is not in the world (``outside="absent"``,
  e.g. a recorded pedestrian before their track starts and after it ends).

A box's heading is the trajectory's yaw; a disc ignores it. Each obstacle has a z-extent
(default (-inf, inf): a column seen at every height, so that a walker is an obstacle for a
vehicle at any altitude). Obstacles move *through* static geometry and each other: the
trajectories are data, not a simulation of people.

:class:`MovingObstacles` packs a tuple of them into flat arrays once, so that the pose of
every obstacle at a time is one compiled call (:func:`_poses_at`), and the geometric
queries use the exact analytic kernels of :mod:`.raycast` (discs: ``ray_circles`` /
``distance_circles``; boxes: ``ray_boxes`` / ``distance_boxes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence, Union

import numba
import numpy as np

from .raycast import distance_boxes, distance_circles, ray_boxes, ray_circles

__all__ = [
    "Disc",
    "Box",
    "ConstantVelocity",
    "WaypointPath",
    "MovingObstacle",
    "MovingObstacles",
]

_INF = math.inf
_KIND_DISC = 0
_KIND_BOX = 1
_TRAJ_CONSTANT = 0
_TRAJ_PATH = 1


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _xy(name: str, value: Any) -> tuple[float, float]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (x, y), got {value!r}") from None
    if a.shape != (2,) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be 2 finite numbers (x, y), got {value!r}")
    return (float(a[0]), float(a[1]))


@dataclass(frozen=True)
class Disc:
    """A disc of ``radius_m`` (> 0) about the trajectory point."""

    radius_m: float

    def __post_init__(self) -> None:
        r = _finite("Disc.radius_m", self.radius_m)
        if r <= 0:
            raise ValueError(f"Disc.radius_m must be > 0, got {self.radius_m!r}")
        object.__setattr__(self, "radius_m", r)


@dataclass(frozen=True)
class Box:
    """A rectangle of side lengths ``size_m`` = (along its x, along its y), both > 0,
    centred on the trajectory point and turned by the trajectory's yaw."""

    size_m: tuple[float, float]

    def __post_init__(self) -> None:
        s = _xy("Box.size_m", self.size_m)
        if s[0] <= 0 or s[1] <= 0:
            raise ValueError(f"Box.size_m must be 2 positive numbers, got {self.size_m!r}")
        object.__setattr__(self, "size_m", s)


Shape = Union[Disc, Box]


@dataclass(frozen=True)
class ConstantVelocity:
    """``p(t) = start_m + velocity_mps * (t - start_time_s)``, heading ``yaw_rad`` (world frame)."""

    start_m: tuple[float, float]
    velocity_mps: tuple[float, float]
    start_time_s: float = 0.0
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_m", _xy("ConstantVelocity.start_m", self.start_m))
        object.__setattr__(self, "velocity_mps", _xy("ConstantVelocity.velocity_mps", self.velocity_mps))
        object.__setattr__(self, "start_time_s", _finite("ConstantVelocity.start_time_s", self.start_time_s))
        object.__setattr__(self, "yaw_rad", _finite("ConstantVelocity.yaw_rad", self.yaw_rad))

    def pose_at(self, time_s: float) -> tuple[float, float, float, bool]:
        """(x, y, yaw, present) at ``time_s`` (always present)."""
        dt = float(time_s) - self.start_time_s
        return (self.start_m[0] + self.velocity_mps[0] * dt, self.start_m[1] + self.velocity_mps[1] * dt,
                self.yaw_rad, True)


_OUTSIDE = ("hold", "absent")


@dataclass(frozen=True, eq=False)
class WaypointPath:
    """Piecewise linear path through waypoints (module docstring).

    times_s: (W,) strictly increasing, W >= 1. positions_m: (W, 2). yaws_rad: (W,) or
    None (then 0 throughout). loop: repeat with period ``times_s[-1] - times_s[0]`` (needs
    W >= 2). outside: "hold" or "absent" outside the time span (with ``loop``: before
    ``times_s[0]`` only)."""

    times_s: np.ndarray
    positions_m: np.ndarray
    yaws_rad: np.ndarray | None = None
    loop: bool = False
    outside: str = "hold"

    def __post_init__(self) -> None:
        t = np.array(self.times_s, dtype=float).reshape(-1)
        p = np.array(self.positions_m, dtype=float)
        if t.size < 1:
            raise ValueError("WaypointPath.times_s must hold at least one time")
        if not np.isfinite(t).all():
            raise ValueError("WaypointPath.times_s must be finite")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise ValueError(
                f"WaypointPath.times_s must be strictly increasing, got {t[k]!r} then {t[k + 1]!r} (waypoint {k + 1})"
            )
        if p.shape != (t.size, 2) or not np.isfinite(p).all():
            raise ValueError(f"WaypointPath.positions_m must be ({t.size}, 2) finite, got shape {p.shape}")
        if self.yaws_rad is None:
            y = np.zeros(t.size)
        else:
            y = np.array(self.yaws_rad, dtype=float).reshape(-1)
            if y.shape != t.shape or not np.isfinite(y).all():
                raise ValueError(f"WaypointPath.yaws_rad must be ({t.size},) finite, got shape {y.shape}")
        if not isinstance(self.loop, (bool, np.bool_)):
            raise ValueError(f"WaypointPath.loop must be a bool, got {self.loop!r}")
        if self.loop and t.size < 2:
            raise ValueError("WaypointPath.loop needs at least 2 waypoints")
        if self.outside not in _OUTSIDE:
            raise ValueError(f"WaypointPath.outside must be one of {_OUTSIDE}, got {self.outside!r}")
        for name, a in (("times_s", t), ("positions_m", p), ("yaws_rad", y)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "loop", bool(self.loop))

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    def pose_at(self, time_s: float) -> tuple[float, float, float, bool]:
        """(x, y, yaw, present) at ``time_s`` (reference implementation of the kernel)."""
        out = np.zeros((1, 3))
        act = np.zeros(1, dtype=np.bool_)
        _path_pose(float(time_s), self.times_s, self.positions_m, self.yaws_rad, self.loop,
                   self.outside == "absent", out, act, 0)
        return (float(out[0, 0]), float(out[0, 1]), float(out[0, 2]), bool(act[0]))


Trajectory = Union[ConstantVelocity, WaypointPath]


def _z_range(value: Any, what: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be (z_min, z_max), got {value!r}") from None
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        raise ValueError(f"{what} must be (z_min, z_max) with z_min <= z_max, got {value!r}")
    return (lo, hi)


@dataclass(frozen=True)
class MovingObstacle:
    """A shape on a trajectory. z_range_m: closed height extent in which it is seen."""

    shape: Shape
    trajectory: Trajectory
    z_range_m: tuple[float, float] = (-_INF, _INF)
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.shape, (Disc, Box)):
            raise ValueError(f"MovingObstacle.shape must be a Disc or a Box, got {type(self.shape).__name__}")
        if not isinstance(self.trajectory, (ConstantVelocity, WaypointPath)):
            raise ValueError(
                "MovingObstacle.trajectory must be a ConstantVelocity or a WaypointPath, "
                f"got {type(self.trajectory).__name__}"
            )
        object.__setattr__(self, "z_range_m", _z_range(self.z_range_m, "MovingObstacle.z_range_m"))
        object.__setattr__(self, "name", str(self.name))

    def pose_at(self, time_s: float) -> tuple[float, float, float, bool]:
        """(x, y, yaw, present) at ``time_s`` (seconds)."""
        return self.trajectory.pose_at(time_s)


# ---------------------------------------------------------------------------------------
# Compiled pose evaluation
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _wrap(a):
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@numba.njit(cache=True)
def _path_pose(t, times, pos, yaws, loop, absent_outside, out, active, k):
    """Pose of one waypoint path at ``t`` into out[k], active[k]."""
    w = times.size
    t0 = times[0]
    t1 = times[w - 1]
    present = True
    if t < t0:
        present = not absent_outside
        t = t0
    elif t > t1:
        if loop:
            t = t0 + (t - t0) % (t1 - t0)
        else:
            present = not absent_outside
            t = t1
    active[k] = present
    if w == 1 or t <= t0:
        out[k, 0] = pos[0, 0]
        out[k, 1] = pos[0, 1]
        out[k, 2] = yaws[0]
        return
    # Binary search for the segment [times[j], times[j + 1]] holding t.
    lo = 0
    hi = w - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid
        else:
            hi = mid
    s = (t - times[lo]) / (times[hi] - times[lo])
    if s > 1.0:
        s = 1.0
    out[k, 0] = pos[lo, 0] + s * (pos[hi, 0] - pos[lo, 0])
    out[k, 1] = pos[lo, 1] + s * (pos[hi, 1] - pos[lo, 1])
    out[k, 2] = yaws[lo] + s * _wrap(yaws[hi] - yaws[lo])


@numba.njit(cache=True)
def _poses_at(t, traj, cv, offsets, times, pos, yaws, loop, absent, out, active):
    for k in range(traj.size):
        if traj[k] == 0:
            dt = t - cv[k, 4]
            out[k, 0] = cv[k, 0] + cv[k, 2] * dt
            out[k, 1] = cv[k, 1] + cv[k, 3] * dt
            out[k, 2] = cv[k, 5]
            active[k] = True
        else:
            a = offsets[k]
            b = offsets[k + 1]
            _path_pose(t, times[a:b], pos[a:b], yaws[a:b], loop[k], absent[k], out, active, k)


@numba.njit(cache=True)
def _distance_each(px, py, kind, dims, poses, active, out):
    """out[i, k]: distance from point i to obstacle k (0 inside, inf if inactive)."""
    for k in range(kind.size):
        for i in range(px.size):
            if not active[k]:
                out[i, k] = math.inf
                continue
            dx = px[i] - poses[k, 0]
            dy = py[i] - poses[k, 1]
            if kind[k] == 0:
                d = math.sqrt(dx * dx + dy * dy) - dims[k, 0]
            else:
                c = math.cos(poses[k, 2])
                s = math.sin(poses[k, 2])
                lx = abs(c * dx + s * dy) - dims[k, 0]
                ly = abs(-s * dx + c * dy) - dims[k, 1]
                gx = max(lx, 0.0)
                gy = max(ly, 0.0)
                d = math.sqrt(gx * gx + gy * gy)
            out[i, k] = max(d, 0.0)


def _as_obstacle(o: Any, i: int) -> MovingObstacle:
    if not isinstance(o, MovingObstacle):
        raise ValueError(f"moving obstacle [{i}] must be a MovingObstacle, got {type(o).__name__}")
    return o


@dataclass(frozen=True, eq=False)
class MovingObstacles:
    """An immutable, packed set of :class:`MovingObstacle` (see module docstring).

    Queries take the time ``time_s`` (seconds) and the sensor/vehicle height ``height_m``
    (None: every obstacle regardless of its z-extent)."""

    obstacles: tuple[MovingObstacle, ...] = ()
    _kind: np.ndarray = field(init=False, repr=False)
    _dims: np.ndarray = field(init=False, repr=False)
    _z: np.ndarray = field(init=False, repr=False)
    _traj: np.ndarray = field(init=False, repr=False)
    _cv: np.ndarray = field(init=False, repr=False)
    _offsets: np.ndarray = field(init=False, repr=False)
    _times: np.ndarray = field(init=False, repr=False)
    _pos: np.ndarray = field(init=False, repr=False)
    _yaws: np.ndarray = field(init=False, repr=False)
    _loop: np.ndarray = field(init=False, repr=False)
    _absent: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        obs = tuple(_as_obstacle(o, i) for i, o in enumerate(self.obstacles))
        object.__setattr__(self, "obstacles", obs)
        m = len(obs)
        kind = np.zeros(m, dtype=np.int64)
        dims = np.zeros((m, 2))
        z = np.zeros((m, 2))
        traj = np.zeros(m, dtype=np.int64)
        cv = np.zeros((m, 6))
        loop = np.zeros(m, dtype=np.bool_)
        absent = np.zeros(m, dtype=np.bool_)
        offsets = [0]
        times, pos, yaws = [np.zeros(0)], [np.zeros((0, 2))], [np.zeros(0)]
        for k, o in enumerate(obs):
            if isinstance(o.shape, Disc):
                kind[k] = _KIND_DISC
                dims[k] = (o.shape.radius_m, 0.0)
            else:
                kind[k] = _KIND_BOX
                dims[k] = (0.5 * o.shape.size_m[0], 0.5 * o.shape.size_m[1])
            z[k] = o.z_range_m
            tr = o.trajectory
            if isinstance(tr, ConstantVelocity):
                traj[k] = _TRAJ_CONSTANT
                cv[k] = (*tr.start_m, *tr.velocity_mps, tr.start_time_s, tr.yaw_rad)
                offsets.append(offsets[-1])
            else:
                traj[k] = _TRAJ_PATH
                loop[k] = tr.loop
                absent[k] = tr.outside == "absent"
                times.append(tr.times_s)
                pos.append(tr.positions_m)
                yaws.append(tr.yaws_rad)
                offsets.append(offsets[-1] + tr.times_s.size)
        for name, a in (
            ("_kind", kind), ("_dims", dims), ("_z", z), ("_traj", traj), ("_cv", cv), ("_loop", loop),
            ("_absent", absent), ("_offsets", np.array(offsets, dtype=np.int64)),
            ("_times", np.ascontiguousarray(np.concatenate(times))),
            ("_pos", np.ascontiguousarray(np.concatenate(pos))),
            ("_yaws", np.ascontiguousarray(np.concatenate(yaws))),
        ):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.obstacles)

    def union(self, other: "MovingObstacles") -> "MovingObstacles":
        return MovingObstacles(self.obstacles + other.obstacles)

    def poses_at(self, time_s: float, height_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(poses (M, 3) [x, y, yaw] world frame, present (M,) bool) at ``time_s``;
        ``present`` is False outside a path's span (``outside="absent"``) or when the
        obstacle's z-extent does not contain ``height_m``."""
        t = _finite("time_s", time_s)
        m = len(self)
        poses = np.zeros((m, 3))
        active = np.zeros(m, dtype=np.bool_)
        if m:
            _poses_at(t, self._traj, self._cv, self._offsets, self._times, self._pos, self._yaws,
                      self._loop, self._absent, poses, active)
            if height_m is not None:
                active &= (self._z[:, 0] <= height_m) & (height_m <= self._z[:, 1])
        return poses, active

    def _circles(self, poses: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.column_stack((poses[:, 0], poses[:, 1], self._dims[:, 0])))

    def _boxes(self, poses: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.column_stack((poses, self._dims)))

    def lower_distance(self, px: np.ndarray, py: np.ndarray, time_s: float, height_m: float | None,
                       out: np.ndarray) -> None:
        """Lower ``out`` (P,) in place to the distance to every present obstacle (trusted input)."""
        if not len(self):
            return
        poses, active = self.poses_at(time_s, height_m)
        discs = active & (self._kind == _KIND_DISC)
        boxes = active & (self._kind == _KIND_BOX)
        if discs.any():
            distance_circles(px, py, self._circles(poses), discs, out)
        if boxes.any():
            distance_boxes(px, py, self._boxes(poses), boxes, out)

    def lower_raycast(self, ox: float, oy: float, ux: np.ndarray, uy: np.ndarray, tmax: float, time_s: float,
                      height_m: float | None, out: np.ndarray) -> None:
        """Lower ``out`` (B,) in place to the ray hit of every present obstacle (trusted input)."""
        if not len(self):
            return
        poses, active = self.poses_at(time_s, height_m)
        discs = active & (self._kind == _KIND_DISC)
        boxes = active & (self._kind == _KIND_BOX)
        if discs.any():
            ray_circles(ox, oy, ux, uy, self._circles(poses), discs, tmax, out)
        if boxes.any():
            ray_boxes(ox, oy, ux, uy, self._boxes(poses), boxes, tmax, out)

    def distances(self, points_xy: np.ndarray, time_s: float, height_m: float | None = None) -> np.ndarray:
        """Distance (P, M), metres, from each point (P, 2) to each obstacle at ``time_s``;
        0 inside, inf for an obstacle that is not present."""
        pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        out = np.empty((pts.shape[0], len(self)))
        if len(self) and pts.shape[0]:
            poses, active = self.poses_at(time_s, height_m)
            _distance_each(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                           self._kind, self._dims, poses, active, out)
        return out


def as_moving_obstacles(value: Any) -> MovingObstacles:
    """A MovingObstacles from itself, None, or a sequence of MovingObstacle."""
    if isinstance(value, MovingObstacles):
        return value
    if value is None:
        return MovingObstacles()
    if isinstance(value, MovingObstacle):
        return MovingObstacles((value,))
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        return MovingObstacles(tuple(value))
    raise ValueError(f"moving obstacles must be a sequence of MovingObstacle, got {type(value).__name__}")
