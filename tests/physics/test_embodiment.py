"""The paper's rule driving MuJoCo robots: physics checked against the ideal plant and the NE."""
import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.model.communication import Continuous, DynamicEvent, Periodic
from robots_nash.model.games import CournotGame, CoverageGame
from robots_nash.model.nash import solve_nash
from robots_nash.physics.mujoco_plant import MuJoCoPlant
from robots_nash.sim.simulation import simulate

DT = 0.01
COURNOT_SCALE = 0.1  # metres per Cournot strategy unit (x* ~ 14..31 -> 1.4..3.1 m)
SCHEMES = [Continuous(), Periodic(0.1), DynamicEvent(b=0.01, rho=3, eta0=1.0)]


class CheckedPlant(MuJoCoPlant):
    """Asserts after every step that MuJoCo's qacc equals the u the rule computed."""

    max_dev = 0.0

    def apply(self, u):
        self._u = np.array(u)
        super().apply(u)

    def step(self, dt):
        super().step(dt)
        self.max_dev = max(self.max_dev, float(np.max(np.abs(self.qacc() - self._u))))


def cournot():
    g = CournotGame.paper()
    return g, graphs.ring(5), solve_nash(g).x


def coverage():
    g = CoverageGame.demo()
    return g, graphs.ring(8), solve_nash(g)


def mj_plant(game, ne, cls=MuJoCoPlant, **kw):
    if game.dim == 1:
        return cls.build(5, 1, scale=COURNOT_SCALE, ne_positions=ne, timestep_s=DT, **kw)
    return cls.build(game.n_agents, 2, ne_positions=ne, targets=game.targets, timestep_s=DT, **kw)


def test_actuators_receive_u_exactly():
    g, G, ne = cournot()
    plant = mj_plant(g, ne, CheckedPlant)
    simulate(g, G, k=4, alpha=5, scheme=SCHEMES[2], duration_s=10, dt_s=DT, plant=plant, nash_equilibrium=ne)
    assert plant.max_dev < 1e-9
    gc, Gc, nec = coverage()
    plant = mj_plant(gc, nec.x, CheckedPlant)
    simulate(gc, Gc, k=3, alpha=3, scheme=SCHEMES[1], duration_s=10, dt_s=DT, plant=plant)
    assert plant.max_dev < 1e-9


@pytest.mark.parametrize("which", ["cournot", "coverage"])
def test_mujoco_agrees_with_ideal_plant(which):
    """RK4 with the control held over the step reproduces the exact ZOH double integrator, so
    the only differences are rounding (~1e-15 relative per step): 1e-9 over 1500-2000 steps
    is a bound that still fails for Euler (semi-implicit, O(dt) off)."""
    if which == "cournot":
        g, G, ne = cournot()
        k, a = 4, 5
    else:
        g, G, r = coverage()
        ne, k, a = r.x, 3, 3
    for scheme in SCHEMES:
        ideal = simulate(g, G, k=k, alpha=a, scheme=scheme, duration_s=15, dt_s=DT, nash_equilibrium=ne)
        mj = simulate(g, G, k=k, alpha=a, scheme=scheme, duration_s=15, dt_s=DT, nash_equilibrium=ne,
                      plant=mj_plant(g, ne))
        assert np.max(np.abs(mj.positions - ideal.positions)) < 1e-9
        np.testing.assert_array_equal(mj.events.counts(), ideal.events.counts())
    euler = simulate(g, G, k=k, alpha=a, scheme=SCHEMES[0], duration_s=15, dt_s=DT, nash_equilibrium=ne,
                     plant=mj_plant(g, ne, integrator="Euler"))
    assert np.max(np.abs(euler.positions - ideal.positions)) > 1e-6


@pytest.mark.parametrize("scheme", SCHEMES, ids=lambda s: s.name)
def test_cournot_robots_reach_ne(scheme):
    g, G, ne = cournot()
    rec = simulate(g, G, k=4, alpha=5, scheme=scheme, duration_s=70, dt_s=DT, nash_equilibrium=ne,
                   plant=mj_plant(g, ne))
    assert rec.final_error < 1e-3  # strategy units (1e-4 m on the rails)


@pytest.mark.parametrize("scheme", SCHEMES, ids=lambda s: s.name)
def test_coverage_robots_reach_ne_and_park(scheme):
    g, G, r = coverage()
    rec = simulate(g, G, k=3, alpha=3, scheme=scheme, duration_s=80, dt_s=DT, nash_equilibrium=r.x,
                   plant=mj_plant(g, r.x))
    err = np.linalg.norm(rec.final_positions - r.x, axis=1)
    assert rec.final_error < 1e-4            # metres
    assert r.on_kink.sum() == 3
    assert np.all(err[r.on_kink] < 1e-9)     # parked exactly on their targets


def test_same_scenario_same_trajectory():
    g, G, r = coverage()
    a = simulate(g, G, k=3, alpha=3, scheme=SCHEMES[2], duration_s=5, dt_s=DT, plant=mj_plant(g, r.x))
    b = simulate(g, G, k=3, alpha=3, scheme=SCHEMES[2], duration_s=5, dt_s=DT, plant=mj_plant(g, r.x))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.events.times_s, b.events.times_s)


def knob_run(**kw):
    g, G, r = coverage()
    return r, simulate(g, G, k=3, alpha=3, scheme=SCHEMES[2], duration_s=40, dt_s=DT, nash_equilibrium=r.x,
                       plant=mj_plant(g, r.x, **kw))


def test_realism_knobs_change_the_outcome_as_expected():
    _, base = knob_run()
    _, sat = knob_run(ctrl_limit=0.3)
    assert sat.time_to(1e-2) > base.time_to(1e-2) + 1.0       # saturation slows convergence
    _, damp = knob_run(damping=3.0)
    assert damp.time_to(1e-2) > base.time_to(1e-2)             # extra damping slows the approach
    assert damp.final_error < 1e-2                             # but does not move the equilibrium
    _, fric = knob_run(friction=0.5)
    assert fric.final_error > 1e-2                             # Coulomb friction stops robots short
    assert fric.final_error < 1.0


def test_collisions_keep_robots_apart():
    # two robots whose targets (and NE) are closer than two radii
    g = CoverageGame(targets=[[0.0, 0.0], [0.05, 0.0], [1.0, 1.0]], beta=0.0, gamma=1.0, kappa=0.2,
                     x0=[[-1.0, 0.0], [1.0, 0.0], [1.0, 1.5]])
    G = graphs.path(3)
    ne = solve_nash(g).x
    r = 0.1
    gaps = {}
    for on in (False, True):
        plant = MuJoCoPlant.build(3, 2, robot_radius_m=r, collisions=on, timestep_s=DT, ne_positions=ne)
        rec = simulate(g, G, k=3, alpha=3, scheme=Continuous(), duration_s=20, dt_s=DT, plant=plant,
                       nash_equilibrium=ne)
        gaps[on] = float(np.min(np.linalg.norm(rec.positions[:, 0] - rec.positions[:, 1], axis=1)[-100:]))
    assert gaps[False] < 0.1          # without contacts they sit 0.05 m apart, overlapping
    assert gaps[True] > 2 * r * 0.95  # with contacts they stay about two radii apart


def test_coverage_scenario_is_the_demo_game():
    from pathlib import Path

    from robots_nash.app.config import load_setup
    setup = load_setup(Path(__file__).resolve().parents[2] / "scenarios" / "coverage.toml")
    demo = CoverageGame.demo()
    np.testing.assert_allclose(setup.game.targets, demo.targets)
    np.testing.assert_allclose(setup.game.beta, demo.beta)
    np.testing.assert_allclose(setup.x0, demo.default_x0())
    assert setup.game.kappa == demo.kappa and np.all(setup.game.gamma == demo.gamma)
