"""The state estimate the controller receives: true state + white noise + odometry drift.

Per control step k (period T_s), from the true position p, velocity v and yaw ψ:

    p_est = p + n_p + δp_k          n_p ~ N(0, position_noise_std_m² I)
    ψ_est = ψ + n_ψ + δψ_k          n_ψ ~ N(0, yaw_noise_std_rad²)
    v_est = R(δψ_k) v + n_v         n_v ~ N(0, velocity_noise_std_mps² I)

with the drift a random walk, δp_0 = 0, δψ_0 = 0, δp_{k+1} = δp_k + N(0, σ_p² T_s I),
δψ_{k+1} = δψ_k + N(0, σ_ψ² T_s) (σ_p in m/√s, σ_ψ in rad/√s: after time t the drift's
standard deviation is σ √t, as for integrated white velocity noise). The velocity is
turned by the yaw drift because an odometry frame that has rotated reports the velocity
in its own axes. Every draw comes from the one seeded generator, in a fixed order (the
white position and velocity noise first, as before drift existed, so runs without drift
reproduce older runs exactly).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["OdometryModel"]


class OdometryModel:
    """Produces (p_est, v_est, yaw_est) from a RunConfig's noise fields (module docstring)."""

    def __init__(self, config, rng: np.random.Generator) -> None:
        self._cfg = config
        self._rng = rng
        self.drift_position_m = np.zeros(3)
        self.drift_yaw_rad = 0.0

    def estimate(self, position_m: np.ndarray, velocity_mps: np.ndarray, yaw_rad: float):
        """(p_est (3,), v_est (3,), yaw_est) for the true state."""
        cfg, rng = self._cfg, self._rng
        p_est = position_m + rng.normal(0.0, cfg.position_noise_std_m, 3) if cfg.position_noise_std_m else position_m
        v_noise = rng.normal(0.0, cfg.velocity_noise_std_mps, 3) if cfg.velocity_noise_std_mps else None
        v = velocity_mps
        if self.drift_yaw_rad:
            c, s = math.cos(self.drift_yaw_rad), math.sin(self.drift_yaw_rad)
            v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        v_est = v + v_noise if v_noise is not None else v
        if cfg.odometry_position_random_walk_m_per_sqrt_s:
            p_est = p_est + self.drift_position_m
        yaw_est = yaw_rad + self.drift_yaw_rad
        if cfg.yaw_noise_std_rad:
            yaw_est = yaw_est + float(rng.normal(0.0, cfg.yaw_noise_std_rad))
        return p_est, v_est, yaw_est

    def advance(self, duration_s: float) -> None:
        """Let the drift walk on for ``duration_s``."""
        cfg, rng = self._cfg, self._rng
        root = math.sqrt(duration_s)
        if cfg.odometry_position_random_walk_m_per_sqrt_s:
            self.drift_position_m = self.drift_position_m + rng.normal(
                0.0, cfg.odometry_position_random_walk_m_per_sqrt_s * root, 3
            )
        if cfg.odometry_yaw_random_walk_rad_per_sqrt_s:
            self.drift_yaw_rad += float(rng.normal(0.0, cfg.odometry_yaw_random_walk_rad_per_sqrt_s * root))
