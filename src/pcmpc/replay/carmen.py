"""CARMEN laser logs (plain or gzip): FLASER lines as :class:`~pcmpc.replay.frames.Frame`.

``FLASER n r_1..r_n x y theta odom_x odom_y odom_theta ipc_timestamp [host
logger_timestamp]``; the odometry pose is used (the goal is in the odometry frame);
beams span 180 degrees from -90 degrees (1 degree steps for 180 / 181 beams, 0.5 for
360 / 361, else evenly over 180 including both ends); a range >= 81.83 m (the SICK's
maximum) is "no return".
"""

from __future__ import annotations

import gzip
import math
from pathlib import Path
from typing import Iterator

import numpy as np

from .frames import Frame, ReplayError, ScanWindow

__all__ = ["CARMEN_NO_RETURN_M", "read_carmen"]

#: CARMEN / SICK LMS: a range at (or beyond) this value is "no return"
CARMEN_NO_RETURN_M = 81.83


def _is_gzip(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(2) == b"\x1f\x8b"


def _carmen_increment(n: int) -> float:
    if n in (180, 181):
        return math.radians(1.0)
    if n in (360, 361):
        return math.radians(0.5)
    return math.pi / (n - 1)


def read_carmen(path: str | Path, *, start: int = 0, max_scans: int | None = None) -> Iterator[Frame]:
    """FLASER lines of a CARMEN log (plain or gzip) as Frames (velocity None).

    Other lines (PARAM, ODOM, NEFF, comments ...) are skipped. A malformed FLASER line
    raises ReplayError naming the file and the line number."""
    from ..cloud import LaserScan

    path = Path(path)
    opener = gzip.open if _is_gzip(path) else open
    window = ScanWindow(start, max_scans)
    found = False
    try:
        with opener(path, "rt", encoding="utf-8", errors="strict") as f:
            for lineno, line in enumerate(f, start=1):
                if not line.startswith("FLASER"):
                    continue
                found = True
                tok = line.split()
                where = f"{path}:{lineno}"
                try:
                    n = int(tok[1])
                except (IndexError, ValueError):
                    raise ReplayError(f"{where}: FLASER needs the number of readings, got {tok[1:2]}") from None
                if n < 2:
                    raise ReplayError(f"{where}: FLASER with {n} readings")
                if len(tok) < n + 9:
                    raise ReplayError(f"{where}: FLASER with {n} readings needs {n} ranges, 6 pose numbers and a "
                                      f"timestamp ({n + 9} fields), got {len(tok)}")
                try:
                    nums = np.array([float(x) for x in tok[2:n + 9]])
                except ValueError as exc:
                    raise ReplayError(f"{where}: FLASER field is not a number ({exc})") from None
                if not np.all(np.isfinite(nums[n:])):
                    raise ReplayError(f"{where}: FLASER pose or timestamp is not finite")
                verdict = window.admit()
                if verdict == "stop":
                    break
                if verdict == "skip":
                    continue
                ranges = nums[:n].copy()
                with np.errstate(invalid="ignore"):
                    ranges[ranges >= CARMEN_NO_RETURN_M - 1e-6] = np.inf
                inc = _carmen_increment(n)
                scan = LaserScan(ranges_m=ranges, angle_min_rad=-math.pi / 2, angle_increment_rad=inc,
                                 range_min_m=0.0, range_max_m=CARMEN_NO_RETURN_M)
                ox, oy, oth, t = nums[n + 3], nums[n + 4], nums[n + 5], nums[n + 6]
                yield Frame(t_s=float(t), points=scan.to_points(), position_m=np.array([ox, oy, 0.0]),
                            yaw_rad=float(oth), velocity_mps=None, where=where)
    except UnicodeDecodeError as exc:
        raise ReplayError(f"{path}: not a text CARMEN log ({exc.reason} at byte {exc.start})") from None
    except (OSError, EOFError) as exc:
        raise ReplayError(f"{path}: cannot read ({exc})") from None
    if not found:
        raise ReplayError(f"{path}: no FLASER lines (not a CARMEN laser log?)")
