"""Reliability of the user surface: theorem warnings, divergence, interrupts, atomic and
all-or-nothing outputs, byte-reproducible runs, hostile files through the command line."""
from __future__ import annotations

import concurrent.futures
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from guards import HANG_S

from robots_nash.app import cli as cli_module
from robots_nash.app import outputs, plots
from robots_nash.app.config import ScenarioError, load_setup
from robots_nash.app.outputs import RUN_FILES, ZIP_EPOCH
from robots_nash.app.rundir import MANIFEST

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
RANDOM = ROOT / "scenarios" / "coverage_random_event.toml"
FAST = ["--set", "simulation.plant=ideal", "--set", "simulation.duration_s=1"]


def cli(*args, cwd=None, timeout=HANG_S):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def listing(path: Path) -> dict:
    """Every file under ``path`` with its bytes."""
    return {p.relative_to(path): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def warnings_of(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("warning: ")]


# ---- warnings: Assumption 2 and the scheme's theorem -----------------------------------------
@pytest.mark.slow
def test_run_warns_which_theorem4_conditions_fail_and_goes_ahead(tmp_path):
    res = cli("run", PAPER, "--no-video", "--out", tmp_path / "o", *FAST)
    assert res.returncode == 0, res.stderr
    (w,) = warnings_of(res.stderr)
    # one short line: the failing conditions by label (those that hold are not listed), and where the rest is
    assert w == f"warning: {PAPER}: Theorem 4 (sufficient) fails for 'event': (4b) (4d); see robots-nash check"
    assert (tmp_path / "o" / "summary.json").is_file()  # the run went ahead
    # `check` says both sides of each failing condition (wrapped: compare the words)
    check = " ".join(cli("check", PAPER, *FAST).stderr.split())
    assert check.startswith(f"warning: {PAPER}: Theorem 4 (sufficient) fails for scheme 'event': ")
    assert "(4b) k > theta + sqrt(theta^2 + 2 alpha ||RL||): 4 vs 6.537" in check
    assert ("(4d) (alpha - 1)(lambda2 - ||RL||/k - ||L||/(2k)) > theta + k^2 theta / 4 - ||RL||/k: 1.269 vs 6.36"
            in check)
    assert "(4a)" not in check and "(4c)" not in check


@pytest.mark.parametrize("scheme, theorem, expected", [
    ("continuous", "Theorem 1", ["(1b) k > theta + sqrt(theta^2 + 1 alpha ||RL||): 4 vs 5.162",
                                 "(1d) alpha (lambda2 - ||RL||/k) > theta + k^2 theta / 4: 3.848 vs 6.973"]),
    ("periodic", "Theorem 2", ["(2b) k > theta + sqrt(theta^2 + 2 alpha ||RL||): 4 vs 6.537",
                               "(2e) tau > Delta (eq. tau; tau undefined when xi^2 <= 0): "
                               "undefined (xi^2 <= 0) vs 0.1"]),
    ("event", "Theorem 4", ["(4b)", "(4d)"]),
])
def test_each_scheme_is_checked_against_its_theorem(scheme, theorem, expected):
    setup = load_setup(PAPER, [f"communication.scheme={scheme}"])
    (w,) = setup.theory_warnings()
    assert w.startswith(f"{theorem} (sufficient) fails for scheme '{scheme}': ")
    for text in expected:
        assert text in w, w


def test_no_warning_when_the_theorem_holds_or_none_applies():
    # the gains theory proposes for Theorem 1 satisfy it
    setup = load_setup(PAPER, ["communication.scheme=continuous"])
    prop = setup.theory().proposals["1"]
    good = load_setup(PAPER, ["communication.scheme=continuous", f"rule.k={prop['k']}",
                              f"rule.alpha={prop['alpha']}"])
    assert good.theory().checks[0].holds and good.theory_warnings() == []
    assert load_setup(PAPER, ["communication.scheme=static"]).theory_warnings() == []  # no theorem


def test_a_sampled_scheme_on_a_digraph_has_no_theorem():
    setup = load_setup(PAPER, ["graph={kind = 'directed_ring', n = 5}"])
    assert setup.theory_warnings(scheme="event") == [
        "no theorem covers scheme 'event' on a directed graph (Corollary 1 is for continuous communication)"]
    assert all(w.startswith("Corollary 1 (sufficient) fails")
               for w in setup.theory_warnings(scheme="continuous"))


NOT_MONOTONE = {
    # J_i = beta_i ||x_i - q_i||: w = 0, but x_i* = q_i is the unique NE
    "coverage": (ROOT / "scenarios" / "coverage.toml", ["game.gamma=0", "game.kappa=0"]),
    # J_i = delta_i + beta_i |x_i - c_i| - p x_i with beta_i > p: w = 0, NE x_i* = c_i
    "cournot": (PAPER, ["game.gamma=0", "game.a=0", "game.p=5"]),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", NOT_MONOTONE)
def test_not_strongly_monotone_but_solvable_is_accepted_with_a_warning(case, tmp_path):
    path, sets = NOT_MONOTONE[case]
    setup = load_setup(path, sets)
    np.testing.assert_allclose(setup.nash.x, setup.game.centers, atol=1e-12)
    warns = setup.theory_warnings()
    assert warns[0].startswith("Assumption 2 (strongly monotone pseudo-gradient) fails: w > 0: w = 0 ")
    assert "may not be unique" in warns[0]
    assert any("(4a) k > 2 theta / w" in w and "vs inf" in w for w in warns)
    args = [a for s in sets for a in ("--set", s)]
    res = cli("run", path, "--no-video", "--out", tmp_path / "o", *args, *FAST)
    assert res.returncode == 0, res.stderr
    assert any("Assumption 2 (strongly monotone pseudo-gradient) fails" in w for w in warnings_of(res.stderr))
    res = cli("check", path, *args, "--set", "simulation.plant=ideal")
    assert res.returncode == 0 and "Assumption 2" in res.stderr


def test_not_strongly_monotone_without_equilibrium_is_refused_naming_game():
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as info:  # price above every pull: J_i -> -inf
        load_setup(PAPER, ["game.gamma=0", "game.a=0", "game.p=20"])
    assert time.perf_counter() - t0 < 5
    (msg,) = info.value.problems
    assert msg.startswith("game: expected a game with a Nash equilibrium (Assumption 2")
    assert "not strongly monotone (estimated w = 0 <= 0" in msg
    assert "agents [1, 2, 3, 4, 5] have gamma_i = 0 and a = 0" in msg and "beta_i >= |p| = 20" in msg
    with pytest.raises(ScenarioError, match="game: expected every agent's cost to depend on its own strategy"):
        load_setup(PAPER, ["game.gamma=0", "game.a=0", "game.beta=[12, 0, 8, 11, 13]"])


@pytest.mark.slow
def test_compare_warns_per_scheme(tmp_path):
    res = cli("compare", PAPER, "--schemes", "continuous,periodic,static", "--out", tmp_path / "c",
              *FAST, "--set", "simulation.duration_s=0.5")
    assert res.returncode == 0, res.stderr
    warns = warnings_of(res.stderr)
    assert [w.split(": ")[2].split(" (")[0] for w in warns] == ["Theorem 1", "Theorem 2"]
    assert all(w.endswith("; the comparison goes ahead") for w in warns)


# ---- divergence -----------------------------------------------------------------------------
@pytest.mark.slow
def test_period_above_the_stability_limit_diverges_and_exits_3(tmp_path):
    out = tmp_path / "div"
    res = cli("run", PAPER, "--no-video", "--out", out, "--set", "communication.scheme=periodic",
              "--set", "communication.period_s=0.2", "--set", "simulation.plant=ideal",
              "--set", "simulation.duration_s=60")
    assert res.returncode == 3, res.stderr
    assert "Traceback" not in res.stderr
    err = [line for line in res.stderr.splitlines() if line.startswith("error: ")]
    assert len(err) == 1 and "the run diverged at t = " in err[0]
    assert "Delta = communication.period_s = 0.2 s is likely above the stability limit" in err[0]
    assert "bound tau, eq. tau, is undefined" in err[0] and "try a smaller communication.period_s" in err[0]
    assert {p.name for p in out.iterdir() if p.name != MANIFEST} == set(RUN_FILES)  # everything, no temp files
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True and "diverged" in summary["message"]
    assert 0 < summary["final_time_s"] < 60
    traj = np.load(out / "trajectory.npz")
    assert traj["times"][-1] == pytest.approx(summary["final_time_s"])
    assert np.all(np.isfinite(traj["positions"]))  # the diverged state itself is not recorded
    assert "**Diverged:**" in (out / "table.md").read_text()


# ---- interrupts ---------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_run_exits_cleanly_and_leaves_nothing(tmp_path, sig, code):
    out = tmp_path / "out"
    # 2e7 steps: long enough (about 20 s even for the compiled loop) to be interrupted mid-run
    proc = subprocess.Popen([sys.executable, "-m", "robots_nash", "run", str(PAPER), "--set",
                             "simulation.plant=ideal", "--set", "simulation.duration_s=200000",
                             "--set", "simulation.record_every=100",
                             "--no-video", "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = []
    deadline = time.monotonic() + 60
    for line in proc.stderr:  # wait until it is simulating (one line for long runs off a terminal)
        seen.append(line)
        if line.startswith("simulating: 20000000 steps") or time.monotonic() > deadline:
            break
    assert seen and seen[-1].startswith("simulating: "), seen
    time.sleep(0.5)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    stderr = "".join(seen) + stderr
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    assert f"interrupted ({signal.Signals(sig).name})" in stderr
    assert not out.exists()  # outputs are written all at once at the end
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no runs/, no temp files


@pytest.mark.slow
def test_interrupt_while_writing_leaves_the_directory_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "out"
    args = ["run", str(PAPER), "--no-video", "--out", str(out), *FAST]
    assert cli_module.main(args) == 0
    before = listing(out)
    assert set(map(str, before)) == {*RUN_FILES, MANIFEST}

    calls = []
    real = plots.RUN_FIGURES["error"]

    def interrupted(record):  # Ctrl-C arrives while the figures are being drawn
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setitem(plots.RUN_FIGURES, "error", interrupted)
    new = ["--set", "simulation.duration_s=0.5"]  # different numbers, to see any mix
    assert cli_module.main(args + new) == 130 and calls
    assert listing(out) == before  # old run intact: nothing replaced, no temp files
    fresh = tmp_path / "fresh" / "deep"
    assert cli_module.main(["run", str(PAPER), "--no-video", "--out", str(fresh), *FAST]) == 130
    assert not (tmp_path / "fresh").exists()  # directories it created are removed again
    monkeypatch.setitem(plots.RUN_FIGURES, "error", real)
    assert cli_module.main(args + new) == 0
    assert listing(out) != before and set(map(str, listing(out))) == {*RUN_FILES, MANIFEST}


@pytest.fixture
def default_sigint():
    """Python's default SIGINT handler (KeyboardInterrupt) for the test, whatever the runner
    inherited: a shell starts background jobs with SIGINT ignored, and Python keeps that."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_signal_during_the_final_moves_is_held_until_all_are_done(tmp_path, monkeypatch, default_sigint):
    real_replace = os.replace
    state = {"n": 0}

    def replace(src, dst):
        if Path(dst).parent == tmp_path / "b":  # a move into place (not a rename inside the staging directory)
            if state["n"] == 0:
                os.kill(os.getpid(), signal.SIGINT)  # blocked: delivered after the last move
            state["n"] += 1
        real_replace(src, dst)

    monkeypatch.setattr(outputs.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        with outputs.output_batch(tmp_path / "b") as batch:
            for name in ("a.txt", "b.txt", "c.txt"):
                batch.write_text(name, name)
    assert state["n"] == 4  # the three files, then the manifest
    assert {p.name: p.read_text() for p in (tmp_path / "b").iterdir() if p.name != MANIFEST} == {
        "a.txt": "a.txt", "b.txt": "b.txt", "c.txt": "c.txt"}


# ---- every writer of a batch: one failing midway never touches the old file ---------------------------
def _record():
    return load_setup(PAPER, ["simulation.plant=ideal", "simulation.duration_s=0.3"]).run()


@pytest.mark.parametrize("kind", ["npz", "csv", "json", "md", "png"])
def test_a_writer_failing_midway_keeps_the_previous_file(tmp_path, monkeypatch, kind):
    rec = _record()
    path = tmp_path / f"x.{kind}"
    fig = plots.error(rec)
    one = {"npz": lambda b: b.write_trajectory(path.name, rec),
           "csv": lambda b: b.write_events_csv(path.name, rec),
           "json": lambda b: b.write_summary(path.name, {"a": [1.0, 2.0]}),
           "md": lambda b: b.write_text(path.name, "# table\n" * 1000),
           "png": lambda b: b.save_figure(path.name, fig)}[kind]

    def write():
        with outputs.output_batch(tmp_path) as batch:
            one(batch)
    write()
    old = path.read_bytes()
    assert old

    def half_then_fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    if kind == "npz":  # fail after the first member has been written
        real = np.lib.format.write_array
        count = {"n": 0}

        def write_array(fh, arr, **kw):
            count["n"] += 1
            if count["n"] == 2:
                raise OSError(28, "No space left on device")
            real(fh, arr, **kw)
        monkeypatch.setattr(np.lib.format, "write_array", write_array)
    elif kind == "csv":
        real_chunks = outputs._events_chunks

        def chunks(record, rows=65536):
            yield from list(real_chunks(record, rows))[:1]
            raise OSError(28, "No space left on device")
        monkeypatch.setattr(outputs, "_events_chunks", chunks)
    else:
        real_write = Path.write_bytes

        def write_bytes(self, data):
            real_write(self, data[: len(data) // 2])
            raise OSError(28, "No space left on device")
        monkeypatch.setattr(Path, "write_bytes", write_bytes)
    with pytest.raises(OSError, match="No space left"):
        write()
    assert path.read_bytes() == old
    assert [p.name for p in tmp_path.iterdir() if p.name != MANIFEST] == [path.name]  # the temp file is gone


def test_a_batch_failing_midway_changes_nothing(tmp_path):
    d = tmp_path / "d"
    with outputs.output_batch(d) as batch:
        batch.write_text("a.txt", "old a")
        batch.write_text("b.txt", "old b")
    with pytest.raises(RuntimeError):
        with outputs.output_batch(d) as batch:
            batch.write_text("a.txt", "new a")
            raise RuntimeError("the figure failed")
    assert {p.name: p.read_text() for p in d.iterdir() if p.name != MANIFEST} == {"a.txt": "old a", "b.txt": "old b"}


# ---- determinism ----------------------------------------------------------------------------------
def without_wall_time(text: str) -> str:
    lines = text.splitlines(keepends=True)
    assert sum('"wall_time_s": ' in line for line in lines) == 1
    return "".join(line for line in lines if '"wall_time_s": ' not in line)


DETERMINISM = {
    "paper": (PAPER, FAST),
    "loss": (PAPER, FAST + ["--set", "faults.loss=0.3", "--set", "faults.seed=4"]),
    "random graph": (RANDOM, ["--set", "simulation.duration_s=1"]),
    # wheeled robots in MuJoCo, through 17 contacts: trajectory.npz holds their recorded headings and wheel speeds
    "wheeled": (ROOT / "scenarios" / "coverage_diffdrive.toml", ["--set", "simulation.duration_s=12"]),
}


@pytest.mark.slow
def test_same_scenario_and_seed_give_byte_identical_outputs(tmp_path):
    jobs = [(name, k) for name in DETERMINISM for k in (0, 1)]

    def run(job):
        name, k = job
        path, sets = DETERMINISM[name]
        out = tmp_path / f"{name.replace(' ', '_')}{k}"
        return cli("run", path, "--no-video", "--out", out, *sets), out

    with concurrent.futures.ThreadPoolExecutor(max_workers=3) as pool:
        results = dict(zip(jobs, pool.map(run, jobs)))
    for name in DETERMINISM:
        (r0, a), (r1, b) = results[(name, 0)], results[(name, 1)]
        assert r0.returncode == r1.returncode == 0, (r0.stderr, r1.stderr)
        sa, sb = (a / "summary.json").read_text(), (b / "summary.json").read_text()
        assert without_wall_time(sa) == without_wall_time(sb), name
        assert "versions" in json.loads(sa)
        for f in ("trajectory.npz", "events.csv", "table.md"):
            assert (a / f).read_bytes() == (b / f).read_bytes(), (name, f)
    assert {"headings", "wheel_speeds"} <= set(np.load(tmp_path / "wheeled0" / "trajectory.npz").files)
    loss = json.loads((tmp_path / "loss0" / "summary.json").read_text())
    assert loss["meta"]["network"]["messages_dropped"] > 0  # the faults were really active


def test_npz_members_carry_a_fixed_timestamp(tmp_path):
    rec = _record()
    with outputs.output_batch(tmp_path) as batch:
        a = batch.write_trajectory("a.npz", rec)
    with zipfile.ZipFile(a) as z:
        assert {i.date_time for i in z.infolist()} == {ZIP_EPOCH}
    os.utime(a, (0, 0))
    with outputs.output_batch(tmp_path) as batch:
        b = batch.write_trajectory("b.npz", rec)
    assert a.read_bytes() == b.read_bytes()
    data = np.load(b)
    np.testing.assert_array_equal(data["positions"], rec.positions)
    assert float(data["dt_s"]) == rec.dt_s


# ---- hostile input through the command line -----------------------------------------------------
@pytest.mark.parametrize("name, make, field", [
    ("huge ring", lambda p: p.write_text(PAPER.read_text().replace("n = 5", "n = 1000000000")),
     "graph.n: expected <= 1000000, got 1000000000"),
    ("not utf-8", lambda p: p.write_bytes(b"name = \"caf\xe9\"\n"), "<file>: expected UTF-8 text"),
    ("a directory", lambda p: p.mkdir(), "<file>: expected a readable TOML file"),
    ("MuJoCo refuses the scene", lambda p: p.write_text(PAPER.read_text().replace("scale = 0.1", "scale = 1000")),
     "plant: expected a scene MuJoCo can compile"),
])
@pytest.mark.slow
def test_hostile_inputs_exit_2_fast_and_write_nothing(tmp_path, name, make, field):
    scen = tmp_path / "bad.toml"
    make(scen)
    t0 = time.perf_counter()
    res = cli("run", scen, "--out", tmp_path / "out", "--no-video", cwd=tmp_path)
    assert time.perf_counter() - t0 < 30
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and f"error: {scen}: {field}" in res.stderr, res.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_huge_sizes_are_refused_before_anything_is_allocated():
    import tracemalloc
    for override, field in [("graph.n=1000000000", "graph.n: expected <= 1000000"),
                            ("graph={kind = 'grid', rows = 100000, cols = 100000}",
                             "graph.rows * graph.cols: expected <= 1000000"),
                            ("simulation.duration_s=1e12", "simulation.duration_s: expected at most 1e+08 steps"),
                            ("faults.delay_steps=1000000000000", "faults.delay_steps: expected at most")]:
        tracemalloc.start()
        t0 = time.perf_counter()
        with pytest.raises(ScenarioError) as info:
            load_setup(PAPER, [override])
        elapsed, peak = time.perf_counter() - t0, tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert any(p.startswith(field) for p in info.value.problems), info.value.problems
        assert elapsed < 1.0 and peak < 8 * 2**20, (override, elapsed, peak)


@pytest.mark.slow
def test_endless_file_is_refused_without_reading_it_all():
    res = cli("check", "/dev/zero", timeout=30)
    assert res.returncode == 2 and "expected a scenario of at most 4194304 bytes" in res.stderr


@pytest.mark.slow
def test_record_budget_names_record_every_and_help_documents_it():
    with pytest.raises(ScenarioError) as info:
        load_setup(PAPER, ["simulation.duration_s=1e6", "simulation.plant=ideal"])
    (msg,) = info.value.problems
    assert msg.startswith("simulation.record_every: expected >= 8 so that the recorded positions "
                          "and velocities fit in 1 GiB")
    assert load_setup(PAPER, ["simulation.duration_s=1e6", "simulation.record_every=8"])
    res = cli("run", "--help")
    assert res.returncode == 0 and "record_every" in res.stdout and "130" in res.stdout
