"""The static images of the panel and the HUD strip, and the poster, drawn once with matplotlib.

:func:`draw_panel` draws the side panel of the ``"panel"`` layout twice: with empty plots and with
the whole run plotted (the :class:`~robots_nash.render.panel.Compositor` reveals the full plots up
to each frame's cursor); :func:`draw_strip` draws the strip of the ``"scene"`` layout. Both return
where the readout's values go, painted per frame. :func:`poster` draws the whole run's
trajectories over the final frame. Everything is laid out in "design pixels" of a 720 px high
frame (``FrameLayout.unit``), rows counted from the top.
"""
from __future__ import annotations

import math
import textwrap
from typing import NamedTuple

import numpy as np

from .layout import FrameLayout, Projector
from .legend import draw_key, legend_items
from .sampling import world_points

__all__ = ["BACKGROUND", "ERROR_RGB", "MUTED_RGB", "TEXT_RGB", "PanelArt", "draw_panel", "draw_strip",
           "legend_items", "power_label", "poster", "raster"]

BACKGROUND = (255, 255, 255)
TEXT_RGB = (34, 34, 34)
MUTED_RGB = (110, 110, 110)
ERROR_RGB = (30, 30, 30)
_PT = 72 / 100  # points per pixel at dpi 100


class PanelArt(NamedTuple):
    """The static images of a panel or strip and where the per-frame painting goes.

    Attributes
    ----------
    empty, full : numpy.ndarray
        (h, w, 3) uint8, rows from the top: the panel with empty plots and with the whole run
        plotted (the same image for the strip).
    fields : list of (int, int, str)
        ``(x, y, kind)`` of each readout value (``kind``: ``"time"``, ``"error"``, ``"count"``).
    plots : list of (int, int, int, int)
        Plot areas ``(x0, y0, x1, y1)`` in the image (none for the strip).
    legend : list of str
        The legend's entries below the robots, in order (none for the strip).
    swatches : list of (str, int or None, float, float)
        ``(label, robot, x, y)``: the centre (pixels) of each legend swatch; ``robot`` is the index
        of the robot whose colour it shows, None for a neutral one (none for the strip).
    """

    empty: np.ndarray
    full: np.ndarray
    fields: list
    plots: list
    legend: list
    swatches: list = []


def _figure(w: int, h: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w / 100, h / 100), dpi=100, facecolor=np.array(BACKGROUND) / 255)
    FigureCanvasAgg(fig)
    return fig


def _pixels(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


class _Sheet:
    """A ``W`` x ``H`` pixel figure addressed in pixels from its top-left corner (``u`` pixels per
    design pixel), with the panel's text colours and sizes."""

    def __init__(self, W: int, H: int, u: float) -> None:
        self.fig = _figure(W, H)
        self.W, self.H, self.u = W, H, u
        self.txt, self.muted = np.array(TEXT_RGB) / 255, np.array(MUTED_RGB) / 255
        self.renderer = self.fig.canvas.get_renderer()
        self.size_l = 14 * u  # legend and readout text (design pixels)

    def fx(self, x):
        return x / self.W

    def fy(self, y):  # y from the top, pixels -> figure fraction from the bottom
        return 1 - y / self.H

    def text(self, x, y, s: str, **kwargs):
        """``s`` at pixel ``(x, y)``, in the legend's size unless ``fontsize`` is given."""
        kwargs.setdefault("fontsize", self.size_l * _PT)
        return self.fig.text(self.fx(x), self.fy(y), s, **kwargs)


# ---- the HUD strip ----------------------------------------------------------------------------
def draw_strip(lay: FrameLayout, glyphs, caption: str) -> PanelArt:
    """The HUD strip of the ``"scene"`` layout (``lay.width`` x ``lay.view_y``): the readout's labels
    and the scenario line ``caption``; ``glyphs`` (a :class:`~robots_nash.render.glyphs.Glyphs`)
    sizes the value fields."""
    w, h = lay.width, lay.view_y
    fig = _figure(w, h)
    gh, gw = glyphs.h, glyphs.w
    y_text = (h - gh) // 2
    x = round(12 * lay.unit)
    renderer = fig.canvas.get_renderer()
    fields = []
    for label, kind, n in (("time", "time", 9), ("error max|x_i - x_i*|", "error", 9),
                           ("broadcasts", "count", 9)):
        txt = fig.text(x / w, 1 - (y_text + gh / 2) / h, label, fontsize=15 * lay.unit * _PT,
                       va="center", ha="left", color=np.array(MUTED_RGB) / 255)
        x = int(math.ceil(txt.get_window_extent(renderer).x1)) + round(6 * lay.unit)
        fields.append((x, y_text, kind))
        x += n * gw + round(14 * lay.unit)
    line = ": ".join(" ".join(p.split()) for p in caption.split("\n") if p.strip())
    room = max(0, w - x - round(12 * lay.unit))
    if line and room > 0:
        size = 14 * lay.unit * _PT
        max_chars = int(room / (0.56 * 14 * lay.unit))
        fig.text(1 - 12 * lay.unit / w, 0.5, textwrap.shorten(line, max(10, max_chars), placeholder=" ..."),
                 fontsize=size, va="center", ha="right", color=np.array(TEXT_RGB) / 255)
    img = _pixels(fig)
    img[-1:, :] = (200, 200, 200)  # a hairline between the strip and the view
    return PanelArt(img, img, fields, [], [], [])


# ---- the side panel ---------------------------------------------------------------------------
def draw_panel(lay: FrameLayout, scene, record, graph, caption: str, glyphs) -> PanelArt:
    """The side panel of the ``"panel"`` layout (``lay.width - lay.view_w`` x ``lay.height``).

    From the top: the scenario line ``caption`` (title and up to three wrapped lines), the key of
    the robots' colours and the markers drawn (:func:`robots_nash.render.legend.draw_key`), the
    readout's labels (values sized by ``glyphs``) and the error and broadcast plots of ``record``
    (the error axis in powers of ten, :func:`power_label`).
    """
    u, W, H = lay.unit, lay.width - lay.view_w, lay.height
    sh = _Sheet(W, H, u)
    pad = round(26 * u)
    y = _draw_caption(sh, caption, pad)
    leg = sh.fig.add_axes([0, 0, 1, 1], zorder=-1)
    leg.set_xlim(0, W)
    leg.set_ylim(H, 0)
    leg.axis("off")
    items = legend_items(scene, getattr(record, "events", None), graph, record)
    y, swatches = draw_key(sh, leg, scene, items, pad, y)
    fields = []
    x = pad
    for label, kind, n in (("time", "time", 9), ("error", "error", 9), ("broadcasts", "count", 7)):
        t = sh.text(x, y + glyphs.h / 2, label, va="center", color=sh.muted)
        xv = int(math.ceil(t.get_window_extent(sh.renderer).x1)) + round(6 * u)
        fields.append((xv, y, kind))
        x = xv + n * glyphs.w + round(12 * u)
    y += glyphs.h + round(34 * u)
    empty, full, plots = _draw_plots(sh, scene, record, pad, y)
    return PanelArt(empty, full, fields, plots, [label for label, _ in items], swatches)


def _draw_caption(sh: _Sheet, caption: str, pad: int) -> int:
    """The title line and up to three wrapped lines of details; returns the y below them."""
    u, W = sh.u, sh.W
    y = pad
    lines = [s for s in caption.split("\n") if s.strip()] or ["robots_nash"]
    title, rest = lines[0], " ".join(lines[1:])
    size_t, size_d = 19 * u, 14 * u
    sh.text(pad, y, title, fontsize=size_t * _PT, weight="bold", va="top", color=sh.txt)
    y += round(size_t * 1.45)
    chars = max(20, int((W - 2 * pad) / (0.56 * size_d)))
    for line in textwrap.wrap(rest.replace(" = ", "\u00a0=\u00a0"), chars)[:3]:  # never wrap inside "k = 4"
        sh.text(pad, y, line.replace("\u00a0", " "), fontsize=size_d * _PT, va="top", color=sh.muted)
        y += round(size_d * 1.45)
    return y + round(10 * u)


def _draw_plots(sh: _Sheet, scene, record, pad: int, y: int):
    """The error plot (log axis) over the broadcast raster, below ``y``; returns ``(empty, full,
    plot areas)``: the panel's pixels without and with the run's data, and where the plots are."""
    u, W, H = sh.u, sh.W, sh.H
    N = scene.n_agents
    times = np.asarray(record.times_s, float)
    duration = float(times[-1])
    avail = H - y - round(44 * u)
    gap = round(56 * u)
    h_err = int(0.55 * (avail - gap))
    h_ras = avail - gap - h_err
    left, right = pad + round(52 * u), W - pad
    tick = 11 * u * _PT
    ax_e = sh.fig.add_axes([sh.fx(left), sh.fy(y + h_err), sh.fx(right - left), h_err / H])
    ax_r = sh.fig.add_axes([sh.fx(left), sh.fy(y + h_err + gap + h_ras), sh.fx(right - left), h_ras / H])
    T = duration if duration > 0 else 1.0
    _style_axes(sh, ax_e, ax_r, T, tick)
    data_artists = _draw_error(sh, ax_e, record, times)
    ax_r.set_ylim(0.5, N + 0.5)
    ax_r.set_ylabel("agent", fontsize=tick, labelpad=1 * u)
    if N <= 10:
        ax_r.set_yticks(np.arange(1, N + 1))
    sh.fig.canvas.draw()
    bb = ax_r.get_window_extent(sh.renderer)
    img = raster(getattr(record, "events", None), duration, scene.colors, int(round(bb.width)), N)
    data_artists.append(ax_r.imshow(img, extent=(0, T, 0.5, N + 0.5), aspect="auto", interpolation="nearest",
                                    origin="lower"))
    full = _pixels(sh.fig)
    for a in data_artists:
        a.set_visible(False)
    empty = _pixels(sh.fig)
    plots = []
    for ax in (ax_e, ax_r):
        b = ax.get_window_extent(sh.renderer)
        x0, x1 = int(math.floor(b.x0)), int(math.ceil(b.x1))
        y0, y1 = H - int(math.ceil(b.y1)), H - int(math.floor(b.y0))
        plots.append((x0, y0 + 1, x1, y1 - 1))
    return empty, full, plots


def _style_axes(sh: _Sheet, ax_e, ax_r, T: float, tick: float) -> None:
    """Limits, ticks, spines and titles of both plots; the error axis logarithmic."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    u = sh.u
    for ax in (ax_e, ax_r):
        ax.set_xlim(0, T)
        ax.tick_params(labelsize=tick, length=3 * u, pad=2 * u)
        for s in ax.spines.values():
            s.set_color((0.6, 0.6, 0.6))
    ax_e.set_title("error  max$_i$ |x$_i$ - x$_i^*$|  (log)", fontsize=sh.size_l * _PT, loc="left",
                   color=sh.txt, pad=4 * u)
    ax_r.set_title("broadcasts (agent vs time)", fontsize=sh.size_l * _PT, loc="left", color=sh.txt, pad=4 * u)
    ax_r.set_xlabel("time (s)", fontsize=tick, labelpad=1 * u)
    ax_e.tick_params(labelbottom=False)
    ax_e.set_yscale("log")
    ax_e.yaxis.set_minor_formatter(NullFormatter())
    ax_e.yaxis.set_major_formatter(FuncFormatter(power_label))
    ax_e.grid(alpha=0.25, which="major")


def power_label(v: float, _pos=None) -> str:
    r"""A log axis' tick as mathtext: ``$10^{-1}$``, or ``$5{\times}10^{-1}$`` between the decades."""
    if not (np.isfinite(v) and v > 0):
        return ""
    e = math.floor(math.log10(v) + 1e-9)
    m = round(v / 10.0**e, 6)
    if m >= 10:  # 9.9999995 rounds up into the next decade
        e, m = e + 1, round(m / 10, 6)
    return f"$10^{{{e}}}$" if m == 1 else rf"${m:g}{{\times}}10^{{{e}}}$"


def _draw_error(sh: _Sheet, ax_e, record, times: np.ndarray) -> list:
    """The run's error curve with the 1e-2 and 1e-3 lines (or a note that there is none); returns
    the data artists (hidden in the empty panel)."""
    from matplotlib.ticker import LogLocator

    u = sh.u
    err = np.asarray(getattr(record, "errors", []), float)
    ok = np.isfinite(err) & (err > 0) if err.shape == times.shape else np.zeros(len(times), bool)
    if not ok.any():
        ax_e.set_ylim(1e-3, 1)
        ax_e.text(0.5, 0.5, "no NE known: no error to plot", transform=ax_e.transAxes, ha="center",
                  va="center", fontsize=sh.size_l * _PT, color=sh.muted)
        return []
    lo, hi = float(err[ok].min()), float(err[ok].max())
    lo = max(lo, hi * 1e-10)
    ax_e.set_ylim(lo / 2, hi * 2)
    if hi / lo < 30:  # less than about a decade and a half: ticks at 1, 2, 5 times the powers of ten
        ax_e.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    artists = ax_e.plot(times[ok], np.maximum(err[ok], lo), color=np.array(ERROR_RGB) / 255, lw=1.8 * u * _PT)
    for tol in (1e-2, 1e-3):
        if lo / 2 < tol < hi * 2:
            ax_e.axhline(tol, color=sh.muted, lw=0.8 * u * _PT, ls=":")
    return list(artists)


def raster(events, duration: float, colors: np.ndarray, width: int, N: int) -> np.ndarray:
    """(N, width, 4) RGBA image over ``duration`` s: row i is coloured (``colors`` (N, 3+)) where
    agent i broadcast in that column; a faint full row for an every-step scheme."""
    img = np.zeros((N, max(1, width), 4))
    ev = events
    if ev is None:
        return img
    T = duration if duration > 0 else 1.0
    colors = colors[:, :3]
    if ev.every_step:
        img[..., :3] = colors[:, None, :]
        img[..., 3] = 0.45
        return img
    t, a = np.asarray(ev.times_s, float), np.asarray(ev.agents, np.intp)
    col = np.clip((t / T * width).astype(np.intp), 0, width - 1)
    img[a, col, :3] = colors[a]
    img[a, col, 3] = 1.0
    return img


# ---- the poster -------------------------------------------------------------------------------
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
    px = project(world_points(scene, X[idx]))  # (T', N, 2)
    pt = 0.72 * lay.unit  # points per design pixel
    for i in range(scene.n_agents):
        c = scene.colors[i, :3]
        view.plot(px[:, i, 0], px[:, i, 1], color=c, lw=2.2 * pt, alpha=0.9, solid_capstyle="round")
        view.plot(px[:1, i, 0], px[:1, i, 1], "o", ms=10 * pt, mfc="white", mec=c, mew=1.8 * pt)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
