"""Structured Newton directions for PANOC, computed by a Riccati recursion in O(N).

PANOC accepts any direction d in its line search u+ = u - (1 - tau) r + tau d; its global
convergence comes from the forward-backward envelope, the direction only decides how
fast it gets there. With L-BFGS the N = 40 problems take 400-600 inner iterations. This
module gives the Newton direction of the penalised problem restricted to the inputs the
forward-backward step leaves free (the "structured" direction of the PANOC authors'
alpaqa library, here with the second-order information computed exactly):

    K = {i : u_i - gamma grad_i lies outside the box}    (the FB step puts u_i on a bound)
    d_K = -r_K                                           (go to that bound)
    H_JJ d_J = -(grad_J + H_JK d_K)                      (Newton on the rest, J = not K)

H is the Hessian of psi = f + penalty term at u. The cost f is quadratic, and the
positions are affine in the inputs, so H is the condensed Hessian of a linear-quadratic
problem whose stage weights are the cost weights plus, at each step j, the 2 x 2 position
Hessian of the active safety pairs (w = c g~ + y > 0):

    c (2 gs)^2 (p_j - o)(p_j - o)^T   - 2 gs w I_2          (Gauss-Newton + curvature)

The curvature part is negative (the constraint function is concave in p), and right
after a penalty increase (w = c g~ large) it can make the reduced Hessian indefinite.
"newton" mode uses the Gauss-Newton part plus theta times the curvature part with the
largest theta in {1, 1/2, 1/4, 1/8} for which the reduced Hessian is positive definite
(starting from twice the last direction's theta: the curvature changes slowly),
and the Gauss-Newton Hessian alone (always positive definite when the input weights are)
otherwise; "gauss_newton" mode always uses the latter (it overestimates the curvature:
shorter, safer, but slower steps).

Two safeguards make the long Newton steps work inside PANOC's line search (panoc.py):
the line search starts at the largest tau for which no predicted position enters more
than ENTRY_DEPTH_M into the disc of a point that is inactive at u (the model does not
know those points, step_cap_kernel), and a step is accepted only if the quadratic upper
bound also holds at its forward-backward point (as in PANOC+).

Instead of forming the dense 3N x 3N matrix (O(N^3) to factor) the direction solves the
equivalent LQ problem

    min_d  1/2 d^T H d + grad^T d   s.t.  d_K = -r_K

by a Riccati recursion on the augmented state s_k = (dp_k, dv_k, du_{k-1}) (9 states:
the input-rate cost couples consecutive inputs), with the fixed input components moved to
the known side at each stage. Cost O(N * 9^3), no allocation.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..problem import FIRST_CONSTRAINED_STEP, neighbour_list_at, rollout_kernel

__all__ = ["DIRECTION_LBFGS", "DIRECTION_NEWTON", "DIRECTION_GAUSS_NEWTON", "ENTRY_DEPTH_M", "NewtonWork",
           "newton_direction_kernel", "position_hessians_kernel", "riccati_direction_kernel", "step_cap_kernel"]

DIRECTION_LBFGS = 0
DIRECTION_NEWTON = 1
DIRECTION_GAUSS_NEWTON = 2

_NS = 9  # augmented state (dp, dv, du_prev)
_THETA_MIN = 0.125  # smallest curvature weight tried before Gauss-Newton
#: how deep (m) a step may enter the d-disc of a point the Newton model does not see
ENTRY_DEPTH_M = 0.02


class NewtonWork:
    """Work arrays of newton_direction_kernel for a horizon of N steps (allocated once).

    H2 (N+1, 2, 2, 2): per step, [Gauss-Newton, curvature] 2 x 2 position Hessians of the
    safety term; gain (N, 3, 9) and feed (N, 3): the Riccati feedback; Pm (2, 9, 9) and
    pv (2, 9): value-function matrix and vector (double buffer); scratch (3, 9, 9);
    free (3N,) 1.0 where the input component is free; s (10,): s[:9] the forward-pass
    state, s[9] the curvature weight theta of the last direction (next start: twice it).
    """

    def __init__(self, horizon_steps: int):
        n = int(horizon_steps)
        self.H2 = np.zeros((n + 1, 2, 2, 2))
        self.gain = np.zeros((n, 3, _NS))
        self.feed = np.zeros((n, 3))
        self.Pm = np.zeros((2, _NS, _NS))
        self.pv = np.zeros((2, _NS))
        self.scratch = np.zeros((3, _NS, _NS))
        self.free = np.zeros(3 * n)
        self.s = np.zeros(_NS + 1)
        self.s[_NS] = 1.0

    def arrays(self) -> tuple:
        return self.H2, self.gain, self.feed, self.Pm, self.pv, self.scratch, self.free, self.s


@nb.njit(cache=True, nogil=True)
def position_hessians_kernel(u, v0, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, r_list2, margin2,
                             P, V, H2):  # pragma: no cover - compiled
    """H2[j, 0] = sum over active pairs of c (2 gs)^2 (p_j - o)(p_j - o)^T (Gauss-Newton) and
    H2[j, 1] = -2 gs sum of w (curvature, times I_2), for the constrained steps j >= 2 at u
    (rows j < 2 are zero). Uses and maintains the neighbour lists like cost_grad_kernel.
    Returns the number of active pairs."""
    n = u.shape[0] // 3
    rollout_kernel(u, v0, dyn, P, V)
    for j in range(n + 1):
        for a in range(2):
            for b in range(2):
                H2[j, 0, a, b] = 0.0
                H2[j, 1, a, b] = 0.0
    cg = c * gs
    k4 = c * 4.0 * gs * gs
    active = 0
    for j in range(FIRST_CONSTRAINED_STEP, n + 1):
        px = P[j, 0]
        py = P[j, 1]
        cnt = neighbour_list_at(j, px, py, cloud, counts, nb_idx, nb_meta, r_list2, margin2)
        hxx = 0.0
        hxy = 0.0
        hyy = 0.0
        curv = 0.0
        for k in range(cnt):
            i = nb_idx[j, k]
            dx = px - cloud[i, 0]
            dy = py - cloud[i, 1]
            r2 = dx * dx + dy * dy
            w = cg * (d2 - r2) + (y[j, i] if use_y else 0.0)
            if w > 0.0:
                active += 1
                hxx += k4 * dx * dx
                hxy += k4 * dx * dy
                hyy += k4 * dy * dy
                curv -= 2.0 * gs * w
        H2[j, 0, 0, 0] = hxx
        H2[j, 0, 0, 1] = hxy
        H2[j, 0, 1, 0] = hxy
        H2[j, 0, 1, 1] = hyy
        H2[j, 1, 0, 0] = curv
        H2[j, 1, 1, 1] = curv
    return active


@nb.njit(cache=True, nogil=True)
def _state_hessian(j, n, qx, qdu, H2, curvature, out):  # pragma: no cover
    """Stage weight on s_j = (p, v, u_prev) in 1/2 s^T out s form (9 x 9), with
    ``curvature`` (a weight in [0, 1]) times the curvature part of the safety term."""
    for a in range(_NS):
        for b in range(_NS):
            out[a, b] = 0.0
    if j >= 1:
        for a in range(6):
            for b in range(6):
                out[a, b] = 2.0 * qx[a, b]
        for a in range(2):
            for b in range(2):
                out[a, b] += H2[j, 0, a, b]
                out[a, b] += curvature * H2[j, 1, a, b]
    if j < n:
        for a in range(3):
            for b in range(3):
                out[6 + a, 6 + b] = 2.0 * qdu[a, b]


@nb.njit(cache=True, nogil=True)
def _masked_inverse(HU, f0, f1, f2):  # pragma: no cover - compiled
    """HU[3:6, 0:3] = E (E^T M E)^-1 E^T for M = HU[0:3, 0:3] and E the free components
    (f0, f1, f2), by a closed-form 3 x 3 Cholesky factorisation of M with the fixed rows and
    columns replaced by a decoupled diagonal (zeroed again in the result). False when the
    free block is not positive definite."""
    scale = 0.0
    if f0:
        scale += abs(HU[0, 0])
    if f1:
        scale += abs(HU[1, 1])
    if f2:
        scale += abs(HU[2, 2])
    if scale == 0.0:
        scale = 1.0
    a00 = HU[0, 0] if f0 else scale
    a11 = HU[1, 1] if f1 else scale
    a22 = HU[2, 2] if f2 else scale
    a10 = HU[1, 0] if (f0 and f1) else 0.0
    a20 = HU[2, 0] if (f0 and f2) else 0.0
    a21 = HU[2, 1] if (f1 and f2) else 0.0
    eps = 1e-12 * scale
    if a00 <= eps:
        return False
    l11 = np.sqrt(a00)
    l21 = a10 / l11
    l31 = a20 / l11
    t = a11 - l21 * l21
    if t <= eps:
        return False
    l22 = np.sqrt(t)
    l32 = (a21 - l31 * l21) / l22
    t = a22 - l31 * l31 - l32 * l32
    if t <= eps:
        return False
    l33 = np.sqrt(t)
    i11 = 1.0 / l11
    i22 = 1.0 / l22
    i33 = 1.0 / l33
    i21 = -l21 * i11 * i22
    i32 = -l32 * i22 * i33
    i31 = -(l31 * i11 + l32 * i21) * i33
    # G = L^-T L^-1
    g00 = i11 * i11 + i21 * i21 + i31 * i31
    g10 = i22 * i21 + i32 * i31
    g20 = i33 * i31
    g11 = i22 * i22 + i32 * i32
    g21 = i33 * i32
    g22 = i33 * i33
    m0 = 1.0 if f0 else 0.0
    m1 = 1.0 if f1 else 0.0
    m2 = 1.0 if f2 else 0.0
    HU[3, 0] = g00 * m0
    HU[4, 1] = g11 * m1
    HU[5, 2] = g22 * m2
    HU[4, 0] = HU[3, 1] = g10 * m0 * m1
    HU[5, 0] = HU[3, 2] = g20 * m0 * m2
    HU[5, 1] = HU[4, 2] = g21 * m1 * m2
    return True


@nb.njit(cache=True, nogil=True)
def riccati_direction_kernel(grad, fixed_step, free, qx, qu, qdu, dyn, H2, curvature, gain, feed, Pm, pv, scratch,
                             s, d):  # pragma: no cover - compiled
    """Solve min 1/2 d^T H d + grad^T d s.t. d_i = fixed_step_i where free_i == 0.

    grad, fixed_step, free, d: (3N,). H is the condensed Hessian of the LQ problem with
    the weights qx, qu, qdu (cost f = sum e^T Q e, so Hessians 2Q) and the position
    Hessians H2 (curvature part weighted by ``curvature`` in [0, 1]). Returns False when a reduced
    stage Hessian is not positive definite (d is then undefined).
    """
    n = grad.shape[0] // 3
    t = dyn[0]
    beta = 1.0 - dyn[1]
    bg = dyn[1] * dyn[2]
    Q = scratch[0]
    HS = scratch[1]  # rows 0..2: H_us (3 x 9); rows 3..5: G H_us
    HU = scratch[2]  # [0:3, 0:3] H_uu, [3:6, 0:3] G (masked inverse)
    # Terminal value function: P_N = Q_N, p_N = 0.
    cur = 0
    _state_hessian(n, n, qx, qdu, H2, curvature, Pm[cur])
    for a in range(_NS):
        pv[cur, a] = 0.0
    for k in range(n - 1, -1, -1):
        P = Pm[cur]
        p = pv[cur]
        # Rows of B^T P: (B^T P)[r, :] = bg P[3 + r, :] + P[6 + r, :]
        # H_uu = R + B^T P B, R = 2 Qu + 2 Qdu
        for r_ in range(3):
            for c_ in range(3):
                bpb = bg * bg * P[3 + r_, 3 + c_] + bg * (P[3 + r_, 6 + c_] + P[6 + r_, 3 + c_]) + P[6 + r_, 6 + c_]
                HU[r_, c_] = 2.0 * (qu[r_, c_] + qdu[r_, c_]) + bpb
        # H_us = S + B^T P A; A maps (p, v, w) -> (p + t v, beta v, 0); S = -2 Qdu on the w block.
        for r_ in range(3):
            for c_ in range(3):
                bp_p = bg * P[3 + r_, c_] + P[6 + r_, c_]
                bp_v = bg * P[3 + r_, 3 + c_] + P[6 + r_, 3 + c_]
                HS[r_, c_] = bp_p
                HS[r_, 3 + c_] = t * bp_p + beta * bp_v
                HS[r_, 6 + c_] = -2.0 * qdu[r_, c_]
        # h_u = g_k + B^T p; z = fixed part of u_k.
        base = 3 * k
        hu0 = grad[base] + bg * p[3] + p[6]
        hu1 = grad[base + 1] + bg * p[4] + p[7]
        hu2 = grad[base + 2] + bg * p[5] + p[8]
        z0 = 0.0 if free[base] > 0.0 else fixed_step[base]
        z1 = 0.0 if free[base + 1] > 0.0 else fixed_step[base + 1]
        z2 = 0.0 if free[base + 2] > 0.0 else fixed_step[base + 2]
        # rhs = H_uu z + h_u
        rhs0 = HU[0, 0] * z0 + HU[0, 1] * z1 + HU[0, 2] * z2 + hu0
        rhs1 = HU[1, 0] * z0 + HU[1, 1] * z1 + HU[1, 2] * z2 + hu1
        rhs2 = HU[2, 0] * z0 + HU[2, 1] * z1 + HU[2, 2] * z2 + hu2
        # G = E (E^T H_uu E)^-1 E^T by a Cholesky factorisation of the free block.
        if not _masked_inverse(HU, free[base] > 0.0, free[base + 1] > 0.0, free[base + 2] > 0.0):
            return False
        # Feedback: u_k = gain s_k + feed, gain = -G H_us, feed = z - G rhs.
        for r_ in range(3):
            g0 = HU[3 + r_, 0]
            g1 = HU[3 + r_, 1]
            g2 = HU[3 + r_, 2]
            for c_ in range(_NS):
                gain[k, r_, c_] = -(g0 * HS[0, c_] + g1 * HS[1, c_] + g2 * HS[2, c_])
            zr = z0 if r_ == 0 else (z1 if r_ == 1 else z2)
            feed[k, r_] = zr - (g0 * rhs0 + g1 * rhs1 + g2 * rhs2)
        if k == 0:
            break
        # Value function at k: P_k = Q_k + A^T P A + H_us^T gain, p_k = A^T p + H_us^T feed.
        nxt = 1 - cur
        Pn = Pm[nxt]
        pn = pv[nxt]
        _state_hessian(k, n, qx, qdu, H2, curvature, Q)
        for a in range(3):
            for b in range(3):
                ppp = P[a, b]
                ppv = P[a, 3 + b]
                pvp = P[3 + a, b]
                pvv = P[3 + a, 3 + b]
                # A^T P A blocks (the w rows/columns of A are zero).
                Q[a, b] += ppp
                Q[a, 3 + b] += t * ppp + beta * ppv
                Q[3 + a, b] += t * ppp + beta * pvp
                Q[3 + a, 3 + b] += t * t * ppp + t * beta * (ppv + pvp) + beta * beta * pvv
        # Symmetric: compute the lower triangle, mirror it.
        for a in range(_NS):
            h0 = HS[0, a]
            h1 = HS[1, a]
            h2 = HS[2, a]
            for b in range(a + 1):
                v = Q[a, b] + h0 * gain[k, 0, b] + h1 * gain[k, 1, b] + h2 * gain[k, 2, b]
                Pn[a, b] = v
                Pn[b, a] = v
        f0 = feed[k, 0]
        f1 = feed[k, 1]
        f2 = feed[k, 2]
        for a in range(3):
            pn[a] = p[a]
            pn[3 + a] = t * p[a] + beta * p[3 + a]
            pn[6 + a] = 0.0
        for a in range(_NS):
            pn[a] += HS[0, a] * f0 + HS[1, a] * f1 + HS[2, a] * f2
        cur = nxt
    # Forward pass from s_0 = 0.
    for a in range(_NS):
        s[a] = 0.0
    for k in range(n):
        base = 3 * k
        for r_ in range(3):
            acc = feed[k, r_]
            for c_ in range(_NS):
                acc += gain[k, r_, c_] * s[c_]
            d[base + r_] = acc
        for a in range(3):
            s[a] = s[a] + t * s[3 + a]
            s[3 + a] = beta * s[3 + a] + bg * d[base + a]
            s[6 + a] = d[base + a]
    return True


@nb.njit(cache=True, nogil=True)
def newton_direction_kernel(x, grad, r, lo, hi, gamma, mode, v0, qx, qu, qdu, dyn, cloud, counts, d2, gs, c, y, use_y,
                            nb_idx, nb_meta, r_list2, margin2, P, V, H2, gain, feed, Pm, pv, scratch, free, s,
                            neg_r, d, keep_free):  # pragma: no cover - compiled
    """The structured Newton direction d (3N,) at x (module docstring). r = x - u_bar at x,
    grad = grad psi(x). mode: DIRECTION_NEWTON or DIRECTION_GAUSS_NEWTON. neg_r (3N,) work.
    keep_free: use the free set given in ``free`` (1.0 = free) instead of the FB step's.
    Returns 0 (failed), 1 (with curvature, theta > 0) or 2 (Gauss-Newton Hessian)."""
    n = x.shape[0]
    for i in range(n):
        if not keep_free:
            v = x[i] - gamma * grad[i]
            free[i] = 0.0 if (v <= lo[i] or v >= hi[i]) else 1.0
        neg_r[i] = -r[i]
    position_hessians_kernel(x, v0, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, r_list2, margin2,
                             P, V, H2)
    if mode == DIRECTION_NEWTON:
        # Start from twice the weight that worked last time (the curvature changes slowly
        # between iterations), so an indefinite stretch costs one or two factorisations.
        theta = min(1.0, 2.0 * s[_NS]) if s[_NS] > 0.0 else _THETA_MIN
        while theta >= _THETA_MIN:
            if riccati_direction_kernel(grad, neg_r, free, qx, qu, qdu, dyn, H2, theta, gain, feed, Pm, pv, scratch, s, d):
                s[_NS] = theta
                return 1
            theta *= 0.5
    s[_NS] = 0.0
    if riccati_direction_kernel(grad, neg_r, free, qx, qu, qdu, dyn, H2, 0.0, gain, feed, Pm, pv, scratch, s, d):
        return 2
    return 0


@nb.njit(cache=True, nogil=True)
def step_cap_kernel(d, dyn, cloud, counts, d2, gs, c, y, use_y, nb_idx, nb_meta, margin, depth, P, DP, DV):  # pragma: no cover
    """Largest tau in (0, 1] such that x + tau d brings no predicted position deeper than
    ``depth`` into the d-disc of a point that is inactive at x.

    The Newton model only knows the active pairs; a long step (from a point with no active
    pair, the model is the unconstrained one) flies through obstacles it does not see, and
    the line search then needs many halvings. P (N+1, 3) holds the positions at x and the
    neighbour lists are current for them (position_hessians_kernel was just called);
    DP, DV (N+1, 3) work. Positions move by tau * DP[j] (positions are affine in u). Points
    come from the neighbour list when the move stays within ``margin``, from the step's
    whole prefix of the cloud otherwise.
    """
    n = d.shape[0] // 3
    t = dyn[0]
    a = dyn[1]
    kv = dyn[2]
    for ax in range(3):
        DP[0, ax] = 0.0
        DV[0, ax] = 0.0
    for k in range(n):
        for ax in range(3):
            DP[k + 1, ax] = DP[k, ax] + t * DV[k, ax]
            DV[k + 1, ax] = DV[k, ax] + a * (kv * d[3 * k + ax] - DV[k, ax])
    rho = np.sqrt(d2) - depth
    rho2 = rho * rho if rho > 0.0 else 0.0
    cg = c * gs
    tau = 1.0
    for j in range(2, n + 1):
        ex = DP[j, 0]
        ey = DP[j, 1]
        aa = ex * ex + ey * ey
        if aa == 0.0:
            continue
        px = P[j, 0]
        py = P[j, 1]
        use_list = tau * np.sqrt(aa) <= margin and nb_meta[j, 2] >= 0.0
        m = int(nb_meta[j, 2]) if use_list else counts[j]
        for k in range(m):
            i = nb_idx[j, k] if use_list else k
            dx = px - cloud[i, 0]
            dy = py - cloud[i, 1]
            b = dx * ex + dy * ey
            if b >= 0.0:
                continue  # moving away from the point (to first order)
            r2 = dx * dx + dy * dy
            w = cg * (d2 - r2) + (y[j, i] if use_y else 0.0)
            if w > 0.0:
                continue  # active: the model knows it
            disc = b * b - aa * (r2 - rho2)
            if disc < 0.0:
                continue
            te = (-b - np.sqrt(disc)) / aa
            if 0.0 < te < tau:
                tau = te
    return tau
