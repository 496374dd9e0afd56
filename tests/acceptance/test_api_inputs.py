"""Input checks of the CLI, the Python API and the environment, attacked as a user would.

* seeds beyond what the 64-bit draws take: exit 2 naming the field, not an OverflowError;
* ``watch --trace`` checked before any viewer is needed (no DISPLAY here), written atomically,
  and never over a file robots_nash did not write;
* a record with zero rows still summarises, shows itself and writes its outputs;
* wrong types, shapes and bounds of Simulation / environment arguments: ParameterError naming them.
"""
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from robots_nash.app.config import load_setup
from robots_nash.errors import ParameterError

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
COVERAGE = ROOT / "scenarios" / "coverage.toml"
FAST = ["--set", "simulation.plant=ideal", "--set", "simulation.duration_s=0.5"]
#: numpy's uint64 (the faults' and failing links' counter-based draws) stops here.
TWO_64 = 2**64


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], capture_output=True, text=True,
                          timeout=300, env=env)


def headless_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return env


# ---- seeds ------------------------------------------------------------------------------------
@pytest.mark.parametrize("extra", [["--set", "faults.loss=0.1"],
                                   ["--set", "graph.link_failure.mean_up_s=1.0",
                                    "--set", "graph.link_failure.mean_down_s=0.5"]],
                         ids=["faults", "link_failure"])
@pytest.mark.slow
def test_a_seed_past_64_bits_is_refused_naming_the_field(tmp_path, extra):
    out = tmp_path / "out"
    res = cli("run", PAPER, "--no-video", "--out", out, *FAST, *extra, "--set", f"simulation.seed={TWO_64}")
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and "OverflowError" not in res.stderr
    assert "simulation.seed" in res.stderr and str(TWO_64) in res.stderr
    assert not out.exists()


@pytest.mark.parametrize("field", ["faults.seed", "graph.seed", "graph.link_failure.seed"])
def test_every_seed_field_is_bounded(tmp_path, field):
    sets = ["faults.loss=0.1"] if field.startswith("faults") else []
    if "link_failure" in field:
        sets += ["graph.link_failure.mean_up_s=1.0", "graph.link_failure.mean_down_s=0.5"]
    from robots_nash.app.config import ScenarioError
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_setup(PAPER, [*sets, f"{field}={TWO_64}"])


@pytest.mark.slow
def test_the_largest_seed_runs_with_faults_and_a_random_graph(tmp_path):
    out = tmp_path / "out"
    res = cli("run", PAPER, "--no-video", "--out", out, *FAST, "--set", "faults.loss=0.1",
              "--set", 'graph.kind="random"', "--set", "graph.p=0.6", "--set", f"simulation.seed={2**63 - 1}")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "summary.json").read_text())["scenario"]["faults"]["seed"] == 2**63 - 1


def test_env_reset_seed_is_checked():
    from robots_nash.env import parallel_env

    env = parallel_env(PAPER, **{"simulation.plant": "ideal", "simulation.duration_s": 0.5})
    for bad in (-1, "7", 1.5, True, TWO_64):
        with pytest.raises(ParameterError, match="seed"):
            env.reset(seed=bad)


# ---- watch --trace ----------------------------------------------------------------------------
def watch(trace, tmp_path):
    return cli("watch", PAPER, "--for", "1", "--trace", trace, env=headless_env())


@pytest.mark.slow
def test_watch_trace_to_a_directory_is_refused_before_any_viewer(tmp_path):
    res = watch(tmp_path, tmp_path)
    assert res.returncode == 2, res.stderr
    assert "--trace" in res.stderr and "directory" in res.stderr and "Traceback" not in res.stderr
    assert "display" not in res.stderr.lower()  # refused on the trace, before the viewer's own check


@pytest.mark.slow
def test_watch_trace_never_overwrites_a_file_it_did_not_write(tmp_path):
    mine = tmp_path / "notes.json"
    mine.write_text('{"my": "data"}\n')
    res = watch(mine, tmp_path)
    assert res.returncode == 2 and "--trace" in res.stderr and "not" in res.stderr, res.stderr
    assert mine.read_text() == '{"my": "data"}\n'


@pytest.mark.slow
def test_watch_trace_in_a_missing_directory_is_refused(tmp_path):
    res = watch(tmp_path / "no" / "such" / "trace.json", tmp_path)
    assert res.returncode == 2 and "--trace" in res.stderr and "does not exist" in res.stderr, res.stderr
    assert not (tmp_path / "no").exists()


@pytest.mark.slow
def test_watch_trace_accepts_a_new_file_or_an_earlier_trace(tmp_path):
    from robots_nash.app import watch as w

    assert w.trace_problem(tmp_path / "new.json") is None
    old = tmp_path / "old.json"
    old.write_text(json.dumps({w.TRACE_MARKER: w.TRACE_FORMAT, "frames_log": []}))
    assert w.trace_problem(old) is None
    res = watch(old, tmp_path)  # past the trace check: the viewer's own refusal, no display here
    assert res.returncode == 2 and "--trace" not in res.stderr, res.stderr


def _stub_run():
    scene = SimpleNamespace(n_agents=2, arena_center_m=np.zeros(2), arena_half_size_m=1.0, robot_radius_m=0.05,
                            colors=np.ones((2, 4)))
    return SimpleNamespace(scene=scene, setup=SimpleNamespace(source="x.toml"), world=lambda: np.zeros((2, 3)),
                           kicks=[], trace=[{"t": 0.0}])


def test_the_trace_is_written_atomically_and_never_lost(tmp_path, capsys):
    from robots_nash.app import watch as w

    path = tmp_path / "trace.json"
    assert w._write_trace(path, _stub_run(), frames=1) == path
    doc = json.loads(path.read_text())
    assert doc[w.TRACE_MARKER] == w.TRACE_FORMAT and doc["frames_log"] == [{"t": 0.0}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace.json"]  # no temporary left
    # someone's file appeared at the path while the viewer ran: it is kept, the trace goes beside it
    path.unlink()
    path.write_text("theirs\n")
    written = w._write_trace(path, _stub_run(), frames=1)
    assert path.read_text() == "theirs\n" and written != path
    assert str(written) in capsys.readouterr().err
    assert json.loads(written.read_text())["frames_log"] == [{"t": 0.0}]


# ---- zero-row records -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def coverage_setup():
    return load_setup(COVERAGE, ["simulation.plant='ideal'", "simulation.duration_s=0.5"])


@pytest.mark.slow
def test_a_zero_row_record_summarises_shows_and_writes(tmp_path, coverage_setup):
    from robots_nash.app.outputs import RUN_FILES, run_summary, write_run_outputs

    record = coverage_setup.simulation().record()  # before any step: nothing recorded
    assert record.times_s.size == 0
    assert np.isnan(record.final_error)
    s = record.summary()
    assert s["final_error"] is None and s["recorded"] == 0
    assert "RunRecord" in record._repr_html_()
    summary = run_summary(coverage_setup, record, theory=coverage_setup.theory().to_dict(), wall_time_s=0.0)
    files = write_run_outputs(tmp_path / "out", coverage_setup, record, summary)
    assert set(RUN_FILES) <= set(files) and all(p.is_file() for p in files.values())
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["final_error"] is None


# ---- Simulation and environment arguments ------------------------------------------------------
@pytest.fixture
def sim(coverage_setup):
    return coverage_setup.simulation()


@pytest.mark.parametrize("u", ["abc", np.zeros((8, 3)), np.ones((8, 2), bool), np.zeros((8, 2)) + 1j,
                               [[1.0, 2.0], [3.0]], np.full((8, 2), np.nan)])
def test_set_controls_refuses_with_a_parameter_error(sim, u):
    with pytest.raises(ParameterError, match=r"^u: expected"):
        sim.set_controls(u)


@pytest.mark.parametrize("u", ["ab", np.zeros((3, 2)), np.zeros(2) + 1j, [True, False]])
def test_set_control_override_refuses_with_a_parameter_error(sim, u):
    with pytest.raises(ParameterError, match=r"^u: expected"):
        sim.set_control_override([0, 1], u)


def test_set_control_override_still_takes_a_row_for_all(sim):
    sim.set_control_override([0, 1], [0.5, -0.5])
    sim.set_control_override([2, 3], [[0.5, -0.5], [1.0, 1.0]])
    sim.clear_control_override()


@pytest.mark.parametrize("d", ["ab", [1.0, 2.0, 3.0], [1j, 0.0], [True, False]])
def test_push_refuses_with_a_parameter_error(sim, d):
    with pytest.raises(ParameterError, match=r"^displacement: expected"):
        sim.push(0, d)


@pytest.mark.parametrize("key", ["x0", "v0"])
def test_reset_refuses_strings_and_complex(sim, key):
    for bad in ("abc", np.zeros((8, 2)) + 1j):
        with pytest.raises(ParameterError, match=f"^{key}: expected"):
            sim.reset(**{key: bad})


@pytest.fixture
def env():
    from robots_nash.env import parallel_env

    e = parallel_env(COVERAGE, render_mode="rgb_array", **{"simulation.plant": "ideal", "simulation.duration_s": 0.5})
    yield e
    e.close()


def test_env_render_before_reset_says_so(env):
    with pytest.raises(RuntimeError, match="reset"):
        env.render()


@pytest.mark.parametrize("bad", ["ab", True, [1 + 1j, 0.0], ["1", "2"], [True, False], [1.0], [np.inf, 0.0]])
def test_env_refuses_actions_that_are_not_real_numbers(env, bad):
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    actions[env.agents[3]] = bad
    with pytest.raises(ParameterError, match=r"actions\['robot_3'\]"):
        env.step(actions)


@pytest.mark.parametrize("options", [{"targets_spread": 1e7}, {"x0_spread": 1e7}, {"x0": np.full((8, 2), 2e6)},
                                     {"x0": "abc"}])
def test_env_reset_options_stay_within_the_bounds(env, options):
    name = next(iter(options))
    with pytest.raises(ParameterError, match=f"^{name}: expected"):
        env.reset(seed=0, options=options)
    env.reset(seed=0, options={"targets_spread": 0.5})  # a sane spread still moves the targets
    assert np.all(np.abs(np.asarray(env.setup.scenario.game.targets)) <= 1e6)
