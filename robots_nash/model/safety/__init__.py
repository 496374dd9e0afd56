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
:func:`~.qp.project_polytope`), compiled. When ``u_nom_i`` meets every row it is returned unchanged
(bit for bit), so robots far apart run exactly as without the filter. Each robot first tries
its last step's active set (one or two rows, remembered by identity) in closed form and keep it
when it is a KKT point (:func:`~.memory.warm_solution`; the problem is strictly convex, so that is the
same minimiser up to rounding): in a crowd most QPs then cost one pass over the rows.

**Infeasible QP** (e.g. a robot squeezed between two neighbours and a wall, or a ctrl_limit too
small to brake): the ctrl_limit box stays hard (the actuators saturate anyway) and every barrier
row gets a slack, ``min ||u_i - u_nom_i||^2 + w sum_k s_k^2`` s.t. ``g_k . u_i + s_k >= c_k``
(rows scaled to unit normals, ``w = slack_weight``): the control that violates the barrier
rows least in the least-squares sense, ties broken towards ``u_nom_i`` (a projected semismooth Newton
method, :func:`~.fallback.least_violating`, and should it not settle, the dual active-set method with
the slacks as unknowns). A remembered infeasibility certificate skips the QP (:func:`~.memory.certified`).
It always has a solution;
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

The modules, one job each: :mod:`.filter` (the settings :class:`SafetyFilter` and the loop's
:class:`SafetyForm`), :mod:`.parts` (the form by job, as NamedTuples), :mod:`.rows` (the barrier rows),
:mod:`.qp` (the dual active-set method), :mod:`.memory` (the remembered active set and certificate),
:mod:`.fallback` (the least-violating control), :mod:`.solve` (one robot), :mod:`.step` (every robot,
on the cell list of :mod:`robots_nash.model.cells`) and :mod:`.trajectory` (checks on a recorded run).
"""

from __future__ import annotations

from .filter import (
                     FALLBACK,
                     FEASIBLE,
                     GRID_MIN_ROBOTS,
                     INFEASIBLE,
                     PAIR_CAP,
                     SPLITS,
                     STAT_FIELDS,
                     SafetyFilter,
                     SafetyForm,
                     pair_capacity,
                     safety_off,
)
from .qp import project_polytope
from .step import filter_controls, filter_robot
from .trajectory import kkt_residual, min_pair_distance

__all__ = ["FALLBACK", "FEASIBLE", "GRID_MIN_ROBOTS", "INFEASIBLE", "PAIR_CAP", "SPLITS", "STAT_FIELDS", "SafetyFilter",
           "SafetyForm", "filter_controls", "filter_robot", "kkt_residual", "min_pair_distance", "pair_capacity",
           "project_polytope", "safety_off"]
