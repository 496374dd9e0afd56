"""What a video will be, checked before anything is drawn: its options, its size and its inputs.

:class:`VideoOptions` says how a video looks; :func:`plan_size` estimates from the numbers alone
what a video of a run would allocate and :func:`plan_problem` refuses one that is too long or too
big (the CLI asks before simulating); :func:`check_frame_size` and :func:`check_record` check the
frame size and the record a video is made of.

Timing: frame k shows simulated time ``k * speed / fps`` (real time for ``speed = 1``), so there
are ``floor(duration * fps / speed) + 1`` frames. ``trail_s`` is in seconds of *video*
(``trail_s * speed`` simulated seconds); ``flash_s`` in seconds of *simulated* time, so that a
flash says "this robot broadcast within the last ``flash_s`` s" at any speed (it lasts at least
1.5 frames, so that no broadcast falls between two frames unseen).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..options import with_fields
from .encode import POOL_SIZE
from .gif import GIF_MAX_FRAMES, GIF_MAX_WIDTH, gif_height
from .shapes import trail_segments

__all__ = ["FLASH_S", "MAX_VIDEO_FRAMES", "PLAN_BUDGET_BYTES", "PlanSize", "VideoOptions", "check_frame_size",
           "check_plan", "check_record", "plan_problem", "plan_size"]

#: Most frames a video may have (about 9 hours at 30 fps): more is a typo'd speed or fps.
MAX_VIDEO_FRAMES = 10**6
#: Memory the per-frame arrays of a video's plan may take (bytes); :func:`plan_size` estimates them.
PLAN_BUDGET_BYTES = 8 * 2**30
#: Default broadcast flash, seconds of simulated time (``output.flash_s`` has the same default). On the
#: default demo (``scenarios/coverage.toml``: a broadcast every 0.24 s per robot, median) it lights 40 %
#: of the frames x robots; the 0.4 s flash it replaces lit 99 %, so every robot glowed in every frame.
FLASH_S = 0.1


@dataclass(frozen=True)
class VideoOptions:
    """How a video looks (see :func:`robots_nash.render.video.write_video`).

    Attributes
    ----------
    fps : float
        Frames per second of the video (> 0).
    speed : float
        Simulated seconds per second of video (> 0).
    width, height : int
        Frame size in pixels: even, >= 16, at most the model's off-screen framebuffer
        (``<visual><global offwidth offheight>``, 1920 x 1080 in the robot scene).
    camera : str
        Camera name: ``"top"`` (orthographic, default) or ``"persp"``.
    trail_s : float
        Trail length in seconds of video (>= 0; 0 disables).
    flash_s : float
        Broadcast flash duration in seconds of *simulated* time (>= 0; 0 disables); at least 1.5
        frames (``1.5 * speed / fps`` simulated seconds) so that every broadcast shows.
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
    """

    fps: float = 30
    speed: float = 1.0
    width: int = 640
    height: int = 480
    camera: str = "top"
    trail_s: float = 3.0
    flash_s: float = FLASH_S
    layout: str = "view"
    caption: str = ""
    labels: bool = True
    stills: bool = False

    @classmethod
    def of(cls, options: VideoOptions | None, extra: dict) -> VideoOptions:
        """``options`` with the fields in ``extra`` replaced (unknown names: ParameterError)."""
        return with_fields(cls, options, extra, "video")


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
    # per frame: the plan's times, interpolated / scaled positions (and interp's temporaries), world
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
        fixed += 4.0 * GIF_MAX_FRAMES * gw * gif_height(width, height, gw)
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


def check_frame_size(width, height) -> tuple[int, int]:
    """``(width, height)`` as ints: each even and >= 16 pixels (else ParameterError naming it)."""
    for name, val in (("width", width), ("height", height)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 16:
            raise ParameterError(name, "an integer >= 16 (pixels)", val)
        if val % 2:
            raise ParameterError(name, "an even number of pixels (H.264 / yuv420p needs even "
                                       "frame sizes)", val)
    return int(width), int(height)


def check_plan(times, positions, fps: float, speed: float, width: int, height: int, gif: bool, layout: str,
               trail_s: float) -> None:
    """Refuse a video whose plan :func:`plan_problem` refuses, before anything is allocated."""
    size = plan_size(float(times[-1]), positions.shape[1], positions.shape[2], fps=fps, speed=speed, width=width,
                     height=height, trail_s=trail_s, layout=layout, gif=gif)
    problem = plan_problem(size)
    if problem is not None:
        raise ParameterError("fps / speed", problem[0], f"{problem[1]} (fps = {fps:g}, speed = {speed:g})")


def check_record(record) -> tuple[np.ndarray, np.ndarray]:
    """``(times_s (T,), positions (T, N, n))`` of ``record`` as floats, checked: T >= 1, n = 1 or 2,
    finite, times non-decreasing (else ParameterError)."""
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
