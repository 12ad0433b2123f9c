"""The first-order velocity model (paper eq. 1-2), its forward-Euler discretisation and
the prediction matrices that make every predicted state affine in the input sequence.

Continuous time, per axis (x, y, z decouple):  p' = v,  v' = (K_v u - v) / tau_v.
Forward Euler with step T_s and alpha = T_s / tau_v:

    p_{k+1} = p_k + T_s v_k
    v_{k+1} = (1 - alpha) v_k + alpha K_v u_k

Indexing (see docs/design.md): inputs u_0 ... u_{N-1}, states x_1 ... x_N; x_0 is the
current state, p_0 = 0 in the local frame. Note p_1 = p_0 + T_s v_0 does not depend on u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ModelConfig

__all__ = ["discrete_matrices", "Prediction", "prediction_matrices", "simulate", "propagate"]


def discrete_matrices(model: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Discrete-time (A, B) for the 6-state [p, v] and 3-input u: shapes (6, 6), (6, 3)."""
    t = model.sample_time_s
    alpha = t / model.time_constant_s
    a = np.eye(6)
    a[0:3, 3:6] = t * np.eye(3)
    a[3:6, 3:6] = (1.0 - alpha) * np.eye(3)
    b = np.zeros((6, 3))
    b[3:6, :] = alpha * model.velocity_gain * np.eye(3)
    return a, b


@dataclass(frozen=True)
class Prediction:
    """Per-axis affine maps of the horizon (identical for x, y, z).

    For j = 1..N and each axis:
        p_j = p_0 + position_from_velocity[j-1] * v_0 + position_from_inputs[j-1, :] @ u[:, axis]
        v_j =       velocity_from_velocity[j-1] * v_0 + velocity_from_inputs[j-1, :] @ u[:, axis]
    Shapes: (N,), (N, N), (N,), (N, N); u has shape (N, 3), m/s.
    """

    position_from_velocity: np.ndarray
    position_from_inputs: np.ndarray
    velocity_from_velocity: np.ndarray
    velocity_from_inputs: np.ndarray

    def positions(self, v0: np.ndarray, u: np.ndarray, p0: np.ndarray | None = None) -> np.ndarray:
        """Predicted positions p_1..p_N, shape (N, 3), metres."""
        p0 = np.zeros(3) if p0 is None else np.asarray(p0, dtype=float)
        return p0 + np.outer(self.position_from_velocity, v0) + self.position_from_inputs @ u

    def velocities(self, v0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Predicted velocities v_1..v_N, shape (N, 3), m/s."""
        return np.outer(self.velocity_from_velocity, v0) + self.velocity_from_inputs @ u


def prediction_matrices(model: ModelConfig, horizon_steps: int) -> Prediction:
    """Build the prediction maps by propagating the scalar (p, v) system."""
    n = int(horizon_steps)
    if n < 1:
        raise ValueError(f"horizon_steps must be >= 1, got {horizon_steps!r}")
    t = model.sample_time_s
    alpha = t / model.time_constant_s
    gain = alpha * model.velocity_gain
    pv = np.zeros(n)
    pu = np.zeros((n, n))
    vv = np.zeros(n)
    vu = np.zeros((n, n))
    p_v0, v_v0 = 0.0, 1.0  # sensitivities of (p_k, v_k) to v_0, starting at k = 0
    p_u = np.zeros(n)
    v_u = np.zeros(n)
    for k in range(n):
        p_v0, v_v0 = p_v0 + t * v_v0, (1.0 - alpha) * v_v0
        p_u, v_u = p_u + t * v_u, (1.0 - alpha) * v_u
        v_u[k] += gain
        pv[k], vv[k] = p_v0, v_v0
        pu[k], vu[k] = p_u, v_u
    return Prediction(pv, pu, vv, vu)


def simulate(model: ModelConfig, v0: np.ndarray, u: np.ndarray, p0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Step the discrete model through u (shape (N, 3)); returns positions and velocities,
    each shape (N + 1, 3), row 0 the initial state."""
    u = np.asarray(u, dtype=float)
    t = model.sample_time_s
    alpha = t / model.time_constant_s
    p = np.zeros((u.shape[0] + 1, 3))
    v = np.zeros((u.shape[0] + 1, 3))
    p[0] = 0.0 if p0 is None else p0
    v[0] = v0
    for k in range(u.shape[0]):
        p[k + 1] = p[k] + t * v[k]
        v[k + 1] = v[k] + alpha * (model.velocity_gain * u[k] - v[k])
    return p, v


def propagate(model: ModelConfig, p0: np.ndarray, v0: np.ndarray, u: np.ndarray, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The model's state after holding the input u for duration_s (latency compensation).

    The interval is split into ceil(duration_s / T_s) equal forward-Euler steps of at most
    T_s (the controller's own discretisation; a whole sample time is exactly one step of
    the prediction). p0, v0, u: (3,) m, m/s, m/s; duration_s >= 0 (0 returns copies).
    Returns (p, v), each (3,).
    """
    p = np.array(p0, dtype=float, copy=True)
    v = np.array(v0, dtype=float, copy=True)
    if duration_s <= 0.0:
        return p, v
    steps = max(1, int(np.ceil(duration_s / model.sample_time_s - 1e-9)))
    h = duration_s / steps
    a = h / model.time_constant_s
    ku = model.velocity_gain * np.asarray(u, dtype=float)
    for _ in range(steps):
        p = p + h * v
        v = v + a * (ku - v)
    return p, v
