"""Safety-filter mode: the upstream velocity command (a planner's, a joystick's) is the
reference, and the output is that command whenever holding it is safe.

``BackupController.filter`` solves the same OCP as waypoint mode (same model, same
constraints, same solver, same fallback checks), with a cost on the deviation from the
command u_c held over the horizon instead of a waypoint:

    f(u) = sum_{j=1..N} |v_j - K_v u_c|^2_{W_v} + sum_{j=0..N-1} |u_j - u_c|^2_{W_u}
           + |u_j - u_{j-1}|^2_{W_du},        u_{-1} = the last output,

i.e. the waypoint cost with x_ref = [0, K_v u_c] (K_v u_c is the velocity the model
settles to under u_c), no position weight, u_ref = u_c (``config.filter``'s weights).

Decision (docs/ros.md, "Safety filter"):

* ``pass``: u_c is in the input box and its prediction held over the horizon keeps every
  constraint (cloud, moving obstacles, unknown space: the controller's own violation
  check). The input twist is returned unchanged, bit for bit; nothing is solved.
* ``bent``: otherwise the OCP is solved and the controller's decision code applies; the
  output is the first input of the minimal bend (capped so that no step is faster than
  the command, see ``cap_speed``).
* ``stopped``: the decision fell back (no usable bend), or the bend is (near) zero while
  the command was not. The fallback of filter mode is the zero command: on cmd_vel a
  stop is "velocity 0" and the base brakes itself; the model's deadbeat brake would ask
  a real base to reverse.

The ground models (diff_drive, ackermann) use the same cost in their input space, u =
(v, w, 0) or (v, delta, 0) (``model_input_from_twist``): W_u on (u_j - u_c) per input
(the first two weights: on the speed and on the yaw rate / steering angle), W_du on the
rate, and no state term at all (their state cost compares a planar velocity vector,
which under a turning command is no reference; ``filter.velocity_weight`` must be 0).
The cap limits the speed |v_j| <= |v_c|; the yaw rate / steering is the bend, uncapped
within the box.

The model-specific part is here, in the functions marked "per model kind" (the mapping
of a twist to the model's inputs and back, the speed cap, the scaled reference); a new
motion model adds its branch to each of them.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import time
from typing import Any, Callable

import numpy as np

from ._checks import bounded, real_array
from .config import ControllerConfig, ModelConfig, WeightsConfig
from .models import make_model
from .problem import FIRST_CONSTRAINED_STEP, Problem

__all__ = [
    "FilterState",
    "as_twist",
    "model_input_from_twist",
    "twist_from_model_input",
    "cap_speed",
    "stop_twist",
    "output_speed",
    "scaled_command",
    "capped_config",
    "filter_problem_config",
    "filter_reference",
    "hold_reason",
    "solve_capped",
    "TWIST_SHAPES",
]

#: accepted twist_in shapes: (v, w), (vx, vy, w), the full geometry_msgs/Twist layout
TWIST_SHAPES = ((2,), (3,), (6,))
#: largest accepted |twist component| (m/s or rad/s): a units error beyond
MAX_TWIST = 1.0e3


class FilterState(str, enum.Enum):
    """What the filter did with the command (``Command.filter_state`` holds the value)."""

    PASS = "pass"  # holding the command is safe: sent unchanged
    BENT = "bent"  # the minimal bend that keeps every constraint
    STOPPED = "stopped"  # no usable bend (zero command), or the bend is (near) zero


def as_twist(value: Any) -> np.ndarray:
    """twist_in as the (6,) geometry_msgs/Twist layout [v_x, v_y, v_z, w_x, w_y, w_z]
    (m/s, rad/s, body frame): (6,) as given, (3,) = (v_x, v_y, w_z), (2,) = (v_x, w_z).
    ValueError naming twist_in for another shape or a non-finite or huge entry."""
    arr = real_array("twist_in", value)
    if arr.shape not in TWIST_SHAPES:
        raise ValueError(f"twist_in must have shape (2,) = (v, w), (3,) = (vx, vy, w) or (6,) "
                         f"(geometry_msgs/Twist), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"twist_in must be finite, got {arr.tolist()}")
    bounded("twist_in", arr, MAX_TWIST, "m/s or rad/s")
    if arr.shape == (6,):
        return arr.copy()
    out = np.zeros(6)
    out[: arr.shape[0] - 1] = arr[:-1]
    out[5] = arr[-1]
    return out


def _kind(model_config: Any) -> str:
    kind = getattr(model_config, "kind", "omni")  # ModelConfig has no kind before the ground models
    return str(getattr(kind, "value", kind))


def _unsupported(kind: str) -> ValueError:
    return ValueError(f"filter mode has no twist mapping for model.kind {kind!r} (omni, diff_drive, ackermann)")


_GROUND = ("diff_drive", "ackermann")


@functools.lru_cache(maxsize=16)
def _ground_model(model_config: ModelConfig):
    """The MotionModel of a ground ModelConfig (cached: one per filter call otherwise)."""
    return make_model(model_config)


# ---- per model kind ------------------------------------------------------------------
def model_input_from_twist(model_config: Any, twist: np.ndarray) -> np.ndarray:
    """The command as the model's input u_c, shape (3,), body frame.

    omni (holonomic point, z held): (v_x, v_y, 0); the angular rate is not modelled (a
    disc does not care about its heading) and passes through (twist_from_model_input).
    diff_drive: (v_x, w_z, 0); ackermann: (v_x, atan(w_z L / v_x), 0), the steering
    clipped to the box (pcmpc.models: ``input_from_twist``); a lateral v_y, which neither
    base can make, is not modelled. twist: (6,) from as_twist."""
    kind = _kind(model_config)
    if kind == "omni":
        return np.array([twist[0], twist[1], 0.0])
    if kind in _GROUND:
        return _ground_model(model_config).input_from_twist(twist)
    raise _unsupported(kind)


def twist_from_model_input(model_config: Any, u0: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """The output twist (6,) for the model input u0 (3,) sent, from the input twist (6,):
    omni: the linear x, y of u0; ground: the speed and the yaw rate of u0 (ackermann: v
    tan(delta) / L); every component the model does not predict (v_z, the other rates;
    a ground model's v_y) as commanded."""
    kind = _kind(model_config)
    if kind == "omni":
        out = twist.copy()
        out[0] = u0[0]
        out[1] = u0[1]
        return out
    if kind in _GROUND:
        body = _ground_model(model_config).body_twist(u0)
        out = twist.copy()
        out[0] = body[0]
        out[5] = body[5]
        return out
    raise _unsupported(kind)


def stop_twist(model_config: Any, u0: np.ndarray) -> np.ndarray:
    """The output twist (6,) of a ``stopped`` bend u0 (3,) (at most stop_speed_mps): its
    linear part, every rate zeroed (a stop stops the rotation too). omni: (u0_x, u0_y,
    u0_z); ground: the speed u0[0] alone."""
    kind = _kind(model_config)
    out = np.zeros(6)
    if kind == "omni":
        out[:3] = u0
    elif kind in _GROUND:
        out[0] = u0[0]
    else:
        raise _unsupported(kind)
    return out


def cap_speed(model_config: Any, u: np.ndarray, u_c: np.ndarray) -> np.ndarray:
    """u (N, 3) with no step faster than the command u_c (3,): the filter may slow down,
    stop or steer, never add speed. omni: each row's horizontal speed |(u_x, u_y)| scaled
    down to at most |(u_c,x, u_c,y)| (the direction kept); ground: the speed u[:, 0]
    clipped to [-|v_c|, |v_c|] (the yaw rate / steering is the steering). Returns u
    itself when no row is faster."""
    kind = _kind(model_config)
    if kind in _GROUND:
        limit = abs(float(u_c[0]))
        if not np.any(np.abs(u[:, 0]) > limit):
            return u
        out = u.copy()
        out[:, 0] = np.clip(u[:, 0], -limit, limit)
        return out
    if kind != "omni":
        raise _unsupported(kind)
    limit = float(np.hypot(u_c[0], u_c[1]))
    speed = np.hypot(u[:, 0], u[:, 1])
    if not np.any(speed > limit):
        return u
    scale = np.where(speed > limit, limit / np.maximum(speed, 1e-300), 1.0)
    out = u.copy()
    out[:, :2] *= scale[:, None]
    return out


def output_speed(model_config: Any, u0: np.ndarray) -> float:
    """The speed the stop threshold compares (m/s): omni, the horizontal speed of u0;
    ground, |u0[0]|."""
    kind = _kind(model_config)
    if kind in _GROUND:
        return abs(float(u0[0]))
    if kind != "omni":
        raise _unsupported(kind)
    return float(np.hypot(u0[0], u0[1]))


def scaled_command(model_config: Any, u_c: np.ndarray, scale: float) -> np.ndarray:
    """The command slowed down by ``scale`` on the same path (solve_capped's re-solve):
    omni and diff_drive u_c * scale (diff_drive: the curvature w / v kept); ackermann the
    speed alone (its curvature is the steering angle's)."""
    kind = _kind(model_config)
    if kind == "ackermann":
        out = np.array(u_c, dtype=float, copy=True)
        out[0] *= scale
        return out
    if kind in ("omni", "diff_drive"):
        return u_c * scale
    raise _unsupported(kind)


def capped_config(config: ControllerConfig, u_c: np.ndarray) -> ControllerConfig:
    """The configuration of the filter's solve for the command u_c: omni, config itself
    (its speed cap, a norm, is imposed afterwards by ``cap_speed``); a ground model, its
    speed box narrowed to |v| <= |v_c| (a scalar bound is a box: the solve then meets the
    cap exactly, and ``cap_speed`` has nothing left to do; a half-width of at least 1e-6
    m/s, as the box needs min < max)."""
    if _kind(config.model) not in _GROUND:
        return config
    return _narrowed(config, max(abs(float(u_c[0])), 1e-6))


@functools.lru_cache(maxsize=64)
def _narrowed(config: ControllerConfig, limit: float) -> ControllerConfig:
    """config with the ground model's speed box intersected with [-limit, limit] (cached:
    a held command, a teleop's constant speed, builds it once)."""
    m = config.model
    name = m.kind.value
    box = getattr(m, name)
    lo, hi = max(box.speed_min_mps, -limit), min(box.speed_max_mps, limit)
    if lo == box.speed_min_mps and hi == box.speed_max_mps:
        return config
    model = dataclasses.replace(m, **{name: dataclasses.replace(box, speed_min_mps=lo, speed_max_mps=hi)})
    return config.replace(model=model)


# ---- the problem -----------------------------------------------------------------------
def filter_problem_config(config: ControllerConfig) -> ControllerConfig:
    """config with the filter's cost weights (config.filter) in place of the waypoint
    weights: no position weight, W_v on the velocity, W_u on the input, W_du on its rate.
    A ground model has no state term (module docstring): ValueError naming
    filter.velocity_weight when it is not zero."""
    f = config.filter
    if config.model.is_ground:
        if any(f.velocity_weight):
            raise ValueError(f"filter.velocity_weight must be [0, 0, 0] for model.kind {config.model.kind.value!r} "
                             f"(the ground cost has no velocity reference in filter mode), got {list(f.velocity_weight)}")
        weights = WeightsConfig(state=(0.0,) * 6, input=f.input_weight, input_rate=f.input_rate_weight)
        return config.replace(weights=weights)
    weights = WeightsConfig(state=(0.0, 0.0, 0.0, *f.velocity_weight), input=f.input_weight,
                            input_rate=f.input_rate_weight)
    return config.replace(weights=weights)


def filter_reference(model_config: Any, u_c: np.ndarray) -> np.ndarray:
    """x_ref (6,) = [0, 0, 0, K_v u_c]: the velocity the model settles to under u_c (a
    ground model: zeros, its state term is off)."""
    if _kind(model_config) in _GROUND:
        return np.zeros(6)
    return np.concatenate([np.zeros(3), model_config.velocity_gain * np.asarray(u_c, dtype=float)])


def hold_reason(viol, tol: float, sample_time_s: float) -> str:
    """Why holding the command is not passed: the first rank it violates, by how much
    and how soon. viol: the controller's (unseen, static, predicted) violations per
    constrained step (BackupController._violations), m; tol: the accepted violation, m."""
    what = ("comes too close to unseen space", "comes inside the safety distance",
            "meets a moving obstacle's predicted zone")
    for name, v in zip(what, viol):
        over = np.flatnonzero(v > tol)
        if over.size:
            t = (int(over[0]) + FIRST_CONSTRAINED_STEP) * sample_time_s
            return f"holding the command {name} (by {float(v.max()):.3f} m, first in {t:.1f} s)"
    return "holding the command violates a constraint"


def solve_capped(solver: Any, problem: Problem, rebuild: Callable[[np.ndarray], Problem], u_c: np.ndarray,
                 warm: np.ndarray, time_budget_s: float, tol_m: float) -> Any:
    """The filter's solve (a SolveResult), with no input faster than the command (cap_speed).

    The least deviation hugs the constraint boundary, and its speed can exceed the
    command's by a few per cent (the rate term, the lag); scaling those rows down can
    then cut the corner by a mm or two, over the tolerance ``tol_m``. Then the problem is
    solved again with the reference scaled down by the excess (``rebuild(u_ref)`` builds
    that problem), warm-started from the capped answer: at most three solves, the later
    ones only while half of ``time_budget_s`` is left. The result's cost and violation
    are re-measured on ``problem`` (the deviation from u_c), so that the controller's
    decision checks what is sent."""
    model = problem.config.model
    start = time.perf_counter()
    current, scale = problem, 1.0
    limit = output_speed(model, u_c)
    for attempt in range(3):
        left = time_budget_s - (time.perf_counter() - start)
        result = solver.solve(current, warm_start=warm, time_budget_s=max(left, 1e-4))
        capped = cap_speed(model, result.inputs_mps, u_c)
        if capped is result.inputs_mps and current is problem:
            return result
        violation = problem.max_violation_m(capped)
        capped_result = dataclasses.replace(result, inputs_mps=capped, cost=problem.cost(capped),
                                            max_violation_m=violation)
        if violation <= tol_m or attempt == 2 or time.perf_counter() - start > 0.5 * time_budget_s or limit == 0.0:
            return capped_result
        fastest = max(output_speed(model, u) for u in result.inputs_mps)
        scale *= limit / fastest * 0.99
        current, warm = rebuild(scaled_command(model, u_c, scale)), capped
    raise AssertionError("unreachable: the last attempt returns")  # pragma: no cover
