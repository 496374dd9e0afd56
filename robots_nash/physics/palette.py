"""The robots' colours, shared by the MuJoCo scene, the video, the viewer and the figures (no MuJoCo).

Each robot keeps one colour everywhere: :func:`palette` gives the scene's geoms and, through them,
the video and the viewer, and :mod:`robots_nash.app.plots` draws each agent's curves in it.
"""
from __future__ import annotations

import colorsys

import numpy as np

__all__ = ["GHOST_ALPHA", "GOLDEN_S", "GOLDEN_V", "PALETTE10", "TARGET_ALPHA", "palette"]

#: The robots' colours for N <= 10: tab10's hues, darkened so that each robot, as the scene lights it
#: (about 1.3 times brighter), keeps a contrast ratio of at least 3 (WCAG's figure for graphics) against
#: the light floor; tab10's grey, olive and cyan would sit at 1.1 to 2.2 (tests/render/test_legibility.py).
PALETTE10 = ("1f5fa8", "b04a00", "1a7028", "c8171e", "6a3d9a",
             "7a4420", "b02a7a", "303030", "6a6a00", "00707a")
#: N > 10: hues spaced by the golden ratio at this HSV saturation and value (dark enough for the
#: same contrast at every hue).
GOLDEN_S, GOLDEN_V = 0.9, 0.42
GHOST_ALPHA, TARGET_ALPHA = 0.3, 0.55


def palette(n: int) -> np.ndarray:
    """Return ``n`` distinct opaque colours, shape (n, 4) RGBA in [0, 1].

    :data:`PALETTE10` for ``n <= 10``; otherwise hues spaced by the golden ratio at HSV saturation
    :data:`GOLDEN_S` and value :data:`GOLDEN_V` (all distinct; neighbouring hues get closer as n grows,
    the robot numbers tell them apart). Every colour contrasts with the floor.
    """
    if n <= len(PALETTE10):
        rgb = [[int(h[k:k + 2], 16) / 255 for k in (0, 2, 4)] for h in PALETTE10[:n]]
    else:
        rgb = [colorsys.hsv_to_rgb((i * 0.6180339887498949) % 1.0, GOLDEN_S, GOLDEN_V) for i in range(n)]
    return np.column_stack([np.asarray(rgb, dtype=float), np.ones(n)])
