"""Batch reporting (issue 15, item 2): the minimum clearance of a run includes every visited
state, the colliding one too; the summary of an output folder covers every record of its
results.jsonl.

Expected numbers are derived in the comments next to them.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from pcmpc.cli import main
from pcmpc.config import ControllerConfig
from pcmpc.controller import CommandStatus
from pcmpc.sim.batch import read_results, summarize
from pcmpc.sim.lidar import Lidar
from pcmpc.sim.metrics import run_metrics
from pcmpc.sim.plants import KinematicPlant
from pcmpc.sim.runner import RunConfig, Termination, run_closed_loop
from pcmpc.sim.worlds import world_from_obstacles


class ConstantVelocityController:
    """A stub with the controller's interface that always commands ``u``: drives the
    vehicle straight into whatever is in the way."""

    def __init__(self, u_mps, config: ControllerConfig) -> None:
        self.u = np.asarray(u_mps, dtype=float)
        self.config = config

    def reset(self) -> None:
        pass

    def step(self, velocity_mps, waypoint, cloud, *, position_m=None, yaw_rad=0.0):
        n = self.config.horizon_steps
        return SimpleNamespace(
            velocity_mps=self.u.copy(), predicted_positions_m=np.zeros((n + 1, 3)), cloud_size=0,
            solve=SimpleNamespace(solve_time_s=0.0, inner_iterations=0), status=CommandStatus.OPTIMAL,
        )


def _euler_positions(u: float, ts: float, tau: float, k: np.ndarray) -> np.ndarray:
    """x_k of the kinematic plant from rest at 0 under a constant reference u (gain 1):
    v_j = u (1 - a^j), a = 1 - ts / tau, and x_k = ts * sum_{j<k} v_j
    = u ts (k - (1 - a^k) / (1 - a)) (forward Euler: the position uses the step's start velocity)."""
    a = 1.0 - ts / tau
    return u * ts * (k - (1.0 - a**k) / (1.0 - a))


def test_min_clearance_includes_the_colliding_state():
    # A wall of thickness 0.1 centred on x = 2: its face is at x = 1.95, so the distance of
    # a vehicle at (x, 0) is 1.95 - x. Body disc 0.25: contact once x > 1.70.
    cfg = ControllerConfig()
    ts, tau = cfg.model.sample_time_s, cfg.model.time_constant_s  # 0.1 s, 0.5 s
    u = 1.0
    world = world_from_obstacles([{"type": "wall", "start": [2.0, -5.0], "end": [2.0, 5.0], "thickness": 0.1}])
    assert world.static_distance(np.array([[0.0, 0.0]]), height_m=1.0)[0] == pytest.approx(1.95)
    log = run_closed_loop(
        world, ConstantVelocityController([u, 0.0, 0.0], cfg), KinematicPlant(cfg.model), Lidar(),
        np.array([10.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), RunConfig(duration_s=10.0, body_radius_m=0.25),
    )
    assert log.termination is Termination.COLLISION
    # The analytic trajectory: the first k with 1.95 - x_k < 0.25 is the colliding state,
    # the last one the runner reaches; rows hold k = 0 .. K-1, the final state is x_K.
    k = np.arange(60)
    x = _euler_positions(u, ts, tau, k)
    K = int(np.argmax(1.95 - x < 0.25))
    assert log.steps == K == 22  # rows 0..K-1; x_22 = 1.70369 m (0.24631 m to the wall), x_21 = 1.60461 m
    np.testing.assert_allclose(log.position_m[:, 0], x[:K], atol=1e-12)
    true_min = 1.95 - x[K]
    assert true_min < 0.25 < 1.95 - x[K - 1]  # inside the disc; the last row was still outside
    assert log.final_true_distance_m == pytest.approx(true_min, abs=1e-12)
    np.testing.assert_allclose(log.true_distances_m(), 1.95 - x[: K + 1], atol=1e-12)

    m = run_metrics(log)
    # The record's minimum is the colliding state's distance, not the last row's
    # (1.95 - x_21 = 0.34539 m, what the record said before the fix; true: 0.24631 m).
    assert m["min_true_distance_m"] == pytest.approx(true_min, abs=1e-12)
    assert m["min_true_distance_m"] == pytest.approx(0.24631065, abs=1e-8)
    assert m["min_static_clearance_m"] == pytest.approx(true_min - 0.25, abs=1e-12)
    assert m["min_static_clearance_m"] < 0
    assert m["collisions"] == 1  # the final state only
    assert m["min_true_distance_m"] < float(log.min_true_distance_m.min())


def test_min_clearance_of_a_hand_built_log_without_final_truth():
    # Logs built by hand (older code, tests) have no final-state truth: the rows' minimum,
    # and a COLLISION termination still counts one collision.
    cfg = ControllerConfig()
    world = world_from_obstacles([{"type": "wall", "start": [2.0, -5.0], "end": [2.0, 5.0], "thickness": 0.1}])
    log = run_closed_loop(
        world, ConstantVelocityController([1.0, 0.0, 0.0], cfg), KinematicPlant(cfg.model), Lidar(),
        np.array([10.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), RunConfig(duration_s=10.0, body_radius_m=0.25),
    )
    import dataclasses

    old = dataclasses.replace(log, final_true_distance_m=math.nan, final_moving_clearance_m=np.zeros(0))
    m = run_metrics(old)
    assert m["min_true_distance_m"] == pytest.approx(float(log.min_true_distance_m.min()))
    assert m["collisions"] == 1


def test_min_clearance_includes_a_final_contact_with_a_walker():
    # A walker disc (r 0.3) coming at the resting vehicle along -x at 1 m/s from x = 3: the
    # distance from the vehicle centre to its edge at t is 3 - t - 0.3; contact (< 0.25) once
    # t > 2.45 s, i.e. at the state after step 24 (t = 2.5 s: 0.2 m, clearance 0.2 - 0.25).
    from pcmpc.sim.worlds.moving import ConstantVelocity, Disc, MovingObstacle

    cfg = ControllerConfig()
    walker = MovingObstacle(Disc(0.3), ConstantVelocity((3.0, 0.0), (-1.0, 0.0)), name="w")
    world = world_from_obstacles([{"type": "cylinder", "center": [0.0, -8.0], "radius": 0.2}]).with_moving([walker])
    log = run_closed_loop(
        world, ConstantVelocityController([0.0, 0.0, 0.0], cfg), KinematicPlant(cfg.model), Lidar(),
        np.array([10.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), RunConfig(duration_s=10.0, body_radius_m=0.25),
    )
    assert log.termination is Termination.COLLISION and log.steps == 25
    m = run_metrics(log)
    # the surface distance to the disc: 3 - 2.5 - 0.3 = 0.2; minus the body radius: -0.05
    assert m["min_moving_clearance_m"] == pytest.approx(0.2 - 0.25, abs=1e-9)
    assert m["collisions"] == 1


# --------------------------------------------------------------------------------------
# The folder summary covers every command's runs
# --------------------------------------------------------------------------------------


@pytest.fixture
def worlds(tmp_path):
    """pillar.yaml (one cylinder off the line, reached) and open.yaml (a far cylinder:
    nothing in the way, reached), one pair each, tiny and quick."""
    (tmp_path / "pillar.yaml").write_text(yaml.safe_dump(
        {"obstacles": [{"type": "cylinder", "center": [0.3, 2.0], "radius": 0.3}]}))
    (tmp_path / "open.yaml").write_text(yaml.safe_dump(
        {"obstacles": [{"type": "cylinder", "center": [5.0, 5.0], "radius": 0.2}]}))
    pairs = {"pillar": [{"start": [0.0, 0.0], "goal": [0.0, 4.0]}], "open": [{"start": [0.0, 0.0], "goal": [0.0, 3.0]}]}
    (tmp_path / "pairs.yaml").write_text(yaml.safe_dump(pairs))
    return tmp_path


def _cli(worlds, out, *extra):
    return ["bench-worlds", *extra, "--pairs", str(worlds / "pairs.yaml"), "--out", str(out), "--duration", "10",
            "--time-budget", "10", "--goal-tolerance", "0.3", "--workers", "1", "--no-progress"]


def test_summary_covers_every_command_into_one_folder(worlds, capsys):
    out = worlds / "out"
    # Command 1: the pillar world. Command 2: the open world, and the pillar world again
    # with another body radius (same set and config name, other settings: its own row).
    assert main(_cli(worlds, out, str(worlds / "pillar.yaml"))) == 0
    assert main(_cli(worlds, out, str(worlds / "open.yaml"), str(worlds / "pillar.yaml"), "--body-radius", "0.2")) == 0
    printed = capsys.readouterr().out
    records = read_results(out / "results.jsonl")
    assert len(records) == 3
    hashes = {r["settings_hash"] for r in records}
    assert len(hashes) == 2
    csv_rows = (out / "summary.csv").read_text().splitlines()
    assert len(csv_rows) == 1 + 3  # header + pillar (0.33), open (0.2), pillar (0.2)
    header = csv_rows[0].split(",")
    body = [dict(zip(header, line.split(","))) for line in csv_rows[1:]]
    assert sorted((b["set"], b["runs"]) for b in body) == [("open", "1"), ("pillar", "1"), ("pillar", "1")]
    assert {b["settings_hash"] for b in body} == hashes
    assert sum(int(b["runs"]) for b in body) == len(records)
    md = (out / "summary.md").read_text()
    assert "3 run(s), every record of results.jsonl" in md
    assert md.count("| pillar |") == 2 and md.count("| open |") == 1
    for h in hashes:  # the legend says what each settings hash is
        assert f"| {h} |" in md
    assert "| 0.330 |" in md and "| 0.200 |" in md
    # worlds.csv too: one row per world x settings
    assert len((out / "worlds.csv").read_text().splitlines()) == 1 + 3
    # What the second command printed is its own two runs.
    assert "2 run(s) computed" in printed
    # summarize's groups equal the file's rows
    assert len(summarize(records)) == 3
