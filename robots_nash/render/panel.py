"""Frame layouts of the video: the MuJoCo view plus a side panel or a HUD strip, painted with numpy.

Three layouts (``VideoOptions.layout``):

``"panel"``
    A square MuJoCo view on the left (side = frame height, the arena filling it) and a side
    panel on the right: the scenario line, a legend (robot colours and numbers, target, NE
    ghost, broadcast flash, communication edge; the safety disc D/2 and "filter acting" when the
    safety filter ran), the live readout (time, error, broadcasts)
    and two live plots with a cursor at the current time: the error ``max_i ||x_i - x_i*||``
    on a log axis (the paper's convergence figures) and a broadcast raster (agent against
    time, the paper's Fig. 5), both drawn up to the current frame. 1280 x 720 by default;
    the panel needs ``width >= PANEL_MIN_ASPECT * height``.
``"scene"``
    The MuJoCo view under a HUD strip (time, error, broadcasts, scenario line): nothing is
    drawn over the arena.
``"view"``
    The MuJoCo view alone with MuJoCo's own text box over its top-left corner (the layout of
    earlier releases; :func:`robots_nash.render.video.write_video`'s default).

In ``"panel"`` and ``"scene"`` each robot wears its number (1..N, as in the paper) beside it,
for up to ``MAX_LABELS`` robots.

How it stays cheap: :class:`Compositor` draws everything that does not move once, with
matplotlib, into numpy images: the panel with empty plots, the same panel with the whole
run plotted, the digits of the readout on the panel's background, one sprite per robot
number. Per frame it only copies: the empty panel, the columns of the full plots left of the
cursor (a plot "filled up to the current time" is the full plot revealed up to the cursor's
column), the cursor column, the readout's glyphs, and blends the small number sprites at the
robots' projected positions. Frames are bottom-up (OpenGL's row order, see
:mod:`robots_nash.render.video`); everything here works on the row-reversed view
``frame[::-1]``, which costs nothing.

The robots' pixel positions come from the camera's own pose and ``fovy`` (orthographic: fovy
metres are the view's height; perspective: a pinhole with vertical angle fovy), the same maps
MuJoCo renders with; :meth:`Compositor.project` exposes it (the poster frame uses it too).

The layout's geometry lives in :mod:`robots_nash.render.layout`, the static images in
:mod:`robots_nash.render.figures`, the glyphs in :mod:`robots_nash.render.glyphs`; this module
paints each frame.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .figures import BACKGROUND, TEXT_RGB, draw_panel, draw_strip, poster
from .glyphs import Glyphs, label_sprites
from .layout import LAYOUTS, MIN_VIEW_PX, PANEL_MIN_ASPECT, FrameLayout, Projector, frame_layout
from .sampling import broadcast_counts, interp, world_points

__all__ = ["BACKGROUND", "CURSOR_RGB", "LAYOUTS", "MAX_LABELS", "MIN_VIEW_PX", "PANEL_MIN_ASPECT", "Compositor",
           "FrameLayout", "Projector", "frame_layout", "poster"]

MAX_LABELS = 40  # robot number labels beyond this many robots would only clutter the view
CURSOR_RGB = (220, 20, 20)


class Compositor:
    """Paints the panel or the HUD strip and the robot numbers into each frame.

    Parameters
    ----------
    layout : FrameLayout
        From :func:`frame_layout`; kind ``"panel"`` or ``"scene"``.
    record : RunRecord
        The run (``times_s``, ``positions``, ``errors``, ``events``, ``nash_equilibrium``).
    frame_times : numpy.ndarray
        (F,) simulated time of each frame (s).
    scene : SceneInfo
        The rendered scene (colours, scale, which markers exist).
    cam_id : int
        The camera rendered (for the robots' pixel positions).
    graph : Graph, optional
        Drawn as edges; the legend lists the edge only if there is one.
    caption : str
        The scenario line; a first line ending in ``"\\n"`` is the title.
    labels : bool
        Robot numbers beside the robots (up to :data:`MAX_LABELS` robots).

    Attributes
    ----------
    legend : list of str
        The legend's entries below the robots, in order (empty for the ``"scene"`` strip).
    swatches : list of (str, int or None, float, float)
        ``(label, robot, x, y)``: each legend swatch's centre in the panel image (pixels); ``robot``
        is the robot whose colour it shows (None: a neutral swatch). See :mod:`robots_nash.render.legend`.
    """

    def __init__(self, layout: FrameLayout, record, frame_times: np.ndarray, scene, cam_id: int, *,
                 graph=None, caption: str = "", labels: bool = True) -> None:
        if layout.kind not in ("panel", "scene"):
            raise ParameterError("layout", "'panel' or 'scene' for a Compositor", layout.kind)
        self.layout, self.scene = layout, scene
        self.t = np.asarray(frame_times, float)
        self.n_frames = len(self.t)
        times = np.asarray(record.times_s, float)
        X = interp(times, np.asarray(record.positions, float), self.t)
        errors = np.asarray(getattr(record, "errors", np.full(len(times), np.nan)), float)
        if errors.shape != times.shape:
            errors = np.full(len(times), np.nan)
        self.errors = interp(times, errors, self.t)
        self.events = getattr(record, "events", None)
        self.counts = broadcast_counts(self.events, self.t, scene.n_agents)
        self.duration = float(times[-1])
        self.project = Projector(scene.model, cam_id, layout.view_w, layout.view_h)
        world = world_points(scene, X)  # (F, N, 3)
        self.pixels = self.project(world)  # (F, N, 2) in the view
        self.view_buf = (np.empty((layout.view_h, layout.view_w, 3), np.uint8) if layout.kind == "panel"
                         else None)
        u = layout.unit
        self.glyphs = Glyphs(round(17 * u), TEXT_RGB, BACKGROUND)
        self.labels = None
        if labels and scene.n_agents <= MAX_LABELS:
            self.labels = label_sprites(scene.n_agents, round(15 * u), TEXT_RGB)
            self.label_gap = self.project.metres_to_px(scene.robot_radius_m, world) * 0.75 + 2 * u  # (F, N)
        if layout.kind == "panel":
            self.x_paint, self.y_paint = layout.view_w, 0
            art = draw_panel(layout, scene, record, graph, caption, self.glyphs)
        else:
            self.x_paint, self.y_paint = 0, 0
            art = draw_strip(layout, self.glyphs, caption)
        self.empty, self.full = art.empty, art.full
        self.fields: list[tuple[int, int, str]] = art.fields  # (x, y, format) of the readout values
        self.plots: list[tuple[int, int, int, int]] = art.plots  # plot areas (x0, y0, x1, y1) in the image
        self.legend: list[str] = art.legend
        self.swatches: list = art.swatches

    # -- per frame
    def view_buffer(self, frame: np.ndarray) -> np.ndarray:
        """The contiguous (view_h, view_w, 3) buffer MuJoCo reads the view into, for ``frame``
        (bottom-up rows): the frame's own bottom rows in the scene layout, a scratch buffer that
        :meth:`compose` copies in the panel layout."""
        if self.view_buf is not None:
            return self.view_buf
        return frame[:self.layout.view_h]

    def compose(self, frame: np.ndarray, k: int) -> None:
        """Paint frame ``k`` around (and on) the view just read into :meth:`view_buffer`."""
        lay = self.layout
        top = frame[::-1]  # rows from the top; a view, no copy
        if self.view_buf is not None:  # the panel layout: the view fills the frame's height
            frame[:, lay.view_x:lay.view_x + lay.view_w] = self.view_buf
        h, w = self.empty.shape[:2]
        x0, y0 = self.x_paint, self.y_paint
        region = top[y0:y0 + h, x0:x0 + w]
        region[:] = self.empty
        if self.plots:
            frac = 0.0 if self.duration <= 0 else min(1.0, self.t[k] / self.duration)
            lw = max(2, round(3 * lay.unit))  # >= 2 px: yuv420p halves the chroma resolution
            for px0, py0, px1, py1 in self.plots:
                c = px0 + int(round(frac * (px1 - px0)))
                region[py0:py1, px0:c] = self.full[py0:py1, px0:c]
                region[py0:py1, max(px0, c - lw // 2):min(px1 + 1, c - lw // 2 + lw)] = CURSOR_RGB
        for x, y, kind in self.fields:
            img = self.glyphs.render(self._value(kind, k))
            part = region[y:y + img.shape[0], x:x + img.shape[1]]  # clipped at the panel's edge (tiny frames)
            part[:] = img[:part.shape[0], :part.shape[1]]
        if self.labels is not None:
            self._paint_labels(top, k)

    def _value(self, kind: str, k: int) -> str:
        if kind == "time":
            return f"{self.t[k]:.2f} s".ljust(9)
        if kind == "error":
            e = self.errors[k]
            return f"{e:.2e}" if np.isfinite(e) else "n/a     "
        return f"{int(self.counts[k])}".ljust(9)

    def _paint_labels(self, top: np.ndarray, k: int) -> None:
        lay = self.layout
        view = top[lay.view_y:lay.view_y + lay.view_h, lay.view_x:lay.view_x + lay.view_w]
        H, W = view.shape[:2]
        pts, gap = self.pixels[k], self.label_gap[k]
        for i, (rgb, a) in enumerate(self.labels):
            h, w = a.shape[:2]
            x = int(round(pts[i, 0] + gap[i]))
            y = int(round(pts[i, 1] - gap[i] - h))
            xa, ya, xb, yb = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
            if xb <= xa or yb <= ya:
                continue
            sub = view[ya:yb, xa:xb]
            sa, srgb = a[ya - y:yb - y, xa - x:xb - x], rgb[ya - y:yb - y, xa - x:xb - x]
            sub[:] = (sub * (1.0 - sa) + srgb + 0.5).astype(np.uint8)

