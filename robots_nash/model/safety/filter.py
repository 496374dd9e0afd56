"""The safety filter's settings (:class:`SafetyFilter`) and the form the one loop reads (:class:`SafetyForm`).

See :mod:`robots_nash.model.safety` for the barrier conditions, the splits and the QP. Planar strategies
(n = 2) only. Units are strategy units (the caller converts metres).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...errors import ParameterError, check_positive

__all__ = ["DIM", "FALLBACK", "FEASIBLE", "GRID_MIN_ROBOTS", "INFEASIBLE", "PAIR_CAP", "SPLITS", "STAT_FIELDS",
           "ST_INFEASIBLE_ROBOT_STEPS", "ST_INFEASIBLE_STEPS", "ST_INTERVENTIONS", "ST_MAX_CORRECTION",
           "ST_MIN_SENSED_DISTANCE", "ST_QP_ITERATIONS", "ST_STEPS", "ST_STEPS_WITH_INTERVENTIONS", "ST_WARM_STARTS",
           "FormSettings", "SafetyFilter", "SafetyForm", "pair_capacity", "safety_off"]

#: The strategy dimension the filter handles: planar robots.
DIM = 2
#: What :func:`~robots_nash.model.safety.qp.project_polytope` returns.
FEASIBLE, INFEASIBLE, FALLBACK = 0, 1, 2
#: The entries of ``SafetyForm.stats``.
STAT_FIELDS = ("interventions", "steps_with_interventions", "infeasible_steps", "infeasible_robot_steps",
               "max_correction", "min_sensed_distance", "steps", "qp_iterations", "warm_starts")

#: Where each of :data:`STAT_FIELDS` sits in ``SafetyForm.stats`` (module ints: compiled code reads them).
(ST_INTERVENTIONS, ST_STEPS_WITH_INTERVENTIONS, ST_INFEASIBLE_STEPS, ST_INFEASIBLE_ROBOT_STEPS, ST_MAX_CORRECTION,
 ST_MIN_SENSED_DISTANCE, ST_STEPS, ST_QP_ITERATIONS, ST_WARM_STARTS) = range(len(STAT_FIELDS))


#: How a pair's condition is shared between its two robots (see :mod:`robots_nash.model.safety`).
SPLITS = ("half", "own", "blend")
#: Below this many robots the neighbour scan tests every pair (one cell: the cell list would not pay).
GRID_MIN_ROBOTS = 32
#: Most pair rows per robot in the one-pass pair list (see :func:`pair_capacity`).
PAIR_CAP = 64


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
    arena_lo, arena_hi : (2,) arrays, optional
        The arena's walls (both or neither): ``arena_lo < arena_hi`` componentwise.
    ctrl_limit : float, optional
        ``|u_{i,a}| <= ctrl_limit``, a hard constraint of every QP.
    swerve : float
        Gain (1/s) of the keep-right symmetry breaking (0: off); see :mod:`robots_nash.model.safety`.
    slack_weight : float
        ``w`` of the fallback for infeasible QPs (> 0).
    split : {"half", "own", "blend"}
        How a pair's condition is shared: "half" (Robotarium's symmetric halves), "own" (each robot
        answers for its own velocity's damping term; its QP is then feasible while the constraints hold
        and braking, ``-k1 v_i``, fits ``ctrl_limit``) or "blend" ("own" unless the pair closes, "half"
        once it closes at ``blend_speed``).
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
        for name in ("min_distance", "k0", "k1", "slack_weight", "blend_speed"):
            check_positive(name, getattr(self, name))
        if self.sensing_radius is not None:
            check_positive("sensing_radius", self.sensing_radius)
            if not self.sensing_radius > self.min_distance:
                raise ParameterError("sensing_radius", f"> min_distance = {self.min_distance:g}", self.sensing_radius)
        if self.ctrl_limit is not None:
            check_positive("ctrl_limit", self.ctrl_limit)
        if not (isinstance(self.swerve, (int, float)) and math.isfinite(self.swerve) and self.swerve >= 0):
            raise ParameterError("swerve", "a finite number >= 0", self.swerve)
        if self.split not in SPLITS:
            raise ParameterError("split", f"one of {SPLITS}", self.split)
        self._check_walls()

    def _check_walls(self) -> None:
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
        """The loop's form of this filter for ``n_agents`` robots of dimension ``dim`` (2: planar
        strategies only), with room for ``n_records`` recorded correction rows."""
        if dim != DIM:
            raise ParameterError("safety", "a planar game (2-D strategies: the filter keeps robots apart in the "
                                 "plane)", f"{dim}-D strategies")
        if self.arena_lo is not None and np.asarray(self.arena_lo).shape != (dim,):
            raise ParameterError("arena_lo", f"shape ({dim},)", np.asarray(self.arena_lo).shape)
        walls = self.arena_lo is not None
        kvi, kvj = (2.0 * self.k1, 0.0) if self.split == "own" else (self.k1, self.k1)
        settings = FormSettings(
            min_distance=self.min_distance, k0=self.k0, k1=self.k1, radius=self.radius,
            ctrl_limit=np.inf if self.ctrl_limit is None else float(self.ctrl_limit), swerve=self.swerve,
            slack_weight=self.slack_weight, kvi=kvi, kvj=kvj, blend=self.blend_speed if self.split == "blend" else 0.0,
            walls=walls)
        lo = np.asarray(self.arena_lo, dtype=float) if walls else np.full(dim, -np.inf)
        hi = np.asarray(self.arena_hi, dtype=float) if walls else np.full(dim, np.inf)
        return _form(settings, lo, hi, n_agents, n_records)


class FormSettings(NamedTuple):
    """The numbers of a :class:`SafetyForm` (strategy units; see :class:`SafetyFilter`): ``D``, the gains,
    the sensing radius, ``ctrl_limit`` (``inf`` without), ``swerve``, ``slack_weight``, the split's damping
    coefficients ``kvi, kvj``, ``blend_speed`` with "blend" (else 0) and whether there are walls."""

    min_distance: float
    k0: float
    k1: float
    radius: float
    ctrl_limit: float
    swerve: float
    slack_weight: float
    kvi: float
    kvj: float
    blend: float
    walls: bool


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
    walls : bool; lo, hi : (2,)
        Arena walls (``-inf`` / ``inf`` without).
    ulim : float
        ``ctrl_limit`` (``inf`` without).
    swerve, soft : float
        Keep-right gain; ``1 / sqrt(slack_weight)`` (the fallback's slack column).
    u_nom : (N, 2)
        The rule's control (after overrides) of the last filtered step.
    corr : (R, N)
        Largest ``||u_filtered - u_nom||`` of each robot between record ``r`` and ``r + 1``.
    acted : (N,) int64
        Steps at which the filter changed each robot's control.
    stats : (len(STAT_FIELDS),)
        See :data:`STAT_FIELDS` (``min_sensed_distance`` over pairs within the sensing radius).
    G, c : (M, 2) rows and (M,) right-hand sides of one robot's QP; y, y0 : (d,) its unknowns (the
    control, then the fallback's slacks) and centre; act : (d,) int64; lam, r, z, wv : (d,);
    gram : (d, d) (a Cholesky factor); nbr : (N,) int64: scratch. cell, order : (N,) int64 and
    start : (C + 2,) int64: the cell list (:class:`~robots_nash.model.cells.CellGrid`). warm : (N, 2):
    each robot's last fallback solution (the fallback's start at its next infeasible step); cert : (N, 4)
    int64: each robot's last infeasibility certificate (how many rows, then their identities: the
    neighbour for a pair row, ``-1 - k`` for the k-th wall or box row); wact : (N, 3) int64: each robot's
    last active set when its QP was feasible (how many rows, 0 to 2, then their identities as in
    ``cert``); qcert : (2,) int64: how many rows :func:`~robots_nash.model.safety.qp.project_polytope`'s
    last INFEASIBLE left in ``act`` (the violated row last), and how many were active at its last
    FEASIBLE. pg (N (C + 8), 2), pc and pn (N (C + 8),), deg (N,) int64: the pair rows of one step
    (:func:`~robots_nash.model.safety.rows.pair_list`; robot i's ``deg[i]`` rows at ``i (C + 8)``,
    ``C = pair_capacity(N)``, followed by room for its wall and box rows); (1,)-sized below
    :data:`GRID_MIN_ROBOTS` robots (then every robot scans its neighbours itself).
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


def pair_capacity(N: int) -> int:
    """How many pair rows per robot the one-pass pair list has room for; a step where a robot has more
    falls back to the per-robot scan (same rows, same order)."""
    return min(N - 1, PAIR_CAP)


class _Sizes(NamedTuple):
    """The sizes of a form's arrays: robots, QP rows ``M``, unknowns ``d``, pair-list slots, cell-list
    starts, recorded rows."""

    robots: int
    rows: int
    unknowns: int
    pair_slots: int
    starts: int
    records: int


def _sizes(N: int, n_records: int) -> _Sizes:
    """Room for ``N`` robots: ``N - 1`` pair rows, 4 wall and 4 box rows; the fallback's unknowns (the
    control and a slack per pair or wall row)."""
    rows = (N - 1) + 4 * DIM
    slots = N * (pair_capacity(N) + 4 * DIM) if N >= GRID_MIN_ROBOTS else 1
    return _Sizes(N, rows, max(DIM + (N - 1) + 2 * DIM, rows, DIM * DIM), slots, 4 * N + 16 + 2, n_records)


def _form(s: FormSettings, lo: np.ndarray, hi: np.ndarray, N: int, n_records: int, on: bool = True) -> SafetyForm:
    """The form of settings ``s`` and walls ``lo``, ``hi`` for ``N`` robots and ``n_records`` records, with
    its work arrays (all (1,)-sized when not ``on``)."""
    z = _sizes(N, n_records) if on else _Sizes(1, 1, 1, 1, 1, 1)
    R, M, d = z.robots, z.rows, z.unknowns
    w = 1 if not on else DIM  # the off form's (1, 1) arrays

    def ints(*shape):
        return np.zeros(shape, dtype=np.int64)

    stats = np.zeros(len(STAT_FIELDS))
    stats[ST_MIN_SENSED_DISTANCE] = np.inf
    return SafetyForm(
        on=bool(on), d2=float(s.min_distance) ** 2, k0=float(s.k0), k1=float(s.k1), kvi=float(s.kvi),
        kvj=float(s.kvj), blend=float(s.blend), r2=float(s.radius) ** 2, walls=bool(s.walls),
        lo=np.ascontiguousarray(lo, dtype=float), hi=np.ascontiguousarray(hi, dtype=float), ulim=float(s.ctrl_limit),
        swerve=float(s.swerve), soft=1.0 / math.sqrt(s.slack_weight), u_nom=np.zeros((R, w)),
        corr=np.zeros((z.records, R) if on else (1, 1)), acted=ints(R), stats=stats, G=np.zeros((M, lo.size)),
        c=np.zeros(M), y=np.zeros(d), y0=np.zeros(d), act=ints(d), lam=np.zeros(d), r=np.zeros(d), z=np.zeros(d),
        gram=np.zeros((d, d)), wv=np.zeros(d), nbr=ints(R), cell=ints(R), order=ints(R), start=ints(z.starts),
        warm=np.full((R, w), np.nan), cert=ints(R, 4), wact=ints(R, 3), qcert=ints(2),
        pg=np.zeros((z.pair_slots, lo.size)), pc=np.zeros(z.pair_slots), pn=ints(z.pair_slots), deg=ints(R))


def safety_off(n: int) -> SafetyForm:
    """The form of a run without the filter (the loop skips it), for strategies of dimension ``n``."""
    s = FormSettings(min_distance=1.0, k0=1.0, k1=1.0, radius=2.0, ctrl_limit=np.inf, swerve=0.0, slack_weight=1.0,
                     kvi=1.0, kvj=1.0, blend=0.0, walls=False)
    return _form(s, np.zeros(n), np.zeros(n), 1, 1, on=False)
