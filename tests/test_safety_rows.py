"""safety_rows grouped by fault class (bench/safety_stats.py --by): the rows split the runs
by walkers / sensor, every run counted once, the plant-only rows unchanged."""

from __future__ import annotations

import pytest

from pcmpc.sim.batch.safety import safety_markdown, safety_rows


def _rec(plant, walkers, preset, clearance, collisions=0):
    return {"plant": plant, "outcome": "collision" if collisions else "reached", "collisions": collisions,
            "min_clearance_m": clearance, "safety_distance_m": 0.7, "steps": 10,
            "status_counts": {"optimal": 8, "fallback": 2}, "recovery_time_s": 0.0, "chatter_max_per_1s": 0,
            "chatter_per_s": None, "wall_time_s": 1.0, "faults": {"walkers": walkers, "lidar_preset": preset}}


RECORDS = [_rec("kinematic", 0, "default_360", 0.75), _rec("kinematic", 2, "sick_180", 0.2, collisions=1),
           _rec("kinematic", 3, "default_360", 0.68), _rec("quadrotor", 0, "sick_180", 0.71)]


def test_rows_by_walkers_split_the_runs_and_keep_the_plant_rows():
    plain = safety_rows(RECORDS)
    assert [r["plant"] for r in plain] == ["kinematic", "quadrotor"]
    assert plain == safety_rows(RECORDS, by=())
    rows = {r["plant"]: r for r in safety_rows(RECORDS, by=["walkers"])}
    assert sorted(rows) == ["kinematic, no walkers", "kinematic, walkers", "quadrotor, no walkers"]
    w = rows["kinematic, walkers"]
    assert (w["runs"], w["collision_runs"], w["clearance_min_m"], w["below_ds_5cm"]) == (2, 1, 0.2, 1)
    assert rows["kinematic, no walkers"]["collision_runs"] == 0
    assert sum(r["runs"] for r in rows.values()) == len(RECORDS)
    both = safety_rows(RECORDS, by=["walkers", "lidar_preset"])
    assert "kinematic, walkers, sick_180" in safety_markdown(both)
    assert sum(r["runs"] for r in both) == len(RECORDS)


def test_unknown_group_is_refused_by_name():
    with pytest.raises(ValueError, match="by must"):
        safety_rows(RECORDS, by=["weather"])
