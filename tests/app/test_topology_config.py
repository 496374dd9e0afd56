"""Scenario files with graphs that change (``[graph] kind = "proximity"`` / ``"switching"``,
``[graph.link_failure]``): field errors, the outputs, and the disconnection report checked
against the graph rebuilt independently from the recorded positions (scipy's cKDTree)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from robots_nash.app.cli import EXIT_INVALID, EXIT_OK, main
from robots_nash.app.config import load_setup
from robots_nash.app.outputs import output_batch
from robots_nash.model.topology import LinkFailure, Proximity, Switching

ROOT = Path(__file__).resolve().parents[2]
PROX = ROOT / "scenarios" / "coverage_proximity.toml"
SPLIT = ROOT / "scenarios" / "coverage_proximity_split.toml"
COURNOT = ROOT / "scenarios" / "cournot_paper.toml"
COVERAGE = ROOT / "scenarios" / "coverage.toml"


# ---- bad input: exit 2, the field named, nothing written ---------------------------------------------
BAD = [
    (PROX, ["graph.radius_m=-1"], "graph.radius_m: expected > 0"),
    (PROX, ["graph.radius_m=inf"], "graph.radius_m"),
    (PROX, ["graph.drop_radius_m=1.0"], "graph.drop_radius_m: expected >= graph.radius_m = 1.2"),
    (PROX, ["graph.update_every=0"], "graph.update_every"),
    (PROX, ["graph={kind = 'switching', graphs = []}"], "graph.graphs: expected a non-empty list"),
    (PROX, ["graph={kind = 'switching', graphs = [{kind = 'ring', n = 8, dwell_s = 0.0}]}"],
     "graph.graphs.0.dwell_s: expected > 0"),
    (PROX, ["graph={kind = 'switching', graphs = [{kind = 'ring', n = 8, dwell_s = 1.0}, "
            "{kind = 'ring', n = 7, dwell_s = 1.0}]}"], "graph.graphs.1: expected 8 agents"),
    (PROX, ["graph={kind = 'switching', graphs = [{kind = 'directed_ring', n = 8, dwell_s = 1.0}]}"],
     "graph.graphs.0.kind: expected an undirected graph"),
    (PROX, ["graph={kind = 'switching', graphs = [{kind = 'hypercube', n = 8, dwell_s = 1.0}]}"],
     "graph.graphs.0.kind: expected one of 'ring'"),
    (COURNOT, ["graph={kind = 'proximity', radius_m = 1.0}"], "graph.kind: expected a planar game"),
    (PROX, ["faults.loss=0.1"], "faults: expected no faults"),
    (COVERAGE, ["graph={kind = 'directed_ring', n = 8, link_failure = {mean_up_s = 1.0, mean_down_s = 1.0}}"],
     "graph.link_failure: expected an undirected graph"),
    (COVERAGE, ["graph.link_failure={mean_up_s = 1.0, mean_down_s = -1.0}"], "graph.link_failure.mean_down_s"),
]


@pytest.mark.parametrize("scenario, sets, field", BAD)
def test_bad_changing_graph_is_exit_2_naming_the_field(tmp_path, capsys, scenario, sets, field):
    out = tmp_path / "out"
    argv = ["run", str(scenario), "--no-video", "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == EXIT_INVALID
    err = capsys.readouterr().err
    assert f"{scenario}: " in err and field in err and "(from --set)" in err
    assert not out.exists()  # nothing written, not even the directory


# ---- the config builds the model's objects --------------------------------------------------------
def test_config_builds_the_topologies():
    s = load_setup(PROX, ["simulation.plant='ideal'"])
    assert isinstance(s.topology, Proximity) and s.topology.n_agents == 8  # n from the game
    assert (s.topology.radius_m, s.topology.drop_radius_m, s.topology.update_every) == (1.2, 1.2, 1)
    # the t = 0 graph: every pair of the start positions within 1.2 m (a line 0.5 m apart: 2 neighbours each side)
    x0 = s.x0
    want = {tuple(p) for p in cKDTree(x0).query_pairs(1.2, output_type="ndarray")}
    got = {tuple(e) for e in s.graph.edges if e[0] < e[1]}
    assert got == want and len(want) == 7 + 6
    sw = load_setup(PROX, ["graph={kind = 'switching', union_window_s = 2.0, graphs = [{kind = 'ring', n = 8, "
                           "dwell_s = 2.0}, {kind = 'explicit', n = 8, edges = [[0, 1], [2, 3]], dwell_s = 1.0}]}"])
    assert isinstance(sw.topology, Switching) and sw.topology.dwell_s == [2.0, 1.0] and sw.union_window_s == 2.0
    assert sw.topology.graphs[1].lambda2 == pytest.approx(0.0, abs=1e-12)  # disconnected entries are allowed
    lf = load_setup(COVERAGE, ["graph.link_failure={mean_up_s = 2.0, mean_down_s = 0.5}", "simulation.seed=7"])
    assert isinstance(lf.topology, LinkFailure) and lf.topology.seed == 7  # the scenario seed by default
    assert load_setup(COVERAGE).topology is None


def test_proximity_uses_metres_and_a_disconnected_start_is_reported(capsys):
    """plant.scale = 2: the robots start 1 m apart, so a 0.6 m radius links nobody at t = 0; the theory
    report says Assumption 3 fails instead of failing itself."""
    sets = ["plant.scale=2.0", "plant.arena_half_size_m=5.2", "graph.radius_m=0.6"]
    s = load_setup(PROX, sets)
    assert s.graph.edges.size == 0
    sim = s.simulation()
    assert np.array_equal(sim.graph.A, s.graph.A)  # the loop's own t = 0 graph (MuJoCo qpos) is the same
    argv = ["check", str(PROX)]
    for x in sets:
        argv += ["--set", x]
    assert main(argv) == EXIT_OK
    out = capsys.readouterr().out
    assert "theory report is on the graph at t = 0" in out and "disconnected" in out
    assert "[FAIL] (A3)" in out


def test_switching_two_copies_of_the_ring_is_the_ring():
    sets = ["simulation.plant='ideal'", "simulation.duration_s=2.0"]
    ring = load_setup(COVERAGE, sets).run()
    sw = load_setup(COVERAGE, [*sets, "graph={kind = 'switching', graphs = [{kind = 'ring', n = 8, dwell_s = 0.3}, "
                                      "{kind = 'ring', n = 8, dwell_s = 0.5}]}"]).run()
    np.testing.assert_array_equal(ring.positions, sw.positions)
    np.testing.assert_array_equal(ring.events.agents, sw.events.agents)
    assert sw.topology.graph_changes == 0


# ---- the split scenario: outputs and the report rebuilt from the positions ------------------------------
def _components(N: int, pairs: set) -> int:
    ij = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)
    A = coo_array((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(N, N))
    return int(connected_components(A, directed=False)[0])


@pytest.fixture(scope="module")
def split_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("split")
    code = main(["run", str(SPLIT), "--no-video", "--out", str(out), "--set", "simulation.duration_s=8.0"])
    return code, out


def test_split_scenario_report_matches_the_positions(split_run, capsys):
    code, out = split_run
    assert code == EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    z = np.load(out / "trajectory.npz")
    P, times, dt = z["positions"], z["times"], float(z["dt_s"])
    assert np.allclose(np.diff(times), dt)  # every step recorded: the rule can be replayed step by step
    cfg = summary["scenario"]["graph"]
    r, drop = cfg["radius_m"], cfg["drop_radius_m"]
    N = P.shape[1]
    # replay the proximity rule on the recorded positions (plant.scale = 1, offset 0: metres = strategies):
    # a link forms within r, an existing one breaks beyond drop (hysteresis), evaluated at every step
    edges, comps, n_edges, changes = set(), [], [], 0
    for k in range(len(times)):
        tree = cKDTree(P[k])
        near = {tuple(p) for p in tree.query_pairs(r)}
        keep = {tuple(p) for p in tree.query_pairs(drop)} & edges
        changes += k > 0 and (near | keep) != edges
        edges = near | keep
        comps.append(_components(N, edges))
        n_edges.append(len(edges))
    comps, n_edges = np.array(comps), np.array(n_edges)
    np.testing.assert_array_equal(z["components"], comps)
    np.testing.assert_array_equal(z["n_edges"], n_edges)
    g = summary["graph"]
    assert g["ever_disconnected"] and g["max_components"] == comps.max() > 1
    assert g["disconnected_s"] == pytest.approx(dt * np.count_nonzero(comps[:-1] > 1)) and g["disconnected_s"] > 0
    assert g["min_lambda2"] == 0.0 and np.all(z["lambda2"][comps > 1] == 0.0)
    assert g["graph_changes"] == changes > 0
    # the link log replayed from the t = 0 pairs gives the final edge set
    cur = {(int(i), int(j)) for i, j in zip(z["topology_pairs0_i"], z["topology_pairs0_j"])}
    for i, j, w in zip(z["topology_i"], z["topology_j"], z["topology_weights"]):
        (cur.add if w > 0 else cur.discard)((int(i), int(j)))
    assert cur == edges
    # the warning: in summary.json and on stderr; the team did not reach the NE
    assert summary["warnings"] and "disconnected for" in summary["warnings"][0]
    assert summary["final_error"] > 0.05 and summary["time_to_1e-3"] is None
    assert "the graph at t = 0" in summary["theory_graph"]
    for key in ("union_window_s", "union_windows", "union_always_connected", "handshake_broadcasts"):
        assert key in g


def test_graph_png_is_drawn(split_run):
    _, out = split_run
    img = np.asarray(Image.open(out / "graph.png").convert("RGB")).astype(int)
    assert img.shape[0] > 400 and img.shape[1] > 600
    # the disconnected stretch is shaded red (light pink: R high, G and B lower, equal)
    pink = (img[..., 0] > 240) & (img[..., 1] < 235) & (img[..., 1] > 200) & (np.abs(img[..., 1] - img[..., 2]) < 6)
    assert pink.mean() > 0.05


@pytest.mark.slow
def test_a_fixed_graph_writes_no_graph_report(tmp_path):
    out = tmp_path / "ring"
    with output_batch(out, command="run") as batch:  # an earlier changing-graph run's figure
        batch.write_bytes("graph.png", b"stale")
    assert main(["run", str(COVERAGE), "--no-video", "--out", str(out), "--set", "simulation.duration_s=0.5",
                 "--set", "simulation.plant='ideal'"]) == EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    assert "graph" not in summary and "warnings" not in summary
    assert not (out / "graph.png").exists()
    assert "n_edges" not in np.load(out / "trajectory.npz").files


def test_sweep_rows_report_the_changing_graph():
    from robots_nash.app import sweep

    sets = ["simulation.plant='ideal'", "simulation.duration_s=3.0"]
    rows = [sweep.run_point(str(PROX), [*sets, f"graph.radius_m={r}"]) for r in (0.5, 3.0)]
    small, big = (r["graph"] for r in rows)
    assert small["ever_disconnected"] and small["disconnected_s"] > 0 and small["min_lambda2"] == 0.0
    assert not big["ever_disconnected"] and big["min_lambda2"] > 0
    md = sweep.to_markdown({"tol": 1e-3, "rows": rows, "periodic": [], "seeds": [], "sets": sets})
    assert "| graph changes | disconnected (s) | min lambda2 |" in md.splitlines()[0]
    assert md.splitlines()[2].endswith(f" {small['graph_changes']} | {small['disconnected_s']:.4g} | 0 |")
    ring = sweep.run_point(str(COVERAGE), sets)  # a fixed graph: no such columns, no 'graph' entry
    assert "graph" not in ring and "disconnected" not in sweep.to_markdown(
        {"tol": 1e-3, "rows": [ring], "periodic": [], "seeds": [], "sets": sets})
