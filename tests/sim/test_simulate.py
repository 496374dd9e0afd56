"""The four communication schemes on the paper's Cournot game (ideal plant), and the loop."""
import math

import numpy as np
import pytest
from reference_loop import explicit_subgradient
from scipy.integrate import solve_ivp

from robots_nash import graphs
from robots_nash.errors import DivergenceError, ParameterError
from robots_nash.model.communication import Continuous, DynamicEvent, Periodic, StaticEvent, make_scheme
from robots_nash.model.games import CoverageGame
from robots_nash.sim.plant import IdealPlant
from robots_nash.sim.simulation import simulate

DT = 0.01


def paper_run(game, graph, ne, scheme, duration_s):
    return simulate(game, graph, k=4, alpha=5, scheme=scheme, duration_s=duration_s, dt_s=DT,
                    nash_equilibrium=ne)


@pytest.mark.parametrize("scheme", [Continuous(), Periodic(0.1), DynamicEvent(b=0.01, rho=3, eta0=1.0),
                                    StaticEvent()], ids=lambda s: s.name)
def test_each_scheme_reaches_ne(paper_game, ring5, paper_ne, scheme):
    rec = paper_run(paper_game, ring5, paper_ne, scheme, 70.0)
    assert rec.final_error < 1e-3
    assert np.all(np.isfinite(rec.positions))
    # consensus of the estimates on the NE too
    assert np.max(np.abs(rec.final_estimates - paper_ne[None])) < 1e-3


def test_event_logs(paper_game, ring5, paper_ne):
    dyn = paper_run(paper_game, ring5, paper_ne, DynamicEvent(b=0.01, rho=3, eta0=1.0), 15.0)
    sta = paper_run(paper_game, ring5, paper_ne, StaticEvent(), 15.0)
    for rec in (dyn, sta):
        counts = rec.events.counts()
        assert np.all(counts > 0) and np.all(counts < 1500)
        iv = rec.events.intervals()
        for key in ("min", "mean", "max"):
            assert np.all(np.isfinite(iv[key])) and np.all(np.array(iv[key]) > 0)
        for i in range(5):
            t = rec.events.agent_times(i)
            assert np.all(np.diff(t) >= DT - 1e-9)  # never two broadcasts within one step
            assert np.all(np.abs(t / DT - np.round(t / DT)) < 1e-6)  # on step boundaries
    # The dynamic rule broadcasts fewer times than the static one (530 vs 1037 when written).
    assert dyn.events.counts().sum() < sta.events.counts().sum()


@pytest.mark.parametrize("duration,period", [(15.0, 0.1), (1.05, 0.1), (2.0, 0.3), (0.5, 0.01)])
def test_periodic_counts(paper_game, ring5, duration, period):
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(period), duration_s=duration, dt_s=DT)
    expected = math.floor(duration / period + 1e-9)
    assert list(rec.events.counts()) == [expected] * 5
    np.testing.assert_allclose(rec.events.agent_times(2), period * np.arange(1, expected + 1), atol=1e-9)


def test_periodic_beyond_limit_diverges(paper_game, ring5, paper_ne):
    with pytest.raises(DivergenceError) as err:
        paper_run(paper_game, ring5, paper_ne, Periodic(0.2), 60.0)
    e = err.value
    assert 0 < e.time_s < 60 and "diverged" in str(e)
    for arr in e.last_state.values():
        assert np.all(np.isfinite(arr))
    assert e.record is not None and e.record.diverged
    assert np.all(np.isfinite(e.record.positions)) and np.all(np.isfinite(e.record.errors))
    assert e.record.times_s[-1] == pytest.approx(e.time_s - DT)  # the last finite state
    # non-raising mode returns the partial record
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.2), duration_s=60, dt_s=DT,
                   raise_on_divergence=False)
    assert rec.diverged and rec.times_s[-1] == pytest.approx(e.time_s - DT)


@pytest.mark.parametrize("make,match", [
    (lambda: Periodic(0.0), "period_s: expected a finite number > 0"),
    (lambda: Periodic(-1), "period_s"),
    (lambda: DynamicEvent(b=0), "b: expected a finite number > 0"),
    (lambda: DynamicEvent(rho=-3), "rho: expected"),
    (lambda: DynamicEvent(eta0=0), "eta0: expected"),
    (lambda: make_scheme("sometimes"), "scheme: expected one of"),
])
def test_bad_scheme_parameters(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_bad_loop_parameters(paper_game, ring5):
    with pytest.raises(ParameterError, match="period_s: expected a positive integer multiple of dt_s"):
        simulate(paper_game, ring5, k=4, alpha=5, scheme=Periodic(0.015), duration_s=1, dt_s=DT)
    with pytest.raises(ParameterError, match="x0: expected shape \\(5, 1\\)"):
        simulate(paper_game, ring5, k=4, alpha=5, scheme=Continuous(), duration_s=1, dt_s=DT, x0=np.zeros(5))
    with pytest.raises(ParameterError, match="duration_s"):
        simulate(paper_game, ring5, k=4, alpha=5, scheme=Continuous(), duration_s=-1, dt_s=DT)
    with pytest.raises(ParameterError, match="estimates0"):
        simulate(paper_game, ring5, k=4, alpha=5, scheme=Continuous(), duration_s=1, dt_s=DT,
                 estimates0=np.zeros((5, 4, 1)))


def test_ideal_plant_is_exact_zoh():
    p = IdealPlant(3, 2)
    x0, v0 = np.arange(6.0).reshape(3, 2), -np.ones((3, 2))
    u = np.array([[1.0, -2.0], [0.5, 0.0], [3.0, 1.0]])
    p.reset(x0, v0)
    p.apply(u)
    for _ in range(100):
        p.step(0.013)
    t = 1.3
    np.testing.assert_allclose(p.positions(), x0 + v0 * t + 0.5 * u * t * t, atol=1e-12)
    np.testing.assert_allclose(p.velocities(), v0 + u * t, atol=1e-12)


def csur_rhs(game, graph, k, alpha):
    """Eq. csur as an ODE on (x, v, X) written independently of StrategyRule."""
    N, n = game.n_agents, game.dim
    A = graph.A

    def f(t, y):
        x = y[:N * n].reshape(N, n)
        v = y[N * n:2 * N * n].reshape(N, n)
        X = y[2 * N * n:].reshape(N, N, n).copy()
        for i in range(N):
            X[i, i] = x[i]
        cons = np.array([sum(A[i, j] * (X[i] - X[j]) for j in range(N)) for i in range(N)])
        g = explicit_subgradient(game, x, game.smooth_gradient(X))
        dv = -k * v - g - alpha / k * np.array([cons[i, i] for i in range(N)])
        dX = -alpha * cons
        for i in range(N):
            dX[i, i] = v[i]
        return np.concatenate([v.ravel(), dv.ravel(), dX.ravel()])
    return f


def test_continuous_scheme_converges_to_the_ode(rng):
    """Second integrator: scipy's RK45 on eq. csur; the sampled loop converges at order 1 in dt."""
    N = 4
    G = graphs.path(N)
    g = CoverageGame(targets=rng.normal(size=(N, 2)), beta=0.0, gamma=1.0, kappa=0.8)
    x0 = rng.normal(size=(N, 2))
    X0 = rng.normal(size=(N, N, 2))
    X0[np.arange(N), np.arange(N)] = x0
    T = 2.0
    y0 = np.concatenate([x0.ravel(), np.zeros(N * 2), X0.ravel()])
    ref = solve_ivp(csur_rhs(g, G, 3.0, 2.0), (0, T), y0, rtol=1e-11, atol=1e-12).y[:N * 2, -1].reshape(N, 2)
    errs = []
    dts = [0.01, 0.005, 0.0025]
    for dt in dts:
        rec = simulate(g, G, k=3.0, alpha=2.0, scheme=Continuous(), duration_s=T, dt_s=dt, x0=x0,
                       estimates0=X0)
        errs.append(np.max(np.abs(rec.final_positions - ref)))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 0.8 < slope < 1.3, (errs, slope)
    assert errs[-1] < 5e-3


def test_same_inputs_same_result(paper_game, ring5, paper_ne):
    a = paper_run(paper_game, ring5, paper_ne, DynamicEvent(0.01, 3, 1.0), 5.0)
    b = paper_run(paper_game, ring5, paper_ne, DynamicEvent(0.01, 3, 1.0), 5.0)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.events.times_s, b.events.times_s)


def test_recording_decimation(paper_game, ring5):
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=Continuous(), duration_s=10, dt_s=DT,
                   record_every=7, estimate_frames=10)
    assert rec.times_s[0] == 0 and rec.times_s[-1] == pytest.approx(10.0)
    assert len(rec.times_s) == 1000 // 7 + 2
    assert len(rec.estimates) <= 12


def demo_coverage():
    return CoverageGame.demo()


def test_implicit_kink_parks_exactly_explicit_chatters():
    from robots_nash.model.nash import solve_nash
    g = demo_coverage()
    ne = solve_nash(g)
    parked = ne.on_kink
    # The parking inequality kappa (1 - 1/N) ||q_i - xbar*|| <= beta_i decides who parks.
    xbar = ne.x.mean(axis=0)
    pull = 1.5 * (1 - 1 / 8) * np.linalg.norm(g.targets - xbar, axis=1)
    assert list(parked) == list(pull <= g.beta) and parked.sum() == 3
    G = graphs.ring(8)
    imp = simulate(g, G, k=3, alpha=3, scheme=DynamicEvent(0.01, 3, 1.0), duration_s=80, dt_s=DT,
                   nash_equilibrium=ne.x, kink="implicit")
    exp = simulate(g, G, k=3, alpha=3, scheme=DynamicEvent(0.01, 3, 1.0), duration_s=80, dt_s=DT,
                   nash_equilibrium=ne.x, kink="explicit")
    err_imp = np.linalg.norm(imp.final_positions - ne.x, axis=1)
    err_exp = np.linalg.norm(exp.final_positions - ne.x, axis=1)
    assert np.all(err_imp[parked] < 1e-9)      # settled exactly on the target
    assert imp.final_error < 1e-5
    assert np.all(err_exp[parked] > 1e-4)      # the explicit selection chatters around it


def test_a_status_no_status_has_stops_the_run(paper_game, ring5, monkeypatch):
    """A loop returning a number the driver does not know raises instead of looping."""
    from robots_nash.sim import loop
    from robots_nash.sim.simulation import Simulation

    sim = Simulation(paper_game, ring5, k=4, alpha=5, scheme=Continuous(), duration_s=0.1, dt_s=DT)
    monkeypatch.setattr(loop, "advance", lambda *args: 99)
    with pytest.raises(RuntimeError, match="returned status 99, which no Status has"):
        sim.step(1)


def test_names_other_modules_import_from_simulation_stay_there():
    """The split of simulation.py keeps every name importable from it, as the same object."""
    from robots_nash.sim import budget, build, run_options, simulation

    homes = {budget: ["LAZY_MIN_AGENTS", "MEMORY_LIMIT_BYTES", "RECORD_LIMIT_BYTES", "eager_limit_agents",
                      "estimate_schedule", "memory_advice", "run_footprint"],
             build: ["build_net", "grow_edges", "grow_queue", "initial_estimates"], run_options: ["RunOptions"]}
    for home, names in homes.items():
        for name in names:
            assert getattr(simulation, name) is getattr(home, name), name
    for name in ("Simulation", "simulate", "finish", "MAX_CHUNK_STEPS"):
        assert name in simulation.__all__
