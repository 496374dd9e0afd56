"""Communication faults: loss, delay, quantisation (seeded), and the perfect network."""
import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.communication import DynamicEvent, Periodic
from robots_nash.errors import ParameterError
from robots_nash.games import CoverageGame
from robots_nash.network import Faults, FaultyNetwork, PerfectNetwork
from robots_nash.rule import StrategyRule
from robots_nash.simulate import simulate


def test_faulty_network_without_faults_equals_perfect(rng):
    N = 7
    G = graphs.random_connected(N, 0.5, seed=2, weights=(0.5, 1.5))
    g = CoverageGame(targets=rng.normal(size=(N, 2)), beta=0.2, gamma=1.0, kappa=0.5)
    rule = StrategyRule(g, G, 3.0, 2.0)
    X = rng.normal(size=(N, N, 2))
    a, b = PerfectNetwork(rule, G), FaultyNetwork(rule, G, Faults())
    a.reset(X)
    b.reset(X)
    for step in range(1, 30):
        X = X + rng.normal(scale=0.1, size=X.shape)
        who = np.nonzero(rng.random(N) < 0.3)[0]
        if who.size:
            a.broadcast(step, who, X[who])
            b.broadcast(step, who, X[who])
        np.testing.assert_allclose(a.C, b.C, atol=1e-12)
        np.testing.assert_allclose(a.dis, b.dis, atol=1e-12)
        # and both equal the definitions computed from scratch
        np.testing.assert_allclose(a.C, rule.consensus(a.Xhat), atol=1e-12)
        ref = 0.5 * np.array([sum(G.A[i, j] * np.sum((a.Xhat[i] - a.Xhat[j]) ** 2) for j in range(N))
                              for i in range(N)])
        np.testing.assert_allclose(a.dis, ref, atol=1e-12)


def test_receiver_never_uses_a_dropped_value(paper_game, ring5, paper_ne):
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.1), duration_s=20, dt_s=0.01,
                   nash_equilibrium=paper_ne, faults=Faults(loss=0.3, delay_steps=(0, 4), seed=3),
                   keep_network_log=True)
    net = rec.meta["network_object"]
    assert net.dropped.sum() > 0 and net.delivered.sum() > 0
    for e in range(net.R.shape[0]):
        msgs = [m for m in net.log if m[1] == e]
        delivered = sorted((m for m in msgs if m[2] is not None), key=lambda m: (m[2], m[0]))
        dropped = [m for m in msgs if m[2] is None]
        if delivered:
            np.testing.assert_array_equal(net.R[e], delivered[-1][3])  # the last value that arrived
        for m in dropped:
            if not any(np.array_equal(m[3], d[3]) for d in delivered):
                assert not np.array_equal(net.R[e], m[3])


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
    q = simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.1), duration_s=100, dt_s=0.01,
                 nash_equilibrium=paper_ne, faults=Faults(quantum=0.05), keep_network_log=True)
    net = q.meta["network_object"]
    vals = np.concatenate([m[3].ravel() for m in net.log])
    np.testing.assert_allclose(vals / 0.05, np.round(vals / 0.05), atol=1e-9)  # on the grid
    assert q.final_error < 0.5  # quantisation leaves a bounded offset, no divergence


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
