"""The solver interface: what ``BackupController`` (and the benchmarks) need of a solver.

Any object with this ``solve`` method plugs in: the compiled ``PenaltySolver`` (default),
the CasADi + IPOPT reference (``solver.ipopt.IpoptSolver``) and the alpaqa reference
(``solver.alpaqa_backend.AlpaqaSolver``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .result import SolveResult

if TYPE_CHECKING:  # pragma: no cover
    from ..problem import Problem

__all__ = ["Solver"]


@runtime_checkable
class Solver(Protocol):
    """Solves one OCP instance.

    ``solve(problem, warm_start=None, time_budget_s=None) -> SolveResult`` promises:

    * ``problem``: a :class:`pcmpc.problem.Problem` with the solver's horizon N (a
      mismatch raises ``ValueError``); it is not modified.
    * ``warm_start``: the starting input sequence, shape (N, 3), m/s, local frame, or
      None (zeros); non-finite entries are replaced and the start is clipped to the box.
    * ``time_budget_s``: wall-clock budget in seconds, or None (the solver's default).
      A solver stops at or soon after it (``SolveStatus.DEADLINE``) and returns its best
      iterate.
    * The result's ``inputs_mps`` has shape (N, 3) and lies in the input box whenever it is
      finite; numerical trouble is reported in ``status`` (``NOT_FINITE`` ...), never raised.
    * ``max_violation_m`` is measured against ``problem.cloud_m`` at ``problem.distance_m``
      over the constrained steps j = 2..N.
    """

    def solve(
        self,
        problem: "Problem",
        warm_start: np.ndarray | None = None,
        time_budget_s: float | None = None,
    ) -> SolveResult: ...
