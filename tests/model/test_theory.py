"""Theorem conditions, tau, the constants w, theta, and the linearised periodic loop."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.errors import DivergenceError, ParameterError
from robots_nash.model import theory
from robots_nash.model.communication import Periodic
from robots_nash.model.games import CournotGame, CoverageGame
from robots_nash.model.nash import solve_nash
from robots_nash.sim.simulation import simulate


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


# ---- the linearised one-period map of the periodic loop (issue 10) ---------------------------
def _broadcast_states(game, graph, k, alpha, period, dt, n_periods, eps, seed=0):
    """Simulated deviations z_p = (x - x*, v, x^i_j - x*_j (j != i)) just after broadcast p.

    Starts near the NE with every mode excited (x(0) and the estimates perturbed by
    eps N(0, 1)): estimates0 = "true" has no component along the limiting estimate mode.
    """
    ne = solve_nash(game).x
    N, n = ne.shape
    rng = np.random.default_rng(seed)
    x0 = ne + eps * rng.standard_normal(ne.shape)
    X0 = np.broadcast_to(x0, (N, N, n)) + eps * rng.standard_normal((N, N, n))
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=Periodic(period), duration_s=n_periods * period,
                   dt_s=dt, x0=x0, estimates0=X0, nash_equilibrium=ne, record_every=int(round(period / dt)),
                   estimate_frames=n_periods)
    assert np.allclose(rec.estimate_times_s, rec.times_s)
    off = ~np.eye(N, dtype=bool)
    return np.concatenate([(rec.positions - ne).reshape(n_periods + 1, -1),
                           rec.velocities.reshape(n_periods + 1, -1),
                           (rec.estimates - ne)[:, off].reshape(n_periods + 1, -1)], axis=1), ne


@pytest.mark.parametrize("case", ["cournot-0.1", "cournot-0.12", "coverage-held-0.1"])
def test_one_period_map_predicts_the_loop(case):
    # z_{p+1} = M z_p for the simulated loop itself (IdealPlant, implicit pull), up to the
    # game's nonlinearity: a wrong block of M (order of the updates, a missing dt^2/2, the
    # broadcast of own entries, the held-at-kink branch) shows up at O(1).
    if case.startswith("cournot"):
        game, graph, k, alpha, eps = CournotGame.paper(), graphs.ring(5), 4, 5, 1e-3
    else:  # three robots held at their targets: the interior branch of the pull
        game, graph, k, alpha, eps = CoverageGame.demo(), graphs.ring(8), 3, 3, 1e-6
    period = float(case.rsplit("-", 1)[1])
    Z, ne = _broadcast_states(game, graph, k, alpha, period, 0.01, 20, eps)
    lin = theory.linearise_sampled_loop(game, graph, k, alpha, 0.01, ne)
    assert lin.held_at_kink.sum() == (3 if case.startswith("coverage") else 0)
    M = lin.period_map(period)
    err = np.linalg.norm(Z[1:] - Z[:-1] @ M.T, axis=1) / np.linalg.norm(Z[:-1], axis=1)
    assert err.max() < 1e-5


@pytest.mark.parametrize("period", [0.01, 0.1, 0.105, 0.37])
def test_period_map_is_the_product_of_step_jacobians(period):
    # Pi A^P Q (A one loop step, Q the broadcast, Pi drops xh), the shortened last step for
    # Delta between multiples of dt: what the composed (x, v)-block formula must reproduce.
    lin = theory.linearise_sampled_loop(CoverageGame.demo(), graphs.ring(8), 3, 3, 0.01)
    mx, my, mh = lin.sizes
    mr = 2 * mx + my
    P = int(period / 0.01 + 1e-9)
    A = np.linalg.matrix_power(lin.step(), P)
    if not math.isclose(period, P * 0.01):
        A = lin.step(period - P * 0.01) @ A
    Q = np.zeros((mr + mh, mr))
    Q[:mr] = np.eye(mr)
    Q[mr:, :mx], Q[mr:, 2 * mx:] = lin.broadcast[:, :mx], lin.broadcast[:, mx:]
    np.testing.assert_allclose(lin.period_map(period), (A @ Q)[:mr], atol=1e-12)


def _simulated_factor(period, dt, n_periods):
    """Per-period growth factor of the deviation, fitted over the late half of the run."""
    Z, _ = _broadcast_states(CournotGame.paper(), graphs.ring(5), 4, 5, period, dt, n_periods, 1e-3)
    d = np.linalg.norm(Z, axis=1)
    late = np.arange(n_periods // 2, n_periods + 1)
    return float(np.exp(np.polyfit(late, np.log(d[late]), 1)[0]))


@pytest.mark.parametrize("period, dt, n_periods", [(0.1, 0.01, 600), (0.11, 0.01, 300),
                                                   (0.12, 0.01, 40), (0.111, 0.001, 300)])
def test_spectral_radius_matches_simulated_growth(paper_game, ring5, period, dt, n_periods):
    # Independent check of rho(Delta): the measured per-period contraction (below the limit)
    # or growth (above it) of the deviation from the NE in the actual loop.
    rho = theory.periodic_spectral_radius(paper_game, ring5, 4, 5, dt, period)
    assert (rho < 1) == (period < 0.1105)
    assert _simulated_factor(period, dt, n_periods) == pytest.approx(rho, rel=1e-3)


def test_limit_at_dt_0_01_matches_simulation(paper_game, ring5, paper_ne):
    lim = theory.periodic_stability_limit(paper_game, ring5, 4, 5, 0.01)
    assert lim.largest_stable_s == pytest.approx(0.11) and lim.first_unstable_s == pytest.approx(0.12)
    assert lim.rho_largest_stable == pytest.approx(0.98992, abs=1e-5)
    assert lim.rho_first_unstable == pytest.approx(1.17082, abs=1e-5)
    # bisection by simulation on multiples of dt reduces to these two neighbours
    assert _simulated_factor(0.11, 0.01, 300) < 1 < _simulated_factor(0.12, 0.01, 40)
    # and the paper's start (x^i_j(0) = 0) diverges at 0.12 s too (from round-off: it has no
    # component along the unstable estimate mode)
    with pytest.raises(DivergenceError):
        simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.12), duration_s=60.0, dt_s=0.01,
                 nash_equilibrium=paper_ne, record_every=100, estimate_frames=10)
    # dt = 0.001: 0.110 s is stable, 0.111 s is not (the README used to say 0.111 converges)
    fine = theory.periodic_stability_limit(paper_game, ring5, 4, 5, 0.001)
    assert fine.largest_stable_s == pytest.approx(0.110) and fine.first_unstable_s == pytest.approx(0.111)


def test_limit_vs_consensus_bound(paper_game, ring5):
    # ring(5): the crossing is exactly 2 / (alpha lambda_max(L)) whatever dt, and above it the
    # decoupled estimate mode gives rho = alpha Delta lambda_max - 1 exactly.
    lam = ring5.lambda_max
    assert theory.consensus_period_limit(5, ring5) == pytest.approx(2 / (5 * lam), rel=1e-12)
    for dt in (0.01, 0.001):
        lim = theory.periodic_stability_limit(paper_game, ring5, 4, 5, dt)
        assert lim.crossing_s == pytest.approx(2 / (5 * lam), rel=1e-9, abs=1e-12)
        assert lim.grounded_limit_s == pytest.approx(lim.consensus_limit_s, rel=1e-9)
    lin = theory.linearise_sampled_loop(paper_game, ring5, 4, 5, 0.01)
    assert lin.spectral_radius(0.12) == pytest.approx(5 * 0.12 * lam - 1, rel=1e-9)
    # path / star: no lambda_max-eigenvector vanishes at an agent; the crossing then lies above
    # 2 / (alpha lambda_max(L)) and just below the grounded bound min_j 2 / (alpha lambda_max(L_-j))
    for G in (graphs.path(5), graphs.star(5)):
        lim = theory.periodic_stability_limit(paper_game, G, 4, 5, 0.001)
        assert lim.consensus_limit_s * 1.02 < lim.crossing_s < lim.grounded_limit_s
        assert lim.crossing_s > 0.9995 * lim.grounded_limit_s
        # the report's bisection on multiples of dt finds what the full scan finds
        fast = theory.periodic_stability_limit(paper_game, G, 4, 5, 0.001, method="bisect")
        assert fast.first_unstable_s == lim.first_unstable_s
        assert fast.crossing_s == pytest.approx(lim.crossing_s, rel=1e-9)


@pytest.mark.parametrize(("f", "a", "b", "root"), [
    (lambda x: x**3 - 2.0, 1.0, 2.0, 2.0 ** (1 / 3)),
    (lambda x: math.exp(8 * x) - math.e, 0.0, 1.0, 0.125),  # convex: plain regula falsi moves one end only
    (lambda x: math.log(x / 0.3), 0.1, 0.9, 0.3),  # concave, as log rho
])
def test_the_crossing_root_finder_reaches_its_tolerance(f, a, b, root):
    from robots_nash.model.theory.periodic import _illinois

    calls = []
    x = _illinois(lambda t: calls.append(t) or f(t), a, b, 1e-12)
    assert abs(x - root) <= 1e-12 and len(calls) <= 30


@pytest.mark.slow
def test_the_theory_report_does_not_import_scipy_optimize():
    """The report's root (Delta* of the periodic loop) costs no ``scipy.optimize`` import, ~0.6 s of every
    run's start."""
    code = ("import sys\nfrom robots_nash import graphs\nfrom robots_nash.model import theory\n"
            "from robots_nash.model.games import CournotGame\n"
            "rep = theory.theory_report(CournotGame.paper(), graphs.ring(5), 4, 5, period_s=0.1, dt_s=0.01)\n"
            "print(rep.to_dict()['periodic_linearised']['limit']['crossing_s'], 'scipy.optimize' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert float(out[0]) == pytest.approx(0.110557280900008, abs=1e-12) and out[1] == "False"


def test_pull_linearisation_at_the_ne(paper_game, paper_ne):
    # Cournot NE: every agent is below its kink (agent 3 closest, by 0.30), so ||z_i|| > beta_i
    # and the implicit pull is locally the constant beta_i sign(x_i - c_i): zero derivative.
    assert np.all(paper_game.centers - paper_ne > 0.3)
    Dx, Dv, Dw, held = theory.pull_derivative(paper_game, paper_ne, 0.01)
    assert not held.any() and not Dx.any() and not Dv.any() and not Dw.any()
    # coverage demo: robots 1, 3, 6 sit on their targets with ||grad_i f_i|| < beta_i: held
    cov = CoverageGame.demo()
    ne = solve_nash(cov).x
    assert np.flatnonzero(theory.pull_derivative(cov, ne, 0.01)[3]).tolist() == [1, 3, 6]
    with pytest.raises(ParameterError):
        theory.pull_derivative(cov, ne, 0.01, kink="explicit")
    rep = theory.theory_report(cov, graphs.ring(8), 3, 3, period_s=0.1, nash_equilibrium=ne, dt_s=0.01,
                               kink="explicit")
    assert "skipped" in rep.to_dict()["periodic_linearised"] and "not computed" in rep.to_text()


def test_theory_report_carries_the_periodic_limit(paper_game, ring5, paper_ne):
    c = theory.estimate_constants(paper_game, nash_equilibrium=paper_ne)
    rep = theory.theory_report(paper_game, ring5, 4, 5, period_s=0.1, nash_equilibrium=paper_ne,
                               constants=c, dt_s=0.01)
    d = json.loads(json.dumps(rep.to_dict()))
    p = d["periodic_linearised"]
    assert p["spectral_radius"] == pytest.approx(0.98567, abs=1e-5) and p["held_at_kink"] == []
    assert p["limit"]["crossing_s"] == pytest.approx(0.110557, abs=1e-6)
    assert p["limit"]["largest_stable_s"] == pytest.approx(0.11)
    text = rep.to_text()
    assert "rho(Delta = 0.1 s) = 0.98567 (stable)" in text
    assert "limit Delta* (rho = 1) = 0.110557 s" in text and "2/(alpha lambda_max(L)) = 0.110557 s" in text
    # without dt (or without a period) nothing is added
    for kw in ({"period_s": 0.1}, {"dt_s": 0.01}):
        rep = theory.theory_report(paper_game, ring5, 4, 5, nash_equilibrium=paper_ne, constants=c, **kw)
        assert "periodic_linearised" not in rep.to_dict() and "one-period map" not in rep.to_text()


#: robots_nash.model.theory.__all__ when it was one module (a2da818); scripts and app import these.
THEORY_NAMES = [
    "AUGMENTED_MAX_SIZE", "Condition", "Constants", "LINEARISATION_MAX_STATES", "LoopLinearisation", "PeriodicLimit",
    "STRUCTURED_MIN_COORDS", "TheoremCheck", "TheoryReport", "aggregative_constants_at", "aggregative_jacobian",
    "augmented_jacobian_norm", "consensus_period_limit", "default_max_period", "default_region",
    "estimate_constants", "estimate_gradient_jacobian", "event_betas", "grounded_consensus_period_limit",
    "linearise_sampled_loop", "pseudo_gradient_lipschitz", "periodic_linearisation_summary",
    "periodic_spectral_radius", "periodic_stability_limit", "periodic_text", "propose_gains",
    "pseudo_gradient_jacobian", "pull_derivative", "tau_bound", "theorem1", "theorem2", "theorem4", "theory_report"]


def test_the_theory_package_keeps_every_name_of_the_module():
    import importlib

    from robots_nash.model import nash, operator
    assert sorted(theory.__all__) == sorted(THEORY_NAMES)
    homes = {}
    for name in THEORY_NAMES:
        obj = getattr(theory, name)
        if callable(obj):  # a function or class: defined once, in the submodule that owns its job
            module = importlib.import_module(obj.__module__)
            assert getattr(module, name) is obj and name in module.__all__
            homes[name] = obj.__module__
    assert homes["estimate_constants"] == homes["pull_derivative"] == "robots_nash.model.operator"
    assert homes["theorem2"] == homes["tau_bound"] == "robots_nash.model.theory.conditions"
    assert homes["periodic_stability_limit"] == "robots_nash.model.theory.periodic"
    assert homes["theory_report"] == "robots_nash.model.theory.report"
    # the NE solver's step comes from the operator, which is the theory's too
    assert nash.pseudo_gradient_lipschitz is operator.pseudo_gradient_lipschitz is theory.pseudo_gradient_lipschitz
