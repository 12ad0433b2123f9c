"""Publish-period jitter of the ROS 2 node under input faults (a benchmark, not a test).

    .venv/bin/python bench/ros_faults.py                  # 10 s per fault
    .venv/bin/python bench/ros_faults.py --seconds 30 --faults nominal big_cloud

Runs the ROS 2 node (pcmpc.ros.ros2_node, 10 Hz) and a driver in a private network
namespace (``unshare -n``, loopback only, UDP-only Fast DDS, a random domain id; needs
root, like tests/test_ros2.py), publishes the scenario of tests/test_ros2.py with one
fault at a time for a fixed time (the fault phases of tests/_ros_checks.py, plus
``nominal`` and ``slow_subscriber``: tests/_ros_slow_subscriber.py on every output) and
prints, per fault, the jitter |period - 1 / rate_hz| of the commands: by their header
stamps (when the node ticked: its timer) and by their arrival at the driver (with the
transport). The first 0.5 s of each fault are left out (the switch). The node must
never exit; the script fails (status 1) if it does. Issue 15's target: p99 <= 10 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the scenario and the driver's message factories

from _common import command_line, machine_line, progress  # noqa: E402  (bench/ is on sys.path)

FAULTS = ("nominal", "sparse_scans", "scan_dropout", "bursty_scans", "out_of_order", "future_stamps",
          "clock_jump", "nan_burst", "big_cloud", "slow_subscriber")
SKIP_S = 0.5


def _inner(out: str, seconds: float, faults: list[str], tmp: str) -> int:  # pragma: no cover - in the namespace
    import rclpy
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan, PointCloud2, PointField

    import _ros_checks as checks
    from test_ros2 import SCENARIO

    params = Path(tmp) / "params.yaml"
    params.write_text(SCENARIO.params_yaml(safety_distance_m=0.7))
    log = open(Path(tmp) / "node.log", "w")
    node = subprocess.Popen([sys.executable, "-m", "pcmpc.ros.ros2_node", "--ros-args", "--params-file", str(params)],
                            stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    rclpy.init()
    drv = rclpy.create_node("pcmpc_bench_driver")

    def stamp(offset_s):
        t = drv.get_clock().now().nanoseconds + int(offset_s * 1e9)
        return Time(sec=t // 10**9, nanosec=t % 10**9)

    d = checks.Driver(SCENARIO, SimpleNamespace(LaserScan=LaserScan, PointCloud2=PointCloud2, PointField=PointField,
                                                Odometry=Odometry, PoseStamped=PoseStamped),
                      stamp=stamp, stamp_s=lambda s: s.sec + 1e-9 * s.nanosec,
                      clock_s=lambda: drv.get_clock().now().nanoseconds * 1e-9)
    drv.create_subscription(TwistStamped, "/cmd_vel", d.on_cmd, 50)
    from diagnostic_msgs.msg import DiagnosticArray

    drv.create_subscription(DiagnosticArray, "/diagnostics", d.on_diag, 50)
    pubs = SimpleNamespace(scan=drv.create_publisher(LaserScan, "/scan", qos_profile_sensor_data),
                           cloud=drv.create_publisher(PointCloud2, "/points", qos_profile_sensor_data),
                           odom=drv.create_publisher(Odometry, "/odom", 10),
                           goal=drv.create_publisher(PoseStamped, "/goal", 10))
    alive = lambda: node.poll() is None  # noqa: E731
    spin = lambda: rclpy.spin_once(drv, timeout_sec=0.005)  # noqa: E731
    sources = {name: src for name, _, src in d.phases()}
    sources["nominal"] = sources["slow_subscriber"] = sources["obstacle"]
    ok = d.wait_ready(lambda: rclpy.spin_once(drv, timeout_sec=0.05), alive, timeout_s=60.0)
    bar = progress(len(faults), "faults", unit="fault")
    for name in faults if ok else []:
        slow = None
        if name == "slow_subscriber":
            slow = d.start_slow_subscriber(sys.executable, "ros2", Path(tmp))
            d.phases = lambda: [("slow_start", 3.0, sources["nominal"])]  # its discovery; noqa: B023
            d.run_phases(pubs, spin, alive)
        d.phases = lambda: [(name, seconds, sources[name])]  # noqa: B023
        d.run_phases(pubs, spin, alive)
        if slow is not None:
            d.stop_slow_subscriber(slow, 2)
        bar.update()
    bar.close()
    d.stop_node(node, 2, timeout_s=10)
    drv.destroy_node()
    rclpy.shutdown()
    log.close()
    Path(out).write_text(json.dumps(d.rec))
    return 0


def _stats_ms(periods: np.ndarray, period_s: float) -> tuple[float, float, float]:
    if periods.size == 0:
        return (math.nan,) * 3
    j = 1e3 * np.abs(periods - period_s)
    return float(np.median(j)), float(np.percentile(j, 99)), float(np.max(j))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="time per fault (s)")
    ap.add_argument("--faults", nargs="+", default=list(FAULTS), choices=FAULTS)
    ap.add_argument("--inner", nargs=2, metavar=("OUT", "TMP"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.inner:
        return _inner(args.inner[0], args.seconds, args.faults, args.inner[1])

    from test_ros2 import SCENARIO, netns_env

    with tempfile.TemporaryDirectory(prefix="pcmpc_ros_faults_") as tmp:
        out = Path(tmp) / "out.json"
        env = netns_env(Path(tmp))
        env["ROS_DOMAIN_ID"] = str(random.randint(101, 200))
        env["PYTHONPATH"] = os.pathsep.join([str(REPO / "bench"), env["PYTHONPATH"]])
        inner = (f"ip link set lo up && exec {sys.executable} {Path(__file__).resolve()} --seconds {args.seconds} "
                 f"--faults {' '.join(args.faults)} --inner {out} {tmp}")
        proc = subprocess.run(["unshare", "-n", "bash", "-c", inner], env=env, cwd=REPO)
        if proc.returncode != 0 or not out.exists():
            print(f"ros_faults: the run in the namespace failed (status {proc.returncode}); needs root and "
                  f"the [ros2] extra", file=sys.stderr)
            return 1
        rec = json.loads(out.read_text())
        node_log = (Path(tmp) / "node.log").read_text()
    period = 1.0 / SCENARIO.rate_hz
    rows = []
    names = [p[0] for p in rec["phases"]]
    for name in args.faults:
        if name not in names:
            continue
        i = names.index(name)
        lo, hi = rec["phases"][i][2] + SKIP_S, rec["phases"][i + 1][2]
        cmd = [r for r in rec["cmd"] if lo <= r[6] < hi]
        stamps = np.array(sorted(r[6] for r in cmd))
        arrivals = np.array([r[0] for r in cmd])
        hover = sum(1 for r in cmd if not any(r[2:5]))
        rows.append((name, len(cmd), hover, _stats_ms(np.diff(stamps), period), _stats_ms(np.diff(arrivals), period)))
    print(f"# ROS 2 node under faults: {machine_line()}")
    print(f"# {command_line(argv)}; {args.seconds:g} s per fault, rate {SCENARIO.rate_hz:g} Hz")
    print()
    print("| fault | commands | zero | tick jitter median / p99 / max (ms) | arrival jitter median / p99 / max (ms) |")
    print("| --- | --- | --- | --- | --- |")
    for name, n, hover, tick, arrival in rows:
        print(f"| {name} | {n} | {hover} | {tick[0]:.2f} / {tick[1]:.2f} / {tick[2]:.2f} "
              f"| {arrival[0]:.2f} / {arrival[1]:.2f} / {arrival[2]:.2f} |")
    alive = rec.get("node_alive_at_end", False)
    print()
    print(f"node alive at the end: {alive}; exit status {rec.get('node_exit')}; "
          f"slow subscriber received {rec.get('slow_received', '-')}; "
          f"warnings logged {node_log.count('[WARN]')}, errors {node_log.count('[ERROR]')}")
    return 0 if alive and rec.get("node_exit") == 0 and "node_died_in" not in rec else 1


if __name__ == "__main__":
    sys.exit(main())
