"""Swarm scale: graph builders against networkx / brute force, sparse spectra against dense ones,
the structured theory constants against central differences, limits from memory naming the field
that makes a run fit, ``check`` at N = 2000, and a tiny run of the scaling script."""
import json
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import tomli_w

from robots_nash.app.config import ScenarioError, load_setup
from robots_nash.errors import ParameterError
from robots_nash.model import graphs
from robots_nash.model import theory as T
from robots_nash.model.communication import DynamicEvent
from robots_nash.model.games import CournotGame, CoverageGame, QuadraticGame, aggregative_pseudo_gradient
from robots_nash.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"


def _nx_adjacency(G: nx.Graph, weights, seed) -> np.ndarray:
    """The adjacency earlier releases built (networkx, weights drawn over sorted(G.edges))."""
    if weights is not None:
        rng = np.random.default_rng(seed)
        for u, v in sorted(G.edges):
            G[u][v]["weight"] = float(weights) if np.isscalar(weights) else float(rng.uniform(*weights))
    return nx.to_numpy_array(G, nodelist=sorted(G.nodes), weight="weight")


@pytest.mark.parametrize("weights", [None, 2.5, (0.5, 2.0)])
def test_builders_equal_networkx(weights):
    for n in (3, 7):
        assert np.array_equal(graphs.ring(n, weights, 4).A, _nx_adjacency(nx.cycle_graph(n), weights, 4))
        assert np.array_equal(graphs.path(n, weights, 4).A, _nx_adjacency(nx.path_graph(n), weights, 4))
        assert np.array_equal(graphs.star(n, weights, 4).A, _nx_adjacency(nx.star_graph(n - 1), weights, 4))
        assert np.array_equal(graphs.complete(n, weights, 4).A, _nx_adjacency(nx.complete_graph(n), weights, 4))
    G = nx.convert_node_labels_to_integers(nx.grid_2d_graph(3, 4), ordering="sorted")
    assert np.array_equal(graphs.grid(3, 4, weights, 4).A, _nx_adjacency(G, weights, 4))


def test_geometric_and_knn_equal_brute_force():
    P = np.random.default_rng(2).random((60, 2))
    D = np.linalg.norm(P[:, None] - P[None], axis=-1)
    G = graphs.random_geometric(60, 0.3, points=P)
    expected = (D <= 0.3) & ~np.eye(60, dtype=bool)
    assert np.array_equal(G.A > 0, expected)
    K = graphs.knn(60, 4, points=P)
    near = np.argsort(D, axis=1)[:, 1:5]
    M = np.zeros((60, 60), dtype=bool)
    M[np.repeat(np.arange(60), 4), near.ravel()] = True
    assert np.array_equal(K.A > 0, M | M.T) and K.degrees.min() >= 4
    with pytest.raises(ParameterError, match="try radius >="):
        graphs.random_geometric(60, 0.01, points=P)
    assert graphs.random_geometric(300, 2 * graphs.connectivity_radius(300), seed=1).n_agents == 300


def test_sparse_storage_matches_dense_above_the_threshold():
    N = graphs.DENSE_MAX_AGENTS + 1
    big = graphs.ring(N)
    assert not big.is_dense and big.edges.shape == (2 * N, 2)
    i = np.arange(N)
    assert set(map(tuple, big.edges)) == {(a, b) for a in i for b in ((a + 1) % N, (a - 1) % N)}
    assert np.array_equal(big.degrees, np.full(N, 2.0)) and big.lambda2 == pytest.approx(2 - 2 * np.cos(2 * np.pi / N))
    with pytest.raises(Exception, match="not connected"):
        graphs.Graph(graphs.path(N).adjacency_sparse - _single_edge(N, 10, 11))


def _single_edge(N, a, b):
    import scipy.sparse as sp
    return sp.csr_array(([1.0, 1.0], ([a, b], [b, a])), shape=(N, N))


@pytest.mark.parametrize("build", [lambda n: graphs.ring(n), lambda n: graphs.random_geometric(n, 0.12, seed=3),
                                   lambda n: graphs.knn(n, 3, seed=1, weights=(0.5, 2.0))])
def test_sparse_spectra_equal_dense_at_the_threshold(build):
    n = max(graphs.SPARSE_EIG_MIN_AGENTS, graphs.STSL_EXACT_MAX_AGENTS) + 1
    G = build(n)
    assert G.spectral_method == "sparse"
    D = graphs.Graph(G.A, name="dense", spectral="dense")
    ev = np.linalg.eigvalsh(G.laplacian)
    assert G.lambda2 == pytest.approx(ev[1], rel=1e-8) and D.lambda2 == pytest.approx(ev[1], rel=1e-10)
    assert G.lambda_max == pytest.approx(ev[-1], rel=1e-9) and G.norm_L == pytest.approx(D.norm_L, rel=1e-9)
    assert G.norm_RL == pytest.approx(D.norm_RL, rel=1e-12)
    # sigma_2(L) of a symmetric PSD L is ev[-2]; Lanczos may miss the second copy of a repeated top
    # eigenvalue (rings), which leaves a smaller, still valid, lower bound
    assert ev[-3] * (1 - 1e-8) <= G.norm_STSL_lower <= ev[-2] * (1 + 1e-8) and not G.norm_STSL_exact
    assert "eigsh" in G.methods()["lambda2"] and "dense" in D.methods()["lambda2"]


@pytest.mark.parametrize("build", [lambda: graphs.path(9), lambda: graphs.star(7), lambda: graphs.grid(3, 3),
                                   lambda: graphs.random_geometric(12, 0.5, seed=2, weights=(0.5, 2.0))])
def test_stsl_bracket_holds(build):
    """sigma_2(L) <= max_j ||P_j L|| <= ||L||: the bracket the report gives above 400 agents."""
    G = build()
    sv = np.linalg.svd(G.laplacian, compute_uv=False)
    assert sv[1] - 1e-12 <= G.norm_STSL <= sv[0] + 1e-12


def _games(N, rng):
    return [CoverageGame(targets=rng.uniform(-3, 3, (N, 2)), beta=0.5, gamma=rng.uniform(0.5, 2, N), kappa=1.0),
            CournotGame(delta=0, beta=rng.uniform(1, 3, N), gamma=rng.uniform(0.3, 0.6, N), c=rng.uniform(10, 40, N),
                        p=10, a=0.01)]


def test_structured_constants_equal_central_differences():
    rng = np.random.default_rng(0)
    for game in _games(9, rng):
        x = rng.uniform(-3, 30, (9, game.dim))
        J = T.pseudo_gradient_jacobian(game, x)
        w, tF, tA, bounds = T.aggregative_constants_at(game.compiled_form(), x)
        assert not bounds
        assert w == pytest.approx(np.linalg.eigvalsh(0.5 * (J + J.T))[0], rel=1e-7)
        assert tF == pytest.approx(np.linalg.norm(J, 2), rel=1e-7)
        assert tA == pytest.approx(T.augmented_jacobian_norm(game, x), rel=1e-6)
        assert np.allclose(aggregative_pseudo_gradient(game.compiled_form(), x),
                           game.smooth_gradient(game.broadcast(x)), rtol=1e-12, atol=1e-12)


def test_large_aggregative_game_gets_structured_constants():
    rng = np.random.default_rng(1)
    game = _games(250, rng)[0]  # N n = 500 >= STRUCTURED_MIN_COORDS
    c = T.estimate_constants(game, samples=2)
    assert "analytic Jacobian" in c.method and "augmented Lipschitz constant exact" in c.method
    J = T.pseudo_gradient_jacobian(game, game.centers)  # linear gradient: J is the same everywhere
    assert c.w == pytest.approx(np.linalg.eigvalsh(0.5 * (J + J.T))[0], rel=1e-6)
    assert c.theta_F == pytest.approx(np.linalg.norm(J, 2), rel=1e-6)


def _coverage_doc(N, radius=0.06, **sim):
    rng = np.random.default_rng(1)
    return {"simulation": {"duration_s": 10.0, "dt_s": 0.01, "plant": "ideal", **sim},
            "rule": {"k": 3.0, "alpha": 2.0}, "communication": {"scheme": "event"},
            "graph": {"kind": "geometric", "n": N, "radius": radius},
            "game": {"kind": "coverage", "targets": rng.uniform(-10, 10, (N, 2)).round(3).tolist(),
                     "beta": 1.0, "gamma": 1.0, "kappa": 0.05}}


def _refusal(tmp_path, doc, *overrides) -> str:
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(doc))
    with pytest.raises(ScenarioError) as err:
        load_setup(path, list(overrides))
    return str(err.value)


def test_memory_limits_name_the_field_that_makes_it_fit(tmp_path):
    doc = _coverage_doc(300, radius=0.15)
    fit = ["simulation.memory_gib=0.1", "simulation.record_every=100", "simulation.duration_s=100"]
    text = _refusal(tmp_path, doc, *fit)
    assert "simulation.estimate_frames: expected a run that fits in 0.1 GiB" in text
    frames = int(text.split("simulation.estimate_frames <= ")[1].split(" ")[0])
    load_setup(tmp_path / "s.toml", fit + [f"simulation.estimate_frames={frames}"])  # the advice is right
    text = _refusal(tmp_path, doc, "simulation.memory_gib=0.3", "simulation.duration_s=100000")
    assert "simulation.record_every >= " in text
    text = _refusal(tmp_path, doc, "simulation.memory_gib=0.004")
    assert "game: expected a run that fits in 0.004 GiB" in text and "exceed the budget above N = " in text
    # the advice is right: with the field set as it says, the same scenario loads
    need = int(text.split("above N = ")[1].split(")")[0].split(";")[0])
    assert 100 < need < 300
    load_setup(tmp_path / "s.toml", ["simulation.memory_gib=0.3", "simulation.estimate_frames=0",
                                     "simulation.duration_s=100"])


def test_eager_store_names_the_largest_n():
    N = 64
    q = QuadraticGame(np.eye(2 * N) * 2.0, np.zeros((N, 2)))
    with pytest.raises(ParameterError, match=r"eager estimate store .* above N = 36; the game is not aggregative"):
        Simulation(q, graphs.ring(N), k=3, alpha=3, scheme=DynamicEvent(), dt_s=0.01, duration_s=1,
                   memory_limit_bytes=3 * 8 * 36 * 36 * 2 + 1000, estimate_frames=None)


def test_no_estimate_frames_same_trajectory():
    rng = np.random.default_rng(0)
    N = 40
    g = CoverageGame(targets=rng.uniform(-3, 3, (N, 2)), beta=0.5, gamma=1.0, kappa=1.0, x0=rng.uniform(-3, 3, (N, 2)))
    runs = []
    for frames in (None, 7):
        sim = Simulation(g, graphs.knn(N, 3, seed=1), k=3, alpha=3, scheme=DynamicEvent(), duration_s=1.0, dt_s=0.01,
                         estimate_frames=frames)
        sim.run()
        runs.append(sim.record())
    assert runs[0].estimates.shape[0] == 0 and runs[1].estimates.shape[0] > 2
    assert np.array_equal(runs[0].positions, runs[1].positions)
    assert np.array_equal(runs[0].final_estimates, runs[1].final_estimates)


def test_geometric_and_knn_scenario_kinds():
    s = load_setup(PAPER, ["graph={kind='knn', n=5, k=2}"])
    assert s.graph.name.startswith("knn(5") and s.graph.degrees.min() >= 2
    s = load_setup(PAPER, ["graph={kind='geometric', n=5, radius=10, points='x0'}"])
    x = np.asarray(s.game.default_x0())
    assert np.array_equal(s.graph.A > 0, (np.abs(x - x.T) <= 10) & ~np.eye(5, dtype=bool))
    with pytest.raises(ScenarioError, match="graph.radius: expected large enough to connect the given points"):
        load_setup(PAPER, ["graph={kind='geometric', n=5, radius=1, points='x0'}"])
    with pytest.raises(ScenarioError, match="graph.k: expected an integer in 1..4"):
        load_setup(PAPER, ["graph={kind='knn', n=5, k=7}"])


@pytest.mark.slow
def test_check_answers_at_2000_agents(tmp_path):
    path = tmp_path / "swarm2000.toml"
    path.write_text(tomli_w.dumps(_coverage_doc(2000)))
    res = subprocess.run([sys.executable, "-m", "robots_nash", "check", str(path)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert "N = 2000" in res.stdout and "sparse eigsh" in res.stdout
    assert "upper bound ||L|| (N > 400); lower bound sigma_2(L)" in res.stdout
    assert "analytic Jacobian" in res.stdout and "Theorem 4:" in res.stdout


@pytest.mark.slow
def test_tiny_scaling_study(tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "scaling.py"), "--sizes", "20,40", "--duration",
                          "0.5", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    data = json.loads((tmp_path / "scaling.json").read_text())
    assert [r["N"] for r in data["rows"]] == [20, 40]
    for r in data["rows"]:
        assert r["periodic"]["broadcasts_per_agent_per_s"] == pytest.approx(20.0, rel=0.05)  # Delta = 0.05 s
        assert not r["periodic"]["diverged"] and not r["event"]["diverged"]
        assert r["idle"]["broadcasts"] == 0 and r["peak_rss_bytes"] > 0
    assert (tmp_path / "scaling.png").stat().st_size > 10_000
    assert "| fitted exponent" in (tmp_path / "scaling.md").read_text()
