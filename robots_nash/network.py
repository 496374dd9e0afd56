"""The network: what each agent has broadcast and what its neighbours have received.

The consensus terms of eq. ``dsur`` and the disagreement of eqs. ``eta`` / ``der`` are
functions of the broadcast values, which change only when somebody broadcasts (or, with
faults, when a message arrives). A network object owns those values and keeps both terms
up to date incrementally, so the per-step loop never recomputes them from scratch.

* :class:`PerfectNetwork` -- the paper's setting: a broadcast reaches every neighbour at
  once, so every receiver holds the sender's ``xh^j``.
* :class:`FaultyNetwork` -- each broadcast may be dropped on each link with probability
  ``loss``, delivered ``delay_steps`` later (fixed, or uniform in a range), and its values
  quantised to a grid of step ``quantum``; all seeded. Receivers use the last value that
  arrived. The broadcasts at t = 0 initialise every link and are delivered reliably.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import ParameterError
from .graphs import Graph
from .rule import StrategyRule, gather_ranges


class PerfectNetwork:
    """Lossless, instantaneous broadcasts (the paper's model).

    Attributes
    ----------
    Xhat : (N, N, n) array
        ``xh^i``, the last broadcast of every agent.
    C : (N, N, n) array
        ``sum_j a_ij (xh^i - xh^j)`` (what eq. ``dsur`` uses).
    dis : (N,) array
        ``(1/2) sum_j a_ij ||xh^i - xh^j||^2`` (what eqs. ``eta`` / ``der`` use).
    edge_i, edge_j : (E,) int arrays; edge_weight : (E,) array
        The directed edges ``(i, j)`` with ``a_ij > 0`` and their weights.
    incident_ptr, incident_edges : int arrays
        CSR-style lists of the edges touching each agent (as sender or receiver).
    edge_sq : (E,) array
        ``||xh^i - xh^j||^2`` per edge (kept up to date with ``Xhat``).
    """

    def __init__(self, rule: StrategyRule, graph: Graph):
        self.rule, self.graph = rule, graph
        self.n_agents = graph.n_agents
        e = graph.edges
        self.edge_i, self.edge_j, self.edge_weight = e[:, 0], e[:, 1], graph.A[e[:, 0], e[:, 1]]
        inc = np.concatenate([self.edge_i, self.edge_j])
        order = np.argsort(inc, kind="stable")
        self.incident_edges = np.concatenate([np.arange(e.shape[0])] * 2)[order]
        self.incident_ptr = np.searchsorted(inc[order], np.arange(self.n_agents + 1))
        self.edge_sq = np.zeros(e.shape[0])
        self._all = np.arange(self.n_agents)

    def reset(self, X: np.ndarray) -> None:
        """Everyone broadcasts ``X`` at t = 0."""
        self.Xhat = X.copy()
        self.C = self.rule.consensus(self.Xhat)
        self._refresh_edges(slice(None))

    def _refresh_edges(self, edges) -> None:
        N = self.n_agents
        Y = self.Xhat.reshape(N, -1)
        d = Y[self.edge_i[edges]] - Y[self.edge_j[edges]]
        self.edge_sq[edges] = np.einsum("ij,ij->i", d, d)
        self.dis = 0.5 * np.bincount(self.edge_i, weights=self.edge_weight * self.edge_sq, minlength=N)

    def deliver(self, step: int) -> np.ndarray | None:
        """Deliver messages due at ``step``; agents whose ``C_i`` changed (None: none)."""
        return None

    #: Below this N a full recomputation is cheaper than the incremental bookkeeping.
    incremental_min_agents = 32

    def broadcast(self, step: int, who: np.ndarray, Xw: np.ndarray) -> np.ndarray:
        """Agents ``who`` (int array) broadcast their estimate vectors ``Xw`` (len(who), N, n).

        Few broadcasters in a large network: ``C`` and the edge terms they touch are updated
        in place (O(|who| deg N n)); otherwise both are recomputed (O(E N n)).

        Returns
        -------
        numpy.ndarray
            The agents whose consensus term ``C_i`` changed (the broadcasters and their
            neighbours; every agent after a full recomputation).
        """
        N = self.n_agents
        if N < self.incremental_min_agents or who.size > N // 4:
            self.Xhat[who] = Xw
            self.C = self.rule.consensus(self.Xhat)
            self._refresh_edges(slice(None))
            return self._all
        delta = Xw - self.Xhat[who]
        self.Xhat[who] = Xw
        self.rule.update_consensus(self.C, who, delta)
        self._refresh_edges(np.unique(gather_ranges(self.incident_ptr, self.incident_edges, who)))
        return self.rule.affected_rows(who)

    def stats(self) -> dict:
        return {"model": "perfect"}


@dataclass(frozen=True)
class Faults:
    """Communication faults (all off by default).

    Parameters
    ----------
    loss : float
        Probability in [0, 1) that a broadcast is lost on a given link.
    delay_steps : int or (int, int)
        Delivery delay in steps: fixed, or uniform on the closed range, per message and link.
    quantum : float
        Broadcast values are rounded to multiples of ``quantum`` (0: no quantisation).
    seed : int
        Seed of the loss / delay draws.
    """

    loss: float = 0.0
    delay_steps: int | tuple[int, int] = 0
    quantum: float = 0.0
    seed: int = 0

    def __post_init__(self):
        if not (0.0 <= self.loss < 1.0):
            raise ParameterError("loss", "a probability in [0, 1)", self.loss)
        d = self.delay_steps
        lo, hi = (d, d) if np.isscalar(d) else tuple(d)
        if int(lo) != lo or int(hi) != hi or not (0 <= lo <= hi):
            raise ParameterError("delay_steps", "an integer >= 0 or a range (low, high) of them", d)
        if not (np.isfinite(self.quantum) and self.quantum >= 0):
            raise ParameterError("quantum", "a finite number >= 0", self.quantum)

    @property
    def active(self) -> bool:
        d = self.delay_steps
        return self.loss > 0 or self.quantum > 0 or (d != 0 and d != (0, 0))


class FaultyNetwork(PerfectNetwork):
    """Per-link received values under loss, delay and quantisation (see :class:`Faults`).

    Agent i's consensus term is ``sum_j a_ij (xh^i - r_ij)`` with ``xh^i`` what i itself last
    sent and ``r_ij`` the last value of j's that reached i; the disagreement is
    ``(1/2) sum_j a_ij ||xh^i - r_ij||^2``.

    Attributes
    ----------
    R : (E, N, n) array
        ``r_ij`` for each directed edge ``(i, j)`` of ``graph.edges``.
    log : list of tuple, optional
        With ``keep_log``: ``(send_step, edge, delivered_step or None, value)`` per message.
    """

    def __init__(self, rule: StrategyRule, graph: Graph, faults: Faults, keep_log: bool = False):
        super().__init__(rule, graph)
        self.faults = faults
        self.rng = np.random.default_rng(faults.seed)
        E = self.edge_i.size
        # M[i, e] = a_ij for e = (i, j): sum_j a_ij r_ij = M @ R
        self._M = sp.csr_array((self.edge_weight, (self.edge_i, np.arange(E))), shape=(self.n_agents, E))
        # in-edges of each sender j: the edges e = (i, j) on which j's broadcast travels
        order = np.argsort(self.edge_j, kind="stable")
        self._out_edges = order
        self._out_ptr = np.searchsorted(self.edge_j[order], np.arange(self.n_agents + 1))
        self._queue: list = []
        self._seq = 0
        self.keep_log = keep_log
        self.log: list = []
        self.sent = np.zeros(E, dtype=int)
        self.dropped = np.zeros(E, dtype=int)
        self.delivered = np.zeros(E, dtype=int)

    def reset(self, X):
        self.Xhat = self._quantise(X.copy())
        self.R = self.Xhat[self.edge_j].copy()
        self._queue.clear()
        self._update_terms()

    def _quantise(self, values: np.ndarray) -> np.ndarray:
        q = self.faults.quantum
        return values if q == 0 else np.round(values / q) * q

    def _update_terms(self) -> None:
        N = self.n_agents
        flat = self.Xhat.reshape(N, -1)
        Rf = self.R.reshape(self.R.shape[0], -1)
        self.C = (self.graph.degrees[:, None] * flat - self._M @ Rf).reshape(self.Xhat.shape)
        d = flat[self.edge_i] - Rf
        self.dis = 0.5 * (self._M @ np.einsum("ij,ij->i", d, d))

    def _arrive(self, edges: np.ndarray, values: np.ndarray, step: int) -> None:
        self.R[edges] = values
        self.delivered[edges] += 1

    def deliver(self, step):
        changed = False
        while self._queue and self._queue[0][0] <= step:
            _, _, e, value, send_step, log_i = heapq.heappop(self._queue)
            self._arrive(np.array([e]), value[None], step)
            if log_i is not None:
                self.log[log_i] = (send_step, e, step, value)
            changed = True
        if changed:
            self._update_terms()
            return self._all
        return None

    def broadcast(self, step, who, Xw):
        f = self.faults
        vals = self._quantise(Xw.copy())
        self.Xhat[who] = vals
        lo, hi = (f.delay_steps, f.delay_steps) if np.isscalar(f.delay_steps) else f.delay_steps
        for w, j in enumerate(who):
            edges = self._out_edges[self._out_ptr[j]:self._out_ptr[j + 1]]
            self.sent[edges] += 1
            lost = self.rng.random(edges.size) < f.loss
            delays = self.rng.integers(lo, hi + 1, size=edges.size)
            for e, is_lost, d in zip(edges, lost, delays):
                log_i = None
                if self.keep_log:
                    self.log.append((step, int(e), None, vals[w].copy()))
                    log_i = len(self.log) - 1
                if is_lost:
                    self.dropped[e] += 1
                    continue
                if d == 0:
                    self._arrive(np.array([e]), vals[w][None], step)
                    if log_i is not None:
                        self.log[log_i] = (step, int(e), step, vals[w].copy())
                else:
                    heapq.heappush(self._queue, (step + int(d), self._seq, int(e), vals[w].copy(), step, log_i))
                    self._seq += 1
        self._update_terms()
        return self._all

    def stats(self) -> dict:
        return {"model": "faulty", "loss": self.faults.loss, "delay_steps": self.faults.delay_steps,
                "quantum": self.faults.quantum, "seed": self.faults.seed,
                "messages_sent": int(self.sent.sum()), "messages_dropped": int(self.dropped.sum()),
                "messages_delivered": int(self.delivered.sum())}
