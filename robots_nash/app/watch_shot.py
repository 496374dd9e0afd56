"""The P key of ``robots-nash watch``: a PNG of what the viewer window shows, never over a file.

MuJoCo's Python viewer offers no way to read its window's pixels, so the picture is rendered
again, in the main thread, with MuJoCo's public off-screen API on the same model and data:
the viewer's camera, visual options and rendering flags (copied under its lock), the same
overlay geoms and robot numbers (:meth:`LiveRun.add_geoms
<robots_nash.app.watch.LiveRun.add_geoms>`), the same HUD and key-help boxes (``mjr_overlay``)
and the same live plots (``mjr_figure``), at the window's size (scaled down to the model's
off-screen framebuffer, ``<visual><global offwidth offheight>``, when the window is larger).
The viewer's own side panels (``--ui``) are not in it.

The GL context is made at the first P (a hidden window with ``MUJOCO_GL=glfw``) and freed when
the viewer closes. Files are ``watch-0001.png``, ``watch-0002.png``... in the directory of
``watch --out DIR`` (default: the current one); each is created exclusively (``open(..., "xb")``):
a name that exists, whoever wrote it, is skipped, never replaced.
"""
from __future__ import annotations

import copy
import io
from pathlib import Path

import numpy as np

from .watch_view import mj_figures

__all__ = ["SHOT_FONT_SCALE", "SHOT_PREFIX", "Screenshots", "shot_size", "viewer_view"]

SHOT_PREFIX = "watch"
#: ``MjrContext`` font scale of the screenshot: the viewer's at about 96 dpi (it picks 100, 150,
#: ... from the screen's pixel density).
SHOT_FONT_SCALE = 100


def shot_size(viewport: tuple[int, int], limit: tuple[int, int]) -> tuple[int, int]:
    """(width, height) of the screenshot of a ``viewport`` (w, h) window: the same, or scaled
    down with its aspect ratio kept to fit ``limit`` (the off-screen framebuffer's w, h)."""
    w, h = max(int(viewport[0]), 1), max(int(viewport[1]), 1)
    f = min(1.0, limit[0] / w, limit[1] / h)
    return max(1, int(w * f)), max(1, int(h * f))


class Screenshots:
    """Numbered PNG screenshots of a live run in ``directory``.

    Parameters
    ----------
    directory : Path
        Where the files go (made if missing).
    prefix : str
        File names are ``{prefix}-{k:04d}.png``, k = 1, 2, ... (the first free one).
    """

    def __init__(self, directory: Path, prefix: str = SHOT_PREFIX):
        self.directory, self.prefix = Path(directory), prefix
        self.saved: list[Path] = []
        self._k = 1
        self._gl = self._con = self._scene = None

    # -- the file
    def write(self, image: np.ndarray) -> Path:
        """Write ``image`` (H, W, 3) uint8, rows from the top, as the next free name; returns it."""
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8), "RGB").save(buf, format="PNG")
        self.directory.mkdir(parents=True, exist_ok=True)
        while True:
            path = self.directory / f"{self.prefix}-{self._k:04d}.png"
            self._k += 1
            try:
                with open(path, "xb") as f:  # exclusive: an existing file (ours or not) is never replaced
                    f.write(buf.getvalue())
            except FileExistsError:
                continue
            self.saved.append(path)
            return path

    # -- the picture
    def render(self, mujoco, run, view, size: tuple[int, int]) -> np.ndarray:
        """What the window shows, rendered off-screen at ``size`` (w, h): (H, W, 3) uint8 from the top.

        ``view`` is ``(camera, option, flags)``: copies of the viewer's ``cam``, ``opt`` and
        ``user_scn.flags`` (or None for this scene's defaults)."""
        model = run.plant.model
        cam, opt, flags = view
        self._context(mujoco, model, run)
        self._gl.make_current()
        scn, con = self._scene, self._con
        if flags is not None:
            scn.flags[:] = flags
        w, h = shot_size(size, (model.vis.global_.offwidth, model.vis.global_.offheight))
        rect = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjv_updateScene(model, run.plant.data, opt, None, cam, int(mujoco.mjtCatBit.mjCAT_ALL), scn)
        run.add_geoms(scn)
        mujoco.mjr_render(rect, scn, con)
        for font, grid, left, right in run.text_boxes(mujoco):
            mujoco.mjr_overlay(font, grid, rect, left, right, con)
        for frect, fig in mj_figures(mujoco, run.figure_data(), rect):
            mujoco.mjr_figure(frect, fig, con)
        rgb = np.empty((h, w, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, rect, con)
        return rgb[::-1]

    def take(self, mujoco, run, view, size: tuple[int, int]) -> Path:
        """Render (:meth:`render`) and write (:meth:`write`); returns the file written."""
        return self.write(self.render(mujoco, run, view, size))

    def _context(self, mujoco, model, run) -> None:
        if self._con is not None:
            return
        offw, offh = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        self._gl = mujoco.GLContext(offw, offh)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, SHOT_FONT_SCALE)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, run.geom_budget()))

    def close(self) -> None:
        """Free the GL and MuJoCo contexts (if a screenshot made them)."""
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None


def viewer_view(handle) -> tuple:
    """``(camera, option, flags)`` of the viewer ``handle``, copied (call under its lock)."""
    flags = None if handle.user_scn is None else np.array(handle.user_scn.flags)
    return copy.deepcopy(handle.cam), copy.deepcopy(handle.opt), flags
