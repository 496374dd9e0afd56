"""Hostile input through the real command line: each attack of issue 16 is refused with the
README's promise -- exit code 2, one message naming the file, the field, what was expected
and what was got, no traceback, and nothing written (no output directory, no ``runs/``).
"""
from __future__ import annotations

import copy
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from guards import HANG_S

from robots_nash.app.config import ScenarioError, load_setup
from robots_nash.app.rundir import MANIFEST
from robots_nash.errors import RobotsNashError

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
BASE = tomllib.loads(PAPER.read_text())
BASE["simulation"].update(plant="ideal", duration_s=0.5)


def cli(*args, cwd, timeout=HANG_S):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def main_cli(capsys):
    """The command line in this process (no start-up cost): ``main_cli(*args)`` returns what
    :func:`cli` returns (``returncode``, ``stdout``, ``stderr``)."""
    from types import SimpleNamespace

    from robots_nash.app.cli import main

    def call(*args):
        capsys.readouterr()
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)
    return call


def scenario(tmp_path: Path, edit=None, name: str = "hostile.toml") -> Path:
    """The paper's scenario (ideal plant, 0.5 s) with ``edit(doc)`` applied, written to tmp_path."""
    doc = copy.deepcopy(BASE)
    if edit is not None:
        edit(doc)
    path = tmp_path / name
    path.write_text(tomli_w.dumps(doc))
    return path


def refused(tmp_path: Path, res, source, field: str, expected: str, got: str) -> str:
    """The promise: exit 2, `error: FILE: FIELD: expected ..., got ...`, no traceback, nothing written."""
    err = res.stderr
    assert res.returncode == 2, (res.returncode, err)
    assert "Traceback" not in err, err
    assert err.startswith(f"error: {source}: {field}: expected "), err
    line = err.splitlines()[0]
    assert expected in line and f"got {got}".strip() in line and line.index(expected) < line.index(", got"), line
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()
    return line


def run(tmp_path, scen, *extra, timeout=HANG_S):
    return cli("run", scen, "--no-video", "--out", tmp_path / "out", *extra, cwd=tmp_path, timeout=timeout)


# ---- item 2: name and description ------------------------------------------------------------
@pytest.mark.slow
def test_a_20000_character_name_is_refused_at_once(tmp_path):
    scen = scenario(tmp_path, lambda d: d.update(name="x" * 20_000))
    t0 = time.perf_counter()
    res = run(tmp_path, scen)
    assert time.perf_counter() - t0 < 20  # it took 26 s to draw as every figure title
    refused(tmp_path, res, scen, "name", "a string of at most 200 characters", "a string of 20000 characters")


@pytest.mark.slow
@pytest.mark.parametrize("char", ["\x1b", "\r", "\n", "\t", "\x00", "\x07", "\x7f", "\x9b"])
def test_control_characters_in_the_name_are_refused(tmp_path, char):
    scen = scenario(tmp_path, lambda d: d.update(name=f"demo{char}[2J"))
    refused(tmp_path, run(tmp_path, scen), scen, "name", "without control characters",
            f"control character U+{ord(char):04X} at position 4")


@pytest.mark.slow
def test_a_long_description_is_refused_and_the_limits_are_inclusive(tmp_path):
    scen = scenario(tmp_path, lambda d: d.update(description="y" * 2001))
    refused(tmp_path, run(tmp_path, scen), scen, "description", "a string of at most 2000 characters",
            "a string of 2001 characters")
    ok = scenario(tmp_path, lambda d: d.update(name="n" * 200, description="line 1\nline 2\t" + "y" * 1985),
                  name="ok.toml")
    assert load_setup(ok).scenario.name == "n" * 200


@pytest.mark.slow
def test_name_must_be_a_string_from_set_too(tmp_path):
    res = run(tmp_path, PAPER, "--set", "name=3")
    line = refused(tmp_path, res, PAPER, "name", "a string of at most 200 characters", "3")
    assert line.endswith("(from --set)")


# ---- item 5: a FIFO (or any file that is not regular) --------------------------------------------
@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
@pytest.mark.parametrize("command", ["run", "show", "check"])
def test_a_fifo_is_refused_without_blocking(tmp_path, command):
    fifo = tmp_path / "scenario.toml"
    os.mkfifo(fifo)
    extra = ["--no-video", "--out", tmp_path / "out"] if command == "run" else []
    res = cli(command, fifo, *extra, cwd=tmp_path, timeout=30)  # it blocked forever in open()
    refused(tmp_path, res, fifo, "<file>", "in a regular file", "a named pipe (FIFO)")


@pytest.mark.slow
def test_a_directory_is_still_refused(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    refused(tmp_path, run(tmp_path, d), d, "<file>", "a readable TOML file", "a directory")


# ---- item 6: faults.quantum ------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("quantum", [5e-324, 1e-300, 9.9e-13])
def test_a_subnormal_or_tiny_quantum_is_refused(tmp_path, quantum):
    scen = scenario(tmp_path, lambda d: d.update(faults={"quantum": quantum}))
    refused(tmp_path, run(tmp_path, scen), scen, "faults.quantum", "0 (no rounding) or a quantum >= 1e-12",
            repr(quantum))


def test_quantum_zero_and_the_smallest_quantum_are_accepted(tmp_path):
    for q in (0.0, 1e-12):
        scen = scenario(tmp_path, lambda d, q=q: d.update(faults={"quantum": q}))
        assert load_setup(scen).scenario.faults.quantum == q


# ---- item 7: duplicate explicit edges -------------------------------------------------------------
RING5 = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 0]]


@pytest.mark.slow
def test_an_undirected_edge_listed_both_ways_is_refused(tmp_path):
    scen = scenario(tmp_path, lambda d: d.update(graph={"kind": "explicit", "edges": RING5 + [[1, 0]],
                                                        "weights": [1, 1, 1, 1, 1, 7]}))
    line = refused(tmp_path, run(tmp_path, scen), scen, "graph.edges.5", "each edge once", "[1, 0] again")
    assert "graph.edges.0 = [0, 1]" in line  # both list indices


@pytest.mark.slow
def test_a_directed_edge_listed_twice_is_refused(tmp_path):
    scen = scenario(tmp_path, lambda d: d.update(graph={"kind": "explicit", "directed": True,
                                                        "edges": RING5 + [[2, 3]]}))
    line = refused(tmp_path, run(tmp_path, scen), scen, "graph.edges.5", "each edge once", "[2, 3] again")
    assert "graph.edges.2 = [2, 3]" in line


def test_both_directions_of_a_directed_edge_are_two_edges(tmp_path):
    edges = RING5 + [[j, i] for i, j in RING5]
    setup = load_setup(scenario(tmp_path, lambda d: d.update(graph={"kind": "explicit", "directed": True,
                                                                    "edges": edges})))
    assert setup.graph.directed


# ---- item 8: record_every ----------------------------------------------------------------------------
@pytest.mark.slow
def test_a_huge_record_every_in_the_file_is_refused(tmp_path):
    scen = scenario(tmp_path, lambda d: d["simulation"].update(record_every=2**63))
    refused(tmp_path, run(tmp_path, scen), scen, "simulation.record_every", "<= 100000000", str(2**63))


@pytest.mark.slow
@pytest.mark.parametrize("value", ["1e20", str(2**63), "100000001"])
def test_a_huge_record_every_from_set_is_refused(tmp_path, value):
    res = run(tmp_path, PAPER, "--set", "simulation.plant=ideal", "--set", f"simulation.record_every={value}")
    line = refused(tmp_path, res, PAPER, "simulation.record_every", "expected ", "")
    assert line.endswith("(from --set)"), line


# ---- item 9: every --set error carries the tag --------------------------------------------------------
@pytest.mark.parametrize("override, field, expected, got", [
    ("graph.n=6", "graph.n", "5 agents", "6"),
    ("communication.period_s=0.015", "communication.period_s", "multiple of simulation.dt_s", "0.015"),
    ("simulation.dt_s=0.03", "communication.period_s", "multiple of simulation.dt_s = 0.03", "0.1"),
    ("simulation.duration_s=0.001", "simulation.duration_s", ">= dt_s", "0.001"),
    ('"rule.k"=3', "'rule.k'", "no such key", "3"),
    ("graph={kind = 'explicit', edges = [[0, 1], [2, 3], [3, 4]]}", "graph", "Assumption 3", ""),
])
@pytest.mark.slow
def test_set_errors_are_tagged(tmp_path, override, field, expected, got):
    res = run(tmp_path, PAPER, "--set", "simulation.plant=ideal", "--set", override)
    line = refused(tmp_path, res, PAPER, field, expected, got)
    assert line.endswith("(from --set)"), line


@pytest.mark.slow
def test_file_errors_are_not_tagged(tmp_path):
    scen = scenario(tmp_path, lambda d: d["graph"].update(n=6))
    line = refused(tmp_path, run(tmp_path, scen, "--set", "rule.k=3"), scen, "graph.n", "5 agents", "6")
    assert "(from --set)" not in line


def test_a_quoted_key_is_one_toml_key():
    from robots_nash.app.config import parse_override
    assert parse_override('"rule.k"=3') == (("rule.k",), 3)
    assert parse_override("rule.'k'=3") == (("rule", "k"), 3)
    with pytest.raises(ScenarioError) as info:
        load_setup(PAPER, ['"rule.k"=3'])
    assert info.value.problems[0].startswith("'rule.k': expected no such key")


# ---- item 13: --out "" and bench --sizes 0 --------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("command", ["run", "compare"])
def test_an_empty_out_is_refused(tmp_path, command):
    res = cli(command, PAPER, "--set", "simulation.plant=ideal", "--out", "", cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.startswith("error: --out: expected a directory name, got ''"), res.stderr
    assert list(tmp_path.iterdir()) == []  # not runs/cournot_paper


@pytest.mark.slow
@pytest.mark.parametrize("sizes", ["0", "2", "5,0", "1000000000"])
def test_bench_sizes_out_of_range_exit_2(tmp_path, sizes):
    res = cli("bench", "--quick", "--no-render", "--sizes", sizes, "--out", tmp_path / "out", cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.startswith(f"error: --sizes: expected comma-separated integers in 3..2000, got '{sizes}'")
    assert list(tmp_path.iterdir()) == []


# ---- item 1 (and 13): a run is one transaction, video included ------------------------------------
def snapshot(d: Path) -> dict:
    """Every file under ``d`` (hidden ones too), relative name -> bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


RUN_NAMES = {"summary.json", "trajectory.npz", "events.csv", "table.md", "strategies.png", "events.png",
             "error.png", "broadcasts.png"}


@pytest.fixture(scope="module")
def older_run_with_video(tmp_path_factory) -> Path:
    """A directory holding a complete earlier run, video included (skips when no video can be made here)."""
    tmp = tmp_path_factory.mktemp("older")
    out = tmp / "out"
    res = cli("run", PAPER, "--out", out, "--set", "simulation.plant=ideal", "--set", "simulation.duration_s=0.3",
              "--set", "output.width=96", "--set", "output.height=48", "--set", "output.gif=true", cwd=tmp,
              timeout=HANG_S)
    assert res.returncode == 0, res.stderr
    if not (out / "video.mp4").exists():
        pytest.skip(f"no video can be made here: {res.stdout}")
    assert {p.name for p in out.iterdir() if p.name != MANIFEST} == RUN_NAMES | {"video.mp4", "video.gif", "final.png",
                                                                               "poster.png"}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_the_video_is_encoded_leaves_the_directory_as_it_was(tmp_path, older_run_with_video, sig,
                                                                            code):
    out = tmp_path / "out"
    shutil.copytree(older_run_with_video, out)
    before = snapshot(out)
    # 60 s of simulation at 30 fps: 1800 frames, several seconds of encoding after a quick run
    proc = subprocess.Popen([sys.executable, "-m", "robots_nash", "run", str(PAPER), "--out", str(out),
                             "--set", "simulation.plant=ideal", "--set", "simulation.duration_s=60",
                             "--set", "output.gif=true"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    partial, deadline = [], time.monotonic() + 120
    while not partial and proc.poll() is None and time.monotonic() < deadline:
        partial = list(out.rglob("*.partial*"))  # the encoder's file in the batch's staging directory
        time.sleep(0.01)
    assert partial, "no .partial video file appeared"
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    assert f"interrupted ({signal.Signals(sig).name}): stopped; nothing of this run was written" in stderr
    assert snapshot(out) == before  # the older run, byte for byte; no staging directory, no temp file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


class FakeVideo:
    """Stands in for robots_nash.render.video: writes a file, or fails (like a GL-less machine), or is
    interrupted while it writes."""

    class VideoUnavailable(RuntimeError):
        pass

    def __init__(self, mode: str):
        self.mode, self.paths = mode, []

    def write_video(self, record, path, **kwargs):
        self.paths.append(Path(path))
        if self.mode == "fail":
            raise self.VideoUnavailable("no OpenGL context (set MUJOCO_GL=egl or osmesa)")
        partial = Path(path).with_name(".video.partial.mp4")
        partial.write_bytes(b"half a video")
        if self.mode == "interrupt":
            raise KeyboardInterrupt
        os.replace(partial, path)
        return {"path": str(path), "gif_path": None}


@pytest.fixture
def fake_video(monkeypatch):
    import robots_nash.render

    def install(mode: str) -> FakeVideo:
        fake = FakeVideo(mode)
        monkeypatch.setitem(sys.modules, "robots_nash.render.video", fake)
        monkeypatch.setattr(robots_nash.render, "video", fake, raising=False)
        return fake
    return install


SHORT_IDEAL = ["--set", "simulation.plant=ideal", "--set", "simulation.duration_s=0.2"]


@pytest.mark.slow
def test_the_video_is_written_beside_the_data_and_moved_with_them(tmp_path, fake_video, capsys):
    from robots_nash.app.cli import main
    out = tmp_path / "out"
    fake = fake_video("ok")
    assert main(["run", str(PAPER), "--out", str(out), *SHORT_IDEAL]) == 0
    (staged,) = fake.paths
    assert staged.name == "video.mp4" and staged.parents[2] == out and staged.parents[1].name.startswith(".")
    assert {p.name for p in out.iterdir() if p.name != MANIFEST} == RUN_NAMES | {"video.mp4"}  # staging directory gone
    assert (out / "video.mp4").read_bytes() == b"half a video"
    assert f"video: {out / 'video.mp4'}" in capsys.readouterr().out


@pytest.mark.slow
def test_an_interrupt_in_the_video_stage_keeps_the_older_run(tmp_path, fake_video, capsys):
    from robots_nash.app.cli import main
    out = tmp_path / "out"
    fake_video("ok")
    assert main(["run", str(PAPER), "--out", str(out), *SHORT_IDEAL]) == 0
    before = snapshot(out)
    fake_video("interrupt")
    assert main(["run", str(PAPER), "--out", str(out), "--set", "simulation.plant=ideal",
                 "--set", "simulation.duration_s=0.3"]) == 130
    assert snapshot(out) == before
    assert "nothing of this run was written" in capsys.readouterr().err
    fresh = tmp_path / "new" / "deeper"
    assert main(["run", str(PAPER), "--out", str(fresh), *SHORT_IDEAL]) == 130
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_a_rerun_never_leaves_an_earlier_video_beside_its_files(tmp_path, fake_video, capsys):
    """The program's own earlier video goes with a rerun that writes none; a user's file of that kind stays."""
    from robots_nash.app.cli import main
    out = tmp_path / "out"
    fake_video("ok")
    assert main(["run", str(PAPER), "--out", str(out), *SHORT_IDEAL]) == 0
    (out / "video.gif").write_bytes(b"the user's own gif")
    assert main(["run", str(PAPER), "--out", str(out), "--no-video", *SHORT_IDEAL]) == 0
    assert {p.name for p in out.iterdir() if p.name != MANIFEST} == RUN_NAMES | {"video.gif"}
    assert (out / "video.gif").read_bytes() == b"the user's own gif"
    assert "removed the earlier run's video.mp4 (written by robots_nash" in capsys.readouterr().out
    # a video that cannot be made: the data are committed (exit 4 with --require-video), no old video kept
    assert main(["run", str(PAPER), "--out", str(out), *SHORT_IDEAL]) == 0
    assert (out / "video.mp4").exists()
    fake_video("fail")
    assert main(["run", str(PAPER), "--out", str(out), "--require-video", *SHORT_IDEAL]) == 4
    assert {p.name for p in out.iterdir() if p.name != MANIFEST} == RUN_NAMES | {"video.gif"}


# ---- item 3: what can be checked before the simulation is checked before it ------------------------
@pytest.mark.parametrize("field, value", [("width", 641), ("height", 479)])
def test_an_odd_frame_size_is_refused_up_front(tmp_path, main_cli, field, value):
    scen = scenario(tmp_path, lambda d: d.setdefault("output", {}).update({field: value}))
    res = main_cli("run", scen, "--require-video", "--out", tmp_path / "out")
    refused(tmp_path, res, scen, f"output.{field}", "an even number of pixels", str(value))
    assert res.stdout == ""  # nothing simulated


def coverage_3d(doc):
    doc["game"] = {"kind": "coverage", "targets": [[float(i), 1.0, -1.0] for i in range(5)], "beta": 0.5,
                   "gamma": 1.0, "kappa": 1.0}


def test_a_3d_game_with_require_video_is_refused_up_front(tmp_path, main_cli):
    scen = scenario(tmp_path, coverage_3d)
    res = main_cli("run", scen, "--require-video", "--out", tmp_path / "out")
    refused(tmp_path, res, scen, "output.video", "1- or 2-dimensional strategies", "3-dimensional")
    assert res.stdout == ""


@pytest.mark.slow
def test_a_3d_game_with_the_default_video_says_so_up_front_and_runs_without_one(tmp_path, main_cli):
    scen = scenario(tmp_path, coverage_3d)
    res = main_cli("run", scen, "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    warning = f"warning: {scen}: video skipped: a video needs 1- or 2-dimensional strategies"
    assert res.stderr.count(warning) == 1 and res.stderr.count("video skipped") == 1, res.stderr
    assert "video skipped: a video needs" in res.stdout
    assert {p.name for p in (tmp_path / "out").iterdir() if p.name != MANIFEST} == RUN_NAMES


def far_targets(doc):
    doc["game"] = {"kind": "coverage", "targets": [[1e5, 0.0], [-1e5, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, -1.0]],
                   "beta": 0.5, "gamma": 1.0, "kappa": 1.0}


@pytest.mark.slow
def test_an_ideal_plant_scene_the_camera_cannot_show_is_refused_up_front(tmp_path, main_cli):
    scen = scenario(tmp_path, far_targets)
    res = main_cli("run", scen, "--out", tmp_path / "out")
    line = refused(tmp_path, res, scen, "plant", "a scene MuJoCo can compile", "")
    assert "fovy too large" in line and "set plant.arena_half_size_m" in line and "--no-video" in line
    assert res.stdout == ""
    res = main_cli("run", scen, "--no-video", "--out", tmp_path / "out")  # no video: no scene needed
    assert res.returncode == 0, res.stderr


# ---- item 4: bad --out paths are found before simulating ---------------------------------------------
def bad_out(tmp_path: Path, out: Path, got: str, prefix=(), main_cli=None):
    args = ["run", str(PAPER), "--no-video", "--out", str(out), *SHORT_IDEAL]
    if main_cli is not None:
        res = main_cli(*args)
    else:
        res = subprocess.run([*prefix, sys.executable, "-m", "robots_nash", *args], cwd=tmp_path,
                             capture_output=True, text=True, timeout=HANG_S)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and res.stdout == "", res.stderr  # nothing simulated
    assert res.stderr.startswith(f"error: --out {out}: expected a directory where files can be written, got: "
                                 f"{got}"), res.stderr
    return res


def test_an_out_below_a_regular_file_is_refused(tmp_path, main_cli):
    (tmp_path / "file").write_text("x")
    bad_out(tmp_path, tmp_path / "file" / "run", f"an existing file, not a directory ({tmp_path / 'file'})",
            main_cli=main_cli)
    assert (tmp_path / "file").read_text() == "x"


@pytest.mark.parametrize("below", [False, True])
def test_an_out_through_a_dangling_symlink_is_refused(tmp_path, main_cli, below):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nowhere")
    out = link / "run" if below else link
    bad_out(tmp_path, out, "a dangling symbolic link", main_cli=main_cli)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link"] and not (tmp_path / "nowhere").exists()


SETPRIV = shutil.which("setpriv")
#: Root, but without the capabilities that let it ignore file permissions.
NO_DAC = [SETPRIV, "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-all"] if SETPRIV else []


def setpriv_works() -> bool:
    if not SETPRIV:
        return False
    return subprocess.run([*NO_DAC, "true"], capture_output=True).returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(not setpriv_works(), reason="setpriv is missing or cannot drop capabilities here")
@pytest.mark.parametrize("deeper", [False, True])
def test_a_read_only_out_is_refused_for_a_user_without_permission(tmp_path, deeper):
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "old.txt").write_text("old")
    ro.chmod(0o555)
    try:
        bad_out(tmp_path, ro / "run" if deeper else ro, "Permission denied", prefix=NO_DAC)
        assert sorted(p.name for p in ro.iterdir()) == ["old.txt"]
    finally:
        ro.chmod(0o755)


def can_mount_tmpfs(where: Path) -> bool:
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    where.mkdir(exist_ok=True)
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)],
                        capture_output=True).returncode == 0
    if ok:
        subprocess.run(["umount", str(where)], check=True)
    return ok


@pytest.fixture
def tiny_disk(tmp_path):
    """``mount(size)``: a tmpfs of ``size`` bytes at tmp_path/disk (root only; skipped otherwise)."""
    where = tmp_path / "disk"
    if not can_mount_tmpfs(where):
        pytest.skip("cannot mount a tmpfs here (needs root and mount)")
    mounted = []

    def mount(size: int) -> Path:
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], check=True)
        mounted.append(where)
        return where
    yield mount
    for w in mounted:
        subprocess.run(["umount", str(w)], check=False)


def test_a_full_disk_is_refused_before_simulating(tmp_path, tiny_disk, main_cli):
    disk = tiny_disk(64 * 1024)
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:  # fill it up
        with pytest.raises(OSError):
            while True:
                os.write(fd, b"\0" * 4096)
    finally:
        os.close(fd)
    bad_out(tmp_path, disk / "out", "No space left on device", main_cli=main_cli)
    assert sorted(p.name for p in disk.iterdir()) == ["filler"]


def run_size(tmp_path: Path, main_cli) -> int:
    out = tmp_path / "measure"
    assert main_cli("run", PAPER, "--no-video", "--out", out, *SHORT_IDEAL).returncode == 0
    size = sum(p.stat().st_size for p in out.iterdir())
    shutil.rmtree(out)
    return size


def assert_one_clean_error(res, out: Path):
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr
    lines = [line for line in res.stderr.splitlines() if line.startswith("error: ")]
    assert lines == [f"error: {out}: could not write the outputs: No space left on device [ENOSPC]; the "
                     f"directory was left as it was (no file of this run, no temporary file)"], res.stderr


@pytest.mark.slow
def test_a_disk_that_fills_up_while_writing_gives_one_message_and_keeps_the_older_run(tmp_path, tiny_disk,
                                                                                     main_cli):
    size = run_size(tmp_path, main_cli)
    disk = tiny_disk(size + size // 2 + 64 * 1024)  # the older run fits, a second copy does not
    out = disk / "out"
    assert main_cli("run", PAPER, "--no-video", "--out", out, *SHORT_IDEAL).returncode == 0
    before = snapshot(out)
    res = cli("run", PAPER, "--no-video", "--out", out, "--set", "simulation.plant=ideal",
              "--set", "simulation.duration_s=0.3", cwd=tmp_path)  # other numbers, to see any mix
    assert_one_clean_error(res, out)
    assert snapshot(out) == before and sorted(p.name for p in disk.iterdir()) == ["out"]


@pytest.mark.slow
def test_enospc_while_writing_everywhere(tmp_path, main_cli, monkeypatch):
    """The same promise without a small disk: the third figure's write fails with ENOSPC."""
    import errno

    from robots_nash.app import outputs
    out = tmp_path / "out"
    assert main_cli("run", PAPER, "--no-video", "--out", out, *SHORT_IDEAL).returncode == 0
    before = snapshot(out)
    real, calls = outputs.figure_bytes, []

    def png(fig, fmt="png", dpi=outputs.DEFAULT_DPI):
        calls.append(1)
        if len(calls) % 4 == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fig, fmt, dpi)
    monkeypatch.setattr(outputs, "figure_bytes", png)
    res = main_cli("run", PAPER, "--no-video", "--out", out, "--set", "simulation.plant=ideal",
                   "--set", "simulation.duration_s=0.3")
    assert_one_clean_error(res, out)
    assert snapshot(out) == before
    calls.clear()
    fresh = tmp_path / "fresh" / "run"
    assert_one_clean_error(main_cli("run", PAPER, "--no-video", "--out", fresh, *SHORT_IDEAL), fresh)
    assert not (tmp_path / "fresh").exists()


# ---- item 10: MuJoCo's warnings go into our reporting, not into MUJOCO_LOG.TXT in the cwd ------------------
BAD_CONTROL = """
import sys
{imports}
xml = ("<mujoco><worldbody><body><joint name='j' type='slide'/><geom size='.1'/></body></worldbody>"
       "<actuator><motor joint='j' name='a'/></actuator></mujoco>")
m = mujoco.MjModel.from_xml_string(xml)
d = mujoco.MjData(m)
d.ctrl[0] = 1e11  # MuJoCo: "huge value in CTRL", zeroes it and carries on
mujoco.mj_step(m, d)
print(d.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number)
"""


@pytest.mark.slow
@pytest.mark.parametrize("ours", [False, True])
def test_mujoco_writes_no_log_file_into_the_cwd(tmp_path, ours):
    """The premise (bare MuJoCo writes MUJOCO_LOG.TXT and prints a warning), then the promise."""
    imports = "import robots_nash.physics.mujoco_plant\nimport mujoco" if ours else "import mujoco"
    res = subprocess.run([sys.executable, "-c", BAD_CONTROL.format(imports=imports)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=HANG_S)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1] == "1"  # MuJoCo counted the warning either way
    if ours:
        assert list(tmp_path.iterdir()) == [] and res.stdout == "1\n" and "WARNING" not in res.stderr, res.stderr
    else:
        assert [p.name for p in tmp_path.iterdir()] == ["MUJOCO_LOG.TXT"] and "WARNING" in res.stderr


@pytest.mark.parametrize("collisions", [True, False])
def test_a_huge_control_on_the_mujoco_plant_is_reported(tmp_path, monkeypatch, collisions):
    """Both paths (collisions on: the bindings; off: the compiled loop): divergence at the very step of the
    bad control, with MuJoCo's words; the warning is listed too. No log file in the cwd either way."""
    monkeypatch.chdir(tmp_path)
    setup = load_setup(ROOT / "scenarios" / "coverage.toml", ["simulation.duration_s=3",
                                                              f"plant.collisions={str(collisions).lower()}"])
    sim = setup.simulation()
    assert ("plant" in sim.hooks) is collisions
    sim.step(50)
    sim.set_control_override(0, [1e11, 0.0])  # finite, so accepted; beyond MuJoCo's 1e10
    sim.step(200)
    warnings = sim.plant.warnings
    assert warnings and warnings[0].startswith("Nan, Inf or huge value in CTRL at ACTUATOR 0"), warnings
    assert sim.diverged and sim.step_index == 51  # the override acts from step 51 on
    message = sim.record().message
    assert "diverged at t = 0.51 s (step 51)" in message and "BADCTRL" in message, message
    assert list(tmp_path.iterdir()) == []


# ---- item 12: hopeless games are refused fast --------------------------------------------------------
HOPELESS = {
    "p = a = 1e6": ["game.p=1e6", "game.a=1e6"],
    "200 agents, complete graph": [
        "graph={kind='complete', n=200}",
        "game={{kind='cournot', c=[{}], beta=12.0, gamma=0.4, p=10.0, a=0.001}}".format(", ".join(
            str(float(i % 50)) for i in range(200)))],
}


@pytest.mark.parametrize("case", sorted(HOPELESS))
def test_a_hopeless_game_is_refused_with_a_clear_message(tmp_path, main_cli, case):
    res = main_cli("run", PAPER, "--no-video", "--out", tmp_path / "out", "--set", "simulation.plant=ideal",
                   *[a for o in HOPELESS[case] for a in ("--set", o)])  # took 29 s (scripts/measure_hostile.py)
    line = refused(tmp_path, res, PAPER, "game", "a game with a Nash equilibrium", "")
    assert "the NE solver" in line and ("stalled" in line or "did not converge" in line), line


def test_the_solver_gives_up_on_a_stalled_certificate_early():
    from robots_nash.app.config import build_game, load_scenario, solver_tolerance
    from robots_nash.model.nash import NashStalled, solve_nash
    game = build_game(load_scenario(PAPER, HOPELESS["p = a = 1e6"]).game)
    with pytest.raises(NashStalled, match="no progress in the last 2000 iterations") as info:
        solve_nash(game, tol=solver_tolerance(game))
    assert info.value.iterations == 4000 < 200_000  # the budget it used to spend
    with pytest.raises(RobotsNashError, match="did not converge in 4000"):  # the check off: the same iterates
        solve_nash(game, tol=solver_tolerance(game), max_iter=4000, stall_window=0)


# ---- item 11: peak memory of a run is about its record budget ------------------------------------------
PEAK_RSS = """
import sys
from robots_nash.app import cli
from robots_nash.app.rundir import MANIFEST
def status(key):
    return next(int(line.split()[1]) * 1024 for line in open("/proc/self/status") if line.startswith(key))
scen, out, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
common = ["--no-video", "--out"]
assert cli.main(["run", scen, *common, out + "-warm", "--set", "simulation.duration_s=1"]) == 0  # imports, compiles
base = status("VmRSS:")
assert cli.main(["run", scen, *common, out, "--set", f"simulation.duration_s={steps / 100}"]) == 0
print(base, status("VmHWM:"))
"""


@pytest.mark.slow
def test_peak_memory_of_a_run_is_at_most_1_5_times_its_records(tmp_path):
    """A run whose records (positions, velocities, times, estimate snapshots) take ~64 MB: the process's
    peak RSS (VmHWM) grows by at most 1.5 times that, simulation and every output included. It grew by
    about 3.8 times before (copies at the end of the run, the error's temporaries, the figures drawing
    every point, numpy's 16 MiB buffered copies while writing the npz)."""
    N, n, steps, frames = 20, 2, 100_000, 200
    rng = np.random.default_rng(0)
    doc = {"name": "memory", "simulation": {"duration_s": 1.0, "dt_s": 0.01, "plant": "ideal",
                                            "estimate_frames": frames},
           "rule": {"k": 3.0, "alpha": 3.0}, "communication": {"scheme": "event"},
           "graph": {"kind": "ring", "n": N},
           "game": {"kind": "coverage", "targets": rng.uniform(-3, 3, (N, 2)).round(3).tolist(), "beta": 0.5,
                    "gamma": 1.0, "kappa": 1.0}}
    scen = tmp_path / "memory.toml"
    scen.write_text(tomli_w.dumps(doc))
    res = subprocess.run([sys.executable, "-c", PEAK_RSS, str(scen), str(tmp_path / "out"), str(steps)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    base, peak = map(int, res.stdout.split()[-2:])
    records = 8 * (steps + 1) * (1 + 2 * N * n) + 8 * (frames + 2) * (1 + N * N * n)
    assert peak - base <= 1.5 * records, ((peak - base) / 2**20, records / 2**20)
    with np.load(tmp_path / "out" / "trajectory.npz") as traj:  # the run the numbers are about
        assert traj["positions"].shape == (steps + 1, N, n)
