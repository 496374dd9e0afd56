"""The control: the games' gradients, the kink selection, eq. ``dsur`` and the safety filter, compiled.

:func:`game_gradient` evaluates a compiled game's smooth gradient at every agent's estimates
(:class:`~robots_nash.model.games.GameForm`); :func:`kink_selection` selects the element of
the pull's subdifferential ``beta_i d||x_i - c_i||``; :func:`control` is eq. ``dsur`` with the
control overrides; :func:`safety_filter` hands the control to the barrier-certificate filter.
"""
from __future__ import annotations

import numpy as np

from ...model.compiled import njit_inline
from ...model.games import GAME_LINEAR
from ...model.safety import filter_controls
from ..forms import Counter

__all__ = ["agent_control", "control", "game_gradient", "kink_selection", "row_gradient", "safety_filter"]

_REC = Counter.REC


# The phases take a form's arrays out once (``game.lin``...), outside their loops over agents, and
# hand them to the per-agent helpers: each access of an array inside a form costs a reference count
# (an atomic increment and decrement), which at N = 5 made the gradient phase 1.0 us instead of 0.12.
@njit_inline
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
def kink_selection(i, w, x, v, centers, beta, dt, explicit, grad, u):
    """The kink selection: ``u_i = w - s_i`` with ``s_i`` the selected element of ``beta_i d||x_i - c_i||``.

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


@njit_inline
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
    (:func:`kink_selection`); ``C[i]`` (W,) is the agent's consensus term, ``w`` (n,) scratch.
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
    kink_selection(i, w, x, v, centers, beta, par.dt, par.explicit, grad, u)


@njit_inline
def safety_filter(saf, work, ctr):
    """The safety filter (:mod:`robots_nash.model.safety`) on this step's control ``work.u``, in place.

    Robots sense their neighbours' *physical* positions and velocities (``work.x``, ``work.v``,
    read from the plant), not the communicated estimates. The largest correction of each robot
    goes to the correction record of the last recorded step (``ctr[REC] - 1``).
    """
    filter_controls(work.x, work.v, work.u, saf, ctr[_REC] - 1)
