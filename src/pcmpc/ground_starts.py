"""The diff-drive model's starts for the multi-start (pcmpc.multistart): (v, w) input
sequences that follow a detour polyline, and turn-in-place starts toward a goal beside
or behind.

Why a ground model needs its own: omni's detour start is the polyline as velocity
vectors, which a unicycle cannot take (it would have to move sideways). And a unicycle
has a stationary point of its own that no obstacle is needed for: at rest with the goal
beside it, the position cost's gradient with respect to the speed is the goal's
component along the heading (small) and the one with respect to the yaw rate is zero
(turning on the spot moves no predicted position to first order at v = 0). The warm start
(the last solution, which stopped) and the brake start both sit there; a start that turns
first and then drives lies in the other basin, when turning pays within the horizon (on
the BARN Jackal runs the base also stops this way with the planner's waypoint behind it,
where turning ~150 degrees takes most of the 2 s horizon and no start wins:
docs/results_ground.md).

**Pursuit.** A start is the input sequence of a simple tracker run on the model itself
(models._unicycle.step_kernel, lags included): at each step the next vertex of the
polyline still ahead is the target (a vertex counts as passed within ``VERTEX_RADIUS_M``);
the heading error e to it sets the yaw-rate target w* = clip(e / ``TURN_TIME_S``, |w| <=
w_max), and the speed target is v* = v_max cos(e) for |e| < ``TURN_IN_PLACE_RAD``, else 0
(turn on the spot), reduced near the end so that the lag can stop it at the last vertex
(v* <= remaining / tau_v). Each channel's reference is its target over the channel's gain,
within the box (not the deadbeat input that would reach it in one step: that saturates
the box, and the input and input-rate costs of a saturated start put it farther from the
minimum it should lie next to). Ackermann (which cannot turn on the spot) has no starts
of its own yet: the controller runs it with the single start.

**Which.** ``ground_detour_starts``: one pursuit per detour path (the same polylines,
sides and hysteresis as omni's, pcmpc.multistart). ``turn_starts``: when the goal is
beyond ``TURN_BEARING_RAD`` of the heading, the pursuit of the straight polyline to the
goal (which turns the short way first), and for a goal behind (beyond
``BEHIND_BEARING_RAD``) also the one turning the long way (the short way may be blocked:
a rectangle's corners sweep more than its sides).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .config import ModelKind
from .models import _unicycle as uni

__all__ = [
    "BEHIND_BEARING_RAD",
    "TURN_BEARING_RAD",
    "TURN_IN_PLACE_RAD",
    "TURN_TIME_S",
    "VERTEX_RADIUS_M",
    "ground_detour_starts",
    "ground_reach_m",
    "pursuit_inputs",
    "turn_starts",
]

#: a vertex within this of the predicted position counts as reached (m): a via point is
#: d outside the obstacle's discs, so passing 0.15 m from it still passes on its side
VERTEX_RADIUS_M = 0.15
#: the heading error is closed in about this time (s): a little over the yaw lag's default
#: time constant (0.5 s); a faster target only saturates the yaw-rate box (a start with a
#: raw cost 10 % higher on the goal-beside case of the tests, same minimum)
TURN_TIME_S = 0.6
#: beyond this heading error (rad, 60 deg) the start turns on the spot (diff_drive): driving
#: at cos(60 deg) = half speed while turning sweeps the rectangle's corners wide
TURN_IN_PLACE_RAD = math.pi / 3.0
#: a goal farther than this off the heading (rad, 30 deg) gets turn starts: closer to the
#: heading the warm start turns while driving and there is no stationary point to leave
TURN_BEARING_RAD = math.pi / 6.0
#: a goal farther than this off the heading (rad, 120 deg) is behind: both turn directions
BEHIND_BEARING_RAD = 2.0 * math.pi / 3.0


def ground_reach_m(problem) -> float:
    """The distance (m) a ground model's body origin can cover within the horizon (the
    bound of problem.reach_radii at step N, plain floats: this runs every step)."""
    m = problem.config.model
    box = m.ackermann if m.kind is ModelKind.ACKERMANN else m.diff_drive  # as problem.reach_radii
    umax = max(-box.speed_min_mps, box.speed_max_mps)
    n = problem.config.horizon_steps
    beta = 1.0 - m.sample_time_s / m.time_constant_s
    v0 = abs(float(problem.velocity_mps[0]))
    geo = (1.0 - beta**n) / (1.0 - beta) if beta < 1.0 else 1.0  # sum of beta^k, k < n
    return m.sample_time_s * (v0 * geo + m.velocity_gain * umax * (n - geo))


@nb.njit(cache=True, nogil=True)
def pursuit_inputs(poly, x0, params, vmax, smax, vertex_radius, turn_time, in_place, spin, u):  # pragma: no cover - compiled
    """u (N, 3): the pursuit of poly (K, 2) from the state x0 (5,) (module docstring).
    vmax (m/s) and smax (rad/s): the box's forward speed and yaw-rate bound; spin: +1 / -1
    forces the first turn's direction (the long way) until the heading error is below
    in_place, 0 the short way."""
    n = u.shape[0]
    x = x0.copy()
    out = np.empty(5)
    jac = np.zeros((0, uni.JAC_SIZE))
    seg = 1  # index of the vertex ahead
    av = params[uni.P_AV]
    kv = params[uni.P_KV]
    ks = params[uni.P_KS]
    tau_v = params[uni.P_T] / av
    forced = spin
    for k in range(n):
        while seg < poly.shape[0] - 1:
            if math.hypot(poly[seg, 0] - x[0], poly[seg, 1] - x[1]) > vertex_radius:
                break
            seg += 1
        tx = poly[seg, 0] - x[0]
        ty = poly[seg, 1] - x[1]
        dist = math.hypot(tx, ty)
        e = math.atan2(ty, tx) - x[2]
        e = (e + math.pi) % (2.0 * math.pi) - math.pi
        if forced != 0:
            if abs(e) < in_place:
                forced = 0
            elif forced > 0 and e < 0.0:
                e += 2.0 * math.pi
            elif forced < 0 and e > 0.0:
                e -= 2.0 * math.pi
        remaining = dist
        for i in range(seg, poly.shape[0] - 1):
            remaining += math.hypot(poly[i + 1, 0] - poly[i, 0], poly[i + 1, 1] - poly[i, 1])
        if seg == poly.shape[0] - 1 and dist < vertex_radius:
            v_t = 0.0
            w_t = 0.0
        else:
            w_t = min(max(e / turn_time, -smax), smax)
            v_t = vmax * math.cos(e) if abs(e) < in_place else 0.0
            v_t = min(v_t, remaining / tau_v)
        uv = min(max(v_t / kv, -vmax), vmax)
        us = min(max(w_t / ks, -smax), smax)
        u[k, 0] = uv
        u[k, 1] = us
        u[k, 2] = 0.0
        uni.step_kernel(params, x, uv, us, out, jac, -1)
        for i in range(5):
            x[i] = out[i]


def _pursuit(problem, poly: np.ndarray, spin: int = 0) -> np.ndarray:
    """The pursuit start (N, 3) of one polyline (K, 2) from the problem's state."""
    model = problem.model
    lo, hi = model.input_box(problem.config.limits)
    smax = float(min(hi[1], -lo[1]))
    u = np.empty((problem.horizon_steps, 3))
    x0 = np.array([0.0, 0.0, 0.0, float(problem.channels[0]), float(problem.channels[1])])
    # The pursuit drives forward (v* >= 0) at up to the box's forward speed; the kernel's
    # symmetric clip, then the box itself (its reverse bound may be tighter).
    pursuit_inputs(np.ascontiguousarray(poly, dtype=float), x0, model.kernel_params, float(hi[0]), smax,
                   VERTEX_RADIUS_M, TURN_TIME_S, TURN_IN_PLACE_RAD, int(spin), u)
    np.clip(u, lo, hi, out=u)
    return u


def ground_detour_starts(problem, paths) -> list[tuple[tuple[int, ...], np.ndarray]]:
    """Per detour path (pcmpc.multistart.detour_paths), (sides, the pursuit inputs (N, 3))."""
    return [(sides, _pursuit(problem, poly)) for sides, poly in paths]


def turn_starts(problem) -> list[np.ndarray]:
    """The turn starts (N, 3) toward the goal (module docstring, "Which"): none when the
    goal is within TURN_BEARING_RAD of the heading or at the origin."""
    g = np.asarray(problem.reference[:2], dtype=float)
    dist = float(math.hypot(g[0], g[1]))
    if dist < VERTEX_RADIUS_M:
        return []
    bearing = math.atan2(g[1], g[0])
    if abs(bearing) <= TURN_BEARING_RAD:
        return []
    poly = np.array([[0.0, 0.0], [g[0], g[1]]])
    out = [_pursuit(problem, poly)]
    if abs(bearing) > BEHIND_BEARING_RAD:
        out.append(_pursuit(problem, poly, spin=-1 if bearing > 0.0 else 1))
    return out


def warm_up() -> None:
    """Load (or compile) the kernel now, so that the first control step meets its deadline."""
    params = np.zeros(uni.NUM_PARAMS)
    params[uni.P_T] = 0.1
    params[uni.P_AV] = 0.2
    params[uni.P_KV] = 1.0
    params[uni.P_AS] = 0.2
    params[uni.P_KS] = 1.0
    params[uni.P_WHEELBASE] = 1.0
    pursuit_inputs(np.array([[0.0, 0.0], [1.0, 1.0]]), np.zeros(5), params, 1.0, 1.0, 0.15, 0.3, 1.0, 0,
                   np.zeros((2, 3)))
