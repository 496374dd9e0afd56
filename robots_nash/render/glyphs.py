"""Text as pixels for the per-frame painting: monospace digit cells and robot number sprites (Pillow)."""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["Glyphs", "font_path", "label_sprites"]


@lru_cache(maxsize=4)
def font_path(mono: bool) -> str:
    """The file of matplotlib's DejaVu Sans (``mono``: DejaVu Sans Mono)."""
    from matplotlib import font_manager

    return font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans Mono" if mono else "DejaVu Sans"))


class Glyphs:
    """Monospace characters pre-blended on a background: a string is a concatenation of cells."""

    CHARS = "0123456789.e+-s /na"

    def __init__(self, px: int, fg, bg) -> None:
        from PIL import Image, ImageDraw, ImageFont

        font = ImageFont.truetype(font_path(True), max(8, int(px)))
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


def label_sprites(n: int, px: int, rgb) -> list[tuple[np.ndarray, np.ndarray]]:
    """Number sprites "1".."n": (premultiplied rgb (h, w, 3) float32, alpha (h, w, 1) float32),
    dark digits in a white halo, legible on the floor and on the robots."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.truetype(font_path(False), max(8, int(px)))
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

