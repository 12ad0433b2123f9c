"""The compiled kernels of the omni OCP (the paper's velocity model): rollout, cost, penalty
and adjoint gradient in one pass, per-step distances, violations and the ALM update, and
the per-pair helpers the ground models' kernels (``ground_ocp``) share.

The problem they evaluate, its indexing and the scaled safety term are described in
``pcmpc.problem`` (and docs/design.md); these are re-exported there, their public path.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .costtogo import terminal_excess

__all__ = [
    "FIRST_CONSTRAINED_STEP",
    "rollout_kernel",
    "neighbour_list_at",
    "cost_grad_kernel",
    "step_min_r2_kernel",
    "alm_update_kernel",
    "extra_violations_kernel",
    "penalty_pair",
    "hessian_pair",
    "aux_list_radius2",
]

#: first horizon step j (1-based, p_j) whose position depends on the inputs
FIRST_CONSTRAINED_STEP = 2


@nb.njit(cache=True, nogil=True)
def rollout_kernel(u, v0, dyn, P, V):  # pragma: no cover - compiled
    """Forward Euler rollout. u (3N,) flat; v0 (3,); dyn = [T_s, alpha, K_v];
    P, V (N+1, 3) outputs (P[0] = 0, V[0] = v0)."""
    n = u.shape[0] // 3
    t = dyn[0]
    a = dyn[1]
    kv = dyn[2]
    for ax in range(3):
        P[0, ax] = 0.0
        V[0, ax] = v0[ax]
    for k in range(n):
        for ax in range(3):
            P[k + 1, ax] = P[k, ax] + t * V[k, ax]
            V[k + 1, ax] = V[k, ax] + a * (kv * u[3 * k + ax] - V[k, ax])


@nb.njit(cache=True, nogil=True)
def neighbour_list_at(j, px, py, cloud, counts, nb_idx, nb_meta, r_list2, margin2):  # pragma: no cover
    """Length of step j's neighbour list (nb_idx[j, :length]) for p_j = (px, py), rebuilt
    from cloud[:counts[j]] when p_j left the list's margin or the list is invalid (see
    cost_grad_kernel). Takes the arrays, not the bundles: it runs once per step and
    evaluation, where unpacking bundles would cost more than the list check itself."""
    cnt = int(nb_meta[j, 2])
    mx = px - nb_meta[j, 0]
    my = py - nb_meta[j, 1]
    if cnt < 0 or mx * mx + my * my > margin2:
        cnt = 0
        cap = nb_idx.shape[1]  # callers size the lists to the cloud; never write past them
        for i in range(counts[j]):
            dx = px - cloud[i, 0]
            dy = py - cloud[i, 1]
            if dx * dx + dy * dy <= r_list2 and cnt < cap:
                nb_idx[j, cnt] = i
                cnt += 1
        nb_meta[j, 0] = px
        nb_meta[j, 1] = py
        nb_meta[j, 2] = cnt
    return cnt


@nb.njit(cache=True, nogil=True)
def cost_grad_kernel(u, ocp, pen, lists, grad, ro, with_safety):  # pragma: no cover
    """Cost, penalty and gradient in one pass, allocation-free.

    u (3N,); ocp: OcpData; pen: Penalty; lists: NeighbourLists; grad (3N,) output;
    ro: Rollout work (P, V hold the rollout of u on return). with_safety: False gives
    f(u) alone (the safety loop is skipped, the lists are not touched).

    Neighbour lists (exact active-pair bookkeeping): for each step j, lists.idx[j] holds
    the points within sqrt(pen.r_list2) of an anchor position lists.meta[j, :2]. A list
    is rebuilt (from the prefix cloud[:counts[j]]) when p_j has moved more than
    sqrt(pen.margin2) from its anchor, or when its count is < 0 (invalid). With
    r_list = r_active + margin, every point closer than r_active to p_j is in the list,
    so no active pair is ever missed; r_active is d for the penalty method and
    sqrt(d^2 + max(y) / (c gs)) with multipliers (gs = 1 / (2 d), the constraint scale).

    Returns (f, penalty_term, min_r2): the cost f(u), the penalty/ALM term, and the
    smallest squared horizontal distance over the listed pairs (exact whenever it is
    below r_active^2; inf if no pair is listed).
    """
    n = u.shape[0] // 3
    dyn = ocp.dyn
    xref = ocp.xref
    uref = ocp.uref
    uprev = ocp.uprev
    qx = ocp.qx
    qu = ocp.qu
    qdu = ocp.qdu
    P = ro.P
    V = ro.V
    LP = ro.LP
    LV = ro.LV
    t = dyn[0]
    a = dyn[1]
    kv = dyn[2]
    rollout_kernel(u, ocp.v0, dyn, P, V)
    f = 0.0
    for ax in range(3):
        LP[0, ax] = 0.0
        LV[0, ax] = 0.0
    # State cost and its gradient w.r.t. x_j (stored in LP, LV).
    for j in range(1, n + 1):
        e0 = P[j, 0] - xref[0]
        e1 = P[j, 1] - xref[1]
        e2 = P[j, 2] - xref[2]
        e3 = V[j, 0] - xref[3]
        e4 = V[j, 1] - xref[4]
        e5 = V[j, 2] - xref[5]
        for r in range(6):
            q = qx[r, 0] * e0 + qx[r, 1] * e1 + qx[r, 2] * e2 + qx[r, 3] * e3 + qx[r, 4] * e4 + qx[r, 5] * e5
            er = e0 if r == 0 else e1 if r == 1 else e2 if r == 2 else e3 if r == 3 else e4 if r == 4 else e5
            f += er * q
            if r < 3:
                LP[j, r] = 2.0 * q
            else:
                LV[j, r - 3] = 2.0 * q
    tw = ocp.terminal_meta[3]
    if tw > 0.0:
        # Cost-to-go beyond the horizon (pcmpc.costtogo): w X(p_N)^2, X = D - E.
        xe, xdx, xdy = terminal_excess(ocp.terminal_excess, ocp.terminal_meta, P[n, 0], P[n, 1])
        f += tw * xe * xe
        LP[n, 0] += 2.0 * tw * xe * xdx
        LP[n, 1] += 2.0 * tw * xe * xdy
    # Safety penalty over every constrained step and every listed (= every active) point.
    pen_term = 0.0
    min_r2 = np.inf
    if with_safety:
        cloud = ocp.cloud
        counts = ocp.counts
        nb_idx = lists.idx
        nb_meta = lists.meta
        r_list2 = pen.r_list2
        margin2 = pen.margin2
        y = pen.y
        use_y = pen.use_y
        d = ocp.distance_m
        d2 = d * d
        gs = 0.5 / d
        c = pen.c
        inv2c = 0.5 / c
        cg = c * gs
        for j in range(FIRST_CONSTRAINED_STEP, n + 1):
            px = P[j, 0]
            py = P[j, 1]
            cnt = neighbour_list_at(j, px, py, cloud, counts, nb_idx, nb_meta, r_list2, margin2)
            gx = 0.0
            gy = 0.0
            for k in range(cnt):
                i = nb_idx[j, k]
                dx = px - cloud[i, 0]
                dy = py - cloud[i, 1]
                r2 = dx * dx + dy * dy
                if r2 < min_r2:
                    min_r2 = r2
                if use_y:
                    w = cg * (d2 - r2) + y[j, i]
                else:
                    w = cg * (d2 - r2)
                if w > 0.0:
                    pen_term += w * w * inv2c
                    # d g / d p = -2 (p - o) gs
                    gx -= 2.0 * gs * w * dx
                    gy -= 2.0 * gs * w * dy
            LP[j, 0] += gx
            LP[j, 1] += gy
        # Moving obstacles (each at its predicted position for step j, with its own
        # distance) and auxiliary points (unknown-space boundary, through their own
        # neighbour lists): pure penalty.
        movers = ocp.movers
        mdist = ocp.mover_distance_m
        aux = ocp.aux
        aux_counts = ocp.aux_counts
        aidx = lists.aux_idx
        ameta = lists.aux_meta
        da = ocp.aux_distance_m
        ra2 = aux_list_radius2(da, margin2)
        has_extra = movers.shape[1] > 0 or aux.shape[0] > 0
        for j in range(FIRST_CONSTRAINED_STEP, n + 1 if has_extra else 0):
            px = P[j, 0]
            py = P[j, 1]
            gx = 0.0
            gy = 0.0
            for k in range(movers.shape[1]):
                pt, ax_, ay_ = penalty_pair(px - movers[j, k, 0], py - movers[j, k, 1], mdist[j, k], c)
                pen_term += pt
                gx += ax_
                gy += ay_
            cnt = neighbour_list_at(j, px, py, aux, aux_counts, aidx, ameta, ra2, margin2)
            for q in range(cnt):
                i = aidx[j, q]
                pt, ax_, ay_ = penalty_pair(px - aux[i, 0], py - aux[i, 1], da, c)
                pen_term += pt
                gx += ax_
                gy += ay_
            LP[j, 0] += gx
            LP[j, 1] += gy
    # Adjoint sweep: lambda_k = dl/dx_k + A^T lambda_{k+1}; dJ/du_k = B^T lambda_{k+1}.
    for k in range(n - 1, 0, -1):
        for ax in range(3):
            LV[k, ax] += t * LP[k + 1, ax] + (1.0 - a) * LV[k + 1, ax]
            LP[k, ax] += LP[k + 1, ax]
    akv = a * kv
    for k in range(n):
        for ax in range(3):
            grad[3 * k + ax] = akv * LV[k + 1, ax]
    # Input and input-rate costs.
    for k in range(n):
        b = 3 * k
        du0 = u[b] - uref[0]
        du1 = u[b + 1] - uref[1]
        du2 = u[b + 2] - uref[2]
        if k == 0:
            r0 = u[0] - uprev[0]
            r1 = u[1] - uprev[1]
            r2_ = u[2] - uprev[2]
        else:
            r0 = u[b] - u[b - 3]
            r1 = u[b + 1] - u[b - 2]
            r2_ = u[b + 2] - u[b - 1]
        for r in range(3):
            qa = qu[r, 0] * du0 + qu[r, 1] * du1 + qu[r, 2] * du2
            qb = qdu[r, 0] * r0 + qdu[r, 1] * r1 + qdu[r, 2] * r2_
            dr = du0 if r == 0 else du1 if r == 1 else du2
            rr = r0 if r == 0 else r1 if r == 1 else r2_
            f += dr * qa + rr * qb
            grad[b + r] += 2.0 * qa + 2.0 * qb
            if k > 0:
                grad[b - 3 + r] -= 2.0 * qb
    return f, pen_term, min_r2


@nb.njit(cache=True, nogil=True)
def step_min_r2_kernel(P, cloud, counts, first_step, out):  # pragma: no cover
    """out[j - first_step] = min_i |P[j, :2] - cloud[i]|^2 over cloud[:counts[j]] (inf if
    empty), for the rows j >= first_step of P (N+1, 3). Returns the minimum over steps."""
    overall = np.inf
    for j in range(first_step, P.shape[0]):
        best = np.inf
        px = P[j, 0]
        py = P[j, 1]
        for i in range(counts[j]):
            dx = px - cloud[i, 0]
            dy = py - cloud[i, 1]
            r2 = dx * dx + dy * dy
            if r2 < best:
                best = r2
        out[j - first_step] = best
        if best < overall:
            overall = best
    return overall


@nb.njit(cache=True, nogil=True)
def step_mover_excess_kernel(P, movers, distances, extra_m, first_step, out):  # pragma: no cover
    """out[j - first_step] = max(out[j - first_step], max_k (distances[j, k] + extra_m -
    |P[j, :2] - movers[j, k]|)) for the rows j >= first_step of P (N+1, 3); movers
    (N+1, K, 2), distances (N+1, K), m. The moving obstacles' violations of a prediction
    without the (N-1, K) temporaries of the numpy form (it runs several times per step)."""
    for j in range(first_step, P.shape[0]):
        best = out[j - first_step]
        px = P[j, 0]
        py = P[j, 1]
        for k in range(movers.shape[1]):
            e = (distances[j, k] + extra_m) - math.hypot(px - movers[j, k, 0], py - movers[j, k, 1])
            if e > best:
                best = e
        out[j - first_step] = best


@nb.njit(cache=True, nogil=True)
def alm_update_kernel(P, ocp, c, y):  # pragma: no cover
    """Multiplier update y_ji <- max(0, y_ji + c g_ji) for the ALM outer loop, at the
    positions P (N+1, 3) of the current iterate."""
    cloud = ocp.cloud
    counts = ocp.counts
    d = ocp.distance_m
    d2 = d * d
    gs = 0.5 / d
    for j in range(FIRST_CONSTRAINED_STEP, P.shape[0]):
        px = P[j, 0]
        py = P[j, 1]
        for i in range(counts[j]):
            dx = px - cloud[i, 0]
            dy = py - cloud[i, 1]
            w = y[j, i] + c * gs * (d2 - dx * dx - dy * dy)
            y[j, i] = w if w > 0.0 else 0.0


@nb.njit(cache=True, nogil=True)
def extra_violations_kernel(P, ocp, first_step, out):  # pragma: no cover
    """out[j - first_step] = the largest violation max(0, D - |p_j - o|) over the moving
    obstacles (D = their distance at step j) and the auxiliary points (D = aux distance)
    within reach of step j, for the rows j >= first_step of P (N+1, 3). Returns the
    maximum over steps (m)."""
    movers = ocp.movers
    mdist = ocp.mover_distance_m
    aux = ocp.aux
    da2 = ocp.aux_distance_m * ocp.aux_distance_m
    overall = 0.0
    for j in range(first_step, P.shape[0]):
        worst = 0.0
        px = P[j, 0]
        py = P[j, 1]
        for k in range(movers.shape[1]):
            r2 = (px - movers[j, k, 0]) ** 2 + (py - movers[j, k, 1]) ** 2
            dk = mdist[j, k]
            if r2 < dk * dk and dk - np.sqrt(r2) > worst:
                worst = dk - np.sqrt(r2)
        best = np.inf
        for i in range(ocp.aux_counts[j]):
            r2 = (px - aux[i, 0]) ** 2 + (py - aux[i, 1]) ** 2
            if r2 < best:
                best = r2
        if best < da2 and ocp.aux_distance_m - np.sqrt(best) > worst:
            worst = ocp.aux_distance_m - np.sqrt(best)
        out[j - first_step] = worst
        if worst > overall:
            overall = worst
    return overall


@nb.njit(cache=True, nogil=True, inline="always")
def penalty_pair(dx, dy, dist, c):  # pragma: no cover - compiled
    """One pair's penalty (1 / 2c) max(0, c g)^2 with g = (D^2 - r^2) / (2 D), and its
    gradient w.r.t. p, for the offset (dx, dy) = p - o and distance D. Returns (term, gx, gy)."""
    r2 = dx * dx + dy * dy
    if r2 >= dist * dist:
        return 0.0, 0.0, 0.0
    gk = 0.5 / dist
    w = c * gk * (dist * dist - r2)
    return w * w * (0.5 / c), -2.0 * gk * w * dx, -2.0 * gk * w * dy


@nb.njit(cache=True, nogil=True, inline="always")
def hessian_pair(dx, dy, dist, c):  # pragma: no cover - compiled
    """One pair's position Hessian: (active, hxx, hxy, hyy, curvature) with the Gauss-Newton
    part c (2 gs)^2 (p - o)(p - o)^T and the curvature -2 gs w (times I), gs = 1 / (2 D)."""
    r2 = dx * dx + dy * dy
    if r2 >= dist * dist:
        return 0, 0.0, 0.0, 0.0, 0.0
    gk = 0.5 / dist
    w = c * gk * (dist * dist - r2)
    kk = c * 4.0 * gk * gk
    return 1, kk * dx * dx, kk * dx * dy, kk * dy * dy, -2.0 * gk * w


@nb.njit(cache=True, nogil=True, inline="always")
def aux_list_radius2(dist, margin2):  # pragma: no cover - compiled
    """Squared radius of the auxiliary points' neighbour lists: their distance plus the margin."""
    r = dist * (1.0 + 1e-12) + np.sqrt(margin2)
    return r * r
