"""NE solver against hand-derived equilibria and the residual certificate."""
import numpy as np
import pytest

from robots_nash.errors import RobotsNashError
from robots_nash.model.games import CournotGame, CoverageGame
from robots_nash.model.nash import solve_nash


def test_decoupled_cournot_closed_form():
    # a = 0 decouples the agents: 2 gamma x - p + beta sign(x - c) = 0.
    # Agent 0: c far above, x* = (p + beta) / (2 gamma) = 12.
    # Agent 1: |2 gamma c - p| = 1 <= beta = 2, so x* = c = 11 exactly (on the kink).
    g = CournotGame(delta=[0, 0], beta=[2, 2], gamma=[0.5, 0.5], c=[20, 11], p=10, a=0.0, x0=[0, 0])
    r = solve_nash(g)
    np.testing.assert_allclose(r.x.ravel(), [12.0, 11.0], atol=1e-10)
    assert r.x[1, 0] == 11.0  # exactly on the kink, not approached
    assert list(r.on_kink) == [False, True]
    assert r.max_residual <= 1e-9


def test_coupled_coverage_on_kink():
    # 1-D, N = 2: grad_i = (x_i - q_i) + (kappa/4)(x_i - x_j), kappa = 4, q = (0, 4).
    # beta = (0, 3): agent 1 parks on q_2 = 4 since |grad_2| = |4 - x_1| = 2 <= 3; x_1 = 2.
    g = CoverageGame(targets=[[0.0], [4.0]], beta=[0.0, 3.0], gamma=1.0, kappa=4.0)
    r = solve_nash(g)
    np.testing.assert_allclose(r.x.ravel(), [2.0, 4.0], atol=1e-10)
    assert r.on_kink[1]
    # beta_2 = 1 < 2: pulled off, x = (5/3, 10/3) by hand.
    g2 = CoverageGame(targets=[[0.0], [4.0]], beta=[0.0, 1.0], gamma=1.0, kappa=4.0)
    r2 = solve_nash(g2)
    np.testing.assert_allclose(r2.x.ravel(), [5 / 3, 10 / 3], atol=1e-10)
    assert not r2.on_kink.any()


def test_cournot_paper_certificate(paper_game):
    r = solve_nash(paper_game)
    assert r.max_residual <= 1e-9
    # Independent check of the certificate: the one-sided derivatives of J_i in x_i
    # straddle zero (Lemma 1) at the solver's point.
    x = r.x
    h = 1e-6
    for i in range(5):
        e = np.zeros_like(x)
        e[i] = h
        Jp = paper_game.cost(x + e)[i]
        J0 = paper_game.cost(x)[i]
        Jm = paper_game.cost(x - e)[i]
        assert Jp >= J0 - 1e-9 and Jm >= J0 - 1e-9


def test_planar_coverage_residual_and_nash_inequality(rng):
    q = rng.uniform(-2, 2, size=(6, 2))
    g = CoverageGame(targets=q, beta=rng.uniform(0.1, 1.5, 6), gamma=0.5, kappa=2.0)
    r = solve_nash(g)
    assert r.max_residual <= 1e-9
    # Definition 1: no unilateral deviation lowers J_i.
    J0 = g.cost(r.x)
    for i in range(6):
        for _ in range(20):
            y = r.x.copy()
            y[i] += rng.normal(scale=0.1, size=2)
            assert g.cost(y)[i] >= J0[i] - 1e-12


def test_solver_reports_non_convergence():
    g = CournotGame(delta=[0], beta=[0], gamma=[0], c=[0], p=1.0, a=0.0, x0=[0])  # J = -p x: no NE
    with pytest.raises(RobotsNashError, match="strongly monotone"):
        solve_nash(g, max_iter=500)


def test_quadratic_game_linear_solve(rng):
    from robots_nash.model.games import QuadraticGame
    N, n = 4, 2
    B = rng.normal(size=(N * n, N * n))
    M = B @ B.T + 2 * np.eye(N * n)
    M = M + 0.3 * (B - B.T)  # non-symmetric off-diagonal coupling, still strongly monotone
    for i in range(N):  # diagonal blocks symmetric
        s = np.s_[i * n:(i + 1) * n]
        M[s, s] = 0.5 * (M[s, s] + M[s, s].T)
    q = rng.normal(size=(N, n))
    g = QuadraticGame(M, q)
    r = solve_nash(g)
    np.testing.assert_allclose(r.x.ravel(), np.linalg.solve(M, -q.ravel()), atol=1e-9)
    # the smooth gradient at each agent's own estimate vector is agent i's row of M x + q
    X = rng.normal(size=(N, N, n))
    G = g.smooth_gradient(X)
    for i in range(N):
        np.testing.assert_allclose(G[i], (M @ X[i].ravel() + q.ravel())[i * n:(i + 1) * n])


@pytest.mark.parametrize("make,match", [
    (lambda: CournotGame(delta=0, beta=1, gamma=1, c=[1, 2, 3], p=1, a=0, x0=[1, 2]), "x0: expected 3 numbers"),
    (lambda: CournotGame(delta=0, beta=1, gamma=1, c=[1, 2], p=1, a=0, x0=[1, float("nan")]), "x0: expected finite"),
    (lambda: CournotGame(delta=0, beta=-1, gamma=1, c=[1, 2], p=1, a=0), "beta: expected >= 0"),
    (lambda: CoverageGame(targets=[[0, 0]], beta=1, gamma=1, kappa=-1), "kappa"),
    (lambda: CoverageGame(targets="ab", beta=1, gamma=1, kappa=1), "targets"),
])
def test_bad_game_parameters(make, match):
    from robots_nash.errors import ParameterError
    with pytest.raises(ParameterError, match=match):
        make()


def test_quadratic_game_cost_matches_its_definition(rng):
    from robots_nash.model.games import QuadraticGame
    N, n = 3, 2
    M = rng.normal(size=(N * n, N * n))
    for i in range(N):
        s = np.s_[i * n:(i + 1) * n]
        M[s, s] = 0.5 * (M[s, s] + M[s, s].T)
    q, x = rng.normal(size=(N, n)), rng.normal(size=(N, n))
    g = QuadraticGame(M, q)
    R = M.reshape(N, n, N, n)
    by_hand = [0.5 * x[i] @ R[i, :, i] @ x[i] + sum(x[i] @ R[i, :, j] @ x[j] for j in range(N) if j != i)
               + q[i] @ x[i] for i in range(N)]
    np.testing.assert_allclose(g.cost(x), by_hand, atol=1e-12)
