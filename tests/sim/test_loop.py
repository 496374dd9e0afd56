"""The one loop driven from outside: chunked stepping, Python hooks, overrides, pushes, MuJoCo.

Independent checks: a single long call against many short ones (bit for bit), each Python
hook against the compiled form of the same object, the plain reference loop, and MuJoCo's
own ``mj_step`` through the bindings against the compiled C call.
"""
import numpy as np
import pytest
from reference_loop import reference_run

from robots_nash import graphs
from robots_nash.errors import DivergenceError, ParameterError
from robots_nash.model.communication import DynamicEvent, Periodic, Scheme, make_scheme
from robots_nash.model.games import GAME_PYTHON, CournotGame, CoverageGame
from robots_nash.model.nash import solve_nash
from robots_nash.model.network import Faults
from robots_nash.physics.mujoco_plant import MuJoCoPlant, c_step_handles
from robots_nash.sim import loop
from robots_nash.sim.plant import IdealPlant
from robots_nash.sim.simulation import Simulation, simulate

DT = 0.01


def coverage(**kw):
    game = CoverageGame.demo()
    return dict(game=game, graph=graphs.ring(8), k=3.0, alpha=3.0, dt_s=DT,
                nash_equilibrium=solve_nash(game).x, **kw)


def same_record(a, b):
    for name in ("times_s", "positions", "velocities", "errors", "estimates", "estimate_times_s", "final_estimates"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.events.agents, b.events.agents)
    np.testing.assert_array_equal(a.events.times_s, b.events.times_s)
    assert a.events.n_steps == b.events.n_steps and a.diverged == b.diverged


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
@pytest.mark.parametrize("scheme", ["event", "periodic"])
def test_chunked_stepping_is_bit_identical(scheme, plant):
    """100 x step(37) against one step(3700): the same trajectory, estimates and event log."""
    runs = []
    for chunks in ([3700], [37] * 100):
        kw = coverage(scheme=make_scheme(scheme, period_s=0.1), duration_s=37.0)
        if plant == "mujoco":
            kw["plant"] = MuJoCoPlant.build(8, 2, timestep_s=DT)
        sim = Simulation(**kw)
        for c in chunks:
            sim.step(c)
        assert sim.finished and sim.step_index == 3700
        runs.append(sim.record())
    same_record(*runs)
    assert runs[0].events.counts().sum() > 100


def test_steps_stop_where_asked_and_views_follow():
    sim = Simulation(**coverage(scheme=DynamicEvent(), duration_s=2.0))
    sim.step(50)
    assert sim.step_index == 50 and sim.time_s == pytest.approx(0.5) and not sim.finished
    rec = sim.record()
    assert rec.times_s[-1] == pytest.approx(0.49)  # steps 0..49 were recorded
    X = sim.estimates
    np.testing.assert_array_equal(X[np.arange(8), np.arange(8)], sim.positions)
    assert sim.broadcasts.sum() == rec.events.counts().sum() > 0
    assert sim.eta.shape == (8,) and np.all(np.isfinite(sim.eta))
    assert sim.error == pytest.approx(np.max(np.linalg.norm(sim.positions - sim.nash_equilibrium, axis=1)))
    sim.step(10_000)
    assert sim.finished and sim.status == loop.FINISHED and sim.step_index == 200


class PythonCournot(CournotGame):
    """Overrides the gradient the compiled form encodes: the loop must call it in Python."""

    def smooth_gradient(self, X):
        self.calls = getattr(self, "calls", 0) + 1
        return super().smooth_gradient(X)


class PythonDynamicEvent(Scheme):
    """Eqs. der / eta written here in numpy: the scheme hook against the compiled rule."""

    name = "python-event"

    def reset(self, graph, k, alpha, dt, n_agents):
        super().reset(graph, k, alpha, dt, n_agents)
        b1, b2 = alpha * graph.norm_RL / k, (alpha - 1) * k * graph.norm_L / 2
        self.m2, self.eta, self.b = b1 + b2 + 2 * graph.degrees, np.ones(n_agents), 0.01
        self.err2 = np.zeros(n_agents)

    def decide(self, step, err2, net):
        self.err2 = err2
        fire = (self.m2 * err2 >= net.dis + 3.0 * self.eta) & (err2 > 0)
        return fire if fire.any() else None

    def broadcasted(self, who, err2, net):
        self.err2 = err2

    def advance(self, net):
        d = np.exp(-self.b * self.dt)
        self.eta = d * self.eta + (1 - d) / self.b * (net.dis - self.m2 * self.err2)


class PythonPlant:
    """A plant without a compiled form: the exact zero-order hold in plain numpy."""

    def __init__(self, N, n):
        self.n_agents, self.dim = N, n

    def reset(self, x0, v0):
        self.x, self.v, self.u = np.array(x0, float), np.array(v0, float), np.zeros_like(x0)

    def positions(self):
        return self.x

    def velocities(self):
        return self.v

    def apply(self, u):
        self.u = np.array(u)

    def step(self, dt):
        self.x = self.x + dt * self.v + 0.5 * dt * dt * self.u
        self.v = self.v + dt * self.u

    def push(self, agent, d):
        self.x[agent] += d


def test_python_hooks_match_the_compiled_forms(paper_game, ring5, paper_ne):
    kw = dict(k=4, alpha=5, duration_s=15, dt_s=DT, nash_equilibrium=paper_ne)
    base = simulate(paper_game, ring5, scheme=DynamicEvent(b=0.01, rho=3, eta0=1.0), **kw)
    assert base.meta["python_hooks"] == {}
    g = PythonCournot(delta=paper_game.delta, beta=paper_game.beta, gamma=paper_game.gamma,
                      c=paper_game.centers[:, 0], p=paper_game.p, a=paper_game.a, x0=paper_game.default_x0())
    assert g.compiled_form().kind == GAME_PYTHON
    hooked = simulate(g, ring5, scheme=PythonDynamicEvent(), plant=PythonPlant(5, 1), **kw)
    assert set(hooked.meta["python_hooks"]) == {"game", "scheme", "plant"}
    assert g.calls == 1500
    np.testing.assert_allclose(hooked.positions, base.positions, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(hooked.events.agents, base.events.agents)
    np.testing.assert_array_equal(hooked.events.times_s, base.events.times_s)
    assert base.events.counts().tolist() == [92, 99, 98, 95, 92]  # README Table 2


def test_a_subclass_that_changes_nothing_stays_compiled(paper_game):
    class Renamed(CournotGame):
        name = "renamed"

    g = Renamed(delta=paper_game.delta, beta=paper_game.beta, gamma=paper_game.gamma,
                c=paper_game.centers[:, 0], p=paper_game.p, a=paper_game.a)
    assert g.compiled_form().kind != GAME_PYTHON


def test_event_log_and_message_pool_grow(paper_game, ring5):
    """> 1024 events and more messages in flight than the pool starts with, against the reference."""
    f = Faults(delay_steps=(5, 30), seed=2)
    ref, ref_events = reference_run(paper_game, ring5, k=4, alpha=5, scheme="static", duration_s=30, dt_s=DT, faults=f)
    rec = simulate(paper_game, ring5, k=4, alpha=5, scheme=make_scheme("static"), duration_s=30, dt_s=DT, faults=f)
    assert len(ref_events) > 1024
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    got = list(zip((rec.events.times_s / DT).round().astype(int).tolist(), rec.events.agents.tolist()))
    assert sorted(got) == sorted(ref_events)


def test_divergence_chunked_and_reported(paper_game, ring5, paper_ne):
    kw = dict(k=4, alpha=5, scheme=Periodic(0.2), duration_s=300, dt_s=DT, nash_equilibrium=paper_ne)
    with pytest.raises(DivergenceError) as info:
        simulate(paper_game, ring5, **kw)
    rec = info.value.record
    assert rec.diverged and np.all(np.isfinite(rec.positions)) and "diverged at t =" in rec.message
    sim = Simulation(paper_game, ring5, **kw)
    while not sim.finished:
        sim.step(333)
    assert sim.diverged and sim.step_index == info.value.step
    same_record(sim.record(), rec)


def test_control_override_holds_a_robot_and_releases_it():
    sim = Simulation(**coverage(scheme=DynamicEvent(), duration_s=40.0))
    start = sim.positions[2].copy()
    sim.set_control_override(2, np.zeros(2))
    sim.step(500)
    np.testing.assert_array_equal(sim.positions[2], start)  # v(0) = 0 and u = 0: it never moves
    np.testing.assert_array_equal(sim.control[2], 0.0)
    assert np.linalg.norm(sim.positions[0] - start) > 0.1
    sim.clear_control_override()
    sim.step(10_000)
    assert sim.record().final_error < 1e-3


@pytest.mark.parametrize("plant", ["ideal", "mujoco", "python"])
def test_a_pushed_robot_returns_to_the_equilibrium(plant):
    plants = {"ideal": lambda: IdealPlant(8, 2), "mujoco": lambda: MuJoCoPlant.build(8, 2, timestep_s=DT),
              "python": lambda: PythonPlant(8, 2)}
    sim = Simulation(**coverage(scheme=DynamicEvent(), duration_s=80.0, plant=plants[plant]()))
    sim.step(4000)
    settled = sim.error
    assert settled < 1e-2
    before = sim.positions.copy()
    sim.push(4, [0.6, -0.4])
    np.testing.assert_allclose(sim.positions - before, [[0, 0]] * 4 + [[0.6, -0.4]] + [[0, 0]] * 3, atol=1e-12)
    assert sim.error > 0.5
    sim.step(4000)
    assert sim.error < max(settled, 1e-3)
    rec = sim.record()
    peak = rec.errors[rec.times_s > 40].max()
    assert peak > 0.5 and rec.final_error < 1e-2


def test_mujoco_c_step_equals_the_bindings():
    """The compiled C call on c_step_handles against mujoco.mj_step through the bindings."""
    game = CoverageGame.demo()
    a = MuJoCoPlant.build(8, 2, timestep_s=DT / 2)
    handles = c_step_handles(a.model, a.data)
    assert all(isinstance(h, int) and h > 0 for h in handles)

    class Bindings(MuJoCoPlant):  # overrides step(): the loop must go through the hook
        def step(self, dt):
            super().step(dt)

    b = Bindings(a.scene)
    kw = dict(k=3, alpha=3, scheme=DynamicEvent(), duration_s=5, dt_s=DT)
    ra, rb = simulate(game, graphs.ring(8), plant=a, **kw), simulate(game, graphs.ring(8), plant=b, **kw)
    assert ra.meta["python_hooks"] == {} and "overrides step()" in rb.meta["python_hooks"]["plant"]
    same_record(ra, rb)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    assert a.data.time == pytest.approx(5.0) and b.data.time == pytest.approx(5.0)


def test_same_inputs_same_bits(paper_game, ring5):
    kw = dict(k=4, alpha=5, scheme=DynamicEvent(), duration_s=10, dt_s=DT,
              faults=Faults(loss=0.2, delay_steps=(0, 3), seed=7))
    same_record(simulate(paper_game, ring5, **kw), simulate(paper_game, ring5, **kw))


def test_progress_is_reported(paper_game, ring5):
    seen = []
    simulate(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=10, dt_s=DT,
             progress=lambda s, n: seen.append((s, n)))
    assert 50 <= len(seen) <= 110 and seen[-1] == (1000, 1000)
    assert [s for s, _ in seen] == sorted(s for s, _ in seen)


@pytest.mark.parametrize("kw,field", [
    ({"scheme": "event"}, "scheme"), ({"scheme": None}, "scheme"), ({"graph": None}, "graph"),
    ({"record_every": 0}, "record_every"), ({"estimates": "fast"}, "estimates"), ({"colour": 1}, "colour"),
    ({"duration_s": "15"}, "duration_s"), ({"dt_s": -1}, "dt_s"), ({"estimate_frames": 0}, "estimate_frames"),
    ({"estimate_frames": -5}, "estimate_frames"), ({"estimate_frames": 2.5}, "estimate_frames")])
def test_bad_arguments_name_the_argument(paper_game, ring5, kw, field):
    args = dict(game=paper_game, graph=ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=1, dt_s=DT) | kw
    with pytest.raises(ParameterError, match=field):
        Simulation(**args)


def test_bad_steering_names_the_argument(paper_game, ring5):
    sim = Simulation(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=1, dt_s=DT)
    for call, field in ((lambda: sim.step(-1), "n_steps"), (lambda: sim.push(7, [1.0]), "agent"),
                        (lambda: sim.push(0, [1.0, 2.0]), "displacement"),
                        (lambda: sim.set_control_override([0, 9], 0.0), "agents"),
                        (lambda: sim.set_control_override(0, np.nan), "u")):
        with pytest.raises(ParameterError, match=field):
            call()


def test_a_run_too_large_to_record_is_refused_before_allocating(paper_game, ring5):
    """1e12 steps would need TiB of records: a ParameterError naming record_every, not a MemoryError."""
    with pytest.raises(ParameterError, match=r"record_every: expected a run whose records fit in 8 GiB \(it would "
                                              r"need .* GiB for 1000000000000 steps; record_every >= \d+ makes it fit"):
        Simulation(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=1e10, dt_s=DT)
    fit = Simulation(paper_game, ring5, k=4, alpha=5, scheme=DynamicEvent(), duration_s=1e6, dt_s=DT,
                     record_every=1000, estimate_frames=10)  # 1e8 steps, decimated: fits
    assert fit.n_steps == 10**8


def test_cached_machine_code_is_dropped_when_any_compiled_source_changes(tmp_path):
    """numba checks a cache against its own file only; the loop's driver carries the phases' code."""
    from robots_nash.model.compiled import COMPILED_PACKAGES, clear_stale_caches

    for sub in COMPILED_PACKAGES:
        (tmp_path / sub / "__pycache__").mkdir(parents=True)
        (tmp_path / sub / "code.py").write_text(f"from ..model.compiled import njit  # {sub}\n")
    (tmp_path / "model" / "theory.py").write_text("# no compiled code imports it\n")
    cached = [tmp_path / "sim" / "__pycache__" / "loop.advance-1.py311.nbi",
              tmp_path / "sim" / "__pycache__" / "loop.advance-1.py311.1.nbc"]
    for f in cached:
        f.write_bytes(b"machine code")
    assert clear_stale_caches(tmp_path)  # no digest yet: the caches may be stale
    assert not any(f.exists() for f in cached)
    for f in cached:
        f.write_bytes(b"machine code")
    assert not clear_stale_caches(tmp_path) and all(f.exists() for f in cached)  # nothing changed: kept
    (tmp_path / "model" / "theory.py").write_text("# edited, and no compiled code reads it\n")
    assert not clear_stale_caches(tmp_path) and all(f.exists() for f in cached)
    (tmp_path / "sim" / "code.py").write_text("from ..model.compiled import njit  # edited: the phases changed\n")
    assert clear_stale_caches(tmp_path) and not any(f.exists() for f in cached)
    assert (tmp_path / "sim" / "code.py").exists()  # only the caches go
