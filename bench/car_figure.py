"""Figure of car-like scenario runs: walls, the witness path and the driven trajectories.

    .venv/bin/python bench/car_figure.py OUT/results.jsonl docs/figures/car_scenarios.png \
        car_corridor_0 car_turn_0 car_turn_2 car_s_bend_5 car_gap_0 car_gap_2

One panel per world (the records of ``pcmpc bench-worlds car:...`` runs, every planner of
that world in its own colour, ended by a marker: o reached, x stuck / timeout / collision);
the dashed line is the scenario's witness path (pcmpc.sim.worlds.car_scenarios).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from pcmpc.sim.batch import resolve_config  # noqa: E402
from pcmpc.sim.worlds.car_geometry import CarShape  # noqa: E402
from pcmpc.sim.worlds.car_scenarios import car_scenario  # noqa: E402

_COLOURS = {"none": "tab:blue", "gap": "tab:orange"}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results")
    p.add_argument("out")
    p.add_argument("worlds", nargs="+")
    p.add_argument("--config", default="car")
    a = p.parse_args(argv)
    records = [json.loads(line) for line in Path(a.results).read_text().splitlines() if line.strip()]
    shape = CarShape.from_config(resolve_config(a.config)[0])
    cols = min(3, len(a.worlds))
    rows = math.ceil(len(a.worlds) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    for ax, name in zip(axes.ravel(), a.worlds):
        recs = [r for r in records if r["world"] == name]
        if not recs:
            raise SystemExit(f"no record of {name} in {a.results}")
        data = yaml.safe_load(Path(recs[0]["world_file"]).read_text())
        for o in data["obstacles"]:
            ax.add_patch(Polygon(np.array(o["vertices"]), closed=True, color="0.3"))
        meta = data["car_scenario"]
        sc = car_scenario(meta["kind"], meta["seed"], shape)
        ax.plot(sc.witness_m[:, 0], sc.witness_m[:, 1], "--", color="0.6", lw=1, label="witness")
        for r in recs:
            xy = np.array(r["trajectory_xy"])
            c = _COLOURS.get(r["planner"], "tab:green")
            ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.5, label=f"{r['planner']}: {r['outcome']}")
            ax.plot(*xy[-1], "o" if r["outcome"] == "success" else "x", color=c, ms=7)
        ax.plot(*sc.goal_m, "*", color="tab:red", ms=12)
        ax.set_title(f"{name}: W = {meta['width_m']:.2f} m (min {meta['width_min_m']:.2f})", fontsize=9)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.legend(fontsize=7, loc="best")
    for ax in axes.ravel()[len(a.worlds):]:
        ax.axis("off")
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
