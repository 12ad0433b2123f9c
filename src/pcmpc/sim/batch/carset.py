"""The ``car:`` world set of ``pcmpc bench-worlds``: car-like scenarios generated for the
batch's car (:mod:`pcmpc.sim.worlds.car_scenarios`), written as primitive YAML worlds,
each with its own start/goal pair.

Syntax: ``car:A-B`` (every kind, seeds A..B), ``car:i,j,...`` (seeds), ``car:KIND:A-B``
or ``car:KIND,KIND:A-B`` (kinds of :data:`~pcmpc.sim.worlds.car_scenarios.CAR_KINDS`),
each optionally ``@FOLDER`` (where the files go; default: the batch's
``OUT/worlds/car-<car digest>``, the digest of the car the scenarios were derived for, so
two cars never share files). The car is the controller configuration's
(:meth:`~pcmpc.sim.worlds.car_geometry.CarShape.from_config`: model.kind ackermann).
The set is named ``car`` or, with one kind, ``car_<kind>`` (its own summary row).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

__all__ = ["CAR_PREFIX", "car_world_set", "car_folder_name"]

CAR_PREFIX = "car:"


def car_folder_name(shape) -> str:
    """``car-<digest>``: the folder name of the scenarios derived for ``shape`` (CarShape)."""
    text = json.dumps([shape.circle_offsets_m, shape.circle_radius_m, shape.min_turning_radius_m,
                       shape.safety_distance_m])
    return "car-" + hashlib.sha1(text.encode()).hexdigest()[:8]


def _parse(body: str, spec: str) -> tuple[list[str], list[int]]:
    from ..worlds.car_scenarios import CAR_KINDS
    from .worldsets import parse_indices

    kinds_text, _, seeds_text = body.rpartition(":")
    kinds = [k.strip() for k in kinds_text.split(",") if k.strip()] if kinds_text else list(CAR_KINDS)
    for k in kinds:
        if k not in CAR_KINDS:
            raise ValueError(f"{spec}: scenario kind must be one of {', '.join(CAR_KINDS)}, got {k!r}")
    if not kinds:
        raise ValueError(f"{spec}: name at least one kind ({', '.join(CAR_KINDS)}) before the seeds")
    try:
        seeds = parse_indices(seeds_text)
    except ValueError as exc:
        raise ValueError(f"{spec}: seeds: {exc}") from None
    if not seeds:
        raise ValueError(f"{spec}: give the seeds, e.g. car:0-5 or car:turn:0-5")
    return list(dict.fromkeys(kinds)), seeds


def car_world_set(spec: str, config, generated_dir: str | Path | None):
    """The WorldSet of a ``car:`` argument (module docstring), its files written (or found
    unchanged) in the folder, each world's start/goal in ``pairs``. ``config``: the
    batch's ControllerConfig. Raises ValueError for a bad argument or a non-ackermann
    configuration."""
    from ..worlds.car_geometry import CarShape
    from ..worlds.car_scenarios import car_scenarios, write_car_scenarios
    from .worldsets import StartGoal, WorldEntry, WorldSet

    body = spec[len(CAR_PREFIX):]
    folder_text = None
    if "@" in body:
        body, folder_text = body.split("@", 1)
    kinds, seeds = _parse(body, spec)
    try:
        shape = CarShape.from_config(config)
    except ValueError as exc:
        raise ValueError(f"{spec}: the car: set is derived for the controller's car: {exc} (use --config car)") from None
    if folder_text is not None:
        folder = Path(folder_text)
    elif generated_dir is not None:
        folder = Path(generated_dir) / car_folder_name(shape)
    else:
        raise ValueError(f"{spec}: give a folder (car:...@FOLDER): this batch has no output folder")
    scenarios = car_scenarios(shape, seeds, kinds)
    paths = write_car_scenarios(folder, scenarios)
    entries, pairs = [], {}
    for sc, p in zip(scenarios, paths):
        entries.append(WorldEntry(sc.name, str(p.resolve()), "yaml"))
        pairs[sc.name] = (StartGoal(sc.start_m, sc.goal_m, sc.start_yaw_rad, "car"),)
    name = f"car_{kinds[0]}" if len(kinds) == 1 else "car"
    return WorldSet(name, tuple(entries), (), pairs)
