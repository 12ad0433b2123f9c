"""Benchmark many worlds (BARN grids, map_server maps, Gazebo SDF) in parallel, resumably.

``pcmpc bench-worlds``: the options, and the command that runs a batch
(:func:`pcmpc.sim.batch.run_batch`, documented in :mod:`pcmpc.sim.batch`), prints its
summary table and, with ``--figures``, writes the BARN figure (:mod:`pcmpc.plots`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..sim.batch import (
    BARN_TIME_LIMIT_S,
    CONTROLLERS,
    LOCAL_CLUSTER,
    PLANNERS,
    PLANTS,
    BatchSpec,
    run_batch,
    summary_markdown,
)

#: what ``--lidar auto`` / ``--footprint auto`` mean per plant: the diff-drive plant is the
#: BARN Challenge's Jackal (its UST-10 at its mount, its 0.508 x 0.430 m footprint); the
#: car-like plant carries a forward UST-10 (configs/car.yaml's car) and the controller
#: configuration's footprint polygon (its body about the rear axle: no centred preset fits)
_AUTO_LIDAR = {"diff_drive": "jackal_ust10", "ackermann": "car_ust10"}
_AUTO_FOOTPRINT = {"diff_drive": "jackal", "ackermann": "config"}

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``pcmpc bench-worlds`` (no heavy imports here)."""
    p.add_argument("worlds", nargs="+", metavar="WORLDS",
                   help="world sets: barn:A-B[@FOLDER], barn:i,j,..., car:[KIND:]A-B[@FOLDER] (car-like scenarios "
                        "generated for --config's car, kinds corridor, turn, s_bend, gap), a folder, a glob pattern "
                        "or a file")
    p.add_argument("--barn-dir", metavar="DIR", help="BARN folder for barn: sets (default: $PCMPC_BARN_DIR or ../shared/data/barn)")
    p.add_argument("--pairs", metavar="FILE", help="YAML of start/goal pairs per world (non-BARN worlds)")
    p.add_argument("--num-pairs", type=int, default=20, metavar="N", help="pairs sampled per non-BARN world without --pairs (default: %(default)s)")
    p.add_argument("--pair-seed", type=int, default=0, metavar="S", help="seed of the pair sampling (default: %(default)s)")
    p.add_argument("--min-clearance", type=float, metavar="M", help="clearance of sampled starts and goals (default: d_s + 0.1 m)")
    p.add_argument("--min-separation", type=float, default=3.0, metavar="M", help="start-goal distance of sampled pairs (default: %(default)s)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], metavar="S", help="run seeds: lidar / estimate noise (default: 0)")
    p.add_argument("--plant", choices=PLANTS, default="ground",
                   help="ground: planar kinematic model, z locked; kinematic: the NMPC's model; quadrotor: rotorpy "
                        "rigid body at --altitude; diff_drive: a Jackal-like differential-drive base; ackermann: a "
                        "car-like base (default: %(default)s)")
    p.add_argument("--controller", nargs="+", choices=CONTROLLERS, default=["pcmpc"], metavar="NAME",
                   help=f"controllers run side by side on the same worlds and seeds, one row each: {', '.join(CONTROLLERS)} "
                        "(the baselines need --plant diff_drive; pcmpc_filter and collision_monitor_teleop filter a "
                        "teleop-like 1 m/s straight command and count as reached past the far end, see "
                        "pcmpc.sim.teleop; default: pcmpc)")
    p.add_argument("--config", metavar="FILE|NAME", default="ground_robot",
                   help="controller configuration: a YAML file, a built-in name (ground_robot) or 'paper' (default: %(default)s)")
    p.add_argument("--time-budget", type=float, metavar="S", help="override the solver time budget (e.g. 10: results independent of machine load)")
    p.add_argument("--planner", choices=PLANNERS, default="none",
                   help="high-level waypoint source: none (the goal itself) or gap (sub-goals over the current scan)")
    p.add_argument("--duration", type=float, default=BARN_TIME_LIMIT_S, metavar="S", help="simulated time limit per run (default: %(default)s)")
    p.add_argument("--goal-tolerance", type=float, metavar="M", help="reached radius (default: 1.0 on BARN worlds, 0.5 elsewhere)")
    p.add_argument("--body-radius", type=float, default=0.33, metavar="M", help="collision disc radius (default: %(default)s, Jackal circumscribed)")
    p.add_argument("--altitude", type=float, default=0.3, metavar="M", help="z of starts and goals (default: %(default)s)")
    p.add_argument("--footprint", default="auto", metavar="none|jackal|config|LxW",
                   help="collision shape: none (the --body-radius disc), jackal (0.508 x 0.430 m), config (the "
                        "--config footprint polygon; the disc for a circle footprint) or a centred LxW rectangle in "
                        "metres, oriented with the plant's yaw (default auto: jackal for diff_drive, config for "
                        "ackermann, else none)")
    p.add_argument("--lidar", default="auto", metavar="PRESET",
                   help="lidar preset (default_360, ust10_270, jackal_ust10, car_ust10, sick_180, depth_camera_87; "
                        "default auto: jackal_ust10 for diff_drive, car_ust10 for ackermann, else default_360)")
    p.add_argument("--lidar-fov-deg", type=float, metavar="DEG",
                   help="field of view, degrees, facing forward (the preset's beam spacing is kept unless --lidar-beams)")
    p.add_argument("--lidar-beams", type=int, metavar="N", help="number of beams")
    p.add_argument("--lidar-range", type=float, metavar="M", help="maximum range (m)")
    p.add_argument("--lidar-offset-m", type=float, metavar="X",
                   help="sensor mount along the body x axis (m, + ahead of the base centre)")
    p.add_argument("--lidar-noise", type=float, metavar="STD_M", help="lidar range noise, standard deviation (m)")
    p.add_argument("--out", metavar="DIR", default="out/bench-worlds", help="output folder (default: %(default)s)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes of the pool or of --dask (default: the machine's cores)")
    route = p.add_mutually_exclusive_group()
    route.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (pcmpc[dask] extra)")
    route.add_argument("--dask", action="store_true",
                       help="run on a Dask LocalCluster of --workers processes on 127.0.0.1 (pcmpc[dask] extra); default: a process pool")
    p.add_argument("--retry-errors", action="store_true", help="rerun the runs recorded with outcome 'error'")
    p.add_argument("--figures", action="store_true", help="also write figures (BARN: success vs metrics) to OUT/figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def lidar_fields(args: argparse.Namespace) -> dict:
    """LidarConfig fields from ``--lidar`` and its overrides. With no lidar option and a
    plant without an automatic preset this is ``{}`` (the default lidar, as before)."""
    import math

    from ..sim.lidar import LIDAR_PRESETS, LidarConfig

    name = _AUTO_LIDAR.get(args.plant, "default_360") if args.lidar == "auto" else args.lidar
    if name not in LIDAR_PRESETS:
        raise ValueError(f"--lidar must be auto or one of {', '.join(sorted(LIDAR_PRESETS))}, got {name!r}")
    fields = dict(LIDAR_PRESETS[name])
    base = LidarConfig(**fields)
    if args.lidar_fov_deg is not None:
        if not 0 < args.lidar_fov_deg <= 360:
            raise ValueError(f"--lidar-fov-deg must be in (0, 360], got {args.lidar_fov_deg}")
        fov = math.radians(args.lidar_fov_deg)
        fields["fov_rad"] = fov
        fields.pop("angle_min_rad", None)
        if args.lidar_beams is None:
            full = fov >= 2 * math.pi - 1e-6
            n = fov / base.angle_increment_rad
            fields["num_beams"] = max(2, int(round(n)) + (0 if full else 1))
    if args.lidar_beams is not None:
        if args.lidar_beams < 1:
            raise ValueError(f"--lidar-beams must be >= 1, got {args.lidar_beams}")
        fields["num_beams"] = args.lidar_beams
    if args.lidar_range is not None:
        if not args.lidar_range > base.min_range_m:
            raise ValueError(f"--lidar-range must be > {base.min_range_m} m, got {args.lidar_range}")
        fields["max_range_m"] = args.lidar_range
    if args.lidar_offset_m is not None:
        fields["mount_x_m"] = args.lidar_offset_m
    if args.lidar_noise is not None:
        if not args.lidar_noise >= 0:
            raise ValueError(f"--lidar-noise must be >= 0, got {args.lidar_noise}")
        fields["range_noise_std_m"] = args.lidar_noise
    LidarConfig(**fields)  # validated here, where the options entered
    return fields


def config_footprint(config: str):
    """The footprint polygon (V, 2) of the controller configuration ``config`` (a file or
    a built-in name), or None (the disc) when its footprint is a circle."""
    from ..footprint import FootprintKind
    from ..sim.batch import resolve_config

    cfg, _ = resolve_config(config)
    if cfg.footprint.kind is not FootprintKind.POLYGON:
        return None
    return tuple(tuple(v) for v in cfg.footprint.vertices_m)


def run(args: argparse.Namespace) -> int:
    """``pcmpc bench-worlds``: run the batch, print the summary table and the files."""
    from ..sim.body import footprint_from_text

    lidar = lidar_fields(args)
    fp_word = _AUTO_FOOTPRINT.get(args.plant, "none") if args.footprint == "auto" else args.footprint
    footprint = config_footprint(args.config) if fp_word.strip().lower() == "config" else footprint_from_text(fp_word)
    spec = BatchSpec(
        worlds=args.worlds, out_dir=args.out, barn_dir=args.barn_dir, pairs_file=args.pairs, num_pairs=args.num_pairs,
        pair_seed=args.pair_seed, min_clearance_m=args.min_clearance, min_separation_m=args.min_separation,
        seeds=args.seeds, plant=args.plant, config=args.config, time_budget_s=args.time_budget, planner=args.planner,
        duration_s=args.duration, goal_tolerance_m=args.goal_tolerance, body_radius_m=args.body_radius,
        altitude_m=args.altitude, lidar=lidar, workers=args.workers,
        scheduler=LOCAL_CLUSTER if args.dask else args.scheduler,
        retry_errors=args.retry_errors, controllers=tuple(args.controller), footprint_m=footprint,
    )
    res = run_batch(spec, progress=not args.no_progress)
    for ws in res.sets:
        if ws.skipped:
            print(f"{ws.name}: {len(ws.skipped)} index(es) without a grid file skipped", file=sys.stderr)
    print(f"{res.computed} run(s) computed, {res.skipped} already in {res.files['results']}")
    print(summary_markdown(res.summary_rows))
    print(f"(this command's runs; {res.files['summary_md']} covers every run of {res.files['results']})")
    if args.figures and any(r.get("kind") == "barn" for r in res.records):
        from ..plots import plot_success_vs_metrics

        f = plot_success_vs_metrics(res.records, Path(args.out) / "figures" / "barn_success_vs_metrics.png")
        res.files["figure"] = f
    for name, f in res.files.items():
        print(f"  wrote {f}" if name != "results" else f"  results in {f}")
    return 0
