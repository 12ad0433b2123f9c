"""Terminal terms of the diff-drive OCP: a heading to go and the cost-to-go's excess field
at the horizon's end (the kernels' side is ground_ocp._terminal_terms; see
docs/results_ground.md, "A heading to go for diff_drive").

Why: a unicycle at rest with its waypoint beside or behind sits on a stationary point of
the paper's cost. Turning on the spot moves no predicted position to first order, the
speed is at its lower bound (forward only: the 270 degree lidar's blind wedge is behind),
and its gradient there points backwards (the goal's component along the heading is
negative). On the BARN Jackal runs this is where most runs end: OPTIMAL at v = w = 0 for
the last 40-80 steps, the planner's waypoint 0.9-1.0 m away at a bearing of 66-166
degrees. The base gets there by slowing down while the waypoint swings to its side
(nothing in the 2 s horizon pays for turning early), and by the time it is behind, the
base often stands where turning on the spot is no longer feasible (the covering circles
sweep 0.477 m, BARN's passages leave 0.35-0.42 m), or turning ~130 degrees takes most of
the horizon with the yaw lag and the input and input-rate weights on w (1 and 20 per
(rad/s)^2, the omni model's per m/s) make it cost more within the horizon than standing:
the turn starts of pcmpc.ground_starts converge back to the rest.

The heading term w_h sin^2((theta_N - phi) / 2), phi the bearing of the waypoint from the
vehicle, prices what the horizon leaves out: a base that ends the horizon facing away
from its way has to turn before it can make progress. It is 0 facing the waypoint and
w_h facing away; its gradient with respect to the yaw-rate inputs is not zero at rest
(theta_N is linear in them), which removes the stationary point. Within ``FADE_RADIUS_M``
of the waypoint the bearing means little (it swings as the base passes it), so the weight
fades with the squared distance there. Only where nothing blocks the straight way to the
waypoint (pcmpc.multistart's blocking test): in front of an obstacle the way on is a
detour, which ends the horizon facing away from the waypoint; the term would hold the
base in front of it (a wall across the way: the multi-start's detours no longer win), and
the detour starts and the excess field are what handles that case.

The excess field (pcmpc.costtogo, as the omni model's): w X(p_N)^2 at the body origin,
with the discs of radius d + the footprint's half-width (what the body origin keeps when
the body passes sideways, the gap planner's inflation), optional
(``cost_to_go.ground_excess``). Its weight wants to be lower than omni's: p_N is not
affine in the inputs here, and the Gauss-Newton direction leaves out 2 w X d2p_N/du2
(the heading's curvature), so a large w X slows the single solve (at w = 100 up to
40 ms on bench/solver.py's diff_drive instances, at 10 at most 1.1 ms).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import CostToGoConfig, ModelKind
from .multistart import Blocking, blocking_clusters, with_cost_to_go
from .problem import Problem

__all__ = ["FADE_RADIUS_M", "heading_term", "with_ground_terminal"]

#: within this distance of the waypoint the heading term's weight fades as (r / R)^2 (m):
#: the body's length (0.5 m for the Jackal), inside which the bearing swings as it passes
FADE_RADIUS_M = 0.5


def heading_term(problem: Problem, weight: float) -> np.ndarray:
    """[w_h, phi (rad)] for the problem's waypoint (local frame): phi its bearing, w_h the
    weight faded within FADE_RADIUS_M (ground_ocp's terminal_heading layout)."""
    g = problem.reference[:2]
    r = float(math.hypot(g[0], g[1]))
    if weight <= 0.0 or r <= 1e-9:
        return np.zeros(2)
    fade = min(1.0, r / FADE_RADIUS_M) ** 2
    return np.array([float(weight) * fade, math.atan2(g[1], g[0])])


def with_ground_terminal(problem: Problem, points_m: np.ndarray, config: CostToGoConfig,
                         blocking: Blocking | None = None) -> Problem:
    """The diff-drive problem with its terminal terms (module docstring): the heading term
    when config.heading_weight > 0 and nothing blocks the way to the waypoint, the excess field when config.enabled and
    config.ground_excess (on steps where a cluster blocks the way, as omni's). points_m
    (P, 2): the cloud the field is built on. blocking: the problem's blocking_clusters, if
    the caller has them (computed here otherwise)."""
    if problem.config.model.kind is not ModelKind.DIFF_DRIVE:
        return problem
    blocking = blocking_clusters(problem) if blocking is None else blocking
    if config.enabled and config.ground_excess:
        problem = with_cost_to_go(problem, points_m, config, blocking,
                                  distance_m=problem.distance_m + problem.config.footprint.half_width_m)
    if config.heading_weight > 0.0 and not blocking.blocked:
        problem = dataclasses.replace(problem, terminal_heading=heading_term(problem, config.heading_weight))
    return problem
