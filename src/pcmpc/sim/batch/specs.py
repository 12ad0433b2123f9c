"""What a batch runs: :class:`BatchSpec` (world sets x pairs x seeds, one plant, one
configuration) and the picklable :class:`RunSpec` of each run, with the key that
identifies it in ``results.jsonl``.

What one run is: a world, a start/goal pair, a seed (lidar noise and estimate noise),
a plant (``kinematic``: the NMPC's own model; ``quadrotor``: rotorpy rigid body at a fixed
altitude; ``ground``: the kinematic model with z locked, see
:class:`~pcmpc.sim.plants.GroundPlant`; ``diff_drive``: the Jackal-like differential-drive
base; ``ackermann``: a car-like base), a controller (``pcmpc`` with a configuration —
default the shipped ``configs/ground_robot.yaml`` — or a baseline, ``dwa`` /
``collision_monitor``, :mod:`pcmpc.sim.baselines`; or a filter on a teleop-like straight
command, ``pcmpc_filter`` / ``collision_monitor_teleop``, :mod:`pcmpc.sim.teleop`, reached
past the far end), the vehicle body checked for
collisions (a disc or a footprint polygon), the lidar, and an optional high-level waypoint
source (``planner="gap"``: :mod:`pcmpc.sim.local_planner`).

A batch runs every controller of ``controllers`` on the same worlds, pairs and seeds (one
table, one row per controller). Keys of pcmpc runs with a disc body are those of before
(the new settings enter the hash only when they differ from the old behaviour), so old
results folders resume.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

from ...config import ControllerConfig, load_config
from .barn import BARN_GOAL_M, BARN_GOAL_RADIUS_M, BARN_START_M, BARN_START_YAW_RAD, BARN_TIME_LIMIT_S
from .worldsets import StartGoal, WorldEntry, WorldSet, load_pairs_file, resolve_world_set, sample_start_goal_pairs

__all__ = [
    "PLANTS",
    "CONTROLLERS",
    "TELEOP",
    "OUTCOMES",
    "PLANNERS",
    "SCHEMA",
    "RunSpec",
    "BatchSpec",
    "builtin_config_path",
    "resolve_config",
    "plan_runs",
]

#: plant names (:func:`pcmpc.sim.plants.make_plant`)
PLANTS = ("kinematic", "quadrotor", "ground", "diff_drive", "ackermann")
#: controllers a batch can run: the backup controller and the baselines
CONTROLLERS = ("pcmpc", "dwa", "collision_monitor", "pcmpc_filter", "collision_monitor_teleop")
#: controllers driven by a teleop-like straight command instead of the goal (pcmpc.sim.teleop):
#: reached = past the far end (RunConfig.goal_region "line")
TELEOP = ("pcmpc_filter", "collision_monitor_teleop")
#: what a record's ``outcome`` can be
OUTCOMES = ("success", "collision", "stuck", "timeout", "error")
#: high-level waypoint sources
PLANNERS = ("none", "gap")
#: version of the record layout and meaning; part of every run key. 2: the minimum
#: clearance and the collision count include the final (colliding) state, so a resume
#: recomputes records of version 1 instead of mixing the two.
SCHEMA = 2


def builtin_config_path(name: str) -> Path:
    """Path of a configuration shipped in ``pcmpc/configs/`` (``ground_robot`` ...)."""
    stem = name[:-5] if name.endswith(".yaml") else name
    p = Path(str(resources.files("pcmpc") / "configs" / f"{stem}.yaml"))
    if not p.is_file():
        raise ValueError(f"no built-in configuration {name!r} (looked for {p})")
    return p


def resolve_config(config: Any):
    """(ControllerConfig, label) from a ControllerConfig, a mapping, a YAML path, a built-in
    name (``ground_robot``), ``"paper"`` (the defaults) or None (``ground_robot``)."""
    if isinstance(config, ControllerConfig):
        return config, "custom"
    if isinstance(config, Mapping):
        return ControllerConfig.from_dict(dict(config)), "custom"
    if config is None:
        config = "ground_robot"
    text = str(config)
    if text == "paper":
        return ControllerConfig(), "paper"
    p = Path(text)
    if p.is_file():
        return load_config(p), p.stem
    if p.suffix in (".yaml", ".yml") or os.sep in text:
        raise ValueError(f"config file {text!r} not found")
    return load_config(builtin_config_path(text)), Path(text).stem


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs, picklable and JSON-able (``asdict``). ``key`` identifies it
    in ``results.jsonl``."""

    set_name: str
    world: WorldEntry
    pair: StartGoal
    seed: int
    plant: str
    config: dict  # ControllerConfig.to_dict()
    config_name: str
    duration_s: float
    goal_tolerance_m: float
    body_radius_m: float
    lidar: dict  # LidarConfig fields
    planner: dict | None  # PlannerConfig fields, or None for the plain goal
    stuck_window_s: float = 8.0
    world_digest: str = ""
    controller: str = "pcmpc"
    baseline: dict | None = None  # the baseline's configuration fields (controller != "pcmpc")
    footprint_m: tuple | None = None  # footprint polygon (V, 2), body frame; None: the disc

    @property
    def settings_hash(self) -> str:
        """Hash of everything but the world, pair and seed: the controller (and its
        configuration), the run settings, the body, the lidar, the plant and the planner.
        The controller and the footprint enter only when they are not the old defaults
        (pcmpc, the disc), so that old keys stay valid."""
        payload = {
            "config": self.config,
            "duration_s": self.duration_s,
            "goal_tolerance_m": self.goal_tolerance_m,
            "body_radius_m": self.body_radius_m,
            "lidar": self.lidar,
            "planner": self.planner,
            "stuck_window_s": self.stuck_window_s,
            "schema": SCHEMA,
        }
        if self.controller != "pcmpc":
            payload["controller"] = self.controller
            payload["baseline"] = self.baseline
        if self.footprint_m is not None:
            payload["footprint_m"] = [list(v) for v in self.footprint_m]
        return hashlib.sha1(_canonical(payload).encode()).hexdigest()[:12]

    @property
    def key(self) -> str:
        return (
            f"{self.world.name}@{self.world_digest}|{self.pair.label}~{self.pair.digest}|seed={self.seed}"
            f"|{self.plant}|{self.settings_hash}"
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "RunSpec":
        d = dict(d)
        d["world"] = WorldEntry(**d["world"])
        pair = dict(d["pair"])
        pair["start_m"] = tuple(pair["start_m"])
        pair["goal_m"] = tuple(pair["goal_m"])
        d["pair"] = StartGoal(**pair)
        if d.get("footprint_m") is not None:
            d["footprint_m"] = tuple(tuple(float(x) for x in v) for v in d["footprint_m"])
        return cls(**d)


@dataclass
class BatchSpec:
    """A batch: world sets x pairs x seeds, on one plant with one configuration.

    worlds: world-set arguments (:mod:`.worldsets`). barn_dir: folder for ``barn:``
    (default :func:`default_barn_dir`). pairs_file: YAML pairs (:func:`load_pairs_file`)
    for non-BARN worlds; otherwise ``num_pairs`` are sampled with ``pair_seed``,
    ``min_clearance_m`` (default d_s + 0.1 m), ``min_separation_m`` and connected at
    d_s + 0.02 m (just above the distance the solver imposes). seeds: lidar / estimate
    noise seeds. plant: kinematic | quadrotor | ground | diff_drive | ackermann.
    controllers: which controllers run, each on every world / pair / seed: ``pcmpc``
    (with ``config``), ``dwa``, ``collision_monitor`` (:mod:`pcmpc.sim.baselines`,
    options per name in ``baseline_options``). footprint_m: the collision polygon (V, 2)
    (body frame; None: the disc of ``body_radius_m``).
    config: path, built-in name, mapping or ControllerConfig (default ``ground_robot``).
    time_budget_s: overrides the solver's time budget (e.g. 10 for runs that never depend
    on the machine's speed). planner: "none" | "gap" (+ planner_options, PlannerConfig
    fields; inflation defaults to d_s plus the footprint's half-width: the distance the
    body centre keeps passing sideways). duration_s: default 100 (BARN's limit).
    goal_tolerance_m: default 1.0 for BARN worlds, 0.5 otherwise. body_radius_m: the
    collision disc (default 0.33, the Jackal's circumscribed radius). altitude_m: z of
    every start and goal. lidar: LidarConfig fields (default 360 beams, 10 m).
    out_dir: results folder. workers: processes of the pool or of the local cluster
    (default os.cpu_count()). scheduler: None (a process pool), ``"local"`` (a Dask
    LocalCluster, :mod:`.executors`), a Dask scheduler address or a
    ``dask.distributed.Client``. retry_errors: rerun records whose
    outcome is "error".
    """

    worlds: Sequence[str]
    out_dir: str | Path = "out/bench-worlds"
    barn_dir: str | Path | None = None
    pairs_file: str | Path | None = None
    num_pairs: int = 20
    pair_seed: int = 0
    min_clearance_m: float | None = None
    min_separation_m: float = 3.0
    seeds: Sequence[int] = (0,)
    plant: str = "ground"
    config: Any = None
    time_budget_s: float | None = None
    planner: str = "none"
    planner_options: Mapping[str, Any] = field(default_factory=dict)
    duration_s: float = BARN_TIME_LIMIT_S
    goal_tolerance_m: float | None = None
    body_radius_m: float = 0.33
    altitude_m: float = 0.3
    stuck_window_s: float = 8.0
    lidar: Mapping[str, Any] = field(default_factory=dict)
    workers: int | None = None
    scheduler: Any = None
    retry_errors: bool = False
    controllers: Sequence[str] = ("pcmpc",)
    baseline_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    footprint_m: Any = None

    def validate(self) -> None:
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        ctrls = list(self.controllers)
        if not ctrls:
            raise ValueError("give at least one controller")
        for c in ctrls:
            if c not in CONTROLLERS:
                raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {c!r}")
        if len(set(ctrls)) != len(ctrls):
            raise ValueError(f"controllers must not repeat, got {ctrls}")
        if "pcmpc_filter" in ctrls and self.plant not in ("diff_drive", "ackermann"):
            raise ValueError(f"pcmpc_filter sends a body twist (v, w): use --plant diff_drive or ackermann, "
                             f"not {self.plant!r}")
        if any(c not in ("pcmpc", "pcmpc_filter") for c in ctrls) and self.plant != "diff_drive":
            # Both baselines plan for a differential-drive base (turns in place, the
            # Jackal's footprint and limits); a car-like base answers a turn in place with
            # steering 0, so their numbers there would measure the mismatch, not the planner.
            raise ValueError(f"the baselines ({', '.join(c for c in ctrls if c not in ('pcmpc', 'pcmpc_filter'))}) "
                             "are differential-drive "
                             f"planners: use --plant diff_drive, not {self.plant!r}")
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {self.planner!r}")
        if not list(self.worlds):
            raise ValueError("give at least one world set")
        if not list(self.seeds):
            raise ValueError("give at least one seed")
        for name in ("duration_s", "body_radius_m", "min_separation_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if self.num_pairs < 1:
            raise ValueError(f"num_pairs must be >= 1, got {self.num_pairs}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            raise ValueError(f"time_budget_s must be > 0, got {self.time_budget_s}")


def _controller_config(spec: BatchSpec):
    cfg, label = resolve_config(spec.config)
    if spec.time_budget_s is not None:
        cfg = cfg.replace(solver=dataclasses.replace(cfg.solver, time_budget_s=float(spec.time_budget_s)))
        label = f"{label}+budget{spec.time_budget_s:g}"
    return cfg, label


def plan_runs(spec: BatchSpec) -> tuple[list[RunSpec], list[WorldSet]]:
    """Resolve the world sets and pairs into the ordered list of RunSpecs (the parent's work,
    no simulation)."""
    from ..lidar import LidarConfig
    from ..local_planner import PlannerConfig

    spec.validate()
    cfg, label = _controller_config(spec)
    cfg_dict = cfg.to_dict()
    d_s = cfg.safety.distance_m
    lidar_dict = dataclasses.asdict(LidarConfig(**dict(spec.lidar)))
    planner_dict = None
    if spec.planner == "gap":
        # The planner plans for the body centre: block what the centre keeps clear of when
        # it passes sideways, d_s plus the footprint's half-width (FootprintConfig.half_width_m). With d_s
        # alone a footprint configuration (jackal: d_s = 0.08 m of clearance around the
        # body) is routed into gaps 0.16 m wide; with the covering radius (0.25 m) the
        # planner's free space is no longer a superset of the solver's and BARN's 0.37 m
        # passages lose their route (439 no-route steps on the 30 worlds, against 13).
        opts = {"inflation_m": d_s + cfg.footprint.half_width_m, "cruise_speed_mps": 0.8, "goal_radius_m": 1.0}
        opts.update(_car_planner_options(cfg))
        opts.update(dict(spec.planner_options))
        planner_dict = dataclasses.asdict(PlannerConfig(**opts))
        if not planner_dict["forward_only"]:
            # Off is the old behaviour: left out, so the keys of earlier runs stay valid.
            del planner_dict["forward_only"]
    baselines = {c: _baseline_dict(c, spec.baseline_options.get(c, {})) for c in spec.controllers
                 if c not in ("pcmpc", "pcmpc_filter")}
    footprint = None
    if spec.footprint_m is not None:
        from ..body import VehicleBody

        footprint = VehicleBody(footprint_m=spec.footprint_m).footprint_m
    pairs_by_world = load_pairs_file(spec.pairs_file) if spec.pairs_file else {}
    min_clear = spec.min_clearance_m if spec.min_clearance_m is not None else d_s + 0.10
    sets = [resolve_world_set(w, spec.barn_dir, config=cfg, generated_dir=Path(spec.out_dir) / "worlds")
            for w in spec.worlds]
    runs: list[RunSpec] = []
    for ws in sets:
        for entry in ws.worlds:
            if entry.kind == "barn":
                pairs = [StartGoal(BARN_START_M, BARN_GOAL_M, BARN_START_YAW_RAD, "barn")]
                tol = spec.goal_tolerance_m if spec.goal_tolerance_m is not None else BARN_GOAL_RADIUS_M
            else:
                tol = spec.goal_tolerance_m if spec.goal_tolerance_m is not None else 0.5
                named = (pairs_by_world.get(entry.name) or pairs_by_world.get(Path(entry.path).name)
                         or ws.pairs.get(entry.name))
                if named is not None:
                    pairs = named
                else:
                    world = entry.load()
                    pairs = sample_start_goal_pairs(
                        world, spec.num_pairs, seed=spec.pair_seed, min_clearance_m=min_clear,
                        min_separation_m=spec.min_separation_m, connect_clearance_m=d_s + 0.02,
                        height_m=spec.altitude_m,
                    )
            digest = entry.digest
            for pair in pairs:
                pair = pair.with_altitude(spec.altitude_m)
                for seed in spec.seeds:
                    for ctrl in spec.controllers:
                        runs.append(
                            RunSpec(
                                set_name=ws.name, world=entry, pair=pair, seed=int(seed), plant=spec.plant,
                                config=cfg_dict, config_name=label if ctrl in ("pcmpc", "pcmpc_filter") else ctrl,
                                duration_s=float(spec.duration_s),
                                goal_tolerance_m=float(tol), body_radius_m=float(spec.body_radius_m),
                                lidar=lidar_dict, planner=planner_dict, stuck_window_s=float(spec.stuck_window_s),
                                world_digest=digest, controller=ctrl, baseline=baselines.get(ctrl),
                                footprint_m=footprint,
                            )
                        )
    return runs, sets


#: the car's sub-goal lookahead in units of its R_min (see _car_planner_options)
CAR_LOOKAHEAD_PER_RADIUS = 0.7


def _car_planner_options(cfg: ControllerConfig) -> dict:
    """The gap planner's settings for a car-like configuration (model.kind ackermann; {}
    for the others, whose runs stay as they were). docs/results_ground.md, "Car-like
    scenario set":

    * forward_only when the speed box has no reverse: the walls a forward lidar just
      passed lie in its blind wedge, count as free for the planner, and its shortest
      route left backwards through them, a route the car cannot start (it stood still);
    * lookahead 0.7 R_min instead of 1.5 m: the position cost pulls the rear axle towards
      the sub-goal, i.e. along the chord to a point lookahead l ahead on a route bending
      at radius R, which cuts inside the route by up to l^2 / (8 R): 0.28 m for 1.5 m at
      R_min = 1 m, the 0.22-0.27 m drift to the corridor's inner side that left the car no
      room for its arc in the narrow turns, and 0.06 m for 0.7 R_min."""
    from ...config import ModelKind

    if cfg.model.kind is not ModelKind.ACKERMANN:
        return {}
    a = cfg.model.ackermann
    return {"forward_only": a.speed_min_mps >= 0.0, "lookahead_m": CAR_LOOKAHEAD_PER_RADIUS * a.min_turning_radius_m}


def _baseline_dict(name: str, options: Mapping[str, Any]) -> dict:
    """The configuration fields of the baseline ``name`` with ``options`` applied (validated)."""
    from ..baselines import baseline_config

    # The teleop collision monitor is the collision_monitor's polygons on another command.
    base = "collision_monitor" if name == "collision_monitor_teleop" else name
    return dataclasses.asdict(baseline_config(base, **dict(options)))
