"""ROS 2 (rclpy) node of the pcmpc backup controller: wiring only.

    pcmpc-ros2-node --ros-args --params-file examples/ros/pcmpc_ros2.yaml
    python -m pcmpc.ros.ros2_node --ros-args -p safety.distance_m:=0.8 -r cmd_vel:=/mavros/setpoint_velocity/cmd_vel

Subscribes sensor_msgs/LaserScan (``scan_topic``), sensor_msgs/PointCloud2
(``pointcloud_topic``, off by default), nav_msgs/Odometry (``odom_topic``) and
geometry_msgs/PoseStamped (``goal_topic``); publishes geometry_msgs/TwistStamped
(``cmd_topic``), nav_msgs/Path (``path_topic``) and diagnostic_msgs/DiagnosticArray
(``diagnostics_topic``) on a timer at ``rate_hz``. Every decision (conversion,
staleness, validation, the hover command) is made by :mod:`pcmpc.ros.common`.
Parameters are read once at start-up; an invalid one is logged naming it and the node
exits with status 2. See docs/ros.md.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from .common import (
    ControlLoop,
    LogEntry,
    ParameterError,
    TickResult,
    parameter_specs,
    parse_parameters,
    yaw_quaternion,
)

__all__ = ["NODE_NAME", "main", "make_node"]

NODE_NAME = "pcmpc_backup_controller"


def make_node(node_name: str = NODE_NAME, **node_kwargs: Any):
    """Create the node (rclpy must be initialised). Raises ParameterError on bad parameters."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry, Path
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan, PointCloud2

    class BackupControllerNode(Node):
        def __init__(self) -> None:
            super().__init__(node_name, allow_undeclared_parameters=True,
                             automatically_declare_parameters_from_overrides=True, **node_kwargs)
            for spec in parameter_specs():
                if not self.has_parameter(spec.name):
                    self.declare_parameter(spec.name, spec.default, ParameterDescriptor(
                        description=f"{spec.description} [{spec.unit}]", dynamic_typing=True))
            values = {name: p.value for name, p in self.get_parameters_by_prefix("").items()}
            try:
                parsed = parse_parameters(values)
            except ParameterError:
                self.destroy_node()
                raise
            for warning in parsed.warnings:
                self.get_logger().warn(warning)
            self.add_on_set_parameters_callback(lambda params: SetParametersResult(
                successful=False, reason="pcmpc parameters are read at start-up: restart the node to change them"))
            self.loop = ControlLoop(parsed)
            p = parsed.node
            if p.warmup:
                self.get_logger().info(f"warm-up solve took {self.loop.warmup():.2f} s")
            if p.scan_topic:
                self.create_subscription(LaserScan, p.scan_topic, self._wrap(self.loop.on_scan),
                                         qos_profile_sensor_data)
            if p.pointcloud_topic:
                self.create_subscription(PointCloud2, p.pointcloud_topic, self._wrap(self.loop.on_pointcloud),
                                         qos_profile_sensor_data)
            self.create_subscription(Odometry, p.odom_topic, self._wrap(self.loop.on_odometry),
                                     qos_profile_sensor_data)
            self.create_subscription(PoseStamped, p.goal_topic, self._wrap(self.loop.on_goal), QoSProfile(depth=10))
            self._cmd_pub = self.create_publisher(TwistStamped, p.cmd_topic, 10)
            self._path_pub = self.create_publisher(Path, p.path_topic, 10)
            self._diag_pub = self.create_publisher(DiagnosticArray, p.diagnostics_topic, 10)
            self.create_timer(p.period_s, self._tick)
            inputs = ", ".join(t for t in (p.scan_topic, p.pointcloud_topic, p.odom_topic, p.goal_topic) if t)
            self.get_logger().info(
                f"pcmpc backup controller at {p.rate_hz:g} Hz, d_s {parsed.controller.safety.distance_m:g} m, "
                f"N {parsed.controller.horizon_steps}; inputs {inputs}; command on {p.cmd_topic} ({p.command_frame})")

        def _now_s(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _log(self, entries: list[LogEntry]) -> None:
            # One call site per severity: rclpy refuses a severity change at one call site.
            logger = self.get_logger()
            for e in entries:
                if e.level == "error":
                    logger.error(e.message)
                elif e.level == "warn":
                    logger.warning(e.message)
                elif e.level == "debug":
                    logger.debug(e.message)
                else:
                    logger.info(e.message)

        def _wrap(self, handler):
            def callback(msg) -> None:
                try:
                    self._log(handler(msg, self._now_s()))
                except Exception as exc:  # noqa: BLE001 - a callback must never take the node down
                    self.get_logger().error(f"input callback failed: {type(exc).__name__}: {exc}")
            return callback

        def _tick(self) -> None:
            try:
                self._tick_impl()
            except Exception as exc:  # noqa: BLE001 - keep ticking; the next tick hovers or recovers
                self.get_logger().error(f"tick failed: {type(exc).__name__}: {exc}; sending zero velocity")
                self.loop.controller.reset()
                cmd = TwistStamped()
                cmd.header.stamp = self.get_clock().now().to_msg()
                self._cmd_pub.publish(cmd)

        def _tick_impl(self) -> None:
            now = self.get_clock().now()
            res: TickResult = self.loop.tick(now.nanoseconds * 1e-9)
            self._log(res.logs)
            stamp = now.to_msg()
            cmd = TwistStamped()
            cmd.header.stamp = stamp
            cmd.header.frame_id = res.command_frame_id
            cmd.twist.linear.x, cmd.twist.linear.y, cmd.twist.linear.z = (float(x) for x in res.command_mps)
            self._cmd_pub.publish(cmd)
            path = Path()
            path.header.stamp = stamp
            path.header.frame_id = res.path_frame_id
            qx, qy, qz, qw = yaw_quaternion(res.path_yaw_rad)
            for row in res.path_m:
                pose = PoseStamped()
                pose.header = path.header
                pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(x) for x in row)
                pose.pose.orientation.x, pose.pose.orientation.y = qx, qy
                pose.pose.orientation.z, pose.pose.orientation.w = qz, qw
                path.poses.append(pose)
            self._path_pub.publish(path)
            d = res.diagnostic
            status = DiagnosticStatus(level=bytes([d.level]), name=d.name, message=d.message,
                                      hardware_id=self.get_fully_qualified_name(),
                                      values=[KeyValue(key=k, value=v) for k, v in d.values.items()])
            arr = DiagnosticArray()
            arr.header.stamp = stamp
            arr.status = [status]
            self._diag_pub.publish(arr)

    return BackupControllerNode()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``pcmpc-ros2-node``: exit 0 on shutdown, 2 on bad parameters."""
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException
    except ImportError as exc:
        print(f"pcmpc-ros2-node: rclpy is not importable ({exc}); install the ROS 2 extra: "
              f"pip install 'pcmpc[ros2]' (see docs/ros.md)", file=sys.stderr)
        return 2
    args = list(sys.argv if argv is None else argv)
    rclpy.init(args=args)
    try:
        try:
            node = make_node()
        except ParameterError as exc:
            rclpy.logging.get_logger(NODE_NAME).fatal(f"{exc} -- not starting")
            return 2
        try:
            rclpy.spin(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except Exception:
            # A SIGINT / SIGTERM that shuts the context down while the executor builds its
            # wait set surfaces as RCLError ("the given context is not valid"): that is a
            # normal shutdown. Anything raised while the context is still valid is a bug.
            if rclpy.ok():
                raise
        finally:
            node.destroy_node()
        return 0
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

