"""Real-time factor of the simulated plants alone (no NMPC, no lidar).

Drives each plant through the same piecewise-constant, seeded velocity references (each
axis in [-1, 1] m/s, held 0.5-2.5 s) at the controller's period T_s = 0.1 s, and prints:
simulated seconds, wall seconds, real-time factor (simulated / wall), and the median and
99th-percentile wall time of one control step (one ``plant.step`` call).

Target: the whole closed loop runs >= 3x faster than real time, so the plant alone should
be >= 20x. The default configuration (numba backend, 5 ms inner step) is the one to read;
the other rows show the cost of other inner steps and of rotorpy's own integrator.

Usage:  .venv/bin/python bench/quadrotor_realtime.py [--duration 60] [--seed 0] [--check]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from pcmpc.config import ModelConfig
from pcmpc.sim.plants import KinematicPlant, QuadrotorPlant

TARGET_RTF = 20.0


def references(seed: int, duration_s: float, period_s: float) -> np.ndarray:
    """Piecewise-constant references, shape (steps, 3), m/s, world frame."""
    rng = np.random.default_rng(seed)
    steps = int(round(duration_s / period_s))
    out = []
    while len(out) < steps:
        u = rng.uniform(-1.0, 1.0, 3)
        out += [u] * int(round(rng.uniform(0.5, 2.5) / period_s))
    return np.array(out[:steps])


def measure(plant, refs: np.ndarray, period_s: float) -> dict:
    plant.reset([0.0, 0.0, 2.0])
    t0 = time.perf_counter()
    plant.step(np.zeros(3), period_s)  # first call: loads / compiles the kernels
    first = time.perf_counter() - t0
    plant.reset([0.0, 0.0, 2.0])
    per_step = np.empty(len(refs))
    wall0 = time.perf_counter()
    for k, u in enumerate(refs):
        t = time.perf_counter()
        plant.step(u, period_s)
        per_step[k] = time.perf_counter() - t
    wall = time.perf_counter() - wall0
    sim = len(refs) * period_s
    return {
        "sim": sim,
        "wall": wall,
        "rtf": sim / wall,
        "median_ms": 1e3 * float(np.median(per_step)),
        "p99_ms": 1e3 * float(np.percentile(per_step, 99)),
        "first_s": first,
        "peak_rotor": getattr(plant, "peak_rotor_speed_radps", float("nan")),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per row (default 60)")
    parser.add_argument("--rotorpy-duration", type=float, default=5.0, help="simulated seconds for the slow rotorpy backend row")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check", action="store_true", help=f"exit 1 if the default row is below {TARGET_RTF:g}x")
    args = parser.parse_args(argv)

    model = ModelConfig()
    period = model.sample_time_s
    refs = references(args.seed, args.duration, period)
    rows = [
        ("kinematic", "-", "-", KinematicPlant(model), refs),
        ("quadrotor", "numba", "5 (default)", QuadrotorPlant(model), refs),
        ("quadrotor", "numba", "2.5", QuadrotorPlant(model, inner_step_s=0.0025), refs),
        ("quadrotor", "numba", "1", QuadrotorPlant(model, inner_step_s=0.001), refs),
        ("quadrotor", "numba", "10", QuadrotorPlant(model, inner_step_s=0.01), refs),
        ("quadrotor", "rotorpy", "5", QuadrotorPlant(model, backend="rotorpy"),
         references(args.seed, args.rotorpy_duration, period)),
    ]
    header = f"{'plant':<10} {'backend':<8} {'inner ms':>11} {'sim s':>7} {'wall s':>8} {'RTF':>9} {'median ms':>10} {'p99 ms':>8} {'1st call s':>10} {'peak rad/s':>10}"
    print(header)
    print("-" * len(header))
    default_rtf = None
    for name, backend, inner, plant, r in rows:
        m = measure(plant, r, period)
        if backend == "numba" and inner.startswith("5"):
            default_rtf = m["rtf"]
        print(
            f"{name:<10} {backend:<8} {inner:>11} {m['sim']:>7.1f} {m['wall']:>8.3f} {m['rtf']:>8.0f}x "
            f"{m['median_ms']:>10.3f} {m['p99_ms']:>8.3f} {m['first_s']:>10.3f} {m['peak_rotor']:>10.0f}"
        )
        sys.stdout.flush()
    print(f"\ntarget for the plant alone: >= {TARGET_RTF:g}x real time; default quadrotor row: {default_rtf:.0f}x")
    if args.check and (default_rtf is None or default_rtf < TARGET_RTF):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
