"""The run record: what a simulation produced, as plain data.

Plots, tables, videos and ``summary.json`` only *read* a :class:`RunRecord`; nothing in
it refers back to the simulator, the plant or MuJoCo.

In a notebook a record shows itself (:meth:`RunRecord._repr_html_`, :meth:`RunRecord.show`). The
drawing lives in :mod:`robots_nash.app.notebook`; this layer imports no plotting code, so the
package's top level hands it over with :func:`set_viewer` (without one, the HTML is the summary
table alone).
"""
from __future__ import annotations

import html
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..model.topology import algebraic_connectivity, n_components

__all__ = ["STEP_TOLERANCES", "EventLog", "RunRecord", "SafetyLog", "TopologyLog", "set_viewer", "summary_html"]

#: Tolerances (strategy units) whose time to convergence the loop tracks at every step
#: (:attr:`RunRecord.step_time_to`), whatever ``record_every``.
STEP_TOLERANCES = (1e-2, 1e-3)

#: At most this many distinct edge sets get an eigen-solve for lambda_2 (evenly spaced beyond it).
LAMBDA2_MAX_EVALS = 400

_viewer: Callable[[], object] | None = None


def set_viewer(loader: Callable[[], object] | None) -> None:
    """Install ``loader()``, which returns the module drawing records in notebooks: it has
    ``record_html(record) -> str`` and ``show(record, video=None)`` (see :mod:`robots_nash.app.notebook`).
    Called once by ``robots_nash/__init__.py``."""
    global _viewer
    _viewer = loader


@dataclass
class EventLog:
    """Broadcast log: agent ``agents[m]`` broadcast at ``times_s[m]``.

    The initial broadcast of every agent at ``t = 0`` (``t_0^i = 0`` in the paper) is *not*
    in the log; ``every_step`` is True for the continuous scheme, whose agents broadcast
    at every step (the log then stays empty and counts come from ``n_steps``).

    Attributes
    ----------
    n_agents : int
        N.
    agents : numpy.ndarray
        int array (M,), agent index of each broadcast, in time order.
    times_s : numpy.ndarray
        float array (M,), time (s) of each broadcast.
    dt_s : float
        The step (s); broadcasts happen on step boundaries.
    every_step : bool
        True when every agent broadcast at every step.
    n_steps : int
        Number of communication instants after t = 0 that were evaluated.
    """

    n_agents: int
    agents: np.ndarray
    times_s: np.ndarray
    dt_s: float
    every_step: bool = False
    n_steps: int = 0

    def counts(self) -> np.ndarray:
        """Broadcasts per agent after t = 0, int array (N,)."""
        if self.every_step:
            return np.full(self.n_agents, self.n_steps, dtype=int)
        return np.bincount(self.agents, minlength=self.n_agents)

    def agent_times(self, i: int) -> np.ndarray:
        """Broadcast times (s) of agent ``i`` after t = 0, float array."""
        if self.every_step:
            return self.dt_s * np.arange(1, self.n_steps + 1)
        return self.times_s[self.agents == i]

    def intervals(self) -> dict[str, list[float]]:
        """Per-agent min / mean / max inter-event interval (s).

        Intervals are measured from t = 0 (the initial broadcast) to the first event and
        between successive events, as in the paper's Table 2. An agent that never
        broadcast after t = 0 gets ``nan``.
        """
        out: dict[str, list[float]] = {"min": [], "mean": [], "max": []}
        for i in range(self.n_agents):
            t = np.concatenate([[0.0], self.agent_times(i)])
            d = np.diff(t)
            if d.size == 0:
                for key in out:
                    out[key].append(float("nan"))
                continue
            out["min"].append(float(d.min()))
            out["mean"].append(float(d.mean()))
            out["max"].append(float(d.max()))
        return out

    def until(self, time_s: float) -> np.ndarray:
        """Broadcasts per agent in (0, time_s], int array (N,); nan / inf mean the whole run."""
        if not np.isfinite(time_s):
            return self.counts()
        if self.every_step:
            steps = min(self.n_steps, int(np.floor(time_s / self.dt_s + 1e-9)))
            return np.full(self.n_agents, steps, dtype=int)
        mask = self.times_s <= time_s + 1e-12
        return np.bincount(self.agents[mask], minlength=self.n_agents)


@dataclass
class SafetyLog:
    """What the safety filter (:mod:`robots_nash.model.safety`) did during a run.

    Attributes
    ----------
    corrections : numpy.ndarray
        (T, N) float, aligned with ``RunRecord.times_s``: the largest correction
        ``||u_filtered - u_nom||`` (strategy units / s^2) of each robot from that record to the next
        (0: the filter left its control alone; a renderer flashes the robot's safety disc where > 0).
    interventions : numpy.ndarray
        (N,) int, steps at which the filter changed each robot's control.
    stats : dict
        ``interventions`` (robot-steps), ``steps_with_interventions``, ``infeasible_steps`` (steps at
        which some robot's QP was infeasible and the fallback acted), ``infeasible_robot_steps``,
        ``max_correction``, ``min_sensed_distance`` (strategy units, pairs within the sensing
        radius), ``steps`` (filtered steps), ``qp_iterations`` (the QP solvers' iterations) and
        ``warm_starts`` (QPs settled by the robot's last active set).
    min_distance : float
        ``D`` (strategy units).
    """

    corrections: np.ndarray
    interventions: np.ndarray
    stats: dict
    min_distance: float


@dataclass
class TopologyLog:
    """How a graph that changes (:mod:`robots_nash.model.topology`) changed during a run.

    The edge set at step s is ``pairs0`` with every change of a step ``<= s`` applied; between two
    changes it is constant (a *segment*). Everything the theory does not cover is derived from it:
    :meth:`segments`, :meth:`series`, :meth:`summary`.

    Attributes
    ----------
    n_agents : int
    dt_s : float
    n_steps : int
        Steps the run covered (the horizon; segments end there).
    pairs0 : tuple of (M0,) arrays
        The edge set at t = 0: ``(i, j, weight)`` with ``i < j``.
    steps, i, j : (G,) int arrays; weights : (G,) float
        The changes, in step order: pair ``(i, j)`` got ``weights`` (0: the link went down).
    handshakes : int
        Broadcasts made only because a link formed (the handshake).
    params : dict
        The topology's settings (``kind``, radii, ...).
    """

    n_agents: int
    dt_s: float
    n_steps: int
    pairs0: tuple
    steps: np.ndarray
    i: np.ndarray
    j: np.ndarray
    weights: np.ndarray
    handshakes: int = 0
    params: dict = field(default_factory=dict)

    @cached_property
    def _segments(self) -> list:
        edges = {(int(a), int(b)): float(w) for a, b, w in zip(*self.pairs0)}
        starts, sets = [0], [dict(edges)]
        k, G = 0, self.steps.size
        while k < G:
            s = int(self.steps[k])
            while k < G and self.steps[k] == s:
                key, w = (int(self.i[k]), int(self.j[k])), float(self.weights[k])
                if w == 0.0:
                    edges.pop(key, None)
                else:
                    edges[key] = w
                k += 1
            if s == starts[-1]:
                sets[-1] = dict(edges)
            else:
                starts.append(s)
                sets.append(dict(edges))
        return list(zip(starts, [*starts[1:], max(self.n_steps, starts[-1])], sets))

    def segments(self) -> list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]]:
        """``(first_step, end_step, i, j, weights)`` of every constant stretch (end exclusive)."""
        out = []
        for a, b, edges in self._segments:
            keys = sorted(edges)
            ij = np.array(keys, dtype=np.int64).reshape(-1, 2)
            out.append((a, b, ij[:, 0], ij[:, 1], np.array([edges[k] for k in keys], dtype=float)))
        return out

    @property
    def graph_changes(self) -> int:
        """Steps at which the edge set changed."""
        return len(self._segments) - 1

    def edges_at(self, time_s: float) -> np.ndarray:
        """The undirected edges ``(i, j)``, ``i < j`` (M, 2), current at ``time_s``."""
        s = int(np.floor(time_s / self.dt_s + 1e-9))
        starts = [a for a, _, _ in self._segments]
        k = int(np.searchsorted(starts, s, side="right")) - 1
        return np.array(sorted(self._segments[max(k, 0)][2]), dtype=np.int64).reshape(-1, 2)

    @cached_property
    def _stats(self) -> list:
        """Per segment: edges, components, lambda_2 (nan where not evaluated; see LAMBDA2_MAX_EVALS)."""
        segs, N = self.segments(), self.n_agents
        comps = [n_components(N, i, j) for _, _, i, j, _ in segs]
        connected = [k for k, c in enumerate(comps) if c == 1]
        pick = connected if len(connected) <= LAMBDA2_MAX_EVALS else \
            [connected[int(q)] for q in np.linspace(0, len(connected) - 1, LAMBDA2_MAX_EVALS)]
        lam = [0.0 if c > 1 else float("nan") for c in comps]
        for k in pick:
            _, _, i, j, w = segs[k]
            lam[k] = algebraic_connectivity(N, i, j, w)
        return [(a, b, int(i.size), c, lam_k) for (a, b, i, _, _), c, lam_k in zip(segs, comps, lam)]

    def series(self, times_s: np.ndarray) -> dict[str, np.ndarray]:
        """``n_edges``, ``components`` and ``lambda2`` at ``times_s`` (s): each value of the segment
        current at that time (``lambda2`` nan where the segment was not evaluated)."""
        starts = np.array([a for a, _, _, _, _ in self._stats])
        k = np.clip(np.searchsorted(starts, np.floor(np.asarray(times_s) / self.dt_s + 1e-9), side="right") - 1,
                    0, None)
        st = self._stats
        return {"n_edges": np.array([st[q][2] for q in k]), "components": np.array([st[q][3] for q in k]),
                "lambda2": np.array([st[q][4] for q in k], dtype=float)}

    def union_windows(self, window_s: float) -> list[tuple[float, bool]]:
        """For each window ``[k T, (k + 1) T)`` of the run, ``(start_s, union connected)``: whether the
        union of every edge set current in the window is connected."""
        T = max(1, int(round(window_s / self.dt_s)))
        segs, out = self._segments, []
        for w0 in range(0, max(self.n_steps, 1), T):
            keys = set()
            for a, b, edges in segs:
                if a < w0 + T and b > w0:
                    keys.update(edges)
            ij = np.array(sorted(keys), dtype=np.int64).reshape(-1, 2)
            out.append((w0 * self.dt_s, n_components(self.n_agents, ij[:, 0], ij[:, 1]) == 1))
        return out

    def summary(self, union_window_s: float | None = None) -> dict:
        """``graph_changes``, ``disconnected_s``, ``min_lambda2``, ``max_components``, ``handshake_broadcasts``,
        ``lambda2_evaluated`` (segments with an eigen-solve, of ``segments``) and, with a window,
        ``union_window_s``, ``union_windows``, ``union_windows_disconnected``, ``union_always_connected``."""
        st = self._stats
        lam = [x[4] for x in st if np.isfinite(x[4])]
        out = {**self.params, "graph_changes": self.graph_changes,
               "disconnected_s": float(sum((b - a) for a, b, _, c, _ in st if c > 1) * self.dt_s),
               "ever_disconnected": any(c > 1 for _, _, _, c, _ in st),
               "min_lambda2": float(min(lam)) if lam else None, "max_components": int(max(x[3] for x in st)),
               "min_edges": int(min(x[2] for x in st)), "max_edges": int(max(x[2] for x in st)),
               "handshake_broadcasts": int(self.handshakes), "segments": len(st),
               "lambda2_evaluated": int(sum(1 for x in st if np.isfinite(x[4]) and x[3] == 1))}
        if union_window_s is not None:
            wins = self.union_windows(union_window_s)
            bad = [t for t, ok in wins if not ok]
            out.update({"union_window_s": float(union_window_s), "union_windows": len(wins),
                        "union_windows_disconnected": len(bad), "union_always_connected": not bad,
                        "first_disconnected_union_s": bad[0] if bad else None})
        return out


@dataclass
class RunRecord:
    """Everything a run produced.

    Attributes
    ----------
    times_s : numpy.ndarray
        (T,) recorded times (s), decimated by ``record_every`` steps; always includes 0 and
        the final time.
    positions : numpy.ndarray
        (T, N, n) strategies x_i(t), strategy units.
    velocities : numpy.ndarray
        (T, N, n) auxiliary states v_i(t).
    errors : numpy.ndarray
        (T,) ``max_i ||x_i(t) - x_i*||`` (strategy units), or nan when no NE was given.
    estimates : numpy.ndarray
        (T_e, N, N, n) estimate arrays x^i_j(t), decimated further (``estimate_times_s``); empty
        for the aggregate estimator (``meta["estimator"] == "aggregate"``).
    estimate_times_s : numpy.ndarray
        (T_e,) times of ``estimates``.
    final_estimates : numpy.ndarray
        (N, N, n) estimates at the final time; the aggregate estimator's tracking variables
        ``y_i`` (N, m) instead.
    events : EventLog
        All broadcasts.
    nash_equilibrium : numpy.ndarray or None
        (N, n) the NE the errors are measured against.
    dt_s : float
        Integration / control step (s).
    diverged : bool
        True when the run stopped early on divergence.
    message : str
        Human-readable note (empty on success; why it stopped when diverged).
    meta : dict
        Free-form facts about the run (scheme, parameters, plant) for summaries.
    safety : SafetyLog or None
        The safety filter's log (None when the run had no filter).
    topology : TopologyLog or None
        How the graph changed (None for a fixed graph).
    step_time_to : dict
        ``{tol: time_s}``: :meth:`time_to` of each tolerance of :data:`STEP_TOLERANCES` at step
        resolution, from the error at every step the loop evaluated (not only the recorded ones);
        empty when the run had no NE or nothing was evaluated.
    headings : numpy.ndarray or None
        (T, N) rad, aligned with ``times_s``: the robots' true headings, as a wheeled plant recorded them
        (MuJoCo's body yaw in (-pi, pi], the ideal twin's unwrapped; nan in a diverged run's appended last
        row); None for point masses.
    wheel_speeds : numpy.ndarray or None
        (T, N, 2) rad/s (left, right), aligned with ``times_s``: MuJoCo's wheel joint velocities (the ideal
        twin: ``(v -+ b w) / r`` of rolling without slip); None for point masses.
    """

    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    errors: np.ndarray
    estimates: np.ndarray
    estimate_times_s: np.ndarray
    final_estimates: np.ndarray
    events: EventLog
    nash_equilibrium: np.ndarray | None
    dt_s: float
    diverged: bool = False
    message: str = ""
    meta: dict = field(default_factory=dict)
    safety: SafetyLog | None = None
    topology: TopologyLog | None = None
    step_time_to: dict = field(default_factory=dict)
    headings: np.ndarray | None = None
    wheel_speeds: np.ndarray | None = None

    @property
    def n_agents(self) -> int:
        return self.positions.shape[1]

    @property
    def dim(self) -> int:
        return self.positions.shape[2]

    @property
    def final_positions(self) -> np.ndarray:
        """(N, n) positions at the last recorded time (nan when nothing was recorded yet)."""
        if len(self.positions) == 0:
            return np.full(self.positions.shape[1:], np.nan)
        return self.positions[-1]

    @property
    def final_error(self) -> float:
        """``max_i ||x_i(T) - x_i*||`` at the last recorded time (nan when nothing was recorded yet)."""
        return float(self.errors[-1]) if len(self.errors) else math.nan

    def summary(self) -> dict:
        """The headline facts as plain Python values (what the notebook table shows).

        Keys: ``agents, dim, duration_s, dt_s, recorded, final_error, time_to_1e-2,
        time_to_1e-3, broadcasts_total, broadcasts, diverged, message`` (times in s; errors in
        strategy units; ``None`` where there is no value).
        """
        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)
        counts = self.events.counts()
        duration = float(self.times_s[-1]) if self.times_s.size else None  # a record taken before any step
        return {"agents": self.n_agents, "dim": self.dim, "duration_s": duration,
                "dt_s": float(self.dt_s), "recorded": int(self.times_s.size),
                "final_error": num(self.final_error), "time_to_1e-2": num(self.time_to(1e-2)),
                "time_to_1e-3": num(self.time_to(1e-3)), "broadcasts_total": int(counts.sum()),
                "broadcasts": [int(c) for c in counts], "diverged": bool(self.diverged), "message": self.message}

    def __repr__(self) -> str:
        """A few lines of :meth:`summary`: N, n, the time simulated and its steps, the scheme, the final
        error, the broadcasts and the times to the tolerances reached; never the arrays (a record of a
        long run holds millions of numbers)."""
        s, m = self.summary(), self.meta
        steps = m.get("n_steps", self.events.n_steps)
        scheme = m.get("scheme", "?")
        duration = "nothing recorded" if s["duration_s"] is None else f"{s['duration_s']:g} s"
        err = "-" if s["final_error"] is None else f"{s['final_error']:.3e}"
        shown = s["broadcasts"] if len(s["broadcasts"]) <= 12 else [*s["broadcasts"][:12], "..."]
        reached = [f"{tol}: {s[f'time_to_{tol}']:g} s" for tol in ("1e-2", "1e-3")
                   if s[f"time_to_{tol}"] is not None]
        lines = [f"RunRecord: N = {s['agents']} robots, n = {s['dim']}, {duration} ({steps} steps of "
                 f"dt = {s['dt_s']:g} s), scheme {scheme}",
                 f"  final error max_i ||x_i - x_i*|| = {err}; time to " + ("; ".join(reached) or "1e-2: not reached"),
                 f"  broadcasts after t = 0: {s['broadcasts_total']} (per agent {', '.join(map(str, shown))})"]
        if s["diverged"]:
            lines.append(f"  diverged: {s['message']}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        """A summary table and the error plot (an inline PNG), for Jupyter (the table alone while
        nothing is recorded: there is no curve to plot)."""
        if _viewer is None or self.times_s.size == 0:
            return summary_html(self)
        return _viewer().record_html(self)

    def show(self, video: str | None = None) -> None:
        """Display the run in a notebook: the summary, the figures of ``run`` and the video.

        Parameters
        ----------
        video : str or path-like, optional
            An MP4 to play inline; default the last one :func:`robots_nash.render.video.write_video`
            wrote of this record (``meta["video_path"]``), if any.
        """
        if _viewer is None:
            raise RuntimeError("RunRecord.show() needs robots_nash's notebook viewer (import robots_nash)")
        _viewer().show(self, video)

    def time_to(self, tol: float) -> float:
        """First time after which the error stays below ``tol`` (s); nan if never (or nothing was
        recorded yet).

        For a tolerance of :data:`STEP_TOLERANCES` (:attr:`step_time_to`) this is at step
        resolution: the step after the last step at which the error was ``>= tol`` (or not finite),
        whatever ``record_every``. Other tolerances are read from the recorded errors, so their
        time is at the resolution of the record (``record_every`` steps).
        """
        if tol in self.step_time_to:
            return float(self.step_time_to[tol])
        if self.times_s.size == 0:
            return math.nan
        above = np.nonzero(~(self.errors < tol))[0]
        if above.size == 0:
            return float(self.times_s[0])
        last = above[-1]
        if last + 1 >= self.times_s.size:
            return float("nan")
        return float(self.times_s[last + 1])


def summary_html(record: RunRecord) -> str:
    """:meth:`RunRecord.summary` as an HTML table (plain text, no plot)."""
    s = record.summary()

    def fmt(v, unit=""):
        if v is None:
            return "&ndash;"
        if isinstance(v, float):
            return f"{v:.3g}{unit}" if abs(v) >= 1e-2 or v == 0 else f"{v:.2e}{unit}"
        return html.escape(str(v)) + unit

    shown = s["broadcasts"] if len(s["broadcasts"]) <= 12 else s["broadcasts"][:12] + ["..."]
    rows = [("robots N, dimension n", f"{s['agents']}, {s['dim']}"),
            ("simulated", f"{fmt(s['duration_s'], ' s')} (dt = {fmt(s['dt_s'], ' s')}, {s['recorded']} records)"),
            ("final error max<sub>i</sub> |x<sub>i</sub> &minus; x<sub>i</sub>*|", fmt(s["final_error"])),
            ("time to 1e-2 / 1e-3", f"{fmt(s['time_to_1e-2'], ' s')} / {fmt(s['time_to_1e-3'], ' s')}"),
            ("broadcasts after t = 0", f"{s['broadcasts_total']} (per agent: {html.escape(str(shown))})")]
    if s["diverged"]:
        rows.append(("diverged", html.escape(s["message"])))
    body = "".join(f"<tr><th style='text-align:left'>{k}</th><td style='text-align:left'>{v}</td></tr>"
                   for k, v in rows)
    return f"<table><caption style='text-align:left'><b>RunRecord</b></caption>{body}</table>"
