"""Periodic event-triggered communication (``communication.scheme = "periodic_event"``): eq. ``der``
checked only at multiples of the sample period h, eq. ``eta`` at every step (Heemels, Donkers and
Teel, IEEE TAC 2013) -- against the plain reference loop, and through the scenario file, ``compare``,
the viewer's scheme cycle and the environment."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from reference_loop import reference_run

from robots_nash import graphs
from robots_nash.app.config import ScenarioError, load_setup
from robots_nash.model.communication import DynamicEvent, PeriodicEvent, make_scheme
from robots_nash.model.games import CournotGame, CoverageGame
from robots_nash.model.registry import SCHEMES
from robots_nash.sim.simulation import simulate

ROOT = Path(__file__).resolve().parents[2]
COVERAGE = ROOT / "scenarios" / "coverage.toml"
DT = 0.01


def _events(rec):
    return sorted(zip((rec.events.times_s / DT).round().astype(int).tolist(), rec.events.agents.tolist()))


@pytest.mark.parametrize("h", [0.03, 0.07])
@pytest.mark.parametrize("case", ["cournot", "coverage"])
def test_matches_the_plain_reference_loop(case, h):
    game, graph, k, alpha = ((CournotGame.paper(), graphs.ring(5), 4.0, 5.0) if case == "cournot"
                             else (CoverageGame.demo(), graphs.ring(8), 3.0, 3.0))
    ref, ref_events = reference_run(game, graph, k=k, alpha=alpha, scheme="periodic_event", sample_period_s=h,
                                    duration_s=4.0, dt_s=DT)
    rec = simulate(game, graph, k=k, alpha=alpha, scheme=PeriodicEvent(h), duration_s=4.0, dt_s=DT)
    assert rec.meta["python_hooks"] == {}
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    assert _events(rec) == sorted(ref_events) and len(ref_events) > 0
    every = round(h / DT)
    assert all(s % every == 0 for s, _ in ref_events)  # broadcasts only at sampling instants


def test_sampling_every_step_is_the_dynamic_event_rule_bit_for_bit():
    game, graph = CournotGame.paper(), graphs.ring(5)
    a = simulate(game, graph, k=4.0, alpha=5.0, scheme=PeriodicEvent(DT), duration_s=3.0, dt_s=DT)
    b = simulate(game, graph, k=4.0, alpha=5.0, scheme=DynamicEvent(), duration_s=3.0, dt_s=DT)
    assert np.array_equal(a.positions, b.positions) and _events(a) == _events(b)


def test_it_reaches_the_ne_with_broadcasts_at_least_h_apart():
    game, graph = CoverageGame.demo(), graphs.ring(8)
    ne = load_setup(COVERAGE).nash.x
    ev = simulate(game, graph, k=3.0, alpha=3.0, scheme=DynamicEvent(), duration_s=40.0, dt_s=DT,
                  nash_equilibrium=ne, estimate_frames=None)
    pe = simulate(game, graph, k=3.0, alpha=3.0, scheme=PeriodicEvent(0.1), duration_s=40.0, dt_s=DT,
                  nash_equilibrium=ne, estimate_frames=None)
    assert pe.final_error < 1e-3 and ev.final_error < 1e-3  # against the separately solved NE
    assert pe.events.counts().max() <= round(40.0 / 0.1)  # at most one broadcast per sampling instant
    gaps = np.concatenate([np.diff(pe.events.agent_times(i)) for i in range(8)])
    assert gaps.min() >= 0.1 - 1e-9


def test_a_period_that_is_not_whole_steps_or_missing_is_refused_naming_the_field():
    with pytest.raises(ScenarioError, match=r"communication\.sample_period_s: expected a positive integer multiple "
                                            r"of simulation\.dt_s = 0\.01, got 0\.015"):
        load_setup(COVERAGE, ["communication.scheme='periodic_event'", "communication.sample_period_s=0.015"])
    with pytest.raises(ScenarioError, match=r"communication\.sample_period_s: expected a value for scheme = "
                                            r"'periodic_event', got nothing"):
        load_setup(COVERAGE, ["communication.scheme='periodic_event'"])
    with pytest.raises(Exception, match="sample_period_s"):
        make_scheme("periodic_event")


def test_the_scenario_the_viewer_and_the_env_offer_it():
    from robots_nash.app import watch
    from robots_nash.env import parallel_env

    setup = load_setup(COVERAGE, ["communication.sample_period_s=0.05", "communication.period_s=0.1"])
    assert "periodic_event" in SCHEMES.where("cycle") and "periodic_event" in dict(watch.key_help())["C"]
    run = watch.LiveRun(setup, setup.make_plant("mujoco"), watch.WatchOptions())
    names = [run.cycle_scheme() for _ in range(4)]  # from event: periodic_event, continuous, periodic, event
    assert names == ["periodic_event", "continuous", "periodic", "event"]
    run.cycle_scheme()
    assert type(run.sim.scheme) is PeriodicEvent and run.sim.scheme.sample_period_s == 0.05
    env = parallel_env(str(COVERAGE), simulation__plant="ideal", communication__scheme="periodic_event",
                       communication__sample_period_s=0.05)
    env.reset(seed=0)
    assert type(env.sim.scheme) is PeriodicEvent


@pytest.mark.slow
def test_compare_runs_it_beside_the_event_and_periodic_schemes(tmp_path):
    out = tmp_path / "cmp"
    res = subprocess.run([sys.executable, "-m", "robots_nash", "compare", str(COVERAGE), "--schemes",
                          "event,periodic,periodic_event", "--set", "simulation.plant='ideal'", "--set",
                          "simulation.duration_s=3", "--set", "communication.period_s=0.05", "--set",
                          "communication.sample_period_s=0.05", "--out", str(out)],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr
    table = (out / "compare.md").read_text()
    assert "periodic_event" in table and "no theorem covers scheme 'periodic_event'" in res.stderr


def test_a_scheme_registered_by_the_user_is_a_scenario_choice_and_stays_compiled():
    """README's example: a DynamicEvent with ``every = 5`` registered by name."""
    class EveryFifth(DynamicEvent):
        every = 5

    SCHEMES.register("every_fifth", theorem=None, params=("b", "rho", "eta0"), cycle=True)(EveryFifth)
    try:
        setup = load_setup(COVERAGE, ["communication.scheme='every_fifth'", "simulation.plant='ideal'",
                                      "simulation.duration_s=2"])
        rec = setup.run()
        assert rec.meta["python_hooks"] == {}
        ref = setup.run(scheme=PeriodicEvent(0.05))  # the same rule, sampled every 5 steps of 0.01 s
        assert np.array_equal(rec.positions, ref.positions) and _events(rec) == _events(ref)
    finally:
        SCHEMES.unregister("every_fifth")
    with pytest.raises(ScenarioError, match="communication.scheme"):
        load_setup(COVERAGE, ["communication.scheme='every_fifth'"])
