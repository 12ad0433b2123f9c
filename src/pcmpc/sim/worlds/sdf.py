"""Gazebo SDF worlds and models: the collision geometry of every model, extruded to the plane.

A Gazebo SDF file (``.world``/``.sdf``): the ``<collision>`` geometry of every ``<model>`` of
the ``<world>`` (or of a bare ``<model>`` file), nested models and included
(``<include>``) models too, poses composed model ∘ link ∘ collision in full 3D. A ``box`` whose
rotated axes keep one axis vertical (within ``tilt_tolerance_rad``; e.g. a panel stood
up by roll = π/2) becomes a rectangle, a ``cylinder`` with a vertical axis a circle; the
z-extent comes from the pose and size. An ``<include>``'s ``<pose>`` replaces the
included model's own pose. ``plane`` and ``empty`` geometry are ignored. Other
geometry (mesh, sphere, capsule, polyline, heightmap...) and tilted boxes/cylinders raise
:class:`WorldFileError` naming the file, model and geometry, or with
``unsupported_geometry="skip"`` are skipped with a :class:`WorldFileWarning`. A
``<state>`` block's model poses override the models' own poses (saved worlds).
``<include><uri>model://NAME</uri>`` is looked up, in the folder of the including file,
the world file's folder, then each of ``model_paths``, as ``NAME/model.config`` (its
``<sdf>`` entry), ``NAME/model.sdf``, ``NAME.sdf``, and finally any ``*.sdf`` file of that
folder whose top-level ``<model name="NAME">`` matches. ``sun`` and ``ground_plane`` (the
stock Gazebo light and floor, no obstacle geometry) are skipped when not found; any other
unresolved include raises, or warns with ``missing_models="skip"``. Pose attributes
``frame``/``relative_to`` other than empty (or ``__model__`` on a link) are refused
(frame graphs are not supported); ``degrees="true"`` and ``rotation_format="quat_xyzw"``
are honoured. Every model is kept at its pose, static or not (``static_only=True`` keeps
only ``<static>`` ones); joints are ignored.

Actors (``<actor>``) become moving obstacles (:mod:`.moving`): the waypoints of every
``<script><trajectory>`` (in order of their ``id``, each one's ``<time>`` counted from its
own start, played one after the other) give a piecewise linear path of the actor's (x, y,
yaw) — waypoint poses are taken in the world frame. ``<delay_start>`` (default 0 s) holds
the first pose that long; ``<loop>`` (default true, as in SDF) repeats the whole script;
with ``<auto_start>false</auto_start>`` the actor waits for a trigger that never comes in
this simulator, so it stays at its first pose (with a warning). Gazebo classic
interpolates between waypoints with a spline; linear interpolation differs from it only
at the corners, and not at all on straight segments. The shape comes from the actor's
first ``<collision>``: a vertical cylinder is a disc of its radius, a box an oriented
box, otherwise (or with no collision, as is usual for animated people) a disc of
``actor_radius_m`` (default :data:`PERSON_RADIUS_M` = 0.25 m, a walking adult's
half-shoulder width plus arm swing; the README of the pedestrian data gives 0.2-0.3 m).
An actor without a scripted trajectory (e.g. moved by a plugin) is skipped with a warning.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from ._files import existing_file
from .geometry import rectangle
from .moving import Box, Disc, MovingObstacle, WaypointPath
from .types import World, WorldFileError, WorldFileWarning

__all__ = ["load_sdf_world", "PERSON_RADIUS_M"]

#: Default disc radius of an actor without collision geometry (metres).
PERSON_RADIUS_M = 0.25

# SDF includes of these stock Gazebo models carry no obstacle geometry (a light, a plane).
_GEOMETRY_FREE_MODELS = frozenset({"sun", "ground_plane"})


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """SDF/URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _quat_rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass
class _SdfContext:
    """Mutable state of one load_sdf_world call (never shared between calls)."""

    world_file: Path
    model_paths: tuple[Path, ...]
    missing_models: str
    unsupported: str
    static_only: bool
    cos_tilt: float
    circles: list = field(default_factory=list)
    circle_z: list = field(default_factory=list)
    polygons: list = field(default_factory=list)
    polygon_z: list = field(default_factory=list)
    moving: list = field(default_factory=list)
    actor_radius_m: float = PERSON_RADIUS_M
    name_index: dict = field(default_factory=dict)
    stack: list = field(default_factory=list)
    warned: set = field(default_factory=set)

    def skip(self, file: Path, message: str, option: str) -> None:
        setting = self.unsupported if option == "unsupported_geometry" else self.missing_models
        if setting == "skip":
            # One warning per distinct problem: a model included 40 times is one issue.
            if (file, message) not in self.warned:
                self.warned.add((file, message))
                warnings.warn(f"{file}: skipped: {message}", WorldFileWarning, stacklevel=4)
        else:
            raise WorldFileError(file, f"{message} (pass {option}='skip' to skip it with a warning)")


def _parse_xml(file: Path) -> ET.Element:
    try:
        return ET.parse(file).getroot()
    except ET.ParseError as exc:
        raise WorldFileError(file, f"invalid XML: {exc}") from None
    except OSError as exc:
        raise WorldFileError(file, f"cannot read: {exc}") from None


def _pose(elem: ET.Element, file: Path, where: str, parent_frame: str = "") -> np.ndarray | None:
    """The 4x4 transform of ``elem``'s ``<pose>`` child (None when absent), relative to the
    parent frame; ``parent_frame`` is an explicit name of that frame that is also accepted
    (``__model__`` for a link)."""
    pe = elem.find("pose")
    if pe is None:
        return None
    for attr in ("frame", "relative_to"):
        ref = pe.get(attr)
        if ref not in (None, "", parent_frame or ""):
            raise WorldFileError(
                file, f"{where}: <pose {attr}='{ref}'> is not supported (only poses relative to the parent)"
            )
    try:
        vals = [float(v) for v in (pe.text or "").split()]
    except ValueError:
        raise WorldFileError(file, f"{where}: <pose> must hold numbers, got {pe.text!r}") from None
    quat = pe.get("rotation_format", "euler_rpy") == "quat_xyzw"
    if not vals:
        vals = [0.0] * (7 if quat else 6)
    if len(vals) != (7 if quat else 6) or not all(math.isfinite(v) for v in vals):
        layout = "x y z qx qy qz qw" if quat else "x y z roll pitch yaw"
        raise WorldFileError(file, f"{where}: <pose> must hold {layout} (finite), got {pe.text!r}")
    t = np.eye(4)
    t[:3, 3] = vals[:3]
    if quat:
        t[:3, :3] = _quat_rotation(*vals[3:])
    else:
        ang = vals[3:]
        if pe.get("degrees", "false").strip().lower() in ("true", "1"):
            ang = [math.radians(a) for a in ang]
        t[:3, :3] = _rotation(*ang)
    return t


def _positive_floats(elem: ET.Element | None, count: int, file: Path, where: str) -> list[float]:
    if elem is None:
        raise WorldFileError(file, f"{where}: missing")
    try:
        vals = [float(v) for v in (elem.text or "").split()]
    except ValueError:
        vals = []
    if len(vals) != count or not all(math.isfinite(v) and v > 0 for v in vals):
        raise WorldFileError(file, f"{where}: must be {count} positive number(s), got {elem.text!r}")
    return vals


def _bool_text(elem: ET.Element | None) -> bool:
    return elem is not None and (elem.text or "").strip().lower() in ("1", "true")


def _add_geometry(ctx: _SdfContext, geom: ET.Element, t: np.ndarray, file: Path, where: str) -> None:
    shapes = [c for c in geom if isinstance(c.tag, str)]
    if not shapes:
        return
    shape = shapes[0]
    kind = shape.tag
    if kind in ("plane", "empty"):
        return
    rot = t[:3, :3]
    c = t[:3, 3]
    vertical = np.abs(rot[2, :])  # |cos| of each local axis with world z
    if kind == "box":
        size = np.array(_positive_floats(shape.find("size"), 3, file, f"{where}: <box><size>"))
        k = int(np.argmax(vertical))
        if vertical[k] < ctx.cos_tilt:
            msg = f"{where}: box is tilted (no axis vertical), its footprint is not a rectangle"
            ctx.skip(file, msg, "unsupported_geometry")
            return
        i, j = [a for a in range(3) if a != k]
        half_i = rot[:2, i] * size[i] / 2
        half_j = rot[:2, j] * size[j] / 2
        rect = rectangle(c[:2], half_i, half_j)
        half_z = 0.5 * float(np.dot(vertical, size))
        ctx.polygons.append(rect)
        ctx.polygon_z.append((c[2] - half_z, c[2] + half_z))
        return
    if kind == "cylinder":
        radius = _positive_floats(shape.find("radius"), 1, file, f"{where}: <cylinder><radius>")[0]
        length = _positive_floats(shape.find("length"), 1, file, f"{where}: <cylinder><length>")[0]
        if vertical[2] < ctx.cos_tilt:
            ctx.skip(
                file, f"{where}: cylinder axis is not vertical, its footprint is not a circle", "unsupported_geometry"
            )
            return
        half_z = 0.5 * length * vertical[2] + radius * math.sqrt(max(0.0, 1.0 - vertical[2] ** 2))
        ctx.circles.append((c[0], c[1], radius))
        ctx.circle_z.append((c[2] - half_z, c[2] + half_z))
        return
    ctx.skip(file, f"{where}: unsupported geometry <{kind}> (only box, cylinder and plane are)", "unsupported_geometry")


def _walk_model(
    ctx: _SdfContext,
    model: ET.Element,
    parent: np.ndarray,
    file: Path,
    scope: str,
    static: bool,
    pose_override: np.ndarray | None = None,
    name_override: str | None = None,
) -> None:
    name = name_override or model.get("name") or "<unnamed>"
    where = f"model '{scope}{name}'"
    own = pose_override if pose_override is not None else _pose(model, file, where)
    t_model = parent @ own if own is not None else parent
    static = static or _bool_text(model.find("static"))
    for child in model:
        if child.tag == "link":
            lname = child.get("name", "<unnamed>")
            lwhere = f"{where} link '{lname}'"
            lp = _pose(child, file, lwhere, parent_frame="__model__")
            t_link = t_model @ lp if lp is not None else t_model
            if ctx.static_only and not static:
                continue
            for col in child.findall("collision"):
                cwhere = f"{lwhere} collision '{col.get('name', '<unnamed>')}'"
                cp = _pose(col, file, cwhere)
                t_col = t_link @ cp if cp is not None else t_link
                geom = col.find("geometry")
                if geom is None:
                    raise WorldFileError(file, f"{cwhere}: missing <geometry>")
                _add_geometry(ctx, geom, t_col, file, cwhere)
        elif child.tag == "model":
            _walk_model(ctx, child, t_model, file, f"{scope}{name}::", static)
        elif child.tag == "include":
            _walk_include(ctx, child, t_model, file, f"{scope}{name}::", static)


def _sdf_models_by_name(ctx: _SdfContext, folder: Path) -> dict[str, Path]:
    """Top-level model name -> file, for the *.sdf files of ``folder`` (cached per load)."""
    if folder not in ctx.name_index:
        index: dict[str, Path] = {}
        for f in sorted(folder.glob("*.sdf")):
            try:
                root = ET.parse(f).getroot()
            except (ET.ParseError, OSError):
                continue
            m = root.find("model")
            if m is not None and m.get("name"):
                index.setdefault(m.get("name"), f)
        ctx.name_index[folder] = index
    return ctx.name_index[folder]


def _model_file_in(ctx: _SdfContext, folder: Path, name: str, subpath: str) -> Path | None:
    mdir = folder / name
    if mdir.is_dir():
        if subpath:
            f = mdir / subpath
            return f if f.is_file() else None
        config = mdir / "model.config"
        if config.is_file():
            try:
                entries = [e.text.strip() for e in ET.parse(config).getroot().findall("sdf") if e.text]
            except (ET.ParseError, OSError):
                entries = []
            for e in entries:
                if (mdir / e).is_file():
                    return mdir / e
        if (mdir / "model.sdf").is_file():
            return mdir / "model.sdf"
    if not subpath:
        if (folder / f"{name}.sdf").is_file():
            return folder / f"{name}.sdf"
        return _sdf_models_by_name(ctx, folder).get(name)
    return None


def _walk_include(
    ctx: _SdfContext, inc: ET.Element, parent: np.ndarray, file: Path, scope: str, static: bool
) -> None:
    uri_el = inc.find("uri")
    uri = (uri_el.text or "").strip() if uri_el is not None else ""
    if not uri:
        raise WorldFileError(file, f"<include> in '{scope or 'world'}' has no <uri>")
    where = f"<include> of '{uri}'"
    target: Path | None = None
    searched: list[str] = []
    if uri.startswith("model://") or "://" in uri and not uri.startswith("file://"):
        rest = uri.split("://", 1)[1].strip("/")
        if uri.startswith("model://"):
            name, _, subpath = rest.partition("/")
        else:  # e.g. a Fuel URL: try its last path segment as a local model name
            name, subpath = rest.rsplit("/", 1)[-1], ""
        folders = [file.parent, ctx.world_file.parent, *ctx.model_paths]
        seen = set()
        for folder in folders:
            folder = folder.resolve()
            if folder in seen:
                continue
            seen.add(folder)
            searched.append(str(folder))
            target = _model_file_in(ctx, folder, name, subpath)
            if target is not None:
                break
        if target is None and name in _GEOMETRY_FREE_MODELS and not subpath:
            return
    else:
        rel = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        cand = rel if rel.is_absolute() else file.parent / rel
        searched.append(str(cand))
        if cand.is_dir():
            target = _model_file_in(ctx, cand.parent, cand.name, "")
        elif cand.is_file():
            target = cand
    if target is None:
        ctx.skip(
            file,
            f"{where}: cannot resolve the model; looked for NAME/model.config, NAME/model.sdf, NAME.sdf and "
            f"*.sdf files declaring <model name='NAME'> in {searched}; add its folder to model_paths",
            "missing_models",
        )
        return
    target = target.resolve()
    if target in ctx.stack:
        raise WorldFileError(file, f"{where}: include cycle through {target}")
    root = _parse_xml(target)
    model = root if root.tag == "model" else root.find("model")
    if model is None:
        raise WorldFileError(target, f"included by {file} as '{uri}' but contains no <model>")
    name_el = inc.find("name")
    static_el = inc.find("static")
    inc_static = static or (_bool_text(static_el) if static_el is not None else False)
    override = _pose(inc, file, where)
    ctx.stack.append(target)
    try:
        _walk_model(
            ctx,
            model,
            parent,
            target,
            scope,
            inc_static,
            pose_override=override,
            name_override=(name_el.text or "").strip() if name_el is not None else None,
        )
    finally:
        ctx.stack.pop()


def _float_text(elem: ET.Element | None, default: float, file: Path, where: str) -> float:
    if elem is None:
        return default
    try:
        v = float((elem.text or "").strip())
    except ValueError:
        raise WorldFileError(file, f"{where}: must be a number, got {elem.text!r}") from None
    if not math.isfinite(v):
        raise WorldFileError(file, f"{where}: must be finite, got {elem.text!r}")
    return v


def _actor_shape(ctx: _SdfContext, actor: ET.Element, file: Path, where: str):
    for link in actor.findall("link"):
        for col in link.findall("collision"):
            geom = col.find("geometry")
            shapes = [c for c in geom if isinstance(c.tag, str)] if geom is not None else []
            if not shapes:
                continue
            if shapes[0].tag == "cylinder":
                r = _positive_floats(shapes[0].find("radius"), 1, file, f"{where}: <cylinder><radius>")[0]
                return Disc(r)
            if shapes[0].tag == "box":
                size = _positive_floats(shapes[0].find("size"), 3, file, f"{where}: <box><size>")
                return Box((size[0], size[1]))
    return Disc(ctx.actor_radius_m)


def _walk_actor(ctx: _SdfContext, actor: ET.Element, file: Path) -> None:
    name = actor.get("name") or "<unnamed>"
    where = f"actor '{name}'"
    script = actor.find("script")
    trajs = script.findall("trajectory") if script is not None else []
    if not trajs:
        warnings.warn(
            f"{file}: {where} ignored: it has no <script><trajectory> (plugin-driven actors are not simulated)",
            WorldFileWarning, stacklevel=3,
        )
        return

    def traj_id(item: tuple[int, ET.Element]) -> tuple[float, int]:
        i, tr = item
        try:
            return (float(tr.get("id", i)), i)
        except ValueError:
            return (float(i), i)

    times: list[float] = []
    poses: list[tuple[float, float, float]] = []
    t_start = 0.0
    for _, tr in sorted(enumerate(trajs), key=traj_id):
        wps = tr.findall("waypoint")
        if not wps:
            continue
        local = []
        for j, wp in enumerate(wps):
            wwhere = f"{where} trajectory {tr.get('id', '?')} waypoint {j}"
            t = _float_text(wp.find("time"), math.nan, file, f"{wwhere} <time>")
            if math.isnan(t):
                raise WorldFileError(file, f"{wwhere}: missing <time>")
            tf = _pose(wp, file, wwhere)
            if tf is None:
                raise WorldFileError(file, f"{wwhere}: missing <pose>")
            yaw = math.atan2(tf[1, 0], tf[0, 0])
            local.append((t, (float(tf[0, 3]), float(tf[1, 3]), yaw)))
        local.sort(key=lambda e: e[0])
        for t, pose in local:
            tt = t_start + t
            if times and tt <= times[-1]:
                if pose == poses[-1]:
                    continue  # the next trajectory starts where the last one ended
                # Two poses at one instant: Gazebo jumps; 1 us later keeps the times increasing.
                tt = times[-1] + 1e-6
            times.append(tt)
            poses.append(pose)
        t_start = times[-1]
    if not times:
        warnings.warn(f"{file}: {where} ignored: its trajectories have no waypoints", WorldFileWarning, stacklevel=3)
        return
    delay = max(0.0, _float_text(script.find("delay_start"), 0.0, file, f"{where} <delay_start>"))
    loop_el = script.find("loop")
    loop = True if loop_el is None else _bool_text(loop_el)
    auto_el = script.find("auto_start")
    if auto_el is not None and not _bool_text(auto_el):
        warnings.warn(f"{file}: {where} has auto_start false: it stays at its first pose", WorldFileWarning,
                      stacklevel=3)
        times, poses, loop = times[:1], poses[:1], False
    if times[0] > 0.0:
        # The script starts at time 0 at the first waypoint's pose (held until its time).
        times.insert(0, 0.0)
        poses.insert(0, poses[0])
    arr = np.array(poses)
    path = WaypointPath(np.array(times) + delay, arr[:, :2], arr[:, 2], loop=loop and len(times) > 1)
    ctx.moving.append(MovingObstacle(_actor_shape(ctx, actor, file, where), path, name=name))


def load_sdf_world(
    path: str | Path,
    *,
    model_paths: Iterable[str | Path] = (),
    missing_models: str = "error",
    unsupported_geometry: str = "error",
    static_only: bool = False,
    tilt_tolerance_rad: float = 2e-3,
    actor_radius_m: float = PERSON_RADIUS_M,
) -> World:
    """Load the collision geometry of a Gazebo SDF world (or model) file (module docstring).

    model_paths: extra folders to resolve ``model://NAME`` includes (like GAZEBO_MODEL_PATH).
    missing_models: "error" (default) or "skip" (warn) for includes that cannot be resolved.
    unsupported_geometry: "error" (default) or "skip" (warn) for mesh/sphere/... and tilted
        boxes/cylinders.
    static_only: keep only models marked ``<static>`` (default: every model, at its pose).
    tilt_tolerance_rad: how far a box/cylinder axis may lean from vertical and still be
        extruded as upright; the footprint error is at most (extent along that axis) *
        sin(tolerance), e.g. 2 mm for a 1 m tall box at the default.
    actor_radius_m: disc radius of an ``<actor>`` without collision geometry (metres, > 0).
    Raises WorldFileError."""
    p = existing_file(path)
    for name, val in (("missing_models", missing_models), ("unsupported_geometry", unsupported_geometry)):
        if val not in ("error", "skip"):
            raise ValueError(f"{name} must be 'error' or 'skip', got {val!r}")
    tol = float(tilt_tolerance_rad)
    if not 0 <= tol < math.pi / 4:
        raise ValueError(f"tilt_tolerance_rad must be in [0, pi/4), got {tilt_tolerance_rad!r}")
    ctx = _SdfContext(
        world_file=p,
        model_paths=tuple(Path(m) for m in model_paths),
        missing_models=missing_models,
        unsupported=unsupported_geometry,
        static_only=bool(static_only),
        cos_tilt=math.cos(tol),
    )
    ar = float(actor_radius_m)
    if not (math.isfinite(ar) and ar > 0):
        raise ValueError(f"actor_radius_m must be finite and > 0, got {actor_radius_m!r}")
    ctx.actor_radius_m = ar
    root = _parse_xml(p)
    if root.tag != "sdf":
        raise WorldFileError(p, f"root element must be <sdf>, got <{root.tag}>")
    worlds = root.findall("world")
    ctx.stack.append(p.resolve())
    if len(worlds) > 1:
        raise WorldFileError(p, f"contains {len(worlds)} <world> elements; only one is supported")
    if worlds:
        world = worlds[0]
        state_pose: dict[str, np.ndarray] = {}
        for state in world.findall("state"):
            for m in state.findall("model"):
                tp = _pose(m, p, f"<state> model '{m.get('name')}'")
                if tp is not None and m.get("name"):
                    state_pose[m.get("name")] = tp
        for child in world:
            if child.tag == "model":
                _walk_model(ctx, child, np.eye(4), p, "", False, pose_override=state_pose.get(child.get("name", "")))
            elif child.tag == "include":
                _walk_include(ctx, child, np.eye(4), p, "", False)
            elif child.tag == "actor":
                _walk_actor(ctx, child, p)
    else:
        models = root.findall("model")
        if not models:
            raise WorldFileError(p, "contains neither a <world> nor a <model>")
        for m in models:
            _walk_model(ctx, m, np.eye(4), p, "", False)
    try:
        return World(
            circles=np.array(ctx.circles, dtype=float).reshape(-1, 3),
            polygons=tuple(ctx.polygons),
            circle_z_m=np.array(ctx.circle_z, dtype=float).reshape(-1, 2),
            polygon_z_m=np.array(ctx.polygon_z, dtype=float).reshape(-1, 2),
            source=str(p),
            moving=tuple(ctx.moving),
        )
    except ValueError as exc:
        raise WorldFileError(p, str(exc)) from None
