"""PANOC (Stella, Themelis, Sopasakis, Patrinos 2017), compiled, allocation-free.

Minimises psi(u) = f(u) + safety term over the input box, with
  * the forward-backward step  u_bar = Pi_box(u - gamma grad psi(u)),  r = u - u_bar;
  * the forward-backward envelope  phi(u) = psi(u) - grad psi(u)^T r + |r|^2 / (2 gamma);
  * directions d: L-BFGS on the fixed-point residual (pairs s = du, y = dr), or the
    structured Newton direction of solver.newton (exact / Gauss-Newton Hessian on the
    inputs the FB step leaves free, by a Riccati recursion);
  * a line search on the FBE over u+ = u - (1 - tau) r + tau d, tau = 1, 1/2, ..., and the
    safe projected-gradient step (tau = 0) when it fails;
  * an adaptive Lipschitz estimate (finite differences to start, doubled whenever the
    quadratic upper bound fails at u_bar), gamma = 0.95 / L, sigma = 0.05 / (4 gamma).
The returned point is u_bar (inside the box). Stop when |r|_inf / gamma <= tol.

The cost kernel is called directly (a compiled call), so one solve runs without the
interpreter.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..problem import cost_grad_kernel
from .clock import monotonic_ns
from .newton import DIRECTION_LBFGS, ENTRY_DEPTH_M, newton_direction_kernel, step_cap_kernel

__all__ = [
    "panoc_kernel",
    "STATUS_CONVERGED",
    "STATUS_MAX_ITER",
    "STATUS_NOT_FINITE",
    "STATUS_DEADLINE",
    "WORK_ROWS",
]

STATUS_CONVERGED = 0
STATUS_MAX_ITER = 1
STATUS_NOT_FINITE = 2
STATUS_DEADLINE = 3
WORK_ROWS = 13
#: length of the stats counter array
STATS_SIZE = 7
_GAMMA_L = 0.95
_MAX_LINE_SEARCH = 10


@nb.njit(cache=True, nogil=True)
def _project(x, step, g, lo, hi, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        v = x[i] - step * g[i]
        a = lo[i]
        b = hi[i]
        out[i] = a if v < a else (b if v > b else v)


@nb.njit(cache=True, nogil=True)
def _dot(a, b):  # pragma: no cover
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@nb.njit(cache=True, nogil=True)
def fd_lipschitz(x, grad, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y,
                 nb_idx, nb_meta, r_list2, margin2, xplus, gplus, P, V, LP, LV, stats):  # pragma: no cover
    """Lipschitz estimate |grad psi(x + delta) - grad psi(x)| / |delta| of the gradient at x
    (grad = grad psi(x)), delta_i = max(1e-6 |x_i|, 1e-6); xplus, gplus (3N,) work. Counts
    one evaluation in stats[6]. May be non-finite; the caller clamps."""
    n = x.shape[0]
    nd = 0.0
    for i in range(n):
        delta = max(1e-6 * abs(x[i]), 1e-6)
        xplus[i] = x[i] + delta
        nd += delta * delta
    stats[6] += 1
    cost_grad_kernel(xplus, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx,
                     nb_meta, r_list2, margin2, gplus, P, V, LP, LV)
    ng = 0.0
    for i in range(n):
        dg = gplus[i] - grad[i]
        ng += dg * dg
    return np.sqrt(ng / nd)


@nb.njit(cache=True, nogil=True)
def panoc_kernel(
    u, lo, hi, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y,
    nb_idx, nb_meta, r_list2, margin2,
    tol, max_iter, deadline_ns, W, S, Yb, rho_buf, alpha_buf, P, V, LP, LV, stats,
    direction, H2, gain, feed, Pm, pv, scratch, free, svec,
):  # pragma: no cover - compiled
    """Run PANOC from u (3N,), in place: on return u holds the solution u_bar.

    lo, hi (3N,): the input box per flat entry. deadline_ns: CLOCK_MONOTONIC time (ns,
    see solver.clock) at which to stop with the current u_bar (checked every iteration).
    W (WORK_ROWS, 3N), S and Yb (memory, 3N), rho_buf and alpha_buf (memory,) are work
    arrays; P, V, LP, LV (N+1, 3) are the cost kernel's; nb_idx, nb_meta, r_list2, margin2
    its neighbour lists (invalidated here: the penalty or multipliers changed since the
    last call). direction: DIRECTION_LBFGS, DIRECTION_NEWTON or DIRECTION_GAUSS_NEWTON
    (solver.newton); H2 ... svec its work arrays (solver.newton.NewtonWork). stats
    (STATS_SIZE,) int64 accumulates [gamma halvings, line searches ending at tau = 0, full
    steps tau = 1, rejected L-BFGS pairs, exact-Hessian directions, Gauss-Newton
    directions, cost/gradient evaluations] for diagnostics. Returns
    (iterations, |r|_inf / gamma at the last iterate, status code).
    """
    n = u.shape[0]
    mem = S.shape[0]
    grad = W[0]
    ubar = W[1]
    gbar = W[2]
    r = W[3]
    unew = W[4]
    gnew = W[5]
    ubarnew = W[6]
    rnew = W[7]
    d = W[8]
    tmp = W[9]
    gtmp = W[10]
    negr = W[11]
    gbarnew = W[12]
    cached = False  # psibar / gbar at u_bar already known (checked in the last line search)
    psibar = 0.0
    psibarnew = 0.0
    newton = direction != DIRECTION_LBFGS
    out = u
    for j in range(nb_meta.shape[0]):
        nb_meta[j, 2] = -1.0
    x = W[9]  # tmp doubles as the current iterate once the Lipschitz estimate is done
    for i in range(n):
        a = lo[i]
        b = hi[i]
        v = u[i]
        tmp[i] = a if v < a else (b if v > b else v)
    # Initial Lipschitz estimate by a finite difference of the gradient.
    stats[6] += 1
    f, pen, _ = cost_grad_kernel(tmp, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, r_list2, margin2, grad, P, V, LP, LV)
    psi = f + pen
    if not np.isfinite(psi):
        return 0, np.inf, STATUS_NOT_FINITE
    lip = fd_lipschitz(tmp, grad, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y,
                       nb_idx, nb_meta, r_list2, margin2, unew, gtmp, P, V, LP, LV, stats)
    if not np.isfinite(lip):
        return 0, np.inf, STATUS_NOT_FINITE
    if lip < 1e-8:
        lip = 1e-8
    gamma = _GAMMA_L / lip
    sigma = (1.0 - _GAMMA_L) / (4.0 * gamma)
    # x is the current iterate (kept in W[9]; gtmp no longer needed as a separate buffer).
    _project(x, gamma, grad, lo, hi, ubar)
    for i in range(n):
        r[i] = x[i] - ubar[i]
    count = 0
    head = 0
    it = 0
    status = STATUS_MAX_ITER
    rinf = 0.0
    while True:
        rinf = 0.0
        for i in range(n):
            ar = abs(r[i])
            if ar > rinf:
                rinf = ar
        if rinf <= tol * gamma:
            status = STATUS_CONVERGED
            break
        if it >= max_iter:
            break
        if monotonic_ns() >= deadline_ns:
            status = STATUS_DEADLINE
            break
        # Quadratic upper bound at u_bar; shrink gamma while it fails.
        gr = _dot(grad, r)
        rr = _dot(r, r)
        while True:
            if not cached:
                stats[6] += 1
                fb, pb, _ = cost_grad_kernel(ubar, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, r_list2, margin2, gbar, P, V, LP, LV)
                psibar = fb + pb
            cached = False
            if psibar <= psi - gr + 0.5 * lip * rr + 1e-12 * max(1.0, abs(psi)) or lip > 1e15:
                break
            lip *= 2.0
            gamma *= 0.5
            stats[0] += 1
            sigma *= 2.0
            count = 0  # the residual map changed with gamma: old pairs are invalid
            _project(x, gamma, grad, lo, hi, ubar)
            for i in range(n):
                r[i] = x[i] - ubar[i]
            gr = _dot(grad, r)
            rr = _dot(r, r)
        if not np.isfinite(psibar):
            status = STATUS_NOT_FINITE
            break
        fbe = psi - gr + rr / (2.0 * gamma)
        accepted = False
        have_dir = count > 0
        tau0 = 1.0
        if newton:
            kind = newton_direction_kernel(
                x, grad, r, lo, hi, gamma, direction, v0, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y,
                nb_idx, nb_meta, r_list2, margin2, P, V, H2, gain, feed, Pm, pv, scratch, free, svec, negr, d,
                False,
            )
            have_dir = kind > 0
            if kind > 0:
                stats[3 + kind] += 1
                # Start the line search where the step would enter points the model ignores.
                tau0 = step_cap_kernel(d, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, np.sqrt(margin2),
                                       ENTRY_DEPTH_M, P, LP, LV)
        elif count > 0:
            # L-BFGS two-loop recursion: d = -H r.
            for i in range(n):
                d[i] = r[i]
            idx = head
            for k in range(count):
                idx = (idx - 1) % mem
                al = rho_buf[idx] * _dot(S[idx], d)
                alpha_buf[idx] = al
                for i in range(n):
                    d[i] -= al * Yb[idx, i]
            newest = (head - 1) % mem
            yy = _dot(Yb[newest], Yb[newest])
            h0 = 1.0 / (rho_buf[newest] * yy)
            for i in range(n):
                d[i] *= h0
            idx = (head - count) % mem
            for k in range(count):
                be = rho_buf[idx] * _dot(Yb[idx], d)
                coef = alpha_buf[idx] - be
                for i in range(n):
                    d[i] += coef * S[idx, i]
                idx = (idx + 1) % mem
            for i in range(n):
                d[i] = -d[i]
        if have_dir:
            tau = tau0
            for ls in range(_MAX_LINE_SEARCH):
                for i in range(n):
                    unew[i] = x[i] - (1.0 - tau) * r[i] + tau * d[i]
                stats[6] += 1
                fn, pn, _ = cost_grad_kernel(unew, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, r_list2, margin2, gnew, P, V, LP, LV)
                psinew = fn + pn
                if np.isfinite(psinew):
                    _project(unew, gamma, gnew, lo, hi, ubarnew)
                    s2 = 0.0
                    gdr = 0.0
                    for i in range(n):
                        rn = unew[i] - ubarnew[i]
                        rnew[i] = rn
                        s2 += rn * rn
                        gdr += gnew[i] * rn
                    fbenew = psinew - gdr + s2 / (2.0 * gamma)
                    if fbenew <= fbe - sigma * rr:
                        # Also require the quadratic upper bound at the new u_bar (as PANOC+
                        # does): with a local Lipschitz estimate, a long step can reach a region
                        # of larger curvature where the FBE decrease is spurious (a Newton step
                        # from a point with no active pair jumps deep into a wall). Its value is
                        # reused by the next iteration, so this costs no extra evaluation.
                        stats[6] += 1
                        fbn, pbn, _ = cost_grad_kernel(ubarnew, v0, xref, uref, uprev, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, r_list2, margin2, gbarnew, P, V, LP, LV)
                        psibarnew = fbn + pbn
                        if psibarnew <= psinew - gdr + 0.5 * lip * s2 + 1e-12 * max(1.0, abs(psinew)):
                            accepted = True
                            if ls == 0:
                                stats[2] += 1
                            break
                tau *= 0.5
        if not accepted:
            if have_dir:
                stats[1] += 1
            # tau = 0: the projected-gradient step, whose value and gradient we already have.
            for i in range(n):
                unew[i] = ubar[i]
                gnew[i] = gbar[i]
            psinew = psibar
            _project(unew, gamma, gnew, lo, hi, ubarnew)
            for i in range(n):
                rnew[i] = unew[i] - ubarnew[i]
        # L-BFGS memory update with the cautious (positive curvature) rule.
        if mem > 0 and not newton:
            sy = 0.0
            ss = 0.0
            for i in range(n):
                si = unew[i] - x[i]
                yi = rnew[i] - r[i]
                S[head, i] = si
                Yb[head, i] = yi
                sy += si * yi
                ss += si * si
            if ss > 0.0 and sy > 1e-12 * ss:
                rho_buf[head] = 1.0 / sy
                head = (head + 1) % mem
                if count < mem:
                    count += 1
            else:
                stats[3] += 1
        for i in range(n):
            x[i] = unew[i]
            grad[i] = gnew[i]
            ubar[i] = ubarnew[i]
            r[i] = rnew[i]
        if accepted:
            for i in range(n):
                gbar[i] = gbarnew[i]
            psibar = psibarnew
            cached = True
        psi = psinew
        it += 1
    if it == 0 and status != STATUS_CONVERGED:
        # Stopped before the first step (deadline): keep the projected warm start, the
        # best point known, rather than an untried gradient step.
        for i in range(n):
            out[i] = x[i]
    else:
        for i in range(n):
            out[i] = ubar[i]
    return it, rinf / gamma, status
