"""Figures of closed-loop runs: world map, trajectory, clearance, solve time, animation,
and of batch results.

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
    plot_success_vs_metrics(records, path, *, title="")      -> Path (batch records, BARN)
    plot_record_trajectory(record, path)                     -> Path (re-runs a batch record)

One module per figure family: :mod:`.world` (the map), :mod:`.run` (figures of one run),
:mod:`.animation` (the GIF), :mod:`.batch` (figures of ``pcmpc bench-worlds`` records);
shared style and helpers in :mod:`._common`.
"""

from ._common import DPI
from .animation import animate_run
from .batch import plot_record_trajectory, plot_success_vs_metrics
from .run import plot_min_distance, plot_run, plot_solve_time, plot_trajectory
from .world import plot_world

__all__ = [
    "DPI",
    "plot_world",
    "plot_trajectory",
    "plot_min_distance",
    "plot_solve_time",
    "plot_run",
    "animate_run",
    "plot_success_vs_metrics",
    "plot_record_trajectory",
]
