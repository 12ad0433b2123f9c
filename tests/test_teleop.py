"""The teleop filter benchmark's pieces (pcmpc.sim.teleop, RunConfig.goal_region "line",
bench-worlds --controller pcmpc_filter collision_monitor_teleop): a held straight command
past a pillar, through pcmpc's filter (steers around it, reaches the far end, no contact)
and through the collision monitor (stops in front of it)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from pcmpc import BackupController, load_config
from pcmpc.cli import main
from pcmpc.sim.batch import read_results
from pcmpc.sim.batch.specs import BatchSpec, builtin_config_path
from pcmpc.sim.body import JACKAL_FOOTPRINT_M
from pcmpc.sim.lidar import Lidar, LidarConfig
from pcmpc.sim.metrics import run_metrics
from pcmpc.sim.plants import DiffDrivePlant
from pcmpc.sim.runner import RunConfig, Termination, run_closed_loop
from pcmpc.sim.teleop import PcmpcTeleopFilter, TeleopCollisionMonitor, TeleopCommand
from pcmpc.sim.worlds import world_from_obstacles

JACKAL = load_config(builtin_config_path("jackal"))
# A pillar 2.5 m ahead, 0.15 m left of the straight line; the far end 5 m ahead.
PILLAR = [{"type": "cylinder", "center": [2.5, 0.15], "radius": 0.2}]


def _run(controller, goal_region="line", goal=(5.0, 0.0, 0.0)):
    run = RunConfig(duration_s=12.0, goal_tolerance_m=0.5, footprint_m=JACKAL_FOOTPRINT_M, stuck_window_s=3.0,
                    goal_region=goal_region)
    lidar = Lidar(LidarConfig.preset("jackal_ust10"))
    return run_closed_loop(world_from_obstacles(PILLAR), controller, DiffDrivePlant(), lidar, list(goal), [0, 0, 0], run)


def test_the_pcmpc_filter_steers_a_straight_command_around_a_pillar():
    log = _run(PcmpcTeleopFilter(BackupController(JACKAL)))
    m = run_metrics(log)
    assert log.termination is Termination.REACHED  # past x = 4.5 (5 m - 0.5 m tolerance)
    assert log.final_position_m[0] >= 4.5
    assert m["collisions"] == 0 and m["min_static_clearance_m"] > 0.0
    assert "bent" in log.status and "pass" in log.status
    # Never faster than the command: the plant was sent |v| <= 1 m/s.
    assert np.all(np.abs(log.plant_command[:, 0]) <= 1.0 + 1e-12)


def test_the_collision_monitor_stops_the_same_command():
    log = _run(TeleopCollisionMonitor())
    assert log.termination is Termination.STUCK
    assert "stop" in log.status
    assert run_metrics(log)["collisions"] == 0
    assert log.final_position_m[0] < 2.5


def test_line_goal_region_counts_anywhere_across_the_far_end():
    # The goal point is 1 m to the side of the path the filter takes: the disc region
    # (0.5 m) is never entered, the line through it (at 4.5 m along start -> goal) is crossed.
    far_side = (5.0, 1.5, 0.0)
    line = _run(TeleopCollisionMonitor(command=TeleopCommand(1.0, 0.0)), "line", far_side)
    assert line.termination is Termination.STUCK  # the pillar stops it either way
    free = world_from_obstacles([])
    run = RunConfig(duration_s=8.0, goal_tolerance_m=0.5, footprint_m=JACKAL_FOOTPRINT_M, goal_region="line")
    lidar = Lidar(LidarConfig.preset("jackal_ust10"))
    log = run_closed_loop(free, TeleopCollisionMonitor(), DiffDrivePlant(), lidar, [5.0, 1.5, 0.0], [0, 0, 0], run)
    assert log.termination is Termination.REACHED
    # Progress along (5, 1.5)/|.| >= |goal| - 0.5 = 4.72 m, reached on the x axis.
    axis = np.array([5.0, 1.5]) / np.hypot(5.0, 1.5)
    assert float(log.final_position_m[:2] @ axis) >= np.hypot(5.0, 1.5) - 0.5
    assert abs(log.final_position_m[1]) < 1e-9
    run_disc = RunConfig(duration_s=8.0, goal_tolerance_m=0.5, footprint_m=JACKAL_FOOTPRINT_M)
    disc = run_closed_loop(free, TeleopCollisionMonitor(), DiffDrivePlant(), lidar, [5.0, 1.5, 0.0], [0, 0, 0], run_disc)
    assert disc.termination is Termination.TIMEOUT  # straight on, 1.5 m beside the goal


def test_teleop_and_goal_region_are_validated_by_name():
    with pytest.raises(ValueError, match="run.goal_region"):
        RunConfig(goal_region="box")
    with pytest.raises(ValueError, match="teleop.speed_mps"):
        TeleopCommand(speed_mps=float("nan"))
    with pytest.raises(ValueError, match="controller must be a BackupController"):
        PcmpcTeleopFilter(object())
    with pytest.raises(ValueError, match="pcmpc_filter sends a body twist"):
        BatchSpec(worlds=["x"], plant="ground", controllers=["pcmpc_filter"]).validate()


def test_cli_bench_worlds_teleop_filters_side_by_side(tmp_path, capsys):
    (tmp_path / "pillar.yaml").write_text(yaml.safe_dump({"obstacles": PILLAR}))
    (tmp_path / "pairs.yaml").write_text(yaml.safe_dump({"pillar": [{"start": [0.0, 0.0], "goal": [5.0, 0.0]}]}))
    out = tmp_path / "out"
    argv = ["bench-worlds", str(tmp_path / "pillar.yaml"), "--pairs", str(tmp_path / "pairs.yaml"), "--out", str(out),
            "--plant", "diff_drive", "--config", "jackal", "--controller", "pcmpc_filter", "collision_monitor_teleop",
            "--duration", "12", "--goal-tolerance", "0.5", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for c in ("pcmpc_filter", "collision_monitor_teleop"):
        assert f"| pillar | diff_drive | {c} | none |" in text
    recs = {r["controller"]: r for r in read_results(out / "results.jsonl")}
    assert recs["pcmpc_filter"]["outcome"] == "success" and recs["pcmpc_filter"]["collisions"] == 0
    assert recs["collision_monitor_teleop"]["outcome"] == "stuck"
    # progress_m: along start -> goal; the filter got past 4.5 m, the monitor stopped before the pillar.
    assert recs["pcmpc_filter"]["progress_m"] >= 4.5
    assert recs["collision_monitor_teleop"]["progress_m"] < 2.5
