"""The figure-quality layouts (robots_nash.render.panel), the stills and the CLI's progress on a terminal.

Checks read pixels of real rendered frames and compare them with positions projected by hand
(orthographic top camera: ``fovy`` metres span the view's height) and with the scene's palette.
Rendering tests are skipped only when gl_status() says there is no OpenGL context.
"""
from robots_nash.render.glbackend import choose_backend, gl_status

choose_backend()  # before anything imports mujoco

import fcntl  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
import pty  # noqa: E402
import re  # noqa: E402
import select  # noqa: E402
import struct  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import termios  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from guards import HANG_S  # noqa: E402
from PIL import Image  # noqa: E402

from robots_nash import graphs  # noqa: E402
from robots_nash.app.rundir import MANIFEST  # noqa: E402
from robots_nash.errors import ParameterError  # noqa: E402
from robots_nash.model.communication import DynamicEvent  # noqa: E402
from robots_nash.model.games import CoverageGame  # noqa: E402
from robots_nash.model.nash import solve_nash  # noqa: E402
from robots_nash.render.panel import CURSOR_RGB, frame_layout  # noqa: E402
from robots_nash.render.video import write_video  # noqa: E402
from robots_nash.sim.simulation import simulate  # noqa: E402

GL_OK, GL_REASON = gl_status()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_REASON}")
ROOT = Path(__file__).resolve().parents[2]
TARGETS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
W, H, FPS = 1280, 720, 10
WHITE = np.array([255.0, 255.0, 255.0])


@pytest.fixture(scope="module")
def run():
    """A 2 s coverage run of 4 robots (ideal plant, dynamic event-triggered) and its scene."""
    from robots_nash.physics.scene import build_scene

    x0 = np.array([[0.6, 0.0], [0.0, 0.6], [-0.6, 0.0], [0.0, -0.6]])
    game = CoverageGame(TARGETS, beta=0.5, gamma=1.0, kappa=0.2, x0=x0)
    ne = solve_nash(game).x
    rec = simulate(game, graphs.ring(4), k=4, alpha=5, scheme=DynamicEvent(), duration_s=2.0, dt_s=0.01,
                   nash_equilibrium=ne)
    assert rec.events.times_s.size > 10
    scene = build_scene(4, 2, ne_positions=ne, targets=TARGETS, arena_half_size_m=1.8)
    return rec, scene


@pytest.fixture(scope="module")
def panel_video(run, tmp_path_factory):
    rec, scene = run
    out = tmp_path_factory.mktemp("panel")
    res = write_video(rec, out / "panel.mp4", graph=graphs.ring(4), scene=scene, fps=FPS, width=W, height=H,
                      layout="panel", caption="Four robots\ncoverage game, N = 4, ring, event", stills=True)
    return res, iio.imread(out / "panel.mp4", plugin="FFMPEG", index=None)


def project_top(scene, xy: np.ndarray, view_w: int, view_h: int, top: int = 0) -> np.ndarray:
    """(col, row) of world points (m) in an orthographic top view: fovy = 2 * half metres = view_h pixels."""
    px = view_h / (2 * scene.arena_half_size_m)
    col = view_w / 2 + (xy[..., 0] - scene.arena_center_m[0]) * px
    row = top + view_h / 2 - (xy[..., 1] - scene.arena_center_m[1]) * px
    return np.stack([col, row], axis=-1)


def nearest_robot(pixel: np.ndarray, colors: np.ndarray) -> int:
    """Index of the palette colour whose chromaticity is closest to ``pixel``'s (lighting changes brightness)."""
    def chroma(c):
        c = np.asarray(c, float)
        return c / max(c.sum(), 1e-9)
    return int(np.argmin([np.linalg.norm(chroma(pixel) - chroma(255 * c[:3])) for c in colors]))


def cursor_column(frame: np.ndarray, x0: int, rows: slice) -> float:
    """Mean column of the cursor's red pixels right of ``x0`` in ``rows`` (H.264 and yuv420p wash the red
    out to pink: a tolerant match on "much more red than green and blue")."""
    sub = frame[rows, x0:].astype(float)
    assert CURSOR_RGB[0] - max(CURSOR_RGB[1:]) > 150
    red = sub[..., 0] - sub[..., 1:].max(axis=-1) > 50
    cols = np.nonzero(red.sum(axis=0) > 0.5 * red.shape[0])[0]
    assert cols.size, "no cursor found"
    return x0 + float(cols.mean())


# ---- geometry (no GL) ---------------------------------------------------------------------------
def test_frame_layouts():
    p = frame_layout("panel", 1280, 720)
    assert (p.view_x, p.view_y, p.view_w, p.view_h) == (0, 0, 720, 720)
    q = frame_layout("panel", 1920, 1080)
    assert (q.view_w, q.view_h) == (1080, 1080)
    s = frame_layout("scene", 1280, 720)
    assert s.view_y > 0 and s.view_y % 2 == 0 and s.view_y + s.view_h == 720 and s.view_w == 1280
    assert frame_layout("view", 640, 480).view_h == 480
    with pytest.raises(ParameterError, match="layout 'panel'"):
        frame_layout("panel", 640, 480)
    with pytest.raises(ParameterError, match="layout: expected one of panel, scene, view"):
        frame_layout("poster", 1280, 720)


def test_scenario_checks_the_frame_before_running(tmp_path):
    from robots_nash.app.config import ScenarioError, load_setup

    assert load_setup(ROOT / "scenarios" / "cournot_paper.toml").video_settings() == ("panel", None)
    # a frame too narrow for the panel draws the scene layout, with a note (files of earlier releases)
    layout, note = load_setup(ROOT / "scenarios" / "cournot_paper.toml", ["output.width=960"]).video_settings()
    assert layout == "scene" and "too small for layout 'panel'" in note
    with pytest.raises(ScenarioError, match="output.height: expected an even number of pixels"):
        load_setup(ROOT / "scenarios" / "cournot_paper.toml", ["output.height=721"]).video_settings()
    ok = load_setup(ROOT / "scenarios" / "cournot_paper.toml",
                    ["output.layout='scene'", "output.width=640", "output.height=480"])
    assert ok.scenario.output.width == 640


# ---- rendered frames -------------------------------------------------------------------------------
@needs_gl
def test_panel_frames_legend_plots_and_robots(run, panel_video):
    rec, scene = run
    res, frames = panel_video
    final = res["final_frame"].astype(float)
    assert frames.shape[1:] == (H, W, 3) and final.shape == (H, W, 3) and res["layout"] == "panel"
    assert len(frames) == res["frames"] == int(np.floor(2.0 * FPS)) + 1
    # the panel is not blank: ink in the top (caption + legend) and bottom (plots) halves
    panel = final[:, H:]
    ink = np.linalg.norm(panel - WHITE, axis=-1) > 60
    assert ink[: H // 3].mean() > 0.01 and ink[H // 2:].mean() > 0.03
    # the legend shows every robot's colour (its swatch), found by colour alone in the top third
    top = panel[: H // 3].reshape(-1, 3)
    for c in scene.colors:
        assert (np.linalg.norm(top - 255 * c[:3], axis=-1) < 30).sum() > 50, c
    # each robot's colour sits where its final position projects (square view of side H)
    xy = scene.world_positions(rec.positions[-1])[:, :2]
    for i, (col, row) in enumerate(project_top(scene, xy, H, H)):
        pix = final[int(row), int(col)]
        assert nearest_robot(pix, scene.colors) == i, (i, pix)
    # the view shows the floor, not the panel background, away from the robots
    assert np.linalg.norm(final[5, 5] - WHITE) > 10


@needs_gl
def test_cursor_moves_with_time(panel_video):
    res, frames = panel_video
    n = len(frames)
    rows = slice(int(0.40 * H), int(0.62 * H))  # through the error plot
    ks = [1, n // 2, n - 1]
    cols = [cursor_column(frames[k], H + 40, rows) for k in ks]
    assert cols[0] < cols[1] < cols[2]
    # linear in time: the middle frame's cursor is where t_k / T puts it between the others
    t = np.array(ks) / FPS
    expected = cols[0] + (cols[2] - cols[0]) * (t[1] - t[0]) / (t[2] - t[0])
    assert abs(cols[1] - expected) < 3.0
    # the error curve is drawn left of the cursor only: right of it the plot area is empty
    k = n // 2
    c = int(cols[1])
    band = frames[k, int(0.4 * H):int(0.62 * H)].astype(float)
    dark = np.linalg.norm(band - np.array([30.0, 30, 30]), axis=-1) < 60
    assert dark[:, H + 80:c - 3].sum() > 20 and dark[:, c + 4:W - 30].sum() < 10


@needs_gl
def test_poster_draws_the_paths(run, panel_video):
    rec, scene = run
    res, _ = panel_video
    final, poster = res["final_frame"].astype(float), res["poster_frame"].astype(float)
    assert poster.shape == final.shape
    assert np.abs(poster[:, H:] - final[:, H:]).max() < 1  # the panel is left alone
    start = project_top(scene, scene.world_positions(rec.positions[0])[:, :2], H, H)
    mid = project_top(scene, scene.world_positions(rec.positions[len(rec.times_s) // 3])[:, :2], H, H)
    for i in range(4):
        for col, row in (start[i], mid[i]):
            win = poster[int(row) - 6:int(row) + 7, int(col) - 6:int(col) + 7].reshape(-1, 3)
            dist = np.linalg.norm(win - 255 * scene.colors[i, :3], axis=-1)
            assert dist.min() < 60, (i, dist.min())


@needs_gl
def test_scene_layout_hud_strip_above_the_arena(run, tmp_path):
    rec, scene = run
    res = write_video(rec, tmp_path / "scene.mp4", scene=scene, fps=5, width=960, height=540, layout="scene",
                      caption="strip", stills=True)
    final = res["final_frame"].astype(float)
    lay = frame_layout("scene", 960, 540)
    strip = final[:lay.view_y]
    assert (np.linalg.norm(strip - WHITE, axis=-1) > 80).sum() > 200  # the HUD text
    xy = scene.world_positions(rec.positions[-1])[:, :2]
    for i, (col, row) in enumerate(project_top(scene, xy, lay.view_w, lay.view_h, top=lay.view_y)):
        assert nearest_robot(final[int(row), int(col)], scene.colors) == i


@pytest.mark.slow
@needs_gl
def test_labels_legible_at_1080(run, tmp_path):
    """At 1920 x 1080 the number beside a robot is a dark glyph about 20 px high (scaled with the frame)."""
    rec, scene = run
    res = write_video(rec, tmp_path / "big.mp4", scene=scene, fps=2, width=1920, height=1080, layout="panel",
                      stills=True, trail_s=0.0, flash_s=0.0)
    final = res["final_frame"].astype(float)
    assert final.shape == (1080, 1920, 3)
    xy = scene.world_positions(rec.positions[-1])[:, :2]
    r_px = scene.robot_radius_m * 1080 / (2 * scene.arena_half_size_m)
    for col, row in project_top(scene, xy, 1080, 1080):
        box = final[int(row - r_px - 45):int(row - 0.5 * r_px), int(col + 0.5 * r_px):int(col + r_px + 45)]
        dark_rows = np.nonzero((box.max(axis=-1) < 90).any(axis=1))[0]
        assert dark_rows.size and 12 <= np.ptp(dark_rows) + 1 <= 40, dark_rows


# ---- the CLI: stills next to the video, progress on a terminal ------------------------------------------
COVERAGE = ROOT / "scenarios" / "coverage.toml"


@pytest.mark.slow
@needs_gl
def test_run_writes_final_and_poster(tmp_path, capsys):
    """In-process ``run`` (stdout is no terminal here: no bar): the stills next to the video, the
    summary printed before the video line."""
    from robots_nash.app import cli

    out = tmp_path / "r"
    code = cli.main(["run", str(COVERAGE), "--out", str(out), "--set", "simulation.plant='ideal'",
                     "--set", "simulation.duration_s=1", "--set", "output.fps=6"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    for name in ("final.png", "poster.png"):
        img = np.asarray(Image.open(out / name).convert("RGB"))
        assert img.shape == (720, 1280, 3)
    assert not any(p.name.startswith(".") and p.name != MANIFEST for p in out.iterdir())  # no temporary file left
    lines = captured.out.splitlines()
    assert lines.index(f"  outputs: {out}/") < lines.index(f"  video: {out / 'video.mp4'}")
    assert f"  still: {out / 'poster.png'}" in lines
    assert "\x1b[" not in captured.out + captured.err and "frames" not in captured.err  # no bar
    final = np.asarray(Image.open(out / "final.png").convert("RGB")).astype(float)
    last = iio.imread(out / "video.mp4", plugin="FFMPEG", index=None)[-1].astype(float)
    assert np.abs(final - last).mean() < 4  # the last frame of the video (H.264 noise only)
    poster = np.asarray(Image.open(out / "poster.png").convert("RGB")).astype(float)
    assert np.abs(poster[:, :720] - final[:, :720]).max() > 100 and np.abs(poster[:, 720:] - final[:, 720:]).max() < 1


def run_in_pty(args: list[str], timeout: float = 240) -> tuple[int, str]:
    """Run ``args`` with stdin, stdout and stderr on a fresh 120 x 30 pseudo-terminal; (exit code, output)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))
    env = dict(os.environ, TERM="xterm-256color", COLUMNS="120", LINES="30")
    proc = subprocess.Popen(args, stdin=slave, stdout=slave, stderr=slave, env=env, cwd=ROOT, close_fds=True)
    os.close(slave)
    buf, t0 = io.BytesIO(), time.monotonic()
    try:
        while time.monotonic() - t0 < timeout:
            ready, _, _ = select.select([master], [], [], 1.0)
            if not ready:
                if proc.poll() is not None:
                    break
                continue
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            buf.write(chunk)
    finally:
        os.close(master)
        code = proc.wait(timeout=HANG_S)
    return code, buf.getvalue().decode("utf-8", "replace")


@pytest.mark.slow
@needs_gl
def test_progress_bars_on_a_terminal(tmp_path):
    """On a terminal: the simulation's bar, then the export's (frames done / total, fps, time left),
    then the summary, once every output is committed."""
    from robots_nash.app.cli import LONG_RUN_STEPS

    duration = LONG_RUN_STEPS * 0.01  # coverage.toml: dt_s = 0.01, speed 2
    code, raw = run_in_pty([sys.executable, "-m", "robots_nash", "run", str(COVERAGE), "--out", str(tmp_path / "t"),
                            "--set", "simulation.plant='ideal'", "--set", f"simulation.duration_s={duration:g}",
                            "--set", "output.fps=1"])
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", raw)  # the terminal's escape sequences out
    assert code == 0, text[-2000:]
    assert "\x1b[" in raw  # rich drew on the terminal
    assert re.search(r"simulating.*\d+%", text)  # the simulation's bar
    n = int(np.floor(duration * 1 / 2.0)) + 1  # fps 1, speed 2
    summary = text.index("final error")
    frames = [m.start() for m in re.finditer(rf"\b\d+/{n} frames", text)]
    assert frames, text[-2000:]
    assert summary > max(frames)  # the results are printed once every output is committed, video included
    assert re.search(r"\d+\.\d fps", text) and re.search(r"\d:\d\d:\d\d", text)  # rate and time left
    assert text.index("video: ") > summary
