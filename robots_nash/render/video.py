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
  the cumulative number of broadcasts after t = 0 (as ``EventLog.until``);
* a metre scale bar (top right of the view, top camera only: :mod:`robots_nash.render.scalebar`).

Timing: frame k shows simulated time ``k * speed / fps`` (real time for ``speed = 1``), so
there are ``floor(duration * fps / speed) + 1`` frames. ``trail_s`` is in seconds of *video*
(``trail_s * speed`` simulated seconds), ``flash_s`` in seconds of *simulated* time (a flash
says "broadcast within the last ``flash_s`` s"); a flash lasts at least 1.5 frames.

Pipeline (software GL shares the CPU with the encoder, so every per-frame cost counts), one
module per stage:

* :mod:`~robots_nash.render.planning`: the options, the plan's size and the inputs, checked
  before anything is allocated;
* :mod:`~robots_nash.render.plan`: everything per frame (poses, trail segments, flash
  intensities, counts, errors) precomputed with numpy before the first frame; the overlay geoms
  come from :class:`robots_nash.render.shapes.Overlay` (the same module the live viewer draws
  with), appended to the frame's ``MjvScene`` by one ``mujoco.mjv_addGeoms`` call;
* :mod:`~robots_nash.render.frames`: the calling thread renders (the GL context belongs to it)
  into a small pool of frame buffers, rows bottom-up (OpenGL's order);
  :mod:`~robots_nash.render.panel` paints the panel or strip of the other layouts;
* :mod:`~robots_nash.render.encode` and :mod:`~robots_nash.render.gif`: a writer thread hands the
  frames to ffmpeg (libx264) and Pillow while the next frame renders. Same frames give
  byte-identical files, written atomically (a temporary file renamed over ``path`` only when
  complete, so an interrupted export never leaves a truncated video).

The module imports MuJoCo lazily: importing it never needs OpenGL. Any failure to get a GL
context raises :class:`VideoUnavailable` with the reason from
:func:`robots_nash.render.glbackend.gl_status`. An encoder that cannot start or dies (a full
disk, a killed ffmpeg) raises :class:`VideoEncodeError`, an :class:`OSError` with the cause's
``errno`` (ENOSPC when the disk is full): a failure, never a video quietly skipped.

When no scale is given (no ``scene``, no ``scale`` in ``scene_kwargs`` or ``plant_options``) the
run, the NE, the targets and the origin are drawn about ``AUTO_SPAN_M`` = 2 m across. Call
:func:`robots_nash.render.glbackend.choose_backend` before mujoco's first import in the process
(:func:`write_video` does it too, which only helps if mujoco is not imported yet).
"""
from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, check_int, check_nonnegative, check_positive
from ..sim.record import RunRecord
from .bench import bare_fps, synthetic_record
from .encode import POOL_SIZE, X264_CODEC, X264_CRF, X264_PARAMS, X264_PRESET, X264_THREADS, Encoding, encoder_label
from .errors import VideoEncodeError, VideoUnavailable
from .frames import camera_id, check_framebuffer, fixed_camera, import_mujoco, make_offscreen, render_frames, require_gl
from .gif import GIF_MAX_FRAMES, GIF_MAX_WIDTH, GIF_TARGET_FPS
from .layout import LAYOUTS, FrameLayout, Projector, frame_layout
from .panel import Compositor, poster
from .plan import Plan
from .planning import (
    MAX_VIDEO_FRAMES,
    PLAN_BUDGET_BYTES,
    PlanSize,
    VideoOptions,
    check_frame_size,
    check_plan,
    check_record,
    plan_problem,
    plan_size,
)
from .scalebar import scale_bar
from .shapes import line_m

__all__ = ["AUTO_SPAN_M", "GIF_MAX_FRAMES", "GIF_MAX_WIDTH", "GIF_TARGET_FPS", "MAX_VIDEO_FRAMES", "PLAN_BUDGET_BYTES",
           "POOL_SIZE", "PlanSize", "VideoEncodeError", "VideoOptions", "VideoResult", "VideoUnavailable", "X264_CODEC",
           "X264_CRF", "X264_PARAMS", "X264_PRESET", "X264_THREADS", "benchmark_render", "line_m", "plan_problem",
           "plan_size", "write_video"]

AUTO_SPAN_M = 2.0  # without any scene options, the run's extent is drawn this big


class VideoResult(dict):
    """The facts :func:`write_video` returns; also path-like (``os.fspath`` gives the file).

    Keys: ``frames, width, height, fps, speed, path, gif_path, gif_frames,
    seconds_of_simulation, render_fps, wall_s, setup_s, encoder, gl_backend, overlay, layout,
    scale_bar_m`` (the scale bar's length in metres, None without one).
    """

    def __fspath__(self) -> str:
        return str(self["path"] or self["gif_path"])


class _Job(NamedTuple):
    """A video's checked inputs (see :func:`_check_inputs`)."""

    mp4_path: Path | None
    gif_path: Path | None
    fps: float
    speed: float
    trail_s: float
    flash_s: float
    width: int
    height: int
    layout: FrameLayout
    times: np.ndarray
    positions: np.ndarray


def _stills(stills: bool, lay, scene, comp, cam_id: int, record: RunRecord, final) -> dict:
    """``final_frame`` (the last frame) and ``poster_frame`` (every robot's path) when ``stills``."""
    if not stills:
        return {}
    project = comp.project if comp is not None else Projector(scene.model, cam_id, lay.view_w, lay.view_h)
    return {"final_frame": final, "poster_frame": poster(lay, scene, project, record, final)}


def write_video(record: RunRecord, path, *, graph=None, scene=None, scene_kwargs=None,
                plant_options=None, ne_positions=None, targets=None, gif_path=None,
                progress: Callable[[int, int], None] | None = None, options: VideoOptions | None = None,
                **option_fields) -> VideoResult:
    """Render ``record`` off-screen to an H.264 MP4 (and optionally a GIF); see the module docstring.

    Parameters
    ----------
    record : RunRecord
        The run; ``positions`` (T, N, n) with n = 1 or 2 are replayed, linearly interpolated
        to the frame times. After an MP4 is written, ``record.meta["video_path"]`` names it.
    path : str or Path
        Output file. A ``.gif`` suffix writes only a GIF there (no MP4); any other suffix
        writes H.264 in the container ffmpeg picks for it (``.mp4``).
    graph : Graph, optional
        Communication graph; its edges are drawn between the robots (none if omitted).
    scene : SceneInfo, optional
        A built scene; default ``build_scene(N, n, **kwargs)`` with kwargs from ``plant_options``
        (some of :data:`robots_nash.physics.mujoco_plant.SCENE_OPTIONS` as attributes), then
        ``scene_kwargs`` (:func:`~robots_nash.physics.scene.build_scene` arguments), then
        ``ne_positions`` (N, n) / ``targets`` (m, n) in strategy units (NE ghosts default to
        ``record.nash_equilibrium``).
    gif_path : str or Path, optional
        Also write a GIF there (about 10 frames/s, at most 480 px wide and 400 frames).
    progress : callable(frame, n_frames), optional
        Called about 100 times, last with ``frame == n_frames``.
    options : VideoOptions, optional
        ``fps, speed, width, height, camera, trail_s, flash_s, layout, caption, labels, stills``
        as one object (see :class:`VideoOptions`); ``**option_fields`` (any of them by name)
        override it.

    Returns
    -------
    VideoResult
        A dict (frames, width, height, fps, path, gif_path, seconds_of_simulation, render_fps,
        encoder, layout; ``final_frame`` and ``poster_frame`` with ``stills``) that ``os.fspath``
        turns into the written file.

    Raises
    ------
    ParameterError
        Bad sizes, rates or record shapes.
    VideoUnavailable
        No OpenGL context (or MuJoCo cannot be imported); the message says how to fix it.
    VideoEncodeError
        The encoder could not start or failed.
    """
    t_setup = time.perf_counter()
    o = VideoOptions.of(options, option_fields)
    job = _check_inputs(record, path, gif_path, progress, o)
    lay = job.layout
    mujoco = import_mujoco()
    if scene is None:
        scene = _build_scene(record, scene_kwargs, plant_options, ne_positions, targets)
    _check_scene(scene, job)
    model = scene.model
    cam_id = camera_id(mujoco, model, o.camera)
    require_gl()

    plan = Plan(scene, record, job.times, job.positions, graph, fps=job.fps, speed=job.speed,
                trail_s=job.trail_s, flash_s=job.flash_s / job.speed)  # the plan counts seconds of video
    comp = (Compositor(lay, record, plan.t, scene, cam_id, graph=_legend_graph(plan, graph), caption=o.caption,
                       labels=o.labels)
            if lay.kind != "view" else None)
    overlay = plan.overlay(line_m=line_m(scene, lay.view_w, lay.view_h))
    bar = scale_bar(model, cam_id, lay)
    off = make_offscreen(mujoco, model, lay.view_w, lay.view_h,
                         max_geom=model.ngeom + model.nsite + overlay.capacity + 64)  # sites are drawn too
    try:
        result = _export(mujoco, off, scene, (plan, overlay), cam_id, job, (progress, comp, bar), t_setup)
    finally:
        off.close()
    result.update(speed=job.speed, seconds_of_simulation=plan.duration, layout=lay.kind,
                  scale_bar_m=None if bar is None else bar.length_m)
    result.update(_stills(o.stills, lay, scene, comp, cam_id, record, result.pop("_final")))
    if job.mp4_path is not None and isinstance(getattr(record, "meta", None), dict):
        record.meta["video_path"] = str(job.mp4_path)  # what RunRecord.show() plays
    return result


def _check_inputs(record, path, gif_path, progress, o: VideoOptions) -> _Job:
    """The checked paths, rates, sizes, layout and record of a video (ParameterError naming the
    first bad one), before MuJoCo is imported."""
    path = Path(path)
    gif_only = path.suffix.lower() == ".gif"
    mp4_path = None if gif_only else path
    if gif_only and gif_path is not None and Path(gif_path) != path:
        raise ParameterError("gif_path", f"None when path is itself a GIF ({path})", gif_path)
    gif_path = path if gif_only else (Path(gif_path) if gif_path is not None else None)
    fps = check_positive("fps", o.fps)
    speed = check_positive("speed", o.speed)
    trail_s = check_nonnegative("trail_s", o.trail_s)
    flash_s = check_nonnegative("flash_s", o.flash_s)
    width, height = check_frame_size(o.width, o.height)
    if o.layout not in LAYOUTS:
        raise ParameterError("layout", f"one of {', '.join(LAYOUTS)}", o.layout)
    lay = frame_layout(o.layout, width, height)
    times, positions = check_record(record)
    check_plan(times, positions, fps, speed, width, height, gif_path is not None, lay.kind, trail_s)
    if progress is not None and not callable(progress):
        raise ParameterError("progress", "a callable(frame, n_frames) or None", progress)
    for p in (mp4_path, gif_path):
        if p is not None and not p.parent.is_dir():
            raise ParameterError("path", "a file in an existing directory", str(p))
    return _Job(mp4_path, gif_path, fps, speed, trail_s, flash_s, width, height, lay, times, positions)


def _check_scene(scene, job: _Job) -> None:
    """ParameterError unless ``scene`` has the record's robots and dimension and its framebuffer
    holds the frame."""
    if (scene.n_agents, scene.dim) != job.positions.shape[1:]:
        raise ParameterError("scene", f"a scene of {job.positions.shape[1]} robots with "
                             f"{job.positions.shape[2]}-D strategies (as the record)",
                             f"{scene.n_agents} robots, dim {scene.dim}")
    check_framebuffer(scene.model, job.width, job.height)


def _legend_graph(plan: Plan, graph):
    """What the panel's legend reads (its ``edges``): the fixed ``graph``, or for a graph that changes
    during the run the busiest frame's edges (the legend lists the link if any frame draws one)."""
    if plan.edge_sets is None:
        return graph
    return SimpleNamespace(edges=max(plan.edge_sets.values(), key=len))


def _export(mujoco, off, scene, drawing, cam_id, job: _Job, hooks, t_setup) -> VideoResult:
    """Render and encode every frame; ``drawing = (plan, overlay)``, ``hooks = (progress, Compositor,
    ScaleBar)`` (the last two may be None)."""
    (plan, overlay), mp4_path, gif_path = drawing, job.mp4_path, job.gif_path
    from .glbackend import imported_backend

    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = fixed_camera(mujoco, cam_id)
    off.gl.make_current()
    off.drop_invisible_skybox(data, cam)
    with Encoding(mp4_path, gif_path, fps=job.fps, width=job.width, height=job.height,
                  n_frames=plan.n_frames) as enc:
        t0 = time.perf_counter()
        final = render_frames(mujoco, off, plan, overlay, data, cam, enc.writer, hooks)
        enc.finish()
        render_s = time.perf_counter() - t0
        enc.commit()
    return VideoResult(
        frames=plan.n_frames, width=job.width, height=job.height, fps=job.fps,
        path=str(mp4_path) if mp4_path is not None else None,
        gif_path=str(gif_path) if gif_path is not None else None,
        gif_frames=enc.writer.gif_frames, render_fps=plan.n_frames / render_s,
        wall_s=time.perf_counter() - t_setup, setup_s=t0 - t_setup,
        encoder=encoder_label(mp4_path is not None),
        gl_backend=imported_backend() or "default (glfw)", overlay=overlay.mode, _final=final)


def _build_scene(record, scene_kwargs, plant_options, ne_positions, targets):
    """The scene a record is drawn in when the caller gave none (see :func:`write_video`)."""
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


def benchmark_render(n_agents: int = 5, width: int = 640, height: int = 480,
                     frames: int = 120, repeats: int = 1, layout: str = "view") -> dict:
    """Bare renderer vs full export frames/s, measured in one run.

    *Bare*: ``mujoco.Renderer.update_scene`` + ``render`` (which reads the pixels back) of
    the robot scene, for ``frames`` frames of a synthetic moving record (poses set per frame
    as the export does; shadows, reflections and skybox off; :func:`robots_nash.render.bench.bare_fps`).
    *Export*: :func:`write_video` of the same record with every overlay (trails, edges of a ring
    graph, flashes, text) to a temporary MP4; its frames/s runs from the first rendered frame until
    the encoder has finished (GL context creation is ``export_setup_s``; ffmpeg starts with the first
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
    width, height = check_frame_size(width, height)
    mujoco = import_mujoco()
    from ..physics.scene import build_scene

    fps = 30.0
    record = synthetic_record(n_agents, duration=(frames - 1) / fps)
    graph = graphs.ring(n_agents) if n_agents >= 3 else None
    scene = build_scene(n_agents, 2, ne_positions=record.nash_equilibrium,
                        targets=record.nash_equilibrium + 0.1)
    check_framebuffer(scene.model, width, height)
    qpos_frames = Plan(scene, record, record.times_s, record.positions, None, fps=fps,
                       speed=1.0, trail_s=0.0, flash_s=0.0).qpos
    bare, export, total, res = 0.0, 0.0, 0.0, {}
    for _ in range(repeats):
        bare = max(bare, bare_fps(mujoco, scene, qpos_frames, width, height))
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
