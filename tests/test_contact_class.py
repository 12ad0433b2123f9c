"""The safety campaign's contact classes (pcmpc.sim.batch.safety.classify_contact) on
scripted runs whose geometry decides the class: a constant-velocity stub drives the
kinematic plant, walkers follow fixed paths, and the expected class, speed and time in
view follow from that geometry (derived next to each case)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcmpc.config import ControllerConfig
from pcmpc.sim.batch.safety import CONTACT_AT_REST_MPS, CONTACT_SEEN_WINDOW_S, classify_contact
from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.plants import KinematicPlant
from pcmpc.sim.runner import RunConfig, Termination, run_closed_loop
from pcmpc.sim.worlds import Disc, MovingObstacle, WaypointPath, World, world_from_obstacles
from test_batch_reporting import ConstantVelocityController

CFG = ControllerConfig()


def _run(world, u, lidar_cfg=None, duration_s=10.0):
    lidar = Lidar(lidar_cfg or LidarConfig(), np.random.default_rng(0))
    log = run_closed_loop(world, ConstantVelocityController(u, CFG), KinematicPlant(CFG.model), lidar,
                          np.array([20.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]),
                          RunConfig(duration_s=duration_s, body_radius_m=0.25, stuck_window_s=0.0))
    return log, lidar


def _walker(times, points):
    return MovingObstacle(Disc(0.3), WaypointPath(np.array(times, float), np.array(points, float)), name="w")


def test_static_contact():
    # Driving at 1 m/s into a wall 2 m ahead: the static world is touched, at speed.
    world = world_from_obstacles([{"type": "wall", "start": [2.0, -5.0], "end": [2.0, 5.0], "thickness": 0.1}])
    log, lidar = _run(world, [1.0, 0.0, 0.0])
    assert log.termination is Termination.COLLISION
    c = classify_contact(log, lidar.config.fov_rad)
    assert c["contact_with"] == "static" and c["contact_class"] == "static"
    assert c["contact_speed_mps"] > 0.9  # within 2 m of rest under a 0.5 s lag: 1 - e^-4 of 1 m/s


def test_a_walker_walking_into_a_vehicle_at_rest():
    # The vehicle holds still (u = 0); a walker starts 3 m ahead and walks at 1 m/s toward
    # it: contact when the centres are 0.55 m apart, at t = 2.45 s; a 360-degree sensor
    # saw the walker the whole last second.
    world = World().with_moving((_walker([0.0, 3.0], [[3.0, 0.0], [0.0, 0.0]]),))
    log, lidar = _run(world, [0.0, 0.0, 0.0])
    assert log.termination is Termination.COLLISION
    c = classify_contact(log, lidar.config.fov_rad)
    assert c["contact_with"] == "walker" and c["contact_class"] == "walker_at_rest"
    assert c["contact_speed_mps"] < CONTACT_AT_REST_MPS
    assert c["contact_seen_s"] == pytest.approx(CONTACT_SEEN_WINDOW_S)


def test_a_walker_from_behind_a_180_degree_view():
    # Flying +x at 0.5 m/s with a 180-degree scanner facing +x; a walker 3 m behind runs
    # after it at 1.5 m/s: it closes at about 1 m/s, always at bearing 180 degrees (never
    # within +-90): unseen, the vehicle moving.
    world = World().with_moving((_walker([0.0, 10.0], [[-3.0, 0.0], [12.0, 0.0]]),))
    log, lidar = _run(world, [0.5, 0.0, 0.0], LidarConfig.preset("sick_180"))
    assert log.termination is Termination.COLLISION
    c = classify_contact(log, lidar.config.fov_rad)
    assert c["contact_class"] == "walker_unseen" and c["contact_seen_s"] == 0.0
    assert c["contact_speed_mps"] == pytest.approx(0.5, abs=0.02)  # at its steady speed by then
    # the same run with a 360-degree sensor: seen, so the controller's own
    assert classify_contact(log, 2.0 * math.pi)["contact_class"] == "walker_moving"


def test_driving_into_a_standing_walker():
    # A walker stands 3 m ahead (a one-point path: it holds its pose); the vehicle drives
    # into it at 1 m/s: the vehicle's contact, the walker in view throughout.
    world = World().with_moving((_walker([0.0], [[3.0, 0.0]]),))
    log, lidar = _run(world, [1.0, 0.0, 0.0])
    c = classify_contact(log, lidar.config.fov_rad)
    assert c["contact_with"] == "walker" and c["contact_class"] == "walker_moving"
    assert c["contact_seen_s"] == pytest.approx(CONTACT_SEEN_WINDOW_S) and c["contact_speed_mps"] > 0.9


def test_no_contact_no_class():
    log, lidar = _run(World(), [0.0, 0.0, 0.0], duration_s=1.0)
    assert log.termination is not Termination.COLLISION
    assert set(classify_contact(log, lidar.config.fov_rad).values()) == {None}
