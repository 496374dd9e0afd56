"""Building the typed state of a run (:mod:`robots_nash.sim.forms`) at t = 0, and growing it.

Plain functions of the run's objects and options: the network (:func:`build_net`, grown by
:func:`grow_edges` and :func:`grow_queue`), the estimate store (:func:`build_store` of
:func:`initial_estimates`), the loop's parameters, record buffers and work arrays, and the
compiled forms of the plant, the topology and the safety filter.
:class:`~robots_nash.sim.simulation.Simulation` calls them when it is made and reset.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError, check_int, check_nonnegative
from ..model.communication import Scheme
from ..model.games import GAME_AGGREGATIVE, GAME_PYTHON, Game, own_entries
from ..model.graphs import Graph
from ..model.network import Faults
from ..model.rule import StrategyRule
from ..model.safety import SafetyFilter, SafetyForm, safety_off
from ..model.topology import Topology, TopologyForm, fixed_topology
from . import phases as ph
from .budget import LAZY_MIN_AGENTS, check_memory, check_record_limit, estimate_schedule, record_rows, run_footprint
from .forms import Net, Params, Records, Store, Work
from .plant import Plant, PlantForm, hook_form
from .run_options import RunOptions

__all__ = ["INCREMENTAL_MIN_AGENTS", "build_net", "build_params", "build_records", "build_store", "build_work",
           "check_types", "choose_store", "delay_range", "grow_edges", "grow_queue", "initial_estimates",
           "plant_form", "safety_form", "topology_form", "tracked_ne"]

#: Below this N a full recomputation of the consensus terms is cheaper than incremental updates.
INCREMENTAL_MIN_AGENTS = 32


def check_types(game: object, graph: object, scheme: object) -> None:
    """ParameterError unless ``game``, ``graph`` and ``scheme`` are a Game, a Graph or Topology, a Scheme."""
    for name, obj, cls in (("game", game, Game), ("graph", graph, (Graph, Topology)), ("scheme", scheme, Scheme)):
        if isinstance(cls, tuple):
            if not isinstance(obj, cls):
                raise ParameterError(name, "a robots_nash.model.graphs.Graph or a robots_nash.model.topology.Topology",
                                     obj)
            continue
        if not isinstance(obj, cls):
            raise ParameterError(name, f"a {cls.__module__}.{cls.__name__}", obj)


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


def _ints(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def _floats(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _pad(a: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros(max(size, a.size, 1), dtype=a.dtype)
    out[:a.size] = a
    return out


def delay_range(d) -> tuple[int, int]:
    """``(lo, hi)`` steps of a ``Faults.delay_steps`` (an int d: ``(d, d)``)."""
    return (int(d), int(d)) if np.isscalar(d) else (int(d[0]), int(d[1]))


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
    lo, hi = (0, 0) if not faulty else delay_range(faults.delay_steps)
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


def choose_store(estimates: str | None, N: int, game_kind: int) -> str:
    """The estimate store, ``"lazy"`` or ``"eager"``, for the option ``estimates`` (None: automatic)
    and a game of compiled kind ``game_kind`` on ``N`` agents."""
    if estimates is None:
        estimates = "lazy" if N >= LAZY_MIN_AGENTS and game_kind == GAME_AGGREGATIVE else "eager"
    if estimates not in ("lazy", "eager"):
        raise ParameterError("estimates", "'lazy', 'eager' or None (automatic)", estimates)
    if estimates == "lazy" and game_kind == GAME_PYTHON:
        estimates = "eager"  # a Python gradient reads the materialised (N, N, n) estimates
    return estimates


def build_store(X0: np.ndarray | None, lazy: bool, n: int, N: int = 0) -> Store:
    """The estimate store at t = 0; it takes ``X0`` (N, N, n) over (no copy: pass a fresh array).
    ``X0`` None: no store at all, (1, 1) arrays (the aggregate estimator's runs, N agents)."""
    one = np.zeros((1, 1))
    if X0 is None:
        return Store(X=one, B=one, D=one, s0=np.zeros(N, dtype=np.int64), SB=one, SD=one, GB=one, GD=one,
                     mom=np.zeros((1, 5)))
    N = X0.shape[0]
    W = N * n
    if not lazy:
        return Store(X=X0.reshape(N, W), B=one, D=one, s0=np.zeros(N, dtype=np.int64), SB=one, SD=one,
                     GB=one, GD=one, mom=np.zeros((1, 5)))
    z = lambda: np.zeros((N, n))  # noqa: E731
    return Store(X=one, B=X0.reshape(N, W), D=np.zeros((N, W)), s0=np.zeros(N, dtype=np.int64), SB=z(),
                 SD=z(), GB=z(), GD=z(), mom=np.zeros((N, 5)))


def build_params(opt: RunOptions, rule: StrategyRule, game: Game, x0: np.ndarray, ne: np.ndarray | None, *,
                 dt_s: float, n_steps: int, lazy: bool, every_step: bool) -> Params:
    """The loop's parameters for ``n_steps`` steps of ``dt_s`` (s), checking the recording options
    of ``opt`` (the divergence bound defaults to ``1e6 max(1, |x0|, |x*|, |c|)``, of the strategies
    ``x0`` (N, n), the NE ``ne`` (N, n) and the game's centers)."""
    re = check_int("record_every", opt.record_every, 1)
    if opt.estimate_frames is not None:
        check_int("estimate_frames", opt.estimate_frames, 1)
    check_int("estimate_budget_bytes", opt.estimate_budget_bytes, 1)
    bound = opt.divergence_bound
    if bound is None:
        scale = max(1.0, float(np.abs(x0).max()), float(np.abs(game.centers).max()),
                    0.0 if ne is None else float(np.abs(ne).max()))
        bound = 1e6 * scale
    est_every, _ = estimate_schedule(n_steps, game.n_agents, game.dim, opt.estimate_frames, opt.estimate_budget_bytes)
    return Params(k=rule.k, alpha=rule.alpha, dt=dt_s, gain=-rule.alpha * dt_s,
                  bound=float(bound), n_steps=n_steps, record_every=int(min(re, n_steps + 1)),
                  est_every=est_every, explicit=opt.kink == "explicit",
                  lazy=lazy, incremental_min=INCREMENTAL_MIN_AGENTS, every_step=every_step,
                  deadzone2=check_nonnegative("estimate_deadzone", opt.estimate_deadzone) ** 2)


def tracked_ne(ne: np.ndarray | None, dim: int) -> np.ndarray:
    """The NE the loop measures the error against at every step ((0, n): none, not finite, or more
    than 128 dimensions, where numpy's summation order is not reproduced: ``time_to`` then reads the
    record)."""
    if ne is None or not np.isfinite(ne).all() or dim > 128:
        return np.zeros((0, dim))
    return np.ascontiguousarray(ne, dtype=float).copy()


def build_records(opt: RunOptions, par: Params, N: int, n: int, *, n_edges: int, aggregative: bool,
                  ne: np.ndarray, tracked: int = 0, body_floats: int = 0) -> tuple[Records, dict[str, int]]:
    """The record buffers of a run and its :func:`~robots_nash.sim.budget.run_footprint`; a run over
    :data:`~robots_nash.sim.budget.RECORD_LIMIT_BYTES` or ``opt.memory_limit_bytes`` is refused first.

    ``n_edges`` directed edges at t = 0; ``ne`` (N, n) or (0, n): the NE tracked at every step;
    ``tracked``: m of the aggregate estimator (no estimate snapshots), 0 for the paper's; ``body_floats``:
    floats per robot per record that the plant keeps itself (``recorded_floats``)."""
    n_steps = par.n_steps
    n_rec = record_rows(n_steps, par.record_every)
    frames = None if tracked else opt.estimate_frames
    _, n_est = estimate_schedule(n_steps, N, n, frames, opt.estimate_budget_bytes)
    check_record_limit(n_steps, N, n, n_rec, n_est, opt.record_every)
    footprint = run_footprint(N, n, n_steps, n_edges=n_edges, lazy=par.lazy, record_every=par.record_every,
                              estimate_frames=frames, estimate_budget_bytes=opt.estimate_budget_bytes,
                              faulty=opt.faults is not None and opt.faults.active,
                              delay_hi=delay_range(opt.faults.delay_steps)[1] if opt.faults else 0, tracked=tracked,
                              body_floats=body_floats)
    check_memory(footprint, opt.memory_limit_bytes, N, n, n_steps, par.lazy, aggregative, tracked=tracked,
                 body_floats=body_floats)
    cap = 1 if par.every_step else max(4 * N, 1024)
    rec = Records(times=np.empty(n_rec), pos=np.empty((n_rec, N, n)), vel=np.empty((n_rec, N, n)),
                  est_t=np.empty(n_est), est_buf=np.empty((n_est, N, tracked or N * n)),
                  ev_s=np.zeros(cap, dtype=np.int64), ev_a=np.zeros(cap, dtype=np.int64),
                  last_x=np.zeros((N, n)), last_v=np.zeros((N, n)), ne=ne)
    return rec, footprint


def build_work(x0: np.ndarray, v0: np.ndarray, old: Work | None, edge_slots: int, row_width: int = 0) -> Work:
    """The loop's work arrays at t = 0 from strategies ``x0`` and velocities ``v0`` (N, n), for
    ``edge_slots`` directed edges; the control overrides of ``old`` (a reset run) are kept.
    ``row_width``: the scratch row's size (0: an estimate vector, N n)."""
    N, n = x0.shape
    return Work(x=x0.copy(), v=v0.copy(), grad=np.zeros((N, n)), u=np.zeros((N, n)),
                err2=np.zeros(N), who=np.zeros(N, dtype=np.int64), counts=np.zeros(N, dtype=np.int64),
                ov_mask=np.zeros(N, dtype=np.bool_) if old is None else old.ov_mask,
                ov_u=np.zeros((N, n)) if old is None else old.ov_u, wbuf=np.zeros(n),
                row=np.zeros(row_width or N * n), mark=np.ones(N, dtype=np.int64),
                emark=np.zeros(max(1, edge_slots), dtype=np.int64))


def plant_form(plant: Plant, dt_s: float, N: int, n: int) -> PlantForm:
    """The plant's compiled form for step ``dt_s`` (s), or a Python plant's (hooked) stand-in that
    holds copies of its positions and velocities (N, n)."""
    make = getattr(plant, "compiled_form", None)
    form = make(dt_s) if callable(make) else None
    if form is not None:
        return form
    P, V = np.array(plant.positions(), dtype=float), np.array(plant.velocities(), dtype=float)
    return hook_form(P, V)


def topology_form(topology: Topology | None, graph: Graph, scheme: Scheme, dt_s: float) -> TopologyForm:
    """The compiled form of a graph that changes (``topology``, starting from ``graph``) or of
    the fixed ``graph`` (``topology`` None); ``scheme``'s ``beta1 + beta2`` set a trigger's margin."""
    if topology is None:
        return fixed_topology(graph)
    m2_base = getattr(scheme, "beta1", 0.0) + getattr(scheme, "beta2", 0.0)
    return topology.compiled_form(graph, dt_s, m2_base)


def safety_form(safety: SafetyFilter | None, N: int, n: int, rows: int) -> SafetyForm:
    """The safety filter's compiled form, logging ``rows`` recorded steps (none: the filter off)."""
    if safety is None:
        return safety_off(n)
    return safety.compiled_form(N, n, rows)
