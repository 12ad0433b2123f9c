"""Recorded pedestrian trajectories (``frame_id ped_id x y`` text files) as moving discs.

Format: whitespace-separated rows ``frame_id ped_id x y`` (numbers; integer-valued ids may
be written as floats, ``12.0``), positions in metres in a fixed world frame; lines that are
empty or start with ``#`` are skipped. This is the layout of the ETH/UCY sequences as
redistributed with trajectory-prediction code (e.g. ``crowds_zara01.txt``).

Time: consecutive recorded frames are ``frame_period_s`` apart (default 0.4 s, 2.5 Hz, the
usual annotation rate of these sequences); the frame-id step between recorded frames is
the greatest common divisor of the gaps between distinct frame ids (10 in the UCY files),
or ``frame_id_step``. Simulation time ``t = (frame_id - first frame id) / step * period -
time_shift_s``.

Each person is a :class:`~.moving.Disc` of ``radius_m`` (default 0.25 m) on a piecewise
linear :class:`~.moving.WaypointPath` through their samples (a gap in a track is bridged
linearly) with ``outside="absent"``: a person is in the world only from the first to the
last frame of their track. A person with a single sample is present at that instant only.

``lead_in_s`` > 0 extends every track of two or more samples backwards for that long
along its first recorded velocity (first two samples): a person who enters the recorded
area was walking before, outside the camera's view. Without it a person appears out of
nowhere at the edge of the recorded area, which is no test of an onboard sensor that
would have seen them coming (a vehicle placed near that edge is "walked into" by someone
who did not exist a frame earlier).
"""

from __future__ import annotations

import math
from functools import reduce
from pathlib import Path

import numpy as np

from ._files import existing_file
from .moving import Disc, MovingObstacle, WaypointPath
from .sdf import PERSON_RADIUS_M
from .types import World, WorldFileError

__all__ = ["load_pedestrian_tracks", "pedestrian_obstacles"]


def _read_rows(p: Path) -> np.ndarray:
    rows = []
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldFileError(p, f"cannot read: {exc}") from None
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) != 4:
            raise WorldFileError(p, f"line {n}: expected 4 columns 'frame_id ped_id x y', got {len(parts)}: {s!r}")
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise WorldFileError(p, f"line {n}: expected numbers 'frame_id ped_id x y', got {s!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise WorldFileError(p, f"line {n}: values must be finite, got {s!r}")
        if not (vals[0].is_integer() and vals[1].is_integer()):
            raise WorldFileError(p, f"line {n}: frame_id and ped_id must be integers, got {s!r}")
        rows.append(vals)
    if not rows:
        raise WorldFileError(p, "no data rows ('frame_id ped_id x y')")
    return np.array(rows)


def pedestrian_obstacles(
    path: str | Path,
    *,
    frame_period_s: float = 0.4,
    frame_id_step: int | None = None,
    radius_m: float = PERSON_RADIUS_M,
    time_shift_s: float = 0.0,
    lead_in_s: float = 0.0,
) -> tuple[MovingObstacle, ...]:
    """The people of a ``frame_id ped_id x y`` file as moving discs (module docstring),
    in order of ped_id, each named ``ped_<id>``. Raises WorldFileError (bad file) or
    ValueError (bad option)."""
    period = float(frame_period_s)
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"frame_period_s must be finite and > 0, got {frame_period_s!r}")
    r = float(radius_m)
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"radius_m must be finite and > 0, got {radius_m!r}")
    shift = float(time_shift_s)
    if not math.isfinite(shift):
        raise ValueError(f"time_shift_s must be finite, got {time_shift_s!r}")
    lead = float(lead_in_s)
    if not (math.isfinite(lead) and lead >= 0):
        raise ValueError(f"lead_in_s must be finite and >= 0, got {lead_in_s!r}")
    p = existing_file(path)
    data = _read_rows(p)
    frames = data[:, 0].astype(np.int64)
    ids = data[:, 1].astype(np.int64)
    if frame_id_step is None:
        gaps = np.diff(np.unique(frames))
        step = int(reduce(math.gcd, gaps.tolist(), 0)) or 1
    else:
        if isinstance(frame_id_step, bool) or not isinstance(frame_id_step, (int, np.integer)) or frame_id_step < 1:
            raise ValueError(f"frame_id_step must be an integer >= 1, got {frame_id_step!r}")
        step = int(frame_id_step)
    times = (frames - frames.min()) / step * period - shift
    out = []
    for pid in np.unique(ids):
        sel = ids == pid
        t = times[sel]
        order = np.argsort(t, kind="stable")
        t, xy = t[order], data[sel][order][:, 2:4]
        if np.any(np.diff(t) == 0):
            raise WorldFileError(p, f"ped_id {pid} has two rows for one frame")
        if lead > 0 and t.size >= 2:
            v = (xy[1] - xy[0]) / (t[1] - t[0])
            t = np.concatenate([[t[0] - lead], t])
            xy = np.vstack([xy[0] - lead * v, xy])
        out.append(MovingObstacle(Disc(r), WaypointPath(t, xy, outside="absent"), name=f"ped_{pid}"))
    return tuple(out)


def load_pedestrian_tracks(path: str | Path, **options) -> World:
    """A World holding only the people of a ``frame_id ped_id x y`` file as moving discs;
    ``options`` as :func:`pedestrian_obstacles`. Combine with a static world by
    ``static.union(load_pedestrian_tracks(...))``."""
    return World(source=str(path), moving=pedestrian_obstacles(path, **options))
