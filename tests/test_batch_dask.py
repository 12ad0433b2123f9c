"""The Dask routes on a real ``dask.distributed.LocalCluster`` (worker processes on
127.0.0.1, no dashboard), against the process pool record by record; the safety campaign
(faults, chatter measure, resume) and ``bench/safety_stats.py`` headless.

The closed-loop runs use tiny worlds, short durations and ``time_budget_s = 10`` (every
solve stops at its iteration caps, never at the clock), so every field that does not
measure time is identical whichever process computes it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pcmpc.sim import batch
from pcmpc.sim.batch import BatchSpec, read_results, run_batch, safety
from pcmpc.sim.batch.safety import FaultRanges, draw_faults, plan_safety_runs, recovery_chatter, run_safety_campaign

distributed = pytest.importorskip("dask.distributed", reason="the pcmpc[dask] extra is part of ./setup")

ROOT = Path(__file__).resolve().parents[1]

# Record fields that do not depend on timing (wall times, worker pids, solve times do).
_BATCH_FIELDS = ("key", "outcome", "termination", "steps", "time_s", "path_length_m", "min_true_distance_m",
                 "min_lidar_distance_m", "max_violation_m", "collisions", "final_position_m", "status_counts",
                 "trajectory_xy", "settings_hash", "final_distance_to_goal_m")
_SAFETY_FIELDS = ("key", "faults", "outcome", "steps", "collisions", "min_true_distance_m", "min_clearance_m",
                  "min_lidar_distance_m", "status_counts", "recovery_time_s", "recovery_sign_changes",
                  "chatter_max_per_1s")


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes on loopback, shared by this module's tests."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as c:
        yield c


@pytest.fixture
def tiny(tmp_path):
    """pillar.yaml: a cylinder (r 0.3) at (0.3, 2) beside the line (0, 0) -> (0, 4): reached.
    wall.yaml: a wall across y = 2: the robot stops at d_s before it, STUCK after 2 s."""
    (tmp_path / "pillar.yaml").write_text(yaml.safe_dump(
        {"obstacles": [{"type": "cylinder", "center": [0.3, 2.0], "radius": 0.3}]}))
    (tmp_path / "wall.yaml").write_text(yaml.safe_dump(
        {"obstacles": [{"type": "wall", "start": [-6.0, 2.0], "end": [6.0, 2.0], "thickness": 0.1}]}))
    pairs = {"pillar": [{"start": [0.0, 0.0], "goal": [0.0, 4.0]}], "wall": [{"start": [0.0, 0.0], "goal": [0.0, 4.0]}]}
    (tmp_path / "pairs.yaml").write_text(yaml.safe_dump(pairs))
    return tmp_path


def _spec(tiny, out, **kw):
    base = dict(worlds=[str(tiny / "pillar.yaml"), str(tiny / "wall.yaml")], out_dir=out, pairs_file=tiny / "pairs.yaml",
                duration_s=10.0, time_budget_s=10.0, stuck_window_s=2.0, goal_tolerance_m=0.3, seeds=[0, 1])
    base.update(kw)
    return BatchSpec(**base)


def _fields(records, names):
    return [{k: r.get(k) for k in names} for r in records]


def test_local_cluster_equals_process_pool_record_by_record(tiny, cluster):
    pool = run_batch(_spec(tiny, tiny / "pool", workers=2), progress=False)
    # By address, as a user gives --scheduler tcp://...: a client of this batch's own.
    dask = run_batch(_spec(tiny, tiny / "dask", scheduler=cluster.scheduler_address), progress=False)
    assert pool.computed == dask.computed == 4
    assert [r["key"] for r in dask.records] == [r["key"] for r in pool.records]  # same run order
    for a, b in zip(_fields(pool.records, _BATCH_FIELDS), _fields(dask.records, _BATCH_FIELDS)):
        assert a == b
    assert {r["outcome"] for r in dask.records} == {"success", "stuck"}
    # Computed in the cluster's worker processes, not here.
    with distributed.Client(cluster) as client:
        worker_pids = set(client.run(os.getpid).values())
    pids = {r["worker_pid"] for r in dask.records}
    assert len(worker_pids) == 2 and os.getpid() not in worker_pids
    assert pids <= worker_pids
    # The store written through Dask resumes like any other.
    again = run_batch(_spec(tiny, tiny / "dask", scheduler=cluster.scheduler_address), progress=False)
    assert again.computed == 0 and again.skipped == 4


def test_safety_campaign_on_the_cluster_equals_serial(tmp_path, cluster):
    specs = plan_safety_runs(4, duration_s=3.0, time_budget_s=10.0,
                             faults=FaultRanges(walkers=(0, 2), lidar_presets=("default_360", "sick_180")))
    serial, n1 = run_safety_campaign(specs, tmp_path / "serial", workers=1, progress=False)
    with distributed.Client(cluster) as client:
        dask, n2 = run_safety_campaign(specs, tmp_path / "dask", scheduler=client, progress=False)
    assert n1 == n2 == 4
    assert _fields(serial, _SAFETY_FIELDS) == _fields(dask, _SAFETY_FIELDS)
    assert {r["plant"] for r in serial} == {"kinematic", "quadrotor"}
    assert all(r["outcome"] != "error" for r in serial), [r.get("error") for r in serial]


# --------------------------------------------------------------------------------------
# The campaign without a cluster: faults, chatter, resume, the script
# --------------------------------------------------------------------------------------


def test_fault_draws_are_seeded_within_their_ranges_and_shared_by_the_plants():
    f = FaultRanges(walkers=(1, 3), lidar_presets=("sick_180", "depth_camera_87")).to_dict()
    draws = [draw_faults(s, f) for s in range(200)]
    assert draws[7] == draw_faults(7, f)  # same seed, same faults
    noise = np.array([d["lidar_noise_std_m"] for d in draws])
    lat = np.array([d["scan_latency_s"] for d in draws])
    assert noise.min() >= 0.01 and noise.max() <= 0.03 and lat.min() >= 0.0 and lat.max() <= 0.1
    assert {d["walkers"] for d in draws} == {1, 2, 3}
    assert {d["lidar_preset"] for d in draws} == {"sick_180", "depth_camera_87"}
    specs = plan_safety_runs(4)
    assert [(s.world_seed, s.plant) for s in specs] == [(0, "kinematic"), (0, "quadrotor"), (1, "kinematic"), (1, "quadrotor")]
    with pytest.raises(ValueError, match="dropout_probability"):
        FaultRanges(dropout_probability=(0.0, 1.5))
    with pytest.raises(ValueError, match="lidar_presets"):
        FaultRanges(lidar_presets=("velodyne",))
    with pytest.raises(ValueError, match="runs"):
        plan_safety_runs(0)


def test_recovery_chatter_counts_sign_changes_in_recovery_only():
    # 0.1 s steps. Steps 0-3 optimal with x flipping (not counted); steps 4-13 recovery with
    # x = +1, -1, +1, -1, 0.01 (no sign: deadband), +1, +1, +1, +1, +1 -> changes at steps 5,
    # 6, 7 (the 0.01 step is skipped, -1 -> +1 at step 9 is a 4th change); y constant.
    # Recovery time 1.0 s; the most changes of one axis: 4; in a 1-s window [0.5, 1.5): all 4.
    x = [1, -1, 1, -1, 1, -1, 1, -1, 0.01, 1, 1, 1, 1, 1]
    u = np.column_stack((x, np.full(14, 0.3), np.zeros(14)))
    status = ["optimal"] * 4 + ["recovery"] * 10
    c = recovery_chatter(u, status, 0.1)
    assert c["recovery_time_s"] == pytest.approx(1.0)
    assert c["recovery_sign_changes"] == 4
    assert c["chatter_per_s"] == pytest.approx(4.0)
    assert c["chatter_max_per_1s"] == 4
    # Two recovery stretches: steps 0-2 (x = +1, -1, +1: changes at 0.1 s and 0.2 s) and
    # steps 19-20 (x = +1, -1: a change at 2.0 s); nothing counted in the optimal steps
    # between. 3 changes; the most within one 1-s window: 2 (0.1 and 0.2 s).
    u2 = np.zeros((30, 3))
    u2[:, 0] = 1.0
    u2[1, 0] = -1.0
    u2[20, 0] = -1.0
    st2 = ["recovery"] * 3 + ["optimal"] * 16 + ["recovery"] * 2 + ["optimal"] * 9
    c2 = recovery_chatter(u2, st2, 0.1)
    assert c2["recovery_sign_changes"] == 3
    assert c2["recovery_time_s"] == pytest.approx(0.5)
    assert c2["chatter_max_per_1s"] == 2
    assert recovery_chatter(np.zeros((5, 3)), ["optimal"] * 5, 0.1)["chatter_per_s"] is None


def test_safety_campaign_resumes(tmp_path, monkeypatch):
    out = tmp_path / "campaign"
    specs = plan_safety_runs(2, plants=["kinematic"], duration_s=2.0, time_budget_s=10.0)
    first, n = run_safety_campaign(specs, out, workers=1, progress=False)
    assert n == 2 and [r["world_seed"] for r in first] == [0, 1]
    store = out / "results.jsonl"
    # A cut last line (a kill while writing) is dropped; finished runs are not recomputed.
    with open(store, "a") as f:
        f.write('{"key": "random-2|kinem')
    calls = []
    real = safety.execute_safety_run

    def counting(spec):
        calls.append(spec.world_seed if hasattr(spec, "world_seed") else spec["world_seed"])
        return real(spec)

    monkeypatch.setattr(safety, "execute_safety_run", counting)
    more = plan_safety_runs(3, plants=["kinematic"], duration_s=2.0, time_budget_s=10.0)
    records, n = run_safety_campaign(more, out, workers=1, progress=False)
    assert n == 1 and calls == [2]
    assert [r["world_seed"] for r in records] == [0, 1, 2]
    assert records[:2] == first
    assert len(read_results(store)) == 3
    # Other settings are other keys: computed, the old records stay.
    other = plan_safety_runs(1, plants=["kinematic"], duration_s=2.5, time_budget_s=10.0)
    _, n = run_safety_campaign(other, out, workers=1, progress=False)
    assert n == 1 and calls == [2, 0] and len(read_results(store)) == 4


def test_safety_stats_script_on_a_local_cluster(tmp_path):
    # The script's default Dask route: --dask starts a LocalCluster of --workers processes.
    out = tmp_path / "stats"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, str(ROOT / "bench" / "safety_stats.py"), "--runs", "2", "--plants", "kinematic",
           "--duration", "2", "--time-budget", "10", "--workers", "2", "--dask", "--no-progress", "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "2 runs (2 computed now, 0 resumed" in p.stdout and "Dask LocalCluster" in p.stdout
    assert "| kinematic | 2 | 0 |" in p.stdout
    assert "min clearance min / p0.1 / p1 / median (m)" in (out / "summary.md").read_text()
    assert len(read_results(out / "results.jsonl")) == 2
    # Rerun on the process pool: everything resumed.
    cmd2 = [c for c in cmd if c != "--dask"]
    p = subprocess.run(cmd2, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "2 runs (0 computed now, 2 resumed" in p.stdout
    bad = subprocess.run(cmd2[:2] + ["--runs", "0", "--out", str(out)], capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "runs must be" in bad.stderr


def test_dask_route_names_the_missing_extra(tiny, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import fails as if absent
    with pytest.raises(ValueError, match=r"pcmpc\[dask\]|dask\[distributed\]"):
        run_batch(_spec(tiny, tiny / "nodask", scheduler=batch.LOCAL_CLUSTER, workers=1), progress=False)
