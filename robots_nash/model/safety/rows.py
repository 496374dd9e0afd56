"""The barrier rows of each robot's QP (compiled): pairs (eq. of the split, see
:mod:`robots_nash.model.safety`), arena walls and the ``ctrl_limit`` box, each ``g . u >= c`` with a unit
normal ``g``. Planar strategies (n = 2).

A pair's row is written by :func:`_put_row` alone, from the pair's terms; two scans of the cell list
(:func:`~robots_nash.model.cells.cell_column`) feed it: one robot's neighbours (:func:`neighbour_rows`)
or every pair once for both its robots (:func:`pair_list`), with the same rows in the same order.
"""
from __future__ import annotations

import math

import numpy as np

from ..cells import cell_column
from ..compiled import njit_inline
from .filter import DIM, ST_MIN_SENSED_DISTANCE

__all__ = ["box_rows", "neighbour_rows", "pair_list", "prune", "wall_rows"]


@njit_inline
def _pair_terms(e0, e1, vi0, vi1, vj0, vj1):
    """``(p . v_i, p . v_j, ||v_i - v_j||^2)`` for a pair, ``p = (e0, e1) = x_i - x_j``."""
    w0, w1 = vi0 - vj0, vi1 - vj1
    return e0 * vi0 + e1 * vi1, e0 * vj0 + e1 * vj1, w0 * w0 + w1 * w1


@njit_inline
def _pair_rhs(d2, pvi, pvj, vv, inv, g):
    """Robot i's share of a pair's barrier, the right-hand side of its unit-normal row:
    ``2 p.u >= -|v|^2 - (kvi p.v_i - kvj p.v_j) - k0 h / 2``, divided by ``|2 p| = 2 dist`` (``inv =
    1 / dist``), with ``kvi, kvj`` of the split or, for "blend" (``g.blend > 0``), own ``(2 k1, 0)``
    unless closing, half ``(k1, k1)`` when closing at ``>= blend_speed``. Robot j's share is the same
    call with ``(pvi, pvj) -> (-pvj, -pvi)`` (exact negations). ``g``: :class:`~.parts.Gains`."""
    h0 = 0.5 * g.k0 * (d2 - g.d2)
    if g.blend > 0.0:
        th = min(max(1.0 + (pvi - pvj) * inv / g.blend, 0.0), 1.0)
        return (-vv - g.k1 * ((1.0 + th) * pvi - (1.0 - th) * pvj) - h0) * (0.5 * inv)
    return (-vv - (g.kvi * pvi - g.kvj * pvj) - h0) * (0.5 * inv)


@njit_inline
def _put_row(G, c, s, e0, e1, inv, d2, pvi, pvj, vv, g):
    """Row ``s``: the normal ``(e0, e1) / dist`` (``p = (e0, e1)``, ``inv = 1 / dist``) and the share
    of :func:`_pair_rhs`."""
    G[s, 0] = e0 * inv
    G[s, 1] = e1 * inv
    c[s] = _pair_rhs(d2, pvi, pvj, vv, inv, g)


@njit_inline
def _kept(G, c, m, u, i, lim):
    """False when every ``u`` in the ctrl_limit box meets row m, ``g.u >= -ulim |g|_1 >= c``, and so does
    the nominal control ``u[i]``. Such a row cannot be active: the box is hard in the QP and in the
    fallback, so the row removes nothing from the QP's feasible set and its slack ``(c - g.u)_+`` is 0
    wherever the fallback may go; the nominal meets it, so the unchanged test and keep-right see the same
    violated rows. (Without ctrl_limit, ``lim = inf``: kept.)"""
    g1 = gu = 0.0
    for a in range(DIM):
        g1 += abs(G[m, a])
        gu += G[m, a] * u[i, a]
    return not (c[m] <= -lim * g1 and gu >= c[m])


@njit_inline
def _neighbours(i, x, grid, r2, nbr):
    """The robots within the sensing radius of robot i (not i itself, nor a robot at the same spot) into
    ``nbr``, in the order of the scan of its 3 x 3 cells (:class:`~robots_nash.model.cells.CellGrid`
    ``grid``); returns how many."""
    m = 0
    xi0, xi1 = x[i, 0], x[i, 1]
    order, start, nx, ny = grid.order, grid.start, grid.nx, grid.ny
    kx, ky = grid.cell[i] // ny, grid.cell[i] % ny
    for col in range(3):
        s0, s1 = cell_column(kx, ky, col, nx, ny, start, -1)
        for s in range(s0, s1):
            j = order[s]
            e0, e1 = xi0 - x[j, 0], xi1 - x[j, 1]
            d2 = e0 * e0 + e1 * e1
            nbr[m] = j  # kept (m advances) only when within the radius: no branch to mispredict
            m += (j != i) & (d2 <= r2) & (d2 != 0.0)
    return m


@njit_inline
def neighbour_rows(i, x, v, u, grid, rows, g, stats):
    """Robot i's pair rows into ``rows`` (:class:`~.parts.Rows`), from its own scan of the cell list
    ``grid``; returns how many (``rows.nbr[:m]`` their neighbours). Rows no control in the box can
    violate are dropped (:func:`_kept`; ``u[i]`` the nominal control). Tracks the smallest sensed
    distance in ``stats``; ``g``: :class:`~.parts.Gains`."""
    G, c, nbr = rows
    cand = _neighbours(i, x, grid, g.r2, nbr)
    mind = stats[ST_MIN_SENSED_DISTANCE]
    m = 0
    for kk in range(cand):
        j = nbr[kk]
        e0, e1 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
        pvi, pvj, vv = _pair_terms(e0, e1, v[i, 0], v[i, 1], v[j, 0], v[j, 1])
        d2 = e0 * e0 + e1 * e1
        dist = math.sqrt(d2)
        mind = min(mind, dist)
        inv = 1.0 / dist  # one division per row
        _put_row(G, c, m, e0, e1, inv, d2, pvi, pvj, vv, g)
        nbr[m] = j
        m += _kept(G, c, m, u, i, g.ulim)
    stats[ST_MIN_SENSED_DISTANCE] = mind
    return m


@njit_inline
def pair_list(x, v, grid, prs, g, stats):
    """Every robot's pair rows of this step into ``prs`` (:class:`~.parts.PairList`), each pair's terms
    computed once.

    The robots are visited in cell order (``t``-th robot ``order[t]``); robot ``i = order[t]`` meets only
    the robots after it in that order among its 3 x 3 cells (:func:`~robots_nash.model.cells.cell_column`
    with ``after = t``) and writes the row of a pair within the sensing radius for both robots. Robot i's
    rows then come in the order its own scan (:func:`neighbour_rows`) finds them (increasing position
    in ``order``: the earlier robots appended theirs before i's turn, i appends the later ones), and
    each row's numbers are the same floating-point operations on the same operands (``x_j - x_i =
    -(x_i - x_j)`` exactly, so robot j's ``p . v`` terms are robot i's negated): the filter's result is
    bit-identical to the per-robot scan's, at half the distance tests and half the row arithmetic.
    Returns False (then the per-robot scan runs) when a robot has more than
    :func:`~.filter.pair_capacity` rows.
    """
    N = x.shape[0]
    pg, pc, pn, deg = prs
    cell, order, start, nx, ny = grid.cell, grid.order, grid.start, grid.nx, grid.ny
    Ct = pc.size // N  # each robot's slots: C pair rows, then its 4 wall and 4 box rows
    C = Ct - 4 * DIM
    for i in range(N):
        deg[i] = 0
    mind = stats[ST_MIN_SENSED_DISTANCE]
    for t in range(N):
        i = order[t]
        xi0, xi1, vi0, vi1 = x[i, 0], x[i, 1], v[i, 0], v[i, 1]
        kx, ky = cell[i] // ny, cell[i] % ny
        for col in range(1, 3):  # column 0 of the block lies before t
            s0, s1 = cell_column(kx, ky, col, nx, ny, start, t)
            for s in range(s0, s1):
                j = order[s]
                e0, e1 = xi0 - x[j, 0], xi1 - x[j, 1]
                d2 = e0 * e0 + e1 * e1
                if not (d2 <= g.r2 and d2 != 0.0):
                    continue
                if deg[i] >= C or deg[j] >= C:
                    stats[ST_MIN_SENSED_DISTANCE] = mind
                    return False
                pvi, pvj, vv = _pair_terms(e0, e1, vi0, vi1, v[j, 0], v[j, 1])
                dist = math.sqrt(d2)
                mind = min(mind, dist)
                inv = 1.0 / dist
                si, sj = i * Ct + deg[i], j * Ct + deg[j]
                _put_row(pg, pc, si, e0, e1, inv, d2, pvi, pvj, vv, g)
                _put_row(pg, pc, sj, -e0, -e1, inv, d2, -pvj, -pvi, vv, g)  # p_ji . v_j = -pvj, p_ji . v_i = -pvi
                pn[si], pn[sj] = j, i
                deg[i] += 1
                deg[j] += 1
    stats[ST_MIN_SENSED_DISTANCE] = mind
    return True


@njit_inline
def prune(i, u, rows, deg, lim):
    """Robot i's ``deg`` pair rows from :func:`pair_list` (in ``rows``, in place), pruned as in
    :func:`neighbour_rows` (with ``ctrl_limit``: nothing is dropped without); returns how many are kept."""
    if not lim < np.inf:
        return deg
    G, c, nbr = rows
    m = 0
    for s in range(deg):
        G[m, 0], G[m, 1] = G[s, 0], G[s, 1]
        c[m] = c[s]
        nbr[m] = nbr[s]
        m += _kept(G, c, m, u, i, lim)
    return m


@njit_inline
def wall_rows(i, m, x, v, rows, walls, g):
    """Robot i's wall rows after row ``m`` (with ``walls.on``); returns the new row count."""
    G, c = rows.G, rows.c
    lo, hi = walls.lo, walls.hi
    k0, k1 = g.k0, g.k1
    if walls.on:
        for a in range(DIM):
            for b in range(DIM):
                G[m, b] = 0.0
                G[m + 1, b] = 0.0
            G[m, a] = -1.0  # hi - x: -u >= k1 v - k0 (hi - x)
            c[m] = k1 * v[i, a] - k0 * (hi[a] - x[i, a])
            G[m + 1, a] = 1.0  # x - lo: u >= -k1 v - k0 (x - lo)
            c[m + 1] = -k1 * v[i, a] - k0 * (x[i, a] - lo[a])
            m += 2
    return m


@njit_inline
def box_rows(m, G, c, ulim):
    """The ctrl_limit rows ``+-u_a >= -ulim`` after row ``m``; returns the new row count."""
    if ulim < np.inf:
        for a in range(DIM):
            for b in range(DIM):
                G[m, b] = 0.0
                G[m + 1, b] = 0.0
            G[m, a], c[m] = 1.0, -ulim
            G[m + 1, a], c[m + 1] = -1.0, -ulim
            m += 2
    return m
