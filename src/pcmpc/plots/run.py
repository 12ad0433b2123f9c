"""Figures of one closed-loop run: trajectory map, clearance and solve time over time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon

from ._common import (
    _CLOUD_CHOICES,
    _CLOUD_LAST,
    _CLOUD_SAMPLED,
    _OBSTACLE_EDGE,
    _OBSTACLE_FACE,
    _PREDICTION,
    _SAFETY,
    _STATUS_STYLE,
    _closest_approach,
    _cloud_steps,
    _fill_axes,
    _finite_cloud,
    _flight_height,
    _map_figure_size,
    _nearest_point,
    _new_figure,
    _region_of_interest,
    _save,
    _steps,
    _title,
)
from .animation import animate_run
from .world import plot_world

if TYPE_CHECKING:
    from ..sim.runner import RunLog

__all__ = ["plot_trajectory", "plot_min_distance", "plot_solve_time", "plot_run"]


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
