"""The safety filter on one step of the loop (compiled): every robot's control (:func:`filter_controls`,
called by :func:`robots_nash.sim.phases.safety_filter`) or one robot's (:func:`filter_robot`).

The robots are sorted into a cell list of the sensing radius (:mod:`robots_nash.model.cells`; below
:data:`~.filter.GRID_MIN_ROBOTS` robots, or at a non-finite position, one cell: every pair is
tested). From :data:`~.filter.GRID_MIN_ROBOTS` robots on, each pair's rows are built once for both
robots (:func:`~.rows.pair_list`); otherwise, and on a step where the pair list overflows, each robot
scans its own neighbours (:func:`~.rows.neighbour_rows`): the same rows in the same order, bit for bit.
"""
from __future__ import annotations

import math

from ..cells import CellGrid, cell_list, one_cell
from ..compiled import njit, njit_callee, njit_inline
from .filter import (
    GRID_MIN_ROBOTS,
    ST_INFEASIBLE_ROBOT_STEPS,
    ST_INFEASIBLE_STEPS,
    ST_INTERVENTIONS,
    ST_MAX_CORRECTION,
    ST_STEPS,
    ST_STEPS_WITH_INTERVENTIONS,
)
from .parts import Rows, pair_list_of, parts
from .rows import neighbour_rows, pair_list, prune, wall_rows
from .solve import FELL_BACK, UNCHANGED, solve_robot

__all__ = ["filter_controls", "filter_robot"]


@njit_inline
def _grid(x, f):
    """This step's :class:`~robots_nash.model.cells.CellGrid` in ``f.cell``, ``f.start``, ``f.order``:
    square cells of side ``h >= sensing radius`` (``h`` doubles until the cells fit in ``f.start``, at
    most ``4 N + 16``), or one cell."""
    N = x.shape[0]
    if N >= GRID_MIN_ROBOTS:
        nx, ny, _ = cell_list(x, math.sqrt(f.r2), f.start.size - 2, f.cell, f.start, f.order)
        if nx > 0:
            return CellGrid(f.cell, f.start, f.order, nx, ny)
    one_cell(N, f.cell, f.start, f.order)
    return CellGrid(f.cell, f.start, f.order, 1, 1)


@njit_inline
def _filter_one(i, x, v, u, grid, rows, walls, gains, work, mem):
    """Robot i on its own scan of ``grid``; the rest: the :class:`~.parts.Parts` of the form."""
    pairs = neighbour_rows(i, x, v, u, grid, rows, gains, work.stats)
    m = wall_rows(i, pairs, x, v, rows, walls, gains)
    return solve_robot(i, v, u, rows, m, pairs, gains, work, mem)


@njit_inline
def _filter_paired(i, x, v, u, prs, walls, gains, work, mem):
    """Robot i on this step's pair list ``prs`` (:class:`~.parts.PairList`): its rows where they lie."""
    Ct = prs.c.size // x.shape[0]
    b0, b1 = i * Ct, (i + 1) * Ct
    rows = Rows(prs.G[b0:b1], prs.c[b0:b1], prs.nbr[b0:b1])
    pairs = prune(i, u, rows, prs.deg[i], gains.ulim)
    m = wall_rows(i, pairs, x, v, rows, walls, gains)
    return solve_robot(i, v, u, rows, m, pairs, gains, work, mem)


@njit_inline
def _account(i, res, u, u_nom, acted, corr, stats, rec_row):
    """Count robot i's outcome ``res`` of :func:`~.solve.solve_robot`; returns (changed, infeasible) as
    0 / 1."""
    if res == UNCHANGED:
        return 0, 0
    e2 = 0.0
    for a in range(u.shape[1]):
        t = u[i, a] - u_nom[i, a]
        e2 += t * t
    bad = 1 if res == FELL_BACK else 0
    if e2 == 0.0:
        return 0, bad
    e = math.sqrt(e2)
    acted[i] += 1
    if e > stats[ST_MAX_CORRECTION]:
        stats[ST_MAX_CORRECTION] = e
    if rec_row >= 0 and e > corr[rec_row, i]:
        corr[rec_row, i] = e
    return 1, bad


@njit_callee
def _filter_all_paired(x, v, u, grid, f, rec_row):
    """Every robot on the pair list; returns (changed, infeasible), or (-1, 0) when the pair list
    overflowed (nothing filtered then). Not inlined: it keeps the small-N loop of
    :func:`filter_controls` as lean as without it (measured: 10 % slower at N = 8 otherwise)."""
    _, walls, gains, work, mem = parts(f)  # taken once, outside the loop over robots
    prs = pair_list_of(f)
    u_nom, acted, corr, stats = f.u_nom, f.acted, f.corr, f.stats
    if not pair_list(x, v, grid, prs, gains, stats):
        return -1, 0
    changed, infeasible = 0, 0
    for i in range(x.shape[0]):
        res = _filter_paired(i, x, v, u, prs, walls, gains, work, mem)
        a, b = _account(i, res, u, u_nom, acted, corr, stats, rec_row)
        changed += a
        infeasible += b
    return changed, infeasible


@njit
def filter_robot(i, x, v, u, f):
    """Filter robot i's control ``u[i]`` in place (see :mod:`robots_nash.model.safety`), testing every
    pair.

    Parameters
    ----------
    i : int
    x, v : (N, 2) float
        Sensed positions and velocities (strategy units, units / s).
    u : (N, 2) float
        Controls; row i is the nominal one on entry, the filtered one on return.
    f : SafetyForm

    Returns
    -------
    int
        0 unchanged, 1 filtered (QP solved), 2 filtered by the infeasibility fallback.
    """
    N = x.shape[0]
    one_cell(N, f.cell, f.start, f.order)
    rows, walls, gains, work, mem = parts(f)
    return _filter_one(i, x, v, u, CellGrid(f.cell, f.start, f.order, 1, 1), rows, walls, gains, work, mem)


@njit
def filter_controls(x, v, u, f, rec_row):
    """Filter every robot's control ``u`` (N, 2) in place; ``f.u_nom`` keeps the nominal one.

    Updates ``f.acted``, ``f.stats`` and, when ``rec_row >= 0``, the correction record
    ``f.corr[rec_row]`` (the largest correction since that record). Returns how many robots'
    controls changed.
    """
    N, n = x.shape
    u_nom, acted, corr, stats = f.u_nom, f.acted, f.corr, f.stats
    rows, walls, gains, work, mem = parts(f)  # taken once, outside the loop over robots
    for i in range(N):
        for a in range(n):
            u_nom[i, a] = u[i, a]
    grid = _grid(x, f)
    changed, infeasible = -1, 0
    if f.pc.size > 1:  # each pair once (falls through on an overflow)
        changed, infeasible = _filter_all_paired(x, v, u, grid, f, rec_row)
    if changed < 0:
        changed, infeasible = 0, 0
        for i in range(N):
            res = _filter_one(i, x, v, u, grid, rows, walls, gains, work, mem)
            a, b = _account(i, res, u, u_nom, acted, corr, stats, rec_row)
            changed += a
            infeasible += b
    stats[ST_INTERVENTIONS] += changed
    stats[ST_STEPS] += 1
    if changed:
        stats[ST_STEPS_WITH_INTERVENTIONS] += 1
    if infeasible:
        stats[ST_INFEASIBLE_STEPS] += 1
        stats[ST_INFEASIBLE_ROBOT_STEPS] += infeasible
    return changed
