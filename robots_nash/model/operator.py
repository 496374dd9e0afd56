"""The pseudo-gradient calculus: the constants ``w`` and ``theta`` of Assumptions 2 and 4, the
Jacobians they come from, and the derivatives of the rule's nonsmooth pull.

This is what both the NE solver (:mod:`robots_nash.model.nash`, its default step ``1 / ||J||``)
and the theory (:mod:`robots_nash.model.theory`: the conditions of Theorems 1, 2, 4, the
linearised periodic loop) need, so it imports neither of them.

Constants
---------
``w`` (strong monotonicity) and ``theta`` (Lipschitz) are estimated numerically on a
box ``region`` of strategy space (default: the bounding box of ``x(0)``, the NE and the
kink points, widened by 10 % on each side) from seeded uniform samples plus the NE
(:func:`estimate_constants`):

* ``w = min lambda_min((J + J^T)/2)`` of the smooth pseudo-gradient's Jacobian ``J``
  (central differences). The nonsmooth pulls are monotone and only add to it.
* ``theta = max(||J||, max_i ||d g_i / d x^i||)``: the larger of the Lipschitz constants
  of ``F(x)`` (Assumption 4, label ``as4``) and of the augmented map ``F(x^1..x^N)``
  (Assumption 2, label ``as2``); the augmented one is block diagonal over agents, hence the
  max over i. The nonsmooth pulls are not Lipschitz (a jump of ``2 beta_i`` at the kink);
  like the paper we exclude them from ``theta``.

Aggregative games (Cournot, coverage) with many coordinates use their analytic Jacobian
(:func:`aggregative_constants_at`) instead of central differences.

Linearisation at the NE
-----------------------
:func:`estimate_gradient_jacobian` (the smooth ``g_i(x^i)`` of eq. ``dsur``) and
:func:`pull_derivative` (the rule's selection of the nonsmooth pull) are the two
derivatives :func:`robots_nash.model.theory.linearise_sampled_loop` assembles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .games import GAME_AGGREGATIVE, Game, GameForm

__all__ = ["AUGMENTED_MAX_SIZE", "Constants", "STRUCTURED_MIN_COORDS", "aggregative_constants_at",
           "aggregative_jacobian", "augmented_jacobian_norm", "default_region", "estimate_constants",
           "estimate_gradient_jacobian", "pseudo_gradient_jacobian", "pseudo_gradient_lipschitz",
           "pull_derivative"]


# ---- Jacobians by central differences -----------------------------------------------------
def pseudo_gradient_jacobian(game: Game, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian ``J`` of the smooth pseudo-gradient ``F`` at ``x``.

    Parameters
    ----------
    game : Game
    x : numpy.ndarray, shape (N, n)
        The strategy profile.
    h : float
        Relative step: coordinate c moves by ``h max(1, |x_c|)``.

    Returns
    -------
    numpy.ndarray, shape (N n, N n)
    """
    x = np.asarray(x, dtype=float)
    m = x.size
    J = np.empty((m, m))
    flat = x.ravel()
    for c in range(m):
        e = np.zeros(m)
        step = h * max(1.0, abs(flat[c]))
        e[c] = step
        gp = game.smooth_pseudo_gradient((flat + e).reshape(x.shape)).ravel()
        gm = game.smooth_pseudo_gradient((flat - e).reshape(x.shape)).ravel()
        J[:, c] = (gp - gm) / (2 * step)
    return J


def augmented_jacobian_norm(game: Game, x: np.ndarray, h: float = 1e-6) -> float:
    """``max_i ||d g_i / d x^i||``, the Lipschitz constant of the augmented map (Assumption 2), at the
    consensus point ``x^i = x`` (N, n) by central differences (relative step ``h``)."""
    N, n = game.n_agents, game.dim
    X0 = np.array(game.broadcast(np.asarray(x, dtype=float)))
    blocks = np.zeros((N, n, N * n))
    for j in range(N):
        for c in range(n):
            col = j * n + c
            step = h * max(1.0, float(np.abs(X0[:, j, c]).max()))
            Xp, Xm = X0.copy(), X0.copy()
            Xp[:, j, c] += step  # every agent's estimate of (j, c) moves; row i only sees X[i]
            Xm[:, j, c] -= step
            d = (game.smooth_gradient(Xp) - game.smooth_gradient(Xm)) / (2 * step)
            blocks[:, :, col] = d
    return float(max(np.linalg.norm(blocks[i], 2) for i in range(N)))


# ---- the constants w and theta ---------------------------------------------------------------
@dataclass
class Constants:
    """Estimated ``w``, ``theta`` and how they were obtained (:func:`estimate_constants`).

    Attributes
    ----------
    w : float
        Strong-monotonicity constant: the smallest ``lambda_min((J + J^T)/2)`` found.
    theta : float
        Lipschitz constant, ``max(theta_F, theta_augmented)``.
    theta_F : float
        Largest ``||J||`` found (Assumption 4).
    theta_augmented : float
        Largest ``max_i ||d g_i / d x^i||`` found (Assumption 2); 0 when skipped.
    region_low, region_high : list
        The box examined, each (N, n) as nested lists.
    samples : int
        Points evaluated.
    method : str
        How, in words (printed by ``robots-nash check``).
    """

    w: float
    theta: float
    theta_F: float
    theta_augmented: float
    region_low: list
    region_high: list
    samples: int
    method: str


def default_region(game: Game, extra: list[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (low, high), each (N, n), of x(0), the kinks and ``extra``, widened 10 %."""
    pts = [game.default_x0(), game.centers, *extra]
    lo = np.min(pts, axis=0)
    hi = np.max(pts, axis=0)
    pad = 0.1 * np.maximum(hi - lo, 1e-3 + 0.1 * np.abs(hi))
    return lo - pad, hi + pad


#: From this many strategy coordinates N n on, an aggregative game's ``w`` and ``theta`` come from
#: its analytic Jacobian (diagonal plus rank <= n + 2) through sparse eigensolvers instead of a
#: dense (N n) x (N n) central-difference Jacobian, which is cheaper below it.
STRUCTURED_MIN_COORDS = 400
#: The central-difference augmented Lipschitz constant is skipped above this N^2 n (O(N^3 n^2));
#: aggregative games get the analytic one at any size.
AUGMENTED_MAX_SIZE = 2500


def _structured(game: Game, form: GameForm) -> bool:
    """Whether ``game``'s constants come from its analytic aggregative Jacobian (see
    :data:`STRUCTURED_MIN_COORDS`)."""
    return form.kind == GAME_AGGREGATIVE and game.n_agents * game.dim >= STRUCTURED_MIN_COORDS


def estimate_constants(game: Game, region: tuple[np.ndarray, np.ndarray] | None = None,
                       samples: int = 64, seed: int = 0,
                       nash_equilibrium: np.ndarray | None = None) -> Constants:
    """Estimate ``w`` and ``theta`` on ``region`` (see the module docstring).

    Parameters
    ----------
    game : Game
    region : (low, high), each (N, n), optional
        The box; default :func:`default_region` of ``x(0)``, the kinks and the NE.
    samples : int
        Uniform samples in the box (seeded), in addition to the box centre and the NE.
    seed : int
        Seed of the samples.
    nash_equilibrium : (N, n) array, optional
        Evaluated too, and part of the default box.

    Returns
    -------
    Constants

    Notes
    -----
    Aggregative games (Cournot, coverage) with ``N n >= STRUCTURED_MIN_COORDS`` use the exact
    Jacobian of their compiled form (:func:`aggregative_constants_at`): ``w`` and ``||J||`` from
    ``eigsh`` / ``svds`` on it as an operator (exact to 1e-8 relative), or, where ARPACK does not
    converge, Weyl's bounds (``w`` from below, ``||J||`` from above: the conditions stay
    sufficient); the augmented constant exactly from n x n Gram matrices. ``method`` says which.
    """
    extra = [] if nash_equilibrium is None else [np.asarray(nash_equilibrium)]
    lo, hi = default_region(game, extra) if region is None else (np.asarray(region[0]), np.asarray(region[1]))
    rng = np.random.default_rng(seed)
    pts = [0.5 * (lo + hi)] + extra + [lo + (hi - lo) * rng.random(lo.shape) for _ in range(samples)]
    points = (f"{len(pts)} points (box centre, {'NE, ' if extra else ''}{samples} seeded uniform samples, "
              f"seed {seed})")
    form = game.compiled_form()
    if _structured(game, form):
        if not np.any(form.quad) and form.wq == 0.0:  # J does not depend on x: one point is exact
            pts = pts[:1]
            points = "the box centre (the Jacobian is constant: a linear gradient)"
        w, tF, tA, bounds = _structured_constants(form, pts)
        method = (f"analytic Jacobian of the aggregative form at {points}; w and ||J|| by "
                  f"eigsh / svds (N n = {game.n_agents * game.dim} >= {STRUCTURED_MIN_COORDS})")
        if bounds:
            method += "; " + ", ".join(sorted(bounds)) + " (ARPACK did not converge at some points)"
        method += "; augmented Lipschitz constant exact (n x n Gram matrices)"
    else:
        augmented = game.n_agents**2 * game.dim <= AUGMENTED_MAX_SIZE
        w, tF, tA = _dense_constants(game, pts, augmented)
        method = f"central differences at {points}"
        if not augmented:
            method += f"; augmented Lipschitz constant skipped (N^2 n > {AUGMENTED_MAX_SIZE})"
    return Constants(w=w, theta=max(tF, tA), theta_F=tF, theta_augmented=tA,
                     region_low=lo.tolist(), region_high=hi.tolist(), samples=len(pts), method=method)


def _dense_constants(game: Game, pts: list[np.ndarray], augmented: bool) -> tuple[float, float, float]:
    """``(w, ||J|| max, augmented max)`` over the points ``pts`` (each (N, n)) by central differences;
    the augmented constant stays 0 unless ``augmented``."""
    w, tF, tA = np.inf, 0.0, 0.0
    for p in pts:
        J = pseudo_gradient_jacobian(game, p)
        w = min(w, float(np.linalg.eigvalsh(0.5 * (J + J.T))[0]))
        tF = max(tF, float(np.linalg.norm(J, 2)))
        if augmented:
            tA = max(tA, augmented_jacobian_norm(game, p))
    return w, tF, tA


def _structured_constants(form: GameForm, pts: list[np.ndarray]) -> tuple[float, float, float, set[str]]:
    """``(w, ||J|| max, augmented max, bounds used)`` over ``pts`` by :func:`aggregative_constants_at`."""
    w, tF, tA = np.inf, 0.0, 0.0
    bounds: set[str] = set()
    for p in pts:
        wp, tFp, tAp, how = aggregative_constants_at(form, p)
        w, tF, tA = min(w, wp), max(tF, tFp), max(tA, tAp)
        bounds.update(how)
    return w, tF, tA, bounds


# ---- the analytic Jacobian of an aggregative game --------------------------------------------
def _aggregative_parts(form: GameForm, x: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray]:
    """``(d, ws, wq, x)`` of ``J = diag(d) + ws (1 1^T kron I_n) + 2 wq 1 x^T`` at the profile ``x``
    (N, n): the Jacobian of ``F_i = lin_i x_i + quad_i x_i^2 + ws sum_j x_j + wq sum_j ||x_j||^2 + c_i``."""
    x = np.asarray(x, dtype=float)
    d = (form.lin[:, None] + 2.0 * form.quad[:, None] * x).ravel()
    return d, float(form.ws), float(form.wq), x.ravel()


def aggregative_jacobian(form: GameForm, x: np.ndarray) -> np.ndarray:
    """The dense Jacobian (N n, N n) of an aggregative form at ``x`` (for tests and small N)."""
    d, ws, wq, xf = _aggregative_parts(form, x)
    N, n = np.asarray(x).shape
    return np.diag(d) + ws * np.kron(np.ones((N, N)), np.eye(n)) + 2.0 * wq * np.outer(np.ones(N * n), xf)


def pseudo_gradient_lipschitz(game: Game, x: np.ndarray) -> float:
    """``||J(x)||``, the local Lipschitz constant of the smooth pseudo-gradient at ``x`` (N, n): the dense
    central-difference Jacobian's 2-norm, or for an aggregative game with ``N n >=
    STRUCTURED_MIN_COORDS`` ``svds`` of its analytic Jacobian (Weyl's upper bound if ARPACK fails).

    The NE solver's default step is its inverse (:func:`robots_nash.model.nash.solve_nash`)."""
    form = game.compiled_form()
    if _structured(game, form):
        return _structured_norm(form, x)[0]
    return float(np.linalg.norm(pseudo_gradient_jacobian(game, x), 2))


def _jacobian_operator(form: GameForm, x: np.ndarray) -> tuple:
    """``(d, ws, wq, xf, J, JT)``: the aggregative Jacobian at ``x`` (N, n) as matrix-free products
    ``v -> J v`` and ``v -> J^T v`` (``diag(d) + ws (1 1^T kron I_n) + 2 wq 1 xf^T``), O(N n) each."""
    d, ws, wq, xf = _aggregative_parts(form, x)
    N, n = np.asarray(x).shape
    ones = np.ones(N * n)

    def tile_sum(v):
        return np.tile(v.reshape(N, n).sum(axis=0), N)

    def J(v):
        v = np.ravel(v)
        return d * v + ws * tile_sum(v) + 2.0 * wq * (xf @ v) * ones

    def JT(v):
        v = np.ravel(v)
        return d * v + ws * tile_sum(v) + 2.0 * wq * v.sum() * xf

    return d, ws, wq, xf, J, JT


def _structured_norm(form: GameForm, x: np.ndarray) -> tuple[float, bool]:
    """``(||J||, exact)`` for an aggregative form at ``x`` (see :func:`aggregative_constants_at`)."""
    from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, LinearOperator, svds

    d, ws, wq, xf, J, JT = _jacobian_operator(form, x)
    N, n = np.asarray(x).shape
    m = N * n

    v0 = np.random.default_rng(0).standard_normal(m)
    try:
        op = LinearOperator((m, m), matvec=J, rmatvec=JT, dtype=float)
        return float(svds(op, k=1, tol=1e-10, maxiter=5000, v0=v0, return_singular_vectors=False)[0]), True
    except (ArpackNoConvergence, ArpackError):
        return float(np.abs(d).max() + abs(ws) * N + 2.0 * abs(wq) * math.sqrt(m) * np.linalg.norm(xf)), False


def aggregative_constants_at(form: GameForm, x: np.ndarray) -> tuple[float, float, float, set[str]]:
    """``(lambda_min((J + J^T)/2), ||J||, max_i ||d g_i / d x^i||, bounds used)`` at ``x`` (N, n) for an
    aggregative :class:`~robots_nash.model.games.GameForm`, in O(N n) memory.

    ``J`` is applied as an operator (``diag + rank <= n + 2``); ``eigsh`` gives the smallest
    eigenvalue of its symmetric part and ``svds`` its norm. When ARPACK fails, Weyl's bounds
    replace them (``min d + min(0, ws N) + wq 1.x - |wq| sqrt(N n) ||x||`` from below,
    ``max |d| + |ws| N + 2 |wq| sqrt(N n) ||x||`` from above) and the returned set names them.
    The augmented block of agent i is ``B_i = B0 + P_i`` (``B0[a, (j, b)] = ws delta_ab + 2 wq
    x_j[b]``, ``P_i`` the own block ``diag(d_i)``); its norm is exact from the n x n Gram matrix.
    """
    from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, LinearOperator, eigsh

    d, ws, wq, xf, J, JT = _jacobian_operator(form, x)
    N, n = np.asarray(x).shape
    m = N * n

    bounds: set[str] = set()
    xnorm = float(np.linalg.norm(xf))
    S = LinearOperator((m, m), matvec=lambda v: 0.5 * (J(v) + JT(v)), dtype=float)
    v0 = np.random.default_rng(0).standard_normal(m)
    try:
        w = float(eigsh(S, k=1, which="SA", tol=1e-10, maxiter=5000, v0=v0, return_eigenvectors=False)[0])
    except (ArpackNoConvergence, ArpackError):
        w = float(d.min() + min(0.0, ws * N) + wq * xf.sum() - abs(wq) * math.sqrt(m) * xnorm)
        bounds.add("w a lower bound (Weyl)")
    tF, exact = _structured_norm(form, x)
    if not exact:
        bounds.add("||J|| an upper bound (Weyl)")
    X = np.asarray(x, dtype=float)
    s, Q, eye = X.sum(axis=0), float(np.sum(X * X)), np.eye(n)
    G0 = N * ws * ws * eye + 2.0 * ws * wq * (s[:, None] + s[None, :]) + 4.0 * wq * wq * Q
    Di = d.reshape(N, n)
    cross = (ws * eye[None] + 2.0 * wq * X[:, None, :]) * Di[:, None, :]  # (B0 P_i^T)[a, c]
    G = G0[None] + cross + np.swapaxes(cross, 1, 2) + Di[:, :, None] * eye[None] * Di[:, None, :]
    tA = float(np.sqrt(max(0.0, float(np.linalg.eigvalsh(G)[:, -1].max()))))
    return w, tF, tA, bounds



# ---- the derivatives of the sampled rule at the NE ------------------------------------------
def estimate_gradient_jacobian(game: Game, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of ``g_i(x^i)`` (smooth part; eq. ``dsur``) at the consensus ``x^i = x``
    (N, n), relative step ``h``.

    Returns
    -------
    numpy.ndarray, shape (N n, N N n)
        Entry ``[i n + a, (i N + j) n + c]`` is ``d g_{i,a} / d x^i_{j,c}``; zero unless the
        two i agree (``g_i`` reads agent i's estimate vector only), so perturbing
        ``x^i_{j,c}`` for every i at once gives all of column ``(j, c)`` in one pair of calls.
    """
    N, n = game.n_agents, game.dim
    X0 = np.array(game.broadcast(np.asarray(x, dtype=float)))
    G = np.zeros((N * n, N * N * n))
    rows = np.arange(N * n)
    for j in range(N):
        for c in range(n):
            step = h * max(1.0, float(np.abs(X0[:, j, c]).max()))
            Xp, Xm = X0.copy(), X0.copy()
            Xp[:, j, c] += step
            Xm[:, j, c] -= step
            d = (game.smooth_gradient(Xp) - game.smooth_gradient(Xm)) / (2 * step)
            G[rows, (rows // n * N + j) * n + c] = d.ravel()
    return G


def pull_derivative(game: Game, x: np.ndarray, dt_s: float, kink: str = "implicit"
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives of the nonsmooth-pull selection ``s`` of the sampled rule at the NE ``x``.

    ``s_i`` is the element of ``beta_i d||x_i - c_i||`` that the compiled control of eq. ``dsur``
    (:func:`robots_nash.sim.phases.agent_control`) selects, ``u_i = w_i - s_i``; the rule's
    ``kink`` setting picks the selection.

    ``kink="implicit"`` (Moreau-Jean): ``s_i = proj_{beta_i B}(z_i)``,
    ``z_i = (x_i - c_i + dt v_i) / dt^2 + w_i``, at the fixed point ``v = 0``,
    ``w_i = -grad_i f_i(x)``. With ``D_i`` the derivative of the projection at ``z_i``:

    * ``||z_i|| > beta_i`` (the agent is *not* held at its kink; always so when
      ``x_i != c_i``, since then ``||z_i|| = ||x_i - c_i|| / dt^2 + beta_i``):
      ``D_i = beta_i / ||z_i|| (I - zhat zhat^T)``. For n = 1 this is 0: the pull is the
      constant ``beta_i sign(x_i - c_i)``, the gradient of ``beta_i |x_i - c_i|`` there.
      For n > 1, ``D_i / dt^2`` is the Hessian of ``beta_i ||x_i - c_i||`` up to O(dt^2).
    * ``||z_i|| < beta_i`` (the agent is held at its kink, ``x_i = c_i`` and
      ``||grad_i f_i|| < beta_i``): ``D_i = I``, so ``s_i = z_i`` and ``u_i`` no longer
      depends on ``w_i``; the agent is steered back onto ``c_i`` whatever the others do.
    * ``||z_i|| = beta_i`` (degenerate: ``||grad_i f_i|| = beta_i`` at the kink): the map is
      not differentiable; the saturated branch is used.

    ``kink="explicit"``: ``s_i = beta_i (x_i - c_i) / ||x_i - c_i||``, derivative ``beta_i / r (I - dhat dhat^T)``
    in ``x`` only; an agent at its kink chatters and has no linearisation (ParameterError).

    Parameters
    ----------
    game : Game
    x : numpy.ndarray, shape (N, n)
        The NE.
    dt_s : float
        Loop step (s).
    kink : {"implicit", "explicit"}

    Returns
    -------
    Dx, Dv, Dw : (N n, N n) arrays
        Block-diagonal derivatives of ``s`` in ``x``, ``v`` and ``w``.
    held : (N,) bool array
        Agents held at their kink.
    """
    N, n = game.n_agents, game.dim
    d = np.asarray(x, dtype=float) - game.centers
    if kink == "implicit":
        z = d / dt_s**2 - game.smooth_pseudo_gradient(x)
    elif kink == "explicit":
        z = d
    else:
        raise ParameterError("kink", "'implicit' or 'explicit'", kink)
    r = np.linalg.norm(z, axis=-1)
    held = r < game.beta if kink == "implicit" else r == 0.0
    if kink == "explicit" and np.any(held):
        raise ParameterError("kink", "'implicit' when an agent sits at its kink (the explicit "
                             "selection chatters there and has no linearisation)", kink)
    D = np.zeros((N * n, N * n))
    for i in range(N):
        blk = slice(i * n, (i + 1) * n)
        if held[i]:
            D[blk, blk] = np.eye(n)
        elif r[i] > 0 and game.beta[i] > 0:
            zh = z[i] / r[i]
            D[blk, blk] = game.beta[i] / r[i] * (np.eye(n) - np.outer(zh, zh))
    if kink == "explicit":
        return D, np.zeros_like(D), np.zeros_like(D), held
    return D / dt_s**2, D / dt_s, D, held

