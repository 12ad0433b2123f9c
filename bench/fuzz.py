"""Fuzzed calls of BackupController.step (issue 15, item 6): a benchmark, not a test.

Every call draws its arguments from a seeded generator that mixes valid values with the
kinds of garbage a robot stack produces: NaN / inf / huge finite numbers (1e308), wrong
shapes and dtypes, strings, booleans, empty and oversized clouds, partial LaserScans with
NaN / inf / negative ranges, stamps out of order or in the future, sensor poses and fields
of view. A call is a **defect** unless it either raises ``ValueError`` (whose message
names an argument) or returns a command whose velocity is finite and inside the input box.
Anything else — another exception, a warning from numpy (overflow, invalid value), a
non-finite or out-of-box command — is counted and the first few are printed with their
seed so they can be replayed.

    .venv/bin/python bench/fuzz.py --calls 1000000          # the issue's size (~15-30 min here)
    .venv/bin/python bench/fuzz.py --calls 20000 --seed 3
    .venv/bin/python bench/fuzz.py --calls 500000 --start 500000 --checkpoint 50000   # the second half

Calls are independent in blocks of ``--new-controller-every``: call i draws from
``default_rng([seed, i])`` and the controller is fresh at every multiple of the block, so
``--start`` (a multiple of it) splits a long run into pieces that together make the same calls.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

from _common import command_line, machine_line, progress  # noqa: E402  (bench/ is on sys.path)

ARGS = ("velocity_mps", "waypoint", "cloud", "position_m", "yaw_rad", "stamp_s", "odometry_stamp_s", "now_s",
        "field_of_view", "sensor_pose", "time_budget_s")
_BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e20, 0.0, -0.0)


def _number(rng):
    r = rng.random()
    if r < 0.7:
        return float(rng.normal(0.0, 2.0))
    if r < 0.9:
        return _BAD_FLOATS[rng.integers(len(_BAD_FLOATS))]
    return ("1.0", True, None, [1.0], complex(1, 1))[rng.integers(5)]


def _vector(rng, n):
    r = rng.random()
    if r < 0.75:
        return rng.normal(0.0, 1.0, n)
    if r < 0.9:
        v = rng.normal(0.0, 1.0, n)
        v[rng.integers(n)] = _BAD_FLOATS[rng.integers(len(_BAD_FLOATS))]
        return v
    return (rng.normal(0.0, 1.0, n + 1), "fast", None, np.ones(n, dtype=bool), np.ones(n, dtype=complex),
            [[1.0] * n])[rng.integers(6)]


def _cloud(rng):
    from pcmpc import LaserScan

    r = rng.random()
    if r < 0.35:
        return rng.uniform(-6.0, 6.0, (int(rng.integers(0, 400)), 2))
    if r < 0.6:
        n = int(rng.integers(1, 1100))
        span = float(rng.choice([math.pi / 2, math.pi, 1.5 * math.pi, 2 * math.pi]))
        ranges = rng.uniform(0.05, 12.0, n)
        ranges[rng.random(n) < 0.1] = np.nan
        ranges[rng.random(n) < 0.1] = np.inf
        ranges[rng.random(n) < 0.02] = -1.0
        try:
            return LaserScan(ranges, angle_min_rad=-span / 2 + float(rng.normal(0, 0.1)),
                             angle_increment_rad=span / max(n - 1, 1), range_min_m=0.05, range_max_m=10.0)
        except ValueError:
            return ranges  # not a valid scan: hand the raw array over instead
    if r < 0.8:
        c = rng.uniform(-6.0, 6.0, (int(rng.integers(1, 50)), int(rng.choice([1, 2, 3, 4]))))
        c.flat[rng.integers(c.size)] = _BAD_FLOATS[rng.integers(len(_BAD_FLOATS))]
        return c
    return ("points", [[1.0, 2.0], [3.0]], np.zeros((5, 2), dtype=np.int32), None, np.zeros((0, 2)),
            rng.uniform(-100.0, 100.0, (int(rng.integers(5000, 20000)), 2)))[rng.integers(6)]


def _kwargs(rng, t):
    from pcmpc.perception import FieldOfView

    kw = {}
    if rng.random() < 0.7:
        kw["position_m"] = _vector(rng, 3)
    if rng.random() < 0.5:
        kw["yaw_rad"] = _number(rng)
    if rng.random() < 0.6:
        kw["stamp_s"] = t + float(rng.normal(0.0, 0.05)) if rng.random() < 0.9 else _number(rng)
        if rng.random() < 0.5:
            kw["odometry_stamp_s"] = t + float(rng.normal(0.0, 0.05))
        if rng.random() < 0.5:
            kw["now_s"] = t + (0.0 if rng.random() < 0.8 else float(rng.normal(0.0, 1.0)))
    elif rng.random() < 0.05:
        kw["now_s"] = t  # without stamp_s: refused by name
    if rng.random() < 0.1:
        kw["field_of_view"] = FieldOfView(-0.7, 0.7, 0.1, 8.0) if rng.random() < 0.8 else "wide"
    if rng.random() < 0.1:
        kw["sensor_pose"] = _vector(rng, 3)
    if rng.random() < 0.1:
        kw["time_budget_s"] = _number(rng)
    return kw


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--new-controller-every", type=int, default=500,
                    help="a fresh controller every K calls (state: warm start, tracks, memory)")
    ap.add_argument("--start", type=int, default=0,
                    help="index of the first call, a multiple of --new-controller-every: calls [start, start + calls) "
                         "are then exactly those of one longer run, so a long run can be split or continued")
    ap.add_argument("--checkpoint", type=int, default=0, metavar="K",
                    help="print the running counts every K calls (a killed run still tells what it covered)")
    args = ap.parse_args(argv)
    if args.start < 0 or args.start % args.new_controller_every:
        ap.error(f"--start must be a multiple of --new-controller-every ({args.new_controller_every}), got {args.start}")
    from pcmpc import BackupController, ControllerConfig

    cfg = ControllerConfig()
    lo, hi = cfg.limits.lower, cfg.limits.upper
    counts = {"value_error": 0, "command": 0, "defect": 0}
    defects = []
    t0 = time.perf_counter()
    ctrl = None
    with progress(args.calls, "fuzzed calls", unit="call") as bar:
        for i in range(args.start, args.start + args.calls):
            if i % args.new_controller_every == 0:
                ctrl = BackupController(cfg)
            rng = np.random.default_rng([args.seed, i])
            t = 0.1 * (i % args.new_controller_every)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")
                    warnings.simplefilter("ignore", category=UserWarning)  # UnstampedWarning, once
                    cmd = ctrl.step(_vector(rng, 3), _vector(rng, 3 if rng.random() < 0.8 else 6), _cloud(rng),
                                    **_kwargs(rng, t))
                v = cmd.velocity_local_mps
                ok = bool(np.all(np.isfinite(cmd.velocity_mps)) and np.all(np.isfinite(v))
                          and np.all(v >= lo - 1e-9) and np.all(v <= hi + 1e-9))
                counts["command" if ok else "defect"] += 1
                if not ok and len(defects) < 10:
                    defects.append((i, f"command out of box or non-finite: {cmd.velocity_mps}"))
            except ValueError as exc:
                named = any(a in str(exc) for a in ARGS) or "scan." in str(exc) or "fov" in str(exc)
                counts["value_error" if named else "defect"] += 1
                if not named and len(defects) < 10:
                    defects.append((i, f"ValueError naming no argument: {exc}"))
            except Exception as exc:  # noqa: BLE001 - a defect: counted and shown
                counts["defect"] += 1
                if len(defects) < 10:
                    defects.append((i, f"{type(exc).__name__}: {exc}"))
            bar.update(1)
            if args.checkpoint and (i + 1 - args.start) % args.checkpoint == 0:
                print(f"# checkpoint: calls [{args.start}, {i + 1}): {counts}, {time.perf_counter() - t0:.0f} s",
                      flush=True)
    wall = time.perf_counter() - t0
    print(f"# Fuzzed BackupController.step — {machine_line()}")
    print(f"# command: {command_line(argv)}")
    print()
    print("| calls | ValueError naming an argument | finite in-box command | defects | wall s | calls / s |")
    print("| --- | --- | --- | --- | --- | --- |")
    first = f" [{args.start}, {args.start + args.calls})" if args.start else ""
    print(f"| {args.calls}{first} | {counts['value_error']} | {counts['command']} | {counts['defect']} | {wall:.0f} | "
          f"{args.calls / wall:.0f} |")
    for i, what in defects:
        print(f"- call {i} (replay: `np.random.default_rng([{args.seed}, {i}])`): {what}")
    return 1 if counts["defect"] else 0


if __name__ == "__main__":
    sys.exit(main())
