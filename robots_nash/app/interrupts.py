"""How a command stops: SIGINT / SIGTERM / SIGHUP become :class:`Interrupted`, and a reader that
goes away (EPIPE, ``| head -1``) silences stdout instead of failing the command."""
from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import threading

from ..errors import RobotsNashError

__all__ = ["Interrupted", "QuietPipe", "STOP_SIGNALS", "interrupt_handlers", "quiet_pipes"]


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived; ``signum`` says which (exit code 128 + signum)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    __reduce__ = RobotsNashError.__reduce__  # pickles like the package's errors (its init takes signum)


#: The signals that stop a command cleanly (SIGHUP: the terminal went away; handled like SIGTERM).
STOP_SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)


def _raise_interrupted(signum, frame):
    # ignore further signals so that the clean-up that follows cannot itself be interrupted
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise Interrupted(signum)


@contextlib.contextmanager
def interrupt_handlers():
    """SIGINT / SIGTERM / SIGHUP raise :class:`Interrupted` (main thread only; handlers restored).

    A signal the process was started ignoring stays ignored: under ``nohup`` a hang-up must not
    stop the command, nor a Ctrl-C a job the shell put in the background.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    for sig, handler in old.items():
        if handler is not signal.SIG_IGN:
            signal.signal(sig, _raise_interrupted)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


class QuietPipe(io.TextIOBase):
    """A text stream that survives its reader going away (EPIPE): later writes go nowhere.

    stdout and stderr carry messages, never the data, so ``robots-nash run ... | head -1``
    still commits every output and exits as the run did.
    """

    def __init__(self, stream):
        self._stream, self.closed_by_reader = stream, False

    def _gone(self) -> None:
        self.closed_by_reader = True
        with contextlib.suppress(OSError, ValueError):  # the interpreter's last flush must not fail either
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())

    def write(self, text: str) -> int:
        if not self.closed_by_reader:
            try:
                self._stream.write(text)
            except BrokenPipeError:
                self._gone()
        return len(text)

    def flush(self) -> None:
        if not self.closed_by_reader:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone()

    def isatty(self) -> bool:
        try:
            return self._stream.isatty()
        except (OSError, ValueError):  # closed underneath (e.g. read at interpreter exit)
            return False

    def fileno(self) -> int:
        return self._stream.fileno()

    @property
    def encoding(self) -> str:
        return getattr(self._stream, "encoding", "utf-8")


@contextlib.contextmanager
def quiet_pipes():
    """``sys.stdout`` / ``sys.stderr`` as :class:`QuietPipe` for the block (restored after)."""
    old = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = QuietPipe(old[0]), QuietPipe(old[1])
    try:
        yield
    finally:
        with contextlib.suppress(BrokenPipeError):
            sys.stdout.flush()
        sys.stdout, sys.stderr = old
