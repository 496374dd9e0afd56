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
* faults (loss, delay, quantisation; seeded, counter-based): :func:`fault_uniform`,
  :func:`send_faulty`, :func:`deliver`;
* the plants (ideal zero-order hold, a C step function): :func:`read_plant`, :func:`plant_step`;
* recording and the divergence check: :func:`check_and_record`.
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from ..model.communication import SCHEME_CONTINUOUS, SCHEME_EVENT, SCHEME_PERIODIC, SCHEME_STATIC
from ..model.compiled import njit
from ..model.games import GAME_LINEAR
from .forms import Counter
from .plant import PLANT_C_STEP, PLANT_IDEAL

__all__ = ["call_c_step", "fault_uniform", "mix64"]

_STEP, _REC, _EST, _EVENTS = Counter.STEP, Counter.REC, Counter.EST, Counter.EVENTS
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
@njit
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
    N, W = net.Xh.shape
    for i in range(N):
        for c in range(W):
            net.C[i, c] = 0.0
        for p in range(net.indptr[i], net.indptr[i + 1]):
            j, a = net.indices[p], net.ldata[p]
            for c in range(W):
                net.C[i, c] += a * net.Xh[j, c]


@njit
def disagreement(net):
    """``dis_i = (1/2) sum_j a_ij ||xh^i - r_ij||^2`` from the per-edge terms."""
    net.dis[:] = 0.0
    for e in range(net.ei.size):
        net.dis[net.ei[e]] += net.aij[e] * net.edge_sq[e]
    for i in range(net.dis.size):
        net.dis[i] *= 0.5


@njit
def faulty_terms(net):
    """``C_i = d_i xh^i - sum_j a_ij r_ij`` and the edge terms from the received values ``R``."""
    N, W = net.Xh.shape
    for i in range(N):
        for c in range(W):
            net.C[i, c] = net.degree[i] * net.Xh[i, c]
    for e in range(net.ei.size):
        i, a = net.ei[e], net.aij[e]
        for c in range(W):
            net.C[i, c] -= a * net.R[e, c]
        net.edge_sq[e] = row_sqdist(net.Xh, i, net.R, e)
    disagreement(net)


@njit
def reset_network(net):
    """Every agent has broadcast ``Xh`` at t = 0 and every link holds it."""
    if net.faulty:
        for e in range(net.ei.size):
            for c in range(net.Xh.shape[1]):
                net.R[e, c] = net.Xh[net.ej[e], c]
        faulty_terms(net)
    else:
        consensus_full(net)
        for e in range(net.ei.size):
            net.edge_sq[e] = row_sqdist(net.Xh, net.ei[e], net.Xh, net.ej[e])
        disagreement(net)


# ---- estimate stores -----------------------------------------------------------------------------
@njit
def lazy_rebase(i, s, par, store, net, game):
    """Re-anchor row ``i`` of the lazy store at step ``s`` with drift ``-alpha dt C_i`` (own
    block 0), and refresh its moments (and ``M_i B_i``, ``M_i D_i`` for linear games)."""
    B, D, n = store.B, store.D, store.SB.shape[1]
    N = B.shape[0]
    m = float(s - store.s0[i])
    BB = BD = DD = P = Q = 0.0
    for a in range(n):
        store.SB[i, a] = 0.0
        store.SD[i, a] = 0.0
    for j in range(N):
        base = j * n
        if j == i:
            for a in range(n):
                B[i, base + a] = 0.0
                D[i, base + a] = 0.0
            continue
        for a in range(n):
            c = base + a
            b = B[i, c] + m * D[i, c]
            d = par.gain * net.C[i, c]
            e = net.Xh[i, c] - b
            B[i, c] = b
            D[i, c] = d
            store.SB[i, a] += b
            store.SD[i, a] += d
            BB += b * b
            BD += b * d
            DD += d * d
            P += e * e
            Q += e * d
    store.s0[i] = s
    store.mom[i, 0], store.mom[i, 1], store.mom[i, 2], store.mom[i, 3], store.mom[i, 4] = BB, BD, DD, P, Q
    if game.kind == GAME_LINEAR:
        for a in range(n):
            gb = gd = 0.0
            for c in range(B.shape[1]):
                gb += game.M[i, a, c] * B[i, c]
                gd += game.M[i, a, c] * D[i, c]
            store.GB[i, a], store.GD[i, a] = gb, gd


@njit
def rebase_marked(s, par, store, net, game, mark):
    """:func:`lazy_rebase` for every row with ``mark[i] != 0`` (a no-op for the eager store)."""
    if par.lazy:
        for i in range(mark.size):
            if mark[i]:
                lazy_rebase(i, s, par, store, net, game)


@njit
def materialise_row(i, s, par, store, x, out):
    """Agent i's estimate vector at step ``s`` into ``out`` (W,)."""
    n = x.shape[1]
    if par.lazy:
        m = float(s - store.s0[i])
        for c in range(store.B.shape[1]):
            out[c] = store.B[i, c] + m * store.D[i, c]
        for a in range(n):
            out[i * n + a] = x[i, a]
    else:
        for c in range(store.X.shape[1]):
            out[c] = store.X[i, c]


@njit
def row_error2(i, s, par, store, net, x):
    """``||xh^i - x^i||^2`` (lazy: from the moments, clamped at 0)."""
    if par.lazy:
        n = x.shape[1]
        m = float(s - store.s0[i])
        mom = store.mom
        acc = mom[i, 3] - 2.0 * m * mom[i, 4] + m * m * mom[i, 2]
        own = 0.0
        for a in range(n):
            d = net.Xh[i, i * n + a] - x[i, a]
            own += d * d
        return max(acc + own, 0.0)
    return row_sqdist(net.Xh, i, store.X, i)


@njit
def all_errors(s, par, store, net, work):
    """``err2_i = ||xh^i - x^i||^2`` for every agent."""
    for i in range(work.err2.size):
        work.err2[i] = row_error2(i, s, par, store, net, work.x)


@njit
def advance_estimates(par, store, net):
    """One step of ``x^i_-i += -alpha dt S_i C_i`` (eager; the lazy store moves by ``s - s0``).

    Own blocks move too and are overwritten by the plant's strategies at the next read."""
    if not par.lazy:
        X = store.X
        for i in range(X.shape[0]):
            for c in range(X.shape[1]):
                X[i, c] += par.gain * net.C[i, c]


# ---- games and eq. dsur --------------------------------------------------------------------------
@njit
def game_gradient(s, par, game, store, work):
    """``grad_i = grad_{x_i} f_i(x_i, x^i_-i)`` of a compiled game, into ``work.grad``.

    Aggregative: ``lin_i x_i + quad_i x_i^2 + ws sum_j x^i_j + wq sum_j ||x^i_j||^2 + const_i``;
    linear: ``sum_j M_ij x^i_j + const_i`` (:class:`~robots_nash.model.games.GameForm`).
    """
    x, grad, wbuf = work.x, work.grad, work.wbuf
    N, n = x.shape
    for i in range(N):
        m = float(s - store.s0[i]) if par.lazy else 0.0
        if game.kind == GAME_LINEAR:
            for a in range(n):
                acc = game.const[i, a]
                if par.lazy:
                    acc += store.GB[i, a] + m * store.GD[i, a]
                    for b in range(n):
                        acc += game.M[i, a, i * n + b] * x[i, b]
                else:
                    for c in range(store.X.shape[1]):
                        acc += game.M[i, a, c] * store.X[i, c]
                grad[i, a] = acc
            continue
        sq = 0.0
        if par.lazy:
            own2 = 0.0
            for a in range(n):
                wbuf[a] = store.SB[i, a] + m * store.SD[i, a] + x[i, a]
                own2 += x[i, a] * x[i, a]
            mom = store.mom
            sq = mom[i, 0] + 2.0 * m * mom[i, 1] + m * m * mom[i, 2] + own2
        else:
            for a in range(n):
                wbuf[a] = 0.0
            for j in range(N):
                for a in range(n):
                    xe = store.X[i, j * n + a]
                    wbuf[a] += xe
                    sq += xe * xe
        for a in range(n):
            grad[i, a] = (game.lin[i] * x[i, a] + game.quad[i] * x[i, a] * x[i, a] + game.ws * wbuf[a]
                          + game.wq * sq + game.const[i, a])


@njit
def pull_control(i, w, par, game, work):
    """``u_i = w - s_i`` with ``s_i`` the selected element of ``beta_i d||x_i - c_i||``.

    Implicit (Moreau-Jean): ``s_i = proj_{beta_i B}((x_i - c_i + dt v_i) / dt^2 + w)``, which lands
    an agent held by its kink exactly on it; explicit: the subgradient at ``x_i`` (min-norm
    element ``grad_i - proj_{beta_i B}(grad_i)`` at the kink). ``w`` (n,) is the rest of the control.
    """
    x, v, grad, u, centers = work.x, work.v, work.grad, work.u, game.centers
    n, b, dt = w.size, game.beta[i], par.dt
    if par.explicit:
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
    """Eq. ``dsur``: ``u_i = -k v_i - g_i(x^i) - (alpha/k) R_i C_i``, then the overrides.

    ``g_i`` is the smooth gradient in ``work.grad`` plus the selected element of the pull
    (:func:`pull_control`); an agent with ``work.ov_mask[i]`` gets ``work.ov_u[i]`` instead.
    """
    x, v, w = work.x, work.v, work.wbuf
    N, n = x.shape
    kc = par.alpha / par.k
    for i in range(N):
        if work.ov_mask[i]:
            for a in range(n):
                work.u[i, a] = work.ov_u[i, a]
            continue
        for a in range(n):
            w[a] = -par.k * v[i, a] - work.grad[i, a] - kc * net.C[i, i * n + a]
        pull_control(i, w, par, game, work)


# ---- communication: eqs. der and eta ------------------------------------------------------------
@njit
def decide(s, scheme, net, work):
    """The agents that broadcast at step ``s`` into ``work.who``; returns how many.

    Continuous: all; periodic: all when ``s`` is a multiple of the period; event (eq. ``der``):
    ``m_i^2 ||xh^i - x^i||^2 >= dis_i + rho eta_i`` and ``||xh^i - x^i|| > 0``, with
    ``m_i^2 = beta_1 + beta_2 + 2 d_i``; static: the same without ``rho eta_i``.
    ``work.err2`` must hold this step's errors for the event rules.
    """
    N, nw = work.err2.size, 0
    if scheme.kind == SCHEME_CONTINUOUS or (scheme.kind == SCHEME_PERIODIC and s % scheme.period == 0):
        for i in range(N):
            work.who[nw] = i
            nw += 1
    elif scheme.kind == SCHEME_EVENT or scheme.kind == SCHEME_STATIC:
        for i in range(N):
            e2 = work.err2[i]
            thr = net.dis[i] + scheme.rho * scheme.eta[i] if scheme.kind == SCHEME_EVENT else net.dis[i]
            if scheme.m2[i] * e2 >= thr and e2 > 0.0:
                work.who[nw] = i
                nw += 1
    return nw


@njit
def eta_step(scheme, net, work):
    """Eq. ``eta`` over one step, exact for ``-b eta`` with the forcing held at the step start:
    ``eta_i <- e^{-b dt} eta_i + (1 - e^{-b dt}) / b (dis_i - m_i^2 ||xh^i - x^i||^2)``."""
    if scheme.kind == SCHEME_EVENT:
        for i in range(scheme.eta.size):
            scheme.eta[i] = scheme.decay * scheme.eta[i] + scheme.gain * (net.dis[i] - scheme.m2[i] * work.err2[i])


@njit
def broadcast_perfect(s, nw, par, net, store, work):
    """Broadcasters ``work.who[:nw]`` set ``xh^w = x^w``; update C, the edge terms, the disagreement.

    Few broadcasters in a large network: ``C += L[:, w] (x^w - xh^w)`` and the touched edge
    terms only (O(nw deg W)); otherwise a full recomputation (O(E W)). Marks in ``work.mark``
    the agents whose ``C_i`` changed.
    """
    N = net.Xh.shape[0]
    row, mark, who = work.row, work.mark, work.who
    full = N < par.incremental_min or nw > N // 4
    mark[:] = 0
    for q in range(nw):
        w = who[q]
        materialise_row(w, s, par, store, work.x, row)
        if full:
            net.Xh[w, :] = row
            continue
        for c in range(row.size):
            delta = row[c] - net.Xh[w, c]
            net.Xh[w, c] = row[c]
            row[c] = delta
        for p in range(net.colptr[w], net.colptr[w + 1]):
            r, a_rw = net.colrows[p], net.colvals[p]
            mark[r] = 1
            for c in range(row.size):
                net.C[r, c] += a_rw * row[c]
    if full:
        consensus_full(net)
        for e in range(net.ei.size):
            net.edge_sq[e] = row_sqdist(net.Xh, net.ei[e], net.Xh, net.ej[e])
        mark[:] = 1
    else:
        work.emark[:] = 0
        for q in range(nw):
            for p in range(net.inc_ptr[who[q]], net.inc_ptr[who[q] + 1]):
                work.emark[net.inc_edges[p]] = 1
        for e in range(net.ei.size):
            if work.emark[e]:
                net.edge_sq[e] = row_sqdist(net.Xh, net.ei[e], net.Xh, net.ej[e])
    disagreement(net)


@njit
def mix64(z):
    """The splitmix64 finaliser: a bijective hash of a uint64."""
    z = (z ^ (z >> _S30)) * _K1
    z = (z ^ (z >> _S27)) * _K2
    return z ^ (z >> _S31)


@njit
def fault_uniform(seed, step, edge, stream):
    """A uniform number in [0, 1) for message (``step``, ``edge``): stream 0 decides its loss,
    stream 1 its delay. Counter-based (``mix64(mix64(mix64(seed) + step) + 2 edge + stream)``,
    top 53 bits), so draws depend on nothing but the seed and the message."""
    h = mix64(mix64(mix64(seed) + np.uint64(step)) + np.uint64(2 * edge + stream))
    return float(h >> _S11) * _TWO53


@njit
def quantise(value, quantum):
    """``value`` rounded to the nearest multiple of ``quantum`` (ties to even; 0: unchanged)."""
    return value if quantum == 0.0 else np.rint(value / quantum) * quantum


@njit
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
    N, n = work.x.shape
    for i in range(N):
        for a in range(n):
            if plant.kind == PLANT_C_STEP:
                work.x[i, a] = (plant.P[i, a] - plant.offset[a]) / plant.scale
                work.v[i, a] = plant.V[i, a] / plant.scale
            else:
                work.x[i, a] = plant.P[i, a]
                work.v[i, a] = plant.V[i, a]
            if not par.lazy:
                store.X[i, i * n + a] = work.x[i, a]


@njit
def plant_step(par, plant, work):
    """Hold ``u`` over one step: the exact zero-order hold ``x += dt v + dt^2/2 u, v += dt u``
    (ideal), or ``ctrl = u`` and ``substeps`` calls of the C step (MuJoCo's ``mj_step``)."""
    N, n = work.u.shape
    if plant.kind == PLANT_C_STEP:
        for i in range(N):
            for a in range(n):
                plant.U[i, a] = work.u[i, a]
        for _ in range(plant.substeps):
            call_c_step(np.uint64(plant.step_fn), np.uint64(plant.model), np.uint64(plant.data))
    elif plant.kind == PLANT_IDEAL:
        h = 0.5 * par.dt * par.dt
        for i in range(N):
            for a in range(n):
                plant.U[i, a] = work.u[i, a]
                plant.P[i, a] += par.dt * plant.V[i, a] + h * work.u[i, a]
                plant.V[i, a] += par.dt * work.u[i, a]


@njit
def check_and_record(s, par, store, rec, work, ctr):
    """Record step ``s`` (positions every ``record_every``, estimates every ``est_every``, and
    the last step); False if a state is non-finite or beyond ``bound`` (then nothing is kept)."""
    x, v = work.x, work.v
    N, n = x.shape
    final = s == par.n_steps
    snap = s % par.est_every == 0 or final
    for i in range(N):
        for a in range(n):
            if not (abs(x[i, a]) <= par.bound and abs(v[i, a]) <= par.bound):
                return False
    if snap:
        e_r = ctr[_EST]
        for i in range(N):
            materialise_row(i, s, par, store, x, work.row)
            for c in range(work.row.size):
                rec.est_buf[e_r, i, c] = work.row[c]
                if not (abs(work.row[c]) <= par.bound):
                    return False
        rec.est_t[e_r] = s * par.dt
        ctr[_EST] = e_r + 1
    if s % par.record_every == 0 or final:
        r = ctr[_REC]
        rec.times[r] = s * par.dt
        rec.pos[r] = x
        rec.vel[r] = v
        ctr[_REC] = r + 1
    rec.last_x[:] = x
    rec.last_v[:] = v
    return True


@njit
def log_events(s, nw, par, rec, work, ctr):
    """Append this step's broadcasters to the event log and the per-agent counts."""
    for q in range(nw):
        work.counts[work.who[q]] += 1
        if not par.every_step:
            rec.ev_s[ctr[_EVENTS]] = s
            rec.ev_a[ctr[_EVENTS]] = work.who[q]
            ctr[_EVENTS] += 1
