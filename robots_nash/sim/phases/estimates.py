"""The estimate stores: the estimates ``x^i_j`` and their step along ``S_i C_i`` (eq. ``dsur``), compiled.

Eager store: the estimates ``X`` (N, W) are materialised and advanced every step. Lazy store:
row i is an anchor and a drift, ``x^i_-i(s) = B_i + (s - s0_i) D_i``, re-anchored
(:func:`lazy_rebase`) only when its consensus term changed; its trigger error comes from
per-row moments (:func:`row_error2`). Both give the same numbers to rounding
(:class:`~robots_nash.sim.forms.Store`).
"""
from __future__ import annotations

from ...model.compiled import njit, njit_callee, njit_inline
from ...model.games import GAME_LINEAR
from .network import row_sqdist

__all__ = ["advance_estimates", "all_errors", "drift_gain", "lazy_rebase", "materialise_row", "materialise_rows",
           "rebase_marked", "row_error2"]


@njit_callee
def lazy_rebase(i, s, par, store, net, game):
    """Re-anchor row ``i`` of the lazy store at step ``s`` with drift ``-alpha dt C_i`` (own
    block 0; 0 inside the estimate deadzone, :func:`drift_gain`), and refresh its moments (and
    ``M_i B_i``, ``M_i D_i`` for linear games)."""
    game_M = game.M
    game_kind = game.kind
    net_C = net.C
    net_Xh = net.Xh
    par_gain = drift_gain(i, par, net.C)
    store_B = store.B
    store_D = store.D
    store_GB = store.GB
    store_GD = store.GD
    store_SB = store.SB
    store_SD = store.SD
    store_mom = store.mom
    store_s0 = store.s0
    B, D, n = store_B, store_D, store_SB.shape[1]
    N = B.shape[0]
    m = float(s - store_s0[i])
    Bi, Di, Ci, Xi, SBi, SDi = B[i], D[i], net_C[i], net_Xh[i], store_SB[i], store_SD[i]  # O(W) work per view
    BB = BD = DD = P = Q = 0.0
    for a in range(n):
        SBi[a] = 0.0
        SDi[a] = 0.0
    for j in range(N):
        base = j * n
        if j == i:
            for a in range(n):
                Bi[base + a] = 0.0
                Di[base + a] = 0.0
            continue
        for a in range(n):
            c = base + a
            b = Bi[c] + m * Di[c]
            d = par_gain * Ci[c]
            e = Xi[c] - b
            Bi[c] = b
            Di[c] = d
            SBi[a] += b
            SDi[a] += d
            BB += b * b
            BD += b * d
            DD += d * d
            P += e * e
            Q += e * d
    store_s0[i] = s
    store_mom[i, 0], store_mom[i, 1], store_mom[i, 2], store_mom[i, 3], store_mom[i, 4] = BB, BD, DD, P, Q
    if game_kind == GAME_LINEAR:
        for a in range(n):
            gb = gd = 0.0
            for c in range(B.shape[1]):
                gb += game_M[i, a, c] * B[i, c]
                gd += game_M[i, a, c] * D[i, c]
            store_GB[i, a], store_GD[i, a] = gb, gd


@njit
def rebase_marked(s, par, store, net, game, mark):
    """:func:`lazy_rebase` for every row with ``mark[i] != 0`` (a no-op for the eager store)."""
    if par.lazy:
        for i in range(mark.size):
            if mark[i]:
                lazy_rebase(i, s, par, store, net, game)


@njit_inline
def materialise_row(i, s, par, store, x, out):
    """Agent i's estimate vector at step ``s`` into ``out`` (W,)."""
    _materialise(i, s, par.lazy, store.X, store.B, store.D, store.s0, x, out)


@njit
def materialise_rows(s, par, store, x, out):
    """Every agent's estimate vector at step ``s`` into ``out`` (N, W) (:func:`materialise_row`)."""
    for i in range(out.shape[0]):
        _materialise(i, s, par.lazy, store.X, store.B, store.D, store.s0, x, out[i])


@njit_inline
def _materialise(i, s, lazy, X, B, D, s0, x, out):
    n = x.shape[1]
    if lazy:
        m = float(s - s0[i])
        for c in range(B.shape[1]):
            out[c] = B[i, c] + m * D[i, c]
        for a in range(n):
            out[i * n + a] = x[i, a]
    else:
        for c in range(X.shape[1]):
            out[c] = X[i, c]


@njit_inline
def row_error2(i, s, par, store, net, x):
    """``||xh^i - x^i||^2`` (lazy: from the moments, clamped at 0)."""
    return _error2(i, s, par.lazy, store.X, store.s0, store.mom, net.Xh, x)


@njit_inline
def _error2(i, s, lazy, X, s0, mom, Xh, x):
    if lazy:
        n = x.shape[1]
        m = float(s - s0[i])
        acc = mom[i, 3] - 2.0 * m * mom[i, 4] + m * m * mom[i, 2]
        own = 0.0
        for a in range(n):
            d = Xh[i, i * n + a] - x[i, a]
            own += d * d
        return max(acc + own, 0.0)
    return row_sqdist(Xh, i, X, i)


@njit_callee
def all_errors(s, par, store, net, work):
    """``err2_i = ||xh^i - x^i||^2`` for every agent."""
    lazy, X, s0, mom, Xh, x, err2 = par.lazy, store.X, store.s0, store.mom, net.Xh, work.x, work.err2
    for i in range(err2.size):
        err2[i] = _error2(i, s, lazy, X, s0, mom, Xh, x)


@njit_inline
def drift_gain(i, par, C):
    """``-alpha dt``, the step of row i's estimates along ``S_i C_i`` (eq. ``dsur``), or 0 inside
    the estimate deadzone: every entry of ``S_i C_i`` below epsilon in magnitude,
    ``max_c (S_i C_i)_c^2 < par.deadzone2`` (``C`` (N, N n); own block skipped)."""
    dz2 = par.deadzone2
    if dz2 > 0.0:
        n = (C.shape[1] // C.shape[0])
        q = 0.0
        for c in range(C.shape[1]):
            if c // n != i:
                q = max(q, C[i, c] * C[i, c])
        if q < dz2:
            return 0.0
    return par.gain


@njit_inline
def advance_estimates(par, store, net):
    """One step of ``x^i_-i += -alpha dt S_i C_i`` (eager; the lazy store moves by ``s - s0``);
    rows inside the estimate deadzone (:func:`drift_gain`) stand still.

    Own blocks move too and are overwritten by the plant's strategies at the next read."""
    net_C = net.C
    par_lazy = par.lazy
    store_X = store.X
    if not par_lazy:
        X = store_X
        for i in range(X.shape[0]):
            g = drift_gain(i, par, net_C)
            for c in range(X.shape[1]):
                X[i, c] += g * net_C[i, c]
