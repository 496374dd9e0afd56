"""Tables and figures read hand-made run records; the output writers are atomic and strict."""
import json
import math

import numpy as np
import pytest

from robots_nash.app import plots, tables
from robots_nash.app.outputs import events_csv, json_safe, output_batch
from robots_nash.app.rundir import MANIFEST
from robots_nash.sim.record import EventLog, RunRecord


def record(agents, times, n_agents=3, every_step=False, T=1.0, dt=0.01, dim=1) -> RunRecord:
    """A record of ``n_agents`` moving from 1 to 0 along ``exp(-5 t)`` with the given events."""
    t = np.linspace(0.0, T, round(T / dt) + 1)
    pos = np.exp(-5 * t)[:, None, None] * np.ones((1, n_agents, dim))
    ne = np.zeros((n_agents, dim))
    ev = EventLog(n_agents=n_agents, agents=np.asarray(agents, dtype=int),
                  times_s=np.asarray(times, dtype=float), dt_s=dt, every_step=every_step,
                  n_steps=t.size - 1)
    return RunRecord(times_s=t, positions=pos, velocities=np.gradient(pos, t, axis=0),
                     errors=np.exp(-5 * t) * math.sqrt(dim), estimates=pos[::10, None].repeat(n_agents, 1),
                     estimate_times_s=t[::10], final_estimates=np.zeros((n_agents, n_agents, dim)),
                     events=ev, nash_equilibrium=ne, dt_s=dt)


# agent 0: events at 0.1, 0.3, 0.6 -> intervals 0.1, 0.2, 0.3; agent 1: one at 0.5; agent 2: none
EVENTS = ([0, 0, 1, 0], [0.1, 0.3, 0.5, 0.6])


def test_table2_counts_and_intervals_by_hand():
    md = tables.table2(record(*EVENTS))
    lines = md.splitlines()
    assert lines[0] == "| Agent | 1 | 2 | 3 |"
    assert lines[2] == "| Event times | 3 | 1 | 0 |"
    assert lines[3] == "| Min interval (s) | 0.1 | 0.5 | - |"
    assert lines[4] == "| Mean interval (s) | 0.2 | 0.5 | - |"
    assert lines[5] == "| Max interval (s) | 0.3 | 0.5 | - |"


def test_table2_transposes_for_many_agents():
    md = tables.table2(record([11], [0.2], n_agents=12))
    assert md.splitlines()[0].startswith("| Agent | Event times |")
    assert "| 12 | 1 | 0.2 | 0.2 | 0.2 |" in md


def test_convergence_facts_by_hand():
    # error exp(-5 t) < 1e-2 first (and for good) at the recorded t > ln(100)/5 = 0.921
    f = tables.convergence_facts(record(*EVENTS))
    assert f["time_to_0.01"] == pytest.approx(0.93)
    assert f["broadcasts_to_0.01"] == 4 and f["broadcasts_total"] == 4
    assert f["time_to_0.001"] is None and f["broadcasts_to_0.001"] is None
    assert f["final_error"] == pytest.approx(math.exp(-5))


def test_compare_table_rows():
    cont = record([], [], every_step=True)
    md = tables.compare_table({"continuous": cont, "event": record(*EVENTS)})
    rows = md.splitlines()
    assert rows[0].startswith("| Scheme | Time to 0.01 (s) | Broadcasts to 0.01 | Time to 0.001 (s)")
    assert rows[2].startswith("| continuous | 0.93 | 279 | - | - | 300 | 6.738e-03 |")  # 3 x 93 steps
    assert rows[3].startswith("| event | 0.93 | 4 | - | - | 4 |")


def test_figures_hold_the_record():
    rec = record(*EVENTS, dim=2)
    fig = plots.strategies(rec)
    assert len(fig.axes) == 2  # one axes per strategy coordinate
    ax = fig.axes[0]
    assert len(ax.lines) == 3 + 3  # three trajectories and three dashed NE lines
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), rec.positions[:, 0, 0])
    assert ax.lines[1].get_linestyle() == "--"
    raster = plots.events(rec).axes[0].collections
    assert [c.get_positions() for c in raster][:2] == [[0.1, 0.3, 0.6], [0.5]]
    assert raster[2].get_positions() == []
    err = plots.error(rec).axes[0]
    assert err.get_yscale() == "log"
    total = plots.broadcasts(rec).axes[0].lines[0]  # all agents: 0.1, 0.3, 0.5, 0.6
    np.testing.assert_array_equal(total.get_xdata(), [0.0, 0.1, 0.3, 0.5, 0.6, 1.0])
    np.testing.assert_array_equal(total.get_ydata(), [0, 1, 2, 3, 4, 4])
    cmp = plots.compare({"a": rec, "b": record([], [], every_step=True)})
    assert cmp.axes[0].get_yscale() == "log" and len(cmp.axes) == 2


def test_a_swarms_strategies_are_two_collections_holding_every_line_and_the_limits_of_single_lines(monkeypatch):
    n_agents = plots.LEGEND_AGENTS + 7
    rec = record([], [], n_agents=n_agents, dim=2)
    rec.positions[:] *= np.linspace(-2.0, 3.0, n_agents)[None, :, None]  # spread the agents apart
    rec.nash_equilibrium[:] = np.linspace(-5.0, 6.0, n_agents)[:, None]  # outside every trajectory
    ax = plots.strategies(rec).axes[1]
    assert not ax.lines and len(ax.collections) == 2
    lines, ne = ax.collections
    for i, seg in enumerate(lines.get_segments()):
        np.testing.assert_array_equal(seg, np.column_stack([rec.times_s, rec.positions[:, i, 1]]))
    np.testing.assert_array_equal(lines.get_colors(), plots.palette(n_agents))
    for i, seg in enumerate(ne.get_segments()):  # across the axes (x from 0 to 1 in axes units), at x_i*
        np.testing.assert_array_equal(seg, [[0.0, rec.nash_equilibrium[i, 1]], [1.0, rec.nash_equilibrium[i, 1]]])
    assert ne.get_linestyle()[0][1] is not None  # dashed
    monkeypatch.setattr(plots, "LEGEND_AGENTS", n_agents)  # the same record, one Line2D per line
    single = plots.strategies(rec).axes[1]
    assert len(single.lines) == 2 * n_agents
    assert ax.get_xlim() == pytest.approx(single.get_xlim(), rel=1e-12)
    assert ax.get_ylim() == pytest.approx(single.get_ylim(), rel=1e-12)
    assert ax.get_ylim()[0] < -5.0 and ax.get_ylim()[1] > 6.0  # the NE lines are inside the limits


def test_save_figure_is_a_png_and_atomic(tmp_path):
    with output_batch(tmp_path) as batch:
        path = batch.save_figure("e.png", plots.error(record(*EVENTS)))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir() if p.name != MANIFEST] == ["e.png"]


def test_summary_json_is_strict(tmp_path):
    data = {"a": np.array([1.0, np.nan]), "b": np.float64(np.inf), "c": np.int64(3), "d": (np.bool_(True),)}
    assert json_safe(data) == {"a": [1.0, None], "b": None, "c": 3, "d": [True]}
    with output_batch(tmp_path) as batch:
        path = batch.write_summary("s.json", data)
    assert json.loads(path.read_text()) == {"a": [1.0, None], "b": None, "c": 3, "d": [True]}


def test_events_csv():
    lines = events_csv(record(*EVENTS)).splitlines()
    assert lines == ["agent,time_s", "0,0.1", "0,0.3", "1,0.5", "0,0.6"]
    cont = events_csv(record([], [], n_agents=2, every_step=True, T=0.02)).splitlines()
    assert cont == ["agent,time_s", "0,0.01", "1,0.01", "0,0.02", "1,0.02"]
