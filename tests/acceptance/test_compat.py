"""Compatibility: every scenario file of earlier releases, as it was, still loads, shows and runs.

The files are every distinct version of ``scenarios/*.toml`` in the project's history: read from
git at test time when the tree is a git checkout, together with the copies frozen in
``previous_scenarios/`` (named ``<commit>_<name>.toml``, the first commit that had that version),
so that the test also runs from an sdist. Each file goes through ``load_setup``, ``show``, a short
``run --no-video`` and the video's own up-front checks (``Setup.video_settings``: the frame, the
layout and the plan's size, without rendering) -- all in one subprocess.

No refusal is expected: a file that worked in an earlier release works now (a frame too small for
the panel layout draws another layout, with a note; see ``Setup.video_settings``).
"""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FROZEN = Path(__file__).with_name("previous_scenarios")
#: Simulated seconds of each short run (rounded up to whole periods / steps by the driver).
SHORT_S = 0.2

DRIVER = r"""
import contextlib, io, json, math, sys, tempfile, tomllib
from pathlib import Path
from robots_nash.app import cli
from robots_nash.app.config import load_setup

def main_rc(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()

for path in sys.argv[2:]:
    res = {"file": Path(path).name}
    data = tomllib.loads(Path(path).read_text())
    sim, com = data["simulation"], data.get("communication", {})
    dt = float(sim["dt_s"])
    want = max(float(sys.argv[1]), 2 * float(com.get("period_s") or 0.0))
    short = dt * math.ceil(want / dt - 1e-9)
    try:
        setup = load_setup(path)
        res["load"] = "ok"
        if setup.game.dim <= 2 and setup.scenario.output.video:
            res["video_settings"] = list(setup.video_settings())
    except Exception as exc:
        res["load"] = f"{type(exc).__name__}: {exc}"
    res["show"] = main_rc(["show", path])[0]
    with tempfile.TemporaryDirectory() as d:
        rc, out, err = main_rc(["run", path, "--no-video", "--set", f"simulation.duration_s={short!r}",
                                "--out", str(Path(d) / "out")])
        res["run"], res["run_stderr"] = rc, err[-2000:]
        res["summary"] = (Path(d) / "out" / "summary.json").is_file()
    print("RESULT " + json.dumps(res), flush=True)
"""


def _git_versions() -> dict[str, bytes]:
    """``{"<commit>_<name>.toml": text}`` of every distinct version of ``scenarios/*.toml`` in git
    history (the oldest commit holding each), or {} when this is not a git checkout."""
    git = shutil.which("git")
    if git is None or not (ROOT / ".git").exists():
        return {}
    run = lambda *a: subprocess.run([git, "-C", str(ROOT), *a], capture_output=True, check=True).stdout  # noqa: E731
    try:
        commits = run("log", "--reverse", "--format=%h", "--", "scenarios/").decode().split()
        first: dict[str, tuple[str, str]] = {}  # blob -> (commit, name)
        for c in commits:
            for line in run("ls-tree", c, "scenarios/").decode().splitlines():
                meta, path = line.split("\t", 1)
                blob = meta.split()[2]
                if path.endswith(".toml") and blob not in first:
                    first[blob] = (c, Path(path).stem)
        if not first:
            return {}
        batch = subprocess.run([git, "-C", str(ROOT), "cat-file", "--batch"], input="\n".join(first).encode() + b"\n",
                               capture_output=True, check=True).stdout
    except (subprocess.CalledProcessError, OSError):
        return {}
    out, pos = {}, 0
    for commit, stem in first.values():
        header_end = batch.index(b"\n", pos)
        size = int(batch[pos:header_end].split()[2])
        out[f"{commit}_{stem}.toml"] = batch[header_end + 1:header_end + 1 + size]
        pos = header_end + 1 + size + 1
    return out


def _versions(tmp_path: Path) -> list[Path]:
    files = {p.name: p for p in sorted(FROZEN.glob("*.toml"))}
    for name, text in _git_versions().items():
        if name not in files or files[name].read_bytes() != text:
            p = tmp_path / "history" / name
            p.parent.mkdir(exist_ok=True)
            p.write_bytes(text)
            files[name] = p
    return list(files.values())


def test_the_frozen_copies_are_the_versions_in_history():
    """Each frozen file is the version git holds under its name (when this is a git checkout)."""
    history = _git_versions()
    for p in FROZEN.glob("*.toml"):
        if history:
            assert history.get(p.name) == p.read_bytes(), p.name
    assert len(list(FROZEN.glob("*.toml"))) >= 20


@pytest.mark.slow  # about 24 short runs (three of a 1000-robot swarm) in one subprocess: minutes on 2 cores
def test_every_earlier_scenario_file_loads_shows_and_runs(tmp_path):
    files = _versions(tmp_path)
    assert files
    res = subprocess.run([sys.executable, "-c", DRIVER, str(SHORT_S), *map(str, files)], capture_output=True,
                         text=True, timeout=1800, cwd=tmp_path)
    results = [json.loads(line[len("RESULT "):]) for line in res.stdout.splitlines() if line.startswith("RESULT ")]
    assert len(results) == len(files), res.stderr[-3000:]
    failed = [r for r in results if r["load"] != "ok" or r["show"] != 0 or r["run"] != 0 or not r["summary"]]
    assert not failed, json.dumps(failed, indent=1)
    # the 640 x 480 files of the release before the panel layout draw a layout that fits, not a refusal
    small = [r for r in results if "video_settings" in r and r["video_settings"][1] is not None]
    assert all(r["video_settings"][0] in ("scene", "view") for r in small)
    assert any(r["file"] == "d62a348_coverage.toml" for r in small)
