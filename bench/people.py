"""Issue 12, target "people": a vehicle holds a set-point while people walk at it and
around it; perception on (tracking of moving obstacles) and off (today's behaviour) side
by side, kinematic and quadrotor plants.

    .venv/bin/python bench/people.py                      # 12 runs per set: ~3 min on 2 cores
    .venv/bin/python bench/people.py --runs 50 --json people.jsonl --figure docs/figures/real_world_people.png

Sets (seeded; run i of a set uses the same walkers for every plant and variant):

* ``head-on``: one walker from 6 m at a speed uniform in 0.5-1.5 m/s, from a uniform
  bearing, straight through the set-point;
* ``offset``: as head-on, the line shifted sideways by 0.1-1.0 m (either side) and the
  heading turned by up to +-0.15 rad;
* ``crowd``: 5-20 walkers crossing a 12 x 12 m square around the vehicle side to side
  and back (``walkers.crowd_crossing``), 0.5-1.5 m/s, none within 1 m of the body at t = 0;
* ``random``: 5-20 random-waypoint walkers in the same square (``walkers.random_walkers``);
* ``zara01``: the recorded people of ``crowds_zara01.txt`` (UCY), each track extended
  3 s backwards along its first velocity (``lead_in_s``: people walk into the recorded
  area, they do not appear in it), the vehicle placed near a recorded person's position
  (+-0.5 m) 2-7 s before that person passes there, nobody within 1 m of the body at the
  start (as the crowd sets); skipped with a message if the file is absent. (Before
  2026-12-15 13:00: no lead-in, 0-5 s, 0.5 m; docs/results_real_world.md section 8 says
  why it changed.)

Clearance = vehicle centre to the walker's surface (RunLog ``moving_clearance_m`` + body
radius; see ``_real_world``), the quantity d_s = 0.7 m bounds. The target counts walkers
at most 1.5 x the per-axis input limit fast (1.5 m/s) at that step; faster recorded
people are reported apart. Prints Markdown tables; --json writes one line per run.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from pcmpc.config import load_config
from _real_world import (COURSE_CHANGE_MPS, ROOT, SPEED_FACTOR, argmin_seed, base_record, default_jobs, dist, eprint, header,
                         moving_record, pair, run_pool, values, write_json)

SETS = ("head-on", "offset", "crowd", "random", "zara01")
ZARA = ROOT.parent / "shared" / "data" / "pedestrians" / "crowds_zara01.txt"
AREA = (-6.0, 6.0, -6.0, 6.0)
START = np.array([0.0, 0.0, 1.0])
BODY_M = 0.25
#: (s) recorded tracks start this long before their first sample (pedestrian_obstacles'
#: lead_in_s): at 1.2-1.5 m/s, 3.6-4.5 m of approach, several times what the tracker needs
#: to flag a walker moving (confirm_hits 3 and the speed test: ~0.5-1 s at 10 Hz)
ZARA_LEAD_IN_S = 3.0
#: (s) the vehicle is placed where a recorded person passes this long after the start: at
#: least 2 s, so the tracker has confirmed the person before they arrive (a vehicle just
#: switched on with a walker 0.5 m away is a cold start, not the deployment case)
ZARA_PASS_S = (2.0, 7.0)
# Beams a quarter degree off -pi, as the built-in walker scenarios: no mirror-symmetric cloud.
LIDAR = {"preset": "default_360", "angle_min_rad": -3.137229}


def build(set_name: str, seed: int, pedestrians: str):
    """(world, start (3,), duration_s, params dict) of run ``seed`` of a set."""
    from pcmpc.sim.worlds import World
    from pcmpc.sim.worlds.pedestrians import pedestrian_obstacles
    from pcmpc.sim.worlds.walkers import crowd_crossing, random_walkers, walker_toward

    rng = np.random.default_rng([SETS.index(set_name), seed])
    keep = (START[0], START[1], BODY_M + 1.0)
    if set_name in ("head-on", "offset"):
        speed = float(rng.uniform(0.5, 1.5))
        bearing = float(rng.uniform(0.0, 2 * math.pi))
        lateral = heading = 0.0
        if set_name == "offset":
            lateral = float(rng.uniform(0.1, 1.0) * rng.choice([-1.0, 1.0]))
            heading = float(rng.uniform(-0.15, 0.15))
        w = walker_toward(START[:2], speed_mps=speed, start_distance_m=6.0, approach_bearing_rad=bearing,
                          lateral_offset_m=lateral, heading_offset_rad=heading)
        params = {"speed_mps": speed, "bearing_rad": bearing, "lateral_offset_m": lateral, "heading_offset_rad": heading}
        return World(moving=(w,)), START, 6.0 / speed + 4.0, params
    if set_name in ("crowd", "random"):
        n = int(rng.integers(5, 21))
        if set_name == "crowd":
            walkers = crowd_crossing(rng, n, AREA, keep_clear=keep)
        else:
            walkers = random_walkers(rng, n, AREA, duration_s=30.0, keep_clear=keep)
        return World(moving=walkers), START, 30.0, {"n": n}
    lo, hi = ZARA_PASS_S
    rows = np.loadtxt(pedestrians)
    step = np.gcd.reduce(np.diff(np.unique(rows[:, 0])).astype(np.int64))
    times = (rows[:, 0] - rows[:, 0].min()) / step * 0.4
    for _ in range(200):
        i = int(rng.integers(rows.shape[0]))
        t0 = float(times[i] - rng.uniform(lo, hi))
        if t0 < 0 or t0 > times.max() - 30.0:
            continue
        start = np.array([*(rows[i, 2:4] + rng.uniform(-0.5, 0.5, 2)), 1.0])
        world = World(moving=pedestrian_obstacles(pedestrians, time_shift_s=t0, lead_in_s=ZARA_LEAD_IN_S))
        gap = world.moving.distances(start[None, :2], 0.0)[0]
        if not gap.size or gap.min() > BODY_M + 1.0:
            return world, start, 30.0, {"t0_s": t0, "start_m": start.tolist(), "n": len(world.moving)}
    raise RuntimeError(f"zara01 seed {seed}: no clear start in 200 draws")


def one_run(task) -> dict:
    set_name, seed, plant, variant, pedestrians, base = task
    from _real_world import simulate
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import RunConfig

    world, start, duration, params = build(set_name, seed, pedestrians)
    run = RunConfig(duration_s=duration, body_radius_m=BODY_M, stop_at_goal=False, stuck_window_s=0.0, seed=seed)
    lidar = LidarConfig.preset(LIDAR["preset"], angle_min_rad=LIDAR["angle_min_rad"])
    log, ctrl = simulate(world, variant, plant, lidar, start, start, run, seed=seed, name=f"{set_name}-{seed}",
                         base=base)
    limit = SPEED_FACTOR * float(np.max(ctrl.config.limits.upper))
    return {"set": set_name, "seed": seed, "variant": variant, **params, **base_record(log),
            **moving_record(log, limit), "speed_limit_mps": limit}


def table(results: list[dict], plants, sets) -> list[str]:
    d_s = results[0]["safety_distance_m"]
    out = [
        f"Clearance: vehicle centre to walker surface, per run the minimum over walkers at most "
        f"{results[0]['speed_limit_mps']:.1f} m/s fast; d_s = {d_s} m. Each cell: perception on \\| off.",
        "",
        "| plant | set | runs | runs with contact | clearance min / p1 / median, on (m) | "
        "clearance min / p1 / median, off (m) | runs < d_s − 5 cm | fallback steps | recovery steps | "
        "recovery chatter: worst sign changes in 1 s / runs > 2 | median solve (ms) | worst run, on |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for plant in plants:
        for s in [*sets, "all"]:
            sel = [r for r in results if r["plant"].startswith(plant[:5]) and (s == "all" or r["set"] == s)]
            on = [r for r in sel if r["variant"] == "on"]
            off = [r for r in sel if r["variant"] == "off"]
            if not on:
                continue
            c_on, c_off = values(on, "clear_slow_m"), values(off, "clear_slow_m")
            contact = lambda rs: sum(r["collisions"] > 0 for r in rs)  # noqa: E731
            rate = lambda rs, k: f"{np.mean([r[k] for r in rs]):.2%}" if rs else "–"  # noqa: E731
            chatter = lambda rs: (f"{max(r.get('chatter_max_per_1s', 0) for r in rs)} / "  # noqa: E731
                                  f"{sum(r.get('chatter_max_per_1s', 0) > 2 for r in rs)}") if rs else "–"
            med = lambda rs: f"{np.median([r['solve_median_ms'] for r in rs]):.2f}" if rs else "–"  # noqa: E731
            name = f"**{s}**" if s == "all" else s
            out.append(
                f"| {plant} | {name} | {len(on)} | {pair(contact(on), contact(off))} | {dist(c_on)} | {dist(c_off)} | "
                f"{pair(int((c_on < d_s - 0.05).sum()), int((c_off < d_s - 0.05).sum()))} | "
                f"{pair(rate(on, 'fallback_rate'), rate(off, 'fallback_rate'))} | "
                f"{pair(rate(on, 'recovery_rate'), rate(off, 'recovery_rate'))} | "
                f"{pair(chatter(on), chatter(off))} | "
                f"{pair(med(on), med(off))} | {argmin_seed(on, 'clear_slow_m')} |"
            )
    fast = [r for r in results if r.get("clear_fast_m") is not None]
    if fast:
        out += ["", f"Walkers faster than {results[0]['speed_limit_mps']:.1f} m/s (not counted above): "
                "per run the minimum clearance to them.", "",
                "| plant | set | runs with such a walker | runs whose contact was with one | "
                "clearance min / p1 / median, on (m) | clearance min / p1 / median, off (m) | fastest walker (m/s) |",
                "| --- | --- | --- | --- | --- | --- | --- |"]
        for plant in plants:
            for s in sets:
                sel = [r for r in fast if r["plant"].startswith(plant[:5]) and r["set"] == s]
                on = [r for r in sel if r["variant"] == "on"]
                off = [r for r in sel if r["variant"] == "off"]
                if not on and not off:
                    continue
                contact = lambda rs: sum(r["collisions"] > 0 and r["closest"]["walker_speed_mps"] > r["speed_limit_mps"]  # noqa: E731
                                         for r in rs)
                out.append(f"| {plant} | {s} | {pair(len(on), len(off))} | {pair(contact(on), contact(off))} | "
                           f"{dist(values(on, 'clear_fast_m'))} | {dist(values(off, 'clear_fast_m'))} | "
                           f"{max(values(sel, 'max_walker_speed_mps')):.2f} |")
    out += course_change_table(results, plants, sets)
    return out


#: (s) a walker that changes course less than this before a contact was predicted on its
#: old course when the vehicle last could have dodged: the tracker's constant-velocity
#: filter follows a new course within ~3 scans (0.3 s at 10 Hz), and the vehicle (first-
#: order lag 0.5 s, 1 m/s per axis) needs ~0.8 s from rest to move the 0.55 m of body +
#: walker radius across the walker's path (x(t) = v_max (t - T (1 - exp(-t / T))) with
#: v_max = sqrt(2) m/s): 0.3 + 0.8 ~ 1.1 s. Below 1 s no constant-velocity predictor
#: could have dodged; 1-2 s (the horizon) is where the old course was still predicted
COURSE_CHANGE_WINDOWS_S = (1.0, 2.0)


#: (s) a contact this early is a cold start: a walker is flagged moving after its track is
#: confirmed (3 scans) and its velocity is significant, and its points leave the static
#: cloud after release_hits = 8 scans (0.8 s at 10 Hz); twice that, for the filter's
#: velocity to settle from the initial 1.5 m/s standard deviation
COLD_START_S = 2.0


def course_change_table(results: list[dict], plants, sets) -> list[str]:
    """Contacts (perception on) split by how long the contacting walker had kept its
    velocity before the contact (``since_course_change_s`` of the closest approach): the
    constant-velocity prediction is the design's stated assumption (docs/design.md,
    "Perception and time"); this says how many contacts happen where it failed."""
    a, b = COURSE_CHANGE_WINDOWS_S
    out = ["", "Contacts (perception on) by the contacting walker's last course change (a velocity change "
           f"of more than {COURSE_CHANGE_MPS} m/s between two steps) before the contact, and contacts in the "
           f"first {COLD_START_S:g} s of a run (cold start: the tracker had fewer scans than it needs to flag "
           "a walker moving and release its points; the walkers are walking at t = 0):", "",
           f"| plant | set | runs with contact | changed < {a:g} s before | {a:g}–{b:g} s before | "
           f"constant velocity for > {b:g} s | at t < {COLD_START_S:g} s |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for plant in plants:
        for s in sets:
            on = [r for r in results if r["plant"].startswith(plant[:5]) and r["set"] == s and r["variant"] == "on"
                  and r["collisions"] > 0]
            since = [r["closest"].get("since_course_change_s") for r in on]
            since = [math.inf if x is None else x for x in since]
            cold = sum(r["closest"]["time_s"] < COLD_START_S for r in on)
            out.append(f"| {plant} | {s} | {len(on)} | {sum(x < a for x in since)} | "
                       f"{sum(a <= x < b for x in since)} | {sum(x >= b for x in since)} | {cold} |")
    return out


def figure(results: list[dict], path: str, pedestrians: str) -> None:
    """Left: per-run minimum clearance, perception on vs off (empirical CDF, both plants).
    Right: the head-on run with the smallest clearance without perception, re-run with
    and without it on the kinematic plant."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    from _real_world import simulate
    from pcmpc.plots import DPI
    from pcmpc.sim.lidar import LidarConfig
    from pcmpc.sim.runner import RunConfig

    fig = Figure(figsize=(11.0, 4.8), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax, bx = fig.subplots(1, 2)
    d_s = results[0]["safety_distance_m"]
    styles = {("on", "kin"): ("tab:blue", "-"), ("off", "kin"): ("tab:orange", "-"),
              ("on", "qua"): ("tab:blue", "--"), ("off", "qua"): ("tab:orange", "--")}
    for (variant, plant), (colour, ls) in styles.items():
        xs = np.sort(values([r for r in results if r["variant"] == variant and r["plant"].startswith(plant)],
                            "clear_slow_m"))
        if xs.size:
            label = f"perception {variant}, {'kinematic' if plant == 'kin' else 'quadrotor'} ({xs.size} runs)"
            ax.step(xs, np.arange(1, xs.size + 1) / xs.size, where="post", color=colour, ls=ls, label=label)
    ax.axvline(d_s, color="tab:red", lw=1.0)
    ax.axvline(d_s - 0.05, color="tab:red", lw=1.0, ls=":")
    ax.axvline(BODY_M, color="black", lw=1.0)
    ax.text(d_s, 0.55, " d_s", color="tab:red")
    ax.text(d_s - 0.05, 0.48, "d_s − 5 cm ", color="tab:red", ha="right")
    ax.text(BODY_M, 0.62, " contact\n (body radius)", color="black")
    ax.set_xlim(0.0, 2.0)
    ax.set_xlabel("minimum clearance of a run, vehicle centre to walker surface (m)")
    ax.set_ylabel("fraction of runs")
    ax.set_title("All people sets, walkers ≤ 1.5 m/s\n(a run that collides ends at the contact)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    cand = [r for r in results if r["set"] == "head-on" and r["variant"] == "off" and r["plant"].startswith("kin")]
    seed = min(cand, key=lambda r: r["clear_slow_m"] if r["clear_slow_m"] is not None else 9)["seed"] if cand else 0
    world, start, duration, params = build("head-on", seed, pedestrians)
    lidar = LidarConfig.preset(LIDAR["preset"], angle_min_rad=LIDAR["angle_min_rad"])
    run = RunConfig(duration_s=duration, body_radius_m=BODY_M, stop_at_goal=False, stuck_window_s=0.0, seed=seed)
    walker = world.moving
    for variant, colour in (("on", "tab:blue"), ("off", "tab:orange")):
        log, _ = simulate(world, variant, "kinematic", lidar, start, start, run, seed=seed)
        traj = log.trajectory_m()
        k = int(np.argmin(log.moving_clearance_m[:, 0]))
        final = np.asarray(log.final_moving_clearance_m, dtype=float)
        # the state after the last command counts too (a collision run ends in it)
        c = min(log.moving_clearance_m[k, 0], final[0] if final.size else np.inf) + BODY_M
        bx.plot(traj[:, 0], traj[:, 1], color=colour, lw=2,
                label=f"vehicle, perception {variant}: min clearance {c:.2f} m, {log.termination.value}")
        pose, _ = walker.poses_at(float(log.time_s[k]))
        bx.add_patch(Circle(pose[0, :2], walker.obstacles[0].shape.radius_m, color=colour, alpha=0.35))
        bx.add_patch(Circle(log.position_m[k, :2], BODY_M, fill=False, color=colour))
        bx.add_patch(Circle(log.position_m[k, :2], d_s, fill=False, color=colour, ls=":"))
    t = np.linspace(0, duration, 200)
    wp = np.array([walker.poses_at(float(x))[0][0, :2] for x in t])
    bx.plot(wp[:, 0], wp[:, 1], color="0.4", ls="--", label=f"walker, {params['speed_mps']:.2f} m/s")
    bx.plot(*start[:2], "k+", ms=10, label="set-point")
    bx.set_aspect("equal")
    lim = 2.5
    bx.set_xlim(start[0] - lim, start[0] + lim)
    bx.set_ylim(start[1] - lim, start[1] + lim)
    bx.set_title(f"head-on seed {seed}, kinematic plant\ndiscs at the closest approach (dotted: d_s around the centre)")
    bx.set_xlabel("x (m)")
    bx.set_ylabel("y (m)")
    bx.legend(loc="lower left", fontsize=7)
    bx.grid(alpha=0.3)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=12, help="runs per set (default 12; the record uses 50)")
    ap.add_argument("--sets", nargs="+", default=list(SETS), choices=SETS)
    ap.add_argument("--plants", nargs="+", default=["kinematic", "quadrotor"])
    ap.add_argument("--pedestrians", default=str(ZARA), help="the zara01 file (default ../shared/data/...)")
    ap.add_argument("--jobs", type=int, default=default_jobs())
    ap.add_argument("--variants", nargs="+", default=["on", "off"], choices=["on", "off"],
                    help="controller variants (default both, side by side)")
    ap.add_argument("--config", metavar="YAML", help="a controller configuration the variants' overrides apply to "
                    "(default: the built-in defaults)")
    ap.add_argument("--json", metavar="FILE", help="write one JSON line per run")
    ap.add_argument("--figure", metavar="PNG", help="also draw the clearance figure")
    ap.add_argument("--from-json", metavar="FILE", help="print the tables (and draw the figure) of runs stored "
                    "with --json instead of running them")
    args = ap.parse_args(argv)
    sets = list(args.sets)
    if "zara01" in sets and not Path(args.pedestrians).is_file():
        eprint(f"people: skipping the zara01 set: {args.pedestrians} not found")
        sets.remove("zara01")
    base = load_config(args.config).to_dict() if args.config else None
    tasks = [(s, i, p, v, args.pedestrians, base) for p in args.plants for s in sets for i in range(args.runs)
             for v in args.variants]
    t0 = time.perf_counter()
    if args.from_json:
        with open(args.from_json) as fh:
            results = [json.loads(line) for line in fh]
        sets = [s for s in sets if any(r["set"] == s for r in results)]
        runs = max(r["seed"] for r in results) + 1
    else:
        results = run_pool(one_run, tasks, args.jobs, "people")
        runs = args.runs
    wall = time.perf_counter() - t0
    write_json(args.json, results)
    print(header(f"People: walkers and crowds around a vehicle holding a set-point ({runs} runs per set)",
                 argv, wall))
    print("\n".join(table(results, args.plants, sets)))
    if args.figure:
        figure(results, args.figure, args.pedestrians)
        print(f"\nfigure: {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
