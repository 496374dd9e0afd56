"""Parameter sweeps over any dotted scenario fields, run on an existing parallel engine.

A sweep is the Cartesian product of ``--grid FIELD=v1,v2,...`` values (times the seeds),
each point a scenario with those overrides, validated like a file. Points run through

* ``"local"``: :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes
  (default: one per CPU); ``address`` is not used;
* ``"dask"`` (``pip install -e ".[dask]"``): ``address`` ``None`` or ``"local"`` starts a
  :class:`~dask.distributed.LocalCluster` of ``workers`` single-threaded processes (default
  2) and closes it afterwards; any other ``address`` (``"tcp://host:8786"``) connects to that
  scheduler and ``workers`` is not used;
* ``"ray"`` (``pip install -e ".[ray]"``): ``address`` ``None`` or ``"local"`` starts a
  private local Ray instance with ``num_cpus=workers`` (default 2; one point per CPU at a
  time, no dashboard, usage statistics off unless ``RAY_USAGE_STATS_ENABLED`` is set) and
  shuts it down afterwards, even on error; any other ``address`` is passed to
  :func:`ray.init` (``"auto"``: the cluster ``ray start`` runs on this machine;
  ``"ray://host:10001"``: Ray Client), is disconnected from afterwards, and ``workers`` is
  not used. A process already connected to Ray (:func:`ray.is_initialized`) keeps its
  connection: it is used whatever ``address``/``workers`` say and left open.

On a remote Dask or Ray cluster every worker must be able to ``import robots_nash`` and
read the scenario file at the same path. A Dask or Ray engine that is not installed, or a
cluster that cannot be started or reached, is a :class:`SweepError`.

Before the first point runs, every point and every periodic reference is loaded and built
as a run would (:func:`validate_sweep`): a bad value is a
:class:`~robots_nash.app.config.ScenarioError` naming the field, the value and the
``--grid`` point or ``--periodic`` value it came from; ``workers`` must be an integer >= 1
(:func:`check_workers`). An exception a point still raises in a worker comes back as
itself from every engine (every error of the package pickles, Ray's ``RayTaskError``
wrapper is removed). When a point fails or the sweep is interrupted, the running points
are not waited for: the processes the sweep started on this machine are ended (see
:func:`map_points`); :func:`interruptible` makes SIGINT, SIGTERM and SIGHUP interrupts.

Results are plain rows (dicts) in grid order, identical whatever the engine: each point is
a pure function of (scenario file, overrides).
"""
from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from ..errors import RobotsNashError
from ..model.registry import SCHEMES

__all__ = ["ENGINES", "STOP_GRACE_S", "SweepError", "check_workers", "expand", "interruptible", "map_points",
           "pareto", "parse_grid", "plot", "reference_scheme", "run_point", "run_sweep", "to_markdown",
           "validate_sweep"]

ENGINES = ("local", "dask", "ray")


def reference_scheme() -> str:
    """The scheme of the ``--periodic`` reference runs: the registered one whose only parameter is
    the period ``period_s`` (:data:`~robots_nash.model.registry.SCHEMES`)."""
    return next(e.name for e in SCHEMES if tuple(e.fact("params", ())) == ("period_s",))


class SweepError(RobotsNashError, ValueError):
    """Bad sweep arguments (exit code 2 in the CLI)."""


def parse_grid(spec: str) -> tuple[str, list[str]]:
    """``"communication.rho=1,3,10"`` -> ``("communication.rho", ["1", "3", "10"])``."""
    key, sep, values = spec.partition("=")
    vals = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or not key.strip() or not vals:
        raise SweepError(f"--grid {spec!r}: expected FIELD=VALUE[,VALUE...], e.g. communication.rho=1,3,10")
    return key.strip(), vals


def expand(grids: Sequence[str], seeds: Sequence[int] | None = None) -> list[list[str]]:
    """Every grid point as a list of ``KEY=VALUE`` overrides (grid order, seeds innermost)."""
    parsed = [parse_grid(g) for g in grids]
    keys = [k for k, _ in parsed]
    if len(set(keys)) != len(keys):
        raise SweepError(f"--grid: each field at most once, got {keys}")
    points = []
    for combo in itertools.product(*[v for _, v in parsed]):
        base = [f"{k}={v}" for k, v in zip(keys, combo)]
        for seed in (seeds or [None]):
            points.append(base + ([] if seed is None else [f"simulation.seed={seed}"]))
    return points


def run_point(scenario: str, overrides: list[str], tol: float = 1e-3) -> dict:
    """Run one point; returns its row. Top-level so that every engine can pickle it."""
    from .config import load_setup
    from .tables import convergence_facts

    setup = load_setup(scenario, overrides)
    rec = setup.run(raise_on_divergence=False)
    facts = convergence_facts(rec, (1e-2, tol))
    row = {"overrides": list(overrides), "scheme": setup.scenario.communication.scheme,
           "time_to_tol": facts[f"time_to_{tol:g}"], "broadcasts_to_tol": facts[f"broadcasts_to_{tol:g}"],
           "broadcasts_total": facts["broadcasts_total"], "final_error": facts["final_error"],
           "diverged": facts["diverged"], "tol": tol}
    if rec.topology is not None:  # a graph that changes: what the theory does not cover
        g = rec.topology.summary(setup.union_window_s)
        row["graph"] = {k: g[k] for k in ("kind", "graph_changes", "disconnected_s", "ever_disconnected",
                                          "min_lambda2", "max_components", "handshake_broadcasts",
                                          "union_always_connected")}
    return row


def check_workers(workers) -> int | None:
    """``workers`` (``--workers``) if it is None or an integer >= 1, else :class:`SweepError`."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"--workers: expected an integer >= 1 (worker processes / CPUs), got {workers!r}")
    return workers


def _point_problems(scenario: str, overrides: list[str], where: str) -> list[tuple[str, str]]:
    """The problems :func:`~robots_nash.app.config.load_setup` finds in one point, as pairs
    ``(problem, problem (where))``, ``where`` the flag and value that made the point (in place
    of the loader's ``(from --set)``: the overrides of a point are the sweep's); [] if valid."""
    from .config import ScenarioError, load_setup

    try:
        load_setup(scenario, overrides)
    except ScenarioError as exc:
        bare = [p.removesuffix(" (from --set)") for p in exc.problems]
        return [(p, f"{p} ({where})") for p in bare]
    return []


def validate_sweep(scenario: str, grids: Sequence[str], *, sets: Sequence[str] = (),
                   seeds: Sequence[int] | None = None,
                   periodic_reference: Sequence[float] = ()) -> tuple[list[list[str]], list[list[str]]]:
    """Every point and every periodic reference, checked as a run would check it (loaded and
    built: graph, game, NE), before anything runs.

    Returns
    -------
    points, references : list of list of str
        The overrides of each grid point (``sets`` first) and of each periodic reference run.

    Raises
    ------
    ScenarioError
        Naming every bad field once, with the ``--grid`` point or ``--periodic`` value it came
        from (``--set`` problems of the base scenario tagged ``(from --set)``).
    SweepError
        A malformed ``--grid``.
    """
    from .config import ScenarioError, load_setup
    from .config.loading import tag_overrides

    try:
        load_setup(scenario, list(sets))  # the base once: its problems are not repeated per point
    except ScenarioError as exc:
        raise ScenarioError(exc.source, tag_overrides(exc.problems, sets)) from None
    grid_points = expand(grids, seeds)
    points = [list(sets) + p for p in grid_points]
    refs = [list(sets) + [f"communication.scheme=\"{reference_scheme()}\"", f"communication.period_s={d}"]
            + ([] if not seeds else [f"simulation.seed={seeds[0]}"]) for d in periodic_reference]
    problems: dict[str, str] = {}  # a bad value shared by many points is reported once
    for point, grid_part in zip(points, grid_points):
        where = "from --grid " + " ".join(grid_part[:len(grids)])
        if seeds:  # the point's seed too: a random graph may fail for one seed only
            where += " --seeds " + grid_part[-1].partition("=")[2]
        for bare, tagged in _point_problems(scenario, point, where):
            problems.setdefault(bare, tagged)
    for ref, d in zip(refs, periodic_reference):
        for bare, tagged in _point_problems(scenario, ref, f"from --periodic {d}"):
            problems.setdefault(bare, tagged)
    if problems:
        raise ScenarioError(str(scenario), list(problems.values()))
    return points, refs


# ---- the engines: every one stops its processes when a point fails or the sweep is interrupted ----
#: Seconds a process gets to exit after SIGTERM before SIGKILL, when a sweep is stopped.
STOP_GRACE_S = 1.0


def _descendants(root: int | None = None) -> set[int]:
    """Process ids of the living (not zombie) descendants of ``root`` (this process); an empty
    set where there is no ``/proc``."""
    root = os.getpid() if root is None else root
    children: dict[int, list[int]] = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return set()
    for name in filter(str.isdigit, names):
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                state, ppid = f.read().rsplit(b")", 1)[1].split()[:2]
        except (OSError, ValueError):
            continue  # it exited meanwhile
        if state != b"Z":
            children.setdefault(int(ppid), []).append(int(name))
    found, todo = set(), [root]
    while todo:
        for child in children.get(todo.pop(), ()):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _end_processes(pids: set[int], grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM to each of ``pids``, SIGKILL to those still alive ``grace_s`` later."""
    import time

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
        except (OSError, IndexError):
            return False

    for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, grace_s)):
        pids = {p for p in pids if alive(p)}
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait_s
        while pids and time.monotonic() < deadline:
            time.sleep(0.02)
            pids = {p for p in pids if alive(p)}


def _helpers() -> set[int]:
    """The processes this one keeps whatever the sweep does (multiprocessing's resource tracker,
    which exits with it: ending it early only makes multiprocessing start another)."""
    from multiprocessing import resource_tracker

    pid = getattr(getattr(resource_tracker, "_resource_tracker", None), "_pid", None)
    return {pid} if pid else set()


def _map_local(fn, args, workers, on_done=None):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    try:
        futures = [ex.submit(fn, *a) for a in args]
        index = {f: i for i, f in enumerate(futures)}
        for f in as_completed(futures):  # a failed point raises as soon as it fails
            f.result()
            if on_done is not None:
                on_done(index[f])
        return [f.result() for f in futures]
    except BaseException:  # a point failed or an interrupt came: the running points are not waited for
        if hasattr(ex, "kill_workers"):  # Python >= 3.14
            ex.kill_workers()
        else:
            for proc in list((getattr(ex, "_processes", None) or {}).values()):
                with contextlib.suppress(OSError, ValueError):
                    proc.kill()
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def _new_processes_ended(before: set[int] | None = None) -> Iterator[None]:
    """When an exception leaves the block, every process on this machine started since ``before``
    (the descendants of this process then; default: when the block began) is ended."""
    before = _descendants() if before is None else before
    try:
        yield
    except BaseException:
        _end_processes(_descendants() - before - _helpers())
        raise


def _dask_results(client, futures, on_done=None) -> list:
    """``client.gather(futures)`` once all are finished or one failed; ``on_done(i)`` as each finishes.
    Waiting is a sleep in this thread, so an interrupt leaves no half-done Dask coroutine behind
    (that would log)."""
    import time

    told: set[int] = set()
    while True:
        for i, f in enumerate(futures):
            if i not in told and f.status == "finished":
                told.add(i)
                if on_done is not None:
                    on_done(i)
        if len(told) == len(futures) or any(f.status == "error" for f in futures):
            return client.gather(futures)
        time.sleep(0.05)


def _map_dask(fn, args, address, workers, on_done=None):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise SweepError(f"--engine dask: dask.distributed is not installed ({exc}); "
                         f"pip install 'robots_nash[dask]'") from None
    if address in (None, "local"):
        before = _descendants()
        with LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            try:
                return _dask_results(client, client.map(fn, *zip(*args), pure=False), on_done)
            except BaseException:
                # its workers are ended before the cluster closes (it would wait seconds for a busy
                # one), their nannies told first that they are closing (or they start new ones)
                from distributed.core import Status
                for nanny in cluster.workers.values():
                    nanny.status = Status.closing_gracefully
                _end_processes(_descendants() - before - _helpers())
                raise
    with Client(address) as client:
        return _dask_results(client, client.map(fn, *zip(*args), pure=False), on_done)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a ``host:port`` / ``ray://host:port`` Ray address that nothing listens on.

    :func:`ray.init` itself retries an unreachable address for many minutes. Other forms
    (``"auto"``, other schemes) are left to Ray.
    """
    import socket

    rest = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = rest.rpartition(":")
    if not sep or "://" in rest or not port.isdigit():
        return
    host = host.strip("[]") or "127.0.0.1"
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise SweepError(f"--engine ray: nothing answers at --address {address!r} ({exc}); start the cluster "
                         f"(ray start --head) or omit --address for a local Ray") from None


def _ray_results(ray, refs: list, on_done=None) -> list:
    """``ray.get(refs)``, with ``on_done(i)`` as each result arrives (a failed point raises then)."""
    index = {r: i for i, r in enumerate(refs)}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for r in ready:
            ray.get(r)
            if on_done is not None:
                on_done(index[r])
    return ray.get(refs)


def _map_ray(fn, args, address, workers, on_done=None):
    try:
        import ray
    except ImportError as exc:
        raise SweepError(f"--engine ray: Ray is not installed ({exc}); "
                         f"install the ray extra: pip install -e \".[ray]\"") from None
    started = False
    if not ray.is_initialized():
        local = address in (None, "local")
        if local:
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no phoning home from a private instance
            kwargs = dict(address="local", num_cpus=workers or 2, include_dashboard=False)
        else:
            _check_reachable(address)
            kwargs = dict(address=address)
        try:
            with _signal_handlers_kept():  # ray.init makes SIGTERM a sys.exit
                ray.init(**kwargs, logging_level=logging.WARNING)
        except Exception as exc:  # ConnectionError, ValueError, RuntimeError ... depending on the failure
            ray.shutdown()  # whatever a failed start left running
            where = f"start a local Ray with {kwargs['num_cpus']} CPUs" if local else f"connect to Ray at {address!r}"
            raise SweepError(f"--engine ray: could not {where}: {type(exc).__name__}: {exc}") from None
        except BaseException:  # an interrupt while it started
            ray.shutdown()
            raise
        started = True
    try:
        remote = ray.remote(fn)
        return _ray_results(ray, [remote.remote(*a) for a in args], on_done)
    except ray.exceptions.RayTaskError as exc:  # a point's own error, as the other engines raise it
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise
    finally:
        if started:
            ray.shutdown()


@contextlib.contextmanager
def _signal_handlers_kept() -> Iterator[None]:
    """The SIGINT / SIGTERM / SIGHUP handlers after the block as before it (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.getsignal(sig) for sig in _SIGNALS}
    try:
        yield
    finally:
        for sig, handler in old.items():
            if handler is not None:
                signal.signal(sig, handler)


_SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)


@contextlib.contextmanager
def interruptible(make_error: Callable[[int], BaseException]) -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise ``make_error(signum)`` (main thread
    only; a signal that was ignored, e.g. SIGHUP under ``nohup``, stays ignored).

    The first signal makes them all ignored, and they stay ignored after the block (the
    clean-up that follows must not be interrupted; the caller restores its own handlers);
    without a signal the handlers are restored. A bare :class:`KeyboardInterrupt` that an
    engine raised in place of the handler's error (Ray's :func:`ray.get` does) becomes
    ``make_error(signum)`` of the signal that came.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []

    def handler(signum, frame):
        for sig in old:
            signal.signal(sig, signal.SIG_IGN)
        arrived.append(signum)
        raise make_error(signum)

    # a signal ignored stays ignored (a sweep under nohup goes on after SIGHUP)
    old = {sig: h for sig in _SIGNALS if (h := signal.getsignal(sig)) != signal.SIG_IGN}
    for sig in old:
        signal.signal(sig, handler)
    try:
        yield
    except KeyboardInterrupt as exc:
        if arrived and getattr(exc, "signum", None) != arrived[0]:
            raise make_error(arrived[0]) from None
        raise
    finally:
        if not arrived:
            for sig, h in old.items():
                signal.signal(sig, h if h is not None else signal.SIG_DFL)


def map_points(fn: Callable, args: Sequence[tuple], *, engine: str = "local", address: str | None = None,
               workers: int | None = None, on_done: Callable[[int], None] | None = None) -> list:
    """``[fn(*a) for a in args]`` on ``engine`` (see the module docstring), in order.

    ``on_done(i)`` is called in this process as the result of ``args[i]`` arrives, in the order the
    calls finish (every engine).

    ``fn`` and the arguments must pickle (``fn`` a top-level function). An exception that a
    call raises is raised here, the same whatever the engine (Ray's wrapper removed). When
    a call fails or an interrupt (:class:`BaseException`) arrives, the other calls are not
    waited for: every process the sweep started on this machine is ended (SIGTERM, then
    SIGKILL after :data:`STOP_GRACE_S`) before the exception goes on. Calls already running
    on a remote cluster are left to it.
    """
    if engine not in ENGINES:
        raise SweepError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    check_workers(workers)
    if workers is not None:  # more workers than calls would only start idle processes
        workers = min(workers, max(len(args), 1))
    with _new_processes_ended():  # whatever the engine's own clean-up left
        if engine == "local":
            return _map_local(fn, args, workers, on_done)
        if engine == "dask":
            return _map_dask(fn, args, address, workers, on_done)
        return _map_ray(fn, args, address, workers, on_done)


def run_sweep(scenario: str, grids: Sequence[str], *, sets: Sequence[str] = (),
              seeds: Sequence[int] | None = None, engine: str = "local", address: str | None = None,
              workers: int | None = None, periodic_reference: Sequence[float] = (0.1,),
              tol: float = 1e-3,
              progress: Callable[[int, int, list[str] | None, float], None] | None = None) -> dict:
    """Run the sweep and the periodic reference runs.

    Everything is checked before the first point runs (:func:`validate_sweep`, ``engine``,
    :func:`check_workers`); then the points run through :func:`map_points`.

    Parameters
    ----------
    scenario : str
        Scenario file.
    grids : list of str
        ``FIELD=v1,v2,...`` specs; their product is swept.
    sets : list of str
        ``KEY=VALUE`` overrides applied to every point (before the grid values).
    seeds : list of int, optional
        Each point is run once per seed (``simulation.seed``).
    engine, address, workers :
        See the module docstring; ``workers`` an integer >= 1 or None.
    periodic_reference : list of float
        Periods (s) run with ``communication.scheme=periodic`` for the same axes.
    tol : float
        The convergence tolerance of the table and the Pareto plot.
    progress : callable(done, total, overrides, elapsed_s), optional
        Called once every point is checked, with ``(0, total, None, 0.0)`` (``total``: the runs,
        points then references), then as the result of each run arrives, with the number done,
        the total, the run's overrides and the seconds since the runs began.
    """
    import time

    if engine not in ENGINES:
        raise SweepError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    check_workers(workers)
    points, refs = validate_sweep(scenario, grids, sets=sets, seeds=seeds, periodic_reference=periodic_reference)
    args = [(scenario, p, tol) for p in points + refs]
    on_done = None
    if progress is not None:
        done, t0 = [0], time.perf_counter()

        def on_done(i: int) -> None:
            done[0] += 1
            progress(done[0], len(args), list(args[i][1]), time.perf_counter() - t0)

        progress(0, len(args), None, 0.0)
    rows = map_points(run_point, args, engine=engine, address=address, workers=workers, on_done=on_done)
    return {"scenario": str(scenario), "grids": list(grids), "sets": list(sets), "seeds": list(seeds or []),
            "tol": tol, "engine": engine, "rows": rows[:len(points)], "periodic": rows[len(points):]}


def pareto(rows: list[dict]) -> list[int]:
    """Indices of the converged rows not dominated in (time to tol, broadcasts to tol)."""
    ok = [(i, r["time_to_tol"], r["broadcasts_to_tol"]) for i, r in enumerate(rows)
          if r["time_to_tol"] is not None and not r["diverged"]]
    front = []
    for i, t, b in ok:
        if not any((t2 <= t and b2 <= b) and (t2 < t or b2 < b) for _, t2, b2 in ok):
            front.append(i)
    return front


def _fmt(v, spec=".4g"):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def to_markdown(res: dict) -> str:
    """The sweep table (markdown), the periodic references first."""
    tol = res["tol"]
    front = set(pareto(res["rows"]))
    changing = any("graph" in r for r in res["rows"] + res["periodic"])
    ref_name = reference_scheme()
    lines = [f"| run | time to {tol:g} (s) | broadcasts to {tol:g} | vs {ref_name} broadcasts | vs {ref_name} time "
             f"| final error | diverged | Pareto |", "|---|---|---|---|---|---|---|---|"]
    if changing:  # a graph that changes: its disconnected time and smallest lambda2 too
        lines = [lines[0] + " graph changes | disconnected (s) | min lambda2 |", lines[1] + "---|---|---|"]
    ref = next((r for r in res["periodic"] if r["time_to_tol"] is not None), None)
    for r in res["periodic"]:
        lines.append(f"| {' '.join(r['overrides'][-2:] if not res['seeds'] else r['overrides'][-3:-1])} | "
                     f"{_fmt(r['time_to_tol'])} | {_fmt(r['broadcasts_to_tol'], 'd')} | | | "
                     f"{_fmt(r['final_error'], '.2e')} | {r['diverged']} | |" + _graph_cells(r, changing))
    for i, r in enumerate(res["rows"]):
        rb = rt = None
        if ref and r["time_to_tol"] is not None:
            rb = r["broadcasts_to_tol"] / ref["broadcasts_to_tol"]
            rt = r["time_to_tol"] / ref["time_to_tol"]
        grid_part = r["overrides"][len(res["sets"]):]
        lines.append(f"| {' '.join(grid_part)} | {_fmt(r['time_to_tol'])} | {_fmt(r['broadcasts_to_tol'], 'd')} | "
                     f"{_fmt(rb, '.0%')} | {_fmt(rt, '.3f') + ('x' if rt is not None else '')} | "
                     f"{_fmt(r['final_error'], '.2e')} | {r['diverged']} | "
                     f"{'*' if i in front else ''} |" + _graph_cells(r, changing))
    return "\n".join(lines) + "\n"


def _graph_cells(row: dict, changing: bool) -> str:
    """The changing-graph columns of a row ("" when no row of the sweep has a changing graph)."""
    if not changing:
        return ""
    g = row.get("graph")
    if g is None:
        return " | | |"
    return f" {g['graph_changes']} | {_fmt(g['disconnected_s'], '.4g')} | {_fmt(g['min_lambda2'], '.4g')} |"


def plot(res: dict):
    """Broadcasts to tol vs time to tol (:func:`robots_nash.app.plots.pareto`): every sweep point
    labelled with its swept values, the Pareto front, the periodic references; the runs that never
    reached tol in a band at the right edge, at the broadcasts of their whole run."""
    from . import plots

    n_sets = len(res["sets"])
    grid = [r["overrides"][n_sets:] for r in res["rows"]]
    refs = [[o for o in r["overrides"][n_sets:] if not o.startswith("communication.scheme=")]
            for r in res["periodic"]]
    labels = plots.point_labels(grid + refs)
    rows = [dict(r, label=lab, order=i) for i, (r, lab) in enumerate(zip(res["rows"] + res["periodic"], labels))]
    return plots.pareto(rows[:len(grid)], rows[len(grid):], pareto(res["rows"]), tol=res["tol"],
                        reference=reference_scheme(),
                        title=Path(res["scenario"]).stem + ": communication vs convergence")
