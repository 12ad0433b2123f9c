"""ROS-free logic of the pcmpc ROS nodes: parameters, message conversion, the control loop.

Nothing here imports a ROS package. Messages are read by attribute name only (duck
typing), so the same functions take rclpy messages (ROS 2), rospy messages (ROS 1) and
the message objects of the ``rosbags`` reader (replay), and the tests feed them plain
stand-ins. The node files (:mod:`pcmpc.ros.ros2_node`, :mod:`pcmpc.ros.ros1_node`) only
create subscriptions, timers and publishers and copy numbers into messages.

Public API::

    # parameters (flat names: node parameters + the ControllerConfig tree with dots)
    ParamSpec, NODE_PARAMETERS, controller_parameter_specs(), parameter_specs()
    default_parameters() -> {name: value}               # ROS form: lists, floats, str
    default_params_yaml(node_name) -> str                # the defaults as a --params-file
    parse_parameters(values) -> ParsedParameters         # .node, .controller, .warnings
    load_params_file(path, node_name=None) -> {name: value}   # node: {ros__parameters: ...}
    flatten_parameters(nested) -> {name: value}
    NodeParams, ParameterError (a ValueError naming .parameter)

    # messages -> numpy / core types (raise InputError, a ValueError, on garbage)
    stamp_to_s(stamp) -> float
    scan_from_msg(msg, max_nan_fraction=1.0) -> pcmpc.LaserScan
    points_from_pointcloud2(msg, z_min_m=-inf, z_max_m=inf) -> (P, 2)
    odometry_from_msg(msg) -> OdometryState     # twist rotated from the child (body) frame
    goal_from_pose(msg) -> GoalState
    quaternion_to_matrix(x, y, z, w), yaw_from_matrix(R), yaw_quaternion(yaw)
    SensorMount(x_m, y_m, yaw_rad).to_body(points)

    # the loop the nodes run
    ControlLoop(parsed).on_scan / on_pointcloud / on_odometry / on_goal(msg, now_s) -> [LogEntry]
    ControlLoop.tick(now_s) -> TickResult       # command, path, diagnostics, log entries
    LogThrottle, LogEntry, Diagnostic, TickResult

Frames. ``world``: the odometry's ``header.frame_id`` (or the ``world_frame``
parameter); goals must be given in it. ``body``: the odometry's ``child_frame_id``;
the Odometry twist is expressed in it (REP 105 / nav_msgs convention) and is rotated
into world-aligned axes with the pose's orientation. The scan / cloud frame is the
sensor's, attached to the body, placed by the ``sensor_*`` parameters. The controller's
local frame is the body frame yawed only (x forward, y left, z up); roll and pitch are
ignored, as for any 2D-lidar avoidance. The command is world-aligned (MAVROS
``setpoint_velocity/cmd_vel``) or, with ``command_frame: body``, in that local frame.

Time. ``now_s`` is the node's clock (ROS time: wall or /clock). A message is stale when
it was *received* more than ``stale_timeout_s`` ago or, with ``check_header_stamps``,
when its header stamp differs from now by more than that. Stale, missing or rejected
input gives the zero-velocity (hover) command, never motion computed from old data.
"""

from __future__ import annotations

import array
import difflib
import math
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..cloud import LaserScan
from ..config import ControllerConfig
from ..controller import BackupController

__all__ = [
    "ParameterError",
    "InputError",
    "ParamSpec",
    "NODE_PARAMETERS",
    "IGNORED_PARAMETERS",
    "NodeParams",
    "ParsedParameters",
    "controller_parameter_specs",
    "parameter_specs",
    "default_parameters",
    "default_params_yaml",
    "flatten_parameters",
    "parse_parameters",
    "load_params_file",
    "stamp_to_s",
    "scan_from_msg",
    "points_from_pointcloud2",
    "OdometryState",
    "odometry_from_msg",
    "GoalState",
    "goal_from_pose",
    "quaternion_to_matrix",
    "yaw_from_matrix",
    "yaw_quaternion",
    "SensorMount",
    "LogEntry",
    "LogThrottle",
    "Diagnostic",
    "TickResult",
    "ControlLoop",
    "DIAG_OK",
    "DIAG_WARN",
    "DIAG_ERROR",
    "DIAG_STALE",
]

# diagnostic_msgs/DiagnosticStatus levels
DIAG_OK, DIAG_WARN, DIAG_ERROR, DIAG_STALE = 0, 1, 2, 3


class ParameterError(ValueError):
    """A parameter is unknown or invalid; ``parameter`` names it (None if several)."""

    def __init__(self, parameter: str | None, message: str):
        super().__init__(message)
        self.parameter = parameter


class InputError(ValueError):
    """A message cannot be used (garbage): the node logs it and hovers."""


# ---------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: flat name, kind (float, int, bool, str, float[]), default (ROS
    form), unit and meaning."""

    name: str
    kind: str
    default: Any
    unit: str
    description: str


NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("rate_hz", "float", 10.0, "Hz",
              "control timer rate; should be 1 / model.sample_time_s (the prediction step)"),
    ParamSpec("stale_timeout_s", "float", 0.5, "s",
              "scan / cloud / odometry older than this (by receipt, and by header stamp if "
              "check_header_stamps) gives the hover command"),
    ParamSpec("check_header_stamps", "bool", True, "-",
              "also judge staleness by header.stamp against the node clock (needs synchronised clocks)"),
    ParamSpec("scan_topic", "str", "scan", "-", "sensor_msgs/LaserScan input; empty string disables it"),
    ParamSpec("pointcloud_topic", "str", "", "-",
              "sensor_msgs/PointCloud2 input (x, y fields, z band below); empty string disables it"),
    ParamSpec("odom_topic", "str", "odom", "-", "nav_msgs/Odometry input (pose in world, twist in child frame)"),
    ParamSpec("goal_topic", "str", "goal", "-", "geometry_msgs/PoseStamped goal (waypoint), in the world frame"),
    ParamSpec("cmd_topic", "str", "cmd_vel", "-",
              "geometry_msgs/TwistStamped output (MAVROS: mavros/setpoint_velocity/cmd_vel)"),
    ParamSpec("path_topic", "str", "predicted_path", "-", "nav_msgs/Path output: the predicted trajectory, world frame"),
    ParamSpec("diagnostics_topic", "str", "/diagnostics", "-", "diagnostic_msgs/DiagnosticArray output, one status per tick"),
    ParamSpec("world_frame", "str", "", "-",
              "world frame id; empty: the odometry's header.frame_id (odometry in another frame is refused)"),
    ParamSpec("body_frame", "str", "", "-", "frame id of body-frame commands; empty: the odometry's child_frame_id"),
    ParamSpec("command_frame", "str", "world", "-",
              "world: world-aligned linear velocity (MAVROS convention); body: the yawed local frame"),
    ParamSpec("pointcloud_z_min_m", "float", -0.3, "m", "PointCloud2 points below this z (cloud frame) are ignored"),
    ParamSpec("pointcloud_z_max_m", "float", 0.3, "m", "PointCloud2 points above this z (cloud frame) are ignored"),
    ParamSpec("sensor_x_m", "float", 0.0, "m", "scan / cloud frame origin in the body frame, x (forward)"),
    ParamSpec("sensor_y_m", "float", 0.0, "m", "scan / cloud frame origin in the body frame, y (left)"),
    ParamSpec("sensor_yaw_rad", "float", 0.0, "rad", "scan / cloud frame yaw in the body frame"),
    ParamSpec("scan_max_nan_fraction", "float", 0.5, "-",
              "a scan with a larger fraction of NaN beams (REP 117: invalid) is refused as faulty"),
    ParamSpec("log_throttle_s", "float", 2.0, "s", "repeated warnings and errors are logged at most this often"),
    ParamSpec("warmup", "bool", True, "-", "solve one small problem at start-up (JIT compilation) before ticking"),
)

#: parameters the middleware declares itself (accepted, ignored)
IGNORED_PARAMETERS = ("use_sim_time", "start_type_description_service", "params_file")
_IGNORED_PREFIXES = ("qos_overrides.",)

_NODE_NAMES = {s.name for s in NODE_PARAMETERS}
_ALLOWED_INF = {"pointcloud_z_min_m", "pointcloud_z_max_m"}

# Meaning of the ControllerConfig fields, for the parameter table (docs/ros.md).
_CONTROLLER_DESCRIPTIONS = {
    "horizon_steps": "N, prediction steps (horizon N * model.sample_time_s)",
    "model.velocity_gain": "K_v of the velocity model v' = (K_v u - v) / tau_v",
    "model.time_constant_s": "tau_v of the velocity model",
    "model.sample_time_s": "T_s, prediction step (= control period)",
    "weights.state": "Q_x over [p, v] (6 diagonal or 36 row-major numbers)",
    "weights.input": "Q_u over u (3 diagonal or 9 row-major numbers)",
    "weights.input_rate": "Q_du over u_j - u_(j-1) (3 diagonal or 9 row-major numbers)",
    "limits.lower_mps": "lower bound of the velocity reference per local axis",
    "limits.upper_mps": "upper bound of the velocity reference per local axis",
    "safety.distance_m": "d_s, distance kept from every cloud point (horizontal)",
    "safety.fallback": "command when the solution is unusable: brake (deadbeat stop) or hover (u = 0)",
    "solver.method": "outer loop: penalty or alm",
    "solver.inner": "subproblem solver: projected_newton (Armijo on the penalised cost) or panoc (the paper's)",
    "solver.direction": ("Newton directions with exact curvature when positive definite (newton) or "
                         "Gauss-Newton (gauss_newton); lbfgs (the paper's, panoc only)"),
    "solver.tolerance": "inner solver's projected-gradient residual tolerance (last inner solve)",
    "solver.initial_tolerance": "first inner solve's tolerance",
    "solver.tolerance_update_factor": "inner tolerance factor per outer iteration",
    "solver.constraint_tolerance_m": "accepted violation of d_s",
    "solver.lbfgs_memory": "L-BFGS pairs",
    "solver.max_inner_iterations": "iteration cap per inner solve",
    "solver.max_outer_iterations": "penalty / ALM iteration cap",
    "solver.initial_penalty": "c_0",
    "solver.penalty_update_factor": "factor c grows by",
    "solver.max_penalty": "cap on c",
    "solver.time_budget_s": "wall-clock budget of one solve; must be < 1 / rate_hz",
    "solver.neighbor_margin_m": "skin of the neighbour lists (exact for any value)",
    "cloud.reduction_spacing_m": "spacing of the cloud thinning net (0: off); constraint imposed at d_s + this",
    "cloud.max_points": "larger clouds are refused",
}


def _unit_of(name: str) -> str:
    for suffix, unit in (("_mps", "m/s"), ("_m", "m"), ("_s", "s"), ("_hz", "Hz"), ("_rad", "rad")):
        if name.endswith(suffix):
            return unit
    return "-"


def _is_matrix(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(r, list) for r in value)


def _ros_form(value: Any) -> Any:
    """A plain-data config value as a ROS parameter: matrices as diagonal or row-major list."""
    if _is_matrix(value):
        arr = np.asarray(value, dtype=float)
        if np.array_equal(arr, np.diag(np.diag(arr))):
            return [float(x) for x in np.diag(arr)]
        return [float(x) for x in arr.reshape(-1)]
    if isinstance(value, list):
        return [float(x) for x in value]
    return value


def _kind_of(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    return "float[]"


def flatten_parameters(nested: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'safety': {'distance_m': 0.7}} -> {'safety.distance_m': 0.7} (ROS 1 param trees,
    YAML files). Keys already containing dots are kept."""
    out: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_parameters(value, name + "."))
        else:
            out[name] = value
    return out


def controller_parameter_specs(config: ControllerConfig | None = None) -> tuple[ParamSpec, ...]:
    """The ControllerConfig tree as flat parameters (derived from the dataclasses, so a new
    config field is a new parameter with no change here)."""
    plain = flatten_parameters((config or ControllerConfig()).to_dict())
    specs = []
    for name, value in plain.items():
        ros_value = _ros_form(value)
        specs.append(ParamSpec(name, _kind_of(ros_value), ros_value, _unit_of(name),
                               _CONTROLLER_DESCRIPTIONS.get(name, "see pcmpc.config")))
    return tuple(specs)


def parameter_specs() -> tuple[ParamSpec, ...]:
    """Every parameter of the nodes: node parameters, then the controller's."""
    return NODE_PARAMETERS + controller_parameter_specs()


def default_parameters() -> dict[str, Any]:
    """{name: default} in ROS form (what the nodes declare)."""
    return {s.name: s.default for s in parameter_specs()}


def default_params_yaml(node_name: str = "pcmpc_backup_controller") -> str:
    """Every parameter at its default, as a ROS 2 parameter file (``--params-file``)."""
    import yaml

    return yaml.safe_dump({node_name: {"ros__parameters": default_parameters()}}, sort_keys=False)


@dataclass(frozen=True)
class NodeParams:
    """Validated node parameters (see NODE_PARAMETERS for the meaning and units)."""

    rate_hz: float = 10.0
    stale_timeout_s: float = 0.5
    check_header_stamps: bool = True
    scan_topic: str = "scan"
    pointcloud_topic: str = ""
    odom_topic: str = "odom"
    goal_topic: str = "goal"
    cmd_topic: str = "cmd_vel"
    path_topic: str = "predicted_path"
    diagnostics_topic: str = "/diagnostics"
    world_frame: str = ""
    body_frame: str = ""
    command_frame: str = "world"
    pointcloud_z_min_m: float = -0.3
    pointcloud_z_max_m: float = 0.3
    sensor_x_m: float = 0.0
    sensor_y_m: float = 0.0
    sensor_yaw_rad: float = 0.0
    scan_max_nan_fraction: float = 0.5
    log_throttle_s: float = 2.0
    warmup: bool = True

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class ParsedParameters:
    """Result of :func:`parse_parameters`: node parameters, controller configuration, and
    warnings the node should log at start-up (non-fatal)."""

    node: NodeParams
    controller: ControllerConfig
    warnings: tuple[str, ...] = ()


def _plain(value: Any) -> Any:
    """ROS containers (array.array, tuple, numpy) to lists."""
    if isinstance(value, (array.array, tuple, np.ndarray)):
        return [_plain(x) for x in list(value)]
    if isinstance(value, list):
        return [_plain(x) for x in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _coerce_node(spec: ParamSpec, value: Any) -> Any:
    name = spec.name
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(name, f"parameter {name} must be true or false, got {value!r}")
        return value
    if spec.kind == "str":
        if not isinstance(value, str):
            raise ParameterError(name, f"parameter {name} must be a string, got {value!r}")
        return value
    if spec.kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(name, f"parameter {name} must be a number ({spec.unit}), got {value!r}")
        out = float(value)
        if math.isnan(out) or (math.isinf(out) and name not in _ALLOWED_INF):
            raise ParameterError(name, f"parameter {name} must be finite, got {value!r}")
        return out
    raise AssertionError(spec.kind)  # pragma: no cover


def _closest(name: str, names: Iterable[str]) -> str:
    match = difflib.get_close_matches(name, list(names), n=1, cutoff=0.6)
    return f"; did you mean {match[0]!r}?" if match else ""


def _ignored(name: str) -> bool:
    return name in IGNORED_PARAMETERS or name.startswith(_IGNORED_PREFIXES)


def parse_parameters(values: Mapping[str, Any]) -> ParsedParameters:
    """Validate flat parameters (missing ones take the defaults) into node parameters and a
    ControllerConfig. Raises ParameterError naming the parameter on an unknown name, a
    wrong type, a value the configuration refuses, or an inconsistent combination."""
    values = {str(k): _plain(v) for k, v in values.items()}
    ctrl_specs = {s.name: s for s in controller_parameter_specs()}
    known = _NODE_NAMES | set(ctrl_specs)
    for name in sorted(values):
        if name not in known and not _ignored(name):
            raise ParameterError(name, f"unknown parameter {name!r}{_closest(name, known)}")

    node_kwargs = {}
    for spec in NODE_PARAMETERS:
        node_kwargs[spec.name] = _coerce_node(spec, values.get(spec.name, spec.default))
    node = NodeParams(**node_kwargs)

    nested: dict[str, Any] = {}
    for name, spec in ctrl_specs.items():
        if name not in values:
            continue
        value = values[name]
        if spec.kind in ("float", "int") and isinstance(value, bool):
            raise ParameterError(name, f"parameter {name} must be a number, got {value!r}")
        if spec.kind == "float[]":
            if not isinstance(value, list):
                raise ParameterError(name, f"parameter {name} must be a list of numbers, got {value!r}")
            default_plain = flatten_parameters(ControllerConfig().to_dict())[name]
            if _is_matrix(default_plain):
                size = len(default_plain)
                if len(value) == size * size:
                    value = [value[i * size:(i + 1) * size] for i in range(size)]
                elif len(value) != size:
                    raise ParameterError(
                        name, f"parameter {name} must have {size} (diagonal) or {size * size} "
                              f"(row-major matrix) numbers, got {len(value)}")
        node_path = name.split(".")
        cursor = nested
        for part in node_path[:-1]:
            cursor = cursor.setdefault(part, {})
        cursor[node_path[-1]] = value
    try:
        controller = ControllerConfig.from_dict(nested)
    except ValueError as exc:
        message = str(exc)
        # The configuration names the field as owner.name (or owner ... name[i]): the
        # first parameter mentioned.
        hits = [(message.find(n), -len(n), n) for n in ctrl_specs if n in message]
        if not hits:
            owner = re.split(r"[^A-Za-z0-9_]", message, maxsplit=1)[0]
            hits = [(message.find(n.split(".")[-1]), 0, n) for n in ctrl_specs
                    if n.startswith(owner + ".") and re.search(rf"\b{re.escape(n.split('.')[-1])}\b", message)]
        parameter = min(hits)[2] if hits else None
        label = f"invalid parameter {parameter}" if parameter else "invalid parameters"
        raise ParameterError(parameter, f"{label}: {message}") from None

    # Cross-checks.
    if not node.rate_hz > 0:
        raise ParameterError("rate_hz", f"parameter rate_hz must be > 0, got {node.rate_hz!r}")
    if not node.stale_timeout_s > 0:
        raise ParameterError("stale_timeout_s", f"parameter stale_timeout_s must be > 0, got {node.stale_timeout_s!r}")
    if node.log_throttle_s < 0:
        raise ParameterError("log_throttle_s", f"parameter log_throttle_s must be >= 0, got {node.log_throttle_s!r}")
    if not 0.0 <= node.scan_max_nan_fraction <= 1.0:
        raise ParameterError("scan_max_nan_fraction",
                             f"parameter scan_max_nan_fraction must be in [0, 1], got {node.scan_max_nan_fraction!r}")
    if node.command_frame not in ("world", "body"):
        raise ParameterError("command_frame",
                             f"parameter command_frame must be 'world' or 'body', got {node.command_frame!r}")
    if not node.pointcloud_z_min_m < node.pointcloud_z_max_m:
        raise ParameterError("pointcloud_z_min_m",
                             f"parameter pointcloud_z_min_m ({node.pointcloud_z_min_m}) must be < "
                             f"pointcloud_z_max_m ({node.pointcloud_z_max_m})")
    if not node.scan_topic and not node.pointcloud_topic:
        raise ParameterError("scan_topic", "parameters scan_topic and pointcloud_topic are both empty: "
                                           "the controller needs at least one obstacle input")
    for name in ("odom_topic", "goal_topic", "cmd_topic"):
        if not getattr(node, name):
            raise ParameterError(name, f"parameter {name} must not be empty")
    budget = controller.solver.time_budget_s
    if budget >= node.period_s:
        raise ParameterError("solver.time_budget_s",
                             f"parameter solver.time_budget_s ({budget} s) must be shorter than the "
                             f"control period 1 / rate_hz ({node.period_s:.4g} s)")
    warnings = []
    ts = controller.model.sample_time_s
    if abs(node.rate_hz * ts - 1.0) > 0.2:
        warnings.append(f"rate_hz ({node.rate_hz} Hz) is not 1 / model.sample_time_s ({1.0 / ts:.4g} Hz): "
                        f"the prediction assumes one input per {ts} s")
    if node.stale_timeout_s < node.period_s:
        warnings.append(f"stale_timeout_s ({node.stale_timeout_s} s) is shorter than the control period "
                        f"({node.period_s:.4g} s): expect hover commands between messages")
    return ParsedParameters(node=node, controller=controller, warnings=tuple(warnings))


def load_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 style parameter file into flat parameters.

    The file maps node names (``pcmpc_backup_controller``, ``/ns/pcmpc_backup_controller``
    or the wildcard ``/**``) to ``{ros__parameters: {...}}``; nested maps are flattened with
    dots. The wildcard's entries come first, the node's own override them. With
    ``node_name`` None the file must hold exactly one node. Raises ParameterError naming
    the file.
    """
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ParameterError(None, f"{path}: cannot read parameter file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ParameterError(None, f"{path}: not valid YAML ({exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParameterError(None, f"{path}: expected 'node_name: {{ros__parameters: {{...}}}}', got {type(data).__name__}")
    keys = list(data)
    if node_name is None:
        own = [k for k in keys if k != "/**"]
        if len(own) > 1:
            raise ParameterError(None, f"{path}: holds several nodes {own}; name the node")
    else:
        base = node_name.strip("/").split("/")[-1]
        own = [k for k in keys if k != "/**" and str(k).strip("/").split("/")[-1] == base]
    out: dict[str, Any] = {}
    for key in (["/**"] if "/**" in data else []) + own:
        entry = data[key]
        if not isinstance(entry, dict) or "ros__parameters" not in entry:
            raise ParameterError(None, f"{path}: entry {key!r} must be a mapping with a 'ros__parameters' key")
        params = entry["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParameterError(None, f"{path}: {key}.ros__parameters must be a mapping")
        out.update(flatten_parameters(params))
    if node_name is not None and not own and "/**" not in data:
        raise ParameterError(None, f"{path}: no entry for node {node_name!r} (has {keys})")
    return out


# ---------------------------------------------------------------------------------------
# Messages
# ---------------------------------------------------------------------------------------


def stamp_to_s(stamp: Any) -> float:
    """builtin_interfaces/Time (sec, nanosec), rospy Time (secs, nsecs) or a number -> s."""
    if stamp is None:
        raise InputError("header.stamp is missing")
    if isinstance(stamp, (int, float)):
        out = float(stamp)
    elif hasattr(stamp, "sec") and hasattr(stamp, "nanosec"):
        out = float(stamp.sec) + 1e-9 * float(stamp.nanosec)
    elif hasattr(stamp, "secs") and hasattr(stamp, "nsecs"):
        out = float(stamp.secs) + 1e-9 * float(stamp.nsecs)
    elif hasattr(stamp, "to_sec"):
        out = float(stamp.to_sec())
    else:
        raise InputError(f"header.stamp of unknown type {type(stamp).__name__}")
    if not math.isfinite(out):
        raise InputError(f"header.stamp is not finite ({out})")
    return out


def _header(msg: Any, what: str) -> tuple[float, str]:
    """(stamp in s, frame_id) of a message's header; InputError if missing / not finite."""
    header = getattr(msg, "header", None)
    if header is None:
        raise InputError(f"{what} has no header")
    return stamp_to_s(getattr(header, "stamp", None)), str(getattr(header, "frame_id", ""))


def _field(msg: Any, name: str, what: str) -> float:
    try:
        value = float(getattr(msg, name))
    except (AttributeError, TypeError, ValueError):
        raise InputError(f"{what}.{name} is missing or not a number") from None
    return value


def scan_from_msg(msg: Any, max_nan_fraction: float = 1.0) -> LaserScan:
    """sensor_msgs/LaserScan -> pcmpc.LaserScan, refusing garbage with InputError.

    Refused: no beams; non-finite angle_min / angle_max / angle_increment / range_min;
    angle_increment <= 0; a ranges length off by more than one beam from
    (angle_max - angle_min) / angle_increment + 1 (drivers differ on whether angle_max is
    inclusive, hence the one beam); range_max < range_min or NaN; a fraction of NaN beams
    above ``max_nan_fraction``. Per REP 117, +inf and out-of-range beams are "no return"
    (dropped), NaN is an invalid measurement (dropped, counted), and -inf is "too close to
    measure": it becomes a return at range_min (an obstacle as close as can be).
    """
    try:
        ranges = np.asarray(_plain(msg.ranges), dtype=float).reshape(-1)
    except (AttributeError, TypeError, ValueError):
        raise InputError("scan.ranges is missing or not numbers") from None
    if ranges.size == 0:
        raise InputError("scan has no beams (ranges is empty)")
    a_min = _field(msg, "angle_min", "scan")
    a_max = _field(msg, "angle_max", "scan")
    inc = _field(msg, "angle_increment", "scan")
    r_min = _field(msg, "range_min", "scan")
    r_max = _field(msg, "range_max", "scan")
    for name, value in (("angle_min", a_min), ("angle_max", a_max), ("angle_increment", inc), ("range_min", r_min)):
        if not math.isfinite(value):
            raise InputError(f"scan.{name} is not finite ({value})")
    if math.isnan(r_max):
        raise InputError("scan.range_max is NaN")
    if not inc > 0.0:
        raise InputError(f"scan.angle_increment must be > 0, got {inc}")
    if r_min < 0.0 or r_max < r_min:
        raise InputError(f"scan range limits are inconsistent (range_min {r_min}, range_max {r_max})")
    expected = (a_max - a_min) / inc + 1.0
    if abs(ranges.size - expected) > 1.0 + 1e-6:
        raise InputError(
            f"scan has {ranges.size} ranges but angle_min {a_min:.6g}, angle_max {a_max:.6g}, "
            f"angle_increment {inc:.6g} imply {expected:.1f} beams")
    nan = np.isnan(ranges)
    n_nan = int(np.count_nonzero(nan))
    if n_nan > max_nan_fraction * ranges.size:
        raise InputError(
            f"scan has {n_nan} of {ranges.size} beams NaN ({100.0 * n_nan / ranges.size:.0f} % > "
            f"scan_max_nan_fraction {100.0 * max_nan_fraction:.0f} %): sensor fault?")
    ranges = np.where(np.isneginf(ranges), r_min, ranges)
    return LaserScan(ranges_m=ranges, angle_min_rad=a_min, angle_increment_rad=inc,
                     range_min_m=r_min, range_max_m=r_max)


# sensor_msgs/PointField datatypes
_POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def _buffer(data: Any) -> np.ndarray:
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).view(np.uint8).reshape(-1)
    if isinstance(data, (bytes, bytearray, memoryview, array.array)):
        return np.frombuffer(data, dtype=np.uint8)
    if isinstance(data, str):  # rospy under Python 2 semantics; harmless here
        return np.frombuffer(data.encode("latin-1"), dtype=np.uint8)
    return np.asarray(list(data), dtype=np.uint8)


def points_from_pointcloud2(msg: Any, z_min_m: float = -math.inf, z_max_m: float = math.inf) -> np.ndarray:
    """sensor_msgs/PointCloud2 -> (P, 2) float64 x, y in the cloud frame.

    Reads the x, y (and z, if present) fields at their offsets and datatypes, row by row
    (row_step), either endianness. Points with a non-finite coordinate are dropped (the
    organised-cloud convention for "no return"); with a z field, points outside
    [z_min_m, z_max_m] are dropped. Refused with InputError: no points (width * height = 0),
    missing x / y, an unknown datatype, a field beyond point_step, or data shorter than
    the layout needs.
    """
    try:
        height, width = int(msg.height), int(msg.width)
        point_step, row_step = int(msg.point_step), int(msg.row_step)
        fields = list(msg.fields)
        bigendian = bool(msg.is_bigendian)
    except (AttributeError, TypeError, ValueError):
        raise InputError("pointcloud layout (height, width, point_step, row_step, fields) is missing or malformed") from None
    if height * width <= 0:
        raise InputError(f"pointcloud has no points (height {height}, width {width})")
    byfield = {}
    for f in fields:
        byfield[str(f.name)] = f
    if "x" not in byfield or "y" not in byfield:
        raise InputError(f"pointcloud has no x / y fields (fields: {sorted(byfield)})")
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z"):
        f = byfield.get(name)
        if f is None:
            continue
        code = _POINTFIELD_DTYPES.get(int(f.datatype))
        if code is None:
            raise InputError(f"pointcloud field {name} has unknown datatype {f.datatype}")
        dt = np.dtype(code).newbyteorder(">" if bigendian else "<")
        if int(f.offset) + dt.itemsize > point_step:
            raise InputError(f"pointcloud field {name} (offset {f.offset}) lies beyond point_step {point_step}")
        names.append(name)
        formats.append(dt)
        offsets.append(int(f.offset))
    if row_step < width * point_step:
        raise InputError(f"pointcloud row_step {row_step} < width {width} x point_step {point_step}")
    buf = _buffer(msg.data)
    need = (height - 1) * row_step + width * point_step
    if buf.size < need:
        raise InputError(f"pointcloud data has {buf.size} bytes, the layout needs {need}")
    rec = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    rows = [np.frombuffer(buf, dtype=rec, count=width, offset=r * row_step) for r in range(height)]
    pts = np.concatenate(rows) if len(rows) > 1 else rows[0]
    x = pts["x"].astype(float)
    y = pts["y"].astype(float)
    keep = np.isfinite(x) & np.isfinite(y)
    if "z" in names:
        z = pts["z"].astype(float)
        with np.errstate(invalid="ignore"):
            keep &= np.isfinite(z) & (z >= z_min_m) & (z <= z_max_m)
    return np.ascontiguousarray(np.column_stack((x[keep], y[keep])))


def quaternion_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w) (frame-to-parent)."""
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def yaw_from_matrix(R: np.ndarray) -> float:
    """Heading of the body x axis projected on the horizontal plane (rad)."""
    return math.atan2(R[1, 0], R[0, 0])


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


@dataclass(frozen=True)
class OdometryState:
    """What the controller needs from nav_msgs/Odometry.

    position_m (3,) world frame; rotation (3, 3) body-to-world; yaw_rad; velocity_mps (3,)
    world-aligned (the child-frame twist rotated by ``rotation``); frame ids; stamp_s.
    """

    position_m: np.ndarray
    rotation: np.ndarray
    yaw_rad: float
    velocity_mps: np.ndarray
    frame_id: str
    child_frame_id: str
    stamp_s: float


#: accepted |q| - 1 before normalising: float32 rounding is ~1e-7, a 10 % error is a bug
QUATERNION_NORM_TOLERANCE = 0.1


def odometry_from_msg(msg: Any) -> OdometryState:
    """nav_msgs/Odometry -> OdometryState. The twist is in the child (body) frame
    (nav_msgs convention) and is rotated into world-aligned axes. Refused with InputError:
    NaN / inf in position, orientation or linear twist; an orientation whose norm is off
    by more than QUATERNION_NORM_TOLERANCE (e.g. the all-zero quaternion)."""
    try:
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        v = msg.twist.twist.linear
    except AttributeError:
        raise InputError("odometry message lacks pose.pose / twist.twist") from None
    pos = np.array([_field(p, "x", "odometry.pose.position"), _field(p, "y", "odometry.pose.position"),
                    _field(p, "z", "odometry.pose.position")])
    quat = np.array([_field(q, n, "odometry.pose.orientation") for n in ("x", "y", "z", "w")])
    vel = np.array([_field(v, n, "odometry.twist.linear") for n in ("x", "y", "z")])
    for what, arr in (("pose.position", pos), ("pose.orientation", quat), ("twist.linear", vel)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"odometry {what} has NaN or inf: {arr.tolist()}")
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InputError(f"odometry pose.orientation is not a unit quaternion (norm {norm:.3g})")
    quat /= norm
    R = quaternion_to_matrix(*quat)
    stamp, frame_id = _header(msg, "odometry")
    return OdometryState(
        position_m=pos, rotation=R, yaw_rad=yaw_from_matrix(R), velocity_mps=R @ vel,
        frame_id=frame_id, child_frame_id=str(getattr(msg, "child_frame_id", "")), stamp_s=stamp,
    )


@dataclass(frozen=True)
class GoalState:
    """geometry_msgs/PoseStamped goal: position (3,) in ``frame_id``; stamp_s."""

    position_m: np.ndarray
    frame_id: str
    stamp_s: float


def goal_from_pose(msg: Any) -> GoalState:
    """geometry_msgs/PoseStamped -> GoalState (orientation unused). InputError on NaN/inf."""
    try:
        p = msg.pose.position
    except AttributeError:
        raise InputError("goal message lacks pose.position") from None
    pos = np.array([_field(p, n, "goal.pose.position") for n in ("x", "y", "z")])
    if not np.all(np.isfinite(pos)):
        raise InputError(f"goal pose.position has NaN or inf: {pos.tolist()}")
    stamp, frame_id = _header(msg, "goal")
    return GoalState(position_m=pos, frame_id=frame_id, stamp_s=stamp)


@dataclass(frozen=True)
class SensorMount:
    """Pose of the scan / cloud frame in the body frame (planar): x_m, y_m, yaw_rad."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0

    def to_body(self, points: np.ndarray) -> np.ndarray:
        """(P, 2) sensor-frame points -> (P, 2) body-frame points."""
        if self.x_m == 0.0 and self.y_m == 0.0 and self.yaw_rad == 0.0:
            return points
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        R = np.array([[c, -s], [s, c]])
        return np.ascontiguousarray(points @ R.T + np.array([self.x_m, self.y_m]))


# ---------------------------------------------------------------------------------------
# Logging, diagnostics
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LogEntry:
    """A line the node should log: level is 'debug', 'info', 'warn' or 'error'."""

    level: str
    message: str


class LogThrottle:
    """At most one entry per key per ``period_s`` (the first one always passes)."""

    def __init__(self, period_s: float):
        self.period_s = float(period_s)
        self._last: dict[str, float] = {}

    def allow(self, key: str, now_s: float) -> bool:
        last = self._last.get(key)
        if last is not None and now_s - last < self.period_s and now_s >= last:
            return False
        self._last[key] = now_s
        return True

    def forget(self, key: str) -> None:
        self._last.pop(key, None)


@dataclass(frozen=True)
class Diagnostic:
    """One diagnostic_msgs/DiagnosticStatus: level (DIAG_*), name, message, key/values."""

    level: int
    name: str
    message: str
    values: dict[str, str]


@dataclass(frozen=True)
class TickResult:
    """What one control period publishes.

    command_mps (3,): the velocity to send, in ``command_frame_id`` (world-aligned unless
    command_frame is body); velocity_world_mps / velocity_body_mps (3,) both forms.
    hover: True when the zero command is sent because input is missing, stale or refused,
    or the controller raised (``reason`` says why). Otherwise the command is the
    controller's, whatever its status: the CommandStatus value ('optimal',
    'safe_suboptimal', 'recovery', 'fallback' = the configured brake / hover, with the
    controller's reason in ``reason``); status is 'hover' for the node's own hover. path_m (K, 3): predicted positions, world frame
    (empty on hover); path_yaw_rad: orientation given to the path poses. frame ids for the
    command and the path. diagnostic; logs: throttled entries to log now.
    """

    command_mps: np.ndarray
    velocity_world_mps: np.ndarray
    velocity_body_mps: np.ndarray
    command_frame_id: str
    hover: bool
    reason: str
    status: str
    path_m: np.ndarray
    path_frame_id: str
    path_yaw_rad: float
    diagnostic: Diagnostic
    logs: list[LogEntry] = field(default_factory=list)


@dataclass
class _Slot:
    """Latest message of one input stream."""

    value: Any = None
    error: str | None = None
    receipt_s: float | None = None
    stamp_s: float | None = None
    frame_id: str = ""
    received: int = 0
    rejected: int = 0


# ---------------------------------------------------------------------------------------
# The control loop
# ---------------------------------------------------------------------------------------


class ControlLoop:
    """Latest inputs -> one command per tick. Thread-safe (rospy runs callbacks and timers
    on separate threads); all ROS-free.

    >>> loop = ControlLoop(parse_parameters({}))
    >>> res = loop.tick(0.0)   # nothing received yet
    >>> res.hover, res.command_mps.tolist()
    (True, [0.0, 0.0, 0.0])
    """

    DIAG_NAME = "pcmpc: backup controller"

    def __init__(self, parsed: ParsedParameters, controller: BackupController | None = None):
        self.params = parsed.node
        self.config = parsed.controller
        self.controller = controller if controller is not None else BackupController(self.config)
        self.mount = SensorMount(self.params.sensor_x_m, self.params.sensor_y_m, self.params.sensor_yaw_rad)
        self.throttle = LogThrottle(self.params.log_throttle_s)
        self._lock = threading.Lock()
        self._scan = _Slot()
        self._cloud = _Slot()
        self._odom = _Slot()
        self._goal = _Slot()
        self._pending: list[LogEntry] = []
        self._bad: set[str] = set()  # streams whose last message was refused (for the recovery note)
        self.ticks = 0
        self.hover_ticks = 0

    # -- inputs ---------------------------------------------------------------------------

    def warmup(self) -> float:
        """Solve one small problem (compiles the kernels on a cold cache); returns seconds."""
        import time

        t0 = time.perf_counter()
        self.controller.step(velocity_mps=[0.0, 0.0, 0.0], waypoint=[1.0, 0.0, 0.0],
                             cloud=np.array([[2.0, 0.5], [2.0, -0.5]]), position_m=[0.0, 0.0, 0.0])
        self.controller.reset()
        return time.perf_counter() - t0

    def _store(self, slot: _Slot, key: str, label: str, topic: str, now_s: float, parse) -> list[LogEntry]:
        logs: list[LogEntry] = []
        with self._lock:
            slot.received += 1
            slot.receipt_s = float(now_s)
            try:
                value, stamp_s, frame_id = parse()
            except InputError as exc:
                slot.value, slot.error, slot.stamp_s = None, str(exc), None
                slot.rejected += 1
                self._bad.add(key)
                if self.throttle.allow(f"{key}.rejected", now_s):
                    logs.append(LogEntry("error", f"{label} on '{topic}' refused ({slot.rejected} so far): {exc}; "
                                                  f"sending the hover command"))
                return logs
            slot.value, slot.error, slot.stamp_s, slot.frame_id = value, None, stamp_s, frame_id
            if key in self._bad:
                self._bad.discard(key)
                self.throttle.forget(f"{key}.rejected")
                logs.append(LogEntry("info", f"{label} on '{topic}' valid again"))
        return logs

    def on_scan(self, msg: Any, now_s: float) -> list[LogEntry]:
        """A sensor_msgs/LaserScan arrived (at node time now_s)."""
        def parse():
            scan = scan_from_msg(msg, self.params.scan_max_nan_fraction)
            stamp, frame_id = _header(msg, "scan")
            return self.mount.to_body(scan.to_points()), stamp, frame_id
        return self._store(self._scan, "scan", "scan", self.params.scan_topic, now_s, parse)

    def on_pointcloud(self, msg: Any, now_s: float) -> list[LogEntry]:
        """A sensor_msgs/PointCloud2 arrived."""
        def parse():
            pts = points_from_pointcloud2(msg, self.params.pointcloud_z_min_m, self.params.pointcloud_z_max_m)
            stamp, frame_id = _header(msg, "pointcloud")
            return self.mount.to_body(pts), stamp, frame_id
        return self._store(self._cloud, "pointcloud", "point cloud", self.params.pointcloud_topic, now_s, parse)

    def on_odometry(self, msg: Any, now_s: float) -> list[LogEntry]:
        """A nav_msgs/Odometry arrived."""
        def parse():
            odom = odometry_from_msg(msg)
            world = self.params.world_frame
            if world and odom.frame_id and odom.frame_id != world:
                raise InputError(f"odometry is in frame '{odom.frame_id}' but world_frame is '{world}'")
            return odom, odom.stamp_s, odom.frame_id
        return self._store(self._odom, "odom", "odometry", self.params.odom_topic, now_s, parse)

    def on_goal(self, msg: Any, now_s: float) -> list[LogEntry]:
        """A geometry_msgs/PoseStamped goal arrived (kept until the next one)."""
        def parse():
            goal = goal_from_pose(msg)
            return goal, goal.stamp_s, goal.frame_id
        previous = self._goal.value
        logs = self._store(self._goal, "goal", "goal", self.params.goal_topic, now_s, parse)
        goal = self._goal.value
        if goal is not None and (previous is None or previous.frame_id != goal.frame_id
                                 or not np.array_equal(previous.position_m, goal.position_m)):
            g = goal.position_m
            logs.append(LogEntry("info", f"new goal ({g[0]:.2f}, {g[1]:.2f}, {g[2]:.2f}) in '{goal.frame_id}'"))
        return logs

    # -- the tick -------------------------------------------------------------------------

    def _problem(self, slot: _Slot, key: str, label: str, topic: str, now_s: float) -> tuple[int, str] | None:
        """None if the stream is usable now, else (diagnostic level, reason)."""
        timeout = self.params.stale_timeout_s
        if slot.received == 0:
            return DIAG_STALE, f"waiting for {label} on '{topic}'"
        if slot.error is not None:
            return DIAG_ERROR, f"{label} refused: {slot.error}"
        age = now_s - slot.receipt_s
        if age > timeout:
            return DIAG_STALE, f"no {label} for {age:.2f} s (stale_timeout_s {timeout} s)"
        if self.params.check_header_stamps and key != "goal":
            stamp_age = now_s - slot.stamp_s
            if abs(stamp_age) > timeout:
                when = "old" if stamp_age > 0 else "in the future"
                hint = " (stamp is 0: unset by the driver?)" if slot.stamp_s == 0.0 else ""
                return DIAG_STALE, (f"{label} header stamp is {abs(stamp_age):.2f} s {when} (stale_timeout_s "
                                    f"{timeout} s){hint}; clocks out of sync? see check_header_stamps")
        return None

    def _world_frame(self) -> str:
        if self.params.world_frame:
            return self.params.world_frame
        return self._odom.frame_id or "odom"

    def _hover(self, now_s: float, level: int, reason: str, key: str, logs: list[LogEntry],
               values: dict[str, str] | None = None, status: str = "hover") -> TickResult:
        self.controller.reset()  # next solve starts from rest: no stale warm start / last input
        self.hover_ticks += 1
        log_level = "warn" if level in (DIAG_STALE, DIAG_WARN) else "error"
        if level == DIAG_ERROR and key in ("scan", "pointcloud", "odom", "goal"):
            pass  # the refusal itself was logged when the message arrived
        elif self.throttle.allow(f"hover.{key}", now_s):
            logs.append(LogEntry(log_level, f"hovering: {reason}"))
        zero = np.zeros(3)
        vals = {"status": status, "reason": reason, "command_mps": "0 0 0"}
        vals.update(values or {})
        world = self._world_frame()
        return TickResult(
            command_mps=zero, velocity_world_mps=zero.copy(), velocity_body_mps=zero.copy(),
            command_frame_id=world if self.params.command_frame == "world" else self._body_frame(),
            hover=True, reason=reason, status=status, path_m=np.zeros((0, 3)), path_frame_id=world,
            path_yaw_rad=0.0, diagnostic=Diagnostic(level, self.DIAG_NAME, f"hover: {reason}", vals), logs=logs,
        )

    def _body_frame(self) -> str:
        if self.params.body_frame:
            return self.params.body_frame
        odom = self._odom.value
        return (odom.child_frame_id if odom is not None and odom.child_frame_id else "base_link")

    def tick(self, now_s: float) -> TickResult:
        """One control period at node time ``now_s``: the command to publish, the predicted
        path, the diagnostic, and what to log. Never raises for bad input."""
        with self._lock:
            self.ticks += 1
            logs: list[LogEntry] = []
            p = self.params
            streams = [(self._odom, "odom", "odometry", p.odom_topic)]
            if p.scan_topic:
                streams.append((self._scan, "scan", "scan", p.scan_topic))
            if p.pointcloud_topic:
                streams.append((self._cloud, "pointcloud", "point cloud", p.pointcloud_topic))
            for slot, key, label, topic in streams:
                problem = self._problem(slot, key, label, topic, now_s)
                if problem is not None:
                    return self._hover(now_s, problem[0], problem[1], key, logs)
            if self._goal.received == 0:
                return self._hover(now_s, DIAG_OK, f"no goal yet on '{p.goal_topic}'", "nogoal", logs)
            if self._goal.error is not None:
                return self._hover(now_s, DIAG_ERROR, f"goal refused: {self._goal.error}", "goal", logs)
            odom: OdometryState = self._odom.value
            goal: GoalState = self._goal.value
            world = self._world_frame()
            if goal.frame_id and goal.frame_id != world:
                return self._hover(now_s, DIAG_ERROR, f"goal is in frame '{goal.frame_id}', odometry / world in "
                                                      f"'{world}': transform the goal first", "goalframe", logs)
            parts = [slot.value for slot, key, _, _ in streams if key != "odom"]
            cloud = np.concatenate(parts) if len(parts) > 1 else parts[0]
            try:
                cmd = self.controller.step(velocity_mps=odom.velocity_mps, waypoint=goal.position_m, cloud=cloud,
                                           position_m=odom.position_m, yaw_rad=odom.yaw_rad)
            except Exception as exc:  # noqa: BLE001 - the node must keep running and hover
                return self._hover(now_s, DIAG_ERROR, f"controller error: {type(exc).__name__}: {exc}",
                                   "controller", logs)
            nearest = float(np.sqrt(np.min(np.sum(cloud * cloud, axis=1)))) if cloud.shape[0] else math.inf
            solve = cmd.solve
            values = {
                "status": cmd.status.value,
                "solver_status": getattr(solve.status, "value", str(solve.status)),
                "solve_time_ms": f"{1e3 * solve.solve_time_s:.3f}",
                "max_violation_m": f"{solve.max_violation_m:.4f}",
                "inner_iterations": str(solve.inner_iterations),
                "outer_iterations": str(solve.outer_iterations),
                "cloud_points": str(int(cloud.shape[0])),
                "nearest_point_m": f"{nearest:.3f}",
                "safety_distance_m": f"{self.config.safety.distance_m:g}",
                "odom_age_s": f"{now_s - self._odom.receipt_s:.3f}",
            }
            reason = str(getattr(cmd, "fallback_reason", "") or "")
            if hasattr(cmd, "predicted_violation_m"):
                values["predicted_violation_m"] = f"{cmd.predicted_violation_m:.4f}"
            if reason:
                values["reason"] = reason
            v_world = np.asarray(cmd.velocity_mps, dtype=float)
            v_body = np.asarray(cmd.velocity_local_mps, dtype=float)
            command = v_world if p.command_frame == "world" else v_body
            values["command_mps"] = " ".join(f"{x:.4f}" for x in command)
            c, s = math.cos(odom.yaw_rad), math.sin(odom.yaw_rad)
            Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            path = odom.position_m + np.asarray(cmd.predicted_positions_m) @ Rz.T
            status_value = getattr(cmd.status, "value", str(cmd.status))
            if status_value == "optimal":
                level, message = DIAG_OK, "optimal"
            elif status_value == "safe_suboptimal":
                level, message = DIAG_OK, "safe (suboptimal)"
            elif status_value == "recovery":
                level, message = DIAG_WARN, f"recovery: {reason or 'inside the safety distance, moving out'}"
            elif status_value == "fallback":
                kind = getattr(getattr(self.config.safety, "fallback", None), "value", "stop")
                level, message = DIAG_ERROR, f"fallback ({kind}): {reason or 'solver failed'}"
            else:  # a status this node does not know yet
                level, message = DIAG_WARN, f"{status_value}: {reason}"
            if level != DIAG_OK and self.throttle.allow(f"status.{status_value}", now_s):
                logs.append(LogEntry("warn" if level == DIAG_WARN else "error", f"controller {message}"))
            speed = float(np.linalg.norm(v_world))
            diag = Diagnostic(level, self.DIAG_NAME, f"{message}: {speed:.2f} m/s, nearest point {nearest:.2f} m",
                              values)
            return TickResult(
                command_mps=command.copy(), velocity_world_mps=v_world.copy(), velocity_body_mps=v_body.copy(),
                command_frame_id=world if p.command_frame == "world" else self._body_frame(),
                hover=False, reason=reason, status=status_value, path_m=path, path_frame_id=world,
                path_yaw_rad=odom.yaw_rad, diagnostic=diag, logs=logs,
            )

    def stats(self) -> dict[str, int]:
        """Counters: ticks, hover ticks, messages received / refused per stream."""
        with self._lock:
            out = {"ticks": self.ticks, "hover_ticks": self.hover_ticks}
            for key, slot in (("scan", self._scan), ("pointcloud", self._cloud), ("odom", self._odom),
                              ("goal", self._goal)):
                out[f"{key}_received"] = slot.received
                out[f"{key}_rejected"] = slot.rejected
            return out


