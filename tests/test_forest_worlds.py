"""Generated forest worlds (pcmpc.sim.worlds.forest): written as Gazebo SDF, read back through
the loader a user's world goes through (load_world / bench-worlds' world sets)."""

from __future__ import annotations

import numpy as np
import pytest

from pcmpc.sim.batch.worldsets import load_pairs_file, load_world_entry, resolve_world_set
from pcmpc.sim.worlds import load_world
from pcmpc.sim.worlds.forest import FOREST_PRESETS, ForestSpec, forest_trunks, generate_forest_worlds


def test_a_generated_world_loads_with_the_cylinders_it_was_written_with(tmp_path):
    spec = FOREST_PRESETS["dense"]
    (fw,) = generate_forest_worlds(tmp_path, 1, spec=spec, seed=3)
    world = load_world(fw.path)
    # Written with repr(), so the loader reads back the very same floats, in order.
    np.testing.assert_array_equal(world.circles, fw.trunks_m)
    np.testing.assert_array_equal(world.circle_z_m, np.tile([0.0, spec.trunk_height_m], (len(fw.trunks_m), 1)))
    assert not world.polygons
    # bench-worlds' route (a folder set, SDF loaded with the skip options) gives the same world.
    (ws,) = [resolve_world_set(str(tmp_path))]
    assert [e.name for e in ws.worlds] == ["forest_3"] and ws.worlds[0].kind == "sdf"
    np.testing.assert_array_equal(load_world_entry(ws.worlds[0].path, "sdf").circles, fw.trunks_m)


@pytest.mark.parametrize("preset", sorted(FOREST_PRESETS))
def test_stands_have_the_stated_density_and_trunks(preset):
    spec = FOREST_PRESETS[preset]
    t = forest_trunks(spec, np.random.default_rng(0))
    area_ha = spec.width_m * spec.depth_m / 1e4
    # 500 / ha on 20 m x 30 m = 0.06 ha -> 30 trees; 2000 / ha -> 120.
    assert len(t) == round(spec.density_trees_per_ha * area_ha) == {"mature": 30, "dense": 120}[preset]
    lo, hi = spec.trunk_diameter_range_m
    assert np.all((2 * t[:, 2] >= lo) & (2 * t[:, 2] <= hi))
    assert np.all(np.abs(t[:, 0]) <= spec.width_m / 2) and np.all((t[:, 1] >= 0) & (t[:, 1] <= spec.depth_m))
    gap = np.hypot(t[:, None, 0] - t[None, :, 0], t[:, None, 1] - t[None, :, 1]) - (t[:, None, 2] + t[None, :, 2])
    assert gap[~np.eye(len(t), dtype=bool)].min() >= 0.0  # no two trunks overlap


def test_seeded_pairs_clear_and_loadable(tmp_path):
    spec = FOREST_PRESETS["dense"]
    worlds = generate_forest_worlds(tmp_path, 3, spec=spec, seed=10)
    again = generate_forest_worlds(tmp_path / "again", 3, spec=spec, seed=10)
    assert [w.path.read_bytes() for w in worlds] == [w.path.read_bytes() for w in again]
    assert worlds[0].path.read_bytes() != worlds[1].path.read_bytes()
    pairs = load_pairs_file(tmp_path / "pairs.yaml")
    assert sorted(pairs) == ["forest_10", "forest_11", "forest_12"]
    for w in worlds:
        (pair,) = pairs[w.path.stem]
        assert pair.start_m == pytest.approx(w.start_m) and pair.goal_m == pytest.approx(w.goal_m)
        assert pair.start_m[1] < 0 < spec.depth_m < pair.goal_m[1]  # the run crosses the whole stand
        d = load_world(w.path).distance(np.array([w.start_m, w.goal_m]))
        assert np.all(d >= spec.start_clearance_m)
    # A second call into the same folder adds its worlds' pairs, keeping the others.
    generate_forest_worlds(tmp_path, 1, spec=spec, seed=20)
    assert sorted(load_pairs_file(tmp_path / "pairs.yaml")) == ["forest_10", "forest_11", "forest_12", "forest_20"]


@pytest.mark.parametrize(("field", "value"), [
    ("density_trees_per_ha", 0.0), ("density_trees_per_ha", float("nan")), ("width_m", -1.0),
    ("trunk_diameter_range_m", (0.3, 0.1)), ("trunk_diameter_range_m", "thick"), ("start_clearance_m", 1.4),
    ("density_trees_per_ha", 1e5),
])
def test_spec_refuses_bad_values_by_name(field, value):
    with pytest.raises(ValueError, match=f"ForestSpec.{field}"):
        ForestSpec(**{field: value})
    with pytest.raises(ValueError, match="count"):
        generate_forest_worlds("unused", 0)


def test_forest_script_runs_headless_and_records_chatter(tmp_path):
    # bench/forest.py end to end on one small stand: generated, run through bench-worlds'
    # batch (kinematic plant, 3 simulated seconds), reported; the records carry the
    # recovery-chatter measure of the safety campaign.
    import os
    import subprocess
    import sys
    from pathlib import Path

    from pcmpc.sim.batch import read_results

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, str(root / "bench" / "forest.py"), "--out", str(tmp_path), "--presets", "dense",
           "--worlds", "1", "--plant", "kinematic", "--duration", "3", "--no-progress"]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "| dense | 1 | " in p.stdout and (tmp_path / "forest_summary.md").is_file()
    (rec,) = read_results(tmp_path / "results.jsonl")
    assert rec["world"] == "dense_0" and rec["plant"] == "kinematic" and rec["outcome"] != "error"
    assert {"recovery_time_s", "recovery_sign_changes", "chatter_max_per_1s"} <= set(rec)
    assert rec["min_true_distance_m"] > 0.33  # no contact in 3 s starting 1.5 m before the stand
    bad = subprocess.run(cmd[:2] + ["--out", str(tmp_path), "--worlds", "0"], capture_output=True, text=True, env=env,
                         timeout=120)
    assert bad.returncode == 2 and "count must be" in bad.stderr
