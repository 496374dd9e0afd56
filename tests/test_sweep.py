"""Sweeps through the local process pool and a local Dask cluster; the quick benchmark."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from robots_nash import bench, sweep

ROOT = Path(__file__).parent.parent
PAPER = str(ROOT / "scenarios" / "cournot_paper.toml")
SETS = ["simulation.plant=ideal", "simulation.duration_s=3"]


def test_grid_expansion():
    pts = sweep.expand(["a.b=1,2", "c=x,y,z"], seeds=[0, 1])
    assert len(pts) == 12 and pts[0] == ["a.b=1", "c=x", "simulation.seed=0"]
    with pytest.raises(sweep.SweepError, match="FIELD=VALUE"):
        sweep.parse_grid("communication.rho")


def test_local_and_dask_engines_agree():
    grids = ["communication.rho=1,3", "communication.eta0=1,10"]
    local = sweep.run_sweep(PAPER, grids, sets=SETS, workers=2)
    dask = sweep.run_sweep(PAPER, grids, sets=SETS, engine="dask", address="local", workers=2)
    assert len(local["rows"]) == 4 and len(local["periodic"]) == 1
    assert local["rows"] == dask["rows"] and local["periodic"] == dask["periodic"]
    # the sweep is a sweep: different rho gives different broadcast counts
    assert len({r["broadcasts_total"] for r in local["rows"]}) > 1
    assert "Pareto" in sweep.to_markdown(local)


def test_sweep_validates_every_point_first():
    from robots_nash.config import ScenarioError
    with pytest.raises(ScenarioError, match="communication.rho"):
        sweep.run_sweep(PAPER, ["communication.rho=1,-3"], sets=SETS)


def test_sweep_cli(tmp_path):
    out = tmp_path / "sw"
    r = subprocess.run([sys.executable, "-m", "robots_nash", "sweep", PAPER, "--grid", "communication.rho=1,3",
                        "--set", SETS[0], "--set", SETS[1], "--workers", "2", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == {"sweep.md", "sweep.json", "pareto.png"}
    assert len(json.loads((out / "sweep.json").read_text())["rows"]) == 2
    bad = subprocess.run([sys.executable, "-m", "robots_nash", "sweep", PAPER, "--grid", "rho",
                          "--out", str(tmp_path / "bad")], capture_output=True, text=True)
    assert bad.returncode == 2 and "FIELD=VALUE" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_quick_benchmark_is_well_formed(tmp_path):
    res = bench.run_bench(sizes=(5, 12), graph_kinds=("ring",), quick=True, render=False)
    assert len(res["loop"]) == 2
    for row in res["loop"]:
        for key in ("raw_mj_step", "baseline", "full_loop", "ideal_loop", "numpy_loop", "compiled_speedup"):
            assert row[key] > 0
    md = bench.to_markdown(res)
    assert md.count("\n| 5 |") == 1 and "full / raw" in md and "compiled / numpy" in md
    bench.write_results(res, tmp_path)
    assert json.loads((tmp_path / "bench.json").read_text())["loop"][0]["n_agents"] == 5
