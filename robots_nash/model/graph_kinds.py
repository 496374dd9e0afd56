"""The fixed graph kinds of a scenario's ``[graph]`` table: each registers once in
:data:`~robots_nash.model.registry.GRAPHS` with the pydantic model of its table, which checks its
own cross-field rules (:meth:`~robots_nash.model.fields.GraphConfigBase.problems`) and builds its
:class:`~robots_nash.model.graphs.Graph` (:meth:`FixedGraph.build`).

A fixed graph may carry failing links (``[graph.link_failure]``, a
:class:`~robots_nash.model.topology.LinkFailure`); every kind here may be an entry of a switching
schedule (:class:`~robots_nash.model.topology.SwitchingGraph`).
"""
from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator
from pydantic_core import PydanticCustomError

from ..errors import ParameterError
from . import graphs
from .fields import (
    DEFAULT_UNION_WINDOW_S,
    MAX_ABS,
    MAX_AGENTS,
    MAX_SEED,
    MAX_STEPS,
    MAX_WEIGHT,
    MIN_WEIGHT,
    Agents,
    GraphConfigBase,
    LinkFailureConfig,
    RangeWeights,
    Weight,
    describe_value,
)
from .graphs import Graph
from .registry import GRAPHS
from .topology import LinkFailure, Topology

__all__ = ["BuiltGraph", "CompleteGraph", "DirectedRingGraph", "ExplicitGraph", "FixedGraph", "GeometricGraph",
           "GridGraph", "KnnGraph", "PathGraph", "RandomGraph", "RingGraph", "SWITCHING_KINDS", "StarGraph",
           "switching_entries"]

_UNION = f"window (s) of the union-connectivity report, failing links (default {DEFAULT_UNION_WINDOW_S:g})"


class FixedGraph(GraphConfigBase):
    """Fields every fixed kind has: optional failing links and the union window of their report."""

    link_failure: LinkFailureConfig | None = None
    union_window_s: float | None = Field(None, gt=0, le=MAX_STEPS, description=_UNION)

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        """The graph (``game`` gives the points of ``points = "x0"`` / ``"targets"``); ``connected=False``
        accepts a disconnected explicit graph (an entry of a switching schedule)."""
        raise NotImplementedError

    def build_topology(self, game: Any, positions_m: np.ndarray) -> tuple[Topology | None, Graph]:
        base = self.build(game)
        if self.link_failure is None:
            return None, base
        f = self.link_failure
        topo = LinkFailure(base, f.mean_up_s, f.mean_down_s, seed=f.seed)
        return topo, topo.initial_graph(positions_m)

    def changing(self) -> str | None:
        return "link_failure" if self.link_failure is not None else None

    def fill_seed(self, seed: int) -> None:
        if self.link_failure is not None and self.link_failure.seed is None:
            self.link_failure.seed = seed


class BuiltGraph(FixedGraph):
    """A kind built by a function of :mod:`robots_nash.model.graphs` (seeded weights)."""

    weights: RangeWeights | None = Field(
        None, description="all edges this weight, or [low, high]: uniform per edge (seeded)")
    seed: int | None = Field(None, ge=0, le=MAX_SEED, description="default: simulation.seed")
    #: The builder ``f(n, weights=, seed=)`` of :mod:`robots_nash.model.graphs`.
    builder: ClassVar[Any] = None

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        return type(self).builder(self.n, weights=self.weights, seed=self.seed)

    def fill_seed(self, seed: int) -> None:
        super().fill_seed(seed)
        if self.seed is None:
            self.seed = seed

    def problems(self) -> list[str]:
        w = self.weights
        if isinstance(w, list) and len(w) != 2:
            return [f"graph.weights: expected one number or a range [low, high], got {describe_value(w)}"]
        if isinstance(w, list) and w[0] > w[1]:
            return [f"graph.weights: expected [low, high] with low <= high, got {w}"]
        return []


@GRAPHS.register("ring")
class RingGraph(BuiltGraph):
    """A cycle (:func:`robots_nash.model.graphs.ring`)."""

    n: Annotated[Agents, Field(ge=3)]
    builder: ClassVar[Any] = staticmethod(graphs.ring)

    def edges_estimate(self, N: int) -> int:
        return 2 * N


@GRAPHS.register("path")
class PathGraph(BuiltGraph):
    """A path (:func:`robots_nash.model.graphs.path`)."""

    n: Annotated[Agents, Field(ge=2)]
    builder: ClassVar[Any] = staticmethod(graphs.path)

    def edges_estimate(self, N: int) -> int:
        return 2 * (N - 1)


@GRAPHS.register("star")
class StarGraph(BuiltGraph):
    """A star with hub 0 (:func:`robots_nash.model.graphs.star`)."""

    n: Annotated[Agents, Field(ge=2)]
    builder: ClassVar[Any] = staticmethod(graphs.star)

    def edges_estimate(self, N: int) -> int:
        return 2 * (N - 1)


@GRAPHS.register("complete")
class CompleteGraph(BuiltGraph):
    """The complete graph (:func:`robots_nash.model.graphs.complete`)."""

    n: Annotated[Agents, Field(ge=2)]
    builder: ClassVar[Any] = staticmethod(graphs.complete)


@GRAPHS.register("grid")
class GridGraph(BuiltGraph):
    """A ``rows x cols`` grid (:func:`robots_nash.model.graphs.grid`)."""

    rows: Annotated[Agents, Field(ge=1)]
    cols: Annotated[Agents, Field(ge=1)]

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        return graphs.grid(self.rows, self.cols, weights=self.weights, seed=self.seed)

    def size(self) -> int:
        return self.rows * self.cols

    def size_field(self) -> str:
        return "rows * cols"

    def edges_estimate(self, N: int) -> int:
        r, c = self.rows, self.cols
        return 2 * (r * (c - 1) + c * (r - 1))

    def problems(self) -> list[str]:
        out = super().problems()
        if self.rows * self.cols < 2:
            out.append(f"graph.rows * graph.cols: expected >= 2, got {self.rows * self.cols}")
        if self.rows * self.cols > MAX_AGENTS:
            out.append(f"graph.rows * graph.cols: expected <= {MAX_AGENTS}, got {self.rows * self.cols}")
        return out


@GRAPHS.register("random")
class RandomGraph(BuiltGraph):
    """Erdos-Renyi, resampled until connected (:func:`robots_nash.model.graphs.random_connected`)."""

    n: Annotated[Agents, Field(ge=2)]
    p: float = Field(ge=1e-3, le=1, description="edge probability (resampled until connected)")

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        return graphs.random_connected(self.n, self.p, seed=self.seed, weights=self.weights)

    def edges_estimate(self, N: int) -> int:
        return int(math.ceil(self.p * N * (N - 1)))


class _PointGraph(BuiltGraph):
    """A kind built from points: seeded uniform ones, or the game's x0 / targets."""

    def points_of(self, game: Any) -> np.ndarray | None:
        """The points ``points`` names (None: seeded uniform points)."""
        if self.points == "uniform":
            return None
        if game is None:
            raise ParameterError("points", "a game to take the points from", self.points)
        return game.default_x0() if self.points == "x0" else game.centers


@GRAPHS.register("geometric")
class GeometricGraph(_PointGraph):
    """Agents within ``radius`` of each other are neighbours (KD-tree)."""

    n: Annotated[Agents, Field(ge=2)]
    radius: float = Field(gt=0, le=MAX_ABS, description="neighbour radius: unit-square units for points = "
                          "'uniform', strategy units for 'x0' / 'targets'")
    points: Literal["uniform", "x0", "targets"] = Field(
        "uniform", description="where the agents sit for the graph: seeded uniform points of the unit square "
                               "(redrawn until connected), the game's x0, or its targets / centres")

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        return graphs.random_geometric(self.n, self.radius, seed=self.seed, points=self.points_of(game),
                                       weights=self.weights)

    def edges_estimate(self, N: int) -> int:
        return int(math.ceil(min(1.0, math.pi * self.radius**2) * N * (N - 1)))


@GRAPHS.register("knn")
class KnnGraph(_PointGraph):
    """Symmetrised k-nearest-neighbour graph (KD-tree)."""

    n: Annotated[Agents, Field(ge=2)]
    k: int = Field(ge=1, le=1000, description="neighbours per agent before symmetrising")
    points: Literal["uniform", "x0", "targets"] = "uniform"

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        return graphs.knn(self.n, self.k, seed=self.seed, points=self.points_of(game), weights=self.weights)

    def edges_estimate(self, N: int) -> int:
        return 2 * min(self.k, N - 1) * N


@GRAPHS.register("directed_ring")
class DirectedRingGraph(FixedGraph):
    """A directed cycle (:func:`robots_nash.model.graphs.directed_ring`)."""

    n: Annotated[Agents, Field(ge=2)]
    weights: float | None = Field(None, ge=MIN_WEIGHT, le=MAX_WEIGHT)

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        return graphs.directed_ring(self.n, weights=self.weights)

    def is_directed(self) -> bool:
        return True

    def edges_estimate(self, N: int) -> int:
        return N


@GRAPHS.register("explicit")
class ExplicitGraph(FixedGraph):
    """A graph given by its ``edges`` (with ``weights``) or its ``adjacency`` matrix."""

    n: Annotated[Agents, Field(ge=2)] | None = None
    edges: list[list[int]] | None = None
    adjacency: list[list[Weight]] | None = None
    weights: RangeWeights | None = Field(None, description="one weight or one per edge")
    directed: bool = False

    def build(self, game: Any = None, connected: bool = True) -> Graph:
        n = self.size()
        if self.adjacency is not None:
            return Graph(np.array(self.adjacency, dtype=float), directed=self.directed, name=f"explicit({n})",
                         connected=connected)
        A = np.zeros((n, n))
        w = np.broadcast_to(np.asarray(1.0 if self.weights is None else self.weights, dtype=float),
                            (len(self.edges),))
        for (i, j), wij in zip(self.edges, w):
            A[i, j] = wij
            if not self.directed:
                A[j, i] = wij
        return Graph(A, directed=self.directed, name=f"explicit({n})", connected=connected)

    def is_directed(self) -> bool:
        return self.directed

    def size(self) -> int | None:
        if self.n is not None:
            return self.n
        if self.adjacency is not None:
            return len(self.adjacency)
        if self.edges:
            return 1 + max((max(e) for e in self.edges if e), default=-1)
        return None

    def edges_estimate(self, N: int) -> int:
        if self.edges is not None:
            return len(self.edges) * (1 if self.directed else 2)
        return sum(1 for row in self.adjacency or [] for a in row if a > 0)

    def problems(self) -> list[str]:
        if (self.edges is None) == (self.adjacency is None):
            return [f"graph: expected exactly one of 'edges' or 'adjacency' for kind = '{self.kind}', "
                    f"got {'both' if self.edges is not None else 'neither'}"]
        return self._adjacency_problems() if self.adjacency is not None else self._edge_problems()

    def _adjacency_problems(self) -> list[str]:
        out, A = [], self.adjacency
        if self.weights is not None:
            out.append("graph.weights: expected no weights with 'adjacency' (the matrix holds them), "
                       f"got {describe_value(self.weights)}")
        if len(A) > MAX_AGENTS:
            return out + [f"graph.adjacency: expected at most {MAX_AGENTS} rows, got {len(A)}"]
        if any(len(row) != len(A) for row in A):
            out.append(f"graph.adjacency: expected a square N x N matrix, got rows of lengths "
                       f"{describe_value([len(r) for r in A])}")
        elif self.n is not None and self.n != len(A):
            out.append(f"graph.n: expected {len(A)} (the size of graph.adjacency), got {self.n}")
        tiny = [(i, j) for i, row in enumerate(A) for j, a in enumerate(row) if 0 < a < MIN_WEIGHT]
        if tiny:
            i, j = tiny[0]
            out.append(f"graph.adjacency.{i}.{j}: expected 0 (no edge) or a weight >= {MIN_WEIGHT:g}, "
                       f"got {A[i][j]!r}")
        return out

    def _edge_problems(self) -> list[str]:
        if not self.edges:
            return ["graph.edges: expected at least one pair [i, j], got an empty list"]
        n = self.size()
        if n is not None and n > MAX_AGENTS:
            return [f"graph.n: expected <= {MAX_AGENTS} (agents 0..{MAX_AGENTS - 1} in graph.edges), got {n}"]
        out: list[str] = []
        seen: dict[tuple[int, int], int] = {}
        for m, e in enumerate(self.edges):
            if len(e) != 2 or not all(0 <= v < (n or 0) for v in e) or e[0] == e[1]:
                out.append(f"graph.edges.{m}: expected a pair [i, j] of distinct agents in 0..{(n or 1) - 1}, "
                           f"got {describe_value(e)}")
                continue
            key = (e[0], e[1]) if self.directed else (min(e), max(e))
            if key in seen:  # a second weight for the same edge would silently replace the first
                first = seen[key]
                same = "the same edge" if self.directed else "the same undirected edge"
                out.append(f"graph.edges.{m}: expected each edge once (graph.edges.{first} = "
                           f"{list(self.edges[first])} is {same}), got {list(e)} again")
            else:
                seen[key] = m
        if isinstance(self.weights, list) and len(self.weights) != len(self.edges):
            out.append(f"graph.weights: expected one number or {len(self.edges)} (one per edge), "
                       f"got {len(self.weights)}")
        return out


def _dwell(model: type[BaseModel]) -> type[BaseModel]:
    """``model`` with a ``dwell_s`` field: one entry of ``graph.graphs`` (a switching schedule)."""

    def _no_extras(self):
        for key in ("link_failure", "union_window_s"):
            if getattr(self, key) is not None:
                raise PydanticCustomError("switching_entry", f"no {key} in an entry of graph.graphs (set "
                                          f"graph.union_window_s on the switching graph itself)",
                                          {"got": f"{key} set in the entry"})
        return self

    return type(f"Switching{model.__name__}", (model,), {
        "__annotations__": {"dwell_s": float}, "__module__": model.__module__,
        "dwell_s": Field(gt=0, le=MAX_STEPS, description="time (s) this graph is used before the next one"),
        "__doc__": f"An entry of ``graph.graphs``: {model.__name__} with its dwell time.",
        "_no_extras": model_validator(mode="after")(_no_extras)})


#: ``{kind: entry model}`` of ``graph.graphs``: every fixed kind of GRAPHS with a ``dwell_s``
#: (directed graphs are refused by the cross-field rules); kept up to date by :func:`switching_entries`.
SWITCHING_KINDS: dict[str, type[BaseModel]] = {}


def switching_entries() -> dict[str, type[BaseModel]]:
    """:data:`SWITCHING_KINDS` rebuilt from :data:`~robots_nash.model.registry.GRAPHS` (in place)."""
    configs = GRAPHS.configs()
    for name in [k for k in SWITCHING_KINDS if k not in configs]:
        del SWITCHING_KINDS[name]
    for name, config in configs.items():
        if SWITCHING_KINDS.get(name) is None or SWITCHING_KINDS[name].__bases__[0] is not config:
            SWITCHING_KINDS[name] = _dwell(config)
    return SWITCHING_KINDS
