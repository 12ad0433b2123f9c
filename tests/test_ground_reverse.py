"""Reversing a diff-drive base with a 270-degree front lidar (configs/jackal.yaml, reverse
allowed): into space the sensor observed before (now in memory), never into space never seen.

The world is a dead-end corridor 0.84 m wide: the Jackal fits (0.43 m wide, d_s 0.08 m)
but cannot turn on the spot in it (its covering circles reach 0.377 m, plus d_s). The
lidar is simulated here (ray casting against the walls, 1081 beams over 270 degrees,
0.055 m ahead of the base centre), and the plant is the controller's own model. The
truth every prediction is checked against is independent of pcmpc's perception: the
union of every scan's observed sectors so far (brute-force polar test) and of the
footprint rectangles the body has occupied (space it stood in is known free).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pcmpc import BackupController, load_config
from pcmpc.cloud import LaserScan
from pcmpc.command import CommandStatus
from pcmpc.perception import MemoryConfig, Pose2D, UnknownSpaceConfig
from pcmpc.perception.observed import ObservedMemory, ObservedRegion
from pcmpc.perception.pipeline import rear_strip_length_m
from pcmpc.problem import FIRST_CONSTRAINED_STEP

JACKAL = "src/pcmpc/configs/jackal.yaml"
HALF_WIDTH = 0.42  # the corridor's half-width (m)
END_X = 1.5  # its closed end (m)
SENSOR_X = 0.055  # the lidar ahead of the base centre (m)
BEAMS = 1081
FOV = math.radians(270.0)
INC = FOV / (BEAMS - 1)
RANGE_MAX = 10.0
HALF_LENGTH, HALF_BODY = 0.254, 0.215  # the Jackal's rectangle


def _walls() -> np.ndarray:
    """Segments (S, 4) [x0, y0, x1, y1]: the two side walls and the end wall."""
    return np.array([[-6.0, HALF_WIDTH, END_X, HALF_WIDTH], [-6.0, -HALF_WIDTH, END_X, -HALF_WIDTH],
                     [END_X, -HALF_WIDTH, END_X, HALF_WIDTH]])


def _scan(sensor_xy: np.ndarray, sensor_yaw: float) -> np.ndarray:
    """True ranges (BEAMS,) from the sensor pose, inf where no wall is within RANGE_MAX."""
    a = sensor_yaw - 0.5 * FOV + INC * np.arange(BEAMS)
    d = np.column_stack((np.cos(a), np.sin(a)))  # (B, 2)
    w = _walls()
    p0, e = w[:, :2], w[:, 2:] - w[:, :2]  # (S, 2)
    # sensor + t d = p0 + s e  ->  solve per beam and segment
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    q = p0[None] - sensor_xy[None, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (q[..., 0] * e[None, :, 1] - q[..., 1] * e[None, :, 0]) / den
        s = (q[..., 0] * d[:, None, 1] - q[..., 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    r = np.where(ok, t, np.inf).min(axis=1)
    return np.where(r <= RANGE_MAX, r, np.inf)


def _in_scans(q: np.ndarray, scans: list[tuple[np.ndarray, float, np.ndarray]]) -> np.ndarray:
    """Which world points (Q, 2) lie in any scan's observed sectors (the nearest beam's
    bearing within half an increment, no farther than its range or RANGE_MAX)."""
    out = np.zeros(len(q), dtype=bool)
    for sxy, syaw, ranges in scans:
        v = q - sxy
        r = np.hypot(v[:, 0], v[:, 1])
        rel = np.array([math.remainder(b, 2 * math.pi) for b in np.arctan2(v[:, 1], v[:, 0]) - syaw])
        k = np.rint((rel + 0.5 * FOV) / INC).astype(int)
        inside = (k >= 0) & (k < BEAMS) & (np.abs(rel + 0.5 * FOV - k * INC) <= 0.5 * INC + 1e-12)
        reach = np.where(inside, np.minimum(ranges[np.clip(k, 0, BEAMS - 1)], RANGE_MAX), -1.0)
        out |= inside & (r <= reach)
    return out


def _in_bodies(q: np.ndarray, poses: list[tuple[float, float, float]]) -> np.ndarray:
    """Which world points (Q, 2) lie in the footprint rectangle of any pose (x, y, yaw)."""
    out = np.zeros(len(q), dtype=bool)
    for x, y, yaw in poses:
        c, s = math.cos(yaw), math.sin(yaw)
        lx = (q[:, 0] - x) * c + (q[:, 1] - y) * s
        ly = -(q[:, 0] - x) * s + (q[:, 1] - y) * c
        out |= (np.abs(lx) <= HALF_LENGTH + 1e-9) & (np.abs(ly) <= HALF_BODY + 1e-9)
    return out


def _clearance(x: float, y: float, yaw: float) -> float:
    """The footprint rectangle's distance to the walls (m; < 0: contact), from dense wall points."""
    w = _walls()
    pts = np.concatenate([np.linspace(s[:2], s[2:], int(np.hypot(*(s[2:] - s[:2])) / 0.005) + 2) for s in w])
    c, s = math.cos(yaw), math.sin(yaw)
    lx = (pts[:, 0] - x) * c + (pts[:, 1] - y) * s
    ly = -(pts[:, 0] - x) * s + (pts[:, 1] - y) * c
    dx = np.maximum(np.abs(lx) - HALF_LENGTH, 0.0)
    dy = np.maximum(np.abs(ly) - HALF_BODY, 0.0)
    inside = (dx == 0) & (dy == 0)
    return -1.0 if inside.any() else float(np.hypot(dx, dy).min())


def _drive(start_x: float, legs: list[tuple[float, int]], perception: dict | None = None):
    """The shipped Jackal configuration with reverse allowed (-0.5 m/s; a long solver budget:
    outcomes do not depend on the machine; ``perception``: sections replaced) in the corridor from (start_x, 0) facing its
    end; each leg (goal x, steps). Returns (x per step, min footprint clearance, predicted
    positions outside the truth per step, statuses)."""
    cfg = load_config(JACKAL)
    # Reverse allowed (jackal.yaml ships forward only, for the BARN numbers; see there).
    dd = dataclasses.replace(cfg.model.diff_drive, speed_min_mps=-0.5)
    cfg = cfg.replace(solver=dataclasses.replace(cfg.solver, time_budget_s=10.0),
                      model=dataclasses.replace(cfg.model, diff_drive=dd))
    if perception:
        cfg = cfg.replace(perception=cfg.perception.replace(**perception))
    ctrl = BackupController(cfg)
    model = ctrl.model
    pos, yaw, ch, vel = np.array([start_x, 0.0, 0.0]), 0.0, np.zeros(2), np.zeros(3)
    scans, bodies, xs, outside, statuses = [], [], [], [], []
    clearance = math.inf
    k = 0
    for goal_x, steps in legs:
        for _ in range(steps):
            c, s = math.cos(yaw), math.sin(yaw)
            sensor = pos[:2] + SENSOR_X * np.array([c, s])
            ranges = _scan(sensor, yaw)
            scans.append((sensor, yaw, ranges))
            bodies.append((pos[0], pos[1], yaw))
            scan = LaserScan(ranges, -0.5 * FOV, INC, 0.05, RANGE_MAX)
            cmd = ctrl.step(vel, [goal_x, 0.0, 0.0], scan, position_m=pos, yaw_rad=yaw, yaw_rate_radps=ch[1],
                            stamp_s=0.1 * k, sensor_pose=(SENSOR_X, 0.0, 0.0))
            k += 1
            P = cmd.predicted_positions_m[FIRST_CONSTRAINED_STEP:, :2] @ np.array([[c, s], [-s, c]]) + pos[:2]
            known = _in_scans(P, scans) | _in_bodies(P, bodies)
            outside.append(int((~known).sum()))
            statuses.append(cmd.status)
            nxt = model.propagate(vel, yaw, ch, cmd.inputs_mps[0], cfg.model.sample_time_s)
            pos, yaw, ch, vel = pos + nxt.offset_m, nxt.yaw_rad, nxt.channels, nxt.velocity_mps
            clearance = min(clearance, _clearance(pos[0], pos[1], yaw))
            xs.append(pos[0])
    return np.array(xs), clearance, np.array(outside), statuses


def test_reverses_out_of_a_dead_end_into_space_it_observed_driving_in():
    # In forward toward the end, then the waypoint behind (the gap planner's, once the
    # pocket is found to be closed): turning is infeasible, so the way out is backwards,
    # through space the lidar saw while the base drove in (it was ahead then), now behind
    # it in the blind wedge.
    legs = [(1.1, 40), (-0.6, 80)]
    xs, clearance, outside, statuses = _drive(-1.0, legs)
    assert xs[39] > 0.3  # it drove in
    assert xs[-1] < -0.15, xs[-1]  # and backed out over 0.45 m
    assert int(outside.sum()) == 0  # never a predicted position in space never seen
    assert clearance > 0.0
    assert sum(st is CommandStatus.FALLBACK for st in statuses) <= 3
    # The mechanism: with the earlier perception settings (3 s of memory, every
    # remembered region with its 0.3 m self disc) the OCP plans backwards into the discs,
    # the side-aware check refuses it, and the base brakes step after step in the pocket.
    old = dict(memory=MemoryConfig(), unknown_space=UnknownSpaceConfig(clearance_m=0.15))
    xs, _, outside, statuses = _drive(-1.0, [(1.1, 40), (-0.6, 40)], old)
    assert int(outside.sum()) == 0
    assert sum(st is CommandStatus.FALLBACK for st in statuses[40:]) >= 20
    assert xs[-1] > 0.1


def test_never_reverses_into_space_never_seen():
    # Started 0.6 m before the end, facing it: nothing behind the base has ever been
    # observed. With the waypoint behind it must not back up beyond its own body
    # (the rear covering circle's centre, 0.127 m), whatever the cost.
    xs, clearance, outside, _ = _drive(0.6, [(-0.6, 50)])
    assert int(outside.sum()) == 0
    assert xs.min() >= 0.6 - 0.127 - 0.01, xs.min()
    assert clearance > 0.0


def test_rear_strip_only_where_the_ocp_gives_the_rear_circle_no_room():
    # perception.pipeline.rear_strip_length_m: the Jackal's rear circle 0.127 m behind
    # the origin, d_u = 0.15: self radius 0.277 and no remembered discs -> 0.127; a larger
    # disc (the circle could move back into it, and so creep) or remembered discs -> 0.
    us = UnknownSpaceConfig(self_radius_m=0.277, remembered_self_discs=False, clearance_m=0.15)
    assert rear_strip_length_m(0.127, us) == pytest.approx(0.127)
    assert rear_strip_length_m(0.127, us.__class__(self_radius_m=0.3, remembered_self_discs=False, clearance_m=0.15)) == 0.0
    assert rear_strip_length_m(0.127, us.__class__(self_radius_m=0.277, clearance_m=0.15)) == 0.0
    assert rear_strip_length_m(0.0, us) == 0.0
    cfg = load_config(JACKAL)
    assert BackupController(cfg)._rear_strip_m() == pytest.approx(0.127)
    assert BackupController()._rear_strip_m() == 0.0  # omni: unchanged
    # ackermann: the origin need not move along its heading (no strip)
    ack = cfg.replace(model=dataclasses.replace(cfg.model, kind="ackermann"))
    assert BackupController(ack)._rear_strip_m() == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_memory_without_remembered_discs(seed):
    # A region observed at pose A and queried from pose B: with remembered discs (the
    # default) A's self disc is in the union, without them only the sensor's sectors and
    # the current disc are; the boundary samples then lie on that union's boundary
    # (a point just outside each sample along its normal is outside, just inside is in).
    rng = np.random.default_rng(seed)
    n = 271
    ranges = rng.uniform(1.0, 3.0, n)
    scan = LaserScan(ranges, -0.75 * math.pi, 1.5 * math.pi / (n - 1), 0.05, 5.0)
    region = ObservedRegion.from_scan(scan, sensor_pose=Pose2D(SENSOR_X, 0.0, 0.0))
    a = Pose2D(0.0, 0.0, 0.0)
    b = Pose2D(float(rng.uniform(0.3, 0.6)), float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.3, 0.3)))
    rho = 0.277
    behind_a = np.array([[-0.2, 0.0]])  # in A's self disc, in the sensor's blind wedge
    q = b.inverse().apply(behind_a)
    for discs, expect in ((True, True), (False, False)):
        us = UnknownSpaceConfig(self_radius_m=rho, remembered_self_discs=discs, clearance_m=0.15)
        mem = ObservedMemory(MemoryConfig(memory_s=5.0), us)
        mem.add(region, a, 0.0)
        mem.add(region, b, 0.1)
        if np.hypot(*q[0]) > rho:  # outside B's current disc
            assert bool(mem.contains(q, b, rho)[0]) is expect
        bd = mem.boundary(b)
        eps = 1e-4
        inner = mem.contains(bd.points_m - eps * bd.normals, b, rho)
        outer = mem.contains(bd.points_m + eps * bd.normals, b, rho)
        assert inner.mean() > 0.97 and (~outer).mean() > 0.97, (discs, inner.mean(), outer.mean())
