"""Communication faults: loss, delay, quantisation (seeded), and the perfect network."""
import numpy as np
import pytest

from robots_nash.errors import ParameterError
from robots_nash.model.communication import DynamicEvent, Periodic
from robots_nash.model.network import Faults
from robots_nash.sim.simulation import Simulation, simulate


def test_faults_off_is_the_perfect_network(paper_game, ring5):
    kw = dict(k=4, alpha=5, scheme=DynamicEvent(), duration_s=10, dt_s=0.01)
    a, b = simulate(paper_game, ring5, **kw), simulate(paper_game, ring5, faults=Faults(), **kw)
    assert b.meta["network"] == {"model": "perfect"}
    np.testing.assert_array_equal(a.positions, b.positions)


def test_a_receiver_keeps_the_last_value_that_arrived(paper_game, ring5):
    """Loss 0.999999: no message after t = 0 arrives, so every link still holds x(0)'s broadcast."""
    sim = Simulation(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.1), duration_s=3, dt_s=0.01,
                     faults=Faults(loss=0.999999, seed=3))
    first = sim.received
    sim.step(300)
    stats = sim.network_stats()
    assert stats["messages_sent"] == 30 * 10 and stats["messages_delivered"] == 0
    np.testing.assert_array_equal(sim.received, first)
    assert not np.array_equal(sim.last_broadcasts, sim.received[0][None].repeat(5, 0))


@pytest.mark.parametrize("loss", [0.1, 0.3])
def test_moderate_loss_still_converges(paper_game, ring5, paper_ne, loss):
    for scheme in (Periodic(0.1), DynamicEvent(0.01, 3, 1.0)):
        rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=scheme, duration_s=100, dt_s=0.01,
                       nash_equilibrium=paper_ne, faults=Faults(loss=loss, seed=1))
        assert rec.final_error < 1e-3
        assert rec.meta["network"]["messages_dropped"] > 0


def test_delay_and_quantisation(paper_game, ring5, paper_ne):
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.1), duration_s=100, dt_s=0.01,
                   nash_equilibrium=paper_ne, faults=Faults(delay_steps=5, seed=1))
    assert rec.final_error < 1e-3
    sim = Simulation(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.1), duration_s=100, dt_s=0.01,
                     nash_equilibrium=paper_ne, faults=Faults(quantum=0.05))
    sim.run()
    for vals in (sim.received, sim.last_broadcasts):
        np.testing.assert_allclose(vals / 0.05, np.round(vals / 0.05), atol=1e-9)  # on the grid
    assert sim.record().final_error < 0.5  # quantisation leaves a bounded offset, no divergence


def test_faults_are_seeded(paper_game, ring5):
    def run(seed):
        return simulate(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=5, dt_s=0.01,
                        faults=Faults(loss=0.3, delay_steps=(0, 3), seed=seed))
    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)


@pytest.mark.parametrize("kw,match", [({"loss": 1.0}, "loss"), ({"loss": -0.1}, "loss"),
                                      ({"delay_steps": -1}, "delay_steps"), ({"delay_steps": (3, 1)}, "delay_steps"),
                                      ({"quantum": float("nan")}, "quantum")])
def test_bad_faults(kw, match):
    with pytest.raises(ParameterError, match=match):
        Faults(**kw)
