"""The ``pcmpc`` command line.

    pcmpc demo                      scenario A on the kinematic plant, figures in out/demo/
    pcmpc scenarios                 list the built-in scenarios
    pcmpc simulate A --plant quadrotor --gif
    pcmpc simulate my_map.yaml --start 0 0 1 --goal 4 3 1

User errors (a bad file, option or value) print one line ``pcmpc: error: ...`` and exit
with status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import textwrap
from pathlib import Path
from typing import Sequence

__all__ = ["main"]

PLANTS = ("kinematic", "quadrotor")

# Subcommands implemented in their own modules: (name, module, help). Each module defines
# ``add_arguments(parser)`` and ``run(args) -> int`` and keeps its heavy imports inside
# ``run``, so that ``pcmpc --help`` stays fast.
_PLUGIN_COMMANDS = (
    ("replay", "pcmpc.replay", "run the controller over recorded scans (ROS 1/2 bags, CARMEN logs)"),
    ("bench-worlds", "pcmpc.sim.batch", "run many worlds (BARN, maps, SDF) in parallel and summarise"),
)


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


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="pcmpc",
        description=textwrap.dedent(
            """\
            Point-cloud NMPC backup controller: keeps a safety distance from every point
            of the local lidar cloud. Start with `pcmpc demo`, then `pcmpc scenarios`
            and `pcmpc simulate NAME`."""
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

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
    for name, module_name, help_text in _PLUGIN_COMMANDS:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue  # not part of this build
        p = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip().splitlines()[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_plugin=module)
    return ap


def _run(args: argparse.Namespace, target: str) -> int:
    import numpy as np

    from .config import ControllerConfig, load_config
    from .controller import BackupController
    from .sim.lidar import Lidar
    from .sim.metrics import run_metrics, write_metrics
    from .sim.runner import run_closed_loop
    from .sim.scenario import resolve_scenario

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
    plant = _make_plant(args.plant, cfg)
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
        from .plots import plot_run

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


def _make_plant(name: str, cfg):
    from .sim.plants import KinematicPlant, QuadrotorPlant

    if name == "kinematic":
        return KinematicPlant(model=cfg.model)
    return QuadrotorPlant(model=cfg.model)


def _scenarios() -> int:
    from .sim.scenario import builtin_scenarios, load_scenario

    for name, path in builtin_scenarios().items():
        s = load_scenario(path)
        goal = ", ".join(f"{x:g}" for x in s.goal.position_m)
        print(f"{name:4s} {s.title} — goal ({goal}), expected: {s.expect}")
        print(textwrap.indent(textwrap.fill(s.description, 84), "     "))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        if args.command == "scenarios":
            return _scenarios()
        if args.command == "demo":
            return _run(args, "A")
        if getattr(args, "_plugin", None) is not None:
            return int(args._plugin.run(args))
        return _run(args, args.target)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"pcmpc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
