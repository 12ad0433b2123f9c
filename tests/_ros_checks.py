"""The half of the ROS 1 / ROS 2 integration tests that does not depend on the middleware.

tests/test_ros1.py and tests/test_ros2.py each isolate their middleware their own way
(a loopback rosmaster / a private network namespace), start a driver (the test file run
as a script, under the middleware's interpreter) that starts the node, publishes the
phases of :meth:`Driver.phases` and records what the node publishes to JSON; the pytest
side then calls the checks below on that record. Each file gives its own
:class:`Scenario` (a different vehicle pose, scanner and obstacle), so the same checks
see two different geometries.

The drivers import this module too, and the ROS 1 interpreter has no pytest: only the
standard library and numpy at module level (pcmpc is imported where it is needed).

The record: ``cmd`` rows [driver time, phase, x, y, z, frame_id, header stamp],
``diag`` rows [driver time, phase, level, message, values, header stamp], ``path`` rows
[driver time, phase, frame_id, first three positions, number of poses, header stamp],
``markers`` rows [driver time, phase, number of markers], ``phases`` rows [name, driver
time, node clock at the start]; then ready_s, node_alive_at_end, node_exit, bad_exit,
bad_output, node_log, slow_received (messages the slow subscriber got) and
node_died_in if the node died.

Faults (after the garbage phases): sparse and dropped scans, bursts of scans, out-of-order
and future stamps, a clock jump backwards (every stamp 30 s back), a NaN burst, a
10^5-point cloud; a slow subscriber of every output (tests/_ros_slow_subscriber.py) runs
from the start. A source of a phase returns a message, a list of messages (a burst) or
None (nothing this period).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from _ros_msgs import circle_ranges

REPO = Path(__file__).resolve().parents[1]

#: the driver publishes every input at this period (20 Hz, twice the node's rate)
PUBLISH_PERIOD_S = 0.05
#: points of the big-cloud phase
BIG_CLOUD_POINTS = 100_000
#: The node and the core reference run the single-start controller: these checks compare
#: the node's wiring against the core on the same numbers (measurement ages exchanged to
#: 0.1 ms), and the multi-start's choice between near-equal minima, and whether the
#: cost-to-go applies, are discontinuous in their inputs (a 0.1 ms age difference flipped
#: the chosen minimum: 7 cm/s apart). The multi-start itself: tests/test_multistart.py.
WIRING_CONFIG = {"multistart": {"enabled": False}, "cost_to_go": {"enabled": False}}
#: how far back every stamp jumps in the clock-jump phase (s)
CLOCK_JUMP_S = 30.0


def every(k: int, make: Callable[[], Any]) -> Callable[[], Any]:
    """A source that gives ``make()`` every k-th publish period and None between."""
    counter = itertools.count()
    return lambda: make() if next(counter) % k == 0 else None


def rot_z(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def with_this_tree(env: dict[str, str], keep_existing: bool = True) -> dict[str, str]:
    """``env`` with this checkout's ``src`` first on PYTHONPATH, so the node and driver
    import the pcmpc under test and not whatever the interpreter's editable install
    points at. ``keep_existing`` False drops an inherited PYTHONPATH (ROS 1: one made
    for the ROS 2 venv must not shadow Debian's message packages)."""
    parts = [str(REPO / "src")]
    if keep_existing and env.get("PYTHONPATH"):
        parts.append(env["PYTHONPATH"])
    return {**env, "PYTHONPATH": os.pathsep.join(parts)}


@dataclass(frozen=True)
class Scenario:
    """One vehicle pose, scanner and obstacle layout (body frame: x forward, y left).

    The cloud is a grid at ``out_of_band_z_m`` (outside the node's z band: must be
    ignored although it lies right in front), ``n_nan`` NaN points (no return) and, with
    an obstacle, a post of ``post_points`` points at ``post_z_m``. ``zero_increment_rad``
    and ``short_ranges`` make the garbage scans; ``turn_sign`` is the side (+1 left, -1
    right) the vehicle must turn to, away from the cylinder; ``slow_margin_mps`` how far
    below the current forward speed the first command must be.
    """

    rate_hz: float
    stale_s: float
    yaw_rad: float
    position_m: tuple[float, float, float]
    v_body_mps: tuple[float, float, float]
    goal_body_m: tuple[float, float, float]
    n_beams: int
    angle_min_rad: float
    angle_inc_rad: float
    obstacle_c_m: tuple[float, float]
    obstacle_r_m: float
    post_m: tuple[float, float]
    out_of_band_z_m: float
    n_nan: int
    post_points: int
    post_z_m: float
    zero_increment_rad: float
    short_ranges: int
    turn_sign: float
    slow_margin_mps: float

    @property
    def position(self) -> np.ndarray:
        return np.array(self.position_m)

    @property
    def v_body(self) -> np.ndarray:
        return np.array(self.v_body_mps)

    @property
    def settle_s(self) -> float:
        # A new input is used at the next tick (<= 1 period) and the command reaches the
        # driver over loopback in well under a period: two periods of settling.
        return 2.0 / self.rate_hz

    def goal_world(self) -> np.ndarray:
        return self.position + rot_z(self.yaw_rad) @ np.array(self.goal_body_m)

    def scan_ranges(self, obstacle: bool) -> np.ndarray:
        """float32 ranges: inf (no return) except the cylinder."""
        if not obstacle:
            return np.full(self.n_beams, np.inf, dtype=np.float32)
        a = self.angle_min_rad + self.angle_inc_rad * np.arange(self.n_beams)
        return circle_ranges(a, self.obstacle_c_m, self.obstacle_r_m)

    def cloud_xyz(self, obstacle: bool) -> np.ndarray:
        """float32 (P, 3) cloud: the out-of-band grid, NaN points, with ``obstacle`` the post."""
        gx, gy = np.meshgrid(np.linspace(0.3, 2.0, 8), np.linspace(-1.0, 1.0, 9))
        parts = [np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, self.out_of_band_z_m)]),
                 np.full((self.n_nan, 3), np.nan)]
        if obstacle:
            a = np.linspace(0, 2 * np.pi, self.post_points, endpoint=False)
            parts.append(np.column_stack([self.post_m[0] + 0.1 * np.cos(a), self.post_m[1] + 0.1 * np.sin(a),
                                          np.full(self.post_points, self.post_z_m)]))
        return np.concatenate(parts).astype(np.float32)

    def big_cloud_xyz(self) -> np.ndarray:
        """float32 (BIG_CLOUD_POINTS, 3): points in the z band behind the vehicle (body x
        in [-8, -2] m), seeded: a load on conversion and reduction that blocks nothing."""
        rng = np.random.default_rng(12)
        n = BIG_CLOUD_POINTS
        return np.column_stack([rng.uniform(-8.0, -2.0, n), rng.uniform(-5.0, 5.0, n),
                                np.full(n, self.post_z_m)]).astype(np.float32)

    def reference_command(self, obstacle: bool, latency_s: float = 0.0, odom_age_s: float = 0.0) -> np.ndarray:
        """What the core controller commands from rest for the same inputs (world), with the
        cloud measured ``latency_s`` and the odometry ``odom_age_s`` before the command."""
        from pcmpc import BackupController, ControllerConfig, LaserScan

        scan = LaserScan(ranges_m=self.scan_ranges(obstacle).astype(float), angle_min_rad=self.angle_min_rad,
                         angle_increment_rad=self.angle_inc_rad, range_min_m=0.1, range_max_m=10.0)
        c = self.cloud_xyz(obstacle).astype(float)
        c = c[np.isfinite(c).all(axis=1) & (np.abs(c[:, 2]) <= 0.3)][:, :2]
        points = np.concatenate([scan.to_points(), c])
        cmd = BackupController(ControllerConfig(**WIRING_CONFIG)).step(rot_z(self.yaw_rad) @ self.v_body, self.goal_world(), points,
                                      position_m=self.position, yaw_rad=self.yaw_rad, stamp_s=-latency_s,
                                      odometry_stamp_s=-odom_age_s, now_s=0.0)
        return np.asarray(cmd.velocity_mps)

    def params_yaml(self, safety_distance_m: float) -> str:
        """The node's parameter file for the scenario (ROS 2 format; the ROS 1 node reads it too)."""
        return f"""\
pcmpc_backup_controller:
  ros__parameters:
    rate_hz: {self.rate_hz}
    stale_timeout_s: {self.stale_s}
    scan_topic: /scan
    pointcloud_topic: /points
    odom_topic: /odom
    goal_topic: /goal
    cmd_topic: /cmd_vel
    path_topic: /predicted_path
    world_frame: odom
    log_throttle_s: 0.2
    safety:
      distance_m: {safety_distance_m}
    multistart:
      enabled: false
    cost_to_go:
      enabled: false
"""

    def garbage_cases(self) -> list[tuple[str, list[str]]]:
        """(phase, words the node log must hold) of every garbage phase."""
        return [
            ("nan_scan", ["scan on '/scan' refused", "NaN"]),
            ("empty_scan", ["scan has no beams"]),
            ("zero_increment", ["angle_increment must be > 0"]),
            ("length_mismatch", [f"has {self.short_ranges} ranges"]),
            ("nan_odom", ["odometry on '/odom' refused", "twist.linear has NaN"]),
            ("empty_cloud", ["point cloud on '/points' refused", "no points"]),
        ]


# --- the driver's middleware-free half (runs under the middleware's interpreter) -----------


class Driver:
    """Message factories, the record and the phase schedule of a driver.

    ``types``: the middleware's LaserScan, PointCloud2, PointField, Odometry, PoseStamped
    classes (attributes of those names); ``stamp(offset_s)`` the middleware's time
    message for now + offset; ``stamp_s(msg_stamp)`` a received stamp in seconds;
    ``clock_s()`` the node clock now (s).
    """

    def __init__(self, scn: Scenario, types: Any, stamp: Callable[[float], Any],
                 stamp_s: Callable[[Any], float], clock_s: Callable[[], float]):
        self.scn, self.types = scn, types
        self._stamp, self._stamp_s, self._clock_s = stamp, stamp_s, clock_s
        self.t0 = time.monotonic()
        self.rec: dict[str, Any] = {"cmd": [], "diag": [], "path": [], "markers": [], "phases": []}
        self.phase = "start"

    def now_rel(self) -> float:
        return time.monotonic() - self.t0

    # -- recording -------------------------------------------------------------------------

    def on_cmd(self, m) -> None:
        self.rec["cmd"].append([self.now_rel(), self.phase, m.twist.linear.x, m.twist.linear.y, m.twist.linear.z,
                                m.header.frame_id, self._stamp_s(m.header.stamp)])

    def on_diag(self, m) -> None:
        for s in m.status:
            level = s.level[0] if isinstance(s.level, bytes) else int(s.level)  # ROS 2: a byte
            self.rec["diag"].append([self.now_rel(), self.phase, level, s.message,
                                     {kv.key: kv.value for kv in s.values}, self._stamp_s(m.header.stamp)])

    def on_path(self, m) -> None:
        self.rec["path"].append([self.now_rel(), self.phase, m.header.frame_id,
                                 [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in m.poses[:3]],
                                 len(m.poses), self._stamp_s(m.header.stamp)])

    def on_markers(self, m) -> None:
        self.rec["markers"].append([self.now_rel(), self.phase, len(m.markers)])

    # -- messages --------------------------------------------------------------------------

    def scan_msg(self, ranges, increment=None, n_expected=None, stamp_offset_s=0.0):
        s = self.scn
        m = self.types.LaserScan()
        m.header.stamp = self._stamp(stamp_offset_s)
        m.header.frame_id = "laser"
        n = len(ranges) if n_expected is None else n_expected
        m.angle_min = s.angle_min_rad
        m.angle_increment = s.angle_inc_rad if increment is None else increment
        m.angle_max = s.angle_min_rad + (n - 1) * s.angle_inc_rad
        m.range_min, m.range_max = 0.1, 10.0
        m.ranges = [float(x) for x in ranges]
        return m

    def cloud_msg(self, xyz, stamp_offset_s=0.0):
        point_field = self.types.PointField
        m = self.types.PointCloud2()
        m.header.stamp = self._stamp(stamp_offset_s)
        m.header.frame_id = "laser"
        m.height, m.width = 1, len(xyz)
        m.fields = [point_field(name=n, offset=4 * i, datatype=point_field.FLOAT32, count=1)
                    for i, n in enumerate("xyz")]
        m.is_bigendian = False
        m.point_step, m.row_step = 12, 12 * len(xyz)
        m.data = np.ascontiguousarray(xyz, dtype="<f4").tobytes()
        m.is_dense = False
        return m

    def odom_msg(self, stamp_offset_s=0.0, nan=False):
        s = self.scn
        m = self.types.Odometry()
        m.header.stamp = self._stamp(stamp_offset_s)
        m.header.frame_id = "odom"
        m.child_frame_id = "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(x) for x in s.position)
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(s.yaw_rad / 2), math.cos(s.yaw_rad / 2)
        m.twist.twist.linear.x = float("nan") if nan else float(s.v_body[0])
        return m

    def goal_msg(self):
        m = self.types.PoseStamped()
        m.header.stamp = self._stamp(0.0)
        m.header.frame_id = "odom"
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in self.scn.goal_world())
        m.pose.orientation.w = 1.0
        return m

    # -- the run ---------------------------------------------------------------------------

    def phases(self) -> list[tuple[str, float, dict[str, Any]]]:
        """(name, seconds, what to publish) of every phase, in order. ``goal`` defaults to on."""
        s = self.scn
        good_scan = lambda: self.scan_msg(s.scan_ranges(True))  # noqa: E731
        free_scan = lambda: self.scan_msg(s.scan_ranges(False))  # noqa: E731
        good_cloud = lambda: self.cloud_msg(s.cloud_xyz(True))  # noqa: E731
        free_cloud = lambda: self.cloud_msg(s.cloud_xyz(False))  # noqa: E731
        good = {"scan": good_scan, "cloud": good_cloud, "odom": self.odom_msg}
        nan_scan = lambda: self.scan_msg(np.full(s.n_beams, np.nan))  # noqa: E731
        back = -CLOCK_JUMP_S
        big = s.big_cloud_xyz()
        return [
            ("waiting", 0.6, {"goal": False}),
            ("obstacle", 1.5, good),
            ("odom_stopped", 1.5, {"scan": good_scan, "cloud": good_cloud}),
            # 3 s back after the 1.5 s pause: a time jump backwards (> time_jump_tolerance_s
            # before the last odometry), then stale by its stamp.
            ("odom_old_stamps", 1.0, {"scan": good_scan, "cloud": good_cloud, "odom": lambda: self.odom_msg(-3.0)}),
            # Free inputs first with old-stamped odometry (still hovering), so that the first
            # command of "free" is computed from rest on free-space data only.
            ("free_prep", 0.4, {"scan": free_scan, "cloud": free_cloud, "odom": lambda: self.odom_msg(-3.0)}),
            ("free", 1.5, {"scan": free_scan, "cloud": free_cloud, "odom": self.odom_msg}),
            ("nan_scan", 0.8, {**good, "scan": lambda: self.scan_msg(np.full(s.n_beams, np.nan))}),
            ("recover1", 0.8, good),
            ("empty_scan", 0.8, {**good, "scan": lambda: self.scan_msg([], n_expected=s.n_beams)}),
            ("zero_increment", 0.8, {**good, "scan": lambda: self.scan_msg(s.scan_ranges(True),
                                                                          increment=s.zero_increment_rad)}),
            ("length_mismatch", 0.8, {**good, "scan": lambda: self.scan_msg(s.scan_ranges(True)[:s.short_ranges],
                                                                           n_expected=s.n_beams)}),
            ("nan_odom", 0.8, {**good, "odom": lambda: self.odom_msg(nan=True)}),
            ("empty_cloud", 0.8, {**good, "cloud": lambda: self.cloud_msg(np.zeros((0, 3)))}),
            ("recover2", 1.0, good),
            # Faults (issue 15): each gives the documented command and a throttled warning.
            ("sparse_scans", 1.0, {**good, "scan": every(4, good_scan)}),  # 3 of 4 scans dropped
            ("scan_dropout", 1.0, {**good, "scan": None}),
            ("bursty_scans", 1.0, {**good, "scan": every(5, lambda: [good_scan() for _ in range(5)])}),
            ("out_of_order", 1.0, {**good, "scan": lambda: [good_scan(), self.scan_msg(s.scan_ranges(True),
                                                                                        stamp_offset_s=-0.1)]}),
            ("future_stamps", 1.0, {**good, "scan": lambda: self.scan_msg(s.scan_ranges(True), stamp_offset_s=1.0)}),
            ("recover3", 0.8, good),
            ("clock_jump", 1.0, {"scan": lambda: self.scan_msg(s.scan_ranges(True), stamp_offset_s=back),
                                 "cloud": lambda: self.cloud_msg(s.cloud_xyz(True), stamp_offset_s=back),
                                 "odom": lambda: self.odom_msg(back)}),
            ("recover4", 1.0, good),
            ("nan_burst", 0.8, {**good, "scan": lambda: [nan_scan() for _ in range(3)]}),
            ("recover5", 0.8, good),
            ("big_cloud", 1.2, {**good, "cloud": lambda: self.cloud_msg(big)}),
        ]

    def wait_ready(self, wait: Callable[[], None], alive: Callable[[], bool], timeout_s: float = 40.0) -> bool:
        """Wait for the node's first diagnostic (it ticks from the start); sets ready_s."""
        deadline = time.monotonic() + timeout_s
        while not self.rec["diag"] and time.monotonic() < deadline and alive():
            wait()
        self.rec["ready_s"] = self.now_rel() if self.rec["diag"] else None
        return self.rec["ready_s"] is not None

    def run_phases(self, pubs: SimpleNamespace, wait: Callable[[], None], alive: Callable[[], bool]) -> None:
        """Every phase: its inputs every PUBLISH_PERIOD_S, ``wait()`` between (the ROS 2
        driver spins there), while recording. ``pubs``: scan, cloud, odom, goal publishers."""
        for name, seconds, sources in self.phases():
            self.phase = name
            self.rec["phases"].append([name, self.now_rel(), self._clock_s()])
            makers = self.makers(pubs, sources)
            end = time.monotonic() + seconds
            next_pub = 0.0
            while time.monotonic() < end:
                if time.monotonic() >= next_pub:
                    next_pub = time.monotonic() + PUBLISH_PERIOD_S
                    for pub, make in makers:
                        msgs = make() if make is not None else None
                        for msg in (msgs if isinstance(msgs, list) else [] if msgs is None else [msgs]):
                            pub.publish(msg)
                wait()
                if not alive():
                    self.rec["node_died_in"] = name
                    break
        self.rec["phases"].append(["end", self.now_rel(), self._clock_s()])  # closes the last phase

    def makers(self, pubs: SimpleNamespace, sources: dict[str, Any]) -> list[tuple[Any, Any]]:
        """(publisher, source) of a phase: scan, cloud, odometry and (default on) the goal."""
        return [(pubs.scan, sources.get("scan")), (pubs.cloud, sources.get("cloud")),
                (pubs.odom, sources.get("odom")), (pubs.goal, self.goal_msg if sources.get("goal", True) else None)]

    def stop_node(self, proc: subprocess.Popen, signal_number: int, timeout_s: float) -> None:
        """Record whether the node survived, stop it with ``signal_number``, record its exit."""
        self.rec["node_alive_at_end"] = proc.poll() is None
        proc.send_signal(signal_number)
        try:
            self.rec["node_exit"] = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            self.rec["node_exit"] = "killed"

    def start_slow_subscriber(self, python: str, middleware: str, out_dir: Path, env=None) -> subprocess.Popen:
        """tests/_ros_slow_subscriber.py as a child (in the driver's namespace / master)."""
        self._slow_out = Path(out_dir) / "slow.json"
        return subprocess.Popen([python, str(REPO / "tests" / "_ros_slow_subscriber.py"), middleware,
                                 str(self._slow_out)], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, env=env)

    def stop_slow_subscriber(self, proc: subprocess.Popen, signal_number: int) -> None:
        proc.send_signal(signal_number)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        path = getattr(self, "_slow_out", None)
        self.rec["slow_received"] = json.loads(path.read_text())["received"] if path and path.exists() else 0

    def record_bad_start(self, bad: subprocess.CompletedProcess) -> None:
        self.rec["bad_exit"] = bad.returncode
        self.rec["bad_output"] = bad.stdout + bad.stderr


# --- reading the record (pytest side) ---------------------------------------------------------


def _window(rec, name, settle_s):
    starts = [p[2] for p in rec["phases"]]
    i = [p[0] for p in rec["phases"]].index(name)
    return starts[i] + settle_s, (starts[i + 1] if i + 1 < len(starts) else float("inf"))


def cmds(rec, name, settle_s):
    """Commands *computed* (header stamp, node clock) in phase ``name`` at least
    ``settle_s`` after it began, (K, 3): delivery delays cannot move a command into the
    wrong phase."""
    lo, hi = _window(rec, name, settle_s)
    rows = [r[2:5] for r in rec["cmd"] if lo <= r[6] < hi]
    return np.array(rows).reshape(-1, 3)


def diags(rec, name, settle_s):
    """Diagnostics (level, message, values) stamped in phase ``name`` after ``settle_s``."""
    lo, hi = _window(rec, name, settle_s)
    return [d[2:5] for d in rec["diag"] if lo <= d[5] < hi]


def first_moving(rec, name):
    """(command (3,), its diagnostic's values, the tick's stamp) of the first non-zero
    command of a phase: the node computed it from rest (it hovered before). The
    diagnostic of the same tick has the same header stamp."""
    lo, hi = _window(rec, name, 0.0)
    row = next(r for r in rec["cmd"] if lo <= r[6] < hi and any(r[2:5]))
    values = next(d[4] for d in rec["diag"] if d[5] == row[6])
    return np.array(row[2:5]), values, row[6]


def ages(values) -> tuple[float, float]:
    """(latency_s, odom_age_s) a diagnostic reports (0.1 ms resolution)."""
    return float(values["latency_s"]), float(values["odom_age_s"])


def zero_commands(rec, name, settle_s, at_least):
    """At least ``at_least`` commands in the phase after ``settle_s``, all exactly zero."""
    c = cmds(rec, name, settle_s)
    assert len(c) >= at_least and np.all(c == 0.0), c


# --- the checks both middlewares make -------------------------------------------------------------


def node_started_and_survived(rec):
    assert rec["ready_s"] is not None, rec["node_log"]
    assert "node_died_in" not in rec, rec["node_log"]
    assert rec["node_alive_at_end"], rec["node_log"]
    assert rec["node_exit"] == 0, rec["node_log"]


def ticks_at_the_configured_rate(rec, scn):
    # Over the whole run: commands per second within 20 % of rate_hz (timer jitter on a
    # loaded 2-core machine; a wrong period would be off by a factor).
    t = np.array([r[6] for r in rec["cmd"]])  # header stamps: when the node ticked
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert abs(rate - scn.rate_hz) < 0.2 * scn.rate_hz, rate


def waiting_for_data_hovers(rec):
    zero_commands(rec, "waiting", 0.0, at_least=3)


def obstacle_ahead_slows_and_turns(rec, scn) -> np.ndarray:
    """Returns the moving commands of the phase, world frame (K, 3)."""
    c = cmds(rec, "obstacle", 0.0)
    moving = c[np.linalg.norm(c, axis=1) > 0]
    assert len(moving) >= 8, c
    first, values, _ = first_moving(rec, "obstacle")  # computed from rest (the node reset during the hover before)
    latency, odom_age = ages(values)
    assert 0.0 <= latency < 0.5 and 0.0 <= odom_age < 0.5, values  # loopback: a tick and a delivery at most
    ref_obstacle = scn.reference_command(True, latency, odom_age)
    ref_free = scn.reference_command(False, latency, odom_age)
    # Same deterministic solver on the same numbers (float32 ranges and cloud as sent, the
    # same measurement ages to 0.1 ms): the outputs differ only if the solves stop at
    # different iterates, each within tol / mu of the optimum (solver.tolerance 1e-2,
    # mu >= 2 lambda_min(Q_u) = 2): 2 x 5e-3 = 1e-2 m/s; 2e-2 leaves a factor 2 for the
    # penalty outer loop.
    np.testing.assert_allclose(first, ref_obstacle, atol=2e-2)
    body = rot_z(scn.yaw_rad).T @ first
    body_free = rot_z(scn.yaw_rad).T @ ref_free
    # Slows: the forward speed is well below both the current speed and what the same
    # controller commands with nothing in the way.
    assert body[0] < scn.v_body[0] - scn.slow_margin_mps and body[0] < body_free[0] - 0.2, (body, body_free)
    # Turns: a clear lateral component away from the cylinder, where free space gives none.
    assert scn.turn_sign * body[1] > 0.1 and abs(body_free[1]) < 1e-6, (body, body_free)
    # The command is world-aligned (MAVROS convention), in the odometry frame.
    assert {r[5] for r in rec["cmd"] if r[1] == "obstacle"} == {"odom"}
    return moving


def predicted_path_is_in_the_world_frame(rec, scn):
    from pcmpc.config import ModelConfig
    from pcmpc.model import propagate

    _, values, stamp = first_moving(rec, "obstacle")
    path = next(p for p in rec["path"] if p[5] == stamp)  # the path of that tick
    frame, first3, n = path[2], np.array(path[3]), path[4]
    assert frame == "odom" and n == 21  # N + 1 poses (horizon_steps 20)
    np.testing.assert_allclose(first3[0], scn.position, atol=1e-9)  # row 0 = the vehicle
    # p_1 = p_0 + T_s v_0, v_0 = R(yaw) v_body propagated over the odometry's age with the
    # held input (zero: the node had reset while hovering): along the heading, a bit slower.
    _, v0 = propagate(ModelConfig(), np.zeros(3), rot_z(scn.yaw_rad) @ scn.v_body, np.zeros(3), ages(values)[1])
    np.testing.assert_allclose(first3[1], scn.position + 0.1 * v0, atol=2e-5)  # 0.1 ms of age: 2e-5 m


def stale_odometry_gives_zero_velocity(rec, scn):
    # Odometry stops at the phase start: after stale_timeout_s plus settling, only zeros.
    zero_commands(rec, "odom_stopped", scn.stale_s + scn.settle_s, at_least=5)
    assert "hovering: no odometry" in rec["node_log"]  # the throttled warning


def free_space_goes_straight_to_the_goal(rec, scn):
    c = cmds(rec, "free", 0.0)
    moving = c[np.linalg.norm(c, axis=1) > 0]
    assert len(moving) >= 8
    # The out-of-band grid (outside the z band) must be ignored: the command equals the
    # free-space reference (tolerance as for the obstacle).
    first, values, _ = first_moving(rec, "free")
    np.testing.assert_allclose(first, scn.reference_command(False, *ages(values)), atol=2e-2)


def garbage_gives_zero_velocity_and_a_clear_log(rec, scn, phase, words):
    zero_commands(rec, phase, scn.settle_s, at_least=3)
    d = diags(rec, phase, scn.settle_s)
    assert d and all(x[0] == 2 for x in d)  # level ERROR
    for w in words:
        assert w in rec["node_log"], (w, rec["node_log"][-3000:])


def recovers_after_garbage(rec, scn, phase):
    c = cmds(rec, phase, scn.settle_s)
    assert len(c) >= 4 and np.all(np.linalg.norm(c, axis=1) > 0.05), c


def bad_parameter_refuses_to_start(rec):
    assert rec["bad_exit"] == 2, rec["bad_output"]
    assert "safety.distance_m" in rec["bad_output"] and "not starting" in rec["bad_output"]


def run_time(rec):
    assert rec["wall_s"] < 60.0, rec["wall_s"]


def diagnostics_say(rec, phase, settle_s, pattern, level=None):
    """Every diagnostic of the phase after ``settle_s`` matches the regex ``pattern`` (and
    has ``level``); there is at least one."""
    d = diags(rec, phase, settle_s)
    assert d and all((level is None or x[0] == level) and re.search(pattern, x[1]) for x in d), d[:2]


# --- faults (issue 15): the node keeps its rate, each fault its documented command and warning ---

FAULT_PHASES = ("sparse_scans", "scan_dropout", "bursty_scans", "out_of_order", "future_stamps", "recover3",
                "clock_jump", "recover4", "nan_burst", "recover5", "big_cloud")


def keeps_its_rate_in(rec, scn, phase):
    """Commands in the phase (by header stamp): at least 70 % of rate x duration, and no
    gap between two of them over 3 periods (a missed tick or two on a loaded machine;
    a blocked node misses many)."""
    lo, hi = _window(rec, phase, 0.0)
    t = np.array(sorted(r[6] for r in rec["cmd"] if lo <= r[6] < hi))
    assert len(t) >= 0.7 * (hi - lo) * scn.rate_hz, (phase, len(t), hi - lo)
    assert np.max(np.diff(t)) < 3.0 / scn.rate_hz, (phase, np.max(np.diff(t)))


def moving_commands(rec, scn, phase, at_least=4):
    c = cmds(rec, phase, scn.settle_s)
    assert len(c) >= at_least and np.all(np.linalg.norm(c, axis=1) > 0.05), (phase, c)


def log_has(rec, *words):
    for w in words:
        assert w in rec["node_log"], (w, rec["node_log"][-3000:])


def sparse_scans_keep_commanding(rec, scn):
    # 1 scan in 4 (every 0.2 s < stale_timeout_s): the newest is used, its age compensated.
    moving_commands(rec, scn, "sparse_scans")
    lat = [float(d[2]["latency_s"]) for d in diags(rec, "sparse_scans", scn.settle_s) if "latency_s" in d[2]]
    assert lat and max(lat) > 0.1, lat  # older scans than usual were used, and said so
    log_has(rec, "scan on '/scan': gap of")


def scan_dropout_hovers(rec, scn):
    zero_commands(rec, "scan_dropout", scn.stale_s + scn.settle_s, at_least=3)
    log_has(rec, "hovering: no scan for")


def bursts_keep_commanding(rec, scn):
    moving_commands(rec, scn, "bursty_scans")
    log_has(rec, "burst of 3 messages")


def bursts_are_absorbed_by_the_queue(rec, scn):
    """ROS 1: the scan subscriber's queue_size 1 keeps only the newest of a burst, so the
    node sees evenly spaced scans 0.25 s apart (and warns of the gaps), and commands."""
    moving_commands(rec, scn, "bursty_scans")
    lo, hi = _window(rec, "bursty_scans", scn.settle_s)
    lat = [float(d[4]["latency_s"]) for d in rec["diag"] if lo <= d[5] < hi and "latency_s" in d[4]]
    assert lat and max(lat) > 0.1, lat  # the newest scan of the last burst, up to 0.25 s old


def out_of_order_scans_are_dropped(rec, scn):
    moving_commands(rec, scn, "out_of_order")
    d = diags(rec, "out_of_order", scn.settle_s)
    # The phase sends 5 old scans between good ones (1 s at 10 Hz, alternating). ROS 1's
    # queue_size 1 keeps only the newest of two that arrive within one callback (a loaded
    # machine delays the callback), so a dropped old scan may never reach the node: at
    # least 3 of the 5 counted still shows that old scans are refused (the counter only
    # grows on a refusal).
    assert d and int(d[-1][2]["out_of_order"]) >= 3, d[-1:]
    log_has(rec, "scan on '/scan' out of order: stamped 100 ms before the previous one; dropped")


def future_stamps_hover(rec, scn):
    zero_commands(rec, "future_stamps", scn.settle_s, at_least=3)
    diagnostics_say(rec, "future_stamps", scn.settle_s, r"scan header stamp is (0\.9|1\.0)\d s in the future", level=3)
    log_has(rec, "in the future (future_stamp_tolerance_s")


def clock_jump_resets_once_and_hovers(rec, scn):
    zero_commands(rec, "clock_jump", scn.settle_s, at_least=3)
    before = int(diags(rec, "recover3", 0.0)[-1][2]["time_jumps"])
    d = diags(rec, "clock_jump", scn.settle_s)
    assert d and all(int(x[2]["time_jumps"]) == before + 1 for x in d), d[:2]  # one jump, detected once
    # The stamps went back twice in the run: odometry 1.5 s back in odom_old_stamps, and
    # everything 30 s back here; one warning each.
    assert before == 1 and int(rec["diag"][-1][4]["time_jumps"]) == 2
    assert rec["node_log"].count("time jump backwards") == 2, rec["node_log"][-3000:]
    diagnostics_say(rec, "clock_jump", scn.settle_s, r"header stamp is 3\d\.\d\d s old", level=3)


def nan_burst_hovers_with_throttled_errors(rec, scn):
    garbage_gives_zero_velocity_and_a_clear_log(rec, scn, "nan_burst", ["scan on '/scan' refused", "NaN"])
    # 5 phases refuse scans (4 x 0.8 s of one bad scan per period, 0.8 s of three): 112
    # refused scans. Throttled at log_throttle_s 0.2 s plus the first of each phase: <= 30.
    assert rec["node_log"].count("scan on '/scan' refused") <= 30


def big_cloud_is_used(rec, scn):
    # A 10^5-point message takes long to serialize and deliver on a loaded machine: the
    # first ticks after settle_s were seen still using the previous phase's cloud (the
    # node plans on the newest cloud it has). What the check is about: once the big cloud
    # has arrived it is used on every tick (not refused or dropped for its size), for at
    # least 3 ticks of the phase.
    moving_commands(rec, scn, "big_cloud")
    sizes = [int(x[2].get("cloud_points", 0)) for x in diags(rec, "big_cloud", scn.settle_s)]
    first = next((i for i, n in enumerate(sizes) if n >= BIG_CLOUD_POINTS), None)
    assert first is not None and len(sizes) - first >= 3, sizes
    assert all(n >= BIG_CLOUD_POINTS for n in sizes[first:]), sizes


def slow_subscriber_does_not_slow_the_node(rec, scn):
    # It got messages (it was connected) but far fewer than were sent: it fell behind,
    # while the rate checks above held for the same run.
    sent = len(rec["cmd"]) + len(rec["diag"])
    assert 2 <= rec["slow_received"] < 0.5 * sent, (rec["slow_received"], sent)


def markers_published_every_tick(rec, scn):
    # A MarkerArray per tick (at least 70 % of them reach the recorder on a loaded
    # machine); the scenario's post is in view on commanding ticks, so the perception
    # layer tracks it and some arrays carry its markers (cylinder + predicted path).
    assert len(rec["markers"]) >= 0.7 * len(rec["cmd"]), (len(rec["markers"]), len(rec["cmd"]))
    assert any(m[2] > 0 for m in rec["markers"]), rec["markers"][:5]


# --- filter mode (mode: filter): cmd_vel_in -> cmd_vel_out -----------------------------------------


@dataclass(frozen=True)
class FilterScenario:
    """The filter-mode run: the vehicle of ``base`` (pose, scanner; its odometry at
    ``base.v_body_mps``) with a post at ``post_c_m`` (radius ``post_r_m``, body frame),
    commanded ``cmd_free`` (passes in free space) and ``cmd_toward`` (bent by the post;
    (6,) twists). ``turn_sign``: the side the bend goes to (+1 left). ``stamped``:
    TwistStamped instead of Twist on both command topics; ``state_topic`` the node's
    filter_state_topic."""

    base: Scenario
    post_c_m: tuple[float, float]
    post_r_m: float
    cmd_free: tuple[float, ...]
    cmd_toward: tuple[float, ...]
    turn_sign: float
    stamped: bool
    cmd_timeout_s: float = 0.3
    state_topic: str = "/filter_state"  # ROS 2 spelling ("~/filter_state": the node's private one)
    #: further node parameters (name, YAML value text), e.g. a ground model's
    extra_params: tuple[tuple[str, str], ...] = ()

    def scan_ranges(self, post: bool) -> np.ndarray:
        b = self.base
        if not post:
            return np.full(b.n_beams, np.inf, dtype=np.float32)
        return circle_ranges(b.angle_min_rad + b.angle_inc_rad * np.arange(b.n_beams), self.post_c_m, self.post_r_m)

    def params_yaml(self) -> str:
        return f"""\
pcmpc_backup_controller:
  ros__parameters:
    mode: filter
    rate_hz: {self.base.rate_hz}
    stale_timeout_s: {self.base.stale_s}
    scan_topic: /scan
    odom_topic: /odom
    cmd_vel_in_topic: /cmd_vel_in
    cmd_vel_out_topic: /cmd_vel_out
    stamped_cmd_vel: {str(self.stamped).lower()}
    cmd_vel_timeout_s: {self.cmd_timeout_s}
    filter_state_topic: {self.state_topic}
    world_frame: odom
    log_throttle_s: 0.2
""" + "".join(f"    {name}: {value}\n" for name, value in self.extra_params)


class FilterDriver(Driver):
    """The driver of a filter-mode run: scan, odometry and the upstream command in,
    records cmd_vel_out (``out`` rows [driver time, phase, 6 twist values, frame_id,
    header stamp or None]), the filter state (``state`` rows [driver time, phase, the
    JSON object]) and the diagnostics. ``types`` also has Twist and TwistStamped."""

    def __init__(self, fs: FilterScenario, types: Any, stamp: Callable[[float], Any],
                 stamp_s: Callable[[Any], float], clock_s: Callable[[], float]):
        super().__init__(fs.base, types, stamp, stamp_s, clock_s)
        self.fs = fs
        self.rec.update({"out": [], "state": [], "cmd_sent": []})  # cmd_sent: driver times of the commands

    def on_out(self, m) -> None:
        t = m.twist if self.fs.stamped else m
        header = getattr(m, "header", None) if self.fs.stamped else None
        self.rec["out"].append([self.now_rel(), self.phase, t.linear.x, t.linear.y, t.linear.z, t.angular.x,
                                t.angular.y, t.angular.z, header.frame_id if header else "",
                                self._stamp_s(header.stamp) if header else None])

    def on_state(self, m) -> None:
        self.rec["state"].append([self.now_rel(), self.phase, json.loads(m.data)])

    def cmd_msg(self, twist, stamp_offset_s=0.0):
        self.rec["cmd_sent"].append(self.now_rel())
        if self.fs.stamped:
            m = self.types.TwistStamped()
            m.header.stamp = self._stamp(stamp_offset_s)
            m.header.frame_id = "base_link"
            body = m.twist
        else:
            m = body = self.types.Twist()
        body.linear.x, body.linear.y, body.linear.z = (float(x) for x in twist[:3])
        body.angular.x, body.angular.y, body.angular.z = (float(x) for x in twist[3:])
        return m

    def phases(self) -> list[tuple[str, float, dict[str, Any]]]:
        fs = self.fs
        free = lambda: self.scan_msg(fs.scan_ranges(False))  # noqa: E731
        post = lambda: self.scan_msg(fs.scan_ranges(True))  # noqa: E731
        out = [
            ("f_waiting", 0.8, {"scan": free, "odom": self.odom_msg}),
            ("f_free", 1.5, {"scan": free, "odom": self.odom_msg, "cmd": lambda: self.cmd_msg(fs.cmd_free)}),
            ("f_post", 1.5, {"scan": post, "odom": self.odom_msg, "cmd": lambda: self.cmd_msg(fs.cmd_toward)}),
            # Long enough for the stop to come late on a loaded machine and still be
            # seen held (filter_stops_on_a_stale_command).
            ("f_cmd_stopped", 1.8, {"scan": post, "odom": self.odom_msg}),
        ]
        if fs.stamped:  # commands received on time but stamped 2 timeouts ago
            out.append(("f_old_stamps", 1.0, {"scan": free, "odom": self.odom_msg,
                                              "cmd": lambda: self.cmd_msg(fs.cmd_free, -2 * fs.cmd_timeout_s)}))
        out.append(("f_recover", 1.0, {"scan": free, "odom": self.odom_msg, "cmd": lambda: self.cmd_msg(fs.cmd_free)}))
        return out

    def makers(self, pubs: SimpleNamespace, sources: dict[str, Any]) -> list[tuple[Any, Any]]:
        return [(pubs.scan, sources.get("scan")), (pubs.odom, sources.get("odom")), (pubs.cmd, sources.get("cmd"))]


def _rows_in(rec, key, name, settle_s):
    """Rows of ``rec[key]`` received (driver time) in phase ``name`` after ``settle_s``."""
    starts = {p[0]: p[1] for p in rec["phases"]}
    order = [p[0] for p in rec["phases"]]
    lo = starts[name] + settle_s
    hi = starts[order[order.index(name) + 1]]
    return [r for r in rec[key] if lo <= r[0] < hi]


def filter_outputs(rec, name, settle_s):
    """(twists (K, 6), states [dict]) of a phase after ``settle_s``."""
    out = np.array([r[2:8] for r in _rows_in(rec, "out", name, settle_s)]).reshape(-1, 6)
    return out, [r[2] for r in _rows_in(rec, "state", name, settle_s)]


def filter_keeps_its_rate(rec, fs):
    # Outputs per second over the run (by receipt: a Twist has no stamp), every phase
    # included (waiting and stopped ones too): within 20 % of rate_hz, and no silence of
    # 5 periods (a loaded 2-core machine delays a tick or two; a node that stops
    # publishing while stopped would leave seconds).
    t = np.array([r[0] for r in rec["out"]])
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert abs(rate - fs.base.rate_hz) < 0.2 * fs.base.rate_hz, rate
    assert np.max(np.diff(t)) < 5.0 / fs.base.rate_hz, np.max(np.diff(t))


def filter_waits_with_zero(rec, fs):
    out, states = filter_outputs(rec, "f_waiting", fs.base.settle_s)
    assert len(out) >= 3 and not np.any(out), out
    assert states and all(s["state"] == "stopped" and "no command yet" in s["reason"] for s in states), states[:2]


def filter_passes_a_safe_command(rec, fs):
    out, states = filter_outputs(rec, "f_free", fs.base.settle_s)
    assert len(out) >= 8 and np.all(out == np.array(fs.cmd_free)), out  # bit for bit through both encodings
    assert states and all(s["state"] == "pass" and s["reason"] == "" for s in states), states[:2]


def filter_bends_at_the_post(rec, fs):
    out, states = filter_outputs(rec, "f_post", fs.base.settle_s)
    cmd = np.array(fs.cmd_toward)
    assert len(out) >= 8, out
    assert all(s["state"] == "bent" and "safety distance" in s["reason"] for s in states), states[:3]
    assert np.all(out[:, 0] < cmd[0] - 0.2) and np.all(fs.turn_sign * out[:, 1] > 0.3), out  # slower, steered away
    assert np.all(np.hypot(out[:, 0], out[:, 1]) <= np.hypot(cmd[0], cmd[1]) + 1e-9), out  # never faster
    assert np.all(out[:, 5] == cmd[5]), out  # the rate the holonomic model does not predict passes
    assert "filter bent the command" in rec["node_log"]


def filter_stops_on_a_stale_command(rec, fs):
    # The driver's last command went out just before this phase (cmd_sent); the node holds
    # it for cmd_timeout_s after receiving it, then stops. The stop is polled for, not
    # sampled at a fixed time: on a loaded machine the last command's delivery and the
    # node's ticks come late by a few periods (a fixed window at cmd_timeout_s + settle_s
    # failed 2 of 4 runs). What must hold: never before the timeout (the command was
    # received after it was sent), within the timeout + the settling + a lag of at most 5
    # periods, then zero outputs and "stopped" states to the end of the phase (>= 4), and
    # before it the held command, still bent by the post.
    period = 1.0 / fs.base.rate_hz
    start = {p[0]: p[1] for p in rec["phases"]}["f_cmd_stopped"]
    last_sent = max(t for t in rec["cmd_sent"] if t < start)
    states = _rows_in(rec, "state", "f_cmd_stopped", 0.0)
    stops = [i for i, r in enumerate(states) if r[2]["state"] == "stopped" and "cmd_vel_timeout_s" in r[2]["reason"]]
    assert stops, [r[2] for r in states[-3:]]
    t_stop = states[stops[0]][0]
    assert t_stop >= last_sent + fs.cmd_timeout_s - 1e-3, (t_stop, last_sent)
    assert t_stop <= last_sent + fs.cmd_timeout_s + fs.base.settle_s + 5 * period, (t_stop - last_sent, states[:3])
    after = [r[2] for r in states[stops[0]:]]
    assert len(after) >= 4 and all(s["state"] == "stopped" and "cmd_vel_timeout_s" in s["reason"] for s in after), after
    assert all(r[2]["state"] == "bent" for r in states[:stops[0]]), [r[2] for r in states[:stops[0]]]
    # The outputs from that tick on (the state and the twist of a tick go out together; half
    # a period absorbs their delivery order).
    out = np.array([r[2:8] for r in _rows_in(rec, "out", "f_cmd_stopped", 0.0) if r[0] >= t_stop + 0.5 * period])
    assert len(out) >= 4 and not np.any(out), out
    # Once per episode, not per tick. A stamped command can be found stale by its header
    # stamp first (the stamp is older than the receipt by the delivery lag, so on a loaded
    # machine its age passes the timeout a tick earlier) and then by its receipt: one line
    # for each reason at most.
    log = rec["node_log"]
    by_receipt = log.count("stopping: no command for")
    by_stamp = log.count("stopping: command header stamp is") if fs.stamped else 0
    assert by_receipt <= 1 and by_stamp <= 1 and by_receipt + by_stamp >= 1, log[-2000:]


def filter_stops_on_old_stamps(rec, fs):
    out, states = filter_outputs(rec, "f_old_stamps", fs.base.settle_s)
    assert len(out) >= 4 and not np.any(out), out
    # 2 timeouts = 0.6 s old when sent, plus delivery and the tick's delay
    assert states and all(s["state"] == "stopped" and re.search(r"header stamp is 0\.[6-9]\d s old", s["reason"])
                          for s in states), states[:2]


def filter_recovers(rec, fs):
    out, states = filter_outputs(rec, "f_recover", fs.base.settle_s)
    assert len(out) >= 4 and np.all(out == np.array(fs.cmd_free)), out
    assert all(s["state"] == "pass" for s in states)


def filter_output_frames(rec, fs):
    frames = {r[8] for r in rec["out"]}
    assert frames == ({"base_link"} if fs.stamped else {""}), frames
    if fs.stamped:
        stamps = np.array([r[9] for r in rec["out"]])
        assert np.all(np.diff(stamps) > 0), "TwistStamped outputs must be stamped in tick order"


def filter_steers_a_diff_drive_base(rec, fs):
    """A diff-drive model (``fs.extra_params``): the safe command passes bit for bit, the one
    toward the post is bent as a diff-drive base can take it: never faster, turned away
    from the post (yaw rate of sign ``turn_sign``), no lateral or other component added."""
    filter_passes_a_safe_command(rec, fs)
    out, states = filter_outputs(rec, "f_post", fs.base.settle_s)
    cmd = np.array(fs.cmd_toward)
    assert len(out) >= 8, out
    assert all(s["state"] == "bent" and "safety distance" in s["reason"] for s in states), states[:3]
    assert np.all((out[:, 0] > 0.0) & (out[:, 0] <= cmd[0])), out  # never faster; not stopped
    assert np.all(fs.turn_sign * (out[:, 5] - cmd[5]) > 0.05), out  # turned away from the post
    assert np.all(out[:, 1:5] == cmd[1:5]), out  # what the model does not predict passes as commanded


#: the filter-mode checks both middlewares' tests run on each variant (Twist, TwistStamped)
FILTER_CHECKS = (filter_keeps_its_rate, filter_waits_with_zero, filter_passes_a_safe_command, filter_bends_at_the_post,
                 filter_stops_on_a_stale_command, filter_recovers, filter_output_frames)
