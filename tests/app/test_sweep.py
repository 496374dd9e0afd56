"""Sweeps through the local process pool, a local Dask cluster and a local Ray; their progress lines;
the Pareto figure of a sweep whose runs do not all converge; the quick benchmark."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robots_nash.app import bench, sweep
from robots_nash.app.commands.batch import MAX_LINE, SweepProgress, point_text, progress_line
from robots_nash.app.rundir import MANIFEST

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "scenarios" / "cournot_paper.toml")
COVERAGE = str(ROOT / "scenarios" / "coverage.toml")
SETS = ["simulation.plant=ideal", "simulation.duration_s=3"]
#: A progress line of ``sweep`` on stderr.
DONE = re.compile(r"^sweep: (\d+)/(\d+) done after \d+\.\d s: (.+)$")
START = re.compile(r"^sweep: (\d+) runs on the (\w+) engine; a line as each one finishes$")


class Calls:
    """A ``progress`` callback that keeps its calls."""

    def __init__(self):
        self.calls = []

    def __call__(self, done, total, overrides, elapsed_s):
        self.calls.append((done, total, overrides, elapsed_s))

    def check(self, res: dict) -> None:
        """One start call, then one call per run, counting 1..total, each run once, time going on."""
        runs = [r["overrides"] for r in res["rows"] + res["periodic"]]
        assert self.calls[0] == (0, len(runs), None, 0.0)
        assert [c[0] for c in self.calls[1:]] == list(range(1, len(runs) + 1))
        assert {c[1] for c in self.calls} == {len(runs)}
        assert sorted(c[2] for c in self.calls[1:]) == sorted(runs)
        elapsed = [c[3] for c in self.calls[1:]]
        assert elapsed == sorted(elapsed) and elapsed[0] > 0


def test_grid_expansion():
    pts = sweep.expand(["a.b=1,2", "c=x,y,z"], seeds=[0, 1])
    assert len(pts) == 12 and pts[0] == ["a.b=1", "c=x", "simulation.seed=0"]
    with pytest.raises(sweep.SweepError, match="FIELD=VALUE"):
        sweep.parse_grid("communication.rho")


@pytest.mark.slow
def test_local_and_dask_engines_agree():
    grids = ["communication.rho=1,3", "communication.eta0=1,10"]
    seen, seen_dask = Calls(), Calls()
    local = sweep.run_sweep(PAPER, grids, sets=SETS, workers=2, progress=seen)
    dask = sweep.run_sweep(PAPER, grids, sets=SETS, engine="dask", address="local", workers=2, progress=seen_dask)
    assert len(local["rows"]) == 4 and len(local["periodic"]) == 1
    assert local["rows"] == dask["rows"] and local["periodic"] == dask["periodic"]
    seen.check(local)
    seen_dask.check(dask)  # as the results arrive
    # the sweep is a sweep: different rho gives different broadcast counts
    assert len({r["broadcasts_total"] for r in local["rows"]}) > 1
    assert "Pareto" in sweep.to_markdown(local)


def _require_ray():
    try:
        import ray
    except ImportError as exc:  # not skipped: a skipped test would prove nothing about the engine
        pytest.fail(f"Ray is not installed ({exc}); the test extra installs it: pip install -e \".[test]\"")
    return ray


RAY_HEAD = """
import sys, ray
ray.init(address="local", num_cpus=2, include_dashboard=False)
print(ray.get_runtime_context().gcs_address, flush=True)
sys.stdin.read()  # until the test closes stdin; then ray shuts down at exit
"""


@pytest.mark.slow
def test_local_and_ray_engines_agree(monkeypatch):
    ray = _require_ray()
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    grids = ["communication.rho=1,3", "communication.eta0=1,10"]
    local = sweep.run_sweep(PAPER, grids, sets=SETS, workers=2)
    seen = Calls()
    res = sweep.run_sweep(PAPER, grids, sets=SETS, engine="ray", address="local", workers=2, progress=seen)
    assert not ray.is_initialized()  # the private local instance was shut down
    seen.check(res)  # as the results arrive
    assert len(res["rows"]) == 4 and len(res["periodic"]) == 1
    assert res["rows"] == local["rows"] and res["periodic"] == local["periodic"]
    assert sweep.to_markdown(res) == sweep.to_markdown(local)
    assert len({r["broadcasts_total"] for r in res["rows"]}) > 1
    # an explicit address connects to a running cluster (here a 2-CPU head in another process)
    head = subprocess.Popen([sys.executable, "-c", RAY_HEAD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        address = head.stdout.readline().strip()
        assert address, "the Ray head did not start"
        remote = sweep.run_sweep(PAPER, grids, sets=SETS, engine="ray", address=address)
        assert not ray.is_initialized()  # disconnected afterwards
    finally:
        try:
            head.communicate(timeout=60)  # closes its stdin: the head shuts its Ray down and exits
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
    assert remote["rows"] == local["rows"] and remote["periodic"] == local["periodic"]


def test_ray_unreachable_address_fails_fast():
    _require_ray()
    import socket
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(sweep.SweepError, match=f"nothing answers at --address '127.0.0.1:{port}'"):
        sweep.run_sweep(PAPER, ["communication.rho=1"], sets=SETS, engine="ray", address=f"127.0.0.1:{port}")


def test_ray_missing_is_a_clear_sweep_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # "import ray" now raises ImportError
    with pytest.raises(sweep.SweepError, match=r"Ray is not installed.*pip install -e \"\.\[ray\]\""):
        sweep.run_sweep(PAPER, ["communication.rho=1"], sets=SETS, engine="ray")


def test_unknown_engine_is_a_sweep_error():
    with pytest.raises(sweep.SweepError, match="local, dask, ray"):
        sweep.run_sweep(PAPER, ["communication.rho=1"], sets=SETS, engine="spark")


def test_sweep_validates_every_point_first():
    from robots_nash.app.config import ScenarioError
    with pytest.raises(ScenarioError, match="communication.rho"):
        sweep.run_sweep(PAPER, ["communication.rho=1,-3"], sets=SETS)


@pytest.mark.slow
def test_sweep_cli(tmp_path):
    out = tmp_path / "sw"
    r = subprocess.run([sys.executable, "-m", "robots_nash", "sweep", PAPER, "--grid", "communication.rho=1,3",
                        "--set", SETS[0], "--set", SETS[1], "--workers", "2", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == {"sweep.md", "sweep.json", "pareto.png", MANIFEST}
    assert len(json.loads((out / "sweep.json").read_text())["rows"]) == 2
    check_progress_lines(r.stderr, ["communication.rho=1", "communication.rho=3",
                                    "periodic reference: communication.period_s=0.1"])  # in a pipe
    bad = subprocess.run([sys.executable, "-m", "robots_nash", "sweep", PAPER, "--grid", "rho",
                          "--out", str(tmp_path / "bad")], capture_output=True, text=True)
    assert bad.returncode == 2 and "FIELD=VALUE" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_quick_benchmark_is_well_formed(tmp_path):
    res = bench.run_bench(sizes=(5, 12), graph_kinds=("ring",), quick=True, render=False)
    assert len(res["loop"]) == 2
    assert res["repeats"] >= 3
    for when in ("start", "end"):  # the machine's load, as bench.md and bench.json report it
        assert len(res["load_average"][when]) == 3 and all(x >= 0 for x in res["load_average"][when])
    ratios = ("full_vs_raw", "full_cost_vs_baseline", "substeps_vs_raw", "faulty_vs_full")
    for row in res["loop"]:
        assert row["repeats"] == res["repeats"]
        for key in ("raw_mj_step", "baseline", "full_loop", "ideal_loop", "full_loop_substeps", "faulty_loop",
                    *ratios):
            lo, hi = row[key + "_range"]
            assert 0 < lo <= row[key] <= hi, key  # the median lies within the min-max spread
        for key in ratios:  # each ratio is the median of per-repeat ratios
            num, den = bench.RATIOS[key]
            per = [a / b for a, b in zip(row["samples"][num], row["samples"][den])]
            assert len(per) == res["repeats"] and row[key] == pytest.approx(sorted(per)[len(per) // 2])
    md = bench.to_markdown(res)
    assert md.count("\n| 5 |") == 1 and "full / raw" in md and "faults / perfect" in md
    assert "Load average" in md and "median of 3 interleaved repeats" in md
    assert bench.ratio_flag("full_vs_raw", 5, (0.2, 0.4)) == "spread crosses target"
    assert bench.ratio_flag("full_vs_raw", 5, (0.31, 0.4)) == ""
    assert bench.ratio_flag("full_cost_vs_baseline", 500, (1.6, 1.9)) == "misses target"
    assert bench.ratio_flag("full_cost_vs_baseline", 20, (1.6, 1.9)) == ""  # no target at N = 20
    row = dict(res["loop"][0], full_vs_raw_range=[0.2, 0.4], flags={"full_vs_raw": "spread crosses target"})
    assert "(spread crosses target)" in bench.to_markdown(dict(res, loop=[row]))
    assert json.loads(json.dumps(res))["loop"][0]["n_agents"] == 5  # plain JSON, as bench.json


def check_progress_lines(stderr: str, runs: list[str]) -> None:
    """``sweep``'s stderr: the start line, then one line per run (1..total, each run once), none longer
    than :data:`MAX_LINE` characters."""
    lines = [ln for ln in stderr.replace("\r\n", "\n").splitlines() if ln]
    assert all(len(ln) <= MAX_LINE for ln in lines), lines
    start = [m for ln in lines if (m := START.match(ln))]
    done = [m for ln in lines if (m := DONE.match(ln))]
    assert len(start) == 1 and int(start[0][1]) == len(runs), lines
    assert [int(m[1]) for m in done] == list(range(1, len(runs) + 1)), lines
    assert {int(m[2]) for m in done} == {len(runs)}
    assert sorted(m[3] for m in done) == sorted(runs)


def test_progress_lines_are_cut_to_160_characters():
    long = " ".join(f"game.targets_{i}=[{i}.0, {i}.5]" for i in range(30))
    line = progress_line(3, 12, long, 7.25)
    assert len(line) == MAX_LINE and line.startswith("sweep: 3/12 done after 7.2 s: game.targets_0=") \
        and line.endswith("...")
    assert progress_line(1, 2, "rule.k=4", 0.5) == "sweep: 1/2 done after 0.5 s: rule.k=4"
    assert point_text(["simulation.plant=ideal", 'communication.scheme="periodic"', "communication.period_s=0.2"],
                      1) == "periodic reference: communication.period_s=0.2"
    assert point_text(["simulation.plant=ideal", "rule.k=4"], 1) == "rule.k=4"

    class Stream:
        text = ""

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    stream = Stream()
    show = SweepProgress(0, "local", "periodic", stream)
    show(0, 2, None, 0.0)
    show(1, 2, [long], 1.0)
    show(2, 2, ["rule.k=4"], 2.0)
    check_progress_lines(stream.text, [long[:MAX_LINE - len("sweep: 1/2 done after 1.0 s: ") - 3] + "...",
                                       "rule.k=4"])


@pytest.mark.slow
def test_sweep_progress_on_a_terminal_and_figures_in_the_formats_asked(tmp_path):
    """stderr a terminal (a pty): the same lines; ``output.figure_formats`` makes pareto.pdf only."""
    import pty
    out = tmp_path / "sw"
    primary, secondary = pty.openpty()
    try:
        r = subprocess.run([sys.executable, "-m", "robots_nash", "sweep", PAPER, "--grid", "communication.rho=1,3",
                            "--set", SETS[0], "--set", SETS[1], "--set", "output.figure_formats=pdf", "--periodic",
                            "0.1", "--workers", "2", "--out", str(out)], stdout=subprocess.PIPE, stderr=secondary,
                           text=True)
        os.close(secondary)
        chunks = []
        while True:
            try:
                data = os.read(primary, 65536)
            except OSError:  # EIO: the terminal's other side is closed and drained
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(primary)
    stderr = b"".join(chunks).decode()
    assert r.returncode == 0, stderr
    check_progress_lines(stderr, ["communication.rho=1", "communication.rho=3",
                                  "periodic reference: communication.period_s=0.1"])
    assert {p.name for p in out.iterdir()} == {"sweep.md", "sweep.json", "pareto.pdf", MANIFEST}
    assert (out / "pareto.pdf").read_bytes()[:5] == b"%PDF-"
    assert f"outputs: {out}/sweep.md, sweep.json, pareto.pdf" in r.stdout


@pytest.mark.slow
def test_pareto_of_a_sweep_where_some_runs_do_not_reach_tol():
    """20 s of the coverage demo do not reach 1e-3 (it takes 33.8 s), 40 s do: both are drawn and
    labelled, the short one in the band at the right, at the broadcasts its own run made."""
    from robots_nash.app.config import load_setup
    res = sweep.run_sweep(COVERAGE, ["simulation.duration_s=20,40"], sets=["simulation.plant=ideal"],
                          workers=1, periodic_reference=())
    short, full = res["rows"]
    assert short["time_to_tol"] is None and full["time_to_tol"] is not None
    alone = load_setup(COVERAGE, ["simulation.plant=ideal", "simulation.duration_s=20"]).run()
    assert short["broadcasts_total"] == int(alone.events.counts().sum())
    ax = sweep.plot(res).axes[0]
    assert {"duration_s=20", "duration_s=40"} <= {t.get_text() for t in ax.texts}
    drawn = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
    right = drawn[drawn[:, 0] > full["time_to_tol"]]
    assert right[:, 1].tolist() == [short["broadcasts_total"]]
    assert "| simulation.duration_s=20 | - | - |" in sweep.to_markdown(res)
