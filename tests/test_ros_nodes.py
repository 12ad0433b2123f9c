"""The ROS modules without a middleware: the ROS-free ones import none, and ros2_node's
main handles shutdown races (rclpy faked)."""

from __future__ import annotations

import sys

import pytest


def test_ros_free_modules_import_no_ros():
    import subprocess

    code = ("import sys, pcmpc.ros.params, pcmpc.ros.messages, pcmpc.ros.loop, pcmpc.ros, pcmpc.replay; "
            "bad = [m for m in ('rclpy', 'rospy', 'sensor_msgs', 'nav_msgs', 'geometry_msgs') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def _fake_rclpy(monkeypatch, spin_error, context_ok):
    import types

    rclpy = types.ModuleType("rclpy")
    executors = types.ModuleType("rclpy.executors")

    class ExternalShutdownException(Exception):
        pass

    executors.ExternalShutdownException = ExternalShutdownException
    rclpy.executors = executors
    calls = []
    rclpy.init = lambda args=None: calls.append("init")
    rclpy.ok = lambda: context_ok
    rclpy.try_shutdown = lambda: calls.append("shutdown")

    def spin(node):
        raise spin_error

    rclpy.spin = spin
    monkeypatch.setitem(sys.modules, "rclpy", rclpy)
    monkeypatch.setitem(sys.modules, "rclpy.executors", executors)
    from pcmpc.ros import ros2_node

    node = types.SimpleNamespace(destroy_node=lambda: calls.append("destroyed"))
    monkeypatch.setattr(ros2_node, "make_node", lambda: node)
    return ros2_node, calls


def test_ros2_main_treats_an_error_after_shutdown_as_a_normal_exit(monkeypatch):
    # The race seen in CI: SIGINT shuts the context down while spin() builds its wait set,
    # and rclpy raises RCLError("the given context is not valid") instead of
    # ExternalShutdownException.
    ros2_node, calls = _fake_rclpy(monkeypatch, RuntimeError("the given context is not valid"), context_ok=False)
    assert ros2_node.main(["node"]) == 0
    assert calls == ["init", "destroyed", "shutdown"]


def test_ros2_main_does_not_hide_errors_while_running(monkeypatch):
    ros2_node, calls = _fake_rclpy(monkeypatch, RuntimeError("a bug in a callback"), context_ok=True)
    with pytest.raises(RuntimeError, match="a bug in a callback"):
        ros2_node.main(["node"])
    assert calls == ["init", "destroyed", "shutdown"]
