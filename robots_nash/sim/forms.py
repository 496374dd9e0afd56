"""The typed state of the one loop: small NamedTuples of arrays, built once per run.

Each NamedTuple groups what one part of the loop owns (:mod:`robots_nash.sim.phases` reads
them, :mod:`robots_nash.sim.loop` drives them). Arrays are float64 unless said, C-contiguous;
N agents, n = dim, W = N n (an estimate vector), E directed edges. Integer fields are int64.
Games, schemes and plants contribute their own forms (:class:`~robots_nash.model.games.GameForm`,
:class:`~robots_nash.model.communication.SchemeForm`, :class:`~robots_nash.sim.plant.PlantForm`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .record import STEP_TOLERANCES

__all__ = ["Counter", "Net", "Params", "Records", "Store", "Work"]


class Params(NamedTuple):
    """Numbers fixed for a run.

    Attributes
    ----------
    k, alpha : float
        Rule gains (1/s), eq. ``dsur``.
    dt : float
        Step (s).
    gain : float
        ``-alpha dt``: the estimates' step along ``S_i C_i``.
    deadzone2 : float
        ``epsilon^2`` of the estimate deadzone: row i's estimates stand still while
        ``max_c (S_i C_i)_c^2 < epsilon^2`` (0: the paper's eq. ``dsur``, always moving).
    bound : float
        A state with ``|value| > bound`` (or non-finite) counts as diverged.
    n_steps, record_every, est_every : int
        Steps of the run; positions kept every ``record_every``, estimates every ``est_every``.
    explicit : bool
        Kink selection: min-norm subgradient (True) or implicit Moreau-Jean (False).
    lazy : bool
        Estimate store: anchors + drifts (True) or materialised (False).
    incremental_min : int
        From this N on, few broadcasters update the consensus terms incrementally.
    every_step : bool
        Every agent broadcasts at every step (continuous): the event log stays empty.
    """

    k: float
    alpha: float
    dt: float
    gain: float
    bound: float
    n_steps: int
    record_every: int
    est_every: int
    explicit: bool
    lazy: bool
    incremental_min: int
    every_step: bool
    deadzone2: float = 0.0


class Net(NamedTuple):
    """The graph, what every agent has broadcast, and what its neighbours received.

    Attributes
    ----------
    indptr, indices, ldata : CSR of the Laplacian L (N, N)
    colptr, colrows, colvals : CSC of L: the rows a broadcast of agent j touches
    ei, ej, aij : (E,) directed edges ``(i, j)`` with ``a_ij > 0`` (i receives from j), weights
    rev : (E,) int64
        The reverse edge ``(j, i)`` of each edge, or -1 (``||xh^i - xh^j||^2`` is computed once per pair)
    ne : (1,) int64
        The number E of edges in use: a graph that changes keeps arrays of a larger capacity
        (:func:`robots_nash.sim.phases.set_edges`); loops over edges stop at ``ne[0]``
    inc_ptr, inc_edges : the edges incident to each agent (as ``i`` or ``j``), CSR-style
    out_ptr, out_edges : the edges ``(i, j)`` carrying agent j's broadcast, CSR-style by j
    degree : (N,) weighted degrees ``d_i = sum_j a_ij``
    Xh : (N, W) ``xh^i``, the last broadcast of every agent
    C : (N, W) ``C_i = sum_j a_ij (xh^i - r_ij)``, the consensus terms of eq. ``dsur``
    edge_sq : (E,) ``||xh^i - r_ij||^2``
    dis : (N,) ``(1/2) sum_j a_ij ||xh^i - r_ij||^2``, eqs. ``eta`` / ``der``
    faulty : bool
        False: the paper's perfect network, ``r_ij = xh^j``; True: per-link values ``R``.
    loss, quantum : float; lo, hi : int; seed : uint64
        Faults: loss probability per link and message, delay range in steps, quantum.
    R : (E, W) or (1, 1): ``r_ij``, the last value of j's that reached i
    q_edge, q_next : (Q,) int64; q_val : (Q, W); q_head, q_tail : (hi + 1,) int64;
    q_free : (Q,) int64; q_nfree : (1,) int64
        Messages in flight: one FIFO list per delivery step modulo ``hi + 1``, and a free list.
    sent, dropped, delivered : (E,) int64 message counters per link
    """

    indptr: np.ndarray
    indices: np.ndarray
    ldata: np.ndarray
    colptr: np.ndarray
    colrows: np.ndarray
    colvals: np.ndarray
    ei: np.ndarray
    ej: np.ndarray
    aij: np.ndarray
    rev: np.ndarray
    ne: np.ndarray
    inc_ptr: np.ndarray
    inc_edges: np.ndarray
    out_ptr: np.ndarray
    out_edges: np.ndarray
    degree: np.ndarray
    Xh: np.ndarray
    C: np.ndarray
    edge_sq: np.ndarray
    dis: np.ndarray
    faulty: bool
    loss: float
    quantum: float
    lo: int
    hi: int
    seed: np.uint64
    R: np.ndarray
    q_edge: np.ndarray
    q_next: np.ndarray
    q_val: np.ndarray
    q_head: np.ndarray
    q_tail: np.ndarray
    q_free: np.ndarray
    q_nfree: np.ndarray
    sent: np.ndarray
    dropped: np.ndarray
    delivered: np.ndarray


class Store(NamedTuple):
    """The estimates ``x^i_j`` (:mod:`robots_nash.sim.phases.estimates`).

    Attributes
    ----------
    X : (N, W) materialised estimates (eager store), own blocks are the strategies
    B, D : (N, W) anchors and drifts (lazy store): ``x^i_-i(s) = B_i + (s - s0_i) D_i``
    s0 : (N,) int64 anchor steps
    SB, SD : (N, n) row sums of B and D; GB, GD : (N, n) ``M_i B_i``, ``M_i D_i`` (linear games)
    mom : (N, 5) per-row moments ``(sum B^2, sum B D, sum D^2, sum E^2, sum E D)``,
        ``E = xh^i - B_i`` off the own block
    Arrays of the store not in use are (1, 1).
    """

    X: np.ndarray
    B: np.ndarray
    D: np.ndarray
    s0: np.ndarray
    SB: np.ndarray
    SD: np.ndarray
    GB: np.ndarray
    GD: np.ndarray
    mom: np.ndarray


class Records(NamedTuple):
    """Preallocated record buffers, filled by the loop.

    Attributes
    ----------
    times : (R,) s; pos, vel : (R, N, n) strategy units
    est_t : (F,) s; est_buf : (F, N, W) estimate snapshots
    ev_s, ev_a : (cap,) int64 event steps and agents (grown when full)
    last_x, last_v : (N, n) the last finite state
    ne : (N, n) the NE the error ``max_i ||x_i - x_i*||`` is measured against at every step
        (whatever ``record_every``; the counters ``Counter.CONV``), or (0, n): none
    """

    times: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    est_t: np.ndarray
    est_buf: np.ndarray
    ev_s: np.ndarray
    ev_a: np.ndarray
    last_x: np.ndarray
    last_v: np.ndarray
    ne: np.ndarray


class Work(NamedTuple):
    """Per-step values the loop shares with the outside (hooks, views, overrides).

    Attributes
    ----------
    x, v : (N, n) strategies and velocities read from the plant this step
    grad : (N, n) smooth gradients ``grad_{x_i} f_i(x^i)`` (a Python game's hook writes them)
    u : (N, n) the control of this step after overrides (what the plant receives)
    err2 : (N,) ``||xh^i - x^i||^2`` (trigger errors)
    who : (N,) int64 this step's broadcasters (first ``Counter.NWHO`` entries)
    counts : (N,) int64 broadcasts per agent after t = 0
    ov_mask : (N,) bool agents whose control is overridden; ov_u : (N, n) their control
    wbuf : (n,); row : (W,); mark : (N,) int64; emark : (E,) int64: scratch
    """

    x: np.ndarray
    v: np.ndarray
    grad: np.ndarray
    u: np.ndarray
    err2: np.ndarray
    who: np.ndarray
    counts: np.ndarray
    ov_mask: np.ndarray
    ov_u: np.ndarray
    wbuf: np.ndarray
    row: np.ndarray
    mark: np.ndarray
    emark: np.ndarray


class Counter:
    """Layout of the int64 counter array the loop reads and writes.

    ``CONV``: the last step checked; ``CONV + 1 + k``: the last step at which the error was not below
    tolerance k of :data:`robots_nash.sim.record.STEP_TOLERANCES` (-1: none; ``Records.ne``).
    """

    STEP, REC, EST, EVENTS, PHASE, NWHO, PAUSE, CONV = range(8)
    SIZE = CONV + 1 + len(STEP_TOLERANCES)
