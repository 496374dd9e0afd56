"""One robot's filtered control from its barrier rows (compiled, planar): unchanged when the nominal
control meets every row; else keep-right, then the QP (the remembered certificate, the remembered
active set, or the dual active-set method), and for an infeasible QP the least-violating fallback.
"""
from __future__ import annotations

import math

import numpy as np

from ..compiled import njit_inline
from .fallback import least_violating
from .filter import DIM, FALLBACK, FEASIBLE, INFEASIBLE, ST_WARM_STARTS
from .memory import certified, remember, warm_solution
from .qp import project_polytope, slack2
from .rows import box_rows

__all__ = ["UNCHANGED", "FILTERED", "FELL_BACK", "solve_robot"]

#: What :func:`solve_robot` returns: the control unchanged, filtered (QP solved), filtered by the fallback.
UNCHANGED, FILTERED, FELL_BACK = 0, 1, 2
_TOL = 1e-12  # violation tolerance of a unit-normal row, relative to the problem's scale


@njit_inline
def _centre(i, u, c, m, y):
    """``y = u[i]``; returns the violation tolerance, ``_TOL`` times the problem's scale."""
    scale = 1.0
    for a in range(DIM):
        y[a] = u[i, a]
        scale = max(scale, abs(u[i, a]))
    for k in range(m):
        scale = max(scale, abs(c[k]))
    return _TOL * scale


@njit_inline
def _violated(G, c, m, y, tol):
    """Whether ``y`` violates a row by more than ``tol``."""
    for k in range(m):
        if slack2(G, c, k, y[0], y[1]) > tol:
            return True
    return False


@njit_inline
def _keep_right(i, v, G, c, nbr, pairs, swerve, y, tol):
    """Add ``swerve * c_ij * t_ij`` to the centre ``y`` for each pair row it violates (see
    :mod:`robots_nash.model.safety`): ``c_ij`` the closing speed, ``t_ij`` the right-hand side of the
    line to j."""
    bx = by = 0.0
    for k in range(pairs):
        if slack2(G, c, k, y[0], y[1]) > tol:
            ex, ey = -G[k, 0], -G[k, 1]  # the unit vector towards the neighbour
            j = nbr[k]
            close = (v[i, 0] - v[j, 0]) * ex + (v[i, 1] - v[j, 1]) * ey
            if close > 0.0:
                bx += swerve * close * ey
                by -= swerve * close * ex
    y[0] += bx
    y[1] += by


@njit_inline
def _qp(i, G, c, nbr, m, pairs, ws, cert, wact, y, tol):
    """The QP's outcome (``FEASIBLE`` with the projection in ``y``, ``INFEASIBLE`` or ``FALLBACK``): the
    remembered certificate, else the remembered active set, else the dual active-set method (whose
    active set of up to two rows is then remembered)."""
    if certified(i, G, c, m, pairs, nbr, cert, tol):
        return INFEASIBLE
    if warm_solution(i, G, c, m, pairs, nbr, wact, y, tol):
        ws.stats[ST_WARM_STARTS] += 1
        return FEASIBLE
    # np.intp: one specialisation for every caller (numba specialises a call on a constant count,
    # and a caller's row count can be one: four cold compiles of ~3 s each otherwise)
    status = project_polytope(G, c, np.intp(m), DIM, np.intp(0), 0.0, y, ws, tol)
    wact[i, 0] = 0
    if status == FEASIBLE and ws.qcert[1] <= 2:
        remember(i, ws.act, ws.qcert[1], pairs, nbr, wact)
    return status


@njit_inline
def _soft(i, G, c, m, g, ws, y, y0, warm, tol):
    """The infeasible QP's fallback: the barrier rows get slacks (columns 2 + k), the box stays hard;
    the semismooth Newton method, else the dual active-set method with explicit slacks."""
    ms = m - (2 * DIM if g.ulim < np.inf else 0)  # rows: pairs, walls (k < ms), then the box
    if least_violating(G, c, ms, y, y0, warm[i], ws, g.ulim, g.soft):
        for a in range(DIM):
            warm[i, a] = y[a]
        return FEASIBLE
    for a in range(DIM):
        y[a] = y0[a]
    for k in range(ms):
        y[DIM + k] = 0.0
    return project_polytope(G, c, np.intp(m), DIM, np.intp(ms), g.soft, y, ws, tol)


@njit_inline
def solve_robot(i, v, u, rows, m, pairs, g, ws, mem):
    """Robot i's filtered control into ``u[i]`` (the nominal one on entry), from its pair and wall rows
    ``rows.G[:m], rows.c[:m]`` (``rows.nbr[:pairs]`` the pair rows' neighbours; the box rows are added
    here). ``g``, ``ws``, ``mem``: :class:`~.parts.Gains`, :class:`~.parts.Work`, :class:`~.parts.Memory`.
    Returns ``UNCHANGED``, ``FILTERED`` or ``FELL_BACK``; a non-finite result (never seen) falls back to
    the centre clipped to the box.

    Inlined into both callers. Compiled once as a function of its own for a robot that violates a row
    (the call then passes every array of ``rows``, ``ws`` and ``mem``), it cost about 15 s of CPU less to
    compile cold, and ``scripts/bench_safety.py --filter-only`` put the filter up to 40 % slower at N = 8,
    more than that benchmark's noise (about 30 % there)."""
    G, c, y = rows.G, rows.c, mem.y  # each array bound once, and only when needed (a binding costs a
    m = box_rows(m, G, c, g.ulim)  # reference count: most robots leave at the test below)
    tol = _centre(i, u, c, m, y)
    if not _violated(G, c, m, y, tol):
        return UNCHANGED
    nbr, y0, warm, cert, wact = rows.nbr, mem.y0, mem.warm, mem.cert, mem.wact
    if g.swerve > 0.0:
        _keep_right(i, v, G, c, nbr, pairs, g.swerve, y, tol)
    for a in range(DIM):
        y0[a] = y[a]
    status = _qp(i, G, c, nbr, m, pairs, ws, cert, wact, y, tol)
    qcert = ws.qcert
    if status == INFEASIBLE and qcert[0] > 0:  # remember GI's certificate for the next step
        remember(i, ws.act, min(qcert[0], 3), pairs, nbr, cert)
    qcert[0] = 0
    out = FILTERED
    if status != FEASIBLE:
        out = FELL_BACK
        status = _soft(i, G, c, m, g, ws, y, y0, warm, tol)
    ok = status != FALLBACK
    for a in range(DIM):
        ok = ok and math.isfinite(y[a])
    for a in range(DIM):
        u[i, a] = y[a] if ok else min(max(y0[a], -g.ulim), g.ulim)
    return out
