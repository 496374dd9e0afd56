"""Shared fixtures; and the compiled loop built once, untimed, before any test runs.

Subprocess tests carry hang guards (``timeout=``), never speed limits. The first run on a fresh
machine compiles the numba loop (minutes on 2 cores) and caches it on disk; doing that here,
before the first test, keeps compile time out of every guard, so a fresh clone's CI does not
depend on how fast the machine compiles.
"""
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg  # noqa: F401 (see threadpool_limits below)
from threadpoolctl import threadpool_limits

from robots_nash import graphs
from robots_nash.model.games import CournotGame
from robots_nash.model.nash import solve_nash

ROOT = Path(__file__).resolve().parents[1]
# The xdist workers share the cores: one BLAS thread each for the tests' own linear algebra (the CLI
# and the theory report limit themselves), or OpenBLAS's spinning threads slow every worker down.
# scipy ships its own OpenBLAS: loaded first, so that the limit covers it too.
threadpool_limits(limits=1, user_api="blas")
#: Runs that compile the loop's specialisations most tests use, the longest compile first (cold, one
#: at a time, on this 2-core machine: crowded 106 s, proximity 82 s, Cournot 60 s, faults 56 s; the
#: MuJoCo coverage run then finds the Cournot run's specialisation cached). The loop compiles the safety
#: filter, a changing graph's updates and faulty links only into the runs that use them (each its own
#: specialisation of :func:`robots_nash.sim.loop.advance`), so those are warmed up too.
WARM_UP = [
    [str(ROOT / "scenarios" / "coverage_crowded.toml")],
    [str(ROOT / "scenarios" / "coverage_proximity.toml")],
    [str(ROOT / "scenarios" / "cournot_paper.toml"), "--set", "simulation.plant=ideal"],
    [str(ROOT / "scenarios" / "coverage.toml"), "--set", "faults.loss=0.1"],
    [str(ROOT / "scenarios" / "coverage.toml")],
]


def pytest_configure(config):
    """The commands the tests start are foreground commands, whatever started the test runner.

    A job started in the background (``cmd &``) or under ``nohup`` ignores SIGINT / SIGHUP, and an
    ignored signal is inherited across ``exec``: the CLI would then rightly ignore the signals the
    tests send it. A Python handler is reset to the default in a child instead, so the runner
    handles them (SIGINT as usual, SIGHUP by ignoring it) and its children get the defaults.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGHUP) is signal.SIG_IGN:
        signal.signal(signal.SIGHUP, lambda signum, frame: None)


#: Runs a warm-up command with numba's cache writes serialised by an exclusive lock on the file named
#: by ``ROBOTS_NASH_WARM_UP_LOCK``. Warm-up runs compile side by side, one per core; a cache index is
#: read, extended and written back in one :meth:`save`, so two unlocked writers could drop each other's
#: entry or pick the same data file name for different signatures.
LOCKED_CACHE_DRIVER = """
import fcntl, os, runpy, sys
from numba.core import caching
save = caching.IndexDataCacheFile.save
def locked_save(self, key, data):
    with open(os.environ["ROBOTS_NASH_WARM_UP_LOCK"], "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return save(self, key, data)
caching.IndexDataCacheFile.save = locked_save
sys.argv = ["robots_nash", *sys.argv[1:]]
runpy.run_module("robots_nash", run_name="__main__", alter_sys=True)
"""


def _cache_writes_lockable() -> bool:
    """True when this numba still writes its cache through ``IndexDataCacheFile.save``."""
    try:
        from numba.core import caching
    except ImportError:
        return False
    return callable(getattr(getattr(caching, "IndexDataCacheFile", None), "save", None))


def _warm_up(root: Path) -> None:
    """Run :data:`WARM_UP`, as many at a time as there are cores (one at a time without the lock)."""
    lanes = min(len(os.sched_getaffinity(0)), len(WARM_UP)) if _cache_writes_lockable() else 1
    env = dict(os.environ, ROBOTS_NASH_WARM_UP_LOCK=str(root / "robots_nash-cache-save.lock"))
    head = [sys.executable, "-c", LOCKED_CACHE_DRIVER] if lanes > 1 else [sys.executable, "-m", "robots_nash"]

    def run(args):
        with tempfile.TemporaryDirectory() as out:
            res = subprocess.run([*head, "run", *args, "--no-video", "--set", "simulation.duration_s=0.05",
                                  "--out", out], capture_output=True, text=True, env=env)
        assert res.returncode == 0, f"the warm-up run {args} failed: {res.stderr[-2000:]}"

    with ThreadPoolExecutor(max_workers=lanes) as pool:
        list(pool.map(run, WARM_UP))


@pytest.fixture(scope="session", autouse=True)
def compiled_loop(tmp_path_factory):
    """Compile (or load from the cache) the loop's specialisations in subprocesses, without a time limit.

    Under pytest-xdist every worker asks; a lock beside the session's temporary root lets
    one compile while the others wait and then find the cache warm.
    """
    root = tmp_path_factory.getbasetemp().parent
    with open(root / "robots_nash-compile.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        _warm_up(root)


@pytest.fixture(scope="session")
def paper_game():
    return CournotGame.paper()


@pytest.fixture(scope="session")
def ring5():
    return graphs.ring(5)


@pytest.fixture(scope="session")
def paper_ne(paper_game):
    return solve_nash(paper_game).x


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
