"""The command line, end to end, through ``python -m robots_nash`` in a subprocess."""
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robots_nash.config import load_setup
from robots_nash.errors import DivergenceError
from robots_nash.outputs import RUN_FILES

ROOT = Path(__file__).parent.parent
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
FAST = ["--set", "simulation.plant=ideal", "--set", "simulation.duration_s=2"]
SUMMARY_FIELDS = {"scenario", "nash_equilibrium", "ne_residual", "final_positions", "final_error",
                  "broadcasts", "inter_event_s", "diverged", "theory", "wall_time_s", "versions",
                  "time_to_1e-2", "time_to_1e-3"}


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def listing(path: Path) -> set:
    return {p.relative_to(path) for p in path.rglob("*")}


def test_run_writes_every_output(tmp_path):
    out = tmp_path / "out"
    res = cli("run", PAPER, "--out", out, "--no-video", *FAST)
    assert res.returncode == 0, res.stderr
    assert "final error" in res.stdout and "broadcasts per agent" in res.stdout
    assert {p.name for p in out.iterdir()} == set(RUN_FILES)
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_FIELDS <= set(summary)
    assert np.shape(summary["nash_equilibrium"]) == (5, 1) and np.shape(summary["final_positions"]) == (5, 1)
    assert set(summary["inter_event_s"]) == {"min", "mean", "max"}
    assert len(summary["broadcasts"]) == 5 and summary["diverged"] is False
    assert summary["scenario"]["simulation"]["duration_s"] == 2.0  # the resolved, overridden value
    assert summary["scenario"]["game"]["beta"] == [12.0, 15.0, 8.0, 11.0, 13.0]
    assert {"python", "numpy", "scipy", "mujoco", "robots_nash"} <= set(summary["versions"])
    assert "theory_paper_constants" in summary
    traj = np.load(out / "trajectory.npz")
    assert {"times", "positions", "velocities", "errors", "estimates", "estimate_times"} <= set(traj.files)
    assert traj["positions"].shape == (201, 5, 1) and traj["times"][-1] == pytest.approx(2.0)
    csv = (out / "events.csv").read_text().splitlines()
    assert csv[0] == "agent,time_s" and len(csv) - 1 == sum(summary["broadcasts"])
    assert "| Event times |" in (out / "table.md").read_text()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left

    # same scenario + seed => same summary except the wall time
    again = tmp_path / "again"
    assert cli("run", PAPER, "--out", again, "--no-video", *FAST).returncode == 0
    s2 = json.loads((again / "summary.json").read_text())
    summary.pop("wall_time_s"), s2.pop("wall_time_s")
    assert summary == s2


def test_default_out_dir_is_runs_stem(tmp_path):
    scen = tmp_path / "my_case.toml"
    shutil.copy(PAPER, scen)
    res = cli("run", scen, "--no-video", *FAST, "--set", "simulation.duration_s=0.1", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "runs" / "my_case" / "summary.json").is_file()


INVALID = {
    "unknown key": ("[simulation]\nduration_s = 1.0\ndt_s = 0.01\nspeed = 3\n", "simulation.speed"),
    "wrong type": ("[simulation]\nduration_s = '15'\ndt_s = 0.01\n", "simulation.duration_s"),
    "negative duration": ("[simulation]\nduration_s = -1.0\ndt_s = 0.01\n", "simulation.duration_s"),
    "period not a multiple": ("[simulation]\nduration_s = 1.0\ndt_s = 0.01\n"
                              "[communication]\nscheme = 'periodic'\nperiod_s = 0.015\n",
                              "communication.period_s"),
    "disconnected graph": ("[simulation]\nduration_s = 1.0\ndt_s = 0.01\n"
                           "[graph]\nkind = 'explicit'\nedges = [[0, 1], [1, 2], [3, 4]]\n", "graph"),
}
BASE = """
[rule]
k = 4.0
alpha = 5.0
[game]
kind = "cournot"
preset = "paper"
"""


def scenario_text(body: str) -> str:
    text = body + BASE
    if "[communication]" not in body:
        text += "[communication]\nscheme = 'event'\n"
    if "[graph]" not in body:
        text += "[graph]\nkind = 'ring'\nn = 5\n"
    return text


@pytest.mark.parametrize("case", INVALID, ids=str)
def test_invalid_scenario_exits_2_and_writes_nothing(tmp_path, case):
    body, field = INVALID[case]
    scen = tmp_path / "bad.toml"
    scen.write_text(scenario_text(body))
    before = listing(tmp_path)
    res = cli("run", scen, "--out", tmp_path / "out", cwd=tmp_path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert f"bad.toml: {field}: expected" in res.stderr, res.stderr
    assert listing(tmp_path) == before  # no output directory, no runs/, no temp files


def test_invalid_override_and_missing_file(tmp_path):
    res = cli("run", PAPER, "--out", tmp_path / "o", "--set", "simulation.durashun_s=3", cwd=tmp_path)
    assert res.returncode == 2 and "simulation.durashun_s: expected no such key" in res.stderr
    assert "(from --set)" in res.stderr
    res = cli("check", tmp_path / "missing.toml")
    assert res.returncode == 2 and "missing.toml" in res.stderr and "Traceback" not in res.stderr
    res = cli("compare", PAPER, "--schemes", "continuous,sometimes", "--out", tmp_path / "c")
    assert res.returncode == 2 and "--schemes" in res.stderr
    assert listing(tmp_path) == set()


def test_check_reports_conditions_one_by_one():
    res = cli("check", PAPER)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "lambda2 = 1.3820" in out
    for label in ("(1a)", "(1b)", "(1d)", "(2e)", "(4d)"):
        assert label in out
    assert "FAIL" in out and "tau (eq. tau)" in out
    assert "paper's stated constants" in out and "w = 0.6010, theta = 1.0010" in out
    assert "x* = [22.6303]" in out and "residual" in out


def test_compare_writes_table_and_figure(tmp_path):
    out = tmp_path / "cmp"
    res = cli("compare", PAPER, "--schemes", "continuous,periodic,event,static", "--out", out, *FAST)
    assert res.returncode == 0, res.stderr
    table = (out / "compare.md").read_text()
    for name in ("continuous", "periodic", "event", "static"):
        assert f"| {name} |" in table
    assert "Time to 0.01 (s)" in table and "Time to 0.001 (s)" in table
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "compare.json").read_text())
    # every scheme broadcasts at least once per period; continuous at every step
    assert data["schemes"]["continuous"]["broadcasts_total"] == 5 * 200
    assert data["schemes"]["periodic"]["broadcasts_total"] == 5 * 20


def test_period_half_a_second_diverges(tmp_path):
    setup = load_setup(PAPER, ["communication.scheme=periodic", "communication.period_s=0.5",
                               "simulation.plant=ideal"])
    with pytest.raises(DivergenceError):  # established with the API first
        setup.run()
    out = tmp_path / "div"
    res = cli("run", PAPER, "--no-video", "--out", out, "--set", "communication.scheme=periodic",
              "--set", "communication.period_s=0.5", "--set", "simulation.plant=ideal")
    assert res.returncode == 3
    assert "diverged" in res.stderr and "tau" in res.stderr and "period_s" in res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True and summary["final_time_s"] < 15.0
    assert {p.name for p in out.iterdir()} == set(RUN_FILES)


@pytest.mark.skipif(importlib.util.find_spec("robots_nash.video") is not None,
                    reason="robots_nash.video exists: the video is available")
def test_require_video_without_writer_is_invalid(tmp_path):
    res = cli("run", PAPER, "--require-video", "--out", tmp_path / "o", *FAST, cwd=tmp_path)
    assert res.returncode == 2 and "--require-video" in res.stderr
    assert listing(tmp_path) == set()
    res = cli("run", PAPER, "--out", tmp_path / "o", *FAST, "--set", "simulation.duration_s=0.1")
    assert res.returncode == 0 and "video skipped" in res.stdout


def test_console_script_matches_module():
    exe = Path(sys.executable).parent / "robots-nash"
    if not exe.exists():
        pytest.skip("console script not installed")
    a = subprocess.run([exe, "show", PAPER], capture_output=True, text=True, env=os.environ)
    b = cli("show", PAPER)
    assert a.returncode == b.returncode == 0 and a.stdout == b.stdout
    assert 'preset = "paper"' in a.stdout


class FakeVideo:
    """Stands in for robots_nash.video: records the calls, or refuses like a GL-less machine."""

    class VideoUnavailable(RuntimeError):
        pass

    def __init__(self, fail: bool = False):
        self.fail, self.calls = fail, []

    def write_video(self, record, path, **kwargs):
        if self.fail:
            raise self.VideoUnavailable("no OpenGL context (set MUJOCO_GL=egl or osmesa)")
        self.calls.append((record, Path(path), kwargs))
        Path(path).write_bytes(b"fake")
        if kwargs.get("gif_path"):
            Path(kwargs["gif_path"]).write_bytes(b"fake")
        return {"path": str(path), "gif_path": kwargs.get("gif_path")}


def test_video_contract(tmp_path, monkeypatch, capsys):
    from robots_nash import cli as cli_module
    fake = FakeVideo()
    monkeypatch.setitem(sys.modules, "robots_nash.video", fake)
    import robots_nash
    monkeypatch.setattr(robots_nash, "video", fake, raising=False)
    out = tmp_path / "v"
    code = cli_module.main(["run", str(PAPER), "--out", str(out), "--set", "output.gif=true",
                            "--set", "output.fps=12", "--set", "simulation.duration_s=0.2"])
    assert code == 0
    assert [c[1].name for c in fake.calls] == ["video.mp4"]  # one render writes both files
    record, _, kw = fake.calls[0]
    assert kw["gif_path"].name == "video.gif" and (out / "video.gif").is_file()
    assert kw["graph"].name == "ring(5)"  # the communication edges are drawn
    assert record.times_s[-1] == pytest.approx(0.2) and kw["fps"] == 12 and kw["speed"] == 1.0
    assert kw["plant_options"].scale == pytest.approx(0.1) and kw["camera"] == "top"
    np.testing.assert_allclose(kw["ne_positions"][:, 0], [22.6303, 21.2273, 14.6965, 27.6633, 30.4556], atol=1e-4)
    assert "video: " in capsys.readouterr().out

    refusing = FakeVideo(fail=True)
    monkeypatch.setitem(sys.modules, "robots_nash.video", refusing)
    monkeypatch.setattr(robots_nash, "video", refusing, raising=False)
    args = ["run", str(PAPER), "--out", str(tmp_path / "w"), "--set", "simulation.duration_s=0.1"]
    assert cli_module.main(args) == 0
    assert "video skipped: no OpenGL context" in capsys.readouterr().out
    assert cli_module.main(args + ["--require-video"]) == 4
    assert (tmp_path / "w" / "summary.json").is_file()


def test_no_gl_backend_run_completes_without_video(tmp_path):
    """A machine where GL cannot work (here: MUJOCO_GL=osmesa without libOSMesa)."""
    import os
    # (mujoco's own import sets PYOPENGL_PLATFORM in this process; a fresh machine has none)
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | {"MUJOCO_GL": "osmesa"}
    from robots_nash.glbackend import library_loadable
    if library_loadable("osmesa"):
        pytest.skip("libOSMesa loads here: osmesa is not a broken backend on this machine")
    common = [sys.executable, "-m", "robots_nash", "run", str(PAPER), "--set", "simulation.duration_s=0.3"]
    ideal = ["--set", "simulation.plant=ideal"]
    r = subprocess.run(common + ideal + ["--out", str(tmp_path / "a")], env=env, capture_output=True, text=True)
    assert r.returncode == 0 and "video skipped: no OpenGL context" in r.stdout and "Traceback" not in r.stderr
    assert (tmp_path / "a" / "summary.json").is_file() and not (tmp_path / "a" / "video.mp4").exists()
    r = subprocess.run(common + ideal + ["--out", str(tmp_path / "b"), "--require-video"], env=env,
                       capture_output=True, text=True)
    assert r.returncode == 4 and "--require-video" in r.stderr and "Traceback" not in r.stderr
    # the MuJoCo plant itself cannot load: a clear invalid-input error, nothing written
    r = subprocess.run(common + ["--out", str(tmp_path / "c")], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and "simulation.plant" in r.stderr and "MUJOCO_GL" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "c").exists()
