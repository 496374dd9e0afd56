"""Eq. csur/dsur in the compiled phases: locality, the consensus sum, the control, parameter errors."""
import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.errors import ParameterError
from robots_nash.model.communication import Continuous
from robots_nash.model.games import CoverageGame
from robots_nash.model.rule import StrategyRule
from robots_nash.sim import phases as ph
from robots_nash.sim.simulation import Simulation, build_net


def loop_consensus(A, Xhat):
    """sum_j a_ij (xh^i - xh^j), written as the paper's sum, agent by agent."""
    N = A.shape[0]
    C = np.zeros_like(Xhat)
    for i in range(N):
        for j in range(N):
            C[i] += A[i, j] * (Xhat[i] - Xhat[j])
    return C


def compiled_rule(game, graph, X, Xhat, v, k=3.0, alpha=2.0):
    """Eq. dsur's control and the consensus terms from the loop's compiled phases, for given
    estimates X (N, N, n), broadcasts Xhat and velocities v (explicit kink selection)."""
    N, _, n = X.shape
    sim = Simulation(game, graph, k=k, alpha=alpha, scheme=Continuous(), duration_s=1, dt_s=0.01, kink="explicit",
                     estimates="eager")
    net = build_net(sim.rule, graph, Xhat, None)
    store = sim._store._replace(X=X.reshape(N, N * n).copy())
    work = sim._work
    work.x[:] = X[np.arange(N), np.arange(N)]
    work.v[:] = v
    ph.game_gradient(0, sim._par, sim._game_form, store, work)
    ph.control(sim._par, sim._game_form, net, work)
    return work.u.copy(), net.C.reshape(X.shape).copy()


@pytest.mark.parametrize("N", [6, 60])
def test_consensus_is_the_papers_sum(N, rng):
    G = graphs.random_connected(N, min(1.0, 4 / N), seed=1, weights=(0.5, 2.0))
    g = CoverageGame(targets=rng.normal(size=(N, 2)), beta=0.3, gamma=1.0, kappa=0.5)
    Xhat = rng.normal(size=(N, N, 2))
    _, C = compiled_rule(g, G, Xhat, Xhat, np.zeros((N, 2)))
    np.testing.assert_allclose(C, loop_consensus(G.A, Xhat), atol=1e-12)


def test_control_matches_hand_formula(paper_game, ring5, rng):
    X = rng.uniform(10, 40, size=(5, 5, 1))
    Xhat = X + rng.normal(scale=0.1, size=X.shape)
    v = rng.normal(size=(5, 1))
    u, C = compiled_rule(paper_game, ring5, X, Xhat, v, k=4, alpha=5)
    for i in range(5):
        xi = X[i, i, 0]
        s = np.sign(xi - paper_game.centers[i, 0])
        g = (paper_game.beta[i] * s + 2 * paper_game.gamma[i] * xi - paper_game.p
             + paper_game.a * np.sum(X[i] ** 2) + 2 * paper_game.a * xi**2)
        assert u[i, 0] == pytest.approx(-4 * v[i, 0] - g - 5 / 4 * C[i, i, 0])


def test_locality(rng):
    """Agent i's control depends only on its own state and its neighbours' broadcasts."""
    N = 8
    G = graphs.ring(N)
    g = CoverageGame(targets=rng.normal(size=(N, 2)), beta=0.3, gamma=1.0, kappa=0.5)
    X = rng.normal(size=(N, N, 2))
    Xhat = X + rng.normal(scale=0.1, size=X.shape)
    v = rng.normal(size=(N, 2))
    i = 0
    base_u, base_C = compiled_rule(g, G, X, Xhat, v)
    for m in range(N):
        Y = Xhat.copy()
        Y[m] += 5.0
        u, C = compiled_rule(g, G, X, Y, v)
        neighbour_or_self = m == i or G.A[i, m] > 0
        changed = not (np.allclose(u[i], base_u[i]) and np.allclose(C[i], base_C[i]))
        assert changed == neighbour_or_self, m
    # Other agents' true states and estimates do not enter agent i's update either.
    X2 = X.copy()
    X2[3] += 1.0
    v2 = v.copy()
    v2[3] += 1.0
    assert np.allclose(compiled_rule(g, G, X2, Xhat, v2)[0][i], base_u[i])


@pytest.mark.parametrize("name,value", [("k", 0), ("k", -1), ("alpha", 0), ("alpha", float("nan"))])
def test_bad_gains(paper_game, ring5, name, value):
    kw = {"k": 4.0, "alpha": 5.0, name: value}
    with pytest.raises(ParameterError, match=f"{name}: expected a finite number > 0"):
        StrategyRule(paper_game, ring5, **kw)


def test_graph_size_mismatch(paper_game):
    with pytest.raises(ParameterError, match="graph: expected 5 agents"):
        StrategyRule(paper_game, graphs.ring(6), 4, 5)
