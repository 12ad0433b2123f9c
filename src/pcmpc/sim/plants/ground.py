"""The ground plant: the kinematic model held in its plane (a holonomic ground robot)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...config import ModelConfig
from .kinematic import KinematicPlant

__all__ = ["GroundPlant"]


class GroundPlant:
    """A planar vehicle: the paper's first-order model (:class:`KinematicPlant`) with z
    locked at the start height — the velocity reference's z component is ignored and the
    vertical velocity is held at 0, so the vehicle never leaves its plane whatever the
    controller sends. Yaw is constant (a holonomic base; see docs/results_worlds.md for
    what a differential-drive model would need). ``name`` is ``"ground"``."""

    def __init__(self, model=None, **kinematic_options: Any) -> None:
        self._inner = KinematicPlant(model=model if model is not None else ModelConfig(), **kinematic_options)

    @property
    def name(self) -> str:
        return "ground"

    @property
    def model(self):
        return self._inner.model

    @property
    def state(self):
        return self._inner.state

    def reset(self, position_m: Any, velocity_mps: Any = (0.0, 0.0, 0.0), yaw_rad: float = 0.0):
        v = np.array(velocity_mps, dtype=float).reshape(-1)
        if v.shape == (3,):
            v[2] = 0.0
        return self._inner.reset(position_m, v, yaw_rad)

    def step(self, velocity_reference_mps: Any, duration_s: float):
        u = np.array(velocity_reference_mps, dtype=float).reshape(-1)
        if u.shape == (3,):
            u[2] = 0.0  # with v_z = 0 at reset and u_z = 0, the Euler steps keep z exactly
        return self._inner.step(u, duration_s)
