"""Consensus and disagreement: the network terms of eqs. ``dsur``, ``eta`` and ``der``, compiled.

``C_i = sum_j a_ij (xh^i - r_ij)`` (the consensus terms of eq. ``dsur``, ``r_ij = xh^j`` on a
perfect network), the per-edge terms ``||xh^i - r_ij||^2`` and the disagreement
``dis_i = (1/2) sum_j a_ij ||xh^i - r_ij||^2`` of eqs. ``eta`` / ``der``, on the typed state
:class:`~robots_nash.sim.forms.Net`. Broadcasts that update them incrementally are in
:mod:`robots_nash.sim.phases.broadcast`.
"""
from __future__ import annotations

from ...model.compiled import njit, njit_callee, njit_inline

__all__ = ["consensus_full", "disagreement", "edge_terms", "faulty_terms", "reset_network", "row_sqdist"]


@njit_inline
def row_sqdist(A, i, B, j):
    """``||A[i] - B[j]||^2`` for two (., W) arrays."""
    acc = 0.0
    for c in range(A.shape[1]):
        d = A[i, c] - B[j, c]
        acc += d * d
    return acc


@njit_callee
def consensus_full(net):
    """``C = L @ Xh`` (perfect network), O(E W)."""
    net_C = net.C
    net_Xh = net.Xh
    net_indices = net.indices
    net_indptr = net.indptr
    net_ldata = net.ldata
    N, W = net_Xh.shape
    for i in range(N):
        for c in range(W):
            net_C[i, c] = 0.0
        for p in range(net_indptr[i], net_indptr[i + 1]):
            j, a = net_indices[p], net_ldata[p]
            for c in range(W):
                net_C[i, c] += a * net_Xh[j, c]


@njit_callee
def disagreement(net):
    """``dis_i = (1/2) sum_j a_ij ||xh^i - r_ij||^2`` from the per-edge terms."""
    net_aij = net.aij
    net_dis = net.dis
    net_edge_sq = net.edge_sq
    net_ei = net.ei
    net_dis[:] = 0.0
    for e in range(net.ne[0]):
        net_dis[net_ei[e]] += net_aij[e] * net_edge_sq[e]
    for i in range(net_dis.size):
        net_dis[i] *= 0.5


@njit_callee
def faulty_terms(net):
    """``C_i = d_i xh^i - sum_j a_ij r_ij`` and the edge terms from the received values ``R``."""
    net_C = net.C
    net_R = net.R
    net_Xh = net.Xh
    net_aij = net.aij
    net_degree = net.degree
    net_edge_sq = net.edge_sq
    net_ei = net.ei
    N, W = net_Xh.shape
    for i in range(N):
        for c in range(W):
            net_C[i, c] = net_degree[i] * net_Xh[i, c]
    for e in range(net.ne[0]):
        i, a = net_ei[e], net_aij[e]
        for c in range(W):
            net_C[i, c] -= a * net_R[e, c]
        net_edge_sq[e] = row_sqdist(net_Xh, i, net_R, e)
    disagreement(net)


@njit
def reset_network(net):
    """Every agent has broadcast ``Xh`` at t = 0 and every link holds it."""
    if net.faulty:
        for e in range(net.ne[0]):
            for c in range(net.Xh.shape[1]):
                net.R[e, c] = net.Xh[net.ej[e], c]
        faulty_terms(net)
    else:
        consensus_full(net)
        edge_terms(net, net.ei, True)
        disagreement(net)


@njit_callee
def edge_terms(net, emark, every):
    """``edge_sq[e] = ||xh^i - xh^j||^2`` (perfect network) for every edge (``every``), or for
    those with ``emark[e] != 0``; once per pair: an edge whose reverse came first copies it
    (``(a - b)^2 = (b - a)^2`` exactly; a marked edge's reverse is marked too, both touch the
    same broadcaster)."""
    Xh, ei, ej, edge_sq, rev = net.Xh, net.ei, net.ej, net.edge_sq, net.rev
    for e in range(net.ne[0]):
        if every or emark[e]:
            r = rev[e]
            if 0 <= r < e:
                edge_sq[e] = edge_sq[r]
            else:
                edge_sq[e] = row_sqdist(Xh, ei[e], Xh, ej[e])
