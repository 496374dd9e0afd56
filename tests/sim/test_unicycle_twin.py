"""The ideal twin of the wheeled robots (exact unicycles, RK4) against the point mass (exact zero-order hold).

The twin's look-ahead point obeys ``p'' = u`` exactly in continuous time, so both runs are the same closed
loop and differ only by RK4's error: halving ``dt`` must shrink the difference about 2^4 times.
"""
from __future__ import annotations

import types

import numpy as np

from robots_nash import graphs
from robots_nash.model.communication import Periodic
from robots_nash.model.games import CoverageGame
from robots_nash.physics.unicycle_twin import UnicycleTwin
from robots_nash.physics.wheels import WheelGeometry
from robots_nash.sim.plant import IdealPlant
from robots_nash.sim.simulation import Simulation

N, DURATION_S = 8, 1.0


def run(plant, dt):
    x0 = np.array([[-1.75, -2.2], [-1.25, -2.2], [-0.75, -2.2], [-0.25, -2.2],
                   [0.25, -2.2], [0.75, -2.2], [1.25, -2.2], [1.75, -2.2]])
    sim = Simulation(CoverageGame.demo(), graphs.ring(N), k=3.0, alpha=3.0, scheme=Periodic(dt),
                     duration_s=DURATION_S, dt_s=dt, plant=plant, x0=x0)
    sim.run()
    assert sim.hooks == {}  # both stepped inside the compiled loop
    return sim.record()


def twin(dt):
    g = WheelGeometry(lookahead_m=0.1, heading0_rad=tuple(np.linspace(-3.0, 3.0, N)))
    return UnicycleTwin(N, g, dt)


def test_the_twin_agrees_with_the_point_mass_to_fourth_order():
    errors = []
    dts = (0.04, 0.02, 0.01)
    for dt in dts:
        a, b = run(IdealPlant(N, 2), dt), run(twin(dt), dt)
        np.testing.assert_array_equal(a.times_s, b.times_s)
        errors.append(np.max(np.abs(a.positions - b.positions)))
    order = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert errors[-1] < 1e-5  # measured: 1.1e-3, 7.9e-5, 4.6e-6 (order 4.0)
    assert 3.5 < order < 4.6, (errors, order)


def test_the_twin_is_chosen_by_the_ideal_plant_for_a_wheeled_robot():
    options = types.SimpleNamespace(robot="diff_drive", lookahead_m=0.05, scale=1.0, offset=None)
    plant = IdealPlant.from_scenario(3, 2, options, dt_s=0.01)
    assert isinstance(plant, UnicycleTwin) and plant.geometry.lookahead_m == 0.05
    assert isinstance(IdealPlant.from_scenario(3, 2, types.SimpleNamespace(robot=None), dt_s=0.01), IdealPlant)


def test_the_python_lookahead_map_is_the_compiled_loops_bit_for_bit():
    """:func:`~robots_nash.sim.plant.lookahead_point` and :func:`~robots_nash.sim.plant.lookahead_actuation`
    (what the wheeled plants' Python methods and ``strategies`` compute) give the bits of the loop's
    compiled read and actuation, on poses of every heading; and the twin's ``apply`` writes them."""
    import numba

    from robots_nash.sim.phases import io
    from robots_nash.sim.plant import lookahead_actuation, lookahead_point

    @numba.njit
    def compiled(P, V, offset, scale, ell, u, x, v, U):
        io._read_lookahead(P, V, offset, scale, ell, x, v)
        io._actuate_lookahead(P, V, scale, ell, u, U)

    rng = np.random.default_rng(7)
    P, V = rng.normal(size=(500, 3)) * [3.0, 3.0, 10.0], rng.normal(size=(500, 3))
    u, offset, scale, ell = rng.normal(size=(500, 2)), np.array([0.3, -0.2]), 1.7, 0.05
    x, v, U = np.empty((500, 2)), np.empty((500, 2)), np.empty((500, 2))
    compiled(P, V, offset, scale, ell, u, x, v, U)
    x2, v2 = lookahead_point(P, V, ell, offset, scale)
    assert np.array_equal(x, x2) and np.array_equal(v, v2)
    assert np.array_equal(U, lookahead_actuation(P, V, u, ell, scale))
    plant = twin(0.01)
    plant.P[:] = P[:N]
    plant.V[:] = V[:N]
    plant.apply(u[:N])
    compiled(P[:N], V[:N], plant.offset, plant.scale, plant.geometry.lookahead_m, u[:N], x[:N], v[:N], U[:N])
    assert np.array_equal(plant.U, U[:N])
    assert np.array_equal(plant.positions(), x[:N]) and np.array_equal(plant.velocities(), v[:N])
