"""Solvers for the OCP: projected Newton or PANOC inside a penalty or augmented-Lagrangian
outer loop (PanocSolver); CasADi + IPOPT and alpaqa references (ipopt, alpaqa_backend)."""

from .outer import PanocSolver
from .result import SolveResult, SolveStatus

__all__ = ["PanocSolver", "SolveResult", "SolveStatus"]
