"""Which reader a log needs: :func:`detect_format`, :func:`read_frames`."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from .bags import read_bag
from .carmen import read_carmen
from .frames import Frame, ReplayError

__all__ = ["detect_format", "read_frames"]


def detect_format(path: str | Path) -> str:
    """'bag' (ROS 1 file, ROS 2 folder / .db3 / .mcap) or 'carmen' (text or gzip text)."""
    path = Path(path)
    if not path.exists():
        raise ReplayError(f"{path}: no such file or folder")
    if path.is_dir() or path.suffix in (".bag", ".db3", ".mcap"):
        return "bag"
    with open(path, "rb") as f:
        head = f.read(13)
    if head.startswith(b"#ROSBAG V2.0"):
        return "bag"
    return "carmen"


def read_frames(path: str | Path, fmt: str = "auto", **kwargs: Any) -> Iterator[Frame]:
    """Frames of any supported log (see read_carmen / read_bag for the keywords)."""
    fmt = detect_format(path) if fmt == "auto" else fmt
    if fmt == "carmen":
        return read_carmen(path, start=kwargs.get("start", 0), max_scans=kwargs.get("max_scans"))
    if fmt == "bag":
        return read_bag(path, **kwargs)
    raise ReplayError(f"unknown format {fmt!r} (auto, carmen, bag)")
