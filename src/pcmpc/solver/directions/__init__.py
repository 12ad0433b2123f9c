"""Search directions for the inner solvers: structured Newton / Gauss-Newton (newton.py,
with the O(N) Riccati LQ solve of riccati.py) and L-BFGS (lbfgs.py, the paper's PANOC)."""

from .lbfgs import lbfgs_direction, lbfgs_update
from .newton import (
    DIRECTION_GAUSS_NEWTON,
    DIRECTION_LBFGS,
    DIRECTION_NEWTON,
    ENTRY_DEPTH_M,
    newton_direction_kernel,
    position_hessians_kernel,
    step_cap_kernel,
)
from .riccati import riccati_direction_kernel

__all__ = [
    "DIRECTION_GAUSS_NEWTON", "DIRECTION_LBFGS", "DIRECTION_NEWTON", "ENTRY_DEPTH_M",
    "lbfgs_direction", "lbfgs_update", "newton_direction_kernel", "position_hessians_kernel",
    "riccati_direction_kernel", "step_cap_kernel",
]
