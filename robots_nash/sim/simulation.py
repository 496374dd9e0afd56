"""A steppable simulation: the one thing the CLI, the viewer, the environment and the tests drive.

:class:`Simulation` owns the typed state of a run (:mod:`robots_nash.sim.forms`), advances it
with the one compiled loop (:func:`robots_nash.sim.loop.advance`), answers the loop's hook
requests for Python objects (a game, scheme or plant of your own), and offers read-only views
of the state, control overrides, pushes and the :class:`~robots_nash.sim.record.RunRecord` so far.
:func:`simulate` is a thin call of it.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import DivergenceError, ParameterError, check_array, check_int, check_nonnegative, check_positive
from ..model.communication import SCHEME_PYTHON, Scheme
from ..model.games import GAME_AGGREGATIVE, GAME_PYTHON, Game, own_entries
from ..model.graphs import Graph
from ..model.network import Faults
from ..model.rule import StrategyRule
from ..model.safety import STAT_FIELDS, SafetyFilter, SafetyForm, safety_off
from ..model.topology import Topology, TopologyForm, fixed_topology, grow
from ..options import with_fields
from . import loop as L
from . import phases as ph
from .forms import Counter, Net, Params, Records, Store, Work
from .plant import PLANT_PYTHON, IdealPlant, Plant, PlantForm, check_state_shape, hook_form, strategies
from .record import STEP_TOLERANCES, EventLog, RunRecord, SafetyLog, TopologyLog
from .status import GROW, HOOKS, Status

__all__ = ["LAZY_MIN_AGENTS", "MAX_CHUNK_STEPS", "MEMORY_LIMIT_BYTES", "RECORD_LIMIT_BYTES", "RunOptions",
           "Simulation", "eager_limit_agents", "estimate_schedule", "finish", "initial_estimates", "memory_advice",
           "run_footprint", "simulate"]

#: From this many agents on, aggregative games use the O(N n)-per-step lazy estimate store.
LAZY_MIN_AGENTS = 32
#: The compiled loop returns to Python at least this often (Ctrl-C, progress).
MAX_CHUNK_STEPS = 2000
#: The most memory the record buffers of one run may take (positions, velocities, snapshots).
RECORD_LIMIT_BYTES = 8 * 2**30
#: Default memory a run may allocate (estimate arrays, network, records, event log); see run_footprint.
MEMORY_LIMIT_BYTES = 8 * 2**30
#: Below this N a full recomputation of the consensus terms is cheaper than incremental updates.
INCREMENTAL_MIN_AGENTS = 32


@dataclass(frozen=True)
class RunOptions:
    """How a run starts and what it keeps (every field optional).

    Attributes
    ----------
    x0, v0 : (N, n) arrays
        Initial strategies (default ``game.default_x0()``) and velocities (default 0, as the
        proof of Theorem 2 assumes).
    estimates0 : "zeros" | "true" | (N, N, n) array
        Initial estimates, see :func:`initial_estimates`.
    nash_equilibrium : (N, n) array
        Errors are measured against it.
    record_every : int
        Record positions / velocities every this many steps (and at the end).
    estimate_frames : int
        Approximate number of estimate snapshots kept (memory: frames * N^2 n floats); None keeps
        none (the record's final estimates are materialised when it is made).
    estimate_budget_bytes : int
        Upper bound on the memory of those snapshots (fewer frames for large N).
    divergence_bound : float
        A state with ``|value|`` above it counts as diverged. Default
        ``1e6 * max(1, |x0|, |x*|, |c|)``.
    kink : {"implicit", "explicit"}
        Subgradient selection at kinks in the sampled loop (:func:`robots_nash.sim.phases.kink_selection`).
    faults : Faults
        Communication faults (loss, delay, quantisation), see :class:`robots_nash.model.network.Faults`.
    estimates : {"lazy", "eager"}
        Estimate store; default lazy for aggregative games with at least ``LAZY_MIN_AGENTS``
        agents, eager otherwise. Both give the same trajectory up to rounding.
    safety : SafetyFilter
        The barrier-certificate safety filter between eq. ``dsur`` and the plant
        (:class:`robots_nash.model.safety.SafetyFilter`, strategy units); default none. It filters
        every robot's control, overridden ones included.
    memory_limit_bytes : int
        The run is refused before anything is allocated when :func:`run_footprint` exceeds it
        (the error names the option that makes it fit, or the largest N that would).
    estimate_deadzone : float
        ``epsilon >= 0`` (strategy units; not in the paper, default 0 = eq. ``dsur``): agent i's
        estimates of the others stand still while every entry of ``S_i C_i`` is below epsilon in
        magnitude, i.e. while what it
        and its neighbours last broadcast agree that closely. Broadcasts then stop once the team
        settles, and the strategies end near, not at, the NE (README, "Estimate deadzone").
    """

    x0: np.ndarray | None = None
    v0: np.ndarray | None = None
    estimates0: object = "zeros"
    nash_equilibrium: np.ndarray | None = None
    record_every: int = 1
    estimate_frames: int | None = 200
    estimate_budget_bytes: int = 64 * 2**20
    divergence_bound: float | None = None
    kink: str = "implicit"
    faults: Faults | None = None
    estimates: str | None = None
    safety: SafetyFilter | None = None
    memory_limit_bytes: int = MEMORY_LIMIT_BYTES
    estimate_deadzone: float = 0.0

    @classmethod
    def of(cls, options: RunOptions | None, extra: dict) -> RunOptions:
        """``options`` with the fields in ``extra`` replaced (unknown names: ParameterError)."""
        return with_fields(cls, options, extra, "run")


def estimate_schedule(n_steps: int, N: int, n: int, estimate_frames: int | None,
                      estimate_budget_bytes: int) -> tuple[int, int]:
    """``(est_every, buffer frames)`` of the estimate snapshots of a run.

    ``estimate_frames = None`` (or 0, as scenario files write it): no snapshots at all (the
    record's final estimates are then materialised when it is made); otherwise ``frames = max(2,
    min(estimate_frames, budget // (8 N^2 n)))`` snapshots are aimed at, one every
    ``est_every = max(1, n_steps // frames)`` steps.
    """
    if not estimate_frames:
        return n_steps + 1, 0
    frames = int(max(2, min(estimate_frames, estimate_budget_bytes // max(1, 8 * N * N * n))))
    est_every = max(1, n_steps // frames)
    return est_every, n_steps // est_every + 2


def run_footprint(N: int, n: int, n_steps: int, *, n_edges: int, lazy: bool, record_every: int = 1,
                  estimate_frames: int | None = 200, estimate_budget_bytes: int = 64 * 2**20, faulty: bool = False,
                  delay_hi: int = 0, events: int = 0) -> dict[str, int]:
    """Bytes a run allocates, by item (what :class:`Simulation` checks before allocating).

    Parameters
    ----------
    N, n, n_steps : int
        Agents, strategy dimension, steps.
    n_edges : int
        Directed edges E (2 per undirected edge).
    lazy : bool
        Lazy estimate store (aggregative games): anchors and drifts, two (N, N n) arrays;
        eager: one materialised (N, N n) array.
    record_every, estimate_frames, estimate_budget_bytes : int
        As in :class:`RunOptions`.
    faulty, delay_hi : bool, int
        Per-link received values (E, N n) and the message pool of a ``[faults]`` run.
    events : int
        Broadcasts the event log is sized for (16 bytes each).

    Returns
    -------
    dict
        ``estimates`` (the store, the initial estimates, the last broadcasts ``xh`` and the
        consensus terms ``C``: 4 (eager) or 4 + 1 (lazy) arrays of 8 N^2 n bytes while the run
        is set up), ``snapshots`` (estimate snapshots; twice, since the record copies them),
        ``records`` (times, positions, velocities; twice, ditto), ``network`` (edge arrays,
        and for faults the per-link values and messages in flight), ``event_log``, ``total``.
    """
    W = N * n
    row = 8 * N * W
    est_every, n_est = estimate_schedule(n_steps, N, n, estimate_frames, estimate_budget_bytes)
    n_rec = n_steps // max(1, min(record_every, n_steps + 1)) + 2
    out = {"estimates": row * (4 if lazy else 3),
           "snapshots": 2 * 8 * n_est * (1 + N * W) + (row if n_est == 0 else 0),
           "records": 2 * 8 * n_rec * (1 + 2 * W),
           "network": 8 * n_edges * 12 + (8 * n_edges * W * (2 + min(max(delay_hi, 1), 8)) if faulty else 0),
           "event_log": 16 * max(events, 4 * N, 1024)}
    out["total"] = sum(out.values())
    return out


def memory_advice(fp: dict[str, int], limit: int, N: int, n: int, n_steps: int, lazy: bool,
                  aggregative: bool) -> tuple[str, str, object]:
    """``(field, expected, got)`` for a run whose :func:`run_footprint` ``fp`` exceeds ``limit`` bytes:
    the option that makes it fit (``estimate_frames``, ``record_every``) or, when the estimate
    arrays alone do not fit, the number of agents at which they stop fitting."""
    gib = limit / 2**30
    head = f"a run that fits in {gib:.3g} GiB (it would need {fp['total'] / 2**30:.3g} GiB"
    rest = fp["total"] - fp["snapshots"] - fp["records"]
    W = N * n
    min_snap, per_frame = 8 * N * W, 16 * (1 + N * W)  # estimate_frames = 0: the final estimates only
    min_rec, per_rec = 16 * 3 * (1 + 2 * W), 16 * (1 + 2 * W)  # record_every = n_steps: 3 records
    if rest + min_snap + min_rec <= limit:
        snaps = fp["snapshots"] / 2**30
        if rest + fp["snapshots"] + min_rec <= limit:
            every = -(-n_steps // max(1, (limit - rest - fp["snapshots"]) // per_rec - 2))
            return "record_every", f"{head}, {fp['records'] / 2**30:.3g} GiB of it recorded positions and " \
                f"velocities; record_every >= {every} makes it fit)", "too many records"
        if rest + min_snap + fp["records"] <= limit:
            frames = (limit - rest - fp["records"]) // per_frame - 2
            fit = (f"estimate_frames <= {frames}" if frames >= 2 else
                   "estimate_frames = 0 (None in the Python API: no snapshots)")
            return "estimate_frames", f"{head}, {snaps:.3g} GiB of it estimate snapshots; {fit} makes it fit)", \
                "too many snapshots"
        every = -(-n_steps // max(1, (limit - rest - min_snap) // per_rec - 2))
        return "estimate_frames", (f"{head}, {snaps:.3g} GiB of it estimate snapshots and "
                                   f"{fp['records'] / 2**30:.3g} GiB records; estimate_frames = 0 (None in the "
                                   f"Python API) with record_every >= {every} makes it fit)"), \
            "too many snapshots and records"
    arrays = 4 if lazy else 3
    n_max = int(math.isqrt(max(0, limit) // (arrays * 8 * max(1, n))))
    store = "lazy" if lazy else "eager"
    why = ("" if aggregative or lazy else
           "; the game is not aggregative, so its estimates must be materialised (the eager store)")
    return "n_agents", (f"{head}; the {store} estimate store and the network keep {arrays} arrays of N^2 n = "
                        f"{N * W} floats, {fp['estimates'] / 2**30:.3g} GiB, which exceed the budget above N = "
                        f"{n_max}{why})"), N


def eager_limit_agents(n: int, budget_bytes: int) -> int:
    """The largest N whose eager estimate arrays (3 of 8 N^2 n bytes) fit in ``budget_bytes``."""
    return int(math.isqrt(max(0, budget_bytes) // (3 * 8 * max(1, n))))


def initial_estimates(mode, x0: np.ndarray) -> np.ndarray:
    """Initial estimate array (N, N, n).

    ``"zeros"``: agents know nothing of the others (``x^i_j(0) = 0``, j != i);
    ``"true"``: every agent knows ``x(0)``; or an explicit (N, N, n) array.
    Own entries are always ``x_i(0)``.
    """
    N, n = x0.shape
    if isinstance(mode, str):
        if mode == "zeros":
            X = np.zeros((N, N, n))
        elif mode == "true":
            X = np.broadcast_to(x0, (N, N, n)).copy()
        else:
            raise ParameterError("estimates0", "'zeros', 'true' or an (N, N, n) array", mode)
    else:
        X = np.array(mode, dtype=float)
        if X.shape != (N, N, n):
            raise ParameterError("estimates0", f"shape ({N}, {N}, {n})", f"shape {X.shape}")
    own_entries(X)[...] = x0
    return X


class NetworkView:
    """Read-only views of the network for a Python scheme: ``Xhat``, ``C`` (N, N, n), ``dis`` (N,)."""

    def __init__(self, net: Net, N: int, n: int):
        self.Xhat = _readonly(net.Xh.reshape(N, N, n))
        self.C = _readonly(net.C.reshape(N, N, n))
        self.dis = _readonly(net.dis)


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


def _ints(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def _floats(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _pad(a: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros(max(size, a.size, 1), dtype=a.dtype)
    out[:a.size] = a
    return out


def build_net(rule: StrategyRule, graph: Graph, X0: np.ndarray, faults: Faults | None,
              edge_capacity: int = 0) -> Net:
    """The network state at t = 0 (everyone has broadcast ``X0`` (N, N, n)).

    ``edge_capacity`` (directed edges) leaves room for a graph that changes
    (:func:`robots_nash.sim.phases.set_edges`); the arrays of the graph are padded to it.
    """
    N = graph.n_agents
    W = X0[0].size
    e = graph.edges
    ei, ej = _ints(e[:, 0]), _ints(e[:, 1])
    E = ei.size
    inc = np.concatenate([ei, ej])
    order = np.argsort(inc, kind="stable")
    out = np.argsort(ej, kind="stable")
    Lr = graph.laplacian_sparse.tocsr()
    faulty = faults is not None and faults.active
    lo, hi = (0, 0) if not faulty else _delay_range(faults.delay_steps)
    Q = E * min(max(hi, 1), 8) + E if faulty else 1  # grown when full (messages in flight)
    quantum = float(faults.quantum) if faulty else 0.0
    Xh = X0.reshape(N, W).copy()
    if quantum:
        Xh = np.rint(Xh / quantum) * quantum
    cap = max(E, int(edge_capacity))
    net = Net(indptr=_ints(Lr.indptr), indices=_pad(_ints(Lr.indices), cap + N), ldata=_pad(_floats(Lr.data), cap + N),
              colptr=_ints(rule.col_ptr), colrows=_pad(_ints(rule.col_rows), cap + N),
              colvals=_pad(_floats(rule.col_vals), cap + N), ei=_pad(ei, cap), ej=_pad(ej, cap),
              aij=_pad(_floats(graph.edge_weights), cap), rev=_pad(_reverse_edges(ei, ej, N), cap),
              ne=np.array([E], dtype=np.int64),
              inc_ptr=_ints(np.searchsorted(inc[order], np.arange(N + 1))),
              inc_edges=_pad(_ints(np.concatenate([np.arange(E)] * 2)[order]), 2 * cap),
              out_ptr=_ints(np.searchsorted(ej[out], np.arange(N + 1))), out_edges=_pad(_ints(out), cap),
              degree=_floats(graph.degrees), Xh=Xh, C=np.zeros((N, W)), edge_sq=np.zeros(max(cap, 1)),
              dis=np.zeros(N),
              faulty=faulty, loss=float(faults.loss) if faulty else 0.0, quantum=quantum, lo=int(lo), hi=int(hi),
              seed=np.uint64(faults.seed if faulty else 0), R=np.zeros((E, W) if faulty else (1, 1)),
              q_edge=np.zeros(Q, dtype=np.int64), q_next=np.zeros(Q, dtype=np.int64), q_val=np.zeros((Q, W)),
              q_head=np.full(hi + 1, -1, dtype=np.int64), q_tail=np.full(hi + 1, -1, dtype=np.int64),
              q_free=np.arange(Q, dtype=np.int64), q_nfree=np.array([Q], dtype=np.int64),
              sent=np.zeros(E, dtype=np.int64), dropped=np.zeros(E, dtype=np.int64),
              delivered=np.zeros(E, dtype=np.int64))
    ph.reset_network(net)
    return net


def _reverse_edges(ei: np.ndarray, ej: np.ndarray, N: int) -> np.ndarray:
    """Index of edge ``(j, i)`` for each edge ``(i, j)`` (row-major sorted), -1 where there is none."""
    key = ei * N + ej
    pos = np.searchsorted(key, ej * N + ei)
    pos = np.minimum(pos, max(key.size - 1, 0))
    found = key.size > 0 and key[pos] == ej * N + ei
    return np.where(found, pos, -1).astype(np.int64) if key.size else np.zeros(0, dtype=np.int64)


def grow_edges(net: Net, cap: int) -> Net:
    """``net`` with room for ``cap`` directed edges (a changing graph; the contents are kept)."""
    N = net.degree.size
    return net._replace(indices=_pad(net.indices, cap + N), ldata=_pad(net.ldata, cap + N),
                        colrows=_pad(net.colrows, cap + N), colvals=_pad(net.colvals, cap + N),
                        ei=_pad(net.ei, cap), ej=_pad(net.ej, cap), aij=_pad(net.aij, cap), rev=_pad(net.rev, cap),
                        inc_edges=_pad(net.inc_edges, 2 * cap), out_edges=_pad(net.out_edges, cap),
                        edge_sq=_pad(net.edge_sq, cap))


def grow_queue(net: Net) -> Net:
    """``net`` with twice the message pool (the messages in flight keep their slots)."""
    Q = net.q_edge.size
    extra = np.arange(Q, 2 * Q, dtype=np.int64)
    free = np.concatenate([net.q_free[:net.q_nfree[0]], extra, np.zeros(Q - net.q_nfree[0], dtype=np.int64)])
    return net._replace(q_edge=np.concatenate([net.q_edge, np.zeros(Q, dtype=np.int64)]),
                        q_next=np.concatenate([net.q_next, np.zeros(Q, dtype=np.int64)]),
                        q_val=np.concatenate([net.q_val, np.zeros_like(net.q_val)]), q_free=free,
                        q_nfree=np.array([net.q_nfree[0] + Q], dtype=np.int64))


def _delay_range(d) -> tuple[int, int]:
    return (int(d), int(d)) if np.isscalar(d) else (int(d[0]), int(d[1]))


def _store(X0: np.ndarray, lazy: bool, n: int) -> Store:
    """The estimate store at t = 0; it takes ``X0`` (N, N, n) over (no copy: pass a fresh array)."""
    N = X0.shape[0]
    W = N * n
    one = np.zeros((1, 1))
    if not lazy:
        return Store(X=X0.reshape(N, W), B=one, D=one, s0=np.zeros(N, dtype=np.int64), SB=one, SD=one,
                     GB=one, GD=one, mom=np.zeros((1, 5)))
    z = lambda: np.zeros((N, n))  # noqa: E731
    return Store(X=one, B=X0.reshape(N, W), D=np.zeros((N, W)), s0=np.zeros(N, dtype=np.int64), SB=z(),
                 SD=z(), GB=z(), GD=z(), mom=np.zeros((N, 5)))


class Simulation:
    """Eq. ``dsur`` under a communication scheme on a plant, advanced step by step.

    Parameters
    ----------
    game, graph : Game, Graph
        The game and the communication graph (validated objects).
    k, alpha : float
        Rule gains, both > 0 (1/s).
    scheme : Scheme
        Communication scheme (:mod:`robots_nash.model.communication`).
    duration_s, dt_s : float
        Horizon and step (s); ``duration_s / dt_s`` is rounded to whole steps.
    plant : Plant, optional
        Defaults to :class:`~robots_nash.sim.plant.IdealPlant`.
    options : RunOptions, optional
        Initial state, recording, faults, kink selection, estimate store.
    **option_fields
        Any :class:`RunOptions` field, overriding ``options`` (``x0=...``, ``record_every=10``).

    Notes
    -----
    ``step(n)`` advances ``n`` steps compiled, with no Python per step unless an object has
    no compiled form; chunked stepping gives exactly the trajectory and event log of one
    long call. The views (``time_s``, ``positions``, ``estimates``...) describe the state at
    the current step boundary before its communication instant (after it, while paused by
    :meth:`step_to_control`).
    """

    def __init__(self, game: Game, graph: Graph, *, k: float, alpha: float, scheme: Scheme, duration_s: float,
                 dt_s: float, plant: Plant | None = None, options: RunOptions | None = None, **option_fields):
        _check_types(game, graph, scheme)
        opt = RunOptions.of(options, option_fields)
        self.game, self.scheme, self.options = game, scheme, opt
        #: The graph that changes during the run (None: ``graph`` is fixed).
        self.topology = graph if isinstance(graph, Topology) else None
        N, n = self.n_agents, self.dim = game.n_agents, game.dim
        self.duration_s = check_positive("duration_s", duration_s)
        self.dt_s = dt_s = check_positive("dt_s", dt_s)
        self.n_steps = int(round(self.duration_s / dt_s))
        if self.n_steps < 1:
            raise ParameterError("duration_s", f">= dt_s = {dt_s:g}", duration_s)
        self.plant = plant if plant is not None else IdealPlant(N, n)
        self.x0 = check_state_shape("x0", game.default_x0() if opt.x0 is None else opt.x0, N, n).copy()
        self.v0 = check_state_shape("v0", np.zeros((N, n)) if opt.v0 is None else opt.v0, N, n).copy()
        #: The graph at t = 0 (a changing graph's first edge set).
        self.graph = graph if self.topology is None else self._start_graph()
        self.rule = StrategyRule(game, self.graph, k, alpha, kink=opt.kink, dt_s=dt_s)
        ne = opt.nash_equilibrium
        self.nash_equilibrium = None if ne is None else check_state_shape("nash_equilibrium", ne, N, n).copy()
        self._game_form = game.compiled_form()
        self.store_kind = self._choose_store(opt.estimates)
        self._par = self._params(opt)
        self._alloc_records(opt)
        if opt.safety is not None and not isinstance(opt.safety, SafetyFilter):
            raise ParameterError("safety", "a robots_nash.model.safety.SafetyFilter or None", opt.safety)
        self.reset()

    # ---- set-up ---------------------------------------------------------------------------------
    def _start_graph(self) -> Graph:
        """A changing graph's edge set at t = 0, from the plant's positions after its reset (m)."""
        t, N = self.topology, self.n_agents
        if getattr(t, "n_agents", N) != N:
            raise ParameterError("graph", f"a topology on {N} agents (the game's N)", f"{t.n_agents} agents")
        if t.name == "proximity" and self.dim != 2:
            raise ParameterError("graph.kind", "a planar game (dim 2: positions in the plane) for a proximity graph",
                                 f"a game of dimension {self.dim}")
        if self.options.faults is not None and self.options.faults.active:
            raise ParameterError("faults", f"no faults with a graph that changes ({t.name}): only the perfect "
                                 "network is modelled there", self.options.faults)
        self.plant.reset(self.x0, self.v0)
        P = np.asarray(self._plant_form_of(self.plant).P, dtype=float)
        return t.initial_graph(P.copy())

    def _choose_store(self, estimates: str | None) -> str:
        if estimates is None:
            estimates = ("lazy" if self.n_agents >= LAZY_MIN_AGENTS and self._game_form.kind == GAME_AGGREGATIVE
                         else "eager")
        if estimates not in ("lazy", "eager"):
            raise ParameterError("estimates", "'lazy', 'eager' or None (automatic)", estimates)
        if estimates == "lazy" and self._game_form.kind == GAME_PYTHON:
            estimates = "eager"  # a Python gradient reads the materialised (N, N, n) estimates
        return estimates

    def _params(self, opt: RunOptions) -> Params:
        re = check_int("record_every", opt.record_every, 1)
        if opt.estimate_frames is not None:
            check_int("estimate_frames", opt.estimate_frames, 1)
        check_int("estimate_budget_bytes", opt.estimate_budget_bytes, 1)
        bound = opt.divergence_bound
        if bound is None:
            ne = self.nash_equilibrium
            scale = max(1.0, float(np.abs(self.x0).max()), float(np.abs(self.game.centers).max()),
                        0.0 if ne is None else float(np.abs(ne).max()))
            bound = 1e6 * scale
        self.divergence_bound = float(bound)
        est_every, _ = estimate_schedule(self.n_steps, self.n_agents, self.dim, opt.estimate_frames,
                                         opt.estimate_budget_bytes)
        return Params(k=self.rule.k, alpha=self.rule.alpha, dt=self.dt_s, gain=-self.rule.alpha * self.dt_s,
                      bound=self.divergence_bound, n_steps=self.n_steps, record_every=int(min(re, self.n_steps + 1)),
                      est_every=est_every, explicit=opt.kink == "explicit",
                      lazy=self.store_kind == "lazy", incremental_min=INCREMENTAL_MIN_AGENTS,
                      every_step=bool(self.scheme.every_step),
                      deadzone2=check_nonnegative("estimate_deadzone", opt.estimate_deadzone) ** 2)

    def _alloc_records(self, opt: RunOptions) -> None:
        N, n, par = self.n_agents, self.dim, self._par
        n_rec = self.n_steps // par.record_every + 2
        _, n_est = estimate_schedule(self.n_steps, N, n, opt.estimate_frames, opt.estimate_budget_bytes)
        need = 8 * (n_rec * (1 + 2 * N * n) + n_est * (1 + N * N * n))
        if need > RECORD_LIMIT_BYTES:  # refuse before allocating, naming what makes it fit
            per = 8 * (1 + 2 * N * n)
            fit = -(-self.n_steps * per // max(1, RECORD_LIMIT_BYTES - 8 * n_est * (1 + N * N * n))) + 1
            raise ParameterError("record_every", f"a run whose records fit in {RECORD_LIMIT_BYTES / 2**30:.0f} GiB "
                                 f"(it would need {need / 2**30:.3g} GiB for {self.n_steps} steps; record_every >= "
                                 f"{fit} makes it fit)", opt.record_every)
        self.footprint = run_footprint(N, n, self.n_steps, n_edges=int(self.graph.edges.shape[0]), lazy=par.lazy,
                                       record_every=par.record_every, estimate_frames=opt.estimate_frames,
                                       estimate_budget_bytes=opt.estimate_budget_bytes,
                                       faulty=opt.faults is not None and opt.faults.active,
                                       delay_hi=_delay_range(opt.faults.delay_steps)[1] if opt.faults else 0)
        check_int("memory_limit_bytes", opt.memory_limit_bytes, 1)
        if self.footprint["total"] > opt.memory_limit_bytes:
            raise ParameterError(*memory_advice(self.footprint, opt.memory_limit_bytes, N, n, self.n_steps,
                                                par.lazy, self._game_form.kind == GAME_AGGREGATIVE))
        cap = 1 if par.every_step else max(4 * N, 1024)
        self._rec = Records(times=np.empty(n_rec), pos=np.empty((n_rec, N, n)), vel=np.empty((n_rec, N, n)),
                            est_t=np.empty(n_est), est_buf=np.empty((n_est, N, N * n)),
                            ev_s=np.zeros(cap, dtype=np.int64), ev_a=np.zeros(cap, dtype=np.int64),
                            last_x=np.zeros((N, n)), last_v=np.zeros((N, n)), ne=self._tracked_ne())

    def _tracked_ne(self) -> np.ndarray:
        """The NE the loop measures the error against at every step ((0, n): none, not finite, or more
        than 128 dimensions, where numpy's summation order is not reproduced: ``time_to`` then reads the
        record)."""
        ne = self.nash_equilibrium
        if ne is None or not np.isfinite(ne).all() or self.dim > 128:
            return np.zeros((0, self.dim))
        return np.ascontiguousarray(ne, dtype=float).copy()

    def reset(self, x0: np.ndarray | None = None, v0: np.ndarray | None = None) -> None:
        """Back to t = 0: from ``x0``, ``v0`` (default: the run's own), initial estimates, everyone
        broadcasting; records cleared. Control overrides are kept."""
        N, n = self.n_agents, self.dim
        if x0 is not None:
            self.x0 = check_state_shape("x0", check_array("x0", x0), N, n).copy()
            initial_estimates(self.options.estimates0, self.x0)  # refuse a bad x0 before changing anything
        if v0 is not None:
            self.v0 = check_state_shape("v0", check_array("v0", v0), N, n).copy()
        if self.topology is not None and x0 is not None:
            self.graph = self._start_graph()
            self.rule = StrategyRule(self.game, self.graph, self.rule.k, self.rule.alpha, kink=self.options.kink,
                                     dt_s=self.dt_s)
        self.plant.reset(self.x0, self.v0)
        self.scheme.reset(self.graph, self.rule.k, self.rule.alpha, self.dt_s, N)
        self._scheme_form = self.scheme.compiled_form()
        self._plant_form = self._plant_form_of(self.plant)
        self._topo = self._topology_form()
        X0 = initial_estimates(self.options.estimates0, self.x0)  # fresh: the store takes it over
        self._net = build_net(self.rule, self.graph, X0, self.options.faults,
                              edge_capacity=2 * self._topo.pi.size if self.topology is not None else 0)
        self._store = _store(X0, self._par.lazy, n)
        old = getattr(self, "_work", None)
        self._work = Work(x=self.x0.copy(), v=self.v0.copy(), grad=np.zeros((N, n)), u=np.zeros((N, n)),
                          err2=np.zeros(N), who=np.zeros(N, dtype=np.int64), counts=np.zeros(N, dtype=np.int64),
                          ov_mask=np.zeros(N, dtype=np.bool_) if old is None else old.ov_mask,
                          ov_u=np.zeros((N, n)) if old is None else old.ov_u, wbuf=np.zeros(n),
                          row=np.zeros(N * n), mark=np.ones(N, dtype=np.int64),
                          emark=np.zeros(max(1, self._net.ei.size), dtype=np.int64))
        self._pairs0 = self._topo.pi[:self._topo.npairs[0]].copy(), self._topo.pj[:self._topo.npairs[0]].copy(), \
            self._topo.pw[:self._topo.npairs[0]].copy()
        ph.rebase_marked(0, self._par, self._store, self._net, self._game_form, self._work.mark)
        self._ctr = np.zeros(Counter.SIZE, dtype=np.int64)
        self._ctr[Counter.CONV:] = -1  # no step checked yet, none above a tolerance
        self._safety = self._safety_form()
        self.status = Status.RUNNING
        self._netview = NetworkView(self._net, N, n)

    def _topology_form(self) -> TopologyForm:
        if self.topology is None:
            return fixed_topology(self.graph)
        sch = self.scheme
        m2_base = getattr(sch, "beta1", 0.0) + getattr(sch, "beta2", 0.0)
        return self.topology.compiled_form(self.graph, self.dt_s, m2_base)

    def _safety_form(self) -> SafetyForm:
        f = self.options.safety
        if f is None:
            return safety_off(self.dim)
        return f.compiled_form(self.n_agents, self.dim, self._rec.times.size)

    def _plant_form_of(self, plant: Plant) -> PlantForm:
        make = getattr(plant, "compiled_form", None)
        form = make(self.dt_s) if callable(make) else None
        if form is not None:
            return form
        P, V = np.array(plant.positions(), dtype=float), np.array(plant.velocities(), dtype=float)
        return hook_form(P, V)

    # ---- stepping -----------------------------------------------------------------------------
    @property
    def step_index(self) -> int:
        """The current step ``s`` (``time_s = s dt_s``)."""
        return int(self._ctr[Counter.STEP])

    @property
    def finished(self) -> bool:
        """True once the last step was recorded or the run diverged."""
        return self.status in (L.FINISHED, L.DIVERGED)

    @property
    def diverged(self) -> bool:
        return self.status == L.DIVERGED

    def step(self, n_steps: int = 1) -> int:
        """Advance ``n_steps`` steps (reaching the horizon also records its last boundary).

        Returns the loop status (``robots_nash.sim.loop.RUNNING``, ``FINISHED`` or ``DIVERGED``).
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ParameterError("n_steps", "an integer >= 0", n_steps)
        target = self.step_index + int(n_steps)
        if target >= self.n_steps:
            target = self.n_steps + 1  # process the final boundary too
        while not self.finished and self.step_index < target:
            self._advance(min(target, self.step_index + MAX_CHUNK_STEPS))
        return self.status

    @property
    def at_control(self) -> bool:
        """True while paused by :meth:`step_to_control`: the current step's communication
        instant has happened and eq. ``dsur`` has not yet computed its control."""
        return self.status == L.RUNNING and int(self._ctr[Counter.PHASE]) == L.PH_GRADIENT

    def step_to_control(self, n_steps: int = 0) -> int:
        """Advance ``n_steps`` steps, then through the next step's communication instant, and
        pause just before eq. ``dsur`` computes that step's control.

        The views then show what every agent knows when it chooses ``u`` (after this
        instant's broadcasts), and :meth:`set_control_override` acts on this very step: an
        outside policy observes, sets the control, and calls ``step_to_control(1)`` (what
        :mod:`robots_nash.env` does). Interleaved with :meth:`step`, the trajectory and
        event log are exactly those of an uninterrupted run. At the horizon the last
        boundary is recorded and the run finishes (there is no control to choose).

        Returns the loop status, as :meth:`step`.
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ParameterError("n_steps", "an integer >= 0", n_steps)
        target = self.step_index + int(n_steps)
        if self.finished or target >= self.n_steps:
            return self.step(n_steps)
        if self.at_control and n_steps == 0:
            return self.status
        self._ctr[Counter.PAUSE] = target + 1
        while True:
            self._advance(min(target + 1, self.step_index + MAX_CHUNK_STEPS))
            if self.finished or self.at_control:
                break
        self._ctr[Counter.PAUSE] = 0
        return self.status

    def run(self, progress: Callable[[int, int], None] | None = None) -> int:
        """Advance to the end (``progress(step, n_steps)`` about 100 times when given)."""
        every = max(1, self.n_steps // 100) if progress is not None else MAX_CHUNK_STEPS
        while not self.finished:
            self.step(min(every, MAX_CHUNK_STEPS))
            if progress is not None and not self.finished:
                progress(self.step_index, self.n_steps)
        if progress is not None:
            progress(self.n_steps, self.n_steps)
        return self.status

    def _advance(self, s_end: int) -> None:
        start = self.step_index
        while True:
            status = Status.of(L.advance(s_end, self._par, self._game_form, self._scheme_form, self._net, self._topo,
                                         self._store, self._plant_form, self._rec, self._work, self._safety,
                                         self._ctr))
            if status in GROW:
                self._grow(status)
            elif status in HOOKS:
                self._hook(status)
            elif status == Status.AT_CONTROL:
                status = Status.RUNNING  # paused inside the step (see at_control)
                break
            else:  # RUNNING, FINISHED, DIVERGED (Status.of refused any other number)
                break
        self.status = status
        advanced = getattr(self.plant, "advanced", None)
        if self._plant_form.kind != PLANT_PYTHON and callable(advanced):
            advanced(self.step_index - start, self.dt_s)

    def _grow(self, status: Status) -> None:
        """Make room for what the loop ran out of (``status`` in :data:`~robots_nash.sim.status.GROW`)."""
        if status == Status.EVENTS_FULL:
            self._grow_events()
        elif status == Status.GRAPH_FULL:
            self._grow_graph()
        elif status == Status.QUEUE_FULL:
            self._net = grow_queue(self._net)
            self._netview = NetworkView(self._net, self.n_agents, self.dim)
        else:
            raise RuntimeError(f"no buffer grows for {status!r}")

    def _grow_graph(self) -> None:
        self._topo = grow(self._topo)
        cap = 2 * self._topo.pi.size
        self._net = grow_edges(self._net, cap)
        self._work = self._work._replace(emark=np.zeros(cap, dtype=np.int64))
        self._netview = NetworkView(self._net, self.n_agents, self.dim)

    def _grow_events(self) -> None:
        r = self._rec
        self._rec = r._replace(ev_s=np.concatenate([r.ev_s, np.zeros_like(r.ev_s)]),
                               ev_a=np.concatenate([r.ev_a, np.zeros_like(r.ev_a)]))

    def _hook(self, status: int) -> None:
        """The one place where Python objects plug into the loop."""
        w, s = self._work, self.step_index
        if status == L.NEED_DECISION:
            mask = self.scheme.decide(s, w.err2.copy(), self._netview)
            who = np.zeros(0, dtype=np.int64) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
            w.who[:who.size] = who
            self._ctr[Counter.NWHO] = who.size
        elif status == L.NEED_GRADIENT:
            N, n = self.n_agents, self.dim
            w.grad[:] = self.game.smooth_gradient(_readonly(self._store.X.reshape(N, N, n)))
        elif status == L.NEED_SCHEME_ADVANCE:
            nw = int(self._ctr[Counter.NWHO])
            if nw:
                self.scheme.broadcasted(w.who[:nw].copy(), w.err2.copy(), self._netview)
            self.scheme.advance(self._netview)
        elif status == L.NEED_PLANT_STEP:
            p, f = self.plant, self._plant_form
            p.apply(w.u)
            p.step(self.dt_s)
            f.P[:] = p.positions()
            f.V[:] = p.velocities()
        else:
            raise RuntimeError(f"no Python hook answers {status!r}")

    # ---- outside influence ---------------------------------------------------------------------
    def set_control_override(self, agents, u) -> None:
        """From the next step on, agents ``agents`` (int or sequence) receive ``u`` (len, n) (or
        (n,) for all of them) instead of eq. ``dsur``'s control, until :meth:`clear_control_override`.

        The rest of the loop (estimates, broadcasts, eq. ``eta``) runs as usual.
        """
        idx = self._agents("agents", agents)
        u = check_array("u", u)
        try:
            u = np.broadcast_to(u, (idx.size, self.dim))
        except ValueError:
            raise ParameterError("u", f"finite real numbers of shape ({self.dim},) or ({idx.size}, {self.dim}) "
                                 f"(one row per agent given)", f"an array of shape {u.shape}") from None
        self._work.ov_u[idx] = u
        self._work.ov_mask[idx] = True

    def set_controls(self, u) -> None:
        """Every agent receives ``u`` (N, n) from the next control on (the fast form of
        :meth:`set_control_override` for all agents, what an environment step calls)."""
        w = self._work
        w.ov_u[...] = check_array("u", u, w.ov_u.shape)
        w.ov_mask[...] = True

    def clear_control_override(self, agents=None) -> None:
        """Give ``agents`` (default: all) eq. ``dsur``'s control again."""
        idx = np.arange(self.n_agents) if agents is None else self._agents("agents", agents)
        self._work.ov_mask[idx] = False

    def push(self, agent: int, displacement) -> None:
        """Displace robot ``agent`` by ``displacement`` (n,) strategy units, now; the rule sees the
        new position at the next step and steers the robot back."""
        (i,) = self._agents("agent", [agent])
        d = check_array("displacement", displacement)
        if d.size != self.dim:  # (n,), or any shape holding n numbers (a (1, n) row)
            raise ParameterError("displacement", f"{self.dim} finite real numbers", f"an array of shape {d.shape}")
        d = d.reshape(-1)
        push = getattr(self.plant, "push", None)
        if not callable(push):
            raise ParameterError("plant", "a plant with a push(agent, displacement) method",
                                 type(self.plant).__name__)
        push(int(i), d)
        f = self._plant_form
        if f.kind == PLANT_PYTHON:  # the loop's copy of the state follows the plant
            f.P[:] = self.plant.positions()
            f.V[:] = self.plant.velocities()

    def set_scheme(self, scheme: Scheme) -> None:
        """Communicate by ``scheme`` from the current step on, keeping the state of the run.

        Positions, velocities, estimates, last broadcasts, the step and the broadcast counts carry
        on; ``scheme`` is reset for this run's graph, gains and step, so a dynamic trigger starts
        with ``eta = eta0`` and decides at the current step's communication instant. A periodic
        scheme broadcasts at the steps that are multiples of its period, as in a run that used it
        from the start.

        The event log of :meth:`record` keeps individual broadcasts only for the stretches of the
        run under schemes that do not broadcast at every step, and its ``every_step`` describes
        the scheme in use when it is made; :attr:`broadcasts` counts every broadcast of the run.
        """
        _check_types(self.game, self.graph, scheme)
        if self.topology is not None:
            raise ParameterError("scheme", "no change of scheme during a run on a graph that changes", scheme)
        scheme.reset(self.graph, self.rule.k, self.rule.alpha, self.dt_s, self.n_agents)
        self.scheme = scheme
        self._scheme_form = scheme.compiled_form()
        self._par = self._par._replace(every_step=bool(scheme.every_step))

    def _agents(self, name: str, agents) -> np.ndarray:
        idx = np.atleast_1d(np.asarray(agents))
        if idx.dtype.kind not in "iu" or idx.ndim != 1 or np.any((idx < 0) | (idx >= self.n_agents)):
            raise ParameterError(name, f"agent indices in 0..{self.n_agents - 1}", agents)
        return idx.astype(np.int64)

    # ---- views ------------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.step_index * self.dt_s

    @property
    def positions(self) -> np.ndarray:
        """Strategies ``x`` (N, n) at the current step (read from the plant)."""
        return strategies(self._plant_form)[0]

    @property
    def velocities(self) -> np.ndarray:
        return strategies(self._plant_form)[1]

    @property
    def estimates(self) -> np.ndarray:
        """Every agent's estimate vector ``x^i`` (N, N, n), own entries the strategies."""
        N, n = self.n_agents, self.dim
        x = self.positions
        if self._par.lazy:
            X = np.empty((N, N * n))
            ph.materialise_rows(self.step_index, self._par, self._store, x, X)
        else:  # the eager store holds the rows themselves (materialise_row copies them)
            X = self._store.X.copy()
        X = X.reshape(N, N, n)
        own_entries(X)[...] = x
        return X

    @property
    def eta(self) -> np.ndarray:
        """``eta_i`` (N,) of the dynamic trigger (eq. ``eta``); zeros for other schemes."""
        return self._scheme_form.eta.copy()

    @property
    def last_broadcasts(self) -> np.ndarray:
        """``xh^i`` (N, N, n): what each agent last broadcast."""
        return self._net.Xh.reshape(self.n_agents, self.n_agents, self.dim).copy()

    @property
    def received(self) -> np.ndarray:
        """``r_ij`` per directed edge ``graph.edges[e] = (i, j)``: (E, N, n), the last value of j's
        that reached i (``xh^j`` on a perfect network)."""
        net, N, n = self._net, self.n_agents, self.dim
        src = net.R if net.faulty else net.Xh[net.ej]
        return np.array(src).reshape(-1, N, n)

    @property
    def consensus(self) -> np.ndarray:
        """``C_i = sum_j a_ij (xh^i - r_ij)`` (N, N, n): each agent's consensus term of eq.
        ``dsur`` (the loop's own numbers), a function of its own broadcast and what it received."""
        return self._net.C.reshape(self.n_agents, self.n_agents, self.dim).copy()

    @property
    def broadcasts(self) -> np.ndarray:
        """Broadcasts per agent after t = 0, int (N,)."""
        return self._work.counts.copy()

    @property
    def error(self) -> float:
        """``max_i ||x_i - x_i*||`` now (nan without a Nash equilibrium)."""
        if self.nash_equilibrium is None:
            return float("nan")
        return float(np.max(np.linalg.norm(self.positions - self.nash_equilibrium, axis=-1)))

    @property
    def control(self) -> np.ndarray:
        """The control ``u`` (N, n) of the last step (after overrides)."""
        return self._work.u.copy()

    @property
    def nominal_control(self) -> np.ndarray:
        """The rule's control ``u`` (N, n) of the last step before the safety filter (after
        overrides); equals :attr:`control` without a filter."""
        return self._safety.u_nom.copy() if self._safety.on else self._work.u.copy()

    @property
    def safety_stats(self) -> dict | None:
        """The safety filter's counters so far (see :class:`~robots_nash.sim.record.SafetyLog`),
        or None without a filter."""
        f = self._safety
        if not f.on:
            return None
        out = {name: float(f.stats[k]) for k, name in enumerate(STAT_FIELDS)}
        for name in ("interventions", "steps_with_interventions", "infeasible_steps", "infeasible_robot_steps",
                     "steps"):
            out[name] = int(out[name])
        return out

    @property
    def hooks(self) -> dict[str, str]:
        """The objects the loop calls in Python (no compiled form), and why."""
        out = {}
        if self._game_form.kind == GAME_PYTHON:
            out["game"] = f"{type(self.game).__name__}.smooth_gradient (no compiled form)"
        if self._scheme_form.kind == SCHEME_PYTHON:
            out["scheme"] = f"{type(self.scheme).__name__}.decide (no compiled form)"
        if self._plant_form.kind == PLANT_PYTHON:
            out["plant"] = getattr(self.plant, "hook_reason", "") or f"{type(self.plant).__name__} (no compiled form)"
        return out

    def network_stats(self) -> dict:
        net = self._net
        if not net.faulty:
            return {"model": "perfect"}
        f = self.options.faults
        return {"model": "faulty", "loss": f.loss, "delay_steps": f.delay_steps, "quantum": f.quantum,
                "seed": f.seed, "messages_sent": int(net.sent.sum()), "messages_dropped": int(net.dropped.sum()),
                "messages_delivered": int(net.delivered.sum())}

    # ---- the record ----------------------------------------------------------------------------
    def record(self, copy: bool = True) -> RunRecord:
        """The :class:`~robots_nash.sim.record.RunRecord` of everything so far.

        ``copy=False`` gives views of the simulation's record buffers instead of copies (no
        second copy of the positions, velocities and estimate snapshots in memory; what
        :func:`finish` does): valid until the simulation is stepped again or reset.
        """
        ctr, rec, par = self._ctr, self._rec, self._par
        s, r, e_r = int(ctr[Counter.STEP]), int(ctr[Counter.REC]), int(ctr[Counter.EST])
        take = (lambda a: a.copy()) if copy else (lambda a: a)  # noqa: E731
        if self.diverged and r and rec.times[r - 1] < (s - 1) * self.dt_s:  # keep the last finite state
            if not copy and r < len(rec.times):  # the buffers have a spare row: no copy of the rest
                rec.times[r], rec.pos[r], rec.vel[r] = (s - 1) * self.dt_s, rec.last_x, rec.last_v
                times, pos, vel = rec.times[:r + 1], rec.pos[:r + 1], rec.vel[:r + 1]
            else:
                times = np.append(rec.times[:r], (s - 1) * self.dt_s)
                pos = np.concatenate([rec.pos[:r], rec.last_x[None]])
                vel = np.concatenate([rec.vel[:r], rec.last_v[None]])
        else:
            times, pos, vel = take(rec.times[:r]), take(rec.pos[:r]), take(rec.vel[:r])
        ne = self.nash_equilibrium
        errors = _errors(pos, ne) if ne is not None else np.full(len(times), np.nan)
        n_ev = int(ctr[Counter.EVENTS])
        every = bool(par.every_step)
        if self.status == L.FINISHED or (self.diverged and not every) or self.at_control:
            evaluated = s  # communication instants 1..s were evaluated
        else:
            evaluated = max(s - 1, 0)
        events = EventLog(n_agents=self.n_agents, agents=rec.ev_a[:n_ev].copy(),
                          times_s=rec.ev_s[:n_ev] * self.dt_s, dt_s=self.dt_s, every_step=every, n_steps=evaluated)
        est = take(rec.est_buf[:e_r].reshape(e_r, self.n_agents, self.n_agents, self.dim))
        return RunRecord(times_s=times, positions=pos, velocities=vel, errors=errors, estimates=est,
                         estimate_times_s=rec.est_t[:e_r].copy(),
                         final_estimates=est[-1].copy() if e_r else self.estimates, events=events,
                         nash_equilibrium=ne, dt_s=self.dt_s, diverged=self.diverged, message=self.message,
                         meta=self._meta(), safety=self._safety_log(len(times)), topology=self._topology_log(s),
                         step_time_to=self._step_time_to())

    def _step_time_to(self) -> dict:
        """``{tol: time_s}`` of :data:`~robots_nash.sim.record.STEP_TOLERANCES` from the loop's per-step
        tracking (:attr:`RunRecord.step_time_to`, :meth:`RunRecord.time_to`'s definition at step resolution)."""
        rec, ne, conv = self._rec, self.nash_equilibrium, self._ctr[Counter.CONV:]
        last = int(conv[0])
        if last < 0 or ne is None or rec.ne.shape != ne.shape or not np.array_equal(rec.ne, ne):
            return {}  # nothing evaluated, or the NE changed since the run began: the record's errors decide
        out = {}
        for k, tol in enumerate(STEP_TOLERANCES):
            above = int(conv[1 + k])
            out[tol] = 0.0 if above < 0 else math.nan if above >= last else (above + 1) * self.dt_s
        return out

    def _topology_log(self, s: int) -> TopologyLog | None:
        t = self._topo
        if self.topology is None:
            return None
        g = int(t.lg_n[0])
        return TopologyLog(n_agents=self.n_agents, dt_s=self.dt_s, n_steps=max(s, 1), pairs0=self._pairs0,
                           steps=t.lg_s[:g].copy(), i=t.lg_i[:g].copy(), j=t.lg_j[:g].copy(), weights=t.lg_w[:g].copy(),
                           handshakes=int(t.counts[1]), params=self.topology.params())

    @property
    def current_edges(self) -> np.ndarray:
        """The undirected edges ``(i, j)``, ``i < j`` (M, 2), of the graph at this step (a changing
        graph's current edge set; the fixed graph's edges otherwise)."""
        if self.topology is None:
            e = self.graph.edges
            return np.asarray(e[e[:, 0] < e[:, 1]], dtype=np.int64)
        m = int(self._topo.npairs[0])
        return np.stack([self._topo.pi[:m], self._topo.pj[:m]], axis=1).copy()

    def _safety_log(self, rows: int) -> SafetyLog | None:
        f = self._safety
        if not f.on:
            return None
        corr = np.zeros((rows, self.n_agents))
        r = min(rows, int(self._ctr[Counter.REC]))
        corr[:r] = f.corr[:r]
        return SafetyLog(corrections=corr, interventions=f.acted.copy(), stats=self.safety_stats,
                         min_distance=float(np.sqrt(f.d2)))

    @property
    def message(self) -> str:
        if not self.diverged:
            return ""
        s = self.step_index
        why = getattr(self.plant, "instability", "")
        if isinstance(why, str) and why:  # the plant said why (MuJoCo ignored the control, reset the state...)
            return f"the run diverged at t = {s * self.dt_s:.4g} s (step {s}): the plant reported {why}"
        return (f"the run diverged at t = {s * self.dt_s:.4g} s (step {s}): a state became "
                f"non-finite or exceeded {self.divergence_bound:.3g} in magnitude")

    def _meta(self) -> dict:
        hooks = self.hooks
        return {"k": self.rule.k, "alpha": self.rule.alpha, **self.scheme.params(), "duration_s": self.duration_s,
                "dt_s": self.dt_s, "n_steps": self.n_steps, "plant": type(self.plant).__name__,
                "kink": self.options.kink, "engine": "compiled" if not hooks else "compiled+python hooks",
                "python_hooks": hooks, "estimates": self.store_kind, "network": self.network_stats(),
                "graph": self.graph.name if self.topology is None else self.topology.name, "game": self.game.name,
                **({"estimate_deadzone": self.options.estimate_deadzone} if self.options.estimate_deadzone else {}),
                **self._safety_meta()}

    def _safety_meta(self) -> dict:
        out = {}
        f = self.options.safety
        if f is not None:
            out["safety"] = {"min_distance": f.min_distance, "k0": f.k0, "k1": f.k1, "sensing_radius": f.radius,
                             "walls": None if f.arena_lo is None else [list(map(float, f.arena_lo)),
                                                                      list(map(float, f.arena_hi))],
                             "ctrl_limit": f.ctrl_limit, "swerve": f.swerve, "slack_weight": f.slack_weight,
                             "split": f.split, **({"blend_speed": f.blend_speed} if f.split == "blend" else {})}
        contacts = getattr(self.plant, "contact_stats", None)
        if callable(contacts) and contacts() is not None:
            out["contacts"] = contacts()
        return out


def _errors(pos: np.ndarray, ne: np.ndarray, rows: int = 4096) -> np.ndarray:
    """``max_i ||pos[t, i] - ne[i]||`` per row t of (T, N, n) ``pos``, in blocks of ``rows`` rows
    (temporaries of ``rows`` records, not of the whole run)."""
    out = np.empty(len(pos))
    for a in range(0, len(pos), rows):
        out[a:a + rows] = np.max(np.linalg.norm(pos[a:a + rows] - ne, axis=-1), axis=-1)
    return out


def _check_types(game, graph, scheme) -> None:
    for name, obj, cls in (("game", game, Game), ("graph", graph, (Graph, Topology)), ("scheme", scheme, Scheme)):
        if isinstance(cls, tuple):
            if not isinstance(obj, cls):
                raise ParameterError(name, "a robots_nash.model.graphs.Graph or a robots_nash.model.topology.Topology",
                                     obj)
            continue
        if not isinstance(obj, cls):
            raise ParameterError(name, f"a {cls.__module__}.{cls.__name__}", obj)


def simulate(game: Game, graph: Graph, *, k: float, alpha: float, scheme: Scheme, duration_s: float, dt_s: float,
             plant: Plant | None = None, options: RunOptions | None = None,
             progress: Callable[[int, int], None] | None = None, raise_on_divergence: bool = True,
             **option_fields) -> RunRecord:
    """Run eq. ``dsur`` under ``scheme`` on ``plant`` for ``duration_s`` seconds.

    A thin call of :class:`Simulation` (same parameters, ``**option_fields`` are
    :class:`RunOptions` fields) that runs to the end.

    Parameters
    ----------
    progress : callable(step, n_steps), optional
        Called about 100 times during the run.
    raise_on_divergence : bool
        True: raise :class:`~robots_nash.errors.DivergenceError` (with the partial record
        attached); False: return the partial record with ``diverged = True``.
    """
    sim = Simulation(game, graph, k=k, alpha=alpha, scheme=scheme, duration_s=duration_s, dt_s=dt_s, plant=plant,
                     options=options, **option_fields)
    return finish(sim, progress=progress, raise_on_divergence=raise_on_divergence)


def finish(sim: Simulation, *, progress: Callable[[int, int], None] | None = None,
           raise_on_divergence: bool = True) -> RunRecord:
    """Run ``sim`` to its end and return its record (see :func:`simulate` for the parameters)."""
    sim.run(progress)
    record = sim.record(copy=False)  # the simulation ends here: its buffers become the record
    if sim.diverged and raise_on_divergence:
        rec = sim._rec
        last = {"x": rec.last_x.copy(), "v": rec.last_v.copy(), "estimates": record.final_estimates}
        raise DivergenceError(record.message, time_s=sim.time_s, step=sim.step_index, last_state=last, record=record)
    return record
