"""The phases of one step of the loop, compiled: each equation of the paper exists here once.

:mod:`robots_nash.sim.loop` calls these in order (see its docstring). Every function works on
the typed state of :mod:`robots_nash.sim.forms` and the objects' own forms
(:class:`~robots_nash.model.games.GameForm`, :class:`~robots_nash.model.communication.SchemeForm`,
:class:`~robots_nash.sim.plant.PlantForm`); rows are indexed, never sliced (a view per agent costs
reference counting). Estimate arrays are (N, W) with W = N n: row i is agent i's estimate vector
``x^i``, its own block ``x^i_i`` at columns ``i n .. i n + n - 1``.

Where each equation lives:

* consensus ``C_i = sum_j a_ij (xh^i - r_ij)`` and its incremental update: :func:`consensus_full`,
  :func:`broadcast_perfect`, :func:`faulty_terms`;
* the disagreement ``(1/2) sum_j a_ij ||xh^i - r_ij||^2``: :func:`disagreement`;
* the estimate stores (eager, lazy: rebase, error, materialise): :func:`lazy_rebase`,
  :func:`materialise_row`, :func:`row_error2`, :func:`advance_estimates`;
* the games' gradients: :func:`game_gradient`; the kink selection: :func:`pull_control`;
* eq. ``dsur``: :func:`control`; eq. ``der``: :func:`decide`; eq. ``eta``: :func:`eta_step`;
* the barrier-certificate safety filter between eq. ``dsur`` and the plant: :func:`safety_filter`;
* faults (loss, delay, quantisation; seeded, counter-based): :func:`fault_uniform`,
  :func:`send_faulty`, :func:`deliver`;
* the plants (ideal zero-order hold, a C step function): :func:`read_plant`, :func:`plant_step`;
* recording and the divergence check: :func:`check_and_record`;
* graphs that change (radio range, switching, failing links; :mod:`robots_nash.model.topology`):
  :func:`update_topology` (with :func:`set_edges`), the handshakes :func:`merge_handshakes`.
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from ..model.communication import SCHEME_CONTINUOUS, SCHEME_EVENT, SCHEME_PERIODIC, SCHEME_STATIC
from ..model.compiled import njit, njit_inline
from ..model.games import GAME_LINEAR
from ..model.safety import filter_controls
from ..model.topology import TOPO_FAILURE, TOPO_PROXIMITY, TOPO_SWITCHING, proximity_pairs
from .forms import Counter
from .plant import PLANT_C_STEP, PLANT_IDEAL
from .record import STEP_TOLERANCES

__all__ = ["agent_control", "call_c_step", "fault_uniform", "mix64", "row_gradient"]

_STEP, _REC, _EST, _EVENTS = Counter.STEP, Counter.REC, Counter.EST, Counter.EVENTS
_CONV = Counter.CONV


def above_threshold(tol: float) -> float:
    """The smallest double ``w`` with ``sqrt(w) >= tol``: ``sqrt(w) < tol`` exactly when
    ``w < above_threshold(tol)`` (``sqrt`` is correctly rounded and monotone), so the loop compares
    the squared error and takes no square root."""
    w = tol * tol
    while math.sqrt(w) >= tol:
        w = math.nextafter(w, 0.0)
    while math.sqrt(w) < tol:
        w = math.nextafter(w, math.inf)
    return w


#: :func:`above_threshold` of each tolerance of :data:`~robots_nash.sim.record.STEP_TOLERANCES`
#: (a constant of the compiled loop).
ABOVE_SQ = tuple(above_threshold(t) for t in STEP_TOLERANCES)
_K1, _K2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO53 = 1.0 / 9007199254740992.0


# ---- calling C ----------------------------------------------------------------------------
@intrinsic
def call_c_step(typingctx, fptr, a, b):
    """Call ``void f(void *a, void *b)`` given the three addresses as integers.

    The loop steps MuJoCo with it (``mj_step(model, data)``, the addresses from
    :func:`robots_nash.physics.mujoco_plant.c_step_handles`); nothing here knows MuJoCo.
    """
    sig = types.void(types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        fp, pa, pb = args
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i8p])
        f = builder.inttoptr(fp, fnty.as_pointer())
        builder.call(f, [builder.inttoptr(pa, i8p), builder.inttoptr(pb, i8p)])
        return context.get_dummy_value()

    return sig, codegen


# ---- consensus and disagreement --------------------------------------------------------------
@njit_inline
def row_sqdist(A, i, B, j):
    """``||A[i] - B[j]||^2`` for two (., W) arrays."""
    acc = 0.0
    for c in range(A.shape[1]):
        d = A[i, c] - B[j, c]
        acc += d * d
    return acc


@njit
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


@njit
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


@njit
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


@njit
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


# ---- estimate stores -----------------------------------------------------------------------------
@njit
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


@njit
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


@njit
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


# ---- games and eq. dsur --------------------------------------------------------------------------
# The phases take a form's arrays out once (``game.lin``...), outside their loops over agents, and
# hand them to the per-agent helpers: each access of an array inside a form costs a reference count
# (an atomic increment and decrement), which at N = 5 made the gradient phase 1.0 us instead of 0.12.
@njit
def game_gradient(s, par, game, store, work):
    """``grad_i = grad_{x_i} f_i(x_i, x^i_-i)`` of a compiled game, into ``work.grad``.

    Aggregative: ``lin_i x_i + quad_i x_i^2 + ws sum_j x^i_j + wq sum_j ||x^i_j||^2 + const_i``;
    linear: ``sum_j M_ij x^i_j + const_i`` (:class:`~robots_nash.model.games.GameForm`).
    The eager store's rows go through :func:`row_gradient` (what an outside policy calls too).
    """
    kind, M, const, lin, quad, ws, wq = game.kind, game.M, game.const, game.lin, game.quad, game.ws, game.wq
    store_GB = store.GB
    store_GD = store.GD
    store_SB = store.SB
    store_SD = store.SD
    store_X = store.X
    store_mom = store.mom
    store_s0 = store.s0
    x, grad, wbuf = work.x, work.grad, work.wbuf
    N, n = x.shape
    if not par.lazy:  # branches outside the loops over agents: a branch that leaves an iteration early
        if kind == GAME_LINEAR:  # costs more than 5 agents' arithmetic
            for i in range(N):
                _linear_row(i, M, const, store_X, grad)
        else:
            for i in range(N):
                sq = _row_sums(i, store_X, wbuf)
                _aggregative(i, lin, quad, ws, wq, const, x, wbuf, sq, grad)
        return
    if kind == GAME_LINEAR:
        for i in range(N):
            m = float(s - store_s0[i])
            for a in range(n):
                acc = const[i, a]
                acc += store_GB[i, a] + m * store_GD[i, a]
                for b in range(n):
                    acc += M[i, a, i * n + b] * x[i, b]
                grad[i, a] = acc
        return
    for i in range(N):
        m = float(s - store_s0[i])
        own2 = 0.0
        for a in range(n):
            wbuf[a] = store_SB[i, a] + m * store_SD[i, a] + x[i, a]
            own2 += x[i, a] * x[i, a]
        mom = store_mom
        sq = mom[i, 0] + 2.0 * m * mom[i, 1] + m * m * mom[i, 2] + own2
        _aggregative(i, lin, quad, ws, wq, const, x, wbuf, sq, grad)


@njit_inline
def row_gradient(i, game, X, x, grad, wbuf):
    """Agent i's smooth gradient from its materialised estimate vector ``X[i]`` (W,) and its
    strategy ``x[i]`` (n,), into ``grad[i]`` (``wbuf`` (n,) is scratch); see :func:`_row_gradient`."""
    _row_gradient(i, game.kind, game.M, game.const, game.lin, game.quad, game.ws, game.wq, X, x, grad, wbuf)


@njit_inline
def _row_gradient(i, kind, M, const, lin, quad, ws, wq, X, x, grad, wbuf):
    """:func:`row_gradient` on the game form's arrays (``M`` (N, n, W), ``const`` (N, n), ``lin``,
    ``quad`` (N,), ``ws``, ``wq``: :class:`~robots_nash.model.games.GameForm`)."""
    if kind == GAME_LINEAR:
        _linear_row(i, M, const, X, grad)
    else:
        sq = _row_sums(i, X, wbuf)
        _aggregative(i, lin, quad, ws, wq, const, x, wbuf, sq, grad)


@njit_inline
def _linear_row(i, M, const, X, grad):
    """A linear game's gradient ``sum_j M_ij x^i_j + const_i`` from the estimate vector ``X[i]``."""
    for a in range(grad.shape[1]):
        acc = const[i, a]
        for c in range(X.shape[1]):
            acc += M[i, a, c] * X[i, c]
        grad[i, a] = acc


@njit_inline
def _row_sums(i, X, agg):
    """``agg = sum_j x^i_j`` (n,) of the estimate vector ``X[i]``; returns ``sum_j ||x^i_j||^2``."""
    n = agg.size
    sq = 0.0
    for a in range(n):
        agg[a] = 0.0
    for j in range(X.shape[1] // n):
        for a in range(n):
            xe = X[i, j * n + a]
            agg[a] += xe
            sq += xe * xe
    return sq


@njit_inline
def _aggregative(i, lin, quad, ws, wq, const, x, agg, sq, grad):
    """An aggregative game's gradient from the sum ``agg`` (n,) and the sum of squares ``sq``."""
    for a in range(x.shape[1]):
        grad[i, a] = (lin[i] * x[i, a] + quad[i] * x[i, a] * x[i, a] + ws * agg[a]
                      + wq * sq + const[i, a])


@njit_inline
def pull_control(i, w, par, game, work):
    """Agent i's control from the rest ``w`` (n,) and its pull; see :func:`_pull`."""
    _pull(i, w, work.x, work.v, game.centers, game.beta, par.dt, par.explicit, work.grad, work.u)


@njit_inline
def _pull(i, w, x, v, centers, beta, dt, explicit, grad, u):
    """``u_i = w - s_i`` with ``s_i`` the selected element of ``beta_i d||x_i - c_i||``.

    Implicit (Moreau-Jean): ``s_i = proj_{beta_i B}((x_i - c_i + dt v_i) / dt^2 + w)``, which lands
    an agent held by its kink exactly on it; explicit: the subgradient at ``x_i`` (min-norm
    element ``grad_i - proj_{beta_i B}(grad_i)`` at the kink). ``w`` (n,) is the rest of the control.
    """
    n, b = w.size, beta[i]
    if explicit:
        r = 0.0
        for a in range(n):
            d = x[i, a] - centers[i, a]
            r += d * d
        r = np.sqrt(r)
        if r == 0.0:
            gn = 0.0
            for a in range(n):
                gn += grad[i, a] * grad[i, a]
            gn = np.sqrt(gn)
            for a in range(n):
                kink = grad[i, a] * (1.0 - b / gn) if gn > b else 0.0
                u[i, a] = w[a] - (kink - grad[i, a])
        else:  # as numpy evaluates w - ((grad + beta * unit) - grad)
            for a in range(n):
                u[i, a] = w[a] - ((grad[i, a] + b * ((x[i, a] - centers[i, a]) / r)) - grad[i, a])
        return
    inv = 1.0 / (dt * dt)
    r = 0.0
    for a in range(n):
        z = (x[i, a] - centers[i, a] + dt * v[i, a]) * inv + w[a]
        u[i, a] = z
        r += z * z
    r = np.sqrt(r)
    f = min(1.0, b / max(r, 1e-300))
    for a in range(n):
        u[i, a] = w[a] - u[i, a] * f


@njit
def control(par, game, net, work):
    """Eq. ``dsur`` for every agent (:func:`agent_control`), then the overrides: an agent with
    ``work.ov_mask[i]`` gets ``work.ov_u[i]`` instead."""
    x, v, w, u, grad, C, ov_mask, ov_u = work.x, work.v, work.wbuf, work.u, work.grad, net.C, work.ov_mask, work.ov_u
    centers, beta = game.centers, game.beta
    for i in range(x.shape[0]):  # every agent, then the overrides: no branch leaving the loop early
        _agent_control(i, par, centers, beta, x, v, grad, C, w, u)
    for i in range(x.shape[0]):
        if ov_mask[i]:
            for a in range(x.shape[1]):
                u[i, a] = ov_u[i, a]


@njit_inline
def agent_control(i, par, game, x, v, grad, C, w, u):
    """Eq. ``dsur`` for agent i: ``u_i = -k v_i - g_i(x^i) - (alpha/k) R_i C_i`` into ``u[i]``.

    ``g_i`` is the smooth gradient ``grad[i]`` plus the selected element of the pull
    (:func:`pull_control`); ``C[i]`` (W,) is the agent's consensus term, ``w`` (n,) scratch.
    Reads row i of ``x``, ``v``, ``grad``, ``C`` only: an outside policy calls it with one
    robot's observation (:class:`robots_nash.env.NashSeekingPolicy`).
    """
    _agent_control(i, par, game.centers, game.beta, x, v, grad, C, w, u)


@njit_inline
def _agent_control(i, par, centers, beta, x, v, grad, C, w, u):
    """:func:`agent_control` on the game form's pulls ``centers`` (N, n), ``beta`` (N,) (``par``
    holds scalars only)."""
    n = x.shape[1]
    k = par.k
    kc = par.alpha / k
    for a in range(n):
        w[a] = -k * v[i, a] - grad[i, a] - kc * C[i, i * n + a]
    _pull(i, w, x, v, centers, beta, par.dt, par.explicit, grad, u)


@njit
def safety_filter(saf, work, ctr):
    """The safety filter (:mod:`robots_nash.model.safety`) on this step's control ``work.u``, in place.

    Robots sense their neighbours' *physical* positions and velocities (``work.x``, ``work.v``,
    read from the plant), not the communicated estimates. The largest correction of each robot
    goes to the correction record of the last recorded step (``ctr[REC] - 1``).
    """
    filter_controls(work.x, work.v, work.u, saf, ctr[_REC] - 1)


# ---- communication: eqs. der and eta ------------------------------------------------------------
@njit
def decide(s, scheme, net, work):
    """The agents that broadcast at step ``s`` into ``work.who``; returns how many.

    Continuous: all; periodic: all when ``s`` is a multiple of the period; event (eq. ``der``):
    ``m_i^2 ||xh^i - x^i||^2 >= dis_i + rho eta_i`` and ``||xh^i - x^i|| > 0``, with
    ``m_i^2 = beta_1 + beta_2 + 2 d_i``; static: the same without ``rho eta_i``.
    ``work.err2`` must hold this step's errors for the event rules.
    """
    net_dis = net.dis
    scheme_eta = scheme.eta
    scheme_kind = scheme.kind
    scheme_m2 = scheme.m2
    scheme_period = scheme.period
    scheme_rho = scheme.rho
    work_err2 = work.err2
    work_who = work.who
    N, nw = work_err2.size, 0
    if scheme_kind == SCHEME_CONTINUOUS or (scheme_kind == SCHEME_PERIODIC and s % scheme_period == 0):
        for i in range(N):
            work_who[nw] = i
            nw += 1
    elif scheme_kind == SCHEME_EVENT or scheme_kind == SCHEME_STATIC:
        for i in range(N):
            e2 = work_err2[i]
            thr = net_dis[i] + scheme_rho * scheme_eta[i] if scheme_kind == SCHEME_EVENT else net_dis[i]
            if scheme_m2[i] * e2 >= thr and e2 > 0.0:
                work_who[nw] = i
                nw += 1
    return nw


@njit
def eta_step(scheme, net, work):
    """Eq. ``eta`` over one step, exact for ``-b eta`` with the forcing held at the step start:
    ``eta_i <- e^{-b dt} eta_i + (1 - e^{-b dt}) / b (dis_i - m_i^2 ||xh^i - x^i||^2)``."""
    net_dis = net.dis
    scheme_decay = scheme.decay
    scheme_eta = scheme.eta
    scheme_gain = scheme.gain
    scheme_kind = scheme.kind
    scheme_m2 = scheme.m2
    work_err2 = work.err2
    if scheme_kind == SCHEME_EVENT:
        for i in range(scheme_eta.size):
            scheme_eta[i] = scheme_decay * scheme_eta[i] + scheme_gain * (net_dis[i] - scheme_m2[i] * work_err2[i])


@njit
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


@njit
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


@njit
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


# ---- plants, records -------------------------------------------------------------------------------
@njit
def read_plant(par, plant, store, work):
    """``x, v`` from the plant's buffers (``(qpos - offset) / scale`` for a C-stepped plant); own
    estimates are the true strategies (eager store)."""
    par_lazy = par.lazy
    plant_P = plant.P
    plant_V = plant.V
    plant_kind = plant.kind
    plant_offset = plant.offset
    plant_scale = plant.scale
    store_X = store.X
    work_v = work.v
    work_x = work.x
    N, n = work_x.shape
    for i in range(N):
        for a in range(n):
            if plant_kind == PLANT_C_STEP:
                work_x[i, a] = (plant_P[i, a] - plant_offset[a]) / plant_scale
                work_v[i, a] = plant_V[i, a] / plant_scale
            else:
                work_x[i, a] = plant_P[i, a]
                work_v[i, a] = plant_V[i, a]
            if not par_lazy:
                store_X[i, i * n + a] = work_x[i, a]


@njit
def plant_step(par, plant, work):
    """Hold ``u`` over one step: the exact zero-order hold ``x += dt v + dt^2/2 u, v += dt u``
    (ideal), or ``ctrl = u`` and ``substeps`` calls of the C step (MuJoCo's ``mj_step``).

    Returns False when the C step raised an instability alarm (``plant.alarm`` grew: MuJoCo
    ignored the control or reset the state), True otherwise."""
    par_dt = par.dt
    plant_P = plant.P
    plant_U = plant.U
    plant_V = plant.V
    plant_alarm = plant.alarm
    plant_data = plant.data
    plant_kind = plant.kind
    plant_model = plant.model
    plant_step_fn = plant.step_fn
    plant_substeps = plant.substeps
    work_u = work.u
    N, n = work_u.shape
    if plant_kind == PLANT_C_STEP:
        for i in range(N):
            for a in range(n):
                plant_U[i, a] = work_u[i, a]
        before = 0
        for k in range(plant_alarm.size):
            before += plant_alarm[k]
        for _ in range(plant_substeps):
            call_c_step(np.uint64(plant_step_fn), np.uint64(plant_model), np.uint64(plant_data))
        after = 0
        for k in range(plant_alarm.size):
            after += plant_alarm[k]
        return after == before
    elif plant_kind == PLANT_IDEAL:
        h = 0.5 * par_dt * par_dt
        for i in range(N):
            for a in range(n):
                plant_U[i, a] = work_u[i, a]
                plant_P[i, a] += par_dt * plant_V[i, a] + h * work_u[i, a]
                plant_V[i, a] += par_dt * work_u[i, a]
    return True


@njit
def check_and_record(s, par, store, rec, work, ctr):
    """Record step ``s`` (positions every ``record_every``, estimates every ``est_every``, and
    the last step; the convergence to the tracked tolerances at every step);
    False if a state is non-finite or beyond ``bound`` (then nothing is kept)."""
    par_bound = par.bound
    par_dt = par.dt
    par_est_every = par.est_every
    par_n_steps = par.n_steps
    par_record_every = par.record_every
    rec_est_buf = rec.est_buf
    rec_est_t = rec.est_t
    rec_last_v = rec.last_v
    rec_last_x = rec.last_x
    rec_ne = rec.ne
    rec_pos = rec.pos
    rec_times = rec.times
    rec_vel = rec.vel
    work_row = work.row
    work_v = work.v
    work_x = work.x
    x, v = work_x, work_v
    N, n = x.shape
    final = s == par_n_steps
    snap = (s % par_est_every == 0 or final) and rec_est_buf.shape[0] > 0  # estimate_frames = 0: none
    sane = True  # no return from inside the loop (cheaper, as in control)
    for i in range(N):
        for a in range(n):
            sane &= abs(x[i, a]) <= par_bound and abs(v[i, a]) <= par_bound
    if not sane:
        return False
    if snap:
        e_r = ctr[_EST]
        for i in range(N):
            materialise_row(i, s, par, store, x, work_row)
            for c in range(work_row.size):
                rec_est_buf[e_r, i, c] = work_row[c]
                sane &= abs(work_row[c]) <= par_bound
        if not sane:
            return False
        rec_est_t[e_r] = s * par_dt
        ctr[_EST] = e_r + 1
    if rec_ne.shape[0] > 0:
        _track_convergence(s, x, rec_ne, ctr)
    if s % par_record_every == 0 or final:
        r = ctr[_REC]
        _copy_state(x, v, rec_pos[r], rec_vel[r])
        rec_times[r] = s * par_dt
        ctr[_REC] = r + 1
    _copy_state(x, v, rec_last_x, rec_last_v)
    return True


@njit_inline
def _track_convergence(s, x, ne, ctr):
    """Note step ``s`` in the counters: ``ctr[CONV] = s`` and ``ctr[CONV + 1 + k] = s`` where the
    error ``max_i ||x_i - x_i*||`` is not below tolerance k (:data:`ABOVE_SQ`). The squared error is
    bit for bit numpy's of the record (:func:`_sq_dist`; the max of the square roots is the root of
    the max), so the times agree with the recorded errors at every recorded step."""
    N = x.shape[0]
    worst = 0.0
    for i in range(N):
        d2 = _sq_dist(x, ne, i)
        if d2 > worst:  # finite: the state passed the divergence check
            worst = d2
    ctr[_CONV] = s
    for k in range(len(ABOVE_SQ)):
        if not (worst < ABOVE_SQ[k]):
            ctr[_CONV + 1 + k] = s


@njit_inline
def _sq_dist(x, ne, i):
    """``||x_i - ne_i||^2`` summed in numpy's order (``np.linalg.norm``'s ``add.reduce``): in turn
    below 8 terms, else numpy's 8 partial sums (its pairwise sum for up to 128 terms; the caller
    tracks nothing beyond, :meth:`~robots_nash.sim.simulation.Simulation._tracked_ne`)."""
    n = x.shape[1]
    if n < 8:
        d2 = 0.0
        for a in range(n):
            d = x[i, a] - ne[i, a]
            d2 += d * d
        return d2
    r0, r1, r2, r3 = _sq1(x, ne, i, 0), _sq1(x, ne, i, 1), _sq1(x, ne, i, 2), _sq1(x, ne, i, 3)
    r4, r5, r6, r7 = _sq1(x, ne, i, 4), _sq1(x, ne, i, 5), _sq1(x, ne, i, 6), _sq1(x, ne, i, 7)
    a = 8
    while a < n - n % 8:
        r0 += _sq1(x, ne, i, a)
        r1 += _sq1(x, ne, i, a + 1)
        r2 += _sq1(x, ne, i, a + 2)
        r3 += _sq1(x, ne, i, a + 3)
        r4 += _sq1(x, ne, i, a + 4)
        r5 += _sq1(x, ne, i, a + 5)
        r6 += _sq1(x, ne, i, a + 6)
        r7 += _sq1(x, ne, i, a + 7)
        a += 8
    d2 = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while a < n:
        d2 += _sq1(x, ne, i, a)
        a += 1
    return d2


@njit_inline
def _sq1(x, ne, i, a):
    d = x[i, a] - ne[i, a]
    return d * d


@njit_inline
def _copy_state(x, v, x_out, v_out):
    """``x_out[:] = x``, ``v_out[:] = v`` (N, n) as element loops (a slice assignment costs more than
    5 robots' copy)."""
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            x_out[i, a] = x[i, a]
            v_out[i, a] = v[i, a]


@njit
def log_events(s, nw, par, rec, work, ctr):
    """Append this step's broadcasters to the event log and the per-agent counts."""
    par_every_step = par.every_step
    rec_ev_a = rec.ev_a
    rec_ev_s = rec.ev_s
    work_counts = work.counts
    work_who = work.who
    for q in range(nw):
        work_counts[work_who[q]] += 1
        if not par_every_step:
            rec_ev_s[ctr[_EVENTS]] = s
            rec_ev_a[ctr[_EVENTS]] = work_who[q]
            ctr[_EVENTS] += 1


# ---- graphs that change (robots_nash.model.topology) ------------------------------------------------
@njit_inline
def _active_graph(s, until):
    """The graph of a switching schedule active at step ``s``: cycle phase ``s mod until[-1]``, graph
    k while the phase is below the cumulative dwell ``until[k]``."""
    phase = s % until[until.size - 1]
    k = 0
    while until[k] <= phase:
        k += 1
    return k


@njit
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


@njit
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


@njit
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


@njit
def update_topology(s, par, topo, net, plant, scheme, store, game, work):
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
    if scheme.kind == SCHEME_EVENT or scheme.kind == SCHEME_STATIC:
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


@njit
def rebase_stale(s, par, store, net, game, topo, work, nw):
    """Re-anchor the lazy rows a change of the graph left with an old drift, except those this
    step's ``nw`` broadcasts re-anchored already (``work.mark``)."""
    for i in range(topo.stale.size):
        if topo.stale[i] and not (nw > 0 and work.mark[i]):
            lazy_rebase(i, s, par, store, net, game)
        topo.stale[i] = 0
    topo.stale_pending[0] = 0


@njit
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


@njit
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


@njit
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
