"""The safety campaign: many seeded closed-loop runs in random worlds with faults drawn per
run, on a process pool or a Dask cluster, resumable, with the clearance, collision,
fallback / recovery and chatter statistics (``bench/safety_stats.py`` is its command line).

What one run is (:class:`SafetyRunSpec`): run index i -> world seed i // len(plants) and
plant plants[i % len(plants)], so every world is driven by each plant once (paired), in
:func:`~pcmpc.sim.random_worlds.random_world` (start at rest >= 1 m from everything, so a
safe stop is always possible and a contact with the static world is always the
controller's fault; walkers never yield, so one may walk into a vehicle that stopped, or
come from where no sensor looks: :func:`classify_contact` tells these apart).

Faults (:class:`FaultRanges`; :func:`draw_faults` draws one value of each from the world
seed, so both plants of a world get the same faults): lidar range noise σ, beam dropout
probability, scan latency, odometry white noise (position, velocity, yaw) and drift, and,
when enabled, random walkers (:func:`~pcmpc.sim.worlds.walkers.random_walkers`) and a
sensor drawn from lidar presets (partial fields of view: ``sick_180``, ``ust10_270``,
``depth_camera_87``).

Per-run record (:func:`execute_safety_run`): the outcome, ``min_clearance_m`` (vehicle
centre to the nearest static *or moving* obstacle over every visited state, the colliding
one included), ``collisions``, the status counts, and the chatter of the command in
RECOVERY (:func:`recovery_chatter`). Store: ``results.jsonl`` of :mod:`.store`, keyed by
plant + world seed + settings hash; a rerun skips every key already there.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ...decision import REVERSAL_DEADBAND
from .executors import run_pending
from .store import RESULTS_FILE, finished_records

__all__ = [
    "SAFETY_PLANTS",
    "CHATTER_DEADBAND_MPS",
    "FaultRanges",
    "SafetyRunSpec",
    "plan_safety_runs",
    "draw_faults",
    "recovery_chatter",
    "CONTACT_CLASSES",
    "classify_contact",
    "execute_safety_run",
    "run_safety_campaign",
    "SAFETY_GROUPS",
    "safety_rows",
    "safety_markdown",
]

#: plants of the campaign (``pcmpc.sim.plants.make_plant`` names)
SAFETY_PLANTS = ("kinematic", "quadrotor")
#: a command component counts as signed only when |u| >= this (m/s): hovering near zero
#: with estimate noise is not chatter; a bounce between box corners is. The controller's
#: recovery hysteresis acts on reversals beyond the same deadband (one constant for both)
CHATTER_DEADBAND_MPS = REVERSAL_DEADBAND
#: record layout version; part of every key
SAFETY_SCHEMA = 1
_FOV_PRESETS = ("default_360", "ust10_270", "sick_180", "depth_camera_87")
#: classify_contact: a vehicle slower than this over its last step was at rest when touched (m/s)
CONTACT_AT_REST_MPS = 0.1
#: classify_contact: a walker outside the field of view for this long before the contact was unseen (s)
CONTACT_SEEN_WINDOW_S = 1.0
#: the classes of classify_contact, in the order the summary lists them
CONTACT_CLASSES = ("static", "walker_moving", "walker_at_rest", "walker_unseen")


def _range(name: str, value: Any, upper: float | None = None) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"FaultRanges.{name} must be (min, max), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi and (upper is None or hi <= upper)):
        bound = f" <= {upper}" if upper is not None else ""
        raise ValueError(f"FaultRanges.{name} must be finite with 0 <= min <= max{bound}, got {value!r}")
    return (lo, hi)


@dataclass(frozen=True)
class FaultRanges:
    """Per-run fault draws, each uniform in its (min, max); (0, 0) disables a fault.

    lidar_noise_std_m: range noise σ (m). dropout_probability: per beam, in [0, 1].
    scan_latency_s: delivery delay of every scan (s). position_noise_std_m,
    velocity_noise_std_mps, yaw_noise_std_rad: white odometry noise.
    odometry_drift_m_per_sqrt_s: position random walk of the odometry. walkers: (min, max)
    number of random walkers (integers, inclusive). walker_speed_mps: their speed range.
    lidar_presets: sensors drawn uniformly (``pcmpc.sim.lidar.LIDAR_PRESETS`` names;
    partial fields of view with anything but ``default_360``).
    Defaults: issue 15's campaign (σ 1-3 cm, dropouts up to 5 %, latency 0-100 ms,
    odometry noise up to 2 cm / 5 cm/s / 0.01 rad, drift up to 1 cm/√s), no walkers, the
    360° lidar.
    """

    lidar_noise_std_m: tuple[float, float] = (0.01, 0.03)
    dropout_probability: tuple[float, float] = (0.0, 0.05)
    scan_latency_s: tuple[float, float] = (0.0, 0.1)
    position_noise_std_m: tuple[float, float] = (0.0, 0.02)
    velocity_noise_std_mps: tuple[float, float] = (0.0, 0.05)
    yaw_noise_std_rad: tuple[float, float] = (0.0, 0.01)
    odometry_drift_m_per_sqrt_s: tuple[float, float] = (0.0, 0.01)
    walkers: tuple[int, int] = (0, 0)
    walker_speed_mps: tuple[float, float] = (0.5, 1.5)
    lidar_presets: tuple[str, ...] = ("default_360",)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name in ("walkers", "lidar_presets"):
                continue
            upper = 1.0 if f.name == "dropout_probability" else None
            object.__setattr__(self, f.name, _range(f.name, getattr(self, f.name), upper))
        lo, hi = _range("walkers", self.walkers)
        if not (lo.is_integer() and hi.is_integer()):
            raise ValueError(f"FaultRanges.walkers must be integers (min, max), got {self.walkers!r}")
        object.__setattr__(self, "walkers", (int(lo), int(hi)))
        if self.walkers[1] > 0 and self.walker_speed_mps[0] <= 0:
            raise ValueError(f"FaultRanges.walker_speed_mps must be > 0 with walkers, got {self.walker_speed_mps!r}")
        presets = tuple(self.lidar_presets)
        bad = [p for p in presets if p not in _FOV_PRESETS]
        if not presets or bad:
            raise ValueError(
                f"FaultRanges.lidar_presets must be a non-empty subset of {_FOV_PRESETS}, got {self.lidar_presets!r}"
            )
        object.__setattr__(self, "lidar_presets", presets)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: list(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class SafetyRunSpec:
    """One run of the campaign, picklable and JSON-able. config: ControllerConfig.to_dict();
    faults: FaultRanges.to_dict()."""

    index: int
    world_seed: int
    plant: str
    config: dict
    config_name: str
    faults: dict
    duration_s: float = 40.0
    body_radius_m: float = 0.25

    @property
    def settings_hash(self) -> str:
        payload = {"config": self.config, "faults": self.faults, "duration_s": self.duration_s,
                   "body_radius_m": self.body_radius_m, "schema": SAFETY_SCHEMA}
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:12]

    @property
    def key(self) -> str:
        return f"random-{self.world_seed}|{self.plant}|{self.settings_hash}"

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def plan_safety_runs(
    runs: int, *, plants: Sequence[str] = SAFETY_PLANTS, config: Any = "paper", faults: FaultRanges | None = None,
    duration_s: float = 40.0, body_radius_m: float = 0.25, time_budget_s: float | None = None, first_index: int = 0,
) -> list[SafetyRunSpec]:
    """The first ``runs`` runs of the campaign (module docstring). config: as
    :func:`~pcmpc.sim.batch.specs.resolve_config` (default the paper's). Raises ValueError."""
    from .specs import resolve_config

    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
    plants = tuple(plants)
    bad = [p for p in plants if p not in SAFETY_PLANTS]
    if not plants or bad:
        raise ValueError(f"plants must be a non-empty subset of {SAFETY_PLANTS}, got {plants!r}")
    for name, v in (("duration_s", duration_s), ("body_radius_m", body_radius_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    cfg, label = resolve_config(config)
    if time_budget_s is not None:
        if not time_budget_s > 0:
            raise ValueError(f"time_budget_s must be > 0, got {time_budget_s!r}")
        cfg = cfg.replace(solver=dataclasses.replace(cfg.solver, time_budget_s=float(time_budget_s)))
        label = f"{label}+budget{time_budget_s:g}"
    cfg_dict = cfg.to_dict()
    fdict = (faults or FaultRanges()).to_dict()
    n = len(plants)
    return [
        SafetyRunSpec(i, i // n, plants[i % n], cfg_dict, label, fdict, float(duration_s), float(body_radius_m))
        for i in range(first_index, first_index + int(runs))
    ]


def draw_faults(world_seed: int, faults: Mapping[str, Any]) -> dict[str, Any]:
    """The concrete faults of a world (JSON-ready), drawn from ``default_rng([world_seed,
    15])`` in a fixed order (so adding a range later does not move the earlier draws)."""
    rng = np.random.default_rng([int(world_seed), 15])
    out: dict[str, Any] = {}
    for name in ("lidar_noise_std_m", "dropout_probability", "scan_latency_s", "position_noise_std_m",
                 "velocity_noise_std_mps", "yaw_noise_std_rad", "odometry_drift_m_per_sqrt_s"):
        lo, hi = faults[name]
        out[name] = float(rng.uniform(lo, hi))
    lo, hi = faults["walkers"]
    out["walkers"] = int(rng.integers(int(lo), int(hi) + 1))
    presets = list(faults["lidar_presets"])
    out["lidar_preset"] = presets[int(rng.integers(len(presets)))]
    return out


def recovery_chatter(command_mps: np.ndarray, status: Sequence[str], sample_time_s: float,
                     deadband_mps: float = CHATTER_DEADBAND_MPS) -> dict[str, Any]:
    """Sign changes of the command while in RECOVERY.

    command_mps (K, 3) m/s, status (K,) CommandStatus values, sample_time_s (s). Per axis,
    a component counts as +1 / -1 when |u| >= deadband_mps (else it keeps no sign); a sign
    change is two consecutive signed RECOVERY steps of one unbroken RECOVERY stretch with
    opposite signs (steps without a sign in between are skipped). Returns
    ``recovery_time_s``; ``recovery_sign_changes`` (the most of any axis);
    ``chatter_per_s`` (that / recovery_time_s; None without recovery);
    ``chatter_max_per_1s`` (the most sign changes of one axis within any 1-s window)."""
    u = np.asarray(command_mps, dtype=float).reshape(-1, 3)
    rec = np.array([s == "recovery" for s in status], dtype=bool)
    times_by_axis: list[list[float]] = [[], [], []]
    k = 0
    K = len(rec)
    while k < K:
        if not rec[k]:
            k += 1
            continue
        j = k
        while j < K and rec[j]:
            j += 1
        seg = u[k:j]
        for a in range(3):
            last = 0
            for i, x in enumerate(seg[:, a]):
                s = 1 if x >= deadband_mps else (-1 if x <= -deadband_mps else 0)
                if s == 0:
                    continue
                if last and s != last:
                    times_by_axis[a].append((k + i) * sample_time_s)
                last = s
        k = j
    rec_time = float(rec.sum()) * sample_time_s
    changes = max(len(t) for t in times_by_axis)
    window = 0
    for t in times_by_axis:
        arr = np.asarray(t)
        if arr.size:
            # events in [t_i, t_i + 1 s): the most in any window starts at an event
            window = max(window, int((np.searchsorted(arr, arr + 1.0 - 1e-9, side="left") - np.arange(arr.size)).max()))
    return {
        "recovery_time_s": rec_time,
        "recovery_sign_changes": int(changes),
        "chatter_per_s": changes / rec_time if rec_time > 0 else None,
        "chatter_max_per_1s": int(window),
    }


def classify_contact(log, fov_rad: float, mount_yaw_rad: float = 0.0, range_max_m: float = math.inf) -> dict[str, Any]:
    """What a run that ended in contact touched, and how (JSON-ready; all None without a
    contact). ``contact_with``: "static" or "walker" (the smaller clearance at the final,
    colliding state). ``contact_speed_mps``: the vehicle's horizontal speed over its last
    step. ``contact_seen_s``: for a walker, how long within the last
    CONTACT_SEEN_WINDOW_S its centre lay inside the sensor's field of view (bearing from
    the body origin relative to yaw + mount_yaw_rad within fov_rad / 2, distance <=
    range_max_m). ``contact_class``: "static"; "walker_at_rest" (the vehicle slower than
    CONTACT_AT_REST_MPS: it was standing when the walker, who never yields in this
    simulator, walked into it — passive safety in Fraichard's sense holds); "walker_unseen"
    (moving, and the walker never in view within the window: no sensor could have
    reported it); "walker_moving" (the rest: the controller's own)."""
    from ...perception.types import wrap_angle

    none = {"contact_with": None, "contact_speed_mps": None, "contact_seen_s": None, "contact_class": None}
    if log.termination.value != "collision":
        return none
    static = log.final_true_distance_m - log.body_radius_m
    moving = log.final_moving_clearance_m
    m = int(np.argmin(moving)) if moving.size else -1
    dt = log.sample_time_s
    speed = float(np.hypot(*(log.final_position_m[:2] - log.position_m[-1][:2]))) / dt if len(log.time_s) else 0.0
    if m < 0 or not (moving[m] < 0.0 and (math.isnan(static) or moving[m] <= static)):
        return {**none, "contact_with": "static", "contact_speed_mps": speed, "contact_class": "static"}
    walker = log.world.moving.obstacles[m]
    window = int(round(CONTACT_SEEN_WINDOW_S / dt))
    seen = 0
    for k in range(max(0, len(log.time_s) - window), len(log.time_s)):
        d = np.asarray(walker.pose_at(float(log.time_s[k]))[:2]) - log.position_m[k][:2]
        bearing = math.atan2(d[1], d[0]) - float(log.yaw_rad[k]) - mount_yaw_rad
        off = abs(wrap_angle(bearing))
        seen += bool(off <= 0.5 * fov_rad + 1e-12 and math.hypot(*d) <= range_max_m)
    if speed < CONTACT_AT_REST_MPS:
        cls = "walker_at_rest"
    elif seen == 0:
        cls = "walker_unseen"
    else:
        cls = "walker_moving"
    return {"contact_with": "walker", "contact_speed_mps": speed, "contact_seen_s": seen * dt, "contact_class": cls}


def _build(spec: SafetyRunSpec, drawn: Mapping[str, Any]):
    from ...config import ControllerConfig
    from ..lidar import Lidar, LidarConfig
    from ..plants import make_plant
    from ..random_worlds import random_world
    from ..runner import RunConfig
    from ..worlds.walkers import random_walkers

    cfg = ControllerConfig.from_dict(spec.config)
    rw = random_world(spec.world_seed)
    world = rw.world
    if drawn["walkers"]:
        half = 5.0  # random_world's field is 10 m square
        walkers = random_walkers(
            np.random.default_rng([spec.world_seed, 16]), drawn["walkers"], (-half, half, -half + 1.5, half - 1.5),
            duration_s=spec.duration_s, speed_range_mps=tuple(spec.faults["walker_speed_mps"]),
            keep_clear=(float(rw.start_m[0]), float(rw.start_m[1]), 1.0), world=world, height_m=float(rw.start_m[2]),
        )
        world = world.with_moving(walkers)
    lidar_cfg = LidarConfig.preset(drawn["lidar_preset"], range_noise_std_m=drawn["lidar_noise_std_m"],
                                   dropout_probability=drawn["dropout_probability"])
    lidar = Lidar(lidar_cfg, np.random.default_rng([spec.world_seed, 1]))
    run_cfg = RunConfig(
        duration_s=spec.duration_s, body_radius_m=spec.body_radius_m, seed=spec.world_seed,
        scan_latency_s=drawn["scan_latency_s"], position_noise_std_m=drawn["position_noise_std_m"],
        velocity_noise_std_mps=drawn["velocity_noise_std_mps"], yaw_noise_std_rad=drawn["yaw_noise_std_rad"],
        odometry_position_random_walk_m_per_sqrt_s=drawn["odometry_drift_m_per_sqrt_s"],
    )
    return cfg, rw, world, lidar, make_plant(spec.plant, cfg.model), run_cfg


def execute_safety_run(spec: SafetyRunSpec | Mapping[str, Any]) -> dict[str, Any]:
    """Run one campaign run and return its JSON record (module docstring). Never raises
    for a failing run: an exception becomes ``outcome: "error"`` with its message."""
    from ...controller import BackupController
    from ..metrics import run_metrics
    from ..runner import run_closed_loop
    from .execute import code_digest

    if not isinstance(spec, SafetyRunSpec):
        spec = SafetyRunSpec(**dict(spec))
    t0 = time.perf_counter()
    drawn = draw_faults(spec.world_seed, spec.faults)
    rec: dict[str, Any] = {
        "key": spec.key, "schema": SAFETY_SCHEMA, "index": spec.index, "world_seed": spec.world_seed,
        "plant": spec.plant, "config_name": spec.config_name, "settings_hash": spec.settings_hash,
        "faults": drawn, "body_radius_m": spec.body_radius_m,
        "safety_distance_m": spec.config["safety"]["distance_m"], "code_digest": code_digest(),
    }
    try:
        cfg, rw, world, lidar, plant, run_cfg = _build(spec, drawn)
        log = run_closed_loop(world, BackupController(cfg), plant, lidar, rw.goal_m, rw.start_m, run_cfg,
                              name=f"random-{spec.world_seed}")
    except Exception as exc:  # recorded, not raised: one bad run must not end a campaign
        rec.update(outcome="error", error=f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0)
        return rec
    m = run_metrics(log)
    moving = m["min_moving_clearance_m"]
    clear = m["min_true_distance_m"]
    if moving is not None:
        centre = moving + log.body_radius_m
        clear = centre if clear is None else min(clear, centre)
    rec.update(
        outcome=m["termination"], steps=m["steps"], duration_s=m["duration_s"], collisions=m["collisions"],
        min_true_distance_m=m["min_true_distance_m"], min_moving_clearance_m=moving, min_clearance_m=clear,
        min_lidar_distance_m=m["min_lidar_distance_m"], status_counts=m["status_counts"],
        solve_time_mean_ms=m["solve_time_mean_ms"], solve_time_max_ms=m["solve_time_max_ms"],
    )
    rec.update(recovery_chatter(log.command_mps, log.status, log.sample_time_s))
    rec.update(classify_contact(log, lidar.config.fov_rad, lidar.config.mount_yaw_rad, lidar.config.max_range_m))
    rec["wall_time_s"] = time.perf_counter() - t0
    rec["worker_pid"] = os.getpid()
    return rec


def run_safety_campaign(
    specs: Sequence[SafetyRunSpec], out_dir: str | Path, *, workers: int | None = None, scheduler: Any = None,
    progress: bool = True, on_record: Callable[[dict], None] | None = None, retry_errors: bool = False,
) -> tuple[list[dict[str, Any]], int]:
    """Run (or resume) ``specs`` into ``out_dir/results.jsonl``: every key already there is
    skipped. Routes as :func:`~pcmpc.sim.batch.executors.iter_results` (``scheduler="local"``:
    a Dask LocalCluster). Returns (the records of ``specs``, in order; how many were
    computed now)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    store = out / RESULTS_FILE
    done = finished_records(store, retry_errors=retry_errors)
    pending = list({s.key: s for s in specs if s.key not in done}.values())
    new = run_pending(execute_safety_run, pending, store, workers=workers, scheduler=scheduler, progress=progress,
                      desc="safety runs", label=lambda rec: f"{rec['plant']} {rec['outcome']}", on_record=on_record)
    by_key = {**done, **new}
    return [by_key[s.key] for s in specs if s.key in by_key], len(new)


#: what :func:`safety_rows` can group by besides the plant: whether the world had walkers,
#: and the sensor drawn (partial fields of view)
SAFETY_GROUPS = ("walkers", "lidar_preset")


def _group_label(rec: Mapping[str, Any], by: Sequence[str]) -> str:
    parts = [rec["plant"]]
    for g in by:
        if g == "walkers":
            parts.append("walkers" if rec["faults"]["walkers"] else "no walkers")
        else:
            parts.append(str(rec["faults"]["lidar_preset"]))
    return ", ".join(parts)


def safety_rows(records: Sequence[Mapping[str, Any]], by: Sequence[str] = ()) -> list[dict[str, Any]]:
    """One row per plant (and per value of each ``by`` of :data:`SAFETY_GROUPS`, e.g. the
    runs with and without walkers apart; the row's ``plant`` is then "kinematic, walkers"):
    runs, errors, collisions (runs with contact), contacts per :data:`CONTACT_CLASSES`
    (``contacts_<class>``, and ``contacts_unclassified`` for records older than the
    classification), outcomes, minimum
    clearance min / p0.1 / p1 / median (m, centre distance; numpy's linear percentiles),
    runs below d_s - 1 cm / d_s - 5 cm, fallback / recovery rates (share of steps, share of
    runs), chatter in recovery (runs with recovery, the worst chatter_max_per_1s, runs above
    2 per s, the median of chatter_per_s), mean wall time per run. Raises ValueError for an
    unknown ``by``."""
    bad = [g for g in by if g not in SAFETY_GROUPS]
    if bad:
        raise ValueError(f"by must hold names of {SAFETY_GROUPS}, got {list(by)!r}")
    rows = []
    labels = {id(r): _group_label(r, by) for r in records}
    for plant in dict.fromkeys(labels.values()):
        rs = [r for r in records if labels[id(r)] == plant]
        ok = [r for r in rs if r.get("outcome") != "error"]
        row: dict[str, Any] = {"plant": plant, "runs": len(rs), "errors": len(rs) - len(ok)}
        row["collision_runs"] = sum(1 for r in ok if r["collisions"] > 0)
        for c in CONTACT_CLASSES:
            row[f"contacts_{c}"] = sum(1 for r in ok if r.get("contact_class") == c)
        row["contacts_unclassified"] = sum(1 for r in ok if r["outcome"] == "collision" and not r.get("contact_class"))
        for o in ("reached", "stuck", "timeout", "collision"):
            row[o] = sum(1 for r in ok if r["outcome"] == o)
        d = np.array([r["min_clearance_m"] if r["min_clearance_m"] is not None else np.inf for r in ok])
        d_s = ok[0]["safety_distance_m"] if ok else math.nan
        fin = d[np.isfinite(d)]
        for name, q in (("min", 0.0), ("p0.1", 0.1), ("p1", 1.0), ("median", 50.0)):
            row[f"clearance_{name}_m"] = float(np.percentile(fin, q)) if fin.size else None
        row["safety_distance_m"] = d_s
        row["below_ds_1cm"] = int((d < d_s - 0.01).sum())
        row["below_ds_5cm"] = int((d < d_s - 0.05).sum())
        steps = sum(r["steps"] for r in ok) or 1
        for s in ("fallback", "recovery"):
            row[f"{s}_step_rate"] = sum(r["status_counts"].get(s, 0) for r in ok) / steps
            row[f"{s}_run_rate"] = sum(1 for r in ok if r["status_counts"].get(s, 0)) / max(len(ok), 1)
        rec_runs = [r for r in ok if r["recovery_time_s"] > 0]
        row["recovery_runs"] = len(rec_runs)
        row["chatter_max_per_1s"] = max((r["chatter_max_per_1s"] for r in rec_runs), default=0)
        row["chatter_runs_over_2"] = sum(1 for r in rec_runs if r["chatter_max_per_1s"] > 2)
        cps = [r["chatter_per_s"] for r in rec_runs if r["chatter_per_s"] is not None]
        row["chatter_median_per_s"] = float(np.median(cps)) if cps else None
        row["wall_time_mean_s"] = float(np.mean([r["wall_time_s"] for r in rs])) if rs else None
        rows.append(row)
    return rows


def _f(v: Any, fmt: str = ".3f") -> str:
    return "–" if v is None else format(v, fmt)


def safety_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """:func:`safety_rows` as three Markdown tables (clearance and outcomes; statuses and
    chatter; the contacts by class)."""
    s = ("| plant | runs | errors | runs with contact | reached / stuck / timeout | min clearance min / p0.1 / p1 / median (m) "
         "| d_s | runs below d_s-1cm / d_s-5cm |\n|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        s += (f"| {r['plant']} | {r['runs']} | {r['errors']} | {r['collision_runs']} | {r['reached']} / {r['stuck']} / "
              f"{r['timeout']} | {_f(r['clearance_min_m'])} / {_f(r['clearance_p0.1_m'])} / {_f(r['clearance_p1_m'])} / "
              f"{_f(r['clearance_median_m'])} | {_f(r['safety_distance_m'], '.2f')} "
              f"| {r['below_ds_1cm']} / {r['below_ds_5cm']} |\n")
    s += ("\n| plant | fallback steps / runs | recovery steps / runs | runs in recovery | chatter: worst sign changes "
          "in 1 s / runs > 2 per s / median per s | wall time per run (s) |\n|---|---|---|---|---|---|\n")
    for r in rows:
        s += (f"| {r['plant']} | {r['fallback_step_rate']:.2%} / {r['fallback_run_rate']:.1%} | "
              f"{r['recovery_step_rate']:.2%} / {r['recovery_run_rate']:.1%} | {r['recovery_runs']} | "
              f"{r['chatter_max_per_1s']} / {r['chatter_runs_over_2']} / {_f(r['chatter_median_per_s'], '.2f')} | "
              f"{_f(r['wall_time_mean_s'], '.1f')} |\n")
    s += ("\n| plant | runs with contact | static | walker, vehicle moving | walker, vehicle at rest "
          "| walker never in view (last 1 s) | unclassified |\n|---|---|---|---|---|---|---|\n")
    for r in rows:
        s += (f"| {r['plant']} | {r['collision_runs']} | {r['contacts_static']} | {r['contacts_walker_moving']} | "
              f"{r['contacts_walker_at_rest']} | {r['contacts_walker_unseen']} | {r['contacts_unclassified']} |\n")
    return s
