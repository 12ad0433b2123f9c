"""Solvers for the OCP: PANOC inside a penalty or augmented-Lagrangian outer loop."""

from .outer import PanocSolver
from .result import SolveResult, SolveStatus

__all__ = ["PanocSolver", "SolveResult", "SolveStatus"]
