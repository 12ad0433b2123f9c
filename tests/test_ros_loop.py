"""pcmpc.ros.loop without ROS: staleness, hover, garbage and recovery, throttled logs,
diagnostics, and a command equal to the core controller's.

Messages are plain namespaces with the ROS field names (tests/_ros_msgs.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _ros_msgs import circle_ranges, cloud, goal, odom, scan, yaw_quat
from pcmpc import BackupController, CommandStatus, LaserScan
from pcmpc.ros import loop as ros_loop
from pcmpc.ros.loop import DIAG_ERROR, DIAG_OK, DIAG_STALE, ControlLoop, LogThrottle
from pcmpc.ros.messages import odometry_from_msg
from pcmpc.ros.params import parse_parameters


def test_log_throttle():
    t = LogThrottle(1.0)
    assert t.allow("a", 0.0) and not t.allow("a", 0.5) and t.allow("b", 0.5) and t.allow("a", 1.0)
    assert t.allow("a", 0.2)  # time went backwards (bag loop, sim reset): log again
    t.forget("a")
    assert t.allow("a", 0.25)


# --- the loop ----------------------------------------------------------------------------------------


def make_loop(**params):
    return ControlLoop(parse_parameters(params))


def obstacle_ranges(n=360, center=(1.5, 0.15), radius=0.3):
    return circle_ranges(-math.pi + 2 * math.pi / n * np.arange(n), center, radius)


def feed(loop, t, yaw=0.0, vel=(0.8, 0.0, 0.0), pos=(1.0, 2.0, 0.5), ranges=None, goal_pos=None):
    ranges = obstacle_ranges() if ranges is None else ranges
    q = yaw_quat(yaw)
    logs = loop.on_scan(scan(t, ranges=ranges), t)
    logs += loop.on_odometry(odom(t, pos=pos, quat=q, vel=vel), t)
    if goal_pos is not None:
        logs += loop.on_goal(goal(goal_pos), t)
    return logs


def test_nothing_received_hovers():
    loop = make_loop()
    res = loop.tick(0.0)
    assert res.hover and res.status == "hover" and np.all(res.command_mps == 0)
    assert "waiting for odometry on 'odom'" in res.reason and res.diagnostic.level == DIAG_STALE
    assert res.path_m.shape == (0, 3)
    assert [e.level for e in res.logs] == ["warn"]
    assert loop.tick(0.1).logs == []  # throttled (log_throttle_s 2)


def test_no_goal_hovers_quietly_ok():
    loop = make_loop()
    feed(loop, 100.0)
    res = loop.tick(100.0)
    assert res.hover and "no goal yet" in res.reason and res.diagnostic.level == DIAG_OK


def test_command_equals_the_core_controller():
    yaw = 0.7
    loop = make_loop()
    feed(loop, 100.0, yaw=yaw, goal_pos=(5.0, 4.0, 0.5))
    res = loop.tick(100.05)
    assert not res.hover and res.status == "optimal" and res.diagnostic.level == DIAG_OK
    # The same numbers through the core API: bitwise equal (the solver's iteration count
    # reacts to 1e-16 input changes, so the reference takes the odometry as converted),
    # with the header stamps as measurement times and the tick as the command time.
    o = odometry_from_msg(odom(100.0, pos=(1.0, 2.0, 0.5), quat=yaw_quat(yaw), vel=(0.8, 0.0, 0.0)))
    np.testing.assert_allclose(o.velocity_mps, [0.8 * math.cos(yaw), 0.8 * math.sin(yaw), 0.0], atol=1e-15)
    ref = BackupController().step(o.velocity_mps, [5.0, 4.0, 0.5],
                                  LaserScan(obstacle_ranges().astype(float), -math.pi, 2 * math.pi / 360, 0.1, 10.0),
                                  position_m=[1.0, 2.0, 0.5], yaw_rad=o.yaw_rad,
                                  stamp_s=100.0, odometry_stamp_s=100.0, now_s=100.05)
    np.testing.assert_array_equal(res.command_mps, ref.velocity_mps)
    np.testing.assert_array_equal(res.velocity_body_mps, ref.velocity_local_mps)
    assert res.command_frame_id == "odom" and res.path_frame_id == "odom"
    # Path: world frame, row 0 = the vehicle, N + 1 rows.
    assert res.path_m.shape == (21, 3)
    np.testing.assert_allclose(res.path_m[0], [1.0, 2.0, 0.5])
    Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(res.path_m, [1.0, 2.0, 0.5] + ref.predicted_positions_m @ Rz.T, atol=1e-12)
    for key in ("solve_time_ms", "max_violation_m", "cloud_points", "nearest_point_m", "status", "command_mps"):
        assert key in res.diagnostic.values
    # The scan was measured 50 ms before the tick, the odometry too.
    assert res.diagnostic.values["latency_s"] == "0.0500" and res.diagnostic.values["odom_age_s"] == "0.0500"
    assert ref.latency_s == pytest.approx(0.05)
    assert float(res.diagnostic.values["nearest_point_m"]) == pytest.approx(1.2, abs=0.01)


def test_obstacle_slows_and_turns_against_free_space():
    loop = make_loop()
    feed(loop, 100.0, goal_pos=(6.0, 2.0, 0.5))
    blocked = loop.tick(100.0).velocity_body_mps
    free_loop = make_loop()
    feed(free_loop, 100.0, ranges=np.full(360, np.inf, dtype=np.float32), goal_pos=(6.0, 2.0, 0.5))
    free = free_loop.tick(100.0).velocity_body_mps
    assert blocked[0] < free[0] - 0.2 and blocked[1] < -0.1 and abs(free[1]) < 1e-9


def test_body_command_frame():
    loop = make_loop(command_frame="body", body_frame="fcu")
    feed(loop, 100.0, yaw=1.0, goal_pos=(5.0, 4.0, 0.5))
    res = loop.tick(100.0)
    np.testing.assert_array_equal(res.command_mps, res.velocity_body_mps)
    assert res.command_frame_id == "fcu"
    loop2 = make_loop(command_frame="body")
    feed(loop2, 100.0, goal_pos=(5.0, 4.0, 0.5))
    assert loop2.tick(100.0).command_frame_id == "base_link"  # the odometry's child frame


def test_stale_by_receipt_time():
    loop = make_loop(stale_timeout_s=0.5)
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    assert not loop.tick(100.5).hover  # exactly the timeout: still fresh
    res = loop.tick(100.5001)
    assert res.hover and "no odometry for 0.50 s" in res.reason and res.diagnostic.level == DIAG_STALE
    assert res.logs and res.logs[0].level == "warn"
    # The scan is checked too.
    loop.on_odometry(odom(100.6), 100.6)
    res = loop.tick(100.7)
    assert res.hover and "no scan for 0.70 s" in res.reason


def test_stale_by_header_stamp_and_the_switch():
    loop = make_loop(stale_timeout_s=0.5)
    loop.on_scan(scan(99.0, ranges=obstacle_ranges()), 100.0)  # received now, stamped 1 s ago
    loop.on_odometry(odom(100.0), 100.0)
    loop.on_goal(goal(), 100.0)
    res = loop.tick(100.0)
    assert res.hover and "scan header stamp is 1.00 s old" in res.reason
    loop.on_scan(scan(101.0, ranges=obstacle_ranges()), 100.0)  # 1 s in the future
    assert "in the future" in loop.tick(100.0).reason
    # A driver that does not stamp: the receipt time is the measurement time, with a
    # warning (throttled), and the scan is used.
    logs = loop.on_scan(scan(0.0, ranges=obstacle_ranges()), 100.02)
    assert [e.level for e in logs] == ["warn"] and "header stamp 0" in logs[0].message
    assert loop.on_scan(scan(0.0, ranges=obstacle_ranges()), 100.03) == []
    res = loop.tick(100.05)
    assert not res.hover and res.diagnostic.values["latency_s"] == "0.0200"
    relaxed = make_loop(stale_timeout_s=0.5, check_header_stamps=False)
    relaxed.on_scan(scan(99.0, ranges=obstacle_ranges()), 100.0)
    relaxed.on_odometry(odom(50.0), 100.0)
    relaxed.on_goal(goal(), 100.0)
    assert not relaxed.tick(100.0).hover


def test_garbage_hovers_logs_once_and_recovers():
    loop = make_loop(log_throttle_s=1.0)
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    assert not loop.tick(100.0).hover
    bad = scan(100.1, ranges=np.full(360, np.nan, dtype=np.float32))
    logs = loop.on_scan(bad, 100.1)
    assert len(logs) == 1 and logs[0].level == "error" and "scan on 'scan' refused" in logs[0].message
    assert loop.on_scan(bad, 100.2) == []  # throttled
    res = loop.tick(100.2)
    assert res.hover and res.diagnostic.level == DIAG_ERROR and "NaN" in res.reason
    assert res.logs == []  # the refusal was logged on arrival
    assert loop.controller.last_command_mps.tolist() == [0.0, 0.0, 0.0]  # reset on hover
    logs = loop.on_scan(scan(100.3, ranges=obstacle_ranges()), 100.3)
    assert [e.message for e in logs] == ["scan on 'scan' valid again"]
    assert not loop.tick(100.3).hover
    assert loop.stats()["scan_rejected"] == 2 and loop.stats()["hover_ticks"] == 1


def test_garbage_odometry_and_goal():
    loop = make_loop()
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    loop.on_odometry(odom(100.0, vel=(np.nan, 0, 0)), 100.0)
    assert "odometry refused" in loop.tick(100.0).reason
    loop.on_odometry(odom(100.0), 100.0)
    loop.on_goal(goal((np.nan, 0, 0)), 100.0)
    assert "goal refused" in loop.tick(100.0).reason


def test_frames_must_match():
    loop = make_loop()
    feed(loop, 100.0)
    loop.on_goal(goal(frame="map"), 100.0)
    res = loop.tick(100.0)
    assert res.hover and "goal is in frame 'map'" in res.reason and res.logs
    strict = make_loop(world_frame="map")
    logs = strict.on_odometry(odom(100.0, frame="odom"), 100.0)
    assert logs and "world_frame is 'map'" in logs[0].message


def test_scan_and_cloud_together():
    loop = make_loop(pointcloud_topic="points", pointcloud_z_min_m=-0.5, pointcloud_z_max_m=0.5)
    feed(loop, 100.0, ranges=np.full(360, np.inf, dtype=np.float32), goal_pos=(5.0, 2.0, 0.5))
    res = loop.tick(100.0)
    assert res.hover and "waiting for point cloud on 'points'" in res.reason  # both inputs required
    post = [[1.5, 0.1, 0.0], [1.5, -0.1, 0.0], [0.8, 0.0, -2.0]]  # the last one is the floor: out of band
    loop.on_pointcloud(cloud(post), 100.0)
    res = loop.tick(100.0)
    ref = BackupController().step([0.8, 0, 0], [5.0, 2.0, 0.5], np.array(post, dtype=np.float32)[:2, :2].astype(float),
                                  position_m=[1.0, 2.0, 0.5], yaw_rad=0.0, stamp_s=100.0, odometry_stamp_s=100.0,
                                  now_s=100.0)
    np.testing.assert_array_equal(res.command_mps, ref.velocity_mps)
    assert res.diagnostic.values["cloud_points"] == "2"


def test_sensor_mount_is_applied():
    loop = make_loop(sensor_x_m=0.5, sensor_yaw_rad=math.pi)
    ranges = np.full(360, np.inf, dtype=np.float32)
    ranges[0] = 2.0  # beam at -pi in the sensor frame: sensor (-2, 0) -> body (0.5 + 2, 0)
    feed(loop, 100.0, ranges=ranges, goal_pos=(5.0, 2.0, 0.5))
    res = loop.tick(100.0)
    assert float(res.diagnostic.values["nearest_point_m"]) == pytest.approx(2.5, abs=1e-6)


class _Raising:
    def step(self, **kwargs):
        raise RuntimeError("boom")

    def reset(self):
        pass


def test_controller_exception_hovers_and_keeps_running():
    loop = ControlLoop(parse_parameters({}), controller=_Raising())
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    res = loop.tick(100.0)
    assert res.hover and "controller error: RuntimeError: boom" in res.reason and res.diagnostic.level == DIAG_ERROR
    assert np.all(res.command_mps == 0) and res.logs and res.logs[0].level == "error"


class _Status:
    """The real controller, its status relabelled (the brake / recovery paths are the core's)."""

    def __init__(self, status, reason):
        self.inner, self.status, self.reason = BackupController(), status, reason

    def step(self, **kwargs):
        from dataclasses import replace

        return replace(self.inner.step(**kwargs), status=self.status, fallback_reason=self.reason)

    def reset(self):
        self.inner.reset()


@pytest.mark.parametrize("status, level, words", [
    (CommandStatus.FALLBACK, DIAG_ERROR, "fallback (brake): solution unsafe"),
    (CommandStatus.RECOVERY, ros_loop.DIAG_WARN, "recovery: inside"),
])
def test_controller_fallback_and_recovery_are_sent_and_reported(status, level, words):
    ctrl = _Status(status, "solution unsafe" if status is CommandStatus.FALLBACK else "inside d")
    loop = ControlLoop(parse_parameters({}), controller=ctrl)
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    res = loop.tick(100.0)
    # The controller's own command (brake / least-violation) is sent, not the node's zero.
    assert not res.hover and res.status == status.value and res.diagnostic.level == level
    assert words in res.diagnostic.message and res.logs and np.any(res.command_mps != 0)
    assert loop.tick(100.05).logs == []  # throttled


def test_warmup_leaves_a_reset_controller():
    loop = make_loop()
    assert loop.warmup() >= 0.0
    assert loop.controller.last_command_mps.tolist() == [0.0, 0.0, 0.0]


# --- time: stamps, order, jumps, the field of view -------------------------------------------------


def test_out_of_order_scan_is_dropped_with_one_warning():
    loop = make_loop(log_throttle_s=1.0)
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    logs = loop.on_scan(scan(99.9, ranges=np.full(360, np.inf, dtype=np.float32)), 100.1)  # 100 ms older
    assert [e.level for e in logs] == ["warn"] and "out of order" in logs[0].message and "100 ms" in logs[0].message
    assert loop.on_scan(scan(99.95, ranges=obstacle_ranges()), 100.12) == []  # throttled
    res = loop.tick(100.15)
    # The newer scan (stamped 100.0, with the obstacle) stays in use: 150 ms old at the tick.
    assert not res.hover and res.diagnostic.values["latency_s"] == "0.1500"
    assert float(res.diagnostic.values["nearest_point_m"]) == pytest.approx(1.2, abs=0.01)
    assert res.diagnostic.values["out_of_order"] == "2" and loop.stats()["scan_out_of_order"] == 2
    assert loop.time_jumps == 0


def test_future_stamps_hover_beyond_the_tolerance_and_count_as_now_within_it():
    loop = make_loop(future_stamp_tolerance_s=0.05)
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    loop.on_scan(scan(100.2, ranges=obstacle_ranges()), 100.0)  # 200 ms ahead of the node clock
    res = loop.tick(100.0)
    assert res.hover and res.diagnostic.level == DIAG_STALE and "0.20 s in the future" in res.reason
    assert res.logs and res.logs[0].level == "warn"
    # The future message does not hold back the next ones (no "out of order" for them).
    assert loop.on_scan(scan(100.01, ranges=obstacle_ranges()), 100.02) == []
    loop.on_odometry(odom(100.03), 100.0)  # 30 ms ahead: within the tolerance, taken as now
    res = loop.tick(100.0)
    assert not res.hover and res.diagnostic.values["odom_age_s"] == "0.0000"


def test_a_looped_bag_resets_once_and_waits_for_the_new_timeline():
    loop = make_loop()
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    assert not loop.tick(100.05).hover and np.any(loop.controller.last_command_mps != 0)
    logs = loop.on_scan(scan(40.0, ranges=obstacle_ranges()), 100.1)  # stamps 60 s back, clock not
    assert [e.level for e in logs] == ["warn"] and "time jump backwards (scan stamp went back 60.00 s" in logs[0].message
    assert loop.controller.last_command_mps.tolist() == [0.0, 0.0, 0.0] and loop.time_jumps == 1
    res = loop.tick(100.15)
    assert res.hover and "waiting for odometry on 'odom' (after a time jump)" in res.reason
    assert res.diagnostic.values["time_jumps"] == "1"
    assert loop.on_odometry(odom(40.05), 100.2) == []  # the new timeline: no second jump
    res = loop.tick(100.25)
    assert res.hover and "header stamp is 60.20 s old" in res.reason and loop.time_jumps == 1


def test_a_restarted_simulation_resets_and_commands_from_the_new_time():
    loop = make_loop()
    feed(loop, 100.0, goal_pos=(5.0, 0.0, 0.5))
    first = loop.tick(100.05)
    logs = feed(loop, 5.0)  # sim time restarted: node clock and stamps at 5 s
    assert sum("time jump backwards (node clock went back 95.05 s" in e.message for e in logs) == 1
    res = loop.tick(5.05)
    assert not res.hover and loop.time_jumps == 1
    # Planned from rest, as by a fresh node at t = 5 s (the first command was too).
    fresh = make_loop()
    feed(fresh, 5.0, goal_pos=(5.0, 0.0, 0.5))
    np.testing.assert_array_equal(res.command_mps, fresh.tick(5.05).command_mps)
    # Same geometry and ages as the first command (100.05 - 100 and 5.05 - 5 differ in the
    # last bits only, and the solver may react to that in its last iterate: 1e-9).
    np.testing.assert_allclose(first.command_mps, res.command_mps, atol=1e-9)
    # A clock that goes back less than time_jump_tolerance_s (thread interleaving) is no jump.
    loop.on_odometry(odom(5.06), 5.0)
    assert loop.time_jumps == 1


def test_without_header_stamps_the_receipt_time_is_the_measurement_time():
    loop = make_loop(check_header_stamps=False)
    loop.on_scan(scan(3.0, ranges=obstacle_ranges()), 100.0)  # a sensor clock unrelated to the node's
    loop.on_odometry(odom(7.0, vel=(0.8, 0.0, 0.0)), 100.02)
    loop.on_goal(goal(), 100.0)
    res = loop.tick(100.05)
    assert not res.hover
    assert res.diagnostic.values["latency_s"] == "0.0500" and res.diagnostic.values["odom_age_s"] == "0.0300"


def test_scan_gaps_and_bursts_warn():
    loop = make_loop(log_throttle_s=0.0)
    seen = []
    for k in range(8):
        seen += loop.on_scan(scan(100.0 + 0.05 * k), 100.0 + 0.05 * k)
    assert seen == []
    logs = loop.on_scan(scan(100.7), 100.7)  # 0.35 s after the last one: 7 usual intervals
    assert len(logs) == 1 and "gap of 0.35 s (usual interval 0.050 s)" in logs[0].message
    logs = [e for k in range(1, 4) for e in loop.on_scan(scan(100.7 + 0.001 * k), 100.7 + 0.001 * k)]
    assert len(logs) == 1 and "burst of 3 messages" in logs[0].message


def test_readings_carry_the_field_of_view():
    # A 270-degree scan, 540 beams from -135 degrees.
    loop = make_loop(pointcloud_topic="points", pointcloud_fov_deg=87.0, pointcloud_range_max_m=6.0)
    inc = 1.5 * math.pi / 539
    loop.on_scan(scan(100.0, ranges=np.full(540, np.inf, dtype=np.float32), n=540, angle_min=-0.75 * math.pi,
                      inc=inc, angle_max=0.75 * math.pi), 100.0)
    loop.on_pointcloud(cloud([[1.5, 0.1, 0.0], [1.5, -0.1, 0.0]], t=99.98), 100.0)
    loop.on_odometry(odom(100.0), 100.0)
    loop.on_goal(goal(), 100.0)
    res = loop.tick(100.05)
    assert not res.hover
    sc, pc = loop.last_readings
    assert sc.kind == "scan" and sc.scan is not None and not sc.full_circle
    assert (sc.fov_min_rad, sc.fov_max_rad) == pytest.approx((-0.75 * math.pi, 0.75 * math.pi))
    assert (sc.range_min_m, sc.range_max_m) == (0.1, 10.0) and sc.stamp_s == 100.0
    assert pc.kind == "pointcloud" and pc.scan is None and pc.frame_id == "lidar"
    assert (pc.fov_min_rad, pc.fov_max_rad) == pytest.approx(np.radians([-43.5, 43.5]))
    assert pc.range_max_m == 6.0 and pc.points_m.shape == (2, 2)
    # The cloud part is taken as measured at the older stamp (the cloud's).
    assert res.diagnostic.values["latency_s"] == "0.0700"
    full = make_loop()
    full.on_scan(scan(100.0), 100.0)  # 360 beams of 1 degree: all the way round
    full.on_odometry(odom(100.0), 100.0)
    full.on_goal(goal(), 100.0)
    full.tick(100.0)
    assert full.last_readings[0].full_circle


def test_a_1e5_point_cloud_is_used():
    from types import SimpleNamespace as NS

    from _ros_msgs import field, stamp

    rng = np.random.default_rng(3)
    xyz = np.column_stack([rng.uniform(2.0, 8.0, 100_000), rng.uniform(-4.0, 4.0, 100_000),
                           np.zeros(100_000)]).astype("<f4")
    msg = NS(header=NS(stamp=stamp(100.0), frame_id="lidar"), height=1, width=100_000,
             fields=[field("x", 0, 7), field("y", 4, 7), field("z", 8, 7)], is_bigendian=False, point_step=12,
             row_step=1_200_000, data=xyz.tobytes(), is_dense=True)
    loop = make_loop(scan_topic="", pointcloud_topic="points")
    assert loop.on_pointcloud(msg, 100.0) == []
    loop.on_odometry(odom(100.0), 100.0)
    loop.on_goal(goal(), 100.0)
    res = loop.tick(100.05)
    assert not res.hover and res.diagnostic.values["cloud_points"] == "100000"
