"""What every log reader yields: one :class:`Frame` per recorded scan; :class:`ReplayError`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ReplayError", "Frame"]


class ReplayError(ValueError):
    """A log that cannot be replayed; the message names the file (and line)."""


@dataclass
class Frame:
    """One recorded scan with the robot's state, in the log's odometry frame.

    t_s: time stamp (s). points: (P, 2) local points (x forward, y left), or None when the
    scan was refused (``error`` says why). position_m (3,), yaw_rad. velocity_mps (3,)
    world-aligned, or None: the replay then differentiates the poses. where: file:line or
    topic#index, for messages.
    """

    t_s: float
    points: np.ndarray | None
    position_m: np.ndarray
    yaw_rad: float
    velocity_mps: np.ndarray | None = None
    error: str | None = None
    where: str = ""
