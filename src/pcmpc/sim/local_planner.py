"""A sub-goal picker over the *sensed* local cloud: a high-level waypoint source that
helps the backup controller out of the local minima a pure local planner falls into.

Why: the backup controller pulls the vehicle straight to its set-point and keeps d_s from
every lidar point; with a set-point behind a concave cluster (BARN worlds, the paper's
scenario B) it stops in front of the cluster, safe and stuck. A higher layer must propose
an intermediate waypoint. This one plans over the current revolution of the lidar only —
no map, no accumulation of earlier scans, no global localisation beyond the goal's
direction — so it can sit in the same place as the paper's high-level planner. Its only
memory is a short list of *tabu* discs: places on its own route where the vehicle
stalled (step 5).

Algorithm, every ``replan_every`` control steps:

1. the current scan's points, in the world frame (vehicle pose from the runner);
2. a square window of ``window_m`` centred on the vehicle, cells of ``resolution_m``;
   a cell is *blocked* when its centre is closer than ``inflation_m`` to a point (exact
   point distances, k-d tree), free otherwise — unseen space (beyond range, behind an
   obstacle) counts as free, so the planner is optimistic and re-plans as it sees more;
3. a cost-to-go over the free cells (8-connected Dijkstra, compiled): seeded at the goal
   cell when the goal is inside the window, else at every free border cell with the
   straight-line distance from that cell to the goal; each step costs its length times
   ``1 + clearance_weight * max(0, 1 - (d - inflation_m) / clearance_band_m)`` (d the
   cell's distance to the nearest point), which keeps the route in the middle of gaps;
4. the route descends the cost-to-go from the vehicle's cell; the sub-goal is the route
   point ``lookahead_m`` along it (or the route's end), sent as the waypoint position,
   with ``cruise_speed_mps`` along the route as the waypoint velocity (0 at the goal);
5. when the vehicle moved less than ``stall_distance_m`` over ``stall_window_s`` (the
   backup controller refuses the route: a gap narrower than d_s, or a local minimum of
   its own), a disc of ``tabu_radius_m`` is put on the route ``tabu_ahead_m`` ahead of
   the vehicle and blocked in every later plan, and the planner re-plans at once.

When the vehicle's own cell is blocked (it is closer than ``inflation_m`` to a point,
e.g. in a passage narrower than the window can resolve) the route starts from the best
free cell within ``2 * inflation_m``. When no route exists the goal itself is sent.

The safety guarantee is untouched: this layer only moves the set-point; the backup
controller still enforces d_s on every point of every scan. ``inflation_m`` is
deliberately *smaller* than d_s (the grid is coarse; the NMPC is the judge of what
fits).

Wiring: the runner calls ``lidar.scan(...)`` then ``waypoints(t, p)`` in every step;
:class:`ScanRecorder` wraps the lidar and keeps the last scan and the pose it was taken
at, and :class:`GapSubgoalPlanner` reads it::

    rec = ScanRecorder(Lidar(cfg))
    planner = GapSubgoalPlanner(goal_m, rec, inflation_m=0.30)
    run_closed_loop(world, ctrl, plant, rec, planner, start_m, run)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from .._heap import heap_pop, heap_push
from ..cloud import LaserScan
from ..controller import Waypoint
from .lidar import Lidar

__all__ = ["ScanRecorder", "PlannerConfig", "GapSubgoalPlanner", "cost_to_go"]

_SQRT2 = math.sqrt(2.0)


class ScanRecorder:
    """A :class:`Lidar` stand-in that remembers its last scan and the pose of that scan.

    ``scan``, ``measure``, ``config`` and the frame helpers are forwarded, so the runner
    sees a lidar; the random stream of the wrapped lidar is consumed exactly as without the
    wrapper. "Last" is the last scan taken (with sensor latency, the controller may still
    be using an older one)."""

    def __init__(self, lidar: Lidar) -> None:
        if not isinstance(lidar, Lidar):
            raise ValueError(f"lidar must be a Lidar, got {type(lidar).__name__}")
        self._lidar = lidar
        self.last_scan: LaserScan | None = None
        self.last_position_m: np.ndarray | None = None
        self.last_yaw_rad: float = 0.0

    @property
    def config(self):
        return self._lidar.config

    def measure(self, world, position_m: Any, yaw_rad: float = 0.0, *, time_s: float | None = None):
        s, truth = self._lidar.measure(world, position_m, yaw_rad, time_s=time_s)
        self.last_scan = s
        self.last_position_m = np.array(position_m, dtype=float)
        self.last_yaw_rad = float(yaw_rad)
        return s, truth

    def scan(self, world, position_m: Any, yaw_rad: float = 0.0, *, time_s: float | None = None) -> LaserScan:
        return self.measure(world, position_m, yaw_rad, time_s=time_s)[0]

    def sensor_pose(self, position_m: Any, yaw_rad: float):
        return self._lidar.sensor_pose(position_m, yaw_rad)

    def body_points(self, scan: LaserScan) -> np.ndarray:
        return self._lidar.body_points(scan)

    def body_scan(self, scan: LaserScan) -> LaserScan:
        return self._lidar.body_scan(scan)

    def last_points_world(self) -> np.ndarray:
        """The last scan's valid returns in the world frame, (P, 2); empty before any scan."""
        if self.last_scan is None or self.last_position_m is None:
            return np.zeros((0, 2))
        pts = self._lidar.body_points(self.last_scan)
        c, s = math.cos(self.last_yaw_rad), math.sin(self.last_yaw_rad)
        rot = np.array([[c, -s], [s, c]])
        return pts @ rot.T + self.last_position_m[:2]


# ---------------------------------------------------------------------------------------
# Compiled Dijkstra over a grid (pcmpc._heap, lazy deletion)
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _dijkstra(blocked, step_weight, src_idx, src_cost, out):  # pragma: no cover - compiled
    h, w = blocked.shape
    n = h * w
    for i in range(n):
        out[i] = np.inf
    cap = 8 * n + src_idx.size + 1
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    size = 0
    for j in range(src_idx.size):
        s = src_idx[j]
        if src_cost[j] < out[s]:
            out[s] = src_cost[j]
            size = heap_push(keys, vals, size, src_cost[j], s)
    dr = (-1, -1, -1, 0, 0, 1, 1, 1)
    dc = (-1, 0, 1, -1, 1, -1, 0, 1)
    while size > 0:
        k, v, size = heap_pop(keys, vals, size)
        if k > out[v]:
            continue
        r = v // w
        c = v - r * w
        for m in range(8):
            nr = r + dr[m]
            nc = c + dc[m]
            if nr < 0 or nr >= h or nc < 0 or nc >= w:
                continue
            if blocked[nr, nc]:
                continue
            length = 1.0
            if dr[m] != 0 and dc[m] != 0:
                # No corner cutting between two blocked cells.
                if blocked[r, nc] or blocked[nr, c]:
                    continue
                length = 1.4142135623730951
            nk = k + length * 0.5 * (step_weight[r, c] + step_weight[nr, nc])
            ni = nr * w + nc
            if nk < out[ni]:
                out[ni] = nk
                if size >= cap:
                    continue  # cannot happen (each cell improves at most 8 times), kept safe
                size = heap_push(keys, vals, size, nk, ni)


def cost_to_go(
    blocked: np.ndarray, step_weight: np.ndarray, sources: np.ndarray, source_cost: np.ndarray
) -> np.ndarray:
    """Cost-to-go (H, W), in cells, over the free cells of ``blocked`` (H, W) bool, from the
    flat cell indices ``sources`` (with initial costs ``source_cost``, cells), 8-connected,
    each step costing its length (1 or sqrt 2) times the mean ``step_weight`` of its two
    cells; inf where unreachable. Blocked cells are never entered (a source may be one)."""
    blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
    weight = np.ascontiguousarray(step_weight, dtype=float)
    if weight.shape != blocked.shape:
        raise ValueError(f"step_weight must have shape {blocked.shape}, got {weight.shape}")
    src = np.ascontiguousarray(sources, dtype=np.int64).reshape(-1)
    cost = np.ascontiguousarray(source_cost, dtype=float).reshape(-1)
    if src.shape != cost.shape:
        raise ValueError("sources and source_cost must have the same length")
    out = np.empty(blocked.size)
    _dijkstra(blocked, weight, src, cost, out)
    return out.reshape(blocked.shape)


# ---------------------------------------------------------------------------------------
# The planner
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :class:`GapSubgoalPlanner` (metres, m/s). See the module docstring.

    inflation_m: cells closer than this to a point are blocked (keep it below d_s).
    window_m: side of the square window around the vehicle. resolution_m: cell size.
    lookahead_m: arc length along the route to the sub-goal. cruise_speed_mps: waypoint
    velocity along the route (0: a pure position set-point). clearance_weight /
    clearance_band_m: the extra step cost near obstacles. replan_every: control steps
    between re-plans (the sub-goal is held in between). goal_radius_m: within this of the
    goal the goal itself is sent. stall_window_s / stall_distance_m: the vehicle is
    *stalled* when it moved less than this over the last window (0 s disables); the
    planner then remembers a tabu disc of ``tabu_radius_m`` on its route ``tabu_ahead_m``
    ahead of the vehicle (where the backup controller refused to go: a gap narrower than
    d_s, a local minimum), blocked in every later plan; at most ``max_tabu`` are kept
    (oldest dropped). forward_only: for a base that cannot reverse (a car): the cells behind
    the vehicle (body x below minus one cell, heading of the last scan) are blocked, so the
    route leaves forward instead of through the unseen wedge behind a forward lidar, where
    the walls the car just passed count as free (default off).
    """

    inflation_m: float = 0.30
    window_m: float = 10.0
    resolution_m: float = 0.05
    lookahead_m: float = 1.5
    cruise_speed_mps: float = 0.0
    clearance_weight: float = 2.0
    clearance_band_m: float = 0.3
    replan_every: int = 1
    goal_radius_m: float = 1.0
    stall_window_s: float = 3.0
    stall_distance_m: float = 0.15
    tabu_radius_m: float = 0.3
    tabu_ahead_m: float = 0.6
    max_tabu: int = 32
    forward_only: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.forward_only, (bool, np.bool_)):
            raise ValueError(f"planner.forward_only must be true or false, got {self.forward_only!r}")
        object.__setattr__(self, "forward_only", bool(self.forward_only))
        for name in ("inflation_m", "window_m", "resolution_m", "lookahead_m", "clearance_band_m", "goal_radius_m",
                     "stall_distance_m", "tabu_radius_m", "tabu_ahead_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"planner.{name} must be finite and > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        for name in ("cruise_speed_mps", "clearance_weight", "stall_window_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"planner.{name} must be finite and >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if isinstance(self.replan_every, bool) or int(self.replan_every) != self.replan_every or self.replan_every < 1:
            raise ValueError(f"planner.replan_every must be an integer >= 1, got {self.replan_every!r}")
        object.__setattr__(self, "replan_every", int(self.replan_every))
        if isinstance(self.max_tabu, bool) or int(self.max_tabu) != self.max_tabu or self.max_tabu < 0:
            raise ValueError(f"planner.max_tabu must be an integer >= 0, got {self.max_tabu!r}")
        object.__setattr__(self, "max_tabu", int(self.max_tabu))
        if self.window_m < 4 * self.resolution_m:
            raise ValueError("planner.window_m must be at least 4 cells")


class GapSubgoalPlanner:
    """WaypointSource: a sub-goal toward ``goal_m`` through the free space of the current scan.

    goal_m: (3,) world frame (its z is the waypoints' z). recorder: the ScanRecorder given
    to the runner as its lidar. config: PlannerConfig. ``route_m`` holds the last route
    (R, 2) for plotting; ``replans`` and ``no_route`` count what happened."""

    def __init__(self, goal_m: Any, recorder: ScanRecorder, config: PlannerConfig | None = None) -> None:
        self._goal = Waypoint(goal_m)
        if not isinstance(recorder, ScanRecorder):
            raise ValueError(f"recorder must be a ScanRecorder, got {type(recorder).__name__}")
        self._rec = recorder
        self.config = PlannerConfig() if config is None else config
        cfg = self.config
        n = int(math.ceil(cfg.window_m / cfg.resolution_m))
        self._n = n + (n % 2 == 0)  # odd: the vehicle sits on the centre cell
        half = (self._n // 2) * cfg.resolution_m
        ax = np.arange(self._n) * cfg.resolution_m - half
        gx, gy = np.meshgrid(ax, ax, indexing="ij")  # [i, j] -> (x offset, y offset)
        self._offsets = np.column_stack((gx.ravel(), gy.ravel()))
        border = np.zeros((self._n, self._n), dtype=bool)
        border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
        self._border_idx = np.flatnonzero(border.ravel())
        self._step = 0
        self._held: Waypoint | None = None
        self.route_m = np.zeros((0, 2))
        self.replans = 0
        self.no_route = 0
        self.tabu_m: list[np.ndarray] = []  # centres of the tabu discs, world frame
        self._history: list[tuple[float, np.ndarray]] = []  # (time, position) for the stall test
        self._last_tabu_time = -math.inf

    @property
    def final(self) -> Waypoint:
        return self._goal

    def __call__(self, time_s: float, position_m: np.ndarray) -> Waypoint:
        p = np.asarray(position_m, dtype=float)
        goal = self._goal.position_m
        if np.linalg.norm(goal[:2] - p[:2]) <= self.config.goal_radius_m:
            self._held = None
            return self._goal
        stalled = self._stalled(float(time_s), p)
        if not stalled and self._held is not None and self._step % self.config.replan_every != 0:
            self._step += 1
            return self._held
        self._step += 1
        self._held = self._plan(p)
        return self._held

    def _stalled(self, t: float, p: np.ndarray) -> bool:
        """Record the position; on a stall, add a tabu disc on the current route (once per
        window) and return True (re-plan now)."""
        cfg = self.config
        if cfg.stall_window_s <= 0 or cfg.max_tabu == 0:
            return False
        self._history.append((t, p[:2].copy()))
        while self._history and self._history[0][0] < t - cfg.stall_window_s - 1e-9:
            self._history.pop(0)
        if t - self._last_tabu_time < cfg.stall_window_s or self._history[0][0] > t - cfg.stall_window_s + 1e-9:
            return False  # not a full window yet since the start or the last tabu
        if np.linalg.norm(self._history[-1][1] - self._history[0][1]) >= cfg.stall_distance_m:
            return False
        route = self.route_m
        if len(route) < 2:
            return False
        arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))))
        k = min(int(np.searchsorted(arc, cfg.tabu_ahead_m)), len(route) - 1)
        self.tabu_m.append(route[k].copy())
        if len(self.tabu_m) > cfg.max_tabu:
            self.tabu_m.pop(0)
        self._last_tabu_time = t
        self._history = self._history[-1:]
        return True

    # -- one re-plan ----------------------------------------------------------------------

    def _plan(self, p: np.ndarray) -> Waypoint:
        from scipy.spatial import cKDTree  # the sim extra

        cfg = self.config
        n = self._n
        res = cfg.resolution_m
        goal = self._goal.position_m
        self.replans += 1
        cells = self._offsets + p[:2]
        pts = self._rec.last_points_world()
        if len(pts):
            dist, _ = cKDTree(pts).query(cells, k=1, distance_upper_bound=cfg.inflation_m + cfg.clearance_band_m + res)
        else:
            dist = np.full(len(cells), np.inf)
        blocked = (dist < cfg.inflation_m).reshape(n, n)
        for c in self.tabu_m:
            near = np.linalg.norm(cells - c, axis=1) < cfg.tabu_radius_m
            blocked |= near.reshape(n, n)
        if cfg.forward_only:
            yaw = self._rec.last_yaw_rad
            along = self._offsets @ np.array([math.cos(yaw), math.sin(yaw)])
            blocked |= (along < -res).reshape(n, n)
        excess = np.clip(1.0 - (dist - cfg.inflation_m) / cfg.clearance_band_m, 0.0, 1.0)
        weight = (1.0 + cfg.clearance_weight * np.where(np.isfinite(dist), excess, 0.0)).reshape(n, n)
        # Sources: the goal cell if inside the window, else the free border cells.
        rel = (goal[:2] - p[:2]) / res
        half = n // 2
        gi, gj = int(round(rel[0])) + half, int(round(rel[1])) + half
        if 0 <= gi < n and 0 <= gj < n:
            src = np.array([gi * n + gj])
            src_cost = np.zeros(1)
            blocked[gi, gj] = False  # the goal is where the vehicle must go, seen or not
        else:
            src = self._border_idx[~blocked.ravel()[self._border_idx]]
            src_cost = np.linalg.norm(cells[src] - goal[:2], axis=1) / res
        if src.size == 0:
            self.no_route += 1
            self.route_m = np.zeros((0, 2))
            return self._goal
        ctg = cost_to_go(blocked, weight, src, src_cost)
        start = self._start_cell(ctg, blocked)
        if start is None:
            self.no_route += 1
            self.route_m = np.zeros((0, 2))
            return self._goal
        route = self._descend(ctg, start)
        route_m = self._offsets[route[:, 0] * n + route[:, 1]] + p[:2]
        route_m[0] = p[:2]
        self.route_m = route_m
        seg = np.linalg.norm(np.diff(route_m, axis=0), axis=1)
        arc = np.concatenate(([0.0], np.cumsum(seg)))
        k = int(np.searchsorted(arc, cfg.lookahead_m))
        k = min(k, len(route_m) - 1)
        target = route_m[k]
        if k == 0:
            return self._goal
        direction = route_m[k] - route_m[max(k - 1, 0)]
        norm = float(np.linalg.norm(direction))
        vel = np.zeros(3)
        if cfg.cruise_speed_mps > 0 and norm > 0:
            vel[:2] = cfg.cruise_speed_mps * direction / norm
        return Waypoint([target[0], target[1], goal[2]], vel)

    def _start_cell(self, ctg: np.ndarray, blocked: np.ndarray) -> tuple[int, int] | None:
        n = self._n
        c = n // 2
        if np.isfinite(ctg[c, c]) and not blocked[c, c]:
            return (c, c)
        # Best reachable free cell near the vehicle (the vehicle is inside the inflation).
        r = max(1, int(math.ceil(2 * self.config.inflation_m / self.config.resolution_m)))
        sub = ctg[c - r : c + r + 1, c - r : c + r + 1]
        ii, jj = np.mgrid[-r : r + 1, -r : r + 1]
        total = sub + np.hypot(ii, jj) * 1.0
        total[np.hypot(ii, jj) > r] = np.inf
        if not np.isfinite(total).any():
            return None
        a, b = np.unravel_index(int(np.argmin(total)), total.shape)
        return (c - r + int(a), c - r + int(b))

    def _descend(self, ctg: np.ndarray, start: tuple[int, int]) -> np.ndarray:
        """Steepest descent of the cost-to-go from ``start``, until a local minimum (a
        source) or ``lookahead`` is well exceeded; (R, 2) cell indices incl. the vehicle's."""
        n = self._n
        c = n // 2
        route = [(c, c)]
        if start != (c, c):
            route.append(start)
        i, j = start
        max_len = int(3 * self.config.lookahead_m / self.config.resolution_m) + 4
        for _ in range(max_len):
            best = ctg[i, j]
            nxt = None
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if di == 0 and dj == 0:
                        continue
                    a, b = i + di, j + dj
                    if 0 <= a < n and 0 <= b < n and ctg[a, b] < best:
                        best = ctg[a, b]
                        nxt = (a, b)
            if nxt is None:
                break
            i, j = nxt
            route.append(nxt)
        return np.array(route, dtype=int)
