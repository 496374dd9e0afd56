"""Theorem conditions, tau, and the constants w, theta."""
import math

import numpy as np
import pytest

from robots_nash import graphs, theory
from robots_nash.communication import Periodic
from robots_nash.games import CoverageGame
from robots_nash.simulate import simulate
from robots_nash.nash import solve_nash


def test_constants_near_origin_match_paper(paper_game):
    # Near x = 0 the Cournot pseudo-gradient's Jacobian is diag(2 gamma): w = 0.6, theta = 1.0,
    # which is what the paper reports (0.601, 1.001).
    c = theory.estimate_constants(paper_game, region=(np.zeros((5, 1)), np.full((5, 1), 1e-3)))
    assert c.w == pytest.approx(0.6, abs=2e-3)
    assert c.theta == pytest.approx(1.0, abs=2e-3)


def test_constants_cournot_exact_jacobian(paper_game, paper_ne):
    # Analytic Jacobian: J_ij = 2 a x_j + delta_ij (2 gamma_i + 4 a x_i).
    x = paper_ne.ravel()
    a, gam = paper_game.a, paper_game.gamma
    J = 2 * a * np.tile(x, (5, 1)) + np.diag(2 * gam + 4 * a * x)
    np.testing.assert_allclose(theory.pseudo_gradient_jacobian(paper_game, paper_ne), J, atol=1e-7)


def test_paper_parameters_checked_honestly(ring5):
    # With the paper's own constants, k = 4 fails Theorem 1's second condition:
    # theta + sqrt(theta^2 + alpha ||RL||) = 1.001 + sqrt(1.002 + 5 sqrt 6) = 4.641 > 4.
    t1 = theory.theorem1(4, 5, 1.001, 0.601, ring5)
    by = {c.label: c for c in t1.conditions}
    assert by["1b"].rhs == pytest.approx(1.001 + math.sqrt(1.001**2 + 5 * math.sqrt(6)))
    assert not by["1b"].holds and by["1a"].holds and by["1c"].holds
    assert by["1d"].lhs == pytest.approx(5 * (ring5.lambda2 - math.sqrt(6) / 4))
    assert not t1.holds
    t2 = theory.theorem2(4, 5, 1.001, 0.601, ring5, period_s=0.1)
    assert not t2.holds and t2.extras["tau"]["tau_s"] is None  # xi^2 < 0: no tau exists
    b1, b2 = theory.event_betas(4, 5, ring5)
    assert b1 == pytest.approx(5 * math.sqrt(6) / 4) and b2 == pytest.approx(4 * 4 * ring5.lambda_max / 2)


def test_tau_formula_by_hand():
    G = graphs.complete(3)  # lambda2 = 3, ||L|| = 3, ||RL|| = sqrt(6)
    k, alpha, th = 6.0, 20.0, 0.2
    RL, Ln, S = math.sqrt(6), 3.0, G.norm_STSL
    xi2 = ((alpha * 3 - th) * k - alpha * RL - k**3 * th / 4 - alpha * Ln / 2) / (alpha * RL + alpha * Ln * k * k / 2)
    a, b = (th + 1) / alpha, alpha * S
    tau = math.log(1 + a * math.sqrt(xi2) / (a + b + b * math.sqrt(xi2))) / a
    got = theory.tau_bound(k, alpha, th, G)
    assert got["xi_squared"] == pytest.approx(xi2) and got["tau_s"] == pytest.approx(tau)
    # tau is the time the comparison solution phi(t) = (a+b)(e^{at}-1)/(a+b(1-e^{at})) reaches xi
    phi = (a + b) * (math.exp(a * tau) - 1) / (a + b * (1 - math.exp(a * tau)))
    assert phi == pytest.approx(math.sqrt(xi2), rel=1e-9)


@pytest.mark.parametrize("th", ["1", "2", "4"])
def test_proposed_gains_satisfy_their_theorem(th):
    G = graphs.complete(4)
    theta, w = 0.5, 0.4
    p = theory.propose_gains(th, theta, w, G)
    assert p["k"] is not None
    check = {"1": theory.theorem1, "2": theory.theorem2, "4": theory.theorem4}[th]
    assert check(p["k"], p["alpha"], theta, w, G).holds


def test_proposal_infeasible_is_explained(paper_game, ring5):
    p = theory.propose_gains("2", 1.3946, 0.7151, ring5)
    assert p["k"] is None and "lambda2" in p["reason"]


def test_theorem2_period_converges_in_simulation():
    # A game/graph where Theorem 2 holds with a tau; a period below tau must converge.
    G = graphs.complete(3)
    g = CoverageGame(targets=[[0.0], [1.0], [2.0]], beta=0.0, gamma=1.0, kappa=0.5)
    c = theory.estimate_constants(g)
    p = theory.propose_gains("2", c.theta, c.w, G)
    t2 = theory.theorem2(p["k"], p["alpha"], c.theta, c.w, G)
    tau = t2.extras["tau"]["tau_s"]
    assert t2.holds and tau is not None and tau > 0
    dt = tau / 4
    ne = solve_nash(g).x
    rec = simulate(g, G, k=p["k"], alpha=p["alpha"], scheme=Periodic(2 * dt), duration_s=60.0,
                   dt_s=dt, nash_equilibrium=ne, x0=np.array([[3.0], [-2.0], [0.5]]))
    assert rec.errors[-1] < 1e-3 * rec.errors[0]
