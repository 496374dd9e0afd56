"""The theorems' conditions on the gains ``k`` and ``alpha``: Theorem 1 (eq. ``csur``, continuous
communication) and Corollary 1 (weight-balanced digraphs), Theorem 2 (periodic communication,
eq. ``dsur``, with the period bound of eq. ``tau``), Theorem 4 (dynamic event-triggered
communication, eqs. ``eta`` and ``der``, with ``beta_1``, ``beta_2``), and gains proposed to meet them.

Every condition is reported with both sides (:class:`Condition`) so a reader can see by how much
it holds or fails. The conditions are *sufficient*: a run may converge although one fails. The
constants ``w`` and ``theta`` they take come from :func:`robots_nash.model.operator.estimate_constants`;
the graph numbers ``lambda2``, ``||RL||``, ``||L||``, ``||S^T S L||`` from :class:`~robots_nash.model.graphs.Graph`.
The labels ``1a`` .. ``4d`` (and ``2e``) name a theorem's inequalities in the order the paper states them.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from ..graphs import Graph

__all__ = ["Condition", "TheoremCheck", "event_betas", "propose_gains", "tau_bound", "theorem1", "theorem2",
           "theorem4"]


@dataclass
class Condition:
    """One inequality ``lhs > rhs`` of a theorem.

    Attributes
    ----------
    label : str
        The theorem's number and the inequality's letter, e.g. ``"2e"``.
    text : str
        The inequality as the paper writes it (ASCII).
    lhs, rhs : float
        Its two sides.
    """

    label: str
    text: str
    lhs: float
    rhs: float

    @property
    def holds(self) -> bool:
        """``lhs > rhs``."""
        return bool(self.lhs > self.rhs)

    def to_dict(self) -> dict:
        """The fields and ``holds`` (JSON-ready)."""
        return {**asdict(self), "holds": self.holds}


@dataclass
class TheoremCheck:
    """The conditions of one theorem for given parameters.

    Attributes
    ----------
    theorem : str
        ``"Theorem 1"``, ``"Corollary 1"``, ``"Theorem 2"`` or ``"Theorem 4"``.
    conditions : list of Condition
    extras : dict
        Numbers the theorem defines beside its conditions: ``tau`` (:func:`tau_bound`) for
        Theorem 2, ``beta1`` and ``beta2`` (:func:`event_betas`) for Theorem 4.
    """

    theorem: str
    conditions: list[Condition]
    extras: dict = field(default_factory=dict)

    @property
    def holds(self) -> bool:
        """Every condition holds."""
        return all(c.holds for c in self.conditions)

    def to_dict(self) -> dict:
        """``theorem``, ``holds``, ``conditions`` (:meth:`Condition.to_dict`) and the extras."""
        return {"theorem": self.theorem, "holds": self.holds,
                "conditions": [c.to_dict() for c in self.conditions], **self.extras}


def _gain_conditions(prefix: str, k: float, alpha: float, theta: float, w: float, lam2: float, RL: float,
                     Lnorm: float, c: float, extra_lambda: bool) -> list[Condition]:
    """Conditions a, b, c on ``k`` shared by Theorems 1, 2, 4: ``k > max{2 theta / w,
    theta + sqrt(theta^2 + c alpha ||RL||), ||RL|| / lambda2 (+ ||L|| / (2 lambda2) when extra_lambda)}``."""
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


def theorem1(k: float, alpha: float, theta: float, w: float, graph: Graph) -> TheoremCheck:
    """Theorem 1 (continuous communication, eq. ``csur``): conditions 1a-1d; Corollary 1 for a
    weight-balanced digraph (``lambda2`` then that of the graph's symmetric part, see
    :attr:`~robots_nash.model.graphs.Graph.lambda2`)."""
    lam2, RL = graph.lambda2, graph.norm_RL
    conds = _gain_conditions("1", k, alpha, theta, w, lam2, RL, graph.norm_L, 1.0, False)
    conds.append(Condition("1d", "alpha (lambda2 - ||RL||/k) > theta + k^2 theta / 4",
                           alpha * (lam2 - RL / k), theta + k * k * theta / 4))
    return TheoremCheck("Corollary 1" if graph.directed else "Theorem 1", conds)


def tau_bound(k: float, alpha: float, theta: float, graph: Graph) -> dict:
    """Eq. ``tau``: the upper bound on the period of Theorem 2, with ``xi``, ``a``, ``b``.

    ``tau = ln(1 + a xi / (a + b + b xi)) / a``, ``a = (theta + 1) / alpha``, ``b = alpha ||S^T S L||``.

    Returns
    -------
    dict
        ``xi_squared``, ``a``, ``b`` and ``tau_s`` (s); ``tau_s`` is None when ``xi^2 <= 0``
        (the bound does not exist for these gains).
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


def theorem2(k: float, alpha: float, theta: float, w: float, graph: Graph,
             period_s: float | None = None) -> TheoremCheck:
    """Theorem 2 (periodic communication every ``period_s`` s, eq. ``dsur``): conditions 2a-2d and,
    given a period, 2e ``Delta < tau`` (eq. ``tau``, :func:`tau_bound`, also in ``extras["tau"]``)."""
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


def event_betas(k: float, alpha: float, graph: Graph) -> tuple[float, float]:
    """``beta_1 = alpha ||RL|| / k``, ``beta_2 = (alpha - 1) k ||L|| / 2`` (below eq. ``eta``): the weights
    of the measurement error in the dynamic trigger, eqs. ``eta`` and ``der``."""
    return alpha * graph.norm_RL / k, (alpha - 1) * k * graph.norm_L / 2


def theorem4(k: float, alpha: float, theta: float, w: float, graph: Graph) -> TheoremCheck:
    """Theorem 4 (dynamic event-triggered communication, eqs. ``eta`` and ``der``): conditions 4a-4d,
    stated below eq. ``eta``, and ``beta_1``, ``beta_2`` (:func:`event_betas`) in ``extras``."""
    lam2, RL, Ln = graph.lambda2, graph.norm_RL, graph.norm_L
    conds = _gain_conditions("4", k, alpha, theta, w, lam2, RL, Ln, 2.0, True)
    conds.append(Condition(
        "4d", "(alpha - 1)(lambda2 - ||RL||/k - ||L||/(2k)) > theta + k^2 theta / 4 - ||RL||/k",
        (alpha - 1) * (lam2 - RL / k - Ln / (2 * k)), theta + k * k * theta / 4 - RL / k))
    b1, b2 = event_betas(k, alpha, graph)
    return TheoremCheck("Theorem 4", conds, {"beta1": b1, "beta2": b2})


# ---- gain proposals ------------------------------------------------------------------------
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
