"""Measurement times and latency compensation for one control step.

Three instants on one monotonic clock (seconds): the cloud's measurement time t_c
(``stamp_s``), the state estimate's time t_o (``odometry_stamp_s``, default t_c) and the
command time t_u (``now_s``, default the later of the two). The controller plans from the
state at t_u: the estimate is propagated from t_o to t_u with the model under the command
being held (``MotionModel.propagate``: ``model.propagate`` for omni; the ground models also
turn, by their yaw rate), and the cloud, taken in the body frame at t_c, is moved
into the body frame at t_u by the vehicle's motion between t_c and t_u (from the pose
history when t_c is older than the estimate, else from the same propagation).

Assumption (omni): yaw does not change over the interval unless the pose history says how
it did (the omni model has no yaw dynamics; the heading is an input of the controller).
The ground models predict the heading change from their yaw rate (diff_drive: w;
ackermann: v tan(delta) / L), and the body frame at t_u is turned by it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ._checks import finite_float

__all__ = ["StepTimes", "step_times", "PoseHistory", "rotation2", "FUTURE_TOLERANCE_S", "MAX_AGE_S", "MAX_STAMP_S"]

#: how far a measurement stamp may lie after the command time (clock skew between a
#: sensor driver and the controller host) before it is refused, s
FUTURE_TOLERANCE_S = 0.005
#: the oldest a measurement may be at the command time, s
MAX_AGE_S = 60.0
#: the largest accepted |stamp| (a clock in seconds, e.g. Unix time ~1.8e9), s
MAX_STAMP_S = 1.0e12


@dataclass(frozen=True)
class StepTimes:
    """cloud_s, odometry_s, command_s: the three instants (s). latency_s = command_s -
    cloud_s (the cloud's age when the command is computed), odometry_age_s = command_s -
    odometry_s; both >= 0."""

    cloud_s: float
    odometry_s: float
    command_s: float

    @property
    def latency_s(self) -> float:
        return max(0.0, self.command_s - self.cloud_s)

    @property
    def odometry_age_s(self) -> float:
        return max(0.0, self.command_s - self.odometry_s)


def step_times(stamp_s, odometry_stamp_s=None, now_s=None) -> StepTimes:
    """Validated StepTimes; a stamp later than the command time by more than
    FUTURE_TOLERANCE_S is refused with ValueError naming it (a stamp from the future means
    a wrong clock, and propagating backwards would hide it), and so is one older than
    MAX_AGE_S (no propagation over that long means anything: the data are stale)."""
    tc = _stamp("stamp_s", stamp_s)
    to = tc if odometry_stamp_s is None else _stamp("odometry_stamp_s", odometry_stamp_s)
    tu = max(tc, to) if now_s is None else _stamp("now_s", now_s)
    for name, t in (("stamp_s", tc), ("odometry_stamp_s", to)):
        if t > tu + FUTURE_TOLERANCE_S:
            raise ValueError(f"{name} = {t!r} is after now_s = {tu!r} (by more than {FUTURE_TOLERANCE_S} s)")
        if tu - t > MAX_AGE_S:
            raise ValueError(f"{name} = {t!r} is {tu - t:.3g} s before now_s = {tu!r}: older than {MAX_AGE_S} s")
    return StepTimes(tc, min(to, tu), tu)


def _stamp(name: str, value) -> float:
    t = finite_float(name, value)
    if abs(t) > MAX_STAMP_S:
        raise ValueError(f"{name} = {t!r} s is beyond +-{MAX_STAMP_S:g} s: not a clock reading")
    return t


class PoseHistory:
    """The last few seconds of estimated poses (t, x, y, yaw), to place an older cloud.

    ``at(t)`` interpolates linearly (yaw along the shorter arc) between the two poses
    around t; None when t is outside the stored span (the caller then extrapolates).
    A stamp earlier than the newest one resets the history first (time jump backwards:
    a looped bag, a restarted simulation).
    """

    def __init__(self, span_s: float = 2.0):
        self.span_s = float(span_s)
        self._q: deque[tuple[float, float, float, float]] = deque()

    def reset(self) -> None:
        self._q.clear()

    @property
    def newest_s(self) -> float | None:
        return self._q[-1][0] if self._q else None

    def add(self, t: float, x: float, y: float, yaw: float) -> bool:
        """Append a pose; returns True when the history was reset (t went backwards)."""
        jumped = bool(self._q) and t < self._q[-1][0]
        if jumped:
            self._q.clear()
        if self._q and t == self._q[-1][0]:
            self._q.pop()
        self._q.append((t, x, y, yaw))
        while self._q and self._q[0][0] < t - self.span_s:
            self._q.popleft()
        return jumped

    def at(self, t: float) -> tuple[float, float, float] | None:
        """(x, y, yaw) at time t, or None outside the stored span."""
        q = self._q
        if not q or t < q[0][0] or t > q[-1][0]:
            return None
        for k in range(len(q) - 1, 0, -1):
            t0, x0, y0, a0 = q[k - 1]
            t1, x1, y1, a1 = q[k]
            if t0 <= t <= t1:
                s = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                d = a1 - a0
                if not math.isfinite(d):
                    # Huge finite yaws of opposite sign (1e308, -1e308: fuzzed input) overflow
                    # the plain difference; the wrapped angles give the same arc. Only then,
                    # so every other input interpolates exactly as before.
                    d = math.remainder(a1, 2.0 * math.pi) - math.remainder(a0, 2.0 * math.pi)
                da = math.remainder(d, 2.0 * math.pi)
                return x0 + s * (x1 - x0), y0 + s * (y1 - y0), a0 + s * da
        t1, x1, y1, a1 = q[-1]
        return x1, y1, a1


def rotation2(yaw: float) -> np.ndarray:
    """R(yaw), shape (2, 2)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])
