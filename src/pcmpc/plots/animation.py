"""Animated GIF of a run, blitting only the moving artists onto a cached background."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from PIL import Image  # a matplotlib dependency; PillowWriter uses it too

from ._common import (
    _CLOUD_LAST,
    _GIF_DPI,
    _PREDICTION,
    _SAFETY,
    _fill_axes,
    _finite_cloud,
    _flight_height,
    _region_of_interest,
    _title,
)
from .world import plot_world

if TYPE_CHECKING:
    from ..sim.runner import RunLog

__all__ = ["animate_run"]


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
