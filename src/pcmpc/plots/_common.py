"""What the figures share: resolution, colours, headless figure creation, and the
region and clouds of a run worth showing."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

if TYPE_CHECKING:  # the figures read run logs; the simulation never imports this package
    from ..sim.runner import RunLog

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
