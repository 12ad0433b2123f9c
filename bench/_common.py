"""Shared helpers of the benchmark scripts: the machine line, the command line, a
progress bar on stderr (the tables go to stdout), and the named solver configurations
that the tables compare."""

from __future__ import annotations

import os
import platform
import sys
import time

from tqdm import tqdm

from pcmpc.config import SolverConfig

#: named solver configurations (outer method, inner solver, direction); "default" is
#: SolverConfig() whatever it is
SOLVERS = {
    "default": SolverConfig(),
    "penalty, projected Newton": SolverConfig(method="penalty", inner="projected_newton", direction="newton"),
    "ALM, projected Newton": SolverConfig(method="alm", inner="projected_newton", direction="newton"),
    "penalty, projected Gauss-Newton": SolverConfig(inner="projected_newton", direction="gauss_newton"),
    "penalty, PANOC + Newton": SolverConfig(inner="panoc", direction="newton"),
    "penalty, PANOC + L-BFGS (the paper's)": SolverConfig(inner="panoc", direction="lbfgs"),
    "ALM, PANOC + L-BFGS": SolverConfig(method="alm", inner="panoc", direction="lbfgs"),
}
#: short names for command-line options
SOLVER_KEYS = {
    "default": "default",
    "projected-newton": "penalty, projected Newton",
    "alm-projected-newton": "ALM, projected Newton",
    "projected-gauss-newton": "penalty, projected Gauss-Newton",
    "panoc-newton": "penalty, PANOC + Newton",
    "panoc-lbfgs": "penalty, PANOC + L-BFGS (the paper's)",
    "alm-panoc-lbfgs": "ALM, PANOC + L-BFGS",
}


def describe(settings: SolverConfig) -> str:
    """'penalty, projected_newton, newton' for a table row."""
    return f"{settings.method.value}, {settings.inner.value}, {settings.direction.value}"


def progress(total: int, desc: str, unit: str = "it") -> tqdm:
    return tqdm(total=total, desc=desc, unit=unit, leave=False, file=sys.stderr)


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{time.strftime('%Y-%m-%d %H:%M')}, {platform.node()}, {cpu}, {os.cpu_count()} cores, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}")


def command_line(argv) -> str:
    rest = list(argv) if argv is not None else sys.argv[1:]
    return " ".join([os.path.relpath(sys.executable), os.path.relpath(sys.argv[0]), *rest])
