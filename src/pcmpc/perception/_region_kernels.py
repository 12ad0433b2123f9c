"""Compiled kernels of perception.observed: star-shaped sector regions around a sensor.

A region is K contiguous sectors around the sensor: sector k covers bearings
[e0 + rel[k], e0 + rel[k + 1]] (sensor frame) and ranges [0, radius[k]], with radius -1 for
an unknown sector. ``closed`` means rel[K] == 2 pi (the last sector meets the first).
The region is the closure of the union of its sectors (a point on a shared edge belongs to
both neighbours). Everything is in the sensor frame unless a name says body.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

TWO_PI = 2.0 * math.pi


@nb.njit(cache=True, nogil=True)
def classify_beams(ranges, rmin, rmax, radius, kinds):  # pragma: no cover - compiled
    """REP 117: NaN unknown (0, radius -1); below range_min (or -inf) free to range_min (2);
    above rmax (or +inf) free to rmax (1); else a return (3) free up to it."""
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if math.isnan(r):
            radius[i] = -1.0
            kinds[i] = 0
        elif r < rmin:
            radius[i] = rmin
            kinds[i] = 2
        elif r > rmax:
            radius[i] = rmax
            kinds[i] = 1
        else:
            radius[i] = r
            kinds[i] = 3


@nb.njit(cache=True, nogil=True)
def sector_radius(u, rel, radius, closed):  # pragma: no cover - compiled
    """Radius of the region at relative bearing u in [0, 2 pi) (-1: unknown)."""
    k_max = radius.shape[0]
    if k_max == 0:
        return -1.0
    if u > rel[k_max]:
        return -1.0
    # largest k with rel[k] <= u: a guess from uniform sectors (a scan's are), then a walk
    span = rel[k_max]
    lo = int(u / span * k_max) if span > 0.0 else 0
    if lo > k_max - 1:
        lo = k_max - 1
    while lo > 0 and rel[lo] > u:
        lo -= 1
    while lo < k_max - 1 and rel[lo + 1] <= u:
        lo += 1
    r = radius[lo]
    if u == rel[lo]:
        if lo > 0:
            r = max(r, radius[lo - 1])
        elif closed:
            r = max(r, radius[k_max - 1])
    if lo + 1 == k_max and u == rel[k_max] and closed:
        r = max(r, radius[0])
    return r


@nb.njit(cache=True, nogil=True)
def in_sensor_region(px, py, e0, rel, radius, closed):  # pragma: no cover - compiled
    """Whether the sensor-frame point (px, py) lies in the closed sector region."""
    r = math.sqrt(px * px + py * py)
    phi = math.atan2(py, px)
    u = (phi - e0) % TWO_PI
    if u >= TWO_PI:  # rounding of % for tiny negative arguments
        u = 0.0
    return r <= sector_radius(u, rel, radius, closed)


@nb.njit(cache=True, nogil=True)
def contains_body(points, tx, ty, yaw, e0, rel, radius, closed, self_radius, out):  # pragma: no cover
    """out[i] = body point i is in the region (sensor at pose (tx, ty, yaw) in the body
    frame) or in the body's own disc |p| <= self_radius."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    rho2 = self_radius * self_radius
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        if x * x + y * y <= rho2:
            out[i] = True
            continue
        dx = x - tx
        dy = y - ty
        out[i] = in_sensor_region(c * dx + s * dy, -s * dx + c * dy, e0, rel, radius, closed)


# ---- boundary sampling ----------------------------------------------------------------


@nb.njit(cache=True, nogil=True)
def _emit_line(buf_p, buf_n, buf_c, count, ax, ay, bx, by, nx, ny, spacing):  # pragma: no cover
    """Samples of the segment a-b at most ``spacing`` apart, both ends included; returns the
    new count, or -1 when the buffers are too small (the caller retries with larger ones)."""
    if count < 0:
        return -1
    length = math.hypot(bx - ax, by - ay)
    n = max(1, int(math.ceil(length / spacing)))
    if count + n + 1 > buf_p.shape[0]:
        return -1
    for j in range(n + 1):
        f = j / n
        buf_p[count, 0] = ax + f * (bx - ax)
        buf_p[count, 1] = ay + f * (by - ay)
        buf_n[count, 0] = nx
        buf_n[count, 1] = ny
        buf_c[count] = j == 0 or j == n
        count += 1
    return count


@nb.njit(cache=True, nogil=True)
def _emit_arc(buf_p, buf_n, buf_c, count, cx, cy, radius, a0, a1, spacing):  # pragma: no cover
    """Samples of the arc (centre c, radius, angles a0 <= a1), at most ``spacing`` apart
    along the arc (so also as chords); the normal points away from the centre. -1 when
    the buffers are too small."""
    if count < 0:
        return -1
    length = radius * (a1 - a0)
    n = max(1, int(math.ceil(length / spacing)))
    if count + n + 1 > buf_p.shape[0]:
        return -1
    for j in range(n + 1):
        a = a0 + (a1 - a0) * (j / n)
        ca = math.cos(a)
        sa = math.sin(a)
        buf_p[count, 0] = cx + radius * ca
        buf_p[count, 1] = cy + radius * sa
        buf_n[count, 0] = ca
        buf_n[count, 1] = sa
        buf_c[count] = j == 0 or j == n
        count += 1
    return count


@nb.njit(cache=True, nogil=True)
def _segment_outside_disc(ux, uy, t0, t1, ox, oy, rho, out):  # pragma: no cover
    """Parts of {t u : t in [t0, t1]} (|u| = 1) with |t u - o| >= rho: up to 2 intervals
    written to out (rows [lo, hi]); returns their number."""
    if rho <= 0.0:
        out[0, 0] = t0
        out[0, 1] = t1
        return 1
    b = ux * ox + uy * oy
    disc = b * b - (ox * ox + oy * oy) + rho * rho
    if disc <= 0.0:
        out[0, 0] = t0
        out[0, 1] = t1
        return 1
    sq = math.sqrt(disc)
    tm = b - sq
    tp = b + sq
    m = 0
    if t0 < tm:
        out[m, 0] = t0
        out[m, 1] = min(t1, tm)
        m += 1
    if t1 > tp:
        out[m, 0] = max(t0, tp)
        out[m, 1] = t1
        m += 1
    return m


@nb.njit(cache=True, nogil=True)
def _arc_outside_disc(radius, a0, a1, ox, oy, rho, out):  # pragma: no cover
    """Parts of the arc {radius e(a) : a in [a0, a1]} (centre 0) with |x - o| >= rho."""
    d = math.hypot(ox, oy)
    if rho <= 0.0:
        out[0, 0] = a0
        out[0, 1] = a1
        return 1
    if d == 0.0:
        if radius >= rho:
            out[0, 0] = a0
            out[0, 1] = a1
            return 1
        return 0
    # |x - o|^2 >= rho^2  <=>  cos(a - psi) <= c
    c = (radius * radius + d * d - rho * rho) / (2.0 * radius * d)
    if c >= 1.0:
        out[0, 0] = a0
        out[0, 1] = a1
        return 1
    if c <= -1.0:
        return 0
    delta = math.acos(c)
    psi = math.atan2(oy, ox)
    # the excluded interval (psi - delta, psi + delta) shifted next to the arc
    lo = psi - delta
    lo = a0 + ((lo - a0) % TWO_PI) - TWO_PI  # lo <= a0, within 2 pi below
    m = 0
    cur = a0
    # walk excluded copies [lo + 2 pi j, lo + 2 pi j + 2 delta] across [a0, a1]
    for j in range(3):
        ex0 = lo + TWO_PI * j
        ex1 = ex0 + 2.0 * delta
        if ex1 <= cur:
            continue
        if ex0 >= a1:
            break
        if ex0 > cur:
            out[m, 0] = cur
            out[m, 1] = ex0
            m += 1
        cur = max(cur, ex1)
        if cur >= a1:
            break
    if cur < a1:
        out[m, 0] = cur
        out[m, 1] = a1
        m += 1
    return m


@nb.njit(cache=True, nogil=True)
def _circle_hits_arc(radius, a0, a1, ox, oy, rho, hits, nh):  # pragma: no cover
    """Append the bearings (around o) of the points where the circle |x - o| = rho meets
    the arc {radius e(a) : a in [a0, a1]}; coincident circles add the arc's endpoints."""
    d = math.hypot(ox, oy)
    if d == 0.0:
        if abs(radius - rho) <= 1e-12 * max(1.0, rho):
            hits[nh] = math.atan2(math.sin(a0), math.cos(a0))
            hits[nh + 1] = math.atan2(math.sin(a1), math.cos(a1))
            return nh + 2
        return nh
    c = (radius * radius + d * d - rho * rho) / (2.0 * radius * d)
    if c > 1.0 or c < -1.0:
        return nh
    delta = math.acos(c)
    psi = math.atan2(oy, ox)
    for sgn in (-1.0, 1.0):
        a = psi + sgn * delta
        rel = (a - a0) % TWO_PI
        if rel <= a1 - a0:
            x = radius * math.cos(a)
            y = radius * math.sin(a)
            hits[nh] = math.atan2(y - oy, x - ox)
            nh += 1
    return nh


@nb.njit(cache=True, nogil=True)
def _circle_hits_segment(ux, uy, t0, t1, ox, oy, rho, hits, nh):  # pragma: no cover
    b = ux * ox + uy * oy
    disc = b * b - (ox * ox + oy * oy) + rho * rho
    if disc < 0.0:
        return nh
    sq = math.sqrt(disc)
    for t in (b - sq, b + sq):
        if t0 <= t <= t1:
            hits[nh] = math.atan2(t * uy - oy, t * ux - ox)
            nh += 1
    return nh


@nb.njit(cache=True, nogil=True)
def boundary_sensor(e0, rel, radius, arc_mode, beam, closed, ox, oy, rho, spacing,
                    buf_p, buf_n, buf_c, hits):  # pragma: no cover - compiled
    count = _boundary_sensor(e0, rel, radius, arc_mode, beam, closed, ox, oy, rho, spacing, buf_p, buf_n, buf_c, hits)
    return count


@nb.njit(cache=True, nogil=True)
def boundary_body(e0, rel, radius, return_mode, beam, closed, tx, ty, yaw, rho, spacing, cap, dmax,
                  buf_p, buf_n, buf_c, hits):  # pragma: no cover - compiled
    """boundary_sensor for a sensor at pose (tx, ty, yaw) in the body frame, with the self
    disc around the body origin, sectors capped at ``cap`` from the sensor (capped arcs
    are not sampled: the caller passes a cap beyond dmax), samples farther than dmax from
    the body origin dropped; samples returned in the body frame. -1: buffers too small."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    ox = -(c * tx + s * ty)  # the body origin in the sensor frame
    oy = s * tx - c * ty
    n = radius.shape[0]
    r = np.empty(n)
    mode = np.empty(n, dtype=np.int8)
    for k in range(n):
        if radius[k] >= cap:
            r[k] = cap
            mode[k] = 2
        else:
            r[k] = radius[k]
            mode[k] = return_mode[k]
    m = _boundary_sensor(e0, rel, r, mode, beam, closed, ox, oy, rho, spacing, buf_p, buf_n, buf_c, hits)
    if m < 0:
        return -1
    d2 = dmax * dmax
    out = 0
    for i in range(m):
        x = buf_p[i, 0]
        y = buf_p[i, 1]
        bx = c * x - s * y + tx
        by = s * x + c * y + ty
        if bx * bx + by * by > d2:
            continue
        buf_p[out, 0] = bx
        buf_p[out, 1] = by
        x = buf_n[i, 0]
        y = buf_n[i, 1]
        buf_n[out, 0] = c * x - s * y
        buf_n[out, 1] = s * x + c * y
        buf_c[out] = buf_c[i]
        out += 1
    return out


@nb.njit(cache=True, nogil=True)
def _boundary_sensor(e0, rel, radius, arc_mode, beam, closed, ox, oy, rho, spacing,
                     buf_p, buf_n, buf_c, hits):  # pragma: no cover - compiled
    """Sample the boundary of (sector region) U (disc |x - o| <= rho) minus the obstacle
    arcs that their return covers, in the sensor frame. Returns the number of samples
    written to buf_p (points), buf_n (outward unit normals), buf_c (piece endpoints).

    Pieces of the sector region's boundary: every known sector's arc, the radial edge
    between neighbours of different radius (from the smaller to the larger), and the two
    end edges when the region is not closed. Each is clipped to outside the open disc. The
    disc's circle contributes the arcs outside the region (split at its crossings with
    every piece, each arc kept if its midpoint is outside). A return's arc is left out
    when the return point lies within spacing / 2 of all of it (it is a cloud point).
    arc_mode[k]: 0 sample the arc, 1 a return's arc (left out when covered), 2 never (an
    arc the caller drops anyway: a cap beyond the distance of interest).
    One function, because the pieces share the buffers and the clipping; ~120 lines.
    """
    k_max = radius.shape[0]
    parts = np.empty((3, 2))
    count = 0
    nh = 0
    half = 0.5 * spacing
    for k in range(k_max):
        r = radius[k]
        if r <= 0.0:
            continue
        a0 = e0 + rel[k]
        a1 = e0 + rel[k + 1]
        nh = _circle_hits_arc(r, a0, a1, ox, oy, rho, hits, nh)
        if arc_mode[k] == 2:
            continue
        if arc_mode[k] == 1:
            far = max(abs(beam[k] - a0), abs(a1 - beam[k]))
            if 2.0 * r * math.sin(0.5 * min(far, math.pi)) <= half:
                continue
        m = _arc_outside_disc(r, a0, a1, ox, oy, rho, parts)
        for j in range(m):
            count = _emit_arc(buf_p, buf_n, buf_c, count, 0.0, 0.0, r, parts[j, 0], parts[j, 1], spacing)
        if count < 0:
            return -1
    # radial edges: edge j sits at rel[j], between sector j - 1 and sector j
    n_edges = k_max + 1 if k_max > 0 else 0
    for j in range(n_edges):
        if 0 < j < k_max:
            left = radius[j - 1]
            right = radius[j]
        elif j == 0:
            right = radius[0]
            left = radius[k_max - 1] if closed else -1.0
        else:
            if closed:
                continue  # the same edge as j == 0
            left = radius[k_max - 1]
            right = -1.0
        rl = max(left, 0.0)
        rr = max(right, 0.0)
        if rl == rr:
            continue
        ang = e0 + rel[j]
        ux = math.cos(ang)
        uy = math.sin(ang)
        t0 = min(rl, rr)
        t1 = max(rl, rr)
        # unknown lies on the side of the smaller radius: the left (smaller bearing) side
        # when the right sector is the larger one
        if rr > rl:
            nx, ny = uy, -ux
        else:
            nx, ny = -uy, ux
        nh = _circle_hits_segment(ux, uy, t0, t1, ox, oy, rho, hits, nh)
        m = _segment_outside_disc(ux, uy, t0, t1, ox, oy, rho, parts)
        for i in range(m):
            count = _emit_line(buf_p, buf_n, buf_c, count, parts[i, 0] * ux, parts[i, 0] * uy,
                               parts[i, 1] * ux, parts[i, 1] * uy, nx, ny, spacing)
        if count < 0:
            return -1
    if rho <= 0.0:
        return count
    # the disc's circle outside the region
    if nh == 0:
        if not in_sensor_region(ox + rho, oy, e0, rel, radius, closed):
            count = _emit_arc(buf_p, buf_n, buf_c, count, ox, oy, rho, 0.0, TWO_PI, spacing)
        return count
    hs = np.sort(hits[:nh])
    for i in range(nh):
        b0 = hs[i]
        b1 = hs[i + 1] if i + 1 < nh else hs[0] + TWO_PI
        if b1 - b0 <= 0.0:
            continue
        bm = 0.5 * (b0 + b1)
        if not in_sensor_region(ox + rho * math.cos(bm), oy + rho * math.sin(bm), e0, rel, radius, closed):
            count = _emit_arc(buf_p, buf_n, buf_c, count, ox, oy, rho, b0, b1, spacing)
    return count


@nb.njit(cache=True, nogil=True)
def cover_index(points, normals, owner, frame_pose, sensor_pose, e0, rel_flat, rad_flat, offs, closed, uids,
                rho, eps, out):  # pragma: no cover - compiled
    """out[i] = uid of a region covering the probe points[i] + eps * normals[i] (the point
    just outside sample i), or -1. Regions are tried newest (last) first, the one whose uid
    is owner[i] is skipped. frame_pose[r] = (x, y, yaw) of T_regionbody_frame (the frame of
    the points into region r's body frame); sensor_pose[r] = that region's T_body_sensor;
    each region includes its own self disc of radius rho around its body origin."""
    n_reg = frame_pose.shape[0]
    rho2 = rho * rho
    # trig hoisted out of the point loop (it dominated the cost)
    tr = np.empty((n_reg, 4))
    for r in range(n_reg):
        tr[r, 0] = math.cos(frame_pose[r, 2])
        tr[r, 1] = math.sin(frame_pose[r, 2])
        tr[r, 2] = math.cos(sensor_pose[r, 2])
        tr[r, 3] = math.sin(sensor_pose[r, 2])
    for i in range(points.shape[0]):
        qx = points[i, 0] + eps * normals[i, 0]
        qy = points[i, 1] + eps * normals[i, 1]
        found = -1
        for r in range(n_reg - 1, -1, -1):
            if uids[r] == owner[i]:
                continue
            bx = tr[r, 0] * qx - tr[r, 1] * qy + frame_pose[r, 0]
            by = tr[r, 1] * qx + tr[r, 0] * qy + frame_pose[r, 1]
            if bx * bx + by * by <= rho2:
                found = uids[r]
                break
            dx = bx - sensor_pose[r, 0]
            dy = by - sensor_pose[r, 1]
            a = offs[r]
            b = offs[r + 1]
            if in_sensor_region(tr[r, 2] * dx + tr[r, 3] * dy, -tr[r, 3] * dx + tr[r, 2] * dy, e0[r],
                                rel_flat[a + r:b + r + 1], rad_flat[a:b], closed[r]):
                found = uids[r]
                break
        out[i] = found
