"""What every plant shares: the :class:`Plant` protocol, :class:`PlantState`, and the
validation of arguments where they enter a plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..._checks import finite_float, vector

__all__ = ["PlantState", "Plant", "vector3", "finite", "positive_duration", "frozen"]


# --------------------------------------------------------------------------------------
# Boundary validation
# --------------------------------------------------------------------------------------


def vector3(name: str, value: Any) -> np.ndarray:
    """A finite float array of shape (3,), or ValueError naming the argument."""
    return vector(name, value, 3)


finite = finite_float


def positive_duration(value: Any) -> float:
    """``duration_s`` as a finite float > 0, or ValueError."""
    out = finite("duration_s", value)
    if out <= 0.0:
        raise ValueError(f"duration_s must be > 0, got {value!r}")
    return out


def frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only copy, so a returned state cannot be mutated behind the plant's back."""
    out = np.array(arr, dtype=float, copy=True)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------
# Interface
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlantState:
    """Kinematic state of a plant at one instant.

    time_s: simulated time since the last reset, s. position_m: (3,) world frame, m.
    velocity_mps: (3,) world frame, m/s. yaw_rad: heading of the body x axis, rad, in
    [-pi, pi]. The arrays are read-only copies.
    """

    time_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    yaw_rad: float


@runtime_checkable
class Plant(Protocol):
    """What the closed-loop runner drives: hold a velocity reference for a period, read back."""

    def reset(self, position_m: Any, velocity_mps: Any = (0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> PlantState:
        """Restart at time 0 from the given position (m), velocity (m/s), yaw (rad)."""
        ...

    def step(self, velocity_reference_mps: Any, duration_s: float) -> PlantState:
        """Hold the world-frame velocity reference (3,) m/s for duration_s s (one control
        period) and return the state at its end."""
        ...

    @property
    def state(self) -> PlantState: ...

    @property
    def name(self) -> str: ...
