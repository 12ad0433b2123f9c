"""The ROS 2 node with the real middleware (rclpy + Fast DDS wheels from PyPI).

Isolation: every ROS 2 process runs inside a private network namespace with only the
loopback interface (``unshare -n``), with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the
UDP-only Fast DDS transport (no shared memory, so nothing is shared through /dev/shm),
a random ROS_DOMAIN_ID and ROS_LOG_DIR in the test's temporary folder. pytest itself
never initialises rclpy: it starts ``unshare -n bash -c 'ip link set lo up; exec python
tests/test_ros2.py --driver ...'``, and that driver (this file, run as a script) starts
the node as a child process in the same namespace, publishes the inputs, records what
the node publishes and writes it to JSON, which the tests below check.

One node run covers every scenario (a node start costs a few seconds): waiting for
data, an obstacle ahead with the goal behind it, odometry that stops, odometry with old
stamps, free space, garbage (NaN scan, empty scan, angle_increment <= 0, ranges of the
wrong length, NaN odometry, empty cloud) and recovery; then a start with a bad parameter.
"""

from __future__ import annotations

import importlib.util
import json
import re
import math
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

# --- the scenario (shared by the driver and the checks) ---------------------------------
RATE_HZ = 10.0
STALE_S = 0.5
YAW = math.pi / 2  # the vehicle faces world +y: body and world axes differ
POSITION = np.array([2.0, -1.0, 1.0])
V_BODY = np.array([1.0, 0.0, 0.0])  # 1 m/s forward, in the Odometry child frame
GOAL_BODY = np.array([5.0, 0.0, 0.0])  # 5 m straight ahead, behind the obstacle
N_BEAMS = 360
ANGLE_MIN = -math.pi
ANGLE_INC = 2 * math.pi / N_BEAMS
OBSTACLE_C = np.array([1.5, 0.15])  # body frame, a cylinder slightly left of the heading
OBSTACLE_R = 0.3
POST = np.array([2.6, -0.6])  # seen only by the point cloud (z inside the band)


def rot_z(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def goal_world():
    return POSITION + rot_z(YAW) @ GOAL_BODY


def scan_ranges(obstacle: bool) -> np.ndarray:
    """float32 ranges of a 360-beam scan: inf (no return) except the cylinder."""
    a = ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)
    r = np.full(N_BEAMS, np.inf)
    if obstacle:
        d = np.stack([np.cos(a), np.sin(a)], 1)
        b = d @ OBSTACLE_C
        disc = b * b - (OBSTACLE_C @ OBSTACLE_C - OBSTACLE_R**2)
        hit = (disc >= 0) & (b > 0)
        r[hit] = b[hit] - np.sqrt(disc[hit])
    return r.astype(np.float32)


def cloud_xyz(obstacle: bool) -> np.ndarray:
    """float32 (P, 3) cloud: a ground grid at z = -1 (outside the z band: must be ignored,
    it lies right in front), NaN points (no return), and with ``obstacle`` a post."""
    gx, gy = np.meshgrid(np.linspace(0.3, 2.0, 8), np.linspace(-1.0, 1.0, 9))
    ground = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, -1.0)])
    nan = np.full((5, 3), np.nan)
    parts = [ground, nan]
    if obstacle:
        a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        post = np.column_stack([POST[0] + 0.1 * np.cos(a), POST[1] + 0.1 * np.sin(a), np.zeros(16)])
        parts.append(post)
    return np.concatenate(parts).astype(np.float32)


def reference_command(obstacle: bool) -> np.ndarray:
    """What the core controller commands from rest state for the same inputs (world)."""
    from pcmpc import BackupController, LaserScan

    scan = LaserScan(ranges_m=scan_ranges(obstacle).astype(float), angle_min_rad=ANGLE_MIN,
                     angle_increment_rad=ANGLE_INC, range_min_m=0.1, range_max_m=10.0)
    c = cloud_xyz(obstacle).astype(float)
    c = c[np.isfinite(c).all(axis=1) & (np.abs(c[:, 2]) <= 0.3)][:, :2]
    points = np.concatenate([scan.to_points(), c])
    cmd = BackupController().step(rot_z(YAW) @ V_BODY, goal_world(), points, position_m=POSITION, yaw_rad=YAW)
    return np.asarray(cmd.velocity_mps)


# --- the driver (runs inside the namespace) ----------------------------------------------


def _driver(out_path: str, params_path: str, bad_params_path: str, log_dir: str) -> int:  # pragma: no cover - subprocess
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan, PointCloud2, PointField

    node_log = open(Path(log_dir) / "node.log", "w")
    proc = subprocess.Popen([PYTHON, "-m", "pcmpc.ros.ros2_node", "--ros-args", "--params-file", params_path],
                            stdout=node_log, stderr=subprocess.STDOUT, cwd=REPO)
    rclpy.init()
    drv = rclpy.create_node("pcmpc_test_driver")
    t0 = time.monotonic()
    rec = {"cmd": [], "diag": [], "path": [], "phases": []}
    phase = {"name": "start"}

    def now_rel():
        return time.monotonic() - t0

    def on_cmd(m):
        rec["cmd"].append([now_rel(), phase["name"], m.twist.linear.x, m.twist.linear.y, m.twist.linear.z,
                           m.header.frame_id, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec])

    def on_diag(m):
        for s in m.status:
            rec["diag"].append([now_rel(), phase["name"], s.level[0] if isinstance(s.level, bytes) else int(s.level),
                                s.message, {kv.key: kv.value for kv in s.values}, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec])

    def on_path(m):
        rec["path"].append([now_rel(), phase["name"], m.header.frame_id,
                            [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in m.poses[:3]],
                            len(m.poses)])

    drv.create_subscription(TwistStamped, "/cmd_vel", on_cmd, 50)
    drv.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    drv.create_subscription(PathMsg, "/predicted_path", on_path, 50)
    pub_scan = drv.create_publisher(LaserScan, "/scan", qos_profile_sensor_data)
    pub_cloud = drv.create_publisher(PointCloud2, "/points", qos_profile_sensor_data)
    pub_odom = drv.create_publisher(Odometry, "/odom", 10)
    pub_goal = drv.create_publisher(PoseStamped, "/goal", 10)

    def stamp(offset_s=0.0):
        t = drv.get_clock().now().nanoseconds + int(offset_s * 1e9)
        from builtin_interfaces.msg import Time
        return Time(sec=t // 10**9, nanosec=t % 10**9)

    def scan_msg(ranges, increment=ANGLE_INC, n_expected=None):
        m = LaserScan()
        m.header.stamp = stamp()
        m.header.frame_id = "laser"
        m.angle_min = ANGLE_MIN
        m.angle_increment = increment
        n = len(ranges) if n_expected is None else n_expected
        m.angle_max = ANGLE_MIN + (n - 1) * ANGLE_INC
        m.range_min, m.range_max = 0.1, 10.0
        m.ranges = [float(x) for x in ranges]
        return m

    def cloud_msg(xyz):
        m = PointCloud2()
        m.header.stamp = stamp()
        m.header.frame_id = "laser"
        m.height, m.width = 1, len(xyz)
        m.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                    for i, n in enumerate("xyz")]
        m.is_bigendian = False
        m.point_step, m.row_step = 12, 12 * len(xyz)
        m.data = np.ascontiguousarray(xyz, dtype="<f4").tobytes()
        m.is_dense = False
        return m

    def odom_msg(stamp_offset_s=0.0, nan=False):
        m = Odometry()
        m.header.stamp = stamp(stamp_offset_s)
        m.header.frame_id = "odom"
        m.child_frame_id = "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(x) for x in POSITION)
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(YAW / 2), math.cos(YAW / 2)
        m.twist.twist.linear.x = float("nan") if nan else float(V_BODY[0])
        return m

    def goal_msg():
        m = PoseStamped()
        m.header.stamp = stamp()
        m.header.frame_id = "odom"
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in goal_world())
        m.pose.orientation.w = 1.0
        return m

    def run(name, seconds, scan=None, cloud=None, odom=None, goal=True):
        """Publish the given factories at 20 Hz for ``seconds`` while recording."""
        phase["name"] = name
        rec["phases"].append([name, now_rel(), drv.get_clock().now().nanoseconds * 1e-9])
        end = time.monotonic() + seconds
        next_pub = 0.0
        while time.monotonic() < end:
            if time.monotonic() >= next_pub:
                next_pub = time.monotonic() + 0.05
                if scan is not None:
                    pub_scan.publish(scan())
                if cloud is not None:
                    pub_cloud.publish(cloud())
                if odom is not None:
                    pub_odom.publish(odom())
                if goal:
                    pub_goal.publish(goal_msg())
            rclpy.spin_once(drv, timeout_sec=0.01)
            if proc.poll() is not None:
                rec["node_died_in"] = name
                return

    # Wait for the node: its first diagnostic (it ticks from the start).
    deadline = time.monotonic() + 40.0
    while not rec["diag"] and time.monotonic() < deadline and proc.poll() is None:
        rclpy.spin_once(drv, timeout_sec=0.05)
    rec["ready_s"] = now_rel() if rec["diag"] else None
    good_scan = lambda: scan_msg(scan_ranges(True))  # noqa: E731
    free_scan = lambda: scan_msg(scan_ranges(False))  # noqa: E731
    good_cloud = lambda: cloud_msg(cloud_xyz(True))  # noqa: E731
    free_cloud = lambda: cloud_msg(cloud_xyz(False))  # noqa: E731
    if rec["ready_s"] is not None:
        run("waiting", 0.6, goal=False)
        run("obstacle", 1.5, scan=good_scan, cloud=good_cloud, odom=odom_msg)
        run("odom_stopped", 1.5, scan=good_scan, cloud=good_cloud, odom=None)
        run("odom_old_stamps", 1.0, scan=good_scan, cloud=good_cloud, odom=lambda: odom_msg(-2.0))
        # Free inputs first with old-stamped odometry (still hovering), so that the first
        # command of "free" is computed from rest on free-space data only.
        run("free_prep", 0.4, scan=free_scan, cloud=free_cloud, odom=lambda: odom_msg(-2.0))
        run("free", 1.5, scan=free_scan, cloud=free_cloud, odom=odom_msg)
        run("nan_scan", 0.8, scan=lambda: scan_msg(np.full(N_BEAMS, np.nan)), cloud=good_cloud, odom=odom_msg)
        run("recover1", 0.8, scan=good_scan, cloud=good_cloud, odom=odom_msg)
        run("empty_scan", 0.8, scan=lambda: scan_msg([], n_expected=N_BEAMS), cloud=good_cloud, odom=odom_msg)
        run("zero_increment", 0.8, scan=lambda: scan_msg(scan_ranges(True), increment=0.0), cloud=good_cloud,
            odom=odom_msg)
        run("length_mismatch", 0.8, scan=lambda: scan_msg(scan_ranges(True)[:300], n_expected=N_BEAMS),
            cloud=good_cloud, odom=odom_msg)
        run("nan_odom", 0.8, scan=good_scan, cloud=good_cloud, odom=lambda: odom_msg(nan=True))
        run("empty_cloud", 0.8, scan=good_scan, cloud=lambda: cloud_msg(np.zeros((0, 3))), odom=odom_msg)
        run("recover2", 1.0, scan=good_scan, cloud=good_cloud, odom=odom_msg)
    rec["node_alive_at_end"] = proc.poll() is None
    proc.send_signal(2)  # SIGINT: rclpy shuts down cleanly
    try:
        rec["node_exit"] = proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        rec["node_exit"] = "killed"
    drv.destroy_node()
    rclpy.shutdown()
    node_log.close()
    # A start with a bad parameter: must refuse (non-zero exit) and name it.
    bad = subprocess.run([PYTHON, "-m", "pcmpc.ros.ros2_node", "--ros-args", "--params-file", bad_params_path],
                         capture_output=True, text=True, timeout=60, cwd=REPO)
    rec["bad_exit"] = bad.returncode
    rec["bad_output"] = bad.stdout + bad.stderr
    rec["node_log"] = (Path(log_dir) / "node.log").read_text()
    Path(out_path).write_text(json.dumps(rec))
    if os.environ.get("PCMPC_KEEP_LOG"):
        print(rec["node_log"])
    return 0


# --- pytest side ---------------------------------------------------------------------------


def _skip_reason() -> str | None:
    if importlib.util.find_spec("rclpy") is None:
        return (f"rclpy is not installed in {sys.prefix}: run .ci/install-ros.sh "
                f"(pip install -e '.[ros2]')")
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare (util-linux) and ip (iproute2) are needed to isolate DDS in a network namespace"
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"cannot create a network namespace (unshare -n: {probe.stderr.strip()}); needs root / CAP_SYS_ADMIN"
    return None


_REASON = _skip_reason()
pytestmark = pytest.mark.skipif(_REASON is not None, reason=_REASON or "")

PARAMS = """\
pcmpc_backup_controller:
  ros__parameters:
    rate_hz: {rate}
    stale_timeout_s: {stale}
    scan_topic: /scan
    pointcloud_topic: /points
    odom_topic: /odom
    goal_topic: /goal
    cmd_topic: /cmd_vel
    path_topic: /predicted_path
    world_frame: odom
    log_throttle_s: 0.2
    safety:
      distance_m: 0.7
"""

BAD_PARAMS = """\
pcmpc_backup_controller:
  ros__parameters:
    safety.distance_m: -0.5
"""


def netns_env(tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "RMW_", "FASTDDS_", "FASTRTPS_"))}
    env.update({
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": str(random.randint(1, 100)),
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",  # no shared-memory transport
        "ROS_LOG_DIR": str(tmp_path / "ros_log"),
        "PYTHONUNBUFFERED": "1",
    })
    return env


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ros2")
    (tmp / "params.yaml").write_text(PARAMS.format(rate=RATE_HZ, stale=STALE_S))
    (tmp / "bad.yaml").write_text(BAD_PARAMS)
    out = tmp / "out.json"
    inner = (f"ip link set lo up && exec {PYTHON} {Path(__file__).resolve()} --driver {out} "
             f"{tmp / 'params.yaml'} {tmp / 'bad.yaml'} {tmp}")
    t0 = time.monotonic()
    proc = subprocess.run(["unshare", "-n", "bash", "-c", inner], env=netns_env(tmp), capture_output=True,
                          text=True, timeout=150, cwd=REPO)
    assert proc.returncode == 0 and out.exists(), f"driver failed:\n{proc.stdout}\n{proc.stderr}"
    rec = json.loads(out.read_text())
    rec["wall_s"] = time.monotonic() - t0
    return rec


def _phase_start(rec, name):
    """Driver time (s since its start) at which phase ``name`` began."""
    return {p[0]: p[1] for p in rec["phases"]}[name]


def _cmds(rec, name, settle_s):
    """Commands *computed* (header stamp, node clock) in phase ``name`` at least
    ``settle_s`` after it began, (K, 3): delivery delays cannot move a command into the
    wrong phase."""
    starts = [p[2] for p in rec["phases"]]
    i = [p[0] for p in rec["phases"]].index(name)
    lo = starts[i] + settle_s
    hi = starts[i + 1] if i + 1 < len(starts) else float("inf")
    rows = [r[2:5] for r in rec["cmd"] if lo <= r[6] < hi]
    return np.array(rows).reshape(-1, 3)


def _diags(rec, name, settle_s):
    """Diagnostics (level, message, values) stamped in phase ``name`` after ``settle_s``."""
    starts = [p[2] for p in rec["phases"]]
    i = [p[0] for p in rec["phases"]].index(name)
    lo, hi = starts[i] + settle_s, (starts[i + 1] if i + 1 < len(starts) else float("inf"))
    return [d[2:5] for d in rec["diag"] if lo <= d[5] < hi]


# A new input is used at the next tick (<= 1 period) and the command reaches the driver
# over loopback in well under a period: two periods of settling.
SETTLE_S = 2.0 / RATE_HZ


def test_node_started_and_survived(run):
    assert run["ready_s"] is not None, run["node_log"]
    assert "node_died_in" not in run, run["node_log"]
    assert run["node_alive_at_end"], run["node_log"]
    assert run["node_exit"] == 0, run["node_log"]


def test_ticks_at_the_configured_rate(run):
    # Over the whole run: commands per second within 20 % of rate_hz (timer jitter on a
    # loaded 2-core machine; a wrong period would be off by a factor).
    t = np.array([r[6] for r in run["cmd"]])  # header stamps: when the node ticked
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert abs(rate - RATE_HZ) < 0.2 * RATE_HZ, rate


def test_waiting_for_data_hovers(run):
    cmds = _cmds(run, "waiting", 0.0)
    assert len(cmds) >= 3 and np.all(cmds == 0.0)
    diags = _diags(run, "waiting", 0.0)
    assert diags and all("waiting for odometry" in d[1] for d in diags)


def test_obstacle_ahead_slows_and_turns(run):
    cmds = _cmds(run, "obstacle", 0.0)
    moving = cmds[np.linalg.norm(cmds, axis=1) > 0]
    assert len(moving) >= 8, cmds
    first = moving[0]  # computed from rest (the node reset during the hover before)
    ref_obstacle, ref_free = reference_command(True), reference_command(False)
    # Same deterministic solver on the same numbers (float32 ranges and cloud as sent):
    # the outputs differ only if the solves stop at different iterates, each within
    # tol / mu of the optimum (solver.tolerance 1e-2, mu >= 2 lambda_min(Q_u) = 2):
    # 2 x 5e-3 = 1e-2 m/s; 2e-2 leaves a factor 2 for the penalty outer loop.
    np.testing.assert_allclose(first, ref_obstacle, atol=2e-2)
    body = rot_z(YAW).T @ first
    body_free = rot_z(YAW).T @ ref_free
    # Slows: the forward speed is well below both the current 1 m/s and what the same
    # controller commands with nothing in the way (0.54 vs 0.16 m/s here).
    assert body[0] < V_BODY[0] - 0.5 and body[0] < body_free[0] - 0.2, (body, body_free)
    # Turns: a clear lateral component away from the cylinder (centre at +0.15 m), where
    # free space gives none.
    assert body[1] < -0.1 and abs(body_free[1]) < 1e-6, (body, body_free)
    # The command is world-aligned (MAVROS convention), in the odometry frame.
    frames = {r[5] for r in run["cmd"] if r[1] == "obstacle"}
    assert frames == {"odom"}
    # Every later command keeps turning away and stays inside the input box.
    later = np.array([rot_z(YAW).T @ c for c in moving])
    assert np.all(later[:, 1] < 0) and np.all(np.abs(later) <= 1.0 + 1e-9)


def test_predicted_path_is_in_the_world_frame(run):
    paths = [p for p in run["path"] if p[1] == "obstacle" and p[4] > 0]
    assert paths
    frame, first3, n = paths[-1][2], np.array(paths[-1][3]), paths[-1][4]
    assert frame == "odom" and n == 21  # N + 1 poses (horizon_steps 20)
    np.testing.assert_allclose(first3[0], POSITION, atol=1e-9)  # row 0 = the vehicle
    # p_1 = p_0 + T_s v_0 with v_0 = R(yaw) (1, 0, 0) = world +y: the path starts along +y.
    np.testing.assert_allclose(first3[1], POSITION + 0.1 * rot_z(YAW) @ V_BODY, atol=1e-9)


def test_stale_odometry_gives_zero_velocity(run):
    # Odometry stops at the phase start: after stale_timeout_s plus settling, only zeros.
    cmds = _cmds(run, "odom_stopped", STALE_S + SETTLE_S)
    assert len(cmds) >= 5 and np.all(cmds == 0.0), cmds
    diags = _diags(run, "odom_stopped", STALE_S + SETTLE_S)
    assert diags and all(d[0] == 3 and "no odometry for" in d[1] for d in diags)  # level STALE
    assert "hovering: no odometry" in run["node_log"]  # the throttled warning


def test_old_header_stamps_give_zero_velocity(run):
    cmds = _cmds(run, "odom_old_stamps", SETTLE_S)
    # 1 s phase at 10 Hz minus the settling time: >= 3 ticks even on a loaded machine.
    assert len(cmds) >= 3 and np.all(cmds == 0.0), cmds
    diags = _diags(run, "odom_old_stamps", SETTLE_S)
    # The stamps are 2 s old when published; the age seen at a tick adds the delivery and
    # tick delay (up to a few hundred ms under load), so match 2.xx, not 2.0x.
    assert diags and all(re.search(r"header stamp is 2\.\d\d s", d[1]) for d in diags), diags[:2]


def test_free_space_goes_straight_to_the_goal(run):
    cmds = _cmds(run, "free", 0.0)
    moving = cmds[np.linalg.norm(cmds, axis=1) > 0]
    assert len(moving) >= 8
    # The ground grid under the vehicle (z = -1, outside the z band) must be ignored:
    # the command equals the free-space reference (tolerance as above).
    np.testing.assert_allclose(moving[0], reference_command(False), atol=2e-2)


@pytest.mark.parametrize("phase, words", [
    ("nan_scan", ["scan on '/scan' refused", "NaN"]),
    ("empty_scan", ["scan has no beams"]),
    ("zero_increment", ["angle_increment must be > 0"]),
    ("length_mismatch", ["has 300 ranges"]),
    ("nan_odom", ["odometry on '/odom' refused", "twist.linear has NaN"]),
    ("empty_cloud", ["point cloud on '/points' refused", "no points"]),
])
def test_garbage_gives_zero_velocity_and_a_clear_log(run, phase, words):
    cmds = _cmds(run, phase, SETTLE_S)
    assert len(cmds) >= 3 and np.all(cmds == 0.0), cmds
    diags = _diags(run, phase, SETTLE_S)
    assert diags and all(d[0] == 2 for d in diags)  # level ERROR
    for w in words:
        assert w in run["node_log"], (w, run["node_log"][-3000:])


@pytest.mark.parametrize("phase", ["recover1", "recover2"])
def test_recovers_after_garbage(run, phase):
    cmds = _cmds(run, phase, SETTLE_S)
    assert len(cmds) >= 4 and np.all(np.linalg.norm(cmds, axis=1) > 0.05), cmds


def test_bad_parameter_refuses_to_start(run):
    assert run["bad_exit"] == 2, run["bad_output"]
    assert "safety.distance_m" in run["bad_output"] and "not starting" in run["bad_output"]


def test_run_time(run):
    assert run["wall_s"] < 60.0, run["wall_s"]


if __name__ == "__main__":  # the driver, inside the network namespace
    if len(sys.argv) == 6 and sys.argv[1] == "--driver":
        sys.exit(_driver(*sys.argv[2:]))
    sys.exit("usage: test_ros2.py --driver OUT.json PARAMS.yaml BAD_PARAMS.yaml LOG_DIR")
