"""Solvers for the OCP behind one interface (:class:`Solver`): the compiled
:class:`PenaltySolver` (projected Newton or PANOC inside a penalty or augmented-Lagrangian
outer loop); CasADi + IPOPT and alpaqa references (``solver.ipopt``,
``solver.alpaqa_backend``, imported on demand: they need the dev extras).

Parts: outer.py (outer loop, PenaltySolver), pnewton.py and panoc.py (inner solvers),
directions/ (Newton / Gauss-Newton with the Riccati LQ solve, L-BFGS), common.py (status
codes, counters, shared helpers), clock.py (deadline clock for kernels), result.py.
"""

from .base import Solver
from .outer import PanocSolver, PenaltySolver
from .result import SolveResult, SolveStatus

__all__ = ["Solver", "PenaltySolver", "PanocSolver", "SolveResult", "SolveStatus"]
