"""The infeasibility fallback of one robot's QP (compiled): the control that violates the barrier rows
least in the least-squares sense, ``min ||u - y0||^2 + w sum_k (c_k - G_k . u)_+^2`` over the
``ctrl_limit`` box, by a projected semismooth Newton method. Planar strategies (n = 2).
"""
from __future__ import annotations

import math

from ..compiled import njit_callee, njit_inline
from .filter import DIM, ST_QP_ITERATIONS
from .qp import slack2

__all__ = ["least_violating"]

#: Newton steps before the fallback hands over to the explicit slacks of ``project_polytope``.
_NEWTON_CAP = 60


@njit_inline
def _piece(G, c, ms, y, w, mark, H, g, same):
    """The gradient and Hessian of the current piece (``H``, ``g`` hold the identity and ``y - y0`` on
    entry): each violated row adds ``-w s g_k`` and ``w g_k g_k^T``; a met row adds exact zeros
    (``s+ = 0``), so the sums are those of a branching loop, bit for bit. Returns ``same`` and-ed with
    "no row changed side" (``mark[k]``: 1 if row k is violated)."""
    y0_, y1_ = y[0], y[1]
    g0, g1, h00, h01, h10, h11 = g[0], g[1], H[0, 0], H[0, 1], H[1, 0], H[1, 1]
    for k in range(ms):
        a0, a1 = G[k, 0], G[k, 1]
        s = slack2(G, c, k, y0_, y1_)
        on = s > 0.0
        same = same and (mark[k] == on)
        mark[k] = on
        sp = s if on else 0.0
        wo = w if on else 0.0
        g0 -= w * sp * a0
        g1 -= w * sp * a1
        h00 += wo * a0 * a0
        h01 += wo * a0 * a1
        h10 += wo * a1 * a0
        h11 += wo * a1 * a1
    g[0], g[1], H[0, 0], H[0, 1], H[1, 0], H[1, 1] = g0, g1, h00, h01, h10, h11
    return same


@njit_inline
def _free(y, g, lim, mark, ms):
    """The coordinates the box holds (at a bound with the gradient pushing outwards) as a bit mask, and
    how many are free (their indices at ``mark[ms:]``)."""
    held, nfree = 0, 0
    for a in range(DIM):
        if (y[a] <= -lim and g[a] > 0.0) or (y[a] >= lim and g[a] < 0.0):
            held |= 1 << a
        else:
            mark[ms + nfree] = a
            nfree += 1
    return held, nfree


@njit_inline
def _newton_step(H, g, free, nfree, Lf, d):
    """``d``: the solution of ``H_FF d = -g_F`` on the free coordinates ``free[:nfree]``, by Cholesky
    (``Lf`` its factor, row-major with stride 2)."""
    n = DIM
    for j in range(nfree):
        for k in range(j + 1):
            t = H[free[j], free[k]]
            for i in range(k):
                t -= Lf[j * n + i] * Lf[k * n + i]
            Lf[j * n + k] = math.sqrt(max(t, 1e-300)) if k == j else t / Lf[k * n + k]
    for j in range(nfree):
        t = -g[free[j]]
        for i in range(j):
            t -= Lf[j * n + i] * d[i]
        d[j] = t / Lf[j * n + j]
    for j in range(nfree - 1, -1, -1):
        t = d[j]
        for i in range(j + 1, nfree):
            t -= Lf[i * n + j] * d[i]
        d[j] = t / Lf[j * n + j]


@njit_callee
def least_violating(G, c, ms, y, y0, start, ws, lim, soft):
    """The fallback ``min ||u - y0||^2 + w sum_{k < ms} (c_k - G_k . u)_+^2`` over the box
    ``|u_a| <= lim``, into ``y[:2]`` (``y0``: the centre, ``soft = 1 / sqrt(w)``, ``ws``: the
    :class:`~.parts.Work` scratch). Each step minimises the quadratic of the current piece (the rows
    violated now) over the coordinates the box does not hold; it stops, exactly (the KKT conditions
    hold), when an unclipped step lands where the violated rows and the held coordinates are those it
    was computed for. Returns False if that did not happen within its cap (then
    :func:`~.qp.project_polytope` solves the same problem with explicit slacks). ``start`` (2,): where
    the iteration starts (``nan``: at ``y0``); the minimum is unique, so the start changes only how
    many steps it takes."""
    mark, Lf, H, g, d, stats = ws.act, ws.lam, ws.gram, ws.r, ws.wv, ws.stats
    free = mark[ms:]
    w = 1.0 / (soft * soft)
    for a in range(DIM):  # start: the robot's last fallback solution when it has one, else y0 (any start ends
        y[a] = min(max(start[a] if math.isfinite(start[0]) else y0[a], -lim), lim)  # at the same minimum)
    held_used, clipped = -1, True
    for it in range(_NEWTON_CAP):
        for a in range(DIM):  # half the gradient and the Hessian of the current piece
            g[a] = y[a] - y0[a]
            for b in range(DIM):
                H[a, b] = 1.0 if a == b else 0.0
        same = _piece(G, c, ms, y, w, mark, H, g, it > 0)
        held, nfree = _free(y, g, lim, mark, ms)
        if same and held == held_used and not clipped:
            stats[ST_QP_ITERATIONS] += it + 1
            return True
        _newton_step(H, g, free, nfree, Lf, d)
        clipped = False
        for j in range(nfree):
            a = free[j]
            t = y[a] + d[j]
            clipped = clipped or abs(t) > lim
            y[a] = min(max(t, -lim), lim)
        held_used = held
    stats[ST_QP_ITERATIONS] += _NEWTON_CAP
    return False
