"""Everything that crosses a process boundary in ``robots-nash sweep``, and its up-front checks.

* every error class of the package survives pickle (what a process pool, Dask and Ray do to it);
* a point's error comes back the same from the local, Dask and Ray engines;
* bad points, ``--periodic`` values and ``--workers`` are refused before anything runs;
* SIGTERM / SIGINT / SIGHUP stop a running sweep at once, its processes ended, nothing written.
"""
import errno
import importlib
import os
import pickle
import pkgutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import robots_nash
from robots_nash.app import cli, sweep
from robots_nash.app.config import ScenarioError, load_setup
from robots_nash.app.config.schema import MAX_PROBLEMS
from robots_nash.app.outputs import OutputWriteError
from robots_nash.app.rundir import ForeignFileError
from robots_nash.errors import DivergenceError, ParameterError, PlantUnavailable, RobotsNashError
from robots_nash.model.nash import NashStalled
from robots_nash.render.video import VideoEncodeError

ROOT = Path(__file__).parents[2]
PAPER = str(ROOT / "scenarios" / "cournot_paper.toml")
SETS = ["simulation.plant=ideal", "simulation.duration_s=3"]
#: A period past the paper's limit: the ideal plant diverges within seconds (tests/app/test_cli.py).
DIVERGING = ["simulation.plant=ideal", "communication.scheme=periodic", "communication.period_s=0.5"]
#: Points of about a minute each on the ideal plant (3 us a step): the sweep is still running when signalled.
LONG = ["--set", "simulation.plant=ideal", "--set", "simulation.duration_s=200000",
        "--set", "simulation.record_every=10000"]
ENGINES = ["local", "dask", pytest.param("ray", marks=pytest.mark.slow)]


# ---- 1. every error class pickles -------------------------------------------------------------------
def _import_everything() -> None:
    for mod in pkgutil.walk_packages(robots_nash.__path__, "robots_nash."):
        if not mod.name.endswith("__main__"):  # that one runs the command line
            importlib.import_module(mod.name)


def _subclasses(cls: type) -> set[type]:
    found = set()
    for sub in cls.__subclasses__():
        found |= {sub} | _subclasses(sub)
    return found


def _diverged() -> DivergenceError:
    with pytest.raises(DivergenceError) as info:
        load_setup(PAPER, DIVERGING).run()
    return info.value


def _examples() -> dict[type, BaseException]:
    """One instance of each class whose ``__init__`` takes more than a message."""
    many = [f"communication.rho: expected > 0, got {-i}" for i in range(MAX_PROBLEMS + 3)]  # the str is cut
    return {ParameterError: ParameterError("k", "a finite number > 0", -1.5),
            ScenarioError: ScenarioError("scenarios/x.toml", many),
            DivergenceError: _diverged(),  # a real one: its record is a whole RunRecord
            OutputWriteError: OutputWriteError(Path("/out"), OSError(errno.ENOSPC, "No space left on device",
                                                                      "/out/trajectory.npz")),
            NashStalled: NashStalled("the NE solver stalled", 2000, 0.25),
            ForeignFileError: ForeignFileError(Path("/out"), {"video.mp4": "not in the manifest"}),
            VideoEncodeError: VideoEncodeError(errno.ENOSPC, "No space left on device while encoding the video"),
            PlantUnavailable: PlantUnavailable("a MuJoCo that imports", "import mujoco failed"),
            cli.Interrupted: cli.Interrupted(signal.SIGTERM)}


def _same(a, b) -> bool:
    """Deep equality of exceptions and the values they hold (arrays, records, nested containers)."""
    if isinstance(a, BaseException):
        return (type(a) is type(b) and str(a) == str(b) and _same(a.args, b.args) and _same(vars(a), vars(b))
                and getattr(a, "errno", None) == getattr(b, "errno", None))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, dict):
        return type(a) is type(b) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if hasattr(a, "__dict__") and not isinstance(a, type):
        return type(a) is type(b) and _same(vars(a), vars(b))
    return a == b or (a != a and b != b)  # nan


def test_every_error_class_of_the_package_survives_pickle():
    _import_everything()
    classes = _subclasses(RobotsNashError) | {RobotsNashError, cli.Interrupted}
    examples = _examples()
    missing = []
    for cls in sorted(classes, key=lambda c: f"{c.__module__}.{c.__qualname__}"):
        init_owner = next(c for c in cls.__mro__ if "__init__" in vars(c))
        if cls in examples:
            exc = examples[cls]
        elif init_owner.__module__ == "builtins":  # takes the message only
            exc = cls(f"{cls.__name__}: expected something, got something else")
        else:
            missing.append(f"{cls.__module__}.{cls.__qualname__}")
            continue
        back = pickle.loads(pickle.dumps(exc))
        assert _same(exc, back), f"{cls.__qualname__} does not survive pickle: {exc!r} -> {back!r}"
    assert not missing, f"add an example instance of {missing} to _examples() (their __init__ takes arguments)"
    assert len(classes) >= 12  # the walk found the classes of every layer


def test_a_divergence_error_keeps_its_whole_record():
    exc = _diverged()
    back = pickle.loads(pickle.dumps(exc))
    assert back.record is not None and back.record.diverged
    np.testing.assert_array_equal(back.record.positions, exc.record.positions)
    assert back.time_s == exc.time_s and back.step == exc.step and str(back) == str(exc)


# ---- 2. a point's error is the same from every engine -----------------------------------------------
def diverging_point(scenario: str, overrides: list[str]) -> None:
    """A point whose run raises (top-level: the engines import it in their workers)."""
    load_setup(scenario, overrides).run()


@pytest.mark.slow
@pytest.mark.parametrize("engine", ENGINES)
def test_a_point_error_comes_back_the_same_from_every_engine(engine, monkeypatch):
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    bad = SETS + ["communication.rho=-3"]  # refused when the worker loads it
    with pytest.raises(ScenarioError) as here:
        load_setup(PAPER, bad)
    with pytest.raises(ScenarioError) as there:
        sweep.map_points(sweep.run_point, [(PAPER, SETS), (PAPER, bad)], engine=engine, workers=2)
    assert _same(here.value, there.value)
    expected = _diverged()
    if engine == "ray":  # Ray's workers do not get this process's sys.path: send the function itself
        from ray import cloudpickle
        cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        with pytest.raises(DivergenceError) as there:
            sweep.map_points(diverging_point, [(PAPER, DIVERGING)], engine=engine, workers=1)
    finally:
        if engine == "ray":
            cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert _same(expected, there.value)  # the message, the step, the last state and the whole record


def _cli(*args, timeout=120, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env, **kwargs)


@pytest.mark.slow
def test_a_bad_period_gives_the_same_exit_and_message_on_every_engine(tmp_path):
    results = {}
    for engine in ("local", "dask", "ray"):
        out = tmp_path / engine
        r = _cli("sweep", PAPER, "--grid", "communication.rho=1,3", "--set", SETS[0], "--set", SETS[1],
                 "--periodic", "0.1,0.015", "--engine", engine, "--workers", "2", "--out", out)
        assert not out.exists(), engine
        results[engine] = (r.returncode, r.stderr)
    assert results["local"] == results["dask"] == results["ray"]
    code, message = results["local"]
    assert code == 2 and "Traceback" not in message
    assert message.count("\n") == 1 and "communication.period_s" in message and "--periodic 0.015" in message


# ---- 3. every point and period checked before the first one runs ------------------------------------
def _no_engine(*args, **kwargs):
    raise AssertionError("a point was started before the sweep was checked")


@pytest.mark.parametrize("flags,names", [
    (["--periodic", "0.015"], ["communication.period_s", "multiple of simulation.dt_s", "got 0.015",
                               "(from --periodic 0.015)"]),
    (["--periodic", "0.1,-2"], ["communication.period_s", "got -2", "(from --periodic -2.0)"]),
    (["--grid", "communication.eta0=1,-7"], ["communication.eta0", "got -7", "(from --grid communication.rho=1 "
                                                                             "communication.eta0=-7)"]),
])
def test_a_bad_point_or_period_is_refused_before_any_point_runs(tmp_path, monkeypatch, capsys, flags, names):
    monkeypatch.setattr(sweep, "map_points", _no_engine)
    out = tmp_path / "sw"
    code = cli.main(["sweep", PAPER, "--grid", "communication.rho=1,3", "--set", SETS[0], "--set", SETS[1],
                     *flags, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert all(n in err for n in names), err
    assert not out.exists()


@pytest.mark.slow
def test_a_bad_period_through_the_cli_exits_2_at_once(tmp_path):
    out = tmp_path / "sw"
    r = _cli("sweep", PAPER, "--grid", "communication.rho=1,3", *LONG, "--periodic", "0.015", "--out", out)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "communication.period_s" in r.stderr and "(from --periodic 0.015)" in r.stderr
    assert not out.exists()


# ---- 4. --workers -----------------------------------------------------------------------------------
@pytest.mark.parametrize("engine,workers", [("local", "0"), ("local", "-3"), ("dask", "-1"), ("dask", "0"),
                                            ("ray", "0")])
@pytest.mark.slow
def test_workers_must_be_a_positive_integer_on_every_engine(tmp_path, engine, workers):
    out = tmp_path / "sw"
    r = _cli("sweep", PAPER, "--grid", "communication.rho=1", "--set", SETS[0], "--set", SETS[1],
             "--engine", engine, "--workers", workers, "--out", out, timeout=120)  # a hang fails here
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "--workers" in r.stderr and "integer >= 1" in r.stderr and f"got {workers}" in r.stderr
    assert not out.exists()


def test_workers_is_checked_by_the_api_too():
    with pytest.raises(sweep.SweepError, match="--workers: expected an integer >= 1"):
        sweep.run_sweep(PAPER, ["communication.rho=1"], sets=SETS, workers=True)
    with pytest.raises(sweep.SweepError, match="got 2.5"):
        sweep.map_points(sweep.run_point, [(PAPER, SETS)], workers=2.5)


# ---- 5. signals -------------------------------------------------------------------------------------
CLK_TCK = os.sysconf("SC_CLK_TCK")


def _procs() -> dict[int, tuple[int, float, str]]:
    """pid -> (parent pid, CPU seconds, command line) of every living process."""
    found = {}
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
            with open(f"/proc/{name}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if fields[0] != b"Z":
            found[int(name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / CLK_TCK, cmd)
    return found


def _descendants(root: int, procs: dict) -> set[int]:
    out, todo = set(), [root]
    while todo:
        parent = todo.pop()
        kids = {p for p, (pp, _, _) in procs.items() if pp == parent} - out
        out |= kids
        todo.extend(kids)
    return out


def _carrying(token: str) -> set[int]:
    """Living processes whose environment holds ``token`` (inherited by every process a sweep starts)."""
    found = set()
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/environ", "rb") as f:
                env = f.read()
            with open(f"/proc/{name}/stat", "rb") as f:
                state = f.read().rsplit(b")", 1)[1].split()[0]
        except OSError:
            continue
        if token.encode() in env and state != b"Z":
            found.add(int(name))
    return found


def _wait_for_running_points(pid: int, marker: str, n: int, timeout_s: float = 300) -> set[int]:
    """Once ``n`` worker processes (command line holding ``marker``) have each used 5 s of CPU
    (imports take about 2 s: they are simulating), every descendant of ``pid``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        procs = _procs()
        family = _descendants(pid, procs)
        busy = [p for p in family if marker in procs[p][2] and procs[p][1] >= 5.0]
        if len(busy) >= n:
            return family
        time.sleep(0.5)
    pytest.fail(f"no {n} busy workers ({marker!r}) after {timeout_s} s")


def _start_sweep(engine: str, out: Path, token: str, prefix: tuple[str, ...] = ()) -> subprocess.Popen:
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", ROBOTS_NASH_TEST_TOKEN=token)
    return subprocess.Popen([*prefix, sys.executable, "-m", "robots_nash", "sweep", PAPER, "--grid",
                             "communication.rho=1,3", *LONG, "--periodic", "", "--engine", engine, "--workers", "2",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)


def _signal_and_check(proc: subprocess.Popen, engine: str, signum: int, code: int, out: Path, token: str,
                      before=None) -> None:
    """Once the sweep's points run: ``signum`` to its main process, then it must exit with ``code``
    within 15 s, leaving no process it started and no ``out``."""
    try:
        marker = "run_point" if engine == "ray" else "multiprocessing.spawn"  # Ray names its task processes
        family = _wait_for_running_points(proc.pid, marker, 2)
        if before is not None:
            before(proc)
        sent = time.monotonic()
        os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:  # the old code: stop what this test started
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, err
    assert took < 15, f"exited {took:.1f} s after the signal"
    assert f"interrupted ({signal.Signals(signum).name})" in err and "Traceback" not in err, err
    deadline = time.monotonic() + 5  # the resource tracker leaves when it reads its pipe's end
    while (left := (family & set(_procs())) | _carrying(token)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, f"still running after the sweep: {[_procs().get(p) for p in left]}"
    assert not out.exists()


@pytest.mark.parametrize("engine,signum,code", [
    ("local", signal.SIGTERM, 143), ("local", signal.SIGINT, 130), ("local", signal.SIGHUP, 129),
    ("dask", signal.SIGTERM, 143), pytest.param("ray", signal.SIGTERM, 143, marks=pytest.mark.slow)])
@pytest.mark.slow
def test_a_signal_stops_a_running_sweep_at_once(tmp_path, engine, signum, code):
    token = uuid.uuid4().hex
    proc = _start_sweep(engine, tmp_path / "sw", token)
    _signal_and_check(proc, engine, signum, code, tmp_path / "sw", token)


@pytest.mark.slow
def test_a_sweep_under_nohup_goes_on_after_sighup(tmp_path):
    def hang_up(proc):
        os.kill(proc.pid, signal.SIGHUP)
        time.sleep(3)
        assert proc.poll() is None, proc.communicate()[1]

    token = uuid.uuid4().hex
    proc = _start_sweep("local", tmp_path / "sw", token, prefix=("nohup",))
    _signal_and_check(proc, "local", signal.SIGTERM, 143, tmp_path / "sw", token, before=hang_up)
