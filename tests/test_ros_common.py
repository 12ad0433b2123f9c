"""pcmpc.ros.common without ROS: parameters, message conversion, staleness, the loop.

Messages are plain namespaces with the ROS field names (the module reads attributes
only), so these tests need no middleware.
"""

from __future__ import annotations

import array
import math
import struct
import sys
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

from pcmpc import BackupController, CommandStatus, ControllerConfig, LaserScan
from pcmpc.ros import common
from pcmpc.ros.common import (
    DIAG_ERROR,
    DIAG_OK,
    DIAG_STALE,
    NODE_PARAMETERS,
    ControlLoop,
    InputError,
    LogThrottle,
    NodeParams,
    ParameterError,
    SensorMount,
    controller_parameter_specs,
    default_parameters,
    default_params_yaml,
    flatten_parameters,
    goal_from_pose,
    load_params_file,
    odometry_from_msg,
    parse_parameters,
    points_from_pointcloud2,
    quaternion_to_matrix,
    scan_from_msg,
    stamp_to_s,
)

REPO = Path(__file__).resolve().parents[1]


# --- message stand-ins ----------------------------------------------------------------------


def stamp(t):
    return NS(sec=int(math.floor(t)), nanosec=int(round((t - math.floor(t)) * 1e9)))


def scan(t=100.0, ranges=None, n=360, angle_min=-math.pi, inc=None, angle_max=None, rmin=0.1, rmax=10.0,
         frame="laser"):
    inc = 2 * math.pi / n if inc is None else inc
    ranges = np.full(n, np.inf, dtype=np.float32) if ranges is None else ranges
    angle_max = angle_min + (len(ranges) - 1) * (2 * math.pi / n) if angle_max is None else angle_max
    return NS(header=NS(stamp=stamp(t), frame_id=frame), angle_min=angle_min, angle_max=angle_max,
              angle_increment=inc, range_min=rmin, range_max=rmax, ranges=ranges, intensities=[])


def odom(t=100.0, pos=(0.0, 0.0, 0.0), quat=(0.0, 0.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), frame="odom",
         child="base_link"):
    return NS(header=NS(stamp=stamp(t), frame_id=frame), child_frame_id=child,
              pose=NS(pose=NS(position=NS(x=pos[0], y=pos[1], z=pos[2]),
                              orientation=NS(x=quat[0], y=quat[1], z=quat[2], w=quat[3]))),
              twist=NS(twist=NS(linear=NS(x=vel[0], y=vel[1], z=vel[2]))))


def goal(pos=(5.0, 0.0, 0.0), frame="odom", t=100.0):
    return NS(header=NS(stamp=stamp(t), frame_id=frame), pose=NS(position=NS(x=pos[0], y=pos[1], z=pos[2])))


def field(name, offset, datatype, count=1):
    return NS(name=name, offset=offset, datatype=datatype, count=count)


def cloud(points, t=100.0, dtype="<f4", extra_pad=0, height=1, row_pad=0, fields=None):
    """PointCloud2 stand-in with x, y, z of ``dtype`` and ``extra_pad`` bytes after them."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    dt = np.dtype(dtype)
    size = dt.itemsize
    point_step = 3 * size + extra_pad
    width = len(pts) // height
    code = {"f4": 7, "f8": 8, "i2": 3}[dt.str[1:]]
    rows = []
    for r in range(height):
        row = b"".join(np.array(p, dtype=dt).tobytes() + b"\xab" * extra_pad for p in pts[r * width:(r + 1) * width])
        rows.append(row + b"\x00" * row_pad)
    return NS(header=NS(stamp=stamp(t), frame_id="lidar"), height=height, width=width,
              fields=fields or [field("x", 0, code), field("y", size, code), field("z", 2 * size, code)],
              is_bigendian=dt.str[0] == ">", point_step=point_step, row_step=width * point_step + row_pad,
              data=b"".join(rows), is_dense=False)


# --- parameters ---------------------------------------------------------------------------------


def test_node_param_dataclass_matches_the_spec_table():
    # NodeParams and NODE_PARAMETERS are written separately: their defaults must agree.
    assert {s.name: s.default for s in NODE_PARAMETERS} == {
        k: getattr(NodeParams(), k) for k in NodeParams.__dataclass_fields__}


def test_controller_parameters_cover_every_config_field():
    leaves = set(flatten_parameters(ControllerConfig().to_dict()))
    assert {s.name for s in controller_parameter_specs()} == leaves
    assert {"safety.distance_m", "horizon_steps", "solver.method", "weights.state"} <= leaves


def test_defaults_parse_to_the_default_config():
    parsed = parse_parameters({})
    assert parsed.controller == ControllerConfig()
    assert parsed.node == NodeParams() and parsed.warnings == ()
    assert parse_parameters(default_parameters()).controller == ControllerConfig()


def test_flat_parameters_map_onto_the_config():
    parsed = parse_parameters({
        "safety.distance_m": 0.9, "horizon_steps": 30, "solver.method": "alm", "model.sample_time_s": 0.05,
        "rate_hz": 20, "solver.time_budget_s": 0.03, "weights.state": array.array("d", [1, 1, 1, 4, 4, 4]),
        "limits.upper_mps": np.array([0.5, 0.5, 0.2]), "weights.input": [1, 0, 0, 0, 2, 0, 0, 0, 3],
        "scan_topic": "/front/scan", "stale_timeout_s": 1,
    })
    c = parsed.controller
    assert c.safety.distance_m == 0.9 and c.horizon_steps == 30 and c.solver.method.value == "alm"
    assert c.weights.state_matrix[3, 3] == 4.0 and c.limits.upper_mps == (0.5, 0.5, 0.2)
    np.testing.assert_array_equal(c.weights.input_matrix, np.diag([1.0, 2.0, 3.0]))  # 9 = row-major
    assert parsed.node.rate_hz == 20.0 and parsed.node.scan_topic == "/front/scan"
    assert parsed.node.stale_timeout_s == 1.0 and parsed.warnings == ()


@pytest.mark.parametrize("values, name, words", [
    ({"safety.distanc_m": 1.0}, "safety.distanc_m", "did you mean 'safety.distance_m'"),
    ({"rate_hz": 0.0}, "rate_hz", "must be > 0"),
    ({"rate_hz": "fast"}, "rate_hz", "must be a number"),
    ({"rate_hz": True}, "rate_hz", "must be a number"),
    ({"rate_hz": float("nan")}, "rate_hz", "finite"),
    ({"stale_timeout_s": -1}, "stale_timeout_s", "> 0"),
    ({"check_header_stamps": "yes"}, "check_header_stamps", "true or false"),
    ({"scan_topic": 5}, "scan_topic", "string"),
    ({"command_frame": "map"}, "command_frame", "'world' or 'body'"),
    ({"pointcloud_z_min_m": 1.0, "pointcloud_z_max_m": 0.0}, "pointcloud_z_min_m", "must be <"),
    ({"scan_topic": "", "pointcloud_topic": ""}, "scan_topic", "at least one obstacle input"),
    ({"odom_topic": ""}, "odom_topic", "must not be empty"),
    ({"scan_max_nan_fraction": 1.5}, "scan_max_nan_fraction", "[0, 1]"),
    ({"rate_hz": 25.0}, "solver.time_budget_s", "shorter than the control period"),
    ({"safety.distance_m": -1.0}, "safety.distance_m", "must be > 0"),
    ({"safety.distance_m": True}, "safety.distance_m", "must be a number"),
    ({"horizon_steps": 1}, "horizon_steps", ">= 2"),
    ({"solver.method": "newton"}, "solver.method", "penalty"),
    ({"weights.state": [1.0, 2.0]}, "weights.state", "6 (diagonal) or 36"),
    ({"limits.lower_mps": 0.5}, "limits.lower_mps", "list of numbers"),
    ({"limits.lower_mps": [0.5, -1, -1]}, "limits.lower_mps", "contain 0"),
    ({"model.sample_time_s": 0.9}, "model.sample_time_s", "time_constant_s"),
])
def test_bad_parameters_are_refused_by_name(values, name, words):
    with pytest.raises(ParameterError) as exc:
        parse_parameters(values)
    assert exc.value.parameter == name, str(exc.value)
    assert words in str(exc.value) and name in str(exc.value)


def test_parameters_the_middleware_declares_are_ignored():
    parse_parameters({"use_sim_time": True, "qos_overrides./scan.subscription.depth": 5, "params_file": "x"})


def test_inconsistent_rate_is_a_warning():
    parsed = parse_parameters({"rate_hz": 15.0})
    assert any("rate_hz" in w and "sample_time_s" in w for w in parsed.warnings)
    assert any("stale_timeout_s" in w for w in parse_parameters({"stale_timeout_s": 0.05}).warnings)


def test_params_file_nested_dotted_wildcard(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    rate_hz: 10.0\n    safety: {distance_m: 0.5}\n"
        "/robot/pcmpc_backup_controller:\n  ros__parameters:\n    safety:\n      distance_m: 0.8\n"
        "    solver.method: alm\n"
        "other_node:\n  ros__parameters: {foo: 1}\n")
    values = load_params_file(f, "/robot/pcmpc_backup_controller")
    assert values == {"rate_hz": 10.0, "safety.distance_m": 0.8, "solver.method": "alm"}
    assert parse_parameters(values).controller.safety.distance_m == 0.8
    with pytest.raises(ParameterError, match="several nodes"):
        load_params_file(f)


@pytest.mark.parametrize("text, words", [
    ("a: [1, 2\n", "not valid YAML"),
    ("- 1\n", "expected 'node_name"),
    ("pcmpc_backup_controller: {rate_hz: 1}\n", "ros__parameters"),
    ("other: {ros__parameters: {}}\n", "no entry for node"),
])
def test_params_file_errors_name_the_file(tmp_path, text, words):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ParameterError) as exc:
        load_params_file(f, "pcmpc_backup_controller")
    assert str(f) in str(exc.value) and words in str(exc.value)


def test_missing_params_file(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_params_file(tmp_path / "nope.yaml")


def test_default_params_yaml_round_trips(tmp_path):
    f = tmp_path / "defaults.yaml"
    f.write_text(default_params_yaml())
    parsed = parse_parameters(load_params_file(f, "pcmpc_backup_controller"))
    assert parsed.controller == ControllerConfig() and parsed.node == NodeParams()


@pytest.mark.parametrize("name", ["pcmpc_ros2.yaml", "pcmpc_mavros.yaml"])
def test_example_params_files_are_valid(name):
    path = REPO / "examples" / "ros" / name
    parse_parameters(load_params_file(path, "pcmpc_backup_controller"))


def test_docs_list_every_parameter():
    text = (REPO / "docs" / "ros.md").read_text()
    missing = [s.name for s in common.parameter_specs() if f"`{s.name}`" not in text]
    assert not missing, f"docs/ros.md lacks parameters {missing}"
    # ... and with their current defaults (a changed default must change the docs).
    import yaml

    defaults = common.default_parameters()
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not (cells[0].startswith("`") and cells[2].startswith("`")):
            continue
        name = cells[0].strip("`")
        if name not in defaults:
            continue
        documented = yaml.safe_load(cells[2].strip("`")) if cells[2] != '`""`' else ""
        expected = defaults[name]
        if isinstance(expected, (list, tuple)):
            assert list(map(float, documented)) == list(map(float, expected)), name
        elif isinstance(expected, (int, float)) and not isinstance(expected, bool):
            assert float(documented) == pytest.approx(float(expected)), (name, documented, expected)
        else:
            assert documented == expected, (name, documented, expected)


# --- scans ----------------------------------------------------------------------------------------


def test_scan_points_and_rep117_values():
    n = 8
    r = np.full(n, np.inf, dtype=np.float32)
    r[0] = 2.0  # at -pi: (-2, 0)
    r[2] = 1.0  # at -pi/2: (0, -1)
    r[4] = -np.inf  # at 0: too close -> a return at range_min (0.1, 0)
    r[5] = np.nan  # invalid: dropped
    r[6] = 0.05  # below range_min: dropped
    r[7] = 12.0  # beyond range_max: dropped
    s = scan_from_msg(scan(ranges=array.array("f", r), n=n))
    assert isinstance(s, LaserScan)
    np.testing.assert_allclose(s.to_points(), [[-2, 0], [0, -1], [0.1, 0]], atol=1e-6)


@pytest.mark.parametrize("kwargs, words", [
    ({"ranges": np.zeros(0, dtype=np.float32)}, "no beams"),
    ({"inc": 0.0}, "angle_increment must be > 0"),
    ({"inc": -0.01}, "angle_increment must be > 0"),
    ({"angle_min": float("nan")}, "angle_min is not finite"),
    ({"angle_max": float("inf")}, "angle_max is not finite"),
    ({"ranges": np.ones(357, dtype=np.float32), "angle_max": math.pi - 2 * math.pi / 360}, "357 ranges"),
    ({"ranges": np.full(360, np.nan, dtype=np.float32)}, "360 of 360 beams NaN"),
    ({"rmin": 5.0, "rmax": 1.0}, "range limits are inconsistent"),
    ({"rmax": float("nan")}, "range_max is NaN"),
    ({"rmin": float("nan")}, "range_min is not finite"),
])
def test_garbage_scans_are_refused(kwargs, words):
    with pytest.raises(InputError, match=None) as exc:
        scan_from_msg(scan(**kwargs), max_nan_fraction=0.5)
    assert words in str(exc.value)


def test_scan_beam_count_tolerance_is_one_beam():
    # 360-degree scanners publish 360 beams with angle_max = angle_min + 360 increments
    # (361 implied) or + 359 (360 implied): both fine; 2 beams off is refused.
    inc = 2 * math.pi / 360
    scan_from_msg(scan(ranges=np.ones(360, np.float32), angle_max=-math.pi + 360 * inc))
    scan_from_msg(scan(ranges=np.ones(360, np.float32), angle_max=-math.pi + 359 * inc))
    with pytest.raises(InputError):
        scan_from_msg(scan(ranges=np.ones(360, np.float32), angle_max=-math.pi + 361.5 * inc))


def test_scan_nan_fraction_threshold():
    r = np.ones(100, dtype=np.float32)
    r[:50] = np.nan
    assert scan_from_msg(scan(ranges=r, n=100), max_nan_fraction=0.5).to_points().shape == (50, 2)
    r[50] = np.nan
    with pytest.raises(InputError, match="51 of 100"):
        scan_from_msg(scan(ranges=r, n=100), max_nan_fraction=0.5)


def test_scan_without_fields():
    with pytest.raises(InputError, match="ranges"):
        scan_from_msg(NS(angle_min=0.0))
    with pytest.raises(InputError, match="angle_increment"):
        scan_from_msg(NS(ranges=[1.0], angle_min=0.0, angle_max=0.0, range_min=0.0, range_max=1.0))


# --- point clouds -----------------------------------------------------------------------------


def test_pointcloud_float32_z_band_and_nan():
    pts = [[1, 2, 0], [3, 4, 0.5], [5, 6, -0.5], [np.nan, 1, 0], [7, 8, 0.29]]
    out = points_from_pointcloud2(cloud(pts), -0.3, 0.3)
    np.testing.assert_allclose(out, [[1, 2], [7, 8]], atol=1e-6)
    assert out.dtype == np.float64 and out.flags.c_contiguous


def test_pointcloud_float64_big_endian_padded_organised():
    pts = np.arange(24, dtype=float).reshape(8, 3) * 0.1
    pts[:, 2] = 0.0
    msg = cloud(pts, dtype=">f8", extra_pad=4, height=2, row_pad=7)
    np.testing.assert_allclose(points_from_pointcloud2(msg), pts[:, :2])


def test_pointcloud_int16_and_no_z():
    msg = cloud([[1, 2, 100], [3, 4, -100]], dtype="<i2")
    msg.fields = msg.fields[:2]  # no z: nothing to filter on
    np.testing.assert_allclose(points_from_pointcloud2(msg, -0.1, 0.1), [[1, 2], [3, 4]])


def test_pointcloud_data_as_array_and_ndarray():
    msg = cloud([[1, 2, 0]])
    msg.data = array.array("B", msg.data)
    np.testing.assert_allclose(points_from_pointcloud2(msg), [[1, 2]])
    msg.data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    np.testing.assert_allclose(points_from_pointcloud2(msg), [[1, 2]])


@pytest.mark.parametrize("mutate, words", [
    (lambda m: setattr(m, "width", 0), "no points"),
    (lambda m: setattr(m, "fields", [field("x", 0, 7), field("z", 8, 7)]), "no x / y"),
    (lambda m: setattr(m, "fields", [field("x", 0, 7), field("y", 4, 42)]), "unknown datatype 42"),
    (lambda m: setattr(m, "fields", [field("x", 0, 7), field("y", 10, 7)]), "beyond point_step"),
    (lambda m: setattr(m, "data", m.data[:-1]), "the layout needs"),
    (lambda m: setattr(m, "row_step", 5), "row_step"),
    (lambda m: setattr(m, "height", None), "layout"),
])
def test_garbage_pointclouds_are_refused(mutate, words):
    msg = cloud([[1, 2, 0], [3, 4, 0]])
    mutate(msg)
    with pytest.raises(InputError) as exc:
        points_from_pointcloud2(msg)
    assert words in str(exc.value)


# --- odometry, goal, stamps -----------------------------------------------------------------------


def yaw_quat(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def test_odometry_twist_is_rotated_from_the_body_frame():
    o = odometry_from_msg(odom(pos=(1, 2, 3), quat=yaw_quat(math.pi / 2), vel=(1.0, 0.5, 0.1)))
    assert o.yaw_rad == pytest.approx(math.pi / 2)
    # body x -> world +y, body y -> world -x
    np.testing.assert_allclose(o.velocity_mps, [-0.5, 1.0, 0.1], atol=1e-12)
    np.testing.assert_array_equal(o.position_m, [1, 2, 3])
    assert (o.frame_id, o.child_frame_id, o.stamp_s) == ("odom", "base_link", 100.0)


def test_odometry_uses_the_full_attitude():
    # Pitched nose-down by 90 degrees (about body y): forward body velocity is world -z.
    q = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))
    o = odometry_from_msg(odom(quat=q, vel=(1.0, 0.0, 0.0)))
    np.testing.assert_allclose(o.velocity_mps, [0.0, 0.0, -1.0], atol=1e-12)


def test_odometry_quaternion_is_normalised_within_tolerance():
    q = np.array(yaw_quat(0.3)) * 1.05
    o = odometry_from_msg(odom(quat=tuple(q)))
    assert o.yaw_rad == pytest.approx(0.3)
    np.testing.assert_allclose(o.rotation @ o.rotation.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("kwargs, words", [
    ({"pos": (np.nan, 0, 0)}, "pose.position has NaN"),
    ({"quat": (0, 0, 0, np.nan)}, "pose.orientation has NaN"),
    ({"vel": (0, np.inf, 0)}, "twist.linear has NaN"),
    ({"quat": (0, 0, 0, 0)}, "not a unit quaternion"),
    ({"quat": (0, 0, 0, 2)}, "not a unit quaternion"),
])
def test_garbage_odometry_is_refused(kwargs, words):
    with pytest.raises(InputError) as exc:
        odometry_from_msg(odom(**kwargs))
    assert words in str(exc.value)


def test_odometry_missing_parts():
    with pytest.raises(InputError, match="lacks"):
        odometry_from_msg(NS(header=NS()))
    m = odom()
    m.header.stamp = NS(sec=float("nan"), nanosec=0)
    with pytest.raises(InputError, match="stamp"):
        odometry_from_msg(m)


def test_goal():
    g = goal_from_pose(goal((1, 2, 3), frame="map"))
    np.testing.assert_array_equal(g.position_m, [1, 2, 3])
    assert g.frame_id == "map"
    with pytest.raises(InputError, match="NaN"):
        goal_from_pose(goal((1, np.nan, 3)))


def test_stamps():
    assert stamp_to_s(NS(sec=3, nanosec=500_000_000)) == 3.5
    assert stamp_to_s(NS(secs=3, nsecs=250_000_000)) == 3.25
    assert stamp_to_s(NS(to_sec=lambda: 7.0)) == 7.0
    assert stamp_to_s(2.5) == 2.5
    for bad in (None, object(), float("inf")):
        with pytest.raises(InputError):
            stamp_to_s(bad)


def test_quaternion_matrix_is_a_rotation():
    q = np.array([0.1, -0.3, 0.5, 0.8])
    q /= np.linalg.norm(q)
    R = quaternion_to_matrix(*q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_sensor_mount():
    pts = np.array([[1.0, 0.0], [0.0, 2.0]])
    assert SensorMount().to_body(pts) is pts
    out = SensorMount(0.2, -0.1, math.pi / 2).to_body(pts)
    np.testing.assert_allclose(out, [[0.2, 0.9], [-1.8, -0.1]], atol=1e-12)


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
    a = -math.pi + 2 * math.pi / n * np.arange(n)
    d = np.stack([np.cos(a), np.sin(a)], 1)
    c = np.asarray(center)
    b = d @ c
    disc = b * b - (c @ c - radius**2)
    hit = (disc >= 0) & (b > 0)
    r = np.full(n, np.inf)
    r[hit] = b[hit] - np.sqrt(disc[hit])
    return r.astype(np.float32)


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
    # reacts to 1e-16 input changes, so the reference takes the odometry as converted).
    o = odometry_from_msg(odom(100.0, pos=(1.0, 2.0, 0.5), quat=yaw_quat(yaw), vel=(0.8, 0.0, 0.0)))
    np.testing.assert_allclose(o.velocity_mps, [0.8 * math.cos(yaw), 0.8 * math.sin(yaw), 0.0], atol=1e-15)
    ref = BackupController().step(o.velocity_mps, [5.0, 4.0, 0.5],
                                  LaserScan(obstacle_ranges().astype(float), -math.pi, 2 * math.pi / 360, 0.1, 10.0),
                                  position_m=[1.0, 2.0, 0.5], yaw_rad=o.yaw_rad)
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
    loop.on_scan(scan(0.0, ranges=obstacle_ranges()), 100.0)
    assert "stamp is 0" in loop.tick(100.0).reason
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
                                  position_m=[1.0, 2.0, 0.5], yaw_rad=0.0)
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
    (CommandStatus.RECOVERY, common.DIAG_WARN, "recovery: inside"),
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


def test_common_imports_no_ros():
    import subprocess

    code = ("import sys, pcmpc.ros.common, pcmpc.ros; "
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
