"""A binary min-heap on two parallel preallocated arrays (keys: float64, vals: int64), for
the compiled grid searches: the cost-to-go's fast marching (pcmpc.costtogo) and the
simulator's gap planner (pcmpc.sim.local_planner). ``size`` is the number of entries in
use; the caller sizes the arrays for every push it can make."""

from __future__ import annotations

import numba as nb

__all__ = ["heap_push", "heap_pop"]


@nb.njit(cache=True, nogil=True)
def heap_push(keys, vals, size, key, val):  # pragma: no cover - compiled
    """Insert (key, val); returns the new size."""
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= keys[i]:
            break
        keys[p], keys[i] = keys[i], keys[p]
        vals[p], vals[i] = vals[i], vals[p]
        i = p
    return size + 1


@nb.njit(cache=True, nogil=True)
def heap_pop(keys, vals, size):  # pragma: no cover - compiled
    """Remove the entry with the smallest key; returns (key, val, new size)."""
    key = keys[0]
    val = vals[0]
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        c = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            c = left + 1
        if keys[i] <= keys[c]:
            break
        keys[c], keys[i] = keys[i], keys[c]
        vals[c], vals[i] = vals[i], vals[c]
        i = c
    return key, val, size
