"""A slow subscriber of the node's outputs (fault injection for tests/test_ros1.py,
tests/test_ros2.py and bench/ros_faults.py): every callback sleeps SLEEP_S, so it
falls behind the node's rate; the node's publishers must not wait for it.

    python tests/_ros_slow_subscriber.py ros1|ros2 COUNT.json

Writes {"received": n} to COUNT.json after every message. Started by the drivers (ROS 2:
inside their network namespace); stopped with SIGINT / SIGTERM.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

SLEEP_S = 0.5
TOPICS = ("/cmd_vel", "/diagnostics", "/predicted_path", "/tracked_obstacles")


def main(middleware: str, out: str) -> int:
    count = {"received": 0}

    def callback(_msg) -> None:
        count["received"] += 1
        # Write-then-rename: the driver may read the file at any moment (or stop this
        # process mid-write); a reader must never see a truncated file.
        tmp = Path(out).with_suffix(".tmp")
        tmp.write_text(json.dumps(count))
        os.replace(tmp, out)
        time.sleep(SLEEP_S)

    if middleware == "ros2":
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Path as PathMsg
        from rclpy.executors import ExternalShutdownException
        from visualization_msgs.msg import MarkerArray

        rclpy.init()
        node = rclpy.create_node("pcmpc_slow_subscriber")
        for topic, kind in zip(TOPICS, (TwistStamped, DiagnosticArray, PathMsg, MarkerArray)):
            node.create_subscription(kind, topic, callback, 10)
        try:
            rclpy.spin(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            rclpy.try_shutdown()
        return 0
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Path as PathMsg
    from visualization_msgs.msg import MarkerArray

    rospy.init_node("pcmpc_slow_subscriber")
    for topic, kind in zip(TOPICS, (TwistStamped, DiagnosticArray, PathMsg, MarkerArray)):
        rospy.Subscriber(topic, kind, callback, queue_size=10)
    rospy.spin()
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("ros1", "ros2"):
        sys.exit("usage: _ros_slow_subscriber.py ros1|ros2 COUNT.json")
    sys.exit(main(sys.argv[1], sys.argv[2]))
