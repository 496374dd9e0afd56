"""Nash equilibrium solver, independent of the dynamics.

Forward-backward (proximal-gradient) splitting on the pseudo-gradient::

    x <- prox_{s h}(x - s grad f(x)),   h_i = beta_i ||x_i - c_i||,

which converges linearly for a strongly monotone, Lipschitz smooth pseudo-gradient when
``s < 2 w / theta^2``; the step is halved automatically when an iteration fails to
contract. The prox is block soft-thresholding, so an equilibrium that sits exactly on a
kink (``x_i* = c_i``) is reached exactly, not approached. The result carries a residual
certificate: ``dist(0, partial_{x_i} J_i(x*))`` for every agent.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RobotsNashError
from .games import Game

__all__ = ["NashResult", "solve_nash"]


@dataclass
class NashResult:
    """Output of :func:`solve_nash`.

    Attributes
    ----------
    x : numpy.ndarray, shape (N, n)
        The equilibrium profile.
    residual : numpy.ndarray, shape (N,)
        ``dist(0, partial_{x_i} J_i(x))`` per agent (the certificate).
    on_kink : numpy.ndarray, shape (N,) bool
        Agents whose equilibrium sits exactly on their kink ``c_i``.
    iterations : int
    step : float
        Final forward-backward step.
    """

    x: np.ndarray
    residual: np.ndarray
    on_kink: np.ndarray
    iterations: int
    step: float

    @property
    def max_residual(self) -> float:
        return float(np.max(self.residual))


def solve_nash(game: Game, x0: np.ndarray | None = None, step: float | None = None,
               tol: float = 1e-12, max_iter: int = 200_000) -> NashResult:
    """Find the NE of ``game`` by forward-backward splitting.

    Parameters
    ----------
    game : Game
    x0 : (N, n) array, optional
        Starting point (default ``game.default_x0()``).
    step : float, optional
        Initial step ``s``; default ``1 / L_est`` with ``L_est`` a finite-difference
        estimate of the smooth pseudo-gradient's Lipschitz constant at ``x0``.
    tol : float
        Stop when the certificate ``max_i dist(0, dJ_i)`` is below ``tol``.
    max_iter : int

    Raises
    ------
    RobotsNashError
        No convergence in ``max_iter`` iterations (e.g. the game is not strongly monotone).
    """
    x = np.array(game.default_x0() if x0 is None else x0, dtype=float).reshape(game.n_agents, game.dim)
    if step is None:
        from .theory import pseudo_gradient_lipschitz
        Lip = pseudo_gradient_lipschitz(game, x)
        step = 1.0 / max(Lip, 1e-12)
    prev_move = np.inf
    for it in range(1, max_iter + 1):
        x_new = game.prox(x - step * game.smooth_pseudo_gradient(x), step)
        move = float(np.max(np.abs(x_new - x)))
        if not np.all(np.isfinite(x_new)):
            step *= 0.5
            prev_move = np.inf
            continue
        if move > prev_move * (1 + 1e-12) and move > 1e-13:
            step *= 0.5
        x, prev_move = x_new, move
        if it % 20 == 0 or move < 1e-14:
            res = game.residual(x)
            if np.max(res) < tol:
                break
    else:
        raise RobotsNashError(
            f"the NE solver did not converge in {max_iter} iterations (certificate "
            f"{np.max(game.residual(x)):.3g}); is the game strongly monotone (Assumption 2)?")
    res = game.residual(x)
    on_kink = np.linalg.norm(x - game.centers, axis=-1) == 0.0
    return NashResult(x=x, residual=res, on_kink=on_kink, iterations=it, step=step)
