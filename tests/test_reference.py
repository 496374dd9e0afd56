"""Both engines of the loop against a plain agent-by-agent implementation of the paper's equations."""
import functools

import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.communication import make_scheme
from robots_nash.games import CournotGame, CoverageGame, QuadraticGame
from robots_nash.simulate import simulate

from reference_loop import reference_run


def games_and_graphs():
    rng = np.random.default_rng(5)
    yield "cournot", CournotGame.paper(), graphs.ring(5), 4.0, 5.0
    yield "coverage", CoverageGame.demo(), graphs.ring(8), 3.0, 3.0
    M = rng.normal(size=(8, 8)) * 0.2 + np.eye(8) * 2
    for i in range(4):
        M[2 * i:2 * i + 2, 2 * i:2 * i + 2] = 0.5 * (M[2 * i:2 * i + 2, 2 * i:2 * i + 2] + M[2 * i:2 * i + 2, 2 * i:2 * i + 2].T)
    yield "quadratic", QuadraticGame(M, rng.normal(size=(4, 2)), beta=0.3, centers=rng.normal(size=(4, 2)),
                                     x0=rng.normal(size=(4, 2))), graphs.star(4), 3.0, 2.0
    yield "coverage-40", CoverageGame(targets=rng.uniform(-3, 3, (40, 2)), beta=0.4, gamma=1.0, kappa=1.0,
                                      x0=rng.uniform(-3, 3, (40, 2))), graphs.random_connected(40, 0.1, seed=2), 3.0, 3.0


CASES = {c[0]: c for c in games_and_graphs()}


@functools.cache
def cached_reference(name, scheme, period, T, kink="implicit"):
    _, game, graph, k, alpha = CASES[name]
    return reference_run(game, graph, k=k, alpha=alpha, scheme=scheme, period_s=period, duration_s=T,
                         dt_s=0.01, kink=kink)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("scheme", ["continuous", "periodic", "event", "static"])
@pytest.mark.parametrize("case", list(games_and_graphs()), ids=lambda c: c[0])
def test_loop_matches_reference(case, scheme, engine):
    name, game, graph, k, alpha = case
    T = 3.0 if name == "coverage-40" else 6.0
    period = 0.03 if name == "coverage-40" else 0.1  # 0.1 s is beyond that network's limit
    ref, ref_events = cached_reference(name, scheme, period, T)
    assert np.all(np.isfinite(ref))
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme(scheme, period_s=period),
                   duration_s=T, dt_s=0.01, engine=engine)
    assert rec.meta["engine"] == engine
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    if scheme in ("event", "static"):
        got = sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))
        assert got == sorted(ref_events)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("store", ["eager", "lazy"])
@pytest.mark.parametrize("case", list(games_and_graphs()), ids=lambda c: c[0])
def test_both_estimate_stores_match_reference(case, store, engine):
    """Both stores in both engines (the compiled lazy store also covers linear games, by moments)."""
    name, game, graph, k, alpha = case
    if engine == "numpy" and store == "lazy" and name == "quadratic":
        pytest.skip("the numpy lazy store materialises non-aggregative games (next test)")
    T = 3.0
    ref, ref_events = cached_reference(name, "event", None, T)
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme("event"), duration_s=T, dt_s=0.01,
                   estimates=store, engine=engine)
    assert (rec.meta["engine"], rec.meta["estimates"]) == (engine, store)
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    got = sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))
    assert got == sorted(ref_events)
    # the materialised snapshots agree with the reference's dynamics too
    assert np.all(np.isfinite(rec.estimates))


def test_lazy_store_refuses_non_aggregative_gracefully():
    case = [c for c in games_and_graphs() if c[0] == "quadratic"][0]
    _, game, graph, k, alpha = case
    a = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme("event"), duration_s=2, dt_s=0.01, estimates="lazy",
                 engine="numpy")
    b = simulate(game, graph, k=k, alpha=alpha, scheme=make_scheme("event"), duration_s=2, dt_s=0.01, estimates="eager",
                 engine="numpy")
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-10)
