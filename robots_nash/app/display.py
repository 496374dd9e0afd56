"""Whether the live viewer (``robots-nash watch``) can open a window here, and if not, why not.

:func:`display_problem` checks a display variable, the ``glfw`` package, then makes a hidden GLFW
window with an OpenGL context in a subprocess (a failing GL driver can abort the process that
tries); the CLI exits 2 with its one line (:class:`NoDisplay`).
"""
from __future__ import annotations

import os
import subprocess
import sys

from ..errors import RobotsNashError

__all__ = ["NoDisplay", "display_problem"]

_PROBE = """
import sys
import glfw
messages = []
glfw.set_error_callback(lambda code, text: messages.append(text.decode() if isinstance(text, bytes) else str(text)))
if not glfw.init():
    print("GLFW could not be initialised: " + "; ".join(messages)); sys.exit(1)
glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
w = glfw.create_window(64, 64, "robots-nash probe", None, None)
if not w:
    print("no OpenGL window could be made: " + "; ".join(messages)); glfw.terminate(); sys.exit(1)
glfw.make_context_current(w)
glfw.swap_buffers(w)
glfw.destroy_window(w)
glfw.terminate()
print("ok")
"""


class NoDisplay(RobotsNashError):
    """The viewer cannot open a window here (the message says what is missing)."""


def display_problem(environ=None, timeout_s: float = 30.0) -> str | None:
    """Why no viewer window can be opened here, in one line, or None if one can.

    Checks a display variable (``DISPLAY`` / ``WAYLAND_DISPLAY``; macOS needs ``mjpython``),
    the ``glfw`` package, then makes a hidden GLFW window with an OpenGL context and swaps it,
    in a subprocess (a failing GL driver can abort the process that tries).
    """
    env = dict(os.environ if environ is None else environ)
    if sys.platform == "darwin":
        if "mjpython" not in os.path.basename(sys.executable):
            return "the MuJoCo viewer needs `mjpython` on macOS (run `mjpython -m robots_nash watch ...`)"
    elif not (env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")):
        return "no display: DISPLAY is not set (no X server to open the viewer window on)"
    try:
        import glfw  # noqa: F401
    except Exception as exc:  # ImportError, or the glfw package finding no library
        return f"no GLFW: `import glfw` failed ({type(exc).__name__}: {exc})"
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env,
                             timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return f"no OpenGL window: a test window on {env.get('DISPLAY', '?')} did not open within {timeout_s:g} s"
    out = (res.stdout.strip().splitlines() or [""])[-1]
    if res.returncode == 0 and out == "ok":
        return None
    why = out or " ".join(res.stderr.split())[-300:] or f"exit code {res.returncode}"
    return f"no OpenGL window on display {env.get('DISPLAY', env.get('WAYLAND_DISPLAY', '?'))!r}: {why}"
