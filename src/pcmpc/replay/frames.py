"""What every log reader yields: one :class:`Frame` per recorded scan; :class:`ReplayError`;
:class:`ScanWindow`, the ``start`` / ``max_scans`` selection both readers apply."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ReplayError", "Frame", "ScanWindow"]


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


@dataclass
class ScanWindow:
    """Which of the scans a reader finds it yields: not the first ``start``, and no more
    than ``max_scans`` (None: no limit). The reader calls :meth:`admit` for each scan it
    has found valid, before converting it."""

    start: int = 0
    max_scans: int | None = None
    seen: int = 0
    kept: int = 0

    def admit(self) -> str:
        """'skip' (before ``start``), 'stop' (``max_scans`` already kept) or 'keep'."""
        self.seen += 1
        if self.seen <= self.start:
            return "skip"
        if self.max_scans is not None and self.kept >= self.max_scans:
            return "stop"
        self.kept += 1
        return "keep"
