"""The video settings of a scenario, checked when a video is to be made (see
:meth:`robots_nash.app.config.Setup.video_settings`)."""
from __future__ import annotations

from ...errors import ParameterError
from .schema import ScenarioError

__all__ = ["video_settings"]


def video_settings(setup) -> tuple[str, str | None]:
    """:meth:`~robots_nash.app.config.Setup.video_settings` of ``setup`` (its docstring says what is checked)."""
    from ...render.panel import LAYOUTS, frame_layout

    sc = setup.scenario
    o, sim = sc.output, sc.simulation
    odd = [f"output.{k}: expected an even number of pixels (H.264 / yuv420p video needs even frame sizes; "
           f"--no-video or output.video = false runs without one), got {v}"
           for k, v in (("width", o.width), ("height", o.height)) if v % 2]
    if odd:
        raise ScenarioError(setup.source, odd)
    layout, note = o.layout, None
    # not a refusal: files of releases before the panel set 640 x 480 frames (and `show` writes the default
    # out); a layout falls back to the smaller ones after it in LAYOUTS
    candidates = list(LAYOUTS[LAYOUTS.index(layout):])
    for kind in candidates:
        try:
            frame_layout(kind, o.width, o.height)
        except ParameterError as exc:
            if kind == candidates[-1]:
                raise ScenarioError(setup.source, [f"output.layout: expected a layout that fits a {o.width} x "
                                                   f"{o.height} frame (one of {', '.join(LAYOUTS)}), got '{kind}': "
                                                   f"{exc}"]) from None
            continue
        if kind != layout:
            note = (f"output: a {o.width} x {o.height} frame is too small for layout '{layout}'; drawing layout "
                    f"'{kind}' instead (set output.layout = '{kind}' to silence this, or a frame at least 1.5 "
                    f"times as wide as high for the panel)")
        layout = kind
        break
    try:
        from ...render.video import MAX_VIDEO_FRAMES, PLAN_BUDGET_BYTES, plan_problem, plan_size
    except ImportError:  # no video module here: `run` skips the video and says why
        return layout, note
    budget = min(sim.memory_gib * 2**30, PLAN_BUDGET_BYTES)
    size = plan_size(sim.duration_s, setup.game.n_agents, setup.game.dim, fps=o.fps, speed=o.speed, width=o.width,
                     height=o.height, layout=layout, gif=o.gif)
    problem = plan_problem(size, budget, MAX_VIDEO_FRAMES)
    if problem is not None:
        raise ScenarioError(setup.source, [
            f"output.speed / output.fps: expected {problem[0]}, got {problem[1]} for simulation.duration_s = "
            f"{sim.duration_s:g} at output.fps = {o.fps}, output.speed = {o.speed:g} (--no-video or output.video "
            f"= false runs without a video)"])
    return layout, note
