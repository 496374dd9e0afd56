"""Figures read from run records (matplotlib, Agg canvas; never pyplot's global state).

Every function takes a :class:`~robots_nash.sim.record.RunRecord` (or several) and returns a
:class:`matplotlib.figure.Figure`; :mod:`robots_nash.app.outputs` saves them. Agents are
labelled 1..N, as in the paper's figures.

Long runs are drawn thinned, so that a figure's memory and time do not grow with the run
(a figure is about 840 pixels wide): a line of more than :data:`MAX_POINTS` samples is
drawn as the minimum and maximum of each of ``MAX_POINTS / 2`` consecutive blocks (its
envelope: no spike is lost), broadcast ticks are kept at most :data:`EVENT_SLOTS` per agent
(one per ``duration / EVENT_SLOTS`` seconds) and cumulative counts at most :data:`MAX_POINTS`. Shorter runs are
drawn exactly as recorded.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..sim.record import STEP_TOLERANCES, RunRecord

__all__ = ["EVENT_SLOTS", "MAX_POINTS", "RUN_FIGURES", "TOLERANCES", "broadcasts", "compare", "envelope", "error",
           "events", "graph", "strategies", "thin_times"]

#: Tolerance lines drawn on error plots (strategy units).
TOLERANCES = STEP_TOLERANCES  # the ones the loop tracks at step resolution
#: Longest line drawn as recorded (samples); longer ones are drawn as their envelope.
MAX_POINTS = 4000
#: Most broadcast ticks drawn per agent in the raster (one per ``duration / EVENT_SLOTS``).
EVENT_SLOTS = 1000


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` thinned to at most ``max_points`` (+ 1) samples per column, keeping the envelope.

    Parameters
    ----------
    t : numpy.ndarray
        (T,) times.
    y : numpy.ndarray
        (T,) or (T, k) values (k lines sharing ``t``).

    Returns
    -------
    t2, y2 : numpy.ndarray
        Unchanged when ``T <= max_points``. Otherwise, for each of ``B = max_points // 2``
        blocks of consecutive samples, the block's minimum and maximum of each column in
        their order of occurrence, at the block's first and last time; then the last sample.
    """
    T = len(t)
    if T <= max_points:
        return t, y
    B = max(1, max_points // 2)
    w = (T - 1) // B  # samples per block; the tail goes to the final sample
    used = w * B
    blocks = y[:used].reshape(B, w, *y.shape[1:])  # a view
    y2 = np.empty((2 * B + 1, *y.shape[1:]))
    per = max(1, 2**16 // max(1, w * int(np.prod(y.shape[1:], dtype=int))))  # argmin copies: in pieces
    for b0 in range(0, B, per):
        part = blocks[b0:b0 + per]
        lo, hi = part.argmin(axis=1)[:, None], part.argmax(axis=1)[:, None]
        ymin, ymax = np.take_along_axis(part, lo, 1)[:, 0], np.take_along_axis(part, hi, 1)[:, 0]
        first = (lo <= hi)[:, 0]
        y2[2 * b0:2 * (b0 + len(part)):2] = np.where(first, ymin, ymax)
        y2[2 * b0 + 1:2 * (b0 + len(part)):2] = np.where(first, ymax, ymin)
    y2[-1] = y[-1]
    t2 = np.empty(2 * B + 1)
    t2[0:-1:2], t2[1:-1:2], t2[-1] = t[0:used:w], t[w - 1:used:w], t[-1]
    return t2, y2


def thin_times(times: np.ndarray, span: float, max_points: int = MAX_POINTS) -> np.ndarray:
    """Sorted event ``times`` with at most one per ``span / max_points`` seconds (the first of
    each such slot); unchanged when there are at most ``max_points``."""
    if len(times) <= max_points or not span > 0:
        return times
    slot = np.floor(np.asarray(times) * (max_points / span))
    keep = np.r_[True, slot[1:] != slot[:-1]]
    return times[keep]


def _cumulative(t: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The (x, y) of the step curve of the cumulative count of the sorted events ``t`` on [0, T],
    with at most about :data:`MAX_POINTS` steps (the count at the last event of each slot)."""
    counts = np.arange(1, t.size + 1)
    if t.size > MAX_POINTS and T > 0:
        slot = np.floor(t * (MAX_POINTS / T))
        last = np.r_[slot[1:] != slot[:-1], True]
        t, counts = t[last], counts[last]
    return np.r_[0.0, t, T], np.r_[0, counts, counts[-1] if counts.size else 0]


def _figure(nrows: int = 1, height: float = 3.6) -> tuple[Figure, list]:
    fig = Figure(figsize=(7.0, height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(nrows, 1, r + 1) for r in range(nrows)]
    return fig, axes


def _colours(n: int) -> list:
    from matplotlib import colormaps
    cmap = colormaps["tab10" if n <= 10 else "viridis"]
    return [cmap(i if n <= 10 else i / max(1, n - 1)) for i in range(n)]


def _legend(ax, n: int) -> None:
    """One legend outside the axes, right of the figure (up to 10 agents)."""
    if n <= 10:
        ax.figure.legend(*ax.get_legend_handles_labels(), fontsize="small",
                         loc="outside right upper")


def strategies(record: RunRecord, title: str = "") -> Figure:
    """Each strategy coordinate ``x_i(t)`` vs time, the NE ``x_i*`` dashed (Fig. 1 / Fig. 3)."""
    N, n = record.n_agents, record.dim
    fig, axes = _figure(n, height=3.6 if n == 1 else 2.8)
    col = _colours(N)
    for c, ax in enumerate(axes):
        t, y = envelope(record.times_s, record.positions[:, :, c])
        for i in range(N):
            ax.plot(t, y[:, i], color=col[i], lw=1.4, label=f"agent {i + 1}")
            if record.nash_equilibrium is not None:
                ax.axhline(record.nash_equilibrium[i, c], color=col[i], ls="--", lw=0.9)
        ax.set_ylabel("$x_i(t)$" if n == 1 else f"$x_{{i,{c + 1}}}(t)$")
        _one_instant(ax, record)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    _legend(axes[0], N)
    axes[0].set_title(title or "Strategies (dashed: Nash equilibrium)")
    return fig


def events(record: RunRecord, title: str = "") -> Figure:
    """Triggering times of every agent after t = 0, one raster row per agent (Fig. 5)."""
    N = record.n_agents
    fig, (ax,) = _figure(1, height=max(2.4, 0.45 * N + 1.2) if N <= 20 else 6.0)
    col = _colours(N)
    T = float(record.times_s[-1])
    ax.eventplot([thin_times(record.events.agent_times(i), T, EVENT_SLOTS) for i in range(N)],
                 lineoffsets=np.arange(1, N + 1), linelengths=0.7, linewidths=0.8, colors=col)
    if N <= 20:
        ax.set_yticks(np.arange(1, N + 1))
    ax.set_ylim(0.4, N + 0.6)
    ax.set_xlim(0.0, _span(record))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("agent")
    ax.set_title(title or "Broadcast (triggering) times")
    return fig


def error(record: RunRecord, title: str = "") -> Figure:
    """``max_i ||x_i(t) - x_i*||`` vs time, log scale, with the tolerance lines."""
    fig, (ax,) = _figure(1)
    ax.semilogy(*envelope(record.times_s, _positive(record.errors)), color="k", lw=1.4)
    _tolerance_lines(ax)
    _one_instant(ax, record)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$\max_i \|x_i - x_i^*\|$")
    ax.set_title(title or "Distance to the Nash equilibrium")
    return fig


def broadcasts(record: RunRecord, title: str = "") -> Figure:
    """Cumulative broadcasts of each agent vs time (t = 0 not counted)."""
    N = record.n_agents
    fig, (ax,) = _figure(1)
    col = _colours(N)
    T = float(record.times_s[-1])
    for i in range(N):
        ax.step(*_cumulative(record.events.agent_times(i), T), where="post",
                color=col[i], lw=1.2, label=f"agent {i + 1}")
    _one_instant(ax, record)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("broadcasts")
    ax.grid(alpha=0.3)
    _legend(ax, N)
    ax.set_title(title or "Cumulative broadcasts per agent")
    return fig


def compare(records: Mapping[str, RunRecord], title: str = "") -> Figure:
    """Error (log) and cumulative broadcasts (all agents) vs time, one line per scheme."""
    fig, (ax_e, ax_b) = _figure(2, height=3.2)
    col = _colours(len(records))
    for (name, rec), c in zip(records.items(), col):
        label = name + (" (diverged)" if rec.diverged else "")
        ax_e.semilogy(*envelope(rec.times_s, _positive(rec.errors)), color=c, lw=1.3, label=label)
        t = np.sort(np.concatenate([rec.events.agent_times(i) for i in range(rec.n_agents)]))
        T = float(rec.times_s[-1])
        ax_b.step(*_cumulative(t, T), where="post", color=c, lw=1.3, label=label)
    _tolerance_lines(ax_e)
    if records and all(_span(r) > float(r.times_s[-1]) for r in records.values() if r.times_s.size):
        for ax in (ax_e, ax_b):  # every run ended at t = 0: give the time axis one step
            ax.set_xlim(0.0, max(_span(r) for r in records.values()))
    ax_e.set_ylabel(r"$\max_i \|x_i - x_i^*\|$")
    if records:
        ax_e.legend(fontsize="small")
    ax_e.set_title(title or "Communication schemes compared")
    ax_b.set_ylabel("broadcasts (all agents)")
    ax_b.set_xlabel("time (s)")
    ax_b.grid(alpha=0.3)
    return fig


def graph(record: RunRecord, title: str = "") -> Figure:
    """A graph that changes (``record.topology``): ``lambda_2(L(t))`` (top), connected components and
    edges (bottom) vs time, as step curves over the segments between link changes (exact, not sampled).

    ``lambda_2`` is 0 while the graph is disconnected (shaded on both axes); segments whose
    ``lambda_2`` was not evaluated (more than ``LAMBDA2_MAX_EVALS`` connected ones) are left out.
    """
    log = record.topology
    if log is None:
        raise ValueError("graph(): the run's graph is fixed (record.topology is None)")
    fig, (ax_l, ax_c) = _figure(2, height=2.8)
    segs = log.series(np.array([a * log.dt_s for a, _, _, _, _ in log.segments()]))
    starts = np.array([a for a, _, _, _, _ in log.segments()], dtype=float) * log.dt_s
    end = float(log.n_steps * log.dt_s)
    t = np.r_[starts, end]

    def steps(y):  # a step curve: each segment's value from its start to the next
        return t, np.r_[y, y[-1]]

    lam, comp, edges = segs["lambda2"], segs["components"], segs["n_edges"]
    ax_l.step(*steps(lam), where="post", color="tab:blue", lw=1.4)
    ax_l.set_ylabel(r"$\lambda_2(L(t))$")
    ax_l.set_ylim(bottom=0.0)
    ax_c.step(*steps(comp), where="post", color="tab:red", lw=1.4, label="connected components")
    ax_c.set_ylabel("components", color="tab:red")
    ax_c.set_ylim(0.0, max(2.0, float(comp.max()) + 0.5))
    ax_c.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax_e = ax_c.twinx()
    ax_e.step(*steps(edges), where="post", color="0.35", lw=1.1, ls="--", label="edges")
    ax_e.set_ylabel("edges (dashed)")
    ax_e.set_ylim(bottom=0.0)
    ax_e.yaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in (ax_l, ax_c):
        for a, b, c in zip(t[:-1], t[1:], comp):
            if c > 1:
                ax.axvspan(a, b, color="tab:red", alpha=0.12, lw=0)
        ax.set_xlim(0.0, end)
        ax.grid(alpha=0.3)
    ax_c.set_xlabel("time (s)")
    sm = log.summary()
    ax_l.set_title(title or f"Communication graph ({sm['kind']}): {sm['graph_changes']} changes, disconnected "
                            f"{sm['disconnected_s']:.3g} s (shaded)", fontsize="medium")
    return fig


def _span(record: RunRecord) -> float:
    """The time axis' extent (s): the run's last recorded time, at least one step (a run that
    diverged at its first step has one record, at t = 0: Matplotlib refuses a zero-width axis)."""
    t = record.times_s
    last = float(t[-1]) if t.size and np.isfinite(t[-1]) else 0.0
    return max(last, float(record.dt_s))


def _one_instant(ax, record: RunRecord) -> None:
    """A record of one instant (a run that diverged at its first step): the time axis spans one step
    (left alone otherwise)."""
    if _span(record) > (float(record.times_s[-1]) if record.times_s.size else 0.0):
        ax.set_xlim(0.0, _span(record))


def _positive(err: np.ndarray) -> np.ndarray:
    """Errors with exact zeros lifted to the smallest positive double (log axes)."""
    err = np.asarray(err, dtype=float)
    return np.where(err == 0, np.finfo(float).tiny, err)


def _tolerance_lines(ax) -> None:
    for tol in TOLERANCES:
        ax.axhline(tol, color="0.5", ls=":", lw=0.9)
    ax.grid(alpha=0.3, which="both")


#: The figures ``run`` writes: file stem -> function (plus ``graph.png``, :func:`graph`, for a graph that changes).
RUN_FIGURES = {"strategies": strategies, "events": events, "error": error, "broadcasts": broadcasts}
