"""``render()`` of the environment: the video's frame of the run so far, as an RGB array.

One adapter over the render layer's public pieces: the video's scene options and overlay
plan (:class:`robots_nash.render.overlay.Plan` and the :class:`~robots_nash.render.overlay.Overlay`
it draws with, appended to the scene through MuJoCo's public ``mjv_addGeoms``)
and its text box, drawn with MuJoCo's public rendering API into an off-screen buffer of the
scenario's output size. When the overlay module changes, :meth:`FrameRenderer.frame` is the
one place to re-point. MuJoCo and OpenGL are imported only when a frame is asked for.
"""
from __future__ import annotations

import math

import numpy as np

from ..app.config.schema import ScenarioError
from ..render.layout import frame_layout
from ..render.overlay import Plan
from ..render.scalebar import scale_bar
from ..render.video import PLAN_BUDGET_BYTES, VideoOptions, VideoUnavailable, line_m, plan_problem, plan_size

__all__ = ["FrameRenderer"]


def _check_plan(setup, o: VideoOptions) -> None:
    """Refuse, before any GL work, a scenario whose last frame's plan (one frame per step, trails over
    ``trail_s * output.speed`` simulated seconds) would not fit the video's memory budget."""
    sim = setup.scenario.simulation
    size = plan_size(sim.duration_s, setup.game.n_agents, setup.game.dim, fps=o.speed / sim.dt_s, speed=o.speed,
                     width=o.width, height=o.height, trail_s=o.trail_s, layout="view")
    problem = plan_problem(size, min(sim.memory_gib * 2**30, PLAN_BUDGET_BYTES), max_frames=math.inf)
    if problem is not None:
        raise ScenarioError(setup.source, [f"output.speed: expected {problem[0]} for render() (a frame per step "
                                           f"of simulation.dt_s), got {problem[1]} at output.speed = {o.speed:g}"])


class FrameRenderer:
    """An off-screen GL context showing the scenario's scene as the video draws it.

    Parameters
    ----------
    setup : Setup
        The scenario: its ``[plant]`` options, NE ghosts, targets and ``[output]`` size,
        camera, speed (trails and flashes last as in the video).

    Raises
    ------
    VideoUnavailable
        No OpenGL context can be made here (the message says why and how to fix it).
    ScenarioError
        The frame's plan would not fit the video's memory budget (e.g. a tiny ``output.speed``:
        trails over a few microseconds of a long run).
    """

    def __init__(self, setup):
        from ..render.glbackend import choose_backend, gl_status

        o = setup.scenario.output
        self.options = VideoOptions(fps=o.fps, speed=o.speed, width=o.width, height=o.height, camera=o.camera,
                                    flash_s=o.flash_s)
        _check_plan(setup, self.options)  # before any GL work

        choose_backend()
        try:
            import mujoco
        except Exception as exc:  # a MUJOCO_GL that MuJoCo refuses fails the import
            raise VideoUnavailable(f"render() needs MuJoCo with OpenGL: `import mujoco` failed ({exc})") from exc
        ok, reason = gl_status()
        if not ok:
            raise VideoUnavailable(f"render() needs an OpenGL context: {reason}")
        from ..physics.mujoco_plant import SCENE_OPTIONS
        from ..physics.scene import build_scene

        plant = setup.scenario.plant
        kwargs = {k: getattr(plant, k) for k in SCENE_OPTIONS
                  if getattr(plant, k, None) is not None and k not in ("integrator",)}
        self.mj = mj = mujoco
        self.scene = build_scene(setup.game.n_agents, setup.game.dim, **kwargs, **setup.scene_extras())
        model = self.model = self.scene.model
        self.data = mj.MjData(model)
        mj.mj_forward(model, self.data)
        w, h = self.options.width, self.options.height
        self.gl = mj.GLContext(w, h)
        self.gl.make_current()
        self.con = mj.MjrContext(model, 100 if h <= 360 else (150 if h <= 600 else 200))
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        self.mjv = mj.MjvScene(model, maxgeom=model.ngeom + 4000)
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_FOG", "mjRND_HAZE"):
            if hasattr(mj.mjtRndFlag, flag):
                self.mjv.flags[getattr(mj.mjtRndFlag, flag)] = 0
        self.opt = mj.MjvOption()
        self.cam = mj.MjvCamera()
        self.cam.type = mj.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_CAMERA, self.options.camera)
        self.rect = mj.MjrRect(0, 0, w, h)
        self._buf = np.empty((h, w, 3), np.uint8)
        self.bar = scale_bar(model, self.cam.fixedcamid, frame_layout("view", w, h))  # as the video's view

    def frame(self, record, setup) -> np.ndarray:
        """The video's last frame of ``record`` (the run so far): (H, W, 3) uint8, top row first."""
        o, mj = self.options, self.mj
        # one frame per step, so the last frame is now; trails and flashes span the video's seconds
        fps = o.speed / record.dt_s
        plan = Plan(self.scene, record, record.times_s, record.positions, setup.graph, fps=fps, speed=o.speed,
                    trail_s=o.trail_s, flash_s=max(o.flash_s / o.speed, 1.5 / o.fps))  # video seconds
        k = plan.n_frames - 1
        self.data.qpos[plan.qpos_adr] = plan.qpos[k]
        mj.mj_kinematics(self.model, self.data)
        mj.mj_camlight(self.model, self.data)
        self.gl.make_current()
        mj.mjv_updateScene(self.model, self.data, self.opt, None, self.cam, int(mj.mjtCatBit.mjCAT_ALL), self.mjv)
        plan.overlay(line_m(self.scene, o.width, o.height)).draw(self.mjv, plan.frame(k))
        mj.mjr_render(self.rect, self.mjv, self.con)
        labels, values = plan.text(k)
        mj.mjr_overlay(int(mj.mjtFont.mjFONT_NORMAL), int(mj.mjtGridPos.mjGRID_TOPLEFT), self.rect, labels, values,
                       self.con)
        mj.mjr_readPixels(self._buf, None, self.rect, self.con)
        out = np.flipud(self._buf).copy()  # OpenGL reads bottom-up
        if self.bar is not None:
            self.bar.paint(out)
        return out

    def close(self) -> None:
        if getattr(self, "con", None) is not None:
            self.gl.make_current()
            self.con.free()
            self.con = None
        if getattr(self, "gl", None) is not None:
            self.gl.free()
            self.gl = None
