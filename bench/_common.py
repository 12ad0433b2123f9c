"""Shared helpers of the benchmark scripts: the machine line, the command line, a
progress bar on stderr (the tables go to stdout)."""

from __future__ import annotations

import os
import platform
import sys
import time

from tqdm import tqdm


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
