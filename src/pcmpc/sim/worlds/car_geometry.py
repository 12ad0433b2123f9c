"""What a car-like vehicle needs of a corridor, a turn and a gap, and forward paths of
bounded curvature that prove a world passable ("witness" paths).

The car (:class:`CarShape`) is what the controller keeps d_s from: the covering circles of
its footprint (centres c_m in the body frame about the rear-axle centre, one radius rho,
:class:`pcmpc.footprint.Covering`), a minimum turning radius R_min of the rear-axle
centre, and the safety distance d_s. Derivations (the same formulas are the code below):

* Driving an arc of radius R about the centre O (on the rear-axle line, R to the side), a
  body point at (x, y) stays at the constant distance sqrt(x^2 + (R -+ y)^2) from O; the
  circles therefore sweep the annulus between
  ``r_in(R) = min_m sqrt(x_m^2 + (R - |y_m|)^2) - rho`` and
  ``r_out(R) = max_m sqrt(x_m^2 + (R + |y_m|)^2) + rho``
  (:func:`turn_radii`; both turn directions, the worse of each).
* Straight corridor: the swept width at R_min, ``r_out(R_min) - r_in(R_min)``, plus d_s on
  each side (:func:`straight_width_min_m`): a car that has to correct its heading inside
  the corridor then still has room for a full-lock arc. (Driving exactly straight needs
  only the circles' lateral extent plus d_s each side, :func:`passage_width_min_m`.)
* 90° turn in a corridor of width W whose centre line turns at a vertex V: the witness
  fillets V with an arc of radius R >= R_min tangent to both legs' centre lines. Its centre
  O lies on the inner bisector, R sqrt(2) from V; the inner wall corner lies on the same
  bisector (W / 2) sqrt(2) from V, i.e. (2R - W) / sqrt(2) from O; each outer wall is
  R + W / 2 from O. The circles clear the walls by d_s when
  ``r_out(R) + d_s <= R + W / 2`` and ``r_in(R) - d_s >= (2R - W) / sqrt(2)``, so
  ``W_turn(R) = max(2 (r_out(R) + d_s - R), 2R - sqrt(2) (r_in(R) - d_s), straight)``
  and :func:`turn_width_min_m` takes its minimum over R >= R_min (a grid).
* Gap in a wall, crossed straight: the passage width :func:`passage_width_min_m`.

Witness paths (:func:`sample_path`) are lines and arcs from a start pose; their clearance
against a world (:func:`path_clearance_m`) is the smallest distance from a covering circle
to an obstacle along the sampled poses, minus rho: >= d_s means the controller's own
constraint can hold along a forward path the car can drive at R >= R_min.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = [
    "CarShape",
    "Segment",
    "turn_radii",
    "straight_width_min_m",
    "passage_width_min_m",
    "turn_width_min_m",
    "best_turn_radius_m",
    "sample_path",
    "path_clearance_m",
]

_SQRT2 = math.sqrt(2.0)
#: radius grid step of the turn-width minimisation (m); the minimum is within it
_RADIUS_STEP_M = 0.01
#: the grid spans R_min .. R_min + this (m): wider fillets only need wider corridors
_RADIUS_SPAN_M = 2.0


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"CarShape.{name} must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"CarShape.{name} must be finite and > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class CarShape:
    """A car as the controller sees it (module docstring). circle_offsets_m: (K, 2) centres
    in the body frame (m, x forward, y left, about the rear-axle centre); circle_radius_m:
    rho (m, >= 0); min_turning_radius_m: R_min of the rear-axle centre (m, > 0);
    safety_distance_m: d_s (m, > 0). Raises ValueError naming the field."""

    circle_offsets_m: Any
    circle_radius_m: float
    min_turning_radius_m: float
    safety_distance_m: float

    def __post_init__(self) -> None:
        try:
            c = np.asarray(self.circle_offsets_m, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            raise ValueError(f"CarShape.circle_offsets_m must be (K, 2) numbers, got {self.circle_offsets_m!r}") from None
        if c.shape[0] < 1 or not np.isfinite(c).all():
            raise ValueError(f"CarShape.circle_offsets_m must be (K >= 1, 2) finite, got {self.circle_offsets_m!r}")
        object.__setattr__(self, "circle_offsets_m", tuple((float(a), float(b)) for a, b in c))
        r = self.circle_radius_m
        if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not (math.isfinite(r) and r >= 0):
            raise ValueError(f"CarShape.circle_radius_m must be finite and >= 0, got {r!r}")
        object.__setattr__(self, "circle_radius_m", float(r))
        object.__setattr__(self, "min_turning_radius_m", _positive("min_turning_radius_m", self.min_turning_radius_m))
        object.__setattr__(self, "safety_distance_m", _positive("safety_distance_m", self.safety_distance_m))
        if self.min_turning_radius_m <= float(np.abs(c[:, 1]).max()):
            raise ValueError(f"CarShape.min_turning_radius_m ({self.min_turning_radius_m}) must exceed the circles' "
                             f"lateral offset ({float(np.abs(c[:, 1]).max())})")

    @classmethod
    def from_config(cls, config) -> "CarShape":
        """The car of a ControllerConfig: its footprint's covering, model.ackermann's R_min,
        safety.distance_m. Raises ValueError unless model.kind is ackermann."""
        from ...config import ModelKind

        if config.model.kind is not ModelKind.ACKERMANN:
            raise ValueError(f"model.kind must be ackermann for a car-like scenario set, got {config.model.kind.value!r}")
        cover = config.footprint.covering
        return cls(cover.offsets_m, cover.radius_m, config.model.ackermann.min_turning_radius_m,
                   config.safety.distance_m)

    @property
    def offsets(self) -> np.ndarray:
        """circle_offsets_m as an array (K, 2)."""
        return np.array(self.circle_offsets_m)

    @property
    def lateral_extent_m(self) -> float:
        """max_m |y_m| + rho: the half-width the circles sweep driving straight (m)."""
        return float(np.abs(self.offsets[:, 1]).max()) + self.circle_radius_m


def turn_radii(shape: CarShape, radius_m: float) -> tuple[float, float]:
    """(r_in, r_out) (m) of the annulus the circles sweep on an arc of ``radius_m`` of the
    rear-axle centre, the worse of a left and a right turn (module docstring)."""
    c = shape.offsets
    x, y = c[:, 0], np.abs(c[:, 1])
    r_in = float(np.hypot(x, radius_m - y).min()) - shape.circle_radius_m
    r_out = float(np.hypot(x, radius_m + y).max()) + shape.circle_radius_m
    return r_in, r_out


def passage_width_min_m(shape: CarShape) -> float:
    """Width (m) of a passage the car crosses straight with d_s each side: 2 (extent + d_s)."""
    return 2.0 * (shape.lateral_extent_m + shape.safety_distance_m)


def straight_width_min_m(shape: CarShape) -> float:
    """The narrowest straight corridor of the set (m): swept width at R_min + 2 d_s, and at
    least the straight passage (module docstring)."""
    r_in, r_out = turn_radii(shape, shape.min_turning_radius_m)
    return max(r_out - r_in + 2.0 * shape.safety_distance_m, passage_width_min_m(shape))


def _turn_width_m(shape: CarShape, radius_m: float) -> float:
    r_in, r_out = turn_radii(shape, radius_m)
    d = shape.safety_distance_m
    return max(2.0 * (r_out + d - radius_m), 2.0 * radius_m - _SQRT2 * (r_in - d), passage_width_min_m(shape))


def _radius_grid(shape: CarShape) -> np.ndarray:
    r0 = shape.min_turning_radius_m
    return r0 + np.arange(0.0, _RADIUS_SPAN_M + 1e-9, _RADIUS_STEP_M)


def turn_width_min_m(shape: CarShape) -> tuple[float, float]:
    """(W_min, R) (m): the narrowest corridor whose 90° turn the car takes on a fillet of
    radius R >= R_min with d_s from every wall, and that R (module docstring)."""
    radii = _radius_grid(shape)
    widths = np.array([_turn_width_m(shape, r) for r in radii])
    i = int(np.argmin(widths))
    return float(widths[i]), float(radii[i])


def best_turn_radius_m(shape: CarShape, width_m: float) -> float:
    """The fillet radius R >= R_min (m) that leaves the most clearance beyond d_s in a 90°
    turn of a corridor ``width_m`` wide: the larger of the two margins of the module
    docstring, maximised on the grid. Raises ValueError when no R fits."""
    best_r, best_margin = None, -math.inf
    d = shape.safety_distance_m
    for r in _radius_grid(shape):
        r_in, r_out = turn_radii(shape, r)
        margin = min(r + width_m / 2 - r_out - d, r_in - d - (2 * r - width_m) / _SQRT2,
                     (width_m - passage_width_min_m(shape)) / 2)
        if margin > best_margin:
            best_r, best_margin = float(r), margin
    if best_margin < 0:
        raise ValueError(f"a corridor {width_m:.3f} m wide is narrower than the car's 90° turn needs "
                         f"({turn_width_min_m(shape)[0]:.3f} m)")
    return best_r


@dataclass(frozen=True)
class Segment:
    """A piece of a witness path: ``length_m`` of arc length (> 0) at signed curvature
    ``curvature_pm`` (1/m; 0 a line, > 0 a left turn)."""

    length_m: float
    curvature_pm: float = 0.0

    @classmethod
    def arc(cls, radius_m: float, angle_rad: float) -> "Segment":
        """An arc of ``radius_m`` turning by ``angle_rad`` (> 0 left)."""
        return cls(abs(angle_rad) * radius_m, math.copysign(1.0 / radius_m, angle_rad))


def sample_path(start_pose: Sequence[float], segments: Sequence[Segment], step_m: float = 0.02) -> np.ndarray:
    """Poses (P, 3) [x m, y m, heading rad] every <= ``step_m`` of arc length along the
    segments driven forward from ``start_pose`` (x, y, heading), both ends included."""
    x, y, th = (float(v) for v in start_pose)
    out = [(x, y, th)]
    for seg in segments:
        n = max(1, math.ceil(seg.length_m / step_m))
        ds, k = seg.length_m / n, seg.curvature_pm
        for _ in range(n):
            if k == 0.0:
                x, y = x + ds * math.cos(th), y + ds * math.sin(th)
            else:
                th1 = th + k * ds
                x += (math.sin(th1) - math.sin(th)) / k
                y -= (math.cos(th1) - math.cos(th)) / k
                th = th1
            out.append((x, y, th))
    return np.array(out)


def path_clearance_m(world, poses: np.ndarray, shape: CarShape) -> float:
    """The smallest clearance (m) of the car's covering circles to the world's obstacles
    along ``poses`` (P, 3): min over poses and circles of distance(centre) - rho."""
    p = np.asarray(poses, dtype=float)
    c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
    off = shape.offsets
    cx = p[:, 0:1] + c * off[None, :, 0] - s * off[None, :, 1]
    cy = p[:, 1:2] + s * off[None, :, 0] + c * off[None, :, 1]
    d = world.distance(np.column_stack((cx.ravel(), cy.ravel())))
    return float(np.min(d)) - shape.circle_radius_m
