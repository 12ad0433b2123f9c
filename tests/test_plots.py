"""Tests of pcmpc.plots: files written at the expected pixel size, world drawing, grid
orientation, the reference lines of the time-series figures, the animation. Headless."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from pcmpc import plots
from pcmpc.sim.runner import RunLog, Termination
from pcmpc.sim.worlds import OccupancyGrid, World, load_map_server_yaml

D_S = 0.7


def _world() -> World:
    square = np.array([[2.0, 3.0], [3.0, 3.0], [3.0, 4.0], [2.0, 4.0]])
    return World(circles=np.array([[0.0, 2.5, 0.5], [-2.0, 4.0, 0.3]]), polygons=(square,), source="two_circles")


def _synthetic_log(steps: int = 40, world: World | None = None) -> RunLog:
    """A RunLog with hand-made arrays: a straight climb-and-fly from (0,0) toward (0,5)
    that swerves around the circle at (0, 2.5); a few non-optimal steps."""
    ts = 0.1
    t = np.arange(steps) * ts
    s = np.linspace(0.0, 1.0, steps)
    pos = np.column_stack((1.3 * np.sin(np.pi * s), 5.0 * s, np.minimum(2.0, 4 * s)))
    vel = np.gradient(pos, ts, axis=0)
    n = 20
    pred = pos[:, None, :] + vel[:, None, :] * (ts * np.arange(n + 1))[None, :, None]
    circle = np.array([0.0, 2.5])
    ang = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    ring = circle + 0.5 * np.column_stack((np.cos(ang), np.sin(ang)))
    clouds = tuple(ring[np.linalg.norm(ring - p[:2], axis=1) < 10.0] for p in pos)
    d = np.array([np.linalg.norm(ring - p[:2], axis=1).min() for p in pos])
    status = ["optimal"] * steps
    status[steps // 3] = "safe_suboptimal"
    status[steps // 2] = "recovery"
    solve = 1e-3 * (0.5 + np.abs(np.sin(np.arange(steps))))
    return RunLog(
        time_s=t,
        position_m=pos,
        velocity_mps=vel,
        yaw_rad=np.zeros(steps),
        command_mps=vel,
        predicted_positions_m=pred,
        cloud_size=np.array([len(c) for c in clouds]),
        min_lidar_distance_m=d,
        min_true_distance_m=d,
        solve_time_s=solve,
        inner_iterations=np.full(steps, 12),
        status=tuple(status),
        clouds_world=clouds,
        final_position_m=pos[-1] + vel[-1] * ts,
        termination=Termination.REACHED,
        goal_m=np.array([0.0, 5.0, 2.0]),
        start_m=pos[0].copy(),
        safety_distance_m=D_S,
        body_radius_m=0.25,
        sample_time_s=ts,
        world=world if world is not None else _world(),
        plant="kinematic",
        name="synthetic",
    )


@pytest.fixture(scope="module")
def log() -> RunLog:
    return _synthetic_log()


def _png_matches(path, fig: Figure) -> None:
    assert path.is_file() and path.stat().st_size > 1000
    with Image.open(path) as im:
        assert im.format == "PNG"
        w, h = (fig.get_size_inches() * plots.DPI).round().astype(int)
        assert im.size == (w, h)


def _axes(width_in: float = 4.0, height_in: float = 4.0):
    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _pixel(fig: Figure, ax, x: float, y: float) -> np.ndarray:
    """RGB (0-255) of the rendered figure at world point (x, y)."""
    fig.canvas.draw()
    buf = np.asarray(fig.canvas.buffer_rgba())
    px, py = ax.transData.transform((x, y))
    return buf[int(round(buf.shape[0] - py)), int(round(px)), :3].astype(int)


def _is_dark(rgb: np.ndarray) -> bool:
    return bool(rgb.max() < 120)


def _is_white(rgb: np.ndarray) -> bool:
    return bool(rgb.min() > 240)


# -- plot_world ---------------------------------------------------------------------------


def test_plot_world_draws_one_patch_per_obstacle():
    fig, ax = _axes()
    artists = plots.plot_world(ax, _world())
    assert len(ax.patches) == 3 and len(artists) == 3
    assert len(ax.images) == 0
    assert ax.get_aspect() == 1.0
    # Default view: the whole world (bounds (-2.3, 2.0) .. (3, 4)) with a margin.
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 < -2.3 and x1 > 3.0 and y0 < 2.0 and y1 > 4.0
    # The obstacles are filled where they are.
    assert _pixel(fig, ax, 0.0, 2.5).max() < 160  # obstacle grey 0.55 = 140
    assert _is_white(_pixel(fig, ax, 1.0, 4.5))


def test_plot_world_bounds_and_height():
    world = World(
        circles=np.array([[0.0, 0.0, 0.5], [2.0, 0.0, 0.5]]),
        circle_z_m=np.array([[0.0, 1.0], [0.0, 5.0]]),
    )
    fig, ax = _axes()
    plots.plot_world(ax, world, bounds=(-1.0, -2.0, 3.0, 2.0), height_m=2.0)
    assert ax.get_xlim() == (-1.0, 3.0) and ax.get_ylim() == (-2.0, 2.0)
    low, tall = ax.patches
    # The low cylinder is flown over at 2 m: outline only; the tall one is solid.
    assert low.get_facecolor()[3] == 0.0 and tall.get_facecolor()[3] == 1.0


def _grid_world(yaw: float = 0.0) -> World:
    occ = np.zeros((4, 5), dtype=bool)
    occ[3, 0] = True  # grid row iy = H - 1 is the top (max y); column 0 is min x
    return World(grid=OccupancyGrid(occupied=occ, resolution_m=0.5, origin_xy_m=(1.0, -2.0), origin_yaw_rad=yaw))


def test_grid_image_extent_and_orientation():
    fig, ax = _axes()
    plots.plot_world(ax, _grid_world())
    (im,) = ax.images
    assert im.get_extent() == pytest.approx([1.0, 3.5, -2.0, 0.0])
    assert im.origin == "lower"
    arr = np.asarray(im.get_array())
    assert arr.shape[:2] == (4, 5) and arr[3, 0, 3] == 1.0 and arr[..., 3].sum() == 1.0
    # Rendered: the occupied cell is at the max-y / min-x corner, nothing at the others.
    assert _is_dark(_pixel(fig, ax, 1.25, -0.25))
    for x, y in ((3.25, -0.25), (1.25, -1.75), (3.25, -1.75)):
        assert _is_white(_pixel(fig, ax, x, y))


def test_map_server_top_left_pixel_is_max_y_min_x(tmp_path):
    # 5 x 4 image, only the top-left pixel black (occupied); origin (1, -2), 0.5 m cells.
    rows = [[0, 254, 254, 254, 254]] + [[254] * 5] * 3
    (tmp_path / "m.pgm").write_text("P2\n5 4\n255\n" + "\n".join(" ".join(map(str, r)) for r in rows) + "\n")
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    world = load_map_server_yaml(tmp_path / "m.yaml")
    fig, ax = _axes()
    plots.plot_world(ax, world)
    assert _is_dark(_pixel(fig, ax, 1.25, -0.25))
    assert _is_white(_pixel(fig, ax, 1.25, -1.75))
    assert _is_white(_pixel(fig, ax, 3.25, -0.25))


def test_grid_yaw_rotates_about_origin():
    # Rotated by +90 deg about (1, -2): grid-frame (x, y) -> world (1 - y, -2 + x). The
    # top-left cell (grid centre (0.25, 1.75)) lands at (-0.75, -1.75).
    fig, ax = _axes()
    plots.plot_world(ax, _grid_world(yaw=math.pi / 2))
    assert _is_dark(_pixel(fig, ax, -0.75, -1.75))
    assert _is_white(_pixel(fig, ax, 1.25, -0.25))
    assert _is_white(_pixel(fig, ax, 0.75, -1.75))  # the bottom-left cell, empty


# -- figures ------------------------------------------------------------------------------


def test_plot_trajectory_writes_png(tmp_path, log):
    path = tmp_path / "sub" / "traj.png"
    fig = plots.plot_trajectory(log, path)
    _png_matches(path, fig)
    ax = fig.axes[0]
    assert "synthetic" in ax.get_title() and "kinematic" in ax.get_title() and "reached" in ax.get_title()
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    # Obstacles (3) + the body disc and the d_s circle at the closest approach.
    radii = sorted(p.get_radius() for p in ax.patches if hasattr(p, "get_radius"))
    assert D_S in radii and 0.25 in radii
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("d_s" in s for s in labels) and "goal" in labels and "start" in labels
    # The view holds the whole path and the goal.
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    traj = log.trajectory_m()
    assert x0 < traj[:, 0].min() and x1 > traj[:, 0].max() and y0 < 0.0 and y1 > 5.0


def test_plot_trajectory_no_file_without_path(tmp_path, log, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for mode in ("sampled", "all", "last", "none"):
        assert isinstance(plots.plot_trajectory(log, show_clouds=mode), Figure)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="show_clouds"):
        plots.plot_trajectory(log, show_clouds="every")


def test_plot_trajectory_zooms_into_large_map(log):
    big = np.zeros((400, 400), dtype=bool)
    big[[0, -1], :] = True
    world = World(grid=OccupancyGrid(occupied=big, resolution_m=0.1, origin_xy_m=(-20.0, -20.0)))
    fig = plots.plot_trajectory(_synthetic_log(world=world))
    x0, x1 = fig.axes[0].get_xlim()
    y0, y1 = fig.axes[0].get_ylim()
    assert x1 - x0 < 15.0 and y1 - y0 < 15.0  # not the 40 m map
    assert y0 < 0.0 and y1 > 5.0


def test_plot_min_distance(tmp_path, log):
    path = tmp_path / "d.png"
    fig = plots.plot_min_distance(log, path)
    _png_matches(path, fig)
    ax = fig.axes[0]
    ds_lines = [ln for ln in ax.lines if np.allclose(ln.get_ydata(), D_S) and "d_s" in ln.get_label()]
    assert len(ds_lines) == 1
    assert ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] > D_S
    dmin = log.min_lidar_distance_m.min()
    assert any(f"{dmin:.3f}" in t.get_text() for t in ax.texts)
    assert ax.get_xlabel() == "time [s]" and ax.get_ylabel() == "distance [m]"


def test_plot_min_distance_handles_inf():
    d = _synthetic_log(10)
    log = RunLog(**{**d.__dict__, "min_lidar_distance_m": np.full(10, np.inf), "min_true_distance_m": np.full(10, np.inf)})
    fig = plots.plot_min_distance(log)
    assert fig.axes[0].get_ylim()[1] > D_S


def test_plot_solve_time(tmp_path, log):
    path = tmp_path / "s.png"
    fig = plots.plot_solve_time(log, path)
    _png_matches(path, fig)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    lo, hi = ax.get_ylim()
    assert lo < 1e3 * log.solve_time_s.min() and hi > 100.0  # the ms solves and the 100 ms line
    labels = [ln.get_label() for ln in ax.lines] + [c.get_label() for c in ax.collections]
    assert any(s.startswith("mean") for s in labels) and any(s.startswith("peak") for s in labels)
    assert any("T_s = 100 ms" in s for s in labels)
    assert any(s.startswith("safe_suboptimal (1 step)") for s in labels)
    assert any(s.startswith("recovery (1 step)") for s in labels)


def test_plot_run_and_gif(tmp_path, log):
    paths = plots.plot_run(log, tmp_path / "out", prefix="a_", gif=True)
    assert set(paths) == {"trajectory", "min_distance", "solve_time", "gif"}
    assert [p.name for p in paths.values()] == ["a_trajectory.png", "a_min_distance.png", "a_solve_time.png", "a_run.gif"]
    for p in paths.values():
        assert p.is_file() and p.stat().st_size > 1000
    with Image.open(paths["gif"]) as im:
        assert im.format == "GIF" and im.n_frames == log.steps
    assert "gif" not in plots.plot_run(log, tmp_path / "o2")


def test_animate_run_subsamples_frames(tmp_path, log):
    path = plots.animate_run(log, tmp_path / "r.gif", fps=5, max_frames=7)
    with Image.open(path) as im:
        assert im.n_frames == 7
        assert im.info["duration"] == 200
        assert im.size[0] > 300 and im.size[1] > 300
        # Frames differ (the vehicle moves).
        im.seek(0)
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(6)
        last = np.asarray(im.convert("RGB"))
        assert np.any(first != last)
    with pytest.raises(ValueError):
        plots.animate_run(log, tmp_path / "x.gif", max_frames=0)


def test_closed_loop_run_end_to_end(tmp_path):
    from pcmpc import BackupController
    from pcmpc.sim.lidar import Lidar, LidarConfig
    from pcmpc.sim.plants import KinematicPlant
    from pcmpc.sim.runner import RunConfig, run_closed_loop
    from pcmpc.sim.worlds import world_from_obstacles

    world = world_from_obstacles([{"type": "cylinder", "center": [0, 2.5], "radius": 0.5}], source="A")
    lidar = Lidar(LidarConfig(angle_min_rad=-math.pi + math.radians(0.25)))
    run = run_closed_loop(world, BackupController(), KinematicPlant(), lidar, [0, 5, 2], [0, 0, 0], RunConfig(duration_s=6))
    paths = plots.plot_run(run, tmp_path, gif=True)
    fig = plots.plot_trajectory(run)
    _png_matches(paths["trajectory"], fig)
    with Image.open(paths["gif"]) as im:
        assert im.n_frames == min(run.steps, 200)
