"""The GIF of a video: how many frames and how big (:func:`gif_plan`), and its writer (:class:`GifSink`).

A GIF keeps about ``GIF_TARGET_FPS`` frames per second of video, at most ``GIF_MAX_FRAMES``
frames and ``GIF_MAX_WIDTH`` pixels wide; durations are stored in the format's 10 ms units.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import VideoUnavailable, imageio_v3

__all__ = ["GIF_MAX_FRAMES", "GIF_MAX_WIDTH", "GIF_TARGET_FPS", "GifSink", "gif_duration_ms", "gif_height", "gif_plan"]

GIF_TARGET_FPS = 10.0
GIF_MAX_FRAMES = 400
GIF_MAX_WIDTH = 480


class GifSink:
    """A GIF through imageio's pillow plugin (``write`` per frame, the file on ``close``).

    Each frame is flipped and scaled to ``size`` by Pillow (bilinear), made RGBA and handed
    to the plugin with ``bits=8``, which quantises it to 256 colours right away with
    Pillow's fast octree (its default method for RGBA; for RGB it would be median cut,
    about 10x slower). Pillow releases the GIL while it scales and quantises, so this
    overlaps the rendering. Durations are stored in the format's 10 ms units.
    """

    def __init__(self, path: Path, size: tuple[int, int], frame_ms: float) -> None:
        iio = imageio_v3()
        self.size, self.frames = size, 0
        self.options = {"duration": gif_duration_ms(frame_ms), "loop": 0, "bits": 8,
                        "optimize": False, "disposal": 1}
        self.file = iio.imopen(path, "w", plugin="pillow")

    def write(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 frame whose rows are bottom-up."""
        from PIL import Image

        img = Image.fromarray(frame).transpose(Image.Transpose.FLIP_TOP_BOTTOM)
        if img.size != self.size:
            img = img.resize(self.size, Image.Resampling.BILINEAR)
        self.file.write(np.asarray(img.convert("RGBA")), is_batch=False, **self.options)
        self.frames += 1

    def close(self) -> None:
        """Write the file (Pillow saves every frame at once)."""
        self.file.close()
        if self.frames == 0:
            raise VideoUnavailable("no frames for the GIF")


def gif_duration_ms(frame_ms: float) -> int:
    """Frame duration rounded to the GIF format's 10 ms units (at least 20 ms)."""
    return max(20, int(round(frame_ms / 10.0)) * 10)


def gif_plan(n_frames: int, fps: float, width: int, height: int) -> tuple[int, tuple[int, int]]:
    """(every how many video frames a GIF frame, GIF size (w, h) pixels): about ``GIF_TARGET_FPS``,
    at most ``GIF_MAX_FRAMES`` frames and ``GIF_MAX_WIDTH`` pixels wide."""
    stride = max(1, round(fps / GIF_TARGET_FPS), math.ceil(n_frames / GIF_MAX_FRAMES))
    gw = min(width, GIF_MAX_WIDTH)
    return stride, (gw, gif_height(width, height, gw))


def gif_height(width: int, height: int, gif_width: int) -> int:
    """The GIF's height (pixels, at least 2) for a ``width`` x ``height`` video scaled to ``gif_width``."""
    return max(2, round(height * gif_width / width))
