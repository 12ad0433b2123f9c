"""A simulated planar (2D) lidar scanning a :class:`pcmpc.sim.worlds.World`.

Frames: the sensor sits at the vehicle position (x, y) and height z + mounting height,
aligned with the vehicle body (x forward, y left). Beam i points at body angle
``angle_min_rad + i * angle_increment_rad``; its world angle adds the vehicle yaw. Ranges
are metres along the beam; the returned :class:`pcmpc.cloud.LaserScan` is in the body
frame, so ``scan.to_points()`` gives body-frame points.

Beam layout: a full circle (``fov_rad == 2π``) has ``num_beams`` beams ``2π / num_beams``
apart, the last one an increment short of ``angle_min_rad + 2π`` (no duplicate beam);
a partial field of view includes both ends, ``fov_rad / (num_beams - 1)`` apart (as
vendors specify e.g. 181 beams over 180°).

Measurement model, per beam: the exact range to the first obstacle seen at the sensor
height, plus Gaussian noise N(0, range_noise_std_m²) (clamped at 0); a return is lost
(``inf``) when it is beyond ``max_range_m`` (before or after noise) or drops out with
probability ``dropout_probability``. Returns shorter than ``min_range_m`` are reported as
measured; ``LaserScan`` treats them as invalid, like a real driver's blind zone. Random
draws come only from the ``numpy.random.Generator`` given to :class:`Lidar`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcmpc._checks import finite_float
from pcmpc.cloud import LaserScan
from pcmpc.sim.worlds import World

__all__ = ["LidarConfig", "Lidar"]

_TWO_PI = 2.0 * math.pi
# fov within this of 2π counts as a full circle (users write 6.2832 or 2*pi).
_FULL_CIRCLE_SLACK_RAD = 1e-6


def _number(name: str, value: Any) -> float:
    return finite_float(f"LidarConfig.{name}", value)


@dataclass(frozen=True)
class LidarConfig:
    """2D lidar parameters (radians, metres). Validated on construction (ValueError).

    num_beams: >= 1 (>= 2 for a partial field of view).
    fov_rad: field of view in (0, 2π].
    angle_min_rad: body angle of beam 0; None -> -fov_rad / 2 (-π for a full circle).
        Resolved to a float on construction.
    max_range_m: finite, > min_range_m.
    min_range_m: >= 0; shorter returns are flagged invalid by LaserScan.
    range_noise_std_m: >= 0, standard deviation of additive Gaussian range noise.
    dropout_probability: in [0, 1], per beam.
    mounting_height_m: added to the vehicle z to get the scan height.
    """

    num_beams: int = 360
    fov_rad: float = _TWO_PI
    angle_min_rad: float | None = None
    max_range_m: float = 10.0
    min_range_m: float = 0.05
    range_noise_std_m: float = 0.0
    dropout_probability: float = 0.0
    mounting_height_m: float = 0.0

    def __post_init__(self) -> None:
        n = self.num_beams
        if isinstance(n, float) and n.is_integer():
            n = int(n)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise ValueError(f"LidarConfig.num_beams must be an integer, got {self.num_beams!r}")
        if n < 1:
            raise ValueError(f"LidarConfig.num_beams must be >= 1, got {n!r}")
        object.__setattr__(self, "num_beams", int(n))
        fov = _number("fov_rad", self.fov_rad)
        if not 0.0 < fov <= _TWO_PI + _FULL_CIRCLE_SLACK_RAD:
            raise ValueError(f"LidarConfig.fov_rad must be in (0, 2π], got {self.fov_rad!r}")
        if fov >= _TWO_PI - _FULL_CIRCLE_SLACK_RAD:
            fov = _TWO_PI
        elif n < 2:
            raise ValueError(f"LidarConfig.num_beams must be >= 2 for a partial field of view (fov_rad={fov}), got {n}")
        object.__setattr__(self, "fov_rad", fov)
        amin = -0.5 * fov if self.angle_min_rad is None else _number("angle_min_rad", self.angle_min_rad)
        object.__setattr__(self, "angle_min_rad", amin)
        rmin = _number("min_range_m", self.min_range_m)
        if rmin < 0:
            raise ValueError(f"LidarConfig.min_range_m must be >= 0, got {self.min_range_m!r}")
        rmax = _number("max_range_m", self.max_range_m)
        if rmax <= rmin:
            raise ValueError(
                f"LidarConfig.max_range_m must be > min_range_m ({rmin}), got {self.max_range_m!r}"
            )
        object.__setattr__(self, "min_range_m", rmin)
        object.__setattr__(self, "max_range_m", rmax)
        std = _number("range_noise_std_m", self.range_noise_std_m)
        if std < 0:
            raise ValueError(f"LidarConfig.range_noise_std_m must be >= 0, got {self.range_noise_std_m!r}")
        object.__setattr__(self, "range_noise_std_m", std)
        p = _number("dropout_probability", self.dropout_probability)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"LidarConfig.dropout_probability must be in [0, 1], got {self.dropout_probability!r}")
        object.__setattr__(self, "dropout_probability", p)
        object.__setattr__(self, "mounting_height_m", _number("mounting_height_m", self.mounting_height_m))

    @property
    def full_circle(self) -> bool:
        return self.fov_rad == _TWO_PI

    @property
    def angle_increment_rad(self) -> float:
        """Angle between consecutive beams, radians (> 0)."""
        if self.full_circle:
            return _TWO_PI / self.num_beams
        return self.fov_rad / (self.num_beams - 1)

    @property
    def angles_rad(self) -> np.ndarray:
        """Body-frame beam angles, shape (num_beams,), radians."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.num_beams)


class Lidar:
    """A 2D lidar with the measurement model of the module docstring.

    rng: the only source of randomness; required when noise or dropouts are enabled, so
    that every simulation is reproducible from its seed."""

    def __init__(self, config: LidarConfig | None = None, rng: np.random.Generator | None = None) -> None:
        config = LidarConfig() if config is None else config
        if not isinstance(config, LidarConfig):
            raise ValueError(f"config must be a LidarConfig, got {type(config).__name__}")
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(
                f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng).__name__}"
            )
        if rng is None and (config.range_noise_std_m > 0 or config.dropout_probability > 0):
            raise ValueError(
                "Lidar: range noise / dropouts need a seeded rng, e.g. Lidar(config, rng=np.random.default_rng(0))"
            )
        self._config = config
        self._rng = rng
        self._angles = config.angles_rad
        self._angles.setflags(write=False)

    @property
    def config(self) -> LidarConfig:
        return self._config

    def scan(self, world: World, position_m: Any, yaw_rad: float = 0.0) -> LaserScan:
        """One revolution from the vehicle at ``position_m`` (3,) = (x, y, z) metres (or (2,),
        z = 0) with heading ``yaw_rad``, against ``world``.

        Returns a body-frame LaserScan with range_min_m / range_max_m from the config;
        beams without a return are ``inf``."""
        if not isinstance(world, World):
            raise ValueError(f"world must be a World, got {type(world).__name__}")
        pos = np.asarray(position_m, dtype=float)
        if pos.shape not in ((2,), (3,)) or not np.isfinite(pos).all():
            raise ValueError(f"position_m must be (x, y, z) or (x, y), finite, got {position_m!r}")
        yaw = float(yaw_rad)
        if not math.isfinite(yaw):
            raise ValueError(f"yaw_rad must be finite, got {yaw_rad!r}")
        cfg = self._config
        z = float(pos[2]) if pos.size == 3 else 0.0
        ranges = world.raycast(pos[:2], self._angles + yaw, cfg.max_range_m, z + cfg.mounting_height_m)
        if cfg.range_noise_std_m > 0:
            hit = np.isfinite(ranges)
            noise = self._rng.normal(0.0, cfg.range_noise_std_m, size=ranges.size)
            ranges = np.where(hit, np.maximum(ranges + noise, 0.0), ranges)
            ranges[ranges > cfg.max_range_m] = math.inf
        if cfg.dropout_probability > 0:
            ranges[self._rng.random(ranges.size) < cfg.dropout_probability] = math.inf
        return LaserScan(
            ranges_m=ranges,
            angle_min_rad=cfg.angle_min_rad,
            angle_increment_rad=cfg.angle_increment_rad,
            range_min_m=cfg.min_range_m,
            range_max_m=cfg.max_range_m,
        )
