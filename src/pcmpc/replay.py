"""Run the controller over recorded scans (ROS 1 / ROS 2 bags, CARMEN logs) and report solve times.

    pcmpc replay ../shared/data/laser_logs/intel-corrected.log.gz --max-scans 200
    pcmpc replay run.bag --scan-topic /scan --odom-topic /odom --goal 4 2
    pcmpc replay rosbag2_dir/ --lookahead 2 --out out/replay --json

Open loop: every recorded scan is one control step of a fresh-per-run
:class:`pcmpc.BackupController` (warm start carried from step to step), with the
recorded pose and velocity as the state; the robot in the log does not follow the
commands. The run reports the solve time (mean / p95 / max, the solver's own clock, and
the whole ``step`` call), the command profile, the nearest scan return and the
predicted trajectory's clearance, and writes ``summary.json``, ``steps.csv`` and
figures to ``--out``.

Inputs. CARMEN logs (plain or gzip): ``FLASER n r_1..r_n x y theta odom_x odom_y
odom_theta ipc_timestamp [host logger_timestamp]``; the odometry pose is used (the
goal is in the odometry frame); beams span 180 degrees from -90 degrees (1 degree steps
for 180 / 181 beams, 0.5 for 360 / 361, else evenly over 180 including both ends); a
range >= 81.83 m (the SICK's maximum) is "no return". Velocity: odometry differences
between consecutive scans. ROS bags (``rosbags``, the ``[ros]`` extra): a ROS 1 ``.bag``
file or a ROS 2 bag folder (or its .db3 / .mcap file), sensor_msgs/LaserScan and
nav_msgs/Odometry, each scan paired with the latest odometry; velocity: the Odometry
twist (child frame, rotated into the odometry frame), or differences with
``--velocity diff``. Scans are converted and refused exactly as by the ROS nodes
(:mod:`pcmpc.ros.common`); a refused scan is a hover step.

Goal: ``--goal X Y`` in the log's odometry frame, fixed for the run; by default a point
``--lookahead`` metres (3) straight ahead of the robot's recorded heading at each step,
i.e. "keep going the way the robot went", which makes the controller brake and swerve
wherever the recorded path passes close to obstacles.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

__all__ = [
    "ReplayError",
    "Frame",
    "ReplayResult",
    "add_arguments",
    "run",
    "read_carmen",
    "read_bag",
    "read_frames",
    "detect_format",
    "replay",
    "summarize",
    "plot_replay",
    "CARMEN_NO_RETURN_M",
]

#: CARMEN / SICK LMS: a range at (or beyond) this value is "no return"
CARMEN_NO_RETURN_M = 81.83


class ReplayError(ValueError):
    """A log that cannot be replayed; the message names the file (and line)."""


@dataclass
class Frame:
    """One recorded scan with the robot's state, in the log's odometry frame.

    t_s: time stamp (s). points: (P, 2) local points (x forward, y left), or None when the
    scan was refused (``error`` says why). position_m (3,), yaw_rad. velocity_mps (3,)
    world-aligned, or None: the replay then differentiates the poses. where: file:line or
    topic#index, for messages.
    """

    t_s: float
    points: np.ndarray | None
    position_m: np.ndarray
    yaw_rad: float
    velocity_mps: np.ndarray | None = None
    error: str | None = None
    where: str = ""


# ---------------------------------------------------------------------------------------
# Readers
# ---------------------------------------------------------------------------------------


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
    from .cloud import LaserScan

    path = Path(path)
    opener = gzip.open if _is_gzip(path) else open
    count = 0
    kept = 0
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
                count += 1
                if count <= start:
                    continue
                if max_scans is not None and kept >= max_scans:
                    break
                kept += 1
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
    from .ros.common import InputError, odometry_from_msg, scan_from_msg, stamp_to_s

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
        count = kept = 0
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
            count += 1
            if count <= start:
                continue
            if max_scans is not None and kept >= max_scans:
                break
            kept += 1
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


# ---------------------------------------------------------------------------------------
# The replay
# ---------------------------------------------------------------------------------------


@dataclass
class ReplayResult:
    """Per-step arrays (K steps). Frames: world = the log's odometry frame.

    t_s (K,); status (K,) CommandStatus value or 'refused'; solve_time_s (K,) the solver's
    clock; step_time_s (K,) the whole BackupController.step call; command_mps (K, 3)
    world-aligned; command_body_mps (K, 3) local frame; velocity_mps (K, 3) the state used;
    position_m (K, 3); yaw_rad (K,); goal_m (K, 3); nearest_m (K,) nearest scan return
    (inf: none); clearance_m (K,) smallest distance from the predicted positions p_2..p_N
    to the scan's points (inf: none); cloud_points (K,); errors: refused scans."""

    t_s: np.ndarray
    status: list[str]
    solve_time_s: np.ndarray
    step_time_s: np.ndarray
    command_mps: np.ndarray
    command_body_mps: np.ndarray
    velocity_mps: np.ndarray
    position_m: np.ndarray
    yaw_rad: np.ndarray
    goal_m: np.ndarray
    nearest_m: np.ndarray
    clearance_m: np.ndarray
    cloud_points: np.ndarray
    safety_distance_m: float
    source: str = ""
    errors: list[str] = field(default_factory=list)
    sample_clouds: list[tuple[int, np.ndarray]] = field(default_factory=list)


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def replay(frames: Iterable[Frame], config: Any = None, *, goal_xy: tuple[float, float] | None = None,
           lookahead_m: float = 3.0, source: str = "", keep_clouds: int = 40,
           progress: Any = None) -> ReplayResult:
    """Run a BackupController over ``frames`` (open loop); see the module docstring."""
    from .config import ControllerConfig
    from .controller import BackupController

    cfg = ControllerConfig() if config is None else config
    if not (lookahead_m > 0 and math.isfinite(lookahead_m)):
        raise ReplayError(f"--lookahead must be > 0, got {lookahead_m}")
    ctrl = BackupController(cfg)
    # Compile / warm the kernels outside the timed steps.
    ctrl.step([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], np.array([[2.0, 0.5]]), position_m=[0.0, 0.0, 0.0])
    ctrl.reset()
    rows: dict[str, list] = {k: [] for k in ("t", "status", "solve", "step", "cmd", "body", "vel", "pos", "yaw",
                                             "goal", "nearest", "clear", "npts")}
    errors: list[str] = []
    clouds: list[tuple[int, np.ndarray]] = []
    prev: Frame | None = None
    prev_vel = np.zeros(3)
    d_s = cfg.safety.distance_m
    k = 0
    stride = 1
    for fr in frames:
        if fr.velocity_mps is not None:
            vel = fr.velocity_mps
        elif prev is not None and fr.t_s > prev.t_s:
            vel = (fr.position_m - prev.position_m) / (fr.t_s - prev.t_s)
        else:
            vel = prev_vel  # first scan (rest) or a non-increasing stamp: keep the last estimate
        prev, prev_vel = fr, vel
        if goal_xy is not None:
            goal = np.array([goal_xy[0], goal_xy[1], fr.position_m[2]])
        else:
            goal = fr.position_m + lookahead_m * np.array([math.cos(fr.yaw_rad), math.sin(fr.yaw_rad), 0.0])
        rows["t"].append(fr.t_s)
        rows["vel"].append(vel)
        rows["pos"].append(fr.position_m)
        rows["yaw"].append(fr.yaw_rad)
        rows["goal"].append(goal)
        if fr.points is None:
            errors.append(f"{fr.where}: {fr.error}")
            ctrl.reset()
            for key, value in (("status", "refused"), ("solve", np.nan), ("step", np.nan), ("cmd", np.zeros(3)),
                               ("body", np.zeros(3)), ("nearest", np.nan), ("clear", np.nan), ("npts", 0)):
                rows[key].append(value)
            k += 1
            continue
        pts = fr.points
        t0 = time.perf_counter()
        cmd = ctrl.step(velocity_mps=vel, waypoint=goal, cloud=pts, position_m=fr.position_m, yaw_rad=fr.yaw_rad)
        step_s = time.perf_counter() - t0
        nearest = float(np.sqrt(np.min(np.einsum("ij,ij->i", pts, pts)))) if len(pts) else math.inf
        P = np.asarray(cmd.predicted_positions_m)[2:, :2]
        if len(pts):
            d2 = ((P[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
            clear = float(np.sqrt(d2.min()))
        else:
            clear = math.inf
        rows["status"].append(cmd.status.value)
        rows["solve"].append(cmd.solve.solve_time_s)
        rows["step"].append(step_s)
        rows["cmd"].append(np.asarray(cmd.velocity_mps))
        rows["body"].append(np.asarray(cmd.velocity_local_mps))
        rows["nearest"].append(nearest)
        rows["clear"].append(clear)
        rows["npts"].append(len(pts))
        if keep_clouds and k % stride == 0:  # evenly spread samples for the map figure
            clouds.append((k, pts @ _rot2(fr.yaw_rad).T + fr.position_m[:2]))
            if len(clouds) > keep_clouds:
                clouds, stride = clouds[::2], 2 * stride
        k += 1
        if progress is not None:
            progress(k)
    if k == 0:
        raise ReplayError(f"{source}: no scans to replay")
    arr = lambda key, shape=None: np.array(rows[key], dtype=float).reshape(shape or (-1,))  # noqa: E731
    return ReplayResult(
        t_s=arr("t"), status=rows["status"], solve_time_s=arr("solve"), step_time_s=arr("step"),
        command_mps=arr("cmd", (-1, 3)), command_body_mps=arr("body", (-1, 3)), velocity_mps=arr("vel", (-1, 3)),
        position_m=arr("pos", (-1, 3)), yaw_rad=arr("yaw"), goal_m=arr("goal", (-1, 3)),
        nearest_m=arr("nearest"), clearance_m=arr("clear"), cloud_points=np.array(rows["npts"], dtype=int),
        safety_distance_m=d_s, source=source, errors=errors, sample_clouds=clouds,
    )


def _stats_ms(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)] * 1e3
    if x.size == 0:
        return {"mean": math.nan, "p50": math.nan, "p95": math.nan, "max": math.nan}
    return {"mean": float(x.mean()), "p50": float(np.percentile(x, 50)), "p95": float(np.percentile(x, 95)),
            "max": float(x.max())}


def summarize(res: ReplayResult) -> dict[str, Any]:
    """Plain-data summary (JSON-ready) of a replay."""
    solved = np.array([s != "refused" for s in res.status])
    speed = np.linalg.norm(res.command_mps[:, :2], axis=1)
    statuses: dict[str, int] = {}
    for s in res.status:
        statuses[s] = statuses.get(s, 0) + 1
    fin = lambda x: float(x) if math.isfinite(x) else None  # noqa: E731
    near = res.nearest_m[solved & np.isfinite(res.nearest_m)]
    clear = res.clearance_m[solved & np.isfinite(res.clearance_m)]
    return {
        "source": res.source,
        "steps": int(len(res.status)),
        "solved": int(solved.sum()),
        "refused": int((~solved).sum()),
        "statuses": statuses,
        "duration_s": fin(res.t_s[-1] - res.t_s[0]) if len(res.t_s) > 1 else 0.0,
        "solve_time_ms": _stats_ms(res.solve_time_s),
        "step_time_ms": _stats_ms(res.step_time_s),
        "cloud_points_mean": float(res.cloud_points[solved].mean()) if solved.any() else 0.0,
        "command_speed_mps": {"mean": float(speed[solved].mean()) if solved.any() else 0.0,
                              "max": float(speed.max()), "p05": float(np.percentile(speed[solved], 5))
                              if solved.any() else 0.0},
        "command_forward_mps_mean": float(res.command_body_mps[solved, 0].mean()) if solved.any() else 0.0,
        "command_lateral_abs_mps_mean": float(np.abs(res.command_body_mps[solved, 1]).mean()) if solved.any() else 0.0,
        "recorded_speed_mps_mean": float(np.linalg.norm(res.velocity_mps[:, :2], axis=1).mean()),
        "nearest_return_m": {"min": fin(near.min()) if near.size else None,
                             "median": fin(np.median(near)) if near.size else None},
        "predicted_clearance_m": {"min": fin(clear.min()) if clear.size else None,
                                  "p05": fin(np.percentile(clear, 5)) if clear.size else None},
        "steps_inside_safety_distance_now": int((near < res.safety_distance_m).sum()),
        "steps_predicted_inside_safety_distance": int((clear < res.safety_distance_m - 1e-3).sum()),
        "safety_distance_m": res.safety_distance_m,
        "errors": res.errors[:20],
    }


def write_steps_csv(res: ReplayResult, path: Path) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "t_s", "status", "solve_ms", "step_ms", "cmd_x_mps", "cmd_y_mps", "cmd_z_mps",
                    "cmd_forward_mps", "cmd_left_mps", "vel_x_mps", "vel_y_mps", "x_m", "y_m", "yaw_rad",
                    "goal_x_m", "goal_y_m", "nearest_m", "clearance_m", "cloud_points"])
        for i in range(len(res.status)):
            w.writerow([i, f"{res.t_s[i]:.6f}", res.status[i], f"{1e3 * res.solve_time_s[i]:.4f}",
                        f"{1e3 * res.step_time_s[i]:.4f}", *(f"{x:.5f}" for x in res.command_mps[i]),
                        *(f"{x:.5f}" for x in res.command_body_mps[i, :2]),
                        *(f"{x:.5f}" for x in res.velocity_mps[i, :2]), *(f"{x:.4f}" for x in res.position_m[i, :2]),
                        f"{res.yaw_rad[i]:.5f}", *(f"{x:.4f}" for x in res.goal_m[i, :2]),
                        f"{res.nearest_m[i]:.4f}", f"{res.clearance_m[i]:.4f}", int(res.cloud_points[i])])
    return path


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------


def plot_replay(res: ReplayResult, out_dir: str | Path) -> dict[str, Path]:
    """Two PNGs in out_dir: replay_timeseries.png (solve time, command, distances over the
    steps) and replay_map.png (recorded path, sampled scans, commands as arrows)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    k = np.arange(len(res.status))
    fig = Figure(figsize=(9.0, 8.0))
    FigureCanvasAgg(fig)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    st = _stats_ms(res.solve_time_s)
    ax1.plot(k, 1e3 * res.solve_time_s, lw=0.8, label="solve")
    ax1.plot(k, 1e3 * res.step_time_s, lw=0.6, alpha=0.6, label="whole step")
    ax1.axhline(st["p95"], color="C3", ls="--", lw=0.8, label=f"p95 solve {st['p95']:.2f} ms")
    ax1.set_ylabel("time (ms)")
    ax1.set_yscale("log")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.set_title(f"replay of {Path(res.source).name}: {len(k)} scans, mean solve {st['mean']:.2f} ms, "
                  f"max {st['max']:.2f} ms", fontsize=10)
    ax2.plot(k, res.command_body_mps[:, 0], lw=0.8, label="command forward")
    ax2.plot(k, res.command_body_mps[:, 1], lw=0.8, label="command left")
    ax2.plot(k, np.linalg.norm(res.velocity_mps[:, :2], axis=1), lw=0.8, color="0.5", label="recorded speed")
    ax2.set_ylabel("m/s")
    ax2.legend(loc="upper right", fontsize=8)
    ax3.plot(k, res.nearest_m, lw=0.8, label="nearest return")
    ax3.plot(k, res.clearance_m, lw=0.8, label="predicted clearance (p_2..p_N)")
    ax3.axhline(res.safety_distance_m, color="C3", ls="--", lw=0.8, label=f"d_s {res.safety_distance_m:g} m")
    finite = res.nearest_m[np.isfinite(res.nearest_m)]
    if finite.size:
        ax3.set_ylim(0.0, min(6.0, float(np.percentile(finite, 99)) * 1.3 + 0.5))
    ax3.set_ylabel("distance (m)")
    ax3.set_xlabel("scan")
    ax3.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    files["timeseries"] = out / "replay_timeseries.png"
    fig.savefig(files["timeseries"], dpi=100)

    fig = Figure(figsize=(7.0, 7.0))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for _, pts in res.sample_clouds:
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.0, color="0.6")
    ax.plot(res.position_m[:, 0], res.position_m[:, 1], lw=1.0, color="C0", label="recorded path")
    step = max(1, len(k) // 60)
    sel = k[::step]
    ax.quiver(res.position_m[sel, 0], res.position_m[sel, 1], res.command_mps[sel, 0], res.command_mps[sel, 1],
              angles="xy", scale_units="xy", scale=1.0, width=0.003, color="C3", label="command (1 m/s = 1 m)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, odometry frame)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    files["map"] = out / "replay_map.png"
    fig.savefig(files["map"], dpi=100)
    return files


# ---------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pcmpc replay``."""
    parser.add_argument("file", metavar="FILE", help="CARMEN log (.log, .log.gz), ROS 1 .bag, or ROS 2 bag folder")
    parser.add_argument("--format", choices=("auto", "carmen", "bag"), default="auto",
                        help="input format (default: %(default)s, from the file)")
    parser.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"),
                        help="fixed goal in the log's odometry frame (m); default: --lookahead ahead of the robot")
    parser.add_argument("--lookahead", type=float, default=3.0, metavar="M",
                        help="without --goal: goal this far ahead of the recorded heading (default: %(default)s m)")
    parser.add_argument("--config", metavar="YAML", help="controller configuration (default: the paper's values)")
    parser.add_argument("--start", type=int, default=0, metavar="N", help="skip the first N scans")
    parser.add_argument("--max-scans", type=int, metavar="N", help="replay at most N scans")
    parser.add_argument("--scan-topic", metavar="TOPIC", help="bags: the LaserScan topic (default: the only one)")
    parser.add_argument("--odom-topic", metavar="TOPIC", help="bags: the Odometry topic (default: the only one)")
    parser.add_argument("--velocity", choices=("twist", "diff"), default="twist",
                        help="bags: velocity from the Odometry twist or from pose differences (default: %(default)s)")
    parser.add_argument("--out", metavar="DIR", default="out/replay", help="output folder (default: %(default)s)")
    parser.add_argument("--no-plots", action="store_true", help="write summary.json and steps.csv only")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    """``pcmpc replay``: 0 on success; a bad file raises ValueError (the CLI prints it)."""
    from .config import ControllerConfig, load_config

    if args.start < 0:
        raise ReplayError(f"--start must be >= 0, got {args.start}")
    if args.max_scans is not None and args.max_scans < 1:
        raise ReplayError(f"--max-scans must be >= 1, got {args.max_scans}")
    cfg = load_config(args.config) if args.config else ControllerConfig()
    fmt = detect_format(args.file) if args.format == "auto" else args.format
    kwargs: dict[str, Any] = {"start": args.start, "max_scans": args.max_scans}
    if fmt == "bag":
        kwargs.update(scan_topic=args.scan_topic, odom_topic=args.odom_topic, velocity=args.velocity)
    frames = read_frames(args.file, fmt, **kwargs)
    res = replay(frames, cfg, goal_xy=tuple(args.goal) if args.goal else None, lookahead_m=args.lookahead,
                 source=str(args.file))
    summary = summarize(res)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "summary.json", write_steps_csv(res, out / "steps.csv")]
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if not args.no_plots:
        files += list(plot_replay(res, out).values())
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        s, w = summary["solve_time_ms"], summary["step_time_ms"]
        print(f"replayed {summary['steps']} scans of {args.file} ({fmt}), {summary['refused']} refused; "
              f"statuses {summary['statuses']}")
        print(f"  solve time  mean {s['mean']:.3f} ms  p95 {s['p95']:.3f} ms  max {s['max']:.3f} ms "
              f"(whole step: mean {w['mean']:.3f}, p95 {w['p95']:.3f}, max {w['max']:.3f} ms)")
        c = summary["command_speed_mps"]
        print(f"  command     speed mean {c['mean']:.3f} m/s, max {c['max']:.3f} m/s; forward mean "
              f"{summary['command_forward_mps_mean']:.3f} m/s, |lateral| mean {summary['command_lateral_abs_mps_mean']:.3f} m/s "
              f"(recorded speed mean {summary['recorded_speed_mps_mean']:.3f} m/s)")
        n, cl = summary["nearest_return_m"], summary["predicted_clearance_m"]
        fmt_m = lambda v: "none" if v is None else f"{v:.3f} m"  # noqa: E731
        print(f"  distances   nearest return min {fmt_m(n['min'])} (median {fmt_m(n['median'])}); predicted clearance "
              f"min {fmt_m(cl['min'])}; d_s {summary['safety_distance_m']:g} m, "
              f"{summary['steps_predicted_inside_safety_distance']} step(s) predicted inside d_s")
        for f in files:
            print(f"  wrote {f}")
    return 0
