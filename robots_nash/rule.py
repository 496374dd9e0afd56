"""The distributed strategy-updating rule, eq. ``csur`` and eq. ``dsur``.

For agent i (``R_i`` picks block i of an estimate vector, ``S_i`` all the others)::

    x_i'      = v_i
    v_i'      = -k v_i - g_i(x_i, x^i_-i) - (alpha/k) R_i sum_j a_ij (xh^i - xh^j)     (dsur)
    x^i_-i'   = -alpha S_i sum_j a_ij (xh^i - xh^j)

with ``xh`` the last *broadcast* estimate vectors; under continuous communication
``xh = x`` and this is eq. ``csur``. ``g_i`` is evaluated at agent i's own estimate vector.
Agent i's update reads only its own state (``x_i, v_i, x^i``), its own broadcast
``xh^i`` and its neighbours' broadcasts ``xh^j`` (``a_ij > 0``): the consensus sum is
``(L xh)_i`` and row i of ``L`` is nonzero only on i and its neighbours.
"""
from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .games import Game, own_entries
from .graphs import Graph


def gather_ranges(ptr: np.ndarray, values: np.ndarray, who: np.ndarray) -> np.ndarray:
    """``concatenate([values[ptr[j]:ptr[j + 1]] for j in who])`` without a Python loop."""
    starts, ends = ptr[who], ptr[who + 1]
    lens = ends - starts
    total = int(lens.sum())
    if total == 0:
        return values[:0]
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    return values[offsets + np.arange(total)]


def check_positive(name: str, value, what: str = "> 0") -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise ParameterError."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"a number {what}", value) from None
    if not (np.isfinite(f) and f > 0):
        raise ParameterError(name, f"a finite number {what}", value)
    return f


class StrategyRule:
    """Eq. ``dsur`` for all agents at once.

    Parameters
    ----------
    game : Game
        Gives ``g_i`` (its documented subgradient selection).
    graph : Graph
        Gives the weights ``a_ij``.
    k : float
        Damping gain ``k > 0`` (1/s).
    alpha : float
        Consensus gain ``alpha > 0`` (1/s).
    kink : {"implicit", "explicit"}
        How the subgradient of the nonsmooth pull is selected in the sampled loop.
        ``"implicit"`` (default, needs ``dt_s``): :meth:`Game.implicit_pull`, the
        chattering-free implicit-Euler selection. ``"explicit"``: the subgradient at the
        current point (min-norm element at the kink, :meth:`Game.subgradient`); agents
        held by a kink then chatter around it with an amplitude that grows with ``dt``.
    dt_s : float, optional
        Control step (s), required for ``kink="implicit"``.
    """

    #: Above this N the consensus product uses scipy.sparse; below, dense BLAS is faster.
    sparse_threshold = 48

    def __init__(self, game: Game, graph: Graph, k: float, alpha: float,
                 kink: str = "explicit", dt_s: float | None = None):
        if graph.n_agents != game.n_agents:
            raise ParameterError("graph", f"{game.n_agents} agents (the game's N)",
                                 f"{graph.n_agents} agents")
        self.game, self.graph = game, graph
        self.k = check_positive("k", k)
        self.alpha = check_positive("alpha", alpha)
        self.n_agents, self.dim = game.n_agents, game.dim
        if kink not in ("implicit", "explicit"):
            raise ParameterError("kink", "'implicit' or 'explicit'", kink)
        if kink == "implicit":
            self.dt_s = check_positive("dt_s", dt_s)
        self.kink = kink
        self._idx = np.arange(self.n_agents)
        sparse = self.n_agents > self.sparse_threshold
        self._L = graph.laplacian_sparse if sparse else graph.laplacian
        Lc = graph.laplacian_sparse.tocsc()
        #: Column j of L in CSC form: the rows and weights that agent j's broadcast touches.
        self.col_ptr, self.col_rows, self.col_vals = Lc.indptr, Lc.indices, Lc.data

    def consensus(self, Xhat: np.ndarray) -> np.ndarray:
        """``C[i] = sum_j a_ij (xh^i - xh^j) = (L xh)_i``, shape (N, N, n).

        One sparse (or small dense) product ``L @ xh``: O(E N n) work, never N^3.
        """
        N = self.n_agents
        return (self._L @ Xhat.reshape(N, -1)).reshape(Xhat.shape)

    def update_consensus(self, C: np.ndarray, who: np.ndarray, delta: np.ndarray) -> None:
        """In place: ``C += L[:, who] @ delta`` after agents ``who`` changed ``xh`` by ``delta``.

        ``delta`` has shape (len(who), N, n). Costs O(len(who) * degree * N n) instead of a
        full product; the simulator uses it when few agents broadcast at once.
        """
        N = self.n_agents
        D = delta.reshape(len(who), -1)
        ptr = self.col_ptr
        rows = gather_ranges(ptr, self.col_rows, who)
        vals = gather_ranges(ptr, self.col_vals, who)
        w = np.repeat(np.arange(len(who)), ptr[who + 1] - ptr[who])
        order = np.argsort(rows, kind="stable")
        rows, contrib = rows[order], vals[order, None] * D[w[order]]
        first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])  # segments of equal rows
        C.reshape(N, -1)[rows[first]] += np.add.reduceat(contrib, first, axis=0)

    def affected_rows(self, who: np.ndarray) -> np.ndarray:
        """Agents whose consensus term depends on the broadcasts of ``who`` (them and their
        neighbours: the supports of columns ``who`` of L), sorted and unique."""
        return np.unique(gather_ranges(self.col_ptr, self.col_rows, who))

    def control(self, v: np.ndarray, X: np.ndarray, C: np.ndarray) -> np.ndarray:
        """``u_i = -k v_i - g_i(x^i) - (alpha/k) R_i C[i]``, shape (N, n).

        Parameters
        ----------
        v : (N, n) velocities. X : (N, N, n) estimates with ``X[i, i] = x_i``.
        C : (N, N, n) consensus terms from :meth:`consensus`.
        """
        return self.control_from(v, own_entries(X), self.game.smooth_gradient(X), own_entries(C))

    def control_from(self, v: np.ndarray, x: np.ndarray, grad: np.ndarray, c_own: np.ndarray) -> np.ndarray:
        """:meth:`control` from precomputed pieces: ``x`` (N, n) strategies, ``grad`` (N, n)
        smooth gradients at each agent's estimate vector, ``c_own`` (N, n) = ``R_i C_i``."""
        w = -self.k * v - grad - (self.alpha / self.k) * c_own
        if self.kink == "explicit":
            return w - (self.game.select_subgradient(x, grad) - grad)
        return w - self.game.implicit_pull(x, v, w, self.dt_s)

    def estimate_rate(self, C: np.ndarray) -> np.ndarray:
        """``d/dt x^i_-i = -alpha S_i C[i]``; own blocks are 0. Shape (N, N, n)."""
        rate = -self.alpha * C
        rate[self._idx, self._idx] = 0.0
        return rate
