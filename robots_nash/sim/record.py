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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["EventLog", "RunRecord", "SafetyLog", "set_viewer", "summary_html"]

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
        radius), ``steps`` (filtered steps).
    min_distance : float
        ``D`` (strategy units).
    """

    corrections: np.ndarray
    interventions: np.ndarray
    stats: dict
    min_distance: float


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
        (T_e, N, N, n) estimate arrays x^i_j(t), decimated further (``estimate_times_s``).
    estimate_times_s : numpy.ndarray
        (T_e,) times of ``estimates``.
    final_estimates : numpy.ndarray
        (N, N, n) estimates at the final time.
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

    @property
    def n_agents(self) -> int:
        return self.positions.shape[1]

    @property
    def dim(self) -> int:
        return self.positions.shape[2]

    @property
    def final_positions(self) -> np.ndarray:
        """(N, n) positions at the last recorded time."""
        return self.positions[-1]

    @property
    def final_error(self) -> float:
        """``max_i ||x_i(T) - x_i*||`` at the last recorded time."""
        return float(self.errors[-1])

    def summary(self) -> dict:
        """The headline facts as plain Python values (what the notebook table shows).

        Keys: ``agents, dim, duration_s, dt_s, recorded, final_error, time_to_1e-2,
        time_to_1e-3, broadcasts_total, broadcasts, diverged, message`` (times in s; errors in
        strategy units; ``None`` where there is no value).
        """
        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)
        counts = self.events.counts()
        return {"agents": self.n_agents, "dim": self.dim, "duration_s": float(self.times_s[-1]),
                "dt_s": float(self.dt_s), "recorded": int(self.times_s.size),
                "final_error": num(self.final_error), "time_to_1e-2": num(self.time_to(1e-2)),
                "time_to_1e-3": num(self.time_to(1e-3)), "broadcasts_total": int(counts.sum()),
                "broadcasts": [int(c) for c in counts], "diverged": bool(self.diverged), "message": self.message}

    def _repr_html_(self) -> str:
        """A summary table and the error plot (an inline PNG), for Jupyter."""
        if _viewer is None:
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
        """First recorded time after which the error stays below ``tol`` (s); nan if never."""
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
