"""What a robot remembers of its last QP, and the two shortcuts it buys (compiled, planar): the last
active set tried in closed form (:func:`warm_solution`) and the last infeasibility certificate checked
again (:func:`certified`). Both are exact tests: they change the work, never the outcome (up to the
rounding of a strictly convex problem's unique minimiser).

Rows keep their identity from step to step, not their index: a neighbour for a pair row, ``-1 - k`` for
the k-th wall or box row (``SafetyForm.cert``, ``SafetyForm.wact``).
"""
from __future__ import annotations

from ..compiled import njit_inline
from .qp import slack2

__all__ = ["certified", "remember", "warm_solution"]


@njit_inline
def remember(i, act, q, pairs, nbr, out):
    """``out[i] = (q, identities of rows act[:q])``."""
    out[i, 0] = q
    for k in range(q):
        r = act[k]
        out[i, 1 + k] = nbr[r] if r < pairs else -1 - (r - pairs)


@njit_inline
def _row_of(ident, m, pairs, nbr):
    """The row of this step with identity ``ident``, or -1."""
    if ident >= 0:
        for k in range(pairs):
            if nbr[k] == ident:
                return k
        return -1
    k = pairs - 1 - ident
    return k if k < m else -1


@njit_inline
def certified(i, G, c, m, pairs, nbr, cert, tol):
    """True if robot i's last infeasibility certificate still proves this step's QP infeasible.

    The certificate is three rows ``a, b, p`` by identity (``cert[i]``, from
    :func:`~.qp.project_polytope`'s last INFEASIBLE for this robot). With this step's rows, solve
    ``g_p = mu_a g_a + mu_b g_b``; if ``mu_a, mu_b <= 0`` and
    ``c_p - mu_a c_a - mu_b c_b > 1000 tol (1 - mu_a - mu_b)``, then ``lambda = (-mu_a, -mu_b, 1) >= 0``
    has ``sum lambda_k g_k = 0`` and ``sum lambda_k c_k > 0``: by Farkas' lemma no ``u`` meets the three
    rows, so the QP is infeasible (GI would end INFEASIBLE too, by more than its tolerance). Otherwise
    (no certificate, a row gone, or the test fails) GI decides as always.
    """
    if cert[i, 0] != 3:
        return False
    ra = _row_of(cert[i, 1], m, pairs, nbr)
    rb = _row_of(cert[i, 2], m, pairs, nbr)
    rp = _row_of(cert[i, 3], m, pairs, nbr)
    if ra < 0 or rb < 0 or rp < 0:
        return False
    det = G[ra, 0] * G[rb, 1] - G[ra, 1] * G[rb, 0]
    if abs(det) < 1e-9:
        return False
    mua = (G[rp, 0] * G[rb, 1] - G[rp, 1] * G[rb, 0]) / det
    mub = (G[ra, 0] * G[rp, 1] - G[ra, 1] * G[rp, 0]) / det
    return mua <= 0.0 and mub <= 0.0 and c[rp] - mua * c[ra] - mub * c[rb] > 1000.0 * tol * (1.0 - mua - mub)


@njit_inline
def _candidate(i, G, c, m, pairs, nbr, wact, y):
    """The point meeting robot i's last active set (``wact[i]``: one or two rows) with equality, and
    whether it is one (a row gone, a singular pair, a negative multiplier: not)."""
    q = wact[i, 0]
    if q < 1:
        return False, 0.0, 0.0
    ra = _row_of(wact[i, 1], m, pairs, nbr)
    if ra < 0:
        return False, 0.0, 0.0
    a0, a1 = G[ra, 0], G[ra, 1]
    if q == 1:  # y = y0 + (s_a / |g_a|^2) g_a
        s = slack2(G, c, ra, y[0], y[1])
        if not s > 0.0:
            return False, 0.0, 0.0
        t = s / (a0 * a0 + a1 * a1)
        return True, y[0] + t * a0, y[1] + t * a1
    rb = _row_of(wact[i, 2], m, pairs, nbr)
    if rb < 0:
        return False, 0.0, 0.0
    b0, b1 = G[rb, 0], G[rb, 1]
    det = a0 * b1 - a1 * b0
    if not abs(det) > 1e-9:
        return False, 0.0, 0.0
    w0, w1 = (c[ra] * b1 - c[rb] * a1) / det, (a0 * c[rb] - b0 * c[ra]) / det
    d0, d1 = w0 - y[0], w1 - y[1]  # y - y0 = l_a g_a + l_b g_b with l_a, l_b >= 0
    if (d0 * b1 - d1 * b0) / det < 0.0 or (a0 * d1 - a1 * d0) / det < 0.0:
        return False, 0.0, 0.0
    return True, w0, w1


@njit_inline
def warm_solution(i, G, c, m, pairs, nbr, wact, y, tol):
    """Try robot i's last active set: True, with the projection in ``y``, if it is this step's too; False
    (``y`` untouched) otherwise, and then the dual active-set method decides.

    The candidate meets the one or two rows of the set with equality (one row ``a``: ``y = y0 + (s_a /
    |g_a|^2) g_a``; two: the 2 x 2 system ``g_a . y = c_a``, ``g_b . y = c_b``). It is accepted when it
    is a KKT point of ``min ||y - y0||^2`` s.t. every row: its multipliers (``y - y0 = l_a g_a + l_b g_b``)
    are >= 0 and every row's slack at it is <= ``tol`` (the method's own acceptance). The problem is
    strictly convex, so a KKT point is its unique minimiser: the same control the method would return,
    up to rounding. A crowd keeps its active sets for many steps, so most QPs then cost one pass
    over the rows instead of the method's additions (each a pass, a factor update and a step).
    """
    ok, w0, w1 = _candidate(i, G, c, m, pairs, nbr, wact, y)
    if not ok:
        return False
    for k in range(m):
        if slack2(G, c, k, w0, w1) > tol:
            return False
    y[0], y[1] = w0, w1
    return True
