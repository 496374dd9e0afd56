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
cluster that cannot be started or reached, is a :class:`SweepError`; an exception raised by
a point itself propagates (Ray wraps it in a ``RayTaskError`` that is also an instance of
the original class).

Results are plain rows (dicts) in grid order, identical whatever the engine: each point is
a pure function of (scenario file, overrides).
"""
from __future__ import annotations

import itertools
import logging
import math
import os
from collections.abc import Sequence
from pathlib import Path

from ..errors import RobotsNashError

__all__ = ["ENGINES", "SweepError", "expand", "pareto", "parse_grid", "plot", "run_point", "run_sweep",
           "to_markdown"]

ENGINES = ("local", "dask", "ray")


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


def _map_local(fn, args, workers):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        return list(ex.map(fn, *zip(*args)))


def _map_dask(fn, args, address, workers):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise SweepError(f"--engine dask: dask.distributed is not installed ({exc}); "
                         f"pip install 'robots_nash[dask]'") from None
    if address in (None, "local"):
        with LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            return client.gather(client.map(fn, *zip(*args), pure=False))
    with Client(address) as client:
        return client.gather(client.map(fn, *zip(*args), pure=False))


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


def _map_ray(fn, args, address, workers):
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
            ray.init(**kwargs, logging_level=logging.WARNING)
        except Exception as exc:  # ConnectionError, ValueError, RuntimeError ... depending on the failure
            ray.shutdown()  # whatever a failed start left running
            where = f"start a local Ray with {kwargs['num_cpus']} CPUs" if local else f"connect to Ray at {address!r}"
            raise SweepError(f"--engine ray: could not {where}: {type(exc).__name__}: {exc}") from None
        started = True
    try:
        remote = ray.remote(fn)
        return ray.get([remote.remote(*a) for a in args])
    finally:
        if started:
            ray.shutdown()


def run_sweep(scenario: str, grids: Sequence[str], *, sets: Sequence[str] = (),
              seeds: Sequence[int] | None = None, engine: str = "local", address: str | None = None,
              workers: int | None = None, periodic_reference: Sequence[float] = (0.1,),
              tol: float = 1e-3) -> dict:
    """Run the sweep and the periodic reference runs.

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
        See the module docstring.
    periodic_reference : list of float
        Periods (s) run with ``communication.scheme=periodic`` for the same axes.
    tol : float
        The convergence tolerance of the table and the Pareto plot.
    """
    if engine not in ENGINES:
        raise SweepError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    from .config import load_setup
    load_setup(scenario, list(sets))  # validate the base once, up front
    points = [list(sets) + p for p in expand(grids, seeds)]
    for p in points:  # validate every point before running anything
        load_setup(scenario, p)
    refs = [list(sets) + ["communication.scheme=\"periodic\"", f"communication.period_s={d}"]
            + ([] if not seeds else [f"simulation.seed={seeds[0]}"]) for d in periodic_reference]
    args = [(scenario, p, tol) for p in points + refs]
    if engine == "local":
        rows = _map_local(run_point, args, workers)
    elif engine == "dask":
        rows = _map_dask(run_point, args, address, workers)
    else:
        rows = _map_ray(run_point, args, address, workers)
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
    lines = [f"| run | time to {tol:g} (s) | broadcasts to {tol:g} | vs periodic broadcasts | vs periodic time "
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
    """Broadcasts to tol vs time to tol: sweep points, the Pareto front, periodic references."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    rows = res["rows"]
    pts = [(r["time_to_tol"], r["broadcasts_to_tol"]) for r in rows if r["time_to_tol"] is not None]
    if pts:
        ax.scatter(*zip(*pts), s=18, color="tab:blue", alpha=0.6, label="event-triggered sweep")
    front = sorted((rows[i]["time_to_tol"], rows[i]["broadcasts_to_tol"]) for i in pareto(rows))
    if front:
        ax.plot(*zip(*front), "-o", color="tab:red", ms=4, label="Pareto front")
    per = [(r["time_to_tol"], r["broadcasts_to_tol"]) for r in res["periodic"] if r["time_to_tol"] is not None]
    if per:
        ax.scatter(*zip(*per), marker="s", s=40, color="black", label="periodic")
    ax.set_xlabel(f"time to {res['tol']:g} (s)")
    ax.set_ylabel(f"broadcasts to {res['tol']:g} (all agents)")
    ax.set_title(Path(res["scenario"]).stem + ": communication vs convergence")
    ax.grid(alpha=0.3)
    if pts or per:  # no point reached tol (all diverged, say): nothing to name, and Matplotlib would warn
        ax.legend(fontsize="small")
    return fig
