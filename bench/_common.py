"""Shared helpers of the benchmark scripts: the machine line, the command line, a
progress bar on stderr (the tables go to stdout), and the named solver configurations
that the tables compare; ``load_baseline`` imports another commit's pcmpc beside this one
(for before/after tables measured in one run)."""

from __future__ import annotations

import importlib
import io
import os
import platform
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

from tqdm import tqdm

from pcmpc.config import SolverConfig

#: named solver configurations (outer method, inner solver, direction); "default" is
#: SolverConfig() whatever it is
SOLVERS = {
    "default": SolverConfig(),
    "penalty, projected Newton": SolverConfig(method="penalty", inner="projected_newton", direction="newton"),
    "ALM, projected Newton": SolverConfig(method="alm", inner="projected_newton", direction="newton"),
    "penalty, projected Gauss-Newton": SolverConfig(inner="projected_newton", direction="gauss_newton"),
    "penalty, PANOC + Newton": SolverConfig(inner="panoc", direction="newton"),
    "penalty, PANOC + L-BFGS (the paper's)": SolverConfig(inner="panoc", direction="lbfgs"),
    "ALM, PANOC + L-BFGS": SolverConfig(method="alm", inner="panoc", direction="lbfgs"),
}
#: short names for command-line options
SOLVER_KEYS = {
    "default": "default",
    "projected-newton": "penalty, projected Newton",
    "alm-projected-newton": "ALM, projected Newton",
    "projected-gauss-newton": "penalty, projected Gauss-Newton",
    "panoc-newton": "penalty, PANOC + Newton",
    "panoc-lbfgs": "penalty, PANOC + L-BFGS (the paper's)",
    "alm-panoc-lbfgs": "ALM, PANOC + L-BFGS",
}


def describe(settings: SolverConfig) -> str:
    """'penalty, projected_newton, newton' for a table row."""
    return f"{settings.method.value}, {settings.inner.value}, {settings.direction.value}"


def progress(total: int, desc: str, unit: str = "it") -> tqdm:
    return tqdm(total=total, desc=desc, unit=unit, leave=False, file=sys.stderr)


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{time.strftime('%Y-%m-%d %H:%M')}, {platform.node()}, {cpu}, {os.cpu_count()} cores, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}")


def command_line(argv) -> str:
    rest = list(argv) if argv is not None else sys.argv[1:]
    return " ".join([os.path.relpath(sys.executable), os.path.relpath(sys.argv[0]), *rest])


def load_baseline(rev: str):
    """Import pcmpc as it was at git revision ``rev`` as the package ``pcmpc_baseline``,
    beside the current one (same process, so both are measured in one interleaved run).

    The tree is extracted with ``git archive`` into ~/.cache/pcmpc-baseline/<commit>/ and
    reused (with its compiled-kernel cache) on the next run. Only the core is meant to be
    used from it (config, problem, solver): its modules import each other relatively.
    """
    root = Path(__file__).resolve().parent.parent
    sha = subprocess.run(["git", "-C", str(root), "rev-parse", rev], capture_output=True, text=True,
                         check=True).stdout.strip()
    base = Path.home() / ".cache" / "pcmpc-baseline" / sha
    pkg = base / "pcmpc_baseline"
    if not pkg.is_dir():
        data = subprocess.run(["git", "-C", str(root), "archive", sha, "src/pcmpc"], capture_output=True,
                              check=True).stdout
        tmp = base.with_name(sha + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(tmp, filter="data")
        (tmp / "src" / "pcmpc").rename(tmp / "pcmpc_baseline")
        shutil.rmtree(base, ignore_errors=True)
        tmp.rename(base)
    if str(base) not in sys.path:
        sys.path.insert(0, str(base))
    return importlib.import_module("pcmpc_baseline")


def baseline_factory(rev: str, settings: SolverConfig):
    """A factory cfg -> solver-like object that solves this checkout's Problem instances
    with revision ``rev``'s default solver class and ``settings`` (rebuilt as that
    revision's config from the same dictionary)."""
    old = load_baseline(rev)
    from pcmpc_baseline.config import ControllerConfig as OldConfig
    from pcmpc_baseline.problem import Problem as OldProblem
    solver_mod = importlib.import_module("pcmpc_baseline.solver")
    cls = getattr(solver_mod, "PenaltySolver", None) or getattr(solver_mod, "PanocSolver")

    class _Baseline:
        def __init__(self, cfg):
            d = _known_to(OldConfig, cfg.to_dict())
            d["solver"] = _plain(settings)
            self.cfg = OldConfig.from_dict(d)
            self.solver = cls(self.cfg.solver, self.cfg.horizon_steps)

            self._last = (None, None)

        def solve(self, problem, warm_start=None, time_budget_s=None):
            # The old Problem is built once per instance, outside the solve (as for the
            # current solver, whose Problem the caller builds): only solve time is compared.
            if self._last[0] is not problem:
                self._last = (problem, OldProblem.build(
                    self.cfg, problem.velocity_mps, problem.reference, problem.cloud_m,
                    previous_input_mps=problem.previous_input_mps,
                    input_reference_mps=problem.input_reference_mps))
            return self.solver.solve(self._last[1], warm_start, time_budget_s)

    del old
    return _Baseline


def _known_to(cls, data: dict) -> dict:
    """``data`` without the keys an older config class does not have (sections added
    since, e.g. footprint, model.kind), recursively; the caller's config must use their
    defaults for the comparison to mean anything."""
    import dataclasses

    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for key, value in data.items():
        if key not in fields:
            continue
        sub = fields[key].default_factory if fields[key].default_factory is not dataclasses.MISSING else None
        out[key] = _known_to(sub, value) if isinstance(value, dict) and dataclasses.is_dataclass(sub) else value
    return out


def _plain(settings: SolverConfig) -> dict:
    from pcmpc.config import ControllerConfig

    return ControllerConfig(solver=settings).to_dict()["solver"]


class MultiStartSolver:
    """The default solver with the controller's multi-start (pcmpc.multistart) around it, as
    a solver-like object for the instance benchmarks: from a cold start (the warm start is
    zeros, as for the single-start rows), the brake start of the configuration's fallback,
    the detour starts; ranked like the controller does for a PenaltySolver without unknown
    space (the cloud's violation beyond the tolerance), then by cost. No hysteresis state
    carries over between instances (reset before each solve)."""

    def __init__(self, cfg, settings: SolverConfig | None = None):
        import dataclasses

        from pcmpc import BackupController
        from pcmpc.controller import _ranks_better
        from pcmpc.multistart import MultiStart
        from pcmpc.solver import PenaltySolver

        self.cfg = cfg.replace(solver=settings) if settings is not None else cfg
        self.solver = PenaltySolver(self.cfg.solver, self.cfg.horizon_steps)
        self._brake = BackupController(self.cfg.replace(multistart={"enabled": False})).fallback_inputs
        self._ms = MultiStart(dataclasses.replace(self.cfg.multistart, enabled=True))
        self._better = _ranks_better
        self.last_report = None

    def solve(self, problem, warm_start=None, time_budget_s=None):
        import numpy as np

        n = problem.horizon_steps
        warm = np.zeros((n, 3)) if warm_start is None else np.asarray(warm_start, dtype=float)
        tol = self.cfg.solver.constraint_tolerance_m
        self._ms.reset()
        res = self._ms.solve(self.solver, problem, warm, lambda: self._brake(problem.velocity_mps), time_budget_s,
                             lambda r: [0.0, max(0.0, r.max_violation_m - tol), 0.0], self._better)
        self.last_report = self._ms.last_report
        return res


def cost_ratio_stats(pairs) -> dict:
    """Quality of a solver against a reference optimum: pairs of (cost, reference cost,
    violation m) per instance -> median / p95 / max of cost / reference, how many exceed
    1.01, how many are below the reference by more than 1e-4 (a better minimum) and the
    largest violation (mm) among those."""
    import numpy as np

    if not pairs:
        return dict(median=float("nan"), p95=float("nan"), max=float("nan"), over=0, below=0, below_viol=float("nan"))
    r = np.array([c / ref for c, ref, _ in pairs])
    below = [v for (c, ref, v) in pairs if c < ref * (1 - 1e-4)]
    return dict(median=float(np.median(r)), p95=float(np.percentile(r, 95)), max=float(r.max()),
                over=int((r > 1.01).sum()), below=len(below),
                below_viol=1e3 * max(below) if below else float("nan"))


def ratio_cells(q: dict) -> str:
    """The quality columns of a table row: median | p95 | max | > 1.01 | below (viol. mm)."""
    import math

    def f(x):
        return "–" if not math.isfinite(x) else f"{x:.5f}"

    below = f"{q['below']}" + (f" ({q['below_viol']:.2f})" if q["below"] else "")
    return f"{f(q['median'])} | {f(q['p95'])} | {f(q['max'])} | {q['over']} | {below}"


RATIO_HEADER = "cost / IPOPT median | p95 | max | # > 1.01 | # below IPOPT (max viol. mm)"


def ipopt_best_costs(instances, cfg, extra_starts, cache_path=None, label="IPOPT", include_zero=True):
    """The best IPOPT optimum per instance: IPOPT from zero inputs and from each extra start
    (e.g. the multi-start's solution, so that a lower minimum that pcmpc found is checked
    by IPOPT from there). extra_starts: {(kind, seed): [inputs (N, 3), ...]}. Returns
    ({(kind, seed): cost}, {(kind, seed): zero-start SolveResult}); include_zero False: the
    extra starts only (the caller ran IPOPT from zero). cache_path: a JSON file
    of earlier results (same N, kind, seed, start digest) reused and extended."""
    import hashlib
    import json
    import os

    import numpy as np

    from pcmpc.solver.ipopt import IpoptSolver

    cache = {}
    if cache_path and os.path.exists(cache_path):
        with open(cache_path) as fh:
            cache = json.load(fh)
    ipopt = IpoptSolver()
    best, zero = {}, {}
    n = cfg.horizon_steps
    with progress(len(instances), f"{label} N={n}") as bar:
        for inst in instances:
            prob = inst.problem(cfg)
            key = (inst.kind, inst.seed)
            starts = ([None] if include_zero else []) + list(extra_starts.get(key, []))
            costs = []
            for s in starts:
                digest = "zero" if s is None else hashlib.sha1(np.round(np.asarray(s), 9).tobytes()).hexdigest()[:12]
                ck = f"{n}:{inst.kind}:{inst.seed}:{digest}"
                if ck in cache and s is not None:
                    costs.append(cache[ck]["cost"] if cache[ck]["viol"] <= 1e-3 else np.inf)
                    continue
                r = ipopt.solve(prob, warm_start=s)
                cache[ck] = {"cost": r.cost, "viol": r.max_violation_m}
                if s is None:
                    zero[key] = r
                costs.append(r.cost if r.max_violation_m <= 1e-3 else np.inf)
            finite = [c for c in costs if np.isfinite(c)]
            best[key] = min(finite) if finite else float("nan")
            bar.update(1)
    if cache_path:
        with open(cache_path, "w") as fh:
            json.dump(cache, fh)
    return best, zero
