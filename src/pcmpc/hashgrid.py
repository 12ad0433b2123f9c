"""A compiled hash grid over 2D points (cell = the query radius) and what is built on it:
index-preserving spacing nets (the cloud reduction's and perception's), "any point within
r" queries, and Euclidean connected components. Expected O(1) per query for bounded point
density."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _capacity(m):  # pragma: no cover - compiled
    cap = 16
    while cap < 2 * m:
        cap *= 2
    return cap


@nb.njit(cache=True, nogil=True)
def _slot(key_x, key_y, used, mask, cx, cy):  # pragma: no cover - compiled
    """The table slot of cell (cx, cy): its own, or the empty one where it would go."""
    slot = ((cx * 73856093) ^ (cy * 19349663)) & mask
    while used[slot] and not (key_x[slot] == cx and key_y[slot] == cy):
        slot = (slot + 1) & mask
    return slot


@nb.njit(cache=True, nogil=True)
def net_mask(points, spacing, n_seed):  # pragma: no cover - compiled
    """Greedy spacing net in the given order, seeded: the first n_seed points are always
    kept (callers pass a set that is already a net); every later point is kept unless a
    kept point lies closer than ``spacing``. Returns (keep mask (M,), cover (M,)): cover[i]
    is the kept point within ``spacing`` of point i (i itself when kept)."""
    m = points.shape[0]
    keep = np.zeros(m, dtype=np.bool_)
    cover = np.arange(m)
    if m == 0:
        return keep, cover
    cap = _capacity(m)
    mask = cap - 1
    key_x = np.empty(cap, dtype=np.int64)
    key_y = np.empty(cap, dtype=np.int64)
    head = np.full(cap, -1, dtype=np.int64)
    used = np.zeros(cap, dtype=np.bool_)
    nxt = np.full(m, -1, dtype=np.int64)
    inv = 1.0 / spacing
    s2 = spacing * spacing
    for i in range(m):
        x = points[i, 0]
        y = points[i, 1]
        cx = np.int64(math.floor(x * inv))
        cy = np.int64(math.floor(y * inv))
        found = -1
        if i >= n_seed:
            for ddx in range(-1, 2):
                for ddy in range(-1, 2):
                    slot = _slot(key_x, key_y, used, mask, cx + ddx, cy + ddy)
                    if not used[slot]:
                        continue
                    k = head[slot]
                    while k >= 0:
                        dx = x - points[k, 0]
                        dy = y - points[k, 1]
                        if dx * dx + dy * dy < s2:
                            found = k
                            break
                        k = nxt[k]
                    if found >= 0:
                        break
                if found >= 0:
                    break
        if found >= 0:
            cover[i] = found
            continue
        keep[i] = True
        slot = _slot(key_x, key_y, used, mask, cx, cy)
        if not used[slot]:
            used[slot] = True
            key_x[slot] = cx
            key_y[slot] = cy
        nxt[i] = head[slot]
        head[slot] = i
    return keep, cover


@nb.njit(cache=True, nogil=True)
def _find(parent, i):  # pragma: no cover - compiled
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@nb.njit(cache=True, nogil=True)
def components(points, gap):  # pragma: no cover - compiled
    """Connected components of the graph "closer than gap" (strict), labels 0..C-1 in order
    of each component's first point. Returns (labels (P,), C).

    Cells of side gap / 2 (any two points of a cell are closer than gap, so a cell is
    joined at once) and, for each pair of cells that can hold points closer than gap
    (index offsets up to 2: cells 3 apart are at least gap apart), a search for one such pair that
    stops at the first hit or when the cells are already joined: dense scans (20-30 points
    within the gap of each) cost about one test per point instead of one per neighbour.
    """
    m = points.shape[0]
    labels = np.full(m, -1, dtype=np.int64)
    if m == 0:
        return labels, 0
    cap = _capacity(m)
    mask = cap - 1
    key_x = np.empty(cap, dtype=np.int64)
    key_y = np.empty(cap, dtype=np.int64)
    cell_id = np.full(cap, -1, dtype=np.int64)
    used = np.zeros(cap, dtype=np.bool_)
    inv = 2.0 / gap
    g2 = gap * gap
    pc = np.empty(m, dtype=np.int64)  # cell of each point
    cx_of = np.empty(m, dtype=np.int64)
    cy_of = np.empty(m, dtype=np.int64)
    n_cells = 0
    for i in range(m):
        cx = np.int64(math.floor(points[i, 0] * inv))
        cy = np.int64(math.floor(points[i, 1] * inv))
        slot = _slot(key_x, key_y, used, mask, cx, cy)
        if not used[slot]:
            used[slot] = True
            key_x[slot] = cx
            key_y[slot] = cy
            cell_id[slot] = n_cells
            cx_of[n_cells] = cx
            cy_of[n_cells] = cy
            n_cells += 1
        pc[i] = cell_id[slot]
    # points grouped by cell (counting sort)
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(m):
        start[pc[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for i in range(m):
        order[fill[pc[i]]] = i
        fill[pc[i]] += 1
    parent = np.arange(n_cells)
    for c in range(n_cells):
        for ddx in range(-2, 3):
            for ddy in range(-2, 3):
                qx = cx_of[c] + ddx
                qy = cy_of[c] + ddy
                slot = _slot(key_x, key_y, used, mask, qx, qy)
                if not used[slot]:
                    continue
                d = cell_id[slot]
                if d <= c:  # each unordered pair once (and a cell with itself is joined)
                    continue
                rc = _find(parent, c)
                rd = _find(parent, d)
                if rc == rd:
                    continue
                hit = False
                for a in range(start[c], start[c + 1]):
                    i = order[a]
                    for b in range(start[d], start[d + 1]):
                        k = order[b]
                        dx = points[i, 0] - points[k, 0]
                        dy = points[i, 1] - points[k, 1]
                        if dx * dx + dy * dy < g2:
                            hit = True
                            break
                    if hit:
                        break
                if hit:
                    if rc < rd:
                        parent[rd] = rc
                    else:
                        parent[rc] = rd
    count = 0
    root_label = np.full(n_cells, -1, dtype=np.int64)
    for i in range(m):
        r = _find(parent, pc[i])
        if root_label[r] < 0:
            root_label[r] = count
            count += 1
        labels[i] = root_label[r]
    return labels, count


@nb.njit(cache=True, nogil=True)
def cluster_stats(points, labels, count):  # pragma: no cover - compiled
    """Per cluster: centroid (C, 2), point count (C,), extent = max distance to the centroid (C,)."""
    cen = np.zeros((count, 2))
    num = np.zeros(count, dtype=np.int64)
    for i in range(points.shape[0]):
        c = labels[i]
        cen[c, 0] += points[i, 0]
        cen[c, 1] += points[i, 1]
        num[c] += 1
    for c in range(count):
        cen[c, 0] /= num[c]
        cen[c, 1] /= num[c]
    ext = np.zeros(count)
    for i in range(points.shape[0]):
        c = labels[i]
        d = math.hypot(points[i, 0] - cen[c, 0], points[i, 1] - cen[c, 1])
        if d > ext[c]:
            ext[c] = d
    return cen, num, ext


@nb.njit(cache=True, nogil=True)
def covered_by(seeds, queries, radius):  # pragma: no cover - compiled
    """For each query point, the index of a seed point closer than ``radius`` (-1: none)."""
    out = np.full(queries.shape[0], -1, dtype=np.int64)
    m = seeds.shape[0]
    if m == 0 or radius <= 0.0:
        return out
    cap = _capacity(m)
    mask = cap - 1
    key_x = np.empty(cap, dtype=np.int64)
    key_y = np.empty(cap, dtype=np.int64)
    head = np.full(cap, -1, dtype=np.int64)
    used = np.zeros(cap, dtype=np.bool_)
    nxt = np.full(m, -1, dtype=np.int64)
    inv = 1.0 / radius
    r2 = radius * radius
    for i in range(m):
        cx = np.int64(math.floor(seeds[i, 0] * inv))
        cy = np.int64(math.floor(seeds[i, 1] * inv))
        slot = _slot(key_x, key_y, used, mask, cx, cy)
        if not used[slot]:
            used[slot] = True
            key_x[slot] = cx
            key_y[slot] = cy
        nxt[i] = head[slot]
        head[slot] = i
    for j in range(queries.shape[0]):
        x = queries[j, 0]
        y = queries[j, 1]
        cx = np.int64(math.floor(x * inv))
        cy = np.int64(math.floor(y * inv))
        for ddx in range(-1, 2):
            for ddy in range(-1, 2):
                slot = _slot(key_x, key_y, used, mask, cx + ddx, cy + ddy)
                if not used[slot]:
                    continue
                k = head[slot]
                while k >= 0:
                    dx = x - seeds[k, 0]
                    dy = y - seeds[k, 1]
                    if dx * dx + dy * dy < r2:
                        out[j] = k
                        break
                    k = nxt[k]
                if out[j] >= 0:
                    break
            if out[j] >= 0:
                break
    return out


@nb.njit(cache=True, nogil=True)
def refresh(cov, stamps, t):  # pragma: no cover - compiled
    """Set stamps[cov[j]] = t for every covered query j (cov >= 0); returns the number of
    distinct seeds refreshed and the (Q,) mask of uncovered queries."""
    n = 0
    free = np.empty(cov.shape[0], dtype=np.bool_)
    for j in range(cov.shape[0]):
        k = cov[j]
        free[j] = k < 0
        if k >= 0 and stamps[k] != t:
            stamps[k] = t
            n += 1
    return n, free
