"""Compiled (numba) kernels for the simulation loop: eq. ``dsur``, eqs. ``eta`` / ``der``.

The same step as :func:`robots_nash.simulate.simulate`'s numpy loop (see its module
docstring for the order of operations), written as plain loops over agents, edges and
estimate entries and compiled once with numba (``cache=True``: later processes load the
machine code from ``__pycache__``). :func:`run_steps` advances many steps per call, so
there is no Python work per step at all; the plant is advanced inside the same loop,
either exactly (the ideal zero-order hold) or by calling a C function ``f(model, data)``
given by address (MuJoCo's ``mj_step``, supplied by :mod:`robots_nash.mujoco_plant`;
nothing here imports MuJoCo).

Estimate arrays are seen as (N, N n): row i is agent i's estimate vector ``x^i``, its own
block ``x^i_i`` at columns ``i n .. i n + n - 1``. Two stores, as in
:mod:`robots_nash.estimates`: *eager* keeps ``X`` and adds ``-alpha dt C`` every step;
*lazy* keeps anchors ``B``, drifts ``D`` and per-row moments, so a step costs O(N n) plus
O(deg N n) per broadcaster.

Game kinds (``GAME_*``): the gradient of an aggregative game written as
``lin_i x_i + quad_i x_i**2 + ws sum_j x^i_j + wq sum_j ||x^i_j||^2 + const_i``
(Cournot, coverage), or a linear one ``sum_j M_ij x^i_j + q_i`` (quadratic games).
"""
from __future__ import annotations

import numpy as np

try:  # numba is a dependency, but the numpy loop must keep working without it
    import numba
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic
    NUMBA_ERROR = ""
except Exception as exc:  # pragma: no cover - exercised only without numba
    numba = None
    NUMBA_ERROR = f"{type(exc).__name__}: {exc}"

GAME_AGGREGATIVE, GAME_LINEAR = 0, 1
SCHEME_CONTINUOUS, SCHEME_PERIODIC, SCHEME_EVENT, SCHEME_STATIC = 0, 1, 2, 3
PLANT_IDEAL, PLANT_C_STEP = 0, 1
RUNNING, FINISHED, DIVERGED, EVENTS_FULL = 0, 1, 2, 3

#: Layout of the float parameter vector passed to :func:`run_steps`.
F_K, F_ALPHA, F_DT, F_GAIN, F_RHO, F_DECAY, F_ETA_GAIN, F_BOUND, F_SCALE, F_WS, F_WQ = range(11)
#: Layout of the int parameter vector.
(I_N, I_DIM, I_GAME, I_SCHEME, I_PERIOD, I_EXPLICIT, I_LAZY, I_PLANT, I_NSUB, I_RECORD_EVERY,
 I_EST_EVERY, I_N_STEPS, I_INCREMENTAL_MIN, I_EVERY_STEP) = range(14)
#: Layout of the counters (read and written by :func:`run_steps`).
C_STEP, C_REC, C_EST, C_EVENTS, C_STATUS = range(5)


if numba is not None:
    def njit(f):
        """numba.njit with IEEE float semantics (as numpy), cached in ``__pycache__`` when
        a writable cache location exists (otherwise compiled once per process)."""
        try:
            return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(f)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return numba.njit(cache=False, nogil=True, fastmath=False, error_model="numpy")(f)

    @intrinsic
    def _call_c(typingctx, fptr, a, b):
        """Call ``void f(void *a, void *b)`` given the three addresses (as integers)."""
        sig = types.void(types.uintp, types.uintp, types.uintp)

        def codegen(context, builder, signature, args):
            fp, pa, pb = args
            i8p = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [i8p, i8p])
            f = builder.inttoptr(fp, fnty.as_pointer())
            builder.call(f, [builder.inttoptr(pa, i8p), builder.inttoptr(pb, i8p)])
            return context.get_dummy_value()

        return sig, codegen
else:  # pragma: no cover
    def njit(f):
        return f


@njit
def consensus_full(indptr, indices, data, Xh, C):
    """``C = L @ Xh`` for CSR ``L`` (N, N) and ``Xh``, ``C`` (N, N n)."""
    N, W = Xh.shape
    for i in range(N):
        for c in range(W):
            C[i, c] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j, a = indices[p], data[p]
            for c in range(W):
                C[i, c] += a * Xh[j, c]


@njit
def row_sqdist(A, i, B, j):
    """``||A[i] - B[j]||^2`` for two (., W) arrays."""
    acc = 0.0
    for c in range(A.shape[1]):
        d = A[i, c] - B[j, c]
        acc += d * d
    return acc


@njit
def edge_term(ei, ej, e, Xh):
    """``||xh^i - xh^j||^2`` for directed edge ``e = (i, j)``."""
    return row_sqdist(Xh, ei[e], Xh, ej[e])


@njit
def disagreement(ei, aij, edge_sq, dis):
    """``dis_i = (1/2) sum_j a_ij ||xh^i - xh^j||^2`` from the per-edge terms."""
    dis[:] = 0.0
    for e in range(ei.size):
        dis[ei[e]] += aij[e] * edge_sq[e]
    for i in range(dis.size):
        dis[i] *= 0.5


@njit
def lazy_rebase(i, s, g, B, D, s0, C, Xh, SB, SD, mom, GB, GD, M, dim, linear):
    """Re-anchor row ``i`` at step ``s`` with drift ``g C_i`` (own block 0); refresh moments.

    ``mom[i] = (BB, BD, DD, p, q)``: ``sum B^2, sum B D, sum D^2, sum E^2, sum E D`` with
    ``E = xh^i - B_i`` off the own block.
    """
    N = B.shape[0]
    m = float(s - s0[i])
    BB = BD = DD = P = Q = 0.0
    for a in range(dim):
        SB[i, a] = 0.0
        SD[i, a] = 0.0
    for j in range(N):  # nested (j, a) loops: no integer division per entry
        base = j * dim
        if j == i:
            for a in range(dim):
                B[i, base + a] = 0.0
                D[i, base + a] = 0.0
            continue
        for a in range(dim):
            c = base + a
            b = B[i, c] + m * D[i, c]
            d = g * C[i, c]
            e = Xh[i, c] - b
            B[i, c] = b
            D[i, c] = d
            SB[i, a] += b
            SD[i, a] += d
            BB += b * b
            BD += b * d
            DD += d * d
            P += e * e
            Q += e * d
    s0[i] = s
    mom[i, 0], mom[i, 1], mom[i, 2], mom[i, 3], mom[i, 4] = BB, BD, DD, P, Q
    if linear:
        for a in range(dim):
            gb = gd = 0.0
            for c in range(B.shape[1]):
                gb += M[i, a, c] * B[i, c]
                gd += M[i, a, c] * D[i, c]
            GB[i, a], GD[i, a] = gb, gd


@njit
def materialise_row(i, s, lazy, X, B, D, s0, x, dim, out):
    """Agent i's estimate vector at step ``s`` into ``out`` (N n,)."""
    if lazy:
        m = float(s - s0[i])
        for c in range(B.shape[1]):
            out[c] = B[i, c] + m * D[i, c]
        for a in range(dim):
            out[i * dim + a] = x[i, a]
    else:
        for c in range(X.shape[1]):
            out[c] = X[i, c]


@njit
def row_error2(i, s, lazy, X, s0, Xh, x, mom, dim):
    """``||xh^i - x^i||^2`` (lazy: from the moments, clamped at 0)."""
    if lazy:
        m = float(s - s0[i])
        acc = mom[i, 3] - 2.0 * m * mom[i, 4] + m * m * mom[i, 2]
        own = 0.0
        for a in range(dim):
            d = Xh[i, i * dim + a] - x[i, a]
            own += d * d
        return max(acc + own, 0.0)
    return row_sqdist(Xh, i, X, i)


@njit
def pull_control(i, w, x, v, centers, beta, dt, explicit, grad, u):
    """``u_i = w - s_i`` with ``s_i`` the selected element of ``beta_i d||x_i - c_i||``.

    Implicit (Moreau-Jean, :meth:`Game.implicit_pull`) or explicit (min-norm at the kink,
    :meth:`Game.select_subgradient`) selection for agent ``i``; ``w`` (n,) is the rest of
    the control. Rows are indexed, never sliced (a view per agent costs reference counting).
    """
    n = w.size
    b = beta[i]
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
def run_steps(s_end, fp, ip, ctr,
              lin, quad, const, M, beta, centers,
              indptr, indices, ldata, colptr, colrows, colvals, ei, ej, aij, inc_ptr, inc_edges,
              m2, eta, err2,
              P, V, U, offset, c_fn, c_model, c_data,
              X, B, D, s0, SB, SD, mom, GB, GD,
              Xh, C, edge_sq, dis,
              times, pos, vel, est_t, est_buf, ev_s, ev_a, last_x, last_v,
              x, v, grad, wbuf, row, mark, emark, who):
    """Advance the loop from step ``ctr[C_STEP]`` up to (not including) ``s_end``.

    Parameters (all arrays C-contiguous float64 unless said; N agents, n = dim, W = N n,
    E directed edges; :func:`robots_nash.fastloop.run` packs them)
    ----------
    s_end : int
    fp, ip : (11,) float and (14,) int64 parameters, layouts ``F_*`` and ``I_*``
        (gains k, alpha in 1/s; dt in s; the divergence bound; scheme and game kinds...).
    ctr : (5,) int64
        Counters, layout ``C_*`` (step, records, snapshots, events, status); updated.
    lin, quad : (N,); const : (N, n); M : (N, n, W) or (1, 1, 1); beta : (N,); centers : (N, n)
        Game coefficients (module docstring) and the nonsmooth pulls ``beta_i ||x_i - c_i||``.
    indptr, indices, ldata / colptr, colrows, colvals
        The Laplacian in CSR and CSC form (int64 index arrays).
    ei, ej : (E,) int64; aij : (E,); inc_ptr, inc_edges : int64
        Directed edges and the edges incident to each agent.
    m2 : (N,) trigger weights ``beta_1 + beta_2 + 2 d_i``; eta : (N,); err2 : (N,)
    P, V, U : (N, n)
        The plant's live position, velocity and control buffers; ``offset`` (n,);
        ``c_fn, c_model, c_data``: addresses for ``PLANT_C_STEP``.
    X : (N, W) eager estimates, or B, D : (N, W) anchors and drifts, s0 : (N,) int64 anchor
        steps, SB, SD, GB, GD : (N, n), mom : (N, 5) moments (lazy store).
    Xh, C : (N, W) broadcast values and consensus terms; edge_sq : (E,); dis : (N,)
    times, pos, vel, est_t, est_buf, ev_s, ev_a, last_x, last_v
        The record buffers (preallocated by the simulator; event buffers int64).
    x, v, grad, wbuf, row, mark, emark, who
        Work arrays.

    Returns
    -------
    int
        ``RUNNING`` (reached ``s_end``), ``FINISHED``, ``DIVERGED`` or ``EVENTS_FULL`` (grow
        ``ev_s`` / ``ev_a`` and call again). All state lives in the arrays, so a call
        resumes where the previous one stopped.
    """
    N, n = ip[I_N], ip[I_DIM]
    k, alpha, dt, g = fp[F_K], fp[F_ALPHA], fp[F_DT], fp[F_GAIN]
    bound, scale = fp[F_BOUND], fp[F_SCALE]
    scheme, lazy, linear = ip[I_SCHEME], ip[I_LAZY] != 0, ip[I_GAME] == GAME_LINEAR
    n_steps = ip[I_N_STEPS]
    kc = alpha / k
    s = ctr[C_STEP]
    while s < s_end:
        # 1. read the plant; own estimates are the true strategies
        for i in range(N):
            for a in range(n):
                if ip[I_PLANT] == PLANT_C_STEP:
                    x[i, a] = (P[i, a] - offset[a]) / scale
                    v[i, a] = V[i, a] / scale
                else:
                    x[i, a] = P[i, a]
                    v[i, a] = V[i, a]
                if not lazy:
                    X[i, i * n + a] = x[i, a]
        # 2. communication
        if s > 0:
            if ip[I_EVERY_STEP] == 0 and ctr[C_EVENTS] + N > ev_s.size:
                ctr[C_STEP] = s
                return EVENTS_FULL
            nw = 0
            if scheme == SCHEME_CONTINUOUS or (scheme == SCHEME_PERIODIC and s % ip[I_PERIOD] == 0):
                for i in range(N):
                    who[nw] = i
                    nw += 1
            elif scheme == SCHEME_EVENT or scheme == SCHEME_STATIC:
                for i in range(N):
                    e2 = row_error2(i, s, lazy, X, s0, Xh, x, mom, n)
                    err2[i] = e2
                    thr = dis[i] + fp[F_RHO] * eta[i] if scheme == SCHEME_EVENT else dis[i]
                    if m2[i] * e2 >= thr and e2 > 0.0:
                        who[nw] = i
                        nw += 1
            if nw > 0:
                full = N < ip[I_INCREMENTAL_MIN] or nw > N // 4
                mark[:] = 0
                for q in range(nw):
                    w = who[q]
                    materialise_row(w, s, lazy, X, B, D, s0, x, n, row)
                    if full:
                        Xh[w, :] = row
                    else:
                        for c in range(row.size):
                            delta = row[c] - Xh[w, c]
                            Xh[w, c] = row[c]
                            row[c] = delta
                        for p in range(colptr[w], colptr[w + 1]):
                            r, a_rw = colrows[p], colvals[p]
                            mark[r] = 1
                            for c in range(row.size):
                                C[r, c] += a_rw * row[c]
                if full:
                    consensus_full(indptr, indices, ldata, Xh, C)
                    for e in range(ei.size):
                        edge_sq[e] = edge_term(ei, ej, e, Xh)
                    mark[:] = 1
                else:
                    emark[:] = 0
                    for q in range(nw):
                        w = who[q]
                        for p in range(inc_ptr[w], inc_ptr[w + 1]):
                            emark[inc_edges[p]] = 1
                    for e in range(ei.size):
                        if emark[e]:
                            edge_sq[e] = edge_term(ei, ej, e, Xh)
                disagreement(ei, aij, edge_sq, dis)
                if lazy:
                    for i in range(N):
                        if mark[i]:
                            lazy_rebase(i, s, g, B, D, s0, C, Xh, SB, SD, mom, GB, GD, M, n, linear)
                if scheme == SCHEME_EVENT or scheme == SCHEME_STATIC:
                    for q in range(nw):
                        err2[who[q]] = row_error2(who[q], s, lazy, X, s0, Xh, x, mom, n)
                if ip[I_EVERY_STEP] == 0:
                    for q in range(nw):
                        ev_s[ctr[C_EVENTS]] = s
                        ev_a[ctr[C_EVENTS]] = who[q]
                        ctr[C_EVENTS] += 1
        # 3. check, then record (a diverged state is reported, never recorded)
        final = s == n_steps
        snap = s % ip[I_EST_EVERY] == 0 or final
        bad = False
        for i in range(N):
            for a in range(n):
                if not (abs(x[i, a]) <= bound and abs(v[i, a]) <= bound):
                    bad = True
        if snap and not bad:
            e_r = ctr[C_EST]
            for i in range(N):
                materialise_row(i, s, lazy, X, B, D, s0, x, n, row)
                for c in range(row.size):
                    est_buf[e_r, i, c] = row[c]
                    if not (abs(row[c]) <= bound):
                        bad = True
        if bad:
            ctr[C_STEP] = s
            return DIVERGED
        if s % ip[I_RECORD_EVERY] == 0 or final:
            r = ctr[C_REC]
            times[r] = s * dt
            pos[r] = x
            vel[r] = v
            ctr[C_REC] = r + 1
        if snap:
            est_t[ctr[C_EST]] = s * dt
            ctr[C_EST] += 1
        last_x[:] = x
        last_v[:] = v
        if final:
            ctr[C_STEP] = s
            return FINISHED
        # 4. rule (eq. dsur), estimates, eq. eta, plant
        for i in range(N):
            if linear:
                for a in range(n):
                    acc = const[i, a]
                    if lazy:
                        m = float(s - s0[i])
                        acc += GB[i, a] + m * GD[i, a]
                        for b in range(n):
                            acc += M[i, a, i * n + b] * x[i, b]
                    else:
                        for c in range(X.shape[1]):
                            acc += M[i, a, c] * X[i, c]
                    grad[i, a] = acc
            else:
                sq = 0.0
                for a in range(n):
                    wbuf[a] = 0.0
                if lazy:
                    m = float(s - s0[i])
                    own2 = 0.0
                    for a in range(n):
                        wbuf[a] = SB[i, a] + m * SD[i, a] + x[i, a]
                        own2 += x[i, a] * x[i, a]
                    sq = mom[i, 0] + 2.0 * m * mom[i, 1] + m * m * mom[i, 2] + own2
                else:
                    for j in range(N):
                        for a in range(n):
                            xe = X[i, j * n + a]
                            wbuf[a] += xe
                            sq += xe * xe
                for a in range(n):
                    grad[i, a] = (lin[i] * x[i, a] + quad[i] * x[i, a] * x[i, a] + fp[F_WS] * wbuf[a]
                                  + fp[F_WQ] * sq + const[i, a])
            for a in range(n):
                wbuf[a] = -k * v[i, a] - grad[i, a] - kc * C[i, i * n + a]
            pull_control(i, wbuf, x, v, centers, beta, dt, ip[I_EXPLICIT] != 0, grad, U)
        if not lazy:
            for i in range(N):
                for c in range(X.shape[1]):
                    X[i, c] += g * C[i, c]
        if scheme == SCHEME_EVENT:
            for i in range(N):
                eta[i] = fp[F_DECAY] * eta[i] + fp[F_ETA_GAIN] * (dis[i] - m2[i] * err2[i])
        if ip[I_PLANT] == PLANT_C_STEP:
            for _ in range(ip[I_NSUB]):
                _call_c(c_fn, c_model, c_data)
        else:
            h = 0.5 * dt * dt
            for i in range(N):
                for a in range(n):
                    P[i, a] += dt * V[i, a] + h * U[i, a]
                    V[i, a] += dt * U[i, a]
        s += 1
    ctr[C_STEP] = s
    return RUNNING


@njit
def lazy_rebase_all(s, g, B, D, s0, C, Xh, SB, SD, mom, GB, GD, M, dim, linear):
    """:func:`lazy_rebase` for every row (the start of a run)."""
    for i in range(B.shape[0]):
        lazy_rebase(i, s, g, B, D, s0, C, Xh, SB, SD, mom, GB, GD, M, dim, linear)
