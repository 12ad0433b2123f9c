"""Sensor timing for the closed loop: when scans are taken, when they are delivered.

Model (all on the simulation clock, seconds; the run starts at t = 0 with the vehicle at
rest at its start pose, where it also was at any earlier time):

* scans are taken at ``s_j = phase + j * period`` (every integer j), each an
  instantaneous revolution of the world at ``s_j`` from the vehicle's true pose at ``s_j``;
* a scan taken at ``s_j`` is delivered at ``s_j + latency`` and stamped ``s_j``;
* at a control time ``t`` the controller gets the latest delivered scan, i.e. the one
  with the largest ``s_j <= t - latency``, reused until a newer one arrives.

The default phase is ``-latency``: with ``period`` equal to the control period every
control step then receives a fresh scan exactly ``latency`` old; with no latency it is
today's loop (a scan at every control step, taken at that step). A scan time inside a
control interval is served by a copy of the plant stepped from the interval's start
under the held command (:func:`copy.deepcopy`), so the real plant always steps whole
control periods and the physics does not depend on the sensor schedule.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..cloud import LaserScan
from .coverage import ObservedScan

__all__ = ["ScanSchedule", "TakenScan", "SensorPipeline"]

# Two times closer than this are one instant (control and scan times are sums of floats).
TIME_EPS_S = 1e-9


@dataclass(frozen=True)
class ScanSchedule:
    """period_s > 0, latency_s >= 0, phase_s (time of scan j = 0). Validated by RunConfig."""

    period_s: float
    latency_s: float
    phase_s: float

    def time_s(self, j: int) -> float:
        return self.phase_s + j * self.period_s

    def first_index(self) -> int:
        """Index of the scan delivered last at or before t = 0."""
        return int(math.floor((-self.latency_s - self.phase_s) / self.period_s + TIME_EPS_S))


@dataclass(frozen=True, eq=False)
class TakenScan:
    """One scan: time_s (the stamp); vehicle_position_m (3,), vehicle_yaw_rad: the true
    pose at time_s; scan: sensor-frame LaserScan; controller_input: what the controller
    gets (a body-frame LaserScan for a centred sensor, else body-frame points (P, 2));
    body_points_m (P, 2); observed: the truly observed region (coverage check)."""

    time_s: float
    vehicle_position_m: np.ndarray
    vehicle_yaw_rad: float
    scan: LaserScan
    controller_input: Any
    body_points_m: np.ndarray
    observed: ObservedScan

    def points_world_m(self) -> np.ndarray:
        """The returns in the world frame (true pose at the scan time), (P, 2)."""
        c, s = math.cos(self.vehicle_yaw_rad), math.sin(self.vehicle_yaw_rad)
        return self.body_points_m @ np.array([[c, -s], [s, c]]).T + self.vehicle_position_m[:2]


class SensorPipeline:
    """Takes scans on the schedule and delivers them after the latency (module docstring)."""

    def __init__(self, world, lidar, schedule: ScanSchedule) -> None:
        self._world = world
        self._lidar = lidar
        self._schedule = schedule
        self._next = schedule.first_index()
        self._pending: deque[TakenScan] = deque()
        self.latest: TakenScan | None = None

    def _take(self, time_s: float, position_m: np.ndarray, yaw_rad: float) -> None:
        lidar = self._lidar
        t = time_s if self._world.has_moving else None
        scan, truth = lidar.measure(self._world, position_m, yaw_rad, time_s=t)
        cfg = lidar.config
        body = lidar.body_points(scan)
        ctrl_in = lidar.body_scan(scan) if cfg.mount_is_centred else body
        observed = ObservedScan.from_truth(time_s, lidar.sensor_pose(position_m, yaw_rad), cfg, truth)
        self._pending.append(TakenScan(time_s, np.array(position_m, dtype=float), float(yaw_rad), scan, ctrl_in,
                                       body, observed))

    def take_due(self, now_s: float, position_m: np.ndarray, yaw_rad: float) -> None:
        """Take every scan due at or before ``now_s`` from this pose (the start pose at
        t = 0 for scans at t <= 0; the current pose when a scan time is a control time)."""
        while self._schedule.time_s(self._next) <= now_s + TIME_EPS_S:
            s = self._schedule.time_s(self._next)
            # A scan at a control time carries that time exactly (no 1e-15 s stamp "in the future").
            self._take(now_s if abs(s - now_s) <= TIME_EPS_S else s, position_m, yaw_rad)
            self._next += 1

    def take_within(self, start_s: float, duration_s: float, plant, command_mps: np.ndarray) -> None:
        """Take the scans strictly inside (start_s, start_s + duration_s) from copies of
        ``plant`` (state at start_s) stepped under ``command_mps``."""
        end = start_s + duration_s - TIME_EPS_S
        while self._schedule.time_s(self._next) < end:
            s = self._schedule.time_s(self._next)
            probe = copy.deepcopy(plant)
            st = probe.step(command_mps, s - start_s)
            self._take(s, st.position_m, st.yaw_rad)
            self._next += 1

    def deliver(self, now_s: float) -> list[TakenScan]:
        """Deliver the scans whose latency has elapsed at ``now_s``; returns them (oldest
        first) and updates ``latest``."""
        out = []
        lat = self._schedule.latency_s
        while self._pending and self._pending[0].time_s + lat <= now_s + TIME_EPS_S:
            self.latest = self._pending.popleft()
            out.append(self.latest)
        return out
