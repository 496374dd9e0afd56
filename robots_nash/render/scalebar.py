"""A metre scale bar in the view of the video's orthographic (``top``) camera.

The bar's length is the largest round length (1, 2 or 5 times a power of ten metres) not longer
than :data:`BAR_FRACTION` of the view's width, drawn as a dark bar with end ticks under its label
(``"1 m"``, ``"50 cm"``, ``"2 mm"``), white-haloed so that it reads on the floor and over a robot.
It sits in the view's top right corner (the robots of the demos start along the bottom edge, the
text box of the ``"view"`` layout is top left). Its pixel length is ``length_m / metres_per_px``
rounded to whole pixels; the top camera's metres per pixel are ``fovy / view_h`` (an orthographic
camera's ``fovy`` is the view's height in metres). A perspective camera has no single scale: no bar.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["BAR_FRACTION", "ScaleBar", "bar_label", "bar_length_m", "metres_per_px", "scale_bar"]

BAR_FRACTION = 0.2  # at most this fraction of the view's width


def metres_per_px(model, cam_id: int, view_h: int) -> float | None:
    """Metres per pixel of camera ``cam_id`` in a view ``view_h`` pixels high; None if it is not
    orthographic (a perspective view has no single scale)."""
    import mujoco

    if int(model.cam_projection[cam_id]) != int(mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC):
        return None
    return float(model.cam_fovy[cam_id]) / int(view_h)


def bar_length_m(view_width_m: float) -> float:
    """The largest 1, 2 or 5 times a power of ten (m) not above ``BAR_FRACTION * view_width_m`` (> 0)."""
    room = BAR_FRACTION * float(view_width_m)
    p = 10.0 ** math.floor(math.log10(room))
    return max(m * p for m in (1, 2, 5) if m * p <= room * (1 + 1e-12))


def bar_label(length_m: float) -> str:
    """``"2 m"`` from a metre up, ``"50 cm"`` from a centimetre, else ``"5 mm"``."""
    for factor, unit in ((1.0, "m"), (100.0, "cm"), (1000.0, "mm")):
        if length_m * factor >= 1 - 1e-9 or unit == "mm":
            return f"{round(length_m * factor, 6):g} {unit}"
    raise AssertionError("unreachable")


class ScaleBar:
    """The bar of one view, as a sprite blended into each frame.

    Parameters
    ----------
    m_per_px : float
        Metres per view pixel (:func:`metres_per_px`).
    view_w, view_h : int
        The view's size (pixels).
    unit : float
        Pixels per design pixel (``FrameLayout.unit``: the layouts are designed 720 px high).

    Attributes
    ----------
    length_m : float
        The bar's length (m), from :func:`bar_length_m` of the view's width.
    length_px : int
        The bar's length in pixels (``round(length_m / m_per_px)``), end ticks included.
    label : str
        Its label (:func:`bar_label`).
    x, y : int
        The sprite's top-left corner in the view (pixels, rows from the top).
    bar_row : int
        The view row of the bar's middle.
    """

    def __init__(self, m_per_px: float, view_w: int, view_h: int, unit: float) -> None:
        from PIL import Image, ImageDraw, ImageFont

        from .glyphs import font_path

        self.length_m = bar_length_m(view_w * m_per_px)
        self.length_px = int(round(self.length_m / m_per_px))
        self.label = bar_label(self.length_m)
        font = ImageFont.truetype(font_path(False), max(8, round(15 * unit)))
        halo, thick, tick = max(1, round(2 * unit)), max(2, round(3 * unit)), max(4, round(7 * unit))
        left, top, right, bottom = font.getbbox(self.label, stroke_width=halo)
        text_w, text_h = right - left, bottom - top
        w = max(self.length_px, text_w) + 2 * halo
        h = text_h + round(4 * unit) + tick + 2 * halo
        img = Image.new("RGBA", (w, h), (255, 255, 255, 0))
        draw = ImageDraw.Draw(img)
        ink, white = (34, 34, 34, 255), (255, 255, 255, 255)
        x0 = w - halo - self.length_px  # right-aligned: the bar ends at the sprite's right edge
        yb = h - halo - tick // 2 - thick // 2  # the bar's top row
        for colour, grow in ((white, halo), (ink, 0)):  # the halo first, the ink over it
            draw.rectangle([x0 - grow, yb - grow, x0 + self.length_px - 1 + grow, yb + thick - 1 + grow], fill=colour)
            for xt in (x0, x0 + self.length_px - thick):
                draw.rectangle([xt - grow, h - halo - tick - grow, xt + thick - 1 + grow, h - halo - 1 + grow],
                               fill=colour)
        draw.text((x0 + self.length_px / 2 - text_w / 2 - left, halo - top), self.label, font=font, fill=ink,
                  stroke_width=halo, stroke_fill=white)
        a = np.asarray(img, np.float32) / 255.0
        self.alpha = a[..., 3:4]
        self.rgb = (a[..., :3] * 255.0 * self.alpha).astype(np.float32)  # premultiplied
        margin = round(18 * unit)
        self.x, self.y = max(0, view_w - margin - w), min(margin, max(0, view_h - h))
        self.bar_row = self.y + yb + thick // 2
        self.bar_x = self.x + x0

    def paint(self, view: np.ndarray) -> None:
        """Blend the bar into ``view`` (view_h, view_w, 3) uint8, rows from the top (clipped to it)."""
        H, W = view.shape[:2]
        h, w = self.alpha.shape[:2]
        xb, yb = min(self.x + w, W), min(self.y + h, H)
        if xb <= self.x or yb <= self.y:
            return
        sub = view[self.y:yb, self.x:xb]
        a, rgb = self.alpha[:yb - self.y, :xb - self.x], self.rgb[:yb - self.y, :xb - self.x]
        sub[:] = (sub * (1.0 - a) + rgb + 0.5).astype(np.uint8)


def scale_bar(model, cam_id: int, layout) -> ScaleBar | None:
    """The :class:`ScaleBar` of ``layout``'s view seen by camera ``cam_id``; None for a perspective camera."""
    mpp = metres_per_px(model, cam_id, layout.view_h)
    return None if mpp is None else ScaleBar(mpp, layout.view_w, layout.view_h, layout.unit)
