"""A cell list (uniform grid) of points in the plane, compiled: the neighbour search of the safety
filter (:mod:`robots_nash.model.safety`) and of radio-range graphs (:mod:`robots_nash.model.topology`).

Points within distance ``R <= h`` of each other lie in the same or adjacent cells (their cell
indices ``floor((x - lo) / h)`` differ by at most 1 along each axis), so scanning the 3 x 3 cells
around a point finds every neighbour an all-pairs scan finds.
"""
from __future__ import annotations

import math

from .compiled import njit_inline

__all__ = ["cell_list"]


@njit_inline
def cell_list(x, h, cap, cell, start, order):
    """Sort the points ``x`` (N, >= 1) into square cells of side ``>= h`` on their first (up to) two
    coordinates, by a stable counting sort (O(N + cells)).

    ``h`` doubles until the ``nx * ny`` cells fit in ``cap``. Cell ``k = kx ny + ky`` holds
    ``order[start[k]:start[k + 1]]``; ``cell`` (N,) is each point's cell, ``start`` (>= cap + 1,)
    and ``order`` (N,) are int64. Returns ``(nx, ny, h)``; ``nx = ny = 0`` when a coordinate is
    not finite (nothing is sorted then).
    """
    N, n = x.shape
    d2 = min(n, 2)
    lo0 = hi0 = x[0, 0]
    lo1 = hi1 = x[0, 1] if d2 == 2 else 0.0
    for i in range(N):
        a = x[i, 0]
        b = x[i, 1] if d2 == 2 else 0.0
        if not (math.isfinite(a) and math.isfinite(b)):
            return 0, 0, 0.0
        lo0, hi0, lo1, hi1 = min(lo0, a), max(hi0, a), min(lo1, b), max(hi1, b)
    nx = int((hi0 - lo0) / h) + 1
    ny = int((hi1 - lo1) / h) + 1
    while nx * ny > cap:
        h *= 2.0
        nx = int((hi0 - lo0) / h) + 1
        ny = int((hi1 - lo1) / h) + 1
    for k in range(nx * ny + 1):
        start[k] = 0
    for i in range(N):
        b = (x[i, 1] - lo1) if d2 == 2 else 0.0
        k = int((x[i, 0] - lo0) / h) * ny + int(b / h)
        cell[i] = k
        start[k + 1] += 1
    for k in range(nx * ny):
        start[k + 1] += start[k]
    for i in range(N):  # start[k] runs to the end of cell k, then shifts back
        order[start[cell[i]]] = i
        start[cell[i]] += 1
    for k in range(nx * ny, 0, -1):
        start[k] = start[k - 1]
    start[0] = 0
    return nx, ny, h
