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
"""
from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ParameterError
from . import overlay

__all__ = ["BACKGROUND", "CURSOR_RGB", "LAYOUTS", "MAX_LABELS", "MIN_VIEW_PX", "PANEL_MIN_ASPECT", "Compositor",
           "FrameLayout", "Projector", "frame_layout", "poster"]

LAYOUTS = ("panel", "scene", "view")
#: The panel layout needs a frame at least this many times wider than high (a view of side
#: ``height`` and a panel at least half as wide).
PANEL_MIN_ASPECT = 1.5
#: The smallest view (pixels high) the scene layout leaves under its HUD strip.
MIN_VIEW_PX = 16
MAX_LABELS = 40  # robot number labels beyond this many robots would only clutter the view
BACKGROUND = (255, 255, 255)
TEXT_RGB = (34, 34, 34)
MUTED_RGB = (110, 110, 110)
CURSOR_RGB = (220, 20, 20)
ERROR_RGB = (30, 30, 30)
# The overlay colours are drawn in the legend as the video draws them (getattr: the overlay
# module is being rewritten; these are its documented colours).
FLASH_RGB = tuple(getattr(overlay, "FLASH_RGB", (1.0, 0.85, 0.15)))
EDGE_RGBA = tuple(getattr(overlay, "EDGE_RGBA", (0.45, 0.47, 0.50, 1.0)))
SAFETY_IDLE_ALPHA = float(getattr(overlay, "SAFETY_IDLE_ALPHA", 0.16))
SAFETY_ACTIVE_RGBA = tuple(getattr(overlay, "SAFETY_ACTIVE_RGBA", (0.95, 0.25, 0.15, 0.55)))


# ---- geometry ---------------------------------------------------------------------------------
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
    strip = _strip_height(height)
    if height - strip < MIN_VIEW_PX:  # the strip would leave no view (or a negative one)
        raise ParameterError("height", f">= {strip + MIN_VIEW_PX} pixels for layout 'scene' (a HUD strip of {strip} "
                                       f"px over a view of at least {MIN_VIEW_PX} px), or layout 'view'", height)
    return FrameLayout(kind, width, height, 0, strip, width, height - strip)


def _strip_height(height: int) -> int:
    """The HUD strip of the scene layout: about 6 % of the frame, even, at least 20 px."""
    return max(20, 2 * round(0.03 * height))


# ---- fonts and glyphs -------------------------------------------------------------------------
@lru_cache(maxsize=4)
def _font_path(mono: bool) -> str:
    from matplotlib import font_manager

    return font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans Mono" if mono else "DejaVu Sans"))


class _Glyphs:
    """Monospace characters pre-blended on a background: a string is a concatenation of cells."""

    CHARS = "0123456789.e+-s /na"

    def __init__(self, px: int, fg, bg) -> None:
        from PIL import Image, ImageDraw, ImageFont

        font = ImageFont.truetype(_font_path(True), max(8, int(px)))
        ascent, descent = font.getmetrics()
        self.h, self.w = ascent + descent, int(math.ceil(font.getlength("0")))
        fg, bg = np.asarray(fg, float), np.asarray(bg, float)
        self.cells = {}
        for ch in self.CHARS:
            img = Image.new("L", (self.w, self.h), 0)
            ImageDraw.Draw(img).text((0, 0), ch, fill=255, font=font)
            a = np.asarray(img, float)[..., None] / 255.0
            self.cells[ch] = np.round(bg * (1 - a) + fg * a).astype(np.uint8)

    def render(self, text: str) -> np.ndarray:
        """(h, w * len(text), 3) uint8."""
        return np.concatenate([self.cells.get(c, self.cells[" "]) for c in text], axis=1)


def _label_sprites(n: int, px: int, rgb) -> list[tuple[np.ndarray, np.ndarray]]:
    """Number sprites "1".."n": (premultiplied rgb (h, w, 3) float32, alpha (h, w, 1) float32),
    dark digits in a white halo, legible on the floor and on the robots."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.truetype(_font_path(False), max(8, int(px)))
    stroke = max(1, round(px / 7))
    out = []
    for i in range(n):
        text = str(i + 1)
        left, top, right, bottom = font.getbbox(text, stroke_width=stroke)
        img = Image.new("RGBA", (right - left, bottom - top), (255, 255, 255, 0))
        ImageDraw.Draw(img).text((-left, -top), text, font=font, fill=(*rgb, 255), stroke_width=stroke,
                                 stroke_fill=(255, 255, 255, 255))
        a = np.asarray(img, np.float32) / 255.0
        alpha = a[..., 3:4]
        out.append(((a[..., :3] * 255.0 * alpha).astype(np.float32), alpha))
    return out


# ---- run data at the frame times --------------------------------------------------------------
def _interp_rows(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (T, ...) at ``t`` (F,), clamped at both ends."""
    if len(times) == 1:
        return np.repeat(values[:1], len(t), axis=0)
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = times[idx + 1] - times[idx]
    w = np.clip(np.divide(t - times[idx], span, out=np.zeros_like(t), where=span > 0), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[idx] * (1 - w) + values[idx + 1] * w


def _world(scene, X: np.ndarray) -> np.ndarray:
    """(..., N, n) strategies -> (..., N, 3) world points (m), as :meth:`SceneInfo.world_positions`."""
    q = scene.scale * X + scene.offset
    if scene.dim == 1:
        y = np.broadcast_to(scene.rail_y_m, q.shape[:-1])
        q = np.stack([q[..., 0], y], axis=-1)
    return np.concatenate([q, np.full(q.shape[:-1] + (1,), scene.z_m)], axis=-1)


def _counts(events, t: np.ndarray, N: int) -> np.ndarray:
    """Broadcasts after t = 0 up to each time (as ``EventLog.until``, summed over agents)."""
    if events is None:
        return np.zeros(len(t), np.int64)
    if events.every_step:
        return N * np.minimum(events.n_steps, np.floor(t / events.dt_s + 1e-9)).astype(np.int64)
    return np.searchsorted(np.sort(np.asarray(events.times_s, float)), t + 1e-12, side="right")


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


# ---- the compositor ---------------------------------------------------------------------------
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
    """

    def __init__(self, layout: FrameLayout, record, frame_times: np.ndarray, scene, cam_id: int, *,
                 graph=None, caption: str = "", labels: bool = True) -> None:
        if layout.kind not in ("panel", "scene"):
            raise ParameterError("layout", "'panel' or 'scene' for a Compositor", layout.kind)
        self.layout, self.scene = layout, scene
        self.t = np.asarray(frame_times, float)
        self.n_frames = len(self.t)
        times = np.asarray(record.times_s, float)
        X = _interp_rows(times, np.asarray(record.positions, float), self.t)
        errors = np.asarray(getattr(record, "errors", np.full(len(times), np.nan)), float)
        if errors.shape != times.shape:
            errors = np.full(len(times), np.nan)
        self.errors = _interp_rows(times, errors, self.t)
        self.events = getattr(record, "events", None)
        self.counts = _counts(self.events, self.t, scene.n_agents)
        self.duration = float(times[-1])
        self.project = Projector(scene.model, cam_id, layout.view_w, layout.view_h)
        world = _world(scene, X)  # (F, N, 3)
        self.pixels = self.project(world)  # (F, N, 2) in the view
        self.view_buf = (np.empty((layout.view_h, layout.view_w, 3), np.uint8) if layout.kind == "panel"
                         else None)
        u = layout.unit
        self.glyphs = _Glyphs(round(17 * u), TEXT_RGB, BACKGROUND)
        self.labels = None
        if labels and scene.n_agents <= MAX_LABELS:
            self.labels = _label_sprites(scene.n_agents, round(15 * u), TEXT_RGB)
            self.label_gap = self.project.metres_to_px(scene.robot_radius_m, world) * 0.75 + 2 * u  # (F, N)
        self.fields: list[tuple[int, int, str]] = []  # (x, y, format) of the readout values
        self.plots: list[tuple[int, int, int, int]] = []  # plot areas (x0, y0, x1, y1) in the painted image
        self.legend: list[str] = []
        if layout.kind == "panel":
            self.x_paint, self.y_paint = layout.view_w, 0
            self.empty, self.full = self._draw_panel(record, graph, caption)
        else:
            self.x_paint, self.y_paint = 0, 0
            self.empty = self.full = self._draw_strip(caption)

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

    # -- static images
    def _figure(self, w: int, h: int):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(w / 100, h / 100), dpi=100, facecolor=np.array(BACKGROUND) / 255)
        FigureCanvasAgg(fig)
        return fig

    @staticmethod
    def _pixels(fig) -> np.ndarray:
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def _draw_strip(self, caption: str) -> np.ndarray:
        lay = self.layout
        w, h = lay.width, lay.view_y
        fig = self._figure(w, h)
        pt = 72 / 100  # points per pixel at dpi 100
        gh, gw = self.glyphs.h, self.glyphs.w
        y_text = (h - gh) // 2
        x = round(12 * lay.unit)
        renderer = fig.canvas.get_renderer()
        for label, kind, n in (("time", "time", 9), ("error max|x_i - x_i*|", "error", 9),
                               ("broadcasts", "count", 9)):
            txt = fig.text(x / w, 1 - (y_text + gh / 2) / h, label, fontsize=15 * lay.unit * pt,
                           va="center", ha="left", color=np.array(MUTED_RGB) / 255)
            x = int(math.ceil(txt.get_window_extent(renderer).x1)) + round(6 * lay.unit)
            self.fields.append((x, y_text, kind))
            x += n * gw + round(14 * lay.unit)
        line = ": ".join(" ".join(p.split()) for p in caption.split("\n") if p.strip())
        room = max(0, w - x - round(12 * lay.unit))
        if line and room > 0:
            size = 14 * lay.unit * pt
            max_chars = int(room / (0.56 * 14 * lay.unit))
            fig.text(1 - 12 * lay.unit / w, 0.5, textwrap.shorten(line, max(10, max_chars), placeholder=" ..."),
                     fontsize=size, va="center", ha="right", color=np.array(TEXT_RGB) / 255)
        img = self._pixels(fig)
        img[-1:, :] = (200, 200, 200)  # a hairline between the strip and the view
        return img

    def _draw_panel(self, record, graph, caption: str) -> tuple[np.ndarray, np.ndarray]:
        from matplotlib.patches import Circle
        from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

        lay, scene = self.layout, self.scene
        u, W, H = lay.unit, lay.width - lay.view_w, lay.height
        fig = self._figure(W, H)
        pt = 72 / 100
        pad = round(26 * u)
        txt_rgb, muted = np.array(TEXT_RGB) / 255, np.array(MUTED_RGB) / 255
        renderer = fig.canvas.get_renderer()

        def fx(x):
            return x / W

        def fy(y):  # y from the top, pixels -> figure fraction from the bottom
            return 1 - y / H

        # caption: title line and wrapped details
        y = pad
        lines = [s for s in caption.split("\n") if s.strip()] or ["robots_nash"]
        title, rest = lines[0], " ".join(lines[1:])
        size_t, size_d = 19 * u, 14 * u
        fig.text(fx(pad), fy(y), title, fontsize=size_t * pt, weight="bold", va="top", color=txt_rgb)
        y += round(size_t * 1.45)
        chars = max(20, int((W - 2 * pad) / (0.56 * size_d)))
        for line in textwrap.wrap(rest.replace(" = ", "\u00a0=\u00a0"), chars)[:3]:  # never wrap inside "k = 4"
            fig.text(fx(pad), fy(y), line.replace("\u00a0", " "), fontsize=size_d * pt, va="top", color=muted)
            y += round(size_d * 1.45)
        y += round(10 * u)

        # legend
        N, colors = scene.n_agents, scene.colors
        leg = fig.add_axes([0, 0, 1, 1], zorder=-1)
        leg.set_xlim(0, W)
        leg.set_ylim(H, 0)
        leg.axis("off")
        size_l = 14 * u
        r = 8 * u
        x = pad
        if N <= 16:
            fig.text(fx(x), fy(y + r), "robots", fontsize=size_l * pt, va="center", color=muted)
            x += round(72 * u)
            for i in range(N):
                leg.add_patch(Circle((x + r, y + r), r, color=colors[i, :3], zorder=3))
                fig.text(fx(x + 2 * r + 3 * u), fy(y + r), str(i + 1), fontsize=size_l * pt, va="center",
                         color=txt_rgb)
                x += round((2 * r + 9 * u) + (0.6 * size_l) * len(str(i + 1)) + 6 * u)
                if x > W - pad - 40 * u and i < N - 1:
                    x, y = pad + round(72 * u), y + round(2 * r + 8 * u)
        else:
            fig.text(fx(x), fy(y + r), f"robots 1..{N}", fontsize=size_l * pt, va="center", color=muted)
            x0, x1 = pad + round(110 * u), W - pad
            strip = np.asarray(colors[:, :3])[None]
            leg.imshow(strip, extent=(x0, x1, y + 2 * r, y), aspect="auto", interpolation="nearest", zorder=3)
        y += round(2 * r + 14 * u)
        items = []
        c0 = colors[0, :3]
        if len(scene.target_geom_ids):
            same = len(scene.target_geom_ids) == N
            items.append(("target", ("disc", (*(c0 if same else (0.2, 0.2, 0.2)), 0.55))))
        if len(scene.ne_geom_ids):
            items.append(("Nash equilibrium x*", ("ghost", (*c0, 0.3))))
        events = self.events
        if events is not None and not events.every_step:
            items.append(("broadcast (flash)", ("flash", FLASH_RGB)))
        elif events is not None:
            items.append(("broadcasting every step", ("glow", FLASH_RGB)))
        if graph is not None and len(getattr(graph, "edges", ())):
            items.append(("communication link", ("edge", EDGE_RGBA[:3])))
        if getattr(record, "safety", None) is not None:  # the safety filter ran: its discs are drawn
            items.append(("safety disc D/2", ("safety", (*c0, SAFETY_IDLE_ALPHA))))
            items.append(("filter acting", ("safety", SAFETY_ACTIVE_RGBA)))
        self.legend = [label for label, _ in items]
        col_w = (W - 2 * pad) / 2
        for j, (label, (kind, rgba)) in enumerate(items):
            cx = pad + (j % 2) * col_w + 14 * u
            cy = y + (j // 2) * round(34 * u) + 12 * u
            if kind == "disc":
                leg.add_patch(Circle((cx, cy), 13 * u, color=rgba[:3], alpha=rgba[3], lw=0))
            elif kind == "ghost":
                leg.add_patch(Circle((cx, cy), 10 * u, color=rgba[:3], alpha=rgba[3], lw=0))
            elif kind == "safety":  # as in the view: a disc round the robot, faint or lit, with a rim to read on white
                leg.add_patch(Circle((cx, cy), 14 * u, color=rgba[:3], alpha=rgba[3], lw=0))
                leg.add_patch(Circle((cx, cy), 14 * u, fill=False, ec=rgba[:3], alpha=min(1.0, 2.5 * rgba[3]),
                                     lw=1.0 * u * pt))
                leg.add_patch(Circle((cx, cy), 6 * u, color=c0))
            elif kind in ("flash", "glow"):
                leg.add_patch(Circle((cx, cy), 13 * u, color=rgba, alpha=0.9 if kind == "flash" else 0.4, lw=0))
                leg.add_patch(Circle((cx, cy), 7 * u, color=c0))
            else:
                leg.plot([cx - 14 * u, cx + 14 * u], [cy + 6 * u, cy - 6 * u], color=rgba, lw=2 * u * pt,
                         solid_capstyle="round")
                for px, py in ((cx - 14 * u, cy + 6 * u), (cx + 14 * u, cy - 6 * u)):
                    leg.add_patch(Circle((px, py), 4.5 * u, color=colors[min(1, N - 1), :3], zorder=3))
            fig.text(fx(cx + 24 * u), fy(cy), label, fontsize=size_l * pt, va="center", color=txt_rgb)
        y += round(((len(items) + 1) // 2) * 34 * u + 12 * u)

        # readout: labels static, values painted per frame
        gh, gw = self.glyphs.h, self.glyphs.w
        x = pad
        for label, kind, n in (("time", "time", 9), ("error", "error", 9), ("broadcasts", "count", 7)):
            t = fig.text(fx(x), fy(y + gh / 2), label, fontsize=size_l * pt, va="center", color=muted)
            xv = int(math.ceil(t.get_window_extent(renderer).x1)) + round(6 * u)
            self.fields.append((xv, y, kind))
            x = xv + n * gw + round(12 * u)
        y += gh + round(34 * u)

        # plots
        bottom_pad = round(44 * u)
        avail = H - y - bottom_pad
        gap = round(56 * u)
        h_err = int(0.55 * (avail - gap))
        h_ras = avail - gap - h_err
        left, right = pad + round(52 * u), W - pad
        tick = 11 * u * pt
        ax_e = fig.add_axes([fx(left), fy(y + h_err), fx(right - left), h_err / H])
        ax_r = fig.add_axes([fx(left), fy(y + h_err + gap + h_ras), fx(right - left), h_ras / H])
        T = self.duration if self.duration > 0 else 1.0
        data_artists = []
        for ax in (ax_e, ax_r):
            ax.set_xlim(0, T)
            ax.tick_params(labelsize=tick, length=3 * u, pad=2 * u)
            for s in ax.spines.values():
                s.set_color((0.6, 0.6, 0.6))
        ax_e.set_title("error  max$_i$ |x$_i$ - x$_i^*$|  (log)", fontsize=size_l * pt, loc="left",
                       color=txt_rgb, pad=4 * u)
        ax_r.set_title("broadcasts (agent vs time)", fontsize=size_l * pt, loc="left", color=txt_rgb, pad=4 * u)
        ax_r.set_xlabel("time (s)", fontsize=tick, labelpad=1 * u)
        ax_e.tick_params(labelbottom=False)
        ax_e.set_yscale("log")
        ax_e.yaxis.set_minor_formatter(NullFormatter())
        ax_e.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}".replace("e-0", "e-").replace("e+0", "e")))
        ax_e.grid(alpha=0.25, which="major")
        err = np.asarray(getattr(record, "errors", []), float)
        times = np.asarray(record.times_s, float)
        ok = np.isfinite(err) & (err > 0) if err.shape == times.shape else np.zeros(len(times), bool)
        if ok.any():
            lo, hi = float(err[ok].min()), float(err[ok].max())
            lo = max(lo, hi * 1e-10)
            ax_e.set_ylim(lo / 2, hi * 2)
            if hi / lo < 1e3:  # few decades: ticks at 1, 2, 5 times the powers of ten
                ax_e.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            data_artists += ax_e.plot(times[ok], np.maximum(err[ok], lo), color=np.array(ERROR_RGB) / 255,
                                      lw=1.8 * u * pt)
            for tol in (1e-2, 1e-3):
                if lo / 2 < tol < hi * 2:
                    ax_e.axhline(tol, color=muted, lw=0.8 * u * pt, ls=":")
        else:
            ax_e.set_ylim(1e-3, 1)
            ax_e.text(0.5, 0.5, "no NE known: no error to plot", transform=ax_e.transAxes, ha="center",
                      va="center", fontsize=size_l * pt, color=muted)
        ax_r.set_ylim(0.5, N + 0.5)
        ax_r.set_ylabel("agent", fontsize=tick, labelpad=1 * u)
        if N <= 10:
            ax_r.set_yticks(np.arange(1, N + 1))
        fig.canvas.draw()
        bb = ax_r.get_window_extent(renderer)
        data_artists.append(ax_r.imshow(self._raster(int(round(bb.width)), N), extent=(0, T, 0.5, N + 0.5),
                                        aspect="auto", interpolation="nearest", origin="lower"))
        full = self._pixels(fig)
        for a in data_artists:
            a.set_visible(False)
        empty = self._pixels(fig)
        for ax in (ax_e, ax_r):
            b = ax.get_window_extent(renderer)
            x0, x1 = int(math.floor(b.x0)), int(math.ceil(b.x1))
            y0, y1 = H - int(math.ceil(b.y1)), H - int(math.floor(b.y0))
            self.plots.append((x0, y0 + 1, x1, y1 - 1))
        return empty, full

    def _raster(self, width: int, N: int) -> np.ndarray:
        """(N, width, 4) RGBA image: row i is coloured where agent i broadcast in that column."""
        img = np.zeros((N, max(1, width), 4))
        ev = self.events
        if ev is None:
            return img
        T = self.duration if self.duration > 0 else 1.0
        colors = self.scene.colors[:, :3]
        if ev.every_step:
            img[..., :3] = colors[:, None, :]
            img[..., 3] = 0.45
            return img
        t, a = np.asarray(ev.times_s, float), np.asarray(ev.agents, np.intp)
        col = np.clip((t / T * width).astype(np.intp), 0, width - 1)
        img[a, col, :3] = colors[a]
        img[a, col, 3] = 1.0
        return img


def poster(layout: FrameLayout, scene, project: Projector, record, final: np.ndarray) -> np.ndarray:
    """The whole run's trajectories drawn over the final frame.

    Parameters
    ----------
    layout : FrameLayout
        The video's layout (where the view sits in the frame).
    scene : SceneInfo
        The rendered scene (colours, strategy-to-metre map).
    project : Projector
        World points to view pixels of the rendered camera.
    record : RunRecord
        The run; its positions (decimated to at most 2000 points per robot) are drawn.
    final : numpy.ndarray
        (H, W, 3) uint8 final frame, rows from the top.

    Returns
    -------
    numpy.ndarray
        (H, W, 3) uint8, rows from the top: the frame with each robot's path in its colour
        and a hollow circle at its start.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    lay = layout
    H, W = final.shape[:2]
    fig = Figure(figsize=(W / 100, H / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.imshow(final, extent=(0, W, H, 0), interpolation="nearest")
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.axis("off")
    view = fig.add_axes([lay.view_x / W, 1 - (lay.view_y + lay.view_h) / H, lay.view_w / W, lay.view_h / H])
    view.set_xlim(0, lay.view_w)
    view.set_ylim(lay.view_h, 0)
    view.axis("off")
    X = np.asarray(record.positions, float)
    step = max(1, len(X) // 2000)
    idx = np.unique(np.r_[np.arange(0, len(X), step), len(X) - 1])
    px = project(_world(scene, X[idx]))  # (T', N, 2)
    pt = 0.72 * lay.unit  # points per design pixel
    for i in range(scene.n_agents):
        c = scene.colors[i, :3]
        view.plot(px[:, i, 0], px[:, i, 1], color=c, lw=2.2 * pt, alpha=0.9, solid_capstyle="round")
        view.plot(px[:1, i, 0], px[:1, i, 1], "o", ms=10 * pt, mfc="white", mec=c, mew=1.8 * pt)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
