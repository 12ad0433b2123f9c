"""Figures of batch results (``pcmpc bench-worlds``): outcome against the BARN difficulty
metrics, and the run of one record."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..sim.batch import BARN_METRICS, rerun_log
from .run import plot_trajectory

__all__ = ["plot_success_vs_metrics", "plot_record_trajectory"]


def plot_success_vs_metrics(records: Sequence[Mapping[str, Any]], path: str | Path, *, title: str = "") -> Path:
    """Per BARN world, the 5 difficulty metrics against the outcome (success rate over its
    runs; markers by majority outcome). PNG at ``path``."""
    per: dict[str, dict[str, Any]] = {}
    for r in records:
        if r.get("kind") != "barn" or not r.get("barn_metrics"):
            continue
        w = per.setdefault(r["world"], {"m": r["barn_metrics"], "runs": []})
        w["runs"].append(r.get("outcome"))
    fig = Figure(figsize=(14, 3.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(BARN_METRICS), sharey=True)
    style = {"success": ("o", "tab:green"), "stuck": ("s", "tab:orange"), "timeout": ("D", "tab:purple"),
             "collision": ("X", "tab:red"), "error": ("x", "black")}
    rng = np.random.default_rng(0)
    for ax, name in zip(axes, BARN_METRICS):
        for wname, w in per.items():
            rate = sum(o == "success" for o in w["runs"]) / len(w["runs"])
            maj = max(set(w["runs"]), key=w["runs"].count)
            mk, col = style.get(maj, ("o", "grey"))
            ax.scatter(w["m"][name], rate + rng.uniform(-0.03, 0.03), marker=mk, color=col, s=28)
        ax.set_xlabel(name.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate (jittered)")
    for o, (mk, col) in style.items():
        axes[-1].scatter([], [], marker=mk, color=col, label=o)
    axes[-1].legend(loc="center right", fontsize=8)
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def plot_record_trajectory(record: Mapping[str, Any], path: str | Path) -> Path:
    """The run of a batch ``record`` (re-run in this process) drawn by
    :func:`plot_trajectory`; PNG at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    log = rerun_log(record)
    plot_trajectory(log, path)
    return path
