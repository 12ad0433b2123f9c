"""Multi-start: solve the OCP from several starts per control step, one per homotopy class
around what blocks the way, and keep the best (see docs/design.md, "Multi-start").

A local solver from one start finds one local minimum. In front of an obstacle the
shifted warm start (the last solution) and the brake start lie in the basin of the
minimum that *stops* in front of it, or of the one passing on the side chosen earlier,
while other minima pass on the other side. So each step solves, with the same solver and
within the step's time budget:

* ``shifted_start``: the previous solution shifted by one step (the controller's warm
  start; it carries the side chosen at the last step);
* ``brake_start``: the brake / hold sequence (the fallback's inputs);
* ``detour_starts``: one start per homotopy class around the blocking clusters (left /
  right of the nearest, and left / right of the next one that blocks the way from there),
  shortest first.

**Blocking.** The cloud (problem.cloud_m: reduced, culled to the horizon's reach) is
segmented into clusters of linkage 2d (d = problem.distance_m): the vehicle cannot pass
between two points closer than 2d, so a cluster is what must be passed on one side or the
other as a whole (a wall with a baffle is one cluster; two cylinders 2d apart are two). A
cluster *blocks* a straight path from x toward the goal when one of its points is closer
than d to the segment from x toward the goal, truncated at the distance the horizon can
still cover (``reach_radii``). The nearest blocking cluster is the one whose such point
comes first along the segment.

**Detours.** Around a blocking cluster seen from x, the extreme bearings of its points'
discs of radius d (each point o at range r covers the bearings within asin(d / r) of its
own; the union over a cluster is one interval because its points are within 2d of each
other) are the two sides; the via point is on the tangent ray at that bearing (plus a
margin) at the tangent distance sqrt(r^2 - d^2) of the extreme point. From the via point
the same test runs again toward the goal (the next blocking cluster, excluding those
passed), up to ``DETOUR_DEPTH`` clusters: the classes are the chains of sides. A side
whose tangent bearing is beyond a right angle from the way to the goal is not a detour
(a wall spanning the view). A start flies along the chain's polyline (origin, via points,
goal) at the largest speed that is inside the input box in every direction.

**Selection.** Candidates are ordered by the controller's rank order of violations
(``rank`` and ``ranks_better`` are the controller's; see docs/design.md "Fallback policy"),
then by cost. **Hysteresis:** each candidate has a side (``side_of``): the sign of the
lateral component (across the line to the goal) of p - o at the closest approach between
its predicted positions p and the nearest blocking cluster's points o (0 within
``SIDE_DEADBAND_M``: it stops in front). When the best candidate is on the other side than
the one chosen at the previous step, it wins only if its cost is lower by more than the
relative threshold ``multistart.hysteresis_relative`` than the best candidate of the
previous side (and no worse in rank); otherwise the previous side is kept. The remembered
side is forgotten when nothing blocks the way to the goal.

**Screening** (``multistart.screen_iterations``, omni with a PenaltySolver). Most detour
starts slide back into the basin of a solution already solved this step (at N = 20 every
detour of the seeded cylinder instances converged to the warm start's minimum), and their
full solve is the larger part of a step's time. So a detour first runs
``screen_iterations`` inner iterations at the first penalty (the solver's own settings,
capped: ``PenaltySolver.solve(settings=...)``); it is dropped when that iterate is in the
basin of a usable solved solution (``_in_solved_basin``): within ``SCREEN_RADIUS_M``
(0.1 m) of that solution's positions at every step. Looser tests lost minima: within d at
every step dropped a distinct minimum 0.1-0.2 m away (0.3 % cheaper; the chosen solution
then depended on the frame's yaw), and "it left its own side for a solved solution's
side" dropped detours that ended in other, cheaper minima on that side in cluttered
closed loops (6 % on one random world). Otherwise its solve continues from the screened
iterate.

Start generation: only ``model_starts`` (the polylines as inputs) and the brake start's
inputs depend on the model; ``detour_paths``, the sides and the selection are model-free
geometry. Omni: ``detour_starts``, velocity vectors along the polyline (N, 3), m/s, local
frame. diff_drive: pcmpc.ground_starts, (v, w) sequences of a pursuit of the same
polylines, plus turn-in-place starts toward a goal beside or behind (a unicycle's own
stationary point at rest; see that module).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numba as nb
import numpy as np

from .config import CostToGoConfig, MultiStartConfig, SolverConfig
from .costtogo import excess_field, terminal_excess
from . import ground_starts
from .hashgrid import components
from .problem import Problem
from .solver import PenaltySolver, SolveResult, SolveStatus, Solver

__all__ = [
    "Start",
    "Blocking",
    "MultiStartReport",
    "MultiStart",
    "blocking_clusters",
    "detour_paths",
    "shifted_start",
    "brake_start",
    "detour_starts",
    "model_starts",
    "escape_starts",
    "side_of",
    "with_cost_to_go",
]

#: lateral offset (m) below which a prediction counts as on neither side (it stops in
#: front); well above the solver's resolution (mm), below any detour (decimetres)
SIDE_DEADBAND_M = 0.05
#: via points are this fraction of d outside the discs (a start on the boundary of a disc
#: sits where the penalty's gradient vanishes)
EDGE_MARGIN_FRACTION = 0.1
#: farthest tangent bearing from the way to the goal (rad) that is still a detour: beyond
#: a right angle every step moves away from the goal
MAX_DETOUR_BEARING_RAD = 0.5 * math.pi
#: blocking clusters chained per detour (2: left / right of the nearest, then of the next)
DETOUR_DEPTH = 2
#: a screened detour iterate within this distance (m) of a solved solution at every step is
#: taken for that solution (dropped): after 8 iterations the detours that slid back were
#: within it on 14 of the 20 seeded cylinders and on most walls, while two distinct minima
#: 0.3 % apart in cost (tests/test_controller.py's yawed ring) were 0.1-0.2 m apart; d
#: (0.71 m) dropped such a minimum and made the chosen one depend on the frame's yaw
SCREEN_RADIUS_M = 0.1
#: clouds with more points than this give the cost-to-go field the problem's reduced cloud
FIELD_MAX_POINTS = 4096


@dataclass(frozen=True)
class Start:
    """One start: kind ("warm", "brake", "detour", "turn"), inputs_mps (N, 3) in the model's
    input layout (omni: m/s, local frame; diff_drive: (v m/s, w rad/s, 0)), and for a
    detour its chain of sides (+1 left, -1 right of each blocking cluster passed)."""

    kind: str
    inputs_mps: np.ndarray
    sides: tuple[int, ...] = ()


@dataclass(frozen=True)
class Blocking:
    """The cloud's clusters and what blocks the way to the goal (local frame).

    goal_m (2,): the goal's horizontal position. normal (2,): the direction to the goal
    turned left by 90 degrees (the lateral axis, left positive). length_m: the straight
    path's length (the horizon's reach, at most the goal's distance). labels (M,): each
    cloud point's cluster. nearest: the nearest blocking cluster's label, -1 when the way
    is free. points_m (M, 2), distance_m: the cloud and d.
    """

    goal_m: np.ndarray
    normal: np.ndarray
    length_m: float
    labels: np.ndarray
    nearest: int
    points_m: np.ndarray
    distance_m: float

    @property
    def blocked(self) -> bool:
        return self.nearest >= 0


@dataclass(frozen=True)
class MultiStartReport:
    """What the last multi-start step did: kinds (one per solved start, in order), sides
    (side_of each solution), costs, the index of the chosen one, whether the hysteresis
    kept the previous side against a cheaper candidate, solve_time_s for all starts (s),
    and screened_out: the side chains of the detour starts dropped by the screening (module
    docstring, "Screening"), not among the solved ones."""

    kinds: tuple[str, ...]
    sides: tuple[int, ...]
    costs: tuple[float, ...]
    chosen: int
    held_by_hysteresis: bool
    solve_time_s: float
    screened_out: tuple[tuple[int, ...], ...] = ()


@nb.njit(cache=True, nogil=True)
def _first_blocking(x, target, length, pts, labels, d, passed):  # pragma: no cover - compiled
    """Label of the first cluster (passed[label] False) with a point closer than d to the
    segment from x toward target, of the given length (m), by the point's position along
    it; -1 if none. x, target (2,); pts (M, 2); labels (M,); passed (C,) bool."""
    dx = target[0] - x[0]
    dy = target[1] - x[1]
    dist = math.sqrt(dx * dx + dy * dy)
    if dist < 1e-9 or length <= 0.0:
        return -1
    ex = dx / dist
    ey = dy / dist
    top = min(length, dist)
    d2 = d * d
    best_a = np.inf
    best = -1
    for i in range(pts.shape[0]):
        if passed[labels[i]]:
            continue
        rx = pts[i, 0] - x[0]
        ry = pts[i, 1] - x[1]
        a = rx * ex + ry * ey
        b = -rx * ey + ry * ex
        c = min(max(a, 0.0), top)
        if (a - c) * (a - c) + b * b < d2 and a < best_a:
            best_a = a
            best = labels[i]
    return best


@nb.njit(cache=True, nogil=True)
def _via_point(x, target, pts, labels, cluster, dd, side, max_bearing):  # pragma: no cover - compiled
    """The via point passing the cluster on side (+1 left, -1 right) seen from x on the way
    to target at distance dd from its points (module docstring, "Detours"): (ok, qx, qy);
    ok False when that side is beyond max_bearing (rad) from the way to target."""
    dx = target[0] - x[0]
    dy = target[1] - x[1]
    dist = math.sqrt(dx * dx + dy * dy)
    ex = dx / dist
    ey = dy / dist
    edge = -np.inf if side > 0 else np.inf
    rk = 0.0
    for i in range(pts.shape[0]):
        if labels[i] != cluster:
            continue
        rx = pts[i, 0] - x[0]
        ry = pts[i, 1] - x[1]
        a = rx * ex + ry * ey
        b = -rx * ey + ry * ex
        r = max(math.sqrt(a * a + b * b), 1e-12)
        half = math.asin(min(1.0, dd / r))
        phi = math.atan2(b, a)
        if side > 0 and phi + half > edge:
            edge = phi + half
            rk = r
        elif side < 0 and phi - half < edge:
            edge = phi - half
            rk = r
    if abs(edge) > max_bearing:
        return False, 0.0, 0.0
    t = max(math.sqrt(max(rk * rk - dd * dd, 0.0)), dd)
    c = math.cos(edge)
    s = math.sin(edge)
    return True, x[0] + t * (c * ex - s * ey), x[1] + t * (c * ey + s * ex)


def _reach_m(problem: Problem) -> float:
    """problem.reach_radii(...)[N] in closed form (plain floats: this runs every step)."""
    cfg = problem.config
    if cfg.model.is_ground:
        return ground_starts.ground_reach_m(problem)
    m = cfg.model
    n = cfg.horizon_steps
    beta = 1.0 - m.sample_time_s / m.time_constant_s
    lo, hi = cfg.limits.lower_mps, cfg.limits.upper_mps
    umax = math.hypot(max(-lo[0], hi[0]), max(-lo[1], hi[1]))
    v0 = math.hypot(problem.velocity_mps[0], problem.velocity_mps[1])
    geo = (1.0 - beta**n) / (1.0 - beta) if beta < 1.0 else 1.0  # sum of beta^k, k < n
    return m.sample_time_s * (v0 * geo + m.velocity_gain * umax * (n - geo))


def blocking_clusters(problem: Problem) -> Blocking:
    """Segment the problem's cloud and find the nearest blocking cluster (module
    docstring, "Blocking")."""
    goal = np.ascontiguousarray(problem.reference[:2], dtype=float)
    dist_goal = float(math.hypot(goal[0], goal[1]))
    e = goal / dist_goal if dist_goal > 1e-9 else np.array([1.0, 0.0])
    nrm = np.array([-e[1], e[0]])
    pts = problem.cloud_m
    d = float(problem.distance_m)
    length = min(_reach_m(problem), dist_goal)
    if pts.shape[0] == 0 or dist_goal <= 1e-9:
        return Blocking(goal, nrm, length, np.zeros(pts.shape[0], dtype=np.int64), -1, pts, d)
    labels, count = components(pts, 2.0 * d)
    nearest = _first_blocking(np.zeros(2), goal, length, pts, labels, d, np.zeros(max(count, 1), dtype=np.bool_))
    return Blocking(goal, nrm, length, labels, nearest, pts, d)


def detour_paths(blocking: Blocking, max_count: int) -> list[tuple[tuple[int, ...], np.ndarray]]:
    """Up to max_count detours, shortest first: (sides, polyline (K, 2) from the origin
    through the via points to the goal). Empty when the way is free."""
    if not blocking.blocked or max_count <= 0:
        return []
    pts, labels, d, goal = blocking.points_m, blocking.labels, blocking.distance_m, blocking.goal_m
    out: list[tuple[float, tuple[int, ...], list[np.ndarray]]] = []

    dd = d * (1.0 + EDGE_MARGIN_FRACTION)
    passed = np.zeros(int(labels.max(initial=0)) + 1, dtype=np.bool_)

    def grow(x, travelled, cluster, sides, vias):
        passed[cluster] = True
        for side in (1, -1):
            ok, qx, qy = _via_point(x, goal, pts, labels, cluster, dd, side, MAX_DETOUR_BEARING_RAD)
            if not ok:
                continue
            q = np.array([qx, qy])
            step = float(math.hypot(qx - x[0], qy - x[1]))
            chain, path = sides + (side,), vias + [q]
            nxt = -1
            if len(chain) < DETOUR_DEPTH:
                nxt = _first_blocking(q, goal, blocking.length_m - travelled - step, pts, labels, d, passed)
            if nxt < 0:
                out.append((travelled + step + float(math.hypot(goal[0] - qx, goal[1] - qy)), chain, path))
            else:
                grow(q, travelled + step, nxt, chain, path)
        passed[cluster] = False

    grow(np.zeros(2), 0.0, blocking.nearest, (), [])
    out.sort(key=lambda t: t[0])
    return [(sides, np.array([(0.0, 0.0)] + [tuple(v) for v in vias] + [tuple(goal)])) for _, sides, vias in out[:max_count]]


def with_cost_to_go(problem: Problem, points_m: np.ndarray, config: CostToGoConfig,
                    blocking: Blocking | None = None, distance_m: float | None = None) -> Problem:
    """The problem with the terminal cost-to-go (pcmpc.costtogo) when a cluster blocks the
    straight way to the goal; unchanged otherwise (the excess is zero in straight view).
    points_m (P, 2): the cloud the field is built on (the controller's, before culling:
    the way around may lead beyond the horizon's reach). distance_m: the field's disc
    radius (default problem.distance_m; a ground footprint's body origin keeps more,
    pcmpc.ground_terminal)."""
    blocking = blocking_clusters(problem) if blocking is None else blocking
    if not blocking.blocked or config.weight <= 0.0:
        return problem
    cloud = problem.cloud_m
    if cloud.shape[0] and float(np.einsum("ij,ij->i", cloud, cloud).min()) < problem.distance_m ** 2:
        # Already within d of a point (an intrusion: recovery decides, by the rank order):
        # the vehicle sits in the field's slow region, where D says nothing about the way.
        return problem
    half = _reach_m(problem) + problem.distance_m + config.margin_m
    pts = np.asarray(points_m, dtype=float)
    pts = pts.reshape(-1, pts.shape[-1] if pts.ndim == 2 else 2)[:, :2]
    if pts.shape[0] > FIELD_MAX_POINTS:
        # A huge cloud (the ROS nodes' 100k-point test cloud): the problem's own cloud
        # instead (reduced to its net, culled to the horizon's reach plus d), free of
        # cost; beyond the reach the field then assumes free space. Scans (360-1440 beams)
        # are used whole: obstacles beyond the reach shape the way around.
        pts = problem.cloud_m
    else:
        near = np.abs(pts).max(axis=1) <= half + problem.distance_m if pts.shape[0] else np.zeros(0, dtype=bool)
        pts = np.ascontiguousarray(pts[near])
    reach = _reach_m(problem)
    dist = problem.distance_m if distance_m is None else float(distance_m)
    field = excess_field(pts, blocking.goal_m, dist, half, config.cell_m, config.weight)
    if terminal_excess(field.excess, field.meta, 0.0, 0.0)[0] > reach and not (
            config.long_detours and _blocking_inside_grid(pts, blocking, field, dist)):
        # The way around is longer than the horizon can fly and the blocking cluster
        # reaches the grid's border: the way leads through what the grid does not show
        # (where the field assumes free space), e.g. along a 20 m wall (paper scenario B),
        # and would make the vehicle slide along it instead of stopping. A cluster inside
        # the grid (a concave one in front of the goal) is seen whole: its way around is
        # real, whatever its length.
        return problem
    return dataclasses.replace(problem, terminal=field)


def _blocking_inside_grid(points_m: np.ndarray, blocking: Blocking, field, distance_m: float) -> bool:
    """Whether the nearest blocking cluster, taken on the field's points (P, 2) (the culled
    cloud cuts clusters at the horizon's reach), keeps d from the field grid's border (its
    discs stay inside the grid, so the march sees the whole way around it)."""
    if points_m.shape[0] == 0:
        return True
    labels, _ = components(points_m, 2.0 * distance_m)
    own = blocking.points_m[blocking.labels == blocking.nearest]
    # The field's point nearest to the blocking cluster's first point (the reduction moves
    # points by at most its spacing): its cluster is the blocking one, uncut.
    gap = points_m - own[0]
    lab = labels[int(np.argmin(np.einsum("ij,ij->i", gap, gap)))]
    c, s = field.meta[4], field.meta[5]
    mine = points_m[labels == lab]
    # Grid coordinates (turned to the goal's bearing, as in costtogo.excess_field).
    u = np.abs(mine[:, 0] * c + mine[:, 1] * s)
    v = np.abs(-mine[:, 0] * s + mine[:, 1] * c)
    return float(max(u.max(), v.max())) < -field.meta[0] - distance_m


def shifted_start(warm_mps: np.ndarray) -> Start:
    """The controller's warm start (the previous solution shifted by one step), (N, 3)."""
    return Start("warm", np.asarray(warm_mps, dtype=float))


def brake_start(brake_mps: np.ndarray) -> Start:
    """The brake / hold start: the fallback's input sequence (N, 3)."""
    return Start("brake", np.asarray(brake_mps, dtype=float))


@nb.njit(cache=True, nogil=True)
def _polyline_inputs(poly, speed, ts, z, u):  # pragma: no cover - compiled
    """u (N, 3): fly along poly (K, 2) at speed (m/s), input k along the segment at arc
    length speed * ts * k, zero past the end; u[:, 2] = z."""
    n = u.shape[0]
    seg = 0
    done = 0.0  # arc length at the start of segment seg
    for k in range(n):
        arc = speed * ts * k
        while seg < poly.shape[0] - 1:
            dx = poly[seg + 1, 0] - poly[seg, 0]
            dy = poly[seg + 1, 1] - poly[seg, 1]
            ln = math.sqrt(dx * dx + dy * dy)
            if arc < done + ln and ln > 1e-9:
                u[k, 0] = speed * dx / ln
                u[k, 1] = speed * dy / ln
                break
            done += ln
            seg += 1
        if seg >= poly.shape[0] - 1:
            u[k, 0] = 0.0
            u[k, 1] = 0.0
        u[k, 2] = z[k]


def detour_starts(problem: Problem, paths, z_mps: np.ndarray) -> list[Start]:
    """Omni model: per detour path (detour_paths), inputs that fly along the polyline at
    the largest speed inside the input box in every direction (the box's smallest
    horizontal half-width), one step's travel per input, and stop at its end; vertical
    inputs z_mps (N,) from another start (a detour changes nothing vertically)."""
    lim = problem.config.limits
    speed = min(lim.upper_mps[0], -lim.lower_mps[0], lim.upper_mps[1], -lim.lower_mps[1])
    if speed <= 0.0:
        return []
    ts = problem.config.model.sample_time_s
    z = np.ascontiguousarray(z_mps, dtype=float)
    out = []
    for sides, poly in paths:
        u = np.empty((problem.horizon_steps, 3))
        _polyline_inputs(poly, speed, ts, z, u)
        out.append(Start("detour", u, sides))
    return out


def escape_starts(problem: Problem, count: int, z_mps: np.ndarray, away_mps: np.ndarray | None = None) -> list[Start]:
    """``count`` constant inputs at full speed on the boundary of the input box, (N, 3)
    each, z inputs z_mps (N,) from another start. The candidates are the bearings
    pi/4 + 2 pi a / n, n = max(count, 4) (4: the box's corners, its fastest directions;
    8: the corners and the axes), ordered by their alignment with away_mps (2,) (the
    direction the warm solution flies; None or 0: in bearing order), the first ``count``
    returned.

    Omni, run when no start solved before them (warm, brake, detours) gave a safe solution
    with moving obstacles about (see MultiStart.solve): from a person walking at the
    vehicle faster than it can fly straight back, the shifted warm start stays in the
    basin of fleeing straight back (the least-violation plan over the horizon until the
    person closes in), where a flight sideways along a corner of the box gets out of the
    person's way; the two corners on the side it flees to come first. Not with unseen
    space within reach (the problem's unknown_m): a full-speed flight along the edge of a
    partial field of view reaches what lies just outside it (the unknown-space clearance is
    smaller than d_s, docs/design.md); in the safety campaign's worlds the escapes added
    14 runs with contact against 6 with a partial field of view, 6 against 6 at 360
    degrees (400 paired runs)."""
    lo, hi = problem.input_box()
    n = max(int(count), 4)
    cand = []
    for a in range(n):
        ang = 0.25 * math.pi + 2.0 * math.pi * a / n
        c, s = math.cos(ang), math.sin(ang)
        scale = 1.0 / max(abs(c), abs(s))
        cand.append((min(max(c * scale * (hi[0] if c >= 0 else -lo[0]), lo[0]), hi[0]),
                     min(max(s * scale * (hi[1] if s >= 0 else -lo[1]), lo[1]), hi[1])))
    if away_mps is not None and float(np.hypot(away_mps[0], away_mps[1])) > 1e-9:
        order = sorted(range(n), key=lambda a: -(cand[a][0] * away_mps[0] + cand[a][1] * away_mps[1]))
        cand = [cand[a] for a in order]
    out = []
    for ux, uy in cand[:count]:
        u = np.empty((z_mps.shape[0], 3))
        u[:, 0] = ux
        u[:, 1] = uy
        u[:, 2] = z_mps
        out.append(Start("escape", u))
    return out


def model_starts(problem: Problem, blocking: Blocking, max_count: int, warm_mps: np.ndarray) -> list[Start]:
    """The model-specific starts beyond the warm and the brake start, in the order they
    run: omni, ``detour_starts`` of up to max_count detour paths; diff_drive, the pursuit
    of each detour path, then the turn starts toward the goal (pcmpc.ground_starts)."""
    paths = detour_paths(blocking, max_count)
    if not problem.config.model.is_ground:
        return detour_starts(problem, paths, np.asarray(warm_mps, dtype=float)[:, 2])
    out = [Start("detour", u, sides) for sides, u in ground_starts.ground_detour_starts(problem, paths)]
    return out + [Start("turn", u) for u in ground_starts.turn_starts(problem)]


@nb.njit(cache=True, nogil=True)
def _closest_pair(P, pts, labels, cluster):  # pragma: no cover - compiled
    """Indices (j, i) of the closest pair between P[1:] (N+1, >=2) and the points of one
    cluster."""
    best = np.inf
    bj, bi = 1, -1
    for i in range(pts.shape[0]):
        if labels[i] != cluster:
            continue
        for j in range(1, P.shape[0]):
            dx = P[j, 0] - pts[i, 0]
            dy = P[j, 1] - pts[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < best:
                best = r2
                bj, bi = j, i
    return bj, bi


def side_of(positions_m: np.ndarray, blocking: Blocking) -> int:
    """+1 / -1 when the predicted positions (N+1, >=2) pass left / right of the nearest
    blocking cluster, 0 when they stop in front of it or nothing blocks (module
    docstring, "Selection")."""
    if not blocking.blocked:
        return 0
    j, i = _closest_pair(np.ascontiguousarray(positions_m), blocking.points_m, blocking.labels, blocking.nearest)
    if i < 0:
        return 0
    lat = float((positions_m[j, :2] - blocking.points_m[i]) @ blocking.normal)
    if abs(lat) < SIDE_DEADBAND_M:
        return 0
    return 1 if lat > 0 else -1


def _in_solved_basin(positions_m: np.ndarray, results: Sequence[SolveResult], paths: Sequence[np.ndarray | None],
                     distance_m: float) -> bool:
    """Whether a screened detour iterate (its predicted positions (N+1, 3)) is in the basin
    of a usable solution already solved this step (module docstring, "Screening"): within
    distance_m of that solution's positions at every step."""
    d2 = distance_m * distance_m
    for r, P in zip(results, paths):
        if P is None or r.status is SolveStatus.NOT_FINITE or not math.isfinite(r.cost):
            continue
        gap = positions_m[:, :2] - P[:, :2]
        if float(np.einsum("ij,ij->i", gap, gap).max()) < d2:
            return True
    return False


def _warm_up() -> None:
    """Load (or compile) the kernels now, so that the first control step meets its deadline."""
    pts = np.array([[1.0, 0.0], [1.0, 0.1]])
    labels = np.zeros(2, dtype=np.int64)
    _first_blocking(np.zeros(2), np.array([2.0, 0.0]), 2.0, pts, labels, 0.5, np.zeros(1, dtype=np.bool_))
    _via_point(np.zeros(2), np.array([2.0, 0.0]), pts, labels, 0, 0.5, 1, 1.0)
    _polyline_inputs(np.array([[0.0, 0.0], [1.0, 0.0]]), 1.0, 0.1, np.zeros(2), np.zeros((2, 3)))
    _closest_pair(np.zeros((2, 3)), pts, labels, 0)
    ground_starts.warm_up()


RankFn = Callable[[SolveResult], Sequence[float]]
BetterFn = Callable[[Sequence[float], Sequence[float]], bool]


class MultiStart:
    """Runs the starts of one control step and picks the solution (see the module
    docstring). One per controller: it remembers the side chosen at the last step."""

    def __init__(self, config: MultiStartConfig):
        if not isinstance(config, MultiStartConfig):
            raise ValueError(f"config must be a MultiStartConfig, got {type(config).__name__}")
        self.config = config
        self.last_report: MultiStartReport | None = None
        self._screen_key: SolverConfig | None = None
        self._screen_cfg: SolverConfig | None = None
        self.reset()
        _warm_up()

    def reset(self) -> None:
        """Forget the side chosen at the last step."""
        self._side = 0

    def _screen_settings(self, solver: Solver, problem: Problem) -> SolverConfig | None:
        """The screening solve's settings for this solver (its own, capped to the first
        penalty and screen_iterations inner iterations), None when there is no screening:
        off, a ground model (not measured there), or a solver without per-call settings
        (not a PenaltySolver, or its solve replaced)."""
        k = self.config.screen_iterations
        # Only PenaltySolver's own solve takes per-call settings (not one wrapped or
        # replaced on the instance, e.g. by a test double).
        own = isinstance(solver, PenaltySolver) and "solve" not in vars(solver) and type(solver).solve is PenaltySolver.solve
        if k <= 0 or problem.config.model.is_ground or not own:
            return None
        base = solver.settings
        if self._screen_key is not base:
            self._screen_key = base
            self._screen_cfg = dataclasses.replace(base, max_outer_iterations=1,
                                                   max_inner_iterations=min(k, base.max_inner_iterations))
        return self._screen_cfg

    @property
    def side(self) -> int:
        """The side (+1 left, -1 right, 0 none) the last chosen solution passes on."""
        return self._side

    def solve(
        self,
        solver: Solver,
        problem: Problem,
        warm_mps: np.ndarray,
        brake_mps: np.ndarray | Callable[[], np.ndarray],
        time_budget_s: float | None,
        rank: RankFn,
        ranks_better: BetterFn,
        blocking: Blocking | None = None,
    ) -> SolveResult:
        """Solve from every start within time_budget_s (None: the solver's default) and
        return the chosen SolveResult; its solve_time_s, inner_iterations and
        outer_iterations are totals over the starts (what the step spent). blocking: the
        problem's blocking_clusters, when the caller has them already (the cloud, the goal
        and the reach decide them, not the terminal terms added since).

        brake_mps: the brake start (N, 3), or a callable returning it (computed only when
        the brake start runs).

        rank(result): the violation sums in the controller's rank order; ranks_better(a, b):
        the controller's comparison of two such lists (True when a is better)."""
        t0 = time.perf_counter()
        cfg = self.config
        budget = time_budget_s
        if budget is None:
            settings = getattr(solver, "settings", None)
            budget = getattr(settings, "time_budget_s", None)
        blocking = blocking_clusters(problem) if blocking is None else blocking
        if not blocking.blocked:
            self._side = 0
        starts = [shifted_start(warm_mps)]
        results: list[SolveResult] = []
        sides: list[int] = []
        keys: list[Sequence[float]] = []
        screen = self._screen_settings(solver, problem) if blocking.blocked else None
        screened_out: list[tuple[int, ...]] = []
        spent = [0, 0]  # inner, outer iterations of the dropped screening solves

        paths: list[np.ndarray | None] = []  # predicted positions (N+1, 3) of each result

        def side_of_inputs(u: np.ndarray) -> tuple[int, np.ndarray | None]:
            if not bool(np.all(np.isfinite(u))):
                return 0, None
            P = problem.predict(u)[0]
            return side_of(P, blocking), P

        def run(start: Start) -> bool:
            """Solve from start; False when the screening dropped it."""
            remaining = None if budget is None else budget - (time.perf_counter() - t0)
            u0 = start.inputs_mps
            if screen is not None and ((start.kind == "detour" and start.sides) or start.kind == "escape"):
                pre = solver.solve(problem, warm_start=u0, time_budget_s=remaining, settings=screen)
                spent[0] += pre.inner_iterations
                spent[1] += pre.outer_iterations
                finite = bool(np.all(np.isfinite(pre.inputs_mps)))
                if finite and _in_solved_basin(problem.predict(pre.inputs_mps)[0], results, paths, SCREEN_RADIUS_M):
                    screened_out.append(start.sides)
                    return False
                u0 = pre.inputs_mps
                remaining = None if budget is None else budget - (time.perf_counter() - t0)
            res = solver.solve(problem, warm_start=u0, time_budget_s=remaining)
            results.append(res)
            side, P = side_of_inputs(res.inputs_mps)
            sides.append(side)
            paths.append(P)
            keys.append(rank(res))
            return True

        run(starts[0])
        detours = [
            st for st in model_starts(problem, blocking, cfg.max_starts, warm_mps)
            # A one-cluster detour on the warm solution's side would most likely land in
            # the same minimum.
            if not (sides[0] != 0 and st.sides == (sides[0],))
        ]
        pending = detours
        if any(k > 0.0 for k in keys[0]) or results[0].status is not SolveStatus.CONVERGED:
            # The brake start recovers when the warm start went wrong (a new obstacle, a
            # deadline); after a converged safe warm solution its basin (the stop) never
            # gave a lower cost on the benchmark instances (docs/design.md, "Multi-start").
            brake = brake_start(brake_mps() if callable(brake_mps) else brake_mps)
            if float(np.abs(brake.inputs_mps - starts[0].inputs_mps).max(initial=0.0)) > 1e-6:
                pending = [brake] + detours
        def run_each(candidates: Sequence[Start]) -> None:
            """run() each start in turn while the budget lasts; keep those not screened out."""
            for st in candidates:
                if budget is not None and time.perf_counter() - t0 >= budget:
                    break
                if run(st):
                    starts.append(st)

        run_each(pending[: cfg.max_starts - 1])
        if cfg.escape_starts and problem.moving_m.shape[1] and not problem.config.model.is_ground \
                and problem.unknown_m.shape[0] == 0 and all(any(k > 0.0 for k in key) for key in keys):
            # Nothing solved so far is safe, with people about and no unseen space within
            # reach: the escapes (see escape_starts).
            if screen is None:
                screen = self._screen_settings(solver, problem)
            away = results[0].inputs_mps[:, :2].mean(axis=0) if np.all(np.isfinite(results[0].inputs_mps)) else None
            run_each(escape_starts(problem, cfg.escape_starts, starts[0].inputs_mps[:, 2], away))
        chosen, held = self._select(results, sides, keys, ranks_better)
        if blocking.blocked and sides[chosen] != 0:
            self._side = sides[chosen]
        elapsed = time.perf_counter() - t0
        self.last_report = MultiStartReport(
            tuple(s.kind for s in starts), tuple(sides), tuple(r.cost for r in results), chosen, held, elapsed,
            tuple(screened_out),
        )
        best = results[chosen]
        return SolveResult(
            inputs_mps=best.inputs_mps, status=best.status,
            inner_iterations=spent[0] + sum(r.inner_iterations for r in results),
            outer_iterations=spent[1] + sum(r.outer_iterations for r in results),
            solve_time_s=elapsed, cost=best.cost, max_violation_m=best.max_violation_m,
            fixed_point_residual=best.fixed_point_residual, penalty=best.penalty,
        )

    def _select(self, results, sides, keys, ranks_better) -> tuple[int, bool]:
        """Index of the chosen result and whether the hysteresis decided it."""

        def better(i: int, j: int) -> bool:
            if ranks_better(keys[i], keys[j]):
                return True
            if ranks_better(keys[j], keys[i]):
                return False
            ci, cj = results[i].cost, results[j].cost
            if not math.isfinite(cj):
                return math.isfinite(ci)
            return ci < cj

        def usable(i: int) -> bool:
            r = results[i]
            return r.status is not SolveStatus.NOT_FINITE and math.isfinite(r.cost)

        order = [i for i in range(len(results)) if usable(i)] or list(range(len(results)))
        best = order[0]
        for i in order[1:]:
            if better(i, best):
                best = i
        prev = self._side
        if prev == 0 or sides[best] != -prev:
            return best, False
        same = [i for i in order if sides[i] == prev]
        if not same:
            return best, False
        keep = same[0]
        for i in same[1:]:
            if better(i, keep):
                keep = i
        if ranks_better(keys[best], keys[keep]):
            return best, False  # the previous side got worse in rank: no hysteresis there
        if results[best].cost < (1.0 - self.config.hysteresis_relative) * results[keep].cost:
            return best, False
        return keep, True
