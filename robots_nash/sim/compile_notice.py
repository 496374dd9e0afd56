"""The first run's notice: say on stderr, at once, that the simulation loop is being compiled.

The loop (:mod:`robots_nash.sim.loop`) and its phases are numba functions whose machine code
is cached on disk (:func:`robots_nash.model.compiled.clear_stale_caches`). A process that finds
no cached specialisation for its run compiles one, and nothing else happens meanwhile: about
30 s on a 2-core machine for the default demo (``docs/guide/first-run.md``), several minutes
when the machine is busy. Without a word the progress bar sits at 0 %.

numba announces every compilation through its event API (``numba.core.event``, kind
``numba:compile``), and only once the cache lookup has missed: loading cached machine code
(about a second) fires no event. :class:`CompileNotice` listens to those events, so the
notice appears when, and only when, a compilation really happens:

* at the start of the first compilation of this package's code, one line on stderr,
  ``note: compiling the simulation loop (first run on this machine only, about N s)``;
* on a terminal that line then shows the seconds elapsed, rewritten in place every second
  (shortened to ``compiling the simulation loop (about N s) ... 12 s`` on a terminal too narrow
  for the whole line); in a pipe or a log nothing more until the end (no flood);
* when no compilation has run for :data:`SETTLE_S` (a run compiles a few functions one after
  the other, the driver last), ``note: compiled the simulation loop in N s``; on a terminal
  the updating line is erased as soon as a compilation ends, so whatever the run prints next
  starts on a clean line.

Under a live ``rich`` display (the command line's progress bar) stderr is rich's proxy, which
prints whole lines above the bar: the notice then writes plain lines there.

Silencing: :func:`set_enabled` (``False``), the context manager :func:`silenced`, or the
environment variable ``ROBOTS_NASH_COMPILE_NOTICE=0`` (:data:`ENV_SWITCH`).
"""
from __future__ import annotations

import atexit
import io
import os
import shutil
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

try:  # numba is a dependency; an older or newer one without the event API just gets no notice
    from numba.core import event as _event
except ImportError:  # pragma: no cover
    _event = None

__all__ = ["COLD_COMPILE_S", "ENV_SWITCH", "SETTLE_S", "TICK_S", "CompileNotice", "estimate_s", "install",
           "set_enabled", "silenced"]

#: Wall seconds of the default demo's cold compile on an idle 2-core x86_64 machine (the reference
#: machine of docs/guide/first-run.md; compiling is single-threaded, so more cores do not shorten it).
COLD_COMPILE_S = 30.0
#: ``ROBOTS_NASH_COMPILE_NOTICE=0`` (or ``off``, ``false``, ``no``) silences the notice.
ENV_SWITCH = "ROBOTS_NASH_COMPILE_NOTICE"
#: Seconds without a compilation after which the compile counts as finished.
SETTLE_S = 1.0
#: Seconds between two rewrites of the terminal line.
TICK_S = 1.0
_PACKAGE = __name__.split(".")[0] + "."
_OFF = ("0", "off", "false", "no")


def estimate_s(cold_s: float = COLD_COMPILE_S) -> float:
    """The expected wall time (s) of a cold compile here: ``cold_s`` stretched by the machine's load.

    Compiling runs on one core; with a 1-minute load average ``L`` above the ``C`` cores it gets
    about ``C / L`` of one, so ``cold_s * max(1, L / C)``, rounded to 10 s.
    """
    try:
        load, cores = os.getloadavg()[0], os.cpu_count() or 1
    except (AttributeError, OSError):  # no load average (Windows)
        load, cores = 0.0, 1
    return max(10.0, round(cold_s * max(1.0, load / cores) / 10.0) * 10.0)


def _is_terminal(stream: TextIO) -> bool:
    """A terminal we may rewrite with ``\\r``: not a pipe or file, not rich's line proxy."""
    if hasattr(stream, "rich_proxied_file"):  # a live rich display owns the terminal
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _width(stream: TextIO) -> int:
    """Columns of the terminal ``stream`` writes to (``COLUMNS`` first, as ``shutil``; 80 when unknown)."""
    if os.environ.get("COLUMNS", "").isdigit():
        return int(os.environ["COLUMNS"])
    try:
        return os.get_terminal_size(stream.fileno()).columns or 80
    except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
        return shutil.get_terminal_size((80, 24)).columns


class _Line:
    """The notice's output on one stream: an updating line on a terminal, plain lines elsewhere."""

    def __init__(self, stream: TextIO, text: str, short: str):
        self.stream, self.text, self.tty = stream, text, _is_terminal(stream)
        # a rewritten line must fit the terminal's width (a wrapped one cannot be rewritten with \r)
        width = _width(stream) if self.tty else 0
        self.live = text if len(f"note: {text} ... 9999 s") < width else short
        self._shown = 0  # characters of the terminal line now on screen (0: none)

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed stderr must not break a run
            pass

    def show(self, elapsed_s: float | None) -> None:
        """The start line (``elapsed_s`` None) or, on a terminal, its rewrite with the seconds so far."""
        if not self.tty:
            if elapsed_s is None:
                self._write(f"note: {self.text}\n")
            return
        line = f"note: {self.live} ... {elapsed_s or 0:.0f} s"
        self._write("\r" + line.ljust(self._shown))
        self._shown = len(line)

    def erase(self) -> None:
        """Clear the terminal line (the cursor back at its start); nothing elsewhere."""
        if self.tty and self._shown:
            self._write("\r" + " " * self._shown + "\r")
            self._shown = 0

    def end(self, text: str) -> None:
        """The closing line."""
        self.erase()
        self._write(f"note: {text}\n")


_Base = _event.Listener if _event is not None else object


class CompileNotice(_Base):
    """A ``numba:compile`` listener that shows the notice (see the module's description).

    Parameters
    ----------
    stream : text stream, optional
        Where to write; default ``sys.stderr`` as it is when a compilation starts.
    clock : callable, optional
        Seconds, monotonic (``time.monotonic``); tests pass their own.
    cold_s : float
        The cold compile time the estimate starts from (:func:`estimate_s`).
    """

    def __init__(self, stream: TextIO | None = None, clock=time.monotonic, cold_s: float = COLD_COMPILE_S):
        self.stream, self.clock, self.cold_s = stream, clock, cold_s
        #: False silences the notice (see also :data:`ENV_SWITCH`).
        self.enabled = True
        self._lock = threading.RLock()
        self._depth = 0  # nested compilations: a callee compiles inside its caller's typing
        self._start: float | None = None  # when the notice's compile began (None: no notice open)
        self._last_end = 0.0
        self._compiling = False
        self._raised: BaseException | None = None
        self._line: _Line | None = None
        self._stop = threading.Event()

    @property
    def active(self) -> bool:
        """True while a notice is open (a compile under way or just finished, not yet settled)."""
        return self._start is not None

    def _wanted(self) -> bool:
        return self.enabled and os.environ.get(ENV_SWITCH, "1").strip().lower() not in _OFF

    def on_start(self, event) -> None:
        """A compilation starts: open the notice at the first one of this package's code."""
        with self._lock:
            self._depth += 1
            if self._depth > 1 or not _ours(event):
                return
            if self._start is None and not self._wanted():
                return
            self._compiling, self._raised = True, sys.exc_info()[1]  # an exception handled around the run
            if self._start is None:
                self._open()
            else:
                self._line.show(self.clock() - self._start)

    def on_end(self, event) -> None:
        """A compilation ends: at the outermost one, erase the terminal line until the next starts or
        the compile settles; one that raised (an interrupt, an error) closes the notice at once."""
        raised = sys.exc_info()[1]  # numba calls this from its ``with`` block's exit: what the compile raised
        with self._lock:
            self._depth = max(0, self._depth - 1)
            if self._depth or not self._compiling:
                return
            self._compiling, self._last_end = False, self.clock()
            if raised is not None and raised is not self._raised:
                self._close(f"compiling the simulation loop stopped after {self._last_end - self._start:.0f} s")
            else:
                self._line.erase()

    def _open(self) -> None:
        self._start = self.clock()
        about = f"about {estimate_s(self.cold_s):.0f} s"
        self._line = _Line(self.stream if self.stream is not None else sys.stderr,
                           f"compiling the simulation loop (first run on this machine only, {about})",
                           f"compiling the simulation loop ({about})")
        self._line.show(None)
        self._stop = threading.Event()
        threading.Thread(target=self._tick, args=(self._stop,), name="robots_nash-compile-notice",
                         daemon=True).start()

    def _close(self, text: str) -> None:
        if self._start is None:
            return
        self._line.end(text)
        self._start, self._line = None, None
        self._stop.set()

    def settle(self, now: float | None = None) -> bool:
        """Close the notice if no compilation has run for :data:`SETTLE_S`; True if it did (the ticker
        calls this every :data:`TICK_S`, and on exit ``finish`` does)."""
        with self._lock:
            now = self.clock() if now is None else now
            if self._start is None or self._compiling or now - self._last_end < SETTLE_S:
                return False
            self._close(f"compiled the simulation loop in {self._last_end - self._start:.0f} s (cached for later runs)")
            return True

    def tick(self) -> None:
        """Rewrite the terminal line with the seconds elapsed, or settle."""
        with self._lock:
            if self._start is not None and self._compiling:
                self._line.show(self.clock() - self._start)
                return
        self.settle()

    def finish(self) -> None:
        """At exit: close an open notice whose compile ended (an interrupted one says nothing more)."""
        with self._lock:
            if self._start is not None and not self._compiling:
                self.settle(now=self._last_end + SETTLE_S)

    def _tick(self, stop: threading.Event) -> None:
        while not stop.wait(TICK_S):
            self.tick()


def _ours(event) -> bool:
    """The compilation is of this package's code (not of a user's own numba function)."""
    data = getattr(event, "data", None)
    func = getattr(data.get("dispatcher"), "py_func", None) if isinstance(data, dict) else None
    return getattr(func, "__module__", "").startswith(_PACKAGE)


_NOTICE: CompileNotice | None = None


def install() -> CompileNotice | None:
    """Register the process's :class:`CompileNotice` with numba (once; later calls return it);
    None without numba's event API."""
    global _NOTICE
    if _NOTICE is None and _event is not None:
        _NOTICE = CompileNotice()
        _event.register("numba:compile", _NOTICE)
        atexit.register(_NOTICE.finish)
    return _NOTICE


def set_enabled(on: bool) -> bool:
    """Show (True) or silence (False) the notice in this process; returns the previous setting."""
    notice = install()
    if notice is None:
        return False
    before, notice.enabled = notice.enabled, bool(on)
    return before


@contextmanager
def silenced() -> Iterator[None]:
    """No notice inside the block (``with silenced(): sim = Simulation(...); sim.step(100)``)."""
    before = set_enabled(False)
    try:
        yield
    finally:
        set_enabled(before)
