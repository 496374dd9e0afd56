"""What stops a video: the two exceptions of the video export and the checks for its libraries.

:class:`VideoUnavailable` means no video can be made here (no OpenGL context, MuJoCo, imageio or
imageio-ffmpeg missing); :class:`VideoEncodeError` means the encoder could not start or died (a
full disk, a killed ffmpeg), an :class:`OSError` with the cause's ``errno``. Both name the fix.
"""
from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path

from ..errors import RobotsNashError

__all__ = ["VideoEncodeError", "VideoUnavailable", "encode_error", "imageio_v3", "require_imageio_ffmpeg"]


class VideoUnavailable(RobotsNashError):
    """No video can be made here (no OpenGL context, or MuJoCo cannot be imported)."""


class VideoEncodeError(RobotsNashError, OSError):
    """The video encoder could not start or failed while encoding (nothing of the video is kept).

    An :class:`OSError` whose ``errno`` is the cause's (``ENOSPC`` for a full disk), so that
    :func:`robots_nash.app.outputs.output_batch` reports it like any other failed write.
    """

    def __init__(self, errno_: int | None, message: str):
        super().__init__(errno_, message)


def encode_error(exc: BaseException, where: Path | None, what: str) -> VideoEncodeError:
    """A :class:`VideoEncodeError` for ``exc``; ENOSPC when the encoder's file system is full
    (ffmpeg then dies, and the pipe to it breaks, so the cause is only seen on the disk)."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    full = "No space left on device" in text
    if where is not None and not full:
        with contextlib.suppress(OSError):
            st = os.statvfs(Path(where).parent)
            full = st.f_bavail * st.f_frsize < 2**20
    if full:
        code = errno.ENOSPC
        text = f"No space left on device while encoding the video ({type(exc).__name__})"
    elif code is None or isinstance(exc, BrokenPipeError):
        code = code or errno.EIO
        text = f"{what} ({type(exc).__name__}: {text.splitlines()[0] if text else ''})"
    return VideoEncodeError(code, text)


def imageio_v3():
    """``imageio.v3``, or :class:`VideoUnavailable` saying how to install it."""
    try:
        import imageio.v3 as iio
    except ImportError as exc:
        raise VideoUnavailable(f"imageio is not installed ({exc}); `pip install imageio`") from exc
    return iio


def require_imageio_ffmpeg():
    """imageio-ffmpeg (the ffmpeg binary behind imageio's ffmpeg plugin), or
    :class:`VideoUnavailable` saying how to install it."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise VideoUnavailable(f"imageio-ffmpeg is not installed ({exc}); "
                               f"`pip install imageio-ffmpeg`") from exc
    return imageio_ffmpeg
