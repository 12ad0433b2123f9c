"""``pcmpc demo``, ``pcmpc simulate`` and ``pcmpc scenarios``: one closed-loop run of a
scenario or a world file, and the list of built-in scenarios."""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

__all__ = ["PLANTS", "add_parsers", "run_scenario", "list_scenarios"]

PLANTS = ("kinematic", "quadrotor")


def _add_run_options(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--plant", choices=PLANTS, default="kinematic",
                   help="kinematic: the paper's velocity model itself; quadrotor: rigid-body "
                        "MAV with rotor dynamics and a trajectory follower (default: %(default)s)")
    p.add_argument("--config", metavar="FILE", help="controller configuration YAML (see README); default: the paper's values")
    p.add_argument("--out", metavar="DIR", default=default_out, help="output folder (default: %(default)s)")
    p.add_argument("--gif", action="store_true", help="also write an animated GIF of the run")
    p.add_argument("--duration", type=float, metavar="S", help="simulated time limit in seconds (default: the scenario's)")
    p.add_argument("--lidar-noise", type=float, metavar="STD_M", help="lidar range noise, standard deviation in metres")
    p.add_argument("--seed", type=int, default=0, help="seed of the lidar noise generator (default: %(default)s)")
    p.add_argument("--no-plots", action="store_true", help="write metrics only (faster)")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``demo``, ``simulate`` and ``scenarios`` on the subcommand parsers ``sub``."""
    demo = sub.add_parser("demo", help="run scenario A (one cylinder ahead) and write its figures",
                          description="Run the paper's scenario A and write figures + metrics to --out.")
    _add_run_options(demo, "out/demo")

    sim = sub.add_parser(
        "simulate",
        help="run a scenario or a world file in closed loop",
        description=textwrap.dedent(
            """\
            Run the closed loop (lidar -> backup controller -> plant) on a built-in scenario
            (see `pcmpc scenarios`), a scenario YAML, or a world file: primitive YAML,
            ROS map_server YAML (+PGM), BARN grid (.npy) or Gazebo SDF (.world/.sdf).
            For a bare world file give --start and --goal (world frame, metres)."""
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sim.add_argument("target", metavar="WORLD_OR_SCENARIO")
    sim.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "Z"), help="start position (m), at rest")
    sim.add_argument("--goal", type=float, nargs=3, metavar=("X", "Y", "Z"), help="set-point position (m)")
    _add_run_options(sim, "out")

    sub.add_parser("scenarios", help="list the built-in scenarios")


def run_scenario(args: argparse.Namespace, target: str) -> int:
    """Run ``target`` (a scenario name or file, or a world file) as ``args`` say; 0 on success."""
    import numpy as np

    from ..config import ControllerConfig, load_config
    from ..controller import BackupController
    from ..sim.lidar import Lidar
    from ..sim.metrics import run_metrics, write_metrics
    from ..sim.plants import make_plant
    from ..sim.runner import run_closed_loop
    from ..sim.scenario import resolve_scenario

    cfg = load_config(args.config) if args.config else ControllerConfig()
    scen = resolve_scenario(target)
    if scen.world_only and (getattr(args, "start", None) is None or getattr(args, "goal", None) is None):
        raise ValueError(f"{target} is a world file, not a scenario: give --start X Y Z and --goal X Y Z")
    lidar_changes = {}
    if args.lidar_noise is not None:
        if not args.lidar_noise >= 0:
            raise ValueError(f"--lidar-noise must be >= 0, got {args.lidar_noise}")
        lidar_changes["range_noise_std_m"] = args.lidar_noise
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0, got {args.duration}")
    start, goal = getattr(args, "start", None), getattr(args, "goal", None)  # demo has neither
    scen = scen.with_overrides(start_m=start, goal_m=goal, duration_s=args.duration, **lidar_changes)
    plant = make_plant(args.plant, cfg.model)
    lidar = Lidar(scen.lidar, np.random.default_rng(args.seed))
    out = Path(args.out) / f"{scen.name}_{args.plant}" if args.command == "simulate" else Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    total = int(round(scen.run.duration_s / cfg.model.sample_time_s))
    with tqdm(total=total, desc=f"{scen.name} ({args.plant})", unit="step", disable=None, leave=False) as bar:
        log = run_closed_loop(
            scen.world, BackupController(cfg), plant, lidar, scen.waypoint_source(), scen.start_m, scen.run,
            start_yaw_rad=scen.start_yaw_rad, name=scen.name, on_step=lambda k, n: bar.update(1),
        )
    metrics = run_metrics(log)
    files = [write_metrics(metrics, out / "metrics.json")]
    if not args.no_plots:
        from ..plots import plot_run

        files += list(plot_run(log, out, gif=args.gif).values())
    print(
        f"{scen.name} on the {args.plant} plant: {metrics['termination']} after {metrics['duration_s']:.1f} s; "
        f"min distance {metrics['min_lidar_distance_m'] if metrics['min_lidar_distance_m'] is not None else float('inf'):.3f} m "
        f"(d_s {cfg.safety.distance_m} m), solve time mean {metrics['solve_time_mean_ms']:.2f} ms, "
        f"max {metrics['solve_time_max_ms']:.2f} ms, collisions {metrics['collisions']}"
    )
    for f in files:
        print(f"  wrote {f}")
    return 0


def list_scenarios() -> int:
    """Print the built-in scenarios; 0."""
    from ..sim.scenario import builtin_scenarios, load_scenario

    for name, path in builtin_scenarios().items():
        s = load_scenario(path)
        goal = ", ".join(f"{x:g}" for x in s.goal.position_m)
        print(f"{name:4s} {s.title} — goal ({goal}), expected: {s.expect}")
        print(textwrap.indent(textwrap.fill(s.description, 84), "     "))
    return 0
