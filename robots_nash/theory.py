"""The paper's theory, evaluated: w, theta, Theorems 1, 2, 4 (and Corollary 1), tau, beta_1, beta_2.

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
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .games import Game
from .graphs import Graph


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


def estimate_constants(game: Game, region: tuple[np.ndarray, np.ndarray] | None = None,
                       samples: int = 64, seed: int = 0,
                       nash_equilibrium: np.ndarray | None = None) -> Constants:
    """Estimate ``w`` and ``theta`` on ``region`` (see the module docstring).

    Parameters
    ----------
    region : (low, high), each (N, n), optional
    samples : int
        Uniform samples in the box (seeded), in addition to the box centre and the NE.
    """
    extra = [] if nash_equilibrium is None else [np.asarray(nash_equilibrium)]
    lo, hi = default_region(game, extra) if region is None else (np.asarray(region[0]), np.asarray(region[1]))
    rng = np.random.default_rng(seed)
    pts = [0.5 * (lo + hi)] + extra + [lo + (hi - lo) * rng.random(lo.shape) for _ in range(samples)]
    w, tF, tA = np.inf, 0.0, 0.0
    aug = game.n_agents**2 * game.dim <= 2500
    for p in pts:
        J = pseudo_gradient_jacobian(game, p)
        w = min(w, float(np.linalg.eigvalsh(0.5 * (J + J.T))[0]))
        tF = max(tF, float(np.linalg.norm(J, 2)))
        if aug:
            tA = max(tA, augmented_jacobian_norm(game, p))
    method = (f"central differences at {len(pts)} points (box centre, "
              f"{'NE, ' if extra else ''}{samples} seeded uniform samples, seed {seed})")
    if not aug:
        method += "; augmented Lipschitz constant skipped (N^2 n > 2500)"
    return Constants(w=w, theta=max(tF, tA), theta_F=tF, theta_augmented=tA,
                     region_low=lo.tolist(), region_high=hi.tolist(), samples=len(pts), method=method)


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

    def to_dict(self) -> dict:
        return {"graph": self.graph, "constants": asdict(self.constants), "k": self.k,
                "alpha": self.alpha, "theorems": [c.to_dict() for c in self.checks],
                "proposals": self.proposals}

    def to_text(self) -> str:
        g, c = self.graph, self.constants
        lines = [f"graph {g['name']}: N = {g['n_agents']}, lambda2 = {g['lambda2']:.4f}, "
                 f"||L|| = {g['norm_L']:.4f}, ||RL|| = {g['norm_RL']:.4f}, "
                 f"||S^T S L|| = {g['norm_STSL']:.4f}",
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
        for th, p in self.proposals.items():
            if p["k"] is None:
                lines.append(f"proposal for Theorem {th}: none ({p['reason']})")
            else:
                lines.append(f"proposal for Theorem {th}: k = {p['k']:.4g}, alpha = {p['alpha']:.4g} "
                             f"({p['reason']})")
        return "\n".join(lines)


def theory_report(game: Game, graph: Graph, k: float, alpha: float, period_s: float | None = None,
                  nash_equilibrium: np.ndarray | None = None, constants: Constants | None = None,
                  seed: int = 0) -> TheoryReport:
    """Evaluate every theorem for ``k, alpha`` (and ``period_s`` for Theorem 2)."""
    c = constants or estimate_constants(game, nash_equilibrium=nash_equilibrium, seed=seed)
    checks = [theorem1(k, alpha, c.theta, c.w, graph)]
    if not graph.directed:
        checks += [theorem2(k, alpha, c.theta, c.w, graph, period_s), theorem4(k, alpha, c.theta, c.w, graph)]
    proposals = {th: propose_gains(th, c.theta, c.w, graph) for th in (["1"] if graph.directed else ["1", "2", "4"])}
    return TheoryReport(graph=graph.summary(), constants=c, k=k, alpha=alpha, checks=checks, proposals=proposals)
