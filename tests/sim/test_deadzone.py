"""The estimate deadzone (``rule.estimate_deadzone``): against the plain reference loop, and what it promises.

Promised (README, "Estimate deadzone"): agent i's estimates of the others stand still while
``||S_i C_i||_inf < epsilon`` (every entry); broadcasts then (nearly) stop once the team settles;
the strategies end near the NE, closer for a smaller epsilon; epsilon = 0 is the paper's eq. ``dsur`` bit for bit.
"""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from reference_loop import reference_run

from robots_nash import graphs, solve_nash
from robots_nash.errors import ParameterError
from robots_nash.model.communication import make_scheme
from robots_nash.model.games import CoverageGame
from robots_nash.sim.simulation import Simulation, simulate

ROOT = Path(__file__).resolve().parents[2]
T = 40.0


def events_of(rec):
    return sorted(zip((rec.events.times_s / 0.01).round().astype(int).tolist(), rec.events.agents.tolist()))


@pytest.mark.parametrize("store", ["eager", "lazy"])
@pytest.mark.parametrize("scheme", ["event", "periodic", "continuous"])
def test_deadzone_matches_reference(scheme, store):
    """Trajectories to 1e-9 and identical event logs, with the deadzone acting (epsilon = 0.03)."""
    game, graph = CoverageGame.demo(), graphs.ring(8)
    ref, ref_events = reference_run(game, graph, k=3.0, alpha=3.0, scheme=scheme, period_s=0.1, duration_s=12.0,
                                    dt_s=0.01, estimate_deadzone=0.03)[:2]
    rec = simulate(game, graph, k=3.0, alpha=3.0, scheme=make_scheme(scheme, period_s=0.1), duration_s=12.0,
                   dt_s=0.01, estimates=store, estimate_deadzone=0.03)
    assert rec.meta["estimates"] == store and rec.meta["estimate_deadzone"] == 0.03
    np.testing.assert_allclose(rec.positions, ref, atol=1e-9, rtol=0)
    if scheme == "event":
        assert events_of(rec) == sorted(ref_events)
    # and it did act: without it the trajectory is another one
    plain = simulate(game, graph, k=3.0, alpha=3.0, scheme=make_scheme(scheme, period_s=0.1), duration_s=12.0,
                     dt_s=0.01, estimates=store)
    assert np.abs(plain.positions - rec.positions).max() > 1e-4


def test_estimates_stand_still_inside_the_deadzone():
    """Step by step: a row with ||S_i C_i||_inf below epsilon does not move; others move by -alpha dt S_i C_i."""
    game, graph = CoverageGame.demo(), graphs.ring(8)
    eps = 0.05
    sim = Simulation(game, graph, k=3.0, alpha=3.0, scheme=make_scheme("event"), duration_s=40.0, dt_s=0.01,
                     estimates="eager", estimate_deadzone=eps)
    N, n = game.n_agents, game.dim
    still = moving = 0
    for _ in range(1500):
        X0 = np.array(sim.estimates)
        sim.step(1)  # this instant's broadcasts, then the estimates move along the consensus terms they left
        X1, C = np.array(sim.estimates), np.array(sim._net.C).reshape(N, N, n)
        for i in range(N):
            others = [j for j in range(N) if j != i]
            norm = np.abs(C[i, others]).max()
            if norm < eps:
                still += 1
                np.testing.assert_array_equal(X1[i, others], X0[i, others])
            else:
                moving += 1
                np.testing.assert_allclose(X1[i, others], X0[i, others] - 0.01 * 3.0 * C[i, others], atol=1e-12)
    assert still > 1000 and moving > 1000  # both branches were exercised


def test_broadcasts_stop_and_the_error_shrinks_with_epsilon():
    game, graph = CoverageGame.demo(), graphs.ring(8)
    finals, last = [], []
    ne = solve_nash(game).x  # separately solved NE
    for eps in (0.0, 0.003, 0.03):
        rec = simulate(game, graph, k=3.0, alpha=3.0, scheme=make_scheme("event"), duration_s=T, dt_s=0.01,
                       estimate_deadzone=eps, nash_equilibrium=ne)
        last.append(int(np.sum(rec.events.times_s > 0.75 * T)))
        finals.append(rec.errors[-1])
    assert last[0] > 100          # the paper's trigger keeps broadcasting at the same rate (about 3 / agent / s)
    assert last[1] <= 0.1 * last[0] and last[2] <= 0.1 * last[0]   # with the deadzone, at most a tenth of that
    assert finals[0] < finals[1] < finals[2] < 0.2   # near the NE, closer for a smaller epsilon


def test_zero_is_the_paper_rule_bit_for_bit():
    game, graph = CoverageGame.demo(), graphs.ring(8)
    kw = dict(k=3.0, alpha=3.0, duration_s=5.0, dt_s=0.01, estimates="lazy")
    a = simulate(game, graph, scheme=make_scheme("event"), **kw)
    b = simulate(game, graph, scheme=make_scheme("event"), estimate_deadzone=0.0, **kw)
    assert a.positions.tobytes() == b.positions.tobytes() and events_of(a) == events_of(b)
    assert "estimate_deadzone" not in a.meta and "estimate_deadzone" not in b.meta


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "0.1", True])
def test_bad_deadzone_is_refused(bad):
    with pytest.raises(ParameterError, match="estimate_deadzone"):
        Simulation(CoverageGame.demo(), graphs.ring(8), k=3.0, alpha=3.0, scheme=make_scheme("event"),
                   duration_s=1.0, dt_s=0.01, estimate_deadzone=bad)


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True)


@pytest.mark.slow
def test_scenario_field(tmp_path):
    """``rule.estimate_deadzone``: a bad value names the field and writes nothing; a good one warns and is recorded."""
    src = ROOT / "scenarios" / "coverage.toml"
    out = tmp_path / "out"
    r = cli("run", src, "--out", out, "--set", "rule.estimate_deadzone=-1", "--no-video", cwd=tmp_path)
    assert r.returncode == 2 and "rule.estimate_deadzone" in r.stderr and not out.exists()
    r = cli("run", src, "--out", out, "--set", "rule.estimate_deadzone=0.01", "--set", "simulation.duration_s=2",
            "--set", "simulation.plant='ideal'", "--no-video", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "rule.estimate_deadzone = 0.01 > 0 is not the paper's eq. dsur" in r.stderr
    assert '"estimate_deadzone": 0.01' in (out / "summary.json").read_text()
