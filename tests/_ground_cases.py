"""Seeded OCP instances for the ground-model tests: a few cylinders and a wall as point
clouds, a goal in any direction (ahead, beside, behind: the base must turn), a moving
start (speed, yaw rate or steering angle). Only instances whose braking sequence keeps
the footprint d_s + 2 cm clear are kept, so a zero-violation solution exists."""

from __future__ import annotations

import math

import numpy as np

from pcmpc.config import ControllerConfig, ModelConfig
from pcmpc.footprint import FootprintConfig
from pcmpc.models import make_model
from pcmpc.problem import Problem


def ground_config(kind: str, footprint: str = "circle", horizon_steps: int = 20, **solver) -> ControllerConfig:
    """The default controller with model.kind = kind, the Jackal polygon or the point
    footprint, and a ground-sized safety distance (the Jackal's d_s: 0.35 m about the
    centre, or 0.10 m of clearance around the polygon)."""
    fp = FootprintConfig(kind="polygon") if footprint == "polygon" else FootprintConfig()
    d = 0.1 if footprint == "polygon" else 0.35
    return ControllerConfig(model=ModelConfig(kind=kind), footprint=fp, horizon_steps=horizon_steps,
                            safety={"distance_m": d}, solver=solver or {})


def _circle_points(cx: float, cy: float, r: float, spacing: float = 0.05) -> np.ndarray:
    n = max(8, int(2 * math.pi * r / spacing))
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _wall_points(a, b, spacing: float = 0.05) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, int(np.hypot(*(b - a)) / spacing) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + t * (b - a)


def make_case(config: ControllerConfig, seed: int) -> Problem:
    """A feasible instance drawn from ``seed`` (resampled until braking is safe)."""
    rng = np.random.default_rng([seed, 7])
    model = make_model(config.model)
    lo, hi = model.input_box(config.limits)
    for _ in range(200):
        pts = []
        for _ in range(rng.integers(1, 4)):
            ang = rng.uniform(-math.pi, math.pi)
            rad = rng.uniform(0.9, 2.5)
            pts.append(_circle_points(rad * math.cos(ang), rad * math.sin(ang), rng.uniform(0.1, 0.4)))
        if rng.uniform() < 0.5:
            x = rng.uniform(1.2, 2.5)
            side = rng.choice([-1.0, 1.0])
            pts.append(_wall_points([x, side * rng.uniform(0.3, 0.8)], [x, side * 2.5]))
        ang = rng.uniform(-math.pi, math.pi) if rng.uniform() < 0.3 else rng.uniform(-1.2, 1.2)
        dist = rng.uniform(2.0, 5.0)
        # One obstacle across the way (on the line to the goal, or straight ahead): most
        # instances are constrained.
        f, off = rng.uniform(0.8, 1.3), rng.uniform(-0.3, 0.3)
        oa = ang if rng.uniform() < 0.5 else 0.0
        pts.append(_circle_points(f * math.cos(oa) - off * math.sin(oa), f * math.sin(oa) + off * math.cos(oa),
                                  rng.uniform(0.15, 0.4)))
        cloud = np.concatenate(pts)
        reference = np.array([dist * math.cos(ang), dist * math.sin(ang), 0.0, 0.0, 0.0, 0.0])
        v0 = rng.uniform(0.0, 0.8)
        s0 = rng.uniform(0.5 * lo[1], 0.5 * hi[1])
        u_prev = np.array([v0, s0, 0.0])
        prob = Problem.build(config, [v0, 0.0, 0.0], reference, cloud, previous_input_mps=u_prev, channels=[v0, s0])
        brake = model.brake_inputs(prob.velocity_mps, prob.channels, config.horizon_steps, config.limits, False)
        if prob.initial_step_violation_m() > 0.0:
            continue
        if prob.max_violation_m(brake, cloud, config.safety.distance_m + 0.02) == 0.0:
            return prob
    raise RuntimeError(f"no feasible case for seed {seed}")  # pragma: no cover


def closed_loop(cfg: ControllerConfig, cloud_world: np.ndarray, goal, vref, steps: int):
    """The controller on its own model as the plant (MotionModel.propagate over T_s), the
    cloud static in the world: positions (steps, 2) and yaws (steps,). Every command's
    predicted violation must be within the solver's tolerance."""
    from pcmpc import BackupController, Waypoint

    ctrl = BackupController(cfg)
    model = ctrl.model
    pos, yaw, ch, vel = np.zeros(3), 0.0, np.zeros(2), np.zeros(3)
    out, yaws = [], []
    for _ in range(steps):
        c, s = math.cos(yaw), math.sin(yaw)
        local = (cloud_world - pos[:2]) @ np.array([[c, -s], [s, c]])
        cmd = ctrl.step(vel, Waypoint(np.asarray(goal, float), np.asarray(vref, float)), local, position_m=pos,
                        yaw_rad=yaw, yaw_rate_radps=ch[1])
        assert cmd.predicted_violation_m <= cfg.solver.constraint_tolerance_m
        nxt = model.propagate(vel, yaw, ch, cmd.inputs_mps[0], cfg.model.sample_time_s)
        pos, yaw, ch, vel = pos + nxt.offset_m, nxt.yaw_rad, nxt.channels, nxt.velocity_mps
        out.append(pos[:2].copy())
        yaws.append(yaw)
    return np.array(out), np.array(yaws)
