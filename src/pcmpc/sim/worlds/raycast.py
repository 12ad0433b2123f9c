"""Compiled ray and distance kernels of :class:`~pcmpc.sim.worlds.World` (circles,
polygons, occupancy grids) and of its moving obstacles (discs reuse the circle kernels;
oriented boxes have their own).

Rays are o + t * (ux, uy), t >= 0, (ux, uy) unit vectors; ``out`` holds the nearest t (or
distance) so far (inf = nothing) and is lowered in place, so kernels compose by min. The
callers (``World.raycast``, ``World.distance``) validate the inputs; the kernels trust them.
"""

from __future__ import annotations

import math

import numba

# Relative slack on the segment parameter of a ray/edge hit: a ray through a shared polygon
# vertex must not slip between the two edges because of rounding.
_EDGE_PARAM_SLACK = 1e-12


@numba.njit(cache=True)
def ray_circles(ox, oy, ux, uy, circles, active, tmax, out):
    for k in range(circles.shape[0]):
        if not active[k]:
            continue
        cx = circles[k, 0] - ox
        cy = circles[k, 1] - oy
        r = circles[k, 2]
        d2 = cx * cx + cy * cy
        if math.sqrt(d2) - r > tmax:
            continue
        c2 = d2 - r * r
        for i in range(ux.size):
            b = ux[i] * cx + uy[i] * cy
            if b <= 0.0:
                continue
            disc = b * b - c2
            if disc < 0.0:
                continue
            # Stable near root (no cancellation of b - sqrt(disc) when c2 is small).
            t = c2 / (b + math.sqrt(disc))
            if t < 0.0:
                t = 0.0
            if t <= tmax and t < out[i]:
                out[i] = t


@numba.njit(cache=True)
def ray_polygons(ox, oy, ux, uy, verts, offsets, bbox, active, tmax, out):
    for m in range(offsets.size - 1):
        if not active[m]:
            continue
        # Cull polygons whose bounding box is beyond range.
        dx = max(bbox[m, 0] - ox, 0.0, ox - bbox[m, 2])
        dy = max(bbox[m, 1] - oy, 0.0, oy - bbox[m, 3])
        if math.sqrt(dx * dx + dy * dy) > tmax:
            continue
        start = offsets[m]
        stop = offsets[m + 1]
        for j in range(start, stop):
            jn = j + 1 if j + 1 < stop else start
            px = verts[j, 0] - ox
            py = verts[j, 1] - oy
            ex = verts[jn, 0] - verts[j, 0]
            ey = verts[jn, 1] - verts[j, 1]
            for i in range(ux.size):
                den = ux[i] * ey - uy[i] * ex
                if den == 0.0:
                    continue  # parallel: the neighbouring edges report the hit
                t = (px * ey - py * ex) / den
                if t < 0.0 or t > tmax or t >= out[i]:
                    continue
                s = (px * uy[i] - py * ux[i]) / den
                if s < -_EDGE_PARAM_SLACK or s > 1.0 + _EDGE_PARAM_SLACK:
                    continue
                out[i] = t


@numba.njit(cache=True)
def _clip_to_slab(o, u, length, t0, t1):
    """[t0, t1] narrowed to the ray parameters t with 0 <= o + t u <= length (one axis of
    the slab method); an empty interval (t0 > t1) when the ray misses the slab."""
    if u == 0.0:
        if o < 0.0 or o > length:
            return math.inf, -math.inf
        return t0, t1
    ta = (0.0 - o) / u
    tb = (length - o) / u
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@numba.njit(cache=True)
def ray_grid(ox, oy, ux, uy, occ, res, tmax, out):
    """Amanatides-Woo traversal; (ox, oy), (ux, uy) already in the grid frame (cell (0, 0)
    has its lower-left corner at the frame origin). Records the entry distance of the first
    occupied cell."""
    ny, nx = occ.shape
    lx = nx * res
    ly = ny * res
    for i in range(ux.size):
        dxu = ux[i]
        dyu = uy[i]
        t0 = 0.0
        t1 = min(tmax, out[i])
        # Clip the ray to the grid rectangle (slab method).
        t0, t1 = _clip_to_slab(ox, dxu, lx, t0, t1)
        t0, t1 = _clip_to_slab(oy, dyu, ly, t0, t1)
        if t0 > t1:
            continue
        x = ox + t0 * dxu
        y = oy + t0 * dyu
        ix = min(max(int(math.floor(x / res)), 0), nx - 1)
        iy = min(max(int(math.floor(y / res)), 0), ny - 1)
        stepx = 1 if dxu > 0.0 else -1
        stepy = 1 if dyu > 0.0 else -1
        t = t0
        while True:
            if occ[iy, ix]:
                if t < out[i]:
                    out[i] = t
                break
            # Next boundary distances recomputed from integer indices, so no drift.
            if dxu != 0.0:
                bx = (ix + 1) * res if stepx > 0 else ix * res
                tx = (bx - ox) / dxu
            else:
                tx = math.inf
            if dyu != 0.0:
                by = (iy + 1) * res if stepy > 0 else iy * res
                ty = (by - oy) / dyu
            else:
                ty = math.inf
            if tx < ty:
                t = tx
                ix += stepx
            else:
                t = ty
                iy += stepy
            if t > t1 or ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                break


@numba.njit(cache=True)
def distance_circles(px, py, circles, active, out):
    for i in range(px.size):
        best = out[i]
        for k in range(circles.shape[0]):
            if not active[k]:
                continue
            dx = px[i] - circles[k, 0]
            dy = py[i] - circles[k, 1]
            d = math.sqrt(dx * dx + dy * dy) - circles[k, 2]
            if d < best:
                best = d
        out[i] = max(best, 0.0)


@numba.njit(cache=True)
def distance_polygons(px, py, verts, offsets, bbox, active, out):
    for i in range(px.size):
        x = px[i]
        y = py[i]
        best = out[i]
        for m in range(offsets.size - 1):
            if best <= 0.0:
                break
            if not active[m]:
                continue
            dx = max(bbox[m, 0] - x, 0.0, x - bbox[m, 2])
            dy = max(bbox[m, 1] - y, 0.0, y - bbox[m, 3])
            if dx * dx + dy * dy >= best * best:
                continue  # the box is a lower bound on the distance
            start = offsets[m]
            stop = offsets[m + 1]
            inside = False
            dmin2 = math.inf
            for j in range(start, stop):
                jn = j + 1 if j + 1 < stop else start
                ax = verts[j, 0]
                ay = verts[j, 1]
                bx = verts[jn, 0]
                by = verts[jn, 1]
                # Crossing number with the horizontal half-line to +x.
                if (ay > y) != (by > y):
                    xc = ax + (y - ay) * (bx - ax) / (by - ay)
                    if x < xc:
                        inside = not inside
                ex = bx - ax
                ey = by - ay
                s = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
                s = min(max(s, 0.0), 1.0)
                qx = ax + s * ex - x
                qy = ay + s * ey - y
                d2 = qx * qx + qy * qy
                if d2 < dmin2:
                    dmin2 = d2
            if inside:
                best = 0.0
            else:
                best = min(best, math.sqrt(dmin2))
        out[i] = max(best, 0.0)


@numba.njit(cache=True)
def ray_boxes(ox, oy, ux, uy, boxes, active, tmax, out):
    """Oriented boxes ``boxes[k] = [cx, cy, yaw, half_x, half_y]``: the ray is turned into
    the box frame and clipped by the two slabs (exact entry distance; 0 from inside)."""
    for k in range(boxes.shape[0]):
        if not active[k]:
            continue
        c = math.cos(boxes[k, 2])
        s = math.sin(boxes[k, 2])
        hx = boxes[k, 3]
        hy = boxes[k, 4]
        dx = ox - boxes[k, 0]
        dy = oy - boxes[k, 1]
        bx = c * dx + s * dy
        by = -s * dx + c * dy
        if math.sqrt(dx * dx + dy * dy) - math.sqrt(hx * hx + hy * hy) > tmax:
            continue
        inside = abs(bx) <= hx and abs(by) <= hy
        for i in range(ux.size):
            if inside:
                out[i] = 0.0
                continue
            vx = c * ux[i] + s * uy[i]
            vy = -s * ux[i] + c * uy[i]
            t0, t1 = _clip_to_slab(bx + hx, vx, 2.0 * hx, 0.0, math.inf)
            t0, t1 = _clip_to_slab(by + hy, vy, 2.0 * hy, t0, t1)
            if t0 > t1:
                continue
            if t0 <= tmax and t0 < out[i]:
                out[i] = t0


@numba.njit(cache=True)
def distance_boxes(px, py, boxes, active, out):
    for i in range(px.size):
        best = out[i]
        for k in range(boxes.shape[0]):
            if not active[k]:
                continue
            c = math.cos(boxes[k, 2])
            s = math.sin(boxes[k, 2])
            dx = px[i] - boxes[k, 0]
            dy = py[i] - boxes[k, 1]
            gx = max(abs(c * dx + s * dy) - boxes[k, 3], 0.0)
            gy = max(abs(-s * dx + c * dy) - boxes[k, 4], 0.0)
            d = math.sqrt(gx * gx + gy * gy)
            if d < best:
                best = d
        out[i] = max(best, 0.0)
