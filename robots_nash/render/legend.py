"""The panel's legend: which colour is which robot, and what each marker shape means.

Up to :data:`KEY_MAX_ROBOTS` robots, a key grid maps both at once: one column per robot (its
number over it), one row per marker drawn in the robot's colour (the robot itself, its target
disc, its Nash-equilibrium ghost), each marker's swatch drawn as the view renders it (the colour
as the scene's lights brighten it, the same transparency). Beyond that, the robots' colours are a
strip and each per-robot marker gets one swatch in a neutral grey, with the note that the view
draws it in its robot's colour.
The markers that are not a robot's (the broadcast flash, the communication link, the safety
filter's lit disc) follow in two columns, drawn round a neutral grey robot.

Coordinates are pixels of the panel figure, rows from the top (see
:mod:`robots_nash.render.figures` for the sheet they are drawn on).
"""
from __future__ import annotations

import numpy as np

from ..physics.palette import GHOST_ALPHA, TARGET_ALPHA
from .shapes import EDGE_RGBA, FLASH_RGB, SAFETY_ACTIVE_RGBA, SAFETY_IDLE_ALPHA, top_light_gain

__all__ = ["KEY_MAX_ROBOTS", "NEUTRAL_RGB", "PER_ROBOT_NOTE", "draw_key", "legend_items"]

#: Most robots the key grid has a column for (beyond: a colour strip and neutral swatches).
KEY_MAX_ROBOTS = 16
#: The stand-in colour of a marker the view draws in each robot's own colour.
NEUTRAL_RGB = (0.45, 0.45, 0.45)
PER_ROBOT_NOTE = "grey swatches: drawn in each robot's colour"
_ROW_LABELS = {"disc": "target", "ghost": "Nash eq. x*"}
_PT = 72 / 100  # points per pixel at dpi 100


def legend_items(scene, events, graph, record) -> list[tuple[str, tuple[str, tuple | None]]]:
    """``(label, (kind, rgba))`` of each marker the video draws: target, NE ghost, flash or glow,
    communication link, safety discs (only those present in the scene, the events, the graph and
    the record). ``rgba`` None: the marker is drawn in each robot's own colour."""
    items = []
    if len(scene.target_geom_ids):
        same = len(scene.target_geom_ids) == scene.n_agents  # one target per robot, in its colour
        items.append(("target", ("disc", None if same else (0.2, 0.2, 0.2, TARGET_ALPHA))))
    if len(scene.ne_geom_ids):
        items.append(("Nash equilibrium x*", ("ghost", None)))
    if events is not None and not events.every_step:
        items.append(("broadcast (flash)", ("flash", FLASH_RGB)))
    elif events is not None:
        items.append(("broadcasting every step", ("glow", FLASH_RGB)))
    if graph is not None and len(getattr(graph, "edges", ())):
        items.append(("communication link", ("edge", EDGE_RGBA[:3])))
    if getattr(record, "safety", None) is not None:  # the safety filter ran: its discs are drawn
        items.append(("safety disc D/2", ("safety", None)))
        items.append(("filter acting", ("safety", SAFETY_ACTIVE_RGBA)))
    return items


def draw_key(sh, leg, scene, items, pad: int, y: int) -> tuple[int, list]:
    """The robots' key (grid or strip) and the other ``items`` below it, from ``y`` down on the
    sheet ``sh`` (axes ``leg`` in pixels); returns ``(y below, swatches)``, each swatch
    ``(label, robot index or None, x, y)``: the centre of a per-robot swatch (None: a neutral one)."""
    per_robot = [(label, kind) for label, (kind, rgba) in items if rgba is None and kind in _ROW_LABELS]
    rest = [it for it in items if not (it[1][1] is None and it[1][0] in _ROW_LABELS)]
    if scene.n_agents <= KEY_MAX_ROBOTS:
        y, swatches = _grid(sh, leg, scene.colors, per_robot, pad, y, top_light_gain(scene.model))
    else:
        y = _strip(sh, leg, scene.colors, pad, y)
        rest = [(label, (kind, None)) for label, kind in per_robot] + rest
        swatches = []
    neutral = any(rgba is None for _, (_, rgba) in rest)
    y, more = _items(sh, leg, rest, pad, y)
    if neutral:
        sh.text(pad, y, PER_ROBOT_NOTE, va="top", color=sh.muted, fontsize=12 * sh.u * _PT)
        y += round(26 * sh.u)
    return y, swatches + more


def _grid(sh, leg, colors, rows, pad: int, y: int, gain: float) -> tuple[int, list]:
    """Numbers over one column per robot; rows: the robot (its colour), then each per-robot marker of
    ``rows`` as the view renders it: the colour times the light ``gain`` an upward face receives
    (capped at 1), with the marker's transparency."""
    from matplotlib.patches import Circle

    u, N = sh.u, len(colors)
    ghost_alpha, target_alpha = GHOST_ALPHA, TARGET_ALPHA
    label_w = round(104 * u)
    col = min(44 * u, (sh.W - 2 * pad - label_w) / N)
    xs = pad + label_w + col * (np.arange(N) + 0.5)
    size_n = min(sh.size_l, 0.9 * col / (0.6 * len(str(N)))) * _PT  # the widest number fits its column
    for i, x in enumerate(xs):
        sh.text(x, y + 8 * u, str(i + 1), ha="center", va="center", color=sh.txt, fontsize=size_n)
    y += round(22 * u)
    swatches = []
    base, lit = np.asarray(colors)[:, :3], np.minimum(np.asarray(colors)[:, :3] * gain, 1.0)
    spec = [("robot", "robot", min(8 * u, 0.32 * col), 1.0, base)]
    spec += [(_ROW_LABELS[kind], label, min(12 * u, 0.46 * col) if kind == "disc" else min(10 * u, 0.40 * col),
              target_alpha if kind == "disc" else ghost_alpha, lit) for label, kind in rows]
    for row_label, label, r, alpha, rgb in spec:
        cy = y + max(r, 8 * u)
        sh.text(pad, cy, row_label, va="center", color=sh.muted)
        for i, x in enumerate(xs):
            leg.add_patch(Circle((x, cy), r, color=rgb[i], alpha=alpha, lw=0, zorder=3))
            swatches.append((label, i, float(x), float(cy)))
        y = round(cy + max(r, 8 * u) + 8 * u)
    return y + round(6 * u), swatches


def _strip(sh, leg, colors, pad: int, y: int) -> int:
    """``robots 1..N`` and their colours as one strip (too many robots for a column each)."""
    u, N = sh.u, len(colors)
    r = 8 * u
    sh.text(pad, y + r, f"robots 1..{N}", va="center", color=sh.muted)
    x0, x1 = pad + round(110 * u), sh.W - pad
    leg.imshow(np.asarray(colors[:, :3])[None], extent=(x0, x1, y + 2 * r, y), aspect="auto",
               interpolation="nearest", zorder=3)
    return y + round(2 * r + 14 * u)


def _items(sh, leg, items, pad: int, y: int) -> tuple[int, list]:
    """``items`` in two columns, each a symbol and its label; returns ``(y below, neutral swatches)``."""
    u = sh.u
    col_w = (sh.W - 2 * pad) / 2
    swatches = []
    for j, (label, (kind, rgba)) in enumerate(items):
        cx = pad + (j % 2) * col_w + 14 * u
        cy = y + (j // 2) * round(34 * u) + 12 * u
        _symbol(leg, kind, rgba, cx, cy, u)
        swatches.append((label, None, float(cx), float(cy)))
        sh.text(cx + 24 * u, cy, label, va="center", color=sh.txt)
    return y + round(((len(items) + 1) // 2) * 34 * u + 12 * u), swatches


def _symbol(leg, kind: str, rgba, cx: float, cy: float, u: float) -> None:
    """One legend symbol centred at ``(cx, cy)`` pixels, as the view draws that marker (``rgba`` None:
    in :data:`NEUTRAL_RGB`, standing in for each robot's colour)."""
    from matplotlib.patches import Circle

    robot = NEUTRAL_RGB
    ghost_alpha, target_alpha = GHOST_ALPHA, TARGET_ALPHA
    if kind == "disc":
        c = (*NEUTRAL_RGB, target_alpha) if rgba is None else rgba
        leg.add_patch(Circle((cx, cy), 13 * u, color=c[:3], alpha=c[3], lw=0))
    elif kind == "ghost":
        leg.add_patch(Circle((cx, cy), 10 * u, color=NEUTRAL_RGB, alpha=ghost_alpha, lw=0))
    elif kind == "safety":  # as in the view: a disc round the robot, faint or lit, with a rim to read on white
        c = (*NEUTRAL_RGB, SAFETY_IDLE_ALPHA) if rgba is None else rgba
        leg.add_patch(Circle((cx, cy), 14 * u, color=c[:3], alpha=c[3], lw=0))
        leg.add_patch(Circle((cx, cy), 14 * u, fill=False, ec=c[:3], alpha=min(1.0, 2.5 * c[3]), lw=1.0 * u * _PT))
        leg.add_patch(Circle((cx, cy), 6 * u, color=robot))
    elif kind in ("flash", "glow"):
        leg.add_patch(Circle((cx, cy), 13 * u, color=rgba, alpha=0.9 if kind == "flash" else 0.4, lw=0))
        leg.add_patch(Circle((cx, cy), 7 * u, color=robot))
    else:  # a link: a line between two robots
        leg.plot([cx - 14 * u, cx + 14 * u], [cy + 6 * u, cy - 6 * u], color=rgba, lw=2 * u * _PT,
                 solid_capstyle="round")
        for px, py in ((cx - 14 * u, cy + 6 * u), (cx + 14 * u, cy - 6 * u)):
            leg.add_patch(Circle((px, py), 4.5 * u, color=robot, zorder=3))
