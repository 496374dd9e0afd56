"""Off-screen video export (robots_nash.render.video) and the GL backend choice (robots_nash.render.glbackend).

Rendering tests need an OpenGL context; they are skipped only when gl_status() says there is
none (they run with EGL on the project machines).
"""
from robots_nash.render.glbackend import backend_problem, choose_backend, gl_status, library_loadable

choose_backend()  # before anything imports mujoco

import json  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import textwrap  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import imageio_ffmpeg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from guards import HANG_S  # noqa: E402

from robots_nash import graphs  # noqa: E402
from robots_nash.errors import ParameterError, RobotsNashError  # noqa: E402
from robots_nash.model.communication import Continuous, DynamicEvent  # noqa: E402
from robots_nash.model.games import CournotGame, CoverageGame  # noqa: E402
from robots_nash.model.nash import solve_nash  # noqa: E402
from robots_nash.render import encode, frames, video  # noqa: E402
from robots_nash.render.video import VideoUnavailable, benchmark_render, write_video  # noqa: E402
from robots_nash.sim.record import EventLog, RunRecord  # noqa: E402
from robots_nash.sim.simulation import simulate  # noqa: E402

GL_OK, GL_REASON = gl_status()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_REASON}")
# When another test module imported mujoco before this one without MUJOCO_GL (pytest
# collects every module first), MuJoCo is stuck with GLFW here; a fresh process with the
# backend choose_backend() picks still renders: test_rendering_in_a_fresh_process runs this
# file there.
_FRESH = None if GL_OK else choose_backend(dict(os.environ))
FRESH_BACKEND = _FRESH if _FRESH and backend_problem({"MUJOCO_GL": _FRESH}) is None else None
ROOT = Path(__file__).resolve().parents[2]
W, H, FPS = 320, 240, 10
TARGETS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


@pytest.fixture(scope="module")
def coverage():
    """A 2 s coverage run (ideal plant, dynamic event-triggered): record, graph, NE."""
    x0 = np.array([[0.1, 0.0], [0.0, 0.1], [-0.1, 0.0], [0.0, -0.1]])
    game = CoverageGame(TARGETS, beta=0.5, gamma=1.0, kappa=0.2, x0=x0)
    graph = graphs.ring(4)
    ne = solve_nash(game).x
    rec = simulate(game, graph, k=4, alpha=5, scheme=DynamicEvent(), duration_s=2.0,
                   dt_s=0.01, nash_equilibrium=ne)
    assert rec.events.times_s.size > 0
    return rec, graph, ne


@pytest.fixture(scope="module")
def coverage_video(coverage, tmp_path_factory):
    rec, graph, _ = coverage
    out = tmp_path_factory.mktemp("cov")
    calls = []
    res = write_video(rec, out / "video.mp4", graph=graph, scene_kwargs={"targets": TARGETS},
                      fps=FPS, width=W, height=H, gif_path=out / "video.gif",
                      progress=lambda k, n: calls.append((k, n)))
    return res, out, calls


def stationary_record(events: EventLog | None = None, T: float = 2.0) -> RunRecord:
    """Four robots that never move; optional broadcast log."""
    t = np.linspace(0.0, T, int(round(T / 0.01)) + 1)
    x = np.broadcast_to(TARGETS * 0.5, (t.size, 4, 2)).copy()
    events = events or EventLog(4, np.zeros(0, int), np.zeros(0), 0.01, n_steps=t.size - 1)
    return RunRecord(times_s=t, positions=x, velocities=np.zeros_like(x),
                     errors=np.full(t.size, 0.5), estimates=np.zeros((1, 4, 4, 2)),
                     estimate_times_s=np.zeros(1), final_estimates=np.zeros((4, 4, 2)),
                     events=events, nash_equilibrium=TARGETS, dt_s=0.01)


def read_meta(path: Path) -> dict:
    """Codec, pixel format, size and frame rate of the video stream of ``path`` (ffprobe-like)."""
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    gen.close()
    return meta


def read_mp4(path: Path) -> np.ndarray:
    """Every frame of an MP4, (n, H, W, 3) uint8, through imageio's ffmpeg plugin."""
    return iio.imread(path, plugin="FFMPEG", index=None)


def read_gif(path: Path) -> tuple[np.ndarray, dict]:
    """(frames (n, H, W, 3), metadata of frame 0) of a GIF."""
    frames = iio.imread(path, plugin="pillow", index=None, mode="RGB")
    return frames, iio.immeta(path, plugin="pillow", index=0)


def no_context_env(tmp_path: Path, backend: str) -> dict:
    """``import mujoco`` works, no context can be made: ``backend``'s library is hidden by
    empty files of every name PyOpenGL and ctypes try, first on LD_LIBRARY_PATH (glibc stops
    at the first file of a name), also on a machine that has the library."""
    hide = tmp_path / "hidden_libs"
    hide.mkdir(exist_ok=True)
    lib = {"egl": "EGL", "osmesa": "OSMesa"}[backend]
    for suffix in ["", *(f".{i}" for i in range(10))]:
        (hide / f"lib{lib}.so{suffix}").touch()
    path = os.pathsep.join(p for p in (str(hide), os.environ.get("LD_LIBRARY_PATH")) if p)
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    return env | {"MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend, "LD_LIBRARY_PATH": path}


# ---- glbackend ------------------------------------------------------------------------------
def test_choose_backend_respects_user_and_detects_libraries():
    env = {"MUJOCO_GL": " OSMesa "}
    assert choose_backend(env) == "osmesa" and env["MUJOCO_GL"] == " OSMesa "  # untouched
    env = {}
    got = choose_backend(env)
    if library_loadable("egl"):
        assert got == "egl" and env["MUJOCO_GL"] == "egl"
    elif library_loadable("osmesa"):
        assert got == "osmesa" and env["MUJOCO_GL"] == "osmesa"
    else:
        assert got is None and "MUJOCO_GL" not in env
    env = {"PYOPENGL_PLATFORM": "osmesa"}  # MuJoCo refuses a mismatch: only osmesa qualifies
    assert choose_backend(env) == ("osmesa" if library_loadable("osmesa") else None)


def test_backend_problem_predicts_missing_contexts():
    assert "not a valid value" in backend_problem({"MUJOCO_GL": "bogus"})
    assert "import mujoco" in backend_problem({"MUJOCO_GL": "bogus"})
    assert "disables" in backend_problem({"MUJOCO_GL": "off"})
    for name, lib in (("egl", "libEGL"), ("osmesa", "libOSMesa")):
        problem = backend_problem({"MUJOCO_GL": name})
        assert (problem is None) == library_loadable(name)
        if problem:
            assert lib in problem and "no OpenGL context" in problem
    if library_loadable("egl"):
        assert "PYOPENGL_PLATFORM" in backend_problem({"MUJOCO_GL": "egl",
                                                       "PYOPENGL_PLATFORM": "osmesa"})


@pytest.mark.slow
def test_core_and_video_import_without_gl():
    code = ("import sys, robots_nash.render.video, robots_nash.render.glbackend, robots_nash.sim.simulation, "
            "robots_nash.app.cli; print('mujoco' in sys.modules)")
    env = dict(os.environ, MUJOCO_GL="bogus")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=HANG_S)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_no_gl_raises_video_unavailable_in_subprocess(tmp_path, backend):
    """``import mujoco`` works (PyOpenGL 4) but the backend's library is hidden: the physics
    runs, the video raises VideoUnavailable naming MUJOCO_GL, nothing is written."""
    env = no_context_env(tmp_path, backend)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code = textwrap.dedent(f"""
        import json
        import mujoco
        from robots_nash.render.glbackend import gl_status
        from robots_nash.physics.scene import build_scene
        from robots_nash.render.bench import synthetic_record
        from robots_nash.render.video import VideoUnavailable, write_video
        scene = build_scene(3, 2)
        data = mujoco.MjData(scene.model)
        mujoco.mj_step(scene.model, data)  # physics needs no GL
        rec = synthetic_record(3, 0.5)
        try:
            write_video(rec, {str(out_dir / 'v.mp4')!r}, fps=10, width=64, height=48)
            out = {{"raised": False}}
        except VideoUnavailable as exc:
            out = {{"raised": True, "msg": str(exc)}}
        out["status"] = gl_status()
        print(json.dumps(out))
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=HANG_S)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["raised"], out
    assert out["msg"].startswith("no OpenGL context") and f"MUJOCO_GL={backend}" in out["msg"]
    assert out["status"][0] is False and out["status"][1] == out["msg"]
    assert list(out_dir.iterdir()) == []  # nothing written, not even a temp file


def test_no_context_raises_video_unavailable(monkeypatch, tmp_path):
    from robots_nash.render import glbackend

    monkeypatch.setattr(glbackend, "_status", glbackend._status)  # restored afterwards
    rec = stationary_record(T=0.5)
    # gl_status says no: nothing is tried (a second failed context can abort the process)
    monkeypatch.setattr(glbackend, "gl_status",
                        lambda refresh=False: (False, "no OpenGL context: install libegl1"))
    with pytest.raises(VideoUnavailable, match="install libegl1") as info:
        write_video(rec, tmp_path / "v.mp4", fps=10, width=64, height=48)
    assert isinstance(info.value, RobotsNashError)

    # gl_status says yes but the real context fails: reported, and remembered
    def no_context(*args, **kwargs):
        raise ImportError("Cannot initialize a EGL device display")

    monkeypatch.setattr(glbackend, "gl_status", lambda refresh=False: (True, "fine"))
    monkeypatch.setattr(frames, "Offscreen", no_context)
    with pytest.raises(VideoUnavailable, match="EGL device display"):
        write_video(rec, tmp_path / "v.mp4", fps=10, width=64, height=48)
    assert glbackend._status[0] is False and "EGL device display" in glbackend._status[1]
    assert list(tmp_path.iterdir()) == []


# ---- validation (no GL needed) ------------------------------------------------------------
@pytest.mark.parametrize("w, h, match", [(321, 240, "width: expected an even"),
                                         (320, 241, "height: expected an even"),
                                         (8, 240, ">= 16"),
                                         (1922, 720, "<= 1920 pixels"),
                                         (1280, 1082, "<= 1080 pixels")])
def test_bad_sizes(tmp_path, w, h, match):
    with pytest.raises(ParameterError, match=match):
        write_video(stationary_record(T=0.2), tmp_path / "v.mp4", width=w, height=h)
    assert list(tmp_path.iterdir()) == []


def test_bad_rates(tmp_path):
    rec = stationary_record(T=0.2)
    for kwargs in ({"fps": 0}, {"speed": -1.0}, {"trail_s": float("nan")}, {"camera": "side"}):
        with pytest.raises(ParameterError):
            write_video(rec, tmp_path / "v.mp4", width=64, height=48, **kwargs)
    assert list(tmp_path.iterdir()) == []


# ---- rendering ----------------------------------------------------------------------------------
@needs_gl
def test_mp4_frames_size_codec(coverage_video):
    res, out, calls = coverage_video
    n = int(np.floor(2.0 * FPS / 1.0)) + 1
    assert res["frames"] == n and (res["width"], res["height"]) == (W, H)
    assert res["path"] == str(out / "video.mp4") and os.fspath(res) == res["path"]
    assert res["seconds_of_simulation"] == pytest.approx(2.0) and res["render_fps"] > 0
    meta = read_meta(out / "video.mp4")
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert tuple(meta["size"]) == (W, H) and meta["fps"] == pytest.approx(FPS)
    frames = read_mp4(out / "video.mp4")
    assert frames.shape == (n, H, W, 3)
    assert calls[-1] == (n, n) and len(calls) <= 101
    assert sorted(p.name for p in out.iterdir()) == ["video.gif", "video.mp4"]  # no temp files


@needs_gl
def test_gif_written(coverage_video):
    res, out, _ = coverage_video
    gif, meta = read_gif(out / "video.gif")
    assert gif.shape == (res["gif_frames"], H, W, 3) and res["gif_frames"] == res["frames"]
    assert meta["duration"] == 100 and meta["loop"] == 0  # 10 fps, loops forever
    # same orientation and picture as the MP4 (rows arrive bottom-up: both writers flip)
    mp4 = read_mp4(out / "video.mp4").astype(float)
    diff = np.abs(gif.astype(float) - mp4).mean(axis=(1, 2, 3))
    assert diff.max() < 6.0, diff.max()
    assert np.abs(gif[0, ::-1].astype(float) - mp4[0]).mean() > 3 * diff[0]


@needs_gl
def test_same_frames_give_byte_identical_files(coverage, tmp_path):
    """Deterministic output: libx264 runs a fixed number of threads (its bytes depend on the
    thread count), ultrafast, crf 23 (its settings are in the stream's SEI); the GIF too."""
    rec, graph, _ = coverage
    for name in ("a", "b"):
        write_video(rec, tmp_path / f"{name}.mp4", graph=graph, fps=FPS, width=W, height=H,
                    gif_path=tmp_path / f"{name}.gif")
    for ext in ("mp4", "gif"):
        assert (tmp_path / f"a.{ext}").read_bytes() == (tmp_path / f"b.{ext}").read_bytes()
    sei = (tmp_path / "a.mp4").read_bytes()
    assert b"x264 - core" in sei and b"cabac=0 " in sei  # ultrafast: no CABAC
    assert f"threads={video.X264_THREADS} ".encode() in sei
    assert b"crf=23.0" in sei


@needs_gl
def test_gif_is_scaled_and_flipped_like_the_mp4(tmp_path):
    """A 640 x 480 video gets a 480 x 360 GIF of the same picture."""
    rec = stationary_record(T=0.3)
    res = write_video(rec, tmp_path / "v.mp4", fps=FPS, width=640, height=480,
                      gif_path=tmp_path / "v.gif")
    gif, _ = read_gif(tmp_path / "v.gif")
    assert gif.shape == (res["gif_frames"], 360, 480, 3) and res["gif_frames"] == 4
    mp4 = read_mp4(tmp_path / "v.mp4")[0].astype(float)
    small = mp4.reshape(120, 4, 160, 4, 3).mean(axis=(1, 3))  # 4x4 blocks of both: 160 x 120
    gif_small = gif[0].astype(float).reshape(120, 3, 160, 3, 3).mean(axis=(1, 3))
    assert np.abs(gif_small - small).mean() < 4.0
    assert np.abs(gif_small[::-1] - small).mean() > 10.0


@needs_gl
def test_encoding_runs_in_the_writer_thread(monkeypatch, tmp_path):
    """Encoding overlaps rendering: the render thread only queues frames."""
    import threading

    threads = set()
    write = encode.Mp4Sink.write

    def spy(self, frame):
        threads.add(threading.current_thread().name)
        write(self, frame)

    monkeypatch.setattr(encode.Mp4Sink, "write", spy)
    write_video(stationary_record(T=0.3), tmp_path / "v.mp4", fps=FPS, width=64, height=48)
    assert threads == {"robots_nash-video-writer"}


@needs_gl
def test_missing_imageio_ffmpeg_is_video_unavailable(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # `import` raises ImportError
    with pytest.raises(VideoUnavailable, match="pip install imageio-ffmpeg"):
        write_video(stationary_record(T=0.2), tmp_path / "v.mp4", fps=FPS, width=64, height=48)
    assert list(tmp_path.iterdir()) == []


def changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    """Pixels that changed by more than H.264 noise (which stays below ~20 levels here)."""
    return int((np.abs(a.astype(float) - b.astype(float)).max(axis=-1) > 40).sum())


@needs_gl
def test_frames_differ_when_robots_move(coverage_video, tmp_path):
    _, out, _ = coverage_video
    moving = read_mp4(out / "video.mp4")
    assert changed_pixels(moving[-1], moving[0]) > 300
    assert all(changed_pixels(moving[k + 1], moving[k]) > 20 for k in range(5))
    write_video(stationary_record(), tmp_path / "still.mp4", fps=FPS, width=W, height=H)
    still = read_mp4(tmp_path / "still.mp4")
    # only the text box (the time) changes: nothing below it
    below = slice(H // 2, H)
    assert changed_pixels(still[-1, below], still[1, below]) <= 2
    assert changed_pixels(still[-1], still[1]) < 0.1 * changed_pixels(moving[-1], moving[0])


@needs_gl
def test_flash_visible_at_broadcast(tmp_path):
    from robots_nash.physics.scene import build_scene

    events = EventLog(4, np.array([0]), np.array([1.0]), 0.01, n_steps=200)
    rec = stationary_record(events)
    scene = build_scene(4, 2, ne_positions=TARGETS, arena_half_size_m=1.6)
    write_video(rec, tmp_path / "flash.mp4", scene=scene, fps=FPS, width=W, height=H,
                flash_s=0.2)
    frames = read_mp4(tmp_path / "flash.mp4").astype(float)
    # pixel of robot 0 in the orthographic top view
    px = H / (2 * scene.arena_half_size_m)
    xy = scene.world_positions(rec.positions[0])[0, :2]
    col = W / 2 + (xy[0] - scene.arena_center_m[0]) * px
    row = H / 2 - (xy[1] - scene.arena_center_m[1]) * px
    rr, cc = np.mgrid[0:H, 0:W]
    dist = np.hypot(rr - row, cc - col) / (scene.robot_radius_m * px)
    ring = (dist > 1.15) & (dist < 1.6)  # just outside the robot, inside the halo
    k = int(round(1.0 * FPS))  # the broadcast frame

    def change(a, b):
        return np.abs(frames[a][ring] - frames[b][ring]).mean()

    flash, before, after = change(k, k - 3), change(k - 3, k - 5), change(k + 5, k - 5)
    assert flash > 20.0 and flash > 5 * max(before, after), (flash, before, after)
    assert before < 5.0 and after < 5.0, (before, after)  # H.264 noise only
    # the other robots do not flash
    xy1 = scene.world_positions(rec.positions[0])[2, :2]
    d1 = np.hypot(rr - (H / 2 - (xy1[1] - scene.arena_center_m[1]) * px),
                  cc - (W / 2 + (xy1[0] - scene.arena_center_m[0]) * px)) / (
        scene.robot_radius_m * px)
    other = (d1 > 1.15) & (d1 < 1.6)
    assert np.abs(frames[k][other] - frames[k - 3][other]).mean() < 5.0


@needs_gl
def test_cli_contract_gif_only_and_cournot_continuous(tmp_path):
    """The CLI's call (plant_options, ne_positions, path suffix picks the format) on the
    1-D Cournot scene with the continuous scheme (steady glow, no flashes)."""
    game = CournotGame.paper()
    ne = solve_nash(game).x
    rec = simulate(game, graphs.ring(5), k=4, alpha=5, scheme=Continuous(), duration_s=1.0,
                   dt_s=0.01, nash_equilibrium=ne)
    res = write_video(rec, tmp_path / "video.gif", plant_options=SimpleNamespace(scale=0.1),
                      fps=20, speed=2.0, width=160, height=120, camera="persp",
                      ne_positions=ne, graph=graphs.ring(5))
    assert Path(res) == tmp_path / "video.gif" and res["path"] is None
    assert res["frames"] == int(np.floor(1.0 * 20 / 2.0)) + 1
    gif, meta = read_gif(tmp_path / "video.gif")
    assert len(gif) == res["gif_frames"] == 6  # every 2nd of 11 frames (10 per s)
    assert meta["duration"] == 100
    assert [p.name for p in tmp_path.iterdir()] == ["video.gif"]


@needs_gl
def test_interrupted_export_leaves_old_file(tmp_path):
    target = tmp_path / "video.mp4"
    target.write_bytes(b"old")

    class Stop(Exception):
        pass

    def stop(k, n):
        if k >= 3:
            raise Stop

    with pytest.raises(Stop):
        write_video(stationary_record(), target, fps=50, width=64, height=48, progress=stop)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["video.mp4"]


def test_overlay_ribbons_join_their_end_points_and_hidden_geoms_are_skipped():
    """Overlay geoms through mjv_addGeoms: each ribbon spans exactly its two points (its box's
    x axis, rotated by MuJoCo's own kinematics, from centre -/+ half-length), its colour is the
    robot's (divided by the light a face gets from above), and alpha-0 geoms are not added."""
    import mujoco

    from robots_nash.physics.scene import build_scene
    from robots_nash.render.overlay import EDGE_WIDTH, TRAIL_WIDTH, Overlay, OverlayFrame, top_light_gain

    scene = build_scene(3, 2)
    ov = Overlay(scene, [(0, 1), (1, 0), (2, 2)], trail_points=2, trail_sim_s=1.0, line_m=0.01)
    assert len(ov.edges) == 1 and ov.capacity == 1 + 3 * 2 + 3  # duplicate and self-loop dropped
    z = scene.z_m
    robots = np.array([[0.0, 0, z], [0.3, 0.4, z], [-0.2, 0.1, z]])
    trail = np.stack([robots - [0.2, 0, 0], robots - [0.1, 0.05, 0]], axis=1)  # (N, M = 2, 3)
    frame = OverlayFrame(t=1.0, robots=robots, trail=trail, trail_t=np.array([0.6, 0.8]),
                         flash=np.array([0.0, 1.0, 0.0]))
    scn = mujoco.MjvScene(scene.model, maxgeom=50)
    scn.ngeom = 0
    added = ov.draw(scn, frame)
    # 1 edge + 3 x 2 trail ribbons + 1 flash (robots 0 and 2 do not flash)
    assert added == scn.ngeom == 8
    d = ov.data
    gain = top_light_gain(scene.model)

    def ends(k):
        x_axis = d.geom_xmat[k].reshape(3, 3)[:, 0]
        half = ov.model.geom_size[k, 0] - ov.model.geom_size[k, 1]  # minus the half-width overhang
        return d.geom_xpos[k] - half * x_axis, d.geom_xpos[k] + half * x_axis

    a, b = ends(0)
    np.testing.assert_allclose([a, b], [robots[0], robots[1]], atol=1e-12)
    assert ov.model.geom_size[0, 1] == pytest.approx(EDGE_WIDTH * 0.01 / 2)
    for i in range(3):
        k = ov.slices["trail"].start + 2 * i
        np.testing.assert_allclose(ends(k), [trail[i, 0], trail[i, 1]], atol=1e-12)
        np.testing.assert_allclose(ends(k + 1), [trail[i, 1], robots[i]], atol=1e-12)
        assert ov.model.geom_size[k, 1] == pytest.approx(TRAIL_WIDTH * 0.01 / 2)
        np.testing.assert_allclose(ov.model.geom_rgba[k, :3] * gain, scene.colors[i, :3], atol=1e-6)
    # what reached the scene is what the overlay model holds (poses from MuJoCo's kinematics)
    visible = np.flatnonzero(ov.model.geom_rgba[:, 3] > 0)
    assert visible.size == 8
    for slot, k in enumerate(visible):
        g = scn.geoms[slot]
        np.testing.assert_allclose(g.pos, d.geom_xpos[k], atol=1e-6)
        np.testing.assert_allclose(g.rgba, ov.model.geom_rgba[k], atol=1e-6)
    # the ribbon older than the trail window disappears; a flash-free frame adds no flash
    late = frame._replace(t=1.7, flash=np.zeros(3))
    scn.ngeom = 0
    assert ov.draw(scn, late) == 1 + 3  # the edge and the three ribbons to the robots


def test_no_ctypes_in_the_package():
    """MuJoCo through its public Python API: no ctypes anywhere in robots_nash/."""
    import re

    use = re.compile(r"^\s*(import|from)\s+ctypes\b|\bctypes\.|__array_interface__|from_address", re.M)
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "robots_nash").rglob("*.py")
                 if use.search(p.read_text(encoding="utf-8"))]
    assert offenders == []


@needs_gl
def test_benchmark_render_positive():
    res = benchmark_render(n_agents=3, width=160, height=120, frames=15)
    assert res["bare_fps"] > 0 and res["export_fps"] > 0 and res["ratio"] > 0
    assert res["frames"] == 15 and res["export_total_fps"] > 0


@pytest.mark.skipif(GL_OK or FRESH_BACKEND is None,
                    reason="rendering runs in this process" if GL_OK else
                    f"no OpenGL backend at all: {GL_REASON}")
def test_rendering_in_a_fresh_process():
    env = dict(os.environ, MUJOCO_GL=FRESH_BACKEND)
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          str(Path(__file__)), "-k", "not fresh_process"],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    summary = res.stdout.strip().splitlines()[-1] if res.stdout.strip() else res.stderr
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "passed" in summary and "skipped" not in summary, summary


def test_the_render_names_keep_their_module_paths():
    """video, overlay and panel still offer every name they did before the split into one module per job,
    each the very object of the module that now holds it."""
    import importlib

    old = {"video": ["AUTO_SPAN_M", "GIF_MAX_FRAMES", "GIF_MAX_WIDTH", "GIF_TARGET_FPS", "MAX_VIDEO_FRAMES",
                     "PLAN_BUDGET_BYTES", "POOL_SIZE", "PlanSize", "VideoEncodeError", "VideoOptions", "VideoResult",
                     "VideoUnavailable", "X264_CODEC", "X264_CRF", "X264_PARAMS", "X264_PRESET", "X264_THREADS",
                     "benchmark_render", "line_m", "plan_problem", "plan_size", "write_video"],
           "overlay": ["EDGE_RGBA", "EDGE_WIDTH", "FLASH_RGB", "GLOW_ALPHA", "LINK_NEW_RGB", "LINK_NEW_S", "LinkAges",
                       "LiveTrail", "MAX_TRAIL_GEOMS", "Overlay", "OverlayFrame", "OverlayGeoms", "Plan",
                       "SAFETY_ACTIVE_RGBA", "SAFETY_IDLE_ALPHA", "TEXT_LABELS", "TRAIL_ALPHA", "TRAIL_SEGMENTS",
                       "TRAIL_WIDTH", "top_light_gain", "trail_segments"],
           "panel": ["BACKGROUND", "CURSOR_RGB", "LAYOUTS", "MAX_LABELS", "MIN_VIEW_PX", "PANEL_MIN_ASPECT",
                     "Compositor", "FrameLayout", "Projector", "frame_layout", "poster"]}
    for name, names in old.items():
        mod = importlib.import_module(f"robots_nash.render.{name}")
        assert sorted(mod.__all__) == sorted(names), name
        for attr in names:
            obj = getattr(mod, attr)
            home = getattr(obj, "__module__", None)
            if home is not None and home.startswith("robots_nash.render."):
                assert getattr(importlib.import_module(home), attr) is obj, (name, attr, home)
    from robots_nash.render import encode, errors
    assert video.VideoEncodeError is errors.VideoEncodeError and issubclass(video.VideoEncodeError, OSError)
    assert video.X264_PARAMS is encode.X264_PARAMS and "vflip" in video.X264_PARAMS
