"""Scenario files: the real-world extensions of the schema (walkers, pedestrians, lidar
presets, timing, base inheritance) and the built-in scenarios that use them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pcmpc.config import ControllerConfig, SolverConfig
from pcmpc.controller import BackupController
from pcmpc.sim.lidar import Lidar
from pcmpc.sim.metrics import run_metrics
from pcmpc.sim.plants import KinematicPlant
from pcmpc.sim.runner import run_closed_loop
from pcmpc.sim.scenario import builtin_scenarios, load_scenario

ZARA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "pedestrians" / "crowds_zara01.txt"


def test_every_builtin_scenario_loads():
    names = builtin_scenarios()
    for required in ("walker_head_on", "walker_offset", "crowd_crossing", "pillars_turn_back",
                     "A_270", "B_180", "C_camera87"):
        assert required in names
    for name, path in names.items():
        s = load_scenario(path)
        assert s.name == name


def test_derived_paper_scenarios_keep_the_geometry_and_change_the_sensor():
    a, a270, a87 = (load_scenario(builtin_scenarios()[n]) for n in ("A", "A_270", "A_camera87"))
    np.testing.assert_array_equal(a270.world.circles, a.world.circles)
    np.testing.assert_array_equal(a270.goal.position_m, a.goal.position_m)
    assert (a270.lidar.num_beams, a87.lidar.num_beams) == (1081, 424)
    assert a87.lidar.fov_rad == pytest.approx(math.radians(87.0))
    assert a270.run.coverage_memory_s == 3.0 and a270.expect == "safe"


def test_walker_scenarios():
    head = load_scenario(builtin_scenarios()["walker_head_on"])
    (w,) = head.world.moving.obstacles
    # 7 m on +x, 1.2 m/s toward the set-point (0, 0).
    assert w.pose_at(0.0)[:2] == pytest.approx((7.0, 0.0))
    assert w.pose_at(7.0 / 1.2)[:2] == pytest.approx((0.0, 0.0))
    assert head.run.stop_at_goal is False
    crowd = load_scenario(builtin_scenarios()["crowd_crossing"])
    assert len(crowd.world.moving) == 10
    poses, _ = crowd.world.moving.poses_at(0.0)
    assert np.all(np.hypot(poses[:, 0], poses[:, 1]) > 0.25 + 1.0 + 0.25)


def _write(tmp_path, text):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    return f


def test_schema_timing_presets_and_errors(tmp_path):
    f = _write(tmp_path, """
base: A
lidar: {preset: sick_180, mount_x_m: -0.065}
scan_period_s: 0.05
scan_latency_s: 0.1
odometry_yaw_random_walk_rad_per_sqrt_s: 0.01
walkers:
  - {generator: random, n: 3, seed: 5, area_m: [-4, 4, 1, 6]}
obstacles: [{type: cylinder, center: [0, 2.5], radius: 0.5},
            {type: disc, radius: 0.3, start: [3, 3], velocity: [-1, 0]}]
""")
    s = load_scenario(f)
    assert s.name == "s" and s.lidar.num_beams == 361 and s.lidar.mount_x_m == -0.065
    assert (s.run.scan_period_s, s.run.scan_latency_s) == (0.05, 0.1)
    assert len(s.world.moving) == 4 and len(s.world.circles) == 1
    for text, match in [
        ("base: A\nwalkers: [{generator: swarm, n: 3}]", "generator"),
        ("base: A\nwalkers: [{generator: crowd, n: 3, area_m: [0, 1, 0, 1]}]", "missing key"),
        ("base: A\nwalkers: [{generator: toward, target: [0, 0], speed_mps: 1, start_distance_m: 3, pace: 2}]",
         "unknown key"),
        ("base: A\nlidar: {preset: nope}", "unknown lidar preset"),
        ("base: A\nscan_latency_s: -0.1", "scan_latency_s"),
        ("base: A\nexpect: maybe", "expect"),
        ("base: nowhere", "neither a built-in"),
    ]:
        with pytest.raises(ValueError, match=match):
            load_scenario(_write(tmp_path, text))


def test_pedestrians_in_a_scenario(tmp_path):
    if not ZARA.is_file():
        pytest.skip(f"{ZARA} not found (external test data under ../shared/data)")
    f = _write(tmp_path, f"""
start_m: [7.0, 1.0, 1.0]
goal: {{position_m: [7.0, 1.0, 1.0]}}
obstacles: []
pedestrians: {{file: {ZARA}, radius_m: 0.3}}
""")
    s = load_scenario(f)
    assert len(s.world.moving) == 148 and s.world.moving.obstacles[0].shape.radius_m == 0.3


def test_walker_scenario_runs_headless_with_truth_metrics():
    s = load_scenario(builtin_scenarios()["walker_offset"])
    cfg = ControllerConfig(solver=SolverConfig(time_budget_s=10.0))
    run = s.with_overrides(duration_s=3.0).run
    log = run_closed_loop(s.world, BackupController(cfg), KinematicPlant(model=cfg.model), Lidar(s.lidar),
                          s.waypoint_source(), s.start_m, run, start_yaw_rad=s.start_yaw_rad)
    m = run_metrics(log)
    assert log.moving_clearance_m.shape == (log.steps, 1) and log.moving_names == ("walker_0",)
    # At t = 0 the walker is at (7, 0.5): clearance hypot(7, 0.5) - 0.25 - 0.25.
    assert log.moving_clearance_m[0, 0] == pytest.approx(math.hypot(7.0, 0.5) - 0.5)
    assert m["min_moving_clearance_m"] is not None and m["unseen_entries"] == 0
