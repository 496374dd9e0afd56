"""The paper's theory, evaluated: w, theta, Theorems 1, 2, 4 (and Corollary 1), tau, beta_1, beta_2,
and the exact local stability of the sampled periodic loop (the linearised one-period map).

Every condition is reported with both sides so a reader can see by how much it holds or
fails. The conditions are *sufficient*: a run may converge although one fails.

Constants
---------
``w`` (strong monotonicity) and ``theta`` (Lipschitz) are estimated numerically on a
box ``region`` of strategy space (default: the bounding box of ``x(0)``, the NE and the
kink points, widened by 10 % on each side) from seeded uniform samples plus the NE:

* ``w = min lambda_min((J + J^T)/2)`` of the smooth pseudo-gradient's Jacobian ``J``
  (central differences). The nonsmooth pulls are monotone and only add to it.
* ``theta = max(||J||, max_i ||d g_i / d x^i||)``: the larger of the Lipschitz constants
  of ``F(x)`` (Assumption 4) and of the augmented map ``F(x^1..x^N)`` (Assumption 2);
  the augmented one is block diagonal over agents, hence the max over i. The nonsmooth
  pulls are not Lipschitz (a jump of ``2 beta_i`` at the kink); like the paper we
  exclude them from ``theta``.

Periodic sampling
-----------------
Theorem 2's ``tau`` is sufficient (and undefined for the paper's gains). The necessary and
sufficient local answer is the spectral radius ``rho(Delta)`` of the loop's one-period map
linearised at the NE (:func:`linearise_sampled_loop`, :meth:`LoopLinearisation.spectral_radius`):
exactly the discrete step :mod:`robots_nash.sim.simulation` performs with the ideal plant, the
smooth gradient by central differences, the nonsmooth pull by its exact derivative
(:func:`pull_derivative`). :func:`periodic_stability_limit` finds where ``rho`` crosses 1
and sets it beside the consensus bounds :func:`consensus_period_limit` and
:func:`grounded_consensus_period_limit`, which explain it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np
from scipy.optimize import brentq

from ..errors import AssumptionError, ParameterError
from .games import GAME_AGGREGATIVE, Game
from .graphs import Graph
from .nash import solve_nash

__all__ = ["AUGMENTED_MAX_SIZE", "Condition", "Constants", "LINEARISATION_MAX_STATES", "LoopLinearisation",
           "PeriodicLimit", "STRUCTURED_MIN_COORDS", "TheoremCheck", "TheoryReport", "aggregative_constants_at",
           "aggregative_jacobian", "augmented_jacobian_norm", "consensus_period_limit",
           "default_max_period", "default_region", "estimate_constants", "estimate_gradient_jacobian",
           "event_betas", "grounded_consensus_period_limit", "linearise_sampled_loop", "pseudo_gradient_lipschitz",
           "periodic_linearisation_summary", "periodic_spectral_radius", "periodic_stability_limit",
           "periodic_text", "propose_gains", "pseudo_gradient_jacobian", "pull_derivative", "tau_bound", "theorem1",
           "theorem2", "theorem4", "theory_report"]


# ---- constants -------------------------------------------------------------------------
def pseudo_gradient_jacobian(game: Game, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of the smooth pseudo-gradient at ``x``: (N n, N n)."""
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
    """``max_i ||d g_i / d x^i||`` at the consensus point ``x^i = x`` (central differences)."""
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


@dataclass
class Constants:
    """Estimated ``w``, ``theta`` and how they were obtained."""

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
#: dense (N n) x (N n) central-difference Jacobian; below it the dense path of earlier releases.
STRUCTURED_MIN_COORDS = 400
#: The central-difference augmented Lipschitz constant is skipped above this N^2 n (O(N^3 n^2));
#: aggregative games get the analytic one at any size.
AUGMENTED_MAX_SIZE = 2500


def estimate_constants(game: Game, region: tuple[np.ndarray, np.ndarray] | None = None,
                       samples: int = 64, seed: int = 0,
                       nash_equilibrium: np.ndarray | None = None) -> Constants:
    """Estimate ``w`` and ``theta`` on ``region`` (see the module docstring).

    Parameters
    ----------
    region : (low, high), each (N, n), optional
    samples : int
        Uniform samples in the box (seeded), in addition to the box centre and the NE.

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
    w, tF, tA = np.inf, 0.0, 0.0
    form = game.compiled_form()
    structured = form.kind == GAME_AGGREGATIVE and game.n_agents * game.dim >= STRUCTURED_MIN_COORDS
    aug = structured or game.n_agents**2 * game.dim <= AUGMENTED_MAX_SIZE
    bounds: set[str] = set()
    constant = structured and not np.any(form.quad) and form.wq == 0.0  # J does not depend on x
    if constant:
        pts = pts[:1]
    for p in pts:
        if structured:
            wp, tFp, tAp, how = aggregative_constants_at(form, p)
            w, tF, tA = min(w, wp), max(tF, tFp), max(tA, tAp)
            bounds.update(how)
            continue
        J = pseudo_gradient_jacobian(game, p)
        w = min(w, float(np.linalg.eigvalsh(0.5 * (J + J.T))[0]))
        tF = max(tF, float(np.linalg.norm(J, 2)))
        if aug:
            tA = max(tA, augmented_jacobian_norm(game, p))
    if structured:
        where = ("the box centre (the Jacobian is constant: a linear gradient)" if constant else
                 f"{len(pts)} points (box centre, {'NE, ' if extra else ''}{samples} seeded uniform samples, "
                 f"seed {seed})")
        method = (f"analytic Jacobian of the aggregative form at {where}; w and ||J|| by "
                  f"eigsh / svds (N n = {game.n_agents * game.dim} >= {STRUCTURED_MIN_COORDS})")
        if bounds:
            method += "; " + ", ".join(sorted(bounds)) + " (ARPACK did not converge at some points)"
        method += "; augmented Lipschitz constant exact (n x n Gram matrices)"
    else:
        method = (f"central differences at {len(pts)} points (box centre, "
                  f"{'NE, ' if extra else ''}{samples} seeded uniform samples, seed {seed})")
        if not aug:
            method += f"; augmented Lipschitz constant skipped (N^2 n > {AUGMENTED_MAX_SIZE})"
    return Constants(w=w, theta=max(tF, tA), theta_F=tF, theta_augmented=tA,
                     region_low=lo.tolist(), region_high=hi.tolist(), samples=len(pts), method=method)


def _aggregative_parts(form, x: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray]:
    """``(d, ws, wq, x)`` of ``J = diag(d) + ws (1 1^T kron I_n) + 2 wq 1 x^T`` at the profile ``x``
    (N, n): the Jacobian of ``F_i = lin_i x_i + quad_i x_i^2 + ws sum_j x_j + wq sum_j ||x_j||^2 + c_i``."""
    x = np.asarray(x, dtype=float)
    d = (form.lin[:, None] + 2.0 * form.quad[:, None] * x).ravel()
    return d, float(form.ws), float(form.wq), x.ravel()


def aggregative_jacobian(form, x: np.ndarray) -> np.ndarray:
    """The dense Jacobian (N n, N n) of an aggregative form at ``x`` (for tests and small N)."""
    d, ws, wq, xf = _aggregative_parts(form, x)
    N, n = np.asarray(x).shape
    return np.diag(d) + ws * np.kron(np.ones((N, N)), np.eye(n)) + 2.0 * wq * np.outer(np.ones(N * n), xf)


def pseudo_gradient_lipschitz(game: Game, x: np.ndarray) -> float:
    """``||J(x)||``, the local Lipschitz constant of the smooth pseudo-gradient: the dense
    central-difference Jacobian's 2-norm, or for an aggregative game with ``N n >=
    STRUCTURED_MIN_COORDS`` ``svds`` of its analytic Jacobian (Weyl's upper bound if ARPACK fails)."""
    form = game.compiled_form()
    if form.kind == GAME_AGGREGATIVE and game.n_agents * game.dim >= STRUCTURED_MIN_COORDS:
        return _structured_norm(form, x)[0]
    return float(np.linalg.norm(pseudo_gradient_jacobian(game, x), 2))


def _jacobian_operator(form, x: np.ndarray):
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


def _structured_norm(form, x: np.ndarray) -> tuple[float, bool]:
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


def aggregative_constants_at(form, x: np.ndarray) -> tuple[float, float, float, set[str]]:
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


# ---- conditions ------------------------------------------------------------------------
@dataclass
class Condition:
    """One inequality ``lhs > rhs`` of a theorem."""

    label: str
    text: str
    lhs: float
    rhs: float

    @property
    def holds(self) -> bool:
        return bool(self.lhs > self.rhs)

    def to_dict(self) -> dict:
        return {**asdict(self), "holds": self.holds}


@dataclass
class TheoremCheck:
    """The conditions of one theorem for given parameters."""

    theorem: str
    conditions: list[Condition]
    extras: dict = field(default_factory=dict)

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.conditions)

    def to_dict(self) -> dict:
        return {"theorem": self.theorem, "holds": self.holds,
                "conditions": [c.to_dict() for c in self.conditions], **self.extras}


def _gain_conditions(prefix: str, k, alpha, theta, w, lam2, RL, Lnorm, c: float,
                     extra_lambda: bool) -> list[Condition]:
    conds = [
        Condition(f"{prefix}a", "k > 2 theta / w", k, 2 * theta / w if w > 0 else math.inf),
        Condition(f"{prefix}b", f"k > theta + sqrt(theta^2 + {c:g} alpha ||RL||)", k,
                  theta + math.sqrt(theta**2 + c * alpha * RL)),
    ]
    if extra_lambda:
        conds.append(Condition(f"{prefix}c", "k > ||RL|| / lambda2 + ||L|| / (2 lambda2)", k,
                               RL / lam2 + Lnorm / (2 * lam2)))
    else:
        conds.append(Condition(f"{prefix}c", "k > ||RL|| / lambda2", k, RL / lam2))
    return conds


def theorem1(k, alpha, theta, w, graph: Graph) -> TheoremCheck:
    """Theorem 1 (continuous communication); Corollary 1 for a weight-balanced digraph."""
    lam2, RL = graph.lambda2, graph.norm_RL
    conds = _gain_conditions("1", k, alpha, theta, w, lam2, RL, graph.norm_L, 1.0, False)
    conds.append(Condition("1d", "alpha (lambda2 - ||RL||/k) > theta + k^2 theta / 4",
                           alpha * (lam2 - RL / k), theta + k * k * theta / 4))
    return TheoremCheck("Corollary 1" if graph.directed else "Theorem 1", conds)


def tau_bound(k, alpha, theta, graph: Graph) -> dict:
    """Eq. ``tau``: the upper bound on the period of Theorem 2, with ``xi``, ``a``, ``b``.

    ``tau`` is None when ``xi^2 <= 0`` (the bound does not exist for these gains).
    """
    lam2, RL, Ln, STSL = graph.lambda2, graph.norm_RL, graph.norm_L, graph.norm_STSL
    xi2 = ((alpha * lam2 - theta) * k - alpha * RL - k**3 * theta / 4 - alpha * Ln / 2) / (
        alpha * RL + alpha * Ln * k * k / 2)
    a = (theta + 1) / alpha
    b = alpha * STSL
    tau = None
    if xi2 > 0:
        xi = math.sqrt(xi2)
        tau = math.log(1 + a * xi / (a + b + b * xi)) / a
    return {"xi_squared": xi2, "a": a, "b": b, "tau_s": tau}


def theorem2(k, alpha, theta, w, graph: Graph, period_s: float | None = None) -> TheoremCheck:
    """Theorem 2 (periodic communication every ``period_s``), including ``Delta < tau``."""
    lam2, RL, Ln = graph.lambda2, graph.norm_RL, graph.norm_L
    conds = _gain_conditions("2", k, alpha, theta, w, lam2, RL, Ln, 2.0, True)
    conds.append(Condition("2d", "alpha (lambda2 - ||RL||/k - ||L||/(2k)) > theta + k^2 theta / 4",
                           alpha * (lam2 - RL / k - Ln / (2 * k)), theta + k * k * theta / 4))
    tb = tau_bound(k, alpha, theta, graph)
    if period_s is not None:
        tau = tb["tau_s"]
        conds.append(Condition("2e", "tau > Delta (eq. tau; tau undefined when xi^2 <= 0)",
                               tau if tau is not None else -math.inf, period_s))
    return TheoremCheck("Theorem 2", conds, {"tau": tb})


def event_betas(k, alpha, graph: Graph) -> tuple[float, float]:
    """``beta_1 = alpha ||RL|| / k``, ``beta_2 = (alpha - 1) k ||L|| / 2`` (below eq. ``eta``)."""
    return alpha * graph.norm_RL / k, (alpha - 1) * k * graph.norm_L / 2


def theorem4(k, alpha, theta, w, graph: Graph) -> TheoremCheck:
    """Theorem 4 (dynamic event-triggered communication; conditions stated below eq. ``eta``)."""
    lam2, RL, Ln = graph.lambda2, graph.norm_RL, graph.norm_L
    conds = _gain_conditions("4", k, alpha, theta, w, lam2, RL, Ln, 2.0, True)
    conds.append(Condition(
        "4d", "(alpha - 1)(lambda2 - ||RL||/k - ||L||/(2k)) > theta + k^2 theta / 4 - ||RL||/k",
        (alpha - 1) * (lam2 - RL / k - Ln / (2 * k)), theta + k * k * theta / 4 - RL / k))
    b1, b2 = event_betas(k, alpha, graph)
    return TheoremCheck("Theorem 4", conds, {"beta1": b1, "beta2": b2})


# ---- gain proposals --------------------------------------------------------------------
def propose_gains(theorem: str, theta: float, w: float, graph: Graph,
                  k_max: float = 1e4, margin: float = 0.05) -> dict:
    """Propose ``k, alpha`` satisfying Theorem 1, 2 or 4 (``theorem`` in {"1", "2", "4"}).

    For each ``k`` on a geometric grid (1 % steps) the alpha-conditions give an interval
    ``alpha_min < alpha < alpha_max``; the smallest ``k`` whose interval survives a
    ``margin`` on both ends is returned with alpha at the interval's geometric middle.

    Returns
    -------
    dict with ``k``, ``alpha`` (None when infeasible up to ``k_max``) and ``reason``.
    """
    lam2, RL, Ln = graph.lambda2, graph.norm_RL, graph.norm_L
    c = 1.0 if theorem == "1" else 2.0
    k_lo = max(2 * theta / w if w > 0 else math.inf, RL / lam2 + (0 if theorem == "1" else Ln / (2 * lam2)), 2 * theta)
    if not math.isfinite(k_lo):
        return {"k": None, "alpha": None, "reason": "w <= 0: the game is not strongly monotone"}
    k = k_lo * (1 + margin)
    while k < k_max:
        D = lam2 - RL / k - (0 if theorem == "1" else Ln / (2 * k))
        if D > 0:
            if theorem == "4":
                # the proof splits alpha as (alpha - 1) + 1 (beta_2 >= 0): alpha > 1 as well
                a_min = max(1.0, 1 + (theta + k * k * theta / 4 - RL / k) / D)
            else:
                a_min = max(0.0, (theta + k * k * theta / 4) / D)
            a_max = ((k - theta) ** 2 - theta**2) / (c * RL)
            hi = a_max / (1 + margin)
            lo = max(a_min * (1 + margin), 1e-6 * hi)
            if lo < hi:
                alpha = math.sqrt(lo * hi)
                return {"k": k, "alpha": alpha, "alpha_range": [a_min, a_max],
                        "reason": f"smallest k (1 % grid) with a feasible alpha interval "
                                  f"({a_min:.4g}, {a_max:.4g})"}
        k *= 1.01
    return {"k": None, "alpha": None,
            "reason": f"no k < {k_max:g} admits an alpha: theta too large relative to lambda2 "
                      f"(Theorem {theorem} needs roughly {c:g} ||RL|| theta < 4 lambda2, here "
                      f"{c * RL * theta:.3g} vs {4 * lam2:.3g})"}


# ---- periodic sampling: the linearised one-period map -------------------------------------
def _euler_limit(alpha: float, M: np.ndarray) -> float:
    """``min 2 Re(mu) / (alpha |mu|^2)`` over the nonzero eigenvalues ``mu`` of ``M`` (inf: none)."""
    mu = np.linalg.eigvals(M)
    mu = mu[np.abs(mu) > 1e-9 * max(1.0, float(np.abs(mu).max(initial=0.0)))]
    return float(np.min(2.0 * mu.real / (alpha * np.abs(mu) ** 2))) if mu.size else math.inf


def consensus_period_limit(alpha: float, graph: Graph) -> float:
    """``2 / (alpha lambda_max(L))``: the period limit of forward Euler on ``x' = -alpha L x``.

    Where it comes from: with ``xh`` held over a period, eq. ``dsur`` moves the estimates
    ``x^i_-i`` by exactly ``-alpha Delta S_i (L xh)_i`` from one broadcast to the next,
    whatever dt is (the estimate update is exact over each step). With ``xh = x^i`` at the
    broadcast, that is one forward-Euler step of length ``Delta`` of the consensus flow
    ``x' = -alpha (L kron I) x``: mode ``lambda`` of ``L`` is multiplied by
    ``1 - alpha Delta lambda`` per period, inside the unit disc iff
    ``Delta < 2 Re(lambda) / (alpha |lambda|^2)``; the minimum over the nonzero eigenvalues
    is returned (``2 / (alpha lambda_max(L))`` on an undirected graph). See
    :func:`grounded_consensus_period_limit` for the refinement the loop actually obeys.

    Returns
    -------
    float
        The bound (s); ``inf`` for a graph with no nonzero Laplacian eigenvalue.
    """
    if graph.spectral_method == "sparse" and not graph.directed:
        return 2.0 / (alpha * graph.lambda_max) if graph.lambda_max > 0 else math.inf
    return _euler_limit(alpha, graph.laplacian)


def grounded_consensus_period_limit(alpha: float, graph: Graph) -> float:
    """``min_j 2 / (alpha lambda_max(L_-j))``, ``L_-j`` = L without row and column j.

    The column of estimates of agent j, ``y_j = (x^i_j)_{i != j}``, jumps per period by
    ``-alpha Delta (L_-j y_j + L_{-j, j} x_j)``: a forward-Euler consensus step in which
    entry j is not an estimate but the true strategy ``x_j``, held on the (slow,
    second-order) plant. Pinning ``x_j`` grounds the Laplacian, so each column is stable
    iff ``Delta < 2 / (alpha lambda_max(L_-j))`` (the ``Re / |.|^2`` form on a digraph).
    By eigenvalue interlacing ``lambda_max(L_-j) <= lambda_max(L)``: this is never below
    :func:`consensus_period_limit`, and equal to it when some eigenvector of
    ``lambda_max(L)`` vanishes at an agent j (ring(5), complete graphs): that mode of
    ``y_j`` does not touch ``x_j`` at all, so ``1 - alpha Delta lambda_max`` is an exact
    eigenvalue of the one-period map.

    Returns
    -------
    float
        The bound (s); ``inf`` for N = 1.
    """
    L, N = graph.laplacian, graph.n_agents
    keep = [np.delete(np.arange(N), j) for j in range(N)]
    return min((_euler_limit(alpha, L[np.ix_(r, r)]) for r in keep), default=math.inf)


def estimate_gradient_jacobian(game: Game, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of ``g_i(x^i)`` (smooth part) at the consensus ``x^i = x``.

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

    ``kink="implicit"`` (:func:`~robots_nash.sim.phases.kink_selection`):
    ``s_i = proj_{beta_i B}(z_i)``, ``z_i = (x_i - c_i + dt v_i) / dt^2 + w_i``, at the
    fixed point ``v = 0``, ``w_i = -grad_i f_i(x)``. With ``D_i`` the derivative of the
    projection at ``z_i``:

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

    ``kink="explicit"`` (:func:`~robots_nash.sim.phases.kink_selection`):
    ``s_i = beta_i (x_i - c_i) / ||x_i - c_i||``, derivative ``beta_i / r (I - dhat dhat^T)``
    in ``x`` only; an agent at its kink chatters and has no linearisation (ParameterError).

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


@dataclass
class LoopLinearisation:
    """The sampled loop of :mod:`robots_nash.sim.simulation` linearised around the NE.

    State ``z = (x, v, y, xh)``, flattened: strategies ``x`` (N n), velocities ``v`` (N n),
    the off-diagonal estimates ``y = (x^i_j)_{j != i}`` (N (N-1) n, row-major in (i, j, c))
    and the held broadcasts ``xh`` (N N n). The own entries ``x^i_i = x_i`` are not states
    (the loop ties them to the plant each step). One loop step of length ``tau`` with ``xh``
    held (:meth:`step`)::

        u   = K z                                     (eq. dsur + pull selection, linearised)
        x  <- x + tau v + tau^2 / 2 u,   v <- v + tau u   (IdealPlant: exact zero-order hold)
        y  <- y + tau Y z                              (Y z = -alpha S (L kron I) xh)

    and a broadcast (everyone) sets ``xh <- x^i`` with the own entries ``x_i``.

    Attributes
    ----------
    control : (N n, m) array
        ``K``: ``du = K dz``.
    estimate_rate : (N (N-1) n, m) array
        ``Y``.
    broadcast : (N N n, N n + N (N-1) n) array
        ``xh`` after a broadcast as a function of ``(x, y)``.
    held_at_kink : (N,) bool array
        Agents held at their kink (see :func:`pull_derivative`).
    nash_equilibrium : (N, n) array
    dt_s : float
        The loop step (s).
    n_agents, dim : int
    """

    control: np.ndarray
    estimate_rate: np.ndarray
    broadcast: np.ndarray
    held_at_kink: np.ndarray
    nash_equilibrium: np.ndarray
    dt_s: float
    n_agents: int
    dim: int

    @property
    def sizes(self) -> tuple[int, int, int]:
        """``(N n, N (N-1) n, N N n)``: sizes of x (and v), y and xh."""
        N, n = self.n_agents, self.dim
        return N * n, N * (N - 1) * n, N * N * n

    def step(self, tau_s: float | None = None) -> np.ndarray:
        """Jacobian (m, m) of one loop step of length ``tau_s`` (default ``dt_s``), ``xh`` held.

        ``tau_s < dt_s`` is a shortened last step (the control and the pull selection still
        use ``dt_s``), as :meth:`period_map` uses for a ``Delta`` between two multiples of
        dt, which makes ``rho(Delta)`` continuous.
        """
        tau = self.dt_s if tau_s is None else float(tau_s)
        mx, my, mh = self.sizes
        m = 2 * mx + my + mh
        A = np.eye(m)
        A[:mx] += 0.5 * tau * tau * self.control
        A[:mx, mx:2 * mx] += tau * np.eye(mx)
        A[mx:2 * mx] += tau * self.control
        A[2 * mx:2 * mx + my] += tau * self.estimate_rate
        return A

    def period_map(self, period_s: float) -> np.ndarray:
        """One-period map on ``(x, v, y)`` just after a broadcast, shape (m_r, m_r).

        ``Delta = P dt + r``: P loop steps (and one of length ``r`` when ``Delta`` is not a
        multiple of dt) with ``xh`` held at the broadcast ``xh = B (x, y)``. It equals
        ``Pi A^P Q`` (``A`` = :meth:`step`, ``Q`` embeds ``(x, v, y)`` with ``xh`` just
        broadcast, ``Pi`` drops ``xh``), whose nonzero spectrum is that of the full-state
        map "steps, then broadcast"; it is composed without forming ``A^P``: with ``xh``
        held, ``y`` moves by the constant ``dt Y xh`` per step, so only the (2 N n)-sized
        ``(x, v)`` block needs powers, by repeated squaring (O(log P) small products).
        Non-finite entries mean an overflow (rho huge).
        """
        P, r = self._split(period_s)
        W = self._strategy_power(P)
        if r > 0:
            W = self._strategy_step(W, P, r)
        return self._assemble(W, P * self.dt_s + r)

    def spectral_radius(self, period_s: float) -> float:
        """``rho(Delta)``: largest |eigenvalue| of :meth:`period_map` (< 1: locally stable);
        ``inf`` when the map overflows."""
        with np.errstate(over="ignore", invalid="ignore"):
            return _rho(self.period_map(period_s))

    def _split(self, period_s: float) -> tuple[int, float]:
        ratio = float(period_s) / self.dt_s
        P = int(math.floor(ratio + 1e-9))
        r = (ratio - P) * self.dt_s
        return P, r if r > 1e-9 * self.dt_s else 0.0

    # (x, v) after s steps as W_s @ (x0, v0, y0, xh): W_{s+1} = Phi W_s + [0, Gam, s tau Gam Yh + Lam]
    def _blocks(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``Phi`` (step of (x, v)), ``Gam`` (input from y), ``Lam`` (input from xh) for a step ``tau``."""
        mx, my, _ = self.sizes
        Bu = np.vstack([0.5 * tau * tau * np.eye(mx), tau * np.eye(mx)])
        T = np.eye(2 * mx)
        T[:mx, mx:] += tau * np.eye(mx)
        K = self.control
        return T + Bu @ K[:, :2 * mx], Bu @ K[:, 2 * mx:2 * mx + my], Bu @ K[:, 2 * mx + my:]

    def _strategy_power(self, P: int) -> np.ndarray:
        """``W_P`` by repeated squaring of ``(Phi^a, S0(a), S1(a))``.

        ``W_P = [Phi^P, S0 Gam, S0 Lam + dt S1 Gam Yh]`` with ``S0(a) = sum_{i<a} Phi^i``,
        ``S1(a) = sum_{s<a} s Phi^{a-1-s}``; for ``P = a + b``: ``S0 = S0(a) + Phi^a S0(b)``,
        ``S1 = Phi^b S1(a) + a S0(b) + S1(b)``.
        """
        Phi, Gam, Lam = self._dt_blocks
        I0 = np.eye(2 * self.sizes[0])
        acc = (I0, np.zeros_like(I0), np.zeros_like(I0), 0)  # (Phi^a, S0, S1, a) of the product so far
        sq = (Phi, I0.copy(), np.zeros_like(I0), 1)
        while P:
            if P & 1:
                acc = _compose(acc, sq)
            P >>= 1
            if P:
                sq = _compose(sq, sq)
        Pa, S0, S1, _ = acc
        return np.hstack([Pa, S0 @ Gam, S0 @ Lam + self.dt_s * (S1 @ (Gam @ self._Yh))])

    def _strategy_block_start(self) -> np.ndarray:
        mx, my, mh = self.sizes
        return np.hstack([np.eye(2 * mx), np.zeros((2 * mx, my + mh))])

    def _strategy_step(self, W: np.ndarray, s: int, tau: float) -> np.ndarray:
        """``W_{s+1}`` from ``W_s`` for a step of length ``tau`` (after s steps of dt)."""
        mx, my, _ = self.sizes
        Phi, Gam, Lam = self._blocks(tau) if tau != self.dt_s else self._dt_blocks
        out = Phi @ W
        out[:, 2 * mx:2 * mx + my] += Gam
        out[:, 2 * mx + my:] += Lam + (s * self.dt_s) * (Gam @ self._Yh)
        return out

    def _assemble(self, W: np.ndarray, c: float) -> np.ndarray:
        """The reduced map from ``W`` and ``c`` (s): ``y_end = y0 + c Yh xh``, ``xh = Bx x0 + By y0``."""
        mx, my, _ = self.sizes
        Wq, Wy, Wh = W[:, :2 * mx], W[:, 2 * mx:2 * mx + my], W[:, 2 * mx + my:]
        Bx, By = self.broadcast[:, :mx], self.broadcast[:, mx:]
        R = np.zeros((2 * mx + my, 2 * mx + my))
        R[:2 * mx, :2 * mx] = Wq
        R[:2 * mx, :mx] += Wh @ Bx
        R[:2 * mx, 2 * mx:] = Wy + Wh @ By
        R[2 * mx:, :mx] = c * (self._Yh @ Bx)
        R[2 * mx:, 2 * mx:] = np.eye(my) + c * (self._Yh @ By)
        return R

    @cached_property
    def _Yh(self) -> np.ndarray:
        """``Y`` restricted to its ``xh`` columns (the others are 0), (N (N-1) n, N N n)."""
        return self.estimate_rate[:, 2 * self.sizes[0] + self.sizes[1]:]

    @cached_property
    def _dt_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._blocks(self.dt_s)


def _compose(first: tuple, then: tuple) -> tuple:
    """``(Phi^{a+b}, S0(a+b), S1(a+b), a+b)`` from the a-step ``first`` and the b-step ``then``."""
    Pa, S0a, S1a, a = first
    Pb, S0b, S1b, b = then
    return Pb @ Pa, S0a + Pa @ S0b, Pb @ S1a + a * S0b + S1b, a + b


def _rho(M: np.ndarray) -> float:
    """Spectral radius; ``inf`` for a matrix with non-finite entries (an overflowed product)."""
    if not M.size:
        return 0.0
    if not np.all(np.isfinite(M)):
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def linearise_sampled_loop(game: Game, graph: Graph, k: float, alpha: float, dt_s: float,
                           nash_equilibrium: np.ndarray | None = None, kink: str = "implicit",
                           h: float = 1e-6) -> LoopLinearisation:
    """Linearise the loop of :func:`robots_nash.sim.simulation.simulate` (IdealPlant) at the NE.

    Per step, with ``xh`` held: ``w = -k v - g(x^i) - (alpha / k) R (L kron I) xh``,
    ``u = w - s`` (``s`` the pull selection, see :func:`pull_derivative`), the exact
    zero-order hold on ``x, v`` and ``y += -alpha dt S (L kron I) xh`` (see
    :class:`LoopLinearisation`). ``g`` (smooth part) is linearised by central differences
    (:func:`estimate_gradient_jacobian`); the nonsmooth pull by :func:`pull_derivative`.

    Parameters
    ----------
    game, graph : the game and communication graph.
    k, alpha : float
        Rule gains (1/s).
    dt_s : float
        Loop step (s).
    nash_equilibrium : (N, n) array, optional
        Defaults to :func:`~robots_nash.model.nash.solve_nash`.
    kink : {"implicit", "explicit"}
        The rule's pull selection.
    h : float
        Relative central-difference step.
    """
    N, n = game.n_agents, game.dim
    xs = (solve_nash(game).x if nash_equilibrium is None
          else np.asarray(nash_equilibrium, dtype=float).reshape(N, n))
    mx, mX = N * n, N * N * n
    own = ((np.arange(N) * (N + 1))[:, None] * n + np.arange(n)).ravel()  # flat (i, i, c)
    off = np.setdiff1d(np.arange(mX), own)
    E_own = np.zeros((mX, mx))
    E_own[own, np.arange(mx)] = 1.0
    P_off = np.zeros((mX, off.size))
    P_off[off, np.arange(off.size)] = 1.0
    Lk = np.kron(graph.laplacian, np.eye(N * n))  # (L kron I) xh: the consensus terms C
    G = estimate_gradient_jacobian(game, xs, h)
    Dx, Dv, Dw, held = pull_derivative(game, xs, dt_s, kink)
    sx, sv = slice(0, mx), slice(mx, 2 * mx)
    sy, sh = slice(2 * mx, 2 * mx + off.size), slice(2 * mx + off.size, None)
    m = 2 * mx + off.size + mX
    W = np.zeros((mx, m))  # dw/dz
    W[:, sx], W[:, sv], W[:, sy] = -G @ E_own, -k * np.eye(mx), -G @ P_off
    W[:, sh] = -(alpha / k) * E_own.T @ Lk
    K = (np.eye(mx) - Dw) @ W
    K[:, sx] -= Dx
    K[:, sv] -= Dv
    if not np.all(np.isfinite(K)):
        raise ParameterError("game", "a finite linearisation of the loop at the NE", "non-finite derivatives")
    Y = np.zeros((off.size, m))
    Y[:, sh] = -alpha * P_off.T @ Lk
    return LoopLinearisation(control=K, estimate_rate=Y, broadcast=np.hstack([E_own, P_off]),
                             held_at_kink=held, nash_equilibrium=xs, dt_s=float(dt_s),
                             n_agents=N, dim=n)


@dataclass
class PeriodicLimit:
    """The periodic stability limit ``Delta*`` of the linearised loop (see :func:`periodic_stability_limit`).

    Attributes
    ----------
    dt_s : float
        Loop step (s).
    largest_stable_s : float or None
        Largest ``Delta = P dt`` such that every multiple of dt up to it has ``rho < 1``
        (None when already ``Delta = dt`` is unstable).
    first_unstable_s : float or None
        ``largest_stable_s + dt``, where ``rho >= 1`` (None when no multiple up to
        ``max_period_s`` is unstable).
    rho_largest_stable, rho_first_unstable : float or None
        ``rho`` there.
    crossing_s : float or None
        The continuous ``Delta`` in between where ``rho(Delta) = 1`` (last step shortened).
    consensus_limit_s : float
        :func:`consensus_period_limit`, ``2 / (alpha lambda_max(L))`` when undirected.
    grounded_limit_s : float
        :func:`grounded_consensus_period_limit`, ``min_j 2 / (alpha lambda_max(L_-j))``.
    max_period_s : float
        Largest ``Delta`` examined.
    """

    dt_s: float
    largest_stable_s: float | None
    first_unstable_s: float | None
    rho_largest_stable: float | None
    rho_first_unstable: float | None
    crossing_s: float | None
    consensus_limit_s: float
    grounded_limit_s: float
    max_period_s: float

    def to_dict(self) -> dict:
        """Plain floats; an infinite bound (N = 1) becomes None (JSON has no inf)."""
        return {key: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for key, v in asdict(self).items()}


def default_max_period(consensus_limit_s: float, dt_s: float) -> float:
    """Default scan range of :func:`periodic_stability_limit`: ``max(3 * limit, 20 dt)`` (s)."""
    return max(3.0 * consensus_limit_s if math.isfinite(consensus_limit_s) else 0.0, 20.0 * dt_s)


def periodic_spectral_radius(game: Game, graph: Graph, k: float, alpha: float, dt_s: float, period_s: float,
                             nash_equilibrium: np.ndarray | None = None, kink: str = "implicit") -> float:
    """``rho(Delta)`` of the linearised one-period map (:meth:`LoopLinearisation.spectral_radius`).

    ``rho < 1``: the NE is locally exponentially stable under periodic communication every
    ``period_s``, the deviation shrinking by about ``rho`` per period; ``rho > 1``: it grows.
    """
    lin = linearise_sampled_loop(game, graph, k, alpha, dt_s, nash_equilibrium, kink)
    return lin.spectral_radius(period_s)


def periodic_stability_limit(game: Game, graph: Graph, k: float, alpha: float, dt_s: float,
                             nash_equilibrium: np.ndarray | None = None, kink: str = "implicit",
                             max_period_s: float | None = None,
                             linearisation: LoopLinearisation | None = None,
                             method: str = "scan") -> PeriodicLimit:
    """Find ``Delta*``, the periodic stability limit of the linearised loop.

    ``method="scan"`` evaluates ``rho`` at ``Delta = P dt`` for ``P = 1, 2, ...`` (one
    matrix product and one eigenvalue problem per P) up to the first ``rho >= 1`` or
    ``max_period_s`` (default :func:`default_max_period`: three times
    :func:`consensus_period_limit`, at least 20 dt). ``method="bisect"`` doubles P until
    ``rho >= 1``, then bisects: O(log P) eigenvalue problems, exact when ``rho(P dt) - 1``
    changes sign once (it does in every case we scanned: ring, path, star, complete; the
    tests compare both). Either way ``rho(Delta) = 1`` is then solved on the continuous
    ``Delta`` between the last stable and the first unstable multiple (brentq, last step
    shortened, see :meth:`LoopLinearisation.period_map`).

    What it finds: the limit is set by the estimates, not by the strategies. For the
    paper's ring(5), k = 4, alpha = 5 the crossing is ``2 / (alpha lambda_max(L)) =
    0.110557`` s to 1e-12 for any dt (0.01 and 0.001 s alike), and just above it
    ``rho(Delta) = alpha Delta lambda_max - 1`` exactly (e.g. 1.1708 at 0.12 s): see
    :func:`grounded_consensus_period_limit` for why. On graphs where no
    ``lambda_max``-eigenvector vanishes at an agent (path, star) the crossing sits just
    below the grounded bound ``min_j 2 / (alpha lambda_max(L_-j))`` (within 0.01 % for
    path(5) and star(5)) and above ``2 / (alpha lambda_max(L))``; k barely matters.

    Parameters
    ----------
    game, graph, k, alpha, dt_s, nash_equilibrium, kink :
        As for :func:`linearise_sampled_loop`.
    max_period_s : float, optional
        Largest ``Delta`` (s) examined.
    linearisation : LoopLinearisation, optional
        Reuse one (the other arguments but ``graph`` and ``alpha`` are then ignored).
    method : {"scan", "bisect"}
    """
    lin = linearisation or linearise_sampled_loop(game, graph, k, alpha, dt_s, nash_equilibrium, kink)
    cons, grounded = consensus_period_limit(alpha, graph), grounded_consensus_period_limit(alpha, graph)
    dt = lin.dt_s
    if max_period_s is None:
        max_period_s = default_max_period(cons, dt)
    P_max = max(1, int(math.floor(max_period_s / dt + 1e-9)))
    if method == "scan":
        found = _scan_multiples(lin, P_max)
    elif method == "bisect":
        found = _bisect_multiples(lin, P_max)
    else:
        raise ParameterError("method", "'scan' or 'bisect'", method)
    P_ok, rho_ok, P_bad, rho_bad = found
    crossing = None
    if P_ok and P_bad:
        crossing = float(brentq(lambda d: math.log(lin.spectral_radius(d)), P_ok * dt, P_bad * dt, xtol=1e-9 * dt))
    return PeriodicLimit(dt, P_ok * dt if P_ok else None, P_bad * dt if P_bad else None, rho_ok, rho_bad,
                         crossing, cons, grounded, P_max * dt)


def _scan_multiples(lin: LoopLinearisation, P_max: int) -> tuple:
    """``(P_ok, rho_ok, P_bad, rho_bad)``: every P up to the first ``rho >= 1`` (0 / None: none)."""
    W = lin._strategy_block_start()
    prev = None
    with np.errstate(over="ignore", invalid="ignore"):
        for P in range(1, P_max + 1):
            W = lin._strategy_step(W, P - 1, lin.dt_s)
            rho = _rho(lin._assemble(W, P * lin.dt_s))
            if rho >= 1.0:
                return P - 1, prev, P, rho
            prev = rho
    return P_max, prev, 0, None


def _bisect_multiples(lin: LoopLinearisation, P_max: int) -> tuple:
    """As :func:`_scan_multiples`, by doubling then bisection on P (assumes one sign change)."""
    dt = lin.dt_s
    rho = {}

    def unstable(P: int) -> bool:
        rho[P] = lin.spectral_radius(P * dt)
        return rho[P] >= 1.0

    lo, hi = 0, 1
    while not unstable(hi):
        if hi == P_max:
            return P_max, rho[P_max], 0, None
        lo, hi = hi, min(2 * hi, P_max)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return lo, rho.get(lo), hi, rho[hi]


# ---- the report ------------------------------------------------------------------------
@dataclass
class TheoryReport:
    """All theory numbers for a scenario."""

    graph: dict
    constants: Constants
    k: float
    alpha: float
    checks: list[TheoremCheck]
    proposals: dict
    #: :func:`periodic_linearisation_summary` (None when no period or no dt was given).
    periodic: dict | None = None

    def to_dict(self) -> dict:
        out = {"graph": self.graph, "constants": asdict(self.constants), "k": self.k,
               "alpha": self.alpha, "theorems": [c.to_dict() for c in self.checks],
               "proposals": self.proposals}
        if self.periodic is not None:
            out["periodic_linearised"] = self.periodic
        return out

    def to_text(self) -> str:
        g, c = self.graph, self.constants
        lines = [f"graph {g['name']}: N = {g['n_agents']}, lambda2 = {g['lambda2']:.4f}, "
                 f"||L|| = {g['norm_L']:.4f}, ||RL|| = {g['norm_RL']:.4f}, "
                 f"||S^T S L|| = {g['norm_STSL']:.4f}",
                 *([f"graph numbers: lambda2, lambda_max, ||L|| {g['methods']['lambda2']}; ||RL|| "
                    f"{g['methods']['norm_RL']}; ||S^T S L|| {g['methods']['norm_STSL']}"] if "methods" in g else []),
                 f"w = {c.w:.4f}, theta = {c.theta:.4f} (||J|| max {c.theta_F:.4f}, augmented "
                 f"{c.theta_augmented:.4f}); {c.method}",
                 f"k = {self.k:g}, alpha = {self.alpha:g}"]
        for chk in self.checks:
            lines.append(f"{chk.theorem}: {'HOLDS' if chk.holds else 'FAILS'}")
            for cond in chk.conditions:
                lines.append(f"  [{'ok' if cond.holds else 'FAIL'}] ({cond.label}) {cond.text}: "
                             f"{cond.lhs:.4g} vs {cond.rhs:.4g}")
            if "tau" in chk.extras:
                t = chk.extras["tau"]
                tau = "undefined (xi^2 <= 0)" if t["tau_s"] is None else f"{t['tau_s']:.4g} s"
                lines.append(f"  tau (eq. tau) = {tau}; xi^2 = {t['xi_squared']:.4g}, "
                             f"a = {t['a']:.4g}, b = {t['b']:.4g}")
            if "beta1" in chk.extras:
                lines.append(f"  beta1 = {chk.extras['beta1']:.4g}, beta2 = {chk.extras['beta2']:.4g}")
        if self.periodic is not None:
            lines.append(periodic_text(self.periodic))
        for th, p in self.proposals.items():
            if p["k"] is None:
                lines.append(f"proposal for Theorem {th}: none ({p['reason']})")
            else:
                lines.append(f"proposal for Theorem {th}: k = {p['k']:.4g}, alpha = {p['alpha']:.4g} "
                             f"({p['reason']})")
        return "\n".join(lines)


#: Above this many per-period states (x, v, y: 2 N n + N (N-1) n) the theory report skips the
#: linearised periodic loop (a dense eigenvalue problem of that size per Delta examined).
LINEARISATION_MAX_STATES = 300


def periodic_linearisation_summary(game: Game, graph: Graph, k: float, alpha: float, dt_s: float,
                                   period_s: float, nash_equilibrium: np.ndarray | None = None,
                                   kink: str = "implicit") -> dict:
    """``rho(Delta)`` at ``period_s`` and the limit ``Delta*`` (:func:`periodic_stability_limit`).

    Returns
    -------
    dict
        ``dt_s``, ``period_s``, ``kink``, ``spectral_radius``, ``held_at_kink`` (agent
        indices), ``limit`` (:meth:`PeriodicLimit.to_dict`); or ``dt_s``, ``period_s`` and
        ``skipped`` (the reason) when the loop is too large (more than
        ``LINEARISATION_MAX_STATES`` per-period states) or has no linearisation. ``Delta*`` is found
        by ``method="bisect"`` (O(log P) eigenvalue problems), ``limit["method"]`` says so.
    """
    out = {"dt_s": float(dt_s), "period_s": float(period_s), "kink": kink}
    N, n = game.n_agents, game.dim
    m = 2 * N * n + N * (N - 1) * n
    if m > LINEARISATION_MAX_STATES:
        return {**out, "skipped": f"the one-period map has {m} states (> {LINEARISATION_MAX_STATES})"}
    try:
        lin = linearise_sampled_loop(game, graph, k, alpha, dt_s, nash_equilibrium, kink)
        limit = periodic_stability_limit(game, graph, k, alpha, dt_s, linearisation=lin, method="bisect")
        rho = lin.spectral_radius(period_s)
    except (ParameterError, np.linalg.LinAlgError) as exc:
        return {**out, "skipped": str(exc)}
    return {**out, "spectral_radius": rho,
            "held_at_kink": np.flatnonzero(lin.held_at_kink).tolist(),
            "limit": {**limit.to_dict(), "method": "bisect"}}


def periodic_text(p: dict) -> str:
    """One line of :meth:`TheoryReport.to_text` for :func:`periodic_linearisation_summary`."""
    head = f"periodic, linearised one-period map (dt = {p['dt_s']:g} s, {p['kink']} pull)"
    if "skipped" in p:
        return f"{head}: not computed ({p['skipped']})"
    rho, lim = p["spectral_radius"], p["limit"]
    verdict = "stable" if rho < 1 else "unstable"
    if lim["first_unstable_s"] is None:
        star = f"no Delta up to {lim['max_period_s']:.4g} s is unstable"
    else:
        cross = "none" if lim["crossing_s"] is None else f"{lim['crossing_s']:.6g} s"
        ok = "none" if lim["largest_stable_s"] is None else f"{lim['largest_stable_s']:g} s"
        star = (f"limit Delta* (rho = 1) = {cross}: largest stable multiple of dt {ok}, "
                f"rho({lim['first_unstable_s']:g} s) = {lim['rho_first_unstable']:.5g}")
    held = f"; held at kink: agents {p['held_at_kink']}" if p["held_at_kink"] else ""
    return (f"{head}: rho(Delta = {p['period_s']:g} s) = {rho:.5g} ({verdict}); {star}; "
            f"2/(alpha lambda_max(L)) = {_seconds(lim['consensus_limit_s'])}, "
            f"min_j 2/(alpha lambda_max(L_-j)) = {_seconds(lim['grounded_limit_s'])}{held}")


def _seconds(v: float | None) -> str:
    return "inf" if v is None else f"{v:.6g} s"


def theory_report(game: Game, graph: Graph, k: float, alpha: float, period_s: float | None = None,
                  nash_equilibrium: np.ndarray | None = None, constants: Constants | None = None,
                  seed: int = 0, dt_s: float | None = None, kink: str = "implicit") -> TheoryReport:
    """Evaluate every theorem for ``k, alpha`` (and ``period_s`` for Theorem 2).

    With ``period_s`` and the loop step ``dt_s`` (s) the report also carries the
    linearised one-period map (:func:`periodic_linearisation_summary`, with the rule's
    ``kink`` selection): ``rho(Delta)`` and the stability limit ``Delta*``.

    Raises
    ------
    AssumptionError
        The graph is disconnected (``lambda2 = 0``: a snapshot of a changing graph), where no
        theorem applies.
    """
    if not graph.lambda2 > 0:
        raise AssumptionError(f"Assumption 3 violated: the graph '{graph.name}' is disconnected (lambda2 = 0), "
                              "so no theorem applies and no gains can be checked")
    c = constants or estimate_constants(game, nash_equilibrium=nash_equilibrium, seed=seed)
    checks = [theorem1(k, alpha, c.theta, c.w, graph)]
    if not graph.directed:
        checks += [theorem2(k, alpha, c.theta, c.w, graph, period_s), theorem4(k, alpha, c.theta, c.w, graph)]
    proposals = {th: propose_gains(th, c.theta, c.w, graph) for th in (["1"] if graph.directed else ["1", "2", "4"])}
    periodic = None
    if period_s is not None and dt_s is not None:
        periodic = periodic_linearisation_summary(game, graph, k, alpha, dt_s, period_s, nash_equilibrium, kink)
    return TheoryReport(graph=graph.summary(), constants=c, k=k, alpha=alpha, checks=checks, proposals=proposals,
                        periodic=periodic)
