"""The Riccati recursion that solves the Newton directions' LQ problem in O(N).

A direction d of the penalised problem with some input components fixed solves

    min_d  1/2 d^T H d + grad^T d   s.t.  d_K = z_K

with H the condensed Hessian of a linear-quadratic problem (the cost is quadratic and
the positions are affine in the inputs; the safety term adds a 2 x 2 position Hessian per
step, see solver.directions.newton). Instead of forming the dense 3N x 3N matrix (O(N^3)
to factor) the recursion runs on the augmented state s_k = (dp_k, dv_k, du_{k-1})
(9 states: the input-rate cost couples consecutive inputs), with the fixed input
components moved to the known side at each stage. Cost O(N * 9^3), no allocation.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ...kernel_data import AUGMENTED_STATE_SIZE as _NS

__all__ = ["riccati_direction_kernel"]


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
def riccati_direction_kernel(grad, fixed_step, ocp, nw, curvature, d):  # pragma: no cover - compiled
    """Solve min 1/2 d^T H d + grad^T d s.t. d_i = fixed_step_i where nw.free_i == 0.

    grad, fixed_step, d: (3N,); ocp: OcpData (weights and model); nw: NewtonWork (free
    set, position Hessians H2, Riccati work). H is the condensed Hessian of the LQ problem
    with the weights qx, qu, qdu (cost f = sum e^T Q e, so Hessians 2Q) and the position
    Hessians H2 (curvature part weighted by ``curvature`` in [0, 1]). Returns False when a
    reduced stage Hessian is not positive definite (d is then undefined).
    """
    n = grad.shape[0] // 3
    qx = ocp.qx
    qu = ocp.qu
    qdu = ocp.qdu
    dyn = ocp.dyn
    free = nw.free
    H2 = nw.H2
    gain = nw.gain
    feed = nw.feed
    Pm = nw.Pm
    pv = nw.pv
    scratch = nw.scratch
    s = nw.s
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
