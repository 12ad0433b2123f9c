"""Closed loop: the paper's three scenarios on both plants, collisions, stuck, the
regression of scenario A against a stored reference run, scenario file errors."""

import os
from pathlib import Path

import numpy as np
import pytest

from pcmpc import BackupController, ControllerConfig, SafetyConfig, SolverConfig
from pcmpc.sim.lidar import Lidar
from pcmpc.sim.metrics import run_metrics
from pcmpc.sim.plants import KinematicPlant, QuadrotorPlant
from pcmpc.sim.runner import RunConfig, Termination, WaypointList, run_closed_loop
from pcmpc.sim.scenario import builtin_scenarios, load_scenario, resolve_scenario
from pcmpc.sim.worlds import world_from_obstacles

REFERENCE = Path(__file__).parent / "data" / "regression" / "scenario_A_kinematic.npz"
# A generous time budget makes every solve run to its iteration caps, never to the
# clock: the closed loop is then deterministic on a loaded machine too.
DETERMINISTIC = ControllerConfig(solver=SolverConfig(time_budget_s=10.0))


def _run(name, plant, config=DETERMINISTIC):
    scen = load_scenario(builtin_scenarios()[name])
    log = run_closed_loop(
        scen.world, BackupController(config), plant, Lidar(scen.lidar, np.random.default_rng(0)),
        scen.waypoint_source(), scen.start_m, scen.run, name=name,
    )
    return scen, log, run_metrics(log)


@pytest.mark.parametrize("name", ["A", "B", "C"])
@pytest.mark.parametrize("plant", ["kinematic", "quadrotor"])
def test_paper_scenarios_meet_targets(name, plant):
    make = KinematicPlant if plant == "kinematic" else QuadrotorPlant
    scen, log, m = _run(name, make(model=DETERMINISTIC.model))
    d_s = DETERMINISTIC.safety.distance_m
    # Targets (issue): kinematic min distance >= d_s - 0.01 m, quadrotor >= d_s - 0.05 m.
    slack = 0.01 if plant == "kinematic" else 0.05
    assert m["collisions"] == 0
    assert m["min_lidar_distance_m"] >= d_s - slack, m
    assert m["min_true_distance_m"] >= d_s - slack, m
    if scen.expect == "reached":
        assert log.termination is Termination.REACHED, m
        assert m["final_distance_to_goal_m"] <= 0.1
    else:
        # B: stops in front of the wall (y = 2.5, 0.1 m half-thickness) and stays there.
        assert log.termination is Termination.STUCK, m
        y = log.trajectory_m()[:, 1]
        assert y.max() < 2.4 - d_s + slack
        assert np.linalg.norm(log.velocity_mps[-1]) < 0.05


@pytest.mark.parametrize("perception", [False, True], ids=["core", "perception"])
def test_scenario_A_matches_stored_reference_run(perception):
    # Two references: the core controller alone (perception off: the paper's method,
    # unchanged since the reference was stored) and with the perception layer (tracks,
    # memory; the default for stamped steps). PCMPC_REGENERATE=1 rewrites them.
    config = DETERMINISTIC.replace(perception={"enabled": perception})
    path = REFERENCE if not perception else REFERENCE.with_name(REFERENCE.stem + "_perception.npz")
    _, log, _ = _run("A", KinematicPlant(model=DETERMINISTIC.model), config)
    if os.environ.get("PCMPC_REGENERATE"):
        log.save_npz(path)
    ref = np.load(path)
    assert str(ref["termination"]) == log.termination.value
    assert log.steps == ref["time_s"].shape[0]
    # Same code, same inputs: identical up to floating-point differences between builds
    # (SIMD, libm). The loop amplifies them only through the solver's tolerance (1e-3 on
    # the projected gradient ~ 1e-4 m/s per command): 1 cm over the run is ample and
    # still catches any change of the method (which moves the path by decimetres).
    np.testing.assert_allclose(log.position_m, ref["position_m"], atol=1e-2)
    np.testing.assert_allclose(log.command_mps, ref["command_mps"], atol=2e-2)


def test_collision_is_detected_from_the_world_geometry():
    # A safety distance (0.05 m) smaller than the body radius (0.25 m): the controller
    # keeps 5 cm from the lidar points, so the body hits the wall.
    cfg = ControllerConfig(safety=SafetyConfig(distance_m=0.05), solver=SolverConfig(time_budget_s=10.0))
    scen = load_scenario(builtin_scenarios()["B"])
    log = run_closed_loop(scen.world, BackupController(cfg), KinematicPlant(), Lidar(scen.lidar), scen.waypoint_source(), scen.start_m, scen.run)
    assert log.termination is Termination.COLLISION
    assert run_metrics(log)["collisions"] >= 1


def test_start_inside_an_obstacle_is_refused():
    world = world_from_obstacles([{"type": "cylinder", "center": [0.0, 0.1], "radius": 0.3}], source="tiny")
    with pytest.raises(ValueError, match="start position .* contact.*tiny"):
        run_closed_loop(world, BackupController(), KinematicPlant(), Lidar(), [0, 5, 0], [0, 0, 0])


def test_waypoint_list_is_followed_in_order():
    world = world_from_obstacles([], source="empty")
    wps = WaypointList([[2, 0, 0], [2, 2, 0], [0, 2, 0]], switch_radius_m=0.3)
    log = run_closed_loop(world, BackupController(), KinematicPlant(), Lidar(), wps, [0, 0, 0], RunConfig(duration_s=40))
    assert log.termination is Termination.REACHED
    traj = log.trajectory_m()
    # It passed near (2, 0) and (2, 2) before ending at (0, 2).
    for corner in ([2, 0, 0], [2, 2, 0]):
        assert np.min(np.linalg.norm(traj - corner, axis=1)) < 0.35


@pytest.mark.parametrize(
    "text, needle",
    [
        ("start_m: [0, 0, 0]\ngoal: {position_m: [0, 1, 0]}\n", "exactly one of 'obstacles'"),
        ("obstacles: []\ngoal: {position_m: [0, 1, 0]}\n", "missing key 'start_m'"),
        ("obstacles: []\nstart_m: [0, 0, 0]\n", "missing key 'goal'"),
        ("obstacles: []\nstart_m: [0, 0]\ngoal: [0, 1, 0]\n", "start_m"),
        ("obstacles: []\nstart_m: [0, 0, 0]\ngoal: [0, 1, 0]\nlidar: {beams: 3}\n", "lidar: unknown key"),
        ("obstacles: []\nstart_m: [0, 0, 0]\ngoal: [0, 1, 0]\nspeed: 3\n", "unknown key"),
        ("obstacles: [{type: cylinder, center: [0, 1], radius: -1}]\nstart_m: [0, 0, 0]\ngoal: [0, 1, 0]\n", "radius"),
        ("obstacles: []\nstart_m: [0, 0, 0]\ngoal: [0, 1, 0]\nexpect: flies\n", "expect"),
        ("obstacles: []\nstart_m: [0, 0, 0]\ngoal: {position: [0, 1, 0]}\n", "goal"),
    ],
)
def test_bad_scenario_files_name_file_and_problem(tmp_path, text, needle):
    path = tmp_path / "bad_scenario.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_scenario(path)
    assert "bad_scenario.yaml" in str(err.value) and needle in str(err.value), str(err.value)


def test_resolve_accepts_names_scenario_files_and_world_files(tmp_path):
    assert resolve_scenario("A").name == "A"
    world = tmp_path / "w.yaml"
    world.write_text("obstacles:\n  - {type: cylinder, center: [1, 1], radius: 0.2}\n")
    s = resolve_scenario(str(world))
    assert s.world_only and s.world.circles.shape == (1, 3)
    with pytest.raises(ValueError, match="not a built-in scenario"):
        resolve_scenario(str(tmp_path / "missing.yaml"))
