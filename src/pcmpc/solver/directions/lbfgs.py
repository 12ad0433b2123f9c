"""L-BFGS directions on PANOC's fixed-point residual (the paper's PANOC).

PANOC (solver.panoc) looks for a zero of the residual r(u) = u - Pi(u - gamma grad psi(u));
L-BFGS models the inverse Jacobian of r from the pairs s = u+ - u, y = r+ - r, and the
direction is d = -H r by the two-loop recursion. The memory is a ring buffer in
LbfgsWork (S, Y rows; rho = 1 / s^T y; alpha scratch); ``head`` is the next row to write
and ``count`` the number of valid pairs, both owned by the caller.
"""

from __future__ import annotations

import numba as nb

from ..common import dot

__all__ = ["lbfgs_direction", "lbfgs_update"]


@nb.njit(cache=True, nogil=True)
def lbfgs_direction(r, lb, head, count, d):  # pragma: no cover - compiled
    """d = -H r by the two-loop recursion over the ``count`` newest pairs (count >= 1)."""
    n = r.shape[0]
    mem = lb.S.shape[0]
    S = lb.S
    Yb = lb.Y
    rho_buf = lb.rho
    alpha_buf = lb.alpha
    for i in range(n):
        d[i] = r[i]
    idx = head
    for k in range(count):
        idx = (idx - 1) % mem
        al = rho_buf[idx] * dot(S[idx], d)
        alpha_buf[idx] = al
        for i in range(n):
            d[i] -= al * Yb[idx, i]
    newest = (head - 1) % mem
    yy = dot(Yb[newest], Yb[newest])
    h0 = 1.0 / (rho_buf[newest] * yy)
    for i in range(n):
        d[i] *= h0
    idx = (head - count) % mem
    for k in range(count):
        be = rho_buf[idx] * dot(Yb[idx], d)
        coef = alpha_buf[idx] - be
        for i in range(n):
            d[i] += coef * S[idx, i]
        idx = (idx + 1) % mem
    for i in range(n):
        d[i] = -d[i]


@nb.njit(cache=True, nogil=True)
def lbfgs_update(x, xnew, r, rnew, lb, head, count):  # pragma: no cover - compiled
    """Store the pair (xnew - x, rnew - r) with the cautious (positive curvature) rule.

    Returns (head, count, accepted)."""
    n = x.shape[0]
    mem = lb.S.shape[0]
    sy = 0.0
    ss = 0.0
    for i in range(n):
        si = xnew[i] - x[i]
        yi = rnew[i] - r[i]
        lb.S[head, i] = si
        lb.Y[head, i] = yi
        sy += si * yi
        ss += si * si
    if ss > 0.0 and sy > 1e-12 * ss:
        lb.rho[head] = 1.0 / sy
        head = (head + 1) % mem
        if count < mem:
            count += 1
        return head, count, True
    return head, count, False
