"""The aggregate estimator's phases (``rule.estimator = "aggregate"``), compiled.

Robot i tracks the average ``sigma(x) = (1/N) sum_j phi(x_j)`` by ``y_i = phi(x_i) + z_i``
(eq. ``agg-y``), ``z_i' = -alpha C_i`` with ``C_i = sum_j a_ij (yh_i - yh_j)`` (eq. ``agg-z``),
and steers by ``u_i = -k v_i - g_i(x_i, N y_i)`` (eq. ``agg-u``); see
:mod:`robots_nash.model.estimators`. The network arrays of :class:`~robots_nash.sim.forms.Net`
hold the broadcast variables: ``Xh`` (N, m) is ``yh``, ``C`` (N, m) the consensus terms,
``dis`` the disagreement of eqs. ``eta`` / ``der``; the state is
:class:`~robots_nash.model.estimators.AggregateForm` ``agg``. Every phase is O(N m) or O(E m).
"""
from __future__ import annotations

from ...model.compiled import njit_callee, njit_inline
from .control import kink_selection
from .io import log_events
from .network import consensus_full, disagreement, edge_terms

__all__ = ["agg_broadcast", "agg_errors", "agg_gradient", "agg_row", "agg_step"]


@njit_inline
def agg_row(i, Z, squares, x, out):
    """``y_i = phi(x_i) + z_i`` (eq. ``agg-y``) into ``out`` (m,): ``x_i + z_i[:n]`` and, with
    ``squares``, ``||x_i||^2 + z_i[n]``."""
    n = x.shape[1]
    sq = 0.0
    for a in range(n):
        out[a] = x[i, a] + Z[i, a]
        sq += x[i, a] * x[i, a]
    if squares:
        out[n] = sq + Z[i, n]


@njit_callee
def agg_errors(agg, net, work):
    """``err2_i = ||yh_i - y_i||^2`` for every robot (the trigger's error, eq. ``der``)."""
    Z, squares, Xh, x, err2, row = agg.Z, agg.squares, net.Xh, work.x, work.err2, work.row
    for i in range(err2.size):
        agg_row(i, Z, squares, x, row)
        acc = 0.0
        for c in range(Xh.shape[1]):
            d = Xh[i, c] - row[c]
            acc += d * d
        err2[i] = acc


@njit_callee
def agg_broadcast(s, nw, par, net, agg, rec, work, ctr):
    """Broadcasters ``work.who[:nw]`` set ``yh_w = y_w``; C, the edge terms and the disagreement
    follow (incrementally, ``C += L[:, w] (y_w - yh_w)``, for few broadcasters in a large network;
    a full recomputation otherwise); their errors become 0; the event log."""
    C, Xh, Z, squares, x, row, who = net.C, net.Xh, agg.Z, agg.squares, work.x, work.row, work.who
    colptr, colrows, colvals, emark = net.colptr, net.colrows, net.colvals, work.emark
    N = Xh.shape[0]
    full = N < par.incremental_min or nw > N // 4
    for q in range(nw):
        w = who[q]
        agg_row(w, Z, squares, x, row)
        for c in range(Xh.shape[1]):
            delta = row[c] - Xh[w, c]
            Xh[w, c] = row[c]
            row[c] = delta
        if not full:
            for p in range(colptr[w], colptr[w + 1]):
                r, a_rw = colrows[p], colvals[p]
                for c in range(Xh.shape[1]):
                    C[r, c] += a_rw * row[c]
        work.err2[w] = 0.0
    if full:
        consensus_full(net)
    else:
        emark[:] = 0
        for q in range(nw):
            for p in range(net.inc_ptr[who[q]], net.inc_ptr[who[q] + 1]):
                emark[net.inc_edges[p]] = 1
    edge_terms(net, emark, full)
    disagreement(net)
    log_events(s, nw, par, rec, work, ctr)


@njit_inline
def agg_gradient(game, agg, work):
    """``grad_i`` of the compiled aggregative game with ``sum_j x^i_j = N y_i[:n]`` and
    ``sum_j ||x^i_j||^2 = N y_i[n]`` (0 without ``squares``), into ``work.grad``."""
    lin, quad, ws, wq, const = game.lin, game.quad, game.ws, game.wq, game.const
    Z, squares, count = agg.Z, agg.squares, agg.count
    x, grad, row = work.x, work.grad, work.row
    N, n = x.shape
    for i in range(N):
        agg_row(i, Z, squares, x, row)
        sq = count * row[n] if squares else 0.0
        for a in range(n):
            grad[i, a] = (lin[i] * x[i, a] + quad[i] * x[i, a] * x[i, a] + ws * (count * row[a])
                          + wq * sq + const[i, a])


@njit_inline
def agg_step(par, game, net, agg, work):
    """Eq. ``agg-u`` for every robot (the kink selection as in eq. ``dsur``; overridden robots get
    ``work.ov_u``), then eq. ``agg-z`` over the step: ``z_i += -alpha dt C_i`` (``C`` held); inside
    the estimate deadzone, ``max_c C_ic^2 < epsilon^2`` (``par.deadzone2``), ``z_i`` stands still."""
    x, v, w, u, grad, ov_mask, ov_u = work.x, work.v, work.wbuf, work.u, work.grad, work.ov_mask, work.ov_u
    centers, beta, C, Z = game.centers, game.beta, net.C, agg.Z
    k, dt, explicit, gain, dz2 = par.k, par.dt, par.explicit, par.gain, par.deadzone2
    N, n = x.shape
    for i in range(N):
        for a in range(n):
            w[a] = -k * v[i, a] - grad[i, a]
        kink_selection(i, w, x, v, centers, beta, dt, explicit, grad, u)
    for i in range(N):
        if ov_mask[i]:
            for a in range(n):
                u[i, a] = ov_u[i, a]
    for i in range(N):
        g = gain
        if dz2 > 0.0:
            q = 0.0
            for c in range(Z.shape[1]):
                q = max(q, C[i, c] * C[i, c])
            if q < dz2:
                g = 0.0
        for c in range(Z.shape[1]):
            Z[i, c] += g * C[i, c]
