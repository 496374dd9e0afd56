"""Communication graphs that change during a run: radio range, switching schedules, failing links.

The paper assumes one fixed connected graph (Assumption 3). Here the edge set ``E(s)`` may
change at a step boundary ``s``; everything else follows the protocol below, which the paper
does not state (README, "Choices where the paper is silent"):

* **Proximity** (:class:`Proximity`): robots i, j are linked (``a_ij = 1``) when their physical
  positions (the plant's, metres) are within ``radius_m``; with hysteresis a link, once formed,
  breaks only beyond ``drop_radius_m >= radius_m``. Squared distances are compared
  (``dx^2 + dy^2 <= r^2``). The edge set is re-evaluated every ``update_every`` steps, exactly, on a
  Verlet list of candidate pairs built with a cell list (O(N + pairs), :func:`proximity_pairs`).
* **Switching** (:class:`Switching`): graphs ``G_0 .. G_{K-1}`` with dwell times ``T_k``
  (rounded to whole steps, >= 1), cycled from ``G_0`` at t = 0.
* **Failing links** (:class:`LinkFailure`): each edge of a fixed base graph is a two-state
  Markov chain, up at t = 0; at each step ``s >= 1`` an up link goes down with probability
  ``1 - exp(-dt / mean_up_s)`` and a down link comes up with ``1 - exp(-dt / mean_down_s)``,
  decided by the counter-based draw ``u(seed, s, e)`` (:func:`robots_nash.sim.phases.fault_uniform`,
  stream 0) of undirected edge ``e`` (the base graph's edges ``i < j`` in row-major order).
* **Who hears a broadcast**: only the current neighbours (``a_ij(s) > 0``).
* **Handshake**: when a link forms (it is in ``E(s)`` and not in ``E(s-1)``), both ends broadcast
  at step ``s`` (to all their current neighbours), so that what a robot holds of a neighbour is
  always that neighbour's last broadcast; these broadcasts are counted and logged as events.
* **Eq. ``der``**: ``m_i^2 = beta_1 + beta_2 + 2 d_i(s)`` with the current degree ``d_i(s)``;
  ``beta_1 = alpha ||R L|| / k`` and ``beta_2 = (alpha - 1) k ||L|| / 2`` are computed once from the
  graph at t = 0 and held (the theorems give no rule for a changing ``L``). The disagreement
  ``(1/2) sum_j a_ij(s) ||xh^i - xh^j||^2`` is over the current neighbours.

Only the perfect network: faults (loss, delay, quantisation) and a changing graph together are
refused. What the theory does not cover is reported from the run's log of link changes
(:class:`robots_nash.sim.record.TopologyLog`): edges, connected components and ``lambda_2(L(t))``
(evaluated at changes only), disconnected time, and whether the union graph over windows is
connected. The per-step work is in the one loop (:func:`robots_nash.sim.phases.update_topology`).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, NamedTuple

import numpy as np
from pydantic import Field

from ..errors import ParameterError, check_int, check_positive
from .cells import pairs_within
from .compiled import njit_callee
from .fields import DEFAULT_UNION_WINDOW_S, MAX_ABS, MAX_STEPS, Agents, GraphConfigBase
from .graphs import Graph, from_edges
from .registry import TOPOLOGIES

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["LinkFailure", "Proximity", "ProximityGraph", "Switching", "SwitchingGraph", "TOPO_FAILURE", "TOPO_FIXED",
           "TOPO_PROXIMITY", "TOPO_SWITCHING", "Topology", "TopologyForm", "VERLET_SKIN", "algebraic_connectivity",
           "fixed_topology", "n_components", "proximity_pairs", "undirected_pairs"]

TOPO_FIXED, TOPO_PROXIMITY, TOPO_SWITCHING, TOPO_FAILURE = 0, 1, 2, 3
#: Proximity's Verlet skin as a fraction of the break radius: the candidate pairs are those within
#: ``(1 + 2 VERLET_SKIN) drop_radius_m``, rebuilt once a robot has moved ``VERLET_SKIN drop_radius_m``.
VERLET_SKIN = 0.1


class TopologyForm(NamedTuple):
    """A changing graph's compiled form (read and updated by the one loop).

    P undirected pairs ``i < j`` (capacity ``cap``), K listed graphs (switching), M base edges
    (failing links), G toggle-log capacity. Integer arrays are int64.

    Attributes
    ----------
    kind : int
        ``TOPO_*``.
    every : int
        Steps between updates (proximity; 1 otherwise).
    r2, drop2 : float
        Squared link-forming and link-breaking radii (m^2, proximity).
    pi, pj : (cap,) int64; pw : (cap,) float; npairs : (1,) int64
        The current edge set: pairs ``(pi, pj)`` with ``pi < pj``, sorted, weights ``pw``.
    qi, qj : (cap,) int64; qw : (cap,) float
        Scratch: the candidate edge set of this step.
    cell, order, stamp : (N,) int64; cstart : (C + 1,) int64
        Scratch of the cell list (cell of each robot, robots sorted by cell, neighbour stamps).
    sw_ptr : (K + 1,) int64; sw_i, sw_j : int64, sw_w : float
        The listed graphs' pairs, graph k at ``sw_ptr[k] .. sw_ptr[k + 1]``.
    sw_until : (K,) int64
        Cumulative dwell steps: graph k is active for cycle phases ``< sw_until[k]``.
    cur : (1,) int64
        The active graph (switching).
    fl_up, fl_new : (M,) bool
        Link states of the base graph's pairs ``(sw_i, sw_j)`` (failing links; K = 1), and scratch.
    p_down, p_up : float
        Per-step probabilities that an up link fails and that a down link recovers.
    seed : uint64
    m2_base : float
        ``beta_1 + beta_2``: eq. ``der``'s ``m_i^2 = m2_base + 2 d_i``.
    hs : (N,) int64; hs_pending : (1,) int64
        Agents owed a handshake broadcast at this step.
    stale : (N,) int64; stale_pending : (1,) int64
        Lazy rows whose drift the change altered, re-anchored after this step's broadcasts (which
        re-anchor many of them anyway).
    lg_s, lg_i, lg_j : (G,) int64; lg_w : (G,) float; lg_n : (1,) int64
        The log of link changes: at step ``lg_s`` pair ``(lg_i, lg_j)`` got weight ``lg_w`` (0: down).
    counts : (3,) int64
        Steps at which the edge set changed, handshake broadcasts, updates evaluated.
    oi, oj : (2 cap,) int64; osq : (2 cap,) float
        Scratch: the directed edges and edge terms before a change (carried over to the new layout).
    vi, vj : (V,) int64; vl_n : (1,) int64; vl_P : (N, 2) float; skin : float
        Proximity's Verlet list: the pairs within ``drop + 2 skin`` (m) of the positions ``vl_P`` where it
        was built (``vl_n = -1``: not built yet).
    """

    kind: int
    every: int
    r2: float
    drop2: float
    pi: np.ndarray
    pj: np.ndarray
    pw: np.ndarray
    npairs: np.ndarray
    qi: np.ndarray
    qj: np.ndarray
    qw: np.ndarray
    cell: np.ndarray
    order: np.ndarray
    stamp: np.ndarray
    cstart: np.ndarray
    sw_ptr: np.ndarray
    sw_i: np.ndarray
    sw_j: np.ndarray
    sw_w: np.ndarray
    sw_until: np.ndarray
    cur: np.ndarray
    fl_up: np.ndarray
    fl_new: np.ndarray
    p_down: float
    p_up: float
    seed: np.uint64
    m2_base: float
    hs: np.ndarray
    hs_pending: np.ndarray
    stale: np.ndarray
    stale_pending: np.ndarray
    lg_s: np.ndarray
    lg_i: np.ndarray
    lg_j: np.ndarray
    lg_w: np.ndarray
    lg_n: np.ndarray
    counts: np.ndarray
    oi: np.ndarray
    oj: np.ndarray
    osq: np.ndarray
    vi: np.ndarray
    vj: np.ndarray
    vl_n: np.ndarray
    vl_P: np.ndarray
    skin: float


def undirected_pairs(graph: Graph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A graph's undirected edges ``i < j`` in row-major order: ``(i, j, weights)``."""
    e, w = graph.edges, graph.edge_weights
    keep = e[:, 0] < e[:, 1]
    return (np.ascontiguousarray(e[keep, 0], dtype=np.int64), np.ascontiguousarray(e[keep, 1], dtype=np.int64),
            np.ascontiguousarray(w[keep], dtype=float))


def _ints(n: int) -> np.ndarray:
    return np.zeros(max(int(n), 1), dtype=np.int64)


def _form(kind: int, N: int, pairs, *, cap: int | None = None, log_cap: int = 1024, **fields) -> TopologyForm:
    """A form with the current edge set ``pairs`` and room for ``cap`` pairs (at least twice them)."""
    i, j, w = pairs
    cap = max(2 * i.size, 4 * N, 16) if cap is None else max(cap, i.size, 1)
    pi, pj, pw = _ints(cap), _ints(cap), np.zeros(cap)
    pi[:i.size], pj[:i.size], pw[:i.size] = i, j, w
    one_i, one_f, one_b = _ints(1), np.zeros(1), np.zeros(1, dtype=np.bool_)
    base = dict(kind=kind, every=1, r2=0.0, drop2=0.0, pi=pi, pj=pj, pw=pw,
                npairs=np.array([i.size], dtype=np.int64), qi=_ints(cap), qj=_ints(cap), qw=np.zeros(cap),
                cell=_ints(N), order=_ints(N), stamp=_ints(N), cstart=_ints(1), sw_ptr=np.zeros(2, dtype=np.int64),
                sw_i=one_i, sw_j=one_i, sw_w=one_f, sw_until=_ints(1), cur=_ints(1), fl_up=one_b,
                fl_new=one_b, p_down=0.0, p_up=0.0, seed=np.uint64(0), m2_base=0.0, hs=_ints(N),
                hs_pending=_ints(1), stale=_ints(N), stale_pending=_ints(1), lg_s=_ints(log_cap),
                lg_i=_ints(log_cap), lg_j=_ints(log_cap),
                lg_w=np.zeros(log_cap), lg_n=_ints(1), counts=_ints(3), oi=_ints(2 * cap + 1),
                oj=_ints(2 * cap + 1), osq=np.zeros(2 * cap + 1), vi=_ints(2 * cap), vj=_ints(2 * cap),
                vl_n=np.array([-1], dtype=np.int64), vl_P=np.zeros((N, 2)), skin=0.0)
    base.update(fields)
    return TopologyForm(**base)


def fixed_topology(graph: Graph) -> TopologyForm:
    """The form of a graph that does not change (the loop skips it; nothing is allocated per pair)."""
    N = graph.n_agents
    z = np.zeros(0, dtype=np.int64)
    return _form(TOPO_FIXED, N, (z, z, np.zeros(0)), cap=1, log_cap=1)


def grow(form: TopologyForm) -> TopologyForm:
    """``form`` with twice the pair capacity and twice the log capacity (contents kept)."""
    def twice(a):
        return np.concatenate([a, np.zeros_like(a)])

    return form._replace(pi=twice(form.pi), pj=twice(form.pj), pw=twice(form.pw), qi=twice(form.qi),
                         qj=twice(form.qj), qw=twice(form.qw), lg_s=twice(form.lg_s), lg_i=twice(form.lg_i),
                         lg_j=twice(form.lg_j), lg_w=twice(form.lg_w), oi=twice(form.oi), oj=twice(form.oj),
                         osq=twice(form.osq), vi=twice(form.vi), vj=twice(form.vj))


class Topology:
    """A communication graph that changes during a run (base class; see the module docstring).

    Subclasses give the graph at t = 0 (:meth:`initial_graph`) and their compiled form
    (:meth:`compiled_form`); the one loop applies the changes.
    """

    kind: int = TOPO_FIXED
    #: Shown in reports.
    name: str = "topology"
    #: The edge set is read from planar positions, so the game must be planar (dim 2).
    planar: bool = False

    def initial_graph(self, positions_m: np.ndarray) -> Graph:
        """The graph at t = 0, from the robots' physical positions (N, 2) in metres."""
        raise NotImplementedError

    def compiled_form(self, graph0: Graph, dt_s: float, m2_base: float) -> TopologyForm:
        """The loop's form, starting from ``graph0`` (:meth:`initial_graph`) with step ``dt_s`` (s)
        and eq. ``der``'s ``beta_1 + beta_2`` = ``m2_base``."""
        raise NotImplementedError

    def params(self) -> dict:
        """The settings, for ``summary.json`` / ``meta``."""
        return {"kind": self.name}

    def label(self, graph0: Graph) -> str:
        """The graph as reports name it, ``graph0`` being its graph at t = 0."""
        return f"{graph0.name} ({self.name})"


_UNION = f"window (s) of the union-connectivity report (default {DEFAULT_UNION_WINDOW_S:g})"


class ProximityGraph(GraphConfigBase):
    """The proximity ``[graph]`` table: robots linked by radio range (:class:`Proximity`).

    Distances are between the plant's positions in metres (MuJoCo's qpos; the ideal plant's strategies).
    """

    planar_reason = "radio range is a distance in the plane"
    n: Annotated[Agents, Field(ge=2)] | None = Field(None, description="default: the game's N")
    radius_m: float = Field(gt=0, le=MAX_ABS, description="a link forms at distance <= radius_m (m)")
    drop_radius_m: float | None = Field(None, gt=0, le=MAX_ABS, description="an existing link breaks beyond "
                                        "this distance (m), >= radius_m (hysteresis); default radius_m")
    update_every: int = Field(1, ge=1, le=MAX_STEPS, description="re-evaluate the links every this many steps")
    union_window_s: float | None = Field(None, gt=0, le=MAX_STEPS, description=_UNION)

    def edges_estimate(self, N: int) -> int:
        return min(8 * N, N * (N - 1))  # the loop's first edge capacity: it grows when needed

    def changing(self) -> str:
        return self.kind

    def problems(self) -> list[str]:
        if self.drop_radius_m is not None and self.drop_radius_m < self.radius_m:
            return [f"graph.drop_radius_m: expected >= graph.radius_m = {self.radius_m:g} (links break beyond "
                    f"it: hysteresis), got {self.drop_radius_m:g}"]
        return []

    def build_topology(self, game, positions_m):
        topo = Proximity(game.n_agents if self.n is None else self.n, self.radius_m, self.drop_radius_m,
                         self.update_every)
        return topo, topo.initial_graph(positions_m)


@TOPOLOGIES.register("proximity", config=ProximityGraph)
class Proximity(Topology):
    """Robots linked by radio range: ``a_ij = 1`` within ``radius_m`` (metres, physical positions).

    Parameters
    ----------
    n_agents : int
    radius_m : float
        A link forms at distance ``<= radius_m`` (m), > 0.
    drop_radius_m : float, optional
        An existing link breaks at distance ``> drop_radius_m`` (m); default ``radius_m`` (no
        hysteresis). Must be ``>= radius_m``.
    update_every : int
        Re-evaluate the edge set every this many steps (>= 1).
    """

    kind = TOPO_PROXIMITY
    planar = True

    def __init__(self, n_agents: int, radius_m: float, drop_radius_m: float | None = None, update_every: int = 1):
        self.n_agents = check_int("n_agents", n_agents, 2)
        self.radius_m = check_positive("radius_m", radius_m)
        self.drop_radius_m = self.radius_m if drop_radius_m is None else check_positive("drop_radius_m",
                                                                                         drop_radius_m)
        if not math.isfinite(self.radius_m) or not math.isfinite(self.drop_radius_m):
            raise ParameterError("radius_m", "a finite distance in metres", self.radius_m)
        if self.drop_radius_m < self.radius_m:
            raise ParameterError("drop_radius_m", f">= radius_m = {self.radius_m:g}", drop_radius_m)
        self.update_every = check_int("update_every", update_every, 1)

    def initial_graph(self, positions_m):
        P = _planar(positions_m, self.n_agents)
        from scipy.spatial import cKDTree

        pairs = cKDTree(P).query_pairs(self.radius_m * (1.0 + 1e-9) + 1e-300, output_type="ndarray")
        i, j = np.sort(pairs, axis=1).T if pairs.size else (np.zeros(0, dtype=np.int64),) * 2
        d2 = (P[i, 0] - P[j, 0]) ** 2 + (P[i, 1] - P[j, 1]) ** 2  # the loop's test, exactly
        keep = d2 <= self.radius_m * self.radius_m
        return from_edges(self.n_agents, np.stack([i[keep], j[keep]], axis=1), f"proximity({self.radius_m:g} m)",
                          connected=False)

    def compiled_form(self, graph0, dt_s, m2_base):
        N = self.n_agents
        return _form(TOPO_PROXIMITY, N, undirected_pairs(graph0), every=self.update_every,
                     r2=self.radius_m ** 2, drop2=self.drop_radius_m ** 2, cstart=_ints(2 * N + 17),
                     skin=VERLET_SKIN * self.drop_radius_m,
                     m2_base=float(m2_base))

    def params(self):
        return {"kind": self.name, "radius_m": self.radius_m, "drop_radius_m": self.drop_radius_m,
                "update_every": self.update_every}

    def label(self, graph0):
        drop = "" if self.drop_radius_m == self.radius_m else f", drop {self.drop_radius_m:g} m"
        every = "" if self.update_every == 1 else f", every {self.update_every} steps"
        return f"{self.name}({self.radius_m:g} m{drop}{every})"


class SwitchingGraph(GraphConfigBase):
    """The switching ``[graph]`` table: ``graphs`` cycled, each for its ``dwell_s`` (:class:`Switching`);
    each may be disconnected. The schema sets the entries' type
    (:func:`robots_nash.model.graph_kinds.switching_entries`)."""

    graphs: list[Any] = Field(min_length=1, description="the schedule: fixed graphs with dwell_s each")
    union_window_s: float | None = Field(None, gt=0, le=MAX_STEPS, description=_UNION)

    def size(self) -> int | None:
        sizes = {g.size() for g in self.graphs} - {None}
        return sizes.pop() if len(sizes) == 1 else None

    def size_field(self) -> str:
        return "graphs.0." + self.graphs[0].size_field()

    def edges_estimate(self, N: int) -> int:
        return max(g.edges_estimate(N) for g in self.graphs)

    def changing(self) -> str:
        return self.kind

    def fill_seed(self, seed: int) -> None:
        for g in self.graphs:
            g.fill_seed(seed)

    def problems(self) -> list[str]:
        out, sizes = [], []
        for k, entry in enumerate(self.graphs):
            here = f"graph.graphs.{k}"
            out += [p.replace("graph.", here + ".").replace("graph:", here + ":") for p in entry.problems()]
            if entry.is_directed():
                out.append(f"{here}.kind: expected an undirected graph in a switching schedule, got "
                           f"'{entry.kind}'" + (" with directed = true" if "directed" in type(entry).model_fields
                                                else ""))
            sizes.append(entry.size())
        known = [(k, n) for k, n in enumerate(sizes) if n is not None]
        out += [f"graph.graphs.{k}: expected {known[0][1]} agents (as graph.graphs.{known[0][0]}), got {n}"
                for k, n in known[1:] if n != known[0][1]]
        return out

    def build_topology(self, game, positions_m):
        parts = [entry.build(game, connected=False) for entry in self.graphs]
        topo = Switching(parts, [entry.dwell_s for entry in self.graphs])
        return topo, topo.initial_graph(positions_m)


@TOPOLOGIES.register("switching", config=SwitchingGraph)
class Switching(Topology):
    """A cycled schedule of graphs: ``graphs[k]`` for ``dwell_s[k]`` seconds each, from ``graphs[0]``.

    Parameters
    ----------
    graphs : sequence of Graph
        Undirected graphs on the same agents (each may be disconnected: build them with
        ``connected=False``).
    dwell_s : sequence of float
        Dwell time of each graph (s), > 0; rounded to whole steps (at least one).
    """

    kind = TOPO_SWITCHING

    def __init__(self, graphs, dwell_s):
        self.graphs = list(graphs)
        if not self.graphs:
            raise ParameterError("graphs", "a non-empty list of graphs", graphs)
        self.dwell_s = [check_positive(f"dwell_s[{k}]", d) for k, d in enumerate(dwell_s)]
        if len(self.dwell_s) != len(self.graphs):
            raise ParameterError("dwell_s", f"one dwell time per graph ({len(self.graphs)})", len(self.dwell_s))
        N = self.graphs[0].n_agents
        for k, g in enumerate(self.graphs):
            if not isinstance(g, Graph) or g.directed or g.n_agents != N:
                raise ParameterError(f"graphs[{k}]", f"an undirected Graph on {N} agents", g)
        self.n_agents = N

    def dwell_steps(self, dt_s: float) -> np.ndarray:
        """Dwell of each graph in steps, ``max(1, round(T_k / dt))``."""
        return np.array([max(1, int(round(d / dt_s))) for d in self.dwell_s], dtype=np.int64)

    def initial_graph(self, positions_m):
        return self.graphs[0]

    def compiled_form(self, graph0, dt_s, m2_base):
        parts = [undirected_pairs(g) for g in self.graphs]
        ptr = np.concatenate([[0], np.cumsum([p[0].size for p in parts])]).astype(np.int64)
        return _form(TOPO_SWITCHING, self.n_agents, parts[0],
                     cap=max(2 * max(p[0].size for p in parts), 16), sw_ptr=ptr,
                     sw_i=np.concatenate([p[0] for p in parts]), sw_j=np.concatenate([p[1] for p in parts]),
                     sw_w=np.concatenate([p[2] for p in parts]), sw_until=np.cumsum(self.dwell_steps(dt_s)),
                     m2_base=float(m2_base))

    def params(self):
        return {"kind": self.name, "graphs": [g.name for g in self.graphs], "dwell_s": self.dwell_s}

    def label(self, graph0):
        return f"{self.name} over " + ", ".join(g.name for g in self.graphs)


class LinkFailure(Topology):
    """Each link of ``base`` fails and recovers as a seeded two-state Markov chain (up at t = 0).

    Parameters
    ----------
    base : Graph
        The graph when every link is up (undirected).
    mean_up_s, mean_down_s : float
        Mean time (s) a link stays up, and down, > 0.
    seed : int
        Seed of the per-link draws.
    """

    kind = TOPO_FAILURE
    name = "link_failure"

    def __init__(self, base: Graph, mean_up_s: float, mean_down_s: float, seed: int = 0):
        if not isinstance(base, Graph) or base.directed:
            raise ParameterError("base", "an undirected Graph", base)
        self.base, self.n_agents = base, base.n_agents
        self.mean_up_s = check_positive("mean_up_s", mean_up_s)
        self.mean_down_s = check_positive("mean_down_s", mean_down_s)
        self.seed = check_int("seed", seed, 0)

    def initial_graph(self, positions_m):
        return self.base

    def compiled_form(self, graph0, dt_s, m2_base):
        i, j, w = undirected_pairs(self.base)
        return _form(TOPO_FAILURE, self.n_agents, (i, j, w), sw_ptr=np.array([0, i.size], dtype=np.int64),
                     sw_i=i, sw_j=j, sw_w=w, fl_up=np.ones(max(i.size, 1), dtype=np.bool_),
                     fl_new=np.ones(max(i.size, 1), dtype=np.bool_),
                     p_down=-math.expm1(-dt_s / self.mean_up_s), p_up=-math.expm1(-dt_s / self.mean_down_s),
                     seed=np.uint64(self.seed), m2_base=float(m2_base))

    def params(self):
        return {"kind": self.name, "base": self.base.name, "mean_up_s": self.mean_up_s,
                "mean_down_s": self.mean_down_s, "seed": self.seed}

    def label(self, graph0):
        return f"{graph0.name} with failing links"


def _planar(P, N: int) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != N or P.shape[1] < 2:
        raise ParameterError("positions_m", f"shape ({N}, 2) (planar positions in metres)", f"shape {P.shape}")
    return P[:, :2]


# ---- the proximity search (compiled) --------------------------------------------------------------
@njit_callee
def proximity_pairs(P, r2, drop2, linked_ptr, linked_idx, form):
    """The proximity edge set of positions ``P`` (N, >= 2) (m) into ``form.qi/qj/qw``; its size, or -1
    when it exceeds the capacity.

    A pair ``i < j`` is kept when it is linked now (``linked_idx[linked_ptr[i]:linked_ptr[i + 1]]``
    lists i's neighbours; the Laplacian's CSR, diagonal included, will do) and
    ``d^2 <= drop2``, or formed when it is not and ``d^2 <= r2``. Only the pairs of a Verlet list are
    tested: the pairs within ``drop + 2 skin`` when the list was built (:func:`_cell_pairs`), rebuilt
    once a robot has moved more than ``skin = form.skin`` from where it was then. Exact: a pair not on
    the list was farther than ``drop + 2 skin`` and each end has moved at most ``skin``, so it is
    farther than ``drop >= radius`` now (neither formed nor kept).
    """
    N = P.shape[0]
    skin, vl_P, vi, vj, stamp = form.skin, form.vl_P, form.vi, form.vj, form.stamp
    stale = form.vl_n[0] < 0
    lim = (0.999 * skin) ** 2
    for i in range(N):
        dx, dy = P[i, 0] - vl_P[i, 0], P[i, 1] - vl_P[i, 1]
        stale |= dx * dx + dy * dy > lim
    if stale:
        reach = (math.sqrt(drop2) + 2.0 * skin) * (1.0 + 1e-9)
        n = _cell_pairs(P, reach * reach, form)
        if n < 0:
            return -1
        form.vl_n[0] = n
        for i in range(N):
            vl_P[i, 0], vl_P[i, 1] = P[i, 0], P[i, 1]
    qi, qj, qw = form.qi, form.qj, form.qw  # taken once (an access inside the loops costs a reference count)
    m, row = 0, -1
    for p in range(form.vl_n[0]):
        i, j = vi[p], vj[p]
        if i != row:  # the list is sorted by i: stamp i's current neighbours
            if row >= 0:
                for q in range(linked_ptr[row], linked_ptr[row + 1]):
                    stamp[linked_idx[q]] = 0
            for q in range(linked_ptr[i], linked_ptr[i + 1]):
                stamp[linked_idx[q]] = i + 1
            row = i
        dx, dy = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1]
        if dx * dx + dy * dy <= (drop2 if stamp[j] == i + 1 else r2):
            if m >= qi.size:
                m = -1
                break
            qi[m], qj[m], qw[m] = i, j, 1.0
            m += 1
    if row >= 0:
        for q in range(linked_ptr[row], linked_ptr[row + 1]):
            stamp[linked_idx[q]] = 0
    return m


@njit_callee
def _cell_pairs(P, reach2, form):
    """Every pair ``i < j`` with ``d^2 <= reach2`` into ``form.vi/vj``, sorted by ``(i, j)``; their
    number, or -1 when they exceed the capacity (:func:`~robots_nash.model.cells.pairs_within`, on the
    form's cell list of at most ``form.cstart.size - 1`` cells). A non-finite position: no links (the
    run stops as diverged at this step)."""
    return pairs_within(P, reach2, form.cell, form.cstart, form.order, form.vi, form.vj)


# ---- what the theory does not cover: reports ------------------------------------------------------
def _adjacency(N: int, i: np.ndarray, j: np.ndarray, w: np.ndarray) -> sp.csr_array:
    import scipy.sparse as sp

    return sp.coo_array((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                        shape=(N, N)).tocsr()


def n_components(N: int, i: np.ndarray, j: np.ndarray) -> int:
    """Connected components of the undirected graph with edges ``(i, j)`` on N agents."""
    from scipy.sparse.csgraph import connected_components

    return int(connected_components(_adjacency(N, i, j, np.ones(i.size)), directed=False)[0])


def algebraic_connectivity(N: int, i: np.ndarray, j: np.ndarray, w: np.ndarray) -> float:
    """``lambda_2(L)`` of the undirected graph with edges ``(i, j)`` and weights ``w``; exactly 0 when
    it is disconnected (the spectra of :class:`~robots_nash.model.graphs.Graph`)."""
    if N < 2 or n_components(N, i, j) > 1:
        return 0.0
    return float(Graph(_adjacency(N, i, j, w), name="snapshot").lambda2)
