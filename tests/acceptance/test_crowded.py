"""The crowded scenarios of issue 14, run as shipped (``load_setup`` on the scenario files): the swap
ends at a generalized Nash equilibrium (GNE) at rest, never closer than D, with no MuJoCo contact; its
unfiltered twin collides; the row crowd is the documented limitation (at rest at D, locally KKT, but
not a GNE). The GNE is checked here independently of the filter: each robot's cost is written out
from the game's formula and minimised over the plane minus the others' discs by multi-start SLSQP."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from robots_nash.app.config import ScenarioError, load_setup
from robots_nash.app.outputs import run_summary
from robots_nash.model.safety import min_pair_distance

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
#: A recorded pair may be closer than D by this fraction of D (the loop is sampled, the barrier continuous).
DIST_TOL = 1e-4
#: Settled: every robot slower than this (m/s) over the last second.
SPEED_TOL = 1e-4
#: A GNE: no robot lowers its own cost by more than this by a unilateral move that keeps the distances.
GAIN_TOL = 1e-4


def unilateral_gains(x, game, D, starts=40, seed=0):
    """Per robot, the most it can lower ``J_i = beta ||x_i - q_i|| + gamma/2 ||x_i - q_i||^2 +
    kappa/2 ||x_i - xbar||^2`` (xbar the mean of all, x_i included) over ``{p : ||p - x_j|| >= D, j != i}``
    with the others fixed, and how far it moves for it: SLSQP from the current point and from
    ``starts - 1`` random points round it (spread 0.5 m). The walls are far from the cluster (> 1 m)
    and are left out."""
    N = len(x)
    q, beta, gamma, kappa = game.targets, game.beta, game.gamma, game.kappa

    def J(i, p):
        X = x.copy()
        X[i] = p
        r = np.linalg.norm(p - q[i])
        return beta[i] * r + gamma[i] / 2 * r * r + kappa / 2 * np.sum((p - X.mean(0)) ** 2)

    out = []
    for i in range(N):
        others = [j for j in range(N) if j != i]
        cons = [{"type": "ineq", "fun": (lambda p, j=j: np.sum((p - x[j]) ** 2) - D * D)} for j in others]
        here = J(i, x[i])
        best, move = here, 0.0
        rng = np.random.default_rng(seed + i)
        for s in range(starts):
            p0 = x[i] + (rng.normal(0, 0.5, 2) if s else 0.0)
            res = minimize(lambda p, i=i: J(i, p), p0, constraints=cons, method="SLSQP")
            if res.success and min(np.linalg.norm(res.x - x[j]) for j in others) >= D * (1 - 1e-9) \
                    and res.fun < best:
                best, move = res.fun, float(np.linalg.norm(res.x - x[i]))
        out.append((here - best, move))
    return np.array(out)


def run(name, overrides=()):
    setup = load_setup(SCENARIOS / f"{name}.toml", ["output.video=false", *overrides])
    sim = setup.simulation()
    sim.run()
    return setup, sim, sim.record()


@pytest.mark.slow
def test_crowded_swap_ends_at_a_gne_at_rest_never_closer_than_d_without_contacts():
    setup, sim, rec = run("coverage_crowded")
    D = setup.scenario.safety.min_distance_m
    assert setup.scenario.plant.scale == 1.0 and rec.n_agents == 5
    # the scenario is crowded: every two targets are closer than D, and so is the NE
    for pts in (setup.game.targets, rec.nash_equilibrium):
        gaps = np.linalg.norm(pts[:, None] - pts[None], axis=-1)[np.triu_indices(5, 1)]
        assert gaps.max() < D
    _, per = min_pair_distance(rec.positions)  # from the recorded MuJoCo positions
    assert per.min() >= D * (1 - DIST_TOL)
    assert rec.meta["contacts"]["contacts"] == 0 and sim.safety_stats["infeasible_steps"] == 0
    last = rec.times_s >= rec.times_s[-1] - 1.0
    assert np.linalg.norm(rec.velocities[last], axis=-1).max() < SPEED_TOL
    x = rec.final_positions
    gains = unilateral_gains(x, setup.game, D)
    assert gains[:, 0].max() < GAIN_TOL, gains
    # ... and it is as close as the constraint allows: every robot touches a neighbour's disc
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(5) * 9
    assert np.all(d.min(axis=1) <= D * (1 + 1e-3))
    s = json.loads(json.dumps(run_summary(setup, rec, theory={}, wall_time_s=0.0)))["safety"]
    assert s["kkt_residual_max"] < 1e-3 and s["final_speed_max"] < SPEED_TOL and s["contacts"]["contacts"] == 0
    assert s["records_closer_than_min_distance"] == 0 and s["infeasible_steps"] == 0


def test_crowded_swap_without_the_filter_collides():
    setup, _, rec = run("coverage_crowded_unfiltered")
    assert setup.scenario.safety is not None and not setup.scenario.safety.enabled
    assert rec.meta["contacts"]["contacts"] > 0
    assert min_pair_distance(rec.positions)[0] < 2 * setup.scenario.plant.robot_radius_m


@pytest.mark.slow
def test_row_crowd_is_locally_kkt_but_not_a_gne():
    # the documented limitation: with split "own" the 6-in-a-row crowd settles at D with no infeasible
    # QP (own's certificate), every robot at a KKT point of its own problem (the summary's local check is
    # ~0), yet some robot could lower its cost a lot by going round the others (measured 0.29 by a 0.7 m
    # move). ("half": see tests/model/test_safety.py, infeasible cages and a dip below D.)
    setup, sim, rec = run("coverage_crowded_row", ["safety.split='own'", "simulation.duration_s=60"])
    D = setup.scenario.safety.min_distance_m
    assert min_pair_distance(rec.positions)[0] >= D * (1 - DIST_TOL) and sim.safety_stats["infeasible_steps"] == 0
    assert np.linalg.norm(rec.velocities[-1], axis=-1).max() < 1e-3
    s = run_summary(setup, rec, theory={}, wall_time_s=0.0)["safety"]
    assert s["kkt_residual_max"] < 1e-2
    gains = unilateral_gains(rec.final_positions, setup.game, D)
    assert gains[:, 0].max() > 0.05 and gains[gains[:, 0].argmax(), 1] > D  # not a local step


def test_kkt_residual_is_large_off_equilibrium():
    # 6 s into the swap the robots are still on their way: far from any KKT point
    setup, _, rec = run("coverage_crowded", ["simulation.duration_s=6"])
    s = run_summary(setup, rec, theory={}, wall_time_s=0.0)["safety"]
    assert s["kkt_residual_max"] > 0.1 and s["final_speed_max"] > 0.01


def test_kkt_residual_of_a_worked_example():
    # gamma = 1, beta = kappa = 0: grad J_i = x_i - q_i. Robot 0 touches robot 1's disc (normal (-1, 0));
    # its descent direction -g_0 = (0.5, 0.2) pushes into robot 1: the constraint explains the 0.5, not
    # the 0.2. Robot 1's -g_1 = (0.3, 0) points away from robot 0: unexplained (multipliers are >= 0).
    # Robot 2 is alone at the top wall (y <= 1) and pulled straight into it: explained by the wall.
    from robots_nash import CoverageGame
    from robots_nash.model.safety import kkt_residual
    D = 0.35
    x = np.array([[0.0, 0.0], [D, 0.0], [2.0, 1.0]])
    q = np.array([[0.5, 0.2], [D + 0.3, 0.0], [2.0, 1.4]])
    game = CoverageGame(q, beta=0.0, gamma=1.0, kappa=0.0)
    r = kkt_residual(game, x, D, walls=(np.array([-3.0, -3.0]), np.array([3.0, 1.0])))
    np.testing.assert_allclose(r, [0.2, 0.3, 0.0], atol=1e-12)
    # at the kink (every robot on its target) the subdifferential is the ball of radius beta round the
    # smooth gradient: with the cohesion pulling robot 2 by |kappa (1 - 1/N)(x_2 - xbar)|, beta larger
    # than that explains it, a smaller beta leaves the difference
    far = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 3.0]])
    pull = np.linalg.norm(0.5 * (1 - 1 / 3) * (far[2] - far.mean(0)))
    for beta, want in ((pull + 0.1, 0.0), (pull - 0.1, 0.1)):
        game = CoverageGame(far, beta=beta, gamma=1.0, kappa=0.5)
        np.testing.assert_allclose(kkt_residual(game, far, D)[2], want, atol=1e-12)


def test_blend_speed_field():
    """``safety.blend_speed_m_s``: metres/s become strategy units/s; a bad value names the field."""
    setup = load_setup(SCENARIOS / "coverage_crowded.toml",
                       ["safety.blend_speed_m_s=0.2", "plant.scale=2.0"])
    assert setup.safety_filter(setup.make_plant()).blend_speed == pytest.approx(0.1)
    with pytest.raises(ScenarioError, match=r"safety\.blend_speed_m_s: expected .*> 0"):
        load_setup(SCENARIOS / "coverage_crowded.toml", ["safety.blend_speed_m_s=0"])
