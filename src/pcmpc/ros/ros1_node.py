"""ROS 1 (rospy) node of the pcmpc backup controller: wiring only.

    pcmpc-ros1-node _params_file:=examples/ros/pcmpc_ros2.yaml cmd_vel:=/mavros/setpoint_velocity/cmd_vel
    python3 -m pcmpc.ros.ros1_node _safety/distance_m:=0.8

Same topics, parameters and behaviour as the ROS 2 node (:mod:`pcmpc.ros.ros2_node`);
every decision is made by :mod:`pcmpc.ros.common`. Parameters are the node's private
ones (``~rate_hz``, ``~safety/distance_m``: nested names become ``safety.distance_m``),
optionally on top of a ROS 2 style file given as ``~params_file``; they are read once at
start-up, and an invalid one is logged (fatal) naming it and the node exits with status
2. rospy runs subscriber callbacks and timers on separate threads; ControlLoop locks.

rospy comes from Debian (python3-rospy); the interpreter must see both it and pcmpc
with its dependencies, e.g. a venv created with ``--system-site-packages`` (see
docs/ros.md, "ROS 1").
"""

from __future__ import annotations

import sys
from typing import Sequence

from .common import ControlLoop, LogEntry, ParameterError, flatten_parameters, load_params_file, parse_parameters, \
    yaw_quaternion

__all__ = ["NODE_NAME", "main", "read_parameters"]

NODE_NAME = "pcmpc_backup_controller"


def read_parameters(private: dict, node_name: str) -> dict:
    """Flat parameters: the ``params_file`` (if any) under the private ones."""
    flat = flatten_parameters(private)
    path = flat.get("params_file")
    values = {}
    if path:
        values.update(load_params_file(path, node_name))
    values.update(flat)
    return values


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``pcmpc-ros1-node``: exit 0 on shutdown, 2 on bad parameters."""
    try:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from nav_msgs.msg import Odometry, Path
        from sensor_msgs.msg import LaserScan, PointCloud2
    except ImportError as exc:
        print(f"pcmpc-ros1-node: rospy or a ROS 1 message package is not importable ({exc}); on Debian: "
              f"apt-get install python3-rospy python3-sensor-msgs python3-nav-msgs python3-geometry-msgs "
              f"python3-diagnostic-msgs, with a Python that sees them (docs/ros.md)", file=sys.stderr)
        return 2
    rospy.init_node(NODE_NAME, argv=list(sys.argv if argv is None else argv))
    try:
        parsed = parse_parameters(read_parameters(rospy.get_param("~", {}), rospy.get_name()))
    except ParameterError as exc:
        rospy.logfatal(f"{exc} -- not starting")
        rospy.signal_shutdown("bad parameters")
        return 2
    for warning in parsed.warnings:
        rospy.logwarn(warning)
    loop = ControlLoop(parsed)
    p = parsed.node
    if p.warmup:
        rospy.loginfo(f"warm-up solve took {loop.warmup():.2f} s")

    def log(entries: list[LogEntry]) -> None:
        for e in entries:
            {"debug": rospy.logdebug, "info": rospy.loginfo, "warn": rospy.logwarn,
             "error": rospy.logerr}.get(e.level, rospy.loginfo)(e.message)

    def wrap(handler):
        def callback(msg) -> None:
            try:
                log(handler(msg, rospy.get_time()))
            except Exception as exc:  # noqa: BLE001 - a callback must never take the node down
                rospy.logerr(f"input callback failed: {type(exc).__name__}: {exc}")
        return callback

    cmd_pub = rospy.Publisher(p.cmd_topic, TwistStamped, queue_size=10)
    path_pub = rospy.Publisher(p.path_topic, Path, queue_size=10)
    diag_pub = rospy.Publisher(p.diagnostics_topic, DiagnosticArray, queue_size=10)
    big = 1 << 24  # receive buffer larger than a large cloud: no latency from partial reads
    if p.scan_topic:
        rospy.Subscriber(p.scan_topic, LaserScan, wrap(loop.on_scan), queue_size=1, buff_size=big, tcp_nodelay=True)
    if p.pointcloud_topic:
        rospy.Subscriber(p.pointcloud_topic, PointCloud2, wrap(loop.on_pointcloud), queue_size=1, buff_size=big,
                         tcp_nodelay=True)
    rospy.Subscriber(p.odom_topic, Odometry, wrap(loop.on_odometry), queue_size=1, tcp_nodelay=True)
    rospy.Subscriber(p.goal_topic, PoseStamped, wrap(loop.on_goal), queue_size=10)

    def tick_impl() -> None:
        now = rospy.Time.now()
        res = loop.tick(now.to_sec())
        log(res.logs)
        cmd = TwistStamped()
        cmd.header.stamp = now
        cmd.header.frame_id = res.command_frame_id
        cmd.twist.linear.x, cmd.twist.linear.y, cmd.twist.linear.z = (float(x) for x in res.command_mps)
        cmd_pub.publish(cmd)
        path = Path()
        path.header.stamp = now
        path.header.frame_id = res.path_frame_id
        qx, qy, qz, qw = yaw_quaternion(res.path_yaw_rad)
        for row in res.path_m:
            pose = PoseStamped()
            pose.header = path.header
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(x) for x in row)
            pose.pose.orientation.x, pose.pose.orientation.y = qx, qy
            pose.pose.orientation.z, pose.pose.orientation.w = qz, qw
            path.poses.append(pose)
        path_pub.publish(path)
        d = res.diagnostic
        arr = DiagnosticArray()
        arr.header.stamp = now
        arr.status = [DiagnosticStatus(level=d.level, name=d.name, message=d.message, hardware_id=rospy.get_name(),
                                       values=[KeyValue(key=k, value=v) for k, v in d.values.items()])]
        diag_pub.publish(arr)

    def tick(_event) -> None:
        try:
            tick_impl()
        except Exception as exc:  # noqa: BLE001 - keep ticking; the next tick hovers or recovers
            rospy.logerr(f"tick failed: {type(exc).__name__}: {exc}; sending zero velocity")
            loop.controller.reset()
            cmd = TwistStamped()
            cmd.header.stamp = rospy.Time.now()
            cmd_pub.publish(cmd)

    rospy.Timer(rospy.Duration(p.period_s), tick)
    inputs = ", ".join(t for t in (p.scan_topic, p.pointcloud_topic, p.odom_topic, p.goal_topic) if t)
    rospy.loginfo(f"pcmpc backup controller at {p.rate_hz:g} Hz, d_s {parsed.controller.safety.distance_m:g} m, "
                  f"N {parsed.controller.horizon_steps}; inputs {inputs}; command on {p.cmd_topic} ({p.command_frame})")
    rospy.spin()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
