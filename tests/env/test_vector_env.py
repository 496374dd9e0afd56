"""The vector environment and the defaults both environments share (normalised actions, seeded starts).

Independent checks: 64 single PettingZoo environments stepped one by one (the batch must equal
them bit for bit), ``Setup.run()`` of the scenario (the batched baseline reproduces it), the
double integrator's ``dv = u dt`` for the action scaling, and Gymnasium's own space checks.
"""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
from gymnasium.vector import AutoresetMode  # noqa: E402

from robots_nash.app.config.setup import load_setup  # noqa: E402
from robots_nash.env import (  # noqa: E402
    DEFAULT_MAX_ACCEL_M_S2,
    DEFAULT_RESET_SPREAD_M,
    NashSeekingPolicy,
    parallel_env,
    vector_env,
)
from robots_nash.errors import ParameterError  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
COVERAGE, COURNOT = ROOT / "scenarios" / "coverage.toml", ROOT / "scenarios" / "cournot_paper.toml"

IDEAL = ["simulation.plant=\"ideal\"", "simulation.duration_s=0.1"]  # 10 steps: autoresets within the test


@pytest.fixture(scope="module")
def setup():
    return load_setup(COVERAGE, IDEAL)


def flat(obs, env):
    return np.stack([obs[a] for a in env.possible_agents])


@pytest.mark.slow  # the first vector test compiles the batch driver (about 25 s of CPU)
def test_a_batch_of_64_equals_64_single_environments_bit_for_bit(setup):
    B = 64
    venv = vector_env(setup, B)
    singles = [parallel_env(setup, flatten=True) for _ in range(B)]
    obs, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(obs, np.stack([flat(e.reset(seed=11 + b)[0], e) for b, e in enumerate(singles)]))
    rng = np.random.default_rng(0)
    for k in range(23):  # two autoresets of every team
        a = rng.uniform(-1.5, 1.5, venv.action_space.shape)  # beyond the box too: both clip
        obs, rew, term, trunc, infos = venv.step(a)
        for b, e in enumerate(singles):
            o, r, t1, t2, _ = e.step({ag: a[b, i] for i, ag in enumerate(e.possible_agents)})
            want_r = [r[ag] for ag in e.possible_agents]
            np.testing.assert_array_equal(rew[b], want_r, err_msg=f"step {k} team {b}")
            assert list(trunc[b]) == [t2[ag] for ag in e.possible_agents] and not term[b].any()
            if not e.agents:
                np.testing.assert_array_equal(infos["final_obs"][b], flat(o, e))
                o, _ = e.reset()
            np.testing.assert_array_equal(obs[b], flat(o, e), err_msg=f"step {k} team {b}")


def test_autoreset_gives_the_final_observation_in_infos(setup):
    venv = vector_env(setup, 2, seed=0)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, _ = venv.reset()
    t = venv.obs_slices["time_s"].start
    for k in range(10):
        obs, rew, term, trunc, infos = venv.step(np.zeros(venv.action_space.shape))
        assert trunc.all() == (k == 9) and not term.any()
    assert list(infos["_final_obs"]) == [True, True] and list(infos["_final_info"]) == [True, True]
    assert infos["final_obs"][0][0, t] == pytest.approx(0.1) and np.all(obs[:, :, t] == 0.0)
    np.testing.assert_array_equal(infos["final_info"]["time_s"], [0.1, 0.1])
    obs2, *_ = venv.step(np.zeros(venv.action_space.shape))  # the new episode goes on
    assert np.all(obs2[:, :, t] == pytest.approx(0.01))


def test_seeded_starts_differ_by_seed_and_repeat_for_a_seed(setup):
    venv = vector_env(setup, 3)
    pos = venv.obs_slices["position"]
    a = venv.reset(seed=5)[0][..., pos]
    b = venv.reset(seed=5)[0][..., pos]
    c = venv.reset(seed=[5, 6, 7])[0][..., pos]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a[0], a[1])  # team b has seed 5 + b
    assert np.abs(a - setup.x0).max() <= DEFAULT_RESET_SPREAD_M and np.abs(a - setup.x0).max() > 0
    single = parallel_env(setup, flatten=True)
    assert not np.array_equal(flat(single.reset(seed=0)[0], single), flat(single.reset(seed=1)[0], single))
    fixed = parallel_env(setup, reset_spread_m=0.0)
    np.testing.assert_array_equal(fixed.reset(seed=0)[0]["robot_2"]["position"], setup.x0[2])
    moved = parallel_env(setup, targets_spread_m=0.3)
    moved.reset(seed=2)
    assert not np.array_equal(moved.game.centers, setup.game.centers)
    with pytest.raises(ParameterError, match="seed"):
        venv.reset(seed=[1, 2])


def test_actions_are_normalised_and_scaled_by_max_accel(setup):
    env = parallel_env(setup)
    box = env.action_space("robot_0")
    assert np.all(box.low == -1.0) and np.all(box.high == 1.0)
    assert env.max_accel_m_s2 == DEFAULT_MAX_ACCEL_M_S2  # coverage sets no plant.ctrl_limit
    env.reset(seed=0)
    v0 = env.sim.velocities
    obs, *_ = env.step({a: np.array([0.5, 3.0]) for a in env.agents})  # 3.0 clipped to 1
    dv = obs["robot_0"]["velocity"] - v0[0]
    np.testing.assert_allclose(dv, np.array([0.5, 1.0]) * DEFAULT_MAX_ACCEL_M_S2 * 0.01, rtol=1e-12)
    limited = parallel_env(load_setup(COVERAGE, IDEAL + ["plant.ctrl_limit=2.0"]))
    assert limited.max_accel_m_s2 == 2.0
    physical = parallel_env(setup, actions="physical")
    assert physical.action_space("robot_0").high[0] == 1000.0  # the former meaning: u itself
    assert vector_env(setup, 2, max_accel_m_s2=4.0).max_accel_m_s2 == 4.0
    with pytest.raises(ParameterError, match="actions"):
        parallel_env(setup, actions="raw")
    with pytest.raises(ParameterError, match="max_accel_m_s2"):
        vector_env(setup, 2, max_accel_m_s2=0.0)


@pytest.mark.parametrize("bad,match", [(np.zeros((2, 8, 3)), r"shape \(2, 8, 2\)"),
                                       (np.full((2, 8, 2), np.nan), "finite"),
                                       (np.full((2, 8, 2), "a"), "finite real numbers"),
                                       ([[1, 2], [3]], "finite real numbers")])
def test_bad_actions_name_what_came_in(setup, bad, match):
    venv = vector_env(setup, 2, seed=0)
    venv.reset()
    with pytest.raises(ParameterError, match=match):
        venv.step(bad)


def test_gymnasium_vector_conventions(setup):
    venv = vector_env(setup, 4, seed=1)
    assert venv.observation_space.shape == (4,) + venv.single_observation_space.shape
    assert venv.action_space.shape == (4, 8, 2) and venv.single_action_space.shape == (8, 2)
    obs, infos = venv.reset()
    assert venv.observation_space.contains(obs)
    venv.action_space.seed(0)
    obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs) and rew.shape == term.shape == trunc.shape == (4, 8)
    assert rew.dtype == np.float64 and term.dtype == trunc.dtype == bool
    assert infos["broadcasts"].shape == (4, 8) and infos["error"].shape == (4,)
    with pytest.raises(RuntimeError, match="reset"):
        vector_env(setup, 1).step(np.zeros((1, 8, 2)))
    with pytest.raises(ParameterError, match="num_envs"):
        vector_env(setup, 0)


def test_the_batched_baseline_reproduces_the_run():
    """``NashSeekingPolicy`` on a batch (physical actions, the scenario's start) against ``Setup.run()``."""
    sets = ["simulation.plant=\"ideal\"", "simulation.duration_s=2.0"]
    setup = load_setup(COVERAGE, sets)
    venv = vector_env(setup, 2, actions="physical", reset_spread_m=0.0, seed=0)
    obs, _ = venv.reset()
    policy = NashSeekingPolicy(venv)
    for _ in range(199):
        obs, *_ = venv.step(policy(obs))
    want = load_setup(COVERAGE, sets).run()
    for b in range(2):  # one step before the horizon (the last one autoresets the team)
        got = venv.simulation(b).record()
        np.testing.assert_array_equal(got.positions, want.positions[:200])
        np.testing.assert_array_equal(got.velocities, want.velocities[:200])
        early = want.events.times_s <= got.times_s[-1]
        np.testing.assert_array_equal(got.events.agents, want.events.agents[early])
        np.testing.assert_array_equal(got.events.times_s, want.events.times_s[early])


def test_the_normalised_baseline_reaches_the_ne_and_matches_one_env():
    sets = ["simulation.plant=\"ideal\"", "simulation.duration_s=8.0"]
    venv = vector_env(load_setup(COURNOT, sets), 3, seed=4)
    single = parallel_env(load_setup(COURNOT, sets))
    obs, _ = venv.reset()
    sobs, _ = single.reset(seed=5)  # team 1
    policy, one = NashSeekingPolicy(venv), NashSeekingPolicy(single)
    for _ in range(799):
        a = policy(obs)
        sa = one(sobs)
        np.testing.assert_array_equal(a[1], np.stack([sa[ag] for ag in single.possible_agents]))
        obs, rew, term, trunc, infos = venv.step(a)
        sobs, *_ = single.step(sa)
    assert infos["error"].max() < 0.05 * np.abs(single.sim.nash_equilibrium).max()


def test_a_plant_stepped_in_python_finishes_its_steps_through_the_simulation():
    """MuJoCo with collisions on is stepped through the plant's Python hook: every step leaves the
    batch driver there and finishes in ``Simulation.step_to_control``; still equal to one env."""
    setup = load_setup(COVERAGE, ["plant.collisions=true", "simulation.duration_s=0.05"])
    venv = vector_env(setup, 2)
    single = parallel_env(setup, flatten=True)
    assert venv.simulation(0).hooks.get("plant")
    obs, _ = venv.reset(seed=3)
    o, _ = single.reset(seed=3)
    np.testing.assert_array_equal(obs[0], flat(o, single))
    a = np.random.default_rng(1).uniform(-1, 1, (8,) + venv.action_space.shape)
    for k in range(8):  # an autoreset after 5 steps
        obs, rew, term, trunc, infos = venv.step(a[k])
        o, r, *_ = single.step({ag: a[k, 0, i] for i, ag in enumerate(single.possible_agents)})
        if not single.agents:
            np.testing.assert_array_equal(infos["final_obs"][0], flat(o, single))
            o, _ = single.reset()
        np.testing.assert_array_equal(obs[0], flat(o, single), err_msg=f"step {k}")
        np.testing.assert_array_equal(rew[0], [r[ag] for ag in single.possible_agents])


@pytest.mark.parametrize("make", [lambda path, kw: vector_env(path, 2, **kw),
                                  lambda path, kw: parallel_env(path, **kw)])
def test_an_estimator_that_tracks_the_aggregate_is_refused_naming_the_field(make):
    """Observations hold every estimate, which the aggregate estimator does not keep: a clear refusal."""
    with pytest.raises(ParameterError, match=r"rule\.estimator.*'full'.*aggregate"):
        make(COVERAGE, {"rule.estimator": "aggregate", "simulation.duration_s": 0.2, "simulation.plant": "ideal"})


def test_the_batch_runs_the_same_loop_compiled_without_reference_counts():
    """One source, two compiled forms: the batch's loop is ``_advance``'s own code (its observation
    ``_observe``'s), compiled with numba's ``_nrt=False`` under a cache name of its own (a shared
    name would let either form load the other's machine code from the cache); the bit-for-bit
    test above checks what it computes."""
    from robots_nash.env import batch
    from robots_nash.sim import loop

    twin = batch._ADVANCE_UNOWNED
    assert twin.py_func.__code__ is loop._advance.py_func.__code__
    assert twin.targetoptions["_nrt"] is False and "_nrt" not in loop._advance.targetoptions
    assert twin.py_func.__qualname__ != loop._advance.py_func.__qualname__
    assert batch._OBSERVE_UNOWNED.py_func.__code__ is batch._observe.py_func.__code__


def test_a_form_that_does_not_compile_without_reference_counts_falls_back_to_the_ordinary_one():
    import numba
    from numba.core import types
    from numba.core.registry import cpu_target

    from robots_nash.env import batch

    needs_nrt = numba.njit(_nrt=False)(lambda x: np.zeros(x))  # allocates: refused without NRT
    ordinary = numba.njit(lambda x: np.zeros(x))
    ctx = cpu_target.typing_context
    ctx.refresh()
    chosen, sig = batch._resolve(ctx, (needs_nrt, ordinary), (types.int64,))
    assert chosen is ordinary and sig.return_type == types.float64[::1]
    with pytest.raises(Exception, match="NRT"):
        batch._resolve(ctx, (needs_nrt,), (types.int64,))


@pytest.mark.slow
def test_wheeled_teams_observe_their_headings_as_the_single_environment_does():
    """``plant.robot = "diff_drive"`` (the ideal twin): each row holds ``heading`` where the single environment's
    flattened Dict has it, and the whole row equals that environment's, step by step."""
    wheeled = load_setup(ROOT / "scenarios" / "coverage_diffdrive.toml", IDEAL)
    venv = vector_env(wheeled, 2)
    singles = [parallel_env(wheeled, flatten=True) for _ in range(2)]
    sl = venv.obs_slices
    assert sl["heading"] == slice(sl["eta"].stop, sl["position"].start) and "wheel_speeds" not in sl
    obs, _ = venv.reset(seed=3)
    np.testing.assert_array_equal(obs, np.stack([flat(e.reset(seed=3 + b)[0], e) for b, e in enumerate(singles)]))
    rng = np.random.default_rng(1)
    turned = False
    for k in range(12):  # through an autoreset
        a = rng.uniform(-1, 1, venv.action_space.shape)
        obs, *_ = venv.step(a)
        for b, e in enumerate(singles):
            o, *_ = e.step({ag: a[b, i] for i, ag in enumerate(e.possible_agents)})
            if not e.agents:
                o, _ = e.reset()
            np.testing.assert_array_equal(obs[b], flat(o, e), err_msg=f"step {k} team {b}")
            np.testing.assert_array_equal(obs[b][:, sl["heading"]].ravel(), venv.simulation(b).plant.headings())
        turned |= bool(np.any(obs[:, :, sl["heading"]] != obs[:, :1, sl["heading"]]))
    assert turned  # the headings are live, not the start's
