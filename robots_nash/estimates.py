"""Storage of the estimate array ``x^i_j`` (N, N, n) and the quantities the loop reads from it.

Between two changes of agent i's consensus term ``C_i = sum_j a_ij (xh^i - xh^j)`` (which
happen only when i or a neighbour broadcasts), eq. ``dsur`` moves i's estimates along a
straight line: ``x^i_-i(s) = B_i + (s - s_i) D_i`` with ``D_i = -alpha dt S_i C_i``. Two
stores share one interface:

* :class:`EagerEstimates` keeps the array materialised and adds ``D`` every step: a few
  numpy calls per step, best for small networks.
* :class:`LazyEstimates` keeps anchors ``B``, drifts ``D`` and per-row moments, so a step
  costs O(N n): the trigger error ``||xh^i - x^i||^2``, the row sums (coverage) and row
  sums of squares (Cournot) are quadratic polynomials in the steps since the anchor. Rows
  are re-anchored only when their ``C_i`` changes; the full array is materialised only for
  snapshots. Best for large networks of aggregative games.

Own entries ``x^i_i`` are the plant's strategies, passed in each step.
"""
from __future__ import annotations

import numpy as np

from .games import Game, own_entries


class EagerEstimates:
    """Materialised estimates (see the module docstring)."""

    def __init__(self, X0: np.ndarray, step_gain: float):
        self.X = X0.copy()
        self._own = own_entries(self.X)
        self.g = step_gain
        self._buf = np.empty_like(self.X)

    def set_own(self, x: np.ndarray, s: int) -> None:
        self._own[...] = x

    def full(self, s: int) -> np.ndarray:
        """The estimate array at step ``s`` (a view: copy before keeping)."""
        return self.X

    def rows(self, who: np.ndarray, s: int) -> np.ndarray:
        return self.X[who]

    def err2(self, Xhat: np.ndarray, s: int) -> np.ndarray:
        """``||xh^i - x^i||^2`` per agent, shape (N,)."""
        np.subtract(Xhat, self.X, out=self._buf)
        e = self._buf.reshape(self.X.shape[0], -1)
        return np.einsum("ij,ij->i", e, e)

    def err2_rows(self, Xhat: np.ndarray, who: np.ndarray, s: int) -> np.ndarray:
        """:meth:`err2` for agents ``who`` only."""
        e = (Xhat[who] - self.X[who]).reshape(who.size, -1)
        return np.einsum("ij,ij->i", e, e)

    def gradient(self, game: Game, s: int) -> np.ndarray:
        return game.smooth_gradient(self.X)

    def rebase(self, rows, C: np.ndarray, Xhat: np.ndarray, s: int) -> None:
        """``C`` changed on ``rows``: nothing to do, :meth:`advance` reads ``C`` every step."""

    def advance(self, C: np.ndarray) -> None:
        """One step of ``x^i_-i += -alpha dt S_i C_i`` (own entries are reset by set_own)."""
        np.multiply(C, self.g, out=self._buf)
        self.X += self._buf


class LazyEstimates:
    """Anchors + drifts + moments (see the module docstring)."""

    def __init__(self, X0: np.ndarray, step_gain: float):
        N, _, n = X0.shape
        self.N, self.n, self.g = N, n, step_gain
        self.x = own_entries(X0).copy()
        self.B = X0.copy()
        own_entries(self.B)[...] = 0.0
        self.D = np.zeros_like(X0)
        self.s0 = np.zeros(N, dtype=np.int64)
        z = np.zeros(N)
        self.SB, self.SD = self.B.sum(axis=1), np.zeros((N, n))
        self.BB, self.BD, self.DD = np.einsum("ijk,ijk->i", self.B, self.B), z.copy(), z.copy()
        self.p, self.q = z.copy(), z.copy()
        self._all = np.arange(N)

    def set_own(self, x: np.ndarray, s: int) -> None:
        self.x[...] = x

    def _m(self, s: int) -> np.ndarray:
        return (s - self.s0).astype(float)

    def rows(self, who: np.ndarray, s: int) -> np.ndarray:
        """Materialised estimate vectors of agents ``who`` at step ``s``: (len(who), N, n)."""
        m = self._m(s)[who]
        X = self.B[who] + m[:, None, None] * self.D[who]
        X[np.arange(who.size), who] = self.x[who]
        return X

    def full(self, s: int) -> np.ndarray:
        return self.rows(self._all, s)

    def err2(self, Xhat: np.ndarray, s: int) -> np.ndarray:
        """``||xh^i - x^i||^2 = p - 2 m q + m^2 ||D_i||^2 + ||xh^i_i - x_i||^2`` (clamped >= 0)."""
        m = self._m(s)
        d = own_entries(Xhat) - self.x
        out = self.p - 2.0 * m * self.q + m * m * self.DD + np.einsum("ij,ij->i", d, d)
        return np.maximum(out, 0.0)

    def err2_rows(self, Xhat: np.ndarray, who: np.ndarray, s: int) -> np.ndarray:
        """:meth:`err2` for agents ``who`` only."""
        return self.err2(Xhat, s)[who]

    def row_sums(self, s: int) -> np.ndarray:
        """``sum_j x^i_j`` per agent (own entry included), shape (N, n)."""
        return self.SB + self._m(s)[:, None] * self.SD + self.x

    def row_sums_of_squares(self, s: int) -> np.ndarray:
        """``sum_j ||x^i_j||^2`` per agent (own entry included), shape (N,)."""
        m = self._m(s)
        return self.BB + 2.0 * m * self.BD + m * m * self.DD + np.einsum("ij,ij->i", self.x, self.x)

    def gradient(self, game: Game, s: int) -> np.ndarray:
        if game.aggregate == "sum":
            return game.gradient_from_aggregate(self.x, self.row_sums(s))
        if game.aggregate == "sumsq":
            return game.gradient_from_aggregate(self.x, self.row_sums_of_squares(s))
        return game.smooth_gradient(self.full(s))

    def rebase(self, rows, C: np.ndarray, Xhat: np.ndarray, s: int) -> None:
        """Re-anchor ``rows`` at step ``s`` with the new drifts ``g C[rows]``; refresh moments."""
        rows = self._all if rows is None else rows
        m = self._m(s)[rows]
        B = self.B[rows] + m[:, None, None] * self.D[rows]
        D = self.g * C[rows]
        k = np.arange(rows.size)
        D[k, rows] = 0.0
        E = Xhat[rows] - B
        E[k, rows] = 0.0
        self.B[rows], self.D[rows], self.s0[rows] = B, D, s
        self.SB[rows] = np.einsum("rjk->rk", B)
        self.SD[rows] = np.einsum("rjk->rk", D)
        self.BB[rows] = np.einsum("rjk,rjk->r", B, B)
        self.BD[rows] = np.einsum("rjk,rjk->r", B, D)
        self.DD[rows] = np.einsum("rjk,rjk->r", D, D)
        self.p[rows] = np.einsum("rjk,rjk->r", E, E)
        self.q[rows] = np.einsum("rjk,rjk->r", E, D)

    def advance(self, C: np.ndarray) -> None:
        """Nothing: time enters through ``s - s_i``."""
