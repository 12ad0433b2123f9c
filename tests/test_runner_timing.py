"""Runner timing (scan period, latency, stamps), odometry errors, truth metrics and the
unseen-space check (coverage) against brute force."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from pcmpc.config import ControllerConfig
from pcmpc.controller import BackupController
from pcmpc.sim.coverage import ObservedScan, points_observed
from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.metrics import run_metrics
from pcmpc.sim.plants import KinematicPlant
from pcmpc.sim.runner import RunConfig, run_closed_loop
from pcmpc.sim.worlds import ConstantVelocity, Disc, MovingObstacle, World, world_from_obstacles

CONFIG = ControllerConfig()
TS = CONFIG.model.sample_time_s


class Recorder:
    """A stand-in controller: records what it gets, sends a scripted velocity and a scripted
    local prediction (N + 1, 3)."""

    def __init__(self, velocity_mps=(0.0, 0.0, 0.0), prediction=None, stamped=True):
        self.config = CONFIG
        self.calls = []
        self.velocity = np.asarray(velocity_mps, dtype=float)
        n = CONFIG.horizon_steps
        self.prediction = np.zeros((n + 1, 3)) if prediction is None else np.asarray(prediction, dtype=float)
        if not stamped:
            self.step = self._step_plain

    def reset(self):
        pass

    def step(self, velocity_mps, waypoint, cloud, *, position_m=None, yaw_rad=0.0, stamp_s=None,
             odometry_stamp_s=None, now_s=None):
        self.calls.append(dict(cloud=cloud, position=np.array(position_m), yaw=yaw_rad, stamp=stamp_s,
                               odom=odometry_stamp_s, now=now_s))
        return self._command()

    def _step_plain(self, velocity_mps, waypoint, cloud, *, position_m=None, yaw_rad=0.0):
        self.calls.append(dict(cloud=cloud, position=np.array(position_m), yaw=yaw_rad))
        return self._command()

    def _command(self):
        solve = SimpleNamespace(solve_time_s=0.0, inner_iterations=0)
        return SimpleNamespace(velocity_mps=self.velocity.copy(), predicted_positions_m=self.prediction.copy(),
                               cloud_size=0, solve=solve, status=SimpleNamespace(value="optimal"))


def _walker_world(x0=8.0, speed=1.0, radius=0.3):
    return World(moving=(MovingObstacle(Disc(radius), ConstantVelocity((x0, 0.0), (-speed, 0.0))),))


def _run(world, ctrl, run, lidar_cfg=None, start=(0.0, 0.0, 0.0), start_yaw=0.0):
    lidar = Lidar(lidar_cfg or LidarConfig(num_beams=360, max_range_m=20.0))
    return run_closed_loop(world, ctrl, KinematicPlant(model=CONFIG.model), lidar, [0, 0, 0], start, run,
                           start_yaw_rad=start_yaw)


@pytest.mark.parametrize("latency", [0.0, 0.05, 0.1, 0.15])
def test_scan_received_at_t_is_the_world_at_t_minus_latency(latency):
    # A walker at x = 8 - t walks at the hovering vehicle (at the origin); beam 180 of a
    # 360-beam scan from -π points along +x. The scan received at t must show the walker
    # where it was at t - latency: range (8 - (t - L)) - 0.3.
    ctrl = Recorder()
    log = _run(_walker_world(), ctrl, RunConfig(duration_s=3.0, scan_latency_s=latency, stuck_window_s=0.0,
                                                stop_at_goal=False))
    assert len(ctrl.calls) == log.steps == 30
    for k, call in enumerate(ctrl.calls):
        t = k * TS
        assert call["now"] == pytest.approx(t) and call["odom"] == pytest.approx(t)
        assert call["stamp"] == pytest.approx(t - latency, abs=1e-9)
        r = call["cloud"].ranges_m[180]
        assert r == pytest.approx(8.0 - (t - latency) - 0.3, abs=1e-9)
    assert log.scan_stamp_s == pytest.approx(log.time_s - latency, abs=1e-9)


def test_scan_period_longer_than_control_period_reuses_the_latest_scan():
    ctrl = Recorder()
    _run(_walker_world(), ctrl, RunConfig(duration_s=1.2, scan_period_s=0.3, stuck_window_s=0.0, stop_at_goal=False))
    stamps = [c["stamp"] for c in ctrl.calls]
    # Scans at 0, 0.3, 0.6, 0.9: each used for three control steps.
    assert stamps == pytest.approx([0.0] * 3 + [0.3] * 3 + [0.6] * 3 + [0.9] * 3, abs=1e-9)
    assert ctrl.calls[4]["cloud"] is ctrl.calls[3]["cloud"]


def test_plant_motion_does_not_depend_on_the_sensor_schedule():
    # Scans inside control intervals are taken from a copy of the plant: the real plant
    # steps whole periods, so an open-loop run is identical for any latency / period.
    world = world_from_obstacles([{"type": "cylinder", "center": [0.0, 30.0], "radius": 0.5}])
    logs = [
        _run(world, Recorder(velocity_mps=(0.3, 0.8, 0.0)),
             RunConfig(duration_s=2.0, scan_latency_s=lat, scan_period_s=per, stuck_window_s=0.0))
        for lat, per in ((0.0, None), (0.05, None), (0.033, 0.025))
    ]
    for lg in logs[1:]:
        np.testing.assert_array_equal(lg.position_m, logs[0].position_m)
    # ... while the scans differ: taken at t_k - 0.05 from the plant copy, the vehicle was
    # farther from the cylinder ahead (+y) than at t_k, by between 0 and 0.1 s of travel.
    lg = logs[1]
    assert np.all(np.diff(lg.scan_stamp_s) == pytest.approx(TS))
    assert np.all(lg.min_lidar_distance_m[1:] > logs[0].min_lidar_distance_m[1:])
    assert np.all(lg.min_lidar_distance_m[1:] < logs[0].min_lidar_distance_m[:-1])


def test_stamps_only_for_controllers_that_take_them():
    plain = Recorder(stamped=False)
    _run(_walker_world(), plain, RunConfig(duration_s=0.3, stuck_window_s=0.0))
    assert "stamp" not in plain.calls[0]
    with pytest.raises(ValueError, match="run.stamped"):
        _run(_walker_world(), Recorder(stamped=False), RunConfig(duration_s=0.3, stamped=True))
    # The real controller of this branch: detection decides, and the run works either way.
    log = _run(_walker_world(x0=20.0), BackupController(CONFIG),
               RunConfig(duration_s=0.3, stuck_window_s=0.0, stop_at_goal=False))
    assert log.steps == 3


def test_odometry_random_walk_statistics():
    # Drift increments are N(0, σ² T_s) per axis: over 600 steps x 3 axes the sample
    # variance of the increments is within 15 % of σ² T_s (chi-square, 1800 dof: ±3.3 %
    # per σ, so 15 % is > 4σ).
    sigma = 0.05
    world = world_from_obstacles([{"type": "cylinder", "center": [0.0, 30.0], "radius": 0.5}])
    ctrl = Recorder()
    log = _run(world, ctrl, RunConfig(duration_s=60.0, stuck_window_s=0.0, stop_at_goal=False, seed=4,
                                      odometry_position_random_walk_m_per_sqrt_s=sigma,
                                      odometry_yaw_random_walk_rad_per_sqrt_s=0.02))
    drift = log.estimate_position_m - log.position_m
    assert np.all(drift[0] == 0.0)
    inc = np.diff(drift, axis=0)
    assert inc.var() == pytest.approx(sigma**2 * TS, rel=0.15)
    yaw_inc = np.diff(log.estimate_yaw_rad - log.yaw_rad)
    assert yaw_inc.var() == pytest.approx(0.02**2 * TS, rel=0.2)
    # Seeded: same seed, same drift.
    again = _run(world, Recorder(), RunConfig(duration_s=60.0, stuck_window_s=0.0, stop_at_goal=False, seed=4,
                                             odometry_position_random_walk_m_per_sqrt_s=sigma,
                                             odometry_yaw_random_walk_rad_per_sqrt_s=0.02))
    np.testing.assert_array_equal(again.estimate_position_m, log.estimate_position_m)


def test_truth_clearances_and_contact():
    # Walker disc r = 0.3 from x = 3 at 1 m/s toward the vehicle (body 0.25) at the origin:
    # centre distance 3 - t, clearance 3 - t - 0.3 - 0.25, contact from t > 2.45.
    ctrl = Recorder()
    log = _run(_walker_world(x0=3.0), ctrl, RunConfig(duration_s=3.0, stuck_window_s=0.0, stop_at_goal=False,
                                                     stop_on_collision=False))
    t = log.time_s
    expected = 3.0 - t - 0.3 - 0.25
    np.testing.assert_allclose(log.moving_clearance_m[:, 0], np.maximum(expected, -0.25), atol=1e-9)
    assert np.array_equal(log.contact, expected < 0)
    assert np.all(np.isinf(log.static_clearance_m))
    m = run_metrics(log)
    assert m["contacts"] == int(np.count_nonzero(expected < 0))
    assert m["collisions"] >= m["contacts"] > 0


def test_start_on_a_walker_is_refused():
    with pytest.raises(ValueError, match="contact"):
        _run(_walker_world(x0=0.3), Recorder(), RunConfig(duration_s=0.3))


def test_unseen_entries_count_predictions_behind_a_forward_sensor():
    # A 180° sensor facing +x in an (almost) empty world sees a half disc of 10 m. A
    # prediction straight ahead (0.25 m steps up to 5 m) is observed; one going backward
    # is not, except the points in the body disc (radius 0.25 m: rows 0 and 1).
    n = CONFIG.horizon_steps
    ahead = np.zeros((n + 1, 3))
    ahead[:, 0] = np.linspace(0.0, 5.0, n + 1)
    back = ahead.copy()
    back[:, 0] *= -1.0
    cfg = LidarConfig.preset("sick_180", max_range_m=10.0)
    run = RunConfig(duration_s=0.5, stuck_window_s=0.0, stop_at_goal=False)
    world = world_from_obstacles([{"type": "cylinder", "center": [0.0, 30.0], "radius": 0.5}])
    la = _run(world, Recorder(prediction=ahead), run, cfg)
    lb = _run(world, Recorder(prediction=back), run, cfg)
    assert np.all(la.unseen_entries == 0)
    # Rows 1..N are at -0.25 m and beyond: row 1 (x = -0.25) is on the body disc edge (counted
    # as observed), rows 2..N (N - 1 points) are behind the sensor.
    assert np.all(lb.unseen_entries == n - 1)
    assert run_metrics(lb)["unseen_entries"] == (n - 1) * lb.steps


def _brute_observed(q, scans, discs):
    out = np.zeros(len(q), dtype=bool)
    for i, p in enumerate(q):
        if any(math.hypot(p[0] - d[0], p[1] - d[1]) <= d[2] for d in discs):
            out[i] = True
            continue
        for s in scans:
            dx, dy = p[0] - s.sensor_pose[0], p[1] - s.sensor_pose[1]
            r = math.hypot(dx, dy)
            beams = s.angle_min_rad + s.angle_increment_rad * np.arange(s.num_beams)
            rel = math.atan2(dy, dx) - s.sensor_pose[2]
            diff = np.angle(np.exp(1j * (rel - beams)))  # wrapped to (-π, π]
            if not s.full_circle:
                # Inside the FOV: the bearing measured from angle_min lies in [0, span].
                from_min = (rel - s.angle_min_rad) % (2 * math.pi)
                if from_min > s.angle_increment_rad * (s.num_beams - 1) + 1e-9 and from_min < 2 * math.pi - 1e-9:
                    continue
            j = int(np.argmin(np.abs(diff)))
            if r <= s.reach_m[j]:
                out[i] = True
                break
    return out


def test_coverage_kernel_against_brute_force_on_random_scans():
    rng = np.random.default_rng(11)
    for trial in range(40):
        scans = []
        for _ in range(int(rng.integers(1, 4))):
            full = bool(rng.random() < 0.3)
            nb = int(rng.integers(3, 60))
            fov = 2 * math.pi if full else rng.uniform(0.3, 5.5)
            inc = fov / nb if full else fov / (nb - 1)
            reach = rng.uniform(0.5, 6.0, nb)
            pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
            scans.append(ObservedScan(0.0, pose, rng.uniform(-math.pi, math.pi) if full else -fov / 2, inc, nb, full,
                                      reach))
        discs = np.array([[rng.uniform(-1, 1), rng.uniform(-1, 1), 0.3]])
        q = rng.uniform(-7, 7, (300, 2))
        got = points_observed(q, scans, discs)
        ref = _brute_observed(q, scans, discs)
        # Ties between two beams at exactly equal angular distance have measure zero.
        assert np.array_equal(got, ref), (trial, np.nonzero(got != ref))


def test_observed_scan_uses_max_range_for_no_return():
    cfg = LidarConfig(num_beams=4, fov_rad=math.pi, max_range_m=5.0)
    s = ObservedScan.from_truth(0.0, (0.0, 0.0, 0.0), cfg, [1.0, math.inf, 2.0, math.inf])
    assert s.reach_m.tolist() == [1.0, 5.0, 2.0, 5.0]
