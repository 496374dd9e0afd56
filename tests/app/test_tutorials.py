"""The tutorials (docs/tutorials/*.md) run as written, at short horizons.

Convention of the pages' fenced blocks: a block with ``title="FILE"`` is written to FILE; an untitled
```` ```python ```` block is executed (the page's blocks share one namespace, in order); each ``$ ``
line of a ```` ```console ```` block is run as a command (``robots-nash`` is ``python -m
robots_nash``) and must exit 0; ```` ```bash ```` blocks are shown only (they need a display or a
cluster). Every page runs in a fresh directory that sees the repository's ``scenarios/``.
"""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from guards import HANG_S

from robots_nash.app.cli import build_parser
from robots_nash.model.registry import GAMES

ROOT = Path(__file__).resolve().parents[2]
TUTORIALS = ROOT / "docs" / "tutorials"
BLOCK = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```", re.M | re.S)


def blocks(page: str) -> list[tuple[str, str | None, str]]:
    """``(language, title or None, body)`` of every fenced block of ``docs/tutorials/<page>``."""
    text = (TUTORIALS / page).read_text(encoding="utf-8")
    out = []
    for lang, attrs, body in BLOCK.findall(text):
        title = re.search(r'title="([^"]+)"', attrs)
        out.append((lang, title.group(1) if title else None, body))
    return out


def shorten(body: str, lang: str, duration_s: float | None) -> str:
    """The block with every horizon set to ``duration_s`` (None: as written)."""
    if duration_s is None:
        return body
    if lang == "console":
        return re.sub(r"duration_s=[0-9.]+", f"duration_s={duration_s:g}", body)
    return re.sub(r"duration_s(\"?)(\s*[=:]\s*)[0-9.]+", rf"duration_s\g<1>\g<2>{duration_s:g}", body)


def run_page(page: str, where: Path, monkeypatch, duration_s: float | None = None) -> dict:
    """Run every block of ``page`` in ``where``; returns the Python blocks' namespace."""
    (where / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(where)
    monkeypatch.syspath_prepend(str(where))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(where)]), MUJOCO_GL="egl")
    namespace: dict = {"__name__": "tutorial"}
    for n, (lang, title, body) in enumerate(blocks(page)):
        body = shorten(body, lang, duration_s)
        if title is not None:
            (where / title).write_text(body, encoding="utf-8")
        elif lang == "python":
            exec(compile(body, f"{page} block {n}", "exec"), namespace)
        elif lang == "console":
            for line in body.splitlines():
                if not line.startswith("$ "):
                    continue
                argv = shlex.split(line[2:])
                argv = ([sys.executable, "-m", "robots_nash", *argv[1:]] if argv[0] == "robots-nash"
                        else [sys.executable, *argv[1:]] if argv[0] == "python" else argv)
                done = subprocess.run(argv, cwd=where, env=env, capture_output=True, text=True, timeout=HANG_S)
                assert done.returncode == 0, f"{page}: {line}\n{done.stderr[-2000:]}"
    return namespace


def test_every_tutorial_is_in_the_index_and_has_runnable_blocks():
    index = (TUTORIALS / "index.md").read_text(encoding="utf-8")
    pages = sorted(p.name for p in TUTORIALS.glob("*.md") if p.name != "index.md")
    assert len(pages) == 6
    for page in pages:
        assert f"({page})" in index, page
        assert blocks(page), page


@pytest.mark.slow
def test_own_game_from_its_formula_to_a_video(tmp_path, monkeypatch):
    try:
        ns = run_page("own-game.md", tmp_path, monkeypatch, duration_s=2)
    finally:
        GAMES.unregister("gather")
        sys.modules.pop("mygame", None)
    video = tmp_path / "runs" / "gather" / "video.mp4"
    assert video.stat().st_size > 10_000
    # the NE the page derives by hand: h_i / (1 + kappa (1 - 1/N)) on a circle of 2 m, kappa = 2, N = 4
    assert abs(abs(ns["setup"].nash.x).max() - 2 / 2.5) < 1e-6


@pytest.mark.slow
def test_own_graph_and_radio_range(tmp_path, monkeypatch):
    ns = run_page("own-graph.md", tmp_path, monkeypatch, duration_s=3)
    assert 0 < ns["house"].lambda2 < ns["house"].lambda_max
    assert ns["graph"]["graph_changes"] >= 0
    assert (tmp_path / "runs" / "house" / "summary.json").exists()


def test_stepping_a_simulation(tmp_path, monkeypatch):
    ns = run_page("stepping.md", tmp_path, monkeypatch)
    assert ns["sim"].finished
    assert ns["rec"].final_error < ns["before"] + 5.0  # the push was undone by the rule


def test_a_pettingzoo_policy(tmp_path, monkeypatch):
    pytest.importorskip("pettingzoo")
    ns = run_page("pettingzoo-policy.md", tmp_path, monkeypatch)
    assert not ns["env"].agents  # both episodes ran to their end


def test_the_viewer_tutorials_keys_and_options_exist():
    from robots_nash.app.watch import key_help

    keys = dict(key_help())
    text = (TUTORIALS / "viewer.md").read_text(encoding="utf-8")
    table = re.findall(r"^\| `([^`]+)` \|", text, re.M)
    assert table, "the key table"
    for key in table:
        assert key in keys, f"viewer.md documents key {key!r}; the viewer has {sorted(keys)}"
    watch = next(a for a in build_parser()._actions if a.dest == "command").choices["watch"]
    flags = {s for a in watch._actions for s in a.option_strings}
    used = set(re.findall(r"(--[a-z][a-z-]+)", " ".join(b for lang, _, b in blocks("viewer.md") if lang == "bash")))
    used -= {"--help"}
    assert used and used <= flags, used - flags


@pytest.mark.slow
def test_a_sweep_on_local_dask_and_ray(tmp_path, monkeypatch):
    pytest.importorskip("dask.distributed")
    pytest.importorskip("ray")
    ns = run_page("sweep.md", tmp_path, monkeypatch, duration_s=2)
    rows = ns["rows"]
    assert rows["local"] == rows["dask"] == rows["ray"]
