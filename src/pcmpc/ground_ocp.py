"""The single-shooting OCP of the ground models (diff_drive, ackermann): cost, penalty and
adjoint gradient, Gauss-Newton stage Hessians, violations and the ALM update, compiled and
allocation-free. The omni counterparts are in ``problem``; the solver reaches these
through ``solver.dispatch`` (chosen at compile time by the bundle's class).

Same OCP as the omni one (docs/design.md), with the model of models._unicycle:

    f(u) = sum_{j=1..N} |e(x_j)|^2_{Q_x} + sum_{j=0..N-1} |u_j - u_ref|^2_{Q_u} + |u_j - u_{j-1}|^2_{Q_du}
           + w sum_k [max(0, |v'_k| - a_max)^2 + max(0, |s'_k| - s'_max)^2]    (optional limits)
           + w_X X(p_N)^2 + w_h sin^2((theta_N - phi) / 2)          (optional terminal terms)
    e(x) = [p_x, p_y, 0, v cos theta, v sin theta, 0] - x_ref,

x_ref = [p_ref, v_ref] as for omni (the velocity part compared with the planar velocity
vector), and v'_k = a_v (K_v u_v,k - v_k) / T_s (the lag's rate over step k; same for s).
The terminal terms (pcmpc.ground_terminal): X the cost-to-go's excess field
(pcmpc.costtogo) at the body origin, and a heading term toward the way on (phi): both
residuals are smooth and enter the Gauss-Newton weight of x_N as 2 w grad r grad r^T.
Safety: every covering circle centre c_jm = p_j + R(theta_j) o_m of every constrained
step j >= 2 keeps d + rho from every point, in the penalty form of ``problem`` (the pair
terms are identical; ``distance_m`` already holds d + rho).

Gradient by the adjoint of the nonlinear rollout: lambda_N = dl/dx_N, lambda_k = dl/dx_k +
A_k^T lambda_{k+1}, df/du_k = dl/du_k + B^T lambda_{k+1} (A_k from the rollout, B constant).

Neighbour lists (exact, as in ``problem.cost_grad_kernel``) are kept per (step, circle):
row j K + m of NeighbourLists (and of the ALM multipliers), each step's prefix
cloud[:counts[j]].
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .costtogo import terminal_excess
from .models import _unicycle as uni
from .omni_ocp import FIRST_CONSTRAINED_STEP, aux_list_radius2, hessian_pair, penalty_pair

__all__ = [
    "list_row",
    "ground_cost_grad_kernel",
    "ground_hessians_kernel",
    "ground_violation_kernel",
    "ground_alm_update_kernel",
    "centres_kernel",
]


@nb.njit(cache=True, nogil=True)
def list_row(row, count, px, py, pts, nb_idx, nb_meta, r_list2, margin2):  # pragma: no cover - compiled
    """problem.neighbour_list_at with the list's row apart from its prefix length: the
    list of row ``row`` for the position (px, py) over pts[:count]."""
    cnt = int(nb_meta[row, 2])
    mx = px - nb_meta[row, 0]
    my = py - nb_meta[row, 1]
    if cnt < 0 or mx * mx + my * my > margin2:
        cnt = 0
        cap = nb_idx.shape[1]
        for i in range(count):
            dx = px - pts[i, 0]
            dy = py - pts[i, 1]
            if dx * dx + dy * dy <= r_list2 and cnt < cap:
                nb_idx[row, cnt] = i
                cnt += 1
        nb_meta[row, 0] = px
        nb_meta[row, 1] = py
        nb_meta[row, 2] = cnt
    return cnt


@nb.njit(cache=True, nogil=True)
def centres_kernel(X, offsets, C, DC, first):  # pragma: no cover - compiled
    """C[j, m] = p_j + R(theta_j) o_m and DC[j, m] = dC/dtheta for the rows j >= first."""
    for j in range(first, X.shape[0]):
        c = math.cos(X[j, 2])
        sn = math.sin(X[j, 2])
        for m in range(offsets.shape[0]):
            ox = offsets[m, 0]
            oy = offsets[m, 1]
            C[j, m, 0] = X[j, 0] + c * ox - sn * oy
            C[j, m, 1] = X[j, 1] + sn * ox + c * oy
            DC[j, m, 0] = -sn * ox - c * oy
            DC[j, m, 1] = c * ox - sn * oy


@nb.njit(cache=True, nogil=True)
def _rate_penalty(u, X, params, grad, L, want_grad):  # pragma: no cover - compiled
    """The optional rate-limit penalty w max(0, |rate| - limit)^2 per channel and step; adds
    its gradient to grad (inputs) and L (states) when want_grad. Returns its value."""
    w = params[uni.P_WEIGHT]
    if w <= 0.0 or (params[uni.P_RATE_V] <= 0.0 and params[uni.P_RATE_S] <= 0.0):
        return 0.0
    n = u.shape[0] // 3
    t = params[uni.P_T]
    f = 0.0
    for ch in range(2):
        lim = params[uni.P_RATE_V] if ch == 0 else params[uni.P_RATE_S]
        if lim <= 0.0:
            continue
        a = params[uni.P_AV] if ch == 0 else params[uni.P_AS]
        kg = params[uni.P_KV] if ch == 0 else params[uni.P_KS]
        for k in range(n):
            rate = a * (kg * u[3 * k + ch] - X[k, 3 + ch]) / t
            ex = abs(rate) - lim
            if ex > 0.0:
                f += w * ex * ex
                if want_grad:
                    g = 2.0 * w * ex * (1.0 if rate > 0.0 else -1.0)
                    grad[3 * k + ch] += g * a * kg / t
                    L[k, 3 + ch] -= g * a / t
    return f


@nb.njit(cache=True, nogil=True)
def _terminal_terms(px, py, theta, ocp, L, n):  # pragma: no cover - compiled
    """The terminal terms at x_N = (px, py, theta, ...): w_X X(p_N)^2 + w_h sin^2((theta -
    phi) / 2); adds their gradient to L[n] (the adjoint's x_N row). Returns their value."""
    f = 0.0
    tw = ocp.terminal_meta[3]
    if tw > 0.0:
        xe, xdx, xdy = terminal_excess(ocp.terminal_excess, ocp.terminal_meta, px, py)
        f += tw * xe * xe
        L[n, 0] += 2.0 * tw * xe * xdx
        L[n, 1] += 2.0 * tw * xe * xdy
    wh = ocp.terminal_heading[0]
    if wh > 0.0:
        # sin(e / 2)^2 rather than e^2: smooth and 2 pi periodic (no wrap of theta needed);
        # d/dtheta = sin(e) / 2.
        e = theta - ocp.terminal_heading[1]
        h = math.sin(0.5 * e)
        f += wh * h * h
        L[n, 2] += 0.5 * wh * math.sin(e)
    return f


@nb.njit(cache=True, nogil=True)
def _terminal_hessian(px, py, theta, ocp, H):  # pragma: no cover - compiled
    """Adds the terminal terms' Gauss-Newton part 2 w grad r grad r^T to H (5 x 5, x_N):
    r = X(p_N) (grad over p) and r = sin((theta - phi) / 2) (d/dtheta = cos(.) / 2)."""
    tw = ocp.terminal_meta[3]
    if tw > 0.0:
        _, gx, gy = terminal_excess(ocp.terminal_excess, ocp.terminal_meta, px, py)
        H[0, 0] += 2.0 * tw * gx * gx
        H[0, 1] += 2.0 * tw * gx * gy
        H[1, 0] += 2.0 * tw * gx * gy
        H[1, 1] += 2.0 * tw * gy * gy
    wh = ocp.terminal_heading[0]
    if wh > 0.0:
        ch = math.cos(0.5 * (theta - ocp.terminal_heading[1]))
        H[2, 2] += 0.5 * wh * ch * ch


@nb.njit(cache=True, nogil=True)
def ground_cost_grad_kernel(u, ocp, pen, lists, grad, ro, with_safety):  # pragma: no cover - compiled
    """problem.cost_grad_kernel for a ground model: (f, penalty term, min r^2) at u (3N,),
    gradient into grad (3N,). ocp: GroundOcpData; ro: GroundRollout (X: the rollout of u
    on return; with the safety terms also J, C, DC). with_safety False gives f(u) alone:
    neither the safety terms nor the gradient (grad is not written)."""
    n = u.shape[0] // 3
    params = ocp.params
    X = ro.X
    L = ro.L
    J = ro.J
    C = ro.C
    DC = ro.DC
    xref = ocp.xref
    uref = ocp.uref
    uprev = ocp.uprev
    qx = ocp.qx
    qu = ocp.qu
    qdu = ocp.qdu
    want = with_safety
    uni.rollout_kernel(u, ocp.x0, params, X, J, want)
    f = 0.0
    for i in range(5):
        L[0, i] = 0.0
    for j in range(1, n + 1):
        v = X[j, 3]
        c = math.cos(X[j, 2])
        sn = math.sin(X[j, 2])
        e0 = X[j, 0] - xref[0]
        e1 = X[j, 1] - xref[1]
        e2 = -xref[2]
        e3 = v * c - xref[3]
        e4 = v * sn - xref[4]
        e5 = -xref[5]
        q0 = q1 = q3 = q4 = 0.0
        for r in range(6):
            q = qx[r, 0] * e0 + qx[r, 1] * e1 + qx[r, 2] * e2 + qx[r, 3] * e3 + qx[r, 4] * e4 + qx[r, 5] * e5
            er = e0 if r == 0 else e1 if r == 1 else e2 if r == 2 else e3 if r == 3 else e4 if r == 4 else e5
            f += er * q
            if r == 0:
                q0 = q
            elif r == 1:
                q1 = q
            elif r == 3:
                q3 = q
            elif r == 4:
                q4 = q
        L[j, 0] = 2.0 * q0
        L[j, 1] = 2.0 * q1
        L[j, 2] = 2.0 * v * (c * q4 - sn * q3)
        L[j, 3] = 2.0 * (c * q3 + sn * q4)
        L[j, 4] = 0.0
    f += _terminal_terms(X[n, 0], X[n, 1], X[n, 2], ocp, L, n)
    if want:
        for i in range(3 * n):
            grad[i] = 0.0
    f += _rate_penalty(u, X, params, grad, L, want)
    pen_term = 0.0
    min_r2 = np.inf
    if with_safety:
        offsets = ocp.offsets
        nc = offsets.shape[0]
        centres_kernel(X, offsets, C, DC, FIRST_CONSTRAINED_STEP)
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
        cp = pen.c
        inv2c = 0.5 / cp
        cg = cp * gs
        movers = ocp.movers
        mdist = ocp.mover_distance_m
        aux = ocp.aux
        aux_counts = ocp.aux_counts
        aidx = lists.aux_idx
        ameta = lists.aux_meta
        da = ocp.aux_distance_m
        ra2 = aux_list_radius2(da, margin2)
        has_extra = movers.shape[1] > 0 or aux.shape[0] > 0
        for j in range(FIRST_CONSTRAINED_STEP, n + 1):
            gx_all = 0.0
            gy_all = 0.0
            gt_all = 0.0
            for m in range(nc):
                cx = C[j, m, 0]
                cy = C[j, m, 1]
                row = j * nc + m
                cnt = list_row(row, counts[j], cx, cy, cloud, nb_idx, nb_meta, r_list2, margin2)
                gx = 0.0
                gy = 0.0
                for q in range(cnt):
                    i = nb_idx[row, q]
                    dx = cx - cloud[i, 0]
                    dy = cy - cloud[i, 1]
                    r2 = dx * dx + dy * dy
                    if r2 < min_r2:
                        min_r2 = r2
                    if use_y:
                        w = cg * (d2 - r2) + y[row, i]
                    else:
                        w = cg * (d2 - r2)
                    if w > 0.0:
                        pen_term += w * w * inv2c
                        gx -= 2.0 * gs * w * dx
                        gy -= 2.0 * gs * w * dy
                if has_extra:
                    for k in range(movers.shape[1]):
                        pt, ax_, ay_ = penalty_pair(cx - movers[j, k, 0], cy - movers[j, k, 1], mdist[j, k], cp)
                        pen_term += pt
                        gx += ax_
                        gy += ay_
                    cnt = list_row(row, aux_counts[j], cx, cy, aux, aidx, ameta, ra2, margin2)
                    for q in range(cnt):
                        i = aidx[row, q]
                        pt, ax_, ay_ = penalty_pair(cx - aux[i, 0], cy - aux[i, 1], da, cp)
                        pen_term += pt
                        gx += ax_
                        gy += ay_
                gx_all += gx
                gy_all += gy
                gt_all += gx * DC[j, m, 0] + gy * DC[j, m, 1]
            L[j, 0] += gx_all
            L[j, 1] += gy_all
            L[j, 2] += gt_all
    # Adjoint sweep through the linearised dynamics (only when the gradient is wanted).
    if want:
        bv = 1.0 - params[uni.P_AV]
        bs = 1.0 - params[uni.P_AS]
        for k in range(n - 1, 0, -1):
            l0 = L[k + 1, 0]
            l1 = L[k + 1, 1]
            l2 = L[k + 1, 2]
            L[k, 0] += l0
            L[k, 1] += l1
            L[k, 2] += J[k, 0] * l0 + J[k, 3] * l1 + l2
            L[k, 3] += J[k, 1] * l0 + J[k, 4] * l1 + J[k, 6] * l2 + bv * L[k + 1, 3]
            L[k, 4] += J[k, 2] * l0 + J[k, 5] * l1 + J[k, 7] * l2 + bs * L[k + 1, 4]
        gv = params[uni.P_AV] * params[uni.P_KV]
        gw = params[uni.P_AS] * params[uni.P_KS]
        for k in range(n):
            grad[3 * k] += gv * L[k + 1, 3]
            grad[3 * k + 1] += gw * L[k + 1, 4]
    # Input and input-rate costs (as for omni; the third slot is locked at 0).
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
            if want:
                grad[b + r] += 2.0 * qa + 2.0 * qb
                if k > 0:
                    grad[b - 3 + r] -= 2.0 * qb
    return f, pen_term, min_r2


@nb.njit(cache=True, nogil=True)
def ground_hessians_kernel(u, ocp, pen, lists, ro, nw):  # pragma: no cover - compiled
    """The Gauss-Newton stage Hessians at u for the ground direction: nw.Hx[j] (5 x 5) =
    2 J_e^T Q_x J_e (state cost, J_e = de/dx_j) + the safety terms' J_c^T [c (2 gs)^2
    (c - o)(c - o)^T] J_c per circle (J_c = dc/d(p_x, p_y, theta)), Hx[N] also the
    terminal terms' (the Riccati recursion's terminal weight); nw.Hu, nw.Sx: the rate
    penalty's. Leaves ro.X, ro.J, ro.C, ro.DC at u (the step cap reads them) and maintains
    the neighbour lists. Returns the number of active pairs."""
    n = u.shape[0] // 3
    params = ocp.params
    X = ro.X
    C = ro.C
    DC = ro.DC
    Hx = nw.Hx
    E = nw.scratch[3]
    qx = ocp.qx
    uni.rollout_kernel(u, ocp.x0, params, X, ro.J, True)
    for j in range(n + 1):
        for a in range(5):
            for b in range(5):
                Hx[j, a, b] = 0.0
    # State cost: e depends on (p_x, p_y) directly and on (theta, v) through v (cos, sin);
    # the rows of J_e that are not zero are e0, e1, e3, e4 (E[col, row] over those rows).
    for j in range(1, n + 1):
        v = X[j, 3]
        c = math.cos(X[j, 2])
        sn = math.sin(X[j, 2])
        for a in range(4):
            for r in range(4):
                E[a, r] = 0.0
        E[0, 0] = 1.0
        E[1, 1] = 1.0
        E[2, 2] = -v * sn
        E[2, 3] = v * c
        E[3, 2] = c
        E[3, 3] = sn
        for a in range(4):
            for b in range(a + 1):
                h = 0.0
                for r in range(4):
                    ir = r if r < 2 else r + 1
                    acc = 0.0
                    for s_ in range(4):
                        acc += qx[ir, s_ if s_ < 2 else s_ + 1] * E[b, s_]
                    h += E[a, r] * acc
                Hx[j, a, b] = 2.0 * h
                Hx[j, b, a] = 2.0 * h
    _terminal_hessian(X[n, 0], X[n, 1], X[n, 2], ocp, Hx[n])
    # Safety: per circle the 2 x 2 Gauss-Newton part, mapped through J_c = [I_2, dc/dtheta].
    centres_kernel(X, ocp.offsets, C, DC, FIRST_CONSTRAINED_STEP)
    nc = ocp.offsets.shape[0]
    cloud = ocp.cloud
    counts = ocp.counts
    nb_idx = lists.idx
    nb_meta = lists.meta
    y = pen.y
    use_y = pen.use_y
    cp = pen.c
    d2 = ocp.distance_m * ocp.distance_m
    gs = 0.5 / ocp.distance_m
    cg = cp * gs
    k4 = cp * 4.0 * gs * gs
    movers = ocp.movers
    mdist = ocp.mover_distance_m
    aux = ocp.aux
    aux_counts = ocp.aux_counts
    aidx = lists.aux_idx
    ameta = lists.aux_meta
    da = ocp.aux_distance_m
    ra2 = aux_list_radius2(da, pen.margin2)
    has_extra = movers.shape[1] > 0 or aux.shape[0] > 0
    active = 0
    for j in range(FIRST_CONSTRAINED_STEP, n + 1):
        for m in range(nc):
            cx = C[j, m, 0]
            cy = C[j, m, 1]
            row = j * nc + m
            cnt = list_row(row, counts[j], cx, cy, cloud, nb_idx, nb_meta, pen.r_list2, pen.margin2)
            hxx = 0.0
            hxy = 0.0
            hyy = 0.0
            for q in range(cnt):
                i = nb_idx[row, q]
                dx = cx - cloud[i, 0]
                dy = cy - cloud[i, 1]
                w = cg * (d2 - dx * dx - dy * dy) + (y[row, i] if use_y else 0.0)
                if w > 0.0:
                    active += 1
                    hxx += k4 * dx * dx
                    hxy += k4 * dx * dy
                    hyy += k4 * dy * dy
            if has_extra:
                for k in range(movers.shape[1]):
                    act, a0, a1, a2, _ = hessian_pair(cx - movers[j, k, 0], cy - movers[j, k, 1], mdist[j, k], cp)
                    active += act
                    hxx += a0
                    hxy += a1
                    hyy += a2
                cnt = list_row(row, aux_counts[j], cx, cy, aux, aidx, ameta, ra2, pen.margin2)
                for q in range(cnt):
                    i = aidx[row, q]
                    act, a0, a1, a2, _ = hessian_pair(cx - aux[i, 0], cy - aux[i, 1], da, cp)
                    active += act
                    hxx += a0
                    hxy += a1
                    hyy += a2
            tx = DC[j, m, 0]
            ty = DC[j, m, 1]
            mt0 = hxx * tx + hxy * ty
            mt1 = hxy * tx + hyy * ty
            Hx[j, 0, 0] += hxx
            Hx[j, 0, 1] += hxy
            Hx[j, 1, 0] += hxy
            Hx[j, 1, 1] += hyy
            Hx[j, 0, 2] += mt0
            Hx[j, 2, 0] += mt0
            Hx[j, 1, 2] += mt1
            Hx[j, 2, 1] += mt1
            Hx[j, 2, 2] += tx * mt0 + ty * mt1
    # Rate limits: 2 w (d rate)^T (d rate) while the excess is positive.
    Hu = nw.Hu
    Sx = nw.Sx
    for k in range(n):
        Hu[k, 0] = 0.0
        Hu[k, 1] = 0.0
        Sx[k, 0] = 0.0
        Sx[k, 1] = 0.0
    w = params[uni.P_WEIGHT]
    if w > 0.0:
        t = params[uni.P_T]
        for ch in range(2):
            lim = params[uni.P_RATE_V] if ch == 0 else params[uni.P_RATE_S]
            if lim <= 0.0:
                continue
            a = params[uni.P_AV] if ch == 0 else params[uni.P_AS]
            kg = params[uni.P_KV] if ch == 0 else params[uni.P_KS]
            for k in range(n):
                rate = a * (kg * u[3 * k + ch] - X[k, 3 + ch]) / t
                if abs(rate) > lim:
                    Hx[k, 3 + ch, 3 + ch] += 2.0 * w * (a / t) ** 2
                    Hu[k, ch] = 2.0 * w * (a * kg / t) ** 2
                    Sx[k, ch] = -2.0 * w * a * a * kg / (t * t)
    return active


@nb.njit(cache=True, nogil=True)
def ground_violation_kernel(X, ocp, first_step, out):  # pragma: no cover - compiled
    """out[j - first_step] = the largest violation (m) at step j over every circle: of
    distance_m against cloud[:counts[j]], of the movers' and the auxiliary points'
    distances. X (N+1, 5) the rollout. Returns the maximum over steps."""
    offsets = ocp.offsets
    cloud = ocp.cloud
    counts = ocp.counts
    movers = ocp.movers
    mdist = ocp.mover_distance_m
    aux = ocp.aux
    d = ocp.distance_m
    da = ocp.aux_distance_m
    overall = 0.0
    for j in range(first_step, X.shape[0]):
        c = math.cos(X[j, 2])
        sn = math.sin(X[j, 2])
        worst = 0.0
        for m in range(offsets.shape[0]):
            cx = X[j, 0] + c * offsets[m, 0] - sn * offsets[m, 1]
            cy = X[j, 1] + sn * offsets[m, 0] + c * offsets[m, 1]
            best = np.inf
            for i in range(counts[j]):
                r2 = (cx - cloud[i, 0]) ** 2 + (cy - cloud[i, 1]) ** 2
                if r2 < best:
                    best = r2
            if best < d * d and d - np.sqrt(best) > worst:
                worst = d - np.sqrt(best)
            for k in range(movers.shape[1]):
                r2 = (cx - movers[j, k, 0]) ** 2 + (cy - movers[j, k, 1]) ** 2
                dk = mdist[j, k]
                if r2 < dk * dk and dk - np.sqrt(r2) > worst:
                    worst = dk - np.sqrt(r2)
            best = np.inf
            for i in range(ocp.aux_counts[j]):
                r2 = (cx - aux[i, 0]) ** 2 + (cy - aux[i, 1]) ** 2
                if r2 < best:
                    best = r2
            if best < da * da and da - np.sqrt(best) > worst:
                worst = da - np.sqrt(best)
        out[j - first_step] = worst
        if worst > overall:
            overall = worst
    return overall


@nb.njit(cache=True, nogil=True)
def ground_alm_update_kernel(X, ocp, c, y):  # pragma: no cover - compiled
    """y[j K + m, i] <- max(0, y + c g) for every circle m of every constrained step j at
    the rollout X (N+1, 5) (problem.alm_update_kernel per circle)."""
    offsets = ocp.offsets
    nc = offsets.shape[0]
    cloud = ocp.cloud
    counts = ocp.counts
    d = ocp.distance_m
    d2 = d * d
    gs = 0.5 / d
    for j in range(FIRST_CONSTRAINED_STEP, X.shape[0]):
        cs = math.cos(X[j, 2])
        sn = math.sin(X[j, 2])
        for m in range(nc):
            cx = X[j, 0] + cs * offsets[m, 0] - sn * offsets[m, 1]
            cy = X[j, 1] + sn * offsets[m, 0] + cs * offsets[m, 1]
            row = j * nc + m
            for i in range(counts[j]):
                dx = cx - cloud[i, 0]
                dy = cy - cloud[i, 1]
                w = y[row, i] + c * gs * (d2 - dx * dx - dy * dy)
                y[row, i] = w if w > 0.0 else 0.0
