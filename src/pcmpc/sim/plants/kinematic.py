"""The kinematic plant: the NMPC's own first-order velocity model, stepped with forward Euler."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...config import ModelConfig
from .base import PlantState, finite, frozen, positive_duration, vector3

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """The paper's first-order velocity model, stepped with forward Euler.

    Per axis:  p_{k+1} = p_k + h v_k,   v_{k+1} = v_k + (h / tau_v) (K_v u - v_k) + w_k.

    Step size h: with ``substeps=1`` the model's own sample time T_s, so a step of
    duration T_s is exactly one step of the controller's prediction (``pcmpc.model``);
    a longer duration is split into ceil(duration / T_s) equal steps of at most T_s.
    With ``substeps > 1``, h = duration / substeps (finer Euler, closer to the
    continuous model).

    Process noise: w_k ~ N(0, sigma^2 (h / T_s) I_3) with sigma = velocity_noise_std_mps
    (m/s), i.e. sigma per model sample time T_s, scaled like a random walk so the noise
    per second does not depend on the step size. Noise needs an explicit, seeded
    ``numpy.random.Generator``. Yaw never changes.
    """

    def __init__(
        self,
        model: ModelConfig = ModelConfig(),
        velocity_noise_std_mps: float = 0.0,
        rng: np.random.Generator | None = None,
        substeps: int = 1,
    ) -> None:
        if not isinstance(model, ModelConfig):
            raise ValueError(f"model must be a ModelConfig, got {model!r}")
        sigma = finite("velocity_noise_std_mps", velocity_noise_std_mps)
        if sigma < 0.0:
            raise ValueError(f"velocity_noise_std_mps must be >= 0, got {velocity_noise_std_mps!r}")
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator or None, got {type(rng).__name__}")
        if sigma > 0.0 and rng is None:
            # A hidden default generator would make runs irreproducible.
            raise ValueError("rng must be a seeded numpy.random.Generator when velocity_noise_std_mps > 0")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        self._model = model
        self._sigma = sigma
        self._rng = rng
        self._substeps = int(substeps)
        self._t = 0.0
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._yaw = 0.0

    @property
    def name(self) -> str:
        return "kinematic"

    @property
    def model(self) -> ModelConfig:
        return self._model

    @property
    def state(self) -> PlantState:
        return PlantState(self._t, frozen(self._p), frozen(self._v), self._yaw)

    def reset(self, position_m: Any, velocity_mps: Any = (0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> PlantState:
        """Restart at time 0. position_m, velocity_mps: (3,) world frame; yaw_rad: rad."""
        self._p = vector3("position_m", position_m)
        self._v = vector3("velocity_mps", velocity_mps)
        self._yaw = math.remainder(finite("yaw_rad", yaw_rad), 2.0 * math.pi)
        self._t = 0.0
        return self.state

    def step(self, velocity_reference_mps: Any, duration_s: float) -> PlantState:
        """Hold u = velocity_reference_mps (3,) m/s for duration_s s; Euler as in the class doc."""
        u = vector3("velocity_reference_mps", velocity_reference_mps)
        duration = positive_duration(duration_s)
        ts = self._model.sample_time_s
        if self._substeps > 1:
            n = self._substeps
        else:
            # The 1e-9 guard keeps duration == T_s (up to rounding) at exactly one step.
            n = max(1, math.ceil(duration / ts - 1e-9))
        h = duration / n
        alpha = h / self._model.time_constant_s
        target = self._model.velocity_gain * u
        noise_std = self._sigma * math.sqrt(h / ts)
        p, v = self._p, self._v
        for _ in range(n):
            p = p + h * v  # forward Euler: the position uses the velocity at the start of the step
            v = v + alpha * (target - v)
            if noise_std > 0.0:
                v = v + noise_std * self._rng.standard_normal(3)
        self._p, self._v = p, v
        self._t += duration
        return self.state
