"""Broadcasts: perfect (incremental consensus) and faulty (loss, delay, quantisation), compiled.

A broadcaster sets ``xh^w = x^w`` (:func:`broadcast_perfect`), or sends quantised copies that are
lost or delayed per link (:func:`send_faulty`, :func:`deliver`); the draws are counter-based,
so they depend on nothing but the seed and the message (:func:`fault_uniform`).
"""
from __future__ import annotations

import numpy as np

from ...model.compiled import njit_callee, njit_inline
from .estimates import materialise_row, rebase_marked
from .network import consensus_full, disagreement, edge_terms, faulty_terms

__all__ = ["arrivals", "broadcast_perfect", "deliver", "fault_uniform", "mix64", "quantise", "send_faulty"]

_K1, _K2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO53 = 1.0 / 9007199254740992.0


@njit_callee
def broadcast_perfect(s, nw, par, net, store, work):
    """Broadcasters ``work.who[:nw]`` set ``xh^w = x^w``; update C, the edge terms, the disagreement.

    Few broadcasters in a large network: ``C += L[:, w] (x^w - xh^w)`` and the touched edge
    terms only (O(nw deg W)); otherwise a full recomputation (O(E W)). Marks in ``work.mark``
    the agents whose ``C_i`` changed.
    """
    net_C = net.C
    net_Xh = net.Xh
    net_colptr = net.colptr
    net_colrows = net.colrows
    net_colvals = net.colvals
    net_inc_edges = net.inc_edges
    net_inc_ptr = net.inc_ptr
    par_incremental_min = par.incremental_min
    work_emark = work.emark
    work_mark = work.mark
    work_row = work.row
    work_who = work.who
    work_x = work.x
    N = net_Xh.shape[0]
    row, mark, who = work_row, work_mark, work_who
    full = N < par_incremental_min or nw > N // 4
    mark[:] = 0
    for q in range(nw):
        w = who[q]
        materialise_row(w, s, par, store, work_x, row)
        if full:
            net_Xh[w, :] = row
            continue
        for c in range(row.size):
            delta = row[c] - net_Xh[w, c]
            net_Xh[w, c] = row[c]
            row[c] = delta
        for p in range(net_colptr[w], net_colptr[w + 1]):
            r, a_rw = net_colrows[p], net_colvals[p]
            mark[r] = 1
            for c in range(row.size):
                net_C[r, c] += a_rw * row[c]
    if full:
        consensus_full(net)
        mark[:] = 1
    else:
        work_emark[:] = 0
        for q in range(nw):
            for p in range(net_inc_ptr[who[q]], net_inc_ptr[who[q] + 1]):
                work_emark[net_inc_edges[p]] = 1
    edge_terms(net, work_emark, full)
    disagreement(net)


@njit_inline
def mix64(z):
    """The splitmix64 finaliser: a bijective hash of a uint64."""
    z = (z ^ (z >> _S30)) * _K1
    z = (z ^ (z >> _S27)) * _K2
    return z ^ (z >> _S31)


@njit_inline
def fault_uniform(seed, step, edge, stream):
    """A uniform number in [0, 1) for message (``step``, ``edge``): stream 0 decides its loss,
    stream 1 its delay. Counter-based (``mix64(mix64(mix64(seed) + step) + 2 edge + stream)``,
    top 53 bits), so draws depend on nothing but the seed and the message."""
    h = mix64(mix64(mix64(seed) + np.uint64(step)) + np.uint64(2 * edge + stream))
    return float(h >> _S11) * _TWO53


@njit_inline
def quantise(value, quantum):
    """``value`` rounded to the nearest multiple of ``quantum`` (ties to even; 0: unchanged)."""
    return value if quantum == 0.0 else np.rint(value / quantum) * quantum


@njit_inline
def _arrive(net, e, src, k):
    for c in range(net.R.shape[1]):
        net.R[e, c] = src[k, c]
    net.delivered[e] += 1


@njit_callee
def send_faulty(s, nw, par, net, store, work):
    """Broadcasters ``work.who[:nw]`` send their quantised estimate vectors on every out-link:
    each copy is lost with probability ``loss`` or delivered after a delay uniform on
    ``lo..hi`` steps (0: at once). Then C and the disagreement are recomputed."""
    slots = net.q_head.size
    for q in range(nw):
        w = work.who[q]
        materialise_row(w, s, par, store, work.x, work.row)
        for c in range(work.row.size):
            net.Xh[w, c] = quantise(work.row[c], net.quantum)
        for p in range(net.out_ptr[w], net.out_ptr[w + 1]):
            e = net.out_edges[p]
            net.sent[e] += 1
            if fault_uniform(net.seed, s, e, 0) < net.loss:
                net.dropped[e] += 1
                continue
            d = net.lo + int(fault_uniform(net.seed, s, e, 1) * (net.hi - net.lo + 1))
            if d == 0:
                _arrive(net, e, net.Xh, w)
                continue
            net.q_nfree[0] -= 1
            k = net.q_free[net.q_nfree[0]]
            net.q_edge[k], net.q_next[k] = e, -1
            for c in range(work.row.size):
                net.q_val[k, c] = net.Xh[w, c]
            slot = (s + d) % slots
            if net.q_tail[slot] < 0:
                net.q_head[slot] = k
            else:
                net.q_next[net.q_tail[slot]] = k
            net.q_tail[slot] = k
    faulty_terms(net)
    work.mark[:] = 1


@njit_callee
def deliver(s, net):
    """Messages due at step ``s`` arrive, in the order they were sent; True if any did."""
    slot = s % net.q_head.size
    k = net.q_head[slot]
    if k < 0:
        return False
    while k >= 0:
        _arrive(net, net.q_edge[k], net.q_val, k)
        net.q_free[net.q_nfree[0]] = k
        net.q_nfree[0] += 1
        k = net.q_next[k]
    net.q_head[slot] = net.q_tail[slot] = -1
    faulty_terms(net)
    return True


@njit_callee
def arrivals(s, par, store, net, game, work):
    """The messages due at step ``s`` arrive (:func:`deliver`); then every lazy row is re-anchored
    (its consensus term changed)."""
    if deliver(s, net):
        work.mark[:] = 1
        rebase_marked(s, par, store, net, game, work.mark)
