"""Moving obstacles: trajectories, exact ray/distance queries, loaders and generators."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from pcmpc.sim.worlds import (
    Box,
    ConstantVelocity,
    Disc,
    MovingObstacle,
    WaypointPath,
    World,
    WorldFileError,
    load_sdf_world,
    load_world,
    world_from_obstacles,
)
from pcmpc.sim.worlds.pedestrians import load_pedestrian_tracks
from pcmpc.sim.worlds.walkers import crowd_crossing, random_walkers, walker_toward

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
ZARA = DATA / "pedestrians" / "crowds_zara01.txt"


# ---------------------------------------------------------------------------------------
# Trajectories against hand-computed positions
# ---------------------------------------------------------------------------------------


def test_constant_velocity_positions():
    tr = ConstantVelocity((1.0, 2.0), (0.5, -1.0), start_time_s=2.0, yaw_rad=0.3)
    # t = 6: 4 s after the start -> (1 + 2, 2 - 4).
    assert tr.pose_at(6.0) == pytest.approx((3.0, -2.0, 0.3, True))
    # Before the start it extrapolates backwards: t = 0 -> (1 - 1, 2 + 2).
    assert tr.pose_at(0.0)[:2] == pytest.approx((0.0, 4.0))


def test_waypoint_path_interpolation_hold_and_absent():
    times = [1.0, 3.0, 7.0]
    pos = [[0.0, 0.0], [2.0, 0.0], [2.0, 4.0]]
    hold = WaypointPath(times, pos, yaws_rad=[0.0, 0.0, 1.0])
    # t = 2: halfway along the first leg. t = 5: halfway up the second, yaw halfway.
    assert hold.pose_at(2.0) == pytest.approx((1.0, 0.0, 0.0, True))
    assert hold.pose_at(5.0) == pytest.approx((2.0, 2.0, 0.5, True))
    assert hold.pose_at(0.0) == pytest.approx((0.0, 0.0, 0.0, True))  # holds the first pose
    assert hold.pose_at(9.0) == pytest.approx((2.0, 4.0, 1.0, True))  # and the last
    absent = WaypointPath(times, pos, outside="absent")
    assert absent.pose_at(0.5)[3] is False and absent.pose_at(7.5)[3] is False
    assert absent.pose_at(1.0)[3] is True and absent.pose_at(7.0)[3] is True


def test_waypoint_path_loop_and_yaw_the_short_way():
    # Period 4 s: t = 9 is t = 1 of the loop -> 1/2 of the first 2 s leg.
    loop = WaypointPath([0.0, 2.0, 4.0], [[0, 0], [4, 0], [4, 4]], loop=True)
    assert loop.pose_at(9.0)[:2] == pytest.approx((2.0, 0.0))
    assert loop.pose_at(4.0 + 3.0)[:2] == pytest.approx((4.0, 2.0))
    # From 170° to -170° the short way crosses 180°: halfway is ±180°.
    turn = WaypointPath([0.0, 1.0], [[0, 0], [1, 0]], yaws_rad=[math.radians(170), math.radians(-170)])
    assert abs(math.cos(turn.pose_at(0.5)[2]) + 1.0) < 1e-12


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(times_s=[0.0, 0.0], positions_m=[[0, 0], [1, 1]]), "strictly increasing"),
        (dict(times_s=[0.0, 1.0], positions_m=[[0, 0]]), "positions_m"),
        (dict(times_s=[0.0], positions_m=[[0, 0]], loop=True), "loop"),
        (dict(times_s=[0.0, 1.0], positions_m=[[0, 0], [1, 0]], outside="vanish"), "outside"),
    ],
)
def test_waypoint_path_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        WaypointPath(**kwargs)


# ---------------------------------------------------------------------------------------
# Exact queries against brute force
# ---------------------------------------------------------------------------------------


def _march(world, origin, angle, time_s, tmax=10.0, step=1e-3):
    """Brute-force ray march: first t on a 1 mm grid where the distance is 0."""
    u = np.array([math.cos(angle), math.sin(angle)])
    ts = np.arange(0.0, tmax, step)
    d = world.distance(origin + ts[:, None] * u, time_s=time_s)
    hit = np.nonzero(d <= 0.0)[0]
    return ts[hit[0]] if hit.size else math.inf


def test_ray_moving_disc_and_box_against_ray_march():
    rng = np.random.default_rng(3)
    obstacles = (
        MovingObstacle(Disc(0.4), ConstantVelocity((3.0, -2.0), (0.0, 1.0))),
        MovingObstacle(Box((1.2, 0.4)), WaypointPath([0.0, 4.0], [[-3, 1], [-1, 3]], yaws_rad=[0.0, 2.0])),
    )
    world = World(moving=obstacles)
    checked = 0
    for _ in range(60):
        t = rng.uniform(0.0, 4.0)
        origin = rng.uniform(-1.0, 1.0, 2)
        # Aim near one obstacle's current centre so that most rays hit, some graze or miss.
        poses, _ = world.moving.poses_at(t)
        c = poses[rng.integers(2), :2]
        ang = math.atan2(c[1] - origin[1], c[0] - origin[0]) + rng.uniform(-0.25, 0.25)
        exact = world.raycast(origin, [ang], 10.0, time_s=t)[0]
        ref = _march(world, origin, ang, t)
        if math.isinf(ref):
            # A 1 mm march can step over a grazing chord; the exact hit must then be
            # within a grazing band (no hit, or within 1 mm of a tangent).
            assert math.isinf(exact) or world.distance(origin + exact * np.array([math.cos(ang), math.sin(ang)]),
                                                        time_s=t) <= 1e-9
            continue
        checked += 1
        # The march reports the first sample inside: exact <= ref < exact + step.
        assert exact <= ref + 1e-12 and ref - exact < 1e-3 + 1e-9, (t, origin, ang, exact, ref)
    assert checked >= 30


def test_distance_to_moving_box_and_disc_exact():
    box = MovingObstacle(Box((2.0, 1.0)), ConstantVelocity((0.0, 0.0), (1.0, 0.0), yaw_rad=math.pi / 2))
    disc = MovingObstacle(Disc(0.5), ConstantVelocity((0.0, 10.0), (0.0, -1.0)))
    w = World(moving=(box, disc))
    # t = 1: box centred at (1, 0), turned 90°: half extents 0.5 along x, 1.0 along y.
    assert w.moving.distances([[3.0, 0.0]], 1.0)[0, 0] == pytest.approx(1.5)
    assert w.moving.distances([[1.0, 3.0]], 1.0)[0, 0] == pytest.approx(2.0)
    assert w.moving.distances([[2.5, 2.0]], 1.0)[0, 0] == pytest.approx(math.hypot(1.0, 1.0))
    # t = 1: disc at (0, 9): from (0, 6) 3 - 0.5.
    assert w.moving.distances([[0.0, 6.0]], 1.0)[0, 1] == pytest.approx(2.5)
    assert w.distance([[0.0, 6.0]], time_s=1.0)[0] == pytest.approx(2.5)


def test_static_world_unchanged_and_time_required_with_moving():
    static = world_from_obstacles([{"type": "cylinder", "center": [0, 2], "radius": 0.5}])
    pts = np.array([[0.0, 0.0], [1.0, 1.0]])
    a = static.distance(pts)
    assert np.array_equal(static.distance(pts, time_s=3.0), a)
    assert np.array_equal(static.raycast([0, 0], [1.0, 1.5], 10.0, time_s=1.0), static.raycast([0, 0], [1.0, 1.5], 10.0))
    moving = static.with_moving([MovingObstacle(Disc(0.2), ConstantVelocity((5, 0), (-1, 0)))])
    with pytest.raises(ValueError, match="time_s"):
        moving.distance(pts)
    with pytest.raises(ValueError, match="time_s"):
        moving.raycast([0, 0], [0.0], 10.0)
    assert np.array_equal(moving.static_distance(pts), a)
    # t = 4: the disc at (1, 0): ray along +x hits at 0.8.
    assert moving.raycast([0, 0], [0.0], 10.0, time_s=4.0)[0] == pytest.approx(0.8)


def test_primitive_yaml_moving_entries():
    w = world_from_obstacles([
        {"type": "disc", "radius": 0.25, "start": [5, 0], "velocity": [-1.0, 0.0], "start_time": 1.0},
        {"type": "box", "size": [1.0, 0.5], "path": [{"time": 0, "position": [0, 0]},
                                                      {"time": 2, "position": [2, 0], "yaw": 1.0}], "loop": True},
        {"type": "box", "center": [0, 5], "size": [1, 1]},
    ])
    assert len(w.polygons) == 1 and len(w.moving) == 2
    poses, present = w.moving.poses_at(3.0)
    # Disc: 2 s after its start -> (3, 0). Box: t = 3 is t = 1 of the 2 s loop -> (1, 0), yaw 0.5.
    assert poses[0, :2] == pytest.approx((3.0, 0.0))
    assert poses[1] == pytest.approx((1.0, 0.0, 0.5))
    assert present.all()
    with pytest.raises(WorldFileError, match=r"obstacles\[0\] \(disc\).*exactly one of 'velocity'"):
        world_from_obstacles([{"type": "disc", "radius": 0.2, "start": [0, 0]}])
    with pytest.raises(WorldFileError, match="strictly increasing"):
        world_from_obstacles([{"type": "disc", "radius": 0.2,
                               "path": [{"time": 1, "position": [0, 0]}, {"time": 1, "position": [1, 0]}]}])
    with pytest.raises(WorldFileError, match="unknown key"):
        world_from_obstacles([{"type": "disc", "radius": 0.2, "start": [0, 0], "velocity": [1, 0], "speed": 3}])


# ---------------------------------------------------------------------------------------
# SDF actors
# ---------------------------------------------------------------------------------------

_ACTOR_SDF = """\
<?xml version="1.0"?>
<sdf version="1.6">
  <world name="w">
    <model name="pillar"><static>true</static><pose>0 3 0.5 0 0 0</pose>
      <link name="l"><collision name="c"><geometry><cylinder><radius>0.2</radius><length>1</length></cylinder>
      </geometry></collision></link></model>
    <actor name="walker">
      <skin><filename>walk.dae</filename></skin>
      <script>
        <loop>true</loop>
        <delay_start>1.0</delay_start>
        <trajectory id="1" type="walk">
          <waypoint><time>0</time><pose>4 0 0 0 0 3.14159</pose></waypoint>
          <waypoint><time>4</time><pose>0 0 0 0 0 3.14159</pose></waypoint>
        </trajectory>
        <trajectory id="2" type="walk">
          <waypoint><time>0</time><pose>0 0 0 0 0 0</pose></waypoint>
          <waypoint><time>2</time><pose>0 2 0 0 0 1.5708</pose></waypoint>
        </trajectory>
      </script>
    </actor>
    <actor name="boxy">
      <link name="l"><collision name="c"><geometry><box><size>1 0.5 1</size></box></geometry></collision></link>
      <script><loop>false</loop><trajectory id="0" type="x">
        <waypoint><time>0</time><pose>0 -3 0 0 0 0</pose></waypoint>
        <waypoint><time>10</time><pose>10 -3 0 0 0 0</pose></waypoint>
      </trajectory></script>
    </actor>
    <actor name="plugin_driven"><plugin name="p" filename="libx.so"/></actor>
  </world>
</sdf>
"""


def test_sdf_actor_trajectories(tmp_path):
    f = tmp_path / "actors.world"
    f.write_text(_ACTOR_SDF)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        w = load_sdf_world(f)
    assert any("plugin_driven" in str(c.message) for c in caught)
    assert len(w.circles) == 1 and w.moving.names == ("walker", "boxy")
    walker, boxy = w.moving.obstacles
    assert isinstance(walker.shape, Disc) and walker.shape.radius_m == 0.25  # the person default
    assert isinstance(boxy.shape, Box) and boxy.shape.size_m == (1.0, 0.5)
    # Walker: delay 1 s; trajectory 1 over [1, 5] from (4, 0) to (0, 0); trajectory 2 over
    # [5, 7] from (0, 0) to (0, 2); looping with period 6 s (script of 0..6 s).
    assert walker.pose_at(0.5)[:2] == pytest.approx((4.0, 0.0))
    assert walker.pose_at(3.0)[:2] == pytest.approx((2.0, 0.0))
    assert walker.pose_at(6.0)[:2] == pytest.approx((0.0, 1.0))
    assert walker.pose_at(3.0 + 6.0)[:2] == pytest.approx((2.0, 0.0))
    # Box: no loop, holds its last pose.
    assert boxy.pose_at(20.0)[:2] == pytest.approx((10.0, -3.0))
    # Ray along +x from the origin at t = 3 hits the walker disc at 2 - 0.25.
    assert w.raycast([0.0, 0.0], [0.0], 10.0, time_s=3.0)[0] == pytest.approx(1.75)


def test_shared_sdf_worlds_still_load():
    barn = DATA / "barn" / "world_files" / "world_250.world"
    maze = DATA / "worlds" / "plywood_maze" / "maze_3_6x6.world"
    if not barn.is_file() or not maze.is_file():
        pytest.skip(f"shared data not found at {DATA} (external test data, see data README)")
    wb = load_world(barn)
    assert len(wb.circles) > 100 and not wb.has_moving
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # decoration models missing from the folder
        wm = load_world(maze, missing_models="skip")
    assert len(wm.polygons) > 10 and not wm.has_moving


# ---------------------------------------------------------------------------------------
# Pedestrian tracks
# ---------------------------------------------------------------------------------------


def test_pedestrian_loader_on_zara01():
    if not ZARA.is_file():
        pytest.skip(f"{ZARA} not found (external test data under ../shared/data)")
    w = load_pedestrian_tracks(ZARA)
    # README: 148 people, up to 20 at once, 2.5 Hz, ~15.5 x 12.5 m, median 1.15 m/s, p95 1.54.
    assert len(w.moving) == 148
    times = np.unique(np.concatenate([o.trajectory.times_s for o in w.moving.obstacles]))
    assert np.allclose(np.diff(times)[np.diff(times) < 0.41], 0.4)  # frame step 10 ids = 0.4 s
    assert max(int(w.moving.poses_at(t)[1].sum()) for t in times) == 20
    speeds = np.concatenate([
        np.linalg.norm(np.diff(o.trajectory.positions_m, axis=0), axis=1) / np.diff(o.trajectory.times_s)
        for o in w.moving.obstacles if o.trajectory.times_s.size > 1
    ])
    assert np.median(speeds) == pytest.approx(1.15, abs=0.02)
    assert np.percentile(speeds, 95) == pytest.approx(1.54, abs=0.03)
    # A person is absent before their first and after their last frame.
    first = w.moving.obstacles[0].trajectory
    assert w.moving.obstacles[0].pose_at(first.times_s[-1] + 0.1)[3] is False
    assert w.moving.obstacles[0].pose_at(first.times_s[0])[3] is True
    assert load_world(ZARA, frame_period_s=0.1).moving.obstacles[0].trajectory.duration_s == pytest.approx(
        first.duration_s / 4
    )


def test_pedestrian_loader_general_format_and_errors(tmp_path):
    f = tmp_path / "peds.txt"
    f.write_text("# frame ped x y\n0 7 0.0 0.0\n2 7 1.0 0.0\n2 9 5 5\n6 7 1.0 2.0\n")
    w = load_pedestrian_tracks(f, frame_period_s=0.5, radius_m=0.3)
    # Frame-id step = gcd of gaps {2, 4} = 2 -> frames 0, 2, 6 at 0, 0.5, 1.5 s.
    p7 = w.moving.obstacles[0]
    assert p7.name == "ped_7" and p7.shape.radius_m == 0.3
    assert p7.pose_at(1.0)[:2] == pytest.approx((1.0, 1.0))
    assert w.moving.obstacles[1].pose_at(0.5)[3] is True and w.moving.obstacles[1].pose_at(0.6)[3] is False
    bad = tmp_path / "bad.txt"
    bad.write_text("0 1 0.0\n")
    with pytest.raises(WorldFileError, match="line 1: expected 4 columns"):
        load_pedestrian_tracks(bad)
    with pytest.raises(ValueError, match="frame_period_s"):
        load_pedestrian_tracks(f, frame_period_s=0.0)


def test_pedestrian_lead_in_extends_tracks_backwards_along_their_first_velocity(tmp_path):
    f = tmp_path / "peds.txt"
    f.write_text("0 7 0.0 0.0\n2 7 1.0 0.0\n6 7 1.0 2.0\n2 9 5 5\n")
    w = load_pedestrian_tracks(f, frame_period_s=0.5, lead_in_s=2.0)
    p7, p9 = w.moving.obstacles
    # First velocity (1 m - 0 m) / 0.5 s = 2 m/s along +x: 2 s earlier the person was
    # 4 m behind the first sample, and half-way there at -1 s; the recorded part is as before.
    assert p7.pose_at(-2.0)[3] is True and p7.pose_at(-2.0)[:2] == pytest.approx((-4.0, 0.0))
    assert p7.pose_at(-1.0)[:2] == pytest.approx((-2.0, 0.0))
    assert p7.pose_at(-2.1)[3] is False
    assert p7.pose_at(1.0)[:2] == pytest.approx((1.0, 1.0))
    # a single sample has no velocity: unchanged (present at that instant only)
    assert p9.pose_at(0.5)[3] is True and p9.pose_at(0.4)[3] is False
    with pytest.raises(ValueError, match="lead_in_s"):
        load_pedestrian_tracks(f, lead_in_s=-1.0)


# ---------------------------------------------------------------------------------------
# Generators
# ---------------------------------------------------------------------------------------


def test_walker_toward_head_on_and_offset():
    head = walker_toward([1.0, 2.0], speed_mps=1.25, start_distance_m=5.0, approach_bearing_rad=math.pi / 2)
    # Starts 5 m along +y of the target, walks -y at 1.25 m/s: at the target at t = 4 s.
    assert head.pose_at(0.0)[:2] == pytest.approx((1.0, 7.0))
    assert head.pose_at(4.0)[:2] == pytest.approx((1.0, 2.0))
    side = walker_toward([0.0, 0.0], speed_mps=1.0, start_distance_m=6.0, lateral_offset_m=0.5)
    # Bearing 0: starts at (6, 0.5) walking -x; closest approach 0.5 m at t = 6.
    assert side.pose_at(6.0)[:2] == pytest.approx((0.0, 0.5))
    turned = walker_toward([0.0, 0.0], speed_mps=1.0, start_distance_m=6.0, heading_offset_rad=0.1)
    x, y, _, _ = turned.pose_at(6.0)
    assert math.hypot(x, y) == pytest.approx(2 * 6.0 * math.sin(0.05), rel=1e-9)


def test_crowd_is_seeded_and_keeps_clear():
    static = world_from_obstacles([{"type": "cylinder", "center": [2.0, 0.0], "radius": 0.8}])
    kw = dict(speed_range_mps=(0.5, 1.5), keep_clear=(0.0, 0.0, 1.25), world=static)
    a = crowd_crossing(np.random.default_rng(7), 15, (-5, 5, -5, 5), **kw)
    b = crowd_crossing(np.random.default_rng(7), 15, (-5, 5, -5, 5), **kw)
    assert [o.pose_at(3.3) for o in a] == [o.pose_at(3.3) for o in b]
    w = World(moving=a)
    poses, present = w.moving.poses_at(0.0)
    assert present.all()
    assert np.all(np.hypot(poses[:, 0], poses[:, 1]) > 1.25 + 0.25)
    # Every walker's leg stays clear of the static cylinder at all times.
    for t in np.linspace(0.0, 40.0, 401):
        p, _ = w.moving.poses_at(t)
        assert np.all(static.static_distance(p[:, :2]) > 0.25 - 1e-9)
    speeds = [np.linalg.norm(np.diff(o.trajectory.positions_m[:2], axis=0)) / np.diff(o.trajectory.times_s[:2])[0]
              for o in a]
    assert 0.5 <= min(speeds) and max(speeds) <= 1.5
    with pytest.raises(ValueError, match="too crowded"):
        crowd_crossing(np.random.default_rng(0), 1, (-1, 1, -1, 1), keep_clear=(0, 0, 5.0), max_tries=20)
    with pytest.raises(ValueError, match="Generator"):
        crowd_crossing(0, 1, (-1, 1, -1, 1))


def test_random_walkers_cover_the_duration():
    ws = random_walkers(np.random.default_rng(2), 4, (0, 10, 0, 10), duration_s=30.0, keep_clear=(5, 5, 1.0))
    assert all(o.trajectory.times_s[-1] >= 30.0 for o in ws)
    for o in ws:
        assert np.all((o.trajectory.positions_m >= 0) & (o.trajectory.positions_m <= 10))
        assert math.hypot(*(np.array(o.pose_at(0.0)[:2]) - 5)) > 1.25


def test_a_boxed_in_random_walker_holds_its_pose_instead_of_raising():
    # Random world 1806 with the safety campaign's walker draw (2 walkers, seed [1806, 16]):
    # walker 0 reaches a point from which no straight leg to a uniform point of the area
    # is clear in 1000 draws. It stops there (its path ends early) instead of raising.
    from pcmpc.sim.random_worlds import random_world

    rw = random_world(1806)
    ws = random_walkers(np.random.default_rng([1806, 16]), 2, (-5.0, 5.0, -3.5, 3.5), duration_s=40.0,
                        keep_clear=(float(rw.start_m[0]), float(rw.start_m[1]), 1.0), world=rw.world,
                        height_m=float(rw.start_m[2]))
    ends = [o.trajectory.times_s[-1] for o in ws]
    assert len(ws) == 2 and min(ends) < 40.0 <= max(ends), ends
    short = ws[int(np.argmin(ends))]
    last = short.trajectory.positions_m[-1]
    assert np.allclose(short.pose_at(min(ends))[:2], last)
    assert np.allclose(short.pose_at(39.0)[:2], last)  # it holds its pose to the end
