"""The compiled engine: packs a run for :func:`robots_nash.kernels.run_steps` and drives it.

:func:`compiled_problem` says why a run cannot use it (None when it can): the game must be
one of the built-in :class:`~robots_nash.games.CournotGame`,
:class:`~robots_nash.games.CoverageGame` or :class:`~robots_nash.games.QuadraticGame`
(not a subclass: its gradient is compiled from the coefficients), the scheme one of the
four built-in ones, the network perfect, and the plant must offer ``compiled_io``
(:class:`~robots_nash.plant.IdealPlant`, :class:`~robots_nash.mujoco_plant.MuJoCoPlant`)
without a subclass overriding the methods it replaces (``PLANT_METHODS``).
Everything else runs in the numpy loop, which computes the same thing.
"""
from __future__ import annotations

import numpy as np

from .communication import Continuous, DynamicEvent, Periodic, Scheme, StaticEvent
from .games import CournotGame, CoverageGame, Game, QuadraticGame
from .record import LoopResult

#: The compiled loop returns to Python at least this often (progress, Ctrl-C).
MAX_CHUNK_STEPS = 2000
#: Exact classes the kernel has a compiled form of (subclasses may override their maths).
COMPILED_GAMES = (CournotGame, CoverageGame, QuadraticGame)
COMPILED_SCHEMES = (Continuous, Periodic, DynamicEvent, StaticEvent)


def compiled_problem(game: Game, scheme: Scheme, plant, network_is_perfect: bool,
                     dt_s: float) -> str | None:
    """Why the compiled engine cannot run this combination, or None if it can."""
    from . import kernels
    if kernels.numba is None:
        return f"numba is not importable ({kernels.NUMBA_ERROR})"
    if type(game) not in COMPILED_GAMES:
        return f"the game {type(game).__name__} is not a built-in game (its gradient runs in Python)"
    if type(scheme) not in COMPILED_SCHEMES:
        return f"the scheme {type(scheme).__name__} is not a built-in scheme"
    if not network_is_perfect:
        return "communication faults (loss, delay, quantisation) run in the numpy loop"
    for name in ("compiled_io", "advanced"):
        if not callable(getattr(plant, name, None)):
            return f"the plant {type(plant).__name__} has no {name}()"
    owner = _defining_class(type(plant), "compiled_io")
    for name in PLANT_METHODS:
        if _defining_class(type(plant), name) is not owner:
            return (f"the plant {type(plant).__name__} overrides {name}() (the compiled loop would "
                    "bypass it)")
    try:
        plant.compiled_io(dt_s)
    except NotImplementedError as exc:
        return str(exc)
    return None


#: Plant methods the compiled loop replaces by direct buffer access; a subclass that overrides
#: any of them (to instrument or modify the plant) runs in the numpy loop.
PLANT_METHODS = ("positions", "velocities", "apply", "step")


def _defining_class(cls: type, name: str) -> type | None:
    return next((c for c in cls.__mro__ if name in vars(c)), None)


def game_coefficients(game: Game) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """``(kind, lin, quad, const, M, ws, wq)`` for :func:`robots_nash.kernels.run_steps`.

    Aggregative games: ``grad_i = lin_i x_i + quad_i x_i^2 + ws sum_j x^i_j +
    wq sum_j ||x^i_j||^2 + const_i``; linear games: ``grad_i = sum_j M_ij x^i_j + q_i``
    with ``M`` shaped (N, n, N n).
    """
    from .kernels import GAME_AGGREGATIVE, GAME_LINEAR
    N, n = game.n_agents, game.dim
    dummy = np.zeros((1, 1, 1))
    if type(game) is CournotGame:  # 2 gamma x - p + a sum_j x_j^2 + 2 a x^2
        return (GAME_AGGREGATIVE, 2.0 * game.gamma, np.full(N, 2.0 * game.a), np.full((N, 1), -game.p),
                dummy, 0.0, game.a)
    if type(game) is CoverageGame:  # gamma (x - q) + kappa (1 - 1/N)(x - sum_j x^i_j / N)
        kk = game.kappa * (1.0 - 1.0 / N)
        return (GAME_AGGREGATIVE, game.gamma + kk, np.zeros(N), -game.gamma[:, None] * game.targets,
                dummy, -kk / N, 0.0)
    if type(game) is QuadraticGame:
        return (GAME_LINEAR, np.zeros(N), np.zeros(N), np.ascontiguousarray(game.q, dtype=float),
                np.ascontiguousarray(game.M.reshape(N, n, N * n)), 0.0, 0.0)
    raise TypeError(f"no compiled form for {type(game).__name__}")


def scheme_coefficients(scheme: Scheme, n_agents: int) -> tuple[int, int, np.ndarray, np.ndarray, float, float, float]:
    """``(kind, period_steps, m2, eta, rho, decay, gain)`` of a reset built-in scheme."""
    from . import kernels as K
    zeros = np.zeros(n_agents)
    if isinstance(scheme, Continuous):
        return K.SCHEME_CONTINUOUS, 1, zeros, zeros.copy(), 0.0, 0.0, 0.0
    if isinstance(scheme, Periodic):
        return K.SCHEME_PERIODIC, scheme.period_steps, zeros, zeros.copy(), 0.0, 0.0, 0.0
    kind = K.SCHEME_EVENT if isinstance(scheme, DynamicEvent) else K.SCHEME_STATIC
    m2 = np.array(np.broadcast_to(scheme.m2, (n_agents,)), dtype=float)
    return kind, 1, m2, scheme.eta.astype(float).copy(), scheme.rho, scheme.decay, scheme.forcing_gain


def run(*, game, graph, rule, scheme, plant, net, X0, lazy: bool, n_steps: int, dt_s: float,
        record_every: int, est_every: int, bound: float, times, pos, vel, est_t, est_buf,
        progress=None) -> LoopResult:
    """Run the whole loop compiled, filling the simulator's preallocated record buffers.

    ``net`` is a reset :class:`~robots_nash.network.PerfectNetwork` (its ``Xhat``, ``C``,
    edge terms and disagreement at t = 0 are the starting point); ``scheme`` has been
    reset. Returns when the run finished or diverged.
    """
    from . import kernels as K
    N, n = game.n_agents, game.dim
    io = plant.compiled_io(dt_s)
    gk, lin, quad, const, M, ws, wq = game_coefficients(game)
    sk, period, m2, eta, rho, decay, gain = scheme_coefficients(scheme, N)
    L = graph.laplacian_sparse.tocsr()
    i64 = np.int64

    def ints(a):  # one compiled signature: C-contiguous, writeable, exact dtypes
        return np.require(a, dtype=i64, requirements=["C", "W", "A"])

    def floats(a):
        return np.require(a, dtype=float, requirements=["C", "W", "A"])

    fp = np.zeros(11)
    fp[[K.F_K, K.F_ALPHA, K.F_DT, K.F_GAIN, K.F_RHO, K.F_DECAY, K.F_ETA_GAIN, K.F_BOUND, K.F_SCALE, K.F_WS, K.F_WQ]] = (
        rule.k, rule.alpha, dt_s, -rule.alpha * dt_s, rho, decay, gain, bound, io.scale, ws, wq)
    ip = np.zeros(14, dtype=i64)
    ip[[K.I_N, K.I_DIM, K.I_GAME, K.I_SCHEME, K.I_PERIOD, K.I_EXPLICIT, K.I_LAZY, K.I_PLANT, K.I_NSUB,
        K.I_RECORD_EVERY, K.I_EST_EVERY, K.I_N_STEPS, K.I_INCREMENTAL_MIN, K.I_EVERY_STEP]] = (
        N, n, gk, sk, period, rule.kink == "explicit", lazy, K.PLANT_C_STEP if io.kind == "c_step" else K.PLANT_IDEAL,
        io.substeps, record_every, est_every, n_steps, net.incremental_min_agents, scheme.every_step)
    ctr = np.zeros(5, dtype=i64)
    W = N * n
    Xh = net.Xhat.reshape(N, W)  # the network's arrays are updated in place
    C = np.ascontiguousarray(net.C).reshape(N, W)
    net.C = C.reshape(N, N, n)
    edge_sq, dis = net.edge_sq, np.ascontiguousarray(net.dis, dtype=float)
    if lazy:
        X = np.zeros((1, 1))
        B = X0.reshape(N, W).copy()
        D = np.zeros((N, W))
        s0 = np.zeros(N, dtype=i64)
        SB, SD, GB, GD = (np.zeros((N, n)) for _ in range(4))
        mom = np.zeros((N, 5))
        K.lazy_rebase_all(0, fp[K.F_GAIN], B, D, s0, C, Xh, SB, SD, mom, GB, GD, M, n, gk == K.GAME_LINEAR)
    else:
        X = X0.reshape(N, W).copy()
        B = D = np.zeros((1, 1))
        s0 = np.zeros(1, dtype=i64)
        SB = SD = GB = GD = np.zeros((1, 1))
        mom = np.zeros((1, 5))
    every = bool(scheme.every_step)
    cap = 1 if every else max(4 * N, 1024)
    ev_s, ev_a = np.zeros(cap, dtype=i64), np.zeros(cap, dtype=i64)
    last_x, last_v = np.zeros((N, n)), np.zeros((N, n))
    x, v, grad = np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, n))
    wbuf, row = np.zeros(n), np.zeros(W)
    mark, emark, who = np.zeros(N, dtype=i64), np.zeros(max(1, edge_sq.size), dtype=i64), np.zeros(N, dtype=i64)
    est_flat = est_buf.reshape(est_buf.shape[0], N, W)
    graph_args = (ints(L.indptr), ints(L.indices), floats(L.data), ints(rule.col_ptr), ints(rule.col_rows),
                  floats(rule.col_vals), ints(net.edge_i), ints(net.edge_j), floats(net.edge_weight),
                  ints(net.incident_ptr), ints(net.incident_edges))
    err2 = np.zeros(N)
    # progress about 100 times a run when asked for; otherwise only MAX_CHUNK_STEPS bounds a call
    chunk = MAX_CHUNK_STEPS if progress is None else max(1, min(MAX_CHUNK_STEPS, n_steps // 100))
    head = (fp, ip, ctr, floats(lin), floats(quad), floats(const), floats(M), floats(game.beta),
            floats(game.centers), *graph_args, m2, eta, err2,
            io.positions, io.velocities, io.control, io.offset, np.uintp(io.step_fn), np.uintp(io.model),
            np.uintp(io.data), X, B, D, s0, SB, SD, mom, GB, GD, Xh, C, edge_sq, dis,
            times, pos, vel, est_t, est_flat)
    tail = (last_x, last_v, x, v, grad, wbuf, row, mark, emark, who)
    while True:
        start = int(ctr[K.C_STEP])
        status = K.run_steps(min(n_steps + 1, start + chunk), *head, ev_s, ev_a, *tail)
        plant.advanced(int(ctr[K.C_STEP]) - start, dt_s)
        if status == K.EVENTS_FULL:
            ev_s, ev_a = np.concatenate([ev_s, np.zeros_like(ev_s)]), np.concatenate([ev_a, np.zeros_like(ev_a)])
            continue
        if status != K.RUNNING:
            break
        if progress is not None:
            progress(int(ctr[K.C_STEP]), n_steps)
    net.dis = dis
    if isinstance(scheme, (DynamicEvent, StaticEvent)):
        scheme.eta, scheme.err2 = eta, err2
    ne = int(ctr[K.C_EVENTS])
    return LoopResult(step=int(ctr[K.C_STEP]), n_records=int(ctr[K.C_REC]), n_estimates=int(ctr[K.C_EST]),
                       diverged=status == K.DIVERGED, event_steps=ev_s[:ne].copy(), event_agents=ev_a[:ne].copy(),
                       last_x=last_x, last_v=last_v)
