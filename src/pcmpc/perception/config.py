"""Frozen, validated configuration of the perception layer; plain-data (YAML) in and out.

Units are in the field names; every dataclass validates itself in ``__post_init__`` and
raises ValueError naming the field, the value and what is allowed. The numbers and why
they were chosen: docs/perception.md. ``ControllerConfig.perception`` holds one.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import dataclass_from_dict, load_yaml_config, save_yaml_config, to_plain
from ._validate import choice, int_at_least, positive_float
from .types import FieldOfView

NARROW_VIEW_SLACK = 0.95  # UnknownSpaceConfig.clearance_for: the share of the apex room a narrow view uses

__all__ = [
    "UnknownSpace",
    "ClusterConfig",
    "TrackerConfig",
    "MemoryConfig",
    "UnknownSpaceConfig",
    "PerceptionConfig",
    "load_perception_config",
    "save_perception_config",
]


class UnknownSpace(str, enum.Enum):
    """What the controller may assume about space no beam has seen (now or in memory)."""

    FREE = "free"  # unseen space is free (the paper's, and today's, behaviour)
    AVOID = "avoid"  # predicted positions must stay in observed space
    AUTO = "auto"  # AVOID unless the field of view is the full circle, then FREE

    def resolve(self, fov: FieldOfView) -> "UnknownSpace":
        """FREE or AVOID for a sensor with field of view ``fov``."""
        if self is UnknownSpace.AUTO:
            return UnknownSpace.FREE if fov.is_full_circle else UnknownSpace.AVOID
        return self


@dataclass(frozen=True)
class ClusterConfig:
    """Euclidean segmentation (perception.clusters).

    cluster_gap_m: points closer than this are in the same cluster (m). min_points:
    clusters with fewer points are not tracked (single stray returns).
    """

    cluster_gap_m: float = 0.3
    min_points: int = 3

    def __post_init__(self) -> None:
        object.__setattr__(self, "cluster_gap_m", positive_float("clusters.cluster_gap_m", self.cluster_gap_m))
        object.__setattr__(self, "min_points", int_at_least("clusters.min_points", self.min_points, 1))


@dataclass(frozen=True)
class TrackerConfig:
    """Constant-velocity Kalman tracking of cluster centroids (perception.tracker).

    accel_noise_mps2: sigma_a of the white acceleration driving the velocity; its spectral
      density is q = sigma_a^2 * (1 s), so over t seconds the velocity random-walks with
      std sigma_a * sqrt(t / 1 s) (m/s). measurement_noise_m: std of a centroid measurement
      per axis (m). initial_speed_std_mps: prior velocity std per axis of a new track.
    gate_chi2: Mahalanobis gate on the innovation (chi-square, 2 dof). confirm_hits: hits
      that confirm a track. max_coast_s: a track without a hit for longer is deleted.
    max_moving_radius_m: a track whose cluster extent (max distance from the centroid) is
      larger is static structure (its centroid slides as the view changes).
    moving_speed_mps, moving_chi2: a confirmed small track is moving if |v| > the speed and
      v^T Sigma_v^-1 v > the chi-square (2 dof) threshold. moving_hold_factor: a moving
      track stays moving while its speed exceeds this fraction of moving_speed_mps and its
      Mahalanobis distance this fraction of sqrt(moving_chi2) (hysteresis: a flag that
      flickers at the threshold hands a walker's points to the memory and back).
    line_ratio: a cluster of at least 3 points whose spread across its main axis is below
      this fraction of the spread along it is straight: its centroid's measurement noise
      along the axis is its extent (a window onto a longer surface slides along it; the
      centroid measures only the position across it).
    k_sigma: the predicted position uncertainty radius is k_sigma * sqrt(largest eigenvalue
      of the propagated position covariance).
    release_hits: a moving track's current points leave the static cloud (the prediction
      alone constrains them) only after this many hits; a younger moving track is
      constrained both where it is and where it is predicted to be, so that a static
      object wrongly flagged moving for a few scans stays constrained where it is.
    """

    accel_noise_mps2: float = 0.25
    measurement_noise_m: float = 0.05
    initial_speed_std_mps: float = 1.5
    gate_chi2: float = 13.8
    confirm_hits: int = 3
    max_coast_s: float = 1.0
    max_moving_radius_m: float = 0.6
    moving_speed_mps: float = 0.25
    moving_chi2: float = 9.21
    moving_hold_factor: float = 0.5
    line_ratio: float = 0.2
    k_sigma: float = 2.0
    release_hits: int = 8

    def __post_init__(self) -> None:
        o = "tracker"
        for name in ("accel_noise_mps2", "measurement_noise_m", "initial_speed_std_mps", "gate_chi2",
                     "max_coast_s", "max_moving_radius_m", "moving_chi2", "k_sigma"):
            object.__setattr__(self, name, positive_float(f"{o}.{name}", getattr(self, name)))
        object.__setattr__(self, "moving_speed_mps",
                           positive_float(f"{o}.moving_speed_mps", self.moving_speed_mps, allow_zero=True))
        object.__setattr__(self, "confirm_hits", int_at_least(f"{o}.confirm_hits", self.confirm_hits, 1))
        object.__setattr__(self, "release_hits", int_at_least(f"{o}.release_hits", self.release_hits, 1))
        ratio = positive_float(f"{o}.line_ratio", self.line_ratio, allow_zero=True)
        if ratio >= 1.0:
            raise ValueError(f"{o}.line_ratio must be in [0, 1) (0: no cluster counts as straight), got {ratio!r}")
        object.__setattr__(self, "line_ratio", ratio)
        hold = positive_float(f"{o}.moving_hold_factor", self.moving_hold_factor)
        if hold > 1.0:
            raise ValueError(f"{o}.moving_hold_factor must be in (0, 1] (1: no hysteresis), got {hold!r}")
        object.__setattr__(self, "moving_hold_factor", hold)


@dataclass(frozen=True)
class MemoryConfig:
    """Short-term memory of obstacle points and of observed regions (perception.memory,
    perception.observed).

    memory_s: how long a point / region is remembered (s). point_spacing_m: spacing of the
      point net that bounds the memory (every remembered point is within this of a kept
      one). max_range_m: points farther than this from the vehicle when observed are not
      remembered (m). region_interval_s: observed regions are kept at most this often
      (the newest is always kept), which bounds the union's cost.
    still_speed_mps, still_yaw_rate_radps: below both (between two measurements) the body is
      at rest and remembered points do not age: memory_s counts time in motion
      (perception.memory; odometry does not drift at rest). 0 and 0: points age always.
      Observed regions age with time either way (unknown space stays avoided).
    """

    memory_s: float = 3.0
    point_spacing_m: float = 0.01
    max_range_m: float = 10.0
    region_interval_s: float = 0.5
    still_speed_mps: float = 0.05
    still_yaw_rate_radps: float = 0.05

    def __post_init__(self) -> None:
        o = "memory"
        object.__setattr__(self, "memory_s", positive_float(f"{o}.memory_s", self.memory_s, allow_zero=True))
        object.__setattr__(self, "point_spacing_m",
                           positive_float(f"{o}.point_spacing_m", self.point_spacing_m, allow_zero=True))
        object.__setattr__(self, "max_range_m", positive_float(f"{o}.max_range_m", self.max_range_m))
        object.__setattr__(self, "region_interval_s",
                           positive_float(f"{o}.region_interval_s", self.region_interval_s, allow_zero=True))
        for name in ("still_speed_mps", "still_yaw_rate_radps"):
            object.__setattr__(self, name, positive_float(f"{o}.{name}", getattr(self, name), allow_zero=True))


@dataclass(frozen=True)
class UnknownSpaceConfig:
    """The unknown-space policy and the boundary points that express it (perception.observed).

    unknown: UnknownSpace (free | avoid | auto = avoid unless the field of view is a full
      circle). boundary_spacing_m: spacing of the boundary points (m); every point of the
      observed/unknown boundary is within half of it of a boundary point.
    self_radius_m: the vehicle's own disc, known free (m). max_distance_m: boundary points
      farther than this from the vehicle are not returned (no predicted position reaches
      them within the horizon). clearance_m: the distance d_u every predicted position
      keeps from every boundary point (m) with a field of view of at least 180 degrees;
      a narrower view's is clearance_for(fov), between min_clearance_m and clearance_m.
      Why 0.28 m: with remembered self discs of radius R, each step may gain R - d_u along
      the edge of the view (the new pose's disc joins the union), so a holonomic vehicle
      slides along that edge with its centre only 2 d_u - R from space no sensor has seen:
      at d_u = 0.15 m, R = 0.3 m that is 0, and a 180-degree scanner on a vehicle flying
      along its view's edge touched obstacles just behind it in 9 of 360 runs (safety
      campaign, docs/benchmarks.md); 0.28 m keeps 2 d_u - R = 0.26 m (more than a 0.25 m
      body) and a slide of 0.02 m per step. By the crossing guarantee (perception.observed),
      consecutive predicted positions less than 2 (d_u - spacing / 2) apart cannot cross the
      boundary: with the default spacing 0.1 m, d_u = 0.15 m allows 0.2 m per step, more
      than T_s |v|_max = 0.1 s * 1.41 m/s. The self disc must be at least the clearance
      (the vehicle at rest must not start inside the clearance of its own disc's arc), and
      larger so that a narrow field of view lets it move off the sensor's apex (an 87°
      wedge is narrower than 2 d_u within 0.22 m of the sensor). The disc moves with the
      vehicle, so the solver may plan up to self_radius_m - d_u into unseen space behind
      it: the controller's side-aware check refuses every such prediction (it tests the
      sensor-observed union alone, without the disc), so the vehicle never creeps back.
    min_clearance_m: the least d_u of a narrow field of view (m; see clearance_for).
    remembered_self_discs: whether each remembered region stays united with the self disc
      of the pose it was observed from (the OCP's union; the side-aware check never counts
      a disc). Off, the OCP's union is the sensor-observed union plus the current disc
      alone: with a footprint whose rear covering circle sits at a distance a behind the
      origin and self_radius_m = a + clearance_m, no constrained circle centre may then
      leave the current disc except into sensor-observed space, so the solver cannot plan
      a reverse into space the check refuses (a past disc reaches self_radius_m behind a
      past pose: after any small move back the solver may plan further back, the check
      refuses, and the vehicle brakes, step after step; docs/results_ground.md, "Reverse
      into the blind wedge").
    cloud_bin_rad: for a point cloud (no beams), the field of view is split into bins this
      wide (rad); a bin's nearest point is its return. Make it at least the cloud's angular
      spacing: a bin between two points is unknown space (0.0087 rad = 0.5 degree: a
      depth camera's 640 columns over 87 degrees are 0.14 degree apart). cloud_empty_is_free: a bin without a
      point is free up to the range (a sensor that reports every ray, e.g. a depth image
      projected to the plane) instead of unknown (the default: no data is no free space,
      as in PX4's collision prevention).
    """

    unknown: UnknownSpace = UnknownSpace.AUTO
    boundary_spacing_m: float = 0.1
    self_radius_m: float = 0.3
    max_distance_m: float = 6.0
    clearance_m: float = 0.28
    min_clearance_m: float = 0.15
    cloud_bin_rad: float = 0.0087
    cloud_empty_is_free: bool = False
    remembered_self_discs: bool = True

    def __post_init__(self) -> None:
        o = "unknown_space"
        object.__setattr__(self, "unknown", choice(f"{o}.unknown", self.unknown, UnknownSpace))
        object.__setattr__(self, "boundary_spacing_m", positive_float(f"{o}.boundary_spacing_m", self.boundary_spacing_m))
        object.__setattr__(self, "self_radius_m", positive_float(f"{o}.self_radius_m", self.self_radius_m, allow_zero=True))
        object.__setattr__(self, "max_distance_m", positive_float(f"{o}.max_distance_m", self.max_distance_m))
        object.__setattr__(self, "clearance_m", positive_float(f"{o}.clearance_m", self.clearance_m))
        object.__setattr__(self, "min_clearance_m", positive_float(f"{o}.min_clearance_m", self.min_clearance_m))
        bin_rad = positive_float(f"{o}.cloud_bin_rad", self.cloud_bin_rad)
        if bin_rad > 0.5:
            raise ValueError(f"{o}.cloud_bin_rad must be at most 0.5 rad (bins that wide hide obstacles), "
                             f"got {bin_rad!r}")
        object.__setattr__(self, "cloud_bin_rad", bin_rad)
        for name in ("cloud_empty_is_free", "remembered_self_discs"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{o}.{name} must be true or false, got {getattr(self, name)!r}")
        if self.min_clearance_m > self.clearance_m:
            raise ValueError(f"{o}.min_clearance_m ({self.min_clearance_m}) must be <= {o}.clearance_m "
                             f"({self.clearance_m})")
        if self.min_clearance_m <= 0.5 * self.boundary_spacing_m:
            raise ValueError(f"{o}.min_clearance_m ({self.min_clearance_m}) must exceed half of "
                             f"{o}.boundary_spacing_m ({self.boundary_spacing_m}): points that far apart leave "
                             "gaps to cross")
        if self.self_radius_m < self.clearance_m:
            raise ValueError(f"{o}.self_radius_m ({self.self_radius_m}) must be >= {o}.clearance_m "
                             f"({self.clearance_m}): the vehicle would start inside its own disc's clearance")

    def clearance_for(self, fov: FieldOfView) -> float:
        """The clearance d_u (m) kept from the unknown-space boundary points with this field
        of view. clearance_m for a view of at least 180 degrees. A narrower wedge's edges
        leave the self disc (radius R) at R sin(span / 2) from the wedge's axis, so a
        centre moving out along the axis passes that close to the boundary: d_u =
        0.95 R sin(span / 2) (5 % for estimate noise), clipped to [min_clearance_m,
        clearance_m]. Below R sin(span / 2) an 87-degree camera moves off its apex; at
        0.28 m it never moved (the apex arithmetic assumes the sensor at the body origin;
        an offset sensor's view meets the disc elsewhere, see configs/car.yaml)."""
        half = 0.5 * fov.span_rad
        if half >= 0.5 * np.pi:
            return self.clearance_m
        return float(np.clip(NARROW_VIEW_SLACK * self.self_radius_m * np.sin(half), self.min_clearance_m,
                             self.clearance_m))


_SECTIONS = {
    "clusters": ClusterConfig,
    "tracker": TrackerConfig,
    "memory": MemoryConfig,
    "unknown_space": UnknownSpaceConfig,
}


@dataclass(frozen=True)
class PerceptionConfig:
    """Everything the perception layer needs.

    enabled: run tracking, memory and the unknown-space policy on stamped steps (the
    controller needs stamp_s and position_m for them); False keeps only latency
    compensation.
    time_jump_tolerance_s: a stamp earlier than the last one by more than this is a time
    jump backwards (a looped bag, a restarted simulation): memory and tracks are reset.
    Smaller reorderings are treated as simultaneous.
    """

    enabled: bool = True
    max_points: int = 5000
    clusters: ClusterConfig = field(default_factory=ClusterConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    unknown_space: UnknownSpaceConfig = field(default_factory=UnknownSpaceConfig)
    time_jump_tolerance_s: float = 0.05

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, _from_dict(cls, value, f"perception.{name}"))
            elif not isinstance(value, cls):
                raise ValueError(f"perception.{name} must be a {cls.__name__} or a mapping, got {value!r}")
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ValueError(f"perception.enabled must be true or false, got {self.enabled!r}")
        object.__setattr__(self, "enabled", bool(self.enabled))
        object.__setattr__(self, "max_points", int_at_least("perception.max_points", self.max_points, 100))
        object.__setattr__(self, "time_jump_tolerance_s",
                           positive_float("perception.time_jump_tolerance_s", self.time_jump_tolerance_s,
                                          allow_zero=True))

    def replace(self, **changes: Any) -> "PerceptionConfig":
        """A copy with some top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (floats, ints, strings), the YAML schema."""
        return _to_plain(self)

    @classmethod
    def from_dict(cls, data: Any) -> "PerceptionConfig":
        """Build from the plain-data form; missing keys take defaults, unknown keys are refused."""
        return _from_dict(cls, {} if data is None else data, "perception")


_to_plain = to_plain
_from_dict = dataclass_from_dict


def load_perception_config(path: str | Path) -> PerceptionConfig:
    """Read a PerceptionConfig from YAML (missing keys take defaults); ValueError names the file."""
    return load_yaml_config(path, "perception config", PerceptionConfig.from_dict)


def save_perception_config(config: PerceptionConfig, path: str | Path) -> None:
    """Write a PerceptionConfig as YAML (round-trips through load_perception_config)."""
    save_yaml_config(config, path)
