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
The scenario's phases and the checks shared with ROS 1 are in tests/_ros_checks.py.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import _ros_checks as checks
from _ros_checks import rot_z

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

SCENARIO = checks.Scenario(
    rate_hz=10.0, stale_s=0.5,
    yaw_rad=math.pi / 2,  # the vehicle faces world +y: body and world axes differ
    position_m=(2.0, -1.0, 1.0),
    v_body_mps=(1.0, 0.0, 0.0),  # 1 m/s forward, in the Odometry child frame
    goal_body_m=(5.0, 0.0, 0.0),  # 5 m straight ahead, behind the obstacle
    n_beams=360, angle_min_rad=-math.pi, angle_inc_rad=2 * math.pi / 360,
    obstacle_c_m=(1.5, 0.15), obstacle_r_m=0.3,  # a cylinder slightly left of the heading: turn right
    post_m=(2.6, -0.6),  # seen only by the point cloud (z inside the band)
    out_of_band_z_m=-1.0, n_nan=5, post_points=16, post_z_m=0.0,  # a ground grid under the vehicle
    zero_increment_rad=0.0, short_ranges=300,
    # 0.54 m/s forward vs 0.16 m/s for free space here
    turn_sign=-1.0, slow_margin_mps=0.5,
)


# Filter mode: the same vehicle at 0.5 m/s, a post ahead-left; forward at 0.8 m/s is bent right.
FILTER = {stamped: checks.FilterScenario(
    base=dataclasses.replace(SCENARIO, v_body_mps=(0.5, 0.0, 0.0)), post_c_m=(1.3, 0.15), post_r_m=0.3,
    cmd_free=(0.8, 0.0, 0.0, 0.0, 0.0, 0.1), cmd_toward=(0.8, 0.0, 0.0, 0.0, 0.0, 0.1), turn_sign=-1.0,
    stamped=stamped) for stamped in (False, True)}
FILTER = {"twist": FILTER[False], "stamped": FILTER[True]}
# The diff-drive model with the Jackal's rectangle (0.08 m of clearance): the post farther
# (1.8 m) as the base turns more slowly than the holonomic point moves sideways; straight
# ahead at 0.8 m/s is bent right (yaw rate < 0), (0.8, w 0.1) with no post passes. This run
# does not check the stale-command stop: a 2 s command timeout (instead of 0.3 s) keeps a
# test driver stalled by a loaded machine (0.4 s seen) from stopping the node mid-check.
FILTER["diff_drive"] = dataclasses.replace(
    FILTER["twist"], post_c_m=(1.8, 0.15), cmd_toward=(0.8, 0.0, 0.0, 0.0, 0.0, 0.0), cmd_timeout_s=2.0,
    extra_params=(("model.kind", "diff_drive"), ("footprint.kind", "polygon"), ("safety.distance_m", "0.08")))


# --- the driver (runs inside the namespace) ----------------------------------------------


def _driver(out_path: str, params_path: str, bad_params_path: str, log_dir: str) -> int:  # pragma: no cover - subprocess
    import rclpy
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan, PointCloud2, PointField
    from visualization_msgs.msg import MarkerArray

    node_log = open(Path(log_dir) / "node.log", "w")
    slow_env = {**os.environ, "ROS_LOG_DIR": str(Path(log_dir) / "slow_log")}
    proc = subprocess.Popen([PYTHON, "-m", "pcmpc.ros.ros2_node", "--ros-args", "--params-file", params_path],
                            stdout=node_log, stderr=subprocess.STDOUT, cwd=REPO)
    rclpy.init()
    drv = rclpy.create_node("pcmpc_test_driver")

    def stamp(offset_s):
        t = drv.get_clock().now().nanoseconds + int(offset_s * 1e9)
        return Time(sec=t // 10**9, nanosec=t % 10**9)

    d = checks.Driver(SCENARIO, SimpleNamespace(LaserScan=LaserScan, PointCloud2=PointCloud2, PointField=PointField,
                                                Odometry=Odometry, PoseStamped=PoseStamped),
                      stamp=stamp, stamp_s=lambda s: s.sec + 1e-9 * s.nanosec,
                      clock_s=lambda: drv.get_clock().now().nanoseconds * 1e-9)
    drv.create_subscription(TwistStamped, "/cmd_vel", d.on_cmd, 50)
    drv.create_subscription(DiagnosticArray, "/diagnostics", d.on_diag, 50)
    drv.create_subscription(PathMsg, "/predicted_path", d.on_path, 50)
    drv.create_subscription(MarkerArray, "/tracked_obstacles", d.on_markers, 50)
    slow = d.start_slow_subscriber(PYTHON, "ros2", Path(log_dir), env=slow_env)
    pubs = SimpleNamespace(scan=drv.create_publisher(LaserScan, "/scan", qos_profile_sensor_data),
                           cloud=drv.create_publisher(PointCloud2, "/points", qos_profile_sensor_data),
                           odom=drv.create_publisher(Odometry, "/odom", 10),
                           goal=drv.create_publisher(PoseStamped, "/goal", 10))
    alive = lambda: proc.poll() is None  # noqa: E731
    if d.wait_ready(lambda: rclpy.spin_once(drv, timeout_sec=0.05), alive):
        d.run_phases(pubs, lambda: rclpy.spin_once(drv, timeout_sec=0.01), alive)
    d.stop_node(proc, 2, timeout_s=10)  # SIGINT: rclpy shuts down cleanly
    d.stop_slow_subscriber(slow, 2)
    drv.destroy_node()
    rclpy.shutdown()
    node_log.close()
    # A start with a bad parameter: must refuse (non-zero exit) and name it.
    d.record_bad_start(subprocess.run([PYTHON, "-m", "pcmpc.ros.ros2_node", "--ros-args", "--params-file",
                                       bad_params_path], capture_output=True, text=True, timeout=60, cwd=REPO))
    d.rec["node_log"] = (Path(log_dir) / "node.log").read_text()
    Path(out_path).write_text(json.dumps(d.rec))
    if os.environ.get("PCMPC_KEEP_LOG"):
        print(d.rec["node_log"])
    return 0


def _filter_driver(out_path: str, params_path: str, log_dir: str, stamped: str) -> int:  # pragma: no cover
    import rclpy
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String

    fs = FILTER[stamped]
    node_log = open(Path(log_dir) / "node.log", "w")
    proc = subprocess.Popen([PYTHON, "-m", "pcmpc.ros.ros2_node", "--ros-args", "--params-file", params_path],
                            stdout=node_log, stderr=subprocess.STDOUT, cwd=REPO)
    rclpy.init()
    drv = rclpy.create_node("pcmpc_test_filter_driver")

    def stamp(offset_s):
        t = drv.get_clock().now().nanoseconds + int(offset_s * 1e9)
        return Time(sec=t // 10**9, nanosec=t % 10**9)

    d = checks.FilterDriver(fs, SimpleNamespace(LaserScan=LaserScan, Odometry=Odometry, Twist=Twist,
                                                TwistStamped=TwistStamped),
                            stamp=stamp, stamp_s=lambda s: s.sec + 1e-9 * s.nanosec,
                            clock_s=lambda: drv.get_clock().now().nanoseconds * 1e-9)
    command = TwistStamped if fs.stamped else Twist
    drv.create_subscription(command, "/cmd_vel_out", d.on_out, 50)
    drv.create_subscription(String, "/filter_state", d.on_state, 50)
    drv.create_subscription(DiagnosticArray, "/diagnostics", d.on_diag, 50)
    pubs = SimpleNamespace(scan=drv.create_publisher(LaserScan, "/scan", qos_profile_sensor_data),
                           odom=drv.create_publisher(Odometry, "/odom", 10),
                           cmd=drv.create_publisher(command, "/cmd_vel_in", 10))
    alive = lambda: proc.poll() is None  # noqa: E731
    if d.wait_ready(lambda: rclpy.spin_once(drv, timeout_sec=0.05), alive):
        d.run_phases(pubs, lambda: rclpy.spin_once(drv, timeout_sec=0.01), alive)
    d.stop_node(proc, 2, timeout_s=10)
    drv.destroy_node()
    rclpy.shutdown()
    node_log.close()
    d.rec["node_log"] = (Path(log_dir) / "node.log").read_text()
    Path(out_path).write_text(json.dumps(d.rec))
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
pytestmark = [pytest.mark.skipif(_REASON is not None, reason=_REASON or ""), pytest.mark.slow]  # nodes in a namespace: ~20 s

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
    return checks.with_this_tree(env)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ros2")
    (tmp / "params.yaml").write_text(SCENARIO.params_yaml(safety_distance_m=0.7))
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


S = SCENARIO


def test_node_started_and_survived(run):
    checks.node_started_and_survived(run)


def test_ticks_at_the_configured_rate(run):
    checks.ticks_at_the_configured_rate(run, S)


def test_waiting_for_data_hovers(run):
    checks.waiting_for_data_hovers(run)
    checks.diagnostics_say(run, "waiting", 0.0, "waiting for odometry")


def test_obstacle_ahead_slows_and_turns(run):
    moving = checks.obstacle_ahead_slows_and_turns(run, S)
    # Every later command keeps turning away and stays inside the input box.
    later = np.array([rot_z(S.yaw_rad).T @ c for c in moving])
    assert np.all(later[:, 1] < 0) and np.all(np.abs(later) <= 1.0 + 1e-9)


def test_predicted_path_is_in_the_world_frame(run):
    checks.predicted_path_is_in_the_world_frame(run, S)


def test_stale_odometry_gives_zero_velocity(run):
    checks.stale_odometry_gives_zero_velocity(run, S)
    checks.diagnostics_say(run, "odom_stopped", S.stale_s + S.settle_s, "no odometry for", level=3)  # STALE


def test_old_header_stamps_give_zero_velocity(run):
    # 1 s phase at 10 Hz minus the settling time: >= 3 ticks even on a loaded machine.
    checks.zero_commands(run, "odom_old_stamps", S.settle_s, at_least=3)
    # The stamps are 3 s old when published; the age seen at a tick adds the delivery and
    # tick delay (up to a few hundred ms under load), so match 3.xx, not 3.0x.
    checks.diagnostics_say(run, "odom_old_stamps", S.settle_s, r"header stamp is 3\.\d\d s")


def test_free_space_goes_straight_to_the_goal(run):
    checks.free_space_goes_straight_to_the_goal(run, S)


@pytest.mark.parametrize("phase, words", S.garbage_cases())
def test_garbage_gives_zero_velocity_and_a_clear_log(run, phase, words):
    checks.garbage_gives_zero_velocity_and_a_clear_log(run, S, phase, words)


@pytest.mark.parametrize("phase", ["recover1", "recover2"])
def test_recovers_after_garbage(run, phase):
    checks.recovers_after_garbage(run, S, phase)


@pytest.mark.parametrize("phase", checks.FAULT_PHASES)
def test_keeps_its_rate_under_faults(run, phase):
    checks.keeps_its_rate_in(run, S, phase)


@pytest.mark.parametrize("check", [
    checks.sparse_scans_keep_commanding, checks.scan_dropout_hovers, checks.bursts_keep_commanding,
    checks.out_of_order_scans_are_dropped, checks.future_stamps_hover, checks.clock_jump_resets_once_and_hovers,
    checks.nan_burst_hovers_with_throttled_errors, checks.big_cloud_is_used,
    checks.slow_subscriber_does_not_slow_the_node, checks.markers_published_every_tick,
], ids=lambda f: f.__name__)
def test_fault(run, check):
    check(run, S)


@pytest.mark.parametrize("phase", ["recover3", "recover4", "recover5"])
def test_recovers_after_faults(run, phase):
    checks.recovers_after_garbage(run, S, phase)


def test_bad_parameter_refuses_to_start(run):
    checks.bad_parameter_refuses_to_start(run)


def test_run_time(run):
    checks.run_time(run)


# --- filter mode: cmd_vel_in -> cmd_vel_out, Twist and TwistStamped --------------------------------


def _run_filter(variant, tmp_path_factory):
    fs = FILTER[variant]
    tmp = tmp_path_factory.mktemp(f"ros2_filter_{variant}")
    (tmp / "params.yaml").write_text(fs.params_yaml())
    out = tmp / "out.json"
    inner = (f"ip link set lo up && exec {PYTHON} {Path(__file__).resolve()} --filter-driver {out} "
             f"{tmp / 'params.yaml'} {tmp} {variant}")
    proc = subprocess.run(["unshare", "-n", "bash", "-c", inner], env=netns_env(tmp), capture_output=True,
                          text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0 and out.exists(), f"filter driver failed:\n{proc.stdout}\n{proc.stderr}"
    return fs, json.loads(out.read_text())


@pytest.fixture(scope="module", params=["twist", "stamped"])
def filter_run(request, tmp_path_factory):
    return _run_filter(request.param, tmp_path_factory)


@pytest.mark.parametrize("check", checks.FILTER_CHECKS, ids=lambda f: f.__name__)
def test_filter_mode(filter_run, check):
    fs, rec = filter_run
    checks.node_started_and_survived(rec)
    check(rec, fs)


def test_filter_mode_stale_stamps(filter_run):
    fs, rec = filter_run
    if not fs.stamped:
        pytest.skip("a Twist has no stamp")
    checks.filter_stops_on_old_stamps(rec, fs)


def test_filter_mode_diff_drive(tmp_path_factory):
    # One run, one check (these runs are slow): the ground model's filter through the node.
    fs, rec = _run_filter("diff_drive", tmp_path_factory)
    checks.node_started_and_survived(rec)
    checks.filter_steers_a_diff_drive_base(rec, fs)


if __name__ == "__main__":  # the drivers, inside the network namespace
    if len(sys.argv) == 6 and sys.argv[1] == "--driver":
        sys.exit(_driver(*sys.argv[2:]))
    if len(sys.argv) == 6 and sys.argv[1] == "--filter-driver":
        sys.exit(_filter_driver(*sys.argv[2:]))
    sys.exit("usage: test_ros2.py --driver OUT.json PARAMS.yaml BAD_PARAMS.yaml LOG_DIR\n"
             "       test_ros2.py --filter-driver OUT.json PARAMS.yaml LOG_DIR twist|stamped|diff_drive")
