"""Nash equilibrium solver, independent of the dynamics.

Forward-backward (proximal-gradient) splitting on the pseudo-gradient::

    x <- prox_{s h}(x - s grad f(x)),   h_i = beta_i ||x_i - c_i||,

which converges linearly for a strongly monotone, Lipschitz smooth pseudo-gradient when
``s < 2 w / theta^2``; the step is halved automatically when an iteration fails to
contract. The prox is block soft-thresholding, so an equilibrium that sits exactly on a
kink (``x_i* = c_i``) is reached exactly, not approached. The result carries a residual
certificate: ``dist(0, partial_{x_i} J_i(x*))`` for every agent.

A hopeless game is given up early: the certificate is checked every ``CHECK_EVERY``
iterations, and once per window of ``stall_window`` iterations the solver compares the best
certificate so far with the best one a window earlier. If that progress, kept up as a
linear rate, would not reach ``tol`` within the iterations left (no progress at all, or too
little), it raises :class:`NashStalled` at once instead of spending the whole budget. The
iterates are the same with or without the check; it only decides when to stop trying.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import RobotsNashError
from .games import Game
from .operator import pseudo_gradient_lipschitz

__all__ = ["CHECK_EVERY", "NashResult", "NashStalled", "solve_nash", "stall_window_for"]

#: Iterations between two evaluations of the certificate.
CHECK_EVERY = 20


class NashStalled(RobotsNashError):
    """The NE solver made too little progress to reach its tolerance within its budget.

    Attributes
    ----------
    iterations : int
        Iterations done when it gave up.
    certificate : float
        The best certificate ``max_i dist(0, dJ_i)`` reached.
    """

    def __init__(self, message: str, iterations: int, certificate: float):
        super().__init__(message)
        self.iterations, self.certificate = iterations, certificate


def stall_window_for(max_iter: int) -> int:
    """The default ``stall_window``: 1 % of the budget, at least 1000 iterations."""
    return max(1000, max_iter // 100)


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
               tol: float = 1e-12, max_iter: int = 200_000, stall_window: int | None = None) -> NashResult:
    """Find the NE of ``game`` by forward-backward splitting.

    Parameters
    ----------
    game : Game
    x0 : (N, n) array, optional
        Starting point (default ``game.default_x0()``).
    step : float, optional
        Initial step ``s``; default ``1 / ||J(x0)||``, the inverse of the smooth pseudo-gradient's
        local Lipschitz constant at ``x0``
        (:func:`~robots_nash.model.operator.pseudo_gradient_lipschitz`).
    tol : float
        Stop when the certificate ``max_i dist(0, dJ_i)`` is below ``tol``.
    max_iter : int
    stall_window : int, optional
        Iterations between two progress checks (default :func:`stall_window_for`); 0 turns
        the stall check off.

    Raises
    ------
    NashStalled
        The certificate stopped improving fast enough to reach ``tol`` within ``max_iter``
        (see the module docstring): the game is hopeless for this solver.
    RobotsNashError
        No convergence in ``max_iter`` iterations (e.g. the game is not strongly monotone).
    """
    x = np.array(game.default_x0() if x0 is None else x0, dtype=float).reshape(game.n_agents, game.dim)
    if step is None:
        Lip = pseudo_gradient_lipschitz(game, x)
        step = 1.0 / max(Lip, 1e-12)
    window = stall_window_for(max_iter) if stall_window is None else int(stall_window)
    best, best_before = math.inf, math.inf  # best certificate so far, and one window ago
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
        if it % CHECK_EVERY == 0 or move < 1e-14:
            res = game.residual(x)
            cert = float(np.max(res))
            if cert < tol:
                break
            if cert < best:
                best = cert
        if window and it % window == 0:
            _check_progress(it, max_iter, window, best, best_before, tol)
            best_before = best
    else:
        raise RobotsNashError(
            f"the NE solver did not converge in {max_iter} iterations (certificate "
            f"{np.max(game.residual(x)):.3g}); is the game strongly monotone (Assumption 2)?")
    res = game.residual(x)
    on_kink = np.linalg.norm(x - game.centers, axis=-1) == 0.0
    return NashResult(x=x, residual=res, on_kink=on_kink, iterations=it, step=step)


def _check_progress(it: int, max_iter: int, window: int, best: float, before: float, tol: float) -> None:
    """Raise :class:`NashStalled` if the progress of the last window cannot reach ``tol`` in time.

    The best certificate went from ``before`` to ``best`` in ``window`` iterations; at that
    linear rate reaching ``tol`` takes ``window * log(best / tol) / log(before / best)``
    more iterations. The first window (``before`` infinite) is never judged.
    """
    if not math.isfinite(before):
        return
    left = max_iter - it
    if math.isfinite(best) and best < before:
        need = window * math.log(best / tol) / math.log(before / best)
        if need <= left:
            return
        why = (f"it improved from {before:.3g} to {best:.3g} in the last {window} iterations; at that rate "
               f"it needs about {need:.3g} more iterations, {left} are left")
    else:
        why = f"no progress in the last {window} iterations (best {best:.3g})"
    raise NashStalled(f"the NE solver stalled after {it} iterations: the certificate max_i dist(0, dJ_i) "
                      f"must reach {tol:.3g}, but {why}; is the game strongly monotone (Assumption 2)?",
                      iterations=it, certificate=best)
