"""What a trajectory says about the safety filter's constraints (numpy, after a run): the smallest
distance between two robots, and how far each robot is from a KKT point of its own constrained problem.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["kkt_residual", "min_pair_distance"]


def min_pair_distance(positions: np.ndarray, chunk: int = 256) -> tuple[float, np.ndarray]:
    """Smallest distance between two robots over a trajectory, and its per-record minimum.

    Parameters
    ----------
    positions : (T, N, n) array
        Recorded positions (any units; the result is in the same units).

    Returns
    -------
    (float, (T,) array)
        The minimum over the run (``inf`` for N < 2) and at each record.
    """
    P = np.asarray(positions, dtype=float)
    T, N = P.shape[:2]
    if N < 2:
        return math.inf, np.full(T, np.inf)
    iu, ju = np.triu_indices(N, 1)
    per = np.empty(T)
    for t0 in range(0, T, chunk):
        block = P[t0:t0 + chunk]
        d = np.linalg.norm(block[:, iu] - block[:, ju], axis=-1)
        per[t0:t0 + chunk] = d.min(axis=1)
    return float(per.min()), per


def kkt_residual(game, x: np.ndarray, min_distance: float, walls=None, active_tol: float = 1e-3) -> np.ndarray:
    """How far each robot is from a KKT point of its own constrained problem, at the profile ``x``.

    Robot i's problem, the others fixed: ``min J_i(x_i)`` s.t. ``||x_i - x_j|| >= D`` for every j and
    (with ``walls = (lo, hi)``) ``lo <= x_i <= hi``. Its KKT condition is ``0 in partial J_i(x_i) -
    sum_k lambda_k n_k`` with ``lambda >= 0`` over the *active* constraints (``n_k`` their unit inward
    normals: ``(x_i - x_j) / ||x_i - x_j||`` for a pair within ``(1 + active_tol) D``, ``-e_a`` / ``+e_a``
    for a wall within ``active_tol D``). The residual is the distance from 0 of that set: the part of
    ``-partial J_i`` the active constraints do not explain (0 at a local GNE, positive while a robot is
    pulled along or off its constraints). ``partial J_i`` is :meth:`Game.smooth_pseudo_gradient` plus
    ``beta_i (x_i - c_i) / ||x_i - c_i||`` (at the kink, the ball of radius ``beta_i``: the residual
    shrinks by ``beta_i``, floored at 0). A local check: a robot that could gain by going round the
    others (a crowd deadlock) has residual 0 too; the global check is a multi-start search
    (``tests/acceptance/test_crowded.py``).

    Parameters
    ----------
    game : Game
    x : (N, n) array
        The profile (strategy units).
    min_distance : float
        ``D`` (strategy units).
    walls : (lo, hi) of (n,) arrays, optional
    active_tol : float
        Relative slack within which a constraint counts as active.

    Returns
    -------
    (N,) array
        The residuals, in the units of the cost gradient.
    """
    from scipy.optimize import nnls
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=float)
    N, n = x.shape
    grad = np.asarray(game.smooth_pseudo_gradient(x), dtype=float)
    d = x - game.centers
    r = np.linalg.norm(d, axis=-1)
    beta = np.asarray(game.beta, dtype=float)
    g = grad + np.where(r[:, None] > 0, beta[:, None] * d / np.where(r > 0, r, 1.0)[:, None], 0.0)
    normals: list[list[np.ndarray]] = [[] for _ in range(N)]
    if N > 1:  # the pairs within (1 + active_tol) D: a KD-tree, O(N log N)
        pairs = cKDTree(x).query_pairs((1 + active_tol) * min_distance, output_type="ndarray")
        for i, j in pairs:
            e = x[i] - x[j]
            dist = float(np.linalg.norm(e))
            if dist > 0:
                normals[i].append(e / dist)
                normals[j].append(-e / dist)
    if walls is not None:
        lo, hi = (np.asarray(w, dtype=float) for w in walls)
        eye = np.eye(n)
        for i, a in zip(*np.nonzero(hi - x <= active_tol * min_distance)):
            normals[i].append(-eye[a])
        for i, a in zip(*np.nonzero(x - lo <= active_tol * min_distance)):
            normals[i].append(eye[a])
    out = np.linalg.norm(g, axis=-1)
    for i in range(N):
        if normals[i]:
            out[i] = float(nnls(np.array(normals[i]).T, g[i])[1])
    return np.where(r == 0, np.maximum(out - beta, 0.0), out)
