"""A cost-to-go beyond the horizon: the terminal cost w * (D(p_N) - E(p_N))^2, where D is
the distance to the goal around the obstacles of the local cloud (a geodesic distance
field) and E the straight distance (see docs/design.md, "Cost-to-go").

Why: the paper's cost pulls every predicted position straight toward the goal. With a
2 s horizon the way around an obstacle that blocks the line to the goal costs more within
the horizon than stopping in front of it (measured on paper scenario A: no detour start
finds a minimum that goes around at N = 20), so the vehicle waits until the cloud's
asymmetry slides it off. The excess D - E is zero wherever the goal is in straight view
(there the paper's cost is unchanged) and grows with the detour still ahead of the
horizon's end, so positions from which the goal is reachable are preferred.

D: the eikonal equation |grad D| = F solved by the fast marching method (first order,
4-neighbour upwind update) on a square grid centred on the vehicle. F = 1 in free space
and ``INSIDE_SLOWNESS`` within d of a cloud point (a finite value rather than a wall keeps
D finite and its gradient pointing out of the discs). The goal seeds the march at its
node when it is inside the grid; otherwise every border node is seeded with its straight
distance to the goal (space beyond the grid is taken as free: optimistic, like the gap
sub-goal planner of sim/local_planner.py). The grid holds the excess X = D - E at its
nodes; the kernels interpolate it (bicubic, C^1: ``terminal_excess``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from ._heap import heap_pop, heap_push

__all__ = ["TerminalField", "NO_TERMINAL", "NO_HEADING", "excess_field", "terminal_excess", "INSIDE_SLOWNESS"]

#: eikonal slowness inside the discs of radius d (10: a path through a disc costs ten times
#: its length, so D never prefers cutting through, and stays finite there)
INSIDE_SLOWNESS = 10.0


class TerminalField(NamedTuple):
    """The terminal cost's data in kernel form.

    excess (ny, nx): D - E at the grid nodes, m. meta (6,): [x of node (0, 0) (m), its y
    (m), cell size (m), weight w (cost per m^2; w = 0: no terminal cost), cos a, sin a],
    where the grid's axes are the local frame's turned by a (the goal's bearing: the
    field is then the same for the same scene seen with any yaw)."""

    excess: np.ndarray
    meta: np.ndarray


#: the placeholder of problems without a cost-to-go
NO_TERMINAL = TerminalField(np.zeros((2, 2)), np.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.0]))

#: the placeholder of a ground problem without a terminal heading term: [w_h = 0, phi]
#: (pcmpc.ground_terminal; copy it, Problem fields must not share a mutable array)
NO_HEADING = np.zeros(2)


@nb.njit(cache=True, nogil=True)
def _march(points, d, gx, gy, x0, y0, h, n, out):  # pragma: no cover - compiled
    """Fast marching on the n x n grid with node (0, 0) at (x0, y0) and spacing h; out (n, n)
    receives D - E (row = y index)."""
    slow = np.ones((n, n))
    r = int(math.ceil(d / h))
    d2 = d * d
    for k in range(points.shape[0]):
        cx = int(round((points[k, 0] - x0) / h))
        cy = int(round((points[k, 1] - y0) / h))
        for iy in range(max(cy - r, 0), min(cy + r + 1, n)):
            for ix in range(max(cx - r, 0), min(cx + r + 1, n)):
                dx = x0 + ix * h - points[k, 0]
                dy = y0 + iy * h - points[k, 1]
                if dx * dx + dy * dy < d2:
                    slow[iy, ix] = INSIDE_SLOWNESS
    T = np.full((n, n), np.inf)
    state = np.zeros((n, n), dtype=np.int8)  # 0 far, 1 trial, 2 known
    cap = 8 * n * n + 16
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    size = 0
    gix = (gx - x0) / h
    giy = (gy - y0) / h
    if 0.0 <= gix <= n - 1 and 0.0 <= giy <= n - 1:
        # The goal's cell corners, at their exact distance from it.
        for iy in range(int(math.floor(giy)), min(int(math.floor(giy)) + 2, n)):
            for ix in range(int(math.floor(gix)), min(int(math.floor(gix)) + 2, n)):
                t = math.hypot(x0 + ix * h - gx, y0 + iy * h - gy) * slow[iy, ix]
                T[iy, ix] = t
                state[iy, ix] = 1
                size = heap_push(keys, vals, size, t, iy * n + ix)
    else:
        for i in range(n):
            for iy, ix in ((0, i), (n - 1, i), (i, 0), (i, n - 1)):
                if state[iy, ix] == 0:
                    t = math.hypot(x0 + ix * h - gx, y0 + iy * h - gy)
                    T[iy, ix] = t
                    state[iy, ix] = 1
                    size = heap_push(keys, vals, size, t, iy * n + ix)
    while size > 0:
        _, v, size = heap_pop(keys, vals, size)
        iy = v // n
        ix = v - iy * n
        if state[iy, ix] == 2:
            continue
        state[iy, ix] = 2
        for ny_, nx_ in ((iy - 1, ix), (iy + 1, ix), (iy, ix - 1), (iy, ix + 1)):
            if ny_ < 0 or ny_ >= n or nx_ < 0 or nx_ >= n or state[ny_, nx_] == 2:
                continue
            a = min(T[ny_, nx_ - 1] if nx_ > 0 else np.inf, T[ny_, nx_ + 1] if nx_ < n - 1 else np.inf)
            b = min(T[ny_ - 1, nx_] if ny_ > 0 else np.inf, T[ny_ + 1, nx_] if ny_ < n - 1 else np.inf)
            f = h * slow[ny_, nx_]
            lo = min(a, b)
            hi = max(a, b)
            if hi - lo >= f:
                t = lo + f
            else:
                t = 0.5 * (lo + hi + math.sqrt(2.0 * f * f - (hi - lo) * (hi - lo)))
            if t < T[ny_, nx_]:
                T[ny_, nx_] = t
                state[ny_, nx_] = 1
                if size < cap:
                    size = heap_push(keys, vals, size, t, ny_ * n + nx_)
    for iy in range(n):
        for ix in range(n):
            e = math.hypot(x0 + ix * h - gx, y0 + iy * h - gy)
            out[iy, ix] = max(T[iy, ix] - e, 0.0)


def excess_field(points_m: np.ndarray, goal_m, distance_m: float, half_width_m: float, cell_m: float,
                 weight: float) -> TerminalField:
    """The terminal field for a cloud (P, 2) m (local frame), the goal (2,) m, the
    constraint distance d (m), a square grid of half-width half_width_m around the vehicle
    with cells of cell_m, aligned with the goal's bearing, and the weight w."""
    n = int(math.ceil(2.0 * half_width_m / cell_m)) + 1
    x0 = -0.5 * (n - 1) * cell_m
    out = np.zeros((n, n))
    gx, gy = float(goal_m[0]), float(goal_m[1])
    dist = math.hypot(gx, gy)
    c, s = (gx / dist, gy / dist) if dist > 1e-12 else (1.0, 0.0)
    pts = np.ascontiguousarray(points_m, dtype=float).reshape(-1, 2)
    rot = np.ascontiguousarray(pts @ np.array([[c, -s], [s, c]]))  # rows: (R(a)^T p)^T
    _march(rot, float(distance_m), dist, 0.0, x0, x0, float(cell_m), n, out)
    return TerminalField(out, np.array([x0, x0, float(cell_m), float(weight), c, s]))


@nb.njit(cache=True, nogil=True)
def _cr(p0, p1, p2, p3, t):  # pragma: no cover - compiled
    """Catmull-Rom spline through p1 (t = 0) and p2 (t = 1): value and d/dt."""
    a = -0.5 * p0 + 1.5 * p1 - 1.5 * p2 + 0.5 * p3
    b = p0 - 2.5 * p1 + 2.0 * p2 - 0.5 * p3
    c = -0.5 * p0 + 0.5 * p2
    return ((a * t + b) * t + c) * t + p1, (3.0 * a * t + 2.0 * b) * t + c


@nb.njit(cache=True, nogil=True)
def terminal_excess(excess, meta, px, py):  # pragma: no cover - compiled
    """X(p) = (D - E)(p) by bicubic Catmull-Rom interpolation of the nodes (C^1: the
    Newton directions and line searches need a continuous gradient; bilinear kinks at
    every cell border stalled them) and its gradient: (X, dX/dx, dX/dy). 0 outside the
    grid (beyond it the field assumes free space)."""
    h = meta[2]
    c = meta[4]
    s = meta[5]
    fx = (c * px + s * py - meta[0]) / h
    fy = (-s * px + c * py - meta[1]) / h
    ny, nx = excess.shape
    if not (0.0 <= fx < nx - 1 and 0.0 <= fy < ny - 1):
        return 0.0, 0.0, 0.0
    ix = int(fx)
    iy = int(fy)
    tx = fx - ix
    ty = fy - iy
    vals = np.empty(4)
    ders = np.empty(4)
    for r in range(4):
        yy = min(max(iy - 1 + r, 0), ny - 1)
        x0 = excess[yy, max(ix - 1, 0)]
        x1 = excess[yy, ix]
        x2 = excess[yy, ix + 1]
        x3 = excess[yy, min(ix + 2, nx - 1)]
        vals[r], ders[r] = _cr(x0, x1, x2, x3, tx)
    x, gv = _cr(vals[0], vals[1], vals[2], vals[3], ty)
    gu, _ = _cr(ders[0], ders[1], ders[2], ders[3], ty)
    gu /= h
    gv /= h
    return x, c * gu - s * gv, s * gu + c * gv
