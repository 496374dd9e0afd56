"""Frame production: MuJoCo renders the robot scene off-screen, frame after frame.

The calling thread renders (the GL context belongs to it) with the public API
(``mujoco.GLContext``, ``mjr_render``, ``mjr_overlay``, ``mjr_readPixels``) into a small pool of
frame buffers, rows bottom-up (OpenGL's order); the skybox is switched off when the camera cannot
see it (the top view). :func:`render_frames` poses the robots of each frame, appends the overlay
geoms, renders, lets the :class:`~robots_nash.render.panel.Compositor` paint the panel or strip,
and queues the frame to the writer thread (:mod:`robots_nash.render.encode`).

MuJoCo is imported lazily (:func:`import_mujoco`): importing this module never needs OpenGL. Any
failure to get a GL context raises :class:`~robots_nash.render.errors.VideoUnavailable` with the
reason from :func:`robots_nash.render.glbackend.gl_status`.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .errors import VideoUnavailable

__all__ = ["Offscreen", "camera_id", "check_framebuffer", "fixed_camera", "import_mujoco", "make_offscreen",
           "pose", "render_frames", "require_gl"]


def import_mujoco():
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


def require_gl() -> None:
    """Raise :class:`VideoUnavailable` unless a GL context can be made in this process.

    Asked *before* any context of our own: after one failed ``mjr_makeContext`` another
    attempt aborts the process (see :func:`robots_nash.render.glbackend.gl_status`).
    """
    from .glbackend import gl_status

    ok, reason = gl_status()
    if not ok:
        raise VideoUnavailable(reason)


def pose(mujoco, model, data) -> None:
    """Poses of bodies, geoms, cameras and lights for the qpos just written.

    ``mj_kinematics`` alone leaves ``cam_xpos`` / ``cam_xmat`` untouched (zero before any
    ``mj_forward``), which would render from the origin; ``mj_camlight`` updates them.
    """
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def fixed_camera(mujoco, cam_id: int):
    """An ``MjvCamera`` looking through the model's camera ``cam_id``."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = cam_id
    return cam


def camera_id(mujoco, model, camera) -> int:
    """The id of the camera named ``camera`` (ParameterError listing the names if there is none)."""
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, str(camera))
    if cid < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ParameterError("camera", f"one of {names}", camera)
    return cid


def check_framebuffer(model, width: int, height: int) -> None:
    """ParameterError unless ``width`` x ``height`` fits the model's off-screen framebuffer."""
    offw, offh = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
    for name, val, lim, attr in (("width", width, offw, "offwidth"),
                                 ("height", height, offh, "offheight")):
        if val > lim:
            raise ParameterError(name, f"<= {lim} pixels, the model's off-screen framebuffer "
                                       f"{offw}x{offh} (<visual><global {attr}>)", val)


class Offscreen:
    """A GL context, an ``MjrContext`` on the off-screen buffer and an ``MjvScene``.

    Public MuJoCo API only (``mujoco.GLContext``, ``mjv_updateScene``, ``mjr_render``,
    ``mjr_overlay``, ``mjr_readPixels``). Frames are read bottom-up (OpenGL's row order, no
    flip copy here): ffmpeg flips them for free (``-vf vflip`` only negates the line
    stride), Pillow for the GIF (:class:`~robots_nash.render.encode.Mp4Sink`,
    :class:`~robots_nash.render.gif.GifSink`).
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
        """The scene of ``data`` seen by ``camera`` (``mjv_updateScene``)."""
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
        """Free the MuJoCo and GL contexts (once)."""
        if self.con is not None:
            if self.gl is not None:
                self.gl.make_current()
            self.con.free()
            self.con = None
        if self.gl is not None:
            self.gl.free()
            self.gl = None


def make_offscreen(mujoco, model, width: int, height: int, max_geom: int) -> Offscreen:
    """Call after :func:`require_gl`; a failure here is recorded so nobody retries."""
    from .glbackend import note_failure

    try:
        off = Offscreen(mujoco, model, width, height, max(1000, int(max_geom)))
    except Exception as exc:  # ImportError, FatalError, AttributeError... (see glbackend)
        reason = (f"no OpenGL context: creating a {width}x{height} context failed "
                  f"({type(exc).__name__}: {exc})")
        note_failure(reason)
        raise VideoUnavailable(reason) from exc
    return off


def render_frames(mujoco, off, plan, overlay, data, cam, writer, hooks) -> np.ndarray:
    """Render every frame into a free buffer of ``writer`` and queue it; returns the last frame
    (rows from the top). ``hooks`` is ``(progress callback or None, Compositor or None, ScaleBar or
    None)``: the bar is blended into the view before the Compositor paints around it."""
    progress, comp, bar = hooks
    final = None
    model = off.model
    every = max(1, plan.n_frames // 100)
    qpos, adr = data.qpos, plan.qpos_adr
    for k in range(plan.n_frames):
        qpos[adr] = plan.qpos[k]
        pose(mujoco, model, data)
        off.update(data, cam)
        overlay.draw(off.scene, plan.frame(k))
        frame = writer.free.get()
        if writer.error is not None:
            raise writer.error
        if comp is None:
            off.render(frame, plan.text(k))
            if bar is not None:
                bar.paint(frame[::-1])
        else:  # the view into its place in the frame, then the panel / strip around it
            view = comp.view_buffer(frame)
            off.render(view)
            if bar is not None:
                bar.paint(view[::-1])
            comp.compose(frame, k)
        if k == plan.n_frames - 1:
            final = frame[::-1].copy()
        writer.todo.put((k, frame))
        if progress is not None and ((k + 1) % every == 0 or k + 1 == plan.n_frames):
            progress(k + 1, plan.n_frames)
    return final
