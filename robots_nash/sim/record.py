"""The run record: what a simulation produced, as plain data.

Plots, tables, videos and ``summary.json`` only *read* a :class:`RunRecord`; nothing in
it refers back to the simulator, the plant or MuJoCo.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["EventLog", "RunRecord", "SafetyLog"]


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

    def time_to(self, tol: float) -> float:
        """First recorded time after which the error stays below ``tol`` (s); nan if never."""
        above = np.nonzero(~(self.errors < tol))[0]
        if above.size == 0:
            return float(self.times_s[0])
        last = above[-1]
        if last + 1 >= self.times_s.size:
            return float("nan")
        return float(self.times_s[last + 1])
