"""Figures for papers: every figure in each of ``output.figure_formats`` at ``output.dpi``, the same
bytes run to run; the broadcasts figure and the Pareto figure hold what the records say; no file of
the user's is ever replaced by a figure."""
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from guards import HANG_S

from robots_nash.app import outputs, plots, sweep
from robots_nash.app.config import ScenarioError, load_scenario, load_setup
from robots_nash.app.outputs import figure_bytes, figure_names, output_batch, run_file_names, write_run_outputs
from robots_nash.app.rundir import LEGACY_AGE_S, MANIFEST, ForeignFileError, read_manifest
from robots_nash.sim.record import EventLog, RunRecord

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
FAST = ["simulation.plant=ideal", "simulation.duration_s=0.5"]
ALL = ["output.figure_formats=png,pdf,svg"]
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}


def flags(ov):
    """``--set`` flags of the overrides ``ov``."""
    return [a for o in ov for a in ("--set", o)]


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=HANG_S)


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height (pixels) from a PNG's IHDR chunk."""
    assert data[:8] == MAGIC["png"] and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def hand_record(agents, times, n_agents=3, T=2.0, dt=0.01, every_step=False) -> RunRecord:
    t = np.linspace(0.0, T, round(T / dt) + 1)
    pos = np.exp(-5 * t)[:, None, None] * np.ones((1, n_agents, 1))
    ev = EventLog(n_agents=n_agents, agents=np.asarray(agents, dtype=int), times_s=np.asarray(times, dtype=float),
                  dt_s=dt, every_step=every_step, n_steps=t.size - 1)
    return RunRecord(times_s=t, positions=pos, velocities=np.zeros_like(pos), errors=np.exp(-5 * t),
                     estimates=pos[::10, None].repeat(n_agents, 1), estimate_times_s=t[::10],
                     final_estimates=np.zeros((n_agents, n_agents, 1)), events=ev,
                     nash_equilibrium=np.zeros((n_agents, 1)), dt_s=dt)


@pytest.fixture(scope="module")
def setup_and_record():
    setup = load_setup(PAPER, FAST + ALL)
    return setup, setup.run()


# ---- the two options --------------------------------------------------------------------------
@pytest.mark.parametrize("value, says", [
    ('["jpg"]', "output.figure_formats.0: expected 'png', 'pdf' or 'svg', got 'jpg'"),
    ("[]", "output.figure_formats: expected a non-empty list, got an empty list"),
    ("png,png", "output.figure_formats: expected each of 'png', 'pdf', 'svg' at most once, got ['png', 'png']"),
    ("3", "output.figure_formats: expected a list of 'png', 'pdf', 'svg' such as [\"png\", \"pdf\"], got 3"),
])
def test_a_bad_figure_format_names_the_field_what_was_expected_and_what_came(value, says):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(PAPER, [f"output.figure_formats={value}"])
    assert says in str(exc.value) and "(from --set)" in str(exc.value)


@pytest.mark.parametrize("value, says", [("20", "output.dpi: expected >= 50, got 20"),
                                         ("601", "output.dpi: expected <= 600, got 601"),
                                         ("1.5", "output.dpi: expected a valid integer, got 1.5")])
def test_a_bad_dpi_names_the_field_and_its_bounds(value, says):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(PAPER, [f"output.dpi={value}"])
    assert says in str(exc.value)


@pytest.mark.parametrize("value", ['["pdf", "png"]', "pdf,png", " pdf , png "])
def test_set_takes_a_toml_list_or_a_bare_comma_list(value):
    assert load_scenario(PAPER, [f"output.figure_formats={value}"]).output.figure_formats == ["pdf", "png"]
    o = load_scenario(PAPER).output
    assert (o.figure_formats, o.dpi) == (["png"], 120)  # the defaults: today's figures


def test_figure_names_follow_the_formats_in_a_fixed_order():
    assert figure_names(["error", "graph"], ["svg", "png"]) == ["error.png", "error.svg", "graph.png", "graph.svg"]
    o = load_scenario(PAPER, ["output.figure_formats=pdf"]).output
    assert run_file_names(o) == [*outputs.DATA_FILES, *(f"{s}.pdf" for s in plots.RUN_FIGURES)]
    assert run_file_names() == list(outputs.RUN_FILES)
    assert run_file_names(o, changing_graph=True)[-1] == "graph.pdf"


def test_a_changing_graph_writes_graph_in_each_format(tmp_path):
    graph = "graph={kind='switching', graphs=[{kind='ring', n=8, dwell_s=0.1}, {kind='path', n=8, dwell_s=0.1}]}"
    setup = load_setup(ROOT / "scenarios" / "coverage.toml", FAST + ["output.figure_formats=svg,png", graph])
    rec = setup.run()
    written = write_run_outputs(tmp_path, setup, rec, {})
    assert {"graph.png", "graph.svg"} <= set(written) and (tmp_path / "graph.svg").read_bytes().startswith(MAGIC["svg"])
    assert {p.name for p in tmp_path.iterdir()} == set(run_file_names(setup.scenario.output, True)) | {MANIFEST}


# ---- bytes ------------------------------------------------------------------------------------
def test_png_at_the_default_dpi_is_what_matplotlib_writes_whatever_else_is_asked(tmp_path):
    import io
    rec = hand_record([0, 1, 0], [0.1, 0.5, 0.9])
    buf = io.BytesIO()
    plots.error(rec).savefig(buf, format="png", dpi=120)  # how every figure was written before the option
    with output_batch(tmp_path / "a") as batch:
        batch.save_figures("error", plots.error(rec))
    with output_batch(tmp_path / "b") as batch:
        batch.save_figures("error", plots.error(rec), ["svg", "pdf", "png"])
    assert (tmp_path / "a" / "error.png").read_bytes() == buf.getvalue() == (tmp_path / "b" / "error.png").read_bytes()
    assert {p.name for p in (tmp_path / "b").iterdir()} == {"error.png", "error.pdf", "error.svg", MANIFEST}
    for fmt in ("pdf", "svg"):
        assert (tmp_path / "b" / f"error.{fmt}").read_bytes().startswith(MAGIC[fmt])


def test_dpi_sets_the_pixels_of_a_png():
    fig = plots.error(hand_record([0], [0.1]))
    w, h = png_size(figure_bytes(fig, "png", 120))
    w2, h2 = png_size(figure_bytes(fig, "png", 240))
    assert (w, h) == (840, 432)  # 7 x 3.6 inches at 120 dpi
    assert (w2, h2) == (2 * w, 2 * h)


DRAW = """
import sys
from pathlib import Path
from robots_nash.app import plots
from robots_nash.app.outputs import figure_bytes
sys.path[:0] = [{tests!r}, {tests!r} + "/.."]
from test_figures import hand_record
rec = hand_record([0, 1, 2, 0], [0.1, 0.4, 0.7, 1.9])
for fmt in ("pdf", "svg"):
    Path({out!r}, fmt).write_bytes(figure_bytes(plots.broadcasts(rec, title="same"), fmt, 120))
"""


def test_pdf_and_svg_are_the_same_bytes_in_two_processes(tmp_path):
    """matplotlib stamps a PDF's CreationDate and an SVG's date, and draws SVG ids at random."""
    outs = []
    for k in range(2):
        out = tmp_path / str(k)
        out.mkdir()
        res = subprocess.run([sys.executable, "-c", DRAW.format(tests=str(Path(__file__).parent), out=str(out))],
                             capture_output=True, text=True, timeout=HANG_S)
        assert res.returncode == 0, res.stderr
        outs.append({fmt: (out / fmt).read_bytes() for fmt in ("pdf", "svg")})
        time.sleep(1.1)  # a date stamp would differ by now
    assert outs[0] == outs[1]
    assert b"CreationDate" not in outs[0]["pdf"] and b"<dc:date>" not in outs[0]["svg"]


def test_a_run_writes_every_figure_in_every_format_the_same_twice(tmp_path, setup_and_record):
    setup, rec = setup_and_record
    for d in ("a", "b"):
        write_run_outputs(tmp_path / d, setup, rec, {"wall_time_s": 0.0})
    expected = {*outputs.DATA_FILES, *(f"{s}.{f}" for s in plots.RUN_FIGURES for f in ("png", "pdf", "svg"))}
    assert {p.name for p in (tmp_path / "a").iterdir()} == expected | {MANIFEST}
    for name in expected:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
        if name.rsplit(".", 1)[1] in MAGIC:
            assert (tmp_path / "a" / name).read_bytes().startswith(MAGIC[name.rsplit(".", 1)[1]]), name
    assert set(read_manifest(tmp_path / "a")["run"]) == expected


# ---- the user's files -------------------------------------------------------------------------
def test_a_users_pdf_is_refused_before_the_run_and_replaced_only_with_overwrite(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "broadcasts.pdf").write_bytes(b"my own figure")
    res = cli("run", PAPER, "--out", out, "--no-video", *flags(FAST + ALL))
    assert res.returncode == 2 and res.stdout == ""
    assert f"{out / 'broadcasts.pdf'} (not in the manifest)" in res.stderr and "--overwrite" in res.stderr
    assert [p.name for p in out.iterdir()] == ["broadcasts.pdf"]
    png_only = cli("run", PAPER, "--out", out, "--no-video", *flags(FAST))
    assert png_only.returncode == 0, png_only.stderr  # it writes no PDF: the user's stays
    assert (out / "broadcasts.pdf").read_bytes() == b"my own figure"
    forced = cli("run", PAPER, "--out", out, "--no-video", "--overwrite", *flags(FAST + ALL))
    assert forced.returncode == 0, forced.stderr
    assert (out / "broadcasts.pdf").read_bytes().startswith(MAGIC["pdf"])


def test_a_rerun_without_a_format_removes_only_the_programs_unchanged_files_of_it(tmp_path, setup_and_record):
    setup, rec = setup_and_record
    out = tmp_path / "out"
    write_run_outputs(out, setup, rec, {})
    (out / "error.svg").write_bytes(b"edited by the user")  # the program's file, changed since
    png = load_setup(PAPER, FAST)
    write_run_outputs(out, png, rec, {})
    left = {p.name for p in out.iterdir()}
    assert "error.svg" in left and (out / "error.svg").read_bytes() == b"edited by the user"
    assert not {f"{s}.pdf" for s in plots.RUN_FIGURES} & left  # the program's own PDFs went with the rerun
    assert {f"{s}.svg" for s in plots.RUN_FIGURES} & left == {"error.svg"}
    with pytest.raises(ForeignFileError, match="error.svg"):
        write_run_outputs(out, setup, rec, {})  # a changed file is the user's now


def test_an_old_temporary_named_like_a_new_figure_is_not_taken_for_a_leftover(tmp_path, setup_and_record):
    """Releases before the manifest never wrote PDF or SVG figures: a ``.broadcasts.pdf.<8>.tmp`` there is
    the user's, however old (only the old releases' own output names are cleaned up)."""
    setup, rec = setup_and_record
    out = tmp_path / "out"
    out.mkdir()
    mine, old = out / ".broadcasts.pdf.abcd1234.tmp", out / ".broadcasts.png.abcd1234.tmp"
    for p in (mine, old):
        p.write_bytes(b"x")
        past = time.time() - 2 * LEGACY_AGE_S
        os.utime(p, (past, past))
    write_run_outputs(out, setup, rec, {})
    assert mine.exists() and not old.exists()


# ---- the broadcasts figure --------------------------------------------------------------------
def check_broadcasts(rec: RunRecord) -> None:
    """The figure against the record's own counts: the total curve ends at their sum, each agent's
    strip sums to its count, the right-hand labels are the counts."""
    fig = plots.broadcasts(rec)
    top, strip = fig.axes[0], fig.axes[1]
    counts = rec.events.counts()
    assert top.lines[0].get_ydata()[-1] == counts.sum()
    assert top.lines[0].get_xdata()[-1] == pytest.approx(float(rec.times_s[-1]))
    rate = np.asarray(strip.images[0].get_array())
    _, edges = plots.broadcast_rates(rec)
    np.testing.assert_allclose((rate * np.diff(edges)[None, :]).sum(axis=1), counts)
    right = [a for a in strip.child_axes if a.get_ylabel() == "total"]
    if rec.n_agents <= 20:
        assert [t.get_text() for t in right[0].get_yticklabels()] == [str(c) for c in counts]
    fig.canvas.draw()


def test_broadcasts_figure_holds_the_records_counts(setup_and_record):
    _, rec = setup_and_record
    assert rec.events.counts().sum() > 0
    check_broadcasts(rec)


def test_broadcasts_figure_by_hand_and_for_every_step_and_many_agents():
    rec = hand_record([0, 0, 1, 0, 2], [0.1, 0.3, 0.5, 0.6, 2.0])
    check_broadcasts(rec)
    y = plots.broadcasts(rec).axes[0].lines[0].get_ydata()
    np.testing.assert_array_equal(y, [0, 1, 2, 3, 4, 5, 5])  # the total, event by event
    cont = hand_record([], [], n_agents=4, T=0.5, every_step=True)
    check_broadcasts(cont)
    assert plots.broadcasts(cont).axes[0].lines[0].get_ydata()[-1] == 4 * 50
    rng = np.random.default_rng(0)
    times = np.sort(rng.uniform(0.01, 2.0, 3000))
    check_broadcasts(hand_record(rng.integers(0, 60, times.size), times, n_agents=60))


# ---- the Pareto figure ------------------------------------------------------------------------
def row(over, t, b, total, diverged=False):
    return {"overrides": over, "time_to_tol": t, "broadcasts_to_tol": b, "broadcasts_total": total,
            "diverged": diverged, "final_error": 1.0, "tol": 1e-3}


def test_pareto_labels_every_point_and_shows_those_that_never_reached_tol():
    sets = ["simulation.plant=ideal"]
    rows = [row(sets + ["communication.rho=1"], 2.0, 100, 150), row(sets + ["communication.rho=3"], 3.0, 60, 90),
            row(sets + ["communication.rho=10"], None, None, 400),
            row(sets + ["communication.rho=30"], None, None, 50, diverged=True)]
    refs = [row(sets + ['communication.scheme="periodic"', "communication.period_s=0.1"], 2.5, 500, 800),
            row(sets + ['communication.scheme="periodic"', "communication.period_s=0.5"], None, None, 200)]
    res = {"scenario": "x.toml", "sets": sets, "tol": 1e-3, "rows": rows, "periodic": refs, "seeds": []}
    fig = sweep.plot(res)
    ax = fig.axes[0]
    texts = [t.get_text() for t in ax.texts]
    for label in ("rho=1", "rho=3", "rho=10", "rho=30", "period_s=0.1", "period_s=0.5"):
        assert label in texts
    drawn = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
    reached_x = max(r["time_to_tol"] for r in rows + refs if r["time_to_tol"] is not None)
    missed = drawn[drawn[:, 0] > reached_x]
    # the three runs that never reached tol: right of every run that did, at their runs' broadcasts
    assert sorted(missed[:, 1]) == [50, 200, 400]
    band = [p for p in ax.patches if p.get_x() > reached_x]
    assert band and all(band[0].get_x() <= x <= band[0].get_x() + band[0].get_width() for x in missed[:, 0])
    assert f"did not\nreach {1e-3:g}" in texts
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("did not reach 0.001" in t for t in legend) and any("diverged" in t for t in legend)
    fig.canvas.draw()


def test_pareto_with_no_run_reaching_tol_still_draws_every_run():
    res = {"scenario": "x.toml", "sets": [], "tol": 1e-3, "seeds": [], "periodic": [],
           "rows": [row(["rule.k=1"], None, None, 10), row(["rule.k=2"], None, None, 20, diverged=True)]}
    ax = sweep.plot(res).axes[0]
    assert {"k=1", "k=2", "no run reached 0.001"} <= {t.get_text() for t in ax.texts}
    ys = sorted(float(y) for c in ax.collections for _, y in c.get_offsets())
    assert ys == [10, 20]


def test_point_labels_shorten_keys_unless_two_share_a_name():
    assert plots.point_labels([["communication.rho=3", "rule.k=4"]]) == ["rho=3, k=4"]
    assert plots.point_labels([["a.k=1", "b.k=2"], ['c.scheme="x"']]) == ["a.k=1, b.k=2", "scheme=x"]


def test_each_agents_curves_wear_its_robots_colour_in_the_scene(setup_and_record):
    """The strategy figure draws agent i in the colour the MuJoCo scene gives robot i (its geom's rgba)."""
    from matplotlib.colors import to_rgba

    from robots_nash.physics.scene import build_scene

    _, rec = setup_and_record
    N = rec.n_agents
    model = build_scene(N, rec.positions.shape[2]).model
    robot_rgba = [model.geom_rgba[model.body_geomadr[model.body(f"robot_{i}").id]] for i in range(N)]
    lines = [ln for ln in plots.strategies(rec).axes[0].get_lines() if ln.get_label().startswith("agent ")]
    assert len(lines) == N
    for i, ln in enumerate(lines):
        np.testing.assert_allclose(to_rgba(ln.get_color())[:3], robot_rgba[i][:3], atol=1e-6)
