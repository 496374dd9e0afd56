"""Where the MuJoCo view sits in a video frame (:func:`frame_layout`), and where a world point
lands in that view (:class:`Projector`).

Three layouts (``VideoOptions.layout``, see :mod:`robots_nash.render.panel`): ``"panel"`` (a
square view of side ``height`` on the left, a side panel on the right), ``"scene"`` (the view
under a HUD strip) and ``"view"`` (the view alone). The robots' pixel positions come from the
camera's own pose and ``fovy`` (orthographic: fovy metres are the view's height; perspective: a
pinhole with vertical angle fovy), the same maps MuJoCo renders with.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["LAYOUTS", "MIN_VIEW_PX", "PANEL_MIN_ASPECT", "FrameLayout", "Projector", "frame_layout", "strip_height"]

LAYOUTS = ("panel", "scene", "view")
#: The panel layout needs a frame at least this many times wider than high (a view of side
#: ``height`` and a panel at least half as wide).
PANEL_MIN_ASPECT = 1.5
#: The smallest view (pixels high) the scene layout leaves under its HUD strip.
MIN_VIEW_PX = 16


@dataclass(frozen=True)
class FrameLayout:
    """Where the MuJoCo view sits in a ``width`` x ``height`` frame.

    Attributes
    ----------
    kind : str
        One of :data:`LAYOUTS`.
    width, height : int
        Frame size (pixels).
    view_x, view_y, view_w, view_h : int
        The view's rectangle in the frame, pixels, rows counted from the top.
    """

    kind: str
    width: int
    height: int
    view_x: int
    view_y: int
    view_w: int
    view_h: int

    @property
    def unit(self) -> float:
        """Pixels per "design pixel" (the layout is designed at 720 px high)."""
        return self.height / 720.0


def frame_layout(kind: str, width: int, height: int) -> FrameLayout:
    """The view rectangle of layout ``kind`` in a frame of ``width`` x ``height`` pixels.

    Raises
    ------
    ParameterError
        Unknown ``kind``, a frame too narrow for the panel (``width < 1.5 * height``), or too low
        for the scene's HUD strip to leave a view of ``MIN_VIEW_PX`` pixels.
    """
    if kind not in LAYOUTS:
        raise ParameterError("layout", f"one of {', '.join(LAYOUTS)}", kind)
    if kind == "view":
        return FrameLayout(kind, width, height, 0, 0, width, height)
    if kind == "panel":
        need = 2 * math.ceil(PANEL_MIN_ASPECT * height / 2)
        if width < need:
            raise ParameterError("width", f">= {need} pixels for layout 'panel' at height {height} (a square view "
                                          f"of side height plus a panel; e.g. 1280 x 720 or 1920 x 1080), or "
                                          f"layout 'scene'", width)
        return FrameLayout(kind, width, height, 0, 0, height, height)
    strip = strip_height(height)
    if height - strip < MIN_VIEW_PX:  # the strip would leave no view (or a negative one)
        raise ParameterError("height", f">= {strip + MIN_VIEW_PX} pixels for layout 'scene' (a HUD strip of {strip} "
                                       f"px over a view of at least {MIN_VIEW_PX} px), or layout 'view'", height)
    return FrameLayout(kind, width, height, 0, strip, width, height - strip)


def strip_height(height: int) -> int:
    """The HUD strip of the scene layout: about 6 % of the frame, even, at least 20 px."""
    return max(20, 2 * round(0.03 * height))




class Projector:
    """World points -> pixel (column, row-from-top) in a ``w`` x ``h`` view of camera ``cam_id``."""

    def __init__(self, model, cam_id: int, w: int, h: int) -> None:
        import mujoco

        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        self.pos = np.array(data.cam_xpos[cam_id])
        self.rot = np.array(data.cam_xmat[cam_id]).reshape(3, 3)  # columns: camera x, y, z in world
        self.ortho = int(model.cam_projection[cam_id]) == int(mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC)
        fovy = float(model.cam_fovy[cam_id])
        self.f = h / fovy if self.ortho else (h / 2) / math.tan(math.radians(fovy) / 2)
        self.w, self.h = w, h

    def __call__(self, P: np.ndarray) -> np.ndarray:
        d = (np.asarray(P, float) - self.pos) @ self.rot
        if self.ortho:
            u, v = d[..., 0] * self.f, d[..., 1] * self.f
        else:
            z = np.minimum(d[..., 2], -1e-9)
            u, v = self.f * d[..., 0] / -z, self.f * d[..., 1] / -z
        return np.stack([self.w / 2 + u, self.h / 2 - v], axis=-1)

    def metres_to_px(self, r: float, P: np.ndarray) -> np.ndarray:
        """Approximate pixel radius of a sphere of radius ``r`` (m) at each point ``P`` (..., 3)."""
        if self.ortho:
            return np.full(np.shape(P)[:-1], r * self.f)
        d = (np.asarray(P, float) - self.pos) @ self.rot
        return r * self.f / np.maximum(-d[..., 2], 1e-9)

