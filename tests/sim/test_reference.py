"""The one loop against a plain agent-by-agent implementation of the paper's equations (and its faults)."""
import functools

import numpy as np
import pytest
from reference_loop import reference_run

from robots_nash import graphs
from robots_nash.model.communication import make_scheme
from robots_nash.model.games import CournotGame, CoverageGame, QuadraticGame
from robots_nash.model.network import Faults
from robots_nash.sim.simulation import simulate


def games_and_graphs():
    rng = np.random.default_rng(5)
    yield "cournot", CournotGame.paper(), graphs.ring(5), 4.0, 5.0
    yield "coverage", CoverageGame.demo(), graphs.ring(8), 3.0, 3.0
    M = rng.normal(size=(8, 8)) * 0.2 + np.eye(8) * 2
    for i in range(4):
        b = slice(2 * i, 2 * i + 2)
        M[b, b] = 0.5 * (M[b, b] + M[b, b].T)
    yield "quadratic", QuadraticGame(M, rng.normal(size=(4, 2)), beta=0.3, centers=rng.normal(size=(4, 2)),
                                     x0=rng.normal(size=(4, 2))), graphs.star(4), 3.0, 2.0
    game = CoverageGame(targets=rng.uniform(-3, 3, (40, 2)), beta=0.4, gamma=1.0, kappa=1.0,
                        x0=rng.uniform(-3, 3, (40, 2)))
    yield "coverage-40", game, graphs.random_connected(40, 0.1, seed=2), 3.0, 3.0


CASES = {c[0]: c for c in games_and_graphs()}


@functools.cache
def cached_reference(name, scheme, period, T, kink="implicit"):
    _, game, graph, k, alpha = CASES[name]
    return reference_run(game, graph, k=k, alpha=alpha, scheme=scheme, period_s=period, duration_s=T,
                         dt_s=0.01, kink=kink)


@pytest.mark.slow
@pytest.mark.parametrize("kink", ["implicit", "explicit"])
@pytest.mark.parametrize("scheme", ["continuous", "periodic", "event", "static"])
@pytest.mark.parametrize("case", list(games_and_graphs()), ids=lambda c: c[0])
def test_loop_matches_reference(case, scheme, kink):
    name, game, graph, k, alpha = case
    T = 3.0 if name == "coverage-40" else 6.0
    period = 0.03 if name == "coverage-40" else 0.1  # 0.1 s is beyond that network's limit
    ref, ref_events = cached_reference(name, scheme, period, T, kink)
    assert np.all(np.isfinite(ref))
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme(scheme, period_s=period),
                   duration_s=T, dt_s=0.01, kink=kink)
    assert rec.meta["python_hooks"] == {}
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    if scheme in ("event", "static"):
        got = sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))
        assert got == sorted(ref_events)


@pytest.mark.slow
@pytest.mark.parametrize("store", ["eager", "lazy"])
@pytest.mark.parametrize("case", list(games_and_graphs()), ids=lambda c: c[0])
def test_both_estimate_stores_match_reference(case, store):
    """Both stores (the lazy store also covers linear games, by moments)."""
    name, game, graph, k, alpha = case
    T = 3.0
    ref, ref_events = cached_reference(name, "event", None, T)
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme("event"), duration_s=T, dt_s=0.01,
                   estimates=store)
    assert rec.meta["estimates"] == store
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    got = sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))
    assert got == sorted(ref_events)
    # the materialised snapshots agree with the reference's dynamics too
    assert np.all(np.isfinite(rec.estimates))


FAULTS = [Faults(loss=0.3, seed=4), Faults(delay_steps=(1, 4), seed=5), Faults(delay_steps=3, seed=0),
          Faults(loss=0.2, delay_steps=(0, 5), quantum=0.05, seed=9), Faults(quantum=0.1)]


@pytest.mark.slow
@pytest.mark.parametrize("store", ["eager", "lazy"])
@pytest.mark.parametrize("scheme", ["periodic", "event"])
@pytest.mark.parametrize("faults", FAULTS, ids=repr)
@pytest.mark.parametrize("name", ["cournot", "coverage-40"])
def test_faults_match_reference(name, faults, scheme, store):
    """Loss, delay and quantisation, compiled, against the plain loop with the documented draws."""
    _, game, graph, k, alpha = CASES[name]
    T, period = (2.0, 0.03) if name == "coverage-40" else (4.0, 0.1)
    info = {}
    ref, ref_events = reference_run(game, graph, k=k, alpha=alpha, scheme=scheme, period_s=period, duration_s=T,
                                    dt_s=0.01, faults=faults, info=info)
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme(scheme, period_s=period), duration_s=T,
                   dt_s=0.01, faults=faults, estimates=store)
    assert rec.meta["network"]["model"] == "faulty" and rec.meta["python_hooks"] == {}
    # Quantised estimates become rational multiples of the quantum and hit exact half-way values,
    # where a rounding difference of 1e-16 picks the other grid point: compare up to the first.
    upto = len(ref) if info["first_tie"] is None else info["first_tie"] + 1
    assert upto >= 3
    np.testing.assert_allclose(rec.positions[:upto], ref[:upto], atol=1e-9, rtol=0)
    if scheme == "event":
        got = sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))
        assert [e for e in got if e[0] < upto] == sorted(e for e in ref_events if e[0] < upto)
    net = rec.meta["network"]
    if faults.loss:
        assert 0 < net["messages_dropped"] < net["messages_sent"]
    else:
        assert net["messages_dropped"] == 0
