"""A cell list (uniform grid) of points in the plane and its scan, compiled: the neighbour search of the
safety filter (:mod:`robots_nash.model.safety`) and of radio-range graphs (:mod:`robots_nash.model.topology`).

Points within distance ``R <= h`` of each other lie in the same or adjacent cells (their cell
indices ``floor((x - lo) / h)`` differ by at most 1 along each axis), so scanning the 3 x 3 cells
around a point finds every neighbour an all-pairs scan finds. Cell ``k = kx ny + ky`` holds the
points ``order[start[k]:start[k + 1]]``; the three cells ``(ax, ky - 1 .. ky + 1)`` of one column of
the 3 x 3 block are consecutive, so the block is three runs of ``order`` (:func:`cell_column`), the one
scan every caller walks.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .compiled import njit_inline

__all__ = ["CellGrid", "cell_column", "cell_list", "one_cell", "pairs_within"]


class CellGrid(NamedTuple):
    """A sorted cell list, as the scans read it.

    Attributes
    ----------
    cell : (N,) int64
        Each point's cell.
    start : (>= nx ny + 1,) int64
        Where each cell's points start in ``order``.
    order : (N,) int64
        The points sorted by cell (stable: by index within a cell).
    nx, ny : int
        The grid's columns and rows.
    """

    cell: np.ndarray
    start: np.ndarray
    order: np.ndarray
    nx: int
    ny: int


@njit_inline
def cell_list(x, h, cap, cell, start, order):
    """Sort the points ``x`` (N, >= 2) into square cells of side ``>= h`` on their first two
    coordinates, by a stable counting sort (O(N + cells)).

    ``h`` doubles until the ``nx * ny`` cells fit in ``cap``. Cell ``k = kx ny + ky`` holds
    ``order[start[k]:start[k + 1]]``; ``cell`` (N,) is each point's cell, ``start`` (>= cap + 1,)
    and ``order`` (N,) are int64. Returns ``(nx, ny, h)``; ``nx = ny = 0`` when a coordinate is
    not finite (nothing is sorted then).
    """
    N = x.shape[0]
    lo0 = hi0 = x[0, 0]
    lo1 = hi1 = x[0, 1]
    for i in range(N):
        a, b = x[i, 0], x[i, 1]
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
        k = int((x[i, 0] - lo0) / h) * ny + int((x[i, 1] - lo1) / h)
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


@njit_inline
def one_cell(N, cell, start, order):
    """The grid of one cell holding the points ``0 .. N - 1`` in index order (its scan is the all-pairs
    scan); the arrays as in :func:`cell_list`."""
    for i in range(N):
        cell[i] = 0
        order[i] = i
    start[0] = 0
    start[1] = N


@njit_inline
def cell_column(kx, ky, col, nx, ny, start, after):
    """The run ``order[s0:s1]`` of the cells ``(kx - 1 + col, ky - 1 .. ky + 1)`` (``col`` in 0, 1, 2,
    clipped to the grid) of the 3 x 3 block around cell ``(kx, ky)`` (index ``kx ny + ky``), and only its
    positions after ``after`` (-1: all). Walking ``col = 0, 1, 2`` visits the block in increasing
    position in ``order``; with ``after = t`` (the position of a point in that cell) column 0 is empty
    and columns 1, 2 hold the block's points after it: each pair of neighbours is met once."""
    ax = kx - 1 + col
    if ax < 0 or ax >= nx:
        return 0, 0
    base = ax * ny
    return max(start[base + max(ky - 1, 0)], after + 1), start[base + min(ky + 2, ny)]


@njit_inline
def pairs_within(P, reach2, cell, start, order, vi, vj):
    """Every pair ``i < j`` of the points ``P`` (N, >= 2) with ``d^2 <= reach2`` into ``vi``, ``vj``,
    sorted by ``(i, j)``; their number, or -1 when they exceed the capacity ``vi.size``. A cell list of
    cell size ``>= sqrt(reach2)`` in at most ``start.size - 1`` cells (arrays as in :func:`cell_list`):
    O(N + pairs within the cell neighbourhoods). No pairs (0) when a position is not finite."""
    N = P.shape[0]
    nx, ny, _ = cell_list(P, math.sqrt(reach2) * (1.0 + 1e-9) + 1e-300, start.size - 1, cell, start, order)
    if nx == 0:
        return 0
    m = 0
    for i in range(N):
        first = m
        kx, ky = cell[i] // ny, cell[i] % ny
        for col in range(3):
            s0, s1 = cell_column(kx, ky, col, nx, ny, start, -1)
            for q in range(s0, s1):
                j = order[q]
                if j > i:
                    dx, dy = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1]
                    if dx * dx + dy * dy <= reach2:
                        if m >= vi.size:
                            return -1
                        vi[m], vj[m] = i, j
                        m += 1
        for a in range(first + 1, m):  # insertion sort of i's pairs
            w, b = vj[a], a - 1
            while b >= first and vj[b] > w:
                vj[b + 1] = vj[b]
                b -= 1
            vj[b + 1] = w
    return m
