"""Nothing lost: the program touches only files it wrote, commits a run in one step or not at all,
treats encoder and disk failures as failures, never mistakes stdout for the data, and finds what
dead runs left behind. Every attack goes through the real command line: real pipes, real signals,
a real full disk (a tmpfs of 2 MiB, when this process may mount one).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from guards import HANG_S

from robots_nash.app import outputs, rundir

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "cournot_paper.toml"
COVERAGE = ROOT / "scenarios" / "coverage.toml"
IDEAL = ["--set", "simulation.plant=ideal", "--set", "simulation.duration_s=0.3"]
SMALL_VIDEO = ["--set", "output.width=96", "--set", "output.height=48"]
RUN_NAMES = set(outputs.RUN_FILES)


def cli(*args, cwd, timeout=HANG_S, **kwargs):
    return subprocess.run([sys.executable, "-m", "robots_nash", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, **kwargs)


def snapshot(d: Path) -> dict[str, str]:
    """Every entry below ``d`` (hidden ones too): name -> SHA-256 of a file, "dir" for a directory."""
    out = {}
    for p in sorted(d.rglob("*")):
        rel = str(p.relative_to(d))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def users_files(d: Path) -> dict[str, bytes]:
    d.mkdir(parents=True, exist_ok=True)
    files = {"video.mp4": b"my own video", "poster.png": b"my poster", "graph.png": b"my graph",
             "notes.txt": b"my notes"}
    for name, data in files.items():
        (d / name).write_bytes(data)
    return files


def can_make_video(tmp_path: Path) -> bool:
    res = cli("run", PAPER, "--out", tmp_path / "probe-video", *IDEAL, *SMALL_VIDEO, cwd=tmp_path)
    return res.returncode == 0 and (tmp_path / "probe-video" / "video.mp4").exists()


# ---- ownership ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_no_video_run_never_deletes_the_users_files(tmp_path):
    out = tmp_path / "out"
    mine = users_files(out)
    res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    for name, data in mine.items():
        assert (out / name).read_bytes() == data, name
    assert "removed" not in res.stdout
    assert RUN_NAMES <= {p.name for p in out.iterdir()}


@pytest.mark.slow
def test_a_users_file_in_the_way_is_refused_before_anything_runs(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("my own summary")
    before = snapshot(out)
    res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert f"{out / 'summary.json'} (not in the manifest)" in res.stderr and "--overwrite" in res.stderr
    assert res.stdout == ""  # refused before the run: no results printed
    assert snapshot(out) == before


@pytest.mark.slow
def test_a_users_video_is_refused_for_a_video_run_and_overwrite_replaces_only_what_collides(tmp_path):
    if not can_make_video(tmp_path):
        pytest.skip("no video can be made here")
    out = tmp_path / "out"
    mine = users_files(out)
    before = snapshot(out)
    res = cli("run", PAPER, "--out", out, *IDEAL, *SMALL_VIDEO, cwd=tmp_path)
    assert res.returncode == 2 and "video.mp4 (not in the manifest)" in res.stderr and "poster.png" in res.stderr
    assert snapshot(out) == before
    res = cli("run", PAPER, "--out", out, "--overwrite", *IDEAL, *SMALL_VIDEO, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (out / "video.mp4").read_bytes()[4:8] == b"ftyp"  # an MP4 now
    assert (out / "notes.txt").read_bytes() == mine["notes.txt"]
    assert (out / "graph.png").read_bytes() == mine["graph.png"]  # a fixed graph writes no graph.png


@pytest.mark.slow
def test_a_directory_in_the_way_is_refused_even_with_overwrite(tmp_path):
    out = tmp_path / "out"
    (out / "poster.png").mkdir(parents=True)
    (out / "summary.json").mkdir()
    before = snapshot(out)
    for extra in ([], ["--overwrite"]):
        res = cli("run", PAPER, "--out", out, "--no-video", *extra, *IDEAL, cwd=tmp_path)
        assert res.returncode == 2, res.stderr
        assert f"{out / 'summary.json'} (a directory)" in res.stderr and "move them away" in res.stderr
        assert snapshot(out) == before


@pytest.mark.slow
def test_a_rerun_removes_only_its_own_unchanged_files(tmp_path):
    """The program's own earlier video goes with a --no-video rerun; one the user edited since stays."""
    out = tmp_path / "out"
    for name in ("a", "b"):
        d = tmp_path / name
        with outputs.output_batch(d, command="run") as batch:
            batch.write_text("summary.json", "{}\n")
            batch.write_bytes("video.mp4", b"the program's video")
            batch.write_bytes("final.png", b"the program's still")
    (tmp_path / "b" / "final.png").write_bytes(b"edited by the user")
    shutil.move(tmp_path / "b", out)
    res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert not (out / "video.mp4").exists()
    assert (out / "final.png").read_bytes() == b"edited by the user"
    assert "removed the earlier run's video.mp4" in res.stdout and "final.png" not in res.stdout
    listed = json.loads((out / rundir.MANIFEST).read_text())["commands"]["run"]
    assert set(listed) == RUN_NAMES


@pytest.mark.slow
def test_other_commands_files_are_kept(tmp_path):
    """A run into a directory also holding a compare keeps the compare's files (each command its own set)."""
    out = tmp_path / "out"
    with outputs.output_batch(out, command="compare") as batch:
        batch.write_text("compare.md", "# compare\n")
    res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (out / "compare.md").read_text() == "# compare\n"
    assert set(json.loads((out / rundir.MANIFEST).read_text())["commands"]) == {"compare", "run"}


# ---- the commit is one step -----------------------------------------------------------------------
def _older_run(d: Path) -> None:
    with outputs.output_batch(d, command="run") as batch:
        for name in ("trajectory.npz", "events.csv", "table.md", "summary.json", "video.mp4"):
            batch.write_text(name, f"old {name}\n")


@pytest.mark.parametrize("fail_at", [1, 3, 6])
def test_a_commit_failing_midway_rolls_every_name_back(tmp_path, monkeypatch, fail_at):
    d = tmp_path / "out"
    _older_run(d)
    (d / "mine.txt").write_text("the user's")
    before = snapshot(d)
    real, calls = os.replace, {"n": 0}

    def replace(src, dst):
        if Path(dst).parent == d:  # a move into place
            calls["n"] += 1
            if calls["n"] == fail_at:
                raise OSError(5, "Input/output error", str(dst))
        return real(src, dst)

    monkeypatch.setattr(rundir.os, "replace", replace)
    with pytest.raises(outputs.OutputWriteError, match="the directory was left as it was") as info:
        with outputs.output_batch(d, command="run") as batch:
            for name in ("trajectory.npz", "events.csv", "table.md", "summary.json", "graph.png"):
                batch.write_text(name, f"new {name}\n")
    assert info.value.unrestored == []
    assert snapshot(d) == before


def test_a_dead_commit_is_rolled_back_by_the_next_run(tmp_path, monkeypatch):
    """A process killed between two moves leaves a journal; the next commit restores the older run whole."""
    d = tmp_path / "out"
    _older_run(d)
    before = snapshot(d)
    real, calls = os.replace, {"n": 0}

    class Killed(BaseException):
        pass

    def replace(src, dst):
        if Path(dst).parent == d:
            calls["n"] += 1
            if calls["n"] == 3:
                raise Killed  # stands for SIGKILL: no handler, no rollback runs
        return real(src, dst)

    monkeypatch.setattr(rundir.os, "replace", replace)
    monkeypatch.setattr(outputs.OutputBatch, "discard", lambda self: None)  # a killed process cleans nothing
    with pytest.raises(Killed):
        with outputs.output_batch(d, command="run") as batch:
            for name in ("trajectory.npz", "events.csv", "summary.json"):
                batch.write_text(name, f"new {name}\n")
    monkeypatch.undo()
    (staging,) = [p for p in d.iterdir() if p.name.startswith(rundir.STAGING_PREFIX)]
    assert (d / "trajectory.npz").read_text() == "new trajectory.npz\n"  # half-committed now
    owner = json.loads((staging / "owner.json").read_text())
    owner["pid"] = _dead_pid()
    (staging / "owner.json").write_text(json.dumps(owner))
    assert rundir.clean_leftovers(d) == [staging.name]
    assert snapshot(d) == before


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# ---- encoder and disk failures are failures -------------------------------------------------------
@pytest.fixture
def tmpfs(tmp_path):
    """A 2 MiB tmpfs (root only); unmounted afterwards."""
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.mark.slow
def test_a_disk_filling_up_during_the_video_is_one_enospc_error_and_keeps_the_older_run(tmp_path, tmpfs):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = tmpfs / "out"
    older = cli("run", COVERAGE, "--out", out, "--set", "simulation.duration_s=2", cwd=tmp_path, env=env)
    if older.returncode != 0 or not (out / "video.mp4").exists():
        pytest.skip(f"no video can be made here: {older.stderr[-300:]}")
    before = snapshot(out)
    res = cli("run", COVERAGE, "--out", out, "--set", "simulation.duration_s=8", cwd=tmp_path, env=env)
    assert res.returncode == 1, res.stderr
    errors = [line for line in res.stderr.splitlines() if not line.startswith(("warning:", "simulating:"))]
    assert len(errors) == 1, res.stderr
    assert errors[0].startswith(f"error: {out}: could not write the outputs: No space left on device")
    assert "[ENOSPC]" in errors[0] and "the directory was left as it was" in errors[0]
    assert "video skipped" not in res.stdout + res.stderr
    assert snapshot(out) == before


@pytest.mark.slow
def test_an_encoder_that_dies_is_an_error_not_a_skipped_video(tmp_path, monkeypatch):
    from robots_nash.render import encode

    class Sink:
        def __init__(self, *args, **kwargs):
            pass

        def write(self, frame):
            raise BrokenPipeError(32, "Broken pipe")

        def close(self):
            pass

    monkeypatch.setattr(encode, "Mp4Sink", Sink)
    monkeypatch.setattr(encode, "encode_error", _spy := _Spy(encode.encode_error))
    from robots_nash.app.cli import main
    out = tmp_path / "out"
    _older_run(out)
    before = snapshot(out)
    try:
        code = main(["run", str(PAPER), "--out", str(out), *IDEAL, *SMALL_VIDEO, "--overwrite"])
    except SystemExit as exc:  # pragma: no cover - argparse
        code = exc.code
    if not _spy.calls:
        pytest.skip("no GL context here: the encoder was never reached")
    assert code == 1
    assert snapshot(out) == before


class _Spy:
    def __init__(self, fn):
        self.fn, self.calls = fn, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.fn(*args, **kwargs)


# ---- stdout is not the data -----------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("reader", ["true", "head -1"])
def test_a_closed_stdout_loses_nothing_and_is_not_an_error(tmp_path, reader):
    out = tmp_path / "out"
    cmd = (f"{sys.executable} -m robots_nash run {PAPER} --out {out} --no-video "
           f"--set simulation.plant=ideal --set simulation.duration_s=0.3 2>{tmp_path / 'err'} | {reader} "
           f">/dev/null; echo ${{PIPESTATUS[0]}}")
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=300)
    assert res.stdout.strip() == "0", (tmp_path / "err").read_text()
    assert RUN_NAMES <= {p.name for p in out.iterdir()}
    assert "Traceback" not in (tmp_path / "err").read_text()
    json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_outputs_are_committed_before_the_summary_is_printed(tmp_path):
    """The first line on stdout comes only once every file is in place."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "robots_nash", "run", str(PAPER), "--out", str(out),
                             "--no-video", *IDEAL], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    first = proc.stdout.readline()
    present = {p.name for p in out.iterdir()} if out.exists() else set()
    proc.communicate(timeout=HANG_S)
    assert first and RUN_NAMES <= present


# ---- leftovers and signals ------------------------------------------------------------------------
def _wait_for_partial(out: Path, proc, timeout: float = 240.0) -> list[Path]:
    deadline, partial = time.monotonic() + timeout, []
    while not partial and proc.poll() is None and time.monotonic() < deadline:
        partial = list(out.rglob("*.partial*"))
        time.sleep(0.01)
    return partial


def _signalled_while_encoding(tmp_path: Path, sig: int):
    """An older run in ``out``, then a long video run into it, sent ``sig`` while it encodes;
    returns ``(out, snapshot before, the finished process, its stderr)``."""
    if not can_make_video(tmp_path):
        pytest.skip("no video can be made here")
    out = tmp_path / "out"
    _older_run(out)
    before = snapshot(out)
    proc = subprocess.Popen([sys.executable, "-m", "robots_nash", "run", str(PAPER), "--out", str(out),
                             "--set", "simulation.plant=ideal", "--set", "simulation.duration_s=60", *SMALL_VIDEO],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for_partial(out, proc), "no .partial video file appeared"
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=HANG_S)
    return out, before, proc, stderr


@pytest.mark.slow
def test_sighup_during_the_video_is_handled_like_sigterm(tmp_path):
    out, before, proc, stderr = _signalled_while_encoding(tmp_path, signal.SIGHUP)
    assert proc.returncode == 128 + signal.SIGHUP, stderr
    assert "interrupted (SIGHUP): stopped; nothing of this run was written" in stderr
    assert snapshot(out) == before


@pytest.mark.slow
def test_what_a_killed_run_leaves_is_removed_by_the_next_run(tmp_path):
    out, before, proc, _ = _signalled_while_encoding(tmp_path, signal.SIGKILL)
    left = [p.name for p in out.iterdir() if p.name.startswith(rundir.STAGING_PREFIX)]
    assert left, "SIGKILL left nothing to find"
    res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert not [p for p in out.iterdir() if p.name.startswith(".") and p.name != rundir.MANIFEST]
    assert {p.name for p in out.iterdir()} == RUN_NAMES | {rundir.MANIFEST}  # the old video.mp4 was ours
    assert set(before) - {"video.mp4"} <= {p.name for p in out.iterdir()}


@pytest.mark.slow
def test_a_live_concurrent_runs_staging_is_never_touched(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        live = out / f"{rundir.STAGING_PREFIX}{sleeper.pid}.abcd1234"
        (live / "files").mkdir(parents=True)
        (live / "files" / "video.mp4").write_bytes(b"being encoded")
        (live / "owner.json").write_text(json.dumps({"pid": sleeper.pid, "start": rundir._start_ticks(sleeper.pid),
                                                      "host": os.uname().nodename}))
        dead = out / f"{rundir.STAGING_PREFIX}{_dead_pid()}.dcba4321"
        (dead / "files").mkdir(parents=True)
        (dead / "owner.json").write_text(json.dumps({"pid": int(dead.name.split(".")[2]), "start": 1,
                                                      "host": os.uname().nodename}))
        res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        assert (live / "files" / "video.mp4").read_bytes() == b"being encoded"
        assert not dead.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_recycled_pid_does_not_keep_a_dead_runs_staging(tmp_path):
    """The owner's start time is recorded: a live process with the same pid but another start is not it."""
    out = tmp_path / "out"
    stale = out / f"{rundir.STAGING_PREFIX}{os.getpid()}.00000000"
    (stale / "files").mkdir(parents=True)
    (stale / "owner.json").write_text(json.dumps({"pid": os.getpid(), "start": 1, "host": os.uname().nodename}))
    assert rundir.clean_leftovers(out) == [stale.name]


def test_an_earlier_releases_leftovers_are_removed_only_once_old(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    old_dir, old_tmp = out / ".robots_nash-staging.k2j4h5g6.tmp", out / ".summary.json.ab12cd34.tmp"
    old_dir.mkdir()
    old_tmp.write_text("half")
    mine = out / ".my.notes.ab12cd34.tmp"  # the user's, though shaped alike
    mine.write_text("mine")
    assert rundir.clean_leftovers(out) == []  # young: could be a live run of that release
    past = time.time() - 2 * rundir.LEGACY_AGE_S
    for p in (old_dir, old_tmp, mine):
        os.utime(p, (past, past))
    assert sorted(rundir.clean_leftovers(out)) == sorted([old_dir.name, old_tmp.name])
    assert mine.read_text() == "mine"


@pytest.mark.slow
def test_a_foreign_file_named_like_the_manifest_is_never_replaced(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / rundir.MANIFEST).write_text("my own notes")
    res = cli("run", PAPER, "--out", out, "--no-video", *IDEAL, cwd=tmp_path)
    assert res.returncode == 2 and "not a robots_nash manifest" in res.stderr
    assert (out / rundir.MANIFEST).read_text() == "my own notes"


@pytest.mark.parametrize("command, name", [
    (["compare", PAPER, "--schemes", "continuous", *IDEAL], "compare.md"),
    (["sweep", PAPER, "--grid", "rule.k=4,5", *IDEAL], "pareto.png"),
    (["bench", "--quick", "--sizes", "5", "--no-render"], "bench.json"),
])
@pytest.mark.slow
def test_every_command_refuses_a_users_file_in_the_way_before_it_runs(tmp_path, command, name):
    out = tmp_path / "out"
    out.mkdir()
    (out / name).write_text("the user's")
    res = cli(*command, "--out", out, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert f"{out / name} (not in the manifest)" in res.stderr and res.stdout == ""
    assert [p.name for p in out.iterdir()] == [name] and (out / name).read_text() == "the user's"
    res = cli(*command, "--out", out, "--overwrite", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (out / name).read_bytes() != b"the user's"


# ---- --set carries one value ----------------------------------------------------------------------
@pytest.mark.parametrize("value, says", [
    ('rule.k=7\n[communication]\nscheme = "continuous"', "rule.k: expected one TOML value"),
    ("rule.k=7\nalpha = 9", "rule.k: expected one TOML value"),
    ('name="abc', "name: expected a TOML value"),
    ("graph.edges=[[0, 1]", "graph.edges: expected a TOML value"),
])
@pytest.mark.slow
def test_a_set_value_that_smuggles_or_breaks_toml_is_refused(tmp_path, value, says):
    res = cli("run", PAPER, "--out", tmp_path / "out", "--no-video", *IDEAL, "--set", value, cwd=tmp_path)
    assert res.returncode == 2 and says in res.stderr and "(from --set)" not in res.stdout, res.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_bare_word_is_still_a_string(tmp_path):
    res = cli("show", PAPER, "--set", "name=My demo (v2)", "--set", "communication.scheme=periodic", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert 'name = "My demo (v2)"' in res.stdout and 'scheme = "periodic"' in res.stdout
