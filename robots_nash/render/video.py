"""Off-screen video of a run: MuJoCo renders the robots from a :class:`RunRecord`.

:func:`write_video` replays ``record.positions`` in the robot scene of
:func:`robots_nash.physics.scene.build_scene` (so records of the ideal plant render too) and draws,
per frame:

* the robots (scene geoms), the NE ghosts and the coverage targets (already in the scene);
* a fading trail behind each robot (flat ribbons whose alpha decays over ``trail_s``);
* the communication edges of the graph (thin grey ribbons between robots);
* a flash on each robot when it broadcasts: a bright flat disc around it (the robot's sphere
  pokes out of it) that grows and fades over ``flash_s``. For schemes where every agent
  broadcasts at every step (``record.events.every_step``, the continuous scheme) there are
  no individual events to flash: each robot wears a steady, subtle glow instead;
* a text box (top left, MuJoCo's own ``mjr_overlay`` font on a translucent box) with the
  simulated time, the error ``max_i ||x_i - x_i*||`` (interpolated, scientific format) and
  the cumulative number of broadcasts after t = 0 (as ``EventLog.until``).

Timing: frame k shows simulated time ``k * speed / fps`` (real time for ``speed = 1``), so
there are ``floor(duration * fps / speed) + 1`` frames. ``trail_s`` and ``flash_s`` are
seconds of *video* (``trail_s * speed`` simulated seconds), so flashes stay visible at any
speed; a flash lasts at least 1.5 frames.

Pipeline (software GL shares the CPU with the encoder, so every per-frame cost counts):

* everything per frame (poses, trail segments, flash intensities, counts, errors) is
  precomputed with numpy before the first frame;
* the overlay geoms come from :class:`robots_nash.render.overlay.Overlay` (the same module
  the live viewer draws with): a small overlay model of mocap geoms whose poses, sizes and
  colours are set with numpy, appended to the frame's ``MjvScene`` by one
  ``mujoco.mjv_addGeoms`` call (public API only);
* the calling thread renders (the GL context belongs to it) with the public API
  (``mujoco.GLContext``, ``mjr_render``, ``mjr_overlay``, ``mjr_readPixels``) into a
  small pool of frame buffers, rows bottom-up (OpenGL's order); the skybox is switched off
  when the camera cannot see it (the top view);
* a writer thread hands the frames to imageio's v3 API (``imopen``) while the next frame
  renders: the MP4 to its ffmpeg plugin, which pipes them to an ``ffmpeg`` process
  (libx264 ``ultrafast``, a fixed thread count, yuv420p; ``-vf vflip`` flips the rows
  for free), the GIF to its pillow plugin (each frame flipped, scaled and quantised by
  Pillow as it arrives, the file saved at the end). Same frames give byte-identical files.

Files are written atomically: a temporary file in the same directory is renamed over
``path`` only when complete, so an interrupted export never leaves a truncated video.

The module imports MuJoCo lazily: importing it never needs OpenGL. Any failure to get a GL
context raises :class:`VideoUnavailable` with the reason from
:func:`robots_nash.render.glbackend.gl_status`. An encoder that cannot start or dies (a full
disk, a killed ffmpeg) raises :class:`VideoEncodeError`, an :class:`OSError` with the cause's
``errno`` (ENOSPC when the disk is full): a failure, never a video quietly skipped.
"""
from __future__ import annotations

import contextlib
import errno
import math
import os
import queue
import secrets
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..errors import ParameterError, RobotsNashError, check_int, check_nonnegative, check_positive
from ..options import with_fields
from ..sim.record import EventLog, RunRecord
from .overlay import Plan, trail_segments
from .panel import LAYOUTS, Compositor, Projector, frame_layout, poster

__all__ = ["AUTO_SPAN_M", "GIF_MAX_FRAMES", "GIF_MAX_WIDTH", "GIF_TARGET_FPS", "MAX_VIDEO_FRAMES", "PLAN_BUDGET_BYTES",
           "POOL_SIZE", "PlanSize", "VideoEncodeError", "VideoOptions", "VideoResult", "VideoUnavailable", "X264_CODEC",
           "X264_CRF", "X264_PARAMS", "X264_PRESET", "X264_THREADS", "benchmark_render", "line_m", "plan_problem",
           "plan_size", "write_video"]

X264_CODEC = "libx264"
X264_PRESET = "ultrafast"  # encoding shares the CPU with software GL; 3x faster than veryfast
X264_CRF = 23
#: A fixed encoder thread count: x264 writes it into the stream, so ffmpeg's default (1.5 x
#: the cores: 3 on the 2-core machines here) would make the bytes depend on the machine.
X264_THREADS = 3
X264_PARAMS = ["-vf", "vflip", "-preset", X264_PRESET, "-crf", str(X264_CRF),
               "-threads", str(X264_THREADS)]
POOL_SIZE = 4  # frame buffers in flight between the renderer and the writer thread
GIF_TARGET_FPS = 10.0
GIF_MAX_FRAMES = 400
GIF_MAX_WIDTH = 480
AUTO_SPAN_M = 2.0  # without any scene options, the run's extent is drawn this big
#: Most frames a video may have (about 9 hours at 30 fps): more is a typo'd speed or fps.
MAX_VIDEO_FRAMES = 10**6
#: Memory the per-frame arrays of a video's plan may take (bytes); :func:`plan_size` estimates them.
PLAN_BUDGET_BYTES = 8 * 2**30


class VideoUnavailable(RobotsNashError):
    """No video can be made here (no OpenGL context, or MuJoCo cannot be imported)."""


class VideoEncodeError(RobotsNashError, OSError):
    """The video encoder could not start or failed while encoding (nothing of the video is kept).

    An :class:`OSError` whose ``errno`` is the cause's (``ENOSPC`` for a full disk), so that
    :func:`robots_nash.app.outputs.output_batch` reports it like any other failed write.
    """

    def __init__(self, errno_: int | None, message: str):
        super().__init__(errno_, message)


def _encode_error(exc: BaseException, where: Path | None, what: str) -> VideoEncodeError:
    """A :class:`VideoEncodeError` for ``exc``; ENOSPC when the encoder's file system is full
    (ffmpeg then dies, and the pipe to it breaks, so the cause is only seen on the disk)."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    full = "No space left on device" in text
    if where is not None and not full:
        with contextlib.suppress(OSError):
            st = os.statvfs(Path(where).parent)
            full = st.f_bavail * st.f_frsize < 2**20
    if full:
        code = errno.ENOSPC
        text = f"No space left on device while encoding the video ({type(exc).__name__})"
    elif code is None or isinstance(exc, BrokenPipeError):
        code = code or errno.EIO
        text = f"{what} ({type(exc).__name__}: {text.splitlines()[0] if text else ''})"
    return VideoEncodeError(code, text)


class VideoResult(dict):
    """The facts :func:`write_video` returns; also path-like (``os.fspath`` gives the file).

    Keys: ``frames, width, height, fps, speed, path, gif_path, gif_frames,
    seconds_of_simulation, render_fps, wall_s, setup_s, encoder, gl_backend, overlay``.
    """

    def __fspath__(self) -> str:
        return str(self["path"] or self["gif_path"])


# ---- public API ----------------------------------------------------------------------------
@dataclass(frozen=True)
class VideoOptions:
    """How a video looks: ``fps``, ``speed``, ``width``, ``height``, ``camera``, ``trail_s``,
    ``flash_s``, ``layout``, ``caption``, ``labels``, ``stills`` (see :func:`write_video`)."""

    fps: float = 30
    speed: float = 1.0
    width: int = 640
    height: int = 480
    camera: str = "top"
    trail_s: float = 3.0
    flash_s: float = 0.2
    layout: str = "view"
    caption: str = ""
    labels: bool = True
    stills: bool = False

    @classmethod
    def of(cls, options: VideoOptions | None, extra: dict) -> VideoOptions:
        """``options`` with the fields in ``extra`` replaced (unknown names: ParameterError)."""
        return with_fields(cls, options, extra, "video")


def write_video(record: RunRecord, path, *, graph=None, scene=None, scene_kwargs=None,
                plant_options=None, ne_positions=None, targets=None, gif_path=None,
                progress: Callable[[int, int], None] | None = None, options: VideoOptions | None = None,
                **option_fields) -> VideoResult:
    """Render ``record`` off-screen to an H.264 MP4 (and optionally a GIF).

    Parameters
    ----------
    record : RunRecord
        The run; ``positions`` (T, N, n) with n = 1 or 2 are replayed, linearly interpolated
        to the frame times.
    path : str or Path
        Output file. A ``.gif`` suffix writes only a GIF there (no MP4); any other suffix
        writes H.264 in the container ffmpeg picks for it (``.mp4``).
    graph : Graph, optional
        Communication graph; its edges are drawn between the robots (none if omitted).
    scene : SceneInfo, optional
        A built scene; default ``build_scene(N, n, **kwargs)`` with kwargs from
        ``plant_options``, then ``scene_kwargs``, then ``ne_positions`` / ``targets``
        (NE ghosts default to ``record.nash_equilibrium``).
    scene_kwargs : dict, optional
        :func:`robots_nash.physics.scene.build_scene` arguments (scale, offset, targets...).
    plant_options : object, optional
        An object with some of :data:`robots_nash.physics.mujoco_plant.SCENE_OPTIONS` as attributes
        (the scenario's ``[plant]`` section).
    ne_positions, targets : array_like, optional
        (N, n) NE ghosts and (m, n) targets in strategy units.
    fps : float
        Frames per second of the video (> 0).
    speed : float
        Simulated seconds per second of video (> 0).
    width, height : int
        Frame size in pixels: even, >= 16, at most the model's off-screen framebuffer
        (``<visual><global offwidth offheight>``, 1920 x 1080 in the robot scene).
    gif_path : str or Path, optional
        Also write a GIF there (about 10 frames/s, at most 480 px wide and 400 frames).
    camera : str
        Camera name: ``"top"`` (orthographic, default) or ``"persp"``.
    trail_s, flash_s : float
        Trail length and flash duration in seconds of video (>= 0; 0 disables).
    layout : {"view", "panel", "scene"}
        ``"view"`` (default): the MuJoCo view with MuJoCo's text box over it. ``"panel"``: a
        square view and a side panel (legend, scenario line, live error and broadcast plots;
        ``width >= 1.5 * height``, e.g. 1280 x 720). ``"scene"``: the view under a HUD strip.
        See :mod:`robots_nash.render.panel`.
    caption : str
        The scenario line of the panel / strip (a first line ending in a newline is the title).
    labels : bool
        Robot numbers beside the robots in the panel and scene layouts.
    stills : bool
        Also return ``final_frame`` (the last frame) and ``poster_frame`` (the whole run's
        trajectories over it): (H, W, 3) uint8 arrays, rows from the top.
    progress : callable(frame, n_frames), optional
        Called about 100 times, last with ``frame == n_frames``.
    options : VideoOptions, optional
        ``fps`` ... ``flash_s`` above as one object; ``**option_fields`` (any of them by name)
        override it.

    Returns
    -------
    VideoResult
        A dict (frames, width, height, fps, path, gif_path, seconds_of_simulation,
        render_fps, encoder, layout, ...) that ``os.fspath`` turns into the written file.

    Raises
    ------
    ParameterError
        Bad sizes, rates or record shapes.
    VideoUnavailable
        No OpenGL context (or MuJoCo cannot be imported, or the encoder fails); the message says
        how to fix it.

    Notes
    -----
    Call :func:`robots_nash.render.glbackend.choose_backend` before mujoco's first import in the
    process (this function does it too, which only helps if mujoco is not imported yet).
    When no scale is given (no ``scene``, no ``scale`` in ``scene_kwargs`` or
    ``plant_options``) the run, the NE, the targets and the origin are drawn about
    ``AUTO_SPAN_M`` = 2 m across. After an MP4 is written, ``record.meta["video_path"]`` names it
    (what :meth:`RunRecord.show` plays). Flashes come from ``record.events``; schemes that
    broadcast at every step get a steady glow instead. The text shows the broadcasts after
    t = 0, as ``record.events.until(t)``.
    """
    t_setup = time.perf_counter()
    o = VideoOptions.of(options, option_fields)
    fps, speed, width, height, camera, trail_s, flash_s = (o.fps, o.speed, o.width, o.height, o.camera, o.trail_s,
                                                           o.flash_s)
    path = Path(path)
    gif_only = path.suffix.lower() == ".gif"
    mp4_path = None if gif_only else path
    if gif_only and gif_path is not None and Path(gif_path) != path:
        raise ParameterError("gif_path", f"None when path is itself a GIF ({path})", gif_path)
    gif_path = path if gif_only else (Path(gif_path) if gif_path is not None else None)
    fps = check_positive("fps", fps)
    speed = check_positive("speed", speed)
    trail_s = check_nonnegative("trail_s", trail_s)
    flash_s = check_nonnegative("flash_s", flash_s)
    width, height = _frame_size(width, height)
    if o.layout not in LAYOUTS:
        raise ParameterError("layout", f"one of {', '.join(LAYOUTS)}", o.layout)
    lay = frame_layout(o.layout, width, height)
    times, positions = _check_record(record)
    _check_plan(times, positions, fps, speed, width, height, gif_path is not None, lay.kind, trail_s)
    if progress is not None and not callable(progress):
        raise ParameterError("progress", "a callable(frame, n_frames) or None", progress)
    for p in (mp4_path, gif_path):
        if p is not None and not p.parent.is_dir():
            raise ParameterError("path", "a file in an existing directory", str(p))

    mujoco = _import_mujoco()
    if scene is None:
        scene = _build_scene(record, scene_kwargs, plant_options, ne_positions, targets)
    if (scene.n_agents, scene.dim) != positions.shape[1:]:
        raise ParameterError("scene", f"a scene of {positions.shape[1]} robots with "
                             f"{positions.shape[2]}-D strategies (as the record)",
                             f"{scene.n_agents} robots, dim {scene.dim}")
    model = scene.model
    _check_framebuffer(model, width, height)
    cam_id = _camera_id(mujoco, model, camera)
    _require_gl()

    plan = Plan(scene, record, times, positions, graph, fps=fps, speed=speed,
                 trail_s=trail_s, flash_s=flash_s)
    comp = (Compositor(lay, record, plan.t, scene, cam_id, graph=_legend_graph(plan, graph), caption=o.caption,
                       labels=o.labels)
            if lay.kind != "view" else None)
    overlay = plan.overlay(line_m=line_m(scene, lay.view_w, lay.view_h))
    off = _make_offscreen(mujoco, model, lay.view_w, lay.view_h,
                          max_geom=model.ngeom + model.nsite + overlay.capacity + 64)  # sites are drawn too
    try:
        result = _export(mujoco, off, scene, (plan, overlay), cam_id, (mp4_path, gif_path),
                         width, height, fps, (progress, comp), t_setup)
    finally:
        off.close()
    result.update(speed=speed, seconds_of_simulation=plan.duration, layout=lay.kind)
    if o.stills:
        final = result.pop("_final")
        project = comp.project if comp is not None else Projector(model, cam_id, lay.view_w, lay.view_h)
        result.update(final_frame=final, poster_frame=poster(lay, scene, project, record, final))
    else:
        result.pop("_final")
    if mp4_path is not None and isinstance(getattr(record, "meta", None), dict):
        record.meta["video_path"] = str(mp4_path)  # what RunRecord.show() plays
    return result


def _legend_graph(plan: Plan, graph):
    """What the panel's legend reads (its ``edges``): the fixed ``graph``, or for a graph that changes
    during the run the busiest frame's edges (the legend lists the link if any frame draws one)."""
    if plan.edge_sets is None:
        return graph
    return SimpleNamespace(edges=max(plan.edge_sets.values(), key=len))


def benchmark_render(n_agents: int = 5, width: int = 640, height: int = 480,
                     frames: int = 120, repeats: int = 1, layout: str = "view") -> dict:
    """Bare renderer vs full export frames/s, measured in one run.

    *Bare*: ``mujoco.Renderer.update_scene`` + ``render`` (which reads the pixels back) of
    the robot scene, for ``frames`` frames of a synthetic moving record (poses set per frame
    as the export does; shadows, reflections and skybox off). *Export*: :func:`write_video`
    of the same record with every overlay (trails, edges of a ring graph, flashes, text) to
    a temporary MP4; its frames/s runs from the first rendered frame until the encoder has
    finished (GL context creation is ``export_setup_s``; ffmpeg starts with the first
    frame, in the writer thread, while the next frames render).
    ``repeats > 1`` alternates both measurements and keeps the best of each (the machine's
    load changes between runs; software GL shares the CPU with everything else).
    ``layout`` is the export's layout (``"panel"``: the bare renderer still renders the whole
    frame, the export a square view plus the painted panel).

    Returns
    -------
    dict
        ``bare_fps, export_fps, ratio (export / bare), export_total_fps`` (including setup),
        ``export_setup_s, n_agents, width, height, frames, encoder, gl_backend, overlay, layout``.
    """
    from ..model import graphs

    n_agents = check_int("n_agents", n_agents, 1)
    frames = check_int("frames", frames, 2)
    repeats = check_int("repeats", repeats, 1)
    width, height = _frame_size(width, height)
    mujoco = _import_mujoco()
    from ..physics.scene import build_scene

    fps = 30.0
    record = _synthetic_record(n_agents, duration=(frames - 1) / fps)
    graph = graphs.ring(n_agents) if n_agents >= 3 else None
    scene = build_scene(n_agents, 2, ne_positions=record.nash_equilibrium,
                        targets=record.nash_equilibrium + 0.1)
    _check_framebuffer(scene.model, width, height)
    qpos_frames = Plan(scene, record, record.times_s, record.positions, None, fps=fps,
                        speed=1.0, trail_s=0.0, flash_s=0.0).qpos
    bare, export, total, res = 0.0, 0.0, 0.0, {}
    for _ in range(repeats):
        bare = max(bare, _bare_fps(mujoco, scene, qpos_frames, width, height))
        with tempfile.TemporaryDirectory(prefix="robots_nash_bench_") as tmp:
            t0 = time.perf_counter()
            res = write_video(record, Path(tmp) / "bench.mp4", graph=graph, scene=scene,
                              fps=fps, width=width, height=height, layout=layout,
                              caption="benchmark\nsynthetic record, ring graph")
            total = max(total, res["frames"] / (time.perf_counter() - t0))
        export = max(export, res["render_fps"])
    return {"bare_fps": bare, "export_fps": export, "ratio": export / bare,
            "export_total_fps": total, "export_setup_s": res["setup_s"],
            "n_agents": n_agents, "width": width, "height": height, "frames": res["frames"],
            "encoder": res["encoder"], "gl_backend": res["gl_backend"],
            "overlay": res["overlay"], "layout": layout}


def _bare_fps(mujoco, scene, qpos_frames: np.ndarray, width: int, height: int) -> float:
    """Frames/s of ``Renderer.update_scene`` + ``render(out=...)`` over ``qpos_frames``."""
    from .glbackend import note_failure

    _require_gl()
    model = scene.model
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:
        note_failure(f"no OpenGL context: mujoco.Renderer failed ({exc})")
        raise VideoUnavailable(f"no OpenGL context: mujoco.Renderer failed ({exc})") from exc
    try:
        flags = renderer.scene.flags
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG",
                     "mjRND_HAZE"):
            if hasattr(mujoco.mjtRndFlag, flag):
                flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        cam = _fixed_camera(mujoco, scene.camera_ids["top"])
        buf = np.empty((height, width, 3), np.uint8)
        adr = scene.qpos_adr.ravel()
        for k in range(-min(5, len(qpos_frames)), len(qpos_frames)):  # 5 warm-up frames
            if k == 0:
                t0 = time.perf_counter()
            data.qpos[adr] = qpos_frames[max(k, 0)]
            _pose(mujoco, model, data)
            renderer.update_scene(data, cam)
            renderer.render(out=buf)
        return len(qpos_frames) / (time.perf_counter() - t0)
    finally:
        renderer.close()


# ---- the plan's size, checked before anything is drawn (or simulated) ---------------------------
@dataclass(frozen=True)
class PlanSize:
    """What a video of a run would allocate, from the numbers alone (floats: never overflow).

    Attributes
    ----------
    frames : float
        Video frames, ``floor(duration_s * fps / speed) + 1``.
    trail_points : float
        Points of the trails' global time grid (0 without trails).
    bytes : float
        Estimated peak bytes of the per-frame arrays (the overlay plan and the panel's), the trail
        grid, the frame buffers, the panel's broadcast raster and the GIF frames: an upper estimate.
    """

    frames: float
    trail_points: float
    bytes: float


def plan_size(duration_s: float, n_agents: int, dim: int, *, fps: float, speed: float, width: int, height: int,
              trail_s: float = VideoOptions.trail_s, layout: str = VideoOptions.layout,
              gif: bool = False) -> PlanSize:
    """The :class:`PlanSize` of a video of ``duration_s`` simulated seconds of ``n_agents`` robots
    (``dim``-D strategies) at ``fps`` frames per video second and ``speed`` simulated seconds per
    video second (see the module docstring's Timing), in ``width`` x ``height`` frames."""
    N = float(n_agents)
    frames = math.floor(duration_s * fps / speed + 1e-9) + 1 if math.isfinite(duration_s * fps / speed) else math.inf
    frames = float(frames)
    # per frame: the plan's times, interpolated / scaled positions (and _interp's temporaries), world
    # points, errors, counts, flashes, safety discs; the panel's own interpolation, world points,
    # pixels and label gaps
    per_frame = 8.0 * (N * (6 * dim + 12) + 16) + (8.0 * (N * (5 * dim + 6) + 8) if layout != "view" else 0.0)
    trail_sim = trail_s * speed
    points = 0.0
    if trail_sim > 0 and duration_s > 0:
        points = duration_s * trail_segments(n_agents) / trail_sim + 1.0
    pixels = float(width) * float(height)
    fixed = 3.0 * pixels * (POOL_SIZE + 2) + (4 * 8.0 * pixels + 32.0 * N * width if layout == "panel" else 0.0)
    if gif:
        gw = min(width, GIF_MAX_WIDTH)
        fixed += 4.0 * GIF_MAX_FRAMES * gw * max(2, round(height * gw / width))
    return PlanSize(frames=frames, trail_points=points,
                    bytes=frames * per_frame + points * 8.0 * N * (5 * dim + 3) + fixed)


def plan_problem(size: PlanSize, budget_bytes: float = PLAN_BUDGET_BYTES,
                 max_frames: float = MAX_VIDEO_FRAMES) -> tuple[str, str] | None:
    """``(expected, got)`` when ``size`` exceeds ``max_frames`` or ``budget_bytes``, else None."""
    if size.frames > max_frames:
        return (f"at most {max_frames:,.0f} video frames (duration_s * fps / speed; raise speed or lower fps)",
                f"{size.frames:.4g} frames")
    if size.bytes > budget_bytes:
        trails = (f", {size.trail_points:.4g} trail points (duration_s / (trail_s * speed))"
                  if size.trail_points > size.frames else "")
        return (f"a video plan within {budget_bytes / 2**30:.3g} GiB (raise speed, lower fps, or a smaller frame)",
                f"{size.frames:.4g} frames{trails}: about {size.bytes / 2**30:.3g} GiB")
    return None


# ---- validation ------------------------------------------------------------------------------
def _frame_size(width, height) -> tuple[int, int]:
    for name, val in (("width", width), ("height", height)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 16:
            raise ParameterError(name, "an integer >= 16 (pixels)", val)
        if val % 2:
            raise ParameterError(name, "an even number of pixels (H.264 / yuv420p needs even "
                                       "frame sizes)", val)
    return int(width), int(height)


def _check_plan(times, positions, fps: float, speed: float, width: int, height: int, gif: bool, layout: str,
                trail_s: float) -> None:
    """Refuse a video whose plan :func:`plan_problem` refuses, before anything is allocated."""
    size = plan_size(float(times[-1]), positions.shape[1], positions.shape[2], fps=fps, speed=speed, width=width,
                     height=height, trail_s=trail_s, layout=layout, gif=gif)
    problem = plan_problem(size)
    if problem is not None:
        raise ParameterError("fps / speed", problem[0], f"{problem[1]} (fps = {fps:g}, speed = {speed:g})")


def _check_framebuffer(model, width: int, height: int) -> None:
    offw, offh = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
    for name, val, lim, attr in (("width", width, offw, "offwidth"),
                                 ("height", height, offh, "offheight")):
        if val > lim:
            raise ParameterError(name, f"<= {lim} pixels, the model's off-screen framebuffer "
                                       f"{offw}x{offh} (<visual><global {attr}>)", val)


def _check_record(record) -> tuple[np.ndarray, np.ndarray]:
    times = np.asarray(getattr(record, "times_s", None), dtype=float)
    pos = np.asarray(getattr(record, "positions", None), dtype=float)
    if times.ndim != 1 or times.size < 1 or pos.ndim != 3 or pos.shape[0] != times.size:
        raise ParameterError("record", "times_s (T,) and positions (T, N, n), T >= 1",
                             f"times {times.shape}, positions {pos.shape}")
    if pos.shape[2] not in (1, 2):
        raise ParameterError("record", "1- or 2-dimensional strategies (the robot scene is a "
                                       "rail or a plane)", f"dim {pos.shape[2]}")
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
        raise ParameterError("record.times_s", "finite, non-decreasing", "other")
    if not np.all(np.isfinite(pos)):
        raise ParameterError("record.positions", "finite values (a diverged run has none to "
                                                 "draw)", "nan or inf")
    return times, pos


def _camera_id(mujoco, model, camera) -> int:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, str(camera))
    if cid < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ParameterError("camera", f"one of {names}", camera)
    return cid


# ---- GL / MuJoCo -----------------------------------------------------------------------------
def _import_mujoco():
    """``mujoco``, imported after :func:`~robots_nash.render.glbackend.choose_backend`."""
    from .glbackend import choose_backend, gl_status

    choose_backend()  # no-op if the user set MUJOCO_GL or mujoco is already imported
    try:
        import mujoco
    except Exception as exc:  # a broken MUJOCO_GL makes the import itself fail
        ok, reason = gl_status()
        raise VideoUnavailable(reason if not ok else
                               f"`import mujoco` failed ({type(exc).__name__}: {exc})") from exc
    return mujoco


def _require_gl() -> None:
    """Raise :class:`VideoUnavailable` unless a GL context can be made in this process.

    Asked *before* any context of our own: after one failed ``mjr_makeContext`` another
    attempt aborts the process (see :func:`robots_nash.render.glbackend.gl_status`).
    """
    from .glbackend import gl_status

    ok, reason = gl_status()
    if not ok:
        raise VideoUnavailable(reason)


def _pose(mujoco, model, data) -> None:
    """Poses of bodies, geoms, cameras and lights for the qpos just written.

    ``mj_kinematics`` alone leaves ``cam_xpos`` / ``cam_xmat`` untouched (zero before any
    ``mj_forward``), which would render from the origin; ``mj_camlight`` updates them.
    """
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def line_m(scene, width: int, height: int) -> float:
    """Metres per overlay line unit: one pixel of camera ``top`` at this height, times
    ``width / 640`` (at least 1), so ribbons keep their look in bigger frames."""
    return 2.0 * scene.arena_half_size_m / height * max(1.0, width / 640.0)


def _fixed_camera(mujoco, cam_id: int):
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = cam_id
    return cam


def _build_scene(record, scene_kwargs, plant_options, ne_positions, targets):
    from ..physics.mujoco_plant import SCENE_OPTIONS
    from ..physics.scene import build_scene

    kwargs = {}
    if plant_options is not None:
        kwargs.update({k: getattr(plant_options, k) for k in SCENE_OPTIONS
                       if getattr(plant_options, k, None) is not None})
    kwargs.update(scene_kwargs or {})
    if ne_positions is not None:
        kwargs["ne_positions"] = ne_positions
    elif "ne_positions" not in kwargs and record.nash_equilibrium is not None:
        kwargs["ne_positions"] = record.nash_equilibrium
    if targets is not None:
        kwargs["targets"] = targets
    if "scale" not in kwargs:
        kwargs["scale"] = _auto_scale(record, kwargs)
    # physics-only options do not change the picture
    for key in ("integrator", "timestep_s"):
        kwargs.pop(key, None)
    return build_scene(record.n_agents, record.dim, **kwargs)


def _auto_scale(record, kwargs) -> float:
    """Metres per strategy unit when nobody chose one: the run (with 0, NE, targets and the
    offset's origin, which the scene's arena always includes) spans ``AUTO_SPAN_M``."""
    pts = [np.asarray(record.positions, float).reshape(-1, record.dim),
           np.zeros((1, record.dim))]
    for key in ("ne_positions", "targets"):
        if kwargs.get(key) is not None:
            pts.append(np.asarray(kwargs[key], float).reshape(-1, record.dim))
    pts = np.concatenate(pts)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    span = float(np.max(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else 0.0
    return AUTO_SPAN_M / span if span > 0 else 1.0


# ---- off-screen renderer -------------------------------------------------------------------
class _Offscreen:
    """A GL context, an ``MjrContext`` on the off-screen buffer and an ``MjvScene``.

    Public MuJoCo API only (``mujoco.GLContext``, ``mjv_updateScene``, ``mjr_render``,
    ``mjr_overlay``, ``mjr_readPixels``). Frames are read bottom-up (OpenGL's row order, no
    flip copy here): ffmpeg flips them for free (``-vf vflip`` only negates the line
    stride), Pillow for the GIF (:class:`_Mp4Sink`, :class:`_GifSink`).
    """

    def __init__(self, mujoco, model, width: int, height: int, max_geom: int):
        self.mj, self.model = mujoco, model
        self.gl = self.con = None
        try:
            self.gl = mujoco.GLContext(width, height)
            self.gl.make_current()
            font = 100 if height <= 360 else (150 if height <= 600 else 200)
            self.con = mujoco.MjrContext(model, int(font))
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        except BaseException:
            self.close()
            raise
        self.scene = mujoco.MjvScene(model, maxgeom=int(max_geom))
        flags = self.scene.flags
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_FOG", "mjRND_HAZE"):
            if hasattr(mujoco.mjtRndFlag, flag):
                flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        self.opt = mujoco.MjvOption()
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.catmask = int(mujoco.mjtCatBit.mjCAT_ALL)
        self.font = int(mujoco.mjtFont.mjFONT_NORMAL)
        self.gridpos = int(mujoco.mjtGridPos.mjGRID_TOPLEFT)

    def drop_invisible_skybox(self, data, camera) -> bool:
        """Turn the skybox off if this camera never sees it (the top view: floor only).

        Decided by rendering the first frame with and without it; saves one full-screen
        textured fill per frame in software GL.
        """
        flag = getattr(self.mj.mjtRndFlag, "mjRND_SKYBOX", None)
        if flag is None:
            return False
        h, w = self.rect.height, self.rect.width
        with_sky, without = np.empty((h, w, 3), np.uint8), np.empty((h, w, 3), np.uint8)
        self.update(data, camera)
        self.render(with_sky)
        self.scene.flags[flag] = 0
        self.update(data, camera)
        self.render(without)
        same = bool(np.array_equal(with_sky, without))
        if not same:
            self.scene.flags[flag] = 1
        return same

    def update(self, data, camera) -> None:
        self.mj.mjv_updateScene(self.model, data, self.opt, None, camera, self.catmask,
                                self.scene)

    def render(self, out: np.ndarray, text: tuple[str, str] | None = None) -> None:
        """Render the scene into ``out`` (H, W, 3), rows bottom-up.

        ``text`` = (left column, right column) is drawn top left by ``mjr_overlay`` (MuJoCo's
        own font, on a translucent box), inside the GL frame: no pixel work on the CPU.
        """
        mj = self.mj
        mj.mjr_render(self.rect, self.scene, self.con)
        if text:
            mj.mjr_overlay(self.font, self.gridpos, self.rect, text[0], text[1], self.con)
        mj.mjr_readPixels(out, None, self.rect, self.con)

    def close(self) -> None:
        if self.con is not None:
            if self.gl is not None:
                self.gl.make_current()
            self.con.free()
            self.con = None
        if self.gl is not None:
            self.gl.free()
            self.gl = None


def _make_offscreen(mujoco, model, width: int, height: int, max_geom: int) -> _Offscreen:
    """Call after :func:`_require_gl`; a failure here is recorded so nobody retries."""
    from .glbackend import note_failure

    try:
        off = _Offscreen(mujoco, model, width, height, max(1000, int(max_geom)))
    except Exception as exc:  # ImportError, FatalError, AttributeError... (see glbackend)
        reason = (f"no OpenGL context: creating a {width}x{height} context failed "
                  f"({type(exc).__name__}: {exc})")
        note_failure(reason)
        raise VideoUnavailable(reason) from exc
    return off


# ---- export ----------------------------------------------------------------------------------
def _temp_path(final: Path) -> Path:
    """A fresh name next to ``final`` (same file system, so ``os.replace`` is atomic).

    Not created here: the encoders create it with the usual permissions (a mkstemp file
    would be 0600 and keep that after the rename). The suffix is kept: it picks the format.
    """
    return final.with_name(f".{final.stem}.{os.getpid()}.{secrets.token_hex(4)}"
                           f".partial{final.suffix}")


def _imageio_v3():
    """``imageio.v3``, or :class:`VideoUnavailable` saying how to install it."""
    try:
        import imageio.v3 as iio
    except ImportError as exc:
        raise VideoUnavailable(f"imageio is not installed ({exc}); `pip install imageio`") from exc
    return iio


def _require_imageio_ffmpeg():
    """imageio-ffmpeg (the ffmpeg binary behind imageio's ffmpeg plugin), or
    :class:`VideoUnavailable` saying how to install it."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise VideoUnavailable(f"imageio-ffmpeg is not installed ({exc}); "
                               f"`pip install imageio-ffmpeg`") from exc
    return imageio_ffmpeg


class _Mp4Sink:
    """H.264 MP4 (libx264, yuv420p) through imageio's ffmpeg plugin (opened with ``imopen``).

    The plugin pipes each frame to an ``ffmpeg`` process (imageio-ffmpeg's binary), which
    flips the bottom-up rows (``-vf vflip``: free, it only negates the line stride),
    converts to yuv420p and encodes while the next frame renders. The writer thread only
    writes to the pipe, which releases the GIL once per frame; an in-process encoder
    (imageio's pyav plugin) needs the GIL back several times per frame and then waits for
    the render thread each time, which made the export slower on a loaded machine.
    ffmpeg runs quiet: its lines would reach the user's stderr unfiltered; a failure is reported
    by :class:`VideoEncodeError`, with the cause read from the disk (:func:`_encode_error`).
    """

    def __init__(self, path: Path, fps: float) -> None:
        iio = _imageio_v3()
        _require_imageio_ffmpeg()
        self.file = iio.imopen(path, "w", plugin="FFMPEG", legacy_mode=True)
        self.writer = self.file.legacy_get_writer(
            fps=fps, codec=X264_CODEC, pixelformat="yuv420p", quality=None,
            macro_block_size=2, ffmpeg_log_level="quiet", output_params=X264_PARAMS)

    def write(self, frame: np.ndarray) -> None:
        """Queue one (H, W, 3) uint8 frame whose rows are bottom-up."""
        self.writer.append_data(frame)

    def close(self) -> None:
        """Let ffmpeg finish the file."""
        try:
            self.writer.close()
        finally:
            self.file.close()


class _GifSink:
    """A GIF through imageio's pillow plugin (``write`` per frame, the file on ``close``).

    Each frame is flipped and scaled to ``size`` by Pillow (bilinear), made RGBA and handed
    to the plugin with ``bits=8``, which quantises it to 256 colours right away with
    Pillow's fast octree (its default method for RGBA; for RGB it would be median cut,
    about 10x slower). Pillow releases the GIL while it scales and quantises, so this
    overlaps the rendering. Durations are stored in the format's 10 ms units.
    """

    def __init__(self, path: Path, size: tuple[int, int], frame_ms: float) -> None:
        iio = _imageio_v3()
        self.size, self.frames = size, 0
        self.options = {"duration": _gif_duration_ms(frame_ms), "loop": 0, "bits": 8,
                        "optimize": False, "disposal": 1}
        self.file = iio.imopen(path, "w", plugin="pillow")

    def write(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 frame whose rows are bottom-up."""
        from PIL import Image

        img = Image.fromarray(frame).transpose(Image.Transpose.FLIP_TOP_BOTTOM)
        if img.size != self.size:
            img = img.resize(self.size, Image.Resampling.BILINEAR)
        self.file.write(np.asarray(img.convert("RGBA")), is_batch=False, **self.options)
        self.frames += 1

    def close(self) -> None:
        """Write the file (Pillow saves every frame at once)."""
        self.file.close()
        if self.frames == 0:
            raise VideoUnavailable("no frames for the GIF")


def _gif_duration_ms(frame_ms: float) -> int:
    """Frame duration rounded to the GIF format's 10 ms units (at least 20 ms)."""
    return max(20, int(round(frame_ms / 10.0)) * 10)


class _Writer(threading.Thread):
    """Feeds the MP4 and the GIF off the render thread.

    Frames travel through a pool of ``POOL_SIZE`` buffers: the render thread takes a free
    one, fills it and queues ``(k, frame)``; this thread writes it (the pipe to ffmpeg and
    Pillow release the GIL; ffmpeg encodes in its own process) and hands it back. ``None``
    ends the stream and this thread closes the files. After a failure frames are only
    handed back, and ``error`` is set for the render thread to raise.
    """

    def __init__(self, mp4_tmp: Path | None, gif_tmp: Path | None, gif_stride: int,
                 gif_size: tuple[int, int], gif_ms: float, shape: tuple[int, int, int],
                 fps: float) -> None:
        super().__init__(name="robots_nash-video-writer", daemon=True)
        self.todo: queue.Queue = queue.Queue()
        self.free: queue.Queue = queue.Queue()
        for _ in range(POOL_SIZE):
            self.free.put(np.empty(shape, np.uint8))
        self.error: BaseException | None = None
        self.gif_stride, self.mp4, self.gif, self._closed = gif_stride, None, None, False
        try:
            self.mp4 = _Mp4Sink(mp4_tmp, fps) if mp4_tmp is not None else None
            self.gif = _GifSink(gif_tmp, gif_size, gif_ms) if gif_tmp is not None else None
        except BaseException:
            self.close_files()
            raise

    @property
    def gif_frames(self) -> int:
        """GIF frames written so far."""
        return self.gif.frames if self.gif is not None else 0

    def run(self) -> None:
        while True:
            item = self.todo.get()
            if item is None:
                break
            k, frame = item
            if self.error is None:
                try:
                    self._write(k, frame)
                except Exception as exc:  # reported by the render thread
                    self.error = exc
            self.free.put(frame)
        self.close_files()

    def _write(self, k: int, frame: np.ndarray) -> None:
        if self.mp4 is not None:
            self.mp4.write(frame)
        if self.gif is not None and k % self.gif_stride == 0:
            self.gif.write(frame)

    def close_files(self) -> None:
        """Finish both files (once); the first failure goes to ``error``."""
        if self._closed:
            return
        self._closed = True
        for sink in (self.mp4, self.gif):
            if sink is None:
                continue
            try:
                sink.close()
            except Exception as exc:
                if self.error is None:
                    self.error = exc

    def stop(self) -> None:
        """End the thread (if it runs) and close the files."""
        if self.is_alive():
            self.todo.put(None)
            self.join(timeout=60)
        self.close_files()


def _gif_plan(n_frames: int, fps: float, width: int, height: int) -> tuple[int, tuple[int, int]]:
    """(every how many video frames a GIF frame, GIF size): about ``GIF_TARGET_FPS``, at most
    ``GIF_MAX_FRAMES`` frames and ``GIF_MAX_WIDTH`` pixels wide."""
    stride = max(1, round(fps / GIF_TARGET_FPS), math.ceil(n_frames / GIF_MAX_FRAMES))
    gw = min(width, GIF_MAX_WIDTH)
    return stride, (gw, max(2, round(height * gw / width)))


def _start_writer(mp4_tmp, gif_tmp, gif_stride, gif_size, fps, width, height) -> _Writer:
    """Open the encoders and start the writer thread (failures: :class:`VideoUnavailable`)."""
    try:
        writer = _Writer(mp4_tmp, gif_tmp, gif_stride, gif_size, 1000.0 * gif_stride / fps,
                         (height, width, 3), fps)
    except VideoUnavailable:
        raise
    except Exception as exc:  # no ffmpeg binary, cannot start it...
        raise _encode_error(exc, mp4_tmp or gif_tmp, "the video encoder could not be started") from exc
    writer.start()
    return writer


def _render_frames(mujoco, off, plan, overlay, data, cam, writer, hooks) -> np.ndarray:
    """Render every frame into a free buffer of ``writer`` and queue it; returns the last frame
    (rows from the top). ``hooks`` is ``(progress callback or None, Compositor or None)``."""
    progress, comp = hooks
    final = None
    model = off.model
    every = max(1, plan.n_frames // 100)
    qpos, adr = data.qpos, plan.qpos_adr
    for k in range(plan.n_frames):
        qpos[adr] = plan.qpos[k]
        _pose(mujoco, model, data)
        off.update(data, cam)
        overlay.draw(off.scene, plan.frame(k))
        frame = writer.free.get()
        if writer.error is not None:
            raise writer.error
        if comp is None:
            off.render(frame, plan.text(k))
        else:  # the view into its place in the frame, then the panel / strip around it
            off.render(comp.view_buffer(frame))
            comp.compose(frame, k)
        if k == plan.n_frames - 1:
            final = frame[::-1].copy()
        writer.todo.put((k, frame))
        if progress is not None and ((k + 1) % every == 0 or k + 1 == plan.n_frames):
            progress(k + 1, plan.n_frames)
    return final


def _export(mujoco, off, scene, drawing, cam_id, paths, width, height, fps, hooks, t_setup) -> VideoResult:
    """Render and encode every frame; ``drawing = (plan, overlay)``, ``paths = (mp4 or None, gif or None)``."""
    (plan, overlay), (mp4_path, gif_path) = drawing, paths
    from .glbackend import imported_backend

    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = _fixed_camera(mujoco, cam_id)
    off.gl.make_current()
    off.drop_invisible_skybox(data, cam)
    gif_stride, gif_size = (_gif_plan(plan.n_frames, fps, width, height) if gif_path is not None
                            else (0, (0, 0)))
    tmp_mp4 = _temp_path(mp4_path) if mp4_path is not None else None
    tmp_gif = _temp_path(gif_path) if gif_path is not None else None
    writer = None
    try:
        writer = _start_writer(tmp_mp4, tmp_gif, gif_stride, gif_size, fps, width, height)
        t0 = time.perf_counter()
        final = _render_frames(mujoco, off, plan, overlay, data, cam, writer, hooks)
        writer.todo.put(None)
        writer.join()
        if writer.error is not None:
            raise writer.error
        render_s = time.perf_counter() - t0
        if tmp_mp4 is not None:
            os.replace(tmp_mp4, mp4_path)
            tmp_mp4 = None
        if tmp_gif is not None:
            os.replace(tmp_gif, gif_path)
            tmp_gif = None
    except BaseException as exc:
        if writer is not None:
            writer.stop()
            if (exc is writer.error and isinstance(exc, Exception)
                    and not isinstance(exc, (VideoUnavailable, VideoEncodeError))):
                raise _encode_error(exc, tmp_mp4 or tmp_gif, "the video encoder failed") from exc
        raise
    finally:
        for tmp in (tmp_mp4, tmp_gif):
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
    return VideoResult(
        frames=plan.n_frames, width=width, height=height, fps=fps,
        path=str(mp4_path) if mp4_path is not None else None,
        gif_path=str(gif_path) if gif_path is not None else None,
        gif_frames=writer.gif_frames, render_fps=plan.n_frames / render_s,
        wall_s=time.perf_counter() - t_setup, setup_s=t0 - t_setup,
        encoder=_encoder_label(mp4_path is not None),
        gl_backend=imported_backend() or "default (glfw)", overlay=overlay.mode, _final=final)


def _encoder_label(mp4: bool) -> str:
    """What wrote the files, with versions (``VideoResult["encoder"]``)."""
    import imageio

    if not mp4:
        return f"GIF only (imageio {imageio.__version__}, pillow plugin)"
    return (f"libx264 (preset {X264_PRESET}, crf {X264_CRF}, yuv420p, {X264_THREADS} "
            f"threads) via imageio {imageio.__version__} (ffmpeg plugin, imageio-ffmpeg "
            f"{_require_imageio_ffmpeg().__version__})")


# ---- synthetic record for the benchmark ------------------------------------------------------
def _synthetic_record(N: int, duration: float, dt: float = 0.01) -> RunRecord:
    rng = np.random.default_rng(1)
    T = int(round(duration / dt)) + 1
    t = np.arange(T) * dt
    centre = np.column_stack([np.cos(2 * np.pi * np.arange(N) / N),
                              np.sin(2 * np.pi * np.arange(N) / N)]) * 0.5
    phase = rng.uniform(0, 2 * np.pi, N)
    ang = 1.5 * t[:, None] + phase[None, :]
    pos = centre[None] + 0.25 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    n_ev = max(1, int(3 * N * duration))
    times = np.sort(rng.uniform(0, duration, n_ev))
    agents = rng.integers(0, N, n_ev)
    events = EventLog(n_agents=N, agents=agents, times_s=times, dt_s=dt, n_steps=T - 1)
    errors = np.exp(-t)
    return RunRecord(times_s=t, positions=pos, velocities=np.zeros_like(pos), errors=errors,
                     estimates=np.zeros((1, N, N, 2)), estimate_times_s=np.zeros(1),
                     final_estimates=np.zeros((N, N, 2)), events=events,
                     nash_equilibrium=centre, dt_s=dt)
