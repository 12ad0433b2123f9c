"""The ROS 1 node with the real middleware (Debian's rospy / rosmaster, Noetic era).

Isolation: the test starts its own ``rosmaster --core -p PORT`` on a free port with
ROS_MASTER_URI=http://127.0.0.1:PORT and ROS_IP=127.0.0.1 (rosgraph then binds the
master's and every node's XML-RPC and TCPROS servers to the loopback address only),
ROS_HOME / ROS_LOG_DIR in the test's temporary folder, and stops it with SIGTERM at the
end. The node and the driver (this file run as a script) use the interpreter
``.venv/ros1/bin/python``: a venv of /usr/bin/python3 made with --system-site-packages by
.ci/install-ros.sh, so it sees Debian's rospy and has pcmpc with numpy / numba, and none
of the ROS 2 wheels of .venv (whose sensor_msgs, std_msgs ... would shadow ROS 1's).

One node run covers: waiting for data, an obstacle ahead with the goal behind it,
odometry that stops, old stamps, free space, garbage and recovery; then a start with a
bad parameter.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ROS1_PYTHON = Path(os.environ.get("PCMPC_ROS1_PYTHON", REPO / ".venv" / "ros1" / "bin" / "python"))

RATE_HZ = 10.0
STALE_S = 0.5
YAW = -math.pi / 6  # facing 30 degrees right of world +x
POSITION = np.array([-1.0, 3.0, 0.0])
V_BODY = np.array([0.8, 0.0, 0.0])
GOAL_BODY = np.array([6.0, 0.0, 0.0])
N_BEAMS = 540  # a 270-degree scanner, 0.5 degree steps
ANGLE_MIN = -0.75 * math.pi
ANGLE_INC = 1.5 * math.pi / (N_BEAMS - 1)
OBSTACLE_C = np.array([1.6, -0.1])  # slightly right of the heading: expect a left turn
OBSTACLE_R = 0.35
POST = np.array([2.4, 0.7])


def rot_z(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def goal_world():
    return POSITION + rot_z(YAW) @ GOAL_BODY


def scan_ranges(obstacle: bool) -> np.ndarray:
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
    gx, gy = np.meshgrid(np.linspace(0.3, 2.0, 8), np.linspace(-1.0, 1.0, 9))
    parts = [np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.5)]),  # a ceiling: out of band
             np.full((4, 3), np.nan)]
    if obstacle:
        a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        parts.append(np.column_stack([POST[0] + 0.1 * np.cos(a), POST[1] + 0.1 * np.sin(a), np.full(12, 0.1)]))
    return np.concatenate(parts).astype(np.float32)


def reference_command(obstacle: bool) -> np.ndarray:
    from pcmpc import BackupController, LaserScan

    scan = LaserScan(ranges_m=scan_ranges(obstacle).astype(float), angle_min_rad=ANGLE_MIN,
                     angle_increment_rad=ANGLE_INC, range_min_m=0.1, range_max_m=10.0)
    c = cloud_xyz(obstacle).astype(float)
    c = c[np.isfinite(c).all(axis=1) & (np.abs(c[:, 2]) <= 0.3)][:, :2]
    cmd = BackupController().step(rot_z(YAW) @ V_BODY, goal_world(), np.concatenate([scan.to_points(), c]),
                                  position_m=POSITION, yaw_rad=YAW)
    return np.asarray(cmd.velocity_mps)


def _driver(out_path: str, log_dir: str) -> int:  # pragma: no cover - subprocess
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from sensor_msgs.msg import LaserScan, PointCloud2, PointField

    env = dict(os.environ)
    node_log = open(Path(log_dir) / "node.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "pcmpc.ros.ros1_node", "_params_file:=" + str(Path(log_dir) / "params.yaml"),
                             "_safety/distance_m:=0.7"], stdout=node_log, stderr=subprocess.STDOUT, cwd=REPO, env=env)
    rospy.init_node("pcmpc_test_driver", disable_signals=True)
    t0 = time.monotonic()
    rec = {"cmd": [], "diag": [], "path": [], "phases": []}
    phase = {"name": "start"}

    def now_rel():
        return time.monotonic() - t0

    def on_cmd(m):
        rec["cmd"].append([now_rel(), phase["name"], m.twist.linear.x, m.twist.linear.y, m.twist.linear.z,
                           m.header.frame_id, m.header.stamp.to_sec()])

    def on_diag(m):
        for s in m.status:
            rec["diag"].append([now_rel(), phase["name"], int(s.level), s.message, {kv.key: kv.value for kv in s.values}, m.header.stamp.to_sec()])

    def on_path(m):
        rec["path"].append([now_rel(), phase["name"], m.header.frame_id,
                            [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in m.poses[:3]],
                            len(m.poses)])

    rospy.Subscriber("/cmd_vel", TwistStamped, on_cmd, queue_size=50)
    rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=50)
    rospy.Subscriber("/predicted_path", PathMsg, on_path, queue_size=50)
    pub_scan = rospy.Publisher("/scan", LaserScan, queue_size=5)
    pub_cloud = rospy.Publisher("/points", PointCloud2, queue_size=5)
    pub_odom = rospy.Publisher("/odom", Odometry, queue_size=5)
    pub_goal = rospy.Publisher("/goal", PoseStamped, queue_size=5)

    def stamp(offset_s=0.0):
        return rospy.Time.from_sec(rospy.get_time() + offset_s)

    def scan_msg(ranges, increment=ANGLE_INC, n_expected=None):
        m = LaserScan()
        m.header.stamp = stamp()
        m.header.frame_id = "laser"
        n = len(ranges) if n_expected is None else n_expected
        m.angle_min, m.angle_increment = ANGLE_MIN, increment
        m.angle_max = ANGLE_MIN + (n - 1) * ANGLE_INC
        m.range_min, m.range_max = 0.1, 10.0
        m.ranges = [float(x) for x in ranges]
        return m

    def cloud_msg(xyz):
        m = PointCloud2()
        m.header.stamp = stamp()
        m.header.frame_id = "laser"
        m.height, m.width = 1, len(xyz)
        m.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate("xyz")]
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
        phase["name"] = name
        rec["phases"].append([name, now_rel(), rospy.get_time()])
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if scan is not None:
                pub_scan.publish(scan())
            if cloud is not None:
                pub_cloud.publish(cloud())
            if odom is not None:
                pub_odom.publish(odom())
            if goal:
                pub_goal.publish(goal_msg())
            time.sleep(0.05)
            if proc.poll() is not None:
                rec["node_died_in"] = name
                return

    deadline = time.monotonic() + 40.0
    while not rec["diag"] and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    rec["ready_s"] = now_rel() if rec["diag"] else None
    # Give the driver's publishers time to connect (TCPROS handshakes after registration).
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and min(p.get_num_connections() for p in (pub_scan, pub_cloud, pub_odom, pub_goal)) == 0:
        time.sleep(0.05)
    good_scan = lambda: scan_msg(scan_ranges(True))  # noqa: E731
    free_scan = lambda: scan_msg(scan_ranges(False))  # noqa: E731
    good_cloud = lambda: cloud_msg(cloud_xyz(True))  # noqa: E731
    free_cloud = lambda: cloud_msg(cloud_xyz(False))  # noqa: E731
    if rec["ready_s"] is not None:
        run("waiting", 0.6, goal=False)
        run("obstacle", 1.5, scan=good_scan, cloud=good_cloud, odom=odom_msg)
        run("odom_stopped", 1.5, scan=good_scan, cloud=good_cloud, odom=None)
        run("odom_old_stamps", 1.0, scan=good_scan, cloud=good_cloud, odom=lambda: odom_msg(-2.0))
        run("free_prep", 0.4, scan=free_scan, cloud=free_cloud, odom=lambda: odom_msg(-2.0))
        run("free", 1.5, scan=free_scan, cloud=free_cloud, odom=odom_msg)
        run("nan_scan", 0.8, scan=lambda: scan_msg(np.full(N_BEAMS, np.nan)), cloud=good_cloud, odom=odom_msg)
        run("recover1", 0.8, scan=good_scan, cloud=good_cloud, odom=odom_msg)
        run("empty_scan", 0.8, scan=lambda: scan_msg([], n_expected=N_BEAMS), cloud=good_cloud, odom=odom_msg)
        run("zero_increment", 0.8, scan=lambda: scan_msg(scan_ranges(True), increment=-ANGLE_INC),
            cloud=good_cloud, odom=odom_msg)
        run("length_mismatch", 0.8, scan=lambda: scan_msg(scan_ranges(True)[:500], n_expected=N_BEAMS),
            cloud=good_cloud, odom=odom_msg)
        run("nan_odom", 0.8, scan=good_scan, cloud=good_cloud, odom=lambda: odom_msg(nan=True))
        run("empty_cloud", 0.8, scan=good_scan, cloud=lambda: cloud_msg(np.zeros((0, 3))), odom=odom_msg)
        run("recover2", 1.0, scan=good_scan, cloud=good_cloud, odom=odom_msg)
    rec["node_alive_at_end"] = proc.poll() is None
    proc.send_signal(signal.SIGINT)
    try:
        rec["node_exit"] = proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        rec["node_exit"] = "killed"
    node_log.close()
    bad = subprocess.run([sys.executable, "-m", "pcmpc.ros.ros1_node", "__name:=pcmpc_bad", "_safety/distance_m:=-0.5"],
                         capture_output=True, text=True, timeout=60, cwd=REPO, env=env)
    rec["bad_exit"] = bad.returncode
    rec["bad_output"] = bad.stdout + bad.stderr
    rec["node_log"] = (Path(log_dir) / "node.log").read_text()
    Path(out_path).write_text(json.dumps(rec))
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":  # the driver, under the ROS 1 interpreter (which has no pytest)
    if len(sys.argv) == 4 and sys.argv[1] == "--driver":
        sys.exit(_driver(*sys.argv[2:]))
    sys.exit("usage: test_ros1.py --driver OUT.json LOG_DIR")


# --- pytest side ---------------------------------------------------------------------------

import pytest  # noqa: E402  (after the driver: the ROS 1 interpreter has no pytest)


def _skip_reason() -> str | None:
    if shutil.which("rosmaster") is None:
        return "rosmaster not found: run .ci/install-ros.sh (Debian python3-rosmaster)"
    if not ROS1_PYTHON.exists():
        return f"{ROS1_PYTHON} missing: run .ci/install-ros.sh (ROS 1 venv with --system-site-packages)"
    probe = subprocess.run([str(ROS1_PYTHON), "-c", "import rospy, sensor_msgs.msg, nav_msgs.msg, pcmpc.ros.common"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        return f"{ROS1_PYTHON} cannot import rospy + pcmpc: {probe.stderr.strip().splitlines()[-1:]}"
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
      distance_m: 2.0   # overridden by the private parameter _safety/distance_m:=0.7
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def master(tmp_path_factory):
    """A private rosmaster on 127.0.0.1:PORT; yields the environment to talk to it."""
    tmp = tmp_path_factory.mktemp("ros1_master")
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    env.update({"ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
                "ROS_HOME": str(tmp / "ros_home"), "ROS_LOG_DIR": str(tmp / "ros_log"), "PYTHONUNBUFFERED": "1"})
    env.pop("PYTHONPATH", None)
    proc = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        else:
            pytest.fail("rosmaster did not open its port within 20 s")
        listen = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout if shutil.which("ss") else ""
        env["_LISTEN"] = "\n".join(ln for ln in listen.splitlines() if f":{port} " in ln)
        yield env
    finally:
        proc.send_signal(signal.SIGTERM)  # the test's master only
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def run(master, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ros1")
    (tmp / "params.yaml").write_text(PARAMS.format(rate=RATE_HZ, stale=STALE_S))
    env = {k: v for k, v in master.items() if k != "_LISTEN"}
    out = tmp / "out.json"
    t0 = time.monotonic()
    proc = subprocess.run([str(ROS1_PYTHON), str(Path(__file__).resolve()), "--driver", str(out), str(tmp)],
                          env=env, capture_output=True, text=True, timeout=150, cwd=REPO)
    assert proc.returncode == 0 and out.exists(), f"driver failed:\n{proc.stdout}\n{proc.stderr}"
    rec = json.loads(out.read_text())
    rec["wall_s"] = time.monotonic() - t0
    rec["master_listen"] = [ln for ln in master["_LISTEN"].splitlines() if ln]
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


# A new input is used at the next tick (<= 1 period); TCPROS on loopback adds well under
# a period: two periods of settling.
SETTLE_S = 2.0 / RATE_HZ


def test_node_started_and_survived(run):
    assert run["ready_s"] is not None, run["node_log"]
    assert "node_died_in" not in run, run["node_log"]
    assert run["node_alive_at_end"] and run["node_exit"] == 0, run["node_log"]


@pytest.mark.skipif(shutil.which("ss") is None, reason="ss (iproute2) not installed")
def test_master_listens_on_loopback_only(run):
    assert run["master_listen"], "ss shows no listening socket on the master's port"
    for line in run["master_listen"]:
        assert "127.0.0.1:" in line, line


def test_ticks_at_the_configured_rate(run):
    t = np.array([r[6] for r in run["cmd"]])  # header stamps: when the node ticked
    rate = (len(t) - 1) / (t[-1] - t[0])
    assert abs(rate - RATE_HZ) < 0.2 * RATE_HZ, rate  # 20 %: timer jitter, not a wrong period


def test_waiting_for_data_hovers(run):
    cmds = _cmds(run, "waiting", 0.0)
    assert len(cmds) >= 3 and np.all(cmds == 0.0)


def test_obstacle_ahead_slows_and_turns(run):
    cmds = _cmds(run, "obstacle", 0.0)
    moving = cmds[np.linalg.norm(cmds, axis=1) > 0]
    assert len(moving) >= 8, cmds
    ref, ref_free = reference_command(True), reference_command(False)
    # Same solver, same numbers: apart only by where the iterations stop, each within
    # tol / mu = 1e-2 / 2 of the optimum (see test_ros2.py): 2e-2 m/s.
    np.testing.assert_allclose(moving[0], ref, atol=2e-2)
    body, body_free = rot_z(YAW).T @ moving[0], rot_z(YAW).T @ ref_free
    assert body[0] < V_BODY[0] - 0.3 and body[0] < body_free[0] - 0.2, (body, body_free)
    assert body[1] > 0.1 and abs(body_free[1]) < 1e-6, (body, body_free)  # left, away from the cylinder
    assert {r[5] for r in run["cmd"] if r[1] == "obstacle"} == {"odom"}


def test_predicted_path_is_in_the_world_frame(run):
    paths = [p for p in run["path"] if p[1] == "obstacle" and p[4] > 0]
    assert paths
    frame, first3, n = paths[-1][2], np.array(paths[-1][3]), paths[-1][4]
    assert frame == "odom" and n == 21
    np.testing.assert_allclose(first3[0], POSITION, atol=1e-9)
    np.testing.assert_allclose(first3[1], POSITION + 0.1 * rot_z(YAW) @ V_BODY, atol=1e-9)


def test_private_parameter_overrides_the_file(run):
    # The file says d_s = 2.0, the private parameter 0.7: the log reports 0.7.
    assert "d_s 0.7 m" in run["node_log"], run["node_log"][:2000]


def test_stale_odometry_gives_zero_velocity(run):
    cmds = _cmds(run, "odom_stopped", STALE_S + SETTLE_S)
    assert len(cmds) >= 5 and np.all(cmds == 0.0), cmds
    assert "hovering: no odometry" in run["node_log"]


def test_old_header_stamps_give_zero_velocity(run):
    cmds = _cmds(run, "odom_old_stamps", SETTLE_S)
    assert len(cmds) >= 5 and np.all(cmds == 0.0), cmds
    assert "odometry header stamp is 2.0" in run["node_log"]


def test_free_space_goes_straight_to_the_goal(run):
    cmds = _cmds(run, "free", 0.0)
    moving = cmds[np.linalg.norm(cmds, axis=1) > 0]
    assert len(moving) >= 8
    np.testing.assert_allclose(moving[0], reference_command(False), atol=2e-2)


@pytest.mark.parametrize("phase, words", [
    ("nan_scan", ["scan on '/scan' refused", "NaN"]),
    ("empty_scan", ["scan has no beams"]),
    ("zero_increment", ["angle_increment must be > 0"]),
    ("length_mismatch", ["has 500 ranges"]),
    ("nan_odom", ["odometry on '/odom' refused", "twist.linear has NaN"]),
    ("empty_cloud", ["point cloud on '/points' refused", "no points"]),
])
def test_garbage_gives_zero_velocity_and_a_clear_log(run, phase, words):
    cmds = _cmds(run, phase, SETTLE_S)
    assert len(cmds) >= 3 and np.all(cmds == 0.0), cmds
    diags = _diags(run, phase, SETTLE_S)
    assert diags and all(d[0] == 2 for d in diags)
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


def test_example_roslaunch_file_starts_the_node(master, run, tmp_path):
    """examples/ros/ros1: the package wrapper + launch file bring the node up, with the
    shared parameter file and the MAVROS remapping (after the scenario run: one node name)."""
    import xmlrpc.client

    env = {k: v for k, v in master.items() if k != "_LISTEN"}
    env["ROS_PACKAGE_PATH"] = str(REPO / "examples" / "ros" / "ros1")
    env["PATH"] = f"{ROS1_PYTHON.parent}{os.pathsep}{env.get('PATH', '')}"  # its python3 sees rospy + pcmpc
    # (no --wait: the master is up, and Debian's roslaunch 1.15.15 hangs with --wait when it is)
    launch = subprocess.Popen(["roslaunch", "pcmpc_ros1", "pcmpc.launch"], env=env, cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    api = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"])
    publishers: list = []
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and launch.poll() is None:
            _, _, state = api.getSystemState("/pytest")
            publishers = dict((t, n) for t, n in state[0]).get("/mavros/setpoint_velocity/cmd_vel", [])
            if "/pcmpc_backup_controller" in publishers:
                break
            time.sleep(0.2)
        _, _, d_s = api.getParam("/pytest", "/pcmpc_backup_controller/safety/distance_m")
        _, _, params_file = api.getParam("/pytest", "/pcmpc_backup_controller/params_file")
    finally:
        os.killpg(launch.pid, signal.SIGINT)  # roslaunch's own process group only
        try:
            output = launch.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            os.killpg(launch.pid, signal.SIGKILL)
            output = launch.communicate()[0]
    assert "/pcmpc_backup_controller" in publishers, output
    assert d_s == 0.7 and Path(params_file).resolve() == (REPO / "examples" / "ros" / "pcmpc_ros2.yaml").resolve()
