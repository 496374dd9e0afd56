"""A control-barrier-function safety filter between the rule (eq. ``dsur``) and the motors.

The robots are double integrators (``p_i'' = u_i``), so distances are kept with second-order
(exponential) control barrier functions. For a pair ``(i, j)`` within the sensing radius,
``h_ij = ||p_i - p_j||^2 - D^2`` and the filter asks

    h'' + k1 h' + k0 h >= 0,     h' = 2 p_ij . v_ij,   h'' = 2 ||v_ij||^2 + 2 p_ij . (u_i - u_j),

(``p_ij = p_i - p_j``, ``v_ij = v_i - v_j``). With ``s^2 + k1 s + k0`` Hurwitz (``k0, k1 > 0``) and
``h(0) >= 0``, ``h' (0) + r h(0) >= 0`` (``r`` its slower root; robots at rest satisfy it), ``h``
stays non-negative in continuous time. Each robot takes a share of each pair's condition
(decentralised certificates, Wang, Ames & Egerstedt 2017). With ``split = "half"`` (the default,
Robotarium's symmetric split) it takes half of every term,

    2 p_ij . u_i >= -||v_ij||^2 - k1 p_ij . v_ij - k0 h_ij / 2;

with ``split = "own"`` it takes half of the ``||v_ij||^2`` and ``k0 h`` terms and answers for its
*own* velocity's part of ``k1 h'`` (``h' = 2 p_ij . v_i - 2 p_ij . v_j``):

    2 p_ij . u_i >= -||v_ij||^2 - 2 k1 p_ij . v_i - k0 h_ij / 2.

Either way the two robots' rows add up to the pair's condition whenever both are filtered. The
"own" split has a feasibility certificate: braking, ``u_i = -k1 v_i``, meets every pair row with
``h_ij >= 0`` (the row reduces to ``0 >= -||v_ij||^2 - k0 h_ij / 2``) and every wall row of a robot
inside the walls, so robot i's QP is feasible whenever no sensed pair or wall is already violated and
(with ``ctrl_limit``) ``k1 |v_i|_inf <= ctrl_limit``. Under the "half" split a robot at rest that
neighbours press on from all sides (caged) must accelerate away from each of them at once: infeasible
(``coverage_crowded_row``: 547 of 3000 steps, all of them such cages, none caused by the walls). The price
of "own": a robot at rest never yields to one approaching it (its rows ask nothing of it), so crowds
jam further from their targets (``coverage_crowded_row``: the largest final distance from the NE is 0.60 m
against 0.40 m with "half"), which is why "half" stays the default. ``split = "blend"`` shares pair
by pair, by the pair's closing speed ``c = -p_ij . v_ij / ||p_ij||`` (the same for both robots):
``theta = clip(1 - c / blend_speed, 0, 1)`` and the damping term ``k1 ((1 + theta) p_ij . v_i -
(1 - theta) p_ij . v_j)``: "own" (theta = 1) unless the pair closes, "half" (theta = 0) once it
closes at ``blend_speed`` or faster (the rows still add up to the pair's condition). Why: under
"half" a robot's row counts its own braking as closing in on the neighbour behind it (the split
assumes nothing of the neighbour's control), so a settled crowd that turns as a rigid body cannot
brake and keeps circulating (``coverage_crowded``: still at 0.046 m/s after 40 s); under "blend" the
non-closing pairs of the turning crowd are "own", braking is allowed, and it comes to rest, while an
approached robot still yields as under "half". It has no feasibility certificate ("own"'s is lost
once a pair closes): on ``coverage_crowded_row`` it has more infeasible steps than "half". The arena
walls ``lo_a <= p_{i,a} <= hi_a`` get the same condition on ``h = hi_a - p_{i,a}`` and
``h = p_{i,a} - lo_a`` (``h'' = -u_{i,a}``, ``u_{i,a}``), fully the robot's own. Robot i then solves

    min ||u_i - u_nom_i||^2   s.t. its pair and wall rows,   |u_i|_inf <= ctrl_limit (when set),

exactly, with a dual active-set method (Goldfarb & Idnani 1983 with an identity Hessian:
:func:`project_polytope`), compiled. When ``u_nom_i`` meets every row it is returned unchanged
(bit for bit), so robots far apart run exactly as without the filter. Planar robots first try
their last step's active set (one or two rows, remembered by identity) in closed form and keep it
when it is a KKT point (:func:`_warm_solution`; the problem is strictly convex, so that is the
same minimiser up to rounding): in a crowd most QPs then cost one pass over the rows.

**Infeasible QP** (e.g. a robot squeezed between two neighbours and a wall, or a ctrl_limit too
small to brake): the ctrl_limit box stays hard (the actuators saturate anyway) and every barrier
row gets a slack, ``min ||u_i - u_nom_i||^2 + w sum_k s_k^2`` s.t. ``g_k . u_i + s_k >= c_k``
(rows scaled to unit normals, ``w = slack_weight``): the control that violates the barrier
rows least in the least-squares sense, ties broken towards ``u_nom_i``. It always has a solution;
it is counted (``infeasible_steps``). A non-finite result (never seen) would fall back to
``u_nom_i`` clipped to the box.

**Symmetry breaking** (a head-on approach has no lateral force and would end in a deadlock):
robot i adds ``swerve * c_ij * t_ij`` to its nominal control for each pair whose row its nominal
control violates, with ``c_ij = max(0, (v_i - v_j) . e_ij)`` the closing speed,
``e_ij = (p_j - p_i) / ||p_j - p_i||`` and ``t_ij = (e_y, -e_x)`` (the right-hand side of the
line to j): both robots keep to their right, as on a road, and pass each other. It acts only on
approaching pairs whose constraint binds, and vanishes when they are at rest (no drift at an
equilibrium). Planar strategies (n = 2) only.

Units are strategy units (the caller converts metres). Nothing here imports MuJoCo.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, check_positive
from .cells import cell_list
from .compiled import njit, njit_inline

__all__ = ["FEASIBLE", "FALLBACK", "INFEASIBLE", "SPLITS", "STAT_FIELDS", "SafetyFilter", "SafetyForm",
           "filter_controls", "filter_robot", "kkt_residual", "min_pair_distance", "project_polytope", "safety_off"]

#: What :func:`project_polytope` returns.
FEASIBLE, INFEASIBLE, FALLBACK = 0, 1, 2
#: The entries of ``SafetyForm.stats``.
STAT_FIELDS = ("interventions", "steps_with_interventions", "infeasible_steps", "infeasible_robot_steps",
               "max_correction", "min_sensed_distance", "steps", "qp_iterations", "warm_starts")
_INTERV, _STEPS_I, _INF_STEPS, _INF_ROBOTS, _MAXCORR, _MINDIST, _STEPS, _ITERS, _WARM = range(9)
#: How a pair's condition is shared between its two robots (see the module docstring).
SPLITS = ("half", "own", "blend")
#: Below this many robots the neighbour scan tests every pair (the cell list would not pay).
GRID_MIN_ROBOTS = 32
#: Most pair rows per robot in the one-pass pair list (see :func:`pair_capacity`).
PAIR_CAP = 64
_TOL = 1e-12  # violation tolerance of a unit-normal row, relative to the problem's scale
_DEP = 1e-14  # below this |z|^2 a row is taken as dependent on the active ones (unit normals)


@dataclass(frozen=True)
class SafetyFilter:
    """The safety filter's settings, in strategy units.

    Parameters
    ----------
    min_distance : float
        ``D`` > 0: the smallest allowed distance between two robots' centres.
    k0, k1 : float
        Gains of ``h'' + k1 h' + k0 h >= 0`` (1/s^2 and 1/s), both > 0. The defaults put both
        roots of ``s^2 + k1 s + k0`` at -2 /s.
    sensing_radius : float, optional
        Neighbours within this distance are considered (default ``5 D``); must exceed ``D``.
    arena_lo, arena_hi : (n,) arrays, optional
        The arena's walls (both or neither): ``arena_lo < arena_hi`` componentwise.
    ctrl_limit : float, optional
        ``|u_{i,a}| <= ctrl_limit``, a hard constraint of every QP.
    swerve : float
        Gain (1/s) of the keep-right symmetry breaking (0: off); see the module docstring.
    slack_weight : float
        ``w`` of the fallback for infeasible QPs (> 0).
    split : {"half", "own", "blend"}
        How a pair's condition is shared (see the module docstring): "half" (Robotarium's symmetric
        halves), "own" (each robot answers for its own velocity's damping term; its QP is then
        feasible while the constraints hold and braking, ``-k1 v_i``, fits ``ctrl_limit``) or "blend"
        ("own" unless the pair closes, "half" once it closes at ``blend_speed``).
    blend_speed : float
        Closing speed (units / s, > 0) at which "blend" is all "half".
    """

    min_distance: float
    k0: float = 4.0
    k1: float = 4.0
    sensing_radius: float | None = None
    arena_lo: tuple | np.ndarray | None = None
    arena_hi: tuple | np.ndarray | None = None
    ctrl_limit: float | None = None
    swerve: float = 1.0
    slack_weight: float = 1e4
    split: str = "half"
    blend_speed: float = 0.05

    def __post_init__(self):
        check_positive("min_distance", self.min_distance)
        check_positive("k0", self.k0)
        check_positive("k1", self.k1)
        check_positive("slack_weight", self.slack_weight)
        if self.sensing_radius is not None:
            check_positive("sensing_radius", self.sensing_radius)
            if not self.sensing_radius > self.min_distance:
                raise ParameterError("sensing_radius", f"> min_distance = {self.min_distance:g}", self.sensing_radius)
        if self.ctrl_limit is not None:
            check_positive("ctrl_limit", self.ctrl_limit)
        if not (isinstance(self.swerve, (int, float)) and math.isfinite(self.swerve) and self.swerve >= 0):
            raise ParameterError("swerve", "a finite number >= 0", self.swerve)
        check_positive("blend_speed", self.blend_speed)
        if self.split not in SPLITS:
            raise ParameterError("split", f"one of {SPLITS}", self.split)
        if (self.arena_lo is None) != (self.arena_hi is None):
            raise ParameterError("arena_lo, arena_hi", "both or neither", (self.arena_lo, self.arena_hi))
        if self.arena_lo is not None:
            lo, hi = np.asarray(self.arena_lo, dtype=float), np.asarray(self.arena_hi, dtype=float)
            if lo.ndim != 1 or lo.shape != hi.shape or not np.all(np.isfinite(lo) & np.isfinite(hi)) \
                    or not np.all(lo < hi):
                raise ParameterError("arena_lo, arena_hi", "finite (n,) arrays with arena_lo < arena_hi",
                                     (self.arena_lo, self.arena_hi))

    @property
    def radius(self) -> float:
        """The sensing radius in use."""
        return 5.0 * self.min_distance if self.sensing_radius is None else float(self.sensing_radius)

    def compiled_form(self, n_agents: int, dim: int, n_records: int) -> SafetyForm:
        """The loop's form of this filter for ``n_agents`` robots of dimension ``dim``, with room for
        ``n_records`` recorded correction rows."""
        if self.arena_lo is not None and np.asarray(self.arena_lo).shape != (dim,):
            raise ParameterError("arena_lo", f"shape ({dim},)", np.asarray(self.arena_lo).shape)
        walls = self.arena_lo is not None
        lo = np.asarray(self.arena_lo, dtype=float) if walls else np.full(dim, -np.inf)
        hi = np.asarray(self.arena_hi, dtype=float) if walls else np.full(dim, np.inf)
        ulim = np.inf if self.ctrl_limit is None else float(self.ctrl_limit)
        kv = (2.0 * self.k1, 0.0) if self.split == "own" else (self.k1, self.k1)
        blend = self.blend_speed if self.split == "blend" else 0.0
        return _form(True, (self.min_distance, self.k0, self.k1, self.radius, ulim, self.swerve, self.slack_weight, kv,
                            blend),
                     walls, lo, hi, (n_agents, dim, n_records))


class SafetyForm(NamedTuple):
    """The filter as the one loop reads it (strategy units), with its scratch and statistics.

    Attributes
    ----------
    on : bool
        False: the loop skips the filter (every array below is (1,)-sized).
    d2, k0, k1, r2 : float
        ``D^2``, the gains, the squared sensing radius.
    kvi, kvj : float
        The pair row's damping term is ``kvi p_ij . v_i - kvj p_ij . v_j`` (``split``: "own" 2 k1, 0;
        "half" k1, k1).
    blend : float
        ``blend_speed`` with ``split = "blend"`` (then ``kvi, kvj = k1 (1 + theta), k1 (1 - theta)`` pair
        by pair), else 0.
    walls : bool; lo, hi : (n,)
        Arena walls (``-inf`` / ``inf`` without).
    ulim : float
        ``ctrl_limit`` (``inf`` without).
    swerve, soft : float
        Keep-right gain; ``1 / sqrt(slack_weight)`` (the fallback's slack column).
    u_nom : (N, n)
        The rule's control (after overrides) of the last filtered step.
    corr : (R, N)
        Largest ``||u_filtered - u_nom||`` of each robot between record ``r`` and ``r + 1``.
    acted : (N,) int64
        Steps at which the filter changed each robot's control.
    stats : (len(STAT_FIELDS),)
        See :data:`STAT_FIELDS` (``min_sensed_distance`` over pairs within the sensing radius).
    G, c : (M, n) rows and (M,) right-hand sides of one robot's QP; y, y0 : (d,) its unknowns (the
    control, then the fallback's slacks) and centre; act : (d,) int64; lam, r, z, wv : (d,);
    gram : (d, d) (a Cholesky factor); nbr : (N,) int64: scratch. cell, order : (N,) int64 and
    start : (C + 2,) int64: the cell list (each robot's cell, the robots sorted by cell, where each
    cell's robots start in ``order``). warm : (N, n): each robot's last fallback solution (the
    fallback's start at its next infeasible step); cert : (N, 4) int64: each robot's last infeasibility
    certificate (how many rows, then their identities: the neighbour for a pair row, ``-1 - k`` for
    the k-th wall or box row); wact : (N, 3) int64: each robot's last active set when its QP was feasible
    (how many rows, 0 to 2, then their identities as in ``cert``; :func:`_warm_solution`); qcert : (2,)
    int64: how many rows :func:`project_polytope`'s last INFEASIBLE left in ``act`` (the violated row
    last), and how many were active at its last FEASIBLE. pg (N (C + 4 n), n), pc and pn (N (C + 4 n),), deg (N,)
    int64: the pair rows of one step (:func:`_pair_rows`; robot i's ``deg[i]`` rows at
    ``i (C + 4 n)``, ``C = pair_capacity(N)``, followed by room for its wall and box rows).
    """

    on: bool
    d2: float
    k0: float
    k1: float
    kvi: float
    kvj: float
    blend: float
    r2: float
    walls: bool
    lo: np.ndarray
    hi: np.ndarray
    ulim: float
    swerve: float
    soft: float
    u_nom: np.ndarray
    corr: np.ndarray
    acted: np.ndarray
    stats: np.ndarray
    G: np.ndarray
    c: np.ndarray
    y: np.ndarray
    y0: np.ndarray
    act: np.ndarray
    lam: np.ndarray
    r: np.ndarray
    z: np.ndarray
    gram: np.ndarray
    wv: np.ndarray
    nbr: np.ndarray
    cell: np.ndarray
    order: np.ndarray
    start: np.ndarray
    warm: np.ndarray
    cert: np.ndarray
    wact: np.ndarray
    qcert: np.ndarray
    pg: np.ndarray
    pc: np.ndarray
    pn: np.ndarray
    deg: np.ndarray


def _form(on: bool, gains: tuple, walls: bool, lo, hi, shape: tuple[int, int, int]) -> SafetyForm:
    """The form from ``gains = (D, k0, k1, sensing radius, ctrl limit, swerve, slack weight, (kvi, kvj))`` and
    ``shape = (N, n, recorded rows)``, with its work arrays."""
    D, k0, k1, radius, ulim, swerve, weight, (kvi, kvj), blend = gains
    N, n, n_rec = shape
    M = (N - 1) + 4 * n if on else 1
    d = max(n + (N - 1) + 2 * n, M, n * n) if on else 1
    NC = N * (pair_capacity(N) + 4 * n) if on and n == 2 and N >= GRID_MIN_ROBOTS else 1
    stats = np.zeros(len(STAT_FIELDS))
    stats[_MINDIST] = np.inf
    return SafetyForm(bool(on), float(D) ** 2, float(k0), float(k1), float(kvi), float(kvj), float(blend),
                      float(radius) ** 2,
                      bool(walls),
                      np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float), float(ulim),
                      float(swerve), 1.0 / math.sqrt(weight), np.zeros((N, n) if on else (1, 1)),
                      np.zeros((n_rec, N) if on else (1, 1)), np.zeros(N if on else 1, dtype=np.int64), stats,
                      np.zeros((M, n)), np.zeros(M), np.zeros(d), np.zeros(d), np.zeros(d, dtype=np.int64),
                      np.zeros(d), np.zeros(d), np.zeros(d), np.zeros((d, d)), np.zeros(d),
                      np.zeros(N if on else 1, dtype=np.int64), np.zeros(N if on else 1, dtype=np.int64),
                      np.zeros(N if on else 1, dtype=np.int64), np.zeros(_cells(N) + 2 if on else 1, dtype=np.int64),
                      np.full((N, n) if on else (1, 1), np.nan), np.zeros((N if on else 1, 4), dtype=np.int64),
                      np.zeros((N if on else 1, 3), dtype=np.int64), np.zeros(2, dtype=np.int64),
                      np.zeros((NC, n)), np.zeros(NC), np.zeros(NC, dtype=np.int64),
                      np.zeros(N if on else 1, dtype=np.int64))


def pair_capacity(N: int) -> int:
    """How many pair rows per robot the one-pass pair list (:func:`_pair_rows`) has room for; a step
    where a robot has more falls back to the per-robot scan (same rows, same order)."""
    return min(N - 1, PAIR_CAP)


def _cells(N: int) -> int:
    """The most cells the cell list may use for ``N`` robots."""
    return 4 * N + 16


def safety_off(n: int) -> SafetyForm:
    """The form of a run without the filter (the loop skips it)."""
    return _form(False, (1.0, 1.0, 1.0, 2.0, np.inf, 0.0, 1.0, (1.0, 1.0), 0.0), False, np.zeros(n), np.zeros(n),
                 (1, n, 1))


# ---- the QP: projection onto a polytope -------------------------------------------------------
@njit_inline
def _slack(G, c, k, n, ms, soft, y):
    """``c_k - row_k . y`` (> 0: row k violated); rows ``k < ms`` carry ``soft`` at column ``n + k``."""
    s = c[k]
    for a in range(n):
        s -= G[k, a] * y[a]
    if k < ms:
        s -= soft * y[n + k]
    return s


@njit_inline
def _slack2(G, c, k, y0, y1):
    """:func:`_slack` of a planar row without slack column at ``y = (y0, y1)``: the same operations."""
    return c[k] - G[k, 0] * y0 - G[k, 1] * y1


@njit_inline
def _dot(G, j, k, n, ms, soft):
    """``row_j . row_k`` (with the implicit slack columns)."""
    g = 0.0
    for a in range(n):
        g += G[j, a] * G[k, a]
    if j == k and j < ms:
        g += soft * soft
    return g


@njit_inline
def _refactor(G, n, ms, soft, act, q, L):
    """``L`` (its leading q x q lower triangle): the Cholesky factor of the active rows' Gram matrix."""
    for j in range(q):
        for k in range(j + 1):
            t = _dot(G, act[j], act[k], n, ms, soft)
            for i in range(k):
                t -= L[j, i] * L[k, i]
            L[j, k] = math.sqrt(max(t, 1e-300)) if k == j else t / L[k, k]


@njit
def project_polytope(G, c, m, n, ms, soft, y, ws, tol):
    """Project ``y`` onto ``{y : row_k . y >= c_k, k < m}`` (Euclidean), in place.

    Row k is ``G[k, :n]`` followed, for ``k < ms``, by ``soft`` at column ``n + k`` (a slack
    variable of its own): ``y`` has ``n + ms`` entries. Goldfarb-Idnani's dual active-set method for
    ``min ||y - y0||^2``: start at the unconstrained minimum ``y0``, add the most violated row, step in
    the primal along its normal projected off the active rows (and in the dual), dropping an active
    row whose multiplier would turn negative. The active rows' Gram matrix is kept as a Cholesky
    factor, extended by one row per addition (refactored after a drop). Finite; exact up to
    rounding. Rows should have (about) unit normals: ``tol`` is then the accepted violation.

    Parameters
    ----------
    G : (M, >= n) float; c : (M,) float
        Rows and right-hand sides; the first ``m`` are the problem.
    m, n, ms : int; soft : float
        Rows, columns of ``G`` used, rows with a slack column, the slack coefficient.
    y : (>= n + ms,) float
        The centre ``y0`` on entry, the projection on return.
    ws : tuple
        ``(act, lam, gram, r, z, wv, stats, qcert)`` of a :class:`SafetyForm` (:func:`_parts`): scratch
        (active rows, their multipliers, the factor, three vectors), the statistics (the iteration
        count) and where an INFEASIBLE leaves its certificate's size (``act[:qcert[0]]``: the active
        rows, then the violated row they imply infeasible) and a FEASIBLE its active set's
        (``act[:qcert[1]]``).
    tol : float
        Rows violated by at most this count as met.

    Returns
    -------
    int
        ``FEASIBLE``, ``INFEASIBLE`` (a violated row is implied infeasible by the active ones) or
        ``FALLBACK`` (the iteration cap was hit: a safeguard that the method's finiteness makes dead).
    """
    act, lam, L, r, z, wv, stats, qcert = ws
    q = 0
    cap = 8 * (m + n) + 16
    it = 0
    while it < cap:
        it += 1
        p, worst = -1, tol
        for k in range(m):
            s = _slack(G, c, k, n, ms, soft, y)
            if s > worst:
                active = False
                for j in range(q):
                    if act[j] == k:
                        active = True
                if not active:
                    p, worst = k, s
        if p < 0:
            stats[_ITERS] += it
            qcert[1] = q
            return FEASIBLE
        lp = 0.0
        gp2 = _dot(G, p, p, n, ms, soft)
        while it < cap:
            it += 1
            for j in range(q):  # wv = L^-1 N^T g_p, r = L^-T wv = (N^T N)^-1 N^T g_p
                t = _dot(G, act[j], p, n, ms, soft)
                for i in range(j):
                    t -= L[j, i] * wv[i]
                wv[j] = t / L[j, j]
            for j in range(q - 1, -1, -1):
                t = wv[j]
                for i in range(j + 1, q):
                    t -= L[i, j] * r[i]
                r[j] = t / L[j, j]
            zz = 0.0  # z = g_p - N r; its slack part lives on p and the active rows only
            for a in range(n):
                za = G[p, a]
                for j in range(q):
                    za -= r[j] * G[act[j], a]
                z[a] = za
                zz += za * za
            if p < ms:
                zz += soft * soft
            for j in range(q):
                if act[j] < ms:
                    zz += (r[j] * soft) ** 2
            t1 = np.inf
            if zz > _DEP * gp2:
                t1 = max(_slack(G, c, p, n, ms, soft, y), 0.0) / zz
            t2, jd = np.inf, -1
            for j in range(q):
                if r[j] > 1e-12:
                    ratio = lam[j] / r[j]
                    if ratio < t2:
                        t2, jd = ratio, j
            if t1 == np.inf and t2 == np.inf:  # g_p = sum_j r_j g_act[j] with every r_j <= 0: a certificate
                stats[_ITERS] += it
                act[q] = p
                qcert[0] = q + 1
                return INFEASIBLE
            t = min(t1, t2)
            if t1 < np.inf:  # the primal step (none along a dependent row)
                for a in range(n):
                    y[a] += t * z[a]
                if p < ms:
                    y[n + p] += t * soft
                for j in range(q):
                    if act[j] < ms:
                        y[n + act[j]] -= t * r[j] * soft
            for j in range(q):
                lam[j] -= t * r[j]
            lp += t
            if t1 <= t2:  # p joins the active set; the factor grows by one row
                for i in range(q):
                    L[q, i] = wv[i]
                L[q, q] = math.sqrt(zz)
                act[q], lam[q] = p, lp
                q += 1
                break
            for j in range(jd, q - 1):  # drop the blocking row and refactor
                act[j], lam[j] = act[j + 1], lam[j + 1]
            q -= 1
            _refactor(G, n, ms, soft, act, q, L)
    stats[_ITERS] += it
    return FALLBACK


# ---- one robot, all robots ---------------------------------------------------------------------


@njit_inline
def _grid(x, grid, r2):
    """Sort the robots into a cell list for this step: square cells of side ``h >= sensing radius``
    on the first (up to) two coordinates, by a stable counting sort into ``f.cell``, ``f.start``,
    ``f.order`` (O(N + cells)). Returns ``(ny, h)``; ``ny = 0`` when the grid is not used (fewer than
    :data:`GRID_MIN_ROBOTS` robots, or a non-finite coordinate): then every pair is tested.

    The grid is :func:`robots_nash.model.cells.cell_list` (scanning the 3 x 3 cells around a robot
    finds every neighbour the all-pairs scan finds); ``h`` starts at ``R`` and doubles until the
    cells fit in ``f.start`` (at most ``4 N + 16``). ``grid = (f.cell, f.start, f.order)``, ``r2 = R^2``.
    """
    if x.shape[0] < GRID_MIN_ROBOTS:
        return 0, 0.0
    cell, start, order = grid
    cap = start.size - 2
    nx, ny, h = cell_list(x, math.sqrt(r2), cap, cell, start, order)
    if nx == 0:
        return 0, 0.0
    start[cap + 1] = nx  # the last slot keeps the grid's width
    return ny, h


@njit_inline
def _sqdist(x, i, j, xi0, xi1, planar):
    """``||x_i - x_j||^2``; planar: unrolled on ``x_i = (xi0, xi1)`` (0 + a^2 + b^2 is a^2 + b^2 exactly)."""
    if planar:
        e0, e1 = xi0 - x[j, 0], xi1 - x[j, 1]
        return e0 * e0 + e1 * e1
    d2 = 0.0
    for a in range(x.shape[1]):
        e = x[i, a] - x[j, a]
        d2 += e * e
    return d2


@njit_inline
def _pair_terms2(e0, e1, vi0, vi1, vj0, vj1):
    """``(p . v_i, p . v_j, ||v_i - v_j||^2)`` for a planar pair, ``p = (e0, e1) = x_i - x_j``."""
    w0, w1 = vi0 - vj0, vi1 - vj1
    return e0 * vi0 + e1 * vi1, e0 * vj0 + e1 * vj1, w0 * w0 + w1 * w1


@njit_inline
def _pair_geometry(x, v, i, j):
    """``(||p||^2, p . v_i, p . v_j, ||v_i - v_j||^2)`` with ``p = x_i - x_j`` (one robot pair; planar:
    :func:`_pair_terms2`, the same sums unrolled, since 0 + a + b is a + b exactly)."""
    if x.shape[1] == 2:
        e0, e1 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
        pvi, pvj, vv = _pair_terms2(e0, e1, v[i, 0], v[i, 1], v[j, 0], v[j, 1])
        return e0 * e0 + e1 * e1, pvi, pvj, vv
    d2 = pvi = pvj = vv = 0.0
    for a in range(x.shape[1]):
        pa, va = x[i, a] - x[j, a], v[i, a] - v[j, a]
        d2 += pa * pa
        pvi += pa * v[i, a]
        pvj += pa * v[j, a]
        vv += va * va
    return d2, pvi, pvj, vv


@njit_inline
def _pair_rhs(d2, pvi, pvj, vv, inv, gains):
    """Robot i's share of a pair's barrier, the right-hand side of its unit-normal row:
    ``2 p.u >= -|v|^2 - (kvi p.v_i - kvj p.v_j) - k0 h / 2``, divided by ``|2 p| = 2 dist`` (``inv =
    1 / dist``), with ``kvi, kvj`` of the split or, for "blend" (``gains[10] > 0``), own ``(2 k1, 0)``
    unless closing, half ``(k1, k1)`` when closing at ``>= blend_speed``. Robot j's share is the same
    call with ``(pvi, pvj) -> (-pvj, -pvi)`` (exact negations)."""
    k0, k1, kvi, kvj, dd = gains[:5]
    h0 = 0.5 * k0 * (d2 - dd)
    if gains[10] > 0.0:
        th = min(max(1.0 + (pvi - pvj) * inv / gains[10], 0.0), 1.0)
        return (-vv - k1 * ((1.0 + th) * pvi - (1.0 - th) * pvj) - h0) * (0.5 * inv)
    return (-vv - (kvi * pvi - kvj * pvj) - h0) * (0.5 * inv)


@njit_inline
def _rows(i, x, v, u, ny, rows, grid, walls, gains, stats):
    """Robot i's barrier rows (pairs, then walls) into ``f.G[:, :n]``, ``f.c``, unit normals;
    returns (rows, pairs); ``f.nbr[:pairs]`` are the neighbours of the pair rows. Tracks the
    smallest sensed distance. ``ny``: from :func:`_grid` (0: test every pair, in index order); ``u[i]``:
    the nominal control (for the pruning rule below). ``rows, grid, walls, gains``: from :func:`_parts`;
    ``stats``: the form's statistics."""
    N, n = x.shape
    G, c, nbr = rows
    cell, start, order = grid
    r2, lim = gains[5], gains[6]
    m = 0  # the neighbours within the sensing radius (not i itself, nor a robot at the same spot)
    planar = n == 2  # the same sum unrolled (0 + a^2 + b^2 is a^2 + b^2 exactly)
    xi0, xi1 = x[i, 0], x[i, n - 1]
    if ny == 0:
        for j in range(N):
            d2 = _sqdist(x, i, j, xi0, xi1, planar)
            nbr[m] = j  # kept (m advances) only when within the radius: no branch to mispredict
            m += (j != i) & (d2 <= r2) & (d2 != 0.0)
    else:
        nx = start[start.size - 1]
        cx, cy = cell[i] // ny, cell[i] % ny
        for ax in range(max(cx - 1, 0), min(cx + 2, nx)):
            for ay in range(max(cy - 1, 0), min(cy + 2, ny)):
                k = ax * ny + ay
                for t in range(start[k], start[k + 1]):
                    j = order[t]
                    d2 = _sqdist(x, i, j, xi0, xi1, planar)
                    nbr[m] = j
                    m += (j != i) & (d2 <= r2) & (d2 != 0.0)
    mind = stats[_MINDIST]
    cand, m = m, 0
    for kk in range(cand):
        j = nbr[kk]
        d2, pvi, pvj, vv = _pair_geometry(x, v, i, j)
        dist = math.sqrt(d2)
        mind = min(mind, dist)
        inv = 1.0 / dist  # one division per row (not n + 1)
        g1 = gu = 0.0
        for a in range(n):
            G[m, a] = (x[i, a] - x[j, a]) * inv
            g1 += abs(G[m, a])
            gu += G[m, a] * u[i, a]
        c[m] = _pair_rhs(d2, pvi, pvj, vv, inv, gains)
        nbr[m] = j
        # Dropped (row m is overwritten) when every u in the ctrl_limit box meets the row,
        # g.u >= -ulim |g|_1 >= c, and so does the nominal control. Such a row cannot be active: the
        # box is hard in the QP and in the fallback, so the row removes nothing from the QP's feasible
        # set and its slack (c - g.u)_+ is 0 wherever the fallback may go; the nominal meets it, so
        # the unchanged test and keep-right see the same violated rows. (Without ctrl_limit: kept.)
        m += not (c[m] <= -lim * g1 and gu >= c[m])
    stats[_MINDIST] = mind
    return _wall_rows(i, m, x, v, G, c, walls, gains), m


@njit_inline
def _wall_rows(i, m, x, v, G, c, walls, gains):
    """Robot i's wall rows after row ``m`` (with walls); returns the new row count."""
    n = x.shape[1]
    lo, hi = walls
    k0, k1 = gains[0], gains[1]
    if gains[9] != 0.0:  # walls
        for a in range(n):
            for b in range(n):
                G[m, b] = 0.0
                G[m + 1, b] = 0.0
            G[m, a] = -1.0  # hi - x: -u >= k1 v - k0 (hi - x)
            c[m] = k1 * v[i, a] - k0 * (hi[a] - x[i, a])
            G[m + 1, a] = 1.0  # x - lo: u >= -k1 v - k0 (x - lo)
            c[m + 1] = -k1 * v[i, a] - k0 * (x[i, a] - lo[a])
            m += 2
    return m


@njit_inline
def _pair_rows(x, v, ny, prs, grid, gains, stats):
    """Every robot's pair rows of this step, each pair's geometry computed once (planar, cell list).

    The robots are visited in cell order (``t``-th robot ``order[t]``); robot ``i = order[t]`` tests only
    the robots after it in that order among its 3 x 3 cells (the rest of its own cell, then the cells
    ``(cx, cy + 1)``, ``(cx + 1, cy - 1 .. cy + 1)``, whose indices are larger), and writes the row of a
    pair within the sensing radius for both robots. Robot i's rows then come in the order the
    per-robot scan of :func:`_rows` finds them (increasing position in ``order``: the earlier robots
    appended theirs before i's turn, i appends the later ones in cell order), and each row's numbers are
    the same floating-point operations on the same operands (``x_j - x_i = -(x_i - x_j)`` exactly, so
    robot j's ``p . v`` terms are robot i's negated), so the filter's result is bit-identical to the
    per-robot scan's, at half the distance tests and half the row arithmetic. Returns False (then the
    per-robot scan runs) when a robot has more than :func:`pair_capacity` rows.
    """
    N, n = x.shape
    pg, pc, pn, deg = prs
    cell, start, order = grid
    r2 = gains[5]
    Ct = pc.size // N  # each robot's slots: C pair rows, then its 2 n wall and 2 n box rows
    C = Ct - 4 * n
    nx = start[start.size - 1]
    for i in range(N):
        deg[i] = 0
    mind = stats[_MINDIST]
    for t in range(N):
        i = order[t]
        ci = cell[i]
        cx, cy = ci // ny, ci % ny
        xi0, xi1, vi0, vi1 = x[i, 0], x[i, 1], v[i, 0], v[i, 1]
        for blk in range(5):  # the rest of i's cell, then the 4 later cells of its 3 x 3
            if blk == 0:
                s0, s1 = t + 1, start[ci + 1]
            elif blk == 1:
                if cy + 1 >= ny:
                    continue
                s0, s1 = start[ci + 1], start[ci + 2]
            else:
                ay = cy + blk - 3
                if cx + 1 >= nx or ay < 0 or ay >= ny:
                    continue
                k = (cx + 1) * ny + ay
                s0, s1 = start[k], start[k + 1]
            for s in range(s0, s1):
                j = order[s]
                e0, e1 = xi0 - x[j, 0], xi1 - x[j, 1]
                d2 = e0 * e0 + e1 * e1
                if not (d2 <= r2 and d2 != 0.0):
                    continue
                if deg[i] >= C or deg[j] >= C:
                    stats[_MINDIST] = mind
                    return False
                pvi, pvj, vv = _pair_terms2(e0, e1, vi0, vi1, v[j, 0], v[j, 1])  # as _rows gets them, for robot i
                dist = math.sqrt(d2)
                mind = min(mind, dist)
                inv = 1.0 / dist
                si, sj = i * Ct + deg[i], j * Ct + deg[j]
                for a in range(n):
                    pg[si, a] = (x[i, a] - x[j, a]) * inv
                    pg[sj, a] = (x[j, a] - x[i, a]) * inv
                # robot j's terms: p_ji . v_j = -pvj, p_ji . v_i = -pvi (exact negations)
                pc[si] = _pair_rhs(d2, pvi, pvj, vv, inv, gains)
                pc[sj] = _pair_rhs(d2, -pvj, -pvi, vv, inv, gains)
                pn[si], pn[sj] = j, i
                deg[i] += 1
                deg[j] += 1
    stats[_MINDIST] = mind
    return True


@njit_inline
def _pair_prune(i, u, G, c, nbr, deg, lim):
    """Robot i's ``deg`` pair rows from :func:`_pair_rows` (in place), pruned as in :func:`_rows` (with
    ``ctrl_limit``: nothing is dropped without); returns how many are kept."""
    if not lim < np.inf:
        return deg
    n = G.shape[1]
    m = 0
    for s in range(deg):
        g1 = gu = 0.0
        for a in range(n):
            G[m, a] = G[s, a]
            g1 += abs(G[m, a])
            gu += G[m, a] * u[i, a]
        c[m] = c[s]
        nbr[m] = nbr[s]
        m += not (c[m] <= -lim * g1 and gu >= c[m])
    return m


@njit_inline
def _box_rows(m, n, G, c, ulim):
    """The ctrl_limit rows ``+-u_a >= -ulim`` after row ``m``; returns the new row count."""
    if ulim < np.inf:
        for a in range(n):
            for b in range(n):
                G[m, b] = 0.0
                G[m + 1, b] = 0.0
            G[m, a], c[m] = 1.0, -ulim
            G[m + 1, a], c[m + 1] = -1.0, -ulim
            m += 2
    return m


@njit_inline
def _piece2(G, c, ms, y, w, mark, H, g, same):
    """:func:`_least_violating`'s gradient and Hessian of the current piece for n = 2 (``H``, ``g`` hold the
    identity and ``y - y0`` on entry): each violated row adds ``-w s g_k`` and ``w g_k g_k^T``; a met row
    adds exact zeros (``s+ = 0``), so the sums are those of the branching loop, bit for bit. Returns
    ``same`` and-ed with "no row changed side" (``mark[k]``: 1 if row k is violated)."""
    y0_, y1_ = y[0], y[1]
    g0, g1, h00, h01, h10, h11 = g[0], g[1], H[0, 0], H[0, 1], H[1, 0], H[1, 1]
    for k in range(ms):
        a0, a1 = G[k, 0], G[k, 1]
        s = _slack2(G, c, k, y0_, y1_)
        on = s > 0.0
        same = same and (mark[k] == on)
        mark[k] = on
        sp = s if on else 0.0
        wo = w if on else 0.0
        g0 -= w * sp * a0
        g1 -= w * sp * a1
        h00 += wo * a0 * a0
        h01 += wo * a0 * a1
        h10 += wo * a1 * a0
        h11 += wo * a1 * a1
    g[0], g[1], H[0, 0], H[0, 1], H[1, 0], H[1, 1] = g0, g1, h00, h01, h10, h11
    return same


@njit
def _least_violating(G, c, n, ms, y, y0, start, ws, lim, soft):
    """The fallback ``min ||u - y0||^2 + w sum_{k < ms} (c_k - G_k . u)_+^2`` over the box
    ``|u_a| <= lim``, into ``y[:n]`` (``y0``: the centre, ``soft = 1 / sqrt(w)``, ``ws`` as in
    :func:`project_polytope`): a projected semismooth Newton method. Each step minimises the
    quadratic of the current piece (the rows violated now) over the coordinates the box does not hold;
    it stops, exactly (the KKT conditions hold), when an unclipped step lands where the violated rows
    and the held coordinates are those it was computed for. Returns False if that did not happen
    within its cap (then :func:`project_polytope` solves the same problem with explicit slacks).
    ``start`` (n,): where the iteration starts (``nan``: at ``y0``); the minimum is unique, so the start
    changes only how many steps it takes."""
    mark, Lf, H, g, _, d, stats, _ = ws
    w = 1.0 / (soft * soft)
    for a in range(n):  # start: the robot's last fallback solution when it has one, else y0 (any start ends
        y[a] = min(max(start[a] if math.isfinite(start[0]) else y0[a], -lim), lim)  # at the same minimum)
    held_used, clipped = -1, True
    for it in range(60):
        for a in range(n):  # half the gradient and the Hessian of the current piece
            g[a] = y[a] - y0[a]
            for b in range(n):
                H[a, b] = 1.0 if a == b else 0.0
        same = it > 0
        if n == 2:  # planar: the same sums in registers, without a branch per row
            same = _piece2(G, c, ms, y, w, mark, H, g, same)
        else:
            for k in range(ms):
                s = _slack(G, c, k, n, 0, 0.0, y)
                on = 1 if s > 0.0 else 0
                if it > 0 and on != mark[k]:
                    same = False
                mark[k] = on
                if on:
                    for a in range(n):
                        g[a] -= w * s * G[k, a]
                        for b in range(n):
                            H[a, b] += w * G[k, a] * G[k, b]
        held, nfree = 0, 0
        for a in range(n):  # held by the box: at a bound with the gradient pushing outwards
            if (y[a] <= -lim and g[a] > 0.0) or (y[a] >= lim and g[a] < 0.0):
                held |= 1 << a
            else:
                mark[ms + nfree] = a
                nfree += 1
        if same and held == held_used and not clipped:
            stats[_ITERS] += it + 1
            return True
        for j in range(nfree):  # Cholesky of H on the free coordinates, then H_FF d = -g_F
            for k in range(j + 1):
                t = H[mark[ms + j], mark[ms + k]]
                for i in range(k):
                    t -= Lf[j * n + i] * Lf[k * n + i]
                Lf[j * n + k] = math.sqrt(max(t, 1e-300)) if k == j else t / Lf[k * n + k]
        for j in range(nfree):
            t = -g[mark[ms + j]]
            for i in range(j):
                t -= Lf[j * n + i] * d[i]
            d[j] = t / Lf[j * n + j]
        for j in range(nfree - 1, -1, -1):
            t = d[j]
            for i in range(j + 1, nfree):
                t -= Lf[i * n + j] * d[i]
            d[j] = t / Lf[j * n + j]
        clipped = False
        for j in range(nfree):
            a = mark[ms + j]
            t = y[a] + d[j]
            clipped = clipped or abs(t) > lim
            y[a] = min(max(t, -lim), lim)
        held_used = held
    stats[_ITERS] += 60
    return False


@njit_inline
def _certified(i, G, c, m, pairs, nbr, cert, tol):
    """True if robot i's last infeasibility certificate still proves this step's QP infeasible.

    The certificate (planar strategies) is three rows ``a, b, p`` by identity (``cert[i]``, from
    :func:`project_polytope`'s last INFEASIBLE for this robot). With this step's rows, solve
    ``g_p = mu_a g_a + mu_b g_b``; if ``mu_a, mu_b <= 0`` and
    ``c_p - mu_a c_a - mu_b c_b > 1000 tol (1 - mu_a - mu_b)``, then ``lambda = (-mu_a, -mu_b, 1) >= 0``
    has ``sum lambda_k g_k = 0`` and ``sum lambda_k c_k > 0``: by Farkas' lemma no ``u`` meets the three
    rows, so the QP is infeasible (GI would end INFEASIBLE too, by more than its tolerance). Otherwise
    (no certificate, a row gone, or the test fails) GI decides as always. The outcome is the same
    either way; only the work differs.
    """
    if cert[i, 0] != 3 or G.shape[1] != 2:
        return False
    ra = _row_of(cert[i, 1], m, pairs, nbr)
    rb = _row_of(cert[i, 2], m, pairs, nbr)
    rp = _row_of(cert[i, 3], m, pairs, nbr)
    if ra < 0 or rb < 0 or rp < 0:
        return False
    det = G[ra, 0] * G[rb, 1] - G[ra, 1] * G[rb, 0]
    if abs(det) < 1e-9:
        return False
    mua = (G[rp, 0] * G[rb, 1] - G[rp, 1] * G[rb, 0]) / det
    mub = (G[ra, 0] * G[rp, 1] - G[ra, 1] * G[rp, 0]) / det
    return mua <= 0.0 and mub <= 0.0 and c[rp] - mua * c[ra] - mub * c[rb] > 1000.0 * tol * (1.0 - mua - mub)


@njit_inline
def _remember(i, act, q, pairs, nbr, out):
    """``out[i] = (q, identities of rows act[:q])`` (a neighbour for a pair row, ``-1 - k`` for the k-th
    wall or box row: rows keep their identity from step to step, not their index)."""
    out[i, 0] = q
    for k in range(q):
        r = act[k]
        out[i, 1 + k] = nbr[r] if r < pairs else -1 - (r - pairs)


@njit_inline
def _warm_solution(i, G, c, m, pairs, nbr, wact, y, tol):
    """Try robot i's last active set (``wact[i]``, planar): True, with the projection in ``y``, if it is
    this step's too; False (``y`` untouched) otherwise, and then the dual active-set method decides.

    The candidate meets the one or two rows of the set with equality (one row ``a``: ``y = y0 + (s_a /
    |g_a|^2) g_a``; two: the 2 x 2 system ``g_a . y = c_a``, ``g_b . y = c_b``). It is accepted when it
    is a KKT point of ``min ||y - y0||^2`` s.t. every row: its multipliers (``y - y0 = l_a g_a + l_b g_b``)
    are >= 0 and every row's slack at it is <= ``tol`` (the method's own acceptance). The problem is
    strictly convex, so a KKT point is its unique minimiser: the same control the method would return,
    up to rounding. A crowd keeps its active sets for many steps, so most QPs then cost one pass
    over the rows instead of the method's additions (each a pass, a factor update and a step).
    """
    q = wact[i, 0]
    if q < 1 or G.shape[1] != 2:
        return False
    ra = _row_of(wact[i, 1], m, pairs, nbr)
    if ra < 0:
        return False
    a0, a1 = G[ra, 0], G[ra, 1]
    if q == 1:
        s = _slack2(G, c, ra, y[0], y[1])
        if not s > 0.0:
            return False
        t = s / (a0 * a0 + a1 * a1)
        w0, w1 = y[0] + t * a0, y[1] + t * a1
    else:
        rb = _row_of(wact[i, 2], m, pairs, nbr)
        if rb < 0:
            return False
        b0, b1 = G[rb, 0], G[rb, 1]
        det = a0 * b1 - a1 * b0
        if not abs(det) > 1e-9:
            return False
        w0, w1 = (c[ra] * b1 - c[rb] * a1) / det, (a0 * c[rb] - b0 * c[ra]) / det
        d0, d1 = w0 - y[0], w1 - y[1]
        if (d0 * b1 - d1 * b0) / det < 0.0 or (a0 * d1 - a1 * d0) / det < 0.0:
            return False
    for k in range(m):
        if _slack2(G, c, k, w0, w1) > tol:
            return False
    y[0], y[1] = w0, w1
    return True


@njit_inline
def _row_of(ident, m, pairs, nbr):
    """The row of this step with identity ``ident`` (see ``SafetyForm.cert``), or -1."""
    if ident >= 0:
        for k in range(pairs):
            if nbr[k] == ident:
                return k
        return -1
    k = pairs - 1 - ident
    return k if k < m else -1


@njit
def filter_robot(i, x, v, u, f):
    """Filter robot i's control ``u[i]`` in place (see the module docstring).

    Parameters
    ----------
    i : int
    x, v : (N, n) float
        Sensed positions and velocities (strategy units, units / s).
    u : (N, n) float
        Controls; row i is the nominal one on entry, the filtered one on return.
    f : SafetyForm

    Returns
    -------
    int
        0 unchanged, 1 filtered (QP solved), 2 filtered by the infeasibility fallback.
    """
    rows, grid, walls, gains, ws, mem = _parts(f)
    return _filter_one(i, x, v, u, 0, rows, grid, walls, gains, ws, mem)


@njit_inline
def _parts(f):
    """The form's arrays and numbers grouped as the per-robot code takes them: ``rows = (G, c, nbr)``,
    ``grid = (cell, start, order)``, ``walls = (lo, hi)``, ``gains = (k0, k1, kvi, kvj, d2, r2, ulim,
    swerve, soft, walls)`` (floats), ``ws = (act, lam, gram, r, z, wv, stats, qcert)`` and ``mem = (y, y0,
    warm, cert, wact)``. Taken once per step, outside the loop over robots: every access to a form's array
    inside that loop costs a reference count (measured: 0.5 us per robot at N = 100)."""
    gains = (f.k0, f.k1, f.kvi, f.kvj, f.d2, f.r2, f.ulim, f.swerve, f.soft, 1.0 if f.walls else 0.0, f.blend)
    return ((f.G, f.c, f.nbr), (f.cell, f.start, f.order), (f.lo, f.hi), gains,
            (f.act, f.lam, f.gram, f.r, f.z, f.wv, f.stats, f.qcert), (f.y, f.y0, f.warm, f.cert, f.wact))


@njit_inline
def _filter_one(i, x, v, u, ny, rows, grid, walls, gains, ws, mem):
    """:func:`filter_robot`, inlined into :func:`filter_controls`; ``ny`` from :func:`_grid`, the rest
    from :func:`_parts`."""
    m, pairs = _rows(i, x, v, u, ny, rows, grid, walls, gains, ws[6])
    G, c, nbr = rows
    return _solve(i, x, v, u, G, c, nbr, m, pairs, gains, ws, mem)


@njit_inline
def _filter_paired(i, x, v, u, prs, walls, gains, ws, mem):
    """:func:`_filter_one` on this step's pair list (:func:`_pair_rows`; ``prs = (f.pg, f.pc, f.pn, f.deg)``):
    robot i's rows where they lie."""
    Ct = prs[1].size // x.shape[0]
    b0, b1 = i * Ct, (i + 1) * Ct
    G, c, nbr = prs[0][b0:b1], prs[1][b0:b1], prs[2][b0:b1]
    pairs = _pair_prune(i, u, G, c, nbr, prs[3][i], gains[6])
    m = _wall_rows(i, pairs, x, v, G, c, walls, gains)
    return _solve(i, x, v, u, G, c, nbr, m, pairs, gains, ws, mem)


@njit_inline
def _account(i, res, u, u_nom, acted, corr, stats, rec_row):
    """Count robot i's outcome ``res`` of :func:`_solve`; returns (changed, infeasible) as 0 / 1."""
    if res == 0:
        return 0, 0
    n = u.shape[1]
    e2 = 0.0
    for a in range(n):
        t = u[i, a] - u_nom[i, a]
        e2 += t * t
    bad = 1 if res == 2 else 0
    if e2 == 0.0:
        return 0, bad
    e = math.sqrt(e2)
    acted[i] += 1
    if e > stats[_MAXCORR]:
        stats[_MAXCORR] = e
    if rec_row >= 0 and e > corr[rec_row, i]:
        corr[rec_row, i] = e
    return 1, bad


@njit
def _filter_all_paired(x, v, u, ny, f, rec_row):
    """Every robot on the pair list (:func:`_pair_rows`); returns (changed, infeasible), or (-1, 0) when
    the pair list overflowed (nothing filtered then). Not inlined: it keeps the small-N loop of
    :func:`filter_controls` as lean as without it (measured: 10 % slower at N = 8 otherwise)."""
    _, grid, walls, gains, ws, mem = _parts(f)
    prs = (f.pg, f.pc, f.pn, f.deg)
    u_nom, acted, corr = f.u_nom, f.acted, f.corr
    if not _pair_rows(x, v, ny, prs, grid, gains, ws[6]):
        return -1, 0
    changed, infeasible = 0, 0
    for i in range(x.shape[0]):
        res = _filter_paired(i, x, v, u, prs, walls, gains, ws, mem)
        a, b = _account(i, res, u, u_nom, acted, corr, ws[6], rec_row)
        changed += a
        infeasible += b
    return changed, infeasible


@njit_inline
def _solve(i, x, v, u, G, c, nbr, m, pairs, gains, ws, mem):
    """The rest of :func:`_filter_one` once robot i's pair and wall rows are in ``G[:m], c[:m]``
    (``nbr[:pairs]`` the pair rows' neighbours)."""
    N, n = x.shape
    qcert, act = ws[7], ws[0]
    y, y0, warm, cert, wact = mem
    ulim, swerve, soft = gains[6], gains[7], gains[8]
    m = _box_rows(m, n, G, c, ulim)
    scale = 1.0
    for a in range(n):
        y[a] = u[i, a]
        scale = max(scale, abs(u[i, a]))
    for k in range(m):
        scale = max(scale, abs(c[k]))
    tol = _TOL * scale
    viol = False
    for k in range(m):
        if _slack(G, c, k, n, 0, 0.0, y) > tol:
            viol = True
            break
    if not viol:
        return 0
    if swerve > 0.0 and n == 2:  # keep right: see the module docstring
        bx = by = 0.0
        for k in range(pairs):
            if _slack(G, c, k, n, 0, 0.0, y) > tol:
                ex, ey = -G[k, 0], -G[k, 1]  # the unit vector towards the neighbour
                j = nbr[k]
                close = (v[i, 0] - v[j, 0]) * ex + (v[i, 1] - v[j, 1]) * ey
                if close > 0.0:
                    bx += swerve * close * ey
                    by -= swerve * close * ex
        y[0] += bx
        y[1] += by
    for a in range(n):
        y0[a] = y[a]
    if _certified(i, G, c, m, pairs, nbr, cert, tol):
        status = INFEASIBLE
    elif _warm_solution(i, G, c, m, pairs, nbr, wact, y, tol):
        status = FEASIBLE
        ws[6][_WARM] += 1
    else:
        status = project_polytope(G, c, m, n, 0, 0.0, y, ws, tol)
        wact[i, 0] = 0
        if status == FEASIBLE and qcert[1] <= 2 and n == 2:  # remember the active set for the next step
            _remember(i, act, qcert[1], pairs, nbr, wact)
    out = 1
    if status == INFEASIBLE and qcert[0] > 0:  # remember GI's certificate for the next step
        _remember(i, act, min(qcert[0], 3), pairs, nbr, cert)
    qcert[0] = 0
    if status != FEASIBLE:  # the barrier rows get slacks (columns n + k), the box stays hard
        out = 2
        ms = m - (2 * n if ulim < np.inf else 0)  # rows: pairs, walls (k < ms), then the box
        if _least_violating(G, c, n, ms, y, y0, warm[i], ws, ulim, soft):
            status = FEASIBLE
            for a in range(n):
                warm[i, a] = y[a]
        else:
            for a in range(n):
                y[a] = y0[a]
            for k in range(ms):
                y[n + k] = 0.0
            status = project_polytope(G, c, m, n, ms, soft, y, ws, tol)
    ok = status != FALLBACK
    for a in range(n):
        ok = ok and math.isfinite(y[a])
    for a in range(n):
        u[i, a] = y[a] if ok else min(max(y0[a], -ulim), ulim)
    return out


@njit
def filter_controls(x, v, u, f, rec_row):
    """Filter every robot's control ``u`` (N, n) in place; ``f.u_nom`` keeps the nominal one.

    Updates ``f.acted``, ``f.stats`` and, when ``rec_row >= 0``, the correction record
    ``f.corr[rec_row]`` (the largest correction since that record). Returns how many robots'
    controls changed.
    """
    N, n = x.shape
    u_nom, acted, corr, stats = f.u_nom, f.acted, f.corr, f.stats
    rows, grid, walls, gains, ws, mem = _parts(f)
    for i in range(N):
        for a in range(n):
            u_nom[i, a] = u[i, a]
    changed, infeasible = -1, 0
    ny, _ = _grid(x, grid, f.r2)
    if ny > 0 and n == 2 and f.pc.size > 1:  # each pair once (falls through on an overflow)
        changed, infeasible = _filter_all_paired(x, v, u, ny, f, rec_row)
    if changed < 0:
        changed = 0
        for i in range(N):
            res = _filter_one(i, x, v, u, ny, rows, grid, walls, gains, ws, mem)
            if res == 0:
                continue
            if res == 2:
                infeasible += 1
            e2 = 0.0
            for a in range(n):
                t = u[i, a] - u_nom[i, a]
                e2 += t * t
            if e2 == 0.0:
                continue
            e = math.sqrt(e2)
            changed += 1
            acted[i] += 1
            if e > stats[_MAXCORR]:
                stats[_MAXCORR] = e
            if rec_row >= 0 and e > corr[rec_row, i]:
                corr[rec_row, i] = e
    stats[_INTERV] += changed
    stats[_STEPS] += 1
    if changed:
        stats[_STEPS_I] += 1
    if infeasible:
        stats[_INF_STEPS] += 1
        stats[_INF_ROBOTS] += infeasible
    return changed


# ---- from a trajectory ----------------------------------------------------------------------------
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
    (``tests/test_crowded.py``).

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
