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

from ..errors import ParameterError, check_positive
from .games import Game
from .graphs import Graph

__all__ = ["StrategyRule"]


class StrategyRule:
    """The parameters of eq. ``dsur`` for a game on a graph, validated once.

    The rule itself is computed in the one loop (:func:`robots_nash.sim.phases.control`);
    this object checks the gains and the kink selection and holds the Laplacian's columns.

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
        ``"implicit"`` (default, needs ``dt_s``): the chattering-free implicit-Euler
        selection. ``"explicit"``: the subgradient at the current point (min-norm element at
        the kink); agents held by a kink then chatter around it with an amplitude that grows
        with ``dt``. Both are computed in :func:`robots_nash.sim.phases.kink_selection`.
    dt_s : float, optional
        Control step (s), required for ``kink="implicit"``.
    """

    def __init__(self, game: Game, graph: Graph, k: float, alpha: float,
                 kink: str = "implicit", dt_s: float | None = None):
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
        Lc = graph.laplacian_sparse.tocsc()
        #: Column j of L in CSC form: the rows and weights that agent j's broadcast touches.
        self.col_ptr, self.col_rows, self.col_vals = Lc.indptr, Lc.indices, Lc.data
