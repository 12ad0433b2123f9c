"""Optional backend: the same OCP solved by alpaqa (ALM around PANOC with L-BFGS).

An independent formulation for tests and benchmarks, like ``solver/ipopt.py``: the cost
and the predicted positions are rebuilt from the prediction matrices
(``solver/_casadi_ocp.py``, not the compiled kernels), and the safety constraints are
handed to alpaqa's augmented Lagrangian method as

    g_ji(u) = |p_j(u) - o_i|^2  in  D = [d^2, +inf),   j = 2..N,

with d = ``problem.distance_m``, and the input box as alpaqa's box C (PANOC projects on
it). Needs ``alpaqa`` (tested with 1.1.0a2: ``pip install alpaqa==1.1.0a2``), CasADi,
and a C compiler with CMake and Ninja (alpaqa compiles the CasADi functions to C and
loads them; the interpreted route, ``MinimizationProblemDescription.build()``, needs the
same CasADi as alpaqa's bundled one: alpaqa 1.1.0a2 bundles 3.8.1 and cannot read what
CasADi 3.8.2 serializes, so it is not used).

Settings: alpaqa's defaults (``ALMParams()``, ``PANOCParams()``, ``LBFGS.Params()``,
structured L-BFGS directions, ApproxKKT stopping criterion, memory 10) except the two
tolerances, matched to pcmpc's defaults (``SolverConfig``):

* ``ALMParams.tolerance`` (the final inner tolerance ε) = 1e-2, pcmpc's ``tolerance``:
  both are the norm (inf) of a fixed-point / approximate-KKT residual in units of the
  cost gradient.
* ``ALMParams.dual_tolerance`` (δ, the ALM's bound on the constraint residual, in the
  units of g: m^2) = d^2 - (d - t)^2 = 2 d t - t^2 with t = ``constraint_tolerance_m``
  = 1e-3 m, pcmpc's ``constraint_tolerance_m``: a 1 mm violation of d. With d = 0.71 m
  this is 1.42e-3 m^2.

Everything else stays at alpaqa's default (initial penalty 1, penalty factor 10,
initial inner tolerance 1, inner tolerance factor 0.1, 100 ALM and 100 PANOC
iterations per inner solve, 5 min time limit unless ``time_budget_s`` is given).

Two ways to build the problem (``structure``):

* ``"instance"`` (default): one compiled problem per instance, the data as constants,
  and only the pairs the problem's exact culling keeps (step j against
  ``cloud_m[:step_counts[j]]``: the same pairs pcmpc's kernels may visit; the feasible
  set is unchanged because no input in the box brings p_j within d of the others). The
  fairest solve time for alpaqa; code generation and compiling take seconds per
  instance (``build_time_s``), cached by alpaqa on disk (keyed by the problem's
  content, so a rerun of the same instances loads instead of compiling).
* ``"parametric"``: one compiled problem per (horizon, model, weights, capacity), the
  instance data a parameter, capacity the cloud size rounded up to a power of two
  (>= 64) unless ``capacity`` fixes it, every step against every slot (no culling;
  unused slots far away). Compiles once, then each instance only sets the parameter
  (``build_time_s`` ~ 0), the way a controller would use it; each evaluation does
  (N - 1) x capacity pairs, so it is slower per iteration than "instance".

``solve_time_s`` is alpaqa's own ``elapsed_time`` of the ALM solve (no graph building,
no code generation, no loading). ``build_time_s`` (attribute, last solve) is the rest.
Result fields: ``inner_iterations`` = PANOC iterations summed over the ALM iterations,
``outer_iterations`` = ALM iterations, ``fixed_point_residual`` = alpaqa's final ε (its
stopping criterion value), ``penalty`` = the norm of the final penalty vector Σ.
Status: Converged -> CONVERGED, MaxTime -> DEADLINE, MaxIter -> MAX_ITERATIONS,
NotFinite -> NOT_FINITE (also when the returned inputs are not finite), NoProgress /
Interrupted -> MAX_ITERATIONS (stopped early, finite, not converged).
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import os
import sys
import tempfile
import time

import numpy as np

from ..problem import Problem
from .result import SolveResult, SolveStatus

__all__ = ["AlpaqaSolver", "STRUCTURES"]

STRUCTURES = ("instance", "parametric")
_MIN_CAPACITY = 64

# Loaded parametric problems, keyed by (horizon, model, weights, limits, capacity).
_PARAMETRIC: dict[tuple, object] = {}


def _capacity(points: int) -> int:
    return max(_MIN_CAPACITY, 1 << max(0, int(points) - 1).bit_length())


@contextlib.contextmanager
def _build_lock():
    """Hold an exclusive lock on alpaqa's cache directory: alpaqa compiles every problem
    in one shared CMake build directory and indexes them in one shelve file, so two
    processes compiling at once (a test run beside a benchmark) would break each other."""
    from alpaqa.cache import get_alpaqa_cache_dir

    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    cache = get_alpaqa_cache_dir()
    os.makedirs(cache, exist_ok=True)
    with open(os.path.join(cache, ".pcmpc-build.lock"), "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextlib.contextmanager
def _quiet():
    """Send file descriptors 1 and 2 (CMake, Ninja, the compiler, alpaqa's "Loading"
    line) to a log, under the build lock; on an error, the log's tail goes into the
    exception."""
    with _build_lock(), _redirected():
        yield


@contextlib.contextmanager
def _redirected():
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        except Exception as exc:
            sys.stdout.flush()
            log.seek(0)
            tail = log.read()[-4000:].decode(errors="replace")
            raise RuntimeError(f"alpaqa could not build the problem ({exc}); build log tail:\n{tail}") from exc
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _digest(*parts) -> str:
    h = hashlib.sha1()
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(np.ascontiguousarray(part, dtype=float).tobytes())
        else:
            h.update(repr(part).encode())
    return h.hexdigest()[:16]


class AlpaqaSolver:
    """Solve a Problem with alpaqa's ALM + PANOC (see the module docstring).

    tolerance: ALMParams.tolerance (ε). constraint_tolerance_m: the violation of d, in
    metres, that ALMParams.dual_tolerance (δ, m^2) is set to. structure: "instance" or
    "parametric". capacity: for "parametric", a fixed number of point slots (one
    compiled problem for every cloud up to that size; larger clouds raise ValueError);
    default: the cloud size rounded up to a power of two (>= 64). alm_params /
    panoc_params / lbfgs_params: overrides of alpaqa's other defaults (dicts), empty by
    default. ``prepare(problem)`` builds ahead of ``solve`` (keeps compiling out of a
    timed loop). Compiling holds a lock on alpaqa's cache directory (shared by processes).
    """

    def __init__(
        self,
        tolerance: float = 1e-2,
        constraint_tolerance_m: float = 1e-3,
        structure: str = "instance",
        capacity: int | None = None,
        alm_params: dict | None = None,
        panoc_params: dict | None = None,
        lbfgs_params: dict | None = None,
    ):
        try:
            import alpaqa  # noqa: F401
            import casadi  # noqa: F401
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("AlpaqaSolver needs alpaqa and casadi: pip install alpaqa==1.1.0a2 casadi") from exc
        if structure not in STRUCTURES:
            raise ValueError(f"structure must be one of {STRUCTURES}, got {structure!r}")
        if not tolerance > 0 or not constraint_tolerance_m > 0:
            raise ValueError(f"tolerances must be > 0, got {tolerance!r}, {constraint_tolerance_m!r}")
        self.tolerance = float(tolerance)
        self.constraint_tolerance_m = float(constraint_tolerance_m)
        self.structure = structure
        if capacity is not None and int(capacity) < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity!r}")
        self.capacity = None if capacity is None else int(capacity)
        self.alm_params = dict(alm_params or {})
        self.panoc_params = dict(panoc_params or {})
        self.lbfgs_params = dict(lbfgs_params or {})
        self.build_time_s = 0.0
        self.last_stats: dict | None = None
        self._last_instance: tuple[str, object] | None = None

    # ---- problem construction ----------------------------------------------------
    def _instance_problem(self, problem: Problem):
        import alpaqa as pa
        import casadi as ca

        from ._casadi_ocp import build_ocp

        cfg = problem.config
        name = "pcmpc_" + _digest(
            "instance", cfg.horizon_steps, cfg.model, cfg.weights, cfg.limits, problem.velocity_mps,
            problem.reference, problem.input_reference_mps, problem.previous_input_mps, problem.cloud_m,
            problem.step_counts, problem.distance_m, problem.moving_m, problem.moving_distance_m,
            problem.unknown_m, problem.unknown_distance_m,
        )
        if self._last_instance is not None and self._last_instance[0] == name:
            return self._last_instance[1]  # the same instance again (benchmark repeats)
        ocp = build_ocp(problem, cull=True, sym=ca.MX.sym)
        desc = pa.minimize(ocp.f, ocp.x).subject_to_box((ocp.lower, ocp.upper))
        m = ocp.num_constraints
        if m:
            desc = desc.subject_to(ocp.g, (ocp.lower_bounds, np.full(m, np.inf)))
        with _quiet():
            loaded = desc.with_name(name).compile(sym=ca.MX.sym)
        self._last_instance = (name, loaded)
        return loaded

    def _parametric_problem(self, problem: Problem):
        import alpaqa as pa
        import casadi as ca

        from ._casadi_ocp import build_parametric_ocp, parameter_value

        cfg = problem.config
        if problem.moving_m.shape[1] or problem.unknown_m.shape[0]:
            raise ValueError("structure='parametric' supports cloud points only; use structure='instance' for "
                             "problems with moving obstacles or unknown-space points")
        cap = _capacity(problem.cloud_m.shape[0]) if self.capacity is None else self.capacity
        key = (cfg.horizon_steps, cfg.model, cfg.weights, cfg.limits, cap)
        loaded = _PARAMETRIC.get(key)
        if loaded is None:
            ocp = build_parametric_ocp(cfg, cap)
            m = ocp.num_constraints
            desc = (
                pa.minimize(ocp.f, ocp.x)
                .subject_to_box((ocp.lower, ocp.upper))
                .subject_to(ocp.g, (np.full(m, ocp.d2), np.full(m, np.inf)))
                .with_param(ocp.param, parameter_value(problem, cap))
                .with_name("pcmpc_param_" + _digest("parametric", *key))
            )
            with _quiet():
                loaded = desc.compile(sym=ca.MX.sym)
            _PARAMETRIC[key] = loaded
        loaded.param = parameter_value(problem, cap)
        m = loaded.num_constraints
        loaded.general_bounds.lower = np.full(m, problem.distance_m**2)
        loaded.general_bounds.upper = np.full(m, np.inf)
        return loaded

    def prepare(self, problem: Problem) -> float:
        """Build (generate, compile, load) the problem ahead of ``solve``, so that a
        benchmark can keep the compiler out of the timed loop; returns the seconds it
        took (also left in ``build_time_s``)."""
        t0 = time.perf_counter()
        self._load(problem)
        self.build_time_s = time.perf_counter() - t0
        return self.build_time_s

    def _load(self, problem: Problem):
        if self.structure == "instance":
            return self._instance_problem(problem)
        return self._parametric_problem(problem)

    # ---- solve -------------------------------------------------------------------
    def solve(self, problem: Problem, warm_start: np.ndarray | None = None, time_budget_s: float | None = None) -> SolveResult:
        import alpaqa as pa

        t_build = time.perf_counter()
        cfg = problem.config
        N = cfg.horizon_steps
        ap = self._load(problem)
        d = problem.distance_m
        t = min(self.constraint_tolerance_m, d)
        alm = {"tolerance": self.tolerance, "dual_tolerance": 2.0 * d * t - t * t, **self.alm_params}
        if time_budget_s is not None:
            alm["max_time"] = datetime.timedelta(seconds=float(time_budget_s))
        solver = pa.ALMSolver(alm, pa.PANOCSolver(self.panoc_params, self.lbfgs_params))
        lo = np.tile(cfg.limits.lower, N)
        hi = np.tile(cfg.limits.upper, N)
        x0 = np.zeros(3 * N) if warm_start is None else np.clip(np.asarray(warm_start, float).reshape(-1), lo, hi)
        y0 = np.zeros(ap.num_constraints)
        self.build_time_s = time.perf_counter() - t_build
        x, _, stats = solver(ap, x0, y0, asynchronous=False)
        self.last_stats = stats
        u_opt = np.asarray(x, dtype=float).reshape(N, 3)
        st = stats["status"]
        if not np.all(np.isfinite(u_opt)) or st == pa.SolverStatus.NotFinite:
            status = SolveStatus.NOT_FINITE
        elif st == pa.SolverStatus.Converged:
            status = SolveStatus.CONVERGED
        elif st == pa.SolverStatus.MaxTime:
            status = SolveStatus.DEADLINE
        else:  # MaxIter, NoProgress, Interrupted
            status = SolveStatus.MAX_ITERATIONS
        finite = status is not SolveStatus.NOT_FINITE
        return SolveResult(
            inputs_mps=u_opt,
            status=status,
            inner_iterations=int(stats["inner"]["iterations"]),
            outer_iterations=int(stats["outer_iterations"]),
            solve_time_s=stats["elapsed_time"].total_seconds(),
            cost=float(problem.cost(u_opt)) if finite else float("nan"),
            max_violation_m=float(problem.max_violation_m(u_opt)) if finite else float("nan"),
            fixed_point_residual=float(stats["ε"]),
            penalty=float(stats["norm_penalty"]),
        )
