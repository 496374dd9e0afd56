"""Graphs that change during a run (robots_nash.model.topology) in the one loop.

Against the plain loop of tests/reference_topology.py (which rebuilds the graph from the positions
each step and runs the paper's equations), against fixed graphs that must give the same run, and
against what the theory report must say, recomputed from the recorded positions.
"""
import functools

import networkx as nx
import numpy as np
import pytest
from reference_topology import failure_rule, proximity_rule, reference_changing, switching_rule

from robots_nash import graphs
from robots_nash.errors import ParameterError
from robots_nash.model.communication import Scheme, make_scheme
from robots_nash.model.games import CournotGame, CoverageGame
from robots_nash.model.network import Faults
from robots_nash.model.topology import LinkFailure, Proximity, Switching
from robots_nash.sim.simulation import Simulation

DT = 0.01


def coverage(N, seed, spread=1.5, kappa=0.3):
    rng = np.random.default_rng(seed)
    return CoverageGame(rng.uniform(-1, 1, (N, 2)), 0.2, 1.0, kappa, x0=rng.uniform(-spread, spread, (N, 2)))


def run(game, graph, scheme="event", T=4.0, period_s=0.1, **kw):
    sim = Simulation(game, graph, k=4.0, alpha=5.0, scheme=make_scheme(scheme, period_s=period_s)
                     if isinstance(scheme, str) else scheme, duration_s=T, dt_s=DT, **kw)
    sim.run()
    return sim, sim.record()


def events_of(rec):
    return sorted(zip((rec.events.times_s / DT).round().astype(int).tolist(), rec.events.agents.tolist()))


CASES = {
    "proximity": (8, 1, lambda g: proximity_rule(1.2), lambda N: Proximity(N, 1.2)),
    "hysteresis": (8, 1, lambda g: proximity_rule(1.0, 1.3), lambda N: Proximity(N, 1.0, 1.3)),
    "every-3": (8, 2, lambda g: proximity_rule(1.1, 1.2, every=3), lambda N: Proximity(N, 1.1, 1.2, update_every=3)),
    "switching": (8, 3, lambda g: switching_rule([graphs.ring(8).A, graphs.path(8).A, graphs.star(8).A], [30, 17, 9]),
                  lambda N: Switching([graphs.ring(8), graphs.path(8), graphs.star(8)], [0.3, 0.17, 0.09])),
    "failure": (8, 4, lambda g: failure_rule(graphs.complete(8).A, 0.4, 0.2, DT, 11),
                lambda N: LinkFailure(graphs.complete(8), 0.4, 0.2, seed=11)),
}


@functools.cache
def reference(name, scheme, T):
    N, seed, make_rule, _ = CASES[name]
    game = coverage(N, seed)
    rule, initial = make_rule(game)
    return reference_changing(game, rule, initial, k=4.0, alpha=5.0, scheme=scheme, duration_s=T, dt_s=DT,
                              x0=game.default_x0(), period_s=0.1)


@pytest.mark.parametrize("scheme", ["event", "periodic", "static"])
@pytest.mark.parametrize("name", list(CASES))
def test_changing_graphs_match_the_reference(name, scheme):
    """Trajectories to 1e-9 and event logs (handshakes included) exactly; the edge sets of every step."""
    T = 3.0
    N, seed, _, make_topology = CASES[name]
    traj, ref_events, ref_graphs, ref_handshakes = reference(name, scheme, T)
    sim, rec = run(coverage(N, seed), make_topology(N), scheme, T)
    np.testing.assert_allclose(rec.positions, traj, atol=1e-9, rtol=0)
    assert events_of(rec) == sorted(ref_events)
    assert rec.topology.handshakes == ref_handshakes
    changes = sum(1 for a, b in zip(ref_graphs, ref_graphs[1:]) if not np.array_equal(a, b))
    assert rec.topology.graph_changes == changes > 0
    for s in range(0, len(ref_graphs), 7):
        A = ref_graphs[s]
        want = np.argwhere(np.triu(A) > 0)
        np.testing.assert_array_equal(rec.topology.edges_at(s * DT), want)


@pytest.mark.slow
def test_lazy_store_follows_a_changing_graph():
    """N = 40, lazy store (re-anchored at every change) against the reference."""
    N = 40
    game = coverage(N, 7, spread=2.5)
    rule, initial = proximity_rule(1.0, 1.2)
    traj, ref_events, _, _ = reference_changing(game, rule, initial, k=4.0, alpha=5.0, scheme="event",
                                                duration_s=1.5, dt_s=DT, x0=game.default_x0())
    sim, rec = run(game, Proximity(N, 1.0, 1.2), "event", 1.5, estimates="lazy")
    assert rec.meta["estimates"] == "lazy"
    assert rec.topology.graph_changes > 3
    np.testing.assert_allclose(rec.positions, traj, atol=1e-9, rtol=0)
    assert events_of(rec) == sorted(ref_events)


def test_handshakes_alone_when_the_scheme_never_broadcasts():
    """A Python scheme (the hook path) that never broadcasts: the only events are the handshakes."""

    class Never(Scheme):
        name = "never"

        def decide(self, step, err2, net):
            return None

    N, seed = 8, 1
    traj, ref_events, _, ref_handshakes = reference("hysteresis", "never", 3.0)
    sim, rec = run(coverage(N, seed), Proximity(N, 1.0, 1.3), Never(), 3.0)
    assert rec.meta["python_hooks"]["scheme"]
    assert events_of(rec) == sorted(ref_events) and len(ref_events) == ref_handshakes > 0
    np.testing.assert_allclose(rec.positions, traj, atol=1e-9, rtol=0)


def test_growing_the_edge_arrays_and_the_log_changes_nothing():
    """A sparse start that becomes complete (the edge arrays grow) and a link log past its first
    capacity (1024 changes) give the reference's run."""
    N = 12
    rng = np.random.default_rng(3)
    game = CoverageGame(np.zeros((N, 2)) + rng.normal(0, 0.01, (N, 2)), 0.2, 1.0, 2.0,
                        x0=np.stack([np.linspace(-3, 3, N), np.zeros(N)], axis=1))
    rule, initial = proximity_rule(0.6)
    traj, ref_events, _, _ = reference_changing(game, rule, initial, k=4.0, alpha=5.0, scheme="event",
                                                duration_s=4.0, dt_s=DT, x0=game.default_x0())
    sim, rec = run(game, Proximity(N, 0.6), "event", 4.0)
    assert sim._topo.pi.size > 48 and rec.topology.segments()[-1][2].size == N * (N - 1) // 2
    np.testing.assert_allclose(rec.positions, traj, atol=1e-9, rtol=0)
    assert events_of(rec) == sorted(ref_events)
    base = graphs.complete(8)
    rule, initial = failure_rule(base.A, 0.05, 0.05, DT, 2)
    game = coverage(8, 4)
    traj, ref_events, _, _ = reference_changing(game, rule, initial, k=4.0, alpha=5.0, scheme="event",
                                                duration_s=2.5, dt_s=DT, x0=game.default_x0())
    sim, rec = run(game, LinkFailure(base, 0.05, 0.05, seed=2), "event", 2.5)
    assert rec.topology.steps.size > 1024
    np.testing.assert_allclose(rec.positions, traj, atol=1e-9, rtol=0)
    assert events_of(rec) == sorted(ref_events)


@pytest.mark.parametrize("scheme", ["event", "periodic", "continuous"])
def test_a_huge_radius_is_the_complete_graph(scheme):
    game = coverage(8, 5)
    _, a = run(game, graphs.complete(8), scheme)
    _, b = run(game, Proximity(8, 1e6), scheme)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
    assert np.array_equal(a.events.agents, b.events.agents) and np.array_equal(a.events.times_s, b.events.times_s)
    assert b.topology.graph_changes == 0 and b.topology.summary()["min_lambda2"] == pytest.approx(8.0)


def test_switching_between_copies_of_one_graph_is_that_graph():
    game = coverage(8, 6)
    _, a = run(game, graphs.ring(8))
    _, b = run(game, Switching([graphs.ring(8), graphs.ring(8)], [0.05, 0.02]))
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.events.agents, b.events.agents)
    assert np.array_equal(a.events.times_s, b.events.times_s) and b.topology.graph_changes == 0


def test_chunked_stepping_is_one_long_call_on_a_changing_graph():
    game = coverage(8, 1)
    one = Simulation(game, Proximity(8, 1.0, 1.3), k=4.0, alpha=5.0, scheme=make_scheme("event"), duration_s=37.0,
                     dt_s=DT)
    one.step(3700)
    chunks = Simulation(game, Proximity(8, 1.0, 1.3), k=4.0, alpha=5.0, scheme=make_scheme("event"),
                        duration_s=37.0, dt_s=DT)
    for q in range(100):
        chunks.step_to_control(36) if q % 2 else chunks.step(37)
        if q % 2:
            chunks.step(1)
    a, b = one.record(), chunks.record()
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.events.agents, b.events.agents)
    assert np.array_equal(a.topology.steps, b.topology.steps) and a.topology.graph_changes > 0


def test_eq_der_follows_the_current_degrees():
    """m_i^2 = beta1 + beta2 + 2 d_i(s), with beta1, beta2 of the graph at t = 0."""
    game = coverage(8, 1)
    sim = Simulation(game, Proximity(8, 1.0, 1.3), k=4.0, alpha=5.0, scheme=make_scheme("event"), duration_s=3.0,
                     dt_s=DT)
    g0 = sim.graph
    base = 5.0 * g0.norm_RL / 4.0 + (5.0 - 1.0) * 4.0 * g0.norm_L / 2.0
    seen = set()
    for _ in range(30):
        sim.step(10)
        E = sim.current_edges
        deg = np.bincount(E.ravel(), minlength=8)
        np.testing.assert_allclose(sim._scheme_form.m2, base + 2.0 * deg, rtol=1e-15, atol=0)
        seen.add(tuple(deg))
    assert len(seen) > 1


def oscillating_pair(drop):
    """Robot 1 oscillates across radius 1 m from robot 0 (amplitude 0.02 m, 0.5 s period)."""
    game = CoverageGame(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.0, 0.0, 0.0, x0=np.array([[0.0, 0.0], [1.0, 0.0]]))
    w = 2 * np.pi / 0.5
    sim = Simulation(game, Proximity(2, 1.0, drop), k=4.0, alpha=5.0, scheme=make_scheme("event"), duration_s=5.0,
                     dt_s=DT, v0=np.array([[0.0, 0.0], [0.02 * w, 0.0]]))
    while not sim.finished:
        t = sim.time_s + 0.5 * DT
        sim.set_control_override([0, 1], np.array([[0.0, 0.0], [-0.02 * w * w * np.sin(w * t), 0.0]]))
        sim.step(1)
    rec = sim.record()
    d = np.linalg.norm(rec.positions[:, 1] - rec.positions[:, 0], axis=1)
    return rec, d


def test_hysteresis_suppresses_link_chattering():
    plain, d = oscillating_pair(None)
    linked, flips = d[0] <= 1.0, 0  # the independent count: the rule replayed on the recorded distances
    for s in range(1, len(d)):
        now = d[s] <= 1.0
        flips += now != linked
        linked = now
    assert plain.topology.steps.size == flips >= 15  # about two toggles per period
    band, d2 = oscillating_pair(1.05)
    assert d2.max() < 1.05 and band.topology.steps.size <= 1


def test_the_disconnection_report_on_a_team_that_splits():
    """Two groups whose targets are 4 m apart, radius 1.5 m: components, edges, lambda_2 and the
    disconnected time recomputed from the recorded positions (hysteresis replayed)."""
    rng = np.random.default_rng(2)
    N = 8
    targets = np.concatenate([rng.normal([-2, 0], 0.3, (4, 2)), rng.normal([2, 0], 0.3, (4, 2))])
    game = CoverageGame(targets, 0.2, 1.0, 0.05, x0=rng.normal(0, 0.4, (N, 2)))
    sim, rec = run(game, Proximity(N, 1.5, 1.6), T=6.0)
    A = None
    comps, edges, lam = [], [], []
    for x in rec.positions:
        G = nx.Graph()
        G.add_nodes_from(range(N))
        for i in range(N):
            for j in range(i + 1, N):
                d = np.linalg.norm(x[i] - x[j])
                if d <= (1.6 if A is not None and A.has_edge(i, j) else 1.5):
                    G.add_edge(i, j)
        A = G
        comps.append(nx.number_connected_components(G))
        edges.append(G.number_of_edges())
        lam.append(np.sort(np.linalg.eigvalsh(nx.laplacian_matrix(G).toarray().astype(float)))[1])
    series = rec.topology.series(rec.times_s)
    np.testing.assert_array_equal(series["components"], comps)
    np.testing.assert_array_equal(series["n_edges"], edges)
    ok = np.isfinite(series["lambda2"])
    np.testing.assert_allclose(series["lambda2"][ok], np.array(lam)[ok], atol=1e-9)
    summary = rec.topology.summary(1.0)
    assert max(comps) >= 2 and summary["ever_disconnected"]
    assert summary["disconnected_s"] == pytest.approx(DT * sum(c > 1 for c in comps[1:]), abs=1.5 * DT)
    assert summary["min_lambda2"] == 0.0 and not summary["union_always_connected"]


def test_bad_topologies_are_refused_with_the_field_named():
    with pytest.raises(ParameterError, match="radius_m"):
        Proximity(4, -1.0)
    with pytest.raises(ParameterError, match="drop_radius_m"):
        Proximity(4, 1.0, 0.5)
    with pytest.raises(ParameterError, match="graphs"):
        Switching([], [])
    with pytest.raises(ParameterError, match="dwell_s"):
        Switching([graphs.ring(4)], [0.0])
    with pytest.raises(ParameterError, match="mean_up_s"):
        LinkFailure(graphs.ring(4), 0.0, 1.0)
    with pytest.raises(ParameterError, match="graph.kind: expected a planar game .* for a proximity graph"):
        Simulation(CournotGame.paper(), Proximity(5, 1.0), k=4.0, alpha=5.0, scheme=make_scheme("event"),
                   duration_s=1.0, dt_s=DT)
    with pytest.raises(ParameterError, match="faults"):
        Simulation(coverage(4, 1), Proximity(4, 1.0), k=4.0, alpha=5.0, scheme=make_scheme("event"),
                   duration_s=1.0, dt_s=DT, faults=Faults(loss=0.1))


def test_proximity_measures_metres_on_the_mujoco_plant():
    """Scale 2 m per strategy unit: links follow the robots' qpos distances in metres (<= 2.0 m here,
    i.e. 1 strategy unit), replayed independently from the recorded strategies."""
    from robots_nash.physics.mujoco_plant import MuJoCoPlant

    N = 8
    game = coverage(N, 1)
    plant = MuJoCoPlant.build(N, 2, timestep_s=DT, targets=game.targets, scale=2.0, offset=(0.5, -0.25))
    sim, rec = run(game, Proximity(N, 2.0, 2.4), T=2.0, plant=plant)
    P = rec.positions * 2.0 + np.array([0.5, -0.25])
    linked = set()
    for s, x in enumerate(P):
        now = set()
        for i in range(N):
            for j in range(i + 1, N):
                d2 = ((x[i] - x[j]) ** 2).sum()
                if d2 <= (2.4 ** 2 if (i, j) in linked and s > 0 else 2.0 ** 2):
                    now.add((i, j))
        linked = now
        if s % 10 == 0:
            assert {tuple(e) for e in rec.topology.edges_at(s * DT).tolist()} == now
    assert rec.topology.graph_changes > 0


def test_a_disconnected_snapshot_has_lambda2_zero_and_no_theorem():
    from robots_nash.errors import AssumptionError
    from robots_nash.model.theory import theory_report

    g = graphs.from_edges(6, [[0, 1], [1, 2], [3, 4], [4, 5]], "two paths", connected=False)
    assert g.lambda2 == 0.0 and g.n_components == 2
    with pytest.raises(AssumptionError, match="disconnected"):
        theory_report(coverage(6, 1), g, 3.0, 3.0)
    with pytest.raises(Exception, match="not connected"):
        graphs.from_edges(6, [[0, 1], [1, 2], [3, 4], [4, 5]], "two paths")


@pytest.mark.slow
def test_the_cell_scan_finds_every_pair_an_all_pairs_scan_finds():
    """The proximity search's Verlet list (``pairs_within``: a cell list and its 3 x 3 scan) against numpy's
    all-pairs distances: clusters, a far outlier (the cells grow to fit their cap), coincident points; the
    forward scan (``cell_column`` after a point's position) meets each such pair exactly once."""
    from robots_nash.model.cells import cell_column, cell_list, pairs_within

    rng = np.random.default_rng(4)
    for N, reach in ((40, 0.7), (200, 0.3)):
        P = np.concatenate([rng.normal(scale=0.5, size=(N - 1, 2)), [[30.0, -25.0]]])
        P[5] = P[2]
        d2 = ((P[:, None] - P[None]) ** 2).sum(-1)
        i, j = np.nonzero(np.triu(d2 <= reach ** 2, 1))
        want = np.stack([i, j], axis=1)  # row-major: sorted by (i, j)
        cell, order, start = (np.zeros(n, dtype=np.int64) for n in (N, N, 2 * N + 17))
        vi, vj = np.zeros(N * N, dtype=np.int64), np.zeros(N * N, dtype=np.int64)
        m = pairs_within(P, reach ** 2, cell, start, order, vi, vj)
        np.testing.assert_array_equal(np.stack([vi[:m], vj[:m]], axis=1), want)
        assert pairs_within(P, reach ** 2, cell, start, order, vi[:m - 1], vj[:m - 1]) == -1  # over capacity
        nx, ny, _ = cell_list(P, reach, start.size - 1, cell, start, order)
        assert nx * ny > 1
        met = []
        for t in range(N):
            for col in range(3):
                s0, s1 = cell_column(cell[order[t]] // ny, cell[order[t]] % ny, col, nx, ny, start, t)
                met += [tuple(sorted((order[t], order[s]))) for s in range(s0, s1)
                        if d2[order[t], order[s]] <= reach ** 2]
        assert sorted(met) == [tuple(p) for p in want]
    P[0, 0] = np.nan  # a non-finite position: no pairs
    assert pairs_within(P, 1.0, cell, start, order, vi, vj) == 0


def test_a_topology_of_your_own_that_reads_planar_positions_needs_a_planar_game():
    """The check reads the topology's ``planar`` flag, not its name: a kind of the user's own is held to it."""

    class Beacon(Proximity):
        name = "beacon"

    with pytest.raises(ParameterError, match="for a beacon graph"):
        Simulation(CournotGame.paper(), Beacon(5, 1.0), k=4.0, alpha=5.0, scheme=make_scheme("event"),
                   duration_s=1.0, dt_s=DT)
