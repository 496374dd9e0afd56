"""Encoding a video's frames to files: the H.264 MP4 through ffmpeg, the writer thread, atomic files.

A writer thread hands the frames to imageio's v3 API (``imopen``) while the next frame renders:
the MP4 to its ffmpeg plugin, which pipes them to an ``ffmpeg`` process (libx264 ``ultrafast``, a
fixed thread count, yuv420p; ``-vf vflip`` flips the rows for free), the GIF to its pillow plugin
(:class:`robots_nash.render.gif.GifSink`). Same frames give byte-identical files.

:class:`Encoding` writes atomically: temporary files in the same directory are renamed over the
final paths only when complete (:meth:`Encoding.commit`), so an interrupted export never leaves a
truncated video; an encoder that fails is a :class:`~robots_nash.render.errors.VideoEncodeError`.
"""
from __future__ import annotations

import os
import queue
import secrets
import threading
from pathlib import Path

import numpy as np

from .errors import VideoEncodeError, VideoUnavailable, encode_error, imageio_v3, require_imageio_ffmpeg
from .gif import GifSink, gif_plan

__all__ = ["POOL_SIZE", "X264_CODEC", "X264_CRF", "X264_PARAMS", "X264_PRESET", "X264_THREADS", "Encoding",
           "Mp4Sink", "Writer", "encoder_label", "start_writer", "temp_path"]

X264_CODEC = "libx264"
X264_PRESET = "ultrafast"  # encoding shares the CPU with software GL; 3x faster than veryfast
X264_CRF = 23
#: A fixed encoder thread count: x264 writes it into the stream, so ffmpeg's default (1.5 x
#: the cores: 3 on the 2-core machines here) would make the bytes depend on the machine.
X264_THREADS = 3
X264_PARAMS = ["-vf", "vflip", "-preset", X264_PRESET, "-crf", str(X264_CRF),
               "-threads", str(X264_THREADS)]
POOL_SIZE = 4  # frame buffers in flight between the renderer and the writer thread


def temp_path(final: Path) -> Path:
    """A fresh name next to ``final`` (same file system, so ``os.replace`` is atomic).

    Not created here: the encoders create it with the usual permissions (a mkstemp file
    would be 0600 and keep that after the rename). The suffix is kept: it picks the format.
    """
    return final.with_name(f".{final.stem}.{os.getpid()}.{secrets.token_hex(4)}"
                           f".partial{final.suffix}")


class Mp4Sink:
    """H.264 MP4 (libx264, yuv420p) through imageio's ffmpeg plugin (opened with ``imopen``).

    The plugin pipes each frame to an ``ffmpeg`` process (imageio-ffmpeg's binary), which
    flips the bottom-up rows (``-vf vflip``: free, it only negates the line stride),
    converts to yuv420p and encodes while the next frame renders. The writer thread only
    writes to the pipe, which releases the GIL once per frame; an in-process encoder
    (imageio's pyav plugin) needs the GIL back several times per frame and then waits for
    the render thread each time, which made the export slower on a loaded machine.
    ffmpeg runs quiet: its lines would reach the user's stderr unfiltered; a failure is reported
    by :class:`VideoEncodeError`, with the cause read from the disk (:func:`encode_error`).
    """

    def __init__(self, path: Path, fps: float) -> None:
        iio = imageio_v3()
        require_imageio_ffmpeg()
        self.file = iio.imopen(path, "w", plugin="FFMPEG", legacy_mode=True)
        self.writer = self.file.legacy_get_writer(
            fps=fps, codec=X264_CODEC, pixelformat="yuv420p", quality=None,
            macro_block_size=2, ffmpeg_log_level="quiet", output_params=X264_PARAMS)

    def write(self, frame: np.ndarray) -> None:
        """Queue one (H, W, 3) uint8 frame whose rows are bottom-up."""
        self.writer.append_data(frame)

    def close(self) -> None:
        """Let ffmpeg finish the file."""
        try:
            self.writer.close()
        finally:
            self.file.close()


class Writer(threading.Thread):
    """Feeds the MP4 and the GIF off the render thread.

    Frames travel through a pool of ``POOL_SIZE`` buffers: the render thread takes a free
    one, fills it and queues ``(k, frame)``; this thread writes it (the pipe to ffmpeg and
    Pillow release the GIL; ffmpeg encodes in its own process) and hands it back. ``None``
    ends the stream and this thread closes the files. After a failure frames are only
    handed back, and ``error`` is set for the render thread to raise.
    """

    def __init__(self, mp4_tmp: Path | None, gif_tmp: Path | None, gif_stride: int,
                 gif_size: tuple[int, int], gif_ms: float, shape: tuple[int, int, int],
                 fps: float) -> None:
        super().__init__(name="robots_nash-video-writer", daemon=True)
        self.todo: queue.Queue = queue.Queue()
        self.free: queue.Queue = queue.Queue()
        for _ in range(POOL_SIZE):
            self.free.put(np.empty(shape, np.uint8))
        self.error: BaseException | None = None
        self.gif_stride, self.mp4, self.gif, self._closed = gif_stride, None, None, False
        try:
            self.mp4 = Mp4Sink(mp4_tmp, fps) if mp4_tmp is not None else None
            self.gif = GifSink(gif_tmp, gif_size, gif_ms) if gif_tmp is not None else None
        except BaseException:
            self.close_files()
            raise

    @property
    def gif_frames(self) -> int:
        """GIF frames written so far."""
        return self.gif.frames if self.gif is not None else 0

    def run(self) -> None:
        while True:
            item = self.todo.get()
            if item is None:
                break
            k, frame = item
            if self.error is None:
                try:
                    self._write(k, frame)
                except Exception as exc:  # reported by the render thread
                    self.error = exc
            self.free.put(frame)
        self.close_files()

    def _write(self, k: int, frame: np.ndarray) -> None:
        if self.mp4 is not None:
            self.mp4.write(frame)
        if self.gif is not None and k % self.gif_stride == 0:
            self.gif.write(frame)

    def close_files(self) -> None:
        """Finish both files (once); the first failure goes to ``error``."""
        if self._closed:
            return
        self._closed = True
        for sink in (self.mp4, self.gif):
            if sink is None:
                continue
            try:
                sink.close()
            except Exception as exc:
                if self.error is None:
                    self.error = exc

    def stop(self) -> None:
        """End the thread (if it runs) and close the files."""
        if self.is_alive():
            self.todo.put(None)
            self.join(timeout=60)
        self.close_files()


def start_writer(mp4_tmp, gif_tmp, gif_stride, gif_size, fps, width, height) -> Writer:
    """Open the encoders and start the writer thread (failures: :class:`VideoUnavailable`, or
    :class:`VideoEncodeError` for an encoder that cannot start)."""
    try:
        writer = Writer(mp4_tmp, gif_tmp, gif_stride, gif_size, 1000.0 * gif_stride / fps,
                        (height, width, 3), fps)
    except VideoUnavailable:
        raise
    except Exception as exc:  # no ffmpeg binary, cannot start it...
        raise encode_error(exc, mp4_tmp or gif_tmp, "the video encoder could not be started") from exc
    writer.start()
    return writer


class Encoding:
    """The files of one export, as a context manager around its :class:`Writer`.

    ``with Encoding(mp4, gif, ...) as enc``: the writer thread runs (``enc.writer``); the caller
    queues its frames, then calls :meth:`finish` (all frames written) and :meth:`commit` (the
    temporary files renamed over ``mp4_path`` / ``gif_path``). Leaving the block by an exception
    stops the writer, turns a failure of the encoder into :class:`VideoEncodeError` and removes
    the temporary files.

    Parameters
    ----------
    mp4_path, gif_path : Path or None
        The final files (at least one).
    fps : float
        Frames per second of the video.
    width, height : int
        Frame size (pixels).
    n_frames : int
        Frames of the video (for the GIF's stride).
    """

    def __init__(self, mp4_path: Path | None, gif_path: Path | None, *, fps: float, width: int, height: int,
                 n_frames: int) -> None:
        self.paths = (mp4_path, gif_path)
        self.gif_stride, self.gif_size = (gif_plan(n_frames, fps, width, height) if gif_path is not None
                                          else (0, (0, 0)))
        self.tmp = [temp_path(p) if p is not None else None for p in self.paths]
        self.fps, self.width, self.height = fps, width, height
        self.writer: Writer | None = None

    def __enter__(self) -> Encoding:
        try:
            self.writer = start_writer(self.tmp[0], self.tmp[1], self.gif_stride, self.gif_size, self.fps,
                                       self.width, self.height)
        except BaseException:
            self._unlink()
            raise
        return self

    def finish(self) -> None:
        """End the stream and wait for the files; a failure of the writer is raised here."""
        self.writer.todo.put(None)
        self.writer.join()
        if self.writer.error is not None:
            raise self.writer.error

    def commit(self) -> None:
        """Rename the finished temporary files over the final paths."""
        for i, final in enumerate(self.paths):
            if self.tmp[i] is not None:
                os.replace(self.tmp[i], final)
                self.tmp[i] = None

    def __exit__(self, kind, exc, tb) -> bool:
        try:
            if exc is not None:
                writer = self.writer
                writer.stop()
                if (exc is writer.error and isinstance(exc, Exception)
                        and not isinstance(exc, (VideoUnavailable, VideoEncodeError))):
                    raise encode_error(exc, self.tmp[0] or self.tmp[1], "the video encoder failed") from exc
        finally:
            self._unlink()
        return False

    def _unlink(self) -> None:
        for tmp in self.tmp:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)


def encoder_label(mp4: bool) -> str:
    """What wrote the files, with versions (``VideoResult["encoder"]``)."""
    import imageio

    if not mp4:
        return f"GIF only (imageio {imageio.__version__}, pillow plugin)"
    return (f"libx264 (preset {X264_PRESET}, crf {X264_CRF}, yuv420p, {X264_THREADS} "
            f"threads) via imageio {imageio.__version__} (ffmpeg plugin, imageio-ffmpeg "
            f"{require_imageio_ffmpeg().__version__})")
