"""Sweeps through the local process pool, a local Dask cluster and a local Ray; the quick benchmark."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from robots_nash.app import bench, sweep
from robots_nash.app.rundir import MANIFEST

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "scenarios" / "cournot_paper.toml")
SETS = ["simulation.plant=ideal", "simulation.duration_s=3"]


def test_grid_expansion():
    pts = sweep.expand(["a.b=1,2", "c=x,y,z"], seeds=[0, 1])
    assert len(pts) == 12 and pts[0] == ["a.b=1", "c=x", "simulation.seed=0"]
    with pytest.raises(sweep.SweepError, match="FIELD=VALUE"):
        sweep.parse_grid("communication.rho")


@pytest.mark.slow
def test_local_and_dask_engines_agree():
    grids = ["communication.rho=1,3", "communication.eta0=1,10"]
    local = sweep.run_sweep(PAPER, grids, sets=SETS, workers=2)
    dask = sweep.run_sweep(PAPER, grids, sets=SETS, engine="dask", address="local", workers=2)
    assert len(local["rows"]) == 4 and len(local["periodic"]) == 1
    assert local["rows"] == dask["rows"] and local["periodic"] == dask["periodic"]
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
    res = sweep.run_sweep(PAPER, grids, sets=SETS, engine="ray", address="local", workers=2)
    assert not ray.is_initialized()  # the private local instance was shut down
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
