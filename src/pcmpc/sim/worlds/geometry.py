"""Planar polygon helpers shared by the world types and the loaders (world frame, metres)."""

from __future__ import annotations

from typing import Any

import numpy as np


def segments_intersect(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Closed segments a-b and c-d intersect (arrays of shape (N, 2)), including touching."""

    def orient(p, q, r):
        return np.sign((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))

    def on_seg(p, q, r):  # r collinear with p-q lies within its box
        return (
            (np.minimum(p[:, 0], q[:, 0]) <= r[:, 0])
            & (r[:, 0] <= np.maximum(p[:, 0], q[:, 0]))
            & (np.minimum(p[:, 1], q[:, 1]) <= r[:, 1])
            & (r[:, 1] <= np.maximum(p[:, 1], q[:, 1]))
        )

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & on_seg(a, b, c))
        | ((o2 == 0) & on_seg(a, b, d))
        | ((o3 == 0) & on_seg(c, d, a))
        | ((o4 == 0) & on_seg(c, d, b))
    )
    return proper | touch


def normalise_polygon(vertices: Any, what: str) -> np.ndarray:
    """Validate a simple polygon; return it counter-clockwise as a (V, 2) float array.

    Raises ValueError (message starts with ``what``) for fewer than 3 distinct vertices,
    zero area, non-finite values or self-intersections."""
    try:
        v = np.array(vertices, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: vertices must be a list of [x, y] pairs") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"{what}: vertices must be a list of [x, y] pairs, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{what}: vertices must be finite")
    # Drop consecutive duplicates, including a closing vertex equal to the first.
    if len(v) > 1:
        keep = np.any(v != np.roll(v, 1, axis=0), axis=1)
        v = v[keep] if keep.any() else v[:1]
    if len(v) < 3:
        raise ValueError(f"{what}: a polygon needs at least 3 distinct vertices, got {len(v)}")
    n = len(v)
    if n > 3:
        i, j = np.triu_indices(n, k=2)
        # Adjacent edges share a vertex; the first and last edges too.
        keep = ~((i == 0) & (j == n - 1))
        i, j = i[keep], j[keep]
        hit = segments_intersect(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n])
        if hit.any():
            k = int(np.argmax(hit))
            raise ValueError(
                f"{what}: polygon is self-intersecting (edge {i[k]} crosses edge {j[k]}); "
                "give a simple polygon"
            )
    x, y = v[:, 0], v[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    scale = float(np.max(np.abs(v - v.mean(axis=0)))) or 1.0
    if abs(area2) <= 1e-12 * scale * scale:
        raise ValueError(f"{what}: polygon has zero area (collinear vertices)")
    if area2 < 0:
        v = v[::-1]
    return v.copy()


def rectangle(center: np.ndarray, half_u: np.ndarray, half_v: np.ndarray) -> np.ndarray:
    """Rectangle centre ± half_u ± half_v, counter-clockwise when u × v > 0."""
    c = np.asarray(center, dtype=float)
    return np.array([c - half_u - half_v, c + half_u - half_v, c + half_u + half_v, c - half_u + half_v])
