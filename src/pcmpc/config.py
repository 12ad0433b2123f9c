"""Frozen, validated configuration of the backup controller; YAML in and out.

Every field carries its unit in its name. Defaults are the paper's values (SPEC.md,
"Parameters used in the paper"). Every dataclass validates itself in ``__post_init__``
and raises ``ValueError`` naming the field, the value and what is allowed, so a bad value
is refused where it enters and deeper layers can trust their inputs.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._checks import (
    choice,
    dataclass_from_dict,
    finite_float,
    int_at_least,
    load_yaml_config,
    positive_float,
    real_array,
    save_yaml_config,
    to_plain,
    vector,
)
from .footprint import FootprintConfig
from .perception.config import PerceptionConfig

__all__ = [
    "ModelKind",
    "DiffDriveConfig",
    "AckermannConfig",
    "ModelConfig",
    "FootprintConfig",
    "WeightsConfig",
    "InputLimits",
    "SafetyConfig",
    "CloudConfig",
    "OuterMethod",
    "InnerDirection",
    "InnerSolver",
    "Fallback",
    "SolverConfig",
    "FilterConfig",
    "MultiStartConfig",
    "CostToGoConfig",
    "ControllerConfig",
    "load_config",
    "save_config",
]


def _finite_float(owner: str, name: str, value: Any) -> float:
    return finite_float(f"{owner}.{name}", value)


def _positive(owner: str, name: str, value: Any, *, allow_zero: bool = False) -> float:
    return positive_float(f"{owner}.{name}", value, allow_zero=allow_zero)


def _int_at_least(owner: str, name: str, value: Any, low: int) -> int:
    return int_at_least(f"{owner}.{name}", value, low)


def _vector(owner: str, name: str, value: Any, size: int) -> tuple[float, ...]:
    arr = real_array(f"{owner}.{name}", value)
    if arr.shape == ():
        arr = np.full(size, float(arr))
    return tuple(float(x) for x in vector(f"{owner}.{name}", arr, size))


def _psd_matrix(owner: str, name: str, value: Any, size: int) -> tuple[tuple[float, ...], ...]:
    """A weight given as a diagonal (size,) or a full (size, size) matrix -> symmetric PSD tuple."""
    arr = real_array(f"{owner}.{name}", value)
    if arr.shape == (size,):
        arr = np.diag(arr)
    if arr.shape != (size, size):
        raise ValueError(
            f"{owner}.{name} must be a diagonal of shape ({size},) or a matrix of shape "
            f"({size}, {size}), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} must be finite, got {arr.tolist()}")
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{owner}.{name} must be symmetric, got {arr.tolist()}")
    eig_min = float(np.linalg.eigvalsh(arr).min())
    if eig_min < -1e-12 * max(1.0, np.abs(arr).max()):
        raise ValueError(
            f"{owner}.{name} must be positive semidefinite, got {arr.tolist()} "
            f"(smallest eigenvalue {eig_min:.3g})"
        )
    return tuple(tuple(float(x) for x in row) for row in arr)


class ModelKind(str, enum.Enum):
    """Motion model of the OCP (pcmpc.models; equations: docs/design.md, "Motion models")."""

    OMNI = "omni"  # the paper's first-order velocity model, holonomic (inputs: velocity references)
    DIFF_DRIVE = "diff_drive"  # unicycle, inputs (v_ref m/s, w_ref rad/s), first-order lag per channel
    ACKERMANN = "ackermann"  # car-like, inputs (v_ref m/s, steering angle ref rad), lagged


def _time_constant(owner: str, name: str, value: Any, sample_time_s: float) -> float:
    tau = _positive(owner, name, value)
    if sample_time_s > tau:
        # Forward Euler of s' = -s/tau is stable only for T_s < 2 tau and monotone
        # (no sign flip of s in one step) only for T_s <= tau.
        raise ValueError(
            f"{owner}.{name} ({tau}) must be >= model.sample_time_s ({sample_time_s}): "
            f"forward Euler overshoots below it"
        )
    return tau


def _speed_box(owner: str, lo: Any, hi: Any) -> tuple[float, float]:
    a = _finite_float(owner, "speed_min_mps", lo)
    b = _finite_float(owner, "speed_max_mps", hi)
    if not (a <= 0.0 <= b) or a == b:
        # The brake / hold fallbacks command v_ref = 0: it must be admissible.
        raise ValueError(f"{owner}.speed_min_mps ({a}) <= 0 <= {owner}.speed_max_mps ({b}) is required, "
                         f"with min < max")
    return a, b


@dataclass(frozen=True)
class DiffDriveConfig:
    """Differential drive (model.kind = diff_drive): inputs u = (v_ref m/s, w_ref rad/s),

        v' = (K_v v_ref - v) / tau_v   (model.velocity_gain, model.time_constant_s)
        w' = (K_w w_ref - w) / tau_w   (yaw_rate_gain, yaw_rate_time_constant_s)

    speed_min_mps / speed_max_mps, yaw_rate_max_radps: the input box (|w_ref| <= max).
    acceleration_max_mps2, yaw_acceleration_max_radps2: optional limits on v' and w' of the
    prediction (0 = none), imposed as a penalty on the excess (limit_weight per (unit)^2;
    docs/design.md, "Acceleration limits"). Defaults: both channels are wheel speeds with
    the same lag as the speed channel's default (0.5 s).
    """

    speed_min_mps: float = -0.5
    speed_max_mps: float = 1.0
    yaw_rate_max_radps: float = 2.0
    yaw_rate_gain: float = 1.0
    yaw_rate_time_constant_s: float = 0.5
    acceleration_max_mps2: float = 0.0
    yaw_acceleration_max_radps2: float = 0.0
    limit_weight: float = 100.0

    def validate(self, sample_time_s: float) -> None:
        """Checks that need the sample time (called by ModelConfig)."""
        _time_constant("model.diff_drive", "yaw_rate_time_constant_s", self.yaw_rate_time_constant_s, sample_time_s)

    def __post_init__(self) -> None:
        o = "model.diff_drive"
        lo, hi = _speed_box(o, self.speed_min_mps, self.speed_max_mps)
        object.__setattr__(self, "speed_min_mps", lo)
        object.__setattr__(self, "speed_max_mps", hi)
        object.__setattr__(self, "yaw_rate_max_radps", _positive(o, "yaw_rate_max_radps", self.yaw_rate_max_radps))
        object.__setattr__(self, "yaw_rate_gain", _positive(o, "yaw_rate_gain", self.yaw_rate_gain))
        object.__setattr__(self, "yaw_rate_time_constant_s",
                           _positive(o, "yaw_rate_time_constant_s", self.yaw_rate_time_constant_s))
        for name in ("acceleration_max_mps2", "yaw_acceleration_max_radps2", "limit_weight"):
            object.__setattr__(self, name, _positive(o, name, getattr(self, name), allow_zero=True))


@dataclass(frozen=True)
class AckermannConfig:
    """Car-like (model.kind = ackermann): inputs u = (v_ref m/s, delta_ref rad), kinematic
    bicycle with wheelbase L, yaw rate v tan(delta) / L,

        v' = (K_v v_ref - v) / tau_v          (model.velocity_gain, model.time_constant_s)
        delta' = (K_d delta_ref - delta) / tau_d   (steering_gain, steering_time_constant_s)

    The steering box follows from the minimum turning radius R_min: |K_d delta_ref| <=
    atan(L / R_min) (``max_steering_rad``). acceleration_max_mps2, steering_rate_max_radps:
    optional limits on v' and delta' (0 = none), a penalty on the excess as for diff_drive.
    """

    speed_min_mps: float = -0.5
    speed_max_mps: float = 1.0
    wheelbase_m: float = 0.5
    min_turning_radius_m: float = 1.0
    steering_gain: float = 1.0
    steering_time_constant_s: float = 0.2
    acceleration_max_mps2: float = 0.0
    steering_rate_max_radps: float = 0.0
    limit_weight: float = 100.0

    def validate(self, sample_time_s: float) -> None:
        """Checks that need the sample time (called by ModelConfig)."""
        _time_constant("model.ackermann", "steering_time_constant_s", self.steering_time_constant_s, sample_time_s)

    def __post_init__(self) -> None:
        o = "model.ackermann"
        lo, hi = _speed_box(o, self.speed_min_mps, self.speed_max_mps)
        object.__setattr__(self, "speed_min_mps", lo)
        object.__setattr__(self, "speed_max_mps", hi)
        object.__setattr__(self, "wheelbase_m", _positive(o, "wheelbase_m", self.wheelbase_m))
        object.__setattr__(self, "min_turning_radius_m", _positive(o, "min_turning_radius_m", self.min_turning_radius_m))
        object.__setattr__(self, "steering_gain", _positive(o, "steering_gain", self.steering_gain))
        object.__setattr__(self, "steering_time_constant_s",
                           _positive(o, "steering_time_constant_s", self.steering_time_constant_s))
        for name in ("acceleration_max_mps2", "steering_rate_max_radps", "limit_weight"):
            object.__setattr__(self, name, _positive(o, name, getattr(self, name), allow_zero=True))

    @property
    def max_steering_rad(self) -> float:
        """The largest steady steering angle, atan(L / R_min) (rad)."""
        return math.atan(self.wheelbase_m / self.min_turning_radius_m)


@dataclass(frozen=True)
class ModelConfig:
    """Motion model of the prediction (kind: ModelKind; docs/design.md, "Motion models").

    omni (default, the paper's): v' = (K_v u - v) / tau_v per axis, forward Euler.
    velocity_gain: K_v, dimensionless. time_constant_s: tau_v in s (omni: every axis; the
    ground models: their speed channel). sample_time_s: T_s in s, which is also the
    controller's period and the prediction step. diff_drive, ackermann: the ground models'
    own parameters (DiffDriveConfig, AckermannConfig), read only for that kind.
    """

    kind: ModelKind = ModelKind.OMNI
    velocity_gain: float = 1.0
    time_constant_s: float = 0.5
    sample_time_s: float = 0.1
    diff_drive: DiffDriveConfig = field(default_factory=DiffDriveConfig)
    ackermann: AckermannConfig = field(default_factory=AckermannConfig)

    def __post_init__(self) -> None:
        o = "model"
        object.__setattr__(self, "kind", _choice(o, "kind", self.kind, ModelKind))
        object.__setattr__(self, "velocity_gain", _positive(o, "velocity_gain", self.velocity_gain))
        object.__setattr__(self, "time_constant_s", _positive(o, "time_constant_s", self.time_constant_s))
        object.__setattr__(self, "sample_time_s", _positive(o, "sample_time_s", self.sample_time_s))
        if self.sample_time_s > self.time_constant_s:
            # Forward Euler of v' = -v/tau is stable only for T_s < 2 tau and monotone
            # (no sign flip of v in one step) only for T_s <= tau.
            raise ValueError(
                f"model.sample_time_s ({self.sample_time_s}) must be <= model.time_constant_s "
                f"({self.time_constant_s}): forward Euler overshoots beyond it"
            )
        for name, cls in (("diff_drive", DiffDriveConfig), ("ackermann", AckermannConfig)):
            value = getattr(self, name)
            if isinstance(value, dict):
                value = _from_dict(cls, value, f"model.{name}")
                object.__setattr__(self, name, value)
            elif not isinstance(value, cls):
                raise ValueError(f"model.{name} must be a {cls.__name__} or a mapping, got {value!r}")
        # The lag of the chosen model's second channel must be Euler-monotone too.
        if self.kind is ModelKind.DIFF_DRIVE:
            self.diff_drive.validate(self.sample_time_s)
        elif self.kind is ModelKind.ACKERMANN:
            self.ackermann.validate(self.sample_time_s)

    @property
    def is_ground(self) -> bool:
        """True for the planar heading models (diff_drive, ackermann)."""
        return self.kind is not ModelKind.OMNI


@dataclass(frozen=True)
class WeightsConfig:
    """Cost weights (paper eq. 3), each a diagonal or a full symmetric PSD matrix.

    state: Q_x over [p (m), v (m/s)], 6x6. input: Q_u over u - u_ref (m/s), 3x3.
    input_rate: Q_du over u_j - u_{j-1} (m/s), 3x3. Stored as tuples of rows.
    """

    state: Any = (2.0, 2.0, 2.0, 8.0, 8.0, 8.0)
    input: Any = (1.0, 1.0, 1.0)
    input_rate: Any = (20.0, 20.0, 20.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "state", _psd_matrix("weights", "state", self.state, 6))
        object.__setattr__(self, "input", _psd_matrix("weights", "input", self.input, 3))
        object.__setattr__(self, "input_rate", _psd_matrix("weights", "input_rate", self.input_rate, 3))

    # Cached (built once per config, read on every control step); do not modify them.
    @functools.cached_property
    def state_matrix(self) -> np.ndarray:
        """Q_x, shape (6, 6)."""
        return np.array(self.state, dtype=float)

    @functools.cached_property
    def input_matrix(self) -> np.ndarray:
        """Q_u, shape (3, 3)."""
        return np.array(self.input, dtype=float)

    @functools.cached_property
    def input_rate_matrix(self) -> np.ndarray:
        """Q_du, shape (3, 3)."""
        return np.array(self.input_rate, dtype=float)


@dataclass(frozen=True)
class InputLimits:
    """Box on the velocity reference u (m/s), per axis x, y, z of the local frame."""

    lower_mps: Any = (-1.0, -1.0, -1.0)
    upper_mps: Any = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        lo = _vector("limits", "lower_mps", self.lower_mps, 3)
        hi = _vector("limits", "upper_mps", self.upper_mps, 3)
        for axis, (a, b) in enumerate(zip(lo, hi)):
            if a > b:
                raise ValueError(
                    f"limits.lower_mps[{axis}] ({a}) must be <= limits.upper_mps[{axis}] ({b})"
                )
            if not (a <= 0.0 <= b):
                # The fallback (stop / hover) commands u = 0; it must be admissible.
                raise ValueError(
                    f"limits must contain 0 on every axis (the stop command), got "
                    f"lower_mps[{axis}]={a}, upper_mps[{axis}]={b}"
                )
        object.__setattr__(self, "lower_mps", lo)
        object.__setattr__(self, "upper_mps", hi)

    @property
    def lower(self) -> np.ndarray:
        return np.array(self.lower_mps, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.array(self.upper_mps, dtype=float)


def _choice(section: str, name: str, value, cls: type[enum.Enum]):
    """value as a member of the string enum cls, or a ValueError naming the field."""
    return choice(f"{section}.{name}", value, cls)


class Fallback(str, enum.Enum):
    """What the controller commands when the solver's answer cannot be used."""

    BRAKE = "brake"  # the deadbeat stop of the model within the input box (stops fastest, never reverses)
    HOVER = "hover"  # u = 0: the model's velocity decays with tau_v


@dataclass(frozen=True)
class SafetyConfig:
    """Safety distance d_s (m) kept, in the horizontal plane, from every cloud point, and
    the fallback command (see Fallback and docs/design.md, "Fallback policy")."""

    distance_m: float = 0.7
    fallback: Fallback = Fallback.BRAKE
    #: RECOVERY keeps its last plan (shifted by one step) unless the new solution's
    #: violation sums are lower by more than this fraction of the plan's and by
    #: recovery_hysteresis_m (m, summed over the horizon) at the first rank where they
    #: differ (docs/design.md, "Fallback policy": no chattering recovery)
    recovery_hysteresis_relative: float = 0.25
    recovery_hysteresis_m: float = 0.01
    #: in RECOVERY a command axis reverses its sign at most once per this many seconds
    #: (s, rounded up to control steps; 0: no limit): a reversal due earlier is sent as 0 on
    #: that axis, or the brake when that is no better (docs/design.md, "Fallback policy")
    recovery_reversal_dwell_s: float = 0.6
    #: the first this many seconds of the moving obstacles' predicted zones (and of young
    #: moving tracks' current returns) rank with the observed obstacles, not below them, when
    #: a solution is compared with braking (s; 0: every prediction ranks below; docs/design.md,
    #: "Fallback policy"): a person 0.9 m away walking in at 0.8 m/s is at the body within
    #: 0.5 s, which is no longer a guess about the future
    moving_near_term_s: float = 0.5

    def __post_init__(self) -> None:
        o = "safety"
        object.__setattr__(self, "distance_m", _positive(o, "distance_m", self.distance_m))
        object.__setattr__(self, "fallback", _choice(o, "fallback", self.fallback, Fallback))
        rel = _positive(o, "recovery_hysteresis_relative", self.recovery_hysteresis_relative, allow_zero=True)
        if rel >= 1.0:
            raise ValueError(f"safety.recovery_hysteresis_relative must be in [0, 1), got {rel!r}")
        object.__setattr__(self, "recovery_hysteresis_relative", rel)
        object.__setattr__(self, "recovery_hysteresis_m",
                           _positive(o, "recovery_hysteresis_m", self.recovery_hysteresis_m, allow_zero=True))
        object.__setattr__(self, "recovery_reversal_dwell_s",
                           _positive(o, "recovery_reversal_dwell_s", self.recovery_reversal_dwell_s, allow_zero=True))
        object.__setattr__(self, "moving_near_term_s",
                           _positive(o, "moving_near_term_s", self.moving_near_term_s, allow_zero=True))


@dataclass(frozen=True)
class CloudConfig:
    """How the cloud is reduced before solving (see pcmpc.cloud.reduce_cloud).

    reduction_spacing_m: spacing of the greedy point net (0 disables thinning). Every
      dropped point is within this of a kept one, and the constraint is then imposed at
      d_s + spacing against the kept points, so every predicted position still keeps d_s
      from every original point: the guarantee is unchanged, the price is this much
      extra clearance. Points that no admissible trajectory can bring within d_s are
      always dropped (exact).
    max_points: clouds larger than this are refused with ValueError (protects the
      time budget from a misconfigured sensor driver).
    """

    reduction_spacing_m: float = 0.01
    max_points: int = 2_000_000

    def __post_init__(self) -> None:
        o = "cloud"
        spacing = _positive(o, "reduction_spacing_m", self.reduction_spacing_m, allow_zero=True)
        object.__setattr__(self, "reduction_spacing_m", spacing)
        object.__setattr__(self, "max_points", _int_at_least(o, "max_points", self.max_points, 1))


class OuterMethod(str, enum.Enum):
    """Outer loop handling the safety constraints."""

    PENALTY = "penalty"  # quadratic penalty, weight grows by a factor (OpEn's penalty method)
    ALM = "alm"  # augmented Lagrangian with per-pair multipliers on  d_s^2 - |p - o|^2 <= 0


class InnerDirection(str, enum.Enum):
    """Direction of the inner solver (solver.newton; L-BFGS for PANOC only)."""

    LBFGS = "lbfgs"  # L-BFGS on the fixed-point residual (the paper's / OpEn's PANOC)
    NEWTON = "newton"  # exact Hessian on the free inputs (Riccati), Gauss-Newton when indefinite
    GAUSS_NEWTON = "gauss_newton"  # Gauss-Newton Hessian on the free inputs (Riccati)


class InnerSolver(str, enum.Enum):
    """Solver of each penalised subproblem (solver.panoc, solver.pnewton)."""

    PANOC = "panoc"  # PANOC (the paper's), with the direction below
    PROJECTED_NEWTON = "projected_newton"  # projected Newton with an Armijo arc search on psi


@dataclass(frozen=True)
class SolverConfig:
    """An inner solver (projected Newton by default, or the paper's PANOC) inside a penalty
    or augmented-Lagrangian method (outer).

    tolerance: inner stop on the projected-gradient residual (projected Newton:
      |u - Pi(u - grad)|_inf; PANOC: |u - T_gamma(u)|_inf / gamma, its gamma -> 0 limit is
      the same), in units of the cost gradient, for the last inner solve. initial_tolerance: the first inner
      solve's (a penalty that will grow needs no precise solve); each outer iteration
      multiplies it by tolerance_update_factor, down to tolerance. constraint_tolerance_m: the outer loop stops when no predicted
      position is closer than d_s - this to any point. inner: the subproblem solver
      (InnerSolver): PANOC, or projected Newton (Armijo on psi). direction: PANOC's direction
      (InnerDirection): L-BFGS as in the paper, or the structured Newton / Gauss-Newton
      direction on the free inputs. lbfgs_memory: pairs kept by L-BFGS.
    max_inner_iterations / max_outer_iterations: caps. initial_penalty, penalty_update_factor:
      c_0 and the factor c grows by at each outer iteration. time_budget_s: wall-clock budget
      of one solve, enforced inside the inner loop (default: half the 0.1 s sample time).
    neighbor_margin_m: skin of the exact neighbour lists (active-pair bookkeeping): each
      predicted position keeps the points within d_s + this of where its list was built,
      rebuilt once it has moved more than this. Exact for any value; it trades list
      length against rebuilds.
    """

    method: OuterMethod = OuterMethod.PENALTY
    inner: InnerSolver = InnerSolver.PROJECTED_NEWTON
    direction: InnerDirection = InnerDirection.NEWTON
    tolerance: float = 1e-2
    initial_tolerance: float = 1e-1
    tolerance_update_factor: float = 0.1
    constraint_tolerance_m: float = 1e-3
    lbfgs_memory: int = 10
    max_inner_iterations: int = 300
    max_outer_iterations: int = 8
    initial_penalty: float = 1e4
    penalty_update_factor: float = 5.0
    max_penalty: float = 1e9
    time_budget_s: float = 0.05
    neighbor_margin_m: float = 0.3

    def __post_init__(self) -> None:
        o = "solver"
        object.__setattr__(self, "method", _choice(o, "method", self.method, OuterMethod))
        object.__setattr__(self, "inner", _choice(o, "inner", self.inner, InnerSolver))
        object.__setattr__(self, "direction", _choice(o, "direction", self.direction, InnerDirection))
        if self.inner is InnerSolver.PROJECTED_NEWTON and self.direction is InnerDirection.LBFGS:
            raise ValueError("solver.direction must be newton or gauss_newton with solver.inner = projected_newton, "
                             "got 'lbfgs'")
        object.__setattr__(self, "tolerance", _positive(o, "tolerance", self.tolerance))
        object.__setattr__(self, "initial_tolerance", _positive(o, "initial_tolerance", self.initial_tolerance))
        tuf = _positive(o, "tolerance_update_factor", self.tolerance_update_factor)
        if tuf > 1.0:
            raise ValueError(f"solver.tolerance_update_factor must be in (0, 1], got {self.tolerance_update_factor!r}")
        object.__setattr__(self, "tolerance_update_factor", tuf)
        object.__setattr__(
            self, "constraint_tolerance_m", _positive(o, "constraint_tolerance_m", self.constraint_tolerance_m)
        )
        object.__setattr__(self, "lbfgs_memory", _int_at_least(o, "lbfgs_memory", self.lbfgs_memory, 0))
        object.__setattr__(
            self, "max_inner_iterations", _int_at_least(o, "max_inner_iterations", self.max_inner_iterations, 1)
        )
        object.__setattr__(
            self, "max_outer_iterations", _int_at_least(o, "max_outer_iterations", self.max_outer_iterations, 1)
        )
        object.__setattr__(self, "initial_penalty", _positive(o, "initial_penalty", self.initial_penalty))
        factor = _positive(o, "penalty_update_factor", self.penalty_update_factor)
        if factor < 1.0:
            raise ValueError(f"solver.penalty_update_factor must be >= 1, got {self.penalty_update_factor!r}")
        object.__setattr__(self, "penalty_update_factor", factor)
        max_pen = _positive(o, "max_penalty", self.max_penalty)
        if max_pen < self.initial_penalty:
            raise ValueError(
                f"solver.max_penalty ({max_pen}) must be >= solver.initial_penalty ({self.initial_penalty})"
            )
        object.__setattr__(self, "max_penalty", max_pen)
        object.__setattr__(self, "time_budget_s", _positive(o, "time_budget_s", self.time_budget_s))
        object.__setattr__(self, "neighbor_margin_m", _positive(o, "neighbor_margin_m", self.neighbor_margin_m))


@dataclass(frozen=True)
class FilterConfig:
    """Safety-filter mode (``BackupController.filter``): the upstream command u_c is the
    reference (see pcmpc.filter). Diagonal weights, per local axis x, y, z:

    input_weight: Q_u over u_j - u_c, (3,), each > 0 (the deviation is then strictly
      convex: one minimal bend). velocity_weight: the velocity block of Q_x over
      v_j - K_v u_c, (3,), >= 0 (the position block is zero: no place to go); default 0:
      through the model's lag it rewards inputs beyond the command (measured: a 0.5 m/s
      sideways command bent to 0.63 m/s with weight 1), which the speed cap then has to
      take back. input_rate_weight: Q_du over u_j - u_{j-1}, (3,), >= 0 (u_{-1} = the
      last output).
    stop_speed_mps: an output whose horizontal speed is at most this, from an input
      faster than this, is reported as ``stopped`` (m/s, >= 0).
    """

    input_weight: Any = (1.0, 1.0, 1.0)
    velocity_weight: Any = (0.0, 0.0, 0.0)
    input_rate_weight: Any = (0.1, 0.1, 0.1)
    stop_speed_mps: float = 0.05

    def __post_init__(self) -> None:
        o = "filter"
        for name in ("input_weight", "velocity_weight", "input_rate_weight"):
            w = _vector(o, name, getattr(self, name), 3)
            strict = name == "input_weight"
            if any(x < 0 or (strict and x == 0) for x in w):
                raise ValueError(f"{o}.{name} must be {'> 0' if strict else '>= 0'} on every axis, got {list(w)}")
            object.__setattr__(self, name, w)
        object.__setattr__(self, "stop_speed_mps",
                           _positive(o, "stop_speed_mps", self.stop_speed_mps, allow_zero=True))


@dataclass(frozen=True)
class MultiStartConfig:
    """Several starts per control step (pcmpc.multistart; docs/design.md, "Multi-start").

    enabled: solve from the shifted warm start, the brake start and one detour start per
      free sector beside the blocked goal bearing, and keep the best by the fallback
      policy's rank order, then cost; off: the warm start alone.
    max_starts: solves per step at most, the warm start included (>= 1); all of them share
      the step's time budget.
    hysteresis_relative: a solution passing on the other side of the blocking obstacle
      than the one chosen at the last step wins only if its cost is lower than the best
      of the previous side by more than this fraction of it (dimensionless, in [0, 1)).
      Default 0.05: see docs/design.md ("Multi-start", hysteresis) for how it was derived.
    screen_iterations: a detour start first runs this many inner iterations (the first
      penalty only); when its iterate has left the detour's side for the side of a solution
      already solved this step, it is dropped (it slides into that solution's basin), else
      its solve continues from there (>= 0; 0: every detour runs its full solve). Omni
      only. Default 8: see docs/design.md ("Multi-start", screening).
    escape_starts: omni, with moving obstacles and no unseen space within reach, when no
      other start's solution is safe:
      this many more starts, constant full-speed inputs toward the input box's corners
      (more than 4: evenly spaced bearings on its boundary), those best aligned with the
      direction the warm solution flies first (pcmpc.multistart.escape_starts), screened
      like the detours, beyond max_starts, within the step's time budget (>= 0; 0: off).
      Default 2 (the two corners on the side it flees to): see docs/design.md
      ("Multi-start", escape starts).
    """

    enabled: bool = True
    max_starts: int = 4
    hysteresis_relative: float = 0.05
    screen_iterations: int = 8
    escape_starts: int = 2

    def __post_init__(self) -> None:
        o = "multistart"
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ValueError(f"multistart.enabled must be true or false, got {self.enabled!r}")
        object.__setattr__(self, "enabled", bool(self.enabled))
        object.__setattr__(self, "max_starts", _int_at_least(o, "max_starts", self.max_starts, 1))
        h = _positive(o, "hysteresis_relative", self.hysteresis_relative, allow_zero=True)
        if h >= 1.0:
            raise ValueError(f"multistart.hysteresis_relative must be in [0, 1), got {self.hysteresis_relative!r}")
        object.__setattr__(self, "hysteresis_relative", h)
        object.__setattr__(self, "screen_iterations", _int_at_least(o, "screen_iterations", self.screen_iterations, 0))
        object.__setattr__(self, "escape_starts", _int_at_least(o, "escape_starts", self.escape_starts, 0))


@dataclass(frozen=True)
class CostToGoConfig:
    """A cost-to-go beyond the horizon (pcmpc.costtogo; docs/design.md, "Cost-to-go"): the
    terminal cost weight * (D(p_N) - E(p_N))^2, with D the distance to the goal around the
    obstacles of the current cloud (a fast-marching field on a grid around the vehicle) and
    E the straight distance; zero wherever the goal is in straight view.

    enabled: add it on steps where a cluster blocks the straight way to the goal.
    weight: w, cost per m^2 of excess (>= 0). cell_m: the grid's cell (m, > 0).
    margin_m: the grid reaches this far beyond the horizon's reach plus d (m, >= 0).

    long_detours: also add it when the way around is longer than the horizon's reach, if
      the blocking cluster lies inside the grid (seen whole: a concave cluster in front of
      the goal); false: never beyond the reach (the previous rule). A blocking cluster that
      reaches the grid's border with a way around beyond the reach (paper scenario B's
      wall) never gets it: the vehicle stops.

    diff_drive only (pcmpc.ground_terminal): ground_excess: the excess field for the body
    origin too (with enabled). heading_weight: w_h (>= 0, 0: off), the terminal cost
    w_h sin^2((theta_N - phi) / 2) of ending the horizon facing away from the waypoint
    (phi its bearing).
    """

    enabled: bool = True
    weight: float = 100.0
    cell_m: float = 0.1
    margin_m: float = 0.5
    ground_excess: bool = False
    heading_weight: float = 0.0
    long_detours: bool = True

    def __post_init__(self) -> None:
        o = "cost_to_go"
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ValueError(f"cost_to_go.enabled must be true or false, got {self.enabled!r}")
        object.__setattr__(self, "enabled", bool(self.enabled))
        object.__setattr__(self, "weight", _positive(o, "weight", self.weight, allow_zero=True))
        object.__setattr__(self, "cell_m", _positive(o, "cell_m", self.cell_m))
        object.__setattr__(self, "margin_m", _positive(o, "margin_m", self.margin_m, allow_zero=True))
        if not isinstance(self.ground_excess, (bool, np.bool_)):
            raise ValueError(f"cost_to_go.ground_excess must be true or false, got {self.ground_excess!r}")
        object.__setattr__(self, "ground_excess", bool(self.ground_excess))
        object.__setattr__(self, "heading_weight", _positive(o, "heading_weight", self.heading_weight, allow_zero=True))
        if not isinstance(self.long_detours, (bool, np.bool_)):
            raise ValueError(f"cost_to_go.long_detours must be true or false, got {self.long_detours!r}")
        object.__setattr__(self, "long_detours", bool(self.long_detours))


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the backup controller needs.

    horizon_steps: N, the number of inputs u_0..u_{N-1}; the prediction covers
    N * sample_time_s seconds. Default 20 (2 s at 0.1 s), see docs/design.md.
    filter: the safety-filter mode's weights and thresholds (FilterConfig).
    footprint: the vehicle's shape (FootprintConfig): with a footprint, d_s is the
    clearance of the footprint, not of its centre (default: a point, the paper's).
    With a ground model (model.kind diff_drive / ackermann) the ``limits`` section is not
    used (a warning says so when it is not the default): the box is the model's own.
    """

    model: ModelConfig = field(default_factory=ModelConfig)
    weights: WeightsConfig = field(default_factory=WeightsConfig)
    limits: InputLimits = field(default_factory=InputLimits)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    cloud: CloudConfig = field(default_factory=CloudConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    footprint: FootprintConfig = field(default_factory=FootprintConfig)
    multistart: MultiStartConfig = field(default_factory=MultiStartConfig)
    cost_to_go: CostToGoConfig = field(default_factory=CostToGoConfig)
    horizon_steps: int = 20
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        for name, cls in (
            ("model", ModelConfig),
            ("weights", WeightsConfig),
            ("limits", InputLimits),
            ("safety", SafetyConfig),
            ("solver", SolverConfig),
            ("cloud", CloudConfig),
            ("perception", PerceptionConfig),
            ("filter", FilterConfig),
            ("footprint", FootprintConfig),
            ("multistart", MultiStartConfig),
            ("cost_to_go", CostToGoConfig),
        ):
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, cls.from_dict(value) if cls is PerceptionConfig
                                   else _from_dict(cls, value, name))
            elif not isinstance(value, cls):
                raise ValueError(f"{name} must be a {cls.__name__} or a mapping, got {value!r}")
        object.__setattr__(self, "horizon_steps", _int_at_least("controller", "horizon_steps", self.horizon_steps, 2))
        if self.model.is_ground and self.limits != InputLimits():
            # The ground models' box is their own (speed, yaw rate / steering): a per-axis
            # velocity box, lateral and vertical axes included, means nothing for them.
            warnings.warn(
                f"limits (lower_mps={list(self.limits.lower_mps)}, upper_mps={list(self.limits.upper_mps)}) "
                f"is ignored with model.kind = {self.model.kind.value!r}: its input box is "
                f"model.{self.model.kind.value} (speed_min_mps, speed_max_mps, ...)",
                UserWarning, stacklevel=3,
            )


    def replace(self, **changes: Any) -> "ControllerConfig":
        """A copy with some top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (lists, floats, strings), the YAML schema."""
        return _to_plain(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ControllerConfig":
        """Build from the plain-data form; unknown keys are refused by name."""
        return _from_dict(cls, data, "config")


_to_plain = to_plain
_from_dict = dataclass_from_dict


def load_config(path: str | Path) -> ControllerConfig:
    """Read a ControllerConfig from YAML; missing keys take the defaults.

    Raises ValueError naming the file on unreadable YAML or invalid values.
    """
    return load_yaml_config(path, "config", ControllerConfig.from_dict)


def save_config(config: ControllerConfig, path: str | Path) -> None:
    """Write a ControllerConfig as YAML (round-trips through load_config)."""
    save_yaml_config(config, path)
