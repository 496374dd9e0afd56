"""Figures read from run records (matplotlib, Agg canvas; never pyplot's global state).

Every function takes a :class:`~robots_nash.sim.record.RunRecord` (or several; :func:`pareto` the
rows of a sweep) and returns a :class:`matplotlib.figure.Figure`; :mod:`robots_nash.app.outputs`
saves them, in each of ``output.figure_formats``. Agents are labelled 1..N, as in the paper's figures.

Long runs are drawn thinned, so that a figure's memory and time do not grow with the run
(a figure is about 840 pixels wide): a line of more than :data:`MAX_POINTS` samples is
drawn as the minimum and maximum of each of ``MAX_POINTS / 2`` consecutive blocks (its
envelope: no spike is lost), broadcast ticks are kept at most :data:`EVENT_SLOTS` per agent
(one per ``duration / EVENT_SLOTS`` seconds) and cumulative counts at most :data:`MAX_POINTS`. Shorter runs are
drawn exactly as recorded.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..physics.palette import palette
from ..sim.record import STEP_TOLERANCES, RunRecord

__all__ = ["EVENTS_PER_BIN", "EVENT_SLOTS", "LEGEND_AGENTS", "MAX_LABELS", "MAX_POINTS", "RATE_BINS", "RUN_FIGURES",
           "TOLERANCES", "broadcast_rates", "broadcasts", "compare", "envelope", "error", "events", "graph", "pareto",
           "point_labels", "strategies", "thin_times"]

#: Most agents drawn as lines of their own with a legend entry each; more are drawn as collections.
LEGEND_AGENTS = 10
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


def _colours(n: int) -> np.ndarray:
    """Each agent's colour, the one its robot wears in the scene, the video and the viewer (n, 4) RGBA."""
    return palette(n)


def _legend(ax, n: int) -> None:
    """One legend outside the axes, right of the figure (up to :data:`LEGEND_AGENTS` agents)."""
    if n <= LEGEND_AGENTS:
        ax.figure.legend(*ax.get_legend_handles_labels(), fontsize="small",
                         loc="outside right upper")


def _many_lines(ax, t: np.ndarray, y: np.ndarray, ne: np.ndarray | None, col: np.ndarray) -> None:
    """Every agent's line ``y[:, i]`` over ``t`` and its NE ``ne[i]`` dashed across the axes, as two
    collections: one artist each instead of ``2 N`` lines (a swarm's figure then draws in a fraction
    of the time), drawn as :meth:`~matplotlib.axes.Axes.plot` and
    :meth:`~matplotlib.axes.Axes.axhline` would draw them, the lines under the NE."""
    lines = LineCollection(np.stack(np.broadcast_arrays(t[None, :], y.T), axis=-1), colors=col,
                           linewidths=1.4, zorder=2.0)
    ax.add_collection(lines, autolim=True)
    if ne is not None:
        ends = np.stack([np.zeros_like(ne), ne, np.ones_like(ne), ne], axis=-1).reshape(-1, 2, 2)
        ax.add_collection(LineCollection(ends, colors=col, linewidths=0.9, linestyles="--", zorder=2.0,
                                         transform=ax.get_yaxis_transform()), autolim=False)
        ax.update_datalim(np.column_stack([np.full(ne.shape, t[0]), ne]), updatex=False)
    ax.autoscale_view()


def strategies(record: RunRecord, title: str = "") -> Figure:
    """Each strategy coordinate ``x_i(t)`` vs time, the NE ``x_i*`` dashed (Fig. 1 / Fig. 3)."""
    N, n = record.n_agents, record.dim
    fig, axes = _figure(n, height=3.6 if n == 1 else 2.8)
    col = _colours(N)
    for c, ax in enumerate(axes):
        t, y = envelope(record.times_s, record.positions[:, :, c])
        ne = None if record.nash_equilibrium is None else record.nash_equilibrium[:, c]
        if N <= LEGEND_AGENTS:
            for i in range(N):
                ax.plot(t, y[:, i], color=col[i], lw=1.4, label=f"agent {i + 1}")
                if ne is not None:
                    ax.axhline(ne[i], color=col[i], ls="--", lw=0.9)
        else:
            _many_lines(ax, t, y, ne, col)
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


#: Most time bins of the per-agent rate strip of :func:`broadcasts`.
RATE_BINS = 80
#: Broadcasts an agent makes in a bin of the rate strip, on average, at least (down to 10 bins): fewer
#: would show the rate quantised in steps of one broadcast per bin, noise rather than trend.
EVENTS_PER_BIN = 8


def _total_broadcasts(record: RunRecord, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The step curve (x, y) of the cumulative broadcasts of all agents on [0, T]."""
    ev = record.events
    if ev.every_step:  # every agent at every step: N broadcasts per step, no N-fold time array
        x, y = _cumulative(ev.agent_times(0), T)
        return x, y * ev.n_agents
    return _cumulative(np.asarray(ev.times_s, dtype=float), T)


def broadcast_rates(record: RunRecord, bins: int = RATE_BINS) -> tuple[np.ndarray, np.ndarray]:
    """Broadcasts per agent and time bin, and the bins' edges.

    Returns
    -------
    counts : numpy.ndarray
        (N, B) int, broadcasts of agent i (0-based) in bin b (t = 0 not counted); each row sums
        to the agent's :meth:`~robots_nash.sim.record.EventLog.counts`.
    edges : numpy.ndarray
        (B + 1,) bin edges (s), equal bins over the run: at most ``bins`` and one per step, and
        about :data:`EVENTS_PER_BIN` broadcasts per agent and bin on average (at least 10 bins).
    """
    ev, span = record.events, _span(record)
    per_agent = float(ev.counts().sum()) / max(1, ev.n_agents)
    B = int(max(1, min(bins, round(span / record.dt_s), max(10, round(per_agent / EVENTS_PER_BIN)))))
    edges = np.linspace(0.0, span, B + 1)
    if ev.every_step:
        row = np.histogram(ev.agent_times(0), edges)[0]
        return np.tile(row, (ev.n_agents, 1)), edges
    counts = np.histogram2d(np.asarray(ev.agents, dtype=float), np.asarray(ev.times_s, dtype=float),
                            bins=(np.arange(ev.n_agents + 1) - 0.5, edges))[0]
    return counts.astype(int), edges


def broadcasts(record: RunRecord, title: str = "") -> Figure:
    """Broadcasts (t = 0 not counted): the total of all agents vs time, with the mean per agent on the
    right axis and the broadcasts until each tolerance was reached (top); each agent's rate over time
    as one strip per agent, with its total on the right (bottom)."""
    N, T = record.n_agents, float(record.times_s[-1]) if record.times_s.size else 0.0
    strip = max(1.4, 0.24 * N + 0.6) if N <= 20 else 3.2
    fig = Figure(figsize=(7.0, 2.6 + strip), layout="constrained")
    FigureCanvasAgg(fig)
    ax_t, ax_r = fig.subplots(2, 1, sharex=True, height_ratios=[2.6, strip])
    x, y = _total_broadcasts(record, T)
    ax_t.step(x, y, where="post", color="k", lw=1.4)
    ax_t.set_ylabel("broadcasts (all agents)")
    ax_t.set_ylim(bottom=0.0)
    ax_t.yaxis.set_major_locator(MaxNLocator(integer=True))
    mean = ax_t.secondary_yaxis("right", functions=(lambda v: v / N, lambda v: v * N))
    mean.set_ylabel("mean per agent")
    for tol, ls in zip(TOLERANCES, ("--", ":")):
        t_tol = record.time_to(tol)
        if np.isfinite(t_tol):
            until = int(record.events.until(t_tol).sum())
            ax_t.axvline(t_tol, color="tab:red", ls=ls, lw=1.0,
                         label=f"error < {tol:g} from {t_tol:.3g} s: {until} broadcasts")
    if ax_t.get_legend_handles_labels()[0]:
        ax_t.legend(fontsize="small", loc="upper left")
    ax_t.grid(alpha=0.3)
    ax_t.set_title(title or "Broadcasts: total (top), rate per agent (bottom)")
    counts, edges = broadcast_rates(record)
    rate = counts / np.diff(edges)[None, :]
    image = ax_r.imshow(rate, aspect="auto", origin="lower", interpolation="nearest", cmap="viridis",
                        extent=(edges[0], edges[-1], 0.5, N + 0.5), vmin=0.0)
    fig.colorbar(image, ax=ax_r, label="broadcasts / s", pad=0.02)
    ax_r.set_ylabel("agent")
    ax_r.set_xlabel("time (s)")
    if N <= 20:
        ax_r.set_yticks(np.arange(1, N + 1))
        total = ax_r.secondary_yaxis("right")
        total.set_yticks(np.arange(1, N + 1), labels=[str(c) for c in record.events.counts()], fontsize="small")
        total.set_ylabel("total", fontsize="small")
    ax_t.set_xlim(0.0, _span(record))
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


#: Most points of a Pareto figure that are all labelled; with more, only the front and the references are.
MAX_LABELS = 24


def point_labels(overrides: Sequence[Sequence[str]]) -> list[str]:
    """Short labels of sweep points from their ``KEY=VALUE`` overrides: each key by its last dotted
    part (``communication.rho=3`` -> ``rho=3``) unless two keys share it, quotes dropped."""
    keys = {o.partition("=")[0] for over in overrides for o in over}
    last = {}
    for k in keys:
        last.setdefault(k.rsplit(".", 1)[-1], set()).add(k)
    short = {k: (k.rsplit(".", 1)[-1] if len(last[k.rsplit(".", 1)[-1]]) == 1 else k) for k in keys}
    return [", ".join(f"{short[k]}={v.strip(chr(34) + chr(39))}" for k, _, v in (o.partition("=") for o in over))
            for over in overrides]


def pareto(points: Sequence[Mapping], references: Sequence[Mapping], front: Sequence[int], *, tol: float,
           reference: str = "periodic", title: str = "") -> Figure:
    """Broadcasts to ``tol`` vs time to ``tol`` of sweep points, their Pareto front and the references.

    Parameters
    ----------
    points, references : sequence of dict
        Rows with ``time_to_tol`` (s, None if never reached), ``broadcasts_to_tol``,
        ``broadcasts_total``, ``diverged`` and ``label`` (the point's swept values).
    front : sequence of int
        Indices into ``points`` of the Pareto front.

    Every row is drawn and labelled (with more than :data:`MAX_LABELS` rows, only the front and
    the references are). A row that never reached ``tol`` sits in the shaded band at the right
    edge, hollow, at the broadcasts of its whole run (it needed more); one that diverged is a cross
    there, at its broadcasts until then.
    """
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    rows = [*points, *references]
    xlim, band = _pareto_x(rows)
    ylim, log = _pareto_y([_where(r, band)[1] for r in rows])
    _pareto_markers(ax, points, references, front, band)
    if band is not None:
        ax.axvspan(*band, color="0.92", lw=0, zorder=0)
        ax.text((band[0] + band[1]) / 2, 0.985, f"did not\nreach {tol:g}", transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize="x-small", color="0.3")
    if not any(r["time_to_tol"] is not None for r in rows):
        ax.text(0.4, 0.5, f"no run reached {tol:g}", transform=ax.transAxes, ha="center", va="center")
    right = band[1] if band is not None else xlim[1]
    ax.set_xlim(xlim[0], right)
    ax.set_xticks([v for v in MaxNLocator(6).tick_values(*xlim) if xlim[0] <= v <= xlim[1]])
    ax.set_yscale("log" if log else "linear")
    ax.set_ylim(*ylim)
    shown = [i for i in range(len(rows)) if len(rows) <= MAX_LABELS or i in front or i >= len(points)]
    _place_labels(ax, [(*_where(rows[i], band), rows[i]["label"], rows[i]["time_to_tol"] is None) for i in shown],
                  (xlim[0], right), ylim, log)
    ax.set_xlabel(f"time to {tol:g} (s)")
    ax.set_ylabel(f"broadcasts to {tol:g} (all agents)")
    ax.set_title(title or "communication vs convergence")
    ax.grid(alpha=0.3)
    handles = _pareto_handles(rows, len(points), front, tol, reference)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize="small")
    return fig


def _pareto_markers(ax, points: Sequence[Mapping], references: Sequence[Mapping], front: Sequence[int],
                    band: tuple[float, float] | None) -> None:
    """The front (a red line through red rings), then every row: filled if it reached the tolerance,
    hollow if not, a red cross if it diverged first; circles for points, squares for references."""
    xy = sorted(_where(points[i], band) for i in front)
    if xy:
        ax.plot(*zip(*xy), "-", color="tab:red", lw=1.2, zorder=2)
        ax.scatter(*zip(*xy), s=80, facecolors="none", edgecolors="tab:red", lw=1.2, zorder=4)
    for r, ref in [(r, False) for r in points] + [(r, True) for r in references]:
        x, y = _where(r, band)
        colour = "black" if ref else "tab:blue"
        if r["diverged"] and r["time_to_tol"] is None:
            ax.scatter([x], [y], marker="x", s=40, color="tab:red", zorder=3)
        else:
            ax.scatter([x], [y], marker="s" if ref else "o", s=30, lw=1.2, zorder=3, edgecolors=colour,
                       facecolors=colour if r["time_to_tol"] is not None else "none")


def _pareto_x(rows: Sequence[Mapping]) -> tuple[tuple[float, float], tuple[float, float] | None]:
    """The x range of the rows that reached the tolerance (room for labels on the right), and the
    band for those that did not (None if every row did)."""
    t = [float(r["time_to_tol"]) for r in rows if r["time_to_tol"] is not None]
    lo, hi = (min(t), max(t)) if t else (0.0, 1.0)
    span = hi - lo if hi > lo else max(abs(hi), 1.0) * 0.1
    xlim = (max(0.0, lo - 0.12 * span), hi + 0.45 * span)
    if all(r["time_to_tol"] is not None for r in rows):
        return xlim, None
    return xlim, (xlim[1], xlim[1] + 0.25 * (xlim[1] - xlim[0]))


def _pareto_y(ys: Sequence[float]) -> tuple[tuple[float, float], bool]:
    """The y range of broadcast counts ``ys`` and whether it is logarithmic (counts 30 times apart)."""
    log = bool(ys) and min(ys) > 0 and max(ys) > 30 * min(ys)
    return ((min(ys) / 1.6, max(ys) * 1.6) if log else (0.0, 1.12 * max(ys, default=1) or 1.0)), log


def _where(row: Mapping, band: tuple[float, float] | None) -> tuple[float, float]:
    """A row's point: (time to tol, broadcasts to tol), or in the band at its run's broadcasts, spread
    across the band by the row's ``order`` so that equal counts do not hide each other."""
    if row["time_to_tol"] is not None:
        return float(row["time_to_tol"]), float(row["broadcasts_to_tol"])
    return band[0] + (band[1] - band[0]) * (0.3 + 0.4 * (row.get("order", 0) % 3) / 2), float(row["broadcasts_total"])


def _place_labels(ax, items: Sequence[tuple], xlim: tuple, ylim: tuple, log: bool) -> None:
    """Label ``(x, y, text, left)`` items beside their points (right of it, or left of it when that
    side is taken, or always left if ``left``), moved up or down to the nearest place where the label
    covers no other label and no point; a moved label gets a thin leader line.

    Works in axes fractions with an estimated text size (6.5 pt characters about 0.0085 of the axes'
    width, a line 0.036 of its height): the figure is laid out only when drawn."""
    def frac(x, y):
        fy = (np.log(y) - np.log(ylim[0])) / np.log(ylim[1] / ylim[0]) if log else (y - ylim[0]) / (ylim[1] - ylim[0])
        return (x - xlim[0]) / (xlim[1] - xlim[0]), fy

    cw, h = 0.0085, 0.036
    boxes = [(fx - 0.012, fx + 0.012, fy - 0.02, fy + 0.02) for fx, fy in (frac(x, y) for x, y, _, _ in items)]

    def free(box):
        return 0.0 <= box[0] and box[1] <= 1.0 and not any(
            b[0] < box[1] and box[0] < b[1] and b[2] < box[3] and box[2] < b[3] for b in boxes)

    for x, y, text, left in sorted(items, key=lambda it: -frac(it[0], it[1])[1]):
        fx, fy = frac(x, y)
        w = cw * len(text)
        sides = (fx - 0.015 - w,) if left else (fx + 0.015, fx - 0.015 - w)
        tries = [(x0, min(0.97, max(0.03, fy + 0.5 * h * step)))
                 for k in range(120) for step in [(k + 1) // 2 * (1 if k % 2 else -1)] for x0 in sides]
        x0, ty = next(((x0, ty) for x0, ty in tries if free((x0, x0 + w, ty - h / 2, ty + h / 2))), tries[0])
        boxes.append((x0, x0 + w, ty - h / 2, ty + h / 2))
        on_left = x0 < fx
        ax.annotate(text, (x, y), xytext=(x0 + w if on_left else x0, ty), textcoords="axes fraction",
                    ha="right" if on_left else "left", va="center", fontsize=6.5, color="0.15",
                    arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.5} if abs(ty - fy) > h / 2 else None,
                    annotation_clip=False).set_in_layout(False)


def _pareto_handles(rows: Sequence[Mapping], n_points: int, front: Sequence[int], tol: float,
                    reference: str) -> list:
    """Legend entries of what the figure shows (an entry for every kind of marker drawn, no other)."""
    from matplotlib.lines import Line2D

    def mark(marker, label, face="tab:blue", edge="tab:blue", ls="none", colour=None, size=6):
        return Line2D([], [], marker=marker, ls=ls, color=colour or edge, markerfacecolor=face,
                      markeredgecolor=edge, markersize=size, label=label)

    missed = [r for r in rows if r["time_to_tol"] is None]
    shown = [(n_points > 0, mark("o", "sweep point")),
             (len(rows) > n_points, mark("s", f"{reference} (reference)", "black", "black")),
             (bool(front), mark("o", "Pareto front", "none", "tab:red", "-", "tab:red", 8)),
             (any(not r["diverged"] for r in missed),
              mark("o", f"hollow: did not reach {tol:g} (y: all its broadcasts)", "none", "0.3")),
             (any(r["diverged"] for r in missed), mark("x", "diverged (y: its broadcasts until then)", edge="tab:red"))]
    return [h for present, h in shown if present]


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
