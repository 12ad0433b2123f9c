"""How the controller compares a solution with braking (docs/design.md, "Fallback
policy"): the rank order of violation sums, and the split of the static cloud that ranks
young moving tracks' returns with the predictions."""

from __future__ import annotations

import numpy as np

from .problem import FIRST_CONSTRAINED_STEP, step_min_r2_kernel

__all__ = ["excess_sums", "ranks_better", "clearly_better", "reverses", "ReversalDwell", "YoungPoints"]


def excess_sums(violations, tol: float) -> list[float]:
    """Per rank, the violations beyond the tolerance summed over the horizon (m): what
    ranks_better compares (moving out of an intrusion lowers the later steps' violations
    even when the first controllable step cannot be fixed)."""
    return [float(np.maximum(v - tol, 0.0).sum()) for v in violations]


def ranks_better(ours: list[float], theirs: list[float], eps: float = 1e-9) -> bool:
    """Lexicographic comparison of violation sums in rank order: True when ``ours`` is
    smaller at the first rank where the two differ (by more than eps)."""
    for a, b in zip(ours, theirs):
        if a < b - eps:
            return True
        if a > b + eps:
            return False
    return False


def clearly_better(ours: list[float], theirs: list[float], relative: float, absolute: float,
                   eps: float = 1e-9) -> bool:
    """ranks_better with a margin: at the first rank where the two differ (by more than
    eps), ``ours`` is lower by more than ``relative * theirs`` and by more than
    ``absolute`` (same unit as the sums). The recovery hysteresis: a new plan replaces
    the one being flown only for a clear gain."""
    for a, b in zip(ours, theirs):
        if abs(a - b) <= eps:
            continue
        return a < b and b - a > max(relative * b, absolute)
    return False


#: a command component is signed only when |u| >= this (m/s, or rad/s for a ground
#: model's yaw rate); the chatter measure (sim.batch.safety.CHATTER_DEADBAND_MPS) uses
#: this constant, so the hysteresis acts on exactly the reversals the measure counts
REVERSAL_DEADBAND = 0.05


def reverses(u_new: np.ndarray, u_old: np.ndarray, deadband: float = REVERSAL_DEADBAND) -> bool:
    """True when some component of u_new has the opposite sign of u_old's (both at least
    ``deadband`` away from 0)."""
    a, b = np.asarray(u_new, dtype=float), np.asarray(u_old, dtype=float)
    return bool(np.any(((a >= deadband) & (b <= -deadband)) | ((a <= -deadband) & (b >= deadband))))


class ReversalDwell:
    """At most one sign reversal of each command axis per ``steps`` control steps while in
    RECOVERY (safety.recovery_reversal_dwell_s; docs/design.md, "Fallback policy").

    The sent commands of a RECOVERY stretch are recorded (``record``): per axis the last
    sign (|u| >= deadband) and the steps since it last reversed. ``held`` names the axes on
    which a RECOVERY command would reverse again too soon; the controller sends 0 there
    (no sign: the axis coasts down on the model's lag) instead of the reversal. Reversals
    at least ``steps`` apart put at most ceil(1 s / (steps T_s)) of them in any 1-s
    window: 2 with the default 0.6 s at 10 Hz (the chatter target)."""

    def __init__(self, steps: int, deadband: float = REVERSAL_DEADBAND):
        self.steps = int(steps)
        self.deadband = float(deadband)
        self.reset()

    def reset(self) -> None:
        self._sign = np.zeros(3)
        self._since = np.full(3, np.iinfo(np.int64).max // 2, dtype=np.int64)

    def held(self, u0: np.ndarray) -> np.ndarray:
        """(3,) bool: axes on which u0 reverses the last sign fewer than ``steps`` steps
        after that axis last reversed."""
        sign = np.where(np.abs(u0) >= self.deadband, np.sign(u0), 0.0)
        return (sign * self._sign < 0.0) & (self._since + 1 < self.steps)

    def record(self, u0: np.ndarray, recovery: bool) -> None:
        """The command sent this step (its first input, in the frame ``held`` is asked in)
        and whether it was a RECOVERY command. Any other command ends the stretch: the
        next RECOVERY starts with no sign (an optimal command's reversal, smooth by its
        rate cost, must not lock the first escape; the chatter measure, too, counts sign
        changes within unbroken RECOVERY stretches), but the steps since the last
        reversal keep counting across stretches (the measure's 1-s window spans short
        stretches with optimal steps between them)."""
        self._since += 1
        if not recovery:
            self._sign = np.zeros(3)
            return
        sign = np.where(np.abs(u0) >= self.deadband, np.sign(u0), 0.0)
        self._since[(sign * self._sign) < 0.0] = 0
        self._sign = np.where(sign != 0.0, sign, self._sign)


class YoungPoints:
    """The static cloud split for the decision: structure_m (S, 2) and young_m (Y, 2), body
    frame. young_m are the current returns of tracks flagged moving but too young to be
    released from the static cloud (perception's Scene.young_mask). The OCP keeps d from
    them where they are, like from any point; when a solution that violates something is
    compared with braking, they rank with the predicted positions, not with the
    structure: in a crowd, the way out of one person's path passes near another person
    who has just appeared, and ranking that person as a wall made the vehicle brake while
    the first one walked into it (docs/results_real_world.md). The split is made on first
    use: most steps never compare with braking."""

    def __init__(self, static_m: np.ndarray, young_mask: np.ndarray):
        self._static, self._mask = static_m, young_mask
        self._split: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def split(cls, static_m: np.ndarray, young_mask: np.ndarray) -> "YoungPoints":
        return cls(static_m, young_mask)

    def _parts(self) -> tuple[np.ndarray, np.ndarray]:
        if self._split is None:
            self._split = (np.ascontiguousarray(self._static[~self._mask]),
                           np.ascontiguousarray(self._static[self._mask]))
        return self._split

    @property
    def structure_m(self) -> np.ndarray:
        return self._parts()[0]

    @property
    def young_m(self) -> np.ndarray:
        return self._parts()[1]

    def violations(self, P: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Per constrained step, (structure, young) violations max(0, d - distance), m."""
        j0 = FIRST_CONSTRAINED_STEP
        out = []
        for pts in self._parts():
            r2 = np.full(P.shape[0] - j0, np.inf)
            if pts.shape[0]:
                step_min_r2_kernel(P, pts, np.full(P.shape[0], pts.shape[0], dtype=np.int64), j0, r2)
            out.append(np.maximum(0.0, distance_m - np.sqrt(r2)))
        return out[0], out[1]
