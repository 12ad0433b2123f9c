"""ROS 1 / ROS 2 bags (``rosbags``, the ``[ros]`` extra) as :class:`~pcmpc.replay.frames.Frame`.

A ROS 1 ``.bag`` file or a ROS 2 bag folder (or its .db3 / .mcap file):
sensor_msgs/LaserScan paired with the latest nav_msgs/Odometry. Messages are converted
and refused by :mod:`pcmpc.ros.messages`, exactly as the nodes do.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from ..ros.messages import InputError, odometry_from_msg, scan_from_msg, stamp_to_s
from .frames import Frame, ReplayError, ScanWindow

__all__ = ["read_bag"]


def _bag_path(path: Path) -> Path:
    if path.is_file() and path.suffix in (".db3", ".mcap"):
        return path.parent
    return path


def read_bag(path: str | Path, *, scan_topic: str | None = None, odom_topic: str | None = None,
             start: int = 0, max_scans: int | None = None, velocity: str = "twist",
             max_nan_fraction: float = 0.5) -> Iterator[Frame]:
    """sensor_msgs/LaserScan + nav_msgs/Odometry of a ROS 1 or ROS 2 bag as Frames.

    Each scan is paired with the latest odometry received before it (scans before the
    first odometry are skipped). Topics are found by type unless named; several
    candidates without a name is an error listing them."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ReplayError("reading bags needs rosbags: pip install 'pcmpc[ros]'") from None

    path = Path(path)
    src = _bag_path(path)
    try:
        reader = AnyReader([src], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises several reader error types
        raise ReplayError(f"{path}: cannot read bag ({type(exc).__name__}: {exc})") from None
    try:
        def pick(msgtype: str, name: str | None, option: str) -> Any:
            conns = [c for c in reader.connections if c.msgtype == msgtype]
            if name is not None:
                conns = [c for c in conns if c.topic == name]
                if not conns:
                    topics = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                    raise ReplayError(f"{path}: no {msgtype} on topic {name!r}; topics: {topics}")
            topics = sorted({c.topic for c in conns})
            if not topics:
                all_topics = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise ReplayError(f"{path}: no {msgtype} topic; topics: {all_topics}")
            if len(topics) > 1:
                raise ReplayError(f"{path}: several {msgtype} topics {topics}: choose one with {option}")
            return [c for c in conns if c.topic == topics[0]]

        scan_conns = pick("sensor_msgs/msg/LaserScan", scan_topic, "--scan-topic")
        odom_conns = pick("nav_msgs/msg/Odometry", odom_topic, "--odom-topic")
        scan_ids = {c.id for c in scan_conns}
        odom = None
        window = ScanWindow(start, max_scans)
        index = {"scan": 0, "odom": 0}
        for conn, bag_time_ns, raw in reader.messages(connections=scan_conns + odom_conns):
            is_scan = conn.id in scan_ids
            key = "scan" if is_scan else "odom"
            where = f"{path} {conn.topic} message {index[key]}"
            index[key] += 1
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # noqa: BLE001 - a corrupt message names itself
                raise ReplayError(f"{where}: cannot deserialize ({type(exc).__name__}: {exc})") from None
            if not is_scan:
                try:
                    odom = odometry_from_msg(msg)
                except InputError as exc:
                    raise ReplayError(f"{where}: {exc}") from None
                continue
            if odom is None:
                continue
            verdict = window.admit()
            if verdict == "stop":
                break
            if verdict == "skip":
                continue
            try:
                t = stamp_to_s(msg.header.stamp)
            except InputError:
                t = 0.0
            if t == 0.0:
                t = bag_time_ns * 1e-9
            try:
                points, error = scan_from_msg(msg, max_nan_fraction).to_points(), None
            except InputError as exc:
                points, error = None, str(exc)
            yield Frame(t_s=t, points=points, position_m=odom.position_m.copy(), yaw_rad=odom.yaw_rad,
                        velocity_mps=odom.velocity_mps.copy() if velocity == "twist" else None,
                        error=error, where=where)
    finally:
        reader.close()
