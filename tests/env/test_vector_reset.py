"""A team restarted in place (:mod:`robots_nash.env.restart`) is the team a full ``Simulation.reset`` gives.

Independent check: the same batch with ``in_place = False`` (every start a full reset of the
Simulation, the single environment's path), stepped with the same seeds and actions; every array
the loop writes, every observation, reward and info must agree bit for bit.
"""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
from robots_nash.app.config.setup import load_setup  # noqa: E402
from robots_nash.env import vector_env  # noqa: E402
from robots_nash.env.restart import live_forms, team_start  # noqa: E402
from robots_nash.sim.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
COVERAGE = ROOT / "scenarios" / "coverage.toml"


def arrays(sim) -> list[np.ndarray]:
    """Every array of the team's loop state (the forms a reset builds, the record written so far)."""
    out = []
    for f in live_forms(sim):
        out += [f] if isinstance(f, np.ndarray) else [a for a in f if isinstance(a, np.ndarray)]
    s = sim.step_index
    return out + [sim._rec.pos[:s // sim._par.record_every + 1], sim.x0, sim.scheme.eta]


def assert_same(a, b, what):
    if isinstance(a, tuple):
        assert len(a) == len(b), what
        for k, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{what}[{k}]")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), what
        for k in a:
            assert_same(a[k], b[k], f"{what}[{k}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        for k, (x, y) in enumerate(zip(a, b)):
            assert (x is None) == (y is None), what
            if x is not None:
                np.testing.assert_array_equal(x, y, err_msg=f"{what}[{k}]")
    else:
        np.testing.assert_array_equal(a, b, err_msg=what)


@pytest.mark.slow  # run alone it loads the batch driver first (about 12 s; under a second after the vector tests)
@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_a_team_restarted_in_place_equals_a_full_reset_bit_for_bit(plant):
    setup = load_setup(COVERAGE, [f"simulation.plant=\"{plant}\"", "simulation.duration_s=0.05"])  # 5 steps
    fast, full = vector_env(setup, 3), vector_env(setup, 3)
    full.in_place = False
    assert_same(fast.reset(seed=4), full.reset(seed=4), "reset")
    nets = [fast.simulation(b)._net for b in range(3)]
    assert all(fast._starts[b] is not None for b in range(3)), "no team of this plant restarts in place"
    rng = np.random.default_rng(1)
    for k in range(13):  # two autoresets of every team
        a = rng.uniform(-1, 1, fast.action_space.shape)
        assert_same(fast.step(a), full.step(a), f"step {k}")
        for b in range(3):
            for x, y in zip(arrays(fast.simulation(b)), arrays(full.simulation(b))):
                np.testing.assert_array_equal(x, y, err_msg=f"step {k} team {b}")
    # the restarts were in place: the fast batch kept its teams' networks, the full one built new ones
    assert all(fast.simulation(b)._net is nets[b] for b in range(3))
    assert not any(full.simulation(b)._net is fast.simulation(b)._net for b in range(3))


def test_a_team_that_a_restart_cannot_reproduce_is_reset_in_full():
    s = load_setup(COVERAGE, ["simulation.plant=\"ideal\"", "simulation.duration_s=0.05"])
    lazy = Simulation(s.game, s.graph, k=1.0, alpha=2.0, scheme=s.make_scheme(None), duration_s=0.05, dt_s=0.01,
                      x0=s.x0, estimates="lazy")
    assert team_start(lazy) is None  # the lazy store's moments depend on x0 through its rebase
    eager = s.simulation()
    start = team_start(eager)
    assert start is not None and start.fits(eager)
    eager.reset(x0=eager.x0)  # a full reset builds new forms: the start no longer fits them
    assert not start.fits(eager)
