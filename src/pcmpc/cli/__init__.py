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
from typing import Sequence

from . import simulate

__all__ = ["main"]

# Subcommands implemented in their own modules: (name, module, help). Each module defines
# ``add_arguments(parser)`` and ``run(args) -> int`` and keeps its heavy imports inside
# ``run``, so that ``pcmpc --help`` stays fast.
_PLUGIN_COMMANDS = (
    ("replay", "pcmpc.cli.replay", "run the controller over recorded scans (ROS 1/2 bags, CARMEN logs)"),
    ("bench-worlds", "pcmpc.cli.bench_worlds", "run many worlds (BARN, maps, SDF) in parallel and summarise"),
)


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

    simulate.add_parsers(sub)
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        if args.command == "scenarios":
            return simulate.list_scenarios()
        if args.command == "demo":
            return simulate.run_scenario(args, "A")
        if getattr(args, "_plugin", None) is not None:
            return int(args._plugin.run(args))
        return simulate.run_scenario(args, args.target)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"pcmpc: error: {exc}", file=sys.stderr)
        return 2
