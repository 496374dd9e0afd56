"""The compiled engine against the numpy loop (and, through test_reference.py, the paper).

Every test runs the same problem in both engines and compares trajectories, estimates,
event logs and plant state; the numpy loop is itself checked against a plain
agent-by-agent implementation and scipy's ODE solver elsewhere.
"""
import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.communication import DynamicEvent, make_scheme
from robots_nash.errors import DivergenceError, ParameterError
from robots_nash.games import CournotGame, CoverageGame
from robots_nash.mujoco_plant import MuJoCoPlant
from robots_nash.network import Faults
from robots_nash.plant import IdealPlant
from robots_nash.simulate import simulate

DT = 0.01


def both(game, graph, plants=None, **kw):
    """Run ``kw`` in both engines; plants: callable making a fresh plant (or None)."""
    out = {}
    for engine in ("numpy", "compiled"):
        plant = plants() if plants else None
        rec = simulate(game, graph, engine=engine, plant=plant, **kw)
        assert rec.meta["engine"] == engine
        out[engine] = (rec, plant)
    return out["numpy"], out["compiled"]


def assert_same(a, b, atol=1e-10):
    np.testing.assert_allclose(b.times_s, a.times_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=atol)
    np.testing.assert_allclose(b.velocities, a.velocities, rtol=0, atol=atol)
    np.testing.assert_allclose(b.estimates, a.estimates, rtol=0, atol=atol * 100)
    np.testing.assert_allclose(b.final_estimates, a.final_estimates, rtol=0, atol=atol * 100)
    np.testing.assert_allclose(b.estimate_times_s, a.estimate_times_s, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b.events.agents, a.events.agents)
    np.testing.assert_allclose(b.events.times_s, a.events.times_s, rtol=0, atol=1e-12)
    assert b.diverged == a.diverged


@pytest.mark.parametrize("kink", ["implicit", "explicit"])
@pytest.mark.parametrize("scheme", ["continuous", "periodic", "event", "static"])
def test_paper_game_same_in_both_engines(paper_game, ring5, scheme, kink):
    (a, _), (b, _) = both(paper_game, ring5, k=4, alpha=5, scheme=make_scheme(scheme, period_s=0.1),
                          duration_s=15, dt_s=DT, kink=kink)
    assert_same(a, b)


def test_table2_counts_in_the_compiled_engine(paper_game, ring5):
    """The README's Table 2 numbers (x^i_j(0) = 0, v(0) = 0, eta(0) = 1, dt = 0.01 s, 15 s)."""
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(b=0.01, rho=3, eta0=1),
                   duration_s=15, dt_s=DT, engine="compiled")
    assert rec.events.counts().tolist() == [92, 99, 98, 95, 92]


def test_event_buffer_grows(paper_game, ring5):
    """The static rule sends > 1024 messages in 15 s: the compiled loop's event buffer must grow."""
    (a, _), (b, _) = both(paper_game, ring5, k=4, alpha=5, scheme=make_scheme("static"), duration_s=15, dt_s=DT)
    assert a.events.agents.size > 1024
    assert_same(a, b)


@pytest.mark.parametrize("store", ["eager", "lazy"])
@pytest.mark.parametrize("graph", ["ring", "random"])
def test_large_network_incremental_broadcasts(graph, store):
    """N = 60 takes the incremental consensus / edge updates (few broadcasters per step)."""
    rng = np.random.default_rng(3)
    N = 60
    game = CoverageGame(targets=rng.uniform(-4, 4, (N, 2)), beta=rng.uniform(0.2, 1, N), gamma=1.0,
                        kappa=1.0, x0=rng.uniform(-4, 4, (N, 2)))
    G = graphs.ring(N) if graph == "ring" else graphs.random_connected(N, 0.08, seed=1)
    (a, _), (b, _) = both(game, G, k=3, alpha=3, scheme=DynamicEvent(), duration_s=4, dt_s=DT,
                          estimates=store, record_every=3, estimate_frames=7)
    per_step = np.bincount((a.events.times_s / DT).round().astype(int))[1:]
    assert 0 < np.median(per_step[per_step > 0]) <= N // 4  # the incremental path ran
    assert_same(a, b, atol=1e-9)


@pytest.mark.parametrize("scheme", ["periodic", "event"])
def test_mujoco_plant_same_in_both_engines(scheme):
    """The compiled loop calls MuJoCo's C mj_step on the same MjData: the same physics."""
    g = CoverageGame.demo()
    G = graphs.ring(8)
    for timestep in (DT, DT / 4):  # one and four physics steps per control step
        def plant():
            return MuJoCoPlant.build(8, 2, targets=g.targets, timestep_s=timestep)

        (a, pa), (b, pb) = both(g, G, plants=plant, k=3, alpha=3, scheme=make_scheme(scheme, period_s=0.1),
                                duration_s=6, dt_s=DT)
        assert_same(a, b, atol=1e-12)
        assert pb.time_s == pytest.approx(6.0, abs=1e-9) and pb.time_s == pa.time_s
        # the gradients are summed in a different order: rounding-level differences only
        np.testing.assert_allclose(pb.data.qpos, pa.data.qpos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pb.data.ctrl, pa.data.ctrl, rtol=0, atol=1e-12)
        # the last control reached the actuators exactly (gear = mass * scale)
        np.testing.assert_allclose(pb.qacc(), pb._ctrl, atol=1e-9)


def test_ideal_plant_state_and_clock(paper_game, ring5):
    (a, pa), (b, pb) = both(paper_game, ring5, plants=lambda: IdealPlant(5, 1), k=4, alpha=5,
                            scheme=DynamicEvent(), duration_s=3, dt_s=DT)
    assert pb.time_s == pytest.approx(pa.time_s) and pa.time_s == pytest.approx(3.0)
    np.testing.assert_allclose(pb.positions(), pa.positions(), atol=1e-12)


def test_divergence_reported_identically(paper_game, ring5, paper_ne):
    errs = {}
    for engine in ("numpy", "compiled"):
        with pytest.raises(DivergenceError) as info:
            simulate(paper_game, ring5, k=4, alpha=5, scheme=make_scheme("periodic", period_s=0.2),
                     duration_s=200, dt_s=DT, nash_equilibrium=paper_ne, engine=engine)
        errs[engine] = info.value
    a, b = errs["numpy"], errs["compiled"]
    assert (a.step, a.time_s) == (b.step, b.time_s)
    assert np.all(np.isfinite(b.last_state["x"])) and np.all(np.isfinite(b.last_state["estimates"]))
    np.testing.assert_allclose(b.last_state["x"], a.last_state["x"], rtol=1e-9)
    assert_same(a.record, b.record, atol=1e-6)
    assert b.record.diverged and "diverged" in b.record.message


def test_progress_is_reported(paper_game, ring5):
    seen = []
    simulate(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=20, dt_s=DT,
             progress=lambda s, n: seen.append((s, n)), engine="compiled")
    steps = [s for s, _ in seen]
    assert len(seen) >= 50 and steps == sorted(steps) and seen[-1] == (2000, 2000)


def test_same_inputs_same_bits(paper_game, ring5):
    runs = [simulate(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=10, dt_s=DT,
                     engine="compiled") for _ in range(2)]
    assert runs[0].positions.tobytes() == runs[1].positions.tobytes()
    assert runs[0].estimates.tobytes() == runs[1].estimates.tobytes()
    np.testing.assert_array_equal(runs[0].events.agents, runs[1].events.agents)


class MyCournot(CournotGame):
    """A user game: its gradient is Python code the compiled engine cannot see."""

    def smooth_gradient(self, X):
        return 1.01 * super().smooth_gradient(X)


class LoggingPlant(IdealPlant):
    def step(self, dt):
        self.calls = getattr(self, "calls", 0) + 1
        super().step(dt)


def test_unsupported_runs_fall_back_or_are_refused_by_name(ring5):
    g = MyCournot.paper()
    kw = dict(k=4, alpha=5, scheme=DynamicEvent(), duration_s=1, dt_s=DT)
    rec = simulate(g, ring5, **kw)
    assert rec.meta["engine"] == "numpy" and "MyCournot is not a built-in game" in rec.meta["engine_reason"]
    assert simulate(CournotGame.paper(), ring5, **kw).meta["engine_reason"] == ""
    with pytest.raises(ParameterError, match="MyCournot is not a built-in game"):
        simulate(g, ring5, engine="compiled", **kw)
    paper = CournotGame.paper()
    with pytest.raises(ParameterError, match="faults"):
        simulate(paper, ring5, engine="compiled", faults=Faults(loss=0.1), **kw)
    assert simulate(paper, ring5, faults=Faults(loss=0.1), **kw).meta["engine"] == "numpy"
    plant = LoggingPlant(5, 1)
    rec = simulate(paper, ring5, plant=plant, **kw)
    assert rec.meta["engine"] == "numpy" and plant.calls == 100  # the override was honoured
    with pytest.raises(ParameterError, match="overrides step"):
        simulate(paper, ring5, plant=LoggingPlant(5, 1), engine="compiled", **kw)
    with pytest.raises(ParameterError, match="engine"):
        simulate(paper, ring5, engine="fast", **kw)


def test_mujoco_with_collisions_steps_through_the_bindings():
    """Contacts could raise a MuJoCo error, which only the bindings turn into an exception."""
    g = CoverageGame.demo()
    kw = dict(k=3, alpha=3, scheme=DynamicEvent(), duration_s=0.5, dt_s=DT)
    plant = MuJoCoPlant.build(8, 2, targets=g.targets, timestep_s=DT, collisions=True)
    assert simulate(g, graphs.ring(8), plant=plant, **kw).meta["engine"] == "numpy"
    with pytest.raises(ParameterError, match="collisions on"):
        simulate(g, graphs.ring(8), plant=plant, engine="compiled", **kw)
