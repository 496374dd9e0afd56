"""The first run says what it does: the compile notice (robots_nash.sim.compile_notice), and the
stderr of the quick start's commands (the theorem check in one short line, no line over 160
characters), ``--version`` and the run record's short text form."""
import io
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from guards import HANG_S
from numba.core import event as ev

from robots_nash.app.cli import main, version_text
from robots_nash.app.config import load_setup
from robots_nash.sim import compile_notice as cn

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
COVERAGE = ROOT / "scenarios" / "coverage.toml"
START = re.compile(r"note: compiling the simulation loop \(first run on this machine only, about (\d+) s\)")
END = re.compile(r"note: compiled the simulation loop in (\d+) s")


# ---- the notice, driven by numba's own events (no compilation) -------------------------------------
def _package_function():
    """A function that counts as this package's code."""


_package_function.__module__ = "robots_nash.sim.example"


def _user_function():
    """A user's own numba function."""


class _Dispatcher:
    def __init__(self, func):
        self.py_func = func


OURS, THEIRS = _Dispatcher(_package_function), _Dispatcher(_user_function)


def _event(status, dispatcher=OURS):
    return ev.Event("numba:compile", status, data={"dispatcher": dispatcher})


class _Terminal(io.StringIO):
    def isatty(self):
        return True


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _compile(notice, clock, seconds, dispatcher=OURS):
    notice.on_start(_event(ev.EventStatus.START, dispatcher))
    clock.now += seconds
    notice.on_end(_event(ev.EventStatus.END, dispatcher))


@pytest.fixture
def quiet_global_notice():
    """The process's own notice stays out of these tests' streams."""
    with cn.silenced():
        yield


def test_in_a_pipe_one_line_at_the_start_and_one_at_the_end(quiet_global_notice, monkeypatch):
    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.5, 0.5, 0.5))
    out, clock = io.StringIO(), _Clock()
    notice = cn.CompileNotice(stream=out, clock=clock)
    notice.on_start(_event(ev.EventStatus.START))
    assert out.getvalue() == ("note: compiling the simulation loop (first run on this machine only, about "
                              f"{cn.COLD_COMPILE_S:.0f} s)\n")  # at once, before anything is compiled
    _compile(notice, clock, 2.0)  # a callee inside the caller: nested, no second line
    clock.now += 5.0
    for _ in range(5):
        notice.tick()  # no flood in a pipe
    notice.on_end(_event(ev.EventStatus.END))  # the first one ends at t = 7 s
    clock.now += 0.05
    _compile(notice, clock, 40.0)  # the driver, right after: the same notice
    clock.now += cn.SETTLE_S / 2
    assert not notice.settle() and notice.active
    clock.now += cn.SETTLE_S
    assert notice.settle() and not notice.active
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[1] == "note: compiled the simulation loop in 47 s (cached for later runs)"


def test_on_a_terminal_one_line_rewritten_with_the_seconds(quiet_global_notice, monkeypatch):
    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    monkeypatch.setenv("COLUMNS", "120")
    out, clock = _Terminal(), _Clock()
    notice = cn.CompileNotice(stream=out, clock=clock)
    notice.on_start(_event(ev.EventStatus.START))
    for _ in range(3):
        clock.now += 1.0
        notice.tick()
    text = out.getvalue()
    assert "\n" not in text  # one line, rewritten in place
    shown = text.split("\r")[1:]
    assert [s.rstrip().rsplit(" ... ", 1)[1] for s in shown] == ["0 s", "1 s", "2 s", "3 s"]
    assert START.fullmatch(shown[-1].rsplit(" ... ", 1)[0])
    notice.on_end(_event(ev.EventStatus.END))
    assert out.getvalue().endswith("\r" + " " * len(shown[-1].rstrip()) + "\r")  # erased while nothing compiles
    clock.now += cn.SETTLE_S
    notice.tick()
    assert out.getvalue().endswith("\rnote: compiled the simulation loop in 3 s (cached for later runs)\n")


def test_a_narrow_terminal_gets_a_line_that_fits(quiet_global_notice, monkeypatch):
    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    monkeypatch.setenv("COLUMNS", "80")  # the whole line with its seconds would wrap, and \r could not rewrite it
    monkeypatch.setattr(os, "getloadavg", lambda: (0.5, 0.5, 0.5))
    out, clock = _Terminal(), _Clock()
    notice = cn.CompileNotice(stream=out, clock=clock)
    notice.on_start(_event(ev.EventStatus.START))
    clock.now += 125.0
    notice.tick()
    shown = out.getvalue().split("\r")[-1]
    assert shown == f"note: compiling the simulation loop (about {cn.COLD_COMPILE_S:.0f} s) ... 125 s"
    assert len(shown) < 80


def test_a_compile_that_raises_closes_the_notice_at_once(quiet_global_notice, monkeypatch):
    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    out = io.StringIO()
    notice = cn.CompileNotice(stream=out)
    ev.register("numba:compile", notice)
    try:
        with pytest.raises(KeyboardInterrupt), ev.trigger_event("numba:compile", data={"dispatcher": OURS}):
            raise KeyboardInterrupt
    finally:
        ev.unregister("numba:compile", notice)
    assert out.getvalue().splitlines()[-1] == "note: compiling the simulation loop stopped after 0 s"
    assert not notice.active


def test_an_exception_handled_around_the_run_is_not_a_failed_compile(quiet_global_notice, monkeypatch):
    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    out, clock = io.StringIO(), _Clock()
    notice = cn.CompileNotice(stream=out, clock=clock)
    try:
        raise ValueError("the user's own")
    except ValueError:
        _compile(notice, clock, 3.0)
    assert notice.active and "stopped" not in out.getvalue()
    notice.finish()  # at exit: the settled notice says it is done
    assert out.getvalue().splitlines()[-1].startswith("note: compiled the simulation loop in 3 s")


def test_only_this_packages_code_and_only_when_wanted(quiet_global_notice, monkeypatch):
    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    out, clock = io.StringIO(), _Clock()
    notice = cn.CompileNotice(stream=out, clock=clock)
    _compile(notice, clock, 5.0, THEIRS)  # a user's numba function
    assert out.getvalue() == "" and not notice.active
    notice.enabled = False
    _compile(notice, clock, 5.0)
    assert out.getvalue() == ""
    notice.enabled = True
    for off in ("0", "off", "False", "no"):
        monkeypatch.setenv(cn.ENV_SWITCH, off)
        _compile(notice, clock, 5.0)
        assert out.getvalue() == "", off
    monkeypatch.setenv(cn.ENV_SWITCH, "1")
    _compile(notice, clock, 5.0)
    assert START.match(out.getvalue())


def test_silenced_and_set_enabled_switch_the_process_notice():
    notice = cn.install()
    assert cn.install() is notice  # one listener per process
    before = notice.enabled
    with cn.silenced():
        assert notice.enabled is False
    assert notice.enabled is before
    assert cn.set_enabled(False) is before and cn.set_enabled(before) is False


def test_under_rich_progress_plain_lines_above_the_bar(quiet_global_notice, monkeypatch):
    from rich.console import Console
    from rich.progress import Progress

    monkeypatch.delenv(cn.ENV_SWITCH, raising=False)
    screen, clock = _Terminal(), _Clock()
    console = Console(file=screen, force_terminal=True, width=100)
    with Progress(console=console, transient=True, redirect_stderr=True) as bar:
        bar.add_task("simulating", total=10)
        notice = cn.CompileNotice(clock=clock)
        _compile(notice, clock, 12.0)
        clock.now += cn.SETTLE_S
        notice.settle()
    text = screen.getvalue()
    assert "compiling the simulation loop (first run on this machine only" in text
    assert "compiled the simulation loop in 12 s" in text
    assert " ... 0 s" not in text  # no rewritten line inside rich's display


def test_the_estimate_follows_the_load(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.0, 1.0, 1.0))
    assert cn.estimate_s(50.0) == 50.0  # an idle machine: the measured figure
    monkeypatch.setattr(os, "getloadavg", lambda: (6.0, 6.0, 6.0))
    assert cn.estimate_s(50.0) == 150.0  # 3 runnable processes per core: about 3 times as long


# ---- a real cold compile, in a subprocess with an empty numba cache --------------------------------
RUN = ["run", str(PAPER), "--no-video", "--set", "simulation.plant=ideal", "--set", "simulation.duration_s=0.05"]


def _timed_stderr(cmd, env, stderr_fd=None, read_fd=None):
    """Run ``cmd``; ``[(seconds since start, line)]`` of its stderr as it arrives (read from a pipe, or
    from ``read_fd`` when its stderr is ``stderr_fd``, a terminal), and the return code."""
    t0, lines = time.perf_counter(), []
    if stderr_fd is None:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        chunks = iter(lambda: proc.stderr.read1(4096), b"")
    else:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=stderr_fd)
        os.close(stderr_fd)

        def chunks():
            while True:
                try:
                    data = os.read(read_fd, 4096)
                except OSError:  # the terminal closed with the process
                    return
                if not data:
                    return
                yield data
        chunks = chunks()
    timer = threading.Timer(HANG_S, proc.kill)
    timer.start()
    try:
        for data in chunks:
            lines.append((time.perf_counter() - t0, data.decode(errors="replace")))
        return lines, proc.wait()
    finally:
        timer.cancel()


@pytest.fixture
def cold_env(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env.pop(cn.ENV_SWITCH, None)
    return env


@pytest.mark.slow
def test_a_cold_run_in_a_pipe_says_it_compiles_at_once_and_a_warm_one_says_nothing(cold_env, tmp_path):
    cmd = [sys.executable, "-m", "robots_nash", *RUN, "--out", str(tmp_path / "o")]
    chunks, code = _timed_stderr(cmd, cold_env)
    assert code == 0, chunks
    text = "".join(c for _, c in chunks)
    lines = text.splitlines()
    (start,) = [n for n, line in enumerate(lines) if START.fullmatch(line.removesuffix(" ..."))]
    (end,) = [n for n, line in enumerate(lines) if END.match(line)]
    assert start < end and "\r" not in text  # plain lines in a pipe: two of them
    t_start = next(t for t, c in chunks if "note: compiling" in c)
    t_end = next(t for t, c in chunks if "note: compiled" in c)
    compiled_s = int(END.match(lines[end]).group(1))
    assert compiled_s >= 5  # it did compile (loading the cache takes about a second)
    assert t_end - t_start >= compiled_s - 1  # the first line came when the compile began, not after it
    warm, code = _timed_stderr(cmd, cold_env)
    assert code == 0, warm
    assert "compil" not in "".join(c for _, c in warm)  # the cache is warm: not a word about compiling


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a pseudo-terminal (pty) on Linux")
def test_a_cold_run_on_a_terminal_rewrites_one_line(cold_env, tmp_path):
    import pty

    read_fd, write_fd = pty.openpty()
    cmd = [sys.executable, "-m", "robots_nash", *RUN, "--out", str(tmp_path / "o")]
    try:
        chunks, code = _timed_stderr(cmd, cold_env, stderr_fd=write_fd, read_fd=read_fd)
    finally:
        os.close(read_fd)
    text = "".join(c for _, c in chunks).replace("\r\n", "\n")  # the terminal's line discipline adds \r
    assert code == 0, text
    notice = text[text.index("note: compiling"):]
    shown = [s.rstrip() for s in notice.split("\r") if s.strip()]
    seconds = [int(s.rsplit(" ... ", 1)[1].split()[0]) for s in shown if " ... " in s]
    assert seconds[0] == 0 and seconds == sorted(seconds) and seconds[-1] >= 5  # the same line, counting
    assert len(set(seconds)) >= 5
    assert any(END.match(s) for s in notice.splitlines())


# ---- the quick start's stderr ------------------------------------------------------------------------
def test_the_theorem_check_is_one_short_line_pointing_to_check():
    setup = load_setup(COVERAGE)
    (short,) = setup.theory_warnings(short=True)
    (full,) = setup.theory_warnings()
    failing = re.findall(r"\((4[a-d])\) ", full)  # the conditions the full message explains
    assert short == f"Theorem 4 (sufficient) fails for 'event': {' '.join(f'({c})' for c in failing)}; " \
                    "see robots-nash check"
    assert len(f"warning: {COVERAGE.relative_to(ROOT)}: {short}") <= 120


def _cli(*args, cwd=ROOT):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), ROBOTS_NASH_COMPILE_NOTICE="1")
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=HANG_S)


def _long_lines(text: str, limit: int = 160) -> list[str]:
    return [line for line in text.splitlines() if len(line) > limit]


@pytest.mark.slow
@pytest.mark.parametrize("scenario, extra", [
    ("scenarios/coverage.toml", ["--set", "output.fps=4"]),  # the demo with its video, shortened
    ("scenarios/cournot_paper.toml", ["--no-video"]),
])
def test_the_demo_runs_print_no_long_stderr_line(scenario, extra, tmp_path):
    res = _cli("run", scenario, "--out", tmp_path / "o", "--set", "simulation.duration_s=1", *extra)
    assert res.returncode == 0, res.stderr
    assert _long_lines(res.stderr) == []
    (theorem,) = [line for line in res.stderr.splitlines() if "Theorem" in line]
    assert len(theorem) <= 120 and theorem.endswith("see robots-nash check")


@pytest.mark.slow
def test_check_and_compare_print_no_long_stderr_line_and_check_keeps_the_full_text(tmp_path):
    check = _cli("check", "scenarios/cournot_paper.toml")
    assert check.returncode == 0, check.stderr
    assert _long_lines(check.stderr) == [] and _long_lines(check.stdout) != []  # stdout is the report
    setup = load_setup(PAPER)
    (full,) = setup.theory_warnings()  # the whole explanation: a head, then each failing condition, on its own line
    head, conditions = full.split(": (", 1)
    assert check.stderr.splitlines() == [f"warning: scenarios/cournot_paper.toml: {head}:",
                                         *(f"  ({c}" for c in conditions.split("; ("))]
    compare = _cli("compare", "scenarios/cournot_paper.toml", "--out", tmp_path / "c",
                   "--set", "simulation.duration_s=0.2")
    assert compare.returncode == 0, compare.stderr
    assert _long_lines(compare.stderr) == []


@pytest.mark.parametrize("command", [[], ["run"], ["check"], ["compare"], ["sweep"], ["show"], ["watch"],
                                     ["bench"]])
def test_help_prints_no_long_line(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([*command, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr()
    assert _long_lines(out.out) == [] and _long_lines(out.err) == []


# ---- --version -------------------------------------------------------------------------------------------
def test_version_prints_the_installed_versions_and_exits_0():
    from importlib import metadata

    res = subprocess.run([sys.executable, "-m", "robots_nash", "--version"], capture_output=True, text=True,
                         timeout=HANG_S)
    assert res.returncode == 0 and res.stderr == ""
    assert res.stdout == version_text() + "\n"
    import robots_nash
    assert res.stdout.startswith(f"robots-nash {robots_nash.__version__} (")
    for dist in ("numba", "mujoco", "numpy"):
        assert f"{dist} {metadata.version(dist)}" in res.stdout


# ---- the record's text form ----------------------------------------------------------------------------
def test_the_record_text_is_a_short_summary():
    setup = load_setup(PAPER, ["simulation.plant=ideal", "simulation.duration_s=60"])
    rec = setup.run()
    text = repr(rec)
    assert len(text) < 600 and len(text.splitlines()) <= 4 and "array" not in text
    assert str(rec) == text
    err = np.max(np.linalg.norm(rec.positions[-1] - rec.nash_equilibrium, axis=-1))  # from the arrays
    assert f"{err:.3e}" in text
    assert f"N = {rec.positions.shape[1]} robots, n = {rec.positions.shape[2]}" in text
    assert f"{rec.times_s[-1]:g} s ({round(rec.times_s[-1] / rec.dt_s)} steps of dt = {rec.dt_s:g} s)" in text
    assert "scheme event" in text
    counts = np.bincount(rec.events.agents, minlength=5)
    assert f"broadcasts after t = 0: {counts.sum()} (per agent {', '.join(map(str, counts))})" in text
    above = np.nonzero(rec.errors >= 1e-3)[0]
    assert above[-1] + 1 < rec.errors.size  # it converged within the run
    # the step resolution time against the recorded one (record_every = 1: the same)
    assert f"1e-3: {rec.times_s[above[-1] + 1]:g} s" in text
