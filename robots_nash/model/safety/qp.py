"""The QP of one robot, exactly: the Euclidean projection onto a polytope by Goldfarb & Idnani's dual
active-set method (1983) with an identity Hessian (compiled).

Rows ``k < ms`` may carry a slack variable of their own (the infeasibility fallback's explicit
slacks, coefficient ``soft`` at column ``n + k``).
"""
from __future__ import annotations

import math

import numpy as np

from ..compiled import njit_callee, njit_inline
from .filter import FALLBACK, FEASIBLE, INFEASIBLE, ST_QP_ITERATIONS

__all__ = ["project_polytope", "slack", "slack2"]

_DEP = 1e-14  # below this |z|^2 a row is taken as dependent on the active ones (unit normals)


@njit_inline
def slack(G, c, k, n, ms, soft, y):
    """``c_k - row_k . y`` (> 0: row k violated); rows ``k < ms`` carry ``soft`` at column ``n + k``."""
    s = c[k]
    for a in range(n):
        s -= G[k, a] * y[a]
    if k < ms:
        s -= soft * y[n + k]
    return s


@njit_inline
def slack2(G, c, k, y0, y1):
    """:func:`slack` of a planar row without slack column at ``y = (y0, y1)``: the same operations."""
    return c[k] - G[k, 0] * y0 - G[k, 1] * y1


@njit_inline
def _dot(G, j, k, n, ms, soft):
    """``row_j . row_k`` (with the implicit slack columns)."""
    g = 0.0
    for a in range(n):
        g += G[j, a] * G[k, a]
    if j == k and j < ms:
        g += soft * soft
    return g


@njit_inline
def _refactor(G, n, ms, soft, act, q, L):
    """``L`` (its leading q x q lower triangle): the Cholesky factor of the active rows' Gram matrix."""
    for j in range(q):
        for k in range(j + 1):
            t = _dot(G, act[j], act[k], n, ms, soft)
            for i in range(k):
                t -= L[j, i] * L[k, i]
            L[j, k] = math.sqrt(max(t, 1e-300)) if k == j else t / L[k, k]


@njit_inline
def _most_violated(G, c, m, n, ms, soft, y, act, q, tol):
    """The most violated row (by more than ``tol``) that is not active, or -1."""
    p, worst = -1, tol
    for k in range(m):
        s = slack(G, c, k, n, ms, soft, y)
        if s > worst:
            active = False
            for j in range(q):
                if act[j] == k:
                    active = True
            if not active:
                p, worst = k, s
    return p


@njit_inline
def _direction(G, p, n, ms, soft, act, q, L, wv, r, z):
    """The step of row p: ``wv = L^-1 N^T g_p``, ``r = L^-T wv = (N^T N)^-1 N^T g_p`` and the primal
    direction ``z = g_p - N r`` (its first ``n`` entries; the slack part lives on p and the active rows
    only); returns ``|z|^2``."""
    for j in range(q):
        t = _dot(G, act[j], p, n, ms, soft)
        for i in range(j):
            t -= L[j, i] * wv[i]
        wv[j] = t / L[j, j]
    for j in range(q - 1, -1, -1):
        t = wv[j]
        for i in range(j + 1, q):
            t -= L[i, j] * r[i]
        r[j] = t / L[j, j]
    zz = 0.0
    for a in range(n):
        za = G[p, a]
        for j in range(q):
            za -= r[j] * G[act[j], a]
        z[a] = za
        zz += za * za
    if p < ms:
        zz += soft * soft
    for j in range(q):
        if act[j] < ms:
            zz += (r[j] * soft) ** 2
    return zz


@njit_inline
def _blocking(lam, r, q):
    """The dual step that turns an active multiplier to 0 first, and its row (``inf``, -1: none)."""
    t2, jd = np.inf, -1
    for j in range(q):
        if r[j] > 1e-12:
            ratio = lam[j] / r[j]
            if ratio < t2:
                t2, jd = ratio, j
    return t2, jd


@njit_inline
def _primal_step(y, t, z, r, act, q, p, n, ms, soft):
    """``y += t (z, its slack part)``."""
    for a in range(n):
        y[a] += t * z[a]
    if p < ms:
        y[n + p] += t * soft
    for j in range(q):
        if act[j] < ms:
            y[n + act[j]] -= t * r[j] * soft


@njit_callee
def project_polytope(G, c, m, n, ms, soft, y, ws, tol):
    """Project ``y`` onto ``{y : row_k . y >= c_k, k < m}`` (Euclidean), in place.

    Row k is ``G[k, :n]`` followed, for ``k < ms``, by ``soft`` at column ``n + k`` (a slack
    variable of its own): ``y`` has ``n + ms`` entries. Goldfarb-Idnani's dual active-set method for
    ``min ||y - y0||^2``: start at the unconstrained minimum ``y0``, add the most violated row, step in
    the primal along its normal projected off the active rows (and in the dual), dropping an active
    row whose multiplier would turn negative. The active rows' Gram matrix is kept as a Cholesky
    factor, extended by one row per addition (refactored after a drop). Finite; exact up to
    rounding. Rows should have (about) unit normals: ``tol`` is then the accepted violation.

    Parameters
    ----------
    G : (M, >= n) float; c : (M,) float
        Rows and right-hand sides; the first ``m`` are the problem.
    m, n, ms : int; soft : float
        Rows, columns of ``G`` used, rows with a slack column, the slack coefficient.
    y : (>= n + ms,) float
        The centre ``y0`` on entry, the projection on return.
    ws : Work
        :class:`~.parts.Work`: scratch (active rows, their multipliers, the factor, three vectors), the
        statistics (the iteration count) and where an INFEASIBLE leaves its certificate's size
        (``act[:qcert[0]]``: the active rows, then the violated row they imply infeasible) and a FEASIBLE
        its active set's (``act[:qcert[1]]``).
    tol : float
        Rows violated by at most this count as met.

    Returns
    -------
    int
        ``FEASIBLE``, ``INFEASIBLE`` (a violated row is implied infeasible by the active ones) or
        ``FALLBACK`` (the iteration cap was hit: a safeguard that the method's finiteness makes dead).
    """
    act, lam, L, r, z, wv, stats, qcert = ws.act, ws.lam, ws.gram, ws.r, ws.z, ws.wv, ws.stats, ws.qcert
    q = 0
    cap = 8 * (m + n) + 16
    it = 0
    while it < cap:
        it += 1
        p = _most_violated(G, c, m, n, ms, soft, y, act, q, tol)
        if p < 0:
            stats[ST_QP_ITERATIONS] += it
            qcert[1] = q
            return FEASIBLE
        lp = 0.0
        gp2 = _dot(G, p, p, n, ms, soft)
        while it < cap:
            it += 1
            zz = _direction(G, p, n, ms, soft, act, q, L, wv, r, z)
            t1 = np.inf
            if zz > _DEP * gp2:
                t1 = max(slack(G, c, p, n, ms, soft, y), 0.0) / zz
            t2, jd = _blocking(lam, r, q)
            if t1 == np.inf and t2 == np.inf:  # g_p = sum_j r_j g_act[j] with every r_j <= 0: a certificate
                stats[ST_QP_ITERATIONS] += it
                act[q] = p
                qcert[0] = q + 1
                return INFEASIBLE
            t = min(t1, t2)
            if t1 < np.inf:  # the primal step (none along a dependent row)
                _primal_step(y, t, z, r, act, q, p, n, ms, soft)
            for j in range(q):
                lam[j] -= t * r[j]
            lp += t
            if t1 <= t2:  # p joins the active set; the factor grows by one row
                for i in range(q):
                    L[q, i] = wv[i]
                L[q, q] = math.sqrt(zz)
                act[q], lam[q] = p, lp
                q += 1
                break
            for j in range(jd, q - 1):  # drop the blocking row and refactor
                act[j], lam[j] = act[j + 1], lam[j + 1]
            q -= 1
            _refactor(G, n, ms, soft, act, q, L)
    stats[ST_QP_ITERATIONS] += it
    return FALLBACK
