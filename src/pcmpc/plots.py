"""Figures of closed-loop runs: world map, trajectory, clearance, solve time, animation.

Everything is drawn in the world frame (metres, x right, y up, equal aspect), from a
:class:`pcmpc.sim.runner.RunLog`. The functions are headless-safe: figures are
``matplotlib.figure.Figure`` objects on an Agg canvas, never registered with pyplot, so
nothing is shown, no global figure state is touched and a figure is freed as soon as the
caller drops it. Each ``plot_*`` function returns its Figure and writes a file only when a
``path`` is given (PNG at :data:`DPI` dots per inch, pixel size = figure size x DPI).

Public API::

    plot_world(ax, world, *, bounds=None, height_m=None)     -> list of artists
    plot_trajectory(log, path=None, *, show_clouds="sampled", n_predictions=5) -> Figure
    plot_min_distance(log, path=None)                        -> Figure
    plot_solve_time(log, path=None)                          -> Figure
    plot_run(log, out_dir, *, prefix="", gif=False)          -> {"trajectory": Path, ...}
    animate_run(log, path, *, fps=10, max_frames=200)        -> Path (animated GIF)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from matplotlib.transforms import Affine2D
from PIL import Image  # a matplotlib dependency; PillowWriter uses it too

if TYPE_CHECKING:  # the core must not import the simulation layer at run time
    from .sim.runner import RunLog
    from .sim.worlds import World

__all__ = [
    "DPI",
    "plot_world",
    "plot_trajectory",
    "plot_min_distance",
    "plot_solve_time",
    "plot_run",
    "animate_run",
]

DPI = 120
"""Resolution of the PNG files, dots per inch."""
_GIF_DPI = 80  # the animation's resolution: ~440 px tall frames

# Colours shared by the figures, so one quantity looks the same everywhere.
_OBSTACLE_FACE = "0.55"
_OBSTACLE_EDGE = "0.25"
_GRID_OCCUPIED = (0.30, 0.30, 0.30, 1.0)
_GRID_UNKNOWN = (0.80, 0.80, 0.85, 0.6)
_CLOUD_SAMPLED = "tab:orange"
_CLOUD_LAST = "tab:red"
_PREDICTION = "magenta"  # stands out against the viridis path and the grey map
_SAFETY = "tab:red"
_STATUS_STYLE = {  # non-optimal CommandStatus values -> marker style in the solve-time plot
    "safe_suboptimal": dict(marker="^", color="tab:orange"),
    "recovery": dict(marker="X", color="tab:red"),
    "fallback": dict(marker="s", color="black"),
}
_CLOUD_CHOICES = ("sampled", "all", "last", "none")


# -- helpers ------------------------------------------------------------------------------


def _new_figure(width_in: float, height_in: float) -> Figure:
    """A Figure on its own Agg canvas (no pyplot, so no global registry to clean up)."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path | None) -> None:
    if path is None:
        return
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    # No bbox_inches="tight": the file's pixel size must be exactly figsize x DPI.
    fig.savefig(p, dpi=DPI)


def _steps(n: int) -> str:
    return f"{n} step" if n == 1 else f"{n} steps"


def _in_z(z_range: np.ndarray, height_m: float | None) -> bool:
    return height_m is None or bool(z_range[0] <= height_m <= z_range[1])


def _title(log: RunLog) -> str:
    name = log.name or Path(str(log.world.source)).stem or "run"
    term = getattr(log.termination, "value", str(log.termination))
    t_end = float(log.time_s[-1] + log.sample_time_s) if log.steps else 0.0
    return f"{name} \u2014 plant: {log.plant}, {term} after {t_end:.1f} s"


def _flight_height(log: RunLog) -> float | None:
    """The altitude at which to judge obstacle z-extents (median of the flight), metres."""
    z = log.trajectory_m()[:, 2]
    z = z[np.isfinite(z)]
    return float(np.median(z)) if z.size else None


def _region_of_interest(log: RunLog) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) to show, metres: trajectory, start, goal and the lidar point
    nearest at the closest approach, plus a margin.

    Small worlds are shown whole (their obstacles give context); large maps are cropped so
    that a 1 m manoeuvre is not a dot in a 20 m map. The box is widened to an aspect ratio
    within [0.6, 1.7] so a straight flight does not give a sliver of a figure."""
    pts = [log.trajectory_m()[:, :2], log.goal_m[None, :2], log.start_m[None, :2]]
    if log.steps:
        near = _nearest_point(log, _closest_approach(log))
        if near is not None:  # the obstacle that bounded the clearance belongs in the picture
            pts.append(near[None])
    pts = np.vstack(pts)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = float(np.max(hi - lo))
    margin = max(1.0, 2.0 * log.safety_distance_m, 0.15 * span)
    lo, hi = lo - margin, hi + margin
    wb = np.asarray(log.world.bounds, dtype=float)
    if np.any(wb[2:] > wb[:2]):
        w_lo, w_hi = np.minimum(lo, wb[:2] - 0.3), np.maximum(hi, wb[2:] + 0.3)
        # "Small" world: showing all of it costs at most 1.6x the ROI extent per axis.
        if np.all(w_hi - w_lo <= 1.6 * (hi - lo)):
            lo, hi = w_lo, w_hi
    size = hi - lo
    centre = 0.5 * (lo + hi)
    w, h = float(size[0]), float(size[1])
    if w < 0.6 * h:
        w = 0.6 * h
    elif w > 1.7 * h:
        h = w / 1.7
    return (centre[0] - w / 2, centre[1] - h / 2, centre[0] + w / 2, centre[1] + h / 2)


def _map_figure_size(roi: tuple[float, float, float, float], extra_width_in: float) -> tuple[float, float]:
    """Figure (width, height) in inches for a map of this ROI plus side material."""
    w, h = roi[2] - roi[0], roi[3] - roi[1]
    map_h = 6.5
    map_w = float(np.clip(map_h * w / h, 4.0, 11.0))
    return map_w + extra_width_in, map_h + 0.9  # + title and x label


def _fill_axes(fig: Figure, ax: Axes, roi: tuple[float, float, float, float]) -> None:
    """Widen ``roi`` to the aspect of the axes box the layout gives, then fix equal aspect.

    The figure size only approximates the ROI's aspect (title, labels, colour bar and
    legend take their share), and an equal-aspect map in a mismatched box leaves white
    bands; showing a little more of the world is better. ("datalim" would do the same
    but warns whenever both limits are set.)"""
    ax.set_aspect("auto")
    ax.set_xlim(roi[0], roi[2])
    ax.set_ylim(roi[1], roi[3])
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
    box = ax.get_position()
    fw, fh = fig.get_size_inches()
    box_w, box_h = box.width * fw, box.height * fh
    w, h = roi[2] - roi[0], roi[3] - roi[1]
    if box_w > 0 and box_h > 0 and w > 0 and h > 0:
        target = box_h / box_w  # height / width of the box
        if h / w < target:
            h = w * target
        else:
            w = h / target
        cx, cy = 0.5 * (roi[0] + roi[2]), 0.5 * (roi[1] + roi[3])
        ax.set_xlim(cx - w / 2, cx + w / 2)
        ax.set_ylim(cy - h / 2, cy + h / 2)
    ax.set_aspect("equal", adjustable="box")


def _finite_cloud(cloud: Any) -> np.ndarray:
    c = np.asarray(cloud, dtype=float).reshape(-1, 2)
    return c[np.all(np.isfinite(c), axis=1)]


def _cloud_steps(log: RunLog, show_clouds: str) -> tuple[np.ndarray, int | None]:
    """(sampled revolution indices, last index) of the clouds to draw for ``show_clouds``."""
    k = log.steps
    if k == 0 or show_clouds == "none":
        return np.zeros(0, dtype=int), None
    last = k - 1
    if show_clouds == "last":
        return np.zeros(0, dtype=int), last
    if show_clouds == "all":
        return np.arange(0, last), last
    # About eight revolutions: enough to see what the sensor saw along the way, few enough
    # that the obstacle outlines stay readable (every return of a revolution is drawn).
    stride = max(1, int(math.ceil(k / 8)))
    return np.arange(0, last, stride), last


def _closest_approach(log: RunLog) -> int:
    """Step of the smallest true clearance (lidar distance when the truth is missing)."""
    d = np.asarray(log.min_true_distance_m, dtype=float)
    if not np.any(np.isfinite(d)):
        d = np.asarray(log.min_lidar_distance_m, dtype=float)
    if not np.any(np.isfinite(d)):
        return log.steps - 1
    return int(np.nanargmin(np.where(np.isfinite(d), d, np.nan)))


def _nearest_point(log: RunLog, k: int) -> np.ndarray | None:
    """The lidar point of revolution ``k`` nearest to the vehicle, (2,) world, or None."""
    cloud = _finite_cloud(log.clouds_world[k])
    if not len(cloud):
        return None
    pk = np.asarray(log.position_m[k, :2], dtype=float)
    return cloud[int(np.argmin(np.linalg.norm(cloud - pk, axis=1)))]


# -- world --------------------------------------------------------------------------------


def plot_world(
    ax: Axes,
    world: World,
    *,
    bounds: tuple[float, float, float, float] | None = None,
    height_m: float | None = None,
) -> list[Any]:
    """Draw the world's obstacles on ``ax`` (world frame, metres, equal aspect).

    Circles and polygons become one filled grey patch each (``ax.patches``); the occupancy
    grid, if any, one image (``ax.images``): occupied cells dark grey, unknown cells faint,
    free cells transparent, placed with the grid's origin, resolution and yaw.

    bounds: (xmin, ymin, xmax, ymax) view limits, metres (the order of ``World.bounds``);
        None shows the whole world with a small margin (nothing is changed for an empty
        world, so the caller's limits survive).
    height_m: flight altitude, metres; obstacles whose z-extent excludes it (the vehicle
        flies over or under them) are drawn as dashed outlines only. None: all solid.
    Returns the artists added.
    """
    artists: list[Any] = []
    for i, (cx, cy, r) in enumerate(np.asarray(world.circles, dtype=float)):
        seen = _in_z(world.circle_z_m[i], height_m)
        patch = Circle(
            (cx, cy), r, facecolor=_OBSTACLE_FACE if seen else "none", edgecolor=_OBSTACLE_EDGE,
            linewidth=0.8, linestyle="-" if seen else "--", zorder=1,
        )
        artists.append(ax.add_patch(patch))
    for i, verts in enumerate(world.polygons):
        seen = _in_z(world.polygon_z_m[i], height_m)
        patch = Polygon(
            np.asarray(verts, dtype=float), closed=True, facecolor=_OBSTACLE_FACE if seen else "none",
            edgecolor=_OBSTACLE_EDGE, linewidth=0.8, linestyle="-" if seen else "--", zorder=1,
        )
        artists.append(ax.add_patch(patch))
    grid = world.grid
    if grid is not None:
        occ = np.asarray(grid.occupied, dtype=bool)
        rgba = np.zeros(occ.shape + (4,))
        if grid.unknown is not None:
            rgba[np.asarray(grid.unknown, dtype=bool)] = _GRID_UNKNOWN
        seen = grid.sees(height_m)
        rgba[occ] = _GRID_OCCUPIED if seen else (0.30, 0.30, 0.30, 0.35)
        h, w = occ.shape
        res = grid.resolution_m
        ox, oy = grid.origin_xy_m
        # occupied[iy, ix] has iy = 0 at the *bottom* (lowest y), see OccupancyGrid, hence
        # origin="lower". The extent is the unrotated grid rectangle; a map yaw rotates it
        # about the lower-left corner (the map_server origin pose).
        im = ax.imshow(
            rgba, origin="lower", extent=(ox, ox + w * res, oy, oy + h * res),
            interpolation="nearest", zorder=0.5,
        )
        if grid.origin_yaw_rad != 0.0:
            im.set_transform(Affine2D().rotate_around(ox, oy, grid.origin_yaw_rad) + ax.transData)
        artists.append(im)
    ax.set_aspect("equal", adjustable="box")
    if bounds is None:
        b = np.asarray(world.bounds, dtype=float)
        if np.any(b[2:] > b[:2]):
            pad = 0.05 * float(np.max(b[2:] - b[:2]))
            bounds = (b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad)
    if bounds is not None:
        ax.set_xlim(bounds[0], bounds[2])
        ax.set_ylim(bounds[1], bounds[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return artists


# -- trajectory ---------------------------------------------------------------------------


def plot_trajectory(
    log: RunLog,
    path: str | Path | None = None,
    *,
    show_clouds: str = "sampled",
    n_predictions: int = 5,
) -> Figure:
    """Top view of a run: world, flown path coloured by speed, lidar points, predictions.

    show_clouds: which lidar revolutions (world-frame points) to draw: "sampled" (about 8
        evenly spaced revolutions plus the last), "all", "last" or "none".
    n_predictions: how many of the controller's predicted trajectories (evenly spaced in
        time, dashed) to draw; 0 for none.
    The dashed red circle of radius d_s is centred at the closest approach (smallest true
    clearance), with a segment to the nearest lidar point of that revolution. The view is
    the region of interest (path, start, goal and a margin), not necessarily the whole map.
    Writes a PNG when ``path`` is given. Returns the Figure.
    """
    if show_clouds not in _CLOUD_CHOICES:
        raise ValueError(f"show_clouds must be one of {_CLOUD_CHOICES}, got {show_clouds!r}")
    roi = _region_of_interest(log)
    fig = _new_figure(*_map_figure_size(roi, extra_width_in=4.3))
    ax = fig.add_subplot()
    plot_world(ax, log.world, bounds=roi, height_m=_flight_height(log))
    handles: list[Any] = [
        Polygon(np.zeros((3, 2)), facecolor=_OBSTACLE_FACE, edgecolor=_OBSTACLE_EDGE, label="obstacle")
    ]

    sampled, last = _cloud_steps(log, show_clouds)
    if sampled.size:
        pts = np.vstack([_finite_cloud(log.clouds_world[k]) for k in sampled] + [np.zeros((0, 2))])
        ax.scatter(pts[:, 0], pts[:, 1], s=2, color=_CLOUD_SAMPLED, alpha=0.5, linewidths=0, zorder=2)
        stride = int(sampled[1] - sampled[0]) if sampled.size > 1 else 1
        what = "every revolution" if stride == 1 else f"every {stride} revolutions"
        handles.append(Line2D([], [], ls="", marker="o", ms=4, color=_CLOUD_SAMPLED, label=f"lidar, {what}"))
    if last is not None:
        pts = _finite_cloud(log.clouds_world[last])
        ax.scatter(pts[:, 0], pts[:, 1], s=5, color=_CLOUD_LAST, linewidths=0, zorder=3)
        handles.append(Line2D([], [], ls="", marker="o", ms=4, color=_CLOUD_LAST, label="lidar, last revolution"))

    if n_predictions > 0 and log.steps:
        idx = np.unique(np.linspace(0, log.steps - 1, int(n_predictions)).round().astype(int))
        for k in idx:
            pred = np.asarray(log.predicted_positions_m[k], dtype=float)
            # Above the flown path: a prediction mostly runs along it and would be hidden.
            ax.plot(pred[:, 0], pred[:, 1], "--", color=_PREDICTION, lw=1.2, zorder=6)
            ax.plot(pred[:, 0], pred[:, 1], ".", color=_PREDICTION, ms=3, zorder=6)
        horizon = log.predicted_positions_m.shape[1] - 1
        handles.append(
            Line2D([], [], ls="--", marker=".", ms=4, color=_PREDICTION,
                   label=f"predicted ({horizon} steps, {len(idx)} shown)")
        )

    traj = log.trajectory_m()
    if len(traj) >= 2:
        speed = np.linalg.norm(np.asarray(log.velocity_mps, dtype=float), axis=1)
        segs = np.stack([traj[:-1, :2], traj[1:, :2]], axis=1)
        lc = LineCollection(segs, cmap="viridis", linewidths=2.5, zorder=5)
        lc.set_array(speed)
        vmax = float(np.nanmax(speed)) if np.any(np.isfinite(speed)) else 1.0
        lc.set_clim(0.0, max(vmax, 1e-3))
        ax.add_collection(lc)
        cbar = fig.colorbar(lc, ax=ax, shrink=0.7, pad=0.02, fraction=0.04)
        cbar.set_label("speed [m/s]")
        handles.append(Line2D([], [], color=lc.cmap(0.6), lw=2.5, label="flown path (colour: speed)"))

    ax.plot(*log.start_m[:2], "o", color="tab:green", mec="black", ms=9, zorder=7)
    ax.plot(*log.goal_m[:2], "*", color="gold", mec="black", ms=15, zorder=7)
    ax.plot(*log.final_position_m[:2], "X", color="black", ms=8, zorder=7)
    handles += [
        Line2D([], [], ls="", marker="o", color="tab:green", mec="black", ms=8, label="start"),
        Line2D([], [], ls="", marker="*", color="gold", mec="black", ms=12, label="goal"),
        Line2D([], [], ls="", marker="X", color="black", ms=7, label="final position"),
    ]

    if log.steps:
        kc = _closest_approach(log)
        pc = np.asarray(log.position_m[kc, :2], dtype=float)
        ax.add_patch(Circle(pc, log.body_radius_m, facecolor="tab:purple", alpha=0.35, edgecolor="none", zorder=6))
        ax.add_patch(
            Circle(pc, log.safety_distance_m, fill=False, edgecolor=_SAFETY, ls="--", lw=1.5, zorder=6)
        )
        d_true = float(log.min_true_distance_m[kc])
        handles.append(
            Line2D([], [], ls="--", color=_SAFETY, lw=1.5,
                   label=f"d_s = {log.safety_distance_m:.2f} m at closest approach\n"
                         f"(t = {log.time_s[kc]:.1f} s, clearance {d_true:.3f} m)")
        )
        handles.append(
            Line2D([], [], ls="", marker="o", ms=9, color="tab:purple", alpha=0.35,
                   label=f"body, r = {log.body_radius_m:.2f} m")
        )
        near = _nearest_point(log, kc)
        if near is not None:
            ax.plot([pc[0], near[0]], [pc[1], near[1]], "-", color=_SAFETY, lw=1.0, zorder=6)
            ax.plot(*near, "o", color=_SAFETY, ms=3, zorder=6)

    ax.set_title(_title(log))
    # Outside the axes: a legend inside would cover the path or obstacles somewhere.
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    _fill_axes(fig, ax, roi)
    _save(fig, path)
    return fig


# -- time series --------------------------------------------------------------------------


def plot_min_distance(log: RunLog, path: str | Path | None = None) -> Figure:
    """Smallest lidar range of each revolution vs time (m over s), against d_s.

    Also drawn: the true clearance from the world geometry (thin dashed black), the line at
    d_s = ``log.safety_distance_m`` with the region below it shaded, the body radius
    (contact) and an annotation of the minimum lidar distance. Revolutions without a
    valid return (inf) are gaps. Writes a PNG when ``path`` is given. Returns the Figure.
    """
    fig = _new_figure(9.0, 4.5)
    ax = fig.add_subplot()
    t = np.asarray(log.time_s, dtype=float)
    d = np.asarray(log.min_lidar_distance_m, dtype=float)
    d_true = np.asarray(log.min_true_distance_m, dtype=float)
    d_plot = np.where(np.isfinite(d), d, np.nan)
    ds = float(log.safety_distance_m)
    finite = d[np.isfinite(d)]
    finite_true = d_true[np.isfinite(d_true)]
    top_data = max([0.0] + [float(a.max()) for a in (finite, finite_true) if a.size])
    # Headroom: the top fifth stays free of data for the annotation of the minimum.
    y_top = max(1.25 * top_data, 2.0 * ds)
    t_lo = float(t[0]) if t.size else 0.0
    t_hi = float(t[-1]) if t.size else 1.0
    if t_hi <= t_lo:
        t_hi = t_lo + log.sample_time_s

    ax.axhspan(0.0, ds, color=_SAFETY, alpha=0.10, lw=0, label="inside d_s")
    ax.axhline(ds, color=_SAFETY, ls="--", lw=1.5, label=f"d_s = {ds:.2f} m")
    ax.axhline(log.body_radius_m, color="tab:purple", ls=":", lw=1.2, label=f"body radius {log.body_radius_m:.2f} m (contact)")
    ax.plot(t, d_plot, color="tab:blue", lw=2.2, marker=".", ms=3, label="min lidar distance per revolution")
    # On top and dashed: it often coincides with the lidar curve (no range noise).
    ax.plot(t, np.where(np.isfinite(d_true), d_true, np.nan), color="black", ls="--", lw=0.9,
            label="true clearance (world geometry)")
    if finite.size:
        k = int(np.nanargmin(d_plot))
        gap = d[k] - ds
        ax.plot(t[k], d[k], "o", color="black", ms=6, zorder=5, clip_on=False)  # may sit on the y axis
        # The text sits in the free top band (see y_top), above the point where possible,
        # so it covers neither the curve nor the d_s line; the arrow points at the minimum.
        x_frac = float(np.clip((t[k] - t_lo) / (t_hi - t_lo), 0.2, 0.8))
        right_half = x_frac > 0.5
        ax.annotate(
            f"min {d[k]:.3f} m at t = {t[k]:.1f} s\n({gap:+.3f} m from d_s)",
            xy=(t[k], d[k]), xytext=(x_frac + (-0.05 if right_half else 0.05), 0.97), textcoords="axes fraction",
            va="top",
            ha="right" if right_half else "left", fontsize=9,
            arrowprops=dict(arrowstyle="->", color="black", lw=0.8),
            bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.9),
        )
    ax.set_xlim(t_lo, t_hi)
    ax.set_ylim(0.0, y_top)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(f"Minimum distance \u2014 {_title(log)}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    _save(fig, path)
    return fig


def plot_solve_time(log: RunLog, path: str | Path | None = None) -> Figure:
    """Controller solve time per control step (ms, log scale) vs time (s).

    Horizontal lines: mean and peak (values in the legend) and the sample time T_s (the
    real-time budget). Steps whose status is not "optimal" get a marker per status.
    A log axis because the solves (~0.1-10 ms) and T_s (100 ms) differ by decades.
    Writes a PNG when ``path`` is given. Returns the Figure.
    """
    fig = _new_figure(9.0, 4.5)
    ax = fig.add_subplot()
    t = np.asarray(log.time_s, dtype=float)
    ms = 1e3 * np.asarray(log.solve_time_s, dtype=float)
    ts_ms = 1e3 * float(log.sample_time_s)
    # A 0 s solve (e.g. an empty cloud short-circuit) has no place on a log axis.
    # Such steps are drawn at half the smallest positive time, at the bottom of the axis.
    usable = np.isfinite(ms) & (ms > 0)
    pos = ms[usable]
    floor = float(pos.min()) / 2 if pos.size else 1e-3
    ms_plot = np.where(usable, ms, floor)
    ax.plot(t, ms_plot, color="tab:blue", lw=1.0, marker=".", ms=3, label="solve time per step")
    if pos.size:
        mean, peak = float(pos.mean()), float(pos.max())
        ax.axhline(mean, color="tab:green", ls="-.", lw=1.3, label=f"mean {mean:.2f} ms")
        ax.axhline(peak, color="tab:orange", ls="--", lw=1.3, label=f"peak {peak:.2f} ms")
    ax.axhline(ts_ms, color=_SAFETY, ls="-", lw=1.5, label=f"sample time T_s = {ts_ms:.0f} ms")
    status = np.asarray(log.status, dtype=object)
    for name, style in _STATUS_STYLE.items():
        sel = status == name
        if np.any(sel):
            ax.scatter(t[sel], ms_plot[sel], s=40, zorder=5, label=f"{name} ({_steps(int(sel.sum()))})", **style)
    other = ~np.isin(status, ["optimal", *_STATUS_STYLE])
    if np.any(other):
        ax.scatter(t[other], ms_plot[other], s=40, marker="D", color="tab:gray", zorder=5,
                   label=f"other status ({_steps(int(other.sum()))})")
    ax.set_yscale("log")
    lo = (floor if not usable.all() or not pos.size else float(pos.min())) / 1.5
    ax.set_ylim(lo, max(ts_ms, float(pos.max()) if pos.size else ts_ms) * 2.0)
    if t.size:
        ax.set_xlim(float(t[0]), max(float(t[-1]), float(t[0]) + log.sample_time_s))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("solve time [ms]")
    n_opt = int(np.sum(status == "optimal"))
    ax.set_title(f"Solve time ({n_opt}/{len(status)} optimal) \u2014 {_title(log)}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    _save(fig, path)
    return fig


# -- all figures, animation ----------------------------------------------------------------


def plot_run(log: RunLog, out_dir: str | Path, *, prefix: str = "", gif: bool = False) -> dict[str, Path]:
    """Write the standard figures of a run into ``out_dir`` (created if needed).

    Files: ``{prefix}trajectory.png``, ``{prefix}min_distance.png``,
    ``{prefix}solve_time.png`` and, if ``gif``, ``{prefix}run.gif``.
    Returns {"trajectory", "min_distance", "solve_time"[, "gif"]} -> Path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "trajectory": out / f"{prefix}trajectory.png",
        "min_distance": out / f"{prefix}min_distance.png",
        "solve_time": out / f"{prefix}solve_time.png",
    }
    plot_trajectory(log, paths["trajectory"])
    plot_min_distance(log, paths["min_distance"])
    plot_solve_time(log, paths["solve_time"])
    if gif:
        paths["gif"] = animate_run(log, out / f"{prefix}run.gif")
    return paths


class _CanvasPillowWriter(PillowWriter):
    """A PillowWriter that takes each frame from the canvas as it stands.

    PillowWriter.grab_frame re-renders the whole figure through savefig (layout, ticks,
    the map image: ~50-150 ms a frame); the animation instead blits only the moving
    artists onto a cached background (well under 1 ms), so the frame is read straight
    from the Agg buffer. The GIF is still assembled and written by Pillow."""

    def setup(self, fig: Figure, outfile: Any, dpi: float | None = None) -> None:
        super().setup(fig, outfile, dpi=dpi)
        self._canvas_frames: list[Any] = []

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        self._canvas_frames.append(Image.fromarray(rgba[..., :3].copy(), mode="RGB"))

    def finish(self) -> None:
        frames = self._canvas_frames
        # One palette for the whole GIF, from a strip of a few frames: quantising every
        # frame on its own costs ~10 ms a frame and makes the map colours flicker.
        picks = [frames[i] for i in sorted({0, len(frames) // 3, 2 * len(frames) // 3, len(frames) - 1})]
        w, h = picks[0].size
        strip = Image.new("RGB", (w * len(picks), h))
        for i, im in enumerate(picks):
            strip.paste(im, (i * w, 0))
        palette = strip.quantize(colors=256, method=Image.Quantize.MEDIANCUT)
        indexed = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in frames]
        indexed[0].save(
            self.outfile, save_all=True, append_images=indexed[1:], duration=int(round(1000 / self.fps)), loop=0
        )


def animate_run(log: RunLog, path: str | Path, *, fps: int = 10, max_frames: int = 200) -> Path:
    """Animated GIF of a run (top view), one frame per control step, subsampled evenly
    to at most ``max_frames`` frames (the first and last step always included).

    Per frame: the world, the path flown so far, the vehicle (filled disc of
    ``body_radius_m``, dashed circle of d_s), that step's lidar points and predicted
    trajectory, and the time, speed, min lidar distance and solve status.
    fps: playback frames per second (with subsampling the GIF plays faster than real time;
    the time stamp in each frame is the simulated one). Returns the path written.
    """
    if int(max_frames) < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames!r}")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    if log.steps == 0:
        raise ValueError("the log has no steps to animate")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    frames = np.unique(np.linspace(0, log.steps - 1, min(log.steps, int(max_frames))).round().astype(int))

    roi = _region_of_interest(log)
    # ~440 px tall at 80 dpi: small frames keep the GIF small and fast to write; never
    # narrower than 0.9 x the height, or the title and the info box would not fit.
    h_in = 5.5
    aspect = (roi[2] - roi[0]) / (roi[3] - roi[1])
    w_in = float(np.clip(h_in * aspect, 0.9 * h_in, 1.8 * h_in))
    fig = Figure(figsize=(w_in, h_in), dpi=_GIF_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    plot_world(ax, log.world, bounds=roi, height_m=_flight_height(log))
    ax.set_title(_title(log), fontsize=9)
    ax.plot(*log.goal_m[:2], "*", color="gold", mec="black", ms=13, zorder=7)
    ax.plot(*log.start_m[:2], "o", color="tab:green", mec="black", ms=7, zorder=7)
    ax.legend(
        handles=[
            Line2D([], [], color="tab:green", lw=2, label="flown"),
            Line2D([], [], ls="--", color=_PREDICTION, label="predicted"),
            Line2D([], [], ls="", marker="o", ms=3, color=_CLOUD_LAST, label="lidar"),
            Line2D([], [], ls="", marker="o", ms=7, color="tab:purple", alpha=0.6, label="body"),
            Line2D([], [], ls="--", color=_SAFETY, label=f"d_s = {log.safety_distance_m:.2f} m"),
        ],
        loc="lower right", fontsize=7, framealpha=0.85,
    )
    # Moving artists are "animated": left out of the background, drawn per frame.
    cloud_sc = ax.scatter(np.zeros(0), np.zeros(0), s=4, color=_CLOUD_LAST, linewidths=0, zorder=3, animated=True)
    path_line, = ax.plot([], [], "-", color="tab:green", lw=2.0, zorder=4, animated=True)
    body = ax.add_patch(
        Circle((0, 0), log.body_radius_m, facecolor="tab:purple", alpha=0.5, edgecolor="black", lw=0.8,
               zorder=5, animated=True)
    )
    # Over the body: the prediction starts at its centre and would be hidden.
    pred_line, = ax.plot([], [], "--.", color=_PREDICTION, lw=1.2, ms=3, zorder=6, animated=True)
    safety = ax.add_patch(
        Circle((0, 0), log.safety_distance_m, fill=False, edgecolor=_SAFETY, ls="--", lw=1.2, zorder=6, animated=True)
    )
    info = ax.text(
        0.02, 0.98, "", transform=ax.transAxes, va="top", ha="left", fontsize=8, family="monospace",
        bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.85), zorder=8, animated=True,
    )
    moving = (cloud_sc, path_line, body, pred_line, safety, info)  # drawing order
    _fill_axes(fig, ax, roi)
    fig.canvas.draw()
    # Freeze the layout: the background must stay valid for every frame.
    fig.set_layout_engine("none")
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    traj = np.asarray(log.position_m, dtype=float)
    speed = np.linalg.norm(np.asarray(log.velocity_mps, dtype=float), axis=1)
    writer = _CanvasPillowWriter(fps=fps)
    with writer.saving(fig, str(p), _GIF_DPI):
        for k in frames:
            pk = traj[k, :2]
            path_line.set_data(traj[: k + 1, 0], traj[: k + 1, 1])
            pred = np.asarray(log.predicted_positions_m[k], dtype=float)
            pred_line.set_data(pred[:, 0], pred[:, 1])
            cloud_sc.set_offsets(_finite_cloud(log.clouds_world[k]))
            body.set_center(pk)
            safety.set_center(pk)
            info.set_text(
                f"t = {log.time_s[k]:5.1f} s  |v| = {speed[k]:.2f} m/s\n"
                f"min lidar {log.min_lidar_distance_m[k]:.3f} m\n"
                f"{log.status[k]}"
            )
            fig.canvas.restore_region(background)
            for artist in moving:
                ax.draw_artist(artist)
            writer.grab_frame()
    return p
