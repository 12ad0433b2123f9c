"""The car-like scenario set (pcmpc.sim.worlds.car_geometry, car_scenarios; the car: world
set of bench-worlds): derived widths, feasibility of every generated scenario for the car
of configs/car.yaml, determinism per seed, bad input."""

import json
import math

import numpy as np
import pytest

from pcmpc.config import ControllerConfig
from pcmpc.sim.batch import BatchSpec, plan_runs, resolve_config
from pcmpc.sim.body import VehicleBody
from pcmpc.sim.worlds.car_geometry import (
    CarShape,
    Segment,
    passage_width_min_m,
    path_clearance_m,
    sample_path,
    straight_width_min_m,
    turn_radii,
    turn_width_min_m,
)
from pcmpc.sim.worlds.car_scenarios import CAR_KINDS, car_scenario, car_scenarios, write_car_scenarios

SEEDS = range(6)


@pytest.fixture(scope="module")
def car():
    cfg, _ = resolve_config("car")
    return cfg, CarShape.from_config(cfg)


@pytest.fixture(scope="module")
def scenarios(car):
    return car_scenarios(car[1], SEEDS)


def test_turn_radii_of_one_centred_circle_are_r_plus_minus_rho():
    # A circle of radius rho at the rear axle sweeps exactly [R - rho, R + rho].
    shape = CarShape([(0.0, 0.0)], 0.3, 1.0, 0.1)
    assert turn_radii(shape, 1.5) == pytest.approx((1.2, 1.8), abs=1e-12)
    # Straight: swept width 2 rho at R_min, + 2 d_s.
    assert straight_width_min_m(shape) == pytest.approx(0.6 + 0.2, abs=1e-12)
    # Turn (module derivation): W(R) = max(2 (R + rho + d - R), 2R - sqrt2 (R - rho - d)),
    # the second grows with R (slope 2 - sqrt2), so R = R_min: max(0.8, 2 - sqrt2 * 0.6).
    w, r = turn_width_min_m(shape)
    assert r == pytest.approx(1.0) and w == pytest.approx(max(0.8, 2.0 - math.sqrt(2.0) * 0.6), abs=1e-12)


def test_the_car_config_states_its_limits(car):
    cfg, shape = car
    a = cfg.model.ackermann
    assert cfg.model.kind.value == "ackermann" and a.speed_min_mps == 0.0  # forward only: no parking manoeuvre
    assert a.min_turning_radius_m >= 0.5 / math.tan(0.5)  # not tighter than the plant's steering limit
    # Every footprint vertex inside the covering circles (the solver's d_s is theirs).
    verts = np.array(cfg.footprint.vertices_m)
    d = np.hypot(verts[:, None, 0] - shape.offsets[None, :, 0], verts[:, None, 1] - shape.offsets[None, :, 1]).min(axis=1)
    assert (d <= shape.circle_radius_m + 1e-12).all()


@pytest.mark.parametrize("kind", CAR_KINDS)
def test_every_scenario_is_passable_for_the_car(car, scenarios, kind):
    cfg, shape = car
    body = VehicleBody(footprint_m=cfg.footprint.vertices_m)
    r_in, r_out = turn_radii(shape, shape.min_turning_radius_m)
    need = {"corridor": r_out - r_in + 2 * shape.safety_distance_m, "turn": turn_width_min_m(shape)[0],
            "s_bend": turn_width_min_m(shape)[0], "gap": passage_width_min_m(shape)}[kind]
    for sc in (s for s in scenarios if s.kind == kind):
        assert sc.width_min_m == pytest.approx(need) and sc.width_m >= need + 0.05 - 1e-9, sc.name
        world = sc.world()
        w = sc.witness_m
        # The witness: from the start pose to the goal, forward, curvature within 1 / R_min,
        # the circles >= d_s from every wall along it (recomputed here, not the stored value).
        assert np.allclose(w[0], (*sc.start_m, sc.start_yaw_rad)) and np.allclose(w[-1, :2], sc.goal_m), sc.name
        step = np.hypot(*np.diff(w[:, :2], axis=0).T)
        turn = np.abs(np.diff(w[:, 2]))
        assert (step > 0).all() and (turn <= step / shape.min_turning_radius_m * (1 + 1e-4)).all()  # chord < arc, sc.name
        forward = np.cos(w[:-1, 2]) * np.diff(w[:, 0]) + np.sin(w[:-1, 2]) * np.diff(w[:, 1])
        assert (forward > 0).all(), sc.name
        assert path_clearance_m(world, w, shape) >= shape.safety_distance_m - 1e-9, sc.name
        # Start and goal are free: the circles keep d_s and the collision body is clear.
        for pose in (w[0], w[-1]):
            assert path_clearance_m(world, pose[None], shape) >= shape.safety_distance_m, sc.name
            assert body.clearances(world, pose[:2], pose[2])[0] > shape.safety_distance_m, sc.name


def test_the_gap_is_off_the_straight_line(car, scenarios):
    _, shape = car
    for sc in (s for s in scenarios if s.kind == "gap"):
        straight = sample_path((*sc.start_m, 0.0), [Segment(sc.goal_m[0] - sc.start_m[0])])
        assert path_clearance_m(sc.world(), straight, shape) < 0.0, sc.name  # driving straight hits the wall


def test_widths_span_the_bands(scenarios):
    for kind in CAR_KINDS:
        extra = sorted(s.width_m - s.width_min_m for s in scenarios if s.kind == kind)
        assert extra[0] < 0.13 and extra[-1] > 0.55, kind  # the narrow and the wide band are both drawn


def test_deterministic_per_seed(car, tmp_path):
    _, shape = car
    for kind in CAR_KINDS:
        a, b = car_scenario(kind, 4, shape), car_scenario(kind, 4, shape)
        assert a.to_yaml_dict() == b.to_yaml_dict() and np.array_equal(a.witness_m, b.witness_m)
        assert car_scenario(kind, 5, shape).to_yaml_dict() != a.to_yaml_dict()
    (p,) = write_car_scenarios(tmp_path, [car_scenario("turn", 1, shape)])
    text = p.read_text()
    write_car_scenarios(tmp_path, [car_scenario("turn", 1, shape)])
    assert p.read_text() == text


def test_bad_input_names_the_field(car):
    _, shape = car
    with pytest.raises(ValueError, match="kind"):
        car_scenario("parallel_parking", 0, shape)
    with pytest.raises(ValueError, match="seed"):
        car_scenario("turn", -1, shape)
    with pytest.raises(ValueError, match="seed"):
        car_scenario("turn", 1.5, shape)
    with pytest.raises(ValueError, match="shape"):
        car_scenario("turn", 0, None)
    with pytest.raises(ValueError, match="CarShape.min_turning_radius_m"):
        CarShape([(0.0, 0.0)], 0.2, 0.0, 0.1)
    with pytest.raises(ValueError, match="CarShape.safety_distance_m"):
        CarShape([(0.0, 0.0)], 0.2, 1.0, float("nan"))
    with pytest.raises(ValueError, match="CarShape.circle_radius_m"):
        CarShape([(0.0, 0.0)], -0.1, 1.0, 0.1)
    with pytest.raises(ValueError, match="CarShape.circle_offsets_m"):
        CarShape([], 0.2, 1.0, 0.1)
    with pytest.raises(ValueError, match="model.kind"):
        CarShape.from_config(ControllerConfig())
    with pytest.raises(ValueError, match="seeds"):
        car_scenarios(shape, [])


def test_car_world_set_brings_its_pairs(tmp_path):
    spec = BatchSpec(worlds=["car:turn,gap:0-1"], plant="ackermann", config="car", out_dir=tmp_path)
    runs, sets = plan_runs(spec)
    assert sets[0].name == "car" and [e.name for e in sets[0].worlds] == [
        "car_turn_0", "car_turn_1", "car_gap_0", "car_gap_1"]
    cfg, _ = resolve_config("car")
    sc = car_scenario("gap", 1, CarShape.from_config(cfg))
    run = next(r for r in runs if r.world.name == "car_gap_1")
    assert run.pair.goal_m[:2] == sc.goal_m and run.pair.start_yaw_rad == 0.0
    assert (tmp_path / "worlds").is_dir()
    again, _ = plan_runs(spec)
    assert [r.key for r in again] == [r.key for r in runs]  # the same files: the same keys (resumable)
    one, _ = plan_runs(BatchSpec(worlds=["car:corridor:3"], plant="ackermann", config="car", out_dir=tmp_path))
    assert one[0].set_name == "car_corridor"
    for bad, what in (("car:parking:0", "kind"), ("car:", "seeds"), ("car:turn:x", "seeds")):
        with pytest.raises(ValueError, match=what):
            plan_runs(BatchSpec(worlds=[bad], plant="ackermann", config="car", out_dir=tmp_path))
    with pytest.raises(ValueError, match="model.kind"):
        plan_runs(BatchSpec(worlds=["car:0"], plant="ackermann", config="ground_robot", out_dir=tmp_path))


def test_closed_loop_car_through_an_offset_gap(tmp_path):
    # One short car-like run, as `pcmpc bench-worlds car:gap:1 --plant ackermann --config car
    # --planner gap` runs it (car_ust10 lidar, noise-free; the config's footprint as the
    # collision body): the straight line is blocked, so the car has to steer out and back.
    from pcmpc.cli.bench_worlds import config_footprint
    from pcmpc.sim.batch import execute_run
    from pcmpc.sim.lidar import LIDAR_PRESETS

    spec = BatchSpec(worlds=["car:gap:1"], plant="ackermann", config="car", planner="gap", duration_s=30.0,
                     lidar=dict(LIDAR_PRESETS["car_ust10"]), footprint_m=config_footprint("car"), out_dir=tmp_path)
    (run,), _ = plan_runs(spec)
    rec = execute_run(run)
    assert rec["outcome"] == "success" and rec["collisions"] == 0, (rec["outcome"], rec["final_position_m"])
    # The rectangle lies inside the covering circles, which the solver keeps d_s = 0.10 m
    # from the cloud at every predicted step: less 5 mm of solver violation (the IPOPT
    # agreement bound), 5 mm for walls between reduced cloud points (1 cm spacing) and
    # 1 cm for the plant's lags and servo between the model's samples: >= 0.08 m
    # (measured 0.234 m).
    assert rec["min_static_clearance_m"] >= 0.08
    assert rec["time_s"] < 20.0  # reached in 15.3 s of simulated time (path ~9.5 m)


def test_forward_only_planner_leaves_forward(car):
    # At the start of a narrow L-turn the car's forward lidar (car_ust10, 270 deg) does not
    # see the walls beside and behind its rear axle: the planner counts them free, and its
    # shortest route to the goal around the corner leaves backwards through them. With
    # forward_only (the car's setting, specs._car_planner_options) every route cell lies
    # ahead of the rear axle (to one cell).
    from pcmpc.sim.lidar import LIDAR_PRESETS, Lidar, LidarConfig
    from pcmpc.sim.local_planner import GapSubgoalPlanner, PlannerConfig, ScanRecorder

    _, shape = car
    sc = car_scenario("turn", 0, shape)
    world = sc.world()
    routes = {}
    for forward in (False, True):
        rec = ScanRecorder(Lidar(LidarConfig(**LIDAR_PRESETS["car_ust10"])))
        planner = GapSubgoalPlanner([*sc.goal_m, 0.0], rec, PlannerConfig(forward_only=forward))
        rec.scan(world, np.zeros(3), 0.0)
        planner(0.0, np.zeros(3))
        routes[forward] = planner.route_m
    assert routes[False][1:, 0].min() < -0.3  # the unseen way out behind the car
    assert routes[True][1:, 0].min() >= -0.05 - 1e-9
    with pytest.raises(ValueError, match="planner.forward_only"):
        PlannerConfig(forward_only="yes")


def test_car_planner_settings_are_the_cars_only(tmp_path):
    car_runs, _ = plan_runs(BatchSpec(worlds=["car:gap:0"], plant="ackermann", config="car", planner="gap",
                                      out_dir=tmp_path))
    p = car_runs[0].planner
    assert p["forward_only"] is True and p["lookahead_m"] == pytest.approx(0.7)  # 0.7 R_min, R_min = 1 m
    jackal_runs, _ = plan_runs(BatchSpec(worlds=[car_runs[0].world.path], plant="diff_drive", config="jackal",
                                         planner="gap", pairs_file=None, num_pairs=1, out_dir=tmp_path))
    q = jackal_runs[0].planner
    # The PlannerConfig defaults, as before, and no new field in the run's key.
    assert "forward_only" not in q and q["lookahead_m"] == 1.5


def test_cli_car_set_with_the_car_defaults(tmp_path, capsys):
    # `pcmpc bench-worlds car:corridor:0 --plant ackermann --config car`: the car's lidar
    # (car_ust10) and its footprint polygon are the ackermann plant's auto choices.
    from argparse import Namespace

    from pcmpc.cli import main
    from pcmpc.cli.bench_worlds import config_footprint, lidar_fields

    ns = Namespace(plant="ackermann", lidar="auto", lidar_fov_deg=None, lidar_beams=None, lidar_range=None,
                   lidar_offset_m=None, lidar_noise=None)
    f = lidar_fields(ns)
    assert f["num_beams"] == 1081 and f["mount_x_m"] == 0.55
    cfg, _ = resolve_config("car")
    assert config_footprint("car") == tuple(tuple(v) for v in cfg.footprint.vertices_m)
    assert config_footprint("ground_robot") is None  # a circle footprint: the disc
    argv = ["bench-worlds", "car:corridor:0", "--plant", "ackermann", "--config", "car", "--out", str(tmp_path),
            "--workers", "1", "--no-progress", "--duration", "30"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| car_corridor | ackermann | pcmpc | none | car | 1 | 1/1 (100 %) | 0/1 (0 %) |" in out
    rec = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[0])
    assert rec["footprint_m"] == [list(v) for v in cfg.footprint.vertices_m] and rec["outcome"] == "success"
