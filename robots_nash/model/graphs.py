"""Communication graphs and the Laplacian quantities the paper's theorems use.

``a_ij`` is the weight with which agent i listens to agent j (``A[i, j]``), the Laplacian
is ``L = D - A`` with ``d_i = sum_j a_ij``, so ``sum_j a_ij (x^i - x^j) = (L X)_i``.

Norms (see ``../shared/paper/README.md``), with ``bold L = L kron I_{Nn}``:

* ``||L||`` (:attr:`Graph.norm_L`) = ``lambda_max(L)`` for undirected graphs
  (spectral norm of ``L`` otherwise);
* ``||R L||`` (:attr:`Graph.norm_RL`): ``R bold L`` maps the estimate array to
  ``(sum_l L_il X[l, i])_i``; the rows touch disjoint inputs, so the norm is the largest
  row norm of ``L``;
* ``||S^T S L||`` (:attr:`Graph.norm_STSL`): block diagonal over the estimated agent j with
  blocks ``P_j L`` (``P_j`` zeroes row j), so the norm is ``max_j ||P_j L||``.

Builders use networkx and return a validated :class:`Graph`.
"""
from __future__ import annotations

from functools import cached_property

import networkx as nx
import numpy as np
import scipy.sparse as sp

from ..errors import AssumptionError, ParameterError

__all__ = ["Graph", "complete", "directed_ring", "from_networkx", "grid", "path", "random_connected", "ring",
           "star"]


class Graph:
    """A weighted communication graph over agents ``0 .. N-1``.

    Parameters
    ----------
    adjacency : array_like, shape (N, N)
        Nonnegative weights ``a_ij`` with a zero diagonal.
    directed : bool
        False (default): must be symmetric and connected (Assumption 3).
        True: must be weight-balanced and strongly connected (Corollary 1).
    name : str
        Label for reports.

    Raises
    ------
    AssumptionError
        The graph violates Assumption 3 (undirected, connected) or, for a digraph,
        Corollary 1's weight balance / strong connectivity.
    """

    def __init__(self, adjacency, directed: bool = False, name: str = "graph"):
        A = np.array(adjacency, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
            raise ParameterError("adjacency", "a square (N, N) array", f"shape {A.shape}")
        if not np.all(np.isfinite(A)) or np.any(A < 0):
            raise ParameterError("adjacency", "finite weights >= 0", "negative or non-finite entries")
        if np.any(np.diag(A) != 0):
            raise ParameterError("adjacency", "a zero diagonal (no self-loops)", np.diag(A).tolist())
        self.A, self.directed, self.name = A, bool(directed), name
        self.n_agents = A.shape[0]
        G = nx.from_numpy_array(A, create_using=nx.DiGraph if directed else nx.Graph)
        if not directed:
            if not np.allclose(A, A.T, rtol=0, atol=1e-12):
                raise AssumptionError(
                    "Assumption 3 violated: an undirected graph needs a symmetric adjacency "
                    "(a_ij == a_ji); use directed=True for a digraph (Corollary 1)")
            if self.n_agents > 1 and not nx.is_connected(G):
                comps = [sorted(c) for c in nx.connected_components(G)]
                raise AssumptionError(
                    f"Assumption 3 violated: the communication graph '{name}' is not connected; "
                    f"its components are {comps}")
        else:
            if self.n_agents > 1 and not nx.is_strongly_connected(G):
                raise AssumptionError(
                    f"Corollary 1 violated: the digraph '{name}' is not strongly connected")
            out_d, in_d = A.sum(axis=1), A.sum(axis=0)
            if not np.allclose(out_d, in_d, rtol=0, atol=1e-9):
                bad = int(np.argmax(np.abs(out_d - in_d)))
                raise AssumptionError(
                    f"Corollary 1 violated: the digraph '{name}' is not weight-balanced "
                    f"(agent {bad}: out-degree {out_d[bad]:g} != in-degree {in_d[bad]:g})")

    # ---- basic matrices ---------------------------------------------------------
    @cached_property
    def degrees(self) -> np.ndarray:
        """``d_i = sum_j a_ij``, shape (N,)."""
        return self.A.sum(axis=1)

    @cached_property
    def laplacian(self) -> np.ndarray:
        """Dense ``L = D - A``, shape (N, N)."""
        return np.diag(self.degrees) - self.A

    @cached_property
    def laplacian_sparse(self) -> sp.csr_array:
        """``L`` as a scipy CSR array (for the consensus products)."""
        return sp.csr_array(self.laplacian)

    @cached_property
    def edges(self) -> np.ndarray:
        """Directed edge list ``(i, j)`` with ``a_ij > 0``, int array (E, 2)."""
        return np.argwhere(self.A > 0)

    # ---- spectra and norms ------------------------------------------------------------
    @cached_property
    def _sym_eigs(self) -> np.ndarray:
        Ls = 0.5 * (self.laplacian + self.laplacian.T)
        return np.sort(np.linalg.eigvalsh(Ls))

    @cached_property
    def lambda2(self) -> float:
        """Algebraic connectivity: ``lambda_2(L)`` (``hat lambda_2`` of (L+L^T)/2 for digraphs)."""
        return float(self._sym_eigs[1]) if self.n_agents > 1 else 0.0

    @cached_property
    def lambda_max(self) -> float:
        """Largest eigenvalue of ``(L + L^T)/2`` (= ``lambda_N(L)`` when undirected)."""
        return float(self._sym_eigs[-1])

    @cached_property
    def norm_L(self) -> float:
        """``||L kron I||`` = spectral norm of L (= lambda_max for undirected graphs)."""
        return float(np.linalg.norm(self.laplacian, 2))

    @cached_property
    def norm_RL(self) -> float:
        """``||R bold L||`` = the largest row norm of L."""
        return float(np.max(np.linalg.norm(self.laplacian, axis=1)))

    @cached_property
    def norm_STSL(self) -> float:
        """``||S^T S bold L||`` = ``max_j ||P_j L||`` with ``P_j`` zeroing row j.

        Exact for N <= 400 (N small SVDs of size N x N); above that the bound
        ``||P_j L|| <= ||L||`` is returned.
        """
        L = self.laplacian
        if self.n_agents > 400:
            return self.norm_L
        best = 0.0
        for j in range(self.n_agents):
            M = L.copy()
            M[j] = 0.0
            best = max(best, float(np.linalg.norm(M, 2)))
        return best

    def summary(self) -> dict:
        """The numbers the theory report prints."""
        return {"name": self.name, "n_agents": self.n_agents, "directed": self.directed,
                "n_edges": int(self.edges.shape[0] // (1 if self.directed else 2)),
                "lambda2": self.lambda2, "lambda_max": self.lambda_max, "norm_L": self.norm_L,
                "norm_RL": self.norm_RL, "norm_STSL": self.norm_STSL,
                "max_degree": float(self.degrees.max())}


# ---- builders --------------------------------------------------------------------------
def _weights(G: nx.Graph, weights, seed: int | None) -> None:
    if weights is None:
        return
    if isinstance(weights, (int, float)):
        if not weights > 0:
            raise ParameterError("weights", "> 0", weights)
        for u, v in G.edges:
            G[u][v]["weight"] = float(weights)
        return
    lo, hi = weights
    if not (0 < lo <= hi and np.isfinite(hi)):
        raise ParameterError("weights", "a range (low, high) with 0 < low <= high", weights)
    rng = np.random.default_rng(seed)
    for u, v in sorted(G.edges):
        G[u][v]["weight"] = float(rng.uniform(lo, hi))


def from_networkx(G: nx.Graph, name: str) -> Graph:
    """A :class:`Graph` from a networkx graph (``weight`` edge attribute, default 1)."""
    A = nx.to_numpy_array(G, nodelist=sorted(G.nodes), weight="weight")
    return Graph(A, directed=G.is_directed(), name=name)


def _check_n(n: int, minimum: int, kind: str) -> int:
    if isinstance(n, bool) or int(n) != n or n < minimum:
        raise ParameterError(f"{kind}: n_agents", f"an integer >= {minimum}", n)
    return int(n)


def ring(n: int, weights=None, seed: int | None = None) -> Graph:
    """Cycle ``0 - 1 - ... - (N-1) - 0`` (the paper's "circle graph")."""
    G = nx.cycle_graph(_check_n(n, 3, "ring"))
    _weights(G, weights, seed)
    return from_networkx(G, f"ring({n})")


def path(n: int, weights=None, seed: int | None = None) -> Graph:
    """Path ``0 - 1 - ... - (N-1)``."""
    G = nx.path_graph(_check_n(n, 2, "path"))
    _weights(G, weights, seed)
    return from_networkx(G, f"path({n})")


def star(n: int, weights=None, seed: int | None = None) -> Graph:
    """Star with hub 0 and N-1 leaves."""
    G = nx.star_graph(_check_n(n, 2, "star") - 1)
    _weights(G, weights, seed)
    return from_networkx(G, f"star({n})")


def complete(n: int, weights=None, seed: int | None = None) -> Graph:
    """Complete graph on N agents."""
    G = nx.complete_graph(_check_n(n, 2, "complete"))
    _weights(G, weights, seed)
    return from_networkx(G, f"complete({n})")


def grid(rows: int, cols: int, weights=None, seed: int | None = None) -> Graph:
    """``rows x cols`` grid; agent ``r * cols + c`` sits at row r, column c."""
    rows, cols = _check_n(rows, 1, "grid rows"), _check_n(cols, 1, "grid cols")
    if rows * cols < 2:
        raise ParameterError("grid: rows * cols", ">= 2", rows * cols)
    G = nx.convert_node_labels_to_integers(nx.grid_2d_graph(rows, cols), ordering="sorted")
    _weights(G, weights, seed)
    return from_networkx(G, f"grid({rows}x{cols})")


def random_connected(n: int, p: float, seed: int, weights=None, max_tries: int = 1000) -> Graph:
    """Erdos-Renyi G(N, p) conditioned on connectivity (seeded; resampled until connected).

    Raises
    ------
    ParameterError
        ``p`` outside (0, 1], or no connected sample in ``max_tries`` draws.
    """
    n = _check_n(n, 2, "random")
    if not (0 < p <= 1):
        raise ParameterError("random: p", "a probability in (0, 1]", p)
    rng = np.random.default_rng(seed)
    for _ in range(max_tries):
        G = nx.fast_gnp_random_graph(n, p, seed=int(rng.integers(2**31)))
        if nx.is_connected(G):
            _weights(G, weights, seed)
            return from_networkx(G, f"random({n}, p={p:g}, seed={seed})")
    raise ParameterError("random: p", f"large enough to give a connected graph on {n} agents "
                         f"(none in {max_tries} draws; try p >= {min(1.0, 2*np.log(n)/n):.3g})", p)


def directed_ring(n: int, weights=None) -> Graph:
    """Directed cycle ``0 -> 1 -> ... -> 0``: weight-balanced and strongly connected."""
    G = nx.DiGraph()
    n = _check_n(n, 2, "directed_ring")
    w = 1.0 if weights is None else float(weights)
    for i in range(n):
        G.add_edge(i, (i + 1) % n, weight=w)
    return from_networkx(G, f"directed_ring({n})")
