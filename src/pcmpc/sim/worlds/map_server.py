"""ROS map_server maps (YAML + PGM image) as grid worlds.

A map_server map is a YAML with ``image``, ``resolution``, ``origin`` [x, y, yaw],
``occupied_thresh``, ``free_thresh``, optional ``negate`` (0) and ``mode`` (trinary);
the image (PGM, P5 binary or P2 ascii, maxval up to 65535) path is relative to the
YAML's folder. Image row 0 is the top of the map; ``origin`` is the pose of the
lower-left corner of the lower-left pixel (a nonzero yaw rotates the grid about that
corner, counter-clockwise; many ROS tools ignore it, we do not). Occupancy
p = (maxval − v)/maxval (``negate: 0``) or v/maxval (``negate: 1``); occupied when p >
occupied_thresh, free when p < free_thresh, unknown otherwise (trinary). In ``raw``
mode p = v/100 and v > 100 is unknown. Unknown cells are *not* obstacles; they are kept
in :attr:`OccupancyGrid.unknown` for plotting.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ._files import existing_file, read_yaml_mapping
from .types import OccupancyGrid, World, WorldFileError

__all__ = ["load_map_server_yaml", "read_pgm"]

_INF = math.inf


def read_pgm(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a PGM image (P5 binary or P2 ascii; maxval 1..65535, 16-bit samples big-endian).

    Returns (pixels, maxval): pixels (H, W) uint8 (maxval < 256) or uint16, row 0 = the
    *top* image row, as stored. Raises WorldFileError for a wrong header, truncated data or
    samples above maxval."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise WorldFileError(p, f"cannot read PGM image: {exc}") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        kind = {b"P6": "a colour PPM", b"P3": "a colour PPM", b"P4": "a bitmap PBM", b"P1": "a bitmap PBM"}.get(
            magic, "not a PGM"
        )
        raise WorldFileError(p, f"image is {kind} (magic {magic!r}); only grayscale PGM (P5 or P2) is supported")
    pos = 2
    tokens: list[int] = []
    n = len(data)
    while len(tokens) < 3:
        # Whitespace and '#' comments separate header tokens.
        while pos < n and (data[pos : pos + 1].isspace() or data[pos : pos + 1] == b"#"):
            if data[pos : pos + 1] == b"#":
                while pos < n and data[pos : pos + 1] not in (b"\n", b"\r"):
                    pos += 1
            else:
                pos += 1
        start = pos
        while pos < n and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        tok = data[start:pos]
        if not tok:
            raise WorldFileError(p, "PGM header is truncated (need width, height, maxval)")
        if not tok.isdigit():
            field_name = ("width", "height", "maxval")[len(tokens)]
            raise WorldFileError(p, f"PGM header field {field_name} is not a positive integer: {tok[:20]!r}")
        tokens.append(int(tok))
    width, height, maxval = tokens
    if width < 1 or height < 1:
        raise WorldFileError(p, f"PGM size must be positive, got {width} x {height}")
    if not 1 <= maxval <= 65535:
        raise WorldFileError(p, f"PGM maxval must be in 1..65535, got {maxval}")
    count = width * height
    if magic == b"P5":
        if pos >= n or not data[pos : pos + 1].isspace():
            raise WorldFileError(p, "PGM header must end with one whitespace byte before the pixel data")
        pos += 1
        bps = 1 if maxval < 256 else 2
        need = count * bps
        if n - pos < need:
            raise WorldFileError(p, f"PGM data truncated: {width} x {height} needs {need} bytes, found {n - pos}")
        dtype = np.uint8 if bps == 1 else np.dtype(">u2")
        pix = np.frombuffer(data, dtype=dtype, count=count, offset=pos).astype(np.uint8 if bps == 1 else np.uint16)
    else:
        lines = data[pos:].split(b"\n")
        body = b" ".join(line.split(b"#", 1)[0] for line in lines).split()
        if len(body) < count:
            raise WorldFileError(p, f"PGM data truncated: {width} x {height} needs {count} samples, found {len(body)}")
        try:
            vals = np.array([int(t) for t in body[:count]], dtype=np.int64)
        except ValueError:
            raise WorldFileError(p, "PGM (P2) pixel data contains a non-integer") from None
        if vals.min() < 0:
            raise WorldFileError(p, "PGM (P2) pixel data contains a negative sample")
        pix = vals.astype(np.uint16 if maxval > 255 else np.uint8) if vals.max() <= maxval else vals
    if int(pix.max()) > maxval:
        raise WorldFileError(p, f"PGM sample {int(pix.max())} exceeds maxval {maxval}")
    return pix.reshape(height, width), maxval


def _yaml_float(p: Path, data: Mapping[str, Any], key: str) -> float:
    if key not in data:
        raise WorldFileError(p, f"missing key '{key}'")
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise WorldFileError(p, f"'{key}' must be a finite number, got {v!r}")
    return float(v)


def load_map_server_yaml(path: str | Path, *, z_range_m: tuple[float, float] = (-_INF, _INF)) -> World:
    """Load a ROS map_server map (YAML + PGM; module docstring) as a grid World.

    z_range_m: z-extent given to the whole grid (map_server maps have none).
    Raises WorldFileError naming the YAML (or the image) for missing keys, bad values, a
    missing or malformed image."""
    p = existing_file(path)
    data = read_yaml_mapping(p)
    if "image" not in data:
        raise WorldFileError(p, "missing key 'image'")
    if not isinstance(data["image"], str) or not data["image"]:
        raise WorldFileError(p, f"'image' must be a file name, got {data['image']!r}")
    res = _yaml_float(p, data, "resolution")
    if res <= 0:
        raise WorldFileError(p, f"'resolution' must be > 0, got {res!r}")
    if "origin" not in data:
        raise WorldFileError(p, "missing key 'origin'")
    origin = data["origin"]
    if (
        not isinstance(origin, (list, tuple))
        or len(origin) not in (2, 3)
        or any(isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) for a in origin)
    ):
        raise WorldFileError(p, f"'origin' must be [x, y, yaw] (finite numbers), got {origin!r}")
    occ_t = _yaml_float(p, data, "occupied_thresh")
    free_t = _yaml_float(p, data, "free_thresh")
    if not (0.0 <= free_t <= occ_t <= 1.0):
        raise WorldFileError(
            p, f"need 0 <= free_thresh <= occupied_thresh <= 1, got free_thresh={free_t}, occupied_thresh={occ_t}"
        )
    negate = data.get("negate", 0)
    if isinstance(negate, str) or negate not in (0, 1):
        raise WorldFileError(p, f"'negate' must be 0 or 1, got {negate!r}")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise WorldFileError(p, f"'mode' must be trinary, scale or raw, got {mode!r}")
    img_path = Path(data["image"])
    if not img_path.is_absolute():
        img_path = p.parent / img_path
    if not img_path.is_file():
        raise WorldFileError(p, f"image file {str(img_path)!r} not found (relative paths are from the YAML's folder)")
    pix, maxval = read_pgm(img_path)
    v = pix.astype(float)
    if mode == "raw":
        unknown = v > 100
        occ_p = np.where(unknown, 0.0, v / 100.0)
        occupied = (occ_p > occ_t) & ~unknown
    else:
        occ_p = v / maxval if negate else (maxval - v) / maxval
        occupied = occ_p > occ_t
        unknown = ~occupied & ~(occ_p < free_t) if mode == "trinary" else np.zeros_like(occupied)
    try:
        grid = OccupancyGrid(
            occupied=occupied[::-1],  # image row 0 is the top; grid row 0 the bottom
            resolution_m=res,
            origin_xy_m=(float(origin[0]), float(origin[1])),
            origin_yaw_rad=float(origin[2]) if len(origin) == 3 else 0.0,
            z_range_m=z_range_m,
            unknown=unknown[::-1],
        )
    except ValueError as exc:
        raise WorldFileError(p, str(exc)) from None
    return World(grid=grid, source=str(p))
