"""Graphs that change (:mod:`robots_nash.model.topology`): edge sets, graph arrays, handshakes, compiled.

Each update step, :func:`update_topology` takes the step's candidate edge set (radio range,
a switching schedule, failing links: :func:`candidate_edges`), logs the changes, rebuilds the
graph arrays (:func:`set_edges`) and brings the network terms to the new neighbours; the ends
of links that formed broadcast (the handshakes, :func:`merge_handshakes`).
"""
from __future__ import annotations

from ...model.compiled import njit, njit_callee, njit_inline
from ...model.topology import TOPO_FAILURE, TOPO_PROXIMITY, TOPO_SWITCHING, proximity_pairs
from .broadcast import fault_uniform
from .estimates import lazy_rebase
from .network import consensus_full, disagreement, edge_terms, row_sqdist

__all__ = ["candidate_edges", "count_changes", "log_changes", "merge_handshakes", "rebase_stale", "set_edges",
           "update_topology"]


@njit_inline
def _active_graph(s, until):
    """The graph of a switching schedule active at step ``s``: cycle phase ``s mod until[-1]``, graph
    k while the phase is below the cumulative dwell ``until[k]``."""
    phase = s % until[until.size - 1]
    k = 0
    while until[k] <= phase:
        k += 1
    return k


@njit_callee
def candidate_edges(s, topo, net, plant):
    """This step's edge set into ``topo.qi/qj/qw`` (sorted pairs ``i < j``); its size, -1 when the
    capacity is short, -2 when it is certainly unchanged (nothing to compare)."""
    if topo.kind == TOPO_PROXIMITY:
        return proximity_pairs(plant.P, topo.r2, topo.drop2, net.indptr, net.indices, topo)
    if topo.kind == TOPO_SWITCHING:
        k = _active_graph(s, topo.sw_until)
        if k == topo.cur[0]:
            return -2
        a, b = topo.sw_ptr[k], topo.sw_ptr[k + 1]
        if b - a > topo.qi.size:
            return -1
        for p in range(a, b):
            topo.qi[p - a], topo.qj[p - a], topo.qw[p - a] = topo.sw_i[p], topo.sw_j[p], topo.sw_w[p]
        return b - a
    # failing links: each base pair's two-state chain, drawn from (seed, s, pair)
    m, flips = 0, 0
    fl_up, fl_new, qi, qj, qw, bi, bj, bw = topo.fl_up, topo.fl_new, topo.qi, topo.qj, topo.qw, topo.sw_i, topo.sw_j, \
        topo.sw_w
    seed, p_down, p_up = topo.seed, topo.p_down, topo.p_up
    for p in range(topo.sw_ptr[1]):
        u = fault_uniform(seed, s, p, 0)
        up = fl_up[p]
        new = (u >= p_down) if up else (u < p_up)
        fl_new[p] = new
        flips += new != up
        if new:
            qi[m], qj[m], qw[m] = bi[p], bj[p], bw[p]
            m += 1
    return m if flips else -2


@njit_inline
def _before(i, j, k, m):
    """``(i, j) < (k, m)`` lexicographically."""
    return i < k or (i == k and j < m)


@njit_callee
def count_changes(topo, m):
    """How many pairs differ between the current edge set and the candidate one (size ``m``)."""
    pi, pj, pw, qi, qj, qw = topo.pi, topo.pj, topo.pw, topo.qi, topo.qj, topo.qw  # once: see game_gradient
    a, b, n_old, changes = 0, 0, topo.npairs[0], 0
    while a < n_old or b < m:
        if b >= m or (a < n_old and _before(pi[a], pj[a], qi[b], qj[b])):
            changes += 1
            a += 1
        elif a >= n_old or pi[a] != qi[b] or pj[a] != qj[b]:
            changes += 1
            b += 1
        else:
            changes += pw[a] != qw[b]
            a += 1
            b += 1
    return changes


@njit_callee
def log_changes(s, topo, m):
    """Append the differences to the log (weight 0: the link went down) and mark both ends of
    every link that formed for a handshake broadcast."""
    a, b, n_old, g = 0, 0, topo.npairs[0], topo.lg_n[0]
    while a < n_old or b < m:
        if b >= m or (a < n_old and _before(topo.pi[a], topo.pj[a], topo.qi[b], topo.qj[b])):
            topo.lg_s[g], topo.lg_i[g], topo.lg_j[g], topo.lg_w[g] = s, topo.pi[a], topo.pj[a], 0.0
            g += 1
            a += 1
        elif a >= n_old or topo.pi[a] != topo.qi[b] or topo.pj[a] != topo.qj[b]:
            topo.lg_s[g], topo.lg_i[g], topo.lg_j[g], topo.lg_w[g] = s, topo.qi[b], topo.qj[b], topo.qw[b]
            topo.hs[topo.qi[b]] = 1
            topo.hs[topo.qj[b]] = 1
            topo.hs_pending[0] = 1
            g += 1
            b += 1
        else:
            if topo.pw[a] != topo.qw[b]:
                topo.lg_s[g], topo.lg_i[g], topo.lg_j[g], topo.lg_w[g] = s, topo.qi[b], topo.qj[b], topo.qw[b]
                g += 1
            a += 1
            b += 1
    topo.lg_n[0] = g


@njit
def set_edges(topo, net):
    """Rebuild the network's graph arrays (L's CSR and CSC, directed edges, incidences, degrees)
    from the undirected pairs ``topo.pi/pj/pw``, in the layout of the fixed-graph builder:
    directed edges ``(i, j)`` row-major, L's columns sorted with the diagonal in place."""
    N, P = net.degree.size, topo.npairs[0]
    low, up = topo.cell, topo.order  # scratch (N,): counts, then fill positions
    for r in range(N):
        low[r] = 0
        up[r] = 0
        net.degree[r] = 0.0
    for p in range(P):
        low[topo.pj[p]] += 1
        up[topo.pi[p]] += 1
    net.indptr[0] = 0
    for r in range(N):
        net.indptr[r + 1] = net.indptr[r] + low[r] + up[r] + 1
    for r in range(N):
        d = net.indptr[r] + low[r]
        net.indices[d] = r
        low[r], up[r] = net.indptr[r], d + 1
    for p in range(P):
        a, b, w = topo.pi[p], topo.pj[p], topo.pw[p]
        net.indices[low[b]], net.ldata[low[b]] = a, -w
        low[b] += 1
        net.indices[up[a]], net.ldata[up[a]] = b, -w
        up[a] += 1
    e = 0
    for r in range(N):  # low[r] now points at the diagonal of row r
        for q in range(net.indptr[r], net.indptr[r + 1]):
            c = net.indices[q]
            if c != r:
                net.ei[e], net.ej[e], net.aij[e] = r, c, -net.ldata[q]
                net.degree[r] += -net.ldata[q]
                e += 1
        net.ldata[low[r]] = net.degree[r]
    net.ne[0] = e
    for r in range(N):  # reverse edges: row c's lower neighbours come in ascending r
        low[r] = net.indptr[r] - r
    for q in range(e):
        i, j = net.ei[q], net.ej[q]
        if j > i:
            net.rev[q] = low[j]
            net.rev[low[j]] = q
            low[j] += 1
    for q in range(net.indptr[N]):
        net.colrows[q], net.colvals[q] = net.indices[q], net.ldata[q]
    for r in range(N + 1):
        net.colptr[r] = net.indptr[r]
        net.inc_ptr[r] = 2 * (net.indptr[r] - r)
        net.out_ptr[r] = net.indptr[r] - r
    for r in range(N):
        low[r], up[r] = net.inc_ptr[r], net.out_ptr[r]
    for q in range(e):
        net.inc_edges[low[net.ei[q]]] = q
        low[net.ei[q]] += 1
    for q in range(e):
        net.inc_edges[low[net.ej[q]]] = q
        low[net.ej[q]] += 1
        net.out_edges[up[net.ej[q]]] = q
        up[net.ej[q]] += 1


@njit_callee
def update_topology(s, par, topo, net, plant, scheme, work):
    """Apply this step's edge set: 0 unchanged, 1 changed, -1 capacity short (nothing changed).

    On a change: log it, rebuild the graph arrays (:func:`set_edges`), set eq. ``der``'s
    ``m_i^2 = beta_1 + beta_2 + 2 d_i(s)``, bring the consensus terms, the edge terms and the
    disagreement to the current neighbours, and mark the lazy rows whose drift changed (re-anchored by
    :func:`rebase_stale` after this step's broadcasts: the estimates' values at s do not depend on it). Few
    changes in a large network (N >= ``par.incremental_min``; not for a switching schedule, whose
    weights may change) update the touched terms only; otherwise everything is recomputed.
    """
    m = candidate_edges(s, topo, net, plant)
    if m == -1:
        return -1
    if m == -2:
        topo.counts[2] += 1
        return 0
    changes = count_changes(topo, m)
    if changes and (topo.lg_n[0] + changes > topo.lg_s.size or 2 * m > net.ei.size):
        return -1
    topo.counts[2] += 1
    if changes == 0:
        _commit_chain(topo)
        return 0
    g0 = topo.lg_n[0]
    log_changes(s, topo, m)
    _commit_chain(topo)
    few = net.degree.size >= par.incremental_min and topo.kind != TOPO_SWITCHING
    if few:  # O(changes W + E): the touched consensus terms, the old edge terms kept
        _consensus_deltas(topo, net, work.mark, g0)
    for p in range(m):
        topo.pi[p], topo.pj[p], topo.pw[p] = topo.qi[p], topo.qj[p], topo.qw[p]
    topo.npairs[0] = m
    if topo.kind == TOPO_SWITCHING:
        topo.cur[0] = _active_graph(s, topo.sw_until)
    topo.counts[0] += 1
    set_edges(topo, net)
    if scheme.trigger or scheme.dynamic:  # eq. der's / eq. eta's weights follow the degrees
        for i in range(net.degree.size):
            scheme.m2[i] = topo.m2_base + 2.0 * net.degree[i]
    if few:
        _carry_edge_terms(topo, net)
    else:
        consensus_full(net)
        edge_terms(net, work.emark, True)
        work.mark[:] = 1
    disagreement(net)
    if par.lazy:  # re-anchored after this step's broadcasts (rebase_stale): the values at s do not move
        for i in range(work.mark.size):
            topo.stale[i] = work.mark[i]
        topo.stale_pending[0] = 1
    return 1


@njit_callee
def rebase_stale(s, par, store, net, game, topo, work, nw):
    """Re-anchor the lazy rows a change of the graph left with an old drift, except those this
    step's ``nw`` broadcasts re-anchored already (``work.mark``)."""
    for i in range(topo.stale.size):
        if topo.stale[i] and not (nw > 0 and work.mark[i]):
            lazy_rebase(i, s, par, store, net, game)
        topo.stale[i] = 0
    topo.stale_pending[0] = 0


@njit_callee
def _consensus_deltas(topo, net, mark, g0):
    """Before the graph arrays change: ``C_a += dw (xh^a - xh^b)``, ``C_b -= dw (xh^a - xh^b)`` for
    every logged change ``(a, b)`` from ``g0`` on (``dw`` = new weight - old), marking a and b;
    and keep the old directed edges with their edge terms in ``topo.oi/oj/osq``."""
    Xh, C = net.Xh, net.C
    mark[:] = 0
    for g in range(g0, topo.lg_n[0]):
        a, b = topo.lg_i[g], topo.lg_j[g]
        old = 0.0
        for q in range(net.indptr[a], net.indptr[a + 1]):
            if net.indices[q] == b:
                old = -net.ldata[q]
        dw = topo.lg_w[g] - old
        for c in range(Xh.shape[1]):
            d = dw * (Xh[a, c] - Xh[b, c])
            C[a, c] += d
            C[b, c] -= d
        mark[a] = 1
        mark[b] = 1
    for e in range(net.ne[0]):
        topo.oi[e], topo.oj[e], topo.osq[e] = net.ei[e], net.ej[e], net.edge_sq[e]
    topo.oi[net.ne[0]] = -1  # sentinel


@njit_callee
def _carry_edge_terms(topo, net):
    """After the graph arrays changed: each edge term kept from before where its edge was there
    (both lists are sorted row-major), computed for the edges that formed."""
    q = 0
    for e in range(net.ne[0]):
        i, j = net.ei[e], net.ej[e]
        while topo.oi[q] >= 0 and _before(topo.oi[q], topo.oj[q], i, j):
            q += 1
        if topo.oi[q] == i and topo.oj[q] == j:
            net.edge_sq[e] = topo.osq[q]
        else:
            net.edge_sq[e] = row_sqdist(net.Xh, i, net.Xh, j)


@njit_inline
def _commit_chain(topo):
    if topo.kind == TOPO_FAILURE:
        for p in range(topo.fl_up.size):
            topo.fl_up[p] = topo.fl_new[p]


@njit_callee
def merge_handshakes(topo, work, nw):
    """This step's broadcasters: the decided ones ``work.who[:nw]`` and the ends of links that formed,
    ascending; returns how many (the handshakes not decided anyway are counted)."""
    hs = topo.hs
    for q in range(nw):
        hs[work.who[q]] += 2
    k = 0
    for i in range(hs.size):
        if hs[i]:
            work.who[k] = i
            k += 1
            topo.counts[1] += hs[i] == 1
            hs[i] = 0
    topo.hs_pending[0] = 0
    return k
