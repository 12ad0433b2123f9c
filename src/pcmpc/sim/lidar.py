"""A simulated planar (2D) lidar scanning a :class:`pcmpc.sim.worlds.World`.

Frames: the sensor sits at its mount pose in the body frame (``mount_x_m``, ``mount_y_m``,
``mount_yaw_rad``; default the vehicle centre, aligned with the body: x forward, y left)
and at height z + mounting height. Beam i points at sensor angle ``angle_min_rad + i *
angle_increment_rad``; its world angle adds the vehicle yaw and the mount yaw. Ranges are
metres along the beam from the sensor; the returned :class:`pcmpc.cloud.LaserScan` is in
the *sensor* frame (as a ROS driver publishes it). With the default mount the sensor frame
is the body frame, so ``scan.to_points()`` gives body-frame points as before;
:meth:`Lidar.body_points` / :meth:`Lidar.body_scan` convert for any mount.

Beam layout: a full circle (``fov_rad == 2π``) has ``num_beams`` beams ``2π / num_beams``
apart, the last one an increment short of ``angle_min_rad + 2π`` (no duplicate beam);
a partial field of view includes both ends, ``fov_rad / (num_beams - 1)`` apart (as
vendors specify e.g. 181 beams over 180°).

Measurement model, per beam: the exact range to the first obstacle seen at the sensor
height, plus Gaussian noise N(0, range_noise_std_m²) (clamped at 0); a return is lost
(``inf``) when it is beyond ``max_range_m`` (before or after noise); a beam drops out with
probability ``dropout_probability`` and then reads ``inf`` (default, as before) or ``NaN``
with ``dropout_as_nan`` (ROS REP 117: +inf = no return within range, NaN = an invalid
measurement; the presets use it). Returns shorter than ``min_range_m`` are reported as
measured; ``LaserScan`` treats them as invalid, like a real driver's blind zone. Random
draws come only from the ``numpy.random.Generator`` given to :class:`Lidar`.

A revolution is instantaneous: every beam sees the world (moving obstacles included) at
the scan's ``time_s`` (no motion distortion within a revolution).

Presets (:data:`LIDAR_PRESETS`, :meth:`LidarConfig.preset`; sources in
``docs/simulation.md``): ``default_360`` (the default, 360 beams, 10 m), ``ust10_270``
(Hokuyo UST-10LX: 270°, 1081 beams 0.25° apart, 0.02-30 m), ``jackal_ust10`` (that
sensor where the BARN Challenge's Jackal carries it: 0.055 m ahead of the base centre,
facing forward), ``car_ust10`` (that sensor on the car of ``configs/car.yaml``, 0.55 m
ahead of the rear-axle centre, facing forward), ``sick_180`` (SICK LMS2xx
family at 0.5°: 180°, 361 beams, 0.05-30 m), ``depth_camera_87`` (an Intel RealSense
D435-class depth camera, 87° horizontal, its 424-column mode projected to a scan, 0.2-10 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcmpc._checks import finite_float
from pcmpc.cloud import LaserScan
from pcmpc.sim.worlds import World

__all__ = ["LidarConfig", "Lidar", "LIDAR_PRESETS"]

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
    mount_x_m, mount_y_m, mount_yaw_rad: the sensor's pose in the body frame.
    dropout_as_nan: a dropped beam reads NaN (REP 117) instead of inf.
    """

    num_beams: int = 360
    fov_rad: float = _TWO_PI
    angle_min_rad: float | None = None
    max_range_m: float = 10.0
    min_range_m: float = 0.05
    range_noise_std_m: float = 0.0
    dropout_probability: float = 0.0
    mounting_height_m: float = 0.0
    mount_x_m: float = 0.0
    mount_y_m: float = 0.0
    mount_yaw_rad: float = 0.0
    dropout_as_nan: bool = False

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "LidarConfig":
        """The preset ``name`` (a key of :data:`LIDAR_PRESETS`) with fields replaced by ``overrides``."""
        if name not in LIDAR_PRESETS:
            raise ValueError(f"unknown lidar preset {name!r}; known: {sorted(LIDAR_PRESETS)}")
        return cls(**{**LIDAR_PRESETS[name], **overrides})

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
        for name in ("mount_x_m", "mount_y_m", "mount_yaw_rad"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))
        if not isinstance(self.dropout_as_nan, (bool, np.bool_)):
            raise ValueError(f"LidarConfig.dropout_as_nan must be a bool, got {self.dropout_as_nan!r}")
        object.__setattr__(self, "dropout_as_nan", bool(self.dropout_as_nan))

    @property
    def mount_is_centred(self) -> bool:
        """The sensor sits at the body origin (it may still be turned by mount_yaw_rad)."""
        return self.mount_x_m == 0.0 and self.mount_y_m == 0.0

    @property
    def angle_max_rad(self) -> float:
        """Sensor angle of the last beam, radians."""
        return self.angle_min_rad + self.angle_increment_rad * (self.num_beams - 1)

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


_DEG = math.pi / 180.0

#: Named sensor configurations (LidarConfig keyword arguments); sources in docs/simulation.md.
LIDAR_PRESETS: dict[str, dict[str, Any]] = {
    # Today's default: a 360° lidar, 1° apart, 10 m.
    "default_360": {},
    # Hokuyo UST-10LX (the BARN Jackal's lidar): 270°, 0.25° -> 1081 beams, 0.02-30 m.
    "ust10_270": dict(num_beams=1081, fov_rad=270.0 * _DEG, min_range_m=0.02, max_range_m=30.0, dropout_as_nan=True),
    # The BARN Challenge's Jackal: the UST-10LX above at its mount, 0.055 m ahead of the
    # base centre (BARN's JACKAL_LASER_OFFSET = -0.065 m from the Jackal's front_mount,
    # which jackal_description puts 0.120 m ahead of base_link), facing forward.
    "jackal_ust10": dict(num_beams=1081, fov_rad=270.0 * _DEG, min_range_m=0.02, max_range_m=30.0, dropout_as_nan=True,
                         mount_x_m=0.055),
    # The same UST-10LX on the car of configs/car.yaml (body 0.9 m from 0.2 m behind the rear
    # axle): on the roof 0.55 m ahead of the rear-axle centre (0.05 m past the front axle,
    # where small car-like platforms such as F1TENTH carry it), facing forward.
    "car_ust10": dict(num_beams=1081, fov_rad=270.0 * _DEG, min_range_m=0.02, max_range_m=30.0, dropout_as_nan=True,
                      mount_x_m=0.55),
    # SICK LMS2xx family at 0.5° resolution: 180° -> 361 beams; 30 m (data sheets: 80 m max,
    # about 30 m at 10 % remission), 0.05 m blind zone (our choice).
    "sick_180": dict(num_beams=361, fov_rad=180.0 * _DEG, min_range_m=0.05, max_range_m=30.0, dropout_as_nan=True),
    # Depth camera (Intel RealSense D435 class): 87° horizontal depth field of view, the
    # 424 x 240 depth mode's 424 columns as beams (depthimage_to_laserscan style), 0.2-10 m.
    "depth_camera_87": dict(num_beams=424, fov_rad=87.0 * _DEG, min_range_m=0.2, max_range_m=10.0,
                            dropout_as_nan=True),
}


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

    def sensor_pose(self, position_m: Any, yaw_rad: float) -> tuple[float, float, float]:
        """World (x, y, yaw) of the sensor for the vehicle at ``position_m`` (2,|3,), ``yaw_rad``."""
        cfg = self._config
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        x = float(position_m[0]) + c * cfg.mount_x_m - s * cfg.mount_y_m
        y = float(position_m[1]) + s * cfg.mount_x_m + c * cfg.mount_y_m
        return x, y, float(yaw_rad) + cfg.mount_yaw_rad

    def scan(self, world: World, position_m: Any, yaw_rad: float = 0.0, *, time_s: float | None = None) -> LaserScan:
        """One revolution from the vehicle at ``position_m`` (3,) = (x, y, z) metres (or (2,),
        z = 0) with heading ``yaw_rad``, against ``world`` at ``time_s`` (seconds; needed
        when the world has moving obstacles).

        Returns a sensor-frame LaserScan (the body frame for the default mount) with
        range_min_m / range_max_m from the config; beams without a return are ``inf``."""
        return self.measure(world, position_m, yaw_rad, time_s=time_s)[0]

    def measure(
        self, world: World, position_m: Any, yaw_rad: float = 0.0, *, time_s: float | None = None
    ) -> tuple[LaserScan, np.ndarray]:
        """:meth:`scan` and the noise-free truth: (scan, true_ranges_m (B,)), the exact range
        of every beam (inf: nothing within max_range_m), before noise and dropouts."""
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
        if cfg.mount_x_m or cfg.mount_y_m or cfg.mount_yaw_rad:
            sx, sy, syaw = self.sensor_pose(pos, yaw)
            origin = np.array([sx, sy])
        else:
            origin, syaw = pos[:2], yaw
        truth = world.raycast(origin, self._angles + syaw, cfg.max_range_m, z + cfg.mounting_height_m, time_s)
        truth.setflags(write=False)
        ranges = truth.copy()
        if cfg.range_noise_std_m > 0:
            hit = np.isfinite(ranges)
            noise = self._rng.normal(0.0, cfg.range_noise_std_m, size=ranges.size)
            ranges = np.where(hit, np.maximum(ranges + noise, 0.0), ranges)
            ranges[ranges > cfg.max_range_m] = math.inf
        if cfg.dropout_probability > 0:
            drop = self._rng.random(ranges.size) < cfg.dropout_probability
            ranges[drop] = math.nan if cfg.dropout_as_nan else math.inf
        scan = LaserScan(
            ranges_m=ranges,
            angle_min_rad=cfg.angle_min_rad,
            angle_increment_rad=cfg.angle_increment_rad,
            range_min_m=cfg.min_range_m,
            range_max_m=cfg.max_range_m,
        )
        return scan, truth

    def body_points(self, scan: LaserScan) -> np.ndarray:
        """The returns of a scan of this lidar in the body frame, (P, 2), metres."""
        pts = scan.to_points()
        cfg = self._config
        if not (cfg.mount_x_m or cfg.mount_y_m or cfg.mount_yaw_rad):
            return pts
        c, s = math.cos(cfg.mount_yaw_rad), math.sin(cfg.mount_yaw_rad)
        out = pts @ np.array([[c, s], [-s, c]]) + np.array([cfg.mount_x_m, cfg.mount_y_m])
        return np.ascontiguousarray(out)

    def body_scan(self, scan: LaserScan) -> LaserScan:
        """A scan of this lidar as a body-frame LaserScan: the beams turned by the mount yaw.
        Only for a centred mount (a shifted sensor's beams do not radiate from the body
        origin); ValueError otherwise."""
        cfg = self._config
        if not cfg.mount_is_centred:
            raise ValueError(
                f"body_scan: the lidar is mounted off-centre ({cfg.mount_x_m}, {cfg.mount_y_m}) m; "
                "use body_points for body-frame points"
            )
        if cfg.mount_yaw_rad == 0.0:
            return scan
        return LaserScan(
            ranges_m=scan.ranges_m,
            angle_min_rad=scan.angle_min_rad + cfg.mount_yaw_rad,
            angle_increment_rad=scan.angle_increment_rad,
            range_min_m=scan.range_min_m,
            range_max_m=scan.range_max_m,
        )
