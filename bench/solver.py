"""Solver benchmark: pcmpc's solver configurations (penalty / ALM outer loop; projected
Newton or PANOC inner solver; Newton, Gauss-Newton or L-BFGS directions; bench/_common.py
SOLVERS) against IPOPT on seeded instances.

Instances: pcmpc.sim.instances (cylinder ahead, wall, corridor with baffles), all 360
lidar points, solved from a cold start (zero inputs) as the paper's tables would.
Every configuration runs on the same instances in the same process, side by side: the
pcmpc configurations interleaved per instance and repeat, so machine noise hits all alike.

    .venv/bin/python bench/solver.py                    # N = 20 and 40, 20 instances per kind
    .venv/bin/python bench/solver.py --instances 5 --no-ipopt
    .venv/bin/python bench/solver.py --no-ipopt --baseline 9f89af5 --solvers default panoc-lbfgs
                     # before / after: another commit's solver (same configurations) interleaved
    .venv/bin/python bench/solver.py --models omni diff_drive ackermann --instances 10
                     # the motion models side by side (default solver), cost against IPOPT

Prints a Markdown table: per method, horizon and instance kind, the median / p95 / max
solve time over all solves (instances x repeats), the max over instances of each
instance's fastest repeat (the algorithmic worst case, free of the preemptions that
dominate "max" on a shared machine), median inner iterations, max
violation of d_s, and the quality: the cost ratio against the best IPOPT optimum of the
instance (IPOPT from zero inputs and from the multi-start's solution; median, p95, max,
how many above 1.01, how many below the IPOPT optimum with their largest violation).
"pcmpc default, multi-start" is the default solver inside the controller's multi-start
(bench/_common.py MultiStartSolver), its time all starts together. Also prints the
cold-start time of a fresh process (import + first controller step), with the compiled
kernel cache warm and with it empty.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

from pcmpc.config import ControllerConfig, ModelConfig, SolverConfig
from pcmpc.sim.instances import KINDS, make_instances
from pcmpc.solver import PenaltySolver

from _common import (  # noqa: E402  (bench/ is on sys.path)
    RATIO_HEADER,
    SOLVER_KEYS,
    SOLVERS,
    MultiStartSolver,
    baseline_factory,
    command_line,
    cost_ratio_stats,
    describe,
    ipopt_best_costs,
    machine_line,
    progress,
    ratio_cells,
)


def run_solver(name, solver_factory, instances, cfg, repeats):
    """One solver over all instances (used for IPOPT, which is too slow to interleave)."""
    return run_interleaved({name: solver_factory}, instances, cfg, repeats, name)[name]


def run_interleaved(factories, instances, cfg, repeats, label):
    """Every solver on every instance, interleaved per instance and repeat (so that machine
    noise hits all alike). Returns {name: [(instance, [results])]}."""
    solvers = {name: f(cfg) for name, f in factories.items()}
    rows = {name: [] for name in solvers}
    with progress(len(instances), label) as bar:
        for inst in instances:
            prob = inst.problem(cfg)
            results = {name: [] for name in solvers}
            for _ in range(repeats):
                for name, solver in solvers.items():
                    results[name].append(solver.solve(prob))
            for name in solvers:
                rows[name].append((inst, results[name]))
            bar.update(1)
    return rows


def summarise(rows, ref_costs=None):
    out = {}
    for kind in KINDS:
        sel = [(i, rs) for i, rs in rows if i.kind == kind]
        if not sel:
            continue
        times = np.array([r.solve_time_s for _, rs in sel for r in rs]) * 1e3
        iters = np.array([rs[0].inner_iterations for _, rs in sel])
        viol = max(rs[0].max_violation_m for _, rs in sel) * 1e3
        ok = sum(rs[0].status.value == "converged" for _, rs in sel)
        quality = cost_ratio_stats([] if ref_costs is None else [
            (rs[0].cost, ref_costs[(i.kind, i.seed)], rs[0].max_violation_m) for i, rs in sel
            if np.isfinite(ref_costs.get((i.kind, i.seed), np.nan))])
        # Per instance the fastest of its repeats: what the algorithm needs on that instance
        # without the preemptions of a shared machine; its max is the algorithmic worst case.
        best = np.array([min(r.solve_time_s for r in rs) for _, rs in sel]) * 1e3
        out[kind] = dict(
            median=np.median(times), p95=np.percentile(times, 95), max=times.max(), worst_best=best.max(),
            iters=np.median(iters), viol=viol, quality=quality, converged=f"{ok}/{len(sel)}",
        )
    return out


def cold_start_s(cache_dir: str | None) -> float:
    code = (
        "import time; t=time.perf_counter(); import numpy as np; from pcmpc import BackupController;"
        "c=BackupController(); c.step([0.5,0,0],[5,0,0],np.array([[1.5,0.1]]));"
        "print(time.perf_counter()-t)"
    )
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def models_table(args) -> int:
    """Per model kind, horizon and instance kind: solve times, iterations, violation and the
    cost ratio to IPOPT, the default solver. Same instances for every model (the ground
    models take the forward component of the instance's velocity)."""
    print()
    print("| model | N | kind | median ms | p95 ms | max ms | max over instances of min over repeats ms "
          f"| median iters | max viol. mm | {RATIO_HEADER} | converged |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for n in args.horizons:
        instances = make_instances(args.instances, seed=1000, config=ControllerConfig(horizon_steps=n))
        for kind in args.models:
            cfg = ControllerConfig(horizon_steps=n, model=ModelConfig(kind=kind))
            ref_costs = None
            if not args.no_ipopt:
                from pcmpc.solver.ipopt import IpoptSolver

                rows = run_solver(f"IPOPT {kind} N={n}", lambda cfg: IpoptSolver(), instances, cfg, 1)
                ref_costs = {(i.kind, i.seed): rs[0].cost for i, rs in rows}
            factory = {kind: lambda cfg: PenaltySolver(cfg.solver, cfg.horizon_steps, model=cfg.model)}
            rows = run_interleaved(factory, instances, cfg, args.repeats, f"{kind} N={n}")[kind]
            for ikind, st in summarise(rows, ref_costs).items():
                print(f"| {kind} | {n} | {ikind} | {st['median']:.3f} | {st['p95']:.3f} | {st['max']:.3f} | "
                      f"{st['worst_best']:.3f} | {st['iters']:.0f} | {st['viol']:.2f} | {ratio_cells(st['quality'])} | "
                      f"{st['converged']} |")
            sys.stdout.flush()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", type=int, default=20, help="instances per kind (default 20)")
    ap.add_argument("--repeats", type=int, default=10, help="solves per instance (default 10)")
    ap.add_argument("--horizons", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--no-ipopt", action="store_true", help="skip the IPOPT reference")
    ap.add_argument("--no-cold-start", action="store_true")
    ap.add_argument("--no-multistart", action="store_true", help="no multi-start row")
    ap.add_argument("--ipopt-cache", metavar="JSON", default=None,
                    help="reuse / extend IPOPT results from this file (the references take ~20 s per N = 40 solve)")
    ap.add_argument("--solvers", nargs="+", choices=sorted(SOLVER_KEYS), default=None,
                    help="only these named configurations (default: all, plus the paper-like penalty schedule)")
    ap.add_argument("--baseline", metavar="REV", default=None,
                    help="also run git revision REV's solver on the same configurations, interleaved")
    ap.add_argument("--models", nargs="+", choices=["omni", "diff_drive", "ackermann"], default=None,
                    help="instead: the motion models side by side (model.kind; default solver), interleaved")
    args = ap.parse_args(argv)

    print(f"# pcmpc solver benchmark — {machine_line()}")
    print(f"# command: {command_line(argv)}")
    if args.models:
        return models_table(args)
    chosen = [SOLVER_KEYS[k] for k in args.solvers] if args.solvers else list(SOLVERS)
    methods = {}
    for name in chosen:
        settings = SOLVERS[name]
        if name == "default":
            label = f"pcmpc default ({describe(settings)})"
        elif settings == SolverConfig():
            continue  # the default under another name
        else:
            label = f"pcmpc {name}"
        methods[label] = lambda cfg, st=settings: PenaltySolver(st, cfg.horizon_steps)
        if args.baseline:
            cls = baseline_factory(args.baseline, settings)
            methods[f"baseline {args.baseline}: {label.removeprefix('pcmpc ')}"] = cls
    if not args.solvers:
        methods["pcmpc PANOC + L-BFGS, paper-like c0=1, x1.75"] = lambda cfg: PenaltySolver(
            SolverConfig(inner="panoc", direction="lbfgs", initial_penalty=1.0, penalty_update_factor=1.75),
            cfg.horizon_steps,
        )
    print()
    if "default" in chosen and not args.no_multistart:
        methods["pcmpc default, multi-start"] = lambda cfg: MultiStartSolver(cfg)
    print()
    print("| solver | N | kind | median ms | p95 ms | max ms | max over instances of min over repeats ms "
          f"| median iters | max viol. mm | {RATIO_HEADER} | converged |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for n in args.horizons:
        cfg = ControllerConfig(horizon_steps=n)
        instances = make_instances(args.instances, seed=1000, config=cfg)
        ref_costs = None
        table = {}
        rows_by = run_interleaved(methods, instances, cfg, args.repeats, f"pcmpc N={n}")
        if not args.no_ipopt:
            extra = {}
            ms_rows = rows_by.get("pcmpc default, multi-start", [])
            for inst, rs in ms_rows:
                extra[(inst.kind, inst.seed)] = [rs[0].inputs_mps]
            ref_costs, zero = ipopt_best_costs(instances, cfg, extra, args.ipopt_cache)
            table["IPOPT (CasADi, exact Hessian; from zero inputs)"] = summarise(
                [(i, [zero[(i.kind, i.seed)]]) for i in instances], ref_costs)
        for name, rows in rows_by.items():
            table[name] = summarise(rows, ref_costs)
        for name, per_kind in table.items():
            for kind, s in per_kind.items():
                print(f"| {name} | {n} | {kind} | {s['median']:.3f} | {s['p95']:.3f} | {s['max']:.3f} | "
                      f"{s['worst_best']:.3f} | "
                      f"{s['iters']:.0f} | {s['viol']:.2f} | {ratio_cells(s['quality'])} | {s['converged']} |")
        sys.stdout.flush()
    if not args.no_cold_start:
        warm = cold_start_s(None)
        with tempfile.TemporaryDirectory() as tmp:
            empty = cold_start_s(tmp)
        print()
        print("| cold start (fresh process: import + controller + first step) | s |")
        print("| --- | --- |")
        print(f"| compiled-kernel cache warm | {warm:.2f} |")
        print(f"| cache empty (compiles every kernel) | {empty:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
